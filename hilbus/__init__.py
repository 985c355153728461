"""What the ECU and the plant emulator both need and neither owns: the signal types of the bus
contract, bus access from a spec string, the DBC codec with E2E counter/CRC, the cycle clock,
receive supervision and logging."""
