"""Plant parameters as frozen dataclasses, loaded from the TOML file that ships with the package
(``plant_emulator/data/plant.toml``: every value with its unit and source), and packed into the flat
float64 array the Numba kernel reads (layout in :mod:`plant_emulator.layout`)."""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from . import layout as L

WEAR_NAMES = ("new", "medium", "high")


@dataclass(frozen=True, slots=True)
class EngineParams:
    """Engine (eq. 1's T_e source): inertia, torque lag, idle governor, full-load and drag curves."""

    j_e_kgm2: float
    torque_lag_s: float
    idle_speed_rad_s: float
    stall_speed_rad_s: float
    idle_governor: bool
    idle_governor_gain_nms_rad: float
    idle_governor_max_torque_nm: float
    stopped_friction_band_rad_s: float
    full_load_speed_rad_s: tuple[float, ...]
    full_load_torque_nm: tuple[float, ...]
    drag_speed_rad_s: tuple[float, ...]
    drag_torque_nm: tuple[float, ...]


@dataclass(frozen=True, slots=True)
class DrivelineParams:
    """Driveline of eqs. (1)-(15): inertias, ratios, clutch damper (piecewise k_cm), half-shafts, losses."""

    j_c_kgm2: float
    j_m_kgm2: float
    j_s1_kgm2: float
    j_s2_kgm2: float
    j_t_kgm2: float
    gear_ratios: tuple[float, ...]
    final_drive: float
    k_cm_pre_nm_rad: float
    k_cm_main_nm_rad: float
    k_cm_stop_nm_rad: float
    dtheta_cm_pre_rad: float
    dtheta_cm_stop_rad: float
    beta_cm_nms_rad: float
    k_tw_nm_rad: float
    beta_tw_nms_rad: float
    efficiency: float

    def j_eq_kgm2(self, gear: int) -> float:
        """J_eq(i_g, i_d) [kg m^2] (after eq. 6); J_m in neutral."""
        if gear <= 0:
            return self.j_m_kgm2
        ig = self.gear_ratios[gear - 1]
        return self.j_m_kgm2 + (self.j_s1_kgm2 + self.j_s2_kgm2 + self.j_t_kgm2 / self.final_drive**2) / ig**2

    def total_ratio(self, gear: int) -> float:
        """i_g * i_d for gear 1..5."""
        return self.gear_ratios[gear - 1] * self.final_drive


@dataclass(frozen=True, slots=True)
class GearboxParams:
    """Synchronizer and dog-clutch behaviour (eqs. 12-15)."""

    synchro_max_torque_nm: float
    synchro_tolerance_rad_s: float
    gear_out_max_clutch_torque_nm: float
    wheel_held_out_of_gear: bool


@dataclass(frozen=True, slots=True)
class WearParams:
    """One Fig. 2 curve: shift of the kiss point [m], engaging span [m], full torque [N*m]."""

    shift_m: float
    span_m: float
    t_max_nm: float


@dataclass(frozen=True, slots=True)
class ClutchParams:
    """Dry clutch: stick/slip switch, diaphragm force balance, rest position, the three wear curves."""

    lock_band_rad_s: float
    stick_time_s: float
    static_to_kinetic: float
    mu: float
    r_eff_m: float
    lever_ratio: float
    release_load_at_full_n: float
    degressive_dx_m: tuple[float, ...]
    degressive_ratio: tuple[float, ...]
    rest_gap_m: float
    preload_rate_n_m: float
    wear_shift_sign: float
    x_kiss_new_m: float
    wear: dict = field(default_factory=dict)  # name -> WearParams (read-only by convention)

    def wear_names(self) -> tuple[str, ...]:
        """Names of the wear curves, new to high."""
        return tuple(n for n in WEAR_NAMES if n in self.wear)

    def curve(self, name: str):
        """The :class:`plant_emulator.clutch.ClutchCurve` for a wear state."""
        from .clutch import ClutchCurve

        if name not in self.wear:
            raise ValueError(f"unknown clutch wear {name!r}: use one of {', '.join(self.wear_names())}")
        w = self.wear[name]
        x_kiss = self.x_kiss_new_m + self.wear_shift_sign * w.shift_m
        return ClutchCurve(name, x_kiss, x_kiss - w.span_m, w.t_max_nm)


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Vehicle and road load T_L(omega_w)."""

    mass_kg: float
    wheel_radius_m: float
    wheels_inertia_kgm2: float
    rolling_resistance: float
    drag_coefficient: float
    frontal_area_m2: float
    air_density_kg_m3: float
    gravity_m_s2: float
    grade_rad: float
    rolling_band_rad_s: float

    @property
    def j_w_kgm2(self) -> float:
        """Vehicle mass reflected to the wheels plus the wheels' own inertia, J_w [kg m^2] (eq. 4)."""
        return self.mass_kg * self.wheel_radius_m**2 + self.wheels_inertia_kgm2


@dataclass(frozen=True, slots=True)
class ActuatorParams:
    """Electro-hydraulic actuator, eqs. (16)-(19)."""

    line_pressure_pa: float
    tank_pressure_pa: float
    oil_density_kg_m3: float
    oil_bulk_modulus_pa: float
    air_fraction: float
    air_polytropic: float
    atmospheric_pressure_pa: float
    discharge_coefficient: float
    velocity_coefficient: float
    radial_clearance_m: float
    port_width_m: float
    underlap_m: float
    leakage_m3_s_pa: float
    laminar_transition_pa: float
    spool_mass_kg: float
    spool_spring_n_m: float
    spool_preload_n: float
    spool_damping_ns_m: float
    solenoid_gain_n_a: float
    current_max_a: float
    port_opening_max_m: float
    piston_area_m2: float
    dead_volume_m3: float
    moving_mass_kg: float
    piston_damping_ns_m: float
    stroke_max_m: float
    stop_stiffness_n_m: float
    stop_damping_ns_m: float

    @property
    def null_current_a(self) -> float:
        """Current that centres the spool (no flow force) [A]: F_ko / k_I."""
        return self.spool_preload_n / self.solenoid_gain_n_a


@dataclass(frozen=True, slots=True)
class WatchdogParams:
    """What the plant's actuator drivers do when the ECU's commands stop (not part of the kernel)."""

    command_loss_s: float       #: hold the last command this long, then de-energise (0 A, no torque request)


@dataclass(frozen=True, slots=True)
class IntegrationParams:
    """Fixed-step integration: actuator RK4 sub-step [s]; driveline step = ratio * sub-step (1 = joint RK4)."""

    substep_s: float
    driveline_substep_ratio: int


@dataclass(frozen=True, slots=True)
class PlantParams:
    """The whole parameter tree."""

    engine: EngineParams
    driveline: DrivelineParams
    gearbox: GearboxParams
    clutch: ClutchParams
    vehicle: VehicleParams
    actuator: ActuatorParams
    integration: IntegrationParams
    watchdog: WatchdogParams
    source: str = ""

    def pack(self, wear: str = "new") -> np.ndarray:
        """Flat float64 parameter array for the kernel, with the chosen clutch wear curve."""
        return pack(self, wear)

    def replace(self, **sections) -> PlantParams:
        """Copy with whole sections replaced, or single fields as ``section__field=value``."""
        new = {}
        for key, val in sections.items():
            if "__" in key:
                sec, fld = key.split("__", 1)
                base = new.get(sec, getattr(self, sec))
                new[sec] = dataclasses.replace(base, **{fld: val})
            else:
                new[key] = val
        return dataclasses.replace(self, **new)


_SECTIONS = {
    "engine": EngineParams,
    "driveline": DrivelineParams,
    "gearbox": GearboxParams,
    "clutch": ClutchParams,
    "vehicle": VehicleParams,
    "actuator": ActuatorParams,
    "integration": IntegrationParams,
    "watchdog": WatchdogParams,
}


def _build(cls, table: dict, where: str):
    names = [f.name for f in dataclasses.fields(cls) if f.name != "wear"]
    missing = [n for n in names if n not in table]
    extra = [k for k in table if k not in names and not (cls is ClutchParams and k == "wear")]
    if missing:
        raise ValueError(f"{where}: missing key(s) {', '.join(missing)}")
    if extra:
        raise ValueError(f"{where}: unknown key(s) {', '.join(extra)}")
    kw = {}
    types = {f.name: str(f.type) for f in dataclasses.fields(cls)}
    for n in names:
        v = table[n]
        try:
            if isinstance(v, list):
                kw[n] = tuple(float(e) for e in v)
            elif types[n] == "bool":
                if not isinstance(v, bool):
                    raise ValueError
                kw[n] = v
            elif types[n] == "int":
                kw[n] = int(v)
            else:
                kw[n] = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {n} = {v!r} has the wrong type (expected {types[n]})") from None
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
    missing = [s for s in _SECTIONS if s not in data]
    if missing:
        raise ValueError(f"parameter file {p}: missing section(s) [{'], ['.join(missing)}]")
    secs = {s: _build(cls, data[s], f"{p.name} [{s}]") for s, cls in _SECTIONS.items()}
    return PlantParams(**secs, source=str(p))


def _put_table(arr, n_off, x_off, y_off, slots, xs, ys, what):
    if len(xs) != len(ys) or not 2 <= len(xs) <= slots:
        raise ValueError(f"{what}: need 2..{slots} points with matching lengths")
    if any(b <= a for a, b in zip(xs, xs[1:])):
        raise ValueError(f"{what}: abscissae must increase")
    arr[n_off] = len(xs)
    arr[x_off:x_off + len(xs)] = xs
    arr[y_off:y_off + len(ys)] = ys


def pack(params: PlantParams, wear: str = "new") -> np.ndarray:
    """Flat float64 parameter array (see :mod:`plant_emulator.layout`) for one clutch wear curve."""
    e, d, g, c, v, a = (params.engine, params.driveline, params.gearbox, params.clutch, params.vehicle,
                        params.actuator)
    p = np.zeros(L.NP)
    p[L.P_JE] = e.j_e_kgm2
    p[L.P_TAU_E] = e.torque_lag_s
    p[L.P_W_IDLE] = e.idle_speed_rad_s
    p[L.P_W_STALL] = e.stall_speed_rad_s
    p[L.P_GOV_ON] = 1.0 if e.idle_governor else 0.0
    p[L.P_GOV_KP] = e.idle_governor_gain_nms_rad
    p[L.P_GOV_TMAX] = e.idle_governor_max_torque_nm
    p[L.P_W_EPS_E] = e.stopped_friction_band_rad_s
    _put_table(p, L.P_FL_N, L.P_FL_W, L.P_FL_T, 12, e.full_load_speed_rad_s, e.full_load_torque_nm,
               "engine full-load table")
    _put_table(p, L.P_DR_N, L.P_DR_W, L.P_DR_T, 8, e.drag_speed_rad_s, e.drag_torque_nm, "engine drag table")
    p[L.P_JC] = d.j_c_kgm2
    p[L.P_JM] = d.j_m_kgm2
    p[L.P_JS1] = d.j_s1_kgm2
    p[L.P_JS2] = d.j_s2_kgm2
    p[L.P_JT] = d.j_t_kgm2
    p[L.P_ID] = d.final_drive
    if len(d.gear_ratios) != 5:
        raise ValueError("driveline.gear_ratios: need exactly 5 ratios")
    p[L.P_IG:L.P_IG + 5] = d.gear_ratios
    p[L.P_K1] = d.k_cm_pre_nm_rad
    p[L.P_K2] = d.k_cm_main_nm_rad
    p[L.P_K3] = d.k_cm_stop_nm_rad
    p[L.P_DA] = d.dtheta_cm_pre_rad
    p[L.P_DB] = d.dtheta_cm_stop_rad
    p[L.P_BCM] = d.beta_cm_nms_rad
    p[L.P_KTW] = d.k_tw_nm_rad
    p[L.P_BTW] = d.beta_tw_nms_rad
    p[L.P_ETA] = d.efficiency
    p[L.P_TS_MAX] = g.synchro_max_torque_nm
    p[L.P_SYNC_TOL] = g.synchro_tolerance_rad_s
    p[L.P_GEAROUT_TMAX] = g.gear_out_max_clutch_torque_nm
    p[L.P_WHEEL_HELD] = 1.0 if g.wheel_held_out_of_gear else 0.0
    p[L.P_LOCK_BAND] = c.lock_band_rad_s
    p[L.P_T_STICK] = c.stick_time_s
    p[L.P_MU_RATIO] = c.static_to_kinetic
    p[L.P_JW] = v.j_w_kgm2
    p[L.P_RW] = v.wheel_radius_m
    p[L.P_MASS] = v.mass_kg
    p[L.P_GRAV] = v.gravity_m_s2
    p[L.P_F0] = v.rolling_resistance
    p[L.P_GRADE] = v.grade_rad
    p[L.P_RHO_A] = v.air_density_kg_m3
    p[L.P_CDA] = v.drag_coefficient * v.frontal_area_m2
    p[L.P_W_EPS_W] = v.rolling_band_rad_s
    cur = c.curve(wear)
    p[L.P_XKISS] = cur.x_kiss_m
    p[L.P_XFULL] = cur.x_full_m
    p[L.P_TMAX] = cur.t_max_nm
    p[L.P_F_RES] = c.release_load_at_full_n
    p[L.P_REL_GAIN] = 1.0 / (2.0 * c.mu * c.r_eff_m * c.lever_ratio)
    p[L.P_XREST] = cur.x_full_m - c.rest_gap_m
    p[L.P_KPRE] = c.preload_rate_n_m
    _put_table(p, L.P_DEG_N, L.P_DEG_DX, L.P_DEG_R, 8, c.degressive_dx_m, c.degressive_ratio,
               "clutch degressive release-load table")
    p[L.P_PL] = a.line_pressure_pa
    p[L.P_PT] = a.tank_pressure_pa
    p[L.P_RHO] = a.oil_density_kg_m3
    p[L.P_EL] = a.oil_bulk_modulus_pa
    p[L.P_ALPHA] = a.air_fraction
    p[L.P_NPOLY] = a.air_polytropic
    p[L.P_PATM] = a.atmospheric_pressure_pa
    p[L.P_PHI] = a.discharge_coefficient
    p[L.P_CVEL] = a.velocity_coefficient
    p[L.P_CLEAR] = a.radial_clearance_m
    p[L.P_WPORT] = a.port_width_m
    p[L.P_UNDERLAP] = a.underlap_m
    p[L.P_CLK] = a.leakage_m3_s_pa
    p[L.P_DPTR] = a.laminar_transition_pa
    p[L.P_MV] = a.spool_mass_kg
    p[L.P_KV] = a.spool_spring_n_m
    p[L.P_FKO] = a.spool_preload_n
    p[L.P_BV] = a.spool_damping_ns_m
    p[L.P_KI] = a.solenoid_gain_n_a
    p[L.P_IMAX] = a.current_max_a
    p[L.P_YMAX] = a.port_opening_max_m
    p[L.P_AP] = a.piston_area_m2
    p[L.P_VT] = a.dead_volume_m3
    p[L.P_MP] = a.moving_mass_kg
    p[L.P_BP] = a.piston_damping_ns_m
    p[L.P_XMAX] = a.stroke_max_m
    p[L.P_KSTOP] = a.stop_stiffness_n_m
    p[L.P_CSTOP] = a.stop_damping_ns_m
    for gear in range(1, 6):
        p[L.P_ITOT + gear - 1] = d.total_ratio(gear)
        p[L.P_JEQ + gear - 1] = d.j_eq_kgm2(gear)
    p[L.P_ROLL] = v.mass_kg * v.gravity_m_s2 * v.rolling_resistance * math.cos(v.grade_rad)
    p[L.P_GRADEF] = v.mass_kg * v.gravity_m_s2 * math.sin(v.grade_rad)
    p[L.P_CQ] = a.discharge_coefficient * a.port_width_m * (2.0 / a.oil_density_kg_m3) ** 0.5
    p[L.P_PATM_N] = a.atmospheric_pressure_pa ** (1.0 / a.air_polytropic)
    return p
