"""The E2E state machine of one received message, in the manner of AUTOSAR E2E (E2E_SMCheck).

Each frame's E2E check (``hilbus.bus.codec``: CRC, length, alive counter) gives it a status: OK (counter
+1), OK_SOME_LOST (+2..MaxDeltaCounter), REPEATED (+0), WRONG_SEQUENCE (a larger jump, or backwards), ERROR
(CRC or length). A frame that failed its check is never used. The machine is fed the OK/OK_SOME_LOST frames
as good and the REPEATED/WRONG_SEQUENCE ones as failed, and decides whether a good frame's values may be
used. ERROR frames are not fed (unlike AUTOSAR's ErrorCount): one that fails its CRC carries no counter to
trust and says nothing of the real sender's sequence, so junk on the bus is dropped and counted (the ECU
debounces it into its FaultE2E) but cannot make the real frames unusable.

* NODATA (no frame since start or since a receive timeout): ``min_ok_init`` consecutive good frames make
  it VALID (1 in the contract: a node's or a restarted peer's first frame is taken, as AUTOSAR's
  MinOkStateInit = 1); a good frame short of that makes it INIT;
* INIT: still collecting; a failed frame makes it INVALID;
* VALID: good frames are used; once more than ``max_error_valid`` of the last ``window`` frames failed it
  becomes INVALID (a duplicate or one lost-and-late frame alone does not). While a failure is in the
  window, a good frame is used only if the frame before it was good too: a counter failure means that
  frame or the one before it was not the real sender's, so the first good frame after it is not trusted
  alone (the supervision also takes back the values of the frame before a failure);
* INVALID: nothing is used until ``min_ok_invalid`` consecutive good frames came (3 in the contract), so
  one injected frame cannot resynchronise the counter, and a stream of spoofed frames interleaved with the
  real sender's keeps the message INVALID: two consecutive good frames would need counter steps of 1..2
  there and back, which sum to 1 (mod 15) only if one of them is 0 or negative.

No frame at all (AUTOSAR's NONEWDATA) is the deadline monitor's business (``hilbus.bus.supervision``),
which also resets the machine to NODATA on a receive timeout unless it is INVALID: the real sender's frames
being refused makes its message time out, and a reset then would let the next spoof in as a first frame.
"""

from __future__ import annotations

from collections import deque
from enum import Enum

from hilbus.bus.dbc import E2EConfig


class E2EState(Enum):
    """State of one RX message's E2E supervision."""

    NODATA = "nodata"
    INIT = "init"
    VALID = "valid"
    INVALID = "invalid"


class E2EMachine:
    """The state machine of one RX message (mutable; one per receiving node and message)."""

    __slots__ = ("config", "errors", "last_good", "ok_run", "state", "window")

    def __init__(self, config: E2EConfig) -> None:
        self.config = config
        self.state = E2EState.NODATA
        self.window: deque[bool] = deque(maxlen=config.window)  #: VALID: True per failed frame
        self.errors = 0  #: failed frames in the window
        self.ok_run = 0  #: NODATA/INIT/INVALID: consecutive good frames so far
        self.last_good = True  #: the previous frame was good

    def feed(self, good: bool) -> bool:
        """One frame's check result (``good``: OK or OK_SOME_LOST); True if its values may be used."""
        cfg = self.config
        after_good, self.last_good = self.last_good, good
        if self.state is E2EState.VALID:
            window = self.window
            if len(window) == cfg.window:
                self.errors -= window[0]
            window.append(not good)
            self.errors += not good
            if self.errors > cfg.max_error_valid:
                self.state, self.ok_run = E2EState.INVALID, 0
                return False
            return good and (after_good or self.errors == 0)
        if not good:
            self.ok_run = 0
            if self.state is E2EState.INIT:
                self.state = E2EState.INVALID
            return False
        self.ok_run += 1
        if self.ok_run >= (cfg.min_ok_invalid if self.state is E2EState.INVALID else cfg.min_ok_init):
            self.state = E2EState.VALID
            self.window.clear()
            self.errors = 0
            return True
        if self.state is E2EState.NODATA:
            self.state = E2EState.INIT
        return False

    def reset(self) -> None:
        """Back to NODATA (a receive timeout: the next frames are a new start)."""
        self.state = E2EState.NODATA
        self.window.clear()
        self.errors = self.ok_run = 0
        self.last_good = True
