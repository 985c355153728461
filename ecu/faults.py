"""The status fault word: which :class:`hilbus.contract.signals.Fault` bits this cycle's conditions set.

The bits are combined as a plain int (an IntFlag operation costs about 1 µs and this runs every cycle) and
turned into one Fault at the end, from a table of every combination built once.
"""

from __future__ import annotations

import math

from ecu.calibration import Calibration
from hilbus.contract.signals import Fault, Measurements

_RX_TIMEOUT, _E2E_ERROR, _STALL_RISK, _ACTUATOR_SATURATED, _SENSOR_RANGE = (
    int(Fault.RX_TIMEOUT),
    int(Fault.E2E_ERROR),
    int(Fault.STALL_RISK),
    int(Fault.ACTUATOR_SATURATED),
    int(Fault.SENSOR_RANGE),
)
_FAULTS = tuple(Fault(b) for b in range(2 * max(Fault)))  #: every combination, built once

SENSOR_X_MIN = -0.01  #: m, a bearing position below this is out of the sensor's range


def fault_word(
    cal: Calibration, m: Measurements, phase_timeout: Fault, inputs_lost: bool, e2e_error: bool, sat_time: float
) -> Fault:
    """Faults of this cycle: the phase timeout (latched by the phase machine), lost inputs (RX_TIMEOUT), the
    node's E2E fault, stall risk (engine below the no-kill limit omega_min, eq. 20), a position loop saturated
    for saturation_time s, and measurements out of range."""
    bits = int(phase_timeout) | (_RX_TIMEOUT if inputs_lost else 0) | (_E2E_ERROR if e2e_error else 0)
    if m.omega_e < cal.engine.omega_min:
        bits |= _STALL_RISK
    if sat_time >= cal.position_loop.saturation_time:
        bits |= _ACTUATOR_SATURATED
    if not (math.isfinite(m.omega_e) and math.isfinite(m.omega_c) and math.isfinite(m.x_c)) or m.x_c < SENSOR_X_MIN:
        bits |= _SENSOR_RANGE
    return _FAULTS[bits] if bits < len(_FAULTS) else Fault(bits)
