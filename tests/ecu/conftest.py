import sys
from pathlib import Path

# tools/ (the bench) is not an installed package: make the repository root importable for the closed-loop tests
_ROOT = str(Path(__file__).resolve().parents[2])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)
