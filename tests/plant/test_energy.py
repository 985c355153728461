"""Energy balance over a slipping interval: engine work = driveline kinetic/elastic energy change
+ clutch dissipation int(w_sl*Tc) + load, loss and damping work, within 1 %."""

from __future__ import annotations

import numpy as np
import pytest

from tests.plant.plant_helpers import as_array, drive, kinetic_energy, make_plant


def _launch(params, record):
    # moving slowly in 1st with the engine racing: the clutch closes from the kiss point and slips throughout
    pl = make_plant(gear=1, v0=3.0, we0=350.0, xc0=0.0165)
    record.append(pl.truth())
    drive(pl, 0.2, 0.80, 120.0, 1, record=record)
    drive(pl, 0.8, 0.76, 120.0, 1, record=record)
    return pl


def test_energy_balance_over_slipping_interval(params):
    rec = []
    pl = _launch(params, rec)
    assert all(r["mode"] == "slipping" for r in rec) and not pl.events
    t = as_array(rec, "t")
    assert as_array(rec, "T_c")[-1] > 100.0 and np.ptp(as_array(rec, "omega_w")) > 5.0  # real transfer
    # every term integrated independently from the 1 ms truth samples (trapezoid)
    w_e, w_c, w_m, w_w = (as_array(rec, k) for k in ("omega_e", "omega_c", "omega_m", "omega_w"))
    e_eng = np.trapezoid(as_array(rec, "T_e") * w_e, t)
    e_cl = np.trapezoid(as_array(rec, "T_c") * (w_e - w_c), t)
    e_load = np.trapezoid((as_array(rec, "T_L") + as_array(rec, "T_loss")) * w_w, t)
    i = params.driveline.total_ratio(1)
    e_damp = np.trapezoid(
        params.driveline.beta_cm_nms_rad * (w_c - w_m) ** 2 + params.driveline.beta_tw_nms_rad * (w_m / i - w_w) ** 2, t
    )
    d_stored = kinetic_energy(rec[-1], params) - kinetic_energy(rec[0], params)
    balance = d_stored + e_cl + e_load + e_damp
    assert e_cl > 0.2 * e_eng  # a slipping interval that dissipates a lot
    assert balance == pytest.approx(e_eng, rel=0.01)
    # and the plant's own accumulators close the balance far tighter
    tr0, tr1 = rec[0], rec[-1]
    acc = {k: tr1[k] - tr0[k] for k in ("engine_work", "dissipated", "load_work", "loss_work", "damping_work")}
    closed = d_stored + acc["dissipated"] + acc["load_work"] + acc["loss_work"] + acc["damping_work"]
    assert closed == pytest.approx(acc["engine_work"], rel=1e-4)
    assert acc["dissipated"] == pytest.approx(e_cl, rel=0.01)


def test_energy_closes_across_lockup_and_gear_change(params):
    """With events (lock-up merge, gear out/in) the plant books the stored-energy jumps explicitly."""
    from hilbus.bench import Bench
    from plant_emulator import Plant
    from plant_emulator.demo import OpenLoopSequence

    pl = Plant.create(scenario="launch_1_2")
    seq = OpenLoopSequence(pl)
    tr0 = pl.truth()
    Bench(pl, seq).run(7000)
    tr1 = pl.truth()
    kinds = [e.kind for e in pl.events]
    assert "LOCKUP" in kinds and "GEAR_IN" in kinds
    terms = ("dissipated", "load_work", "loss_work", "damping_work", "synchro_work", "event_energy")
    out = sum(tr1[k] - tr0[k] for k in terms) + tr1["stored_energy"] - tr0["stored_energy"]
    assert out == pytest.approx(tr1["engine_work"] - tr0["engine_work"], rel=1e-4)
