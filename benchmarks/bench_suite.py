"""The test suite's own benchmark (issue 20): its time per folder, and its verdict under load.

    python benchmarks/bench_suite.py times [--baseline DIR] [--rounds 1] [--folders tests/unit,tests/integration] [--keep DIR]
    python benchmarks/bench_suite.py load [--hogs 2] [--runs 3] [PYTEST ARGS after --]

``times``: the wall-clock time of ``python -m pytest FOLDER`` for each folder, for this tree and
(with ``--baseline``, another checkout, e.g. ``git worktree add /tmp/cave-base COMMIT``) the
baseline, interleaved per folder (A, B, A, B ...) so that both see the same machine; each run
in its own tree's folder with its own pyproject.toml (so the baseline runs as it did then,
serial if it had no pytest-xdist). The table gives each side's median and spread (min..max)
and the ratio; a folder whose run failed is marked.

``load``: the whole suite (the README's ``python -m pytest``) ``--runs`` times in a row with
``--hogs`` CPU-bound processes (``while True: pass``) running beside it on the same machine; the
table gives each run's time, its verdict (pytest's last line), the 1-minute load average sampled
every 5 s over the run (mean and max), and the slowness factor tests/timing.py measured. Exits
non-zero when any run failed: this is the proof that the suite's verdict does not depend on the
machine's load.

Both print Markdown tables. Run them on an otherwise quiet machine (the hogs are the load).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.pop("CAVE_TEST_SLOWNESS", None)  # tests.timing measures on import: keep it from fixing one
from tests.timing import measure  # noqa: E402


def hog() -> None:  # pragma: no cover - runs in its own process until terminated
    while True:
        pass


def run_pytest(tree: Path, args: list[str], env: dict[str, str] | None = None,
               keep: Path | None = None) -> tuple[float, int, str]:
    """(wall seconds, exit status, pytest's last line) of ``python -m pytest ARGS`` in ``tree``;
    its whole output is written to ``keep`` when given."""
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=tree,
                       capture_output=True, text=True, env=env)  # fmt: skip
    seconds = time.perf_counter() - t0
    if keep is not None:
        keep.write_text(p.stdout + p.stderr)
    lines = [line for line in p.stdout.splitlines() if line.strip()]
    return seconds, p.returncode, lines[-1] if lines else p.stderr.strip()[-200:]


def spread(values: list[float]) -> str:
    return f"{statistics.median(values):.1f} ({min(values):.1f}..{max(values):.1f})"


def times(a: argparse.Namespace) -> int:
    trees = {"this tree": ROOT}
    if a.baseline:
        trees = {"baseline": Path(a.baseline).resolve(), **trees}
    folders = a.folders.split(",")
    got: dict[tuple[str, str], list[float]] = {}
    failed: set[tuple[str, str]] = set()
    for r in range(a.rounds):
        for folder in folders:
            for name, tree in trees.items():
                keep = Path(a.keep) / f"{name.replace(' ', '-')}-{folder.replace('/', '-')}-{r + 1}.txt" if a.keep else None
                seconds, rc, last = run_pytest(tree, ["-rf", folder], keep=keep)
                got.setdefault((name, folder), []).append(seconds)
                if rc != 0:
                    failed.add((name, folder))
                print(f"round {r + 1}: {name} {folder}: {seconds:.1f} s, {last}", file=sys.stderr, flush=True)
    names = list(trees)
    print(f"\n| folder | {' | '.join(f'{n} s, median (min..max)' for n in names)} |"
          + (" this / baseline |" if a.baseline else ""))  # fmt: skip
    print("|---" * (len(names) + 1 + bool(a.baseline)) + "|")
    totals = {n: 0.0 for n in names}
    for folder in folders:
        cells = []
        for n in names:
            totals[n] += statistics.median(got[(n, folder)])
            cells.append(spread(got[(n, folder)]) + (" FAILED" if (n, folder) in failed else ""))
        ratio = (f" {statistics.median(got[('this tree', folder)]) / statistics.median(got[('baseline', folder)]):.2f} |"
                 if a.baseline else "")  # fmt: skip
        print(f"| {folder} | {' | '.join(cells)} |{ratio}")
    total_ratio = f" {totals['this tree'] / totals['baseline']:.2f} |" if a.baseline else ""
    print(f"| **sum of medians** | {' | '.join(f'{totals[n]:.1f}' for n in names)} |{total_ratio}")
    print(f"\n{os.cpu_count()} cores; load average at the end: {os.getloadavg()[0]:.2f}")
    return 1 if failed else 0


def load(a: argparse.Namespace, extra: list[str]) -> int:
    rows = []
    ctx = multiprocessing.get_context("spawn")
    hogs = [ctx.Process(target=hog, daemon=True) for _ in range(a.hogs)]
    for h in hogs:
        h.start()
    try:
        for k in range(a.runs):
            samples: list[float] = []
            done = threading.Event()

            def sample(samples=samples, done=done) -> None:
                while not done.wait(5.0):
                    samples.append(os.getloadavg()[0])

            sampler = threading.Thread(target=sample, daemon=True)
            sampler.start()
            env = dict(os.environ)
            env.pop("CAVE_TEST_SLOWNESS", None)  # measured by the run itself, under the hogs
            keep = Path(a.keep) / f"run{k + 1}.txt" if a.keep else None
            seconds, rc, last = run_pytest(ROOT, ["-rf", *extra], env, keep)
            done.set()
            sampler.join()
            slow = measure()  # what tests/timing.py reads here now, under the hogs
            rows.append((k + 1, seconds, rc, last, samples or [os.getloadavg()[0]], slow))
            print(f"run {k + 1}: {seconds:.0f} s, exit {rc}: {last}", file=sys.stderr, flush=True)
    finally:
        for h in hogs:
            h.terminate()
            h.join()
    print(f"\n{a.hogs} CPU hogs beside the suite on {os.cpu_count()} cores\n")
    print("| run | wall s | exit | pytest | load avg (1 min), mean | max | slowness after |")
    print("|---|---|---|---|---|---|---|")
    for k, seconds, rc, last, samples, slow in rows:
        print(f"| {k} | {seconds:.0f} | {rc} | {last} | {statistics.mean(samples):.1f} | {max(samples):.1f} "
              f"| {slow:.2f} |")
    return 0 if all(r[2] == 0 for r in rows) else 1


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    extra: list[str] = []
    if "--" in argv:
        k = argv.index("--")
        argv, extra = argv[:k], argv[k + 1 :]
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    t = sub.add_parser("times", help="the suite's time per folder, this tree against a baseline")
    t.add_argument("--baseline", help="another checkout to compare with (git worktree add DIR COMMIT)")
    t.add_argument("--rounds", type=int, default=1, help="interleaved rounds per folder and tree")
    t.add_argument("--folders", default="tests/unit,tests/integration")
    t.add_argument("--keep", metavar="DIR", help="write each run's whole pytest output into DIR")
    ld = sub.add_parser("load", help="the whole suite several times with CPU hogs beside it")
    ld.add_argument("--hogs", type=int, default=2)
    ld.add_argument("--runs", type=int, default=3)
    ld.add_argument("--keep", metavar="DIR", help="write each run's whole pytest output to DIR/runN.txt")
    a = p.parse_args(argv)
    if a.what == "times":
        if extra:
            p.error("times takes no pytest arguments")
        return times(a)
    return load(a, extra)


if __name__ == "__main__":
    sys.exit(main())
