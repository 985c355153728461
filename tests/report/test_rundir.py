"""Reading a run folder's CSV files for the report keeps only what the figures show: the rows inside the
shifts' windows, the first and the last, and every change of a slowly changing signal (the kiss-point
estimate), so that an hour's run does not have to fit in memory as Python objects."""

from __future__ import annotations

import math

from amt_hil.report.rundir import AFTER_S, BEFORE_S, UNFINISHED_S, _columns, shift_spans


def test_rows_outside_the_windows_are_left_out_but_changes_are_kept(tmp_path):
    path = tmp_path / "ecu.csv"
    rows = ["step,t_s,phase,kiss_estimate"]
    rows += [f"{k},{k * 1e-3!r},{k % 3},{0.016 if k < 700 else 0.0155}" for k in range(1001)]
    path.write_text("\n".join(rows) + "\n")
    got = _columns(path, ("t_s", "kiss_estimate", "absent"), [(0.2, 0.25), (0.5, 0.5)], changes="kiss_estimate")
    steps = [round(t * 1e3) for t in got["t_s"]]
    assert steps == [0, *range(200, 251), 500, 700, 1000]  # the first row, the windows, the change, the last
    assert "absent" not in got and got["kiss_estimate"][-1] == 0.0155
    assert len(_columns(path, ("t_s",))["t_s"]) == 1001  # no spans: every row


def test_shift_windows_close_at_the_next_request():
    nan = math.nan
    kpis = [
        {"t_request": 0.5, "t_lockup": 2.1},
        {"t_request": 4.5, "t_lockup": nan},  # unfinished: up to the next request at most
        {"t_request": 5.0, "t_lockup": nan},
        {"t_request": nan, "t_lockup": nan},  # never requested: no window
    ]
    assert shift_spans(kpis, t_end=9.0) == [
        (0.5 - BEFORE_S, 2.1 + AFTER_S),
        (4.5 - BEFORE_S, 5.0),
        (5.0 - BEFORE_S, min(5.0 + UNFINISHED_S, 9.0)),
        None,
    ]
