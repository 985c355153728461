"""Issue 11: fuzzing both nodes' receive paths. Frames go through the runtime's receive path (``Receiver``:
codec, E2E state machine, supervision) into the node's step hook (``EcuApp`` / ``PlantApp`` with stand-in
models), as the runtime drives them: 10 frames per 1 ms cycle, ``update`` and one cycle per ms.

Properties, judged by an oracle that knows only the DBC and the E2E P11 rules (``tests/nodes/rx_fuzz.py``):
no exception escapes; every value the supervision hands out is a DBC start value or the content of a frame
that passed DLC, CRC, counter (0..14, no repeat) and range; what reaches the controller's inputs and the
plant's commands is finite and within the DBC's ranges. Volume: 10^5 seeded frames per node (the peer's
real streams, random payloads, CRC-valid junk, replays, 1-3-bit flips, wrong DLCs, odd ids and kinds,
next-counter spoofs), plus hypothesis for the structure of short sequences and for undecodable udp packets.
"""

from __future__ import annotations

import math
from typing import Any

import can
import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecu.node import EcuApp
from hilbus.bus.codec import Codec
from hilbus.bus.supervision import RxSupervisor
from hilbus.runtime.endpoint import Endpoint
from hilbus.runtime.receive import Receiver
from plant_emulator.node import PlantApp, TruthRecorder
from tests.nodes.fakes import FakeEcu, FakePlant
from tests.nodes.pairs import COMMAND_LOSS_S
from tests.nodes.rx_fuzz import DB, KINDS, FrameSource, Oracle

BULK_FRAMES = 100_000  #: per node (issue 11: >= 10^5 in CI)
FRAMES_PER_CYCLE = 10
DT = 1e-3
RPM_PER_RAD_S = 30.0 / math.pi
#: Measurements field -> (DBC signal, DBC units per SI unit)
MEASUREMENT_SIGNALS = {
    "omega_e": ("EngineSpeed", RPM_PER_RAD_S),
    "omega_c": ("ClutchSpeed", RPM_PER_RAD_S),
    "omega_w": ("WheelSpeed", RPM_PER_RAD_S),
    "x_c": ("BearingPosition", 1e3),
    "p_a": ("ActuatorPressure", 1e-5),
    "engine_torque": ("EngineTorqueActual", 1.0),
    "gear": ("GearEngaged", 1.0),
    "pedal": ("AccelPedal", 100.0),
    "shift_request": ("ShiftRequest", 1.0),
    "brake": ("BrakePedal", 100.0),
}
#: Commands field -> DBC signal (SI = DBC units: A, N·m)
COMMAND_SIGNALS = {
    "solenoid_current": "SolenoidCurrent",
    "engine_torque_request": "EngineTorqueRequest",
    "synchro_torque": "SynchroTorque",
    "gear_request": "GearRequest",
}
SIGNALS = {s.name: s for m in DB.messages for s in m.signals}


def _within_dbc(signal: str, value: float) -> bool:
    s = SIGNALS[signal]
    return math.isfinite(value) and s.minimum - s.scale / 2 <= value <= s.maximum + s.scale / 2


class InputsEcu(FakeEcu):
    """The stand-in controller, checking every input it is given (the controller's side of the contract)."""

    def step(self, m, ages=None, e2e_error=False, elapsed=1):  # type: ignore[override]
        for name, (signal, per_si) in MEASUREMENT_SIGNALS.items():
            assert _within_dbc(signal, getattr(m, name) * per_si), (name, getattr(m, name))
        return super().step(m, ages, e2e_error, elapsed)


class CommandsPlant(FakePlant):
    """The stand-in plant, checking every command it is asked to apply."""

    def step(self, c, dt: float = 1e-3) -> None:  # type: ignore[override]
        for name, signal in COMMAND_SIGNALS.items():
            assert _within_dbc(signal, float(getattr(c, name))), (name, getattr(c, name))
        super().step(c, dt)


_CODECS = {node: Codec(node) for node in ("ECU", "PLANT")}  #: loading the DBC takes ~20 ms: one per node


class Harness:
    """One node's receive path and step hook, with the oracle beside it."""

    def __init__(self, node: str) -> None:
        self.codec = _CODECS[node]
        self.codec.resync()
        self.sup = RxSupervisor(self.codec, start=0.0)
        self.receiver = Receiver(self.codec, self.sup)
        if node == "ECU":
            self.app: Any = EcuApp(InputsEcu())
        else:
            recorder = TruthRecorder(None, realtime=False, keep_rows=False)
            self.app = PlantApp(CommandsPlant(), recorder, 10**9, command_loss_s=COMMAND_LOSS_S)
        self.oracle = Oracle({m.frame_id: m for m in DB.messages if m.name in self.codec.rx})
        self.by_name = {m.name: m for m in self.oracle.rx.values()}
        self.k = 0
        self.frames = 0
        self.changes = 0
        self._checked: dict[str, Any] = {}  #: per message: the values object last found valid

    def feed(self, frame: can.Message) -> None:
        """One frame at the node's receive time; a cycle of the node after every FRAMES_PER_CYCLE frames."""
        now = self.k * DT + (self.frames % FRAMES_PER_CYCLE) * DT / FRAMES_PER_CYCLE
        judged = self.oracle.judge(frame)
        before = self.sup.latest.get(judged[0]) if judged else None
        self.receiver.take(self.k, now, (frame,))
        self.frames += 1
        if judged is not None and self.sup.latest[judged[0]] is not before:
            self.changes += 1
            self._check(judged[0], self.sup.latest[judged[0]])
        if self.frames % FRAMES_PER_CYCLE == 0:
            self.cycle(now)

    def cycle(self, now: float) -> None:
        self.k += 1
        self.oracle.forget(self.sup.update(now))
        for name, values in self.sup.view(now).items():
            self._check(name, values)
        self.app.cycle(self.k, now, self.sup, 1)
        after = getattr(self.app, "after_send", None)
        if after is not None:
            after()

    def _check(self, name: str, values: Any) -> None:
        if values is self._checked.get(name):
            return
        key = Oracle.key(self.by_name[name], values)
        assert key in self.oracle.valid[name], f"{name}: {dict(values)} never came in a valid frame"
        self._checked[name] = values


@pytest.mark.parametrize("node", ["ECU", "PLANT"])
def test_bulk_fuzz_of_the_receive_path(node):
    h = Harness(node)
    for frame in FrameSource(node, seed=11 if node == "ECU" else 12).frames(BULK_FRAMES):
        h.feed(frame)
    assert h.frames == BULK_FRAMES
    # not vacuous: the real frames got through on the quiet blocks, the bad ones were refused for every reason
    received = sum(c.received for c in h.sup.counts.values())
    assert received > 0.2 * BULK_FRAMES and h.changes >= received
    rejected = {r for c in h.sup.counts.values() for r, n in c.rejected.items() if n}
    assert {"crc", "length", "counter_repeat", "counter_jump", "range", "e2e_invalid"} <= rejected
    assert h.sup.unknown and h.sup.other  # odd ids and the node's own ids counted, never used
    assert any(kind == "E2E_INVALID" for _, kind, _ in h.sup.events)
    assert h.app.computed if node == "ECU" else h.app.steps == BULK_FRAMES // FRAMES_PER_CYCLE


@pytest.mark.parametrize("node", ["ECU", "PLANT"])
@settings(max_examples=100, deadline=None, derandomize=True)
@given(data=st.data())
def test_short_sequences_of_every_kind(node, data):
    """Hypothesis picks the structure (which kind of frame on which message, in which order) and the random
    bytes of each (shrinking a failure to the shortest sequence that shows it)."""
    h = Harness(node)
    source = FrameSource(node, seed=0)
    step = st.tuples(
        st.sampled_from(KINDS),
        st.integers(0, len(source.rx) - 1),
        st.binary(min_size=9, max_size=9),
        st.integers(2**20, 2**40),
    )
    for kind, i, noise, r in data.draw(st.lists(step, min_size=1, max_size=60)):
        h.feed(source.make(kind, source.rx[i], noise, r))
    h.cycle(h.k * DT)


_NO_BUS: Any = object()  #: the poll reads the socket stand-in below, never the bus


class _Datagrams:
    """A socket stand-in handing out the given datagrams, then nothing (as a non-blocking read)."""

    def __init__(self, packets: list[bytes]) -> None:
        self.packets = packets

    def recv(self, size: int, flags: int = 0) -> bytes:
        if not self.packets:
            raise BlockingIOError
        return self.packets.pop(0)[:size]


_FIELD = st.one_of(
    st.none(), st.booleans(), st.integers(-(2**40), 2**40), st.floats(), st.binary(max_size=70), st.text(max_size=4)
)
_PACKET = st.one_of(
    st.binary(max_size=200),
    st.dictionaries(
        st.sampled_from(
            [
                "arbitration_id",
                "data",
                "dlc",
                "is_extended_id",
                "is_remote_frame",
                "is_error_frame",
                "is_fd",
                "timestamp",
                "channel",
                "bogus",
            ]
        ),
        _FIELD,
    ).map(lambda d: msgpack.packb(d, use_bin_type=True)),
    st.builds(
        lambda fid, data, ext: msgpack.packb(
            {"arbitration_id": fid, "data": data, "is_extended_id": ext, "dlc": len(data)}, use_bin_type=True
        ),
        st.sampled_from(sorted({m.frame_id for m in DB.messages})),
        st.binary(max_size=9),
        st.booleans(),
    ),
)


@pytest.mark.parametrize("node", ["ECU", "PLANT"])
@settings(max_examples=100, deadline=None, derandomize=True)
@given(packets=st.lists(_PACKET, max_size=8))
def test_undecodable_udp_packets_never_raise(node, packets):
    """Whatever arrives on the udp group:port (python-can's msgpack format or not): the endpoint's poll and
    the receive path behind it never raise, and nothing malformed is used."""
    h = Harness(node)
    ep = Endpoint(_NO_BUS, h.codec)
    ep._udp_socket = socket = _Datagrams(list(packets))
    while (msg := ep._poll()) is not None or socket.packets:
        if msg is not None:
            h.feed(msg)
    h.cycle(h.k * DT)
