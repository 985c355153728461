"""Gearshift KPIs of the paper's Table I, computed from the plant's TRUE states and events only.

Per shift (N-1 launch, then each upshift):
- ``E_d`` = int omega_sl*T_c dt (eq. 22) from the new gear being in (launch: the pedal press) to
  lock-up, from the plant's exact running integral of the clutch dissipation (J);
- ``t_lockup`` = the FINAL lock-up of the shift's window (before the next shift request / end of run): an
  engagement that locks, breaks away and re-locks ends at its last lock; ``breakaways`` counts the
  BREAKAWAY events between the start of torque transmission and that lock;
- ``dt_engagement`` = t_lockup - t_torque, t_torque = first instant after the new gear is in (launch:
  after the pedal press) at which the true |T_c| exceeds ``torque_threshold`` (s);
- ``dt_shift`` = t_lockup - t_request (driver's shift request; launch: pedal press) (s);
- ``slip_accel_lockup`` = |d omega_sl/dt| just before lock-up, from the LOCKUP event (model derivative);
- ``omega_e_min`` over [t_request, t_lockup + window]; ``stall`` = a STALL event happened during the shift;
- ``jerk_peak`` = max |d a_vehicle/dt| over (t_lockup, min(t_lockup + window, next shift request)] (m/s^3),
  unfiltered: a_vehicle is the plant's true r_w*d(omega_w)/dt (the model's derivative at each 1 ms sample,
  tyre without slip), differenced between consecutive samples. The 1 s window covers two to three periods of
  the 1st-gear shuffle, so it sees the lock-up itself, the driveline oscillation it excites and the ECU's
  engine-torque hand-over after it; nothing is smoothed away.
Nothing here reads the ECU.

The windows on the 1 ms samples (after each step), exactly: "the sample at t" is the first sample with
time >= t - 1e-12 (the last sample if none); t_next is the next shift's request (inf for the last shift).
E_d is dissipated at the lock-up sample minus dissipated at the sample BEFORE the gear-in sample; t_torque
is searched from the gear-in sample while the sample time is < t_next; lock-ups and break-aways count from
t_torque - 1 ms; the jerk takes the differences ending at the samples after the lock-up sample, up to and
including the sample at min(t_lockup + window, t_next); omega_e_min runs from the request's sample to the
sample at min(t_lockup + window, t_next) included (no lock-up: to the sample at t_next, or the end of run);
a STALL counts in [t_request, t_lockup + window] (no lock-up: [t_request, t_next or the last sample]), not
cut at t_next. A launch is the first sample with pedal > pedal_on, if the car is then in 1st at rest.

Two ways to get the rows, one implementation: :class:`ShiftKpiTracker`, fed online after each step (the
step's events, then the truth), holds O(1) per shift in progress; :class:`KpiRecorder` keeps the KPI
signals of every cycle (60 B) for callers that hand over the events only at the end, and
:func:`shift_kpis` replays such a recording through the tracker.
"""

from __future__ import annotations

import math
from array import array
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

#: Table I of the paper (E_d [J], dt [s], |domega_sl/dt(t-)| [rad/s^2]) for N-1, 1-2, 2-3, 3-4, 4-5.
PAPER_TABLE_I: dict[str, tuple[float, float, float]] = {
    "N-1": (8600.0, 2.62, 87.1),
    "1-2": (4757.0, 0.89, 170.6),
    "2-3": (1328.0, 0.77, 172.2),
    "3-4": (576.0, 0.78, 90.7),
    "4-5": (117.0, 0.51, 58.6),
}


@dataclass(frozen=True, slots=True)
class ShiftKpi:
    """KPIs of one gearshift (SI units); NaN where the shift did not complete."""

    name: str                  #: "N-1", "1-2", ...
    to_gear: int
    t_request: float           #: s
    t_gear_in: float           #: s
    t_torque: float            #: s
    t_lockup: float            #: s
    E_d: float                 #: J
    dt_engagement: float       #: s
    dt_shift: float            #: s
    slip_accel_lockup: float   #: rad/s^2 (magnitude)
    omega_e_min: float         #: rad/s
    jerk_peak: float           #: m/s^3
    stall: bool
    breakaways: int = 0        #: BREAKAWAY events between torque transmission and the final lock-up

    @property
    def complete(self) -> bool:
        return math.isfinite(self.t_lockup)


class KpiRecorder:
    """Collects the few true signals the KPIs need, one call per bus cycle (after ``plant.step``).

    Packed float64/int arrays (60 bytes a cycle, exact values), not Python lists of objects: this grows
    with the run (~216 MB a simulated hour). A caller that sees the plant's events as they happen should
    feed a :class:`ShiftKpiTracker` instead (flat memory, the same rows)."""

    FIELDS = ("t", "omega_e", "T_c", "dissipated", "vehicle_accel", "gear", "pedal", "omega_w")

    def __init__(self) -> None:
        self.t = array("d")
        self.omega_e = array("d")
        self.T_c = array("d")
        self.dissipated = array("d")
        self.vehicle_accel = array("d")
        self.gear = array("i")
        self.pedal = array("d")
        self.omega_w = array("d")

    def record(self, truth: dict[str, Any]) -> None:
        self.t.append(truth["t"])
        self.omega_e.append(truth["omega_e"])
        self.T_c.append(truth["T_c"])
        self.dissipated.append(truth["dissipated"])
        self.vehicle_accel.append(truth["vehicle_accel"])
        self.gear.append(truth["gear"])
        self.pedal.append(truth["pedal"])
        self.omega_w.append(truth["omega_w"])


_TOL = 1e-12   #: s, the windows' tolerance: "the sample at t" is the first sample with time >= t - _TOL
_BAND = 1e-3   #: s, a lock-up / break-away up to this long before t_torque still belongs to the engagement
_KEEP = 2e-3   #: s, how far back the tracker keeps events and samples (the lock band's look-back + margin)

# sample tuple layout (the KPI signals of one cycle)
_T, _WE, _TC, _ED, _VA, _GEAR, _PEDAL, _WW = range(8)
_REPLAY = object()   # marks a look-back replay (no omega_e_min value for a window closing there)


class _Lock:
    """A LOCKUP that may be the final lock-up of its shift, with what is known about it so far."""

    __slots__ = ("t", "acc", "nb", "d_lk", "jerk", "open", "w")

    def __init__(self, t: float, acc: float, nb: int) -> None:
        self.t = t
        self.acc = acc             # |slip_accel_before|
        self.nb = nb               # BREAKAWAY events in [t_torque - 1 ms, t)
        self.d_lk: float | None = None  # dissipated at the lock-up sample (first sample >= t); None: not yet
        self.jerk = 0.0            # max |da/dt| over the samples after the lock-up sample, inside the window
        self.open = True           # the jerk / omega_e_min window has not closed yet
        self.w: float | None = None  # omega_e_min over [t_request, window end] once the window closed


class _Shift:
    """One shift in progress: O(1) running state (plus the few lock-ups that may still be its last)."""

    __slots__ = ("key", "name", "g1", "t_req", "t_in", "need_gin", "t_next", "scan", "d_in", "t_tq", "band",
                 "locks", "nb_total", "nb_nolock", "wmin", "nl_open", "w_nl", "s_min")

    def __init__(self, key: int, name: str, g1: int, t_req: float) -> None:
        self.key = key               # row order: -1 the launch, then the shift requests in order
        self.name = name
        self.g1 = g1
        self.t_req = t_req
        self.t_in = math.nan         # new gear in (launch: the pedal press)
        self.need_gin = True         # still looking for the GEAR_IN (a shift request's)
        self.t_next = math.inf       # the next shift's request: closes this shift's window (inf: not yet)
        self.scan = 0                # 0 before the gear-in sample, 1 looking for torque, 2 done
        self.d_in = math.nan         # dissipated at the sample before the gear-in sample
        self.t_tq = math.nan
        self.band = math.nan         # t_torque - 1 ms, once t_torque is known
        self.locks: list[_Lock] = []  # candidates for the final lock-up, in event order (the last one wins)
        self.nb_total = 0            # BREAKAWAY events at or after band (any time)
        self.nb_nolock = 0           # BREAKAWAY events in [band, t_next) (used when no lock-up)
        self.wmin: float | None = None  # running min of omega_e from the request's sample on
        self.nl_open = True          # the omega_e_min window without a lock-up (ends at t_next) still open
        self.w_nl: float | None = None
        self.s_min = math.inf        # earliest STALL at or after t_request


class ShiftKpiTracker:
    """Table I KPIs computed online, with bounded memory: after each plant step feed the events of that step
    (``on_events``, in the plant's order) and then the true state after the step (``on_sample``, a dict with
    at least :attr:`FIELDS`, e.g. ``plant.truth()``); ``finish()`` (or :attr:`rows`) returns the rows, the
    same as the batch definition of the module docstring, bit for bit, as :func:`shift_kpis` returns them.

    Memory: O(1) per shift in progress (a handful of floats; the last ~2 ms of events and samples for the
    lock band's look-back) plus the finished rows; nothing grows with the run length.

    Feeding contract (met by "events of the step, then the sample after it"): sample times increase
    (by more than 1 ns) and, when a sample with time t is fed, every event with a time earlier than t has
    been fed. Events may carry sub-step times earlier than the sample they precede, or equal to it. Each
    sample is processed when the next one arrives (or at ``finish``), so every event that can decide
    something about a sample is known by then.

    ``window`` must be at least 1 ms (the lock band): a shorter window would need samples the tracker has
    already folded.

    In a loop that steps the plant::

        tracker, seen = ShiftKpiTracker(), 0
        for ...:
            plant.step(cmd, dt)
            tracker.on_events(plant.events[seen:])
            seen = len(plant.events)
            tracker.on_sample(plant.truth())
        rows = tracker.finish()
    """

    FIELDS = KpiRecorder.FIELDS

    def __init__(self, torque_threshold: float = 2.0, window: float = 1.0, pedal_on: float = 0.01) -> None:
        if not window >= _BAND:
            raise ValueError(f"KPI window {window!r} s: must be at least {_BAND:g} s")
        self.torque_threshold = torque_threshold
        self.window = window
        self.pedal_on = pedal_on
        self._pending: tuple | None = None   # newest sample, processed when the next one arrives
        self._prev: tuple | None = None      # last processed sample
        self._ring: deque[tuple] = deque()   # processed samples of the last _KEEP seconds
        self._buf: list[Any] = []            # LOCKUP/BREAKAWAY/STALL/GEAR_IN of the last _KEEP s, fed order
        self._active: list[_Shift] = []
        self._await_gin: list[_Shift] = []   # complete but for the (late or missing) gear-in time
        self._done: dict[int, ShiftKpi] = {}
        self._launch_checked = False
        self._launch: _Shift | None = None
        self._first_request = math.inf
        self._last_request: _Shift | None = None
        self._n_requests = 0
        self._t_new = -math.inf              # time of the newest sample fed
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
            elif kind in ("LOCKUP", "BREAKAWAY", "STALL", "GEAR_IN"):
                self._buf.append(e)
                if kind == "LOCKUP":
                    for s in self._active:
                        if s.band == s.band:   # t_torque known
                            self._add_lock(s, e)
                elif kind == "BREAKAWAY":
                    t = e.t
                    for s in self._active:
                        if s.band <= t:   # False while band is NaN (no t_torque yet)
                            s.nb_total += 1
                            for c in s.locks:
                                if t < c.t:
                                    c.nb += 1
                            if t < s.t_next:
                                s.nb_nolock += 1
                elif kind == "STALL":
                    t = e.t
                    for s in self._active:
                        if s.t_req <= t < s.s_min:
                            s.s_min = t
                else:
                    self._on_gear_in(e)

    def on_sample(self, truth: Mapping[str, Any]) -> None:
        """The true state after the step (``plant.truth()``): needs the :attr:`FIELDS`."""
        self._sample(truth["t"], truth["omega_e"], truth["T_c"], truth["dissipated"], truth["vehicle_accel"],
                     truth["gear"], truth["pedal"], truth["omega_w"])

    def _sample(self, t: float, omega_e: float, T_c: float, dissipated: float, vehicle_accel: float,
                gear: int, pedal: float, omega_w: float) -> None:
        if self._rows is not None:
            raise RuntimeError("ShiftKpiTracker: fed after finish()")
        t = float(t)
        if not t > self._t_new + 1e-9:
            raise ValueError(f"KPI sample at t={t!r} s: sample times must increase (last {self._t_new!r} s)")
        cur = (t, float(omega_e), float(T_c), float(dissipated), float(vehicle_accel), int(gear),
               float(pedal), float(omega_w))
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
            if len(locks) > 1:   # a lock-up before the newest sample is inside the window: beats the earlier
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

    @property
    def completed(self) -> list[ShiftKpi]:
        """The rows already final during the run (shifts whose windows are over), in row order."""
        if self._rows is not None:
            return list(self._rows)
        return [self._done[k] for k in sorted(self._done)]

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
        for x in self._buf:   # a GEAR_IN fed before the request but not earlier than it (ties)
            if x.kind == "GEAR_IN" and x.t >= t and x.detail.get("gear") == g1:
                s.t_in, s.need_gin = x.t, False
                break
        self._init_stall(s)
        self._active.append(s)
        self._last_request = s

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
            s.nb_nolock = s.nb_total - sum(1 for x in self._buf
                                           if x.kind == "BREAKAWAY" and s.band <= x.t and not x.t < t)

    def _add_lock(self, s: _Shift, e: Any) -> None:
        t = e.t
        if not (s.band <= t < s.t_next):
            return
        nb = s.nb_total - sum(1 for x in self._buf if x.kind == "BREAKAWAY" and s.band <= x.t and not x.t < t)
        c = _Lock(t, abs(float(e.detail.get("slip_accel_before", math.nan))), nb)
        if s.t_next < math.inf or t < self._t_new:   # surely inside the window: the earlier ones are beaten
            s.locks = [c]
        else:
            s.locks.append(c)

    # -- samples ----------------------------------------------------------------------------------------
    def _process(self, cur: tuple) -> None:
        prev = self._prev
        if not self._launch_checked and cur[_PEDAL] > self.pedal_on:
            self._launch_checked = True   # the launch: the first pedal press, with the car at rest in 1st
            if cur[_GEAR] == 1 and abs(cur[_WW]) < 0.5:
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
        for c in s.locks:   # a lock-up in the band may lie before cur: replay the kept samples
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
        if not prev[_T] < min(c.t + self.window, s.t_next) - _TOL:   # cur is past the window's end sample
            if w_before is _REPLAY:   # cannot happen with window >= band: the window ends after cur
                raise RuntimeError("ShiftKpiTracker: a KPI window closed inside the lock band's look-back")
            c.open, c.w = False, w_before
            return
        h = cur[_T] - prev[_T]
        if h > 0:
            c.jerk = max(c.jerk, abs(cur[_VA] - prev[_VA]) / h)

    def _complete(self, s: _Shift, t: float) -> bool:
        """Nothing fed from now on (events at or after t, later samples) can change the row but t_gear_in."""
        if s.scan == 0 and not (s.need_gin or not math.isfinite(s.t_in)):
            return False   # gear in known, its sample not reached yet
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
        if s.band == s.band:   # t_torque found
            n_break = c.nb if c is not None else s.nb_nolock
        if c is not None:
            t_lk, acc = c.t, c.acc
            d_lk = c.d_lk if c.d_lk is not None else last[_ED]
            e_d = d_lk - s.d_in
            dte = t_lk - s.t_tq
            dts = t_lk - s.t_req
            jerk = c.jerk
            t_win_end = t_lk + self.window
            w = c.w if not c.open else s.wmin
        else:
            t_win_end = s.t_next if math.isfinite(s.t_next) else last[_T]
            w = s.w_nl if not s.nl_open else s.wmin
        stall = s.s_min <= max(t_win_end, s.t_req)
        return ShiftKpi(s.name, s.g1, s.t_req, s.t_in, s.t_tq, t_lk, e_d, dte, dts, acc,
                        math.nan if w is None else w, jerk, stall, n_break)


def shift_kpis(rec: KpiRecorder, events: Iterable[Any], torque_threshold: float = 2.0,
               window: float = 1.0, pedal_on: float = 0.01) -> list[ShiftKpi]:
    """KPIs of every shift found in a recording: the launch from rest, then each shift request. Replays the
    recording through :class:`ShiftKpiTracker` (the one implementation): each event just before the first
    sample later than it (and after every event listed before it)."""
    events = list(events)
    n = len(rec.t)
    if not n:
        return []
    tr = ShiftKpiTracker(torque_threshold, window, pedal_on)
    # suffix minimum of the event times: events[:k] is the prefix that holds every event earlier than a sample
    suf = [math.inf] * (len(events) + 1)
    for k in range(len(events) - 1, -1, -1):
        t = events[k].t
        suf[k] = t if t < suf[k + 1] else suf[k + 1]
    j = 0
    ts, we, tc, ed, va, gear, pedal, ww = (rec.t, rec.omega_e, rec.T_c, rec.dissipated, rec.vehicle_accel,
                                           rec.gear, rec.pedal, rec.omega_w)
    sample = tr._sample
    for i in range(n):
        t = ts[i]
        if suf[j] < t:
            k = j
            while suf[k] < t:
                k += 1
            tr.on_events(events[j:k])
            j = k
        sample(t, we[i], tc[i], ed[i], va[i], gear[i], pedal[i], ww[i])
    tr.on_events(events[j:])
    return tr.finish()


def format_table(rows: list[ShiftKpi], title: str = "") -> str:
    """The Table I comparison as printed by the bench (engineering units only here); a ``breaks`` column
    (break-aways before the final lock-up) only when some shift had one."""
    lines = []
    brk = any(r.breakaways for r in rows)
    if title:
        lines.append(title)
    hdr = (f"{'shift':<6}{'E_d paper':>10}{'E_d ours':>10}{'dt paper':>10}{'dt ours':>9}{'shift t':>9}"
           f"{'|dw_sl| paper':>14}{'|dw_sl| ours':>13}{'min w_e':>9}{'jerk':>8}{'stall':>7}")
    units = (f"{'':<6}{'[J]':>10}{'[J]':>10}{'[s]':>10}{'[s]':>9}{'[s]':>9}{'[rad/s2]':>14}{'[rad/s2]':>13}"
             f"{'[rpm]':>9}{'[m/s3]':>8}{'':>7}")
    if brk:
        hdr, units = hdr + f"{'breaks':>8}", units + f"{'':>8}"
    lines += [hdr, units]
    for r in rows:
        pe, pdt, pacc = PAPER_TABLE_I.get(r.name, (math.nan, math.nan, math.nan))
        lines.append(
            f"{r.name:<6}{pe:>10.0f}{r.E_d:>10.0f}{pdt:>10.2f}{r.dt_engagement:>9.3f}{r.dt_shift:>9.3f}"
            f"{pacc:>14.1f}{r.slip_accel_lockup:>13.1f}{r.omega_e_min * 30.0 / math.pi:>9.0f}"
            f"{r.jerk_peak:>8.1f}{('yes' if r.stall else 'no'):>7}" + (f"{r.breakaways:>8d}" if brk else ""))
    return "\n".join(lines)
