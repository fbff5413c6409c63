"""The BlazePose GHUM 3D "full" landmark network, through OpenCV's DNN module (or LiteRT)."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from capture.pose.roi import crop, crop_points_to_image, rotate_world
from capture.types import Roi

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
LANDMARK_MODEL = MODELS_DIR / "pose_landmark_full.tflite"
LANDMARK_SHA256 = "e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f"

INPUT_SIZE = 256                  # px, square RGB crop in [0, 1]
N_OUTPUT_POINTS = 39              # 33 body landmarks + 6 auxiliary (33: hip centre, 34: scale point)
HIP_CENTER, SCALE_POINT = 33, 34
# output names as cv2.dnn reports them (see capture/models/README.md)
OUT_LANDMARKS, OUT_PRESENCE, OUT_WORLD = "Identity", "Identity_1", "Identity_4"


class ModelFileError(RuntimeError):
    """A model file is missing or not the expected one."""


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -80.0, 80.0)))


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass
class LandmarkOutput:
    """The network's answer for one crop, already mapped back to the image."""

    points_px: np.ndarray      # (39, 3) image px (z in px units, relative to the hips)
    world_m: np.ndarray        # (39, 3) metres, hip-centred, camera-aligned (crop rotation undone)
    visibility: np.ndarray     # (39,) in [0, 1]
    presence: float            # pose presence in [0, 1]
    roi: Roi


class _Cv2Runner:
    """cv2.dnn: wants an NCHW blob (NHWC input fails).  Its threads are OpenCV's, set for the
    whole process (cv2.setNumThreads), so ``threads`` is not its own."""

    def __init__(self, path: Path, threads: int = 1) -> None:
        self.net = cv2.dnn.readNetFromTFLite(str(path))
        self._names = [OUT_LANDMARKS, OUT_PRESENCE, OUT_WORLD]

    def __call__(self, patch: np.ndarray) -> list[np.ndarray]:
        self.net.setInput(cv2.dnn.blobFromImage(patch, scalefactor=1.0 / 255.0))   # (1, 3, 256, 256)
        return list(self.net.forward(self._names))


class _LiteRtRunner:
    """ai-edge-litert (optional, ~2x faster here): NHWC float input."""

    def __init__(self, path: Path, threads: int = 1) -> None:
        from ai_edge_litert.interpreter import Interpreter
        self.interp = Interpreter(model_path=str(path), num_threads=threads)
        self.interp.allocate_tensors()
        self._in = self.interp.get_input_details()[0]["index"]
        outs = {d["name"]: d["index"] for d in self.interp.get_output_details()}
        self._out = [outs[n] for n in (OUT_LANDMARKS, OUT_PRESENCE, OUT_WORLD)]

    def __call__(self, patch: np.ndarray) -> list[np.ndarray]:
        self.interp.set_tensor(self._in, (patch.astype(np.float32) / 255.0)[None])   # (1, 256, 256, 3)
        self.interp.invoke()
        return [self.interp.get_tensor(i) for i in self._out]


RUNTIMES = {"cv2": _Cv2Runner, "litert": _LiteRtRunner}


def check_threads(threads) -> None:
    """A network's thread count: an integer >= 1 (ValueError otherwise)."""
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1; got {threads!r}")


class LandmarkModel:
    """Runs the landmark network on a rotated square crop of an RGB image.

    `runtime`: "cv2" (OpenCV DNN, the default, no extra package) or "litert" (the TFLite
    runtime from ai-edge-litert; same outputs to ~1e-3 px, about twice as fast here).

    `threads` (LiteRT): 1 by default, one per role.  Two are faster on an idle machine (10 vs
    17 ms a crop here) but live, generation has the other core: there the second thread only
    fought it (the tennis video with --realtime --video on 2 cores, two threads against one:
    media / wall 0.83 vs 0.98, latency p50 1.45 vs 0.55 s, pose 24 vs 23 ms a frame,
    generation 350 vs 272 ms a window)."""

    def __init__(self, path: Path = LANDMARK_MODEL, check_hash: bool = True, runtime: str = "cv2",
                 threads: int = 1) -> None:
        path = Path(path)
        if not path.is_file():
            raise ModelFileError(f"landmark model not found: {path}")
        if check_hash and file_sha256(path) != LANDMARK_SHA256:
            raise ModelFileError(f"landmark model {path} is not the expected file (sha256 differs)")
        if runtime not in RUNTIMES:
            raise ValueError(f"runtime must be one of {', '.join(RUNTIMES)}; got {runtime!r}")
        check_threads(threads)
        self.path, self.runtime, self.threads = path, runtime, threads
        self._run = RUNTIMES[runtime](path, threads)

    def run(self, image_rgb: np.ndarray, roi: Roi) -> LandmarkOutput:
        """`image_rgb` (H, W, 3) uint8 RGB (the model is trained on RGB; BGR doubles the error)."""
        patch = crop(image_rgb, roi, INPUT_SIZE)                                  # (256, 256, 3)
        lm, presence, world = self._run(patch)
        lm = lm.reshape(N_OUTPUT_POINTS, 5)                                       # x, y, z, vis, pres
        world = world.reshape(N_OUTPUT_POINTS, 3).astype(np.float64)
        return LandmarkOutput(
            points_px=crop_points_to_image(lm[:, :3].astype(np.float64), roi, INPUT_SIZE),
            world_m=rotate_world(world, roi.rotation),
            visibility=_sigmoid(lm[:, 3].astype(np.float64)),
            presence=float(np.ravel(presence)[0]),
            roi=roi,
        )
