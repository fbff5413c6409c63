"""The person-detector role: find a person's ROI in a whole frame (to start and to re-acquire).

The backends (detector_blazepose, detector_hog) implement it; the choice between them is made
by the estimator that uses them (capture.pose.blazepose.default_detector), so the role never
imports its implementations."""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from capture.types import Roi


class PersonDetector(ABC):
    """`detect(image_rgb)` -> the most confident person's ROI, or None."""

    name: str = "detector"

    @abstractmethod
    def detect(self, image_rgb: np.ndarray) -> Roi | None: ...
