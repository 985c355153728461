"""The plant as the bench sees it: :class:`Plant` wraps the pure kernel state (flat arrays) with the
driver scenario, the signal types of :mod:`hilbus.contract.signals`, and an event log."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.signals import Commands, Measurements, Synchro

from . import layout as L
from .clutch import clutch_torque_p, release_load
from .driveline import main_inertia
from .kernel import step_cycle_mem
from .param_array import pack
from .param_file import default_params_path, load_params
from .param_overrides import apply_overrides
from .params import PlantParams
from .rhs import evaluate, stored_energy
from .scenario import Driver, Scenario, load_scenario
from .sensors import SIGNALS as SENSED
from .sensors import Sensors, SensorSpec, file_sensors, load_sensor_set

_IN_GEAR, _SYNCHRONIZING, _NEUTRAL_IDLE = Synchro.IN_GEAR, Synchro.SYNCHRONIZING, Synchro.NEUTRAL_IDLE
_NSUB_CACHE = 8  #: distinct step lengths whose sub-step count Plant.step keeps (then starts over)

# offsets in the one mem buffer (layout M_*) that measurements() and step() read and write through a memoryview
_M_WE, _M_WC, _M_WW = L.M_X + L.X_WE, L.M_X + L.X_WC, L.M_X + L.X_WW
_M_XC, _M_PA, _M_TE = L.M_X + L.X_XC, L.M_X + L.X_PA, L.M_AUX + L.A_TE
_M_I, _M_TE_REQ, _M_TS, _M_GEAR = L.M_U + L.U_I, L.M_U + L.U_TE, L.M_U + L.U_TS, L.M_U + L.U_GEAR
_M_TSH = L.M_AUX + L.A_TSH

EVENT_NAMES = {
    L.EV_LOCKUP: "LOCKUP",
    L.EV_BREAKAWAY: "BREAKAWAY",
    L.EV_GEAR_OUT: "GEAR_OUT",
    L.EV_GEAR_IN: "GEAR_IN",
    L.EV_STALL: "STALL",
    L.EV_END_STOP: "END_STOP",
    L.EV_GEAR_OUT_BLOCKED: "GEAR_OUT_BLOCKED",
    L.EV_SLIP_REVERSAL: "SLIP_REVERSAL",
    L.EV_BRAKE_HOLD: "BRAKE_HOLD",
    L.EV_BRAKE_SLIP: "BRAKE_SLIP",
}


@dataclass(frozen=True, slots=True)
class PlantEvent:
    """Something discrete the plant did: t [s], kind (LOCKUP, BREAKAWAY, GEAR_OUT, GEAR_IN, STALL,
    END_STOP, GEAR_OUT_BLOCKED, SLIP_REVERSAL, BRAKE_HOLD, BRAKE_SLIP, SHIFT_REQUEST) and a detail dict (SI
    units)."""

    t: float
    kind: str
    detail: dict = field(default_factory=dict)


class Plant:
    """The car: engine, dry clutch, electro-hydraulic actuator, driveline, vehicle and driver.

    Build with :meth:`create`; each :meth:`step` applies one ECU :class:`Commands` over one bus cycle.
    """

    def __init__(
        self,
        params: PlantParams,
        wear: str,
        scenario: Scenario,
        overrides: Mapping[str, Any] | None = None,
        sensors: SensorSpec | None = None,
    ):
        if scenario.grade_rad is not None:
            params = params.replace(vehicle__grade_rad=float(scenario.grade_rad))
        # scenario [plant] table, then the caller's (CLI --set) overrides: the later wins
        params = apply_overrides(
            params, dict(scenario.plant), f"scenario file {scenario.source or scenario.name} [plant]"
        )
        params = apply_overrides(params, overrides or {}, "--set")
        #: the overrides in effect (scenario's then caller's; later keys replace earlier), for the run info
        self.overrides: dict[str, Any] = {**dict(scenario.plant), **(overrides or {})}
        self.params: PlantParams = params
        self.wear = wear
        self.scenario = scenario
        self.driver = Driver(scenario)
        self.p = pack(params, wear)
        self._mem = np.zeros(L.NMEM)
        m = self._mem
        self.x = m[L.M_X : L.M_X + L.NX]
        self.u = m[L.M_U : L.M_U + L.NU]
        self.aux = m[L.M_AUX : L.M_AUX + L.NA]
        self._w = m[L.M_W : L.M_W + 6 * L.NX].reshape(6, L.NX)
        self._ev = m[L.M_EV : L.M_EV + L.EV_MAX * L.EV_COLS].reshape(L.EV_MAX, L.EV_COLS)
        self._xch = m[L.M_XCH : L.M_XCH + L.XCH_LEN]
        self.z = np.zeros(L.NZ, dtype=np.int64)
        # element access without numpy scalar boxing (Python floats and ints); Any: typeshed's memoryview
        # holds ints only
        self._mv: Any = m.data
        self._zv: Any = self.z.data
        self._dx = np.zeros(L.NX)
        self._ratio = int(params.integration.driveline_substep_ratio)
        self._nsub: dict[float, int] = {}
        self.events: list[PlantEvent] = []
        self._t = 0.0
        self._h = params.integration.substep_s
        self._init_state()
        #: the sensor models in effect: the caller's, else the scenario's [sensors], else the parameter file's
        self.sensor_spec = sensors or scenario.sensors or file_sensors(params.source or default_params_path())
        self._sensors = (
            None if self.sensor_spec.ideal else Sensors(self.sensor_spec, self._true_sensed(), BASE_PERIOD_S)
        )
        self._pedal_hold_t, self._pedal_hold = scenario.pedal_hold()
        self._pedal = scenario.pedal(0.0)
        v = params.vehicle
        #: torque at the wheels that holds the car on the grade, m g r_w sin(grade) [N*m] (the hill-start driver's)
        self._hold_torque = v.mass_kg * v.gravity_m_s2 * v.wheel_radius_m * math.sin(v.grade_rad)
        self._uses_brake = scenario.uses_brake
        self._brake = self._brake_pedal(0.0)
        self.u[L.U_BRAKE] = self._brake
        self.driver.update(0.0, self.x[L.X_WE], int(self.z[L.Z_GEAR]), self.x[L.X_WC])

    @classmethod
    def create(
        cls,
        clutch: str = "new",
        scenario: str | Scenario = "default",
        params: PlantParams | None = None,
        overrides: Mapping[str, Any] | None = None,
        sensors: SensorSpec | str | None = None,
    ) -> Plant:
        """A plant with the shipped parameters (or ``params``), wear curve ``clutch`` ("new", "medium",
        "high") and a scenario by name, TOML path or :class:`Scenario`; ``overrides`` (``"section.field":
        value``, :func:`plant_emulator.param_overrides.apply_overrides`) apply after the scenario's ``[plant]``
        table, and name ``--set`` in their errors. ``sensors``: a sensor set by name or TOML path (or a
        :class:`SensorSpec`) instead of the scenario's or plant.toml's ``[sensors]``."""
        if params is None:
            params = load_params()
        if clutch not in params.clutch.wear:
            raise ValueError(f"unknown clutch wear {clutch!r}: use one of {', '.join(params.clutch.wear_names())}")
        spec = load_sensor_set(sensors) if isinstance(sensors, str) else sensors
        return cls(params, clutch, load_scenario(scenario), overrides, spec)

    # -- state ----------------------------------------------------------------------------------------
    def _init_state(self) -> None:
        ini = self.scenario.initial
        p, x, z = self.p, self.x, self.z
        a = self.params.actuator
        ww = ini.vehicle_speed_m_s / self.params.vehicle.wheel_radius_m
        gear = int(ini.gear)
        wm = ww * self.params.driveline.total_ratio(gear) if gear > 0 else 0.0
        xc = float(ini.clutch_position_m)
        x[L.X_WW] = ww
        x[L.X_WM] = wm
        x[L.X_WC] = wm
        x[L.X_WE] = ini.engine_speed_rad_s
        x[L.X_XC] = xc
        x[L.X_PA] = max(release_load(xc, p), 0.0) / a.piston_area_m2
        x[L.X_YV] = (a.solenoid_gain_n_a * a.null_current_a - a.spool_preload_n) / a.spool_spring_n_m
        z[L.Z_GEAR] = gear
        z[L.Z_RUNNING] = 1 if ini.engine_running else 0
        z[L.Z_SYNCDIR] = 1
        z[L.Z_BRAKEDIR] = 1 if ww >= 0.0 else -1
        tchar = clutch_torque_p(xc, p)
        if tchar > 0.0 and (gear == 0 or ww > 0.0):
            x[L.X_WE] = wm if gear > 0 else x[L.X_WE]
            x[L.X_WC] = x[L.X_WE]
            x[L.X_WM] = x[L.X_WE]
            z[L.Z_LOCKED] = 1
        z[L.Z_SLIPDIR] = 1 if x[L.X_WE] >= x[L.X_WC] else -1
        self.u[L.U_I] = a.null_current_a
        self.u[L.U_GEAR] = gear
        evaluate(x, z, p, self.u, self._dx, self.aux)

    @property
    def t(self) -> float:
        """Plant time [s]."""
        return self._t

    # -- bus interface --------------------------------------------------------------------------------
    def _true_sensed(self) -> dict[str, float]:
        """The true values of the signals the sensors measure (:data:`plant_emulator.sensors.SIGNALS`)."""
        mv = self._mv
        return {
            "omega_e": mv[_M_WE],
            "omega_c": mv[_M_WC],
            "omega_w": mv[_M_WW],
            "x_c": mv[_M_XC],
            "p_a": mv[_M_PA],
            "engine_torque": mv[_M_TE],
        }

    def measurements(self) -> Measurements:
        """What the sensors (:mod:`plant_emulator.sensors`; ideal by default) and the driver's pedal / shift
        request report at :attr:`t`."""
        mv, zv = self._mv, self._zv
        if self._sensors is not None:
            r = {**self._true_sensed(), **self._sensors.readings}
            we, wc, ww, xc, pa, te = (r[n] for n in SENSED)
        else:
            we, wc, ww, xc, pa, te = mv[_M_WE], mv[_M_WC], mv[_M_WW], mv[_M_XC], mv[_M_PA], mv[_M_TE]
        gear = zv[L.Z_GEAR]
        if gear > 0 or zv[L.Z_TARGET] == 0:
            syn = _IN_GEAR
        elif mv[_M_TS] > 0.0:
            syn = _SYNCHRONIZING
        else:
            syn = _NEUTRAL_IDLE
        return Measurements(
            we,
            wc,
            ww,
            xc,
            pa,
            te,
            gear,
            syn,
            self._pedal,
            self.driver.shift_request,
            self._brake,
        )

    def _brake_pedal(self, t: float) -> float:
        """The driver's brake pedal at t [s] (0 for a scenario that never brakes: no lookup)."""
        if not self._uses_brake:
            return 0.0
        return self.driver.brake(t, self._pedal, self._mv[_M_TSH], self._hold_torque)

    def step(self, cmd: Commands, dt: float = 1e-3) -> None:
        """Apply ``cmd`` over [t, t + dt) (one bus cycle) with fixed RK4 sub-steps; events inside."""
        mv = self._mv
        mv[_M_I] = cmd.solenoid_current
        mv[_M_TE_REQ] = cmd.engine_torque_request
        mv[_M_TS] = cmd.synchro_torque
        mv[_M_GEAR] = cmd.gear_request
        nsub = self._nsub.get(dt)
        if nsub is None:
            nsub = self._substeps(dt)
        t0 = self._t
        nev = step_cycle_mem(self._mem, self.z, self.p, t0, dt, nsub, self._ratio)
        t = self._t = t0 + dt
        if nev:
            self._log_events(nev)
        if self._sensors is not None:
            self._sensors.sample(t0, dt, self._true_sensed())
        self._pedal = self._pedal_hold if t >= self._pedal_hold_t else self.scenario.pedal(t)
        if self._uses_brake:
            self._brake = self._brake_pedal(t)
            self.u[L.U_BRAKE] = self._brake
        rule = self.driver.update(t, mv[_M_WE], self._zv[L.Z_GEAR], mv[_M_WC])
        if rule is not None:
            self.events.append(
                PlantEvent(
                    t, "SHIFT_REQUEST", {"direction": rule.direction, "from_gear": rule.from_gear, "omega_e": mv[_M_WE]}
                )
            )

    def warm_up(self) -> None:
        """Compile the Numba kernel now by stepping a throwaway twin of this plant (this plant is untouched)."""
        Plant(self.params, self.wear, self.scenario).step(
            Commands(solenoid_current=0.0, engine_torque_request=0.0, synchro_torque=0.0, gear_request=0)
        )

    def _substeps(self, dt: float) -> int:
        if not dt > 0.0:
            raise ValueError(f"plant step dt={dt} s must be positive")
        nsub = max(1, int(round(dt / self._h)))
        if self._ratio > 1 and nsub % self._ratio:
            nsub += self._ratio - nsub % self._ratio
        if nsub >= L.XCH_LEN:
            raise ValueError(f"plant step dt={dt} s is too long for the {self._h} s sub-step: use dt <= 0.4 s")
        if len(self._nsub) >= _NSUB_CACHE:  # a cache, not a record: a caller whose dt varies every step
            self._nsub.clear()  # (a wall-clock dt) must not grow it by ~76 B a step
        self._nsub[dt] = nsub
        return nsub

    # -- truth ----------------------------------------------------------------------------------------
    def _log_events(self, nev: int) -> None:
        je, jc = self.params.engine.j_e_kgm2, self.params.driveline.j_c_kgm2
        rows = sorted(self._ev[: min(nev, L.EV_MAX)].tolist(), key=lambda r: r[0])
        for row in rows:
            t, kind, a, b, c = (float(v) for v in row)
            k = int(kind)
            d: dict[str, Any]
            if k == L.EV_LOCKUP:
                d = {
                    "slip_accel_before": a,
                    "slip_before": b,
                    "torque_needed": c,
                    "clutch_accel_jump": je / (je + jc) * a,
                }
            elif k == L.EV_BREAKAWAY:
                d = {"torque_needed": a, "capacity": b, "x_c": c}
            elif k == L.EV_GEAR_OUT:
                d = {"from_gear": int(a), "clutch_torque": b, "to_gear": int(c)}
            elif k == L.EV_GEAR_IN:
                d = {"gear": int(a), "speed_mismatch": b, "omega_target": c}
            elif k == L.EV_STALL:
                d = {"omega_e": a, "omega_c": b}
            elif k == L.EV_END_STOP:
                d = {"side": "open" if a > 0.5 else "closed", "x_c": b, "v_c": c}
            elif k in (L.EV_BRAKE_HOLD, L.EV_BRAKE_SLIP):
                d = {"torque_at_rest": a, "capacity": b, "omega_w": c}
            elif k == L.EV_GEAR_OUT_BLOCKED:
                d = {"clutch_torque": a, "requested": int(b), "gear": int(c)}
            else:
                d = {"direction": int(a), "slip": b, "torque_needed": c}
            self.events.append(PlantEvent(t, EVENT_NAMES.get(k, str(k)), d))
        if nev > L.EV_MAX:
            self.events.append(PlantEvent(self._t, "EVENTS_DROPPED", {"count": nev - L.EV_MAX}))

    def mode(self) -> str:
        """ "engaged" (clutch stuck, in gear), "slipping" (in gear) or "neutral-sync" (out of gear)."""
        if self.z[L.Z_GEAR] == 0:
            return "neutral-sync"
        return "engaged" if self.z[L.Z_LOCKED] else "slipping"

    def truth(self) -> dict:
        """True states and derived quantities at :attr:`t` (SI units; ``mode`` is a string)."""
        x, z, a = self.x, self.z, self.aux
        rw = self.params.vehicle.wheel_radius_m
        return {
            "t": self._t,
            "omega_e": float(x[L.X_WE]),
            "omega_c": float(x[L.X_WC]),
            "omega_m": float(x[L.X_WM]),
            "omega_w": float(x[L.X_WW]),
            "omega_sl": float(x[L.X_WE] - x[L.X_WC]),
            "dtheta_cm": float(x[L.X_DCM]),
            "dtheta_mw": float(x[L.X_DMW]),
            "x_c": float(x[L.X_XC]),
            "v_c": float(x[L.X_VC]),
            "p_a": float(x[L.X_PA]),
            "y_v": float(x[L.X_YV]),
            "v_v": float(x[L.X_VV]),
            "current": float(self.u[L.U_I]),
            "T_e": float(a[L.A_TE]),
            "T_e_request": float(self.u[L.U_TE]),
            "T_e_max": float(a[L.A_TEMAX]),
            "T_e_min": float(a[L.A_TEMIN]),
            "T_c": float(a[L.A_TC]),
            "T_c_char": float(a[L.A_TCHAR]),
            "T_c_capacity": float(a[L.A_TCAP]),
            "T_c_needed": float(a[L.A_TNEED]),
            "T_s": float(a[L.A_TS]),
            "T_L": float(a[L.A_TL]),
            "T_loss": float(a[L.A_TLOSS]),
            "T_shaft": float(a[L.A_TSH]),
            "T_damper": float(a[L.A_TDC]),
            "F_spring": float(a[L.A_FSPR]),
            "Q": float(a[L.A_Q]),
            "gear": int(z[L.Z_GEAR]),
            "target_gear": int(z[L.Z_TARGET]),
            "locked": bool(z[L.Z_LOCKED]),
            "engine_running": bool(z[L.Z_RUNNING]),
            "mode": self.mode(),
            "slip_accel": float(a[L.A_SLIPACC]),
            "vehicle_accel": float(a[L.A_VACC]),
            "vehicle_speed": float(x[L.X_WW] * rw),
            "omega_target": float(a[L.A_WTGT]),
            "pedal": self._pedal,
            "brake_pedal": self._brake,
            "T_brake": float(a[L.A_TB]),
            "brake_held": bool(z[L.Z_BRAKE_HELD]),
            "brake_work": float(x[L.X_E_BRAKE]),
            "shift_request": self.driver.shift_request,
            "engine_work": float(x[L.X_E_ENG]),
            "dissipated": float(x[L.X_E_CL]),
            "load_work": float(x[L.X_E_LOAD]),
            "loss_work": float(x[L.X_E_LOSS]),
            "damping_work": float(x[L.X_E_DAMP]),
            "synchro_work": float(x[L.X_E_SYNC]),
            "event_energy": float(x[L.X_E_JUMP]),
            "stored_energy": float(stored_energy(x, z, self.p)),
            "main_inertia": float(main_inertia(z, self.p)),
        }


def kmh(v_m_s: float) -> float:
    """m/s -> km/h (for printed tables only)."""
    return v_m_s * 3.6


def rpm(omega: float) -> float:
    """rad/s -> rpm (for printed tables only)."""
    return omega * 30.0 / math.pi
