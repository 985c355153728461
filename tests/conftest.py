"""The whole suite's SecOC key: the contract authenticates the ECU's commands (docs/secoc.md), so every
codec needs one. A random key per test session, in the environment, where node subprocesses find it too."""

from __future__ import annotations

import os

from hilbus.bus.secoc import KEY_ENV, new_key_hex

os.environ.setdefault(KEY_ENV, new_key_hex())
