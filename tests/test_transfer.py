"""Human -> dog transfer: features, presets, automatic modes, streaming = offline."""
import numpy as np
import pytest

from conftest import FIXTURES, shared_path
from t2f.human import load_human
from t2f.transfer.features import human_features
from t2f.transfer.modes import (AutoMode, AutoThresholds, auto_modes, mode_ranges, modes_for_clip,
                               parse_mode_spec)
from t2f.transfer.presets import JUMP, SIT, WALK, parse_preset


def test_presets_combine_and_validate():
    p = parse_preset("walk+puppeteer+look")
    assert p.gamma == 0.8 and p.puppeteer is not None and p.look
    assert parse_preset("puppeteer").gamma == 0.8          # a modifier rides on walking
    assert WALK.root_height.dog_height(0.7, 0.92) == pytest.approx(0.47)   # walking keeps it standing
    assert parse_preset("jump").gamma == 1.5 and parse_preset("jump").propagate_jump
    with pytest.raises(ValueError, match="mode must be one of walk, run, jump, sit, lie"):
        parse_preset("sitt")
    # Table 1 mapping: the human extreme maps to the dog extreme, walking to walking
    assert JUMP.root_height.dog_height(0.92 + 0.40, 0.92) == pytest.approx(1.24)
    assert JUMP.root_height.dog_height(0.92, 0.92) == pytest.approx(0.47)
    assert SIT.root_height.dog_height(0.46, 0.92) == pytest.approx(0.17)


def test_mode_spec_parsing():
    assert parse_mode_spec("auto") == (None, [])
    assert parse_mode_spec("walk+look") == ("walk+look", [])
    assert parse_mode_spec("0:5=walk,5:9=sit") == (None, [(0.0, 5.0, "walk"), (5.0, 9.0, "sit")])
    for bad in ("5:1=walk", "0-5=walk", "0:5=swim"):
        with pytest.raises(ValueError):
            parse_mode_spec(bad)


def test_features_from_bandai_walk():
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    f = human_features(h.positions)
    assert 0.85 < f.standing_pelvis_z < 0.95
    # walking straight: heading steady, along the direction of travel
    d = f.root_xy[-1] - f.root_xy[0]
    travel = np.arctan2(d[1], d[0])
    assert np.degrees(np.abs(np.angle(np.exp(1j * (np.median(f.heading) - travel))))) < 15
    assert np.degrees(np.ptp(f.heading)) < 30
    assert set(auto_modes(f)) == {"walk"}


def test_auto_mode_hysteresis():
    am = AutoMode()
    zs = [1.0] * 30 + [0.6] * 12 + [1.0] * 30 + [0.6] * 30 + [0.71, 0.74] * 30 + [0.85] * 60
    seq = [am.update(i, z, 0.0, -0.3, 0.5) for i, z in enumerate(zs)]
    # a 0.2 s crouch is not a sit; 0.4 s low is; flicker between 0.71 and 0.74 does not leave
    # it; 0.85 does
    assert set(seq[:72]) == {"walk"} and seq[72 + 23] == "sit" and set(seq[72 + 23:162]) == {"sit"}
    assert seq[-1] == "walk"
    rng = mode_ranges(seq)
    assert [r["mode"] for r in rng] == ["walk", "sit", "walk"]


def test_auto_mode_no_late_jump_after_standing_up():
    """Getting up from a seat, the tracker (sofa video, LiteRT, 5 fps) put both feet 0.14-0.23 m
    off the floor for 1.1 s with the pelvis 1.26 x standing; the seat block ran out in the
    middle and the dog leapt.  A jump is recognised within 0.6 s of take-off or not at all;
    a real take-off right after the block is still a jump."""
    fps = 60

    def run(feet_up_from: int) -> list[str]:
        am = AutoMode(fps=fps)
        out = []
        for i in range(int(8 * fps)):
            t = i / fps
            seated = t < 2.0
            up = feet_up_from / fps <= t < feet_up_from / fps + 1.1
            out.append(am.update(i, 0.55 if seated else (1.26 if up else 1.0), 0.18 if up else 0.0, -0.3, 0.1))
        return out
    late = run(int(3.2 * fps))      # "airborne" from 1.2 s after standing, block ends at 4.0 s
    assert not any(m.startswith("jump") for m in late)
    real = run(int(4.5 * fps))      # a take-off after the block
    assert any(m.startswith("jump") for m in real)


def test_auto_mode_jumps_only_when_the_feet_leave_and_flight_is_ballistic():
    """A jump needs both feet off the floor: the pelvis rising alone is standing tall (coming
    up out of a lunge read 1.08-1.10 x standing with the feet down, and the dog leapt).  And a
    jump is ballistic: "airborne" for many times the flight its height allows (a turn on the
    spot seen from the side: both feet 0.05-0.14 m up for 1.3 s) ends the jump early, while a
    real hop lands and holds as before."""
    fps = 60

    def run(rel, feet) -> list[str]:
        am = AutoMode(fps=fps)
        return [am.update(i, rel(i / fps), feet(i / fps), -0.4, 0.1) for i in range(int(5 * fps))]

    def bump(t, a, b, top):                     # a smooth rise and fall between a and b seconds
        return top * np.sin(np.pi * (t - a) / (b - a)) if a <= t < b else 0.0

    tall = run(lambda t: 1.0 + bump(t, 1.0, 2.0, 0.12), lambda t: 0.0)
    assert not any(m.startswith("jump") for m in tall)
    hop = run(lambda t: 1.0 + bump(t, 1.0, 1.45, 0.2), lambda t: bump(t, 1.0, 1.45, 0.3))
    jump = [i for i, m in enumerate(hop) if m.startswith("jump")]
    assert jump and jump[0] / fps < 1.2 and jump[-1] / fps > 2.3        # lands, then holds 1 s
    drift = run(lambda t: 1.0 + bump(t, 1.0, 2.4, 0.13), lambda t: bump(t, 1.0, 2.4, 0.14))
    jump = [i for i, m in enumerate(drift) if m.startswith("jump")]
    flight = 2 * np.sqrt(2 * 0.14 / 9.81)
    assert jump and (jump[-1] - jump[0]) / fps < AutoThresholds().jump_ballistic_x * flight
    assert all(not m.startswith("jump") for m in drift[jump[-1] + 1:])  # no second take-off


def test_auto_modes_on_real_clips():
    root = shared_path("data", "human")
    f = human_features(load_human(root / "sit_chair" / "samp_chair_mo_full.npz").positions)
    modes = auto_modes(f)
    sit_s = sum(m.startswith("sit") for m in modes) / 60
    assert 10 < sit_s < 25          # seated ~16 s
    f = human_features(load_human(root / "jump" / "131_03.bvh").positions)
    assert any(m.startswith("jump") for m in auto_modes(f))
    f = human_features(load_human(root / "arm_raise_wave" / "dataset-2_raise-up-both-hands_normal_001.bvh").positions)
    assert any("puppeteer" in m for m in auto_modes(f))
    f = human_features(load_human(root / "run" / "dataset-2_run_normal_001.bvh").positions)
    assert any(m.startswith("run") for m in modes_for_clip(f))


def test_stream_matches_offline_and_resamples(tiny_ckpts):
    from t2f.generator import Generator
    from t2f.transfer.retarget import retarget
    from t2f.transfer.stream import TransferStream
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=3)
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    h.positions = h.positions[:150]
    off = retarget(gen, h, seed=1)
    st = TransferStream(gen, seed=1)
    got = []
    for i in range(h.n_frames):
        got += st.push(h.positions[i], i / 60.0)
    got += st.flush()
    on = st.motion()
    assert on.n_frames == off.dog.n_frames == 150
    assert np.array_equal(on.positions, off.dog.positions)
    assert sum(w.n_frames for w in got) >= 148
    # 30 fps input (every other frame) gives the same length at 60 fps
    st30 = TransferStream(gen, seed=1)
    for i in range(0, h.n_frames, 2):
        st30.push(h.positions[i], i / 60.0)
    st30.flush()
    assert abs(st30.motion().n_frames - 149) <= 1 and np.isfinite(st30.motion().positions).all()


def test_stream_with_nobody_in_view_stays_put(tiny_ckpts):
    from t2f.generator import Generator
    from t2f.transfer.stream import TransferStream
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=3)
    st = TransferStream(gen, seed=0)
    for i in range(70):
        st.push(None, i / 30.0)          # 30 fps camera, empty room
    st.flush()
    m = st.motion()
    assert m.n_frames >= 138 and np.isfinite(m.positions).all()
    assert set(st.modes) == {"idle"}
    # then somebody walks in: the stream picks them up (regression: idle frames broke the path)
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    for i in range(0, 120, 2):
        st.push(h.positions[i], 70 / 30.0 + i / 60.0)
    st.flush()
    assert "walk" in st.modes and np.isfinite(st.motion().positions).all()


def test_shipped_model_turns_a_short_hop_into_a_dog_jump():
    """CMU 131_03 (committed excerpt, 5.0-8.5 s): the performer turns on the spot, then hops
    0.14 m for about 0.3 s.  With the shipped checkpoints the dog stays on its feet through the
    turn and then jumps >= 0.3 m above walking height (the issue's jump check), starting no
    later than the human's take-off."""
    from t2f.generator import Generator
    from t2f.skeleton import DOG
    from t2f.transfer.retarget import retarget
    h = load_human(FIXTURES / "human" / "cmu_131_03_hop_excerpt.bvh")
    res = retarget(Generator.from_dir(), h, seed=0)
    m, modes = res.metrics, res.stream.modes
    assert m["root_height_max_m"] - m["root_height_walk_m"] >= 0.3
    z = res.dog.positions[:, DOG.root, 2]
    first_jump = next(i for i, md in enumerate(modes) if md.startswith("jump"))
    assert z[:first_jump].min() > 0.3                  # no lying down during the turn
    f = human_features(h.positions)
    rises = np.flatnonzero(f.pelvis_z > 1.05 * f.standing_pelvis_z)
    assert first_jump <= rises[0]                      # back-dated to the take-off


def test_stream_features_over_a_bounded_history(tiny_ckpts, monkeypatch):
    """A long live session computes each window's features over the last HISTORY_S only; the
    path (pelvis displacements) does not depend on it, the calibration may."""
    from t2f.generator import Generator
    from t2f.transfer import stream
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=2)
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    runs = {}
    for hist in (120.0, 1.0):
        monkeypatch.setattr(stream, "HISTORY_S", hist)
        st = stream.TransferStream(gen, seed=0)
        for i in range(h.n_frames):
            st.push(h.positions[i], i / 60.0)
        st.flush()
        runs[hist] = st
    long, short = runs[120.0], runs[1.0]
    assert short._o > 0 and long._o == 0                 # the short history did slide
    assert np.allclose(np.array(short.path), np.array(long.path))
    assert short.modes == long.modes == ["walk"] * len(long.modes)
    assert np.isfinite(short.motion().positions).all()


def test_shipped_model_standing_still_for_a_minute_then_off_the_ground():
    """The issue's robustness bar with the shipped checkpoints: a human standing still for a
    minute, then 5 s a metre above the floor (on something), then back: no NaN, no drift, the
    root stays in a dog's range.  And a rollout may start from the sitting pose.  On the
    commands' default runtime (ONNX Runtime where installed, as here; torch otherwise)."""
    from t2f.generator import Generator
    from t2f.human import HumanMotion
    from t2f.runtime import resolve_runtime
    from t2f.skeleton import DOG
    from t2f.transfer.retarget import retarget
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    still = np.repeat(h.positions[:1], 3600, axis=0)
    up = still[:300] + np.array([0.0, 0.0, 1.0])
    human = HumanMotion(np.concatenate([still, up, still[:300]]))
    gen = Generator.from_dir(runtime=resolve_runtime(None)[0])
    res = retarget(gen, human, seed=0)
    m = res.dog
    root = m.positions[:, DOG.root]
    assert m.n_frames == human.n_frames and np.isfinite(m.positions).all()
    assert np.linalg.norm(root[:, :2] - root[0, :2], axis=-1).max() < 0.5       # no drift (measured 0.03 m)
    assert 0.3 < np.median(root[:3600, 2]) < 0.55 and root[:, 2].max() < 1.5     # measured: 0.46, 1.23
    sit = retarget(gen, HumanMotion(still[:120]), seed=0, start="sit")
    assert sit.dog.positions[0, DOG.root, 2] < 0.25 and np.isfinite(sit.dog.positions).all()


def test_puppeteer_reads_hands_above_the_performers_own_feet():
    """A raised hand on a 0.75 m deck asks for the same paw height as on the floor (001_08:
    world hand heights stood the dog on its hind legs for 11 s)."""
    from t2f.skeleton import H
    from t2f.transfer import targets
    from t2f.transfer.heights import inpaint_targets
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    pos = h.positions[:64].copy()
    pos[:, H["r_wrist"], 2] = pos[:, H["r_shoulder"], 2] + 0.3          # right hand up
    presets = [parse_preset("walk+puppeteer")] * 32
    got = []
    for lift in (0.0, 0.75):
        f = human_features(pos + np.array([0.0, 0.0, lift]))
        out = [t for t in inpaint_targets(f, presets, 16, 0.47, lambda i: False) if isinstance(t, targets.PawHeight)]
        assert len(out) == 1 and out[0].active[2:, 1].all()              # the right paw is driven
        got.append(out[0].z)
    assert np.allclose(got[0], got[1])
    from t2f.transfer.presets import STAND_PAW_MAX_M
    assert got[0][-1, 1] == STAND_PAW_MAX_M            # lifted as far as a standing dog does


def test_the_dog_goes_idle_when_the_person_leaves(tiny_ckpts):
    """A detection dropout of a few frames keeps the mode; nobody in view for longer is idle,
    not the last puppeteer / jump mode held for seconds."""
    from t2f.generator import Generator
    from t2f.skeleton import H
    from t2f.transfer.stream import ABSENT_IDLE_S, TransferStream
    gen = Generator(tiny_ckpts / "trajectory.pt", tiny_ckpts / "fullbody.pt", steps=3)
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    pos = h.positions[:90].copy()
    pos[:, H["r_wrist"], 2] = pos[:, H["r_shoulder"], 2] + 0.3          # puppeteering
    st = TransferStream(gen, seed=0)
    for i in range(90):
        st.push(pos[i], i / 60.0)
    for i in range(3):                                                   # a 3-frame dropout
        st.push(None, (90 + i) / 60.0)
    st.push(pos[-1], 93 / 60.0)
    for i in range(60):                                                  # then gone for 1 s
        st.push(None, (94 + i) / 60.0)
    st.flush()
    assert all(m.has("puppeteer") for m in st.modes[80:94])
    gone = 94 + int(ABSENT_IDLE_S * 60)
    assert set(st.modes[gone:154]) == {"idle"}
