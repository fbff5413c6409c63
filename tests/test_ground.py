"""Whole-dog floor contact (t2f.ground) and the reach caps (t2f.transfer.reach), on real MANN
motion: a real dog is left alone, a hovering one is put down, a flight becomes a throw."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import FIXTURES
from t2f.dogmotion import DogMotion, load_dog_bvh
from t2f.evaluation.floating import airborne, floating
from t2f.ground import FLIGHT_M, G_M_S2, LAND_M, PAW_STANCE_M, SINK_M, centre_of_mass, clearance, flights, ground
from t2f.skeleton import DOG
from t2f.transfer.reach import MAX_BACKWARD_M_S, MAX_SIDEWAYS_M_S, MAX_SPEED_M_S, capped_target, travel_heading


@pytest.fixture(scope="module")
def real():
    m = load_dog_bvh(FIXTURES / "dog" / "D1_005_KAN01_001_excerpt.bvh")
    assert floating(m)["fraction"] <= 0.033          # a real dog on flat ground
    return m


def _lifted(m: DogMotion, lift: np.ndarray) -> DogMotion:
    pos = m.positions.copy()
    pos[..., 2] += lift[:, None]
    return DogMotion(pos, m.rotations.copy(), m.fps, None)


def test_a_real_dog_is_left_alone(real):
    out = ground(real)
    # MANN's own short flights are already close to ballistic: nothing moves by more than 2 cm
    assert np.abs(out.positions - real.positions).max() < 0.02
    np.testing.assert_array_equal(out.rotations, real.rotations)


def test_a_hovering_dog_is_put_down(real):
    n = real.n_frames
    lift = np.zeros(n)
    lift[60:180] = 0.12                                   # 2 s with every paw 12 cm up
    hover = _lifted(real, lift)
    assert floating(hover)["longest_s"] >= 1.9
    [f] = [f for f in flights(hover.positions, hover.fps) if f.stop - f.start > 30]
    assert not f.ballistic                                # 2 s up with no rise: not a throw
    out = ground(hover)
    low = clearance(out.positions[60:180])
    assert low.max() <= LAND_M + 1e-6 and low.min() >= -1e-9
    assert floating(out)["fraction"] <= 0.05
    # the pose is the network's: every joint moved by the same vertical shift
    d = out.positions - hover.positions
    np.testing.assert_allclose(d[..., :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(d[..., 2], d[:, :1, 2].repeat(d.shape[1], axis=1), atol=1e-12)


def test_a_flight_becomes_a_throw_at_g(real):
    """A 0.45 s hop whose rise is a triangle (the body keeps climbing in the air, as the
    generator's jumps did) becomes a parabola of the centre of mass at 9.81 m/s^2."""
    n, fps = real.n_frames, real.fps
    a, b = 90, 117
    lift = np.zeros(n)
    k = np.arange(a - 4, b + 4)
    lift[k] = 0.40 * (1 - np.abs((k - (a + b) / 2) / ((b - a) / 2 + 4)))
    hop = _lifted(real, lift)
    fl = [f for f in flights(hop.positions, fps) if f.stop - f.start > 10]
    assert len(fl) == 1 and fl[0].ballistic
    out = ground(hop)
    f = fl[0]
    z = centre_of_mass(out.positions)[f.start:f.stop, 2]
    acc = np.diff(z, 2) * fps ** 2
    np.testing.assert_allclose(acc, -G_M_S2, atol=1e-6)
    assert airborne(out)["ok"]
    # outside the flight the dog is where it was
    np.testing.assert_allclose(out.positions[: f.start - 1], hop.positions[: f.start - 1], atol=0.01)
    # nothing ends up below the floor
    assert clearance(out.positions).min() >= -SINK_M - 1e-9
    assert FLIGHT_M > LAND_M


def test_stance_heights_are_the_simulators_floor():
    """t2f cannot read sim's files (layering); the figure is copied, and must stay equal."""
    import json
    from pathlib import Path
    ref = json.loads((Path(__file__).parents[1] / "sim" / "mann_reference.json").read_text())
    np.testing.assert_allclose(PAW_STANCE_M, ref["mann_paw_stance_m"])


def test_reach_caps_speed_and_backing_up():
    cur, heading, t = np.zeros(2), 0.0, 0.5
    # far ahead: pulled in to the fastest gait
    got = capped_target(cur, np.array([5.0, 0.0]), heading, t)
    assert np.linalg.norm(got) == pytest.approx(MAX_SPEED_M_S * t)
    # behind the dog at human walking speed: a dog backs up slowly
    got = capped_target(cur, np.array([-0.6, 0.2]), heading, t)
    assert got[0] == pytest.approx(-MAX_BACKWARD_M_S * t) and got[1] == pytest.approx(0.2)
    # sideways and within reach: unchanged
    np.testing.assert_allclose(capped_target(cur, np.array([0.1, 0.4]), heading, t), [0.1, 0.4])
    # backing up, the target metres behind and off to a side: crossed at the sideways cap only
    got = capped_target(cur, np.array([-3.0, 0.8]), heading, t)
    np.testing.assert_allclose(got, [-MAX_BACKWARD_M_S * t, MAX_SIDEWAYS_M_S * t])
    # going forwards that is a turn, not a cap (travel_heading)
    np.testing.assert_allclose(capped_target(cur, np.array([0.2, 0.5]), heading, t), [0.2, 0.5])
    # the cap follows the heading: facing -x, "behind" is +x
    got = capped_target(cur, np.array([0.6, 0.0]), np.pi, t)
    assert got[0] == pytest.approx(MAX_BACKWARD_M_S * t)


def test_a_dog_crossing_its_facing_fast_turns_towards_its_travel():
    from t2f.transfer.reach import BACKING_FROM_RAD
    cur, t = np.zeros(2), 0.5

    def crossing(tgt, heading):           # the lateral speed of going to tgt, facing heading
        d = np.asarray(tgt) / t
        return abs(d[1] * np.cos(heading) - d[0] * np.sin(heading))

    def towards(deg, speed=1.0):
        a = np.radians(deg)
        return np.array([np.cos(a), np.sin(a)]) * speed * t
    # along the heading, slow sideways, or backing up (slowly, or lagging far behind a
    # performer walking backwards): the heading asked for stays
    for tgt, h in (([0.6, 0.0], 0.0), ([0.05, 0.15], 0.0), ([-0.15, 0.05], 0.0), ([0.0, -0.6], -np.pi / 2),
                   (towards(170, 2.0), 0.0), (towards(-150, 2.0), 0.0)):
        assert travel_heading(cur, np.array(tgt), h, t) == h
    # a side-step at 1 m/s, ahead of square: turned towards the travel, crossing at the cap
    for deg in (90, 60, -90, -45):
        h = travel_heading(cur, towards(deg), 0.0, t)
        assert np.sign(h) == np.sign(deg) and abs(h) < abs(np.radians(deg))
        assert crossing(towards(deg), h) == pytest.approx(MAX_SIDEWAYS_M_S)
    # the least turn that does it: at 1 m/s straight sideways, 90 deg - asin(0.4 / 1)
    assert travel_heading(cur, towards(90), 0.0, t) == pytest.approx(np.pi / 2 - np.arcsin(MAX_SIDEWAYS_M_S))
    # and no jump as the travel swings round from ahead to behind
    sweep = [travel_heading(cur, towards(deg), 0.0, t) for deg in np.arange(0.0, 180.5, 0.5)]
    assert np.abs(np.diff(sweep)).max() < np.radians(3) and sweep[-1] == 0.0
    assert BACKING_FROM_RAD > np.pi / 2
    # the data's figure, derived again: MANN dogs cross the heading they end 0.5 s with faster
    # than the cap in about 5 % of their time (and back up faster than theirs in under 1 %)
    from conftest import shared_path
    from t2f.data.mann import load_dataset
    from t2f.dogmotion import root_heading
    from t2f.rotations import sixd_to_matrix
    shared_path("data", "mann")
    ds, w, lat, back = load_dataset(progress=False), 30, [], []
    for c in range(len(ds.clip_names)):
        sl = ds.clip(ds.clip_names[c])
        p = ds.positions[sl, 0, :2].astype(float)
        h = root_heading(sixd_to_matrix(ds.rot6d[sl, 0].astype(float)))[w:]
        d = (p[w:] - p[:-w]) / (w / 60)
        lat.append(np.abs(d[:, 1] * np.cos(h) - d[:, 0] * np.sin(h)))
        back.append(-(d[:, 0] * np.cos(h) + d[:, 1] * np.sin(h)))
    assert 0.04 < np.mean(np.concatenate(lat) > MAX_SIDEWAYS_M_S) < 0.065
    assert np.mean(np.concatenate(back) > MAX_BACKWARD_M_S) < 0.01


def test_a_slow_low_hop_is_put_down_and_a_gait_s_suspension_is_thrown(real):
    """No paw down for 0.13 s with a 3 cm rise: a throw while trotting at 2 m/s, a hover at
    the real clip's pace (the dog that lifted a paw and hopped, t2f.ground.SUSPENSION_MIN_M_S)."""
    from t2f.ground import SUSPENSION_MIN_M_S
    n, fps = real.n_frames, real.fps
    a, b = 90, 98
    lift = np.zeros(n)
    k = np.arange(a - 3, b + 3)
    lift[k] = 0.06 * np.sin(np.pi * (k - (a - 3)) / (b - a + 5))
    hop = _lifted(real, lift)
    root = hop.positions[:, DOG.root, :2]
    assert np.linalg.norm(root[b] - root[a - 1]) * fps / (b - a + 1) < SUSPENSION_MIN_M_S
    [f] = [f for f in flights(hop.positions, fps) if f.start <= a + 3 < f.stop]
    assert 0.02 < f.rise_m < 0.1 and not f.ballistic
    out = ground(hop)
    assert floating(out.slice(a - 10, b + 10))["fraction"] == 0.0
    # the same hop carried along at 2 m/s: a trot's suspension, thrown at g
    pos = hop.positions.copy()
    pos[..., 0] += (2.0 * np.arange(n) / fps)[:, None]
    fast = DogMotion(pos, hop.rotations.copy(), fps, None)
    [f] = [f for f in flights(fast.positions, fps) if f.start <= a + 3 < f.stop]
    assert f.ballistic
    z = centre_of_mass(ground(fast).positions)[f.start:f.stop, 2]
    np.testing.assert_allclose(np.diff(z, 2) * fps ** 2, -G_M_S2, atol=1e-6)
