"""A bus run's ECU side for the report: ECU_Status frames of a bus log (candump -L, .asc, .blf) decoded
back to the ECU's phase, T̂_c and kiss-point estimate on the plant's time base, within the DBC's
resolution (0.01 N·m, 0.0005 mm), whichever log format (candump -L, .asc, .blf, .mf4)."""

from __future__ import annotations

import numpy as np
import pytest

from amt_hil.report.rundir import _status_from_log
from hilbus.bus.codec import DEFAULT_DBC, Codec
from hilbus.bus.log import BusLog
from hilbus.contract import mapping
from hilbus.contract.signals import EcuStatus, Fault, Phase
from hilbus.runtime.lockstep import LOCKSTEP_EPOCH_S

STATUS_PERIOD_S = 0.01
PHASES = [Phase.STANDBY, Phase.GO_TO_SLIPPING, Phase.SLIPPING_CLOSING, Phase.ENGAGED, Phase.FAULT]


def _status(k: int) -> EcuStatus:
    return EcuStatus(
        phase=PHASES[k % len(PHASES)],
        target_gear=1,
        clutch_torque_estimate=-20.0 + 3.37 * k,
        kiss_point_estimate=0.016 - 1e-5 * k,
        faults=Fault.NONE,
    )


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf", ".mf4"])
def test_status_frames_decode_to_the_ecu_signals_on_the_run_time_base(tmp_path, suffix):
    if suffix == ".mf4":
        pytest.importorskip("asammdf", reason="MF4 logs need the mf4 extra (asammdf)")
    codec, plant = Codec("ECU"), Codec("PLANT")
    path = tmp_path / f"bus{suffix}"
    n = 40
    with BusLog(path, start_s=LOCKSTEP_EPOCH_S) as log:
        for k in range(n):
            ts = LOCKSTEP_EPOCH_S + k * STATUS_PERIOD_S
            log.log(plant.encode("PLANT_Speeds", {"EngineSpeed": 800.0}, timestamp=ts))  # other traffic between
            log.log(codec.encode(mapping.STATUS, mapping.status_to_signals(_status(k))[mapping.STATUS], timestamp=ts))
    got = _status_from_log(path, LOCKSTEP_EPOCH_S, DEFAULT_DBC)
    want = [_status(k) for k in range(n)]
    np.testing.assert_allclose(got["t_s"], np.arange(n) * STATUS_PERIOD_S, atol=2e-6)  # .asc keeps µs
    assert got["phase"].tolist() == [int(s.phase) for s in want]
    # half a DBC step each: 0.01 N·m/bit, 0.0005 mm/bit
    np.testing.assert_allclose(got["T_c_hat"], [s.clutch_torque_estimate for s in want], atol=0.005 + 1e-9)
    np.testing.assert_allclose(got["kiss_estimate"], [s.kiss_point_estimate for s in want], atol=0.25e-6 + 1e-12)
