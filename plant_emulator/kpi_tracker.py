"""The streaming Table I KPI tracker: the definitions of :mod:`plant_emulator.kpi`, computed online from the
plant's events and true states after each step, with memory that does not grow with the run.

Size (over 400 lines): one state machine over one shift's windows (engagement, lock-up, jerk, stall); its
handlers share that state, and splitting them would pass it through every call.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping
from typing import Any

from .shift_kpi import ShiftKpi

_TOL = 1e-12  #: s, the windows' tolerance: "the sample at t" is the first sample with time >= t - _TOL
_BAND = 1e-3  #: s, a lock-up / break-away up to this long before t_torque still belongs to the engagement
_KEEP = 2e-3  #: s, how far back the tracker keeps events and samples (the lock band's look-back + margin)

# sample tuple layout (the KPI signals of one cycle)
_T, _WE, _TC, _ED, _VA, _GEAR, _PEDAL, _WW, _TH = range(9)  # _TH: wheel angle [rad], integrated here
_REPLAY = object()  # marks a look-back replay (no omega_e_min value for a window closing there)
_KEPT_KINDS = ("LOCKUP", "BREAKAWAY", "STALL", "GEAR_IN")  # the events the tracker keeps for its look-back


def _sample(last: tuple | None) -> tuple:
    """The last sample of the run, which a row still open at the end needs."""
    if last is None:
        raise RuntimeError("ShiftKpiTracker: a row still open needs the run's last sample")
    return last


class _Lock:
    """A LOCKUP that may be the final lock-up of its shift, with what is known about it so far."""

    __slots__ = ("t", "acc", "nb", "d_lk", "jerk", "open", "w")

    def __init__(self, t: float, acc: float, nb: int) -> None:
        self.t = t
        self.acc = acc  # |slip_accel_before|
        self.nb = nb  # BREAKAWAY events in [t_torque - 1 ms, t)
        self.d_lk: float | None = None  # dissipated at the lock-up sample (first sample >= t); None: not yet
        self.jerk = 0.0  # max |da/dt| over the samples after the lock-up sample, inside the window
        self.open = True  # the jerk / omega_e_min window has not closed yet
        self.w: float | None = None  # omega_e_min over [t_request, window end] once the window closed


class _Shift:
    """One shift in progress: O(1) running state (plus the few lock-ups that may still be its last)."""

    __slots__ = (
        "key",
        "name",
        "g1",
        "t_req",
        "t_in",
        "need_gin",
        "t_next",
        "scan",
        "d_in",
        "t_tq",
        "band",
        "locks",
        "nb_total",
        "nb_nolock",
        "wmin",
        "nl_open",
        "w_nl",
        "s_min",
        "th0",
        "th_min",
    )

    def __init__(self, key: int, name: str, g1: int, t_req: float) -> None:
        self.key = key  # row order: -1 the launch, then the shift requests in order
        self.name = name
        self.g1 = g1
        self.t_req = t_req
        self.t_in = math.nan  # new gear in (launch: the pedal press)
        self.need_gin = True  # still looking for the GEAR_IN (a shift request's)
        self.t_next = math.inf  # the next shift's request: closes this shift's window (inf: not yet)
        self.scan = 0  # 0 before the gear-in sample, 1 looking for torque, 2 done
        self.d_in = math.nan  # dissipated at the sample before the gear-in sample
        self.t_tq = math.nan
        self.band = math.nan  # t_torque - 1 ms, once t_torque is known
        self.locks: list[_Lock] = []  # candidates for the final lock-up, in event order (the last one wins)
        self.nb_total = 0  # BREAKAWAY events at or after band (any time)
        self.nb_nolock = 0  # BREAKAWAY events in [band, t_next) (used when no lock-up)
        self.wmin: float | None = None  # running min of omega_e from the request's sample on
        self.nl_open = True  # the omega_e_min window without a lock-up (ends at t_next) still open
        self.w_nl: float | None = None
        self.s_min = math.inf  # earliest STALL at or after t_request
        self.th0 = math.nan  # wheel angle at the request's sample [rad] (rollback)
        self.th_min = math.inf  # least wheel angle over [t_request, t_next) [rad]


def _track_rollback(s: _Shift, theta: float) -> None:
    """The wheel angle [rad] at a sample of the shift's rollback window: the first sets the start."""
    if s.th0 != s.th0:
        s.th0 = theta
    if theta < s.th_min:
        s.th_min = theta


class ShiftKpiTracker:
    """Table I KPIs computed online, with bounded memory: after each plant step feed the events of that step
    (``on_events``, in the plant's order) and then the true state after the step (``on_sample``, a dict with
    at least :attr:`FIELDS`, e.g. ``plant.truth()``); ``finish()`` (or :attr:`rows`) returns the rows, the
    same as the batch definition in :mod:`plant_emulator.kpi`, bit for bit, as ``kpi.shift_kpis`` returns them.

    Memory: O(1) per shift in progress (a handful of floats; the last ~2 ms of events and samples for the
    lock band's look-back) plus the finished rows; nothing grows with the run length.

    Feeding contract (met by "events of the step, then the sample after it"): sample times increase
    (by more than 1 ns) and, when a sample with time t is fed, every event with a time earlier than t has
    been fed. Events may carry sub-step times earlier than the sample they precede, or equal to it. Each
    sample is processed when the next one arrives (or at ``finish``), so every event that can decide
    something about a sample is known by then.

    ``window`` must be at least 1 ms (the lock band): a shorter window would need samples the tracker has
    already folded.
    (The loop that feeds it is in :mod:`plant_emulator.kpi`'s docstring.)
    """

    #: the true signals each sample needs (``plant.truth()`` keys)
    FIELDS = ("t", "omega_e", "T_c", "dissipated", "vehicle_accel", "gear", "pedal", "omega_w")

    def __init__(
        self,
        torque_threshold: float = 2.0,
        window: float = 1.0,
        pedal_on: float = 0.01,
        wheel_radius_m: float | None = None,
    ) -> None:
        if not window >= _BAND:
            raise ValueError(f"KPI window {window!r} s: must be at least {_BAND:g} s")
        self.torque_threshold = torque_threshold
        self.wheel_radius_m = wheel_radius_m  # rollback in m (None: rows carry NaN, the table has no column)
        self._theta = 0.0  # wheel angle [rad]: trapezoidal integral of omega_w over the fed samples
        self.window = window
        self.pedal_on = pedal_on
        self._pending: tuple | None = None  # newest sample, processed when the next one arrives
        self._prev: tuple | None = None  # last processed sample
        self._ring: deque[tuple] = deque()  # processed samples of the last _KEEP seconds
        self._buf: list[Any] = []  # LOCKUP/BREAKAWAY/STALL/GEAR_IN of the last _KEEP s, fed order
        self._active: list[_Shift] = []
        self._await_gin: list[_Shift] = []  # complete but for the (late or missing) gear-in time
        self._done: dict[int, ShiftKpi] = {}
        self._launch_checked = False
        self._launch: _Shift | None = None
        self._first_request = math.inf
        self._last_request: _Shift | None = None
        self._n_requests = 0
        self._t_new = -math.inf  # time of the newest sample fed
        self._n = 0
        self._rows: list[ShiftKpi] | None = None

    # -- feeding ----------------------------------------------------------------------------------------
    def on_events(self, events: Iterable[Any]) -> None:
        """The plant events of the step just taken (``PlantEvent``-like: t, kind, detail), in plant order."""
        if self._rows is not None:
            raise RuntimeError("ShiftKpiTracker: fed after finish()")
        for e in events:
            kind = e.kind
            if kind == "SHIFT_REQUEST":
                self._on_request(e)
                continue
            if kind not in _KEPT_KINDS:
                continue
            self._buf.append(e)
            if kind == "LOCKUP":
                self._on_lockup(e)
            elif kind == "BREAKAWAY":
                self._on_breakaway(e.t)
            elif kind == "STALL":
                self._on_stall(e.t)
            else:
                self._on_gear_in(e)

    def on_sample(self, truth: Mapping[str, Any]) -> None:
        """The true state after the step (``plant.truth()``): needs the :attr:`FIELDS`."""
        self._sample(
            truth["t"],
            truth["omega_e"],
            truth["T_c"],
            truth["dissipated"],
            truth["vehicle_accel"],
            truth["gear"],
            truth["pedal"],
            truth["omega_w"],
        )

    def _sample(
        self,
        t: float,
        omega_e: float,
        T_c: float,
        dissipated: float,
        vehicle_accel: float,
        gear: int,
        pedal: float,
        omega_w: float,
    ) -> None:
        if self._rows is not None:
            raise RuntimeError("ShiftKpiTracker: fed after finish()")
        t = float(t)
        if not t > self._t_new + 1e-9:
            raise ValueError(f"KPI sample at t={t!r} s: sample times must increase (last {self._t_new!r} s)")
        last = self._pending
        if last is not None:
            self._theta += 0.5 * (last[_WW] + float(omega_w)) * (t - last[_T])
        cur = (
            t,
            float(omega_e),
            float(T_c),
            float(dissipated),
            float(vehicle_accel),
            int(gear),
            float(pedal),
            float(omega_w),
            self._theta,
        )
        self._t_new = t
        self._n += 1
        if self._pending is not None:
            self._process(self._pending)
        self._pending = cur
        if self._buf:
            cut = t - _KEEP
            self._buf = [e for e in self._buf if e.t >= cut]
        for s in self._active:
            locks = s.locks
            if len(locks) > 1:  # a lock-up before the newest sample is inside the window: beats the earlier
                for k in range(len(locks) - 1, 0, -1):
                    if locks[k].t < t:
                        del locks[:k]
                        break

    # -- results ----------------------------------------------------------------------------------------
    def finish(self) -> list[ShiftKpi]:
        """Process the last sample and return every shift's row (launch first, then each shift request);
        NaN fields where a shift did not complete. Idempotent; feeding afterwards is an error."""
        if self._rows is None:
            last = self._pending
            if last is not None:
                self._process(last)
                self._pending = None
            rows = dict(self._done)
            if last is not None:
                for s in self._active + self._await_gin:
                    rows[s.key] = self._row(s, last)
            self._active, self._await_gin = [], []
            self._rows = [rows[k] for k in sorted(rows)] if self._n else []
        return list(self._rows)

    @property
    def rows(self) -> list[ShiftKpi]:
        """The rows at the end of the run (calls :meth:`finish`)."""
        return self.finish()

    # -- events -----------------------------------------------------------------------------------------
    def _on_request(self, e: Any) -> None:
        t = e.t
        g0 = int(e.detail.get("from_gear", 0))
        g1 = g0 + int(e.detail.get("direction", 1))
        if self._last_request is not None:
            self._set_next(self._last_request, t)
        else:
            self._first_request = t
            if self._launch is not None:
                self._set_next(self._launch, t)
        s = _Shift(self._n_requests, f"{g0}-{g1}", g1, t)
        self._n_requests += 1
        for x in self._buf:  # a GEAR_IN fed before the request but not earlier than it (ties)
            if x.kind == "GEAR_IN" and x.t >= t and x.detail.get("gear") == g1:
                s.t_in, s.need_gin = x.t, False
                break
        self._init_stall(s)
        self._active.append(s)
        self._last_request = s

    def _on_lockup(self, e: Any) -> None:
        for s in self._active:
            if s.band == s.band:  # t_torque known
                self._add_lock(s, e)

    def _on_breakaway(self, t: float) -> None:
        for s in self._active:
            if s.band <= t:  # False while band is NaN (no t_torque yet)
                s.nb_total += 1
                for c in s.locks:
                    if t < c.t:
                        c.nb += 1
                if t < s.t_next:
                    s.nb_nolock += 1

    def _on_stall(self, t: float) -> None:
        for s in self._active:
            if s.t_req <= t < s.s_min:
                s.s_min = t

    def _on_gear_in(self, e: Any) -> None:
        t, g = e.t, e.detail.get("gear")
        for s in self._active:
            if s.need_gin and t >= s.t_req and g == s.g1:
                s.t_in, s.need_gin = t, False
        if self._await_gin:
            still = []
            for s in self._await_gin:
                if t >= s.t_req and g == s.g1:
                    s.t_in, s.need_gin = t, False
                    self._done[s.key] = self._row(s, None)
                else:
                    still.append(s)
            self._await_gin = still

    def _init_stall(self, s: _Shift) -> None:
        for x in self._buf:
            if x.kind == "STALL" and s.t_req <= x.t < s.s_min:
                s.s_min = x.t

    def _set_next(self, s: _Shift, t: float) -> None:
        s.t_next = t
        if s.band == s.band:
            s.locks = [c for c in s.locks if c.t < t][-1:]
            s.nb_nolock = s.nb_total - sum(
                1 for x in self._buf if x.kind == "BREAKAWAY" and s.band <= x.t and not x.t < t
            )

    def _add_lock(self, s: _Shift, e: Any) -> None:
        t = e.t
        if not (s.band <= t < s.t_next):
            return
        nb = s.nb_total - sum(1 for x in self._buf if x.kind == "BREAKAWAY" and s.band <= x.t and not x.t < t)
        c = _Lock(t, abs(float(e.detail.get("slip_accel_before", math.nan))), nb)
        if s.t_next < math.inf or t < self._t_new:  # surely inside the window: the earlier ones are beaten
            s.locks = [c]
        else:
            s.locks.append(c)

    # -- samples ----------------------------------------------------------------------------------------
    def _process(self, cur: tuple) -> None:
        prev = self._prev
        if not self._launch_checked and cur[_PEDAL] > self.pedal_on:
            # the launch: the first pedal press with 1st in and the car at rest or the clutch open (a car
            # rolling back on a grade, or creeping, is still launched)
            self._launch_checked = True
            if cur[_GEAR] == 1 and (abs(cur[_WW]) < 0.5 or abs(cur[_TC]) <= self.torque_threshold):
                s = _Shift(-1, "N-1", 1, cur[_T])
                s.t_in, s.need_gin = cur[_T], False
                s.t_next = self._first_request
                self._init_stall(s)
                self._launch = s
                self._active.insert(0, s)
        if self._active:
            t = cur[_T]
            finished = []
            for s in self._active:
                self._step(s, prev, cur)
                if s.t_next < t and self._complete(s, t):
                    finished.append(s)
            for s in finished:
                self._active.remove(s)
                if s.need_gin:
                    self._await_gin.append(s)
                else:
                    self._done[s.key] = self._row(s, None)
        ring = self._ring
        ring.append(cur)
        cut = cur[_T] - _KEEP
        while ring[0][_T] < cut:
            ring.popleft()
        self._prev = cur

    def _step(self, s: _Shift, prev: tuple | None, cur: tuple) -> None:
        t = cur[_T]
        w_before = s.wmin
        if prev is not None:
            if s.nl_open and not prev[_T] < s.t_next - _TOL:
                s.nl_open, s.w_nl = False, w_before
            for c in s.locks:
                if c.open:
                    self._feed_lock(s, c, prev, cur, w_before)
        if not t < s.t_req - _TOL:
            w = cur[_WE]
            if w_before is None or w < w_before:
                s.wmin = w
            if t < s.t_next:
                _track_rollback(s, cur[_TH])
        if s.scan == 0 and not s.need_gin and math.isfinite(s.t_in) and not t < s.t_in - _TOL:
            s.scan = 1
            s.d_in = (prev if prev is not None else cur)[_ED]
        if s.scan == 1:
            if t >= s.t_next:
                s.scan = 2
            elif abs(cur[_TC]) > self.torque_threshold:
                s.scan = 2
                self._detect(s, prev, cur, w_before)

    def _detect(self, s: _Shift, prev: tuple | None, cur: tuple, w_before: float | None) -> None:
        """t_torque found at ``cur``: the lock-ups and break-aways from 1 ms before it belong to the shift."""
        t_tq = cur[_T]
        band = t_tq - _BAND
        s.t_tq, s.band = t_tq, band
        brk = [x.t for x in self._buf if x.kind == "BREAKAWAY" and band <= x.t]
        s.nb_total = len(brk)
        s.nb_nolock = sum(1 for b in brk if b < s.t_next)
        for e in self._buf:
            if e.kind == "LOCKUP":
                self._add_lock(s, e)
        for c in s.locks:  # a lock-up in the band may lie before cur: replay the kept samples
            p = None
            for r in self._ring:
                if p is not None or c.d_lk is None:
                    self._feed_lock(s, c, p, r, _REPLAY)
                p = r
            if c.open:
                self._feed_lock(s, c, prev, cur, w_before)

    def _feed_lock(self, s: _Shift, c: _Lock, prev: tuple | None, cur: tuple, w_before: Any) -> None:
        """One sample for lock-up candidate ``c``: its E_d sample, then the jerk over the window after it;
        ``w_before`` is omega_e_min up to the sample before ``cur`` (the window's value if it ends there)."""
        if c.d_lk is None:
            if not cur[_T] < c.t - _TOL:
                c.d_lk = cur[_ED]
            return
        assert prev is not None  # the E_d sample came first: cur has a sample before it
        if not prev[_T] < min(c.t + self.window, s.t_next) - _TOL:  # cur is past the window's end sample
            if w_before is _REPLAY:  # cannot happen with window >= band: the window ends after cur
                raise RuntimeError("ShiftKpiTracker: a KPI window closed inside the lock band's look-back")
            c.open, c.w = False, w_before
            return
        h = cur[_T] - prev[_T]
        if h > 0:
            c.jerk = max(c.jerk, abs(cur[_VA] - prev[_VA]) / h)

    def _complete(self, s: _Shift, t: float) -> bool:
        """Nothing fed from now on (events at or after t, later samples) can change the row but t_gear_in."""
        if s.scan == 0 and not (s.need_gin or not math.isfinite(s.t_in)):
            return False  # gear in known, its sample not reached yet
        if s.scan == 1:
            return False
        if s.scan == 2 and s.band == s.band and s.locks:
            c = s.locks[-1]
            return c.d_lk is not None and not c.open and t > max(c.t + self.window, s.t_req)
        return not s.nl_open and t > max(s.t_next, s.t_req)

    def _row(self, s: _Shift, last: tuple | None) -> ShiftKpi:
        t_lk = acc = e_d = dte = dts = jerk = math.nan
        n_break = 0
        c = s.locks[-1] if s.band == s.band and s.locks else None
        if s.band == s.band:  # t_torque found
            n_break = c.nb if c is not None else s.nb_nolock
        if c is not None:
            t_lk, acc = c.t, c.acc
            d_lk = c.d_lk if c.d_lk is not None else _sample(last)[_ED]
            e_d = d_lk - s.d_in
            dte = t_lk - s.t_tq
            dts = t_lk - s.t_req
            jerk = c.jerk
            t_win_end = t_lk + self.window
            w = c.w if not c.open else s.wmin
        else:
            t_win_end = s.t_next if math.isfinite(s.t_next) else _sample(last)[_T]
            w = s.w_nl if not s.nl_open else s.wmin
        stall = s.s_min <= max(t_win_end, s.t_req)
        r_w = self.wheel_radius_m
        rollback = r_w * (s.th0 - s.th_min) if r_w is not None and s.th0 == s.th0 else math.nan
        return ShiftKpi(
            s.name,
            s.g1,
            s.t_req,
            s.t_in,
            s.t_tq,
            t_lk,
            e_d,
            dte,
            dts,
            acc,
            math.nan if w is None else w,
            jerk,
            stall,
            n_break,
            rollback_m=rollback,
        )
