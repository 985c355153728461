"""The scenario file's own tables checked before a :class:`plant_emulator.scenario.Scenario` is built from
them: every key known, every value of its type, finite and in its range, so that a bad file is one line
naming the file, the key and the fix (a ``ValueError``; the commands turn it into exit 2), never a
traceback or a silently odd drive. The ``[transport]``, ``[plant]`` and ``[sensors]`` tables have their
own checks (transport_model, param_overrides, sensors)."""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

TOP_KEYS = (
    "name",
    "description",
    "duration_s",
    "grade_rad",
    "initial",
    "pedal",
    "brake",
    "shift",
    "transport",
    "plant",
    "sensors",
)
_INITIAL = {  # key -> (kind, lo, hi): the car's start state
    "vehicle_speed_m_s": ("number", -70.0, 70.0),  # m/s, either way (a car rolling back on a grade)
    "gear": ("gear", 0, 5),
    "engine_speed_rad_s": ("number", 0.0, 733.0),  # rad/s, up to the engine's 7000 rpm
    "clutch_position_m": ("number", 0.0, 0.03),  # m, the bearing's travel (DBC BearingPosition 0-30 mm)
    "engine_running": ("bool", None, None),
}
_SHIFT = {
    "from_gear": ("gear", 1, 5),
    "direction": ("direction", -1, 1),
    "at_time_s": ("number", 0.0, math.inf),
    "above_speed_rad_s": ("number", 0.0, math.inf),
    "below_speed_rad_s": ("number", 0.0, math.inf),
}
MAX_GEAR = 5


class ScenarioError(ValueError):
    """A scenario file is invalid; the message is one line naming the file, the key and the fix."""


def _unknown(where: str, key: str, known: tuple[str, ...] | list[str]) -> ScenarioError:
    near = difflib.get_close_matches(key, known, n=1)
    hint = f"did you mean {near[0]}?" if near else f"use one of {', '.join(known)}"
    return ScenarioError(f"{where}: {key}: unknown key; {hint}")


def _value(where: str, key: str, v: Any, kind: str, lo: Any, hi: Any) -> Any:
    """``v`` checked against its kind and range; returns it as float, int or bool."""
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where}: {key}: {v!r} is not true or false")
        return v
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(f"{where}: {key}: {v!r} is not a number")
    if kind in ("gear", "direction"):
        if not isinstance(v, int) and not (isinstance(v, float) and v.is_integer()):
            raise ScenarioError(f"{where}: {key}: {v!r} is not a whole number")
        v = int(v)
        if kind == "direction" and v not in (-1, 1):
            raise ScenarioError(f"{where}: {key}: {v} must be 1 (up) or -1 (down)")
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ScenarioError(f"{where}: {key}: {v!r} is outside [{lo}, {hi}]")
    return float(v) if kind == "number" else v


def _table(where: str, d: Any, spec: dict[str, tuple[str, Any, Any]]) -> dict[str, Any]:
    if not isinstance(d, Mapping):
        raise ScenarioError(f"{where}: not a table")
    out = {}
    for key, v in d.items():
        if key not in spec:
            raise _unknown(where, key, list(spec))
        out[key] = _value(where, key, v, *spec[key])
    return out


def check_top(d: Mapping[str, Any], where: str) -> None:
    """Only known top-level keys, and the required ones present."""
    for key in d:
        if key not in TOP_KEYS:
            raise _unknown(where, key, TOP_KEYS)
    for key in ("duration_s", "pedal"):
        if key not in d:
            raise ScenarioError(f"{where}: {key}: missing; add it (see plant_emulator/data/scenarios/default.toml)")


def duration(d: Mapping[str, Any], where: str) -> float:
    """The run's length [s]: a finite number > 0."""
    v = d["duration_s"]
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
        raise ScenarioError(f"{where}: duration_s: {v!r} must be a finite number of seconds > 0, e.g. 45.0")
    return float(v)


def grade(d: Mapping[str, Any], where: str) -> float | None:
    """The road grade [rad], within (-pi/2, pi/2), or None."""
    if "grade_rad" not in d:
        return None
    return _value(where, "grade_rad", d["grade_rad"], "number", -1.5, 1.5)  # rad, a grade of +-1410 %


_HILL_START = {  # [brake] keys of the hill-start driver (plant_emulator.scenario.HillStart)
    "hill_start": ("bool", None, None),
    "release_time_s": ("number", 1e-3, 10.0),  # s, the foot coming off the brake
    "hold_fraction": ("number", 0.0, 10.0),  # -, of the grade's holding torque
}


def pedal(d: Mapping[str, Any], where: str) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(time_s, value): as many of each, at least one, times >= 0 and never decreasing, values in [0, 1]."""
    return _profile(d["pedal"], f"{where} [pedal]", "pedal", ())


def brake(d: Mapping[str, Any], where: str) -> tuple[tuple[float, ...], tuple[float, ...], dict[str, Any]]:
    """The optional ``[brake]`` table: the brake pedal's (time_s, value) as the accelerator's, and the
    hill-start driver's keys checked (empty without them). No table: the brake is never used."""
    if "brake" not in d:
        return (0.0,), (0.0,), {}
    w = f"{where} [brake]"
    b = d["brake"]
    times, values = _profile(b, w, "brake", tuple(_HILL_START))
    hill = _table(w, {k: v for k, v in b.items() if k in _HILL_START}, _HILL_START)
    extra = [k for k in hill if k != "hill_start"]
    if extra and not hill.get("hill_start", False):
        key = extra[0]
        raise ScenarioError(f"{w}: {key}: only the hill-start driver uses it; add hill_start = true or remove it")
    return times, values, hill


def _profile(p: Any, w: str, name: str, extra: tuple[str, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A pedal's (time_s, value) table checked; ``extra``: further keys the table may hold."""
    if not isinstance(p, Mapping):
        raise ScenarioError(f"{w}: not a table; write [{name}] with time_s = [...] and value = [...]")
    known = ("time_s", "value", *extra)
    for key in p:
        if key not in known:
            raise _unknown(w, key, known)
    ts, vs = p.get("time_s"), p.get("value")
    if not isinstance(ts, list) or not isinstance(vs, list) or not ts or len(ts) != len(vs):
        raise ScenarioError(f"{w}: time_s and value must be lists of the same length, at least one point")
    times = tuple(_value(w, f"time_s[{i}]", t, "number", 0.0, math.inf) for i, t in enumerate(ts))
    values = tuple(_value(w, f"value[{i}]", v, "number", 0.0, 1.0) for i, v in enumerate(vs))
    for i in range(1, len(times)):
        if times[i] < times[i - 1]:
            raise ScenarioError(
                f"{w}: time_s[{i}] = {times[i]} comes before time_s[{i - 1}] = {times[i - 1]}; sort them"
            )
    return times, values


def initial(d: Mapping[str, Any], where: str) -> dict[str, Any]:
    """The ``[initial]`` table checked (absent keys keep their defaults)."""
    return _table(f"{where} [initial]", d.get("initial", {}), _INITIAL)


def shifts(d: Mapping[str, Any], where: str) -> list[dict[str, Any]]:
    """The ``[[shift]]`` rules checked: a gear to go from, a gear to go to, at least one trigger."""
    rules = d.get("shift", [])
    if not isinstance(rules, list):
        raise ScenarioError(f"{where}: shift: write each rule as a [[shift]] table")
    out = []
    for i, rule in enumerate(rules):
        w = f"{where} [[shift]] {i}"
        r = _table(w, rule, _SHIFT)
        if "from_gear" not in r:
            raise ScenarioError(f"{w}: from_gear: missing; name the gear the shift starts in")
        to = r["from_gear"] + r.get("direction", 1)
        if not 1 <= to <= MAX_GEAR:
            raise ScenarioError(
                f"{w}: from_gear {r['from_gear']} and direction {r.get('direction', 1)} go to gear {to}"
            )
        if not any(k in r for k in ("at_time_s", "above_speed_rad_s", "below_speed_rad_s")):
            raise ScenarioError(f"{w}: no trigger; give at_time_s, above_speed_rad_s or below_speed_rad_s")
        out.append(r)
    return out


def text(d: Mapping[str, Any], key: str, where: str, default: str) -> str:
    v = d.get(key, default)
    if not isinstance(v, str):
        raise ScenarioError(f"{where}: {key}: {v!r} is not a string")
    return v
