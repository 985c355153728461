"""ECU calibration: frozen dataclasses loaded from a TOML file (``ecu/data/calibration.toml``).

An ECU keeps its gains, limits and nominal model as a calibration data set; this module is that
data set's schema. Every field is SI; per-gear tables are tuples of five values (gears 1..5).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, TypeVar

from hilbus.contract.mapping import MM_PER_M, RPM_PER_RAD_S
from hilbus.contract.messages import ACTUATION, CLUTCH_LOOP, SPEEDS
from hilbus.contract.needs import SIGNAL_NEEDS
from hilbus.contract.signals import N_GEARS

DEFAULT_PATH = Path(__file__).parent / "data" / "calibration.toml"


class CalibrationError(ValueError):
    """The calibration file is missing, malformed or inconsistent (message says which field)."""


@dataclass(frozen=True, slots=True)
class Cycle:
    dt: float  #: s, base cycle
    slow_every: int  #: base cycles per slow task: gear/synchro/driver inputs sampled, gearbox command computed


@dataclass(frozen=True, slots=True)
class Model:
    """Nominal design model, eqs. (8)-(11) and (12)-(15)."""

    J_e: float  #: kg*m^2, engine inertia (eq. 8, 24)
    gear_ratios: tuple[float, ...]  #: -, i_g for gears 1..5
    final_drive: float  #: -, i_d
    J_clutch_side: tuple[float, ...]  #: kg*m^2, J_c + J_eq + J_w/(i_g i_d)^2 per gear (eq. 9-10)
    J_sync: tuple[float, ...]  #: kg*m^2, J_c + J_eq per gear (eqs. 13-14)
    road_load_c0: float  #: N*m at the wheels
    road_load_c2: float  #: N*m*s^2/rad^2 at the wheels


@dataclass(frozen=True, slots=True)
class Engine:
    omega_idle: float  #: rad/s
    omega_min: float  #: rad/s, no-kill limit (eq. 20)
    omega_ref_floor: float  #: rad/s, lowest planned engine-speed reference
    drag_omega: tuple[float, ...]  #: rad/s, closed-throttle (drag) torque table
    drag_torque: tuple[float, ...]  #: N*m (negative)
    full_load_omega: tuple[float, ...]  #: rad/s
    full_load_torque: tuple[float, ...]  #: N*m
    pedal_breakpoints: tuple[float, ...]  #: -, pedal position 0..1
    pedal_fraction: tuple[float, ...]  #: -, share of the span drag..full load asked for at each breakpoint
    engaged_torque_rate: tuple[float, ...]  #: N*m/s per gear
    handover_time: float  #: s, ENGAGED: smoothstep hand-over of T_e^ref from lock-up to the pedal map


@dataclass(frozen=True, slots=True)
class Clutch:
    x: tuple[float, ...]  #: m, ascending (increasing = opening)
    torque: tuple[float, ...]  #: N*m, non-increasing in x
    kiss_initial: float  #: m, kiss-point estimate x_c bar before any learning
    engaged_travel: float  #: m, engaged position = kiss point - engaged_travel
    open_margin: float  #: m, open position = kiss point + open_margin
    open_detect: float  #: m, the clutch counts as open this far past the kiss point
    torque_ref_max: float  #: N*m, largest T_c^ref


@dataclass(frozen=True, slots=True)
class Estimator:
    tau: float  #: s, dirty-derivative time constant (eq. 24)


@dataclass(frozen=True, slots=True)
class KissPoint:
    threshold: float  #: N*m, T_c hat - bias above which torque counts as seen (eq. 24)
    debounce: int  #: cycles above the threshold for one observation
    bias_tau: float  #: s, filter of the T_c hat bias measured with the clutch open
    gain: float  #: -, in (0, 1]: share of the observed kiss-point error taken per engagement
    max_step: float  #: m
    settled_step: float  #: m, largest deviation of an observation from the estimate once it has settled ...
    settled_after: int  #: ... after this many observations
    x_min: float  #: m
    x_max: float  #: m


@dataclass(frozen=True, slots=True)
class PositionLoop:
    kp: float  #: A/m; 0 <= kp < (i_max - i_min) / 1 um of position (1.6e6; gain_limits)
    ki: float  #: A/(m*s); 0 <= ki < kp's limit / dt (1.6e9)
    i_null: float  #: A
    i_min: float  #: A
    i_max: float  #: A
    v_ff: float  #: A/(m/s)
    saturation_time: float  #: s


@dataclass(frozen=True, slots=True)
class EngineLag:
    """Identification of the engine's torque-response lag (ecu/engine_lag.py)."""

    nominal_s: float  #: s, the engine supplier's torque-response time constant
    min_s: float  #: s, plausibility range of the estimate ...
    max_s: float  #: s, ... (the supplier's tolerance with margin)
    memory_s: float  #: s, forgetting time of the fit
    prior_cycles: float  #: -, weight of the nominal value, in cycles of `excitation`
    excitation: float  #: N*m, request step the prior weight is counted in
    min_step: float  #: N*m, smallest |request - reported torque| a cycle must show to be used
    crossover_lag: float  #: -, engine-speed loop crossover (rad/s) times the lag (s) at most this


@dataclass(frozen=True, slots=True)
class ReportLag:
    """Identification of the engine torque report's lag behind the delivered torque (ecu/report_lag.py)."""

    nominal_s: float  #: s, the lag assumed until the ECU has seen the engine with the clutch open
    max_s: float  #: s, plausibility limit of the estimate
    memory_s: float  #: s, forgetting time of the fit, counted in fitted (open-clutch) cycles
    prior_cycles: float  #: -, weight of the nominal value, in cycles of `excitation`
    excitation: float  #: N*m/s, torque slope the prior weight is counted in
    settle_s: float  #: s, an open clutch is fitted only after this long (the residual of T_c has decayed)


@dataclass(frozen=True, slots=True)
class EngineSpeedLoop:
    kp: tuple[float, ...]  #: N*m*s/rad per gear (C2); 0 <= kp < 450 N*m request range / 0.5 rpm (8.6e3)
    ki: tuple[float, ...]  #: N*m/rad per gear; 0 <= ki < kp's limit / dt (8.6e6)


@dataclass(frozen=True, slots=True)
class ClutchSpeedLoop:
    kp: tuple[float, ...]  #: N*m*s/rad per gear (K_P3, eq. 23); 0 <= kp < 2 correction_max / 0.5 rpm (2.3e3)
    ki: tuple[float, ...]  #: N*m/rad per gear (K_I3); 0 <= ki < kp's limit / dt (2.3e6)
    t_f: float  #: s, filter 1/(1 + t_f s) of C3 (eq. 23)
    correction_max: float  #: N*m
    speed_filter_tau: float  #: s, low-pass on the measured clutch speed
    reference_tracking: float  #: 1/s, pull of omega_c^ref towards the measured clutch speed


@dataclass(frozen=True, slots=True)
class TorqueLoop:
    kp: float  #: m/(N*m) (C4, on T_c hat of eq. 24); 0 <= kp < 2 limit / 0.1 N*m (0.08)
    ki: float  #: m/(N*m*s); 0 <= ki < kp's limit / dt (80)
    limit: float  #: m, saturation of the C4 correction (eq. 24)


@dataclass(frozen=True, slots=True)
class SynchroLoop:
    kp: float  #: N*m*s/rad; 0 <= kp < torque_max / 0.5 rpm (764)
    ki: float  #: N*m/rad; 0 <= ki < kp's limit / dt (7.6e5)
    ramp_rate: float  #: rad/s^2
    torque_max: float  #: N*m


@dataclass(frozen=True, slots=True)
class References:
    a_end: float  #: rad/s^2, slip slope designed at lock-up (no-lurch, eq. 21)
    engagement_time: tuple[float, ...]  #: s per gear
    torque_ramp_time: tuple[float, ...]  #: s per gear
    torque_ramp_rate: float  #: N*m/s, steepest clutch-torque feedforward ramp (upshifts)
    ramp_margin: float  #: s, design time left after the ramp (upshifts)
    slip_ready: tuple[float, ...]  #: rad/s per gear
    slip_pre: tuple[float, ...]  #: rad/s per gear
    ready_wait: tuple[float, ...]  #: s per gear: go-to-slipping closes in after this long at the latest
    upshift_torque_share: tuple[float, ...]  #: -, per gear: share of the driver's torque carried while slipping
    upshift_torque_min: tuple[float, ...]  #: N*m per gear: the least clutch torque an upshift's plan carries
    engine_rate: float  #: rad/s^2
    drag_use: float  #: -, share of the drag torque a falling engine-speed ramp may use
    engine_arrive_tau: float  #: s, the engine-speed ramp ends in a first-order approach of this time constant
    launch_speed: float  #: rad/s
    launch_pedal: tuple[float, ...]  #: -, pedal breakpoints of the launch tables
    launch_lock_speed: tuple[float, ...]  #: rad/s
    launch_time: tuple[float, ...]  #: s, launch slipping-closing design time
    launch_blend_time: float  #: s, launch: time over which T_c,ff blends to the lock-up torque ...
    launch_blend_margin: float  #: s, ... ending this long before the design time T
    nokill_gain: float  #: N*m*s/rad, T_c^ref cut below omega_ref_floor (no-kill, eq. 20)
    hill_hold_torque: float  #: N*m, launch with the brake held: the clutch torque taken up against the brake


@dataclass(frozen=True, slots=True)
class Phases:
    pedal_on: float  #: -, pedal that starts a launch
    pedal_off: float  #: -, pedal below which a launch is abandoned
    omega_e_noise: float  #: rad/s, per-sample noise of the measured engine speed (the sensor's datasheet)
    omega_c_noise: float  #: rad/s, per-sample noise of the measured clutch (input-shaft) speed
    lock_window: float  #: s, lock-up is judged on this much of slip history (ecu/lock_detect.py)
    lock_sigmas: float  #: -, a locked clutch's mean slip and slope lie within this many standard deviations
    slip_breakaway: float  #: rad/s
    breakaway_dwell: float  #: s
    torque_open: float  #: N*m, a clutch carrying at most this (beyond the estimate's noise) counts as open
    open_window: float  #: s, the open test judges the clutch torque over this much history (ecu/open_detect.py)
    open_dwell: float  #: s
    omega_engaged_min: float  #: rad/s
    approach_rate: float  #: m/s
    hold_margin: float  #: m
    final_rate: float  #: m/s
    open_rate: float  #: m/s
    close_rate: float  #: m/s
    brake_hold: float  #: -, brake pedal at or above which a launch waits in go-to-slipping at the hill-hold torque
    timeout_slipping_closing: float  #: s
    timeout_slipping_opening: float  #: s
    timeout_synchronization: float  #: s
    timeout_go_to_slipping: float  #: s

    @property
    def slip_noise(self) -> float:
        """rad/s, per-sample noise of the measured slip omega_e - omega_c (two independent sensors)."""
        return math.hypot(self.omega_e_noise, self.omega_c_noise)


@dataclass(frozen=True, slots=True)
class RxCalibration:
    """What the ECU does with late plant inputs (``ecu/input_monitor.py``; reasoning in docs/ecu.md)."""

    hold_after: float  #: s, fast inputs older than this: outputs held, loops paused
    slow_fresh: float  #: s, a 10 ms input counts as fresh up to this age (recovery debounce)
    fault_time_fast: float  #: s, fault-tolerant time of the 1 ms inputs: safe state beyond it
    fault_time_slow: float  #: s, fault-tolerant time of the 10 ms inputs
    recovery_time: float  #: s, inputs fresh without a break this long: leave the safe state
    open_current: float  #: A, safe state without position feedback: open-loop opening current


@dataclass(frozen=True, slots=True)
class Calibration:
    """The whole calibration data set."""

    cycle: Cycle
    model: Model
    engine: Engine
    clutch: Clutch
    estimator: Estimator
    kiss_point: KissPoint
    position_loop: PositionLoop
    engine_lag: EngineLag
    report_lag: ReportLag
    engine_speed_loop: EngineSpeedLoop
    clutch_speed_loop: ClutchSpeedLoop
    torque_loop: TorqueLoop
    synchro_loop: SynchroLoop
    references: References
    phases: Phases
    rx: RxCalibration

    def with_nominal_offset(self, offset_m: float) -> Calibration:
        """Same calibration with the nominal characteristic (and initial kiss point) shifted by offset_m."""
        c = self.clutch
        shifted = dataclasses.replace(c, x=tuple(v + offset_m for v in c.x), kiss_initial=c.kiss_initial + offset_m)
        return dataclasses.replace(self, clutch=shifted)

    def with_kiss_initial(self, x_m: float) -> Calibration:
        """Same calibration with another initial kiss-point estimate (characteristic unchanged)."""
        return dataclasses.replace(self, clutch=dataclasses.replace(self.clutch, kiss_initial=x_m))


_SECTIONS: dict[str, type] = {
    "cycle": Cycle,
    "model": Model,
    "engine": Engine,
    "clutch": Clutch,
    "estimator": Estimator,
    "kiss_point": KissPoint,
    "position_loop": PositionLoop,
    "engine_lag": EngineLag,
    "report_lag": ReportLag,
    "engine_speed_loop": EngineSpeedLoop,
    "clutch_speed_loop": ClutchSpeedLoop,
    "torque_loop": TorqueLoop,
    "synchro_loop": SynchroLoop,
    "references": References,
    "phases": Phases,
    "rx": RxCalibration,
}
_PER_GEAR = {
    ("model", "gear_ratios"),
    ("model", "J_clutch_side"),
    ("model", "J_sync"),
    ("engine", "engaged_torque_rate"),
    ("engine_speed_loop", "kp"),
    ("engine_speed_loop", "ki"),
    ("clutch_speed_loop", "kp"),
    ("clutch_speed_loop", "ki"),
    ("references", "engagement_time"),
    ("references", "torque_ramp_time"),
    ("references", "slip_ready"),
    ("references", "slip_pre"),
    ("references", "ready_wait"),
    ("references", "upshift_torque_share"),
    ("references", "upshift_torque_min"),
}


def _check_value(section: str, name: str, v: Any) -> None:
    """Every number finite; a loop's gains not negative (a negative gain turns feedback into positive
    feedback)."""
    items = v if isinstance(v, tuple) else (v,)
    if not all(math.isfinite(x) for x in items):
        raise CalibrationError(f"calibration [{section}].{name} must be finite (got {v!r})")
    if section.endswith("_loop") and name in ("kp", "ki") and any(x < 0 for x in items):
        raise CalibrationError(f"calibration [{section}].{name} must be >= 0 (got {v!r}): a gain's sign is fixed")


def _build(section: str, cls: type, raw: dict[str, Any]) -> Any:
    names = {f.name: f for f in fields(cls)}
    missing = sorted(set(names) - set(raw))
    unknown = sorted(set(raw) - set(names))
    if missing:
        raise CalibrationError(f"calibration [{section}] is missing {', '.join(missing)}")
    if unknown:
        raise CalibrationError(f"calibration [{section}] has unknown key(s) {', '.join(unknown)}")
    values: dict[str, Any] = {}
    for name, f in names.items():
        v = raw[name]
        if isinstance(v, list):
            try:
                v = tuple(float(e) for e in v)
            except (TypeError, ValueError):
                raise CalibrationError(f"calibration [{section}].{name} must be a list of numbers") from None
            if (section, name) in _PER_GEAR and len(v) != N_GEARS:
                raise CalibrationError(f"calibration [{section}].{name} needs {N_GEARS} values (gears 1..5)")
        elif f.type == "int":
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise CalibrationError(f"calibration [{section}].{name} must be a whole number >= 1 (got {v!r})")
        else:
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                raise CalibrationError(f"calibration [{section}].{name} must be a number")
            v = float(v)
        _check_value(section, name, v)
        values[name] = v
    return cls(**values)


def _ascending(name: str, xs: tuple[float, ...]) -> None:
    if len(xs) < 2 or any(b <= a for a, b in itertools.pairwise(xs)):
        raise CalibrationError(f"calibration {name} must be strictly ascending with at least 2 values")


def _check_clutch(c: Clutch) -> None:
    """The characteristic: x ascending, torque non-increasing in x and strictly falling inside (invertible)."""
    _ascending("[clutch].x", c.x)
    if len(c.torque) != len(c.x) or any(b > a for a, b in itertools.pairwise(c.torque)):
        raise CalibrationError("calibration [clutch].torque must match [clutch].x and be non-increasing in x")
    inner = [t for t in c.torque if 0.0 < t < max(c.torque)]
    if any(b >= a for a, b in itertools.pairwise(inner)):
        raise CalibrationError("calibration [clutch].torque must fall strictly between full torque and the kiss point")


def _check_tables(e: Engine, r: References) -> None:
    """Engine maps and launch tables: breakpoints ascending, values matching them."""
    _ascending("[engine].full_load_omega", e.full_load_omega)
    _ascending("[engine].pedal_breakpoints", e.pedal_breakpoints)
    _ascending("[engine].drag_omega", e.drag_omega)
    if len(e.drag_torque) != len(e.drag_omega):
        raise CalibrationError("calibration [engine].drag_torque must match [engine].drag_omega")
    if len(e.full_load_torque) != len(e.full_load_omega) or len(e.pedal_fraction) != len(e.pedal_breakpoints):
        raise CalibrationError("calibration [engine] table lengths do not match their breakpoints")
    _ascending("[references].launch_pedal", r.launch_pedal)
    if not all(0.0 < x <= 1.0 for x in r.upshift_torque_share):
        raise CalibrationError("calibration [references].upshift_torque_share must be in (0, 1] per gear")
    if not (len(r.launch_lock_speed) == len(r.launch_time) == len(r.launch_pedal)):
        raise CalibrationError("calibration [references] launch tables must match launch_pedal")


def _check_times_and_limits(cal: Calibration) -> None:
    """Time constants positive, the valve's null current inside its range, the [rx] levels in order."""
    e, r = cal.engine, cal.references
    if cal.cycle.dt <= 0 or cal.estimator.tau <= 0 or cal.clutch_speed_loop.t_f < 0:
        raise CalibrationError("calibration dt, [estimator].tau must be > 0 and t_f >= 0")
    if e.handover_time <= 0 or r.launch_blend_time < 0 or r.launch_blend_margin < 0:
        raise CalibrationError("calibration [engine].handover_time must be > 0 and [references].launch_blend_* >= 0")
    p = cal.position_loop
    if not p.i_min < p.i_null < p.i_max:
        raise CalibrationError("calibration [position_loop] needs i_min < i_null < i_max")
    ph = cal.phases
    noise_ok = ph.omega_e_noise > 0.0 and ph.omega_c_noise > 0.0
    if not noise_ok or ph.lock_sigmas <= 0.0 or min(ph.lock_window, ph.open_window) < 3 * cal.cycle.dt:
        raise CalibrationError(
            "calibration [phases] needs omega_e_noise > 0, omega_c_noise > 0, lock_sigmas > 0, and lock_window"
            " and open_window >= 3 cycles (3 * dt)"
        )
    lag = cal.engine_lag
    if not 0.0 < lag.min_s <= lag.nominal_s <= lag.max_s or lag.memory_s <= 0.0 or lag.crossover_lag <= 0.0:
        raise CalibrationError(
            "calibration [engine_lag] needs 0 < min_s <= nominal_s <= max_s, memory_s > 0 and crossover_lag > 0"
        )
    rx = cal.rx
    if not 0.0 < rx.hold_after < rx.fault_time_fast:
        raise CalibrationError("calibration [rx] needs 0 < hold_after < fault_time_fast")
    if not 0.0 < rx.slow_fresh < rx.fault_time_slow or rx.recovery_time <= 0.0:
        raise CalibrationError("calibration [rx] needs 0 < slow_fresh < fault_time_slow and recovery_time > 0")
    if not p.i_null < rx.open_current <= p.i_max:
        raise CalibrationError("calibration [rx].open_current must open the valve: i_null < open_current <= i_max")


def _input_step(message: str, signal: str, si_per_unit: float) -> float:
    """The coarsest resolution the contract lets a DBC give an ECU input, in SI (hilbus.contract.needs)."""
    return SIGNAL_NEEDS[message][signal].resolution * si_per_unit


def gain_limits(cal: Calibration) -> dict[tuple[str, str], float]:
    """The largest sane kp and ki of each loop: the gain at which an error of one input resolution step (the
    coarsest the contract allows) would sweep the loop's whole output range, at once (kp) or within one base
    cycle (ki). No ECU team ships that: the loop would be a bang-bang switch on sensor quantisation (5e12 gave
    35 lock-up/break-away cycles, issue 11). Output ranges: the position loop's i_min..i_max [A], the engine
    torque request's contract range [N*m], the C3 and C4 corrections' +-saturation, the synchroniser's
    0..torque_max [N*m]. The shipped gains sit 229x (C3's kp) to 6.4e5x below these limits."""
    speed = _input_step(SPEEDS, "EngineSpeed", 1.0 / RPM_PER_RAD_S)  # rad/s (the clutch speed has the same need)
    position = _input_step(CLUTCH_LOOP, "BearingPosition", 1.0 / MM_PER_M)  # m
    torque = _input_step(CLUTCH_LOOP, "EngineTorqueActual", 1.0)  # N*m, the T_c hat input of C4 (eq. 24)
    request = SIGNAL_NEEDS[ACTUATION]["EngineTorqueRequest"]
    spans = {
        "position_loop": (cal.position_loop.i_max - cal.position_loop.i_min, position),
        "engine_speed_loop": (request.hi - request.lo, speed),
        "clutch_speed_loop": (2.0 * cal.clutch_speed_loop.correction_max, speed),
        "torque_loop": (2.0 * cal.torque_loop.limit, torque),
        "synchro_loop": (cal.synchro_loop.torque_max, speed),
    }
    limits = {}
    for section, (span, step) in spans.items():
        limits[(section, "kp")] = span / step
        limits[(section, "ki")] = span / (step * cal.cycle.dt)
    return limits


def _check_gains(cal: Calibration) -> None:
    """Each loop gain within [0, gain_limits) (the sign is checked on load: a negative gain is positive
    feedback); the kiss-point learning gain in (0, 1] (above 1 the estimate overshoots each observation)."""
    for (section, name), limit in gain_limits(cal).items():
        v = getattr(getattr(cal, section), name)
        worst = max(v) if isinstance(v, tuple) else v
        if worst >= limit:
            raise CalibrationError(
                f"calibration [{section}].{name} = {v!r} is absurd: allowed 0 <= {name} < {limit:.3g} (the gain at "
                f"which one input resolution step sweeps the whole output range)"
            )
    if not 0.0 < cal.kiss_point.gain <= 1.0:
        raise CalibrationError(
            f"calibration [kiss_point].gain = {cal.kiss_point.gain!r} must be in (0, 1] "
            "(a share of the observed error per engagement; above 1 the estimate overshoots)"
        )


def _check(cal: Calibration) -> None:
    """Consistency the loader's types cannot express; the first violation raises (in this order)."""
    _check_clutch(cal.clutch)
    _check_tables(cal.engine, cal.references)
    _check_times_and_limits(cal)
    _check_gains(cal)


def calibration_from_dict(raw: dict[str, Any]) -> Calibration:
    """Build and check a :class:`Calibration` from the parsed TOML tables."""
    missing = [s for s in _SECTIONS if s not in raw]
    if missing:
        raise CalibrationError(f"calibration is missing section(s) [{'], ['.join(missing)}]")
    cal = Calibration(**{s: _build(s, cls, raw[s]) for s, cls in _SECTIONS.items()})
    _check(cal)
    return cal


def load_calibration(path: str | Path | None = None) -> Calibration:
    """Load the calibration TOML (the packaged default when path is None)."""
    p = Path(path) if path is not None else DEFAULT_PATH
    try:
        with p.open("rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise CalibrationError(f"calibration file {p} not found: pass an existing TOML path") from None
    except tomllib.TOMLDecodeError as exc:
        raise CalibrationError(f"calibration file {p} is not valid TOML: {exc}") from None
    try:
        return calibration_from_dict(raw)
    except CalibrationError as exc:  # name the file: "calibration file F: [section].key ..."
        msg = str(exc).removeprefix("calibration ")
        raise CalibrationError(f"calibration file {p}: {msg}") from None


_T = TypeVar("_T")


def per_gear(table: tuple[_T, ...], gear: int) -> _T:
    """Value of a per-gear table for gear 1..5 (clamped into range; gear 0 reads gear 1)."""
    return table[min(max(gear, 1), N_GEARS) - 1]
