#!/usr/bin/env python3
"""The main job: ECU and plant as two processes on the host-local udp bus (see :mod:`amt_hil.hil_run`).

python tools/hil_run.py [--scenario launch_1_2] [--out runs/quick]
"""

from amt_hil.hil_run import main

if __name__ == "__main__":
    raise SystemExit(main())
