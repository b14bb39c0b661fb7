"""``python -m rosebot.sim.cli``: the ``rosebot`` command."""

import sys

from rosebot.sim.cli import main

sys.exit(main())
