"""Behaviours a real dog can do, with the shipped model and physics on (issue 17).

Each test retargets a real human clip of ../shared/data/human (the tuning set), or a public
one committed as a fixture, and looks at the whole dog: which paws are on the floor, how long
it is in the air, where its root is.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import FIXTURES, shared_path
from t2f.evaluation.floating import G_M_S2, airborne, floating
from t2f.skeleton import DOG

FRONT_L, FRONT_R, HIND_L, HIND_R = range(4)


@pytest.fixture(scope="module")
def gen():
    from t2f.generator import Generator
    return Generator()


def _retarget(gen, path, **kw):
    from t2f.human import load_human
    from t2f.transfer.retarget import retarget
    return retarget(gen, load_human(path), seed=0, **kw)


def _paws(res) -> np.ndarray:
    return res.dog.positions[:, list(DOG.paws), 2]


def _travel(dog, w: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The root's travel over ``w`` frames (0.5 s, as MANN's figures in t2f.transfer.reach) against
    the heading it ends with: velocity (N, 2) m/s, along and across the heading (N,) m/s."""
    from t2f.dogmotion import root_heading
    xy = dog.positions[:, DOG.root, :2]
    head = root_heading(dog.rotations[:, DOG.root])[w:]
    d = (xy[w:] - xy[:-w]) / (w / dog.fps)
    return (d, d[:, 0] * np.cos(head) + d[:, 1] * np.sin(head),
            np.abs(d[:, 1] * np.cos(head) - d[:, 0] * np.sin(head)))


def test_one_hand_up_lifts_that_paw_on_three_planted_ones(gen):
    res = _retarget(gen, shared_path("data", "human", "arm_raise_wave", "dataset-2_raise-up-right-hand_normal_001.bvh"))
    z = _paws(res)
    up = np.array([m.has("puppeteer") for m in res.stream.modes[:len(z)]])
    assert up.sum() > 30
    # the right hand is up: the right front paw lifts, more than the left, within a dog's reach
    assert z[up, FRONT_R].max() >= 0.10
    assert np.median(z[up, FRONT_R] - z[up, FRONT_L]) >= 0.05
    assert z[up, FRONT_R].max() <= 0.25
    # the other three carry the dog: hind paws on the floor, nothing hovers
    assert np.median(z[up][:, [HIND_L, HIND_R]]) <= 0.03
    assert floating(res.dog)["fraction"] <= 0.05 and airborne(res.dog)["ok"]


def test_the_left_hand_of_another_performer_lifts_the_left_paw_without_a_hop(gen):
    """A Bandai clip that is not in ../shared (the left hand raised, "active" style, 1.2 s): the
    left front paw lifts and the dog does not hop as it does (it did: 0.13 s with no paw down,
    the other front paw 6 cm up, until slow flights lower than a jump were put down)."""
    res = _retarget(gen, FIXTURES / "human" / "bandai_raise_left_hand_active.bvh")
    z = _paws(res)
    up = np.array([m.has("puppeteer") for m in res.stream.modes[:len(z)]])
    assert up.sum() > 30
    assert 0.10 <= z[up, FRONT_L].max() <= 0.25
    assert np.median(z[up, FRONT_L] - z[up, FRONT_R]) >= 0.05
    assert np.median(z[up][:, [HIND_L, HIND_R]]) <= 0.03 and z[up, FRONT_R].max() <= 0.04
    assert floating(res.dog)["fraction"] <= 0.05 and airborne(res.dog)["ok"]


def test_both_hands_up_make_the_dog_sit_and_beg(gen):
    res = _retarget(gen, shared_path("data", "human", "arm_raise_wave", "dataset-2_raise-up-both-hands_normal_001.bvh"))
    z, root = _paws(res), res.dog.positions[:, DOG.root, 2]
    beg = np.array([m.base == "beg" for m in res.stream.modes[:len(z)]])
    assert beg.sum() > 20
    late = np.flatnonzero(beg)[len(np.flatnonzero(beg)) // 2:]       # once it has sat down
    assert np.median(root[late]) <= 0.25                              # on its haunches, not rearing
    assert np.median(z[late][:, [FRONT_L, FRONT_R]]) >= 0.15          # both front paws up
    assert np.median(z[late][:, [HIND_L, HIND_R]]) <= 0.03            # weight over the hind paws
    assert airborne(res.dog)["ok"]


def test_a_jump_is_ballistic_and_lands_on_its_paws(gen):
    res = _retarget(gen, shared_path("data", "human", "jump", "002_04.bvh"))
    air = airborne(res.dog)
    assert air["ok"], air["stretches"]
    flight = max(air["stretches"], key=lambda r: r["seconds"])
    assert flight["rise_m"] >= 0.3
    # the root falls with gravity: fit z(t) = a t^2 + b t + c over the flight
    a0 = int(round(flight["start_s"] * 60))
    n = int(round(flight["seconds"] * 60))
    t = np.arange(n) / 60.0
    a = np.polyfit(t, res.dog.positions[a0:a0 + n, DOG.root, 2], 2)[0]
    assert -2 * a == pytest.approx(G_M_S2, rel=0.25)
    # take-off and landing on the paws: some paw on the floor just before and just after
    z = _paws(res)
    assert z[max(a0 - 12, 0):a0].min() <= 0.03 and z[a0 + n:a0 + n + 12].min() <= 0.03


def test_a_sprint_is_capped_at_the_fastest_dog_gait(gen):
    from t2f.transfer.reach import MAX_SPEED_M_S
    res = _retarget(gen, shared_path("data", "human", "run", "dataset-2_run_normal_001.bvh"))
    xy = res.dog.positions[:, DOG.root, :2]
    v = np.linalg.norm(np.diff(xy, axis=0), axis=-1) * 60
    v = np.convolve(v, np.ones(30) / 30, mode="valid")               # over 0.5 s, as MANN's figure
    assert v.max() <= MAX_SPEED_M_S * 1.1
    assert airborne(res.dog)["ok"]


def test_a_side_step_becomes_a_dog_walking_where_it_goes(gen):
    """The performer walks with the body turned 75 deg to the travel (a real walk, each frame's
    joints turned about the pelvis): the dog faces near its travel instead, crossing its
    heading no faster than MANN dogs mostly do, keeps to the path and does not slide more
    than on the walk itself."""
    from t2f.human import load_human
    from t2f.metrics import foot_sliding
    from t2f.skeleton import H
    from t2f.transfer.reach import MAX_SIDEWAYS_M_S
    from t2f.transfer.retarget import retarget
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    walk = retarget(gen, h, seed=0, gamma=1.0)
    p = h.positions.copy()
    c, s_ = np.cos(np.radians(75)), np.sin(np.radians(75))
    rz = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1]])
    pelvis = p[:, H["pelvis"]][:, None]
    h.positions = pelvis + (p - pelvis) @ rz.T
    side = retarget(gen, h, seed=0, gamma=1.0)
    m = side.dog
    d, along, lateral = _travel(m)
    moving = np.linalg.norm(d, axis=1) > 0.5
    lateral = lateral[moving]
    off = np.abs(np.arctan2(lateral, along[moving]))      # travel's angle off the heading
    assert moving.mean() > 0.8
    assert np.degrees(np.median(off)) < 30                # the performer's body is 75 deg off
    assert np.median(lateral) <= MAX_SIDEWAYS_M_S + 0.1
    assert side.metrics["path_error_m"] < 0.1
    assert foot_sliding(m) <= 1.3 * foot_sliding(walk.dog)


def test_a_fast_walk_backwards_is_backed_up_facing_the_performer(gen):
    """The tuning set's walk backwards played at twice its pace (0.94 m/s): the dog backs up
    at its cap, still facing where the performer faces, and does not crab from side to side
    after a target that lags metres behind it."""
    from t2f.human import load_human
    from t2f.transfer.reach import MAX_BACKWARD_M_S, MAX_SIDEWAYS_M_S
    from t2f.transfer.retarget import retarget
    h = load_human(shared_path("data", "human", "walk_backward", "dataset-1_walk-back_old_001.bvh"))
    h.positions = h.positions[::2].copy()
    res = retarget(gen, h, seed=0, gamma=1.0)
    _, along, lateral = _travel(res.dog)
    assert np.median(along) < -0.5 * MAX_BACKWARD_M_S             # it does back up
    assert np.percentile(-along, 95) <= MAX_BACKWARD_M_S + 0.15
    assert np.percentile(lateral, 95) <= MAX_SIDEWAYS_M_S + 0.1               # 0.6 when it crabbed
    assert res.metrics["heading_error_deg"] < 10


def test_the_head_pitch_stays_in_the_range_of_real_dogs(gen):
    """The human nods far up and down (the nose swung +-100 deg about the shoulder axis on a
    walk): the dog's head keeps within MANN's 1st-99th percentile (80 deg down, 69 deg up)."""
    from t2f.human import load_human
    from t2f.skeleton import H
    from t2f.transfer.retarget import retarget
    h = load_human(FIXTURES / "human" / "bandai_walk_excerpt.bvh")
    p = h.positions[:180].copy()
    pitch = np.radians(100.0) * np.sin(np.linspace(0, 2 * np.pi, len(p)))
    for i in range(len(p)):
        k = p[i, H["l_shoulder"]] - p[i, H["r_shoulder"]]
        k /= np.linalg.norm(k)
        v = p[i, H["nose"]] - p[i, H["head"]]
        c, s_ = np.cos(pitch[i]), np.sin(pitch[i])               # Rodrigues about the shoulder axis
        p[i, H["nose"]] = p[i, H["head"]] + v * c + np.cross(k, v) * s_ + k * (k @ v) * (1 - c)
    h.positions = p
    res = retarget(gen, h, seed=0)
    kid = next(k for k in range(len(DOG.parents)) if DOG.parents[k] == DOG.head)
    v = res.dog.positions[:, kid] - res.dog.positions[:, DOG.head]
    el = np.degrees(np.arctan2(v[:, 2], np.linalg.norm(v[:, :2], axis=1)))
    assert el.max() - el.min() > 30                  # the head does follow the nod
    assert el.min() >= -85 and el.max() <= 75


@pytest.mark.parametrize("mode,root_max_m", [("sit", 0.25), ("lie", 0.2)])
def test_a_forced_pose_is_taken_whatever_the_human_does(gen, mode, root_max_m):
    """--mode sit / lie on a walking clip: the dog sits (lies) in place, as the README says a
    forced preset does, instead of walking on with the mode's name on it."""
    res = _retarget(gen, FIXTURES / "human" / "bandai_walk_excerpt.bvh", mode=mode)
    root = res.dog.positions[:, DOG.root]
    late = root[len(root) // 2:]
    assert np.median(late[:, 2]) <= root_max_m
    assert np.linalg.norm(root[-1, :2] - root[0, :2]) < 0.5      # the human walked ~5 m
    assert floating(res.dog)["fraction"] <= 0.05
