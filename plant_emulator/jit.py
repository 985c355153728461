"""Conditional Numba decorator: ``PLANT_EMULATOR_JIT=0`` runs the very same functions as plain Python.

Compiled kernels are cached on disk in a folder named after a hash of the package's sources. Numba alone
would reuse a function's cached code while only its own file is unchanged, missing edits to the functions
it calls in other modules and to the index constants it froze (the parameter slots are generated from
``params.py``); the hash makes any edit to ``plant_emulator/*.py`` compile afresh.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from typing import TypeVar, cast

F = TypeVar("F", bound=Callable)

JIT_ENABLED: bool = os.environ.get("PLANT_EMULATOR_JIT", "1").strip().lower() not in ("0", "false", "no", "off")


def _cache_dir() -> str:
    """Where compiled kernels are cached: $NUMBA_CACHE_DIR if set, else a per-user folder. Not the package's
    __pycache__: the source tree is shared (e.g. with the vcan VM), and a shared-filesystem writer has been
    seen to leave truncated cache files there, which Numba then fails to load."""
    return os.environ.get("NUMBA_CACHE_DIR") or os.path.join(os.path.expanduser("~"), ".cache", "amt-hil-numba")


def _sources_key() -> str:
    """Short hash of the package's Python sources (names and contents): the cache folder's name."""
    here = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for name in sorted(n for n in os.listdir(here) if n.endswith(".py")):
        h.update(name.encode() + b"\0")
        with open(os.path.join(here, name), "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


def _drop_truncated_cache_files(folder: str) -> None:
    """Delete zero-length Numba cache files (left by an interrupted writer; Numba would otherwise fail to
    unpickle them instead of recompiling)."""
    for root, _dirs, names in os.walk(folder):
        for name in names:
            if name.endswith((".nbi", ".nbc")):
                path = os.path.join(root, name)
                try:
                    if os.path.getsize(path) == 0:
                        os.remove(path)
                except OSError:
                    pass


if JIT_ENABLED:
    import numba as _numba

    _CACHE_DIR = os.path.join(_cache_dir(), _sources_key())
    _numba.config.CACHE_DIR = _CACHE_DIR  # type: ignore[attr-defined]
    _drop_truncated_cache_files(_CACHE_DIR)
    _drop_truncated_cache_files(os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__"))

    def jit(fn: F) -> F:
        """Compile ``fn`` in nopython mode with an on-disk cache (no-op when the JIT is disabled)."""
        return cast(F, _numba.njit(cache=True, error_model="numpy")(fn))

    def jit_inline(fn: F) -> F:
        """:func:`jit`, and inlined into its callers at the Numba IR level (small hot leaf functions: no call,
        no array-argument marshalling or reference counting per evaluation)."""
        return cast(F, _numba.njit(cache=True, error_model="numpy", inline="always")(fn))
else:

    def jit(fn: F) -> F:
        """JIT disabled: return ``fn`` unchanged so tests can compare both paths."""
        return fn

    jit_inline = jit
