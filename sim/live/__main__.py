"""``python -m sim.live`` is ``t2f-live``."""
import sys

from sim.live.cli import main

sys.exit(main())
