"""Servo bus: the shared safety logic of every servo protocol, once.

``ServoBus`` is the one base; each protocol backend (:mod:`drivers.buses`) only says how a
pose becomes bytes, what to send on connect and on a safe stop, and how to read back.

The base does, for every backend:

* ``open()/close()`` and a context manager whose exit (normal, exception or Ctrl-C) makes a
  **safe stop** (ease to neutral, or torque off) before closing;
* ``send_pose(angles)``: (12,) radians relative to neutral; non-finite values keep the last
  command, values are **clamped** to the rig's joint limits (counted), the **slew rate** is
  limited to ``max_speed_deg_s``, and at most ``rate_hz`` frames per second go out (a
  faster caller's pose is kept and sent in the next slot, see ``next_send_t``);
* a **watchdog**: no new pose for ``watchdog_s`` -> hold the last command (send nothing), after
  a further ``hold_s`` ease to the neutral pose over ``ease_s``; call ``tick()`` in the loop
  (``RigOutput`` does it from its own thread);
* an unplugged port (``SerialException``/``OSError`` on write), a write timeout or a full
  buffer (``queue.Full`` from ``loop://``) never raises into the caller, in a pose or in the
  safe stop: the bus closes the port, counts the error and tries to reopen it every
  ``reconnect_s``;
* replies nobody reads (Dynamixel status packets, the echo of ``loop://``) are discarded once
  more than ``INPUT_BACKLOG_BYTES`` wait, so they cannot back the link up;
* ``dry_run``: frames are printed as hex instead of written; no port is opened.

The port is any pyserial URL (``serial.serial_for_url``): a device path, ``loop://``, ...
Time comes from an injectable ``clock`` (seconds) so tests drive the watchdog without sleeping.
"""
from __future__ import annotations

import queue
import sys
import time
from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from typing import Callable, ClassVar, TextIO

import numpy as np
import serial

from drivers.mapping import N_SERVOS
from drivers.rig import RigConfig

# SerialTimeoutException is a SerialException; loop:// raises queue.Full when its buffer is full
PORT_ERRORS = (serial.SerialException, OSError, queue.Full)
#: unread input beyond this is discarded before a write (loop://'s buffer holds 4096 bytes)
INPUT_BACKLOG_BYTES = 1024
_SLOT_SLACK_S = 1e-3


class BusError(RuntimeError):
    """A bus that cannot work as configured (bad port at open, rig unfit for the protocol)."""


@dataclass
class BusStats:
    updates: int = 0              # pose frames written (printed in dry-run)
    bytes_sent: int = 0           # all bytes, pose frames and others
    pose_bytes: int = 0           # bytes of the pose frames
    max_pose_bytes: int = 0       # the largest 12-servo pose frame
    clamped: int = 0              # servo values clamped to joint limits
    invalid: int = 0              # non-finite values replaced by the last command
    slew_limited: int = 0         # servo values held back by the slew-rate limit
    dropped: int = 0              # frames not sent because the port was down
    port_errors: int = 0         # port failures: open or write (unplugged, ...)
    reconnects: int = 0
    watchdog_trips: int = 0
    safe_stop_failed: int = 0     # safe-stop frames that could not be written
    servo_errors: list[str] = field(default_factory=list)
    last_error: str | None = None

    def as_dict(self) -> dict:
        return asdict(self)


class ServoBus(ABC):
    protocol: ClassVar[str]
    units: ClassVar[str]                      # "us" or "tick"
    id_range: ClassVar[tuple[int, int]]
    safe_stops: ClassVar[tuple[str, ...]] = ("neutral",)

    def __init__(self, rig: RigConfig, port: str | None = None, *, baud: int | None = None,
                 rate_hz: float | None = None, dry_run: bool = False, out: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic, timeout_s: float = 0.05):
        if rig.units != self.units:
            raise BusError(f"{self.protocol} needs a rig in units '{self.units}'; "
                           f"{rig.source} has units '{rig.units}'")
        lo, hi = self.id_range
        for s in rig.servos:
            if not lo <= s.id <= hi:
                raise BusError(f"servo '{s.name}': id {s.id} is outside {self.protocol}'s range {lo}..{hi}")
        if rig.safe_stop not in self.safe_stops:
            raise BusError(f"{self.protocol} cannot do safe_stop '{rig.safe_stop}'; "
                           f"use one of {', '.join(self.safe_stops)}")
        if port is None and not dry_run:
            raise BusError("a port is needed unless dry_run is set")
        self.rig, self.port, self.dry_run = rig, port, dry_run
        self.baud = baud or rig.baud
        self.rate_hz = float(rate_hz or rig.rate_hz)
        if not self.rate_hz > 0:
            raise BusError(f"rate_hz must be > 0; got {self.rate_hz}")
        self.period_s = 1.0 / self.rate_hz
        self.clock, self.timeout_s = clock, timeout_s
        self.out = out if out is not None else sys.stdout
        self.lo, self.hi = rig.limits_rad()                     # (12,), (12,)
        self.max_speed = np.radians(rig.max_speed_deg_s)        # rad/s
        self.commanded = np.zeros(N_SERVOS)                     # last pose sent (assumed neutral)
        self.state = "idle"                                     # idle active hold easing safe
        self.stats = BusStats()
        self._serial: serial.SerialBase | None = None
        self._target: np.ndarray | None = None
        self._pose_t: float | None = None
        self._sent_t: float | None = None
        self._next_t = -np.inf                                  # next send slot
        self._ease_from = np.zeros(N_SERVOS)
        self._retry_t = 0.0
        self._opened = False

    # ---------------------------------------------------------------- backend contract
    @abstractmethod
    def encode_pose(self, units: np.ndarray) -> bytes:
        """(12,) servo units (float) -> the bytes of one 12-servo update."""

    def connect_frames(self) -> list[bytes]:
        """Frames sent after every (re)connect."""
        return []

    @abstractmethod
    def safe_stop_frames(self) -> list[bytes]:
        """Frames that bring the rig to its safe state from ``self.commanded``."""

    def read_units(self) -> np.ndarray | None:
        """(12,) present servo units read back, NaN where unknown; None if unsupported/down."""
        return None

    def read_errors(self) -> list[str]:
        """Errors the controller reports (also appended to stats.servo_errors)."""
        return []

    def describe(self, frame: bytes) -> str:
        return frame.hex(" ").upper()

    # ---------------------------------------------------------------- lifecycle
    def open(self, strict: bool = True) -> "ServoBus":
        """Open the port; ``strict=False`` keeps a bus whose port is absent and retries."""
        self._opened = True
        if self.dry_run:
            self._after_connect()
            return self
        try:
            self._serial = self._open_port()
        except (*PORT_ERRORS, ValueError) as e:
            if strict:
                raise BusError(f"cannot open port {self.port!r}: {e}") from None
            self._port_down(e)
            return self
        self._after_connect()
        return self

    def close(self) -> None:
        self._drop_serial()
        self._opened = False

    def _drop_serial(self) -> None:
        """Close the port quietly: it is being given up, so an error on the way out is moot."""
        if self._serial is not None:
            try:
                self._serial.close()
            except PORT_ERRORS:
                pass
        self._serial = None

    def __enter__(self) -> "ServoBus":
        return self.open()

    def __exit__(self, *exc) -> bool:
        try:
            self.safe_stop()
        finally:
            self.close()
        return False

    @property
    def next_send_t(self) -> float:
        """Clock time of the next free send slot (the rate limit)."""
        return self._next_t

    @property
    def connected(self) -> bool:
        return self.dry_run or self._serial is not None

    def _open_port(self) -> serial.SerialBase:
        return serial.serial_for_url(self.port, baudrate=self.baud, timeout=self.timeout_s,
                                     write_timeout=max(0.1, 4 * self.timeout_s))

    def _after_connect(self) -> None:
        for f in self.connect_frames():
            self._write(f)

    # ---------------------------------------------------------------- poses
    def send_pose(self, angles_rad: np.ndarray) -> bool:
        """Offer a new pose, (12,) radians relative to neutral.  Returns True when a frame went
        out now.  Never raises on port problems."""
        now = self.clock()
        a = np.array(angles_rad, dtype=np.float64).reshape(N_SERVOS)
        bad = ~np.isfinite(a)
        if bad.any():
            a[bad] = (self._target if self._target is not None else self.commanded)[bad]
            self.stats.invalid += int(bad.sum())
        clipped = np.clip(a, self.lo, self.hi)
        self.stats.clamped += int((clipped != a).sum())
        self._target, self._pose_t = clipped, now
        self.state = "active"
        return self._service(now)

    def tick(self) -> bool:
        """Run the rate limiter, watchdog and reconnect logic without a new pose."""
        return self._service(self.clock())

    def safe_stop(self) -> None:
        """Bring the rig to its safe state now (never raises on port problems)."""
        if not self._opened:
            return
        if not self.connected:                  # one immediate try, e.g. cable plugged back
            self._reconnect(max(self.clock(), self._retry_t))
        for f in self.safe_stop_frames():
            if not self._write(f):
                self.stats.safe_stop_failed += 1
        self.commanded = np.zeros(N_SERVOS)
        self.state = "safe"

    def read_positions(self) -> np.ndarray | None:
        """(12,) radians read back from the controller (NaN where unknown) or None."""
        u = self.read_units()
        return None if u is None else self.rig.units_to_angles(u)

    def _goal(self, now: float) -> np.ndarray | None:
        """The watchdog: what to aim at now, or None to send nothing (hold / safe)."""
        if self.state == "safe":
            return None
        age = now - self._pose_t
        rig = self.rig
        if age <= rig.watchdog_s:
            return self._target
        if self.state == "active":
            self.stats.watchdog_trips += 1
            self.state = "hold"
        if age <= rig.watchdog_s + rig.hold_s and self.state == "hold":
            return None
        if self.state == "hold":
            self.state, self._ease_from = "easing", self.commanded.copy()
        s = min(1.0, (age - rig.watchdog_s - rig.hold_s) / rig.ease_s)
        goal = self._ease_from * (1.0 - s * s * (3.0 - 2.0 * s))   # smoothstep to neutral
        if s >= 1.0 and np.allclose(self.commanded, 0.0, atol=1e-9):
            self.state = "safe"
            return None
        return goal

    def _service(self, now: float) -> bool:
        if not self.connected:
            self._reconnect(now)
        if self._pose_t is None:
            return False
        if now < self._next_t - 1e-9:
            return False
        goal = self._goal(now)
        if goal is None:
            return False
        dt = self.period_s if self._sent_t is None else min(now - self._sent_t, 2 * self.period_s)
        step = self.max_speed * dt
        delta = goal - self.commanded
        limited = np.abs(delta) > step + 1e-12
        cmd = self.commanded + np.clip(delta, -step, step)
        # slots on a fixed grid, so timer jitter (up to 1 ms late) does not cost a frame; a
        # long-late frame starts a new grid (no bursts after a pause)
        self._next_t = max(self._next_t, now - _SLOT_SLACK_S) + self.period_s
        self._sent_t = now                       # the slot is used even if the port is down
        frame = self.encode_pose(self.rig.angles_to_units(cmd))
        if not self._write(frame):
            self.stats.dropped += 1
            return False
        self.stats.slew_limited += int(limited.sum())
        self.commanded = cmd
        self.stats.updates += 1
        self.stats.pose_bytes += len(frame)
        self.stats.max_pose_bytes = max(self.stats.max_pose_bytes, len(frame))
        return True

    # ---------------------------------------------------------------- port I/O
    def _write(self, frame: bytes) -> bool:
        if self.dry_run:
            print(f"[{self.protocol}] {len(frame):3d} B  {self.describe(frame)}", file=self.out)
            self.stats.bytes_sent += len(frame)
            return True
        if self._serial is None:
            return False
        try:
            if self._serial.in_waiting > INPUT_BACKLOG_BYTES:
                self._serial.reset_input_buffer()
            self._serial.write(frame)
        except PORT_ERRORS as e:
            self._port_down(e)
            return False
        self.stats.bytes_sent += len(frame)
        return True

    def _port_down(self, err: Exception) -> None:
        self.stats.port_errors += 1
        self.stats.last_error = f"{type(err).__name__}: {err}"
        self._drop_serial()
        self._retry_t = self.clock() + self.rig.reconnect_s

    def _reconnect(self, now: float) -> bool:
        if not self._opened or now < self._retry_t:
            return False
        self._retry_t = now + self.rig.reconnect_s
        try:
            self._serial = self._open_port()
        except (*PORT_ERRORS, ValueError) as e:
            self.stats.last_error = f"{type(e).__name__}: {e}"
            return False
        self.stats.reconnects += 1
        self._after_connect()
        return self._serial is not None

    def _transact(self, frame: bytes, n_reply: int) -> bytes | None:
        """Write a query and read exactly ``n_reply`` bytes (None on timeout or a down port)."""
        if self.dry_run or self._serial is None:
            return None
        try:
            self._serial.reset_input_buffer()
            self._serial.write(frame)
            self.stats.bytes_sent += len(frame)
            reply = self._serial.read(n_reply)
        except PORT_ERRORS as e:
            self._port_down(e)
            return None
        return reply if len(reply) == n_reply else None
