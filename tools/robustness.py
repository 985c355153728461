#!/usr/bin/env python3
"""The robustness matrix: one calibration against cars and sensors it was not tuned on (see :mod:`amt_hil.robustness`).

python tools/robustness.py [--only PATTERN] [--jobs N] [--list]
"""

from amt_hil.robustness import main

if __name__ == "__main__":
    raise SystemExit(main())
