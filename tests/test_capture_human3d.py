"""Capture results -> canonical 3D human: geometry, the jump and sit signals, determinism."""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from capture.human3d import (FIT_POINTS, HJ, HUMAN_JOINTS, SURFACE_TO_JOINT_M, Human3DConfig, HumanTracker,
                             body_yaw, camera_to_world, fit_translation, head_yaw_pitch, standing_pitch,
                             to_canonical, track_human)
from capture.session import read_session
from capture.types import LM, CaptureResult

SESSIONS = Path(__file__).parent / "fixtures" / "sessions"


@pytest.fixture(scope="module")
def tennis() -> list[CaptureResult]:
    return read_session(SESSIONS / "tennis_jump.jsonl")[1]


@pytest.fixture(scope="module")
def fall_sit() -> list[CaptureResult]:
    return read_session(SESSIONS / "fall_sit_enter_sit.jsonl")[1]


def standing_result(results: list[CaptureResult]) -> CaptureResult:
    """The first tracked frame whose body is upright and straight-legged."""
    return next(r for r in results if r.pose.present and standing_pitch(r.pose.world_m) is not None)


def test_joint_table_matches_the_kit_skeleton() -> None:
    from t2f.skeleton import HUMAN_JOINTS as KIT_JOINTS    # capture/ may not import t2f; tests may
    assert HUMAN_JOINTS == KIT_JOINTS


def test_canonical_mapping() -> None:
    lm = np.random.default_rng(0).normal(size=(33, 3))
    j = to_canonical(lm)
    assert j.shape == (19, 3)
    np.testing.assert_allclose(j[HJ["pelvis"]], (lm[LM["left_hip"]] + lm[LM["right_hip"]]) / 2)
    np.testing.assert_allclose(j[HJ["neck"]], (lm[LM["left_shoulder"]] + lm[LM["right_shoulder"]]) / 2)
    np.testing.assert_allclose(j[HJ["head"]], (lm[LM["left_ear"]] + lm[LM["right_ear"]]) / 2)
    np.testing.assert_allclose(j[HJ["nose"]], lm[LM["nose"]])
    np.testing.assert_allclose(j[HJ["l_toe"]], lm[LM["left_foot_index"]])
    np.testing.assert_allclose(j[HJ["r_ankle"]], lm[LM["right_ankle"]])
    np.testing.assert_allclose(j[HJ["spine"]], (j[HJ["pelvis"]] + j[HJ["neck"]]) / 2)


def test_camera_to_world_rotation() -> None:
    for pitch in (0.0, 0.3, -0.2):
        a = camera_to_world(pitch)
        np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(a) == pytest.approx(1.0)
        up_in_camera = np.array([0.0, -math.cos(pitch), -math.sin(pitch)])   # seen by a camera looking down
        np.testing.assert_allclose(a @ up_in_camera, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(camera_to_world(0.0) @ [1, 0, 0], [1, 0, 0])  # image right stays right
    np.testing.assert_allclose(camera_to_world(0.0) @ [0, 0, 1], [0, 1, 0])  # optical axis -> +Y


def test_standing_pitch_follows_a_camera_tilt(tennis: list[CaptureResult]) -> None:
    w = standing_result(tennis).pose.world_m
    p0 = standing_pitch(w)
    assert 0.0 < math.degrees(p0) < 25.0                      # the court camera looks slightly down
    d = math.radians(15.0)                                     # tilt the camera 15 deg further down
    c, s = math.cos(d), math.sin(d)
    tilt = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])        # camera-frame view of the same body
    assert standing_pitch(w @ tilt.T) == pytest.approx(p0 + d, abs=1e-9)


def test_fit_translation_recovers_a_known_position(tennis: list[CaptureResult]) -> None:
    r = standing_result(tennis)
    k, w = r.intrinsics, r.pose.world_m[list(FIT_POINTS)]
    t_true = np.array([0.4, 0.3, 3.5])
    cam = w + t_true
    px = np.stack([k.fx * cam[:, 0] / cam[:, 2] + k.cx, k.fy * cam[:, 1] / cam[:, 2] + k.cy], axis=1)
    np.testing.assert_allclose(fit_translation(w, px, np.ones(len(w)), k), t_true, atol=1e-9)
    np.testing.assert_allclose(fit_translation(w, px, np.ones(len(w)), k, tz=3.5), t_true, atol=1e-9)


def test_person_stands_on_the_floor_upright(tennis: list[CaptureResult]) -> None:
    track = track_human(tennis)
    p = track.positions[track.present]                         # (T, 19, 3)
    assert track.present.mean() > 0.95
    feet = p[:, [HJ["l_ankle"], HJ["r_ankle"], HJ["l_toe"], HJ["r_toe"]], 2].min(axis=1)
    assert np.median(feet) == pytest.approx(0.0, abs=0.12)     # floor at z = 0
    assert np.all(p[:, HJ["head"], 2] > p[:, HJ["pelvis"], 2])
    assert 0.6 < np.median(track.root_height_m[track.present]) < 1.1
    head, _ = head_yaw_pitch(p)
    diff = np.angle(np.exp(1j * (head - body_yaw(p))))        # the head turns with the body
    assert np.median(np.abs(diff)) < math.radians(30)


def test_yaw_convention() -> None:
    p = np.zeros((19, 3))
    p[HJ["l_shoulder"]], p[HJ["r_shoulder"]] = [-0.2, 0, 1.4], [0.2, 0, 1.4]   # facing +Y: left is -X
    p[HJ["l_hip"]], p[HJ["r_hip"]] = [-0.1, 0, 0.9], [0.1, 0, 0.9]
    p[HJ["head"]], p[HJ["nose"]] = [0, 0, 1.6], [0, 0.1, 1.6]
    assert body_yaw(p) == pytest.approx(0.0) and head_yaw_pitch(p)[0] == pytest.approx(0.0)
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    q = p @ rz.T                                                 # the body turned 90 deg left (about +Z)
    assert body_yaw(q) == pytest.approx(math.pi / 2) and head_yaw_pitch(q)[0] == pytest.approx(math.pi / 2)
    p[HJ["nose"]] = [0, 0.1, 1.7]                                # looking up
    assert head_yaw_pitch(p)[1] == pytest.approx(math.atan2(0.1, 0.1))


def test_tennis_jump_raises_the_root(tennis: list[CaptureResult]) -> None:
    track = track_human(tennis)
    root, clear, t = track.root_height_m, track.clearance_m, track.t_s
    standing = np.nanmedian(root[(t > 2.5) & (t < 3.3)])       # before the toss
    jump = np.nanmax(root[(t > 4.0) & (t < 5.0)])              # the serve's jump
    assert jump - standing > 0.15
    assert np.nanmax(clear[(t > 4.0) & (t < 5.0)]) > 0.1       # the feet leave the floor
    assert np.nanmax(clear[(t > 2.5) & (t < 3.3)]) < 0.05      # and stand on it before


def test_sitting_drops_the_pelvis_and_the_empty_room_has_nobody(fall_sit: list[CaptureResult]) -> None:
    track = track_human(fall_sit)
    t, root = track.t_s, track.root_height_m
    assert not track.present[t < 22.0].any()                   # the empty room
    assert track.present[t > 31.0].mean() > 0.9
    assert np.all(np.isnan(track.positions[~track.present]))
    walking = np.nanmedian(root[(t > 24.0) & (t < 29.0)])
    sitting = np.nanmedian(root[t > 33.0])
    assert walking - sitting > 0.25 and sitting < 0.6


def test_legs_out_of_the_picture_do_not_crouch(fall_sit: list[CaptureResult]) -> None:
    """23.0-23.7 s: the man walks in close to the camera, his legs below the image; the
    network guesses crouched legs there (pelvis 0.40-0.57 m before the fix).  With no foot in
    view the tracker stands him on straight legs, later on the last legs it saw.  Streaming, as
    live: the camera pitch is not known yet on those first frames."""
    tracker = HumanTracker()
    frames = [tracker.update(r) for r in fall_sit]
    t = np.array([f.t_s for f in frames])
    present = np.array([f.present for f in frames])
    root = np.array([f.root_height_m for f in frames])
    entry = (t >= 22.9) & (t <= 23.7) & present
    assert entry.sum() >= 3
    walking = np.nanmedian(root[(t > 24.5) & (t < 29.0)])
    assert np.all(root[entry] > 0.85 * walking)
    # the legs keep their bone lengths
    p = np.stack([f.positions for f in frames])[entry]
    thigh = np.linalg.norm(p[:, HJ["l_knee"]] - p[:, HJ["l_hip"]], axis=-1)
    assert np.all((thigh > 0.25) & (thigh < 0.6))


def test_replay_is_deterministic(fall_sit: list[CaptureResult]) -> None:
    a, b = track_human(fall_sit), track_human(read_session(SESSIONS / "fall_sit_enter_sit.jsonl")[1])
    assert np.array_equal(a.positions, b.positions, equal_nan=True)
    assert np.array_equal(a.root_height_m, b.root_height_m, equal_nan=True)


def _project(world_m: np.ndarray, t: np.ndarray, k) -> np.ndarray:
    cam = world_m + t
    return np.stack([k.fx * cam[:, 0] / cam[:, 2] + k.cx, k.fy * cam[:, 1] / cam[:, 2] + k.cy, cam[:, 2]], axis=1)


def test_a_rise_in_the_image_becomes_a_root_rise(tennis: list[CaptureResult]) -> None:
    """60 frames at 30 fps of one standing body whose image shows it rising and falling by a
    parabola (peak 0.3 m) in frames 20-34, at constant distance: a jump seen by a level camera."""
    r = standing_result(tennis)
    k, idx = r.intrinsics, list(FIT_POINTS)
    t_rest = fit_translation(r.pose.world_m[idx], r.pose.landmarks_px[idx], r.pose.visibility[idx], k)
    peak_m = 0.3
    config = Human3DConfig(camera_pitch_deg=0.0)
    tracker = HumanTracker(config)
    frames = []
    for i in range(60):
        x = copy.deepcopy(r)
        x.index, x.t_s = i, i / 30.0
        u = (i - 20) / 14.0
        lift = peak_m * 4 * u * (1 - u) if 0 <= u <= 1 else 0.0
        x.pose.landmarks_px = _project(x.pose.world_m, t_rest - [0.0, lift, 0.0], k)   # camera y is down
        frames.append(tracker.update(x))
    root = np.array([f.root_height_m for f in frames])
    clear = np.array([f.clearance_m for f in frames])
    rest = np.median(root[:20])
    assert root.max() - rest == pytest.approx(peak_m - config.clearance_deadband_m, abs=0.01)
    assert np.all(clear[:21] == 0.0) and np.all(clear[35:] == 0.0)   # the floor held through the jump
    np.testing.assert_allclose(root[40:], rest, atol=1e-6)


def test_depth_sets_the_distance(tennis: list[CaptureResult]) -> None:
    r = copy.deepcopy(standing_result(tennis))
    d_true = 4.2
    r.depth_m = r.pose.world_m[:, 2] + d_true - SURFACE_TO_JOINT_M   # the skin, in front of the joints
    frame = HumanTracker(Human3DConfig(camera_pitch_deg=0.0)).update(r)
    hips = (r.pose.world_m[LM["left_hip"]] + r.pose.world_m[LM["right_hip"]]) / 2
    assert frame.positions[HJ["pelvis"], 1] == pytest.approx(d_true + hips[2], abs=1e-6)   # forward = distance


def test_resample_to_60_fps(tennis: list[CaptureResult]) -> None:
    track = track_human(tennis)
    r = track.resample(60.0)
    np.testing.assert_allclose(np.diff(r.t_s), 1 / 60, atol=1e-9)
    assert r.positions.shape[1:] == (19, 3)
    i = np.flatnonzero(track.present)[10]
    mid = (track.t_s[i] + track.t_s[i + 1]) / 2
    j = int(np.argmin(np.abs(r.t_s - mid)))
    a = (r.t_s[j] - track.t_s[i]) / (track.t_s[i + 1] - track.t_s[i])
    want = track.positions[i] + a * (track.positions[i + 1] - track.positions[i])
    np.testing.assert_allclose(r.positions[j], want, atol=1e-9)


def test_config_validation() -> None:
    with pytest.raises(ValueError, match="camera_pitch_deg"):
        Human3DConfig(camera_pitch_deg=95.0)
