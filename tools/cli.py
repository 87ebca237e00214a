"""The ``cave`` command: one entry point, one subcommand per job (DESIGN §6).

Each subcommand lives in the part that owns it and is imported only when used, so
``cave check`` works on a machine with nothing but the core installed.
"""

from __future__ import annotations

import importlib
import logging
import os
import sys

#: subcommand -> (``module`` with ``main(argv) -> int``, or ``module:function`` of that signature; one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("tools.run", "the whole CAVE on this machine from a recorded tracking log (the main job)"),
    "check": ("tools.check", "validate a walls.yaml and print its walls, seams and warnings"),
    "track": ("tools.roles:track", "tracking server: read a tracker, publish (ZeroMQ) and record its samples"),
    "master": ("tools.roles:master", "the master: tracking in, FRAME and SWAP out to every wall"),
    "wall": ("tools.roles:wall", "one wall node: frustum, highlight classification, stereo output"),
    "launch": ("tools.remote", "start, stop, restart or show the master, tracking server and walls on their hosts (SSH)"),
    "keys": ("tools.keys", "generate CURVE key pairs for the master and every wall"),
    "reference": ("tools.reference", "print the walls.yaml reference (every key) as Markdown; --check FILE"),
    "bench": ("tools.bench", "run the benchmark scripts (core, tracking, cluster, render, fuzz, soak); they print tables"),
    "calibrate": ("tools.calibrate", "measure tracker_to_cave, wand_to_tip, head_to_eyes; write them into a copy of walls.yaml"),
    "sim": ("tools.sim", "the whole CAVE in one desktop window, head and wand driven by mouse and keyboard"),
    "study": ("tools.study", "the paper's experiment: run a study's conditions on the walls, report its tables"),
    "figures": ("tools.figures", "render the paper's figures (Figs. 6-11, Table 2, omega trace) for a mesh as PNG"),
    "pattern": ("tools.pattern", "test patterns per wall and output (grid, regions, eyes, phase, crosstalk, ramps): PNG files or the real windows"),
    "view": ("tools.view", "draw the walls as an extra viewer (walls.yaml viewers:) sees them, from the master's FRAMEs: PNGs or a window"),
    "replay": ("tools.replay", "replay a recorded session (--record-session) to the walls, or into PNG images and an MP4"),
    "render": (
        "tools.render",
        "render one frame of every wall and eye to PNG, plus the unfolded preview",
    ),
}


#: subcommands whose process runs numpy's BLAS on one thread (``wall_node.host.pin_blas_threads``)
ONE_BLAS_THREAD = ("wall",)


def _usage() -> str:
    width = max(len(name) for name in COMMANDS)
    rows = "\n".join(f"  {name:<{width}}  {text}" for name, (_, text) in COMMANDS.items())
    return f"usage: cave [--version] COMMAND [options]   (cave COMMAND --help for each)\n\ncommands:\n{rows}"


def version() -> str:
    """The installed distribution's version (``cave-cluster``), else the package's own."""
    from importlib import metadata

    try:
        return metadata.version("cave-cluster")
    except metadata.PackageNotFoundError:
        import cave

        return cave.__version__


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("-V", "--version"):
        print(f"cave {version()}")
        return 0
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"cave: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    if name in ONE_BLAS_THREAD and "numpy" not in sys.modules:
        # said before numpy loads, OpenBLAS starts no worker threads to stop again: their start-up
        # spin costs 130 ms of CPU, which the other processes of a cave run are waiting for
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    where, _, function = COMMANDS[name][0].partition(":")
    command = getattr(importlib.import_module(where), function or "main")
    from cave.errors import CaveError

    try:
        return int(command(rest) or 0)
    except (CaveError, OSError) as exc:  # the last net under every command: one line, no traceback
        print(f"error: cave {name}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("cave: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
