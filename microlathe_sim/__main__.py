"""``python -m microlathe_sim``: the ``microlathe`` command."""

import sys

from microlathe_sim.cli import main

sys.exit(main())
