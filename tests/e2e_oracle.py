"""The E2E profile 11 CRC written out bit by bit: an oracle independent of the codec, which calls
autosar-e2e. Shared by the bus, node and vcan tests."""

from __future__ import annotations


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8 SAE J1850 as E2E P11 uses it: polynomial 0x1D, initial value 0, no reflection, no final XOR."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def p11_crc(data: bytes, data_id: int) -> int:
    """P11 CRC of a frame (DataIDMode BOTH: data id low byte, high byte, then payload bytes 1..n-1)."""
    return crc8_sae_j1850(bytes([data_id & 0xFF, (data_id >> 8) & 0xFF]) + bytes(data[1:]))
