"""The kernel's flat float64 parameter array, generated from the one declaration in :mod:`plant_emulator.params`.

Layout: the sections in :class:`~plant_emulator.params.PlantParams` order; in each, the fields that declare a
slot, in their order (a table: its point count, then each column's slots); then the values derived at pack
time, :data:`DERIVED`. Each slot's index is a module-level int ``P_<name>`` (``from .param_array import
P_JE``): Numba freezes such globals into the compiled code as constants, and :mod:`plant_emulator.jit` keys
its cache on the package's sources, so a changed declaration recompiles the kernel.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import N_GEARS, SECTIONS, ActuatorParams, PlantParams, Slot, VehicleParams, WearCurve, slot_of
from .table import put_table

GEARS = range(1, N_GEARS + 1)


def _cq(a: ActuatorParams) -> float:
    """Valve flow gain phi * w * sqrt(2 / rho) (eq. 18)."""
    return a.discharge_coefficient * a.port_width_m * (2.0 / a.oil_density_kg_m3) ** 0.5


def _rolling_force(v: VehicleParams) -> float:
    """m g f0 cos(grade) [N]."""
    return v.mass_kg * v.gravity_m_s2 * v.rolling_resistance * math.cos(v.grade_rad)


@dataclass(frozen=True, slots=True)
class Derived:
    """A slot computed at pack time, ``value(params, curve)``, for the clutch wear curve chosen then."""

    name: str
    value: Callable[[PlantParams, WearCurve], float | tuple[float, ...]]
    size: int = 1


#: The slots computed at pack time, after the declared fields.
DERIVED: tuple[Derived, ...] = (
    Derived("JW", lambda q, c: q.vehicle.j_w_kgm2),  # J_w [kg m^2], eq. (4)
    Derived("CDA", lambda q, c: q.vehicle.drag_coefficient * q.vehicle.frontal_area_m2),  # Cd * A [m^2]
    Derived("XKISS", lambda q, c: c.x_kiss_m),  # the chosen wear curve: kiss point [m]
    Derived("XFULL", lambda q, c: c.x_full_m),  # full-torque position [m]
    Derived("TMAX", lambda q, c: c.t_max_nm),  # full torque [N*m]
    Derived("REL_GAIN", lambda q, c: 1.0 / (2.0 * q.clutch.mu * q.clutch.r_eff_m * q.clutch.lever_ratio)),
    Derived("XREST", lambda q, c: c.x_full_m - q.clutch.rest_gap_m),  # engaged rest of the bearing [m]
    Derived("CQ", lambda q, c: _cq(q.actuator)),
    Derived("PATM_N", lambda q, c: q.actuator.atmospheric_pressure_pa ** (1.0 / q.actuator.air_polytropic)),
    Derived("ITOT", lambda q, c: tuple(q.driveline.total_ratio(g) for g in GEARS), N_GEARS),  # i_g * i_d
    Derived("JEQ", lambda q, c: tuple(q.driveline.j_eq_kgm2(g) for g in GEARS), N_GEARS),  # J_eq [kg m^2]
    Derived("ROLL", lambda q, c: _rolling_force(q.vehicle)),  # [N]
    Derived("GRADEF", lambda q, c: q.vehicle.mass_kg * q.vehicle.gravity_m_s2 * math.sin(q.vehicle.grade_rad)),
)


@dataclass(frozen=True, slots=True)
class Placed:
    """A declared field and the index of its first slot."""

    section: str
    field: str
    slot: Slot
    index: int


def _place() -> tuple[dict[str, int], tuple[Placed, ...], int]:
    """(index of every slot name, the placed fields, total size): the layout rule of the module docstring."""
    order: list[tuple[str, int]] = []  # (slot name, size) in layout order
    declared: list[tuple[str, str, Slot]] = []
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            s = slot_of(f)
            if s is None:
                continue
            if s.count and (s.count, 1) not in order:
                order.append((s.count, 1))
            order.append((s.name, s.size))
            declared.append((section, f.name, s))
    order += [(d.name, d.size) for d in DERIVED]
    index: dict[str, int] = {}
    at = 0
    for name, size in order:
        if name in index:
            raise ValueError(f"parameter slot P_{name} is declared twice")
        index[name] = at
        at += size
    return index, tuple(Placed(sec, fld, s, index[s.name]) for sec, fld, s in declared), at


INDEX, FIELDS, NP = _place()  #: slot name -> index; the placed fields; length of the array
globals().update({f"P_{name}": i for name, i in INDEX.items()})

_SCALARS = tuple(f for f in FIELDS if f.slot.size == 1 and not f.slot.count)
_VECTORS = tuple(f for f in FIELDS if f.slot.size > 1 and not f.slot.count)
_COLUMNS = tuple(f for f in FIELDS if f.slot.count)
_TABLES = tuple((x, y) for x in _COLUMNS for y in _COLUMNS if x.slot.count == y.slot.count and x.index < y.index)
if len(_TABLES) * 2 != len(_COLUMNS):
    raise ValueError("every parameter table needs exactly two columns (abscissae, then ordinates)")


def __getattr__(name: str) -> int:
    """Reached only for a name not defined above, e.g. a ``P_`` slot no declaration generates."""
    raise AttributeError(
        f"module {__name__!r} has no parameter slot {name!r}: slots are declared on the fields "
        "of plant_emulator.params and in param_array.DERIVED"
    )


def _section_value(params: PlantParams, f: Placed) -> Any:
    return getattr(getattr(params, f.section), f.field)


def pack(params: PlantParams, wear: str = "new") -> np.ndarray:
    """The flat float64 parameter array for the kernel, with the clutch wear curve ``wear``."""
    curve = params.clutch.curve(wear)
    p = np.zeros(NP)
    for f in _SCALARS:
        p[f.index] = float(_section_value(params, f))
    for f in _VECTORS:
        values = _section_value(params, f)
        if not isinstance(values, tuple) or len(values) != f.slot.size:
            raise ValueError(f"{f.section}.{f.field}: need exactly {f.slot.size} values")
        p[f.index : f.index + f.slot.size] = values
    for x, y in _TABLES:
        put_table(
            p,
            INDEX[x.slot.count],
            x.index,
            y.index,
            x.slot.size,
            _section_value(params, x),
            _section_value(params, y),
            f"{x.section} table {x.field}/{y.field}",
        )
    for d in DERIVED:
        at = INDEX[d.name]
        p[at : at + d.size] = d.value(params, curve)
    return p
