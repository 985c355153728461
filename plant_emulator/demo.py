"""Open-loop demonstration drive: the default scenario's plant driven by a fixed command sequence (no ECU).

The sequence is time-scheduled and triggered by the driver (pedal press, shift request) and the gearbox
(gear engaged): clutch position set-points ramp open and closed, the engine torque request follows the
pedal map (pedal * Te,max(omega_e)) and is cut during a shift, and the synchronizer gets a fixed torque.
Because the valve is a flow valve, the position set-points are realised by a small position servo on the
measured x_c (a PI on the valve current); nothing looks at speeds or slip, so this is not a clutch
controller and it does not close the loops of the paper. It is the fallback main job and the benchmark's
command source.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import IO, Any

from hilbus.bench import Bench, Step, cycles
from hilbus.cli.common import make_parser, positive
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.signals import FRESH, Commands, EcuStatus, Fault, InputAges, Measurements, Phase

from .engine import full_load_torque
from .param_overrides import add_set_option
from .plant import Plant, kmh, rpm

#: the sequence's phases as the ECU's phases (for the status a bench observer sees)
_PHASES = {
    "standby": Phase.STANDBY,
    "launch": Phase.SLIPPING_CLOSING,
    "engaged": Phase.ENGAGED,
    "opening": Phase.SLIPPING_OPENING,
    "sync": Phase.SYNCHRONIZATION,
    "closing": Phase.SLIPPING_CLOSING,
}


class OpenLoopSequence:
    """Fixed command sequence: launch ramp, then for each shift request open / change gear / close.

    ``seq(m, t, dt) -> Commands`` computes the commands at time ``t``; as a bench controller
    (:class:`hilbus.contract.protocols.Controller`) :meth:`step` does the same on its own clock, which
    advances by ``dt`` per cycle from 0 exactly as the plant's does.
    """

    def __init__(
        self,
        plant: Plant,
        launch_s: float = 3.0,
        open_s: float = 0.2,
        close_s: float = 0.8,
        synchro_nm: float = 40.0,
        kp_a_m: float = 400.0,
        ki_a_ms: float = 2000.0,
        dt: float = BASE_PERIOD_S,
    ) -> None:
        self.plant = plant
        cur = plant.params.clutch.curve(plant.wear)
        self.x_kiss, self.x_full = cur.x_kiss_m, cur.x_full_m
        self.x_open = cur.x_kiss_m + 0.003
        self.x_closed = cur.x_full_m - 0.0005
        self.launch_s, self.open_s, self.close_s = launch_s, open_s, close_s
        self.synchro_nm = synchro_nm
        self.kp, self.ki = kp_a_m, ki_a_ms
        self.i0 = plant.params.actuator.null_current_a
        self.i_max = plant.params.actuator.current_max_a
        self.integ = 0.0
        self.phase = "standby"
        self.t_phase = 0.0
        self.x_from = plant.truth()["x_c"]
        self.gear = int(plant.truth()["gear"])
        self.next_gear = self.gear
        self.log: list[tuple[float, str]] = []
        self.dt = dt
        self.t = 0.0  #: the controller's clock [s] (bench use): t_k at the next step
        self._x_ref = self.x_open

    def _enter(self, phase: str, t: float, x_c: float) -> None:
        self.phase, self.t_phase, self.x_from = phase, t, x_c
        self.log.append((t, phase))

    def _ramp(self, t: float, x_to: float, dur: float) -> float:
        s = min(max((t - self.t_phase) / dur, 0.0), 1.0)
        return self.x_from + (x_to - self.x_from) * s

    def __call__(self, m: Measurements, t: float, dt: float = BASE_PERIOD_S) -> Commands:
        """The commands at time ``t`` [s] on measurements ``m``; ``dt`` is the servo's integration step."""
        te_pedal = m.pedal * float(full_load_torque(m.omega_e, self.plant.p))
        te, x_ref = self._drive_phases(m, t, te_pedal)
        te, ts, x_ref = self._shift_phases(m, t, te_pedal, te, x_ref)
        self._x_ref = x_ref
        return Commands(
            solenoid_current=self._servo(x_ref, m.x_c, dt),
            engine_torque_request=te,
            synchro_torque=ts,
            gear_request=self._gear_request(m),
        )

    def _drive_phases(self, m: Measurements, t: float, te_pedal: float) -> tuple[float, float]:
        """standby -> launch -> engaged (a phase entered here runs at once): (engine torque, x_c set-point)."""
        te, x_ref = te_pedal, self.x_open
        if self.phase == "standby":
            x_ref, te = self.x_open, 0.0
            if m.pedal > 0.05:
                self._enter("launch", t, self.x_kiss + 0.0005)  # step to the kiss point, then ramp
        if self.phase == "launch":
            x_ref = self._ramp(t, self.x_closed, self.launch_s)
            if t - self.t_phase >= self.launch_s:
                self._enter("engaged", t, m.x_c)
        if self.phase == "engaged":
            x_ref = self.x_closed
            if m.shift_request != 0 and 1 <= m.gear + m.shift_request <= 5:
                self.next_gear = m.gear + m.shift_request
                self._enter("opening", t, m.x_c)
        return te, x_ref

    def _shift_phases(
        self, m: Measurements, t: float, te_pedal: float, te: float, x_ref: float
    ) -> tuple[float, float, float]:
        """opening -> sync -> closing (-> engaged, next cycle): (engine torque, synchro torque, x_c set-point)."""
        ts = 0.0
        if self.phase == "opening":
            s = min((t - self.t_phase) / self.open_s, 1.0)
            te = te_pedal * (1.0 - s)
            x_ref = self._ramp(t, self.x_open, self.open_s)
            if s >= 1.0 and m.x_c > self.x_kiss + 0.001:
                self._enter("sync", t, m.x_c)
        if self.phase == "sync":
            te, ts, x_ref = 0.0, self.synchro_nm, self.x_open
            if m.gear == self.next_gear:
                self._enter("closing", t, self.x_kiss)
        if self.phase == "closing":
            x_ref = self._ramp(t, self.x_closed, self.close_s)
            if t - self.t_phase >= self.close_s:
                self._enter("engaged", t, m.x_c)
        return te, ts, x_ref

    def _gear_request(self, m: Measurements) -> int:
        if self.phase in ("standby", "launch"):
            return m.gear if m.gear else 1
        return self.next_gear if self.phase in ("sync", "closing", "engaged") else m.gear

    def _servo(self, x_ref: float, x_c: float, dt: float) -> float:
        """Valve current of the PI position servo (integrating only while the current is not saturated)."""
        err = x_ref - x_c
        cur = self.i0 + self.kp * err + self.integ
        if 0.0 < cur < self.i_max:
            self.integ += self.ki * err * dt
        return min(max(cur, 0.0), self.i_max)

    def step(
        self, m: Measurements, ages: InputAges = FRESH, e2e_error: bool = False, elapsed: int = 1
    ) -> tuple[Commands, EcuStatus]:
        """One bench cycle at the controller's clock (inputs are taken as fresh: an open-loop script)."""
        cmd = self(m, self.t, self.dt)
        self.t += self.dt
        status = EcuStatus(_PHASES[self.phase], self.next_gear, 0.0, self.x_kiss, Fault.NONE)
        return cmd, status

    def signals(self) -> Mapping[str, Any]:
        """The script's state after the last step: phase name, position set-point, servo integrator."""
        return {
            "t": self.t,
            "phase": self.phase,
            "x_c_ref": self._x_ref,
            "i_position": self.integ,
            "next_gear": self.next_gear,
        }


class _Samples:
    """Bench observer: (t, omega_e, omega_c, vehicle speed, gear, mode) at the end of every simulated second."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, float, int, str]] = []

    def __call__(self, step: Step) -> None:
        if step.k % 1000 == 999:
            tr = step.truth()
            self.rows.append((tr["t"], tr["omega_e"], tr["omega_c"], tr["vehicle_speed"], tr["gear"], tr["mode"]))


def run_open_loop(
    scenario: str = "default",
    clutch: str = "new",
    duration: float | None = None,
    dt: float = BASE_PERIOD_S,
    verbose: bool = True,
    out: IO[str] = sys.stdout,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Drive the scenario's plant with :class:`OpenLoopSequence` on the bench; returns a summary (events,
    speeds, wall time) and prints it when ``verbose``. ``overrides``: plant parameters, ``"section.field":
    value`` (after the scenario's [plant] table)."""
    plant = Plant.create(clutch=clutch, scenario=scenario, overrides=overrides)
    seq = OpenLoopSequence(plant, dt=dt)
    samples = _Samples()
    bench = Bench(plant, seq, dt=dt, observers=[samples])
    t0 = time.perf_counter()
    bench.run(cycles(plant.scenario.duration_s if duration is None else duration, dt))
    wall = time.perf_counter() - t0
    tr = plant.truth()
    summary = {
        "scenario": plant.scenario.name,
        "clutch": clutch,
        "simulated_s": plant.t,
        "wall_s": wall,
        "realtime_factor": plant.t / wall if wall > 0 else float("inf"),
        "events": list(plant.events),
        "final": tr,
        "samples": samples.rows,
    }
    if verbose:
        print(
            f"open-loop drive: scenario {plant.scenario.name!r}, clutch {clutch!r}, {plant.t:.1f} s simulated "
            f"in {wall:.2f} s ({summary['realtime_factor']:.0f}x real time)",
            file=out,
        )
        print("events:", file=out)
        for ev in plant.events:
            det = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in ev.detail.items())
            print(f"  {ev.t:8.3f} s  {ev.kind:<17} {det}", file=out)
        print("   t [s]  engine [rpm]  clutch [rpm]  speed [km/h]  gear  mode", file=out)
        for t, we, wc, v, g, mode in samples.rows[:: max(1, len(samples.rows) // 15)]:
            print(f"  {t:6.1f}  {rpm(we):12.0f}  {rpm(wc):12.0f}  {kmh(v):12.1f}  {g:4d}  {mode}", file=out)
        print(
            f"final: {kmh(tr['vehicle_speed']):.1f} km/h in gear {tr['gear']}, engine {rpm(tr['omega_e']):.0f} rpm, "
            f"clutch energy {tr['dissipated']:.0f} J",
            file=out,
        )
    return summary


def main(argv: list[str] | None = None, prog: str | None = None) -> int:
    """``python -m plant_emulator.demo`` (and ``plant-emulator demo``) ``[--scenario NAME] [--clutch WEAR]
    [--duration S]``: bad input is one line on stderr, exit 2."""
    ap = make_parser(prog or "python -m plant_emulator.demo", (__doc__ or "").splitlines()[0])
    ap.add_argument(
        "--scenario",
        default="default",
        metavar="FILE|NAME",
        help="scenario TOML file or packaged name (default: default)",
    )
    ap.add_argument("--clutch", default="new", choices=["new", "medium", "high"], help="clutch wear (default: new)")
    ap.add_argument(
        "--duration",
        type=positive,
        default=None,
        metavar="S",
        help="simulated seconds (default: the scenario's own length)",
    )
    add_set_option(ap)
    a = ap.parse_args(argv)
    try:
        from plant_emulator.param_overrides import parse_set

        run_open_loop(a.scenario, a.clutch, a.duration, overrides=parse_set(a.overrides))
    except (ValueError, OSError) as exc:
        print(f"{ap.prog}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
