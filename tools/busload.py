"""Print the worst-case and nominal CAN bus load of dbc/amt.dbc per message and in total.

Exit 0 if the worst-case cyclic load (every frame at 135 bits) is within the limit, 1 if over it, 2 for an
unreadable/invalid DBC.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hilbus.bus.codec import DEFAULT_DBC, DbcError
from hilbus.bus.load import LOAD_LIMIT, bus_load, format_bus_load


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dbc", type=Path, default=DEFAULT_DBC, help="DBC file (default: %(default)s)")
    parser.add_argument("--bitrate", type=int, default=None, help="bit/s (default: the DBC's Baudrate attribute)")
    parser.add_argument("--limit", type=float, default=LOAD_LIMIT * 100, help="worst-case limit in %% (default 50)")
    args = parser.parse_args(argv)
    try:
        load = bus_load(args.dbc, args.bitrate)
    except DbcError as exc:
        print(f"busload: {exc}", file=sys.stderr)
        return 2
    print(format_bus_load(load, args.limit / 100))
    return 0 if load.cyclic_all_135 <= args.limit / 100 else 1


if __name__ == "__main__":
    sys.exit(main())
