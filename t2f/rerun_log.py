"""The kit's Rerun view: one set of entity paths, one timeline, one layout, for every command
that logs (t2f-live --rerun, t2f-sim / t2f-retarget --rerun-save).

Why here, in t2f: the dog skeleton is t2f's (``t2f.skeleton.DOG``), and t2f-retarget (in t2f)
logs it; sim and the live app import this module, never the other way round.  Everything is
logged on the source's own clock, the ``source`` timeline (seconds), so a camera image, the
person, the dog and the timings of one instant line up.

Entities (metres, Z up, right-handed: the kit's world convention):

    camera/image        the camera image (JPEG), landmarks drawn
    camera/landmarks    the 33 BlazePose landmarks (2D points, image pixels)
    world/human/...     the 3D human: joints (points) and bones (line strips)
    world/dog/...       the dog: joints and bones; world/dog/body/* the MuJoCo meshes (t2f-sim)
    mode                the dog's mode (text), one row per dog frame
    timing/*            pose_ms, gen_ms, latency_s (plots)
"""
from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from t2f.convention import FPS
from t2f.skeleton import DOG, H

TIMELINE = "source"
APP_ID = "two2four"
CAMERA, LANDMARKS = "camera/image", "camera/landmarks"
HUMAN, DOG_PATH, MODE, TIMING = "world/human", "world/dog", "mode", "timing"
#: rerun's default gRPC port (a viewer started by hand listens there too)
PORT = 9876

HUMAN_BONES = tuple((H[a], H[b]) for a, b in (
    ("pelvis", "spine"), ("spine", "neck"), ("neck", "head"), ("head", "nose"),
    ("neck", "l_shoulder"), ("l_shoulder", "l_elbow"), ("l_elbow", "l_wrist"),
    ("neck", "r_shoulder"), ("r_shoulder", "r_elbow"), ("r_elbow", "r_wrist"),
    ("pelvis", "l_hip"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"), ("l_ankle", "l_toe"),
    ("pelvis", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"), ("r_ankle", "r_toe")))
DOG_BONES = tuple((int(p), j) for j, p in enumerate(DOG.parents) if p >= 0)
DOG_COLOR, HUMAN_COLOR = (230, 150, 40), (60, 140, 230)


class RerunError(RuntimeError):
    """The viewer cannot be started or the recording cannot be written; fit for the user."""


def blueprint(camera: bool = True) -> rrb.Blueprint:
    """The layout: camera | person | dog across the top, the timings and the mode below."""
    top = [rrb.Spatial3DView(origin=HUMAN, name="person (3D)"), rrb.Spatial3DView(origin=DOG_PATH, name="dog")]
    if camera:
        top.insert(0, rrb.Spatial2DView(origin="camera", name="camera"))
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*top),
                     rrb.Horizontal(rrb.TimeSeriesView(origin=TIMING, name="timings"),
                                    rrb.TextDocumentView(origin=MODE, name="mode")),
                     row_shares=[3, 1]),
        rrb.TimePanel(timeline=TIMELINE), collapse_panels=True)


def open_recording(name: str, save: str | os.PathLike | None = None, view: bool = False,
                   camera: bool = True, port: int = PORT) -> rr.RecordingStream:
    """A recording stream for one run.  ``save``: write an .rrd; ``view``: spawn a Rerun viewer
    when there is a display, else serve the stream on ``port`` for a viewer to connect to
    (the address is printed).  Both at once are fine."""
    if save is None and not view:
        raise ValueError("open_recording needs save=PATH, view=True or both")
    rec = rr.RecordingStream(APP_ID, recording_id=None)
    sinks: list = []
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
    if view:
        if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
            exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
            try:
                rr.spawn(port=port, connect=False, executable_path=exe, hide_welcome_screen=True)
            except Exception as e:   # the bindings raise plain RuntimeErrors
                raise RerunError(f"cannot start the Rerun viewer ({exe}): {str(e).splitlines()[0] if str(e) else e}")
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{port}/proxy"))
        else:
            try:
                server = rr.GrpcServerSink(port=port)
            except Exception as e:
                raise RerunError(f"cannot serve the Rerun stream on port {port} (in use?): {e}")
            sinks.append(server)
            uri = server.uri.replace("0.0.0.0", "127.0.0.1")      # from another machine: its address
            print(f"{name}: no display: serving the Rerun stream while the run lasts; watch it with "
                  f"`rerun --connect {uri}`", file=sys.stderr)
    rec.set_sinks(*sinks, default_blueprint=blueprint(camera))
    rec.send_recording_name(name)
    for origin in (HUMAN, DOG_PATH):
        rec.log(origin, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    return rec


def close_recording(rec: rr.RecordingStream) -> None:
    """Everything logged reaches its sinks; the .rrd gets its footer."""
    rec.flush()
    rec.disconnect()


def _times(t0_s: float, n: int, fps: float) -> list:
    return [rr.TimeColumn(TIMELINE, duration=t0_s + np.arange(n) / fps)]


def send_skeleton(rec: rr.RecordingStream, entity: str, positions: np.ndarray, bones: Sequence[tuple[int, int]],
                  t0_s: float, fps: float = FPS, color=DOG_COLOR) -> None:
    """(F, J, 3) metres: frame k at t0_s + k / fps, as ``entity``/joints and ``entity``/bones,
    in one call per entity (columns, not F logs)."""
    pos = np.asarray(positions, dtype=np.float32)
    f, j = pos.shape[:2]
    if f == 0:
        return
    idx = np.asarray(bones)
    strips = np.stack([pos[:, idx[:, 0]], pos[:, idx[:, 1]]], axis=2)        # (F, B, 2, 3)
    rec.send_columns(f"{entity}/joints", indexes=_times(t0_s, f, fps),
                     columns=rr.Points3D.columns(positions=pos.reshape(-1, 3)).partition([j] * f))
    rec.send_columns(f"{entity}/bones", indexes=_times(t0_s, f, fps),
                     columns=rr.LineStrips3D.columns(strips=list(strips.reshape(-1, 2, 3))).partition([len(idx)] * f))
    # colours and sizes: static (two tiny rows a call; the positions above are the data)
    rec.log(f"{entity}/joints", rr.Points3D.from_fields(colors=[color], radii=[0.015]), static=True)
    rec.log(f"{entity}/bones", rr.LineStrips3D.from_fields(colors=[color], radii=[0.008]), static=True)


def send_dog(rec: rr.RecordingStream, positions: np.ndarray, t0_s: float, modes: Sequence[str] | None = None,
             fps: float = FPS) -> None:
    """Dog frames (F, 27, 3) metres on the MANN skeleton from t0_s, and their modes."""
    send_skeleton(rec, DOG_PATH, positions, DOG_BONES, t0_s, fps, DOG_COLOR)
    if modes is not None:       # a stream's list may run past its trimmed motion
        send_modes(rec, list(modes)[:len(positions)], t0_s, fps)


def send_modes(rec: rr.RecordingStream, modes: Sequence[str], t0_s: float = 0.0, fps: float = FPS) -> None:
    """The mode of each dog frame from t0_s."""
    if len(modes):
        rec.send_columns(MODE, indexes=_times(t0_s, len(modes), fps),
                         columns=rr.TextDocument.columns(text=[str(m) for m in modes]))


def send_human(rec: rr.RecordingStream, positions: np.ndarray, t0_s: float, fps: float = FPS) -> None:
    """A human clip (F, 19, 3) metres on the kit's canonical skeleton from t0_s."""
    send_skeleton(rec, HUMAN, positions, HUMAN_BONES, t0_s, fps, HUMAN_COLOR)


def log_human_frame(rec: rr.RecordingStream, positions: np.ndarray | None) -> None:
    """One live 3D human (19, 3) at the current time; None (nobody in view) clears it."""
    if positions is None:
        rec.log(f"{HUMAN}/joints", rr.Clear(recursive=False))
        rec.log(f"{HUMAN}/bones", rr.Clear(recursive=False))
        return
    p = np.asarray(positions, dtype=np.float32)
    idx = np.asarray(HUMAN_BONES)
    rec.log(f"{HUMAN}/joints", rr.Points3D(p, colors=[HUMAN_COLOR], radii=0.02))
    rec.log(f"{HUMAN}/bones", rr.LineStrips3D(np.stack([p[idx[:, 0]], p[idx[:, 1]]], axis=1),
                                              colors=[HUMAN_COLOR], radii=0.01))


def entity_rows(path: str | os.PathLike) -> dict[str, int]:
    """Rows logged per entity on the source timeline in a saved .rrd, read back with Rerun's
    own reader (for tests and for checking a recording by hand)."""
    rows: dict[str, int] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        if chunk.is_static or TIMELINE not in chunk.timeline_names:
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows
