"""Running one node from its command line: host settings, transport model, the runtime, the summary.

Both ``ecu run`` and ``plant-emulator run`` build their node (:class:`hilbus.runtime.app.NodeApp`) and
hand it here with the parsed options; what differs between them is only the node and its role in
lockstep (the plant is the master).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import can

from hilbus.bus.codec import Codec
from hilbus.bus.log import WriteGuard
from hilbus.bus.supervision import RxSupervisor
from hilbus.cli.common import UserError, stop_on_signals
from hilbus.cli.summary import lateness_line, traffic_table
from hilbus.contract.messages import BASE_PERIOD_S
from hilbus.runtime import host
from hilbus.runtime.app import NodeApp, RunResult
from hilbus.runtime.endpoint import Endpoint, FrameLog
from hilbus.runtime.lockstep import (
    LOCKSTEP_EPOCH_S,
    LOCKSTEP_EPOCH_UTC,
    SPIN_S,
    LockstepOptions,
    run_follower,
    run_master,
)
from hilbus.runtime.realtime import RealtimeOptions, run_realtime
from hilbus.runtime.receive import Receiver
from hilbus.runtime.transport_model import TransportModel, TransportSpec, TransportSpecError, load_transport_spec


@dataclass
class NodeRun:
    """A finished node run and what its summary is made of."""

    result: RunResult
    supervisor: RxSupervisor
    endpoint: Endpoint
    model: TransportModel | None
    host_lines: list[str]


def log_time_base(mode: str) -> dict[str, object]:
    """The run info's note of what the log's timestamps mean (the report and the log tools read it)."""
    if mode == "lockstep":
        return {
            "kind": "simulated",
            "epoch_s": LOCKSTEP_EPOCH_S,
            "epoch_utc": LOCKSTEP_EPOCH_UTC,
            "step_s": BASE_PERIOD_S,
            "rule": "frame timestamp = epoch_s + k * step_s at step k (t_s of truth.csv = timestamp - epoch_s)",
        }
    return {"kind": "wall", "rule": "frame timestamp = Unix wall time (truth.csv bus_time_s on the same base)"}


def host_options(args: argparse.Namespace) -> host.HostOptions:
    """The realtime host settings of the command line, checked (one-line UserError when impossible)."""
    opts = host.HostOptions(
        rt_priority=args.rt_priority, cpu=args.cpu, mlock=args.mlock, spin_s=max(0.0, args.spin_us) * 1e-6
    )
    try:
        host.check(opts)
    except host.HostSetupError as exc:
        raise UserError(str(exc)) from None
    return opts


def transport_spec(path: str | None, fallback: TransportSpec | None = None) -> TransportSpec | None:
    """``--transport FILE`` if given, else ``fallback`` (e.g. the scenario's own [transport] table)."""
    if path is None:
        return fallback
    try:
        return load_transport_spec(path)
    except TransportSpecError as exc:
        raise UserError(str(exc)) from None


def run_node(
    app: NodeApp,
    args: argparse.Namespace,
    codec: Codec,
    bus: can.BusABC,
    log: FrameLog | None,
    *,
    master: bool,
    peer: str,
    spec: TransportSpec | None = None,
    duration_s: float | None = None,
    out: Callable[[str], None] = print,
    writers: Sequence[object] = (),
) -> NodeRun:
    """Run ``app`` on ``bus`` in ``args.mode`` until done, stopped (SIGINT/SIGTERM, or a refused write of the log
    or of one of ``writers``: a ``WriteGuard``'s error) or the peer is silent."""
    opts = host_options(args)
    try:
        model = TransportModel.from_codec(spec, codec) if spec is not None else None
    except TransportSpecError as exc:
        raise UserError(str(exc)) from None
    endpoint = Endpoint(bus, codec, log)
    supervisor = RxSupervisor(codec, start=0.0)
    receiver = Receiver(codec, supervisor, model)
    try:
        host_lines = host.apply(opts)
    except host.HostSetupError as exc:
        raise UserError(str(exc)) from None
    with stop_on_signals() as stop:
        for writer in (log, *writers):  # a refused write (disk full) stops the run as a signal would
            if isinstance(writer, WriteGuard):
                writer.stop_on_error = stop
        if args.mode == "lockstep":
            lo = LockstepOptions(timeout_s=args.timeout, bus_spec=args.bus, spin_s=SPIN_S)
            runner = run_master if master else run_follower
            result = runner(app, endpoint, receiver, lo, stop, out=out, peer=peer)
        else:
            ro = RealtimeOptions(spin_s=opts.spin_s, timeout_s=args.timeout, duration_s=duration_s, bus_spec=args.bus)
            result = run_realtime(app, endpoint, receiver, ro, stop, out=out, peer=peer)
    return NodeRun(result, supervisor, endpoint, model, host_lines)


def summary_lines(run: NodeRun, name: str) -> list[str]:
    """What a node prints when it ends: mode, steps and speed or lateness, traffic, resends, faults."""
    r = run.result
    lines = []
    sim = r.steps * BASE_PERIOD_S
    if r.mode == "lockstep":
        speed = f" ({sim / r.wall_s:.1f}x real time)" if r.wall_s > 0 else ""
        proto = ", ".join(f"{k} {v}" for k, v in sorted(r.protocol.items()) if k not in ("answered", "steps"))
        lines.append(
            f"{name} lockstep: {r.steps} steps, {sim:.3f} s simulated in {r.wall_s:.2f} s wall{speed}"
            + (f"; {proto}" if proto else "")
        )
    else:
        lines.append(f"{name} realtime: {r.steps} cycles in {r.wall_s:.2f} s wall")
        if r.clock is not None:
            lines.append(lateness_line(r.clock))
    if run.host_lines:
        lines.append("host: " + ", ".join(run.host_lines) + "; " + host.scheduling_line())
    lines.append(traffic_table(run.supervisor, run.endpoint.counts.sent))
    lines += run.endpoint.tx_lines()
    lines += run.supervisor.e2e_lines()
    if run.model is not None:
        lines.append(run.model.summary())
    return lines
