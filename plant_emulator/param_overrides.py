"""Plant variants without editing files: override single parameters by their dotted name.

Keys are ``section.field`` (``vehicle.mass_kg``) or ``clutch.wear.<wear>.field`` (``clutch.wear.high.t_max_nm``),
the names of :mod:`plant_emulator.params`. A scenario's ``[plant]`` table holds them as quoted keys
(``"vehicle.mass_kg" = 1600``); the CLIs take ``--set vehicle.mass_kg=1600`` (the value in TOML syntax:
``1600``, ``true``, ``[1.0, 2.0]``). Each value is checked, and a bad one raises :class:`OverrideError`
(a ValueError) with one line ``<where>: <key>: <what is wrong>; <fix>``:

- the name: unknown section, field or wear curve (the closest names are suggested);
- the type: a float field takes a number, an int field an integer, a bool field ``true``/``false``, a list
  field a list of numbers of the SAME length as the current one (table shapes stay as packed);
- the range: every number finite; then by the field's unit suffix, ``> 0`` where a zero divides or is
  unphysical (masses ``_kg``, inertias ``_kgm2``, areas ``_m2``, volumes ``_m3``, densities ``_kg_m3``,
  gravity ``_m_s2``, the step ``substep_s``, radii, ratios, gains and stiffnesses the kernel divides by:
  :data:`POSITIVE`), ``>= 0`` for every other field (lengths ``_m``, times ``_s``, stiffnesses, dampings,
  torques, forces, pressures, speeds, currents, and the unitless coefficients f0, Cd, phi, C_v), free sign
  only for :data:`SIGNED` (drag torque, the wear-shift sign, the grade, which must stay within +-pi/2);
  ``efficiency`` and ``air_fraction`` in [0, 1]; the fields of :data:`PLAUSIBLE_MAX` (the line pressure)
  below a physical upper bound; the abscissa of a table (its first column) strictly increasing. Relations
  between fields (idle above stall speed, the kiss point inside the stroke) are not checked: each key is
  checked on its own.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import tomllib
from collections.abc import Mapping
from typing import Any

from .params import SECTIONS, ClutchParams, PlantParams, WearParams, slot_of

#: Fields with no sign constraint (grade: within +-pi/2).
SIGNED = frozenset({"drag_torque_nm", "wear_shift_sign", "grade_rad"})
#: Unit suffixes that must be > 0.
POSITIVE_SUFFIXES = ("_kg", "_kgm2", "_m2", "_m3", "_kg_m3", "_m_s2")
#: Further fields that must be > 0 (the kernel divides by them, or zero has no physical meaning).
POSITIVE = frozenset(
    {
        "wheel_radius_m",
        "r_eff_m",
        "substep_s",
        "driveline_substep_ratio",
        "gear_ratios",
        "final_drive",
        "lever_ratio",
        "mu",
        "static_to_kinetic",
        "solenoid_gain_n_a",
        "spool_spring_n_m",
        "oil_bulk_modulus_pa",
        "air_polytropic",
        "span_m",
        "t_max_nm",
    }
)
UNIT_INTERVAL = frozenset({"efficiency", "air_fraction"})
#: Upper bounds beyond which a value describes no part of this car (the sign checks alone let them through).
#: The actuator's supply: 350 bar is the rating of industrial hydraulics; clutch actuators run at 20-60 bar.
PLAUSIBLE_MAX = {"line_pressure_pa": 3.5e7}


def add_set_option(parser: argparse.ArgumentParser | argparse._ArgumentGroup, note: str = "") -> None:
    """The ``--set KEY=VALUE`` option (repeatable, into ``args.overrides``) as every command spells it; ``note``
    ends its help (what the command does with the values)."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        dest="overrides",
        help="override one plant parameter, e.g. --set vehicle.mass_kg=1600 or --set clutch.wear.high.t_max_nm=700 "
        f"(VALUE in TOML syntax; repeatable; applied after the scenario's [plant] table{note}; see docs/plant.md)",
    )


class OverrideError(ValueError):
    """A bad override: one line naming the source, the key, what is wrong and the fix."""


def parse_set(items: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``--set KEY=VALUE`` strings to a mapping (VALUE in TOML syntax; a bare word is kept as a string, so
    the type check names it). Later items win. OverrideError on an item without ``=``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise OverrideError(f"--set: {item!r}: not KEY=VALUE; write e.g. --set vehicle.mass_kg=1600")
        try:
            out[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = text
    return out


def _suggest(name: str, choices: list[str], prefix: str = "") -> str:
    """The closest of ``choices`` to ``name`` (with ``prefix``: the full dotted keys), else all of them."""
    close = difflib.get_close_matches(name, choices, n=3, cutoff=0.5)
    if close:
        return f"did you mean {', '.join(prefix + c for c in close)}?"
    return f"use one of {', '.join(choices)}"


def _convert(val: Any, kind: str, current: Any, err: Any) -> Any:
    """``val`` as the field's type (``kind``: the annotation text), shaped like ``current``."""
    if kind == "bool":
        if not isinstance(val, bool):
            raise err(f"{val!r} is not a bool; give true or false")
        return val
    if kind == "int":
        if isinstance(val, bool) or not isinstance(val, (int, float)) or float(val) != int(val):
            raise err(f"{val!r} is not an integer; give a whole number")
        return int(val)
    if isinstance(current, tuple):
        if not isinstance(val, (list, tuple)) or not all(
            isinstance(e, (int, float)) and not isinstance(e, bool) for e in val
        ):
            raise err(f"{val!r} is not a list of numbers; give [{', '.join(f'{e:g}' for e in current)}]-shaped")
        if len(val) != len(current):
            raise err(f"{len(val)} values, the table has {len(current)}; give exactly {len(current)} numbers")
        return tuple(float(e) for e in val)
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise err(f"{val!r} is not a number; give a number such as {current!r}")
    return float(val)


def _check_range(name: str, value: Any, err: Any, abscissa: bool) -> None:
    if isinstance(value, bool):
        return
    vals = value if isinstance(value, tuple) else (value,)
    if not all(math.isfinite(v) for v in vals):
        raise err(f"{value!r} is not finite; give a finite number")
    if name in SIGNED:
        if name == "grade_rad" and not abs(value) < math.pi / 2:
            raise err(f"{value!r} is not within +-pi/2; give the grade as an angle, atan(percent/100)")
    elif name in UNIT_INTERVAL:
        if not all(0.0 <= v <= 1.0 for v in vals):
            raise err(f"{value!r} is outside [0, 1]; give a fraction")
    elif name in POSITIVE or name.endswith(POSITIVE_SUFFIXES):
        if not all(v > 0.0 for v in vals):
            raise err(f"{value!r} must be > 0; give a positive value")
    elif not all(v >= 0.0 for v in vals):
        raise err(f"{value!r} must be >= 0; give a non-negative value")
    top = PLAUSIBLE_MAX.get(name)
    if top is not None and any(v > top for v in vals):
        raise err(f"{value!r} is above {top:g}, which no part of this car reaches; give a value up to {top:g}")
    if abscissa and any(b <= a for a, b in zip(vals, vals[1:], strict=False)):
        raise err(f"{value!r} is not strictly increasing; give increasing table points")


def _abscissas(cls: type) -> set[str]:
    """Names of the first column of each table in section ``cls`` (must be increasing)."""
    seen: dict[str, str] = {}
    for f in dataclasses.fields(cls):
        s = slot_of(f)
        if s is not None and s.count and s.count not in seen:
            seen[s.count] = f.name
    return set(seen.values())


def _override_one(section: Any, cls: type, parts: list[str], val: Any, key: str, where: str) -> Any:
    """``section`` (an instance of ``cls``) with the field ``parts`` set; wear curves recurse."""

    def err(msg: str) -> OverrideError:
        return OverrideError(f"{where}: {key}: {msg}")

    names = [f.name for f in dataclasses.fields(cls)]
    fname = parts[0]
    if cls is ClutchParams and fname == "wear":
        wears = sorted(section.wear)
        if len(parts) != 3:
            raise err(f"a wear curve field is clutch.wear.<{'|'.join(wears)}>.<shift_m|span_m|t_max_nm>")
        if parts[1] not in section.wear:
            raise err(f"unknown wear curve {parts[1]!r}; {_suggest(parts[1], wears, 'clutch.wear.')}")
        wear = dict(section.wear)
        wear[parts[1]] = _override_one(wear[parts[1]], WearParams, parts[2:], val, key, where)
        return dataclasses.replace(section, wear=wear)
    if fname not in names:
        prefix = key[: len(key) - len(".".join(parts))]
        raise err(f"unknown field of [{_section_name(cls)}]; {_suggest(fname, names, prefix)}")
    if len(parts) != 1:
        raise err(f"{fname} has no sub-fields; write {'.'.join(key.split('.')[: -len(parts) + 1])}")
    f = next(f for f in dataclasses.fields(cls) if f.name == fname)
    value = _convert(val, str(f.type), getattr(section, fname), err)
    _check_range(fname, value, err, fname in _abscissas(cls))
    return dataclasses.replace(section, **{fname: value})


def _section_name(cls: type) -> str:
    if cls is WearParams:
        return "clutch.wear.*"
    return next(s for s, c in SECTIONS.items() if c is cls)


def apply_overrides(params: PlantParams, overrides: Mapping[str, Any], where: str) -> PlantParams:
    """``params`` with each ``"section.field": value`` of ``overrides`` applied (in order; see the module
    docstring for the names and checks). ``where`` names the source in errors (a file, ``--set``)."""
    for key, val in overrides.items():
        if isinstance(val, Mapping):
            raise OverrideError(f'{where}: {key}: a nested table; write the dotted key, e.g. "{key}.<field>" = value')
        parts = key.split(".")
        if len(parts) < 2 or not all(parts):
            raise OverrideError(f"{where}: {key}: not section.field; write e.g. vehicle.mass_kg")
        if parts[0] not in SECTIONS:
            msg = f"unknown section; {_suggest(parts[0], list(SECTIONS))}"
            raise OverrideError(f"{where}: {key}: {msg}")
        section = getattr(params, parts[0])
        new = _override_one(section, SECTIONS[parts[0]], parts[1:], val, key, where)
        params = dataclasses.replace(params, **{parts[0]: new})
    return params
