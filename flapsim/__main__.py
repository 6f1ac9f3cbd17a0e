"""``python -m flapsim``: the command line (see flapsim.cli)."""

import sys

from .cli import main

sys.exit(main())
