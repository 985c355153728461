"""``python -m ecu``: the ``ecu`` command (``ecu.cli``)."""

import sys

from ecu.cli import main

sys.exit(main())
