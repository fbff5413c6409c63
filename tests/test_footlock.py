"""Contact clean-up on a real MANN trot with its paws made to skate."""
import numpy as np

from conftest import FIXTURES
from t2f.data.mann import load_dataset
from t2f.dogmotion import DogMotion
from t2f.footlock import lock_feet
from t2f.metrics import foot_sliding
from t2f.skeleton import DOG


def test_skating_paws_are_pinned(fixture_cache):
    ds = load_dataset(FIXTURES / "dog", progress=False)
    m = ds.motion("D1_009_KAN01_001_excerpt").slice(120, 300)     # trotting at 1.3 m/s
    # skate: drag the whole body forward 3 mm per frame extra (0.18 m/s; the paws slide with it)
    pos = m.positions.copy()
    pos[..., 0] += 0.003 * np.arange(m.n_frames)[:, None]
    skating = DogMotion(pos, m.rotations.copy(), 60.0, m.contacts.copy())
    locked = lock_feet(skating)
    gt, sk = foot_sliding(m), foot_sliding(skating)
    assert sk > gt + 0.08                                    # the skate shows in the metric
    assert foot_sliding(locked) < gt + 0.3 * (sk - gt)       # and most of it is gone
    bl = np.linalg.norm(locked.positions[:, 1:] - locked.positions[:, DOG.parents[1:]], axis=-1)
    assert np.allclose(bl, DOG.bone_lengths()[1:], atol=1e-6)          # rigid: bones keep length
    assert np.allclose(locked.positions[:, DOG.root], skating.positions[:, DOG.root])   # root untouched
    # no contacts -> nothing pinned: no paw held back, the swinging ones only kept off the floor
    free = DogMotion(pos, m.rotations, 60.0, np.zeros_like(m.contacts))
    out = lock_feet(free).positions
    assert np.array_equal(out[:, DOG.root], pos[:, DOG.root])
    assert np.abs(out[:, list(DOG.paws), :2] - pos[:, list(DOG.paws), :2]).max() < 2e-3
    assert (out[:, list(DOG.paws), 2] - pos[:, list(DOG.paws), 2]).min() > -1e-3


def test_batched_legs_equal_frame_by_frame(fixture_cache):
    """lock_feet solves each leg over all pinned frames at once; the live path goes frame by
    frame through FootLocker.frame.  Both must give the same motion."""
    from t2f.footlock import FootLocker
    ds = load_dataset(FIXTURES / "dog", progress=False)
    m = ds.motion("D1_009_KAN01_001_excerpt").slice(0, 300)
    pos = m.positions.copy()
    pos[..., 0] += 0.003 * np.arange(m.n_frames)[:, None]
    skating = DogMotion(pos, m.rotations.copy(), 60.0, m.contacts.copy())
    batched = lock_feet(skating)
    fl = FootLocker()
    one = [fl.frame(pos[i], skating.rotations[i], skating.contacts[i]) for i in range(m.n_frames)]
    assert not np.allclose(batched.positions, pos)                     # something was pinned
    assert np.allclose(batched.positions, np.stack([p for p, _ in one]), atol=1e-12)
    assert np.allclose(batched.rotations, np.stack([r for _, r in one]), atol=1e-12)


def _skating_trot(m_per_frame: float) -> DogMotion:
    """The real MANN trot (with its contacts) dragged forward this much extra per frame."""
    m = load_dataset(FIXTURES / "dog", progress=False).motion("D1_009_KAN01_001_excerpt")
    pos = m.positions.copy()
    pos[..., 0] += m_per_frame * np.arange(m.n_frames)[:, None]
    return DogMotion(pos, m.rotations.copy(), 60.0, m.contacts.copy())


def test_a_released_pin_fades_instead_of_popping(fixture_cache):
    """A skating body pulls a pinned paw beyond MAX_PULL_M: the pin lets go and fades out.
    Regression: the paw jumped back to the body in one frame and was pinned again at once
    (0.195 m in a frame on this clip, 1143 m/s^2 on a generated walk backwards)."""
    skating = _skating_trot(0.008)                                  # skate 0.48 m/s
    pos = skating.positions
    locked = lock_feet(skating)

    def step(x):
        return np.linalg.norm(np.diff(x.positions[:, list(DOG.paws)], axis=0), axis=-1).max()
    assert not np.allclose(locked.positions, pos)
    assert step(locked) <= step(skating) + 1e-6          # never faster than the paw itself


def test_a_released_paw_catches_up_through_the_air(fixture_cache, monkeypatch):
    """A pinned paw held back while the body moved on catches up when it is released: over the
    floor that is skating at a speed no planted paw has, so it goes through the air, at most
    SWING_LIFT_M up, and the paws slide less for it."""
    import t2f.footlock as F
    from t2f.ground import PAW_STANCE_M
    skating = _skating_trot(0.004)                                  # skate 0.24 m/s
    lifted = lock_feet(skating)
    monkeypatch.setattr(F, "SWING_LIFT_M", 0.0)
    skimming = lock_feet(skating)
    up = lifted.positions[:, list(DOG.paws), 2] - skimming.positions[:, list(DOG.paws), 2]
    assert up.max() > 0.01 and up.min() > -1e-9                  # some paws lifted, none lowered
    assert (lifted.positions[:, list(DOG.paws), 2] - PAW_STANCE_M).max() <= \
        max((skimming.positions[:, list(DOG.paws), 2] - PAW_STANCE_M).max(), F.SWING_LIFT_M) + 1e-6
    assert foot_sliding(lifted) < 0.95 * foot_sliding(skimming)
    bl = np.linalg.norm(lifted.positions[:, 1:] - lifted.positions[:, DOG.parents[1:]], axis=-1)
    assert np.allclose(bl, DOG.bone_lengths()[1:], atol=1e-6)     # by IK: the bones keep their length



def test_pinned_paws_never_leave_the_dog_hanging(fixture_cache):
    """A body that runs away from its planted paws (0.6 m/s extra, every paw predicted in
    contact throughout): the pins hold each paw back until the leg is stretched, which lifts
    the lowest paw off the floor (6 cm here).  The post-processing grounds the dog again after
    pinning, so it stands on the floor as much as the real dog did."""
    from t2f.transfer.stream import postprocess
    ds = load_dataset(FIXTURES / "dog", progress=False)
    m = ds.motion("D1_009_KAN01_001_excerpt").slice(0, 60)
    pos = m.positions.copy()
    pos[..., 0] += 0.01 * np.arange(m.n_frames)[:, None]
    runaway = DogMotion(pos, m.rotations.copy(), 60.0, np.ones_like(m.contacts))
    low = lock_feet(runaway).positions[:, list(DOG.paws), 2].min(axis=1)
    real = m.positions[:, list(DOG.paws), 2].min(axis=1)
    assert low.max() > real.max() + 0.01                 # pinning alone lifts the dog
    out = postprocess(runaway, smooth=False, footlock=True)
    low = out.positions[:, list(DOG.paws), 2].min(axis=1)
    assert low.max() <= max(real.max(), 0.03) + 1e-6


def test_free_swinging_paws_clear_the_floor_as_mann_paws_do(fixture_cache):
    """A paw that is not planted and moves fast is kept at least as high above its stance as
    nine in ten MANN paws at that speed: SWING_CLEARANCE_M, derived here again from all the
    MANN clips.  On a real trot lowered 1.5 cm into skimming (no contacts predicted) every fast
    paw comes up to it (within the IK's few mm), a slow one is left where it is, and the paws
    slide less."""
    from conftest import shared_path
    from t2f.dogmotion import load_dog_bvh
    from t2f.footlock import SWING_CLEARANCE_M
    from t2f.ground import PAW_STANCE_M
    h, v = [], []
    for f in sorted(shared_path("data", "mann").glob("*.bvh")):
        paws = load_dog_bvh(f).positions[:, list(DOG.paws)]
        v.append((np.linalg.norm(np.diff(paws[..., :2], axis=0), axis=-1) * 60).ravel())
        h.append((paws[1:, :, 2] - PAW_STANCE_M).ravel())
    h, v = np.concatenate(h), np.concatenate(v)
    edges = [0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0]
    for (a, b), want in zip(zip(edges[:-1], edges[1:]), SWING_CLEARANCE_M[1, 1:]):
        sel = (v >= a) & (v < b)
        assert sel.sum() > 1000
        assert abs(np.percentile(h[sel], 10) - want) < 1e-3, (a, b)

    m = _skating_trot(0.0)
    pos = m.positions.copy()
    pos[..., 2] -= 0.015
    low = DogMotion(pos, m.rotations.copy(), 60.0, np.zeros_like(m.contacts))
    out = lock_feet(low)
    paws, before = out.positions[:, list(DOG.paws)], pos[:, list(DOG.paws)]
    speed = np.zeros(before.shape[:2])
    speed[1:] = np.linalg.norm(np.diff(before[..., :2], axis=0), axis=-1) * 60
    clear = PAW_STANCE_M + np.interp(speed, *SWING_CLEARANCE_M, left=0.0)
    fast = speed > 1.0
    assert fast.mean() > 0.1
    short = (clear - paws[..., 2])[fast]                # by CCD IK: within a few mm
    assert np.percentile(short, 90) < 2e-3 and short.max() < 6e-3
    slow = (speed < 0.2) & (before[..., 2] > PAW_STANCE_M)
    assert slow.any() and np.abs(paws[slow] - before[slow]).max() < 1e-9
    assert foot_sliding(out) < 0.9 * foot_sliding(low)
