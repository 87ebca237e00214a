"""The command lines of the three roles: ``cave master``, ``cave wall NAME``, ``cave track``.

The options of every ``cave`` command are tools' business (their value types are
:mod:`tools.options`); the roles' own modules (:mod:`master.main`, :mod:`wall_node.main`,
:mod:`tracking.server`) hold the start-up, ``run(args)``, which these call with the parsed
options. So a role's package imports nothing of ``tools`` (DESIGN §1), and this is the one module
that calls into an entry module (tests/unit/test_assembly.py checks it calls ``run`` only).
"""

from __future__ import annotations

import argparse

from cave.config import default_config_path
from tools import options


def master_args(argv: list[str] | None) -> argparse.Namespace:
    """``cave master``'s options."""
    p = options.parser("cave master", "The CAVE master: tracking in, FRAME and SWAP out.")
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (same file on every host)"
    )
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=options.app_option, help=options.APP_OPTION_HELP)  # fmt: skip
    p.add_argument("--source", help="override tracking.source (replay, server, fastrak, ...)")
    p.add_argument("--port", help="override the tracker port / address")
    p.add_argument("--log", type=options.input_file, help="tracking log to replay (source replay)")
    p.add_argument("--speed", type=options.nonnegative_float, default=1.0,
                   help="replay speed factor (0 = as fast as possible)")  # fmt: skip
    p.add_argument("--loop", action="store_true", help="replay the log in a loop")
    p.add_argument("--frames", type=options.positive_int, help="stop after this many frames")
    p.add_argument("--duration", type=options.positive_float, help="stop after this many seconds")
    p.add_argument("--stats", type=options.output_file, help="write per-frame statistics (JSON Lines) here")
    p.add_argument("--summary", type=options.output_file,
                   help="write a JSON summary (eye-switch events, late walls, ...) here at the end")  # fmt: skip
    p.add_argument("--endpoints", metavar="FILE", type=options.output_file,
                   help="write the bound FRAME and READY addresses here as JSON (for ports given as *)")  # fmt: skip
    p.add_argument("--wait-walls", type=options.nonnegative_float, default=0.0, metavar="S",
                   help="wait up to S s for every wall's HELLO")  # fmt: skip
    p.add_argument("--wait-tracking", type=options.nonnegative_float, default=0.0, metavar="S",
                   help="wait up to S s for the first head sample before the first frame (a tracking "
                        "server that starts beside the master: --duration then counts tracked time)")  # fmt: skip
    p.add_argument("--record-session", metavar="FILE", type=options.output_file,
                   help="record every message published (and every wall's READY) here (docs/sessions.md)")  # fmt: skip
    return p.parse_args(argv)


def wall_args(argv: list[str] | None) -> argparse.Namespace:
    """``cave wall``'s options."""
    from wall_node.host import MSAA_CHOICES, SOFTWARE_MSAA

    p = options.parser("cave wall", "One wall of the CAVE: frustum, highlight, stereo output.")
    p.add_argument("name", help="the wall's name in walls.yaml")
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (same file on every host)"
    )
    p.add_argument("--app", help="the application, MODULE:CLASS or FILE.py:CLASS (default: walls.yaml's app)")
    p.add_argument("--app-option", dest="app_option", metavar="KEY=VALUE", action="append", default=[],
                   type=options.app_option, help=options.APP_OPTION_HELP)  # fmt: skip
    p.add_argument(
        "--renderer", choices=("gl", "null"), default="gl", help="gl (moderngl) or null (cluster tests)"
    )
    p.add_argument(
        "--headless", action="store_true", help="render offscreen (EGL) whatever the wall's display says"
    )
    p.add_argument("--window", action="store_true", help="open a window whatever the wall's display says")
    p.add_argument("--resolution", help="override the wall's resolution, WxH (previews, tests)")
    p.add_argument(
        "--window-at", metavar="X,Y", help="with --window: a desktop window at X,Y instead of full screen"
    )
    p.add_argument("--out", type=options.output_folder, help="folder for PNG images of presented frames (headless)")
    p.add_argument("--every", type=options.positive_int, default=1, help="write every K-th presented frame")
    p.add_argument("--presented", type=options.output_file, help="log each presented frame number here (JSON Lines)")
    p.add_argument("--max-frames", type=options.positive_int, help="exit after presenting this many frames")
    p.add_argument("--exit-on-bye", action="store_true", help="exit when the master ends its session")
    p.add_argument("--overlay", action="store_true",
                   help="show the statistics overlay (render.overlay; O in the window flips it)")  # fmt: skip
    p.add_argument("--master-endpoints", metavar="FILE", type=options.output_file,
                   help="connect to the addresses the master writes here (cave master --endpoints), "
                        "waiting for it after the scene is loaded, instead of walls.yaml's")  # fmt: skip
    p.add_argument("--msaa", choices=MSAA_CHOICES, default=None,
                   help="samples per pixel: a number, or auto = render.msaa on a GPU and "
                        f"{SOFTWARE_MSAA} on a software GL renderer (default: render.msaa)")  # fmt: skip
    return p.parse_args(argv)


def track_args(argv: list[str] | None) -> argparse.Namespace:
    """``cave track``'s options."""
    from tracking.sources import servable

    p = options.parser("cave track", "Tracking server: read a tracker, publish and record its samples.")
    p.add_argument(
        "--config", default=str(default_config_path()), help="walls.yaml (sensors, calibration, filter)"
    )
    p.add_argument("--source", choices=servable(), help="tracker kind (default: tracking.source of the config)")
    p.add_argument(
        "--port",
        help="pyserial URL (/dev/ttyUSB0, loop://, socket://h:p), UDP port for dtrack, Tracker0@host for vrpn, "
        "HOST[:COMMAND_PORT] of Motive for natnet",
    )
    p.add_argument("--baudrate", type=options.positive_int, help="serial speed (default: tracking.baudrate)")
    p.add_argument("--format", choices=("ascii", "binary"), help="FASTRAK / IS-900 output format")
    p.add_argument("--log", type=options.input_file, help="tracking log to replay (source replay)")
    p.add_argument("--speed", type=options.nonnegative_float, default=1.0, help="replay speed factor (0 = as fast as possible)")
    p.add_argument("--record", type=options.output_file, help="write the samples to this tracking log")
    p.add_argument(
        "--publish", help="ZeroMQ address to publish SAMPLE messages on, e.g. tcp://127.0.0.1:5560 (beyond "
        "loopback only with cluster.security: {plaintext: true}: the samples are not encrypted)"
    )
    p.add_argument("--count", type=options.positive_int, help="stop after this many samples")
    p.add_argument("--duration", type=options.positive_float, help="stop after this many seconds")
    p.add_argument("--show", action="store_true",
                   help="live view: head and wand poses (CAVE frame), nearest wall and distance, rates")  # fmt: skip
    return p.parse_args(argv)


def master(argv: list[str] | None = None) -> int:
    """``cave master``."""
    from master.main import run

    return run(master_args(argv))


def wall(argv: list[str] | None = None) -> int:
    """``cave wall NAME``."""
    from wall_node.main import run

    return run(wall_args(argv))


def track(argv: list[str] | None = None) -> int:
    """``cave track``."""
    from tracking.server import run

    return run(track_args(argv))
