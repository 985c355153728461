"""What a realtime node asks of its host: scheduling policy, CPU, memory locking, timer slack, the GC,
and cyclictest (rt-tests) beside the run for the host's own figure.

Measured on an ordinary 2-core VM (docs/bus-usage.md): two 1 ms Python loops see 5-7 ms stalls about
every 3 s whatever the policy; SCHED_FIFO without spinning removes the 27 ms ones a CPU-bound neighbour
causes; spinning at SCHED_FIFO makes it worse (76-110 ms: the RT throttling takes its time back), so
``--spin-us`` and ``--rt-priority`` are refused together. A lower timer slack (1 ns instead of 50 µs)
makes a SCHED_OTHER sleep wake closer to its deadline; ``gc.freeze()`` after start-up keeps the cyclic
garbage collector from walking the hundreds of thousands of objects the imports left behind.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass

PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2


class HostSetupError(Exception):
    """A realtime setting the host refuses; ``str()`` is one line with the fix."""


@dataclass(frozen=True)
class HostOptions:
    """The realtime host settings of one node process (the command line's --rt-priority, --cpu, ...)."""

    rt_priority: int | None = None  #: SCHED_FIFO priority 1..99, None = leave the policy (SCHED_OTHER)
    cpu: int | None = None  #: pin the process to this CPU
    mlock: bool = False  #: lock current and future memory (no page faults in the loop)
    spin_s: float = 0.0  #: the clock's busy-wait before each deadline (checked against rt_priority)
    timer_slack_ns: int | None = 1  #: prctl(PR_SET_TIMERSLACK); None = leave it
    freeze_gc: bool = True  #: gc.freeze() just before the loop


def _libc() -> ctypes.CDLL | None:
    name = ctypes.util.find_library("c")
    try:
        return ctypes.CDLL(name, use_errno=True) if name else None
    except OSError:
        return None


def check(options: HostOptions) -> None:
    """Refuse combinations that cannot work, before anything is opened."""
    if options.rt_priority is not None and options.spin_s > 0:
        raise HostSetupError(
            "--spin-us with --rt-priority: a busy-wait at SCHED_FIFO starves the kernel's own "
            "threads and the RT throttling then stalls the node for 50-100 ms; use one or the other"
        )
    if options.rt_priority is not None:
        if not hasattr(os, "sched_setscheduler"):
            raise HostSetupError("--rt-priority needs Linux (os.sched_setscheduler); leave it out here")
        lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
        if not lo <= options.rt_priority <= hi:
            raise HostSetupError(f"--rt-priority {options.rt_priority}: SCHED_FIFO priorities are {lo}..{hi}")
    if options.cpu is not None:
        if not hasattr(os, "sched_setaffinity"):
            raise HostSetupError("--cpu needs Linux (os.sched_setaffinity); leave it out here")
        allowed = sorted(os.sched_getaffinity(0))
        if options.cpu not in allowed:
            raise HostSetupError(f"--cpu {options.cpu}: this process may run on CPUs {_ranges(allowed)} only")


def _ranges(cpus: list[int]) -> str:
    return ",".join(str(c) for c in cpus)


def apply(options: HostOptions) -> list[str]:
    """Apply the settings to this process; returns one line per setting applied. Raises
    :class:`HostSetupError` for one the host refuses."""
    check(options)
    done = []
    if options.cpu is not None:
        os.sched_setaffinity(0, {options.cpu})
        done.append(f"pinned to CPU {options.cpu}")
    if options.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.rt_priority))
        except PermissionError:
            raise HostSetupError(
                f"--rt-priority {options.rt_priority}: SCHED_FIFO is not permitted for this user; run as root, grant "
                f"CAP_SYS_NICE (`sudo setcap cap_sys_nice+ep {os.path.realpath(sys.executable)}`) or an rtprio "
                f"limit (/etc/security/limits.conf: `USER - rtprio 99`), or leave --rt-priority out"
            ) from None
        done.append(f"SCHED_FIFO priority {options.rt_priority}")
    libc = _libc()
    if options.mlock:
        if libc is None or libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
            err = ctypes.get_errno() if libc is not None else 0
            raise HostSetupError(
                f"--mlock: mlockall failed ({os.strerror(err) if err else 'no libc'}); raise the memlock limit "
                f"(`ulimit -l unlimited` or /etc/security/limits.conf: `USER - memlock unlimited`), or leave "
                f"--mlock out"
            )
        done.append("memory locked")
    if options.timer_slack_ns is not None and libc is not None and sys.platform.startswith("linux"):
        if libc.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(options.timer_slack_ns), 0, 0, 0) == 0:
            done.append(f"timer slack {options.timer_slack_ns} ns")
    if options.freeze_gc:
        gc.collect()
        gc.freeze()
        done.append(f"gc frozen ({gc.get_freeze_count()} objects)")
    return done


def scheduling_line() -> str:
    """The policy, priority and CPUs this process runs with, in one line."""
    if not hasattr(os, "sched_getscheduler"):
        return "scheduling: unknown on this OS"
    policy = os.sched_getscheduler(0)
    names = {os.SCHED_OTHER: "SCHED_OTHER", os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}
    prio = os.sched_getparam(0).sched_priority
    return (
        f"scheduling: {names.get(policy, policy)}{f' {prio}' if prio else ''}, CPUs "
        f"{_ranges(sorted(os.sched_getaffinity(0)))} of {os.cpu_count()}"
    )


class Cyclictest:
    """cyclictest (rt-tests) in the background for ``seconds``: the host's own 1 ms wake-up latency beside
    a run's. ``result()`` is None when cyclictest is not installed or its output was not understood."""

    def __init__(self, seconds: float, interval_us: int = 1000) -> None:
        exe = shutil.which("cyclictest")
        self.missing = exe is None
        self._proc: subprocess.Popen[str] | None = None
        if exe is not None:
            loops = max(1, round(seconds * 1e6 / interval_us))
            self._proc = subprocess.Popen(
                [exe, "-q", "-t1", "-i", str(interval_us), "-l", str(loops), "-h", "20000"],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )

    def result(self, timeout_s: float = 5.0) -> dict[str, int] | None:
        """Stop it (if still running) and parse p50/p99/avg/max [µs]."""
        if self._proc is None:
            return None
        try:
            out, _ = self._proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self._proc.terminate()
            out, _ = self._proc.communicate()
        return parse_cyclictest(out)

    def line(self) -> str:
        """The host's own figure in one line, or why there is none."""
        stats = self.result()
        if self.missing:
            return "cyclictest: not installed (apt-get install rt-tests); no host reference for this run"
        if stats is None:
            return "cyclictest: output not understood"
        return (
            f"cyclictest alongside (1 ms, SCHED_OTHER): p50 {stats['p50']} µs, p99 {stats['p99']} µs, "
            f"avg {stats['avg']} µs, max {stats['max']} µs"
        )


def parse_cyclictest(out: str) -> dict[str, int] | None:
    """p50/p99 from cyclictest's histogram (-h) and its avg/max summary lines (microseconds)."""
    hist = [tuple(map(int, m.groups())) for m in re.finditer(r"^(\d+)\s+(\d+)\s*$", out, re.MULTILINE)]
    avg = re.search(r"Avg Latencies:\s*(\d+)", out)
    top = re.search(r"Max Latencies:\s*(\d+)", out)
    total = sum(n for _, n in hist)
    if not hist or avg is None or top is None or total == 0:
        return None
    overflow = re.search(r"Histogram Overflows:\s*(\d+)", out)
    total += int(overflow.group(1)) if overflow else 0
    stats = {"avg": int(avg.group(1)), "max": int(top.group(1))}
    for name, q in (("p50", 0.50), ("p99", 0.99)):
        seen, stats[name] = 0, stats["max"]
        for us, n in hist:
            seen += n
            if seen >= q * total:
                stats[name] = us
                break
    return stats
