"""Capture front end: frame sources -> BlazePose GHUM 3D -> canonical 3D human (metres, Z up).

The lowest layer of the kit: it imports nothing from t2f, sim or drivers.  The names below load
their modules (OpenCV, the pose networks) on first use, so that ``import capture.cliutil``, which
every command does first, costs nothing: a Ctrl-C in a command's first second is then caught
by the command, not shown as an import traceback.
"""
from __future__ import annotations

import importlib

_WHERE = {
    "HUMAN_JOINTS": "capture.human3d", "Human3DConfig": "capture.human3d", "HumanTrack": "capture.human3d",
    "HumanTracker": "capture.human3d", "track_human": "capture.human3d",
    "CaptureStep": "capture.run", "run_capture": "capture.run",
    "FrameSource": "capture.sources", "SourceError": "capture.sources", "SourceNotOpenError": "capture.sources",
    "open_source": "capture.sources",
    "CaptureResult": "capture.types", "Frame": "capture.types", "Intrinsics": "capture.types",
    "PoseResult": "capture.types", "Roi": "capture.types",
}

__all__ = list(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'capture' has no attribute {name!r}")
    return getattr(importlib.import_module(_WHERE[name]), name)
