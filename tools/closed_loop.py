#!/usr/bin/env python3
"""ECU + plant closed loop in one process, no bus: the Table I KPIs (see :mod:`amt_hil.closed_loop`).

python tools/closed_loop.py --scenario default --clutch new [--nominal-offset-mm 2] [--csv run.csv]
"""

from amt_hil.closed_loop import main

if __name__ == "__main__":
    raise SystemExit(main())
