"""Deterministic transport faults on a node's receive side: delay, random drops, bursts, late frames, duplicates.

The model sits between the runtime and the codec (the E2E check). Each cycle k the runtime calls
``model.deliver(k, frames)`` with the raw ``can.Message`` s received in cycle k and hands the returned frames
to the codec as the frames of cycle k. In lockstep k is the step index (the peer frames of step k, the
protocol's own retransmissions already removed); in realtime it is the node's cycle index.

Semantics (per message, by DBC name; a rule with ``message = "*"`` applies to every data message):

* ``delay_cycles`` (global, default 1, like realtime): a frame received in cycle k is due in cycle
  k + delay_cycles;
* ``bursts = [[start_s, duration_s], ...]``: a frame whose *reception* cycle time k * cycle_s lies in
  [start_s, start_s + duration_s) is dropped. The window is converted to cycle indices once, with a
  1e-6-cycle tolerance, so 5.125 s on a 1 ms cycle is exactly cycle 5125 (no float artefacts of k * cycle_s);
* ``drop_probability``: dropped at random;
* ``late_probability`` / ``late_cycles``: delivered late_cycles after it was due (a newer frame of the same
  message may overtake it, intended: the E2E counter check must see that);
* ``duplicate_probability``: delivered twice in the same cycle, the copy right after the original. The copy
  is ``copy.deepcopy(frame)`` (a new ``can.Message`` with equal fields and its own data buffer; ``copy.copy``
  would share the bytearray), so a consumer that stamps or edits one does
  not touch the other. The model never mutates a frame; the original object is what gets delivered.

Frames delivered in one cycle are ordered by the cycle they were due (so a late frame comes before the
frames due now), then by arrival order (stable). Several rules matching one message act in series: the
frame is dropped if any rule drops it, is late by the sum of the late_cycles of the rules that made it
late, and is duplicated (once) if any rule duplicates it. Two rules naming the same message are an error.

Determinism: every (rule, message) pair has its own ``random.Random`` stream, seeded with the string
``f"{seed}:{message}"`` (``f"{seed}:*:{message}"`` for the "*" rule). A string seed is hashed with SHA-512 by
``random``, so the stream is the same in every process and unaffected by PYTHONHASHSEED (``hash()`` is never
used). Every frame of the message draws exactly three numbers from each of its rules' streams (drop, late,
duplicate), whatever the outcome, so the n-th frame of a message always gets the same decisions: other
messages' traffic, a burst or another probability of the same rule do not shift them.

Configuration: a ``[transport]`` TOML table (``seed``, ``delay_cycles``, rules as ``[[transport.rule]]``),
validated by :meth:`TransportSpec.from_mapping` with one-line :class:`TransportSpecError` messages; rule
indices in messages are 0-based (``rule[0]`` is the first ``[[transport.rule]]``).

    [transport]
    seed = 1
    delay_cycles = 1
    [[transport.rule]]
    message = "PLANT_Speeds"
    bursts = [[5.125, 0.010]]

An absent spec means no model: the runtime constructs none, and frames pass untouched and undelayed.


Size (over 400 lines): the spec (TOML table, validation with one-line errors) and the model that applies it
are one noun and change together; split, each half would only re-export the other.
"""

from __future__ import annotations

import copy
import heapq
import math
import random
import tomllib
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from hilbus.bus.codec import Codec
from hilbus.contract.messages import BASE_PERIOD_S, LOCKSTEP_MESSAGES

ALL_MESSAGES = "*"  #: rule message that matches every data message of the node
_CYCLE_TOL = 1e-6  #: burst edges within this many cycles of a cycle boundary are taken as on it
COUNT_KEYS: tuple[str, ...] = ("received", "delivered", "dropped_random", "dropped_burst", "late", "duplicated")

_SPEC_KEYS = ("seed", "delay_cycles", "rule")
_RULE_KEYS = ("message", "drop_probability", "bursts", "late_probability", "late_cycles", "duplicate_probability")


class TransportSpecError(ValueError):
    """A transport spec is invalid; the message is one line naming the file, the key and the fix."""


@dataclass(frozen=True, slots=True)
class FaultRule:
    """Faults injected into the frames of one message (``"*"``: every data message of the node)."""

    message: str
    drop_probability: float = 0.0
    bursts: tuple[tuple[float, float], ...] = ()  #: (start_s, duration_s) windows of reception time
    late_probability: float = 0.0
    late_cycles: int = 0
    duplicate_probability: float = 0.0

    def to_mapping(self) -> dict[str, Any]:
        """The TOML table form (``[[transport.rule]]``)."""
        return {
            "message": self.message,
            "drop_probability": self.drop_probability,
            "bursts": [list(b) for b in self.bursts],
            "late_probability": self.late_probability,
            "late_cycles": self.late_cycles,
            "duplicate_probability": self.duplicate_probability,
        }


@dataclass(frozen=True, slots=True)
class TransportSpec:
    """Seed, global delay and fault rules; ``source`` (where it came from) is only used in error messages."""

    seed: int = 0
    delay_cycles: int = 1
    rules: tuple[FaultRule, ...] = ()
    source: str = field(default="", compare=False)

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], where: str) -> TransportSpec:
        """Validate a ``[transport]`` table (``where``: the file, for the messages) and build the spec."""
        pre = f"transport in {where}:"
        if not isinstance(table, Mapping):
            raise TransportSpecError(
                f"{pre} expected a [transport] table, got {_show(table)}; "
                "write seed, delay_cycles and [[transport.rule]] under [transport]"
            )
        _no_unknown(table, _SPEC_KEYS, pre, "")
        seed = table.get("seed", 0)
        if not _is_int(seed):
            raise TransportSpecError(f"{pre} seed = {_show(seed)} must be an integer (e.g. seed = 1)")
        delay = table.get("delay_cycles", 1)
        if not _is_int(delay) or delay < 0:
            raise TransportSpecError(
                f"{pre} delay_cycles = {_show(delay)} must be an integer >= 0 (1 = one-cycle delay like realtime)"
            )
        raw_rules = table.get("rule", [])
        if isinstance(raw_rules, Mapping):  # a single [transport.rule] table instead of [[transport.rule]]
            raise TransportSpecError(
                f"{pre} rule must be an array of tables: write [[transport.rule]], not [transport.rule]"
            )
        if not isinstance(raw_rules, (list, tuple)):
            raise TransportSpecError(f"{pre} rule = {_show(raw_rules)} must be an array of tables ([[transport.rule]])")
        rules: list[FaultRule] = []
        first: dict[str, int] = {}
        for i, raw in enumerate(raw_rules):
            rule = _rule(raw, f"{pre} rule[{i}]")
            if rule.message in first:
                raise TransportSpecError(
                    f"{pre} rule[{i}].message = {rule.message!r} repeats "
                    f"rule[{first[rule.message]}]; merge the two rules into one"
                )
            first[rule.message] = i
            rules.append(rule)
        return cls(seed=int(seed), delay_cycles=int(delay), rules=tuple(rules), source=where)

    def to_mapping(self) -> dict[str, Any]:
        """The TOML table form (``[transport]``), e.g. for a run-info file."""
        return {"seed": self.seed, "delay_cycles": self.delay_cycles, "rule": [r.to_mapping() for r in self.rules]}

    def validated(self) -> TransportSpec:
        """This spec checked like a TOML table (for specs built in code); raises TransportSpecError."""
        try:
            rules = [r.to_mapping() for r in self.rules]
        except (AttributeError, TypeError):
            raise TransportSpecError(
                f"transport in {self.source or '<TransportSpec>'}: rules must be "
                "FaultRule objects with (start_s, duration_s) bursts"
            ) from None
        table = {"seed": self.seed, "delay_cycles": self.delay_cycles, "rule": rules}
        return TransportSpec.from_mapping(table, self.source or "<TransportSpec>")


def load_transport_spec(path: str | Path) -> TransportSpec:
    """The ``[transport]`` table of a TOML file (a scenario file works too); TransportSpecError otherwise."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise TransportSpecError(f"transport spec file {p} not found; pass an existing TOML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TransportSpecError(f"cannot read transport spec file {p}: {exc}; check the path") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TransportSpecError(f"transport spec file {p} is not valid TOML ({exc}); fix the syntax") from None
    if "transport" not in d:
        raise TransportSpecError(
            f"transport spec file {p} has no [transport] table; put seed, delay_cycles "
            "and [[transport.rule]] under [transport]"
        )
    return TransportSpec.from_mapping(d["transport"], where=str(p))


def _show(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, Mapping):
        return "a table"
    return repr(v)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _no_unknown(table: Mapping[str, Any], allowed: tuple[str, ...], pre: str, sep: str) -> None:
    for key in table:
        if key not in allowed:
            raise TransportSpecError(f"{pre}{sep} unknown key {key!r}; use {', '.join(allowed)}")


def _probability(raw: Mapping[str, Any], key: str, pre: str) -> float:
    v = raw.get(key, 0.0)
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        raise TransportSpecError(f"{pre}.{key} = {_show(v)} must be a number in [0, 1]")
    if not math.isfinite(v):
        raise TransportSpecError(f"{pre}.{key} = {_show(v)} must be a finite number in [0, 1]")
    if not 0.0 <= v <= 1.0:
        raise TransportSpecError(f"{pre}.{key} = {_show(v)} must be in [0, 1]")
    return float(v)


def _bursts(raw: Mapping[str, Any], pre: str) -> tuple[tuple[float, float], ...]:
    v = raw.get("bursts", [])
    if not isinstance(v, (list, tuple)):
        raise TransportSpecError(f"{pre}.bursts = {_show(v)} must be a list of [start_s, duration_s] pairs")
    out = []
    for j, b in enumerate(v):
        ok = (
            isinstance(b, (list, tuple))
            and len(b) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in b)
        )
        if not ok or b[0] < 0 or b[1] <= 0:
            raise TransportSpecError(
                f"{pre}.bursts[{j}] = {_show(b)} must be [start_s, duration_s] with a "
                "finite start_s >= 0 and a finite duration_s > 0"
            )
        out.append((float(b[0]), float(b[1])))
    return tuple(out)


def _rule(raw: Any, pre: str) -> FaultRule:
    if not isinstance(raw, Mapping):
        raise TransportSpecError(f"{pre} = {_show(raw)} must be a table ([[transport.rule]])")
    _no_unknown(raw, _RULE_KEYS, pre, ":")
    if "message" not in raw:
        raise TransportSpecError(f'{pre}.message is missing; name a DBC message or "*"')
    message = raw["message"]
    if not isinstance(message, str) or not message:
        raise TransportSpecError(f'{pre}.message = {_show(message)} must be a DBC message name or "*"')
    drop = _probability(raw, "drop_probability", pre)
    late = _probability(raw, "late_probability", pre)
    dup = _probability(raw, "duplicate_probability", pre)
    late_cycles = raw.get("late_cycles", 0)
    if not _is_int(late_cycles) or late_cycles < 0:
        raise TransportSpecError(
            f"{pre}.late_cycles = {_show(late_cycles)} must be an integer >= 0 (>= 1 when late_probability > 0)"
        )
    if late > 0 and late_cycles < 1:
        raise TransportSpecError(
            f"{pre}.late_cycles = {_show(late_cycles)} must be an integer >= 1 when "
            f"late_probability > 0 (it is {late:g})"
        )
    return FaultRule(
        message=message,
        drop_probability=drop,
        bursts=_bursts(raw, pre),
        late_probability=late,
        late_cycles=int(late_cycles),
        duplicate_probability=dup,
    )


class _Stage:
    """One rule applied to one message: its random stream and its burst windows in cycle indices."""

    __slots__ = ("drop", "dup", "late", "late_cycles", "rng", "windows")

    def __init__(self, rule: FaultRule, rng: random.Random, cycle_s: float) -> None:
        self.rng = rng
        self.drop = rule.drop_probability
        self.late = rule.late_probability
        self.late_cycles = rule.late_cycles
        self.dup = rule.duplicate_probability
        # k in [start, start + duration) / cycle_s  <=>  k_lo <= k < k_hi (k integer)
        self.windows = tuple(
            (math.ceil(s / cycle_s - _CYCLE_TOL), math.ceil((s + d) / cycle_s - _CYCLE_TOL)) for s, d in rule.bursts
        )

    def in_burst(self, k: int) -> bool:
        """True when cycle k lies in one of the rule's burst windows."""
        return any(lo <= k < hi for lo, hi in self.windows)


class TransportModel:
    """Receive-side transport faults for one node (see the module docstring for the semantics).

    ``names_by_id``: frame id -> DBC name of the messages the node receives (data messages: leave the
    lockstep control frames out; :meth:`from_codec` does). ``all_names``: every DBC message name (default:
    ``names_by_id.values()``). A rule naming a message unknown to the DBC is an error; a rule for a DBC
    message this node does not receive is skipped (both nodes get the same spec, each applies its own part).
    Frames with an id not in ``names_by_id`` are only delayed.
    """

    def __init__(
        self,
        spec: TransportSpec,
        names_by_id: Mapping[int, str],
        cycle_s: float = BASE_PERIOD_S,
        *,
        all_names: Collection[str] | None = None,
    ) -> None:
        spec = spec.validated()
        where = f"transport in {spec.source or '<TransportSpec>'}:"
        if (
            not isinstance(cycle_s, (int, float))
            or isinstance(cycle_s, bool)
            or not (math.isfinite(cycle_s) and cycle_s > 0)
        ):
            raise TransportSpecError(f"{where} cycle_s = {_show(cycle_s)} must be a finite number > 0 (seconds)")
        known = set(names_by_id.values()) if all_names is None else set(all_names)
        for i, r in enumerate(spec.rules):
            if r.message in LOCKSTEP_MESSAGES:
                raise TransportSpecError(
                    f"{where} rule[{i}].message = {r.message!r} is a lockstep control "
                    "message; faults apply to data messages only"
                )
            if r.message != ALL_MESSAGES and r.message not in known:
                valid = ", ".join(sorted(known - set(LOCKSTEP_MESSAGES)))
                raise TransportSpecError(
                    f'{where} rule[{i}].message = {r.message!r} is not a DBC message; use one of {valid} or "*"'
                )
        self.spec = spec
        self.cycle_s = float(cycle_s)
        self.delay_cycles = spec.delay_cycles
        self._names: dict[int, str] = dict(names_by_id)
        self._stages: dict[int, tuple[_Stage, ...]] = {}
        for fid, name in self._names.items():
            stages = []
            for r in spec.rules:
                if r.message == name:
                    stages.append(_Stage(r, random.Random(f"{spec.seed}:{name}"), self.cycle_s))
                elif r.message == ALL_MESSAGES and name not in LOCKSTEP_MESSAGES:
                    stages.append(_Stage(r, random.Random(f"{spec.seed}:*:{name}"), self.cycle_s))
            if stages:
                self._stages[fid] = tuple(stages)
        self._counts: dict[str, dict[str, int]] = {name: dict.fromkeys(COUNT_KEYS, 0) for name in self._names.values()}
        # heap of (release cycle, due cycle, arrival seq, copy index, label, frame)
        self._pending: list[tuple[int, int, int, int, str, can.Message]] = []
        self._seq = 0
        self._last_k: int | None = None

    @classmethod
    def from_codec(cls, spec: TransportSpec, codec: Codec, cycle_s: float = BASE_PERIOD_S) -> TransportModel:
        """The model for the node of ``codec`` (uses ``codec.rx`` / ``codec.specs``; lockstep frames left out)."""
        names_by_id = {s.frame_id: name for name, s in codec.rx.items() if name not in LOCKSTEP_MESSAGES}
        return cls(spec, names_by_id, cycle_s, all_names=list(codec.specs))

    @property
    def counts(self) -> dict[str, dict[str, int]]:
        """Per message (DBC name, or ``0x...`` for an id outside names_by_id): received, delivered,
        dropped_random, dropped_burst, late, duplicated (a copy; the model's own counters are not exposed)."""
        return {name: dict(c) for name, c in self._counts.items()}

    @property
    def pending(self) -> int:
        """Frames held (delayed or late) and not delivered yet."""
        return len(self._pending)

    def deliver(self, k: int, frames: Iterable[can.Message]) -> list[can.Message]:
        """Take the frames received in cycle ``k`` and return the frames the node sees in cycle ``k``.

        ``k`` must not decrease from call to call; a skipped cycle (realtime overrun) releases everything
        that fell due meanwhile, in the same order as if delivered cycle by cycle.
        """
        if not _is_int(k) or k < 0:
            raise ValueError(f"transport model: cycle index k = {k!r} must be an integer >= 0")
        if self._last_k is not None and k < self._last_k:
            raise ValueError(
                f"transport model: cycle index went back from {self._last_k} to {k}; "
                "call deliver() once per cycle with increasing k"
            )
        self._last_k = k
        due = k + self.delay_cycles
        for msg in frames:
            self._admit(k, due, msg)
        out: list[tuple[int, int, int, str, can.Message]] = []
        while self._pending and self._pending[0][0] <= k:
            _, d, s, j, label, msg = heapq.heappop(self._pending)
            out.append((d, s, j, label, msg))
        out.sort(key=lambda e: (e[0], e[1], e[2]))
        for *_, label, _msg in out:
            self._counts[label]["delivered"] += 1
        return [e[4] for e in out]

    def _admit(self, k: int, due: int, msg: can.Message) -> None:
        """One frame received in cycle ``k``: count it, draw its fate from its rules' streams, and hold
        it (and its duplicate) until its release cycle unless it is dropped."""
        seq = self._seq
        self._seq += 1
        fid = msg.arbitration_id
        label = self._names.get(fid)
        if label is None:
            label = f"0x{fid:X}"
            self._counts.setdefault(label, dict.fromkeys(COUNT_KEYS, 0))
        c = self._counts[label]
        c["received"] += 1
        burst = rand_drop = dup = False
        late = 0
        for st in self._stages.get(fid, ()):
            rng = st.rng
            u_drop, u_late, u_dup = rng.random(), rng.random(), rng.random()  # always 3 draws per frame
            burst = burst or st.in_burst(k)
            rand_drop = rand_drop or u_drop < st.drop
            if u_late < st.late:
                late += st.late_cycles
            dup = dup or u_dup < st.dup
        if burst:
            c["dropped_burst"] += 1
            return
        if rand_drop:
            c["dropped_random"] += 1
            return
        if late:
            c["late"] += 1
        heapq.heappush(self._pending, (due + late, due, seq, 0, label, msg))
        if dup:
            c["duplicated"] += 1
            heapq.heappush(self._pending, (due + late, due, seq, 1, label, copy.deepcopy(msg)))

    def summary(self) -> str:
        """One line: seed, delay, frames in/out/held and the faults injected per message."""
        tot = {key: sum(c[key] for c in self._counts.values()) for key in COUNT_KEYS}
        head = (
            f"transport model seed {self.spec.seed}, delay {self.delay_cycles} cycle(s): "
            f"{tot['received']} frames in, {tot['delivered']} out, {self.pending} held"
        )
        parts = []
        for name in sorted(self._counts):
            c = self._counts[name]
            bits = [
                f"{label} {c[key]}"
                for key, label in (
                    ("dropped_random", "dropped"),
                    ("dropped_burst", "burst-dropped"),
                    ("late", "late"),
                    ("duplicated", "duplicated"),
                )
                if c[key]
            ]
            if bits:
                parts.append(f"{name} {', '.join(bits)}")
        return head + ("; " + "; ".join(parts) if parts else "; no faults injected")
