"""Mutation testing of the receive-side safety code (issue 11): E2E state machine, receive supervision,
SecOC freshness/MAC, and the endpoint's echo / foreign-frame detection. Prints the share of mutants killed
per module (target >= 90 %).

    pip install -e '.[mutation]'      # mutmut 2.x
    nice -n 10 python tools/mutation.py [--module e2e] [--survivors]

Each module is mutated by mutmut in a throw-away copy of this work tree (the tracked and untracked
files; mutmut edits the file in place), against only the fast unit tests of that module. mutmut's runner
is a small client of a fork server started here: the server imports the third-party libraries once
(python-can, cantools, numpy, cryptography, pytest, ...) and forks a child per mutant that imports the
project afresh and runs pytest in-process, so a mutant costs its tests' time, not an interpreter start and
half a second of imports. Not part of CI (docs/bus-contract.md, "Mutation testing", holds the figures
and which survivors are equivalent mutants).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import json
import os
import select
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTEST_ARGS = ("-x", "-q", "-p", "no:xdist", "-p", "no:cacheprovider", "-o", "addopts=")
#: imported once by the fork server (never the project's packages: those are what is mutated)
PRELOAD = (
    "can",
    "cantools",
    "numpy",
    "numba",
    "msgpack",
    "e2e.p11",
    "cryptography.hazmat.primitives.cmac",
    "pytest",
    "hypothesis",
    "_pytest.python",
    "matplotlib",
)
STALL_S = 150.0  #: no mutant finished for this long: mutmut is stuck, restart it [s]
TIME_BASE_S = 20.0  #: mutmut's timeout: 2 x the unmutated run's time plus this [s]
CHILD_LIMIT_S = 120  #: a mutant whose tests take longer is a hang: its child is killed (counted as killed)
E2E_TESTS = ("tests/bus/test_bus_e2e.py", "tests/bus/test_bus_supervision.py", "tests/bus/test_secoc.py")
CROSS_TALK_UNIT = (
    "tests/nodes/test_cross_talk.py::test_two_interleaved_contract_id_streams_are_cross_talk",
    "tests/nodes/test_cross_talk.py::test_one_peer_losing_frames_or_restarting_is_no_cross_talk",
    "tests/nodes/test_cross_talk.py::test_a_second_node_of_a_kind_is_told_from_junk_on_its_contract_id",
)
ECHO_TESTS = (
    "tests/nodes/test_e2e_intrusion.py::test_own_echoes_are_told_from_foreign_frames_on_own_ids",
    "tests/nodes/test_cross_talk.py::test_a_second_node_of_a_kind_is_told_from_junk_on_its_contract_id",
    "tests/bus/test_bus_open.py",
    "tests/bus/test_udp_wire.py",
    "tests/bus/test_echo.py",
)

#: pre_mutation hook mutmut imports from the working directory: skip mutants outside MUTATION_LINES
_HOOK = """import json, os
_RANGES = json.loads(os.environ.get("MUTATION_LINES", "[]"))
def pre_mutation(context):
    line = context.current_line_index + 1
    if _RANGES and not any(a <= line <= b for a, b in _RANGES):
        context.skip = True
"""


@dataclass(frozen=True)
class Target:
    """One module to mutate, the tests that judge it, and (optionally) the only functions mutated."""

    key: str
    path: str
    tests: tuple[str, ...]
    functions: tuple[str, ...] = ()


TARGETS = (
    Target("e2e", "hilbus/bus/e2e.py", E2E_TESTS + ("tests/bus/test_e2e_states.py",)),
    Target("supervision", "hilbus/bus/supervision.py", E2E_TESTS + CROSS_TALK_UNIT + ("tests/bus/test_e2e_states.py",)),
    Target("secoc", "hilbus/bus/secoc.py", ("tests/bus/test_secoc.py", "tests/bus/test_secoc_freshness.py")),
    Target("echo", "hilbus/runtime/endpoint.py", ECHO_TESTS, ("_echo", "_check_contract_frame", "_accept")),
    Target("sent-memory", "hilbus/runtime/udp_wire.py", ECHO_TESTS, ("add",)),
)


def line_ranges(source: str, functions: tuple[str, ...]) -> list[tuple[int, int]]:
    """1-based line ranges of the named functions' bodies (all of them where a name repeats)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef) and node.name in functions:
            out.append((node.body[0].lineno, node.end_lineno or node.lineno))
    return out


def copy_tree(dest: Path) -> None:
    """The work tree's tracked and untracked (not ignored) files, as they are on disk, into ``dest``."""
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT, check=True, capture_output=True
    ).stdout
    for rel in filter(None, listed.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    (dest / "mutmut_config.py").write_text(_HOOK)


def statuses(cache: Path) -> dict[str, int]:
    """Mutant count per mutmut status in one ``.mutmut-cache``."""
    with sqlite3.connect(cache) as db:
        return dict(db.execute("SELECT status, COUNT(*) FROM Mutant GROUP BY status").fetchall())


def serve(path: str) -> None:
    """The fork server: preload, then per request fork a child that runs pytest on the request's arguments
    in the current directory with the project imported afresh, and answer its exit code."""
    for name in PRELOAD:
        with contextlib.suppress(ImportError):
            __import__(name)
    import pytest

    sys.dont_write_bytecode = True  # mutmut rewrites a file in place within the same second
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(path)
    server.listen(1)
    while True:
        conn, _ = server.accept()
        args = json.loads(conn.recv(65536).decode())
        pid = os.fork()
        if pid == 0:
            signal.alarm(CHILD_LIMIT_S)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1), os.dup2(devnull, 2)
            code = int(pytest.main(args))
            conn.sendall(str(code).encode())
            os._exit(0)
        _reap(pid, conn)


def _reap(pid: int, conn: socket.socket) -> None:
    """Wait for the child; kill it if mutmut gave up on the client first (a timeout), so that a hanging
    mutant never delays the next one into a timeout of its own."""
    while os.waitpid(pid, os.WNOHANG) == (0, 0):
        readable, _, _ = select.select([conn], [], [], 0.05)
        if readable and not conn.recv(16, socket.MSG_PEEK):  # the client closed: mutmut killed it
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            break
    conn.close()


def client(path: str, args: list[str]) -> int:
    """mutmut's runner: ask the fork server to run pytest with ``args``; 0 if the tests passed, else 1. mutmut 2
    counts only exit code 1 as killed: a mutant that breaks the import (pytest's 2, collection error) or the
    conftest (4) failed the tests all the same, and so did a child that died."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.connect(path)
        conn.sendall(json.dumps(args).encode())
        reply = conn.recv(16)
    return 0 if reply == b"0" else 1


def run_target(target: Target, work: Path, survivors: bool) -> dict[str, int]:
    """mutmut on one module in ``work``; its status counts (survivors' diffs printed if asked)."""
    env = dict(os.environ, PYTHONPATH=f"{work}:{work / 'tools'}", PYTHONDONTWRITEBYTECODE="1")
    ranges = line_ranges((work / target.path).read_text(), target.functions) if target.functions else []
    env["MUTATION_LINES"] = json.dumps(ranges)
    tests = [t for t in target.tests if (work / t.split("::")[0]).exists()]
    sock = str(work / f".server-{target.key}")
    server = subprocess.Popen([sys.executable, __file__, "--serve", sock], cwd=work, env=env)
    while not os.path.exists(sock):
        if server.poll() is not None:
            sys.exit(f"mutation: the fork server for {target.path} did not start")
        time.sleep(0.05)
    runner = " ".join([sys.executable, str(work / "tools" / "mutation.py"), "--client", sock, *PYTEST_ARGS, *tests])
    try:
        counts = _mutmut(target, work, env, runner, survivors)
    finally:
        server.kill()
        server.wait()
    return counts


def _mutmut(target: Target, work: Path, env: dict[str, str], runner: str, survivors: bool) -> dict[str, int]:
    cmd = ["mutmut", "run", "--paths-to-mutate", target.path, "--runner", runner, "--no-progress"]
    cmd += ["--test-time-base", str(TIME_BASE_S)]  # a shared, loaded host: slow is not yet a hang
    while _run_watched(cmd, work, env, target.path):
        print(f"  mutmut stalled on {target.path}: restarted, resuming from its cache", flush=True)
    if not (work / ".mutmut-cache").exists():
        sys.exit(f"mutation: mutmut failed on {target.path} (run it by hand in a copy to see why)")
    counts = statuses(work / ".mutmut-cache")
    if survivors:
        listed = subprocess.run(["mutmut", "result-ids", "survived"], cwd=work, env=env, capture_output=True, text=True)
        for pk in listed.stdout.split():
            shown = subprocess.run(["mutmut", "show", pk], cwd=work, env=env, capture_output=True, text=True)
            diff = [ln for ln in shown.stdout.splitlines() if ln[:1] in "+-" and ln[:3] not in ("---", "+++")]
            print(f"  survived {target.key}#{pk}: " + " | ".join(diff))
    (work / ".mutmut-cache").rename(work / f".mutmut-cache-{target.key}")
    return counts


def _tested(cache: Path) -> int:
    try:
        return sum(n for status, n in statuses(cache).items() if status != "untested")
    except sqlite3.Error:
        return -1


def _run_watched(cmd: list[str], work: Path, env: dict[str, str], path: str) -> bool:
    """Run mutmut; True if it made no progress for STALL_S and was killed (mutmut 2's queue feeder can
    deadlock once its checker process is gone). The mutated file is restored from mutmut's backup, and a
    new run resumes from the cache (statuses already found are kept)."""
    proc = subprocess.Popen(
        cmd, cwd=work, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    last, since = -2, time.monotonic()
    while proc.poll() is None:
        time.sleep(2.0)
        done = _tested(work / ".mutmut-cache")
        if done != last:
            last, since = done, time.monotonic()
        elif time.monotonic() - since > STALL_S:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            backup = work / (path + ".bak")
            if backup.exists():
                backup.replace(work / path)
            return True
    return False


def table_row(target: Target, counts: dict[str, int]) -> str:
    killed = counts.get("ok_killed", 0) + counts.get("ok_suspicious", 0)
    timeout = counts.get("bad_timeout", 0)  # a mutant that hangs the tests is detected: counted as killed
    survived = counts.get("bad_survived", 0) + counts.get("untested", 0)
    judged = killed + timeout + survived
    share = 100.0 * (killed + timeout) / judged if judged else float("nan")
    scope = target.path + (f" ({', '.join(target.functions)})" if target.functions else "")
    return f"{scope:62} {judged:7} {killed:6} {timeout:7} {survived:8} {share:6.1f} %"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--module", action="append", choices=[t.key for t in TARGETS], help="only these (repeatable)")
    parser.add_argument("--survivors", action="store_true", help="print each surviving mutant's diff")
    parser.add_argument("--keep", action="store_true", help="keep the mutated copy (its path is printed)")
    parser.add_argument("--serve", metavar="SOCKET", help=argparse.SUPPRESS)
    parser.add_argument("--client", metavar="SOCKET", help=argparse.SUPPRESS)
    args, rest = parser.parse_known_args(argv)
    if args.serve:
        serve(args.serve)
    if args.client:
        return client(args.client, rest)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    if shutil.which("mutmut") is None:
        print("mutation: mutmut not found; pip install -e '.[mutation]'", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="amt-mutation-"))
    copy_tree(work)
    rows = []
    try:
        for target in TARGETS:
            if args.module and target.key not in args.module:
                continue
            rows.append(table_row(target, run_target(target, work, args.survivors)))
            print(rows[-1], flush=True)
    finally:
        if args.keep:
            print(f"mutated copy kept in {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    print(f"\n{'module (functions mutated)':62} {'mutants':>7} {'killed':>6} {'timeout':>7} {'survived':>8}  share")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
