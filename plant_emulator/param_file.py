"""Reading the plant parameters from TOML (``plant_emulator/data/plant.toml`` ships with the package) into the
dataclasses of :mod:`plant_emulator.params`: every key present, none unknown, each of its field's type."""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from .params import SECTIONS, ClutchParams, PlantParams, WearParams


def _value(v: Any, kind: str) -> Any:
    """One TOML value as the field's type (``kind`` is the annotation's text); ValueError/TypeError if not."""
    if isinstance(v, list):
        return tuple(float(e) for e in v)
    if kind == "bool":
        if not isinstance(v, bool):
            raise ValueError
        return v
    if kind == "int":
        return int(v)
    return float(v)


def _build(cls: type, table: dict[str, Any], where: str) -> Any:
    """An instance of the section dataclass ``cls`` from its TOML table (``where`` names it in errors)."""
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields if f.name != "wear"]
    missing = [n for n in names if n not in table]
    extra = [k for k in table if k not in names and not (cls is ClutchParams and k == "wear")]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")
    if extra:
        raise ValueError(f"{where}: unknown key(s) {', '.join(extra)}")
    types = {f.name: str(f.type) for f in fields}
    kw = {}
    for n in names:
        try:
            kw[n] = _value(table[n], types[n])
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {n} = {table[n]!r} has the wrong type (expected {types[n]})") from None
    if cls is ClutchParams:
        wear = table.get("wear", {})
        kw["wear"] = {k: _build(WearParams, v, f"{where}.wear.{k}") for k, v in wear.items()}
        if "new" not in kw["wear"]:
            raise ValueError(f"{where}: [clutch.wear.new] is required")
    return cls(**kw)


def default_params_path() -> Path:
    """Path of the shipped parameter file."""
    return Path(str(resources.files("plant_emulator") / "data" / "plant.toml"))


def load_params(path: str | Path | None = None) -> PlantParams:
    """Load and validate a parameter TOML (default: the shipped one). Raises ValueError with one line."""
    p = Path(path) if path is not None else default_params_path()
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"parameter file {p} not found: give an existing TOML path") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"parameter file {p} is not valid TOML ({exc})") from None
    missing = [s for s in SECTIONS if s not in data]
    if missing:
        raise ValueError(f"parameter file {p}: missing section(s) [{'], ['.join(missing)}]")
    secs = {s: _build(cls, data[s], f"{p.name} [{s}]") for s, cls in SECTIONS.items()}
    return PlantParams(**secs, source=str(p))
