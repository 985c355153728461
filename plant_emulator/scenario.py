"""Driver / scenario: accelerator pedal over time (piecewise linear) and shift requests, either at given
times or when the engine speed exceeds a threshold in a given gear; optionally the brake pedal over time
(``[brake]``), let go by a hill-start driver as the clutch takes up (:class:`HillStart`). The shift request
is held until the gearbox has engaged the requested gear. Loaded from TOML (``plant_emulator/data/scenarios/*.toml``).

A scenario may carry a ``[transport]`` table (seed, delay_cycles, ``[[transport.rule]]``): deterministic
transport faults for the bus run, validated by :meth:`hilbus.runtime.transport_model.TransportSpec.from_mapping`
and exposed as :attr:`Scenario.transport` (None without the table). Every key and value of the file is
checked (:mod:`plant_emulator.scenario_file`): an unknown key, a wrong type or a value out of range is one
line naming the file and the key.

A scenario may carry a ``[plant]`` table of plant-parameter overrides, one quoted dotted key each
(``"vehicle.mass_kg" = 1600``, ``"clutch.wear.high.t_max_nm" = 700``; see
:mod:`plant_emulator.param_overrides`), applied when a plant is created from the scenario (after its
``grade_rad``, before any ``--set``). Nested tables (``[plant.vehicle]``, or an unquoted dotted key) are
rejected with the fix. The loader checks the names and values against the shipped parameters."""

from __future__ import annotations

import bisect
import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from hilbus.runtime.transport_model import TransportSpec
from plant_emulator import scenario_file as sf
from plant_emulator.sensors import SensorSpec


@dataclass(frozen=True, slots=True)
class ShiftRule:
    """One driver shift: from ``from_gear`` by ``direction`` (+1 up, -1 down), at ``at_time_s`` or when
    the engine speed exceeds ``above_speed_rad_s`` (or falls below ``below_speed_rad_s``) while in
    from_gear with the clutch engaged (the speed test is applied to both omega_e and omega_c, so a launch
    slip or an engine not yet pulled down after a shift does not trigger a request)."""

    from_gear: int
    direction: int = 1
    at_time_s: float | None = None
    above_speed_rad_s: float | None = None
    below_speed_rad_s: float | None = None


@dataclass(frozen=True, slots=True)
class HillStart:
    """The hill-start driver: the brake pedal is held (as the ``[brake]`` profile gives it) while the
    accelerator is pressed and the clutch takes up, and let go once the car pulls against the brake, i.e. the
    torque the driveline puts on the wheels (true half-shaft torque) reaches ``hold_fraction`` of the torque
    that holds the car on the grade (m g r_w sin(grade)); the foot comes off over ``release_time_s`` (linear),
    and the brake stays off. A driver feels that pull through the seat; the plant knows it exactly."""

    release_time_s: float = 0.3  #: s, a foot moving from the brake to rest (0.2-0.4 s, typical)
    hold_fraction: float = 1.0  #: -, of the grade's holding torque at which the driver lets go


def piecewise(ts: tuple[float, ...], vs: tuple[float, ...], t: float) -> float:
    """A pedal profile at time t [s]: piecewise linear through (ts, vs), held beyond the ends, within [0, 1]."""
    if t <= ts[0]:
        v = vs[0]
    elif t >= ts[-1]:
        v = vs[-1]
    else:
        k = bisect.bisect_right(ts, t)
        t0, t1 = ts[k - 1], ts[k]
        v = vs[k - 1] + (vs[k] - vs[k - 1]) * (t - t0) / (t1 - t0)
    return min(max(float(v), 0.0), 1.0)


@dataclass(frozen=True, slots=True)
class InitialState:
    """Where the scenario starts: vehicle speed [m/s], engaged gear, engine speed [rad/s], bearing [m]."""

    vehicle_speed_m_s: float = 0.0
    gear: int = 1
    engine_speed_rad_s: float = 83.776
    clutch_position_m: float = 0.020
    engine_running: bool = True


@dataclass(frozen=True, slots=True)
class Scenario:
    """A driver scenario: pedal profile, shift rules, duration [s], initial state, road grade [rad]."""

    name: str
    duration_s: float
    pedal_time_s: tuple[float, ...]
    pedal_value: tuple[float, ...]
    shifts: tuple[ShiftRule, ...] = ()
    initial: InitialState = field(default_factory=InitialState)
    grade_rad: float | None = None
    description: str = ""
    transport: TransportSpec | None = None  #: ``[transport]`` table: transport faults (None: no model)
    plant: tuple[tuple[str, Any], ...] = ()  #: ``[plant]`` table: (dotted key, value) overrides, in order
    sensors: SensorSpec | None = None  #: ``[sensors]`` table: the sensor models (None: plant.toml's)
    brake_time_s: tuple[float, ...] = (0.0,)  #: ``[brake]`` table: brake pedal profile (default: never used)
    brake_value: tuple[float, ...] = (0.0,)
    hill_start: HillStart | None = None  #: the hill-start driver's release of the brake (None: the profile only)
    source: str = field(default="", compare=False)  #: the file it was read from ("" if built in code)

    def pedal(self, t: float) -> float:
        """Accelerator pedal [0..1] at time t [s] (piecewise linear, held beyond the ends)."""
        return piecewise(self.pedal_time_s, self.pedal_value, t)

    def brake(self, t: float) -> float:
        """Brake pedal [0..1] of the ``[brake]`` profile at time t [s] (before any hill-start release)."""
        return piecewise(self.brake_time_s, self.brake_value, t)

    @property
    def uses_brake(self) -> bool:
        """The brake pedal is ever pressed."""
        return max(self.brake_value) > 0.0

    def pedal_hold(self) -> tuple[float, float]:
        """(t_hold [s], value): for every t >= t_hold, :meth:`pedal` (t) == value (the last point held), so a
        caller stepping in time can skip the lookup there. t_hold is +inf for a degenerate profile."""
        ts = self.pedal_time_s
        if len(ts) == 1:
            t_hold = -math.inf
        elif ts[-1] > ts[0]:
            t_hold = ts[-1]
        else:
            t_hold = math.inf
        return t_hold, min(max(float(self.pedal_value[-1]), 0.0), 1.0)


class Driver:
    """Evaluates a :class:`Scenario` against the plant's state, cycle by cycle (mutable, tiny)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._live = list(scenario.shifts)  # rules not fired yet, in scenario order (each fires once)
        self._pending: tuple[int, int] | None = None  # (direction, gear to reach)
        self.shift_request = 0
        self._release: tuple[float, float] | None = None  # hill start: (time the foot left the brake, pedal then)

    def brake(self, t: float, accel_pedal: float, wheel_drive_torque: float, hold_torque: float) -> float:
        """Brake pedal [0..1] at t [s]: the ``[brake]`` profile, let go by the hill-start driver once the
        accelerator is pressed and the driveline's torque at the wheels [N*m] reaches the fraction of the
        grade's holding torque [N*m] (:class:`HillStart`)."""
        sc = self.scenario
        b = sc.brake(t)
        hs = sc.hill_start
        if hs is None:
            return b
        if self._release is None:
            if not (b > 0.0 and accel_pedal > 0.0 and wheel_drive_torque >= hs.hold_fraction * hold_torque):
                return b
            self._release = (t, b)
        t0, b0 = self._release
        return b0 * max(0.0, 1.0 - (t - t0) / hs.release_time_s)

    def update(self, t: float, omega_e: float, gear: int, omega_c: float | None = None) -> ShiftRule | None:
        """Update the held shift request; returns the rule that fired now (if any)."""
        if self._pending is not None:
            if gear == self._pending[1]:
                self._pending = None
                self.shift_request = 0
            return None
        if omega_c is None:
            omega_c = omega_e
        for k, rule in enumerate(self._live):
            if gear != rule.from_gear:
                continue
            due = (
                (rule.at_time_s is not None and t >= rule.at_time_s)
                or (rule.above_speed_rad_s is not None and min(omega_e, omega_c) > rule.above_speed_rad_s)
                or (rule.below_speed_rad_s is not None and max(omega_e, omega_c) < rule.below_speed_rad_s)
            )
            if due:
                del self._live[k]
                self._pending = (rule.direction, rule.from_gear + rule.direction)
                self.shift_request = rule.direction
                return rule
        return None


def _hill_start(keys: dict[str, Any]) -> HillStart | None:
    """The ``[brake]`` table's hill-start driver (None without ``hill_start = true``)."""
    if not keys.get("hill_start"):
        return None
    return HillStart(**{k: v for k, v in keys.items() if k != "hill_start"})


def scenarios_dir() -> Path:
    """Folder of the shipped scenarios."""
    return Path(str(resources.files("plant_emulator") / "data" / "scenarios"))


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in scenarios_dir().glob("*.toml"))


def load_scenario(name_or_path: str | Path | Scenario = "default") -> Scenario:
    """A shipped scenario by name, or a TOML file path. Raises ValueError with a one-line message."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    p = Path(name_or_path)
    if not p.suffix:
        p = scenarios_dir() / f"{name_or_path}.toml"
    if not p.is_file():
        raise ValueError(
            f"scenario {name_or_path!r} not found: use a path or one of {', '.join(available_scenarios())}"
        )
    try:
        d = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {p} is not valid TOML ({exc})") from None
    where = f"scenario file {p}"
    sf.check_top(d, where)
    times, values = sf.pedal(d, where)
    b_times, b_values, hill = sf.brake(d, where)
    sc = Scenario(
        name=sf.text(d, "name", where, p.stem),
        duration_s=sf.duration(d, where),
        pedal_time_s=times,
        pedal_value=values,
        shifts=tuple(ShiftRule(**r) for r in sf.shifts(d, where)),
        initial=InitialState(**sf.initial(d, where)),
        grade_rad=sf.grade(d, where),
        description=sf.text(d, "description", where, ""),
        brake_time_s=b_times,
        brake_value=b_values,
        hill_start=_hill_start(hill),
    )
    if "transport" in d:  # TransportSpecError is a ValueError with a one-line message naming the file
        sc = replace(sc, transport=TransportSpec.from_mapping(d["transport"], where=str(p)))
    if "plant" in d:
        sc = replace(sc, plant=_plant_table(d["plant"], p))
    if "sensors" in d:  # SensorSpecError: a ValueError with one line naming the file and the key
        sc = replace(sc, sensors=SensorSpec.from_mapping(d["sensors"], f"scenario file {p}"))
    return replace(sc, source=str(p))


def _plant_table(table: Any, p: Path) -> tuple[tuple[str, Any], ...]:
    """The ``[plant]`` table as (key, value) pairs, checked against the shipped parameters (ValueError)."""
    from .param_file import load_params
    from .param_overrides import OverrideError, apply_overrides

    if not isinstance(table, dict):
        raise OverrideError(f'scenario file {p}: plant: not a table; write [plant] with "section.field" = value')
    for key, val in table.items():
        if isinstance(val, dict):
            inner = next(iter(val), "field")
            raise OverrideError(
                f"scenario file {p}: [plant] {key}: a nested table; quote the dotted key under [plant], "
                f'e.g. "{key}.{inner}" = ...'
            )
    apply_overrides(load_params(), table, f"scenario file {p} [plant]")
    return tuple(table.items())
