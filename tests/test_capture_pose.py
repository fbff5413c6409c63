"""Pose estimation with the real BlazePose GHUM 3D model through cv2.dnn, on committed crops
and on the shared clips; ROI geometry, the presence gate and the One-Euro filter."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from capture.pose.blazepose import BlazePoseConfig, BlazePoseEstimator, next_roi
from capture.pose.detector_hog import HogDetector
from capture.pose.filters import OneEuroFilter
from capture.pose.gating import GateConfig, PresenceGate, plausible_pose
from capture.pose.landmark_model import LANDMARK_SHA256, LandmarkModel, ModelFileError, file_sha256
from capture.pose.roi import crop, crop_points_to_image, crop_to_image_affine, letterbox_roi, rotate_world
from capture.sources import VideoFileSource
from capture.types import LM, Roi

FIXTURES = Path(__file__).parent / "fixtures" / "capture"
SHARED = Path(__file__).parents[1].parent / "shared"
VIDEOS = SHARED / "data" / "video"


def image(name: str) -> np.ndarray:
    return cv2.imread(str(FIXTURES / name))


def needs_video(name: str) -> Path:
    p = VIDEOS / name
    if not p.is_file():
        pytest.skip(f"shared video {p} not available")
    return p


@pytest.fixture(scope="module")
def model() -> LandmarkModel:
    return LandmarkModel()


def _mid(p: np.ndarray, a: str, b: str) -> np.ndarray:
    return (p[LM[a]] + p[LM[b]]) / 2


# -- the landmark network -----------------------------------------------------------------------
def test_model_files_ship_with_licence() -> None:
    models = Path(__file__).parents[1] / "capture" / "models"
    assert file_sha256(models / "pose_landmark_full.tflite") == LANDMARK_SHA256
    assert "Apache License" in (models / "LICENSE").read_text()
    assert "mediapipe==0.10.14" in (models / "README.md").read_text()


def test_landmark_model_on_a_standing_person(model: LandmarkModel) -> None:
    img = image("tennis_standing.jpg")                      # 308 x 482, facing the camera
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    out = model.run(rgb, letterbox_roi(img.shape[1], img.shape[0]))
    out = model.run(rgb, next_roi(out, 1.25, (1.3, 2.2)))   # refine once, as the tracker does
    assert out.presence > 0.9
    p, w = out.points_px, out.world_m
    # anatomy in the image (y down): nose above hips above ankles, all inside the picture
    assert p[LM["nose"], 1] < _mid(p, "left_hip", "right_hip")[1] < _mid(p, "left_ankle", "right_ankle")[1]
    body = p[:33, :2]
    assert np.all((body[:, 0] > -5) & (body[:, 0] < img.shape[1] + 5) & (body[:, 1] > -5) & (body[:, 1] < img.shape[0] + 5))
    # he faces the camera: his left shoulder is on the image's right, and in world x (right) too
    assert p[LM["left_shoulder"], 0] > p[LM["right_shoulder"], 0]
    assert w[LM["left_shoulder"], 0] > w[LM["right_shoulder"], 0]
    # world landmarks: metres, origin at the hip midpoint, y down, an adult body
    np.testing.assert_allclose(_mid(w, "left_hip", "right_hip"), 0.0, atol=0.02)
    assert w[LM["nose"], 1] < -0.4 and w[LM["left_ankle"], 1] > 0.6
    assert plausible_pose(w, p, out.roi.size)
    assert out.visibility[LM["nose"]] > 0.9


def test_estimator_feeds_the_network_rgb(model: LandmarkModel) -> None:
    """Frames arrive BGR (OpenCV); the network is trained on RGB (BGR roughly doubles its error)."""
    img = image("dance_hands_up.jpg")
    est = BlazePoseEstimator(BlazePoseConfig(smooth=False), model=model)
    first = est.estimate(img, 0.0)
    roi = next_roi(model.run(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), first.roi), est.config.roi_scale,
                   est.config.roi_bbox_range)
    second = est.estimate(img, 1 / 24)
    assert second.roi == roi
    want = model.run(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), roi)
    np.testing.assert_allclose(second.landmarks_px, want.points_px[:33])
    wrong = model.run(img, roi)
    assert np.median(np.linalg.norm(wrong.points_px[:33, :2] - want.points_px[:33, :2], axis=1)) > 0.5


def test_hands_up_fixture_has_wrists_above_shoulders(model: LandmarkModel) -> None:
    est = BlazePoseEstimator(model=model)
    img = image("dance_hands_up.jpg")
    for i in range(4):
        r = est.estimate(img, i / 24)
    assert r.present
    w = r.world_m                                            # camera-aligned, y down
    assert w[LM["left_wrist"], 1] < w[LM["left_shoulder"], 1]
    assert w[LM["right_wrist"], 1] < w[LM["right_shoulder"], 1]


def test_litert_runtime_matches_cv2(model: LandmarkModel) -> None:
    pytest.importorskip("ai_edge_litert")
    img = cv2.cvtColor(image("tennis_standing.jpg"), cv2.COLOR_BGR2RGB)
    roi = Roi(146.0, 257.0, 458.0, -0.09)
    a, b = model.run(img, roi), LandmarkModel(runtime="litert").run(img, roi)
    np.testing.assert_allclose(a.points_px, b.points_px, atol=0.02)
    np.testing.assert_allclose(a.world_m, b.world_m, atol=1e-3)
    with pytest.raises(ValueError, match="runtime must be one of cv2, litert"):
        LandmarkModel(runtime="tpu")


def test_litert_takes_one_thread_by_default_and_any_count_agrees() -> None:
    """One thread per role: live, the second core is generation's (a 2-thread pose pool fought
    it).  Another count is a choice of speed only, not of output."""
    pytest.importorskip("ai_edge_litert")
    img = cv2.cvtColor(image("tennis_standing.jpg"), cv2.COLOR_BGR2RGB)
    roi = Roi(146.0, 257.0, 458.0, -0.09)
    one = LandmarkModel(runtime="litert")
    assert one.threads == 1 and BlazePoseConfig().threads == 1
    a, b = one.run(img, roi), LandmarkModel(runtime="litert", threads=2).run(img, roi)
    np.testing.assert_allclose(a.points_px, b.points_px, atol=1e-3)
    np.testing.assert_allclose(a.world_m, b.world_m, atol=1e-4)
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="threads must be an integer >= 1"):
            LandmarkModel(runtime="litert", threads=bad)
        with pytest.raises(ValueError, match="threads must be an integer >= 1"):
            BlazePoseConfig(threads=bad)


def test_missing_model_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="not found"):
        LandmarkModel(tmp_path / "none.tflite")
    bad = tmp_path / "other.tflite"
    bad.write_bytes(b"\0" * 64)
    with pytest.raises(ModelFileError, match="sha256"):
        LandmarkModel(bad)


# -- detection ----------------------------------------------------------------------------------
def test_blazepose_detector_finds_the_person() -> None:
    pytest.importorskip("ai_edge_litert")
    from capture.pose.detector_blazepose import BlazePoseDetector, make_anchor_centres

    assert make_anchor_centres().shape == (2254, 2)
    det = BlazePoseDetector()
    img = image("tennis_standing.jpg")
    roi = det.detect(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    assert roi is not None
    assert 0 < roi.cx < img.shape[1] and 150 < roi.cy < 350    # centred on his hips
    assert 300 < roi.size < 800
    assert det.detect(cv2.cvtColor(image("empty_room.jpg"), cv2.COLOR_BGR2RGB)) is None


def test_hog_fallback_finds_the_person() -> None:
    img = image("tennis_standing.jpg")
    roi = HogDetector().detect(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    assert roi is not None and abs(roi.cx - 146) < 40 and abs(roi.cy - 260) < 60


# -- tracking and gating ------------------------------------------------------------------------
def test_empty_room_fixture_yields_no_person(model: LandmarkModel) -> None:
    """HOG fires on the room's cabinet every frame; the gate still says "no person"."""
    img = image("empty_room.jpg")
    for detector in (None, HogDetector()):
        est = BlazePoseEstimator(model=model, detector=detector)
        results = [est.estimate(img, i / 5) for i in range(8)]
        assert not any(r.present for r in results)


def test_empty_room_stretch_of_fall_sit_yields_no_person(model: LandmarkModel) -> None:
    path = needs_video("fall_sit.mp4")
    est = BlazePoseEstimator(model=model)
    with VideoFileSource(path, end_s=20.0) as src:             # the first 20 s: nobody there
        results = [est.estimate(f.image, f.t_s) for f in src]
    assert len(results) == 100
    assert not any(r.present for r in results)


def test_tracking_a_clip_runs_the_detector_once(model: LandmarkModel) -> None:
    path = needs_video("gvhmr_tennis.mp4")
    est = BlazePoseEstimator(model=model)
    with VideoFileSource(path, end_s=1.0) as src:
        results = [est.estimate(f.image, f.t_s) for f in src]
    frames_on = est.config.gate.frames_on
    assert all(r.present for r in results[frames_on - 1:])    # accepted after the hysteresis
    assert not results[0].present
    assert est.n_detector_runs == 1                            # then tracked from landmarks 33/34
    sizes = np.array([r.roi.size for r in results])
    assert sizes.max() / sizes.min() < 1.3                     # the crop neither grows nor shrinks away


def test_gate_hysteresis() -> None:
    gate = PresenceGate(GateConfig(frames_on=3, frames_off=2))
    c = np.array([100.0, 100.0])
    assert [gate.update(s, True, c, 200.0) for s in (0.99, 0.99)] == [False, False]
    assert gate.update(0.99, True, c, 200.0)                   # third good frame: accepted
    assert gate.update(0.2, True, c, 200.0)                    # one bad frame is tolerated
    assert not gate.update(None)                               # second bad frame: let go
    # a streak of middling scores (an empty room's false pose) is not accepted
    gate.reset()
    assert not any(gate.update(s, True, c, 200.0) for s in (0.71, 0.76, 0.96, 0.8))
    # implausible poses and jumping crops do not count
    gate.reset()
    assert not any(gate.update(0.99, False, c, 200.0) for _ in range(5))
    gate.reset()
    assert not any(gate.update(0.99, True, c + (i % 2) * 150, 200.0) for i in range(6))
    gate.reset()
    assert not any(gate.update(0.99, True, c, 200.0 * 1.6 ** i) for i in range(6))
    with pytest.raises(ValueError):
        GateConfig(on_score=0.3, off_score=0.5)


# -- geometry ----------------------------------------------------------------------------------
def test_crop_geometry_round_trips() -> None:
    roi = Roi(120.0, 90.0, 100.0, math.radians(30))
    a = crop_to_image_affine(roi, 256)
    centres = np.array([[0.0, 0.0], [255.0, 0.0], [127.5, 127.5], [10.0, 200.0]])
    via_affine = centres @ a[:, :2].T + a[:, 2]
    # crop pixel centre u sits at model coordinate u + 0.5 (edge-based)
    via_points = crop_points_to_image(np.hstack([centres + 0.5, np.zeros((4, 1))]), roi, 256)[:, :2]
    np.testing.assert_allclose(via_affine, via_points, atol=1e-9)
    np.testing.assert_allclose(via_points[2], [roi.cx, roi.cy], atol=1e-9)
    # the crop's "up" points along (sin r, -cos r) in the image: a dot drawn there shows at the top
    img = np.zeros((200, 240, 3), np.uint8)
    top = np.array([roi.cx, roi.cy]) + 0.4 * roi.size * np.array([math.sin(roi.rotation), -math.cos(roi.rotation)])
    cv2.circle(img, tuple(np.round(top).astype(int)), 3, (255, 255, 255), -1)
    patch = crop(img, roi, 256)
    ys, xs = np.nonzero(patch[..., 0] > 128)
    assert abs(xs.mean() - 128) < 4 and abs(ys.mean() - (128 - 0.4 * 256)) < 4


def test_world_rotation_is_undone() -> None:
    pts = np.array([[0.0, -1.0, 0.2]])                        # 1 m "up" in the crop
    out = rotate_world(pts, math.radians(90))                 # crop turned 90 deg clockwise
    np.testing.assert_allclose(out, [[1.0, 0.0, 0.2]], atol=1e-12)


# -- One-Euro -----------------------------------------------------------------------------------
def test_one_euro_smooths_jitter_and_follows_fast_moves() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(300) / 30.0
    still = 5.0 + rng.normal(0, 1.0, size=(300, 2))
    f = OneEuroFilter(min_cutoff_hz=1.0, beta=0.0)
    out = np.array([f(x, ti) for x, ti in zip(still, t)])
    assert out[30:].std() < still[30:].std() / 2.5             # jitter strongly reduced
    assert abs(out[30:].mean() - 5.0) < 0.3                    # no bias

    ramp = 100.0 * t                                           # a fast, steady move (px / s)
    lag = {}
    for beta in (0.0, 1.0):
        f = OneEuroFilter(min_cutoff_hz=1.0, beta=beta)
        y = np.array([f(np.array([v]), ti)[0] for v, ti in zip(ramp, t)])
        lag[beta] = float(np.mean(ramp[60:] - y[60:]))
    assert lag[0.0] > 10.0 and lag[1.0] < lag[0.0] / 5          # speed raises the cutoff

    f = OneEuroFilter()
    assert f(np.array([1.0]), 0.0)[0] == 1.0                   # first sample passes through
    f.reset()
    assert f(np.array([7.0]), 1.0)[0] == 7.0
    with pytest.raises(ValueError):
        OneEuroFilter(min_cutoff_hz=0.0)


def test_smoothing_reduces_landmark_jitter_on_a_still_person(model: LandmarkModel) -> None:
    """Same image, slightly shifted each frame (sensor noise stand-in): smoothed landmarks move less."""
    rng = np.random.default_rng(1)
    base = image("tennis_standing.jpg").astype(np.int16)
    moves = {}
    for smooth in (False, True):
        est = BlazePoseEstimator(BlazePoseConfig(smooth=smooth), model=model)
        pts = []
        for i in range(10):
            noisy = np.clip(base + rng.normal(0, 6, base.shape), 0, 255).astype(np.uint8)
            r = est.estimate(noisy, i / 30)
            if r.present:
                pts.append(r.landmarks_px[:33, :2])
        moves[smooth] = np.median(np.abs(np.diff(np.array(pts), axis=0)))
    assert moves[True] < moves[False]
