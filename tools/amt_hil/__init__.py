"""The bench's tools above the ECU and the plant: the code that creates both and runs them together.

- :mod:`amt_hil.closed_loop`: ECU + plant in one process on :class:`hilbus.bench.Bench` (Table I KPIs);
- :mod:`amt_hil.hil_run`: the main job, the two nodes as two processes on the host-local udp bus (``amt-hil``);
- :mod:`amt_hil.report`: a run folder's report (figures, report.md) from its files (``amt-report``).

Installed with the project (its source is ``tools/amt_hil/``); ``tools/closed_loop.py`` and
``tools/hil_run.py`` are their entry scripts. ecu/ and plant_emulator/ never import this package.
"""
