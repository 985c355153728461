"""Mutation testing of the receive-side safety code (issue 11): E2E state machine, receive supervision,
SecOC freshness/MAC, and the endpoint's echo / foreign-frame detection. Prints the share of mutants killed
per module (target >= 90 %).

    pip install -e '.[mutation]'      # mutmut 2.x
    nice -n 10 python tools/mutation.py [--module e2e] [--survivors]

Each module is mutated by mutmut in a throw-away copy of this work tree (the tracked and untracked
files; mutmut edits the file in place), against only the fast unit tests of that module, so a full run
takes minutes. Not part of CI (docs/bus-contract.md, "Mutation testing", holds the figures and which
survivors are equivalent mutants).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PYTEST = "python -m pytest -x -q -p no:xdist -p no:cacheprovider -o addopts="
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


def run_target(target: Target, work: Path, survivors: bool) -> dict[str, int]:
    """mutmut on one module in ``work``; its status counts (survivors' diffs printed if asked)."""
    env = dict(os.environ, PYTHONPATH=f"{work}:{work / 'tools'}", PYTHONDONTWRITEBYTECODE="1")
    ranges = line_ranges((work / target.path).read_text(), target.functions) if target.functions else []
    env["MUTATION_LINES"] = json.dumps(ranges)
    tests = [t for t in target.tests if (work / t.split("::")[0]).exists()]
    runner = f"{PYTEST} {' '.join(tests)}"
    cmd = ["mutmut", "run", "--paths-to-mutate", target.path, "--runner", runner, "--no-progress"]
    done = subprocess.run(cmd, cwd=work, env=env, capture_output=True, text=True)
    if not (work / ".mutmut-cache").exists():
        sys.exit(f"mutation: mutmut failed on {target.path}: {done.stdout[-400:]} {done.stderr[-400:]}")
    counts = statuses(work / ".mutmut-cache")
    if survivors:
        listed = subprocess.run(["mutmut", "result-ids", "survived"], cwd=work, env=env, capture_output=True, text=True)
        for pk in listed.stdout.split():
            shown = subprocess.run(["mutmut", "show", pk], cwd=work, env=env, capture_output=True, text=True)
            diff = [ln for ln in shown.stdout.splitlines() if ln[:1] in "+-" and ln[:3] not in ("---", "+++")]
            print(f"  survived {target.key}#{pk}: " + " | ".join(diff))
    (work / ".mutmut-cache").rename(work / f".mutmut-cache-{target.key}")
    return counts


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
    args = parser.parse_args(argv)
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
