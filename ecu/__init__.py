"""The AMT gearshift / dry-clutch ECU (Glielmo et al., CDC 2004, section III).

``Ecu.create()`` loads ``ecu/data/calibration.toml``; ``ecu.step(m)`` runs one 1 ms base cycle on
:class:`hilbus.contract.signals.Measurements` and returns ``(Commands, EcuStatus)``.
"""

from ecu.calibration import Calibration, CalibrationError, load_calibration
from ecu.controller import Ecu

__all__ = ["Calibration", "CalibrationError", "Ecu", "load_calibration"]
