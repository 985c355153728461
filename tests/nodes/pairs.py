"""Run an ECU node and a plant node in one process through the node runtime: the ECU in a thread, the
plant in the caller, each with its own bus handle (python-can ``virtual`` or udp)."""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from ecu.node import EcuApp
from hilbus.bus.codec import DEFAULT_DBC, Codec
from hilbus.bus.supervision import RxSupervisor
from hilbus.runtime.app import RunResult
from hilbus.runtime.endpoint import Endpoint
from hilbus.runtime.lockstep import LockstepOptions, run_follower, run_master
from hilbus.runtime.realtime import RealtimeOptions, run_realtime
from hilbus.runtime.receive import Receiver
from hilbus.runtime.transport_model import TransportModel, TransportSpec
from plant_emulator.node import PlantApp, TruthRecorder

COMMAND_LOSS_S = 0.05  #: the shipped plant.toml value, for stand-in plants that carry no parameters


@dataclass
class Node:
    """A node as the tests drive it: its step hook and its side of the bus."""

    app: Any
    endpoint: Endpoint
    supervisor: RxSupervisor
    receiver: Receiver

    @property
    def recorder(self) -> TruthRecorder:
        return self.app.recorder


def _node(app: Any, bus: can.BusABC, codec: Codec, log: Any, spec: TransportSpec | None) -> Node:
    sup = RxSupervisor(codec, start=0.0)
    model = TransportModel.from_codec(spec, codec) if spec is not None else None
    return Node(app, Endpoint(bus, codec, log), sup, Receiver(codec, sup, model))


def plant_node(
    bus: can.BusABC,
    plant: Any,
    n_steps: int,
    *,
    csv_path: Path | None = None,
    log: Any = None,
    spec: TransportSpec | None = None,
    realtime: bool = False,
    dbc: Path = DEFAULT_DBC,
    mf4: Path | None = None,
) -> Node:
    """The plant node (truth rows to ``csv_path``, with ``mf4`` its MF4 copy when the recorder closes)."""
    params = getattr(plant, "params", None)
    loss = params.watchdog.command_loss_s if params is not None else COMMAND_LOSS_S
    rec = TruthRecorder(csv_path, realtime=realtime, mf4=mf4)
    app = PlantApp(plant, rec, n_steps, command_loss_s=loss, realtime=realtime)
    return _node(app, bus, Codec("PLANT", dbc), log, spec)


def ecu_node(
    bus: can.BusABC, ecu: Any, *, spec: TransportSpec | None = None, log: Any = None, dbc: Path = DEFAULT_DBC
) -> Node:
    return _node(EcuApp(ecu), bus, Codec("ECU", dbc), log, spec)


def _quiet(line: str) -> None:
    pass


def run_lockstep_pair(
    plant: Any,
    ecu: Any,
    plant_bus: Any,
    ecu_bus: Any,
    n_steps: int,
    *,
    csv_path: Path | None = None,
    log: Any = None,
    timeout_s: float = 20.0,
    retransmit_s: float = 0.05,
    spec: TransportSpec | None = None,
    ecu_dbc: Path = DEFAULT_DBC,
) -> tuple[RunResult, RunResult, Node, Node]:
    """Lockstep run of ``n_steps``; returns (plant result, ecu result, plant node, ecu node)."""
    pn = plant_node(plant_bus, plant, n_steps, csv_path=csv_path, log=log, spec=spec)
    en = ecu_node(ecu_bus, ecu, spec=spec, dbc=ecu_dbc)
    options = LockstepOptions(retransmit_s=retransmit_s, timeout_s=timeout_s)
    stop = threading.Event()
    box: dict[str, RunResult] = {}
    th = threading.Thread(
        target=lambda: box.setdefault("r", run_follower(en.app, en.endpoint, en.receiver, options, stop, out=_quiet))
    )
    th.start()
    try:
        pr = run_master(pn.app, pn.endpoint, pn.receiver, options, out=_quiet)
    finally:
        stop.set()
        th.join(timeout=10)
        pn.recorder.close()
    return pr, box["r"], pn, en


def run_realtime_pair(
    plant: Any,
    ecu: Any,
    plant_bus: Any,
    ecu_bus: Any,
    n_steps: int,
    *,
    ecu_duration_s: float | None = None,
    timeout_s: float = 10.0,
    ecu_dbc: Path = DEFAULT_DBC,
    spec: TransportSpec | None = None,
) -> tuple[RunResult, RunResult, Node, Node]:
    """Realtime run: the plant for ``n_steps`` cycles, the ECU until the plant is done (or for
    ``ecu_duration_s`` of wall time, to let it die early); ``spec``: both nodes' transport model."""
    pn = plant_node(plant_bus, plant, n_steps, realtime=True, spec=spec)
    en = ecu_node(ecu_bus, ecu, dbc=ecu_dbc, spec=spec)
    stop = threading.Event()
    box: dict[str, RunResult] = {}
    eo = RealtimeOptions(duration_s=ecu_duration_s, timeout_s=timeout_s)
    th = threading.Thread(
        target=lambda: box.setdefault("r", run_realtime(en.app, en.endpoint, en.receiver, eo, stop, out=_quiet))
    )
    th.start()
    try:
        pr = run_realtime(pn.app, pn.endpoint, pn.receiver, RealtimeOptions(timeout_s=timeout_s), out=_quiet)
        if ecu_duration_s is not None:
            th.join(timeout=ecu_duration_s + 10)  # the ECU runs out its own time
    finally:
        stop.set()
        th.join(timeout=10)
        pn.recorder.close()
    return pr, box["r"], pn, en


@contextmanager
def in_background(loop: Callable[[threading.Event], None]) -> Iterator[None]:
    """Run ``loop(stop)`` in a thread for the body of the ``with`` (an intruder, a junk sender): ``stop`` is set
    and the thread joined on the way out, whatever the body raised."""
    stop = threading.Event()
    th = threading.Thread(target=loop, args=(stop,))
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()


def cli_beside(channel: str, peer: Node, master: bool, cli: Callable[[list[str]], int], argv: list[str]):
    """``cli(argv)`` in this thread (stdout and stderr captured) while the stand-in ``peer`` runs the other
    lockstep role in a thread on ``channel``: (exit, stdout, stderr)."""
    stop = threading.Event()
    role = run_master if master else run_follower
    options = LockstepOptions(timeout_s=20.0)
    th = threading.Thread(target=role, args=(peer.app, peer.endpoint, peer.receiver, options, stop, _quiet))
    th.start()
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = cli(argv)
    finally:
        stop.set()
        th.join(timeout=30)
    return code, out.getvalue(), err.getvalue()
