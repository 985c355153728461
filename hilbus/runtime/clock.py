"""Fixed-period cycle clock on ``time.monotonic_ns`` with absolute deadlines (no drift).

Deadline k is ``t0 + k * period``, never "last wake-up + period", so lateness does not accumulate.
``wait()`` sleeps to the deadline; with ``spin_s`` > 0 it sleeps to ``spin_s`` before it and busy-waits
the rest. Spinning removes the sleep's wake-up latency (timer slack, scheduler) but burns a core: it pays
only for a node with a core of its own, never at SCHED_FIFO (the RT throttling then takes the time back
in 50-100 ms chunks; ``hilbus.runtime.host``). Lateness is kept in a 1 µs histogram (fixed memory for any
run length) for p50/p99/max.
"""

from __future__ import annotations

import time
from array import array

_HIST_BINS = 20_000  # 1 µs bins up to 20 ms; later wake-ups go into the overflow bin (max stays exact)


class CycleClock:
    """Wake up every ``period_s`` on an absolute grid; measure how late each wake-up was.

    ``skip_missed``: after an overrun longer than a period, jump to the next future deadline (the
    missed ones are counted in ``stats()['skipped']`` and in ``overruns``) instead of running the missed
    cycles back to back. The wake-up's lateness is measured from the first missed deadline, so a stall
    shows in p99/max at its full length; the grid itself stays ``t0 + k * period``.
    """

    def __init__(self, period_s: float, *, spin_s: float = 0.0, skip_missed: bool = True) -> None:
        if not period_s > 0:
            raise ValueError(f"period_s must be > 0, got {period_s}")
        self.period_ns = round(period_s * 1e9)
        self.spin_ns = max(0, round(spin_s * 1e9))
        self.skip_missed = skip_missed
        self.k = 0  #: index of the deadline the last wait() returned for
        self._t0: int | None = None
        self._next: int = 0
        self._hist = array("q", bytes(8 * (_HIST_BINS + 1)))
        self._max_ns = 0
        self._sum_ns = 0
        self.cycles = 0
        self.overruns = 0
        self.skipped = 0
        self._first_wake: int | None = None
        self._last_wake: int = 0

    def start(self, t0_ns: int | None = None) -> None:
        """Put deadline 0 at ``t0_ns`` (default: now); the first ``wait()`` returns at deadline 1."""
        self._t0 = time.monotonic_ns() if t0_ns is None else t0_ns
        self._next = self._t0 + self.period_ns
        self.k = 0

    @property
    def period_s(self) -> float:
        """The cycle period [s]."""
        return self.period_ns / 1e9

    @property
    def t0_s(self) -> float:
        """Monotonic time of deadline 0 [s]."""
        return (self._t0 or 0) / 1e9

    def now_s(self) -> float:
        """Seconds since deadline 0 (monotonic)."""
        if self._t0 is None:
            return 0.0
        return (time.monotonic_ns() - self._t0) / 1e9

    def wait(self) -> float:
        """Block until the next deadline; return how late the wake-up was [s] (from the missed one)."""
        if self._t0 is None:
            self.start()
        deadline = due = self._next
        now = time.monotonic_ns()
        if now > deadline:
            self.overruns += 1
            if self.skip_missed and now - deadline >= self.period_ns:
                missed = (now - deadline) // self.period_ns
                self.skipped += missed
                self.overruns += missed  # every skipped deadline was overrun too
                deadline += missed * self.period_ns
                self.k += missed
        else:
            target = deadline - self.spin_ns
            while (remaining := target - time.monotonic_ns()) > 0:  # a sleep never ends early, but its
                time.sleep(remaining / 1e9)  # float seconds may round down
            if self.spin_ns:
                while time.monotonic_ns() < deadline:
                    pass
        wake = time.monotonic_ns()
        late = max(0, wake - due)  # against the deadline this wait() was for, not the one skipped to
        self.k += 1
        self._next = deadline + self.period_ns
        self._record(late, wake)
        return late / 1e9

    def _record(self, late_ns: int, wake_ns: int) -> None:
        self.cycles += 1
        self._sum_ns += late_ns
        self._max_ns = max(self._max_ns, late_ns)
        b = late_ns // 1000
        self._hist[min(_HIST_BINS, b)] += 1
        if self._first_wake is None:
            self._first_wake = wake_ns
        self._last_wake = wake_ns

    def _percentile_s(self, q: float) -> float:
        if self.cycles == 0:
            return float("nan")
        rank = q * (self.cycles - 1)
        seen = 0
        for b, n in enumerate(self._hist):
            seen += n
            if seen > rank:
                return min(b * 1e-6 + 0.5e-6, self._max_ns / 1e9) if b < _HIST_BINS else self._max_ns / 1e9
        return self._max_ns / 1e9

    def stats(self) -> dict[str, float]:
        """Lateness p50/p99/max/mean [s] (1 µs bins), overruns, skipped deadlines, cycles, mean period [s]."""
        mean_period = float("nan")
        if self.cycles > 1 and self._first_wake is not None:
            mean_period = (self._last_wake - self._first_wake) / (self.cycles - 1 + self.skipped) / 1e9
        return {
            "cycles": self.cycles,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "lateness_p50_s": self._percentile_s(0.50),
            "lateness_p99_s": self._percentile_s(0.99),
            "lateness_max_s": self._max_ns / 1e9 if self.cycles else float("nan"),
            "lateness_mean_s": self._sum_ns / self.cycles / 1e9 if self.cycles else float("nan"),
            "period_s": self.period_s,
            "mean_period_s": mean_period,
        }
