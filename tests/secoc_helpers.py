"""Test helpers for SecOC (docs/secoc.md): the contract without it (plain CAN E2E), and a plant's challenge
handed to ECU codecs that talk to it without a bus."""

from __future__ import annotations

import functools
import re
import tempfile
from pathlib import Path

from hilbus.bus.codec import Codec
from hilbus.bus.dbc import DEFAULT_DBC
from hilbus.contract.messages import PLANT_CONTRACT

_SECOC_LINE = re.compile(r'"SecOC(Enabled|DataID|MacBits)"|_MAC\b|SecOCChallenge "|SecOCChallenge [:0-9]')


def plain_text() -> str:
    """The contract's text without any SecOC attribute, MAC or challenge signal."""
    lines = [line for line in DEFAULT_DBC.read_text().splitlines() if not _SECOC_LINE.search(line)]
    return "\n".join(lines) + "\n"


@functools.cache
def plain_dbc() -> Path:
    """The contract without SecOC, as a file (one per test process)."""
    path = Path(tempfile.mkdtemp(prefix="amt-plain-")) / "plain.dbc"
    path.write_text(plain_text())
    return path


def synced(*codecs: Codec) -> None:
    """Give every ECU codec among ``codecs`` the plant codec's next challenge, as PLANT_ContractId would."""
    plants = [c for c in codecs if c.node == "PLANT"]
    if not plants or plants[0].challenges is None:
        return
    frame = plants[0].encode(PLANT_CONTRACT, {"PlantContractId": plants[0].contract_id})
    for codec in codecs:
        if codec.node == "ECU":
            codec.decode(frame)


def challenge(plant: Codec, ecu: Codec) -> None:
    """The plant's next challenge decoded by ``ecu`` (it must be accepted)."""
    from hilbus.bus.codec import Decoded

    assert isinstance(ecu.decode(plant.encode(PLANT_CONTRACT, {"PlantContractId": plant.contract_id})), Decoded)


def keyed_pair(key: bytes) -> tuple[Codec, Codec]:
    """A plant and an ECU codec sharing ``key``; the ECU has heard the plant's first challenge."""
    plant, ecu = Codec("PLANT", key=key), Codec("ECU", key=key)
    challenge(plant, ecu)
    return plant, ecu
