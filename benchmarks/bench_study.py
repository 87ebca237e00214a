"""Adaptive procedures against a simulated observer (issue 25): coverage, error and time.

    python benchmarks/bench_study.py [--participants N] [--quick]

For each procedure (1-up-2-down staircase with 20 reversals, QUEST+ with 40 trials) and each
true threshold (0.12; 0.30 as the "wrong observer"), N simulated participants (seeds 1..N,
slope 3, lapse 0.02) run through ``cave study run --answer-with observer --show none`` and
``cave study report``, in process. Columns: ``covered`` = participants whose 95 % interval holds
the true threshold, ``excl 0.12`` = whose interval excludes 0.12 (the wrong observer is detected),
``median err`` = median |threshold - true|, ``trials`` = median trials per participant,
``run s`` / ``report s`` = wall time of all runs / of the report (fits and bootstraps).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tools import study as study_cli  # noqa: E402

PROCEDURES = {
    "staircase 1-up-2-down": {"kind": "staircase", "start": 0.3, "rule": "1-up-2-down",
                              "steps": [0.08, 0.04, 0.02, 0.01], "reversals": 20, "max_trials": 100},
    "QUEST+ 40 trials": {"kind": "quest_plus", "trials": 40, "stimuli": 41},
}  # fmt: skip


def study(folder: Path, procedure: dict) -> Path:
    data = {"kind": "cave study", "version": 1, "name": procedure["kind"], "seed": 3,
            "objects": {"C": {"mesh": "builtin:torus", "diffuse": [0.3, 0.3, 0.3]}}, "conditions": {"object": ["C"]},
            "questions": [{"id": "emph", "text": "Emphasized?", "scale": "yes_no"}],
            "procedure": {**procedure, "factor": "darkening", "question": "emph", "range": [0.0, 0.4]}}  # fmt: skip
    path = folder / f"{procedure['kind']}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run(path: Path, out: Path, threshold: float, n: int) -> tuple[list[dict], float, float]:
    out.mkdir(parents=True)
    results = out / "results.jsonl"
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        for i in range(1, n + 1):
            rc = study_cli.main(["run", str(path), "--participant", f"P{i:02d}", "--answer-with", "observer",
                                 "--observer", f"threshold={threshold},slope=3,lapse=0.02,seed={i}", "--show", "none",
                                 "--out", str(out), "--results", str(results)])  # fmt: skip
            assert rc == 0
        t1 = time.perf_counter()
        assert study_cli.main(["report", str(results), "--out", str(out / "report")]) == 0
    t2 = time.perf_counter()
    return json.loads((out / "report" / "report.json").read_text()), t1 - t0, t2 - t1


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--participants", type=int, default=30)
    p.add_argument("--quick", action="store_true", help="8 participants")
    a = p.parse_args()
    n = 8 if a.quick else a.participants
    print(f"{n} simulated participants per row (slope 3, lapse 0.02, seeds 1..{n})\n")
    print(f"{'procedure':<24} {'true':>5} {'covered':>8} {'excl 0.12':>10} {'median err':>11} {'trials':>7} "
          f"{'run s':>6} {'report s':>9}")  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        for name, procedure in PROCEDURES.items():
            path = study(Path(tmp), procedure)
            for true in (0.12, 0.30):
                rows, t_run, t_report = run(path, Path(tmp) / f"{procedure['kind']}_{true}", true, n)
                covered = sum(r["ci95"][0] <= true <= r["ci95"][1] for r in rows)
                excl = sum(not r["ci95"][0] <= 0.12 <= r["ci95"][1] for r in rows)
                err = statistics.median(abs(r["threshold"] - true) for r in rows)
                trials = statistics.median(r["trials"] for r in rows)
                print(f"{name:<24} {true:>5.2f} {f'{covered}/{n}':>8} {f'{excl}/{n}':>10} {err:>11.4f} {trials:>7g} "
                      f"{t_run:>6.1f} {t_report:>9.1f}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
