"""The realtime host settings: what is refused before anything opens, what a refusing host says, and what
is applied where the host allows it."""

from __future__ import annotations

import gc
import os

import pytest

from hilbus.runtime import host
from hilbus.runtime.host import HostOptions, HostSetupError, parse_cyclictest


def test_spinning_at_sched_fifo_is_refused():
    with pytest.raises(HostSetupError, match="--spin-us with --rt-priority"):
        host.check(HostOptions(rt_priority=10, spin_s=1e-4))


def test_out_of_range_priority_and_unavailable_cpu():
    with pytest.raises(HostSetupError, match=r"1\.\.99"):
        host.check(HostOptions(rt_priority=100))
    with pytest.raises(HostSetupError, match="--cpu 4096"):
        host.check(HostOptions(cpu=4096))


def test_a_host_that_refuses_sched_fifo_gets_the_fix_in_one_line(monkeypatch):
    def refuse(*args):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    with pytest.raises(HostSetupError) as exc:
        host.apply(HostOptions(rt_priority=50, freeze_gc=False, timer_slack_ns=None))
    text = str(exc.value)
    assert "\n" not in text and "CAP_SYS_NICE" in text and "rtprio" in text and "leave --rt-priority out" in text


def test_pinning_timer_slack_and_gc_freeze_are_applied_and_reported():
    before = os.sched_getaffinity(0)
    cpu = min(before)
    try:
        lines = host.apply(HostOptions(cpu=cpu))
        assert os.sched_getaffinity(0) == {cpu}
        assert f"pinned to CPU {cpu}" in lines and any(ln.startswith("gc frozen") for ln in lines)
        assert any(ln.startswith("timer slack") for ln in lines)
        assert gc.get_freeze_count() > 0
        assert host.scheduling_line().startswith("scheduling: SCHED_OTHER")
    finally:
        os.sched_setaffinity(0, before)
        gc.unfreeze()


def test_cyclictest_output_is_read():
    out = "\n".join(
        [
            "# Histogram",
            *(f"{us:06d} {n:06d}" for us, n in [(10, 50), (20, 40), (90, 9), (300, 1)]),
            "# Total: 000000100",
            "# Min Latencies: 00008",
            "# Avg Latencies: 00021",
            "# Max Latencies: 00312",
            "# Histogram Overflows: 00000",
        ]
    )
    assert parse_cyclictest(out) == {"avg": 21, "max": 312, "p50": 10, "p99": 90}
    assert parse_cyclictest("garbage") is None
