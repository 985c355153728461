"""``python -m plant_emulator``: the ``plant-emulator`` command (``plant_emulator.cli``)."""

import sys

from plant_emulator.cli import main

sys.exit(main())
