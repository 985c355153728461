import sys
from pathlib import Path

# shared test helpers (e2e_oracle) live in tests/: make them importable from every test folder
_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)
