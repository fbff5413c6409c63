"""Stream a clip of servo angles to a bus, paced in real time (or as fast as the rate allows)."""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from drivers.bus import ServoBus


class RealClock:
    """Wall-clock time (seconds)."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        d = t - time.monotonic()
        if d > 0:
            time.sleep(d)


class SimClock:
    """Simulated time: sleeping just advances it (dry runs, tests)."""

    def __init__(self, t0: float = 0.0):
        self.t = t0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


def schedule(n_frames: int, fps: float, rate_hz: float, fast: bool) -> tuple[np.ndarray, np.ndarray]:
    """Update times (s from start) and fractional clip frames to send, (U,) each.

    Real time: one update per 1/rate_hz over the clip's duration, angles interpolated between
    frames.  Fast: every clip frame once, one per 1/rate_hz.
    """
    period = 1.0 / rate_hz
    if fast:
        return np.arange(n_frames) * period, np.arange(n_frames, dtype=np.float64)
    duration = (n_frames - 1) / fps
    n = int(np.floor(duration * rate_hz + 1e-9)) + 1
    times = np.arange(n) * period
    return times, times * fps


def sample(angles: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """(F, 12) angles at fractional frames (U,) by linear interpolation -> (U, 12)."""
    i0 = np.clip(np.floor(frames).astype(int), 0, len(angles) - 1)
    i1 = np.clip(i0 + 1, 0, len(angles) - 1)
    w = (frames - i0)[:, None]
    return (1.0 - w) * angles[i0] + w * angles[i1]


@dataclass
class PlayLog:
    times_s: list[float] = field(default_factory=list)
    wanted: list[np.ndarray] = field(default_factory=list)     # (12,) per update
    sent: list[np.ndarray] = field(default_factory=list)       # (12,) commanded after it
    interrupted: bool = False


def play(angles: np.ndarray, fps: float, bus: ServoBus, clock, *, fast: bool = False,
         progress: bool = True) -> PlayLog:
    """Send (F, 12) angles (radians relative to neutral) through an open bus.

    The bus's clock must be ``clock.now``.  KeyboardInterrupt stops the stream; the log
    says so and the caller's ``with bus:`` makes the safe stop.
    """
    times, frames = schedule(len(angles), fps, bus.rate_hz, fast)
    poses = sample(np.asarray(angles, dtype=np.float64), frames)            # (U, 12)
    log = PlayLog()
    t0 = clock.now()
    try:
        for t, pose in tqdm(zip(times, poses), total=len(times), disable=not progress,
                            unit="upd", desc=f"{bus.protocol}", leave=False):
            # wait for the clip time, and for the bus's rate slot (a late frame shifts the rest)
            clock.sleep_until(max(t0 + t, bus.next_send_t))
            bus.send_pose(pose)
            log.times_s.append(float(t))
            log.wanted.append(np.clip(pose, bus.lo, bus.hi))
            log.sent.append(bus.commanded.copy())
    except KeyboardInterrupt:
        log.interrupted = True
    return log


def summary(bus: ServoBus, log: PlayLog, n_frames: int, fps: float, wall_s: float) -> dict:
    """The numbers ``t2f-rig play --json`` writes."""
    st = bus.stats
    per_update = st.max_pose_bytes or len(bus.encode_pose(bus.rig.neutral_units()))
    return {
        "protocol": bus.protocol,
        "port": bus.port,
        "dry_run": bus.dry_run,
        "baud": bus.baud,
        "rate_hz": bus.rate_hz,
        "frames": n_frames,
        "clip_s": (n_frames - 1) / fps if n_frames else 0.0,
        "wall_s": wall_s,
        "updates": st.updates,
        "bytes_per_update": per_update,
        "bytes_per_update_mean": st.pose_bytes / st.updates if st.updates else float(per_update),
        "max_rate_hz": bus.baud / 10.0 / per_update,     # 8N1: 10 bits per byte
        "bytes_total": st.bytes_sent,
        "clamped": st.clamped,
        "invalid": st.invalid,
        "slew_limited": st.slew_limited,
        "dropped": st.dropped,
        "safe_stop_failed": st.safe_stop_failed,
        "port_errors": st.port_errors,
        "reconnects": st.reconnects,
        "watchdog_trips": st.watchdog_trips,
        "servo_errors": st.servo_errors,
        "last_error": st.last_error,
        "interrupted": log.interrupted,
    }
