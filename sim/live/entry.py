"""The ``t2f-live`` entry point: imports the app, then runs it.

Loading OpenCV, torch, MuJoCo and the networks takes a second or more; a Ctrl-C (or SIGTERM)
in that second arrives before the app has installed its handlers.  Here it ends the command
as any other stop does, one line and exit 130 (143), instead of an import traceback.
"""
from __future__ import annotations

import signal
import sys


class _Terminated(Exception):
    pass


def main() -> int:
    def _term(signum, frame):
        raise _Terminated
    previous = signal.signal(signal.SIGTERM, _term)
    try:
        from sim.live.cli import main as live_main
    except (KeyboardInterrupt, _Terminated) as e:
        print("t2f-live: stopped while starting; nothing was written", file=sys.stderr)
        return 143 if isinstance(e, _Terminated) else 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    return live_main()


if __name__ == "__main__":
    sys.exit(main())
