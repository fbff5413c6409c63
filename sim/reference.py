"""Ground truth for the plausibility report, and the per-paw ground calibration.

Built once from the MANN clips and committed as ``sim/mann_reference.json``:

    python -m sim.reference_build [--data ../shared/data/mann] [--out sim/mann_reference.json]

* ``mann_paw_stance_m`` (4,): MANN paw End-Site height in stance (25th percentile of paws
  moving < 5 cm/s below 4 cm), metres;
* ``paw_offset_m`` (4,): what to add to each scaled paw target so that the MuJoCo paw touches
  the floor (median lowest-geom height 1 mm) whenever the MANN paw stands, found by four rounds
  of retarget -> measure -> correct on standing / walking windows;
* ``metrics``: every report number over real MANN windows (5 s, up to 6 per clip spread over
  it, clips on a platform left out): mean, p5, p50, p95, min, max, and the ``warn`` / ``worst``
  thresholds;
* ``windows``: the per-window numbers.

This module only reads it (retargeting and the report need it); building it, which runs
retargeting and the report, is ``sim.reference_build``, so neither imports the other back.
"""
from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from t2f.convention import FPS
from t2f.data import SHARED_DIR

REFERENCE_PATH = Path(__file__).with_name("mann_reference.json")
DEFAULT_DATA = SHARED_DIR / "data" / "mann"
CONTACT_TARGET_M = 0.001


class ReferenceMissingError(RuntimeError):
    pass


@functools.lru_cache(maxsize=4)
def load_reference(path: str | Path = REFERENCE_PATH) -> dict:
    p = Path(path)
    if not p.is_file():
        raise ReferenceMissingError(f"{p} is missing: build it with `python -m sim.reference_build`")
    return json.loads(p.read_text())


def mann_stance_mask(positions: np.ndarray, fps: float = FPS) -> np.ndarray:
    """(F, 4) bool: MANN paw (End Site) slower than 5 cm/s and lower than 4 cm."""
    from t2f.skeleton import DOG
    p = positions[:, list(DOG.paws)]
    v = np.zeros(p.shape[:2])
    v[1:] = np.linalg.norm(np.diff(p[..., :2], axis=0), axis=-1) * fps
    v[0] = v[1] if len(v) > 1 else 0.0
    return (v < 0.05) & (p[..., 2] < 0.04)
