"""The robustness matrix's judge and command line (tools/amt_hil/robustness.py); its runs are a benchmark."""

import dataclasses
import math

from amt_hil.robustness import MATRIX, judge_row, main
from plant_emulator.kpi import PAPER_TABLE_I, ShiftKpi


def _row(name="2-3", dt=0.5, lurch=10.0, **kw) -> ShiftKpi:
    """A complete shift: request at 10 s, gear in 0.25 s later, lock-up dt after that."""
    t0 = 10.0
    base = dict(name=name, to_gear=3, t_request=t0, t_gear_in=t0 + 0.25, t_torque=t0 + 0.3, t_lockup=t0 + 0.25 + dt)
    base |= dict(E_d=500.0, dt_engagement=dt - 0.05, dt_shift=dt + 0.25, slip_accel_lockup=lurch)
    base |= dict(omega_e_min=200.0, jerk_peak=1.0, stall=False)
    return dataclasses.replace(ShiftKpi(**base), **kw)


def test_the_issues_criteria_and_nothing_else():
    e_d, dt, lurch = PAPER_TABLE_I["2-3"]
    assert judge_row(_row(dt=dt, lurch=0.5 * lurch)) == ()  # on the limits: passes
    assert judge_row(_row(E_d=2 * e_d)) == ()  # E_d is shown, not judged
    assert judge_row(_row(dt=dt + 0.01))[0].startswith("dt ")
    assert judge_row(_row(lurch=0.5 * lurch + 1.0))[0].startswith("lurch ")
    assert judge_row(_row(rollback_m=0.06)) == ("rollback 0.060 m",)
    assert judge_row(_row(rollback_m=0.05)) == ()
    assert judge_row(_row(stall=True)) == ("stall",)
    unfinished = _row(t_lockup=math.nan, E_d=math.nan, slip_accel_lockup=math.nan, reached=False)
    assert judge_row(unfinished) == ("not reached",)


def test_every_case_coasts_and_has_a_unique_name():
    assert len({c.name for c in MATRIX}) == len(MATRIX)
    assert all(k != "gearbox.wheel_held_out_of_gear" for c in MATRIX for k, _ in c.overrides)  # added by run_case


def test_a_pattern_that_matches_nothing_is_one_line_and_exit_2(capsys):
    assert main(["--only", "nope*"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope*" in err
    assert main(["--list"]) == 0


def test_a_shift_without_a_paper_figure_is_judged_on_completion_only():
    assert judge_row(_row(name="3-2", dt=5.0, lurch=500.0)) == ()


def test_every_case_runs_coasting(monkeypatch):
    import amt_hil.robustness as rb

    seen = {}

    def fake(scenario, clutch, **kw):
        seen.update(kw["overrides"])
        raise ValueError("stop here")

    monkeypatch.setattr(rb, "run_closed_loop", fake)
    v = rb.run_case(MATRIX[0])
    assert seen["gearbox.wheel_held_out_of_gear"] is False and v.error == "stop here" and not v.passed
