"""Plant parameters as frozen dataclasses: the ONE declaration of every parameter.

Each field carries its unit in its name (SI throughout) and, for the sections the Numba kernel reads, its
slot in the kernel's flat float64 array (``field(metadata=slot("JE"))``: the kernel reads it as
``p[P_JE]``). :mod:`plant_emulator.param_array` generates the slot indices and packs the array from these
declarations; :mod:`plant_emulator.param_file` reads them from ``plant_emulator/data/plant.toml``, where
each value has its source. Pure Python (no Numba), so reading the parameters stays cheap.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, get_type_hints

WEAR_NAMES = ("new", "medium", "high")
N_GEARS = 5  #: forward gears of the C530 gearbox


@dataclass(frozen=True, slots=True)
class Slot:
    """Where a field goes in the kernel's parameter array: index name ``P_<name>``, number of float64 slots.

    A table column (``count`` set) holds up to ``size`` points; the two columns of one table share the slot
    ``P_<count>`` holding the number of points, and the first of them is the abscissa (increasing)."""

    name: str
    size: int = 1
    count: str = ""


def slot(name: str) -> dict[str, Slot]:
    """Field metadata: a scalar (float, or bool packed as 1.0/0.0) at ``P_<name>``."""
    return {"slot": Slot(name)}


def vector(name: str, size: int) -> dict[str, Slot]:
    """Field metadata: exactly ``size`` values from ``P_<name>`` on."""
    return {"slot": Slot(name, size)}


def column(name: str, size: int, count: str) -> dict[str, Slot]:
    """Field metadata: one column of a table of at most ``size`` points, point count at ``P_<count>``."""
    return {"slot": Slot(name, size, count)}


def slot_of(f: dataclasses.Field[Any]) -> Slot | None:
    """The kernel slot declared on a dataclass field (None: the kernel does not read it)."""
    return f.metadata.get("slot")


@dataclass(frozen=True, slots=True)
class EngineParams:
    """Engine (eq. 1's T_e source): inertia, torque lag, idle governor, full-load and drag curves."""

    j_e_kgm2: float = field(metadata=slot("JE"))  #: J_e, engine + flywheel (eq. 1)
    torque_lag_s: float = field(metadata=slot("TAU_E"))  #: first-order lag of T_e (0: ideal)
    idle_speed_rad_s: float = field(metadata=slot("W_IDLE"))
    stall_speed_rad_s: float = field(metadata=slot("W_STALL"))
    idle_governor: bool = field(metadata=slot("GOV_ON"))
    idle_governor_gain_nms_rad: float = field(metadata=slot("GOV_KP"))
    idle_governor_max_torque_nm: float = field(metadata=slot("GOV_TMAX"))
    stopped_friction_band_rad_s: float = field(metadata=slot("W_EPS_E"))
    full_load_speed_rad_s: tuple[float, ...] = field(metadata=column("FL_W", 12, count="FL_N"))
    full_load_torque_nm: tuple[float, ...] = field(metadata=column("FL_T", 12, count="FL_N"))  #: Te,max
    drag_speed_rad_s: tuple[float, ...] = field(metadata=column("DR_W", 8, count="DR_N"))
    drag_torque_nm: tuple[float, ...] = field(metadata=column("DR_T", 8, count="DR_N"))  #: Te,min


@dataclass(frozen=True, slots=True)
class DrivelineParams:
    """Driveline of eqs. (1)-(15): inertias, ratios, clutch damper (piecewise k_cm), half-shafts, losses."""

    j_c_kgm2: float = field(metadata=slot("JC"))  #: J_c, clutch disc (eq. 2)
    j_m_kgm2: float = field(metadata=slot("JM"))  #: J_m, mainshaft (eq. 3)
    j_s1_kgm2: float = field(metadata=slot("JS1"))
    j_s2_kgm2: float = field(metadata=slot("JS2"))
    j_t_kgm2: float = field(metadata=slot("JT"))
    gear_ratios: tuple[float, ...] = field(metadata=vector("IG", N_GEARS))  #: i_g, 1st..5th [-]
    final_drive: float = field(metadata=slot("ID"))  #: i_d [-]
    k_cm_pre_nm_rad: float = field(metadata=slot("K1"))  #: damper pre-stage k_cm (eq. 5)
    k_cm_main_nm_rad: float = field(metadata=slot("K2"))
    k_cm_stop_nm_rad: float = field(metadata=slot("K3"))
    dtheta_cm_pre_rad: float = field(metadata=slot("DA"))  #: pre-stage half width
    dtheta_cm_stop_rad: float = field(metadata=slot("DB"))  #: main stage ends at the stop
    beta_cm_nms_rad: float = field(metadata=slot("BCM"))  #: damper viscous beta_cm (eq. 5)
    k_tw_nm_rad: float = field(metadata=slot("KTW"))  #: half-shafts + tyres k_tw (eq. 6)
    beta_tw_nms_rad: float = field(metadata=slot("BTW"))
    efficiency: float = field(metadata=slot("ETA"))  #: eta [-], loss (1 - eta)|T_shaft|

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

    synchro_max_torque_nm: float = field(metadata=slot("TS_MAX"))  #: |T_s| limit (eq. 14)
    synchro_tolerance_rad_s: float = field(metadata=slot("SYNC_TOL"))
    gear_out_max_clutch_torque_nm: float = field(metadata=slot("GEAROUT_TMAX"))
    wheel_held_out_of_gear: bool = field(metadata=slot("WHEEL_HELD"))


@dataclass(frozen=True, slots=True)
class WearParams:
    """One Fig. 2 curve: shift of the kiss point [m], engaging span [m], full torque [N*m]."""

    shift_m: float
    span_m: float
    t_max_nm: float


@dataclass(frozen=True, slots=True)
class WearCurve:
    """One Fig. 2 curve placed on the bearing travel: kiss point and full-torque position [m], full torque
    [N*m]. :class:`plant_emulator.clutch.ClutchCurve` adds the characteristic T_c(x_c) and its inverse."""

    name: str
    x_kiss_m: float
    x_full_m: float
    t_max_nm: float


@dataclass(frozen=True, slots=True)
class ClutchParams:
    """Dry clutch: stick/slip switch, diaphragm force balance, rest position, the three wear curves."""

    lock_band_rad_s: float = field(metadata=slot("LOCK_BAND"))
    stick_time_s: float = field(metadata=slot("T_STICK"))
    static_to_kinetic: float = field(metadata=slot("MU_RATIO"))  #: static capacity / T_c(x_c) [-]
    mu: float = field(metadata=slot("MU"))  #: facing friction coefficient [-]
    r_eff_m: float = field(metadata=slot("R_EFF"))
    lever_ratio: float = field(metadata=slot("LEVER"))  #: diaphragm finger lever [-]
    release_load_at_full_n: float = field(metadata=slot("F_RES"))  #: release load left at x_full (eq. 19)
    degressive_dx_m: tuple[float, ...] = field(metadata=column("DEG_DX", 8, count="DEG_N"))
    degressive_ratio: tuple[float, ...] = field(metadata=column("DEG_R", 8, count="DEG_N"))
    rest_gap_m: float = field(metadata=slot("REST_GAP"))
    preload_rate_n_m: float = field(metadata=slot("KPRE"))
    wear_shift_sign: float = field(metadata=slot("WEAR_SIGN"))
    x_kiss_new_m: float = field(metadata=slot("XKISS_NEW"))
    wear: dict[str, WearParams] = field(default_factory=dict)  # name -> WearParams (read-only by convention)

    def wear_names(self) -> tuple[str, ...]:
        """Names of the wear curves, new to high."""
        return tuple(n for n in WEAR_NAMES if n in self.wear)

    def curve(self, name: str) -> WearCurve:
        """Kiss point, full-torque position and full torque of a wear state (ValueError: unknown name)."""
        if name not in self.wear:
            raise ValueError(f"unknown clutch wear {name!r}: use one of {', '.join(self.wear_names())}")
        w = self.wear[name]
        x_kiss = self.x_kiss_new_m + self.wear_shift_sign * w.shift_m
        return WearCurve(name, x_kiss, x_kiss - w.span_m, w.t_max_nm)


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Vehicle and road load T_L(omega_w)."""

    mass_kg: float = field(metadata=slot("MASS"))
    wheel_radius_m: float = field(metadata=slot("RW"))
    wheels_inertia_kgm2: float = field(metadata=slot("J_WHEELS"))
    rolling_resistance: float = field(metadata=slot("F0"))  #: f0 [-]
    drag_coefficient: float = field(metadata=slot("CD"))  #: Cd [-]
    frontal_area_m2: float = field(metadata=slot("AREA"))
    air_density_kg_m3: float = field(metadata=slot("RHO_A"))
    gravity_m_s2: float = field(metadata=slot("GRAV"))
    grade_rad: float = field(metadata=slot("GRADE"))
    rolling_band_rad_s: float = field(metadata=slot("W_EPS_W"))
    brake_max_torque_nm: float = field(metadata=slot("TB_MAX"))  #: friction brakes at full pedal, at the wheels

    @property
    def j_w_kgm2(self) -> float:
        """Vehicle mass reflected to the wheels plus the wheels' own inertia, J_w [kg m^2] (eq. 4)."""
        return self.mass_kg * self.wheel_radius_m**2 + self.wheels_inertia_kgm2


@dataclass(frozen=True, slots=True)
class ActuatorParams:
    """Electro-hydraulic actuator, eqs. (16)-(19)."""

    line_pressure_pa: float = field(metadata=slot("PL"))  #: p_L (eq. 18)
    tank_pressure_pa: float = field(metadata=slot("PT"))  #: p_T (eq. 18)
    oil_density_kg_m3: float = field(metadata=slot("RHO"))
    oil_bulk_modulus_pa: float = field(metadata=slot("EL"))  #: pure-oil E_l
    air_fraction: float = field(metadata=slot("ALPHA"))
    air_polytropic: float = field(metadata=slot("NPOLY"))
    atmospheric_pressure_pa: float = field(metadata=slot("PATM"))
    discharge_coefficient: float = field(metadata=slot("PHI"))  #: phi (eqs. 17-18)
    velocity_coefficient: float = field(metadata=slot("CVEL"))  #: C_v (eq. 17)
    radial_clearance_m: float = field(metadata=slot("CLEAR"))  #: for the jet angle theta(y_v) (eq. 17)
    port_width_m: float = field(metadata=slot("WPORT"))
    underlap_m: float = field(metadata=slot("UNDERLAP"))
    leakage_m3_s_pa: float = field(metadata=slot("CLK"))
    laminar_transition_pa: float = field(metadata=slot("DPTR"))
    spool_mass_kg: float = field(metadata=slot("MV"))  #: m_v (eq. 16)
    spool_spring_n_m: float = field(metadata=slot("KV"))  #: k_v (eq. 16)
    spool_preload_n: float = field(metadata=slot("FKO"))  #: F_ko (eq. 16)
    spool_damping_ns_m: float = field(metadata=slot("BV"))  #: b_v (eq. 16)
    solenoid_gain_n_a: float = field(metadata=slot("KI"))  #: k_I (eq. 16)
    current_max_a: float = field(metadata=slot("IMAX"))
    port_opening_max_m: float = field(metadata=slot("YMAX"))
    piston_area_m2: float = field(metadata=slot("AP"))  #: A_p (eqs. 18-19)
    dead_volume_m3: float = field(metadata=slot("VT"))  #: V_t (eq. 18)
    moving_mass_kg: float = field(metadata=slot("MP"))  #: m_p (eq. 19)
    piston_damping_ns_m: float = field(metadata=slot("BP"))  #: b_p (eq. 19)
    stroke_max_m: float = field(metadata=slot("XMAX"))
    stop_stiffness_n_m: float = field(metadata=slot("KSTOP"))
    stop_damping_ns_m: float = field(metadata=slot("CSTOP"))

    @property
    def null_current_a(self) -> float:
        """Current that centres the spool (no flow force) [A]: F_ko / k_I."""
        return self.spool_preload_n / self.solenoid_gain_n_a


@dataclass(frozen=True, slots=True)
class WatchdogParams:
    """What the plant's actuator drivers do when the ECU's commands stop (not part of the kernel)."""

    command_loss_s: float  #: hold the last command this long, then de-energise (0 A, no torque request)


@dataclass(frozen=True, slots=True)
class IntegrationParams:
    """Fixed-step integration: actuator RK4 sub-step [s]; driveline step = ratio * sub-step (1 = joint RK4)."""

    substep_s: float
    driveline_substep_ratio: int


@dataclass(frozen=True, slots=True)
class PlantParams:
    """The whole parameter tree, one section per ``[table]`` of plant.toml."""

    engine: EngineParams
    driveline: DrivelineParams
    gearbox: GearboxParams
    clutch: ClutchParams
    vehicle: VehicleParams
    actuator: ActuatorParams
    integration: IntegrationParams
    watchdog: WatchdogParams
    source: str = ""

    def replace(self, **sections: Any) -> PlantParams:
        """Copy with whole sections replaced, or single fields as ``section__field=value``."""
        new: dict[str, Any] = {}
        for key, val in sections.items():
            if "__" in key:
                sec, fld = key.split("__", 1)
                base = new.get(sec, getattr(self, sec))
                new[sec] = dataclasses.replace(base, **{fld: val})
            else:
                new[key] = val
        return dataclasses.replace(self, **new)


def _sections() -> dict[str, type]:
    hints = get_type_hints(PlantParams)
    return {f.name: hints[f.name] for f in dataclasses.fields(PlantParams) if dataclasses.is_dataclass(hints[f.name])}


#: The section classes by name, in PlantParams order (the TOML tables, and the order of the packed slots).
SECTIONS: dict[str, type] = _sections()
