"""Per-frame rows gathered over a long run in one growing array.

A list of small arrays costs ~100 bytes of Python object per frame on top of the numbers, and
concatenating pieces again and again is quadratic; an hour is 216,000 frames.  The array
doubles when full, so appending is amortised constant time.
"""
from __future__ import annotations

import numpy as np


class GrowingRows:
    """Rows of ``width`` float64 numbers, appended at the end (``grow``) and cut back
    (``truncate``); ``view`` is the rows so far (a view: valid until the next ``grow``)."""

    def __init__(self, width: int, capacity: int = 1024):
        self._a = np.zeros((max(int(capacity), 1), width))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def grow(self, n: int) -> np.ndarray:
        """Room for ``n`` more rows at the end: their (n, width) view, to be filled."""
        while self._n + n > len(self._a):
            self._a = np.concatenate([self._a, np.zeros_like(self._a)])
        self._n += n
        return self._a[self._n - n:self._n]

    def truncate(self, n: int) -> None:
        self._n = min(self._n, n)

    @property
    def view(self) -> np.ndarray:
        return self._a[:self._n]
