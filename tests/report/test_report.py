"""The report of a run folder, read back: one short in-process run (default scenario cut at 5.8 s: the
launch completes, the 1-2 is requested but not locked, 2-3..4-5 never requested) written by
``closed_loop --out`` with its report; the figures are valid PNGs of the declared size and not blank,
report.md has a row per planned shift with its status, kpi.json agrees with kpi.csv, and ``amt-report``
behaves as a command (one line and exit 2 on a folder that is none, the report remade on a run folder)."""

from __future__ import annotations

import csv
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.image import imread

from amt_hil import closed_loop
from amt_hil.report import cli as report_cli
from amt_hil.report import figures
from amt_hil.report.build import KISS_FIGURE, figure_name, make_report
from amt_hil.report.rundir import load_run
from hilbus.contract.signals import Phase
from plant_emulator.kpi import planned_shifts
from plant_emulator.scenario import load_scenario

#: the default drive requests the 1-2 at 5.06 s; its gear is in about 0.26 s and lock-up about 1 s later
DURATION_S = 5.8


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    """The run without its report (--no-report), then ``amt-report RUN_DIR`` makes it: one report in all."""
    out = tmp_path_factory.mktemp("run")
    code = closed_loop.main(["--duration", str(DURATION_S), "--dbc-effects", "--out", str(out), "--no-report"])
    assert code == 0  # cut short by --duration: judged by nobody (the table says where each shift got)
    assert not (out / "report.md").exists()
    assert report_cli.main([str(out)]) == 0
    return out


def test_the_run_folder_holds_every_output(run_dir):
    for name in ("truth.csv", "ecu.csv", "events.csv", "kpi.csv", "kpi.json", "kpi.txt", "runinfo.json"):
        assert (run_dir / name).stat().st_size > 0, name
    for name in ("report.md", figure_name("N-1"), figure_name("1-2"), KISS_FIGURE):
        assert (run_dir / name).is_file(), name
    # never-requested shifts get no figure
    assert not (run_dir / figure_name("2-3")).exists()


@pytest.mark.parametrize("name", ["N-1", "1-2"])
def test_shift_figures_are_png_of_the_declared_size_and_not_blank(run_dir, name):
    path = run_dir / figure_name(name)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(path)
    assert img.shape[:2] == (round(11.5 * figures.DPI), round(8.5 * figures.DPI))  # figsize x dpi
    rgb = img[..., :3]
    ink = np.mean(np.any(rgb < 0.9, axis=-1))  # pixels clearly not white: curves, shading, text
    assert ink > 0.10, f"{name}: only {ink:.1%} of the figure is drawn"
    packed = (rgb * 255).astype(np.uint32) @ np.array([1 << 16, 1 << 8, 1], dtype=np.uint32)
    assert len(np.unique(packed)) > 20  # several colours: curves, phase shading, text


def test_report_has_a_row_per_planned_shift_with_its_status(run_dir):
    text = (run_dir / "report.md").read_text()
    planned = [name for name, _ in planned_shifts(load_scenario("default"))]
    assert planned == ["N-1", "1-2", "2-3", "3-4", "4-5"]
    rows = {line.split("|")[1].strip(): line.split("|")[2].strip() for line in text.splitlines() if line[:2] == "| "}
    assert [r for r in rows if r in planned] == planned
    assert rows["N-1"] == "complete" and rows["1-2"] == "no lock-up"
    assert all(rows[n] == "not reached" for n in ("2-3", "3-4", "4-5"))
    assert "- 1-2: no lock-up" in text and "- 4-5: not reached" in text  # the unfinished list with reasons
    assert "E_d [J]" in text and "min ω_e [rpm]" in text and "[rad/s²]" in text  # units in the header
    for name in ("N-1", "1-2"):
        assert f"]({figure_name(name)})" in text


def test_kpi_json_carries_the_csv_rows_and_their_units(run_dir):
    doc = json.loads((run_dir / "kpi.json").read_text())
    with open(run_dir / "kpi.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["name"] for r in doc["shifts"]] == [r["name"] for r in rows]
    for j, c in zip(doc["shifts"], rows, strict=True):
        assert j["status"] == c["status"]
        assert (j["E_d"] is None and math.isnan(float(c["E_d"]))) or j["E_d"] == float(c["E_d"])
    assert doc["units"]["E_d"] == "J" and doc["units"]["slip_accel_lockup"] == "rad/s^2"


def test_the_ecu_side_shows_the_papers_phases(run_dir):
    """Standby before the pedal press (0.5 s), slipping-closing during the launch, engaged after lock-up."""
    run = load_run(run_dir)
    t, ph = run.ecu["t_s"], run.ecu["phase"]
    lock = run.kpis[0]["t_lockup"]
    assert run.ecu_source.startswith("ecu.csv") and not run.missing
    assert ph[t < 0.5].tolist() == [Phase.STANDBY] * int(np.sum(t < 0.5))
    assert Phase.SLIPPING_CLOSING in ph[(t > 0.5) & (t < lock)]
    assert ph[np.searchsorted(t, lock + 0.1)] == Phase.ENGAGED


def test_amt_report_on_a_missing_folder_is_one_line_and_exit_2(tmp_path, capsys):
    assert report_cli.main([str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "nope" in err
    assert report_cli.main([str(tmp_path)]) == 2  # a folder, but no run folder
    assert "truth.csv" in capsys.readouterr().err


def test_closed_loop_makes_the_report_by_default(tmp_path, monkeypatch):
    made = []
    monkeypatch.setattr(
        "amt_hil.report.build.make_report", lambda folder: made.append(folder) or SimpleNamespace(report=folder)
    )
    assert closed_loop.main(["--scenario", "launch_1_2", "--duration", "0.2", "--out", str(tmp_path)]) == 0
    assert made == [tmp_path] and (tmp_path / "kpi.json").is_file()


def test_a_failing_plot_is_one_warning_and_the_run_keeps_its_files(run_dir, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise RuntimeError("no display\nat all")

    monkeypatch.setattr("amt_hil.report.build.shift_figure", broken)
    before = {p.name for p in run_dir.iterdir()}
    assert report_cli.report_after_run(run_dir, "closed_loop") is None
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("closed_loop: warning: no report (no display at all)")
    assert before <= {p.name for p in run_dir.iterdir()}
    with pytest.raises(RuntimeError):
        make_report(run_dir)
