"""The one parameter declaration: packing, the kernel's index constants (``P_*``) and the dataclasses agree for
every field; the derived slots equal their formulas written out here; the TOML loader's errors; and reading
the parameters does not import Numba."""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
from dataclasses import fields, replace
from typing import Any

import pytest

from plant_emulator import param_array
from plant_emulator.param_array import pack
from plant_emulator.param_file import default_params_path, load_params
from plant_emulator.params import SECTIONS, slot_of

KERNEL_SECTIONS = [name for name, cls in SECTIONS.items() if any(slot_of(f) for f in fields(cls))]


def _index(name: str) -> int:
    i = getattr(param_array, f"P_{name}")
    assert type(i) is int, name  # a plain int: Numba freezes it as a constant
    return i


def approx(x: float) -> Any:
    return pytest.approx(x, rel=1e-14)


def _distinct(params, flag: bool):
    """A copy of ``params`` in which every declared number differs from every other (floats x.5, table and
    vector entries x.25, each column filled to its capacity) and every bool is ``flag``."""
    k = itertools.count()
    new = {}
    for sec in KERNEL_SECTIONS:
        obj = getattr(params, sec)
        kw: dict[str, Any] = {}
        for f in fields(obj):
            s = slot_of(f)
            if s is None:
                continue
            if f.type == "bool":
                kw[f.name] = flag
            elif f.type == "float":
                kw[f.name] = 1000.5 + next(k)
            else:
                base = 100.0 * next(k)
                kw[f.name] = tuple(base + i + 0.25 for i in range(s.size))
        new[sec] = replace(obj, **kw)
    return params.replace(**new)


@pytest.mark.parametrize("flag", [True, False])
def test_every_declared_field_reads_back_at_its_index(params, flag):
    tree = _distinct(params, flag)
    p = pack(tree, "new")
    checked = 0
    for sec in KERNEL_SECTIONS:
        for f in fields(SECTIONS[sec]):
            s = slot_of(f)
            if s is None:
                assert f.name == "wear", f"{sec}.{f.name} has no kernel slot"
                continue
            value = getattr(getattr(tree, sec), f.name)
            i = _index(s.name)
            if isinstance(value, tuple):
                assert list(p[i : i + len(value)]) == list(value), f"{sec}.{f.name}"
                if s.count:
                    assert p[_index(s.count)] == len(value), f"{sec}.{f.name} point count"
            else:
                assert p[i] == (1.0 if value is True else 0.0 if value is False else value), f"{sec}.{f.name}"
            checked += 1
    assert checked >= 80


def test_slots_tile_the_array_without_gaps_or_overlaps():
    taken: list[int] = []
    counts = set()
    for cls in SECTIONS.values():
        for f in fields(cls):
            s = slot_of(f)
            if s is None:
                continue
            taken += range(_index(s.name), _index(s.name) + s.size)
            if s.count and s.count not in counts:
                counts.add(s.count)
                taken.append(_index(s.count))
    for d in param_array.DERIVED:
        taken += range(_index(d.name), _index(d.name) + d.size)
    assert sorted(taken) == list(range(param_array.NP))


def test_derived_slots_are_their_formulas(params):
    q = params.replace(vehicle__grade_rad=0.05)
    p = pack(q, "medium")
    v, a, d, c = q.vehicle, q.actuator, q.driveline, q.clutch
    w = c.wear["medium"]
    kiss = c.x_kiss_new_m + c.wear_shift_sign * w.shift_m
    assert p[_index("JW")] == approx(v.mass_kg * v.wheel_radius_m**2 + v.wheels_inertia_kgm2)
    assert p[_index("CDA")] == approx(v.drag_coefficient * v.frontal_area_m2)
    assert p[_index("XKISS")] == approx(kiss)
    assert p[_index("XFULL")] == approx(kiss - w.span_m)
    assert p[_index("TMAX")] == w.t_max_nm
    assert p[_index("REL_GAIN")] == approx(1.0 / (2.0 * c.mu * c.r_eff_m * c.lever_ratio))
    assert p[_index("XREST")] == approx(kiss - w.span_m - c.rest_gap_m)
    assert p[_index("CQ")] == approx(a.discharge_coefficient * a.port_width_m * math.sqrt(2.0 / a.oil_density_kg_m3))
    assert p[_index("PATM_N")] == approx(a.atmospheric_pressure_pa ** (1.0 / a.air_polytropic))
    assert p[_index("ROLL")] == approx(v.mass_kg * v.gravity_m_s2 * v.rolling_resistance * math.cos(0.05))
    assert p[_index("GRADEF")] == approx(v.mass_kg * v.gravity_m_s2 * math.sin(0.05))
    for g, ig in enumerate(d.gear_ratios, start=1):
        assert p[_index("ITOT") + g - 1] == approx(ig * d.final_drive)
        jeq = d.j_m_kgm2 + (d.j_s1_kgm2 + d.j_s2_kgm2 + d.j_t_kgm2 / d.final_drive**2) / ig**2
        assert p[_index("JEQ") + g - 1] == approx(jeq)


def test_pack_rejects_tables_and_vectors_that_do_not_fit(params):
    e = params.engine
    with pytest.raises(ValueError, match="exactly 5"):
        pack(params.replace(driveline__gear_ratios=(3.0, 2.0, 1.5, 1.0)))
    with pytest.raises(ValueError, match="2..12 points"):
        pack(params.replace(engine__full_load_speed_rad_s=tuple(range(13)), engine__full_load_torque_nm=(100.0,) * 13))
    with pytest.raises(ValueError, match="matching lengths"):
        pack(params.replace(engine__drag_torque_nm=e.drag_torque_nm[:-1]))
    with pytest.raises(ValueError, match="must increase"):
        pack(params.replace(engine__drag_speed_rad_s=tuple(reversed(e.drag_speed_rad_s))))
    with pytest.raises(ValueError, match="unknown clutch wear"):
        pack(params, "ancient")


def test_an_undeclared_slot_is_an_import_error():
    with pytest.raises(ImportError):
        exec("from plant_emulator.param_array import P_NO_SUCH_SLOT", {})


@pytest.mark.parametrize(
    "edit, message",
    [
        (("j_e_kgm2 = 0.20", ""), r"\[engine\]: missing key\(s\) j_e_kgm2"),
        (("j_e_kgm2 = 0.20", "j_e_kgm2 = 0.20\nj_x = 1.0"), r"\[engine\]: unknown key\(s\) j_x"),
        (("idle_governor = true", "idle_governor = 1"), "idle_governor = 1 has the wrong type"),
        (("[watchdog]", "[watchdog_]"), r"missing section\(s\) \[watchdog\]"),
        (("[clutch.wear.new]", "[clutch.wear.newer]"), r"\[clutch.wear.new\] is required"),
    ],
)
def test_parameter_file_errors_are_one_line(tmp_path, edit, message):
    text = default_params_path().read_text()
    assert edit[0] in text
    bad = tmp_path / "plant.toml"
    bad.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(ValueError, match=message) as exc:
        load_params(bad)
    assert "\n" not in str(exc.value)


def test_reading_parameters_and_scenarios_does_not_import_numba():
    code = (
        "import sys; import plant_emulator.param_file as f, plant_emulator.scenario as s; "
        "f.load_params(); s.load_scenario('default'); print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"
