"""Authenticated command frames in the manner of AUTOSAR SecOC: the key, a truncated CMAC-AES-128, and the
freshness value (FV) of each authenticated message (docs/secoc.md).

FV = (challenge, count): a 16-bit challenge the receiver issues in its contract id frame (``PLANT_ContractId``,
100 ms; a new one each time, never one it issued before in the run) and the sender's frame count under
that challenge, which starts at the next E2E alive counter value (0..14) and whose value mod 15 is that
counter (the transmitted part of the FV; it runs on across challenges without a jump). The MAC
is the first ``SecOCMacBits`` of CMAC-AES-128 over data id (16 bit), the payload after the CRC byte and
before the MAC, challenge (16 bit) and count (32 bit). The receiver accepts the next 1..14 counts under the
challenge the sender uses, or a count < 15 under its newest challenge if no frame used it yet (a sender that
adopted it: this is how a restarted ECU is taken back); anything else fails the MAC (``mac``), or is
``replay`` when its bytes are those of a frame it already accepted.

The key (16 bytes) comes from a file or ``AMT_SECOC_KEY`` as 32 hex digits, never from the code or the DBC;
outputs carry at most :func:`fingerprint`, a hash of its hash.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import struct
from collections import deque
from collections.abc import Mapping
from pathlib import Path

from cryptography.hazmat.primitives import cmac
from cryptography.hazmat.primitives.ciphers import algorithms

KEY_ENV = "AMT_SECOC_KEY"  #: environment variable holding the key as 32 hex digits
KEY_BYTES = 16  #: AES-128
CHALLENGE_BITS = 16
NO_CHALLENGE = 0  #: what a sender that has not heard a challenge yet uses (never issued)
COUNTER_MODULO = 15  #: the E2E P11 alive counter carries count mod 15
_ID, _FV = struct.Struct(">H"), struct.Struct(">HI")  #: data id; freshness value (challenge, count)
EARLY_AFTER_FAILURES = 2  #: consecutive MAC failures of a message that ask for a challenge before its time
EARLY_EVERY = 10  #: at most one early challenge per this many cycles (10 ms)
REPLAY_MEMORY = 4096  #: accepted frames remembered per message to tell an exact replay from a forgery


class SecOCKeyError(ValueError):
    """The key file or variable is unusable (message is one line naming it and the fix)."""


def parse_key(text: str, where: str) -> bytes:
    """16 bytes from 32 hex digits (surrounding whitespace ignored)."""
    digits = text.strip()
    try:
        key = bytes.fromhex(digits)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise SecOCKeyError(f"{where}: a SecOC key is 32 hex digits (AES-128); got {len(digits)} characters")
    return key


def load_key(path: str | Path | None, env: Mapping[str, str] = os.environ) -> bytes | None:
    """The key from ``path`` if given, else from ``AMT_SECOC_KEY``, else None."""
    if path is not None:
        try:
            text = Path(path).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise SecOCKeyError(
                f"--secoc-key {path}: cannot read it ({exc.__class__.__name__}); give a key file"
            ) from None
        return parse_key(text, f"--secoc-key {path}")
    value = env.get(KEY_ENV)
    return parse_key(value, KEY_ENV) if value else None


def new_key_hex() -> str:
    """A fresh random key as 32 hex digits (hil_run's per-run key, the tests' key)."""
    return secrets.token_hex(KEY_BYTES)


def fingerprint(key: bytes) -> str:
    """What outputs may show of a key: 16 hex digits of SHA-256(SHA-256(key))."""
    return hashlib.sha256(hashlib.sha256(key).digest()).hexdigest()[:16]


class Mac:
    """Truncated CMAC-AES-128 with the key schedule done once (each frame copies the keyed CMAC object)."""

    __slots__ = ("_base", "nbytes")

    def __init__(self, key: bytes, mac_bits: int) -> None:
        self._base = cmac.CMAC(algorithms.AES(key))
        self.nbytes = mac_bits // 8

    def tag(self, data_id: int, payload: bytes | bytearray, challenge: int, count: int) -> bytes:
        """The MAC of one frame: data id, payload, then the FV (challenge, count), big-endian."""
        c = self._base.copy()
        c.update(_ID.pack(data_id) + payload + _FV.pack(challenge, count))
        return c.finalize()[: self.nbytes]


class Challenges:
    """The challenges a receiving node issues: ``current`` and ``previous`` (a sender may still use it for
    a frame or two after a new one), never one issued before in the run. Realtime draws them at random;
    lockstep derives them from the key (``seeded``), so that the bus log is the same run after run."""

    def __init__(self, mac: Mac) -> None:
        self._mac = mac
        self._seed: bytes | None = b""  #: None: random; bytes: derived from the key and this seed
        self._issued: set[int] = {NO_CHALLENGE}
        self._drawn = 0
        self.current: int | None = None
        self.previous: int | None = None
        self.cycles = 0  #: cycles since the last challenge was issued (counted by :meth:`early`)

    def randomize(self) -> None:
        """Draw from the OS's random source from now on (realtime)."""
        self._seed = None

    def _draw(self) -> int:
        self._drawn += 1
        if self._seed is None:
            return secrets.randbits(CHALLENGE_BITS)
        return int.from_bytes(self._mac.tag(0, b"challenge" + self._seed, 0, self._drawn)[:2], "big")

    def issue(self) -> int:
        """A new challenge (the old current one becomes ``previous``)."""
        if len(self._issued) > 1 << CHALLENGE_BITS - 1:  # half used: forget the old ones (a run of > 1.8 h)
            self._issued = {NO_CHALLENGE, *(c for c in (self.current, self.previous) if c is not None)}
        value = self._draw()
        while value in self._issued:
            value = self._draw()
        self._issued.add(value)
        self.previous, self.current = self.current, value
        self.cycles = 0
        return value

    def early(self, failing: bool) -> bool:
        """Once per cycle: True if a new challenge should go out now, before its period: a sender's frames
        keep failing (``failing``: a restarted ECU, which waits for a challenge nobody used) and the last
        one is ``EARLY_EVERY`` cycles old. Rate-limited, so an intruder cannot burn challenges faster."""
        self.cycles += 1
        return failing and self.cycles >= EARLY_EVERY


class RxFreshness:
    """A receiver's freshness state for one authenticated message: the last count accepted under each of
    the issuer's two live challenges, and the frames it accepted (to name a replay)."""

    __slots__ = ("_recent", "_seen", "challenges", "data_id", "failures", "last", "mac")

    def __init__(self, mac: Mac, challenges: Challenges, data_id: int) -> None:
        self.mac = mac
        self.challenges = challenges
        self.data_id = data_id
        self.last: dict[int, int] = {}  #: challenge -> last accepted count
        self.failures = 0  #: MAC failures since the last accepted frame
        self._recent: deque[bytes] = deque()
        self._seen: set[bytes] = set()

    def check(self, data: bytes | bytearray, counter: int) -> tuple[int, bool] | str:
        """(count delta, fresh start) of a frame whose MAC verifies under a fresh FV, else ``mac`` or ``replay``.
        Takes the count: call it once per frame, after the CRC check."""
        n = self.mac.nbytes
        frame = bytes(data)
        body, tag = frame[1:-n], frame[-n:]
        current, previous = self.challenges.current, self.challenges.previous
        for challenge in (current, previous):
            if challenge is None:
                continue
            last = self.last.get(challenge)
            if last is None:
                if challenge != current:
                    continue
                delta, count = 0, counter  # a challenge nobody used yet: the sender's first counts under it
            else:
                delta = (counter - last) % COUNTER_MODULO
                if delta == 0:
                    continue
                count = last + delta
            if self.mac.tag(self.data_id, body, challenge, count) == tag:
                self._take(challenge, count, frame)
                self.failures = 0
                return delta, last is None
        if frame in self._seen:
            return "replay"
        self.failures += 1
        return "mac"

    def _take(self, challenge: int, count: int, frame: bytes) -> None:
        if challenge == self.challenges.current:
            self.last = {challenge: count}  # the sender moved on: the previous challenge is closed
        else:
            self.last[challenge] = count
        if len(self._recent) == REPLAY_MEMORY:
            self._seen.discard(self._recent.popleft())
        self._recent.append(frame)
        self._seen.add(frame)
