"""The realtime loop every node runs: its own fixed cycle on the monotonic clock, latest valid values.

Per cycle: wait for the deadline (``CycleClock``), drain and check what arrived, let the node compute
(``NodeApp.cycle``), send each output at its DBC cycle time. The peer's frames are used as they come
(one cycle of transport delay, the usual HIL contract); how old they are is the node's business through
the receive supervision (``RxSupervisor.age``). After an overrun the missed deadlines are skipped and the
node is told how many cycles passed (the plant catches up its physics, the ECU computes once).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from hilbus.bus.supervision import RxSupervisor
from hilbus.exit_codes import EXIT_PEER, EXIT_USAGE
from hilbus.runtime.app import NodeApp, RunResult, after_send
from hilbus.runtime.clock import CycleClock
from hilbus.runtime.endpoint import Endpoint
from hilbus.runtime.peer import PeerWatch
from hilbus.runtime.receive import Receiver
from hilbus.runtime.schedule import BASE_PERIOD_S, Schedule


@dataclass(frozen=True)
class RealtimeOptions:
    """How a realtime run is timed and when it ends."""

    period_s: float = BASE_PERIOD_S
    spin_s: float = 0.0  #: busy-wait this long before each deadline (only with a core of its own)
    timeout_s: float | None = None  #: end when the peer sent no valid frame for this long
    duration_s: float | None = None  #: end after this many seconds of wall time
    bus_spec: str = ""


def run_realtime(
    app: NodeApp,
    endpoint: Endpoint,
    receiver: Receiver,
    options: RealtimeOptions,
    stop: threading.Event | None = None,
    out: Callable[[str], None] = print,
    peer: str = "peer",
) -> RunResult:
    """Run ``app`` on its own cycle until it is done, stopped, ``duration_s`` passed or the peer is silent."""
    stop = stop or threading.Event()
    endpoint.sim_clock = None
    if endpoint.codec.challenges is not None:  # SecOC: unpredictable challenges (lockstep's repeat run to run)
        endpoint.codec.challenges.randomize()
    sup: RxSupervisor = receiver.supervisor
    schedule = Schedule.from_specs(endpoint.codec.tx, options.period_s)
    peer_messages = tuple(endpoint.codec.rx)
    watch = PeerWatch(app.name, peer, options.bus_spec, app.peer_hint("realtime"), options.timeout_s, out)
    clock = CycleClock(options.period_s, spin_s=options.spin_s)
    clock.start()
    sup.start = 0.0
    sup.foreign = endpoint.counts.foreign  # frames on own ids it did not send: reported with the E2E faults
    sup.twins = endpoint.counts.twins
    started = False
    k0 = k_done = 0
    prev = -1
    code, reason = 0, f"{app.name}: stopped"
    while not stop.is_set():
        clock.wait()
        now = clock.now_s()
        receiver.take(clock.k, now, endpoint.drain())
        sup.update(now)
        if sup.refusal is not None:  # another DBC or cross-talk: refuse, tell it ours
            endpoint.send_contract_id()
            code, reason = EXIT_USAGE, f"{app.name}: {sup.refusal}"
            break
        if options.duration_s is not None and now >= options.duration_s:
            reason = f"{app.name}: {options.duration_s:g} s done"
            break
        last = sup.last_valid(peer_messages)
        if watch.expired(now - (last if last is not None else 0.0)):
            if started:
                reason = watch.went_silent(f"at cycle {clock.k - k0}")
            else:
                code, reason = EXIT_PEER, watch.never_came()
            break
        if not started:
            if not sup.all_received(app.start_messages):
                missing = ", ".join(n for n in app.start_messages if sup.last_rx[n] is None)
                watch.report(now, f"nothing valid from {missing}", sup)
                endpoint.send_due(app.idle(now, sup), schedule.due_since(prev, clock.k))
                prev = clock.k
                continue
            started, k0, prev = True, clock.k, -1
        k = clock.k - k0
        outputs = app.cycle(k, now, sup, k - k_done if k else 0)
        k_done = k
        endpoint.send_due(outputs, schedule.due_since(prev, k))
        after_send(app)
        prev = k
        if app.done:
            reason = f"{app.name}: done"
            break
    return RunResult(
        code, reason, "realtime", k_done + (1 if started else 0), time.monotonic() - clock.t0_s, clock.stats()
    )
