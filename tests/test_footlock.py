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
    # no contacts -> unchanged
    free = DogMotion(pos, m.rotations, 60.0, np.zeros_like(m.contacts))
    assert np.array_equal(lock_feet(free).positions, pos)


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
