"""What the ECU and the plant emulator both need and neither owns, in four rooms:

- :mod:`hilbus.contract`: the signal types of the bus contract and their mapping to DBC signals;
- :mod:`hilbus.bus`: opening a bus from a spec, the DBC codec with E2E, receive supervision, logs, bus load;
- :mod:`hilbus.runtime`: the node runtime (cycle clock, realtime loop, lockstep master/follower, host settings);
- :mod:`hilbus.cli`: what both command lines share (options, doctor, run info, summaries).
"""
