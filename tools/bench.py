"""``cave bench [core|tracking|cluster|scale|render|classify|warp|crosstalk|memory|app|session|fuzz|soak|startup|depth|study|all] [--quick]``: run the benchmark scripts.

The benchmarks are scripts in ``benchmarks/`` that print tables (they are never timed tests);
this command runs them from a checkout, one after another.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tools.options import parser as options_parser

PARTS = ("core", "tracking", "cluster", "scale", "render", "classify", "warp", "crosstalk", "memory", "app", "session", "fuzz", "soak",
         "startup", "depth", "study")


def main(argv: list[str] | None = None) -> int:
    p = options_parser("cave bench", "Run the benchmark scripts (they print tables).")
    p.add_argument("part", nargs="?", default="all", choices=(*PARTS, "all"), help="which benchmark script")
    p.add_argument("--quick", action="store_true", help="smaller sizes, fewer repeats")
    a = p.parse_args(argv)
    folder = Path(__file__).resolve().parent.parent / "benchmarks"
    if not folder.is_dir():
        print(
            f"error: no benchmarks folder at {folder} (run from a checkout of the repository)",
            file=sys.stderr,
        )
        return 2
    status = 0
    for part in PARTS if a.part == "all" else (a.part,):
        print(f"== benchmarks/bench_{part}.py", flush=True)
        args = [sys.executable, str(folder / f"bench_{part}.py")] + (["--quick"] if a.quick else [])
        status |= subprocess.call(args)
    return status
