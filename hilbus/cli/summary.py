"""Exit summaries both nodes print: frames sent/received/rejected per message, and cycle lateness."""

from __future__ import annotations

from collections.abc import Mapping

from hilbus.bus.supervision import RxSupervisor


def traffic_table(supervisor: RxSupervisor, sent: Mapping[str, int] | None = None) -> str:
    """Plain-text table: one row per TX message (sent) and per RX message (received, lost, times
    INVALID, timeouts, rejected by reason), then frames of other DBC messages and unknown ids."""
    sent = sent or {}
    codec = supervisor.codec
    short = {
        "length": "len",
        "crc": "crc",
        "counter_repeat": "rep",
        "counter_jump": "jmp",
        "range": "rng",
        "e2e_invalid": "inv",
        "mac": "mac",
        "replay": "rpl",
    }
    head = (
        f"{'message':<22} {'id':>5} {'dir':>3} {'sent':>8} {'recv':>8} {'lost':>6} {'e2e':>5} {'tmo':>4} "
        + " ".join(f"{s:>5}" for s in short.values())
    )
    lines = [f"bus traffic of node {codec.node}", head, "-" * len(head)]
    for name, spec in codec.tx.items():
        lines.append(
            f"{name:<22} {spec.frame_id:>#5x} {'tx':>3} {sent.get(name, 0):>8} {'':>8} {'':>6} {'':>5} {'':>4}".rstrip()
        )
    for name, spec in codec.rx.items():
        c = supervisor.counts[name]
        lines.append(
            f"{name:<22} {spec.frame_id:>#5x} {'rx':>3} {'':>8} {c.received:>8} {c.lost:>6} {c.invalid:>5} "
            f"{c.timeouts:>4} " + " ".join(f"{c.rejected[r]:>5}" for r in short)
        )
    for name, reasons in sorted(supervisor.other.items()):
        lines.append(
            f"{name:<22} {codec.specs[name].frame_id:>#5x} {'--':>3} "
            + ", ".join(f"{r}={n}" for r, n in sorted(reasons.items()))
        )
    if supervisor.unknown:
        ids = ", ".join(f"{fid:#x}×{n}" for fid, n in sorted(supervisor.unknown.items()))
        lines.append(f"unknown ids: {ids}")
    lines.append(
        f"total rejected: {supervisor.total_rejected()} (len = wrong DLC, crc = E2E check failed, "
        f"rep = repeated counter, jmp = counter jump, rng = value outside the DBC range, inv = passed but "
        f"not used while the message was E2E INVALID, mac = SecOC MAC failed, rpl = SecOC replay; "
        f"lost = counter gaps of used frames, e2e = times INVALID)"
    )
    return "\n".join(lines)


def lateness_line(stats: Mapping[str, float]) -> str:
    """One line from ``CycleClock.stats()``: lateness p50/p99/max in µs, overruns, cycles."""
    return (
        f"cycle {stats['period_s'] * 1e3:g} ms: {stats['cycles']} cycles, lateness p50 "
        f"{stats['lateness_p50_s'] * 1e6:.0f} µs, p99 {stats['lateness_p99_s'] * 1e6:.0f} µs, max "
        f"{stats['lateness_max_s'] * 1e6:.0f} µs, overruns {stats['overruns']}, skipped {stats['skipped']}"
    )
