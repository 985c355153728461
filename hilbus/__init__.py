"""What the ECU and the plant emulator both need and neither owns, by concern:

- :mod:`hilbus.contract`: the signal types, the message names, their mapping to DBC signals, the Protocols;
- :mod:`hilbus.bus`: opening a bus from a spec, the DBC and its codec with E2E, receive supervision, logs, bus load;
- :mod:`hilbus.runtime`: the node runtime (cycle clock, realtime loop, lockstep master/follower, host settings);
- :mod:`hilbus.cli`: what both command lines share (options, doctor, run info, summaries);
- :mod:`hilbus.exit_codes`: the exit codes of every command (imports nothing);
- :mod:`hilbus.bench`: the in-process closed loop (a plant model and a controller in one process, no bus) and
  its hooks (sensor models, the DBC link, lost inputs, observers).

Each imports only the ones above it: contract nothing of ours, bus the contract, runtime the bus and the
contract, cli all three, bench the contract only. Nothing here imports ``ecu``, ``plant_emulator`` or
``amt_hil``; the code above it (``amt_hil``, the tests) creates an ECU and a plant and hands them to the bench.
"""
