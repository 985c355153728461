"""What reproduces a run: DBC hash, scenario, calibration, mode, seed, versions, git commit, bus spec.

Every node run writes this as JSON into its log folder (``runinfo.json`` beside the log or report),
so a run can be repeated exactly (lockstep runs are bit-identical for identical inputs).
"""

from __future__ import annotations

import hashlib
import json
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

RUNINFO_NAME = "runinfo.json"
_PACKAGE = "amt-hil"


def sha256_file(path: str | Path) -> str | None:
    """sha256 hex digest of a file, or None if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def package_version() -> str | None:
    """Installed version of this project (``amt-hil``), None when not installed."""
    try:
        return metadata.version(_PACKAGE)
    except metadata.PackageNotFoundError:
        return None


def git_commit(start: Path | None = None) -> str | None:
    """The checkout's HEAD commit (``-dirty`` appended if the tree has local changes), else None."""
    cwd = start or Path(__file__).resolve().parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "") if head else None


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("python-can", "cantools", "autosar-e2e", "numpy", "numba"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


@dataclass(frozen=True)
class FileRef:
    """A named input (scenario, calibration, DBC): how it was asked for, the file used and its hash."""

    spec: str | None
    path: str | None = None
    sha256: str | None = None

    @classmethod
    def of(cls, spec: str | None, path: str | Path | None = None) -> FileRef:
        """Reference ``spec`` (a name or a path); hash ``path`` (or ``spec`` if it is a file)."""
        candidate = Path(path) if path is not None else (Path(spec) if spec else None)
        if candidate is not None and candidate.is_file():
            return cls(spec=spec, path=str(candidate.resolve()), sha256=sha256_file(candidate))
        return cls(spec=spec, path=str(candidate) if path is not None else None)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"spec": self.spec, "path": self.path, "sha256": self.sha256}


@dataclass(frozen=True)
class RunInfo:
    """Everything needed to repeat a run (written as JSON)."""

    node: str  #: "ECU" or "PLANT"
    mode: str  #: "lockstep" or "realtime"
    bus: str  #: bus spec as given on the command line
    dbc: FileRef
    scenario: FileRef | None = None
    calibration: FileRef | None = None
    clutch: str | None = None
    seed: int | None = None
    argv: list[str] = field(default_factory=lambda: list(sys.argv))
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready dict, with versions, git commit, host and start time added."""

        def ref(r: FileRef | None) -> dict[str, Any] | None:
            return None if r is None else r.as_dict()

        return {
            "node": self.node,
            "mode": self.mode,
            "bus": self.bus,
            "dbc": ref(self.dbc),
            "scenario": ref(self.scenario),
            "calibration": ref(self.calibration),
            "clutch": self.clutch,
            "seed": self.seed,
            "argv": self.argv,
            "package_version": package_version(),
            "git_commit": git_commit(),
            "versions": _versions(),
            "host": {
                "system": platform.system(),
                "release": platform.release(),
                "machine": platform.machine(),
                "node": platform.node(),
            },
            "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            **({"extra": self.extra} if self.extra else {}),
        }


def write_runinfo(folder: str | Path, info: RunInfo, name: str | None = None) -> Path:
    """Write ``info`` as JSON into ``folder`` (created if needed); returns the file path.

    ``name`` defaults to ``runinfo.json``; a node sharing a folder with another uses e.g.
    ``runinfo-ecu.json``.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / (name or RUNINFO_NAME)
    path.write_text(json.dumps(info.as_dict(), indent=2, sort_keys=False) + "\n")
    return path
