#!/usr/bin/env python3
"""Benchmark the plant emulator: real-time factor on a scenario with the full actuator model, and the
same equations integrated with scipy's solve_ivp in the same run, with their ratio.

Both runs are driven by the same open-loop command sequence (plant_emulator.demo.OpenLoopSequence: no
ECU). The solve_ivp run integrates the very same right-hand side (plant_emulator.kernel.evaluate) over
each 1 ms bus cycle with the commands held, then applies the same discrete switches (lock-up,
break-away, gear out/in, stall, end stops) at the cycle end. It is slow, so it covers only the first
--ivp-seconds of the scenario; a real-time factor is a rate, so the two are compared on that segment.

The machine is shared, so the full-scenario run is repeated (--repeat) and the best and the median are
printed, with the load average (1 min) before and after: a figure measured under load is slower than
the plant is, and the target verdict says at which load it was measured.

    python tools/bench_plant.py [--scenario default] [--repeat 3] [--ivp-seconds 2] [--ivp-method Radau]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from hilbus.bench import Bench, cycles
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.contract.signals import Commands, Measurements
from plant_emulator import Plant
from plant_emulator import layout as L
from plant_emulator.demo import OpenLoopSequence
from plant_emulator.jit import JIT_ENABLED
from plant_emulator.kernel import clutch_update, evaluate, gearbox_update, stall_update, stop_update


class TimedPlant:
    """The plant as a bench :class:`~hilbus.contract.protocols.PlantModel`, summing the wall time spent in
    its own ``measurements()`` and ``step()`` into :attr:`in_plant` (the command source is left out)."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.in_plant = 0.0

    @property
    def t(self) -> float:
        return self.plant.t

    def measurements(self) -> Measurements:
        t0 = time.perf_counter()
        m = self.plant.measurements()
        self.in_plant += time.perf_counter() - t0
        return m

    def step(self, cmd: Commands, dt: float = BASE_PERIOD_S) -> None:
        t0 = time.perf_counter()
        self.plant.step(cmd, dt)
        self.in_plant += time.perf_counter() - t0

    def truth(self) -> Mapping[str, Any]:
        return self.plant.truth()


def run_plant(scenario: str, seconds: float | None) -> tuple[float, float, float, Plant]:
    """Fixed-step plant: returns (simulated s, wall s in the plant, wall s of the whole loop, plant)."""
    pl = Plant.create(scenario=scenario)
    timed = TimedPlant(pl)
    bench = Bench(timed, OpenLoopSequence(pl))
    t_loop = time.perf_counter()
    bench.run(cycles(pl.scenario.duration_s if seconds is None else seconds))
    loop = time.perf_counter() - t_loop
    return pl.t, timed.in_plant, loop, pl


class IvpPlant:
    """The same equations through solve_ivp, as a bench PlantModel: each step integrates the right-hand side
    (plant_emulator.kernel.evaluate) over the cycle with the commands held, then applies the discrete
    switches at the cycle end, on the state arrays of ``pl``."""

    def __init__(self, pl: Plant, method: str, rtol: float) -> None:
        self.pl, self.method, self.rtol = pl, method, rtol
        self.dx, self.aux = np.zeros(L.NX), np.zeros(L.NA)
        self.w = np.zeros((6, L.NX))
        self.ev = np.zeros((L.EV_MAX, L.EV_COLS))
        self.atol = np.full(L.NX, 1e-6)
        self.atol[[L.X_XC, L.X_VC, L.X_DCM, L.X_DMW]] = 1e-9
        self.atol[L.X_YV] = 1e-10
        self.atol[L.X_VV] = 1e-8
        self.atol[L.X_PA] = 10.0
        self.atol[L.X_E_ENG :] = 1e-3
        self.t = 0.0

    def _f(self, t: float, xx: np.ndarray) -> np.ndarray:
        pl = self.pl
        evaluate(xx, pl.z, pl.p, pl.u, self.dx, self.aux)
        return self.dx.copy()

    def measurements(self) -> Measurements:
        return self.pl.measurements()

    def step(self, cmd: Commands, dt: float = BASE_PERIOD_S) -> None:
        pl, t = self.pl, self.t
        x, z, p, u = pl.x, pl.z, pl.p, pl.u
        u[:] = (cmd.solenoid_current, cmd.engine_torque_request, cmd.synchro_torque, cmd.gear_request)
        sol = solve_ivp(self._f, (t, t + dt), x.copy(), method=self.method, rtol=self.rtol, atol=self.atol)
        x[:] = sol.y[:, -1]
        t = self.t = t + dt
        nev = stop_update(x, z, p, t, self.ev, 0)
        nev = stall_update(x, z, p, t, self.ev, nev)
        nev = clutch_update(x, z, p, u, x[L.X_XC], t, dt, self.ev, nev, self.w)
        gearbox_update(x, z, p, u, x[L.X_XC], t, self.ev, nev, self.w)
        evaluate(x, z, p, u, self.dx, pl.aux)
        pl._t = t
        pl._pedal = pl.scenario.pedal(t)
        pl.driver.update(t, x[L.X_WE], int(z[L.Z_GEAR]), x[L.X_WC])

    def truth(self) -> Mapping[str, Any]:
        return self.pl.truth()


def run_ivp(scenario: str, seconds: float, method: str, rtol: float) -> tuple[float, float, Plant]:
    """The same equations through solve_ivp, one call per 1 ms cycle; returns (simulated s, wall s, plant)."""
    pl = Plant.create(scenario=scenario)
    ivp = IvpPlant(pl, method, rtol)
    bench = Bench(ivp, OpenLoopSequence(pl))
    t_wall = time.perf_counter()
    bench.run(cycles(seconds))
    return ivp.t, time.perf_counter() - t_wall, pl


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="plant emulator real-time factor vs solve_ivp")
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--ivp-seconds", type=float, default=2.0, help="scenario segment for the solve_ivp run [s]")
    ap.add_argument("--ivp-method", default="Radau", choices=["Radau", "BDF", "LSODA"])
    ap.add_argument("--ivp-rtol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3, help="full-scenario runs (best and median printed)")
    a = ap.parse_args(argv)
    if a.repeat < 1:
        print("bench_plant: --repeat must be at least 1", file=sys.stderr)
        return 2
    try:
        run_plant(a.scenario, 0.2)  # JIT compile / load the cache outside the timing
        load0 = os.getloadavg()[0]
        runs = [run_plant(a.scenario, None) for _ in range(a.repeat)]
        load1 = os.getloadavg()[0]
        seg_sim, seg_plant_s, _, seg_pl = run_plant(a.scenario, a.ivp_seconds)
        ivp_sim, ivp_s, ivp_pl = run_ivp(a.scenario, a.ivp_seconds, a.ivp_method, a.ivp_rtol)
    except ValueError as exc:
        print(f"bench_plant: {exc}", file=sys.stderr)
        return 2
    sim, _, _, pl = runs[0]
    walls = sorted(r[1] for r in runs)
    plant_s, plant_med = walls[0], walls[len(walls) // 2]
    loop_s = min(r[2] for r in runs)
    print(
        f"plant emulator benchmark ({platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}, numba JIT {'on' if JIT_ENABLED else 'OFF'}, "
        f"1 ms cycle, RK4 sub-step {pl.params.integration.substep_s * 1e6:.0f} us, "
        f"driveline ratio {pl.params.integration.driveline_substep_ratio})"
    )
    kinds = [e.kind for e in pl.events]
    print(
        f"scenario {a.scenario!r}: {sim:.1f} s simulated, events: "
        + ", ".join(f"{k} x{kinds.count(k)}" for k in dict.fromkeys(kinds))
    )
    print(
        f"  load average (1 min) {load0:.2f} before, {load1:.2f} after, on {os.cpu_count()} cores; "
        f"best and median of {a.repeat} runs:"
    )
    print(
        f"  fixed-step plant (step + measurements): {plant_s:.3f} s wall -> real-time factor {sim / plant_s:8.1f}x"
        f"   ({plant_s / sim * 1e3:.2f} us per 1 ms cycle); median {sim / plant_med:.1f}x"
        f" ({plant_med / sim * 1e3:.2f} us)"
    )
    print(f"  whole loop incl. the open-loop command source: {loop_s:.3f} s -> {sim / loop_s:8.1f}x")
    rtf_best, rtf_med = sim / plant_s, sim / plant_med
    verdict = (
        "met (best and median)" if rtf_med >= 100.0 else "met by the best run only" if rtf_best >= 100.0 else "NOT met"
    )
    print(f"  target >= 100x real time: {verdict}, at load average {max(load0, load1):.2f} on {os.cpu_count()} cores")
    print(f"first {a.ivp_seconds:g} s of the scenario (same commands):")
    rtf_seg = seg_sim / seg_plant_s
    rtf_ivp = ivp_sim / ivp_s
    print(f"  fixed-step plant:                          real-time factor {rtf_seg:10.2f}x")
    print(f"  solve_ivp {a.ivp_method} rtol {a.ivp_rtol:g}, per cycle:       real-time factor {rtf_ivp:10.4f}x")
    print(f"  ratio fixed-step / solve_ivp: {rtf_seg / rtf_ivp:.0f}x")
    d = {k: abs(seg_pl.truth()[k] - ivp_pl.truth()[k]) for k in ("omega_e", "omega_w", "x_c", "p_a")}
    print(
        "  end-of-segment difference plant vs solve_ivp: " + ", ".join(f"{k} {v:.3g}" for k, v in d.items()) + " (SI)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
