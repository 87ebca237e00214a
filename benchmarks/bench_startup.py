"""Benchmark of start-up: ``cave run`` to the first presented frame, and where the time goes.

    python benchmarks/bench_startup.py [--quick] [--runs N] [--frames N] [--baseline DIR]

Runs ``cave run --frames N --headless --out TMP`` (as ``python -m tools.cli run``: what the
``cave`` command runs) on the bundled defaults (the three-wall CAVE, the demo log, the real GL
renderer offscreen) and measures, from the moment the command is launched:

* **first frame**: when the first frame was presented, on the first wall and on every wall. The
  walls log each presented frame with ``t`` = their ``time.monotonic()`` in
  ``logs/presented_<wall>.jsonl``; on Linux that is ``CLOCK_MONOTONIC``, one clock for every
  process on the machine, so it compares with the ``time.monotonic()`` taken here just before
  the command starts;
* **total**: the whole command, report included (matplotlib plots, the GIF);
* **milestones**: when the run's own log line, the master's ``master publishing on``, each
  wall's ``connecting to`` (scene, GL context and renderer ready) and ``drawing from frame``
  appear, from the ``logging`` time stamps (``time.time()``, milliseconds) of the run's logs;
* **imports**: one more run per tree with ``PYTHONPROFILEIMPORTTIME=1`` (``-X importtime`` for
  the command and, through the environment, every child it starts): each process's total import
  time and its biggest top-level packages (self time summed per package). That run is slower and
  is not in the timings.

``--baseline DIR`` is a second checkout (``git worktree add /tmp/cave-base COMMIT``): the two
trees run interleaved, A/B/A/B, each with its own cwd and ``PYTHONPATH`` so that each imports its
own code, and the tables give both sides (median, min and max of ``--runs`` runs each). The
machine's load (``os.getloadavg``) is printed before and after, and the share of the CPU in use
(``/proc/stat``) for half a second before each run, when none of the runs is: on 2 shared cores
the figures move with whatever else runs, so Table 1 leaves out the rounds where others used more
than ``--busy-limit`` percent of it (and says how many it kept).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the ``logging`` time stamp every cave log line starts with (tools.cli: ``%(asctime)s``)
STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) ")
IMPORT_LINE = re.compile(r"^import time:\s+(\d+) \|\s+(\d+) \| ( *)(\S+)")
#: log lines that mark a step of the start, per log file
MILESTONES = (
    ("run: config read, starting children", "run", "cave run: "),
    ("master bound (publishing)", "master", "master publishing on"),
    ("walls connected (scene, GL ready; last wall)", "wall", ", connecting to "),
    ("first FRAME received (last wall)", "wall", ": drawing from frame"),
)


def stamp(line: str) -> float | None:
    """The ``time.time()`` of a log line's ``logging`` time stamp (local time, ms), or None."""
    m = STAMP.match(line)
    if not m:
        return None
    return datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()


def first_presented(path: Path) -> float | None:
    """``t`` (the wall's ``time.monotonic()``) of the first presented frame in a presented log."""
    try:
        for line in path.read_text(encoding="utf-8").splitlines():
            row = json.loads(line)
            if "frame" in row:
                return float(row["t"])
    except (OSError, ValueError):
        return None
    return None


def find_line(path: Path, text: str) -> float | None:
    """The time stamp of the first line of ``path`` holding ``text``."""
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return None
    for line in lines:
        if text in line:
            return stamp(line)
    return None


def run_once(tree: Path, frames: int, importtime: bool = False, keep: Path | None = None) -> dict:
    """One ``cave run`` from ``tree``: seconds from launch to each event (and the import logs)."""
    out = Path(tempfile.mkdtemp(prefix="cave-startup-"))
    env = dict(os.environ, PYTHONPATH=str(tree), PYTHONUNBUFFERED="1")
    env.pop("DISPLAY", None)  # headless, as on this machine
    if importtime:
        env["PYTHONPROFILEIMPORTTIME"] = "1"
    argv = [sys.executable, "-m", "tools.cli", "run", "--frames", str(frames), "--headless", "--out", str(out / "run")]
    wall0, mono0 = time.time(), time.monotonic()
    with (out / "command.log").open("w", encoding="utf-8") as log:
        rc = subprocess.call(argv, cwd=tree, env=env, stdout=log, stderr=subprocess.STDOUT)
    total = time.monotonic() - mono0
    logs = out / "run" / "logs"
    walls = sorted(p.name[len("presented_"):-len(".jsonl")] for p in logs.glob("presented_*.jsonl"))
    firsts = [t for t in (first_presented(logs / f"presented_{w}.jsonl") for w in walls) if t is not None]
    row: dict = {"rc": rc, "total": total, "walls": walls}
    if firsts and len(firsts) == len(walls):
        row["first_any"], row["first_all"] = min(firsts) - mono0, max(firsts) - mono0
    for label, who, text in MILESTONES:
        if who == "run":
            found = [find_line(out / "command.log", text)]
        elif who == "master":
            found = [find_line(logs / "master.log", text)]
        else:
            found = [find_line(logs / f"wall_{w}.log", text) for w in walls]
        if found and all(t is not None for t in found):
            row[label] = max(t for t in found if t is not None) - wall0
    if importtime:
        row["imports"] = {"run, to its children's start": import_profile(out / "command.log", until="cave run: "),
                          "run, the report": import_profile(out / "command.log", since="cave run: "),
                          "master": import_profile(logs / "master.log")}  # fmt: skip
        for w in walls:
            row["imports"][f"wall {w}"] = import_profile(logs / f"wall_{w}.log")
    if rc != 0:
        row["tail"] = (out / "command.log").read_text(encoding="utf-8", errors="replace")[-2000:]
    if keep is not None:
        shutil.copytree(out, keep, dirs_exist_ok=True)
    shutil.rmtree(out, ignore_errors=True)
    return row


def import_profile(path: Path, until: str | None = None, since: str | None = None) -> dict:
    """From a ``-X importtime`` log: total import seconds and self seconds per top-level package
    (of the imports before the first line holding ``until``, or after the one holding ``since``)."""
    total_us, by_package = 0, {}
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return {"total": float("nan"), "packages": {}}
    mark = until or since
    at = next((k for k, line in enumerate(lines) if mark and mark in line), len(lines))
    lines = lines[:at] if until else lines[at:] if since else lines
    for line in lines:
        m = IMPORT_LINE.match(line)
        if not m:
            continue
        self_us, cumulative_us, indent, name = int(m.group(1)), int(m.group(2)), m.group(3), m.group(4)
        if not indent:
            total_us += cumulative_us
        package = name.split(".")[0]
        by_package[package] = by_package.get(package, 0) + self_us
    return {"total": total_us / 1e6, "packages": {k: v / 1e6 for k, v in by_package.items()}}


def spread(values: list[float]) -> str:
    if not values:
        return "n/a"
    return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})"


def busy_share(seconds: float = 0.5) -> float:
    """The share of the machine's CPU time in use over ``seconds`` (from ``/proc/stat``; nan
    elsewhere): taken between runs, it is what the rest of the machine is doing."""

    def times() -> list[int]:
        with open("/proc/stat", encoding="ascii") as f:
            return [int(v) for v in f.readline().split()[1:]]

    try:
        a = times()
        time.sleep(seconds)
        b = times()
    except (OSError, ValueError):
        return float("nan")
    d = [y - x for x, y in zip(a, b)]
    idle = d[3] + (d[4] if len(d) > 4 else 0)  # idle + iowait
    return 1.0 - idle / sum(d) if sum(d) else float("nan")


def loadavg() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="2 runs per tree of 10 frames")
    p.add_argument("--runs", type=int, help="runs per tree (default 5; --quick 2)")
    p.add_argument("--frames", type=int, help="frames per run (default 30; --quick 10)")
    p.add_argument("--tree", type=Path, default=ROOT, help="the checkout measured (default: this one)")
    p.add_argument("--baseline", type=Path, help="a second checkout, run interleaved with --tree")
    p.add_argument("--no-imports", action="store_true", help="skip the -X importtime runs")
    p.add_argument("--keep", type=Path, help="copy each run's folder (logs, outputs) under this folder")
    p.add_argument("--busy-limit", type=float, default=25.0, metavar="PCT",
                   help="leave out of Table 1 the rounds (one run per tree) where, just before a run, "
                        "others used more than PCT %% of the CPU (default 25; 100 keeps every round)")  # fmt: skip
    a = p.parse_args()
    runs = a.runs or (2 if a.quick else 5)
    frames = a.frames or (10 if a.quick else 30)
    trees = {"this": a.tree.resolve()}
    if a.baseline:
        trees = {"baseline": a.baseline.resolve(), **trees}
    for name, tree in trees.items():
        if not (tree / "tools" / "cli.py").is_file():
            print(f"error: {name} tree {tree} holds no tools/cli.py", file=sys.stderr)
            return 2
    print(f"cave run --frames {frames} --headless, {runs} runs per tree, interleaved "
          f"({' / '.join(trees)}); {os.cpu_count()} cores; load average before: {loadavg()}")  # fmt: skip
    results: dict[str, list[dict]] = {name: [] for name in trees}
    for k in range(runs):
        for name, tree in trees.items():
            keep = a.keep / f"{name}{k}" if a.keep else None
            others = busy_share()
            row = run_once(tree, frames, keep=keep)
            row["others"] = others
            results[name].append(row)
            first = row.get("first_all")
            shown = f"{first:.2f} s" if first is not None else "none"
            print(f"  run {k + 1} {name:<8}: first frame on every wall {shown}, total {row['total']:.2f} s; "
                  f"CPU in use just before: {100 * others:.0f} %"
                  + (f", exit status {row['rc']}" if row["rc"] else ""), flush=True)  # fmt: skip
            if row["rc"]:
                print(row.get("tail", ""), file=sys.stderr)
    others = [r["others"] for rows in results.values() for r in rows]
    print(f"load average after: {loadavg()} (these runs count in it); CPU in use by others between runs: "
          f"median {100 * statistics.median(others):.0f} %, max {100 * max(others):.0f} %\n")
    names = list(trees)
    kept = [k for k in range(runs) if all(100 * results[n][k]["others"] <= a.busy_limit for n in names)]
    if not kept:
        print(f"every round had others above {a.busy_limit:g} % of the CPU: Table 1 shows them all")
        kept = list(range(runs))
    results = {n: [results[n][k] for k in kept] for n in names}
    print(f"Table 1. cave run to first frame, seconds since launch: median (min-max) of {len(kept)} of {runs} "
          f"rounds\n(those where others used at most {a.busy_limit:g} % of the CPU just before each run)\n")
    print("| | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    rows = [("first frame, first wall", "first_any"), ("first frame, every wall", "first_all"),
            *((label, label) for label, _, _ in MILESTONES), ("whole command (30 frames + report)", "total")]  # fmt: skip
    for label, key in rows:
        if key == "total":
            label = f"whole command ({frames} frames + report)"
        cells = [spread([r[key] for r in results[n] if key in r]) for n in names]
        print(f"| {label} | " + " | ".join(cells) + " |")
    if a.no_imports:
        return 0
    print("\nTable 2. Import time per process, seconds: one more run per tree with -X importtime, in the real"
          "\nprocesses, so those that start together share the 2 cores (their imports take longer)\n")
    print("| tree | process | imports | biggest packages (self time) |")
    print("|---|---|---:|---|")
    for name, tree in trees.items():
        row = run_once(tree, frames, importtime=True)
        for proc, prof in row.get("imports", {}).items():
            top = sorted(prof["packages"].items(), key=lambda kv: -kv[1])[:7]
            shown = ", ".join(f"{pkg} {s:.2f}" for pkg, s in top)
            print(f"| {name} | {proc} | {prof['total']:.2f} | {shown} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
