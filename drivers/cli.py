"""t2f-rig: drive a 12-servo quadruped rig over a serial port.

usage:
  t2f-rig play DOG.bvh --rig RIG.toml --port PORT [--protocol maestro|ssc32|dynamixel]
               [--json FILE] [--plot FILE] [--dry-run] [--rate HZ] [--fast] [--baud BAUD]
  t2f-rig check RIG.toml [--baud BAUD]
  t2f-rig convention --plot FILE
  t2f-rig neutral DOG.bvh
  t2f-rig fake --protocol PROTOCOL [--rig RIG.toml]

play        stream a MANN-skeleton dog BVH to the rig in real time (clamped to the rig's joint
            limits, slew- and rate-limited, watchdog armed; Ctrl-C eases to the safe pose).
            PORT is any pyserial URL: /dev/ttyUSB0, COM3, loop://, ...
check       validate a rig file; list the servos and the bytes and maximum update rate of one
            12-servo update per protocol at the baud rate.
convention  draw the joint-angle convention (hip abduction, hip flexion, knee) as a PNG.
neutral     print the neutral standing pose (geometric angles) of a clip's still frames.
fake        run a fake servo controller on a pseudo-terminal and print its port, to try
            `play` without hardware.

exit status: 0 every frame was sent; 2 bad input (a one-line error); 3 the port failed
during `play` (frames dropped to a vanished or blocked port, or the safe stop not delivered): the
rig did not get the whole clip, so a script must not take it for a success; 130 interrupted.

examples:
  t2f-rig play clip.bvh --rig drivers/example_rig.toml --dry-run --json out.json
  t2f-rig play clip.bvh --rig drivers/example_rig.toml --port /dev/ttyACM0 --protocol maestro
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from capture.cliutil import doc_parser
from drivers.bus import BusError
from drivers.buses import BUSES, make_bus
from drivers.mapping import SERVO_NAMES, DogMotionAngles, neutral_from_motion
from drivers.rig import RigError, load_rig
from t2f.bvh import BvhError
from t2f.dogmotion import load_dog_bvh

PROG = "t2f-rig"
EXIT_PORT_FAILED = 3     # frames dropped or the safe stop not delivered (see the docstring)


def _parser() -> argparse.ArgumentParser:
    p = doc_parser(PROG, __doc__)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    pl = sub.add_parser("play", help="stream a dog BVH to the rig")
    pl.add_argument("bvh", type=Path, help="MANN-skeleton dog BVH (cm, Y up, any fps)")
    pl.add_argument("--rig", type=Path, required=True, help="rig TOML (see drivers/example_rig.toml)")
    pl.add_argument("--port", help="pyserial port or URL (not needed with --dry-run)")
    pl.add_argument("--protocol", choices=sorted(BUSES), help="override the rig's protocol")
    pl.add_argument("--json", type=Path, help="write the stream statistics here")
    pl.add_argument("--plot", type=Path, help="PNG of wanted vs sent angles")
    pl.add_argument("--dry-run", action="store_true",
                    help="print the frames (hex) instead of writing them; time is simulated")
    pl.add_argument("--rate", type=float, help="updates per second (default: the rig's rate_hz)")
    pl.add_argument("--fast", action="store_true",
                    help="send every clip frame, as fast as the rate limit allows")
    pl.add_argument("--baud", type=int, help="baud rate (default: the rig's baud)")
    ck = sub.add_parser("check", help="validate a rig file and show update sizes and rates")
    ck.add_argument("rig", type=Path)
    ck.add_argument("--baud", type=int, help="baud rate for the rate estimate (default: the rig's)")
    cv = sub.add_parser("convention", help="draw the joint-angle convention")
    cv.add_argument("--plot", type=Path, required=True, help="output PNG")
    ne = sub.add_parser("neutral", help="neutral standing pose of a clip")
    ne.add_argument("bvh", type=Path)
    fk = sub.add_parser("fake", help="run a fake servo controller on a pty")
    fk.add_argument("--protocol", choices=sorted(BUSES), required=True)
    fk.add_argument("--rig", type=Path, help="take the servo ids from this rig (default 0..11 / 1..12)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"play": _play, "check": _check, "convention": _convention,
                "neutral": _neutral, "fake": _fake}[args.verb](args)
    except (RigError, BvhError, BusError, ValueError) as e:
        return _fail(str(e))
    except FileNotFoundError as e:
        return _fail(f"no such file: {e.filename}")
    except OSError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


def _fail(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def _play(args) -> int:
    from drivers.play import PlayLog, RealClock, SimClock, play, summary
    if args.port is None and not args.dry_run:
        return _fail("--port is required unless --dry-run is given")
    if args.rate is not None and not 0 < args.rate <= 1000:
        return _fail(f"--rate must be in (0, 1000]; got {args.rate:g}")
    rig = load_rig(args.rig)
    motion = load_dog_bvh(args.bvh)
    if motion.n_frames < 2:
        return _fail(f"{args.bvh}: needs at least 2 frames; got {motion.n_frames}")
    angles = DogMotionAngles(motion).servo_angles()                  # (F, 12)
    clock = SimClock() if args.dry_run else RealClock()
    bus = make_bus(rig, args.port, args.protocol, baud=args.baud, rate_hz=args.rate,
                   dry_run=args.dry_run, clock=clock.now)
    link_hz = bus.baud / 10.0 / update_sizes(rig, bus.protocol)[1]
    if bus.rate_hz > link_hz:
        print(f"{PROG}: warning: rate {bus.rate_hz:g} Hz exceeds what {bus.protocol} can carry "
              f"at {bus.baud} baud ({link_hz:.0f} Hz); writes will back up", file=sys.stderr)
    # `kill` / a service stop gets the same safe stop as Ctrl-C
    old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
    t_start = time.monotonic()
    log = None
    try:
        with bus:
            log = play(angles, motion.fps, bus, clock, fast=args.fast,
                       progress=sys.stderr.isatty() or not args.dry_run)
    finally:
        # written even on a crash or Ctrl-C, after the safe stop
        if log is not None or bus.stats.updates:
            res = summary(bus, log or PlayLog(interrupted=True), motion.n_frames, motion.fps,
                          time.monotonic() - t_start)
            if args.json:
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(res, indent=2) + "\n")
            print(f"{PROG}: {res['updates']} updates, {res['bytes_per_update']} B/update, "
                  f"max {res['max_rate_hz']:.0f} Hz at {res['baud']} baud, "
                  f"{res['clamped']} clamped, {res['dropped']} dropped, {res['port_errors']} port errors"
                  + (" (interrupted)" if res["interrupted"] else ""), file=sys.stderr)
        signal.signal(signal.SIGTERM, old_term)
    if args.plot and log is not None and log.sent:
        from drivers.plot import plot_stream
        plot_stream(args.plot, np.array(log.times_s), np.array(log.wanted), np.array(log.sent))
    if log is not None and log.interrupted:
        return 130
    st = bus.stats
    if st.dropped or st.safe_stop_failed:
        n = len(log.times_s) if log is not None else st.updates + st.dropped
        what = f"{st.dropped} of {n} frames dropped" if st.dropped else "all frames sent"
        if st.safe_stop_failed:
            what += ", safe stop not delivered"
        print(f"{PROG}: error: {what}: port {bus.port!r} failed ({st.port_errors} port errors, "
              f"{st.reconnects} reconnects; last: {st.last_error})", file=sys.stderr)
        return EXIT_PORT_FAILED
    return 0


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def update_sizes(rig, protocol: str) -> tuple[int, int]:
    """(min, max) bytes of one 12-servo update over the neutral pose and the joint limits."""
    bus = make_bus(rig, None, protocol, dry_run=True)
    lo, hi = rig.limits_rad()
    poses = [np.zeros(len(lo)), lo, hi]
    sizes = [len(bus.encode_pose(rig.angles_to_units(a))) for a in poses]
    return min(sizes), max(sizes)


def _check(args) -> int:
    rig = load_rig(args.rig)
    baud = args.baud or rig.baud
    print(f"{rig.source}: rig '{rig.name}', protocol {rig.protocol}, units {rig.units}, "
          f"rate {rig.rate_hz:g} Hz, slew {rig.max_speed_deg_s:g} deg/s, OK")
    print(f"{'servo':26s} {'id':>3s} {'neutral':>8s} {'dir':>4s} {'min_deg':>8s} {'max_deg':>8s} "
          f"{'units/deg':>9s}")
    for s in rig.servos:
        print(f"{s.name:26s} {s.id:3d} {s.neutral:8.1f} {s.direction:4d} {s.min_deg:8.1f} "
              f"{s.max_deg:8.1f} {s.units_per_deg:9.3f}")
    print(f"one 12-servo update at {baud} baud (8N1, 10 bits per byte):")
    for name, cls in BUSES.items():
        if cls.units != rig.units:
            continue
        try:
            lo, hi = update_sizes(rig, name)
        except BusError as e:
            print(f"  {name:10s} not usable with this rig: {e}")
            continue
        size = f"{lo} B" if lo == hi else f"{lo}..{hi} B"
        print(f"  {name:10s} {size:>10s}  max {baud / 10.0 / hi:7.1f} Hz")
    return 0


def _convention(args) -> int:
    from drivers.plot import plot_convention
    args.plot.parent.mkdir(parents=True, exist_ok=True)
    plot_convention(args.plot)
    print(f"{PROG}: wrote {args.plot}", file=sys.stderr)
    return 0


def _neutral(args) -> int:
    deg = neutral_from_motion(load_dog_bvh(args.bvh))
    for n, d in zip(SERVO_NAMES, deg):
        print(f"{n:26s} {d:+7.1f} deg")
    return 0


def _fake(args) -> int:
    from drivers.fake import FakeServo
    ids = list(load_rig(args.rig).ids) if args.rig else \
        list(range(1, 13) if args.protocol == "dynamixel" else range(12))
    with FakeServo(args.protocol, ids) as fake:
        print(f"{PROG}: fake {args.protocol} controller on {fake.path} (Ctrl-C to stop)", flush=True)
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        received, cmds = fake.snapshot()
    print(f"{PROG}: received {len(received)} bytes, {len(cmds)} commands", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
