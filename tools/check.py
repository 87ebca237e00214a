"""``cave check``: validate a walls.yaml and print what it describes.

``cave check --dump`` prints instead the whole configuration as YAML: every key with the value
it takes (defaults filled in, paths absolute), the text :func:`cave.config.dump_config` writes.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from cave.config import Config, default_config_path, dump_config, load_config_or_report
from cave.screens import find_seams


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in np.asarray(v, float) + 0.0) + ")"


def summary(config: Config) -> str:
    """A human-readable table of the walls, the seams between them and the warnings."""
    lines = [
        f"{config.path}: {len(config.walls)} walls, {len(config.scene.objects)} objects, "
        f"{len(config.scene.lights)} lights, tracking from {config.tracking.source}"
    ]
    head = f"{'wall':<10} {'size (m)':>11} {'normal':>20} {'resolution':>11} {'pixel (mm)':>11} {'stereo':<17} {'host'}"
    lines += ["", head, "-" * len(head)]
    bases = []
    for wall in config.walls:
        b = wall.basis
        bases.append((wall.name, b))
        w, h = wall.resolution
        pixel = f"{b.width / w * 1000:.2f}x{b.height / h * 1000:.2f}"
        lines.append(
            f"{wall.name:<10} {b.width:>5.2f}x{b.height:<5.2f} {_vec(b.normal):>20} "
            f"{f'{w}x{h}':>11} {pixel:>11} {wall.stereo:<17} {wall.host}"
        )
    seams, _ = find_seams(bases)
    lines += ["", f"seams: {len(seams)}"]
    for s in seams:
        lines.append(
            f"  {s.wall_a}.{s.edge_a} = {s.wall_b}.{s.edge_b}: {s.length:.2f} m, "
            f"{s.angle_deg:.1f} deg between normals"
        )
    h = config.highlight
    dark = "auto (paper's Table 2)" if h.darkening is None else f"{h.darkening:.3f}"
    lines += [
        "",
        f"highlight: threshold {h.threshold_omega:.4f} rad/s, step {h.switch_step:g} s, "
        f"darkening {dark}, {h.neighbour_rings} neighbour ring(s)",
    ]
    lines += ["", f"warnings: {len(config.warnings)}"] + [f"  {w}" for w in config.warnings]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="cave check", description="Validate a walls.yaml and summarise it.")
    parser.add_argument(
        "config",
        nargs="?",
        default=str(default_config_path()),
        help="configuration file (default: the bundled CAVE, config/walls.yaml)",
    )
    parser.add_argument(
        "--dump", action="store_true", help="print every key with its value (defaults filled in) as YAML"
    )
    args = parser.parse_args(argv)
    config = load_config_or_report(args.config, sys.stdout)
    if config is None:
        return 2
    if args.dump:
        sys.stdout.write(dump_config(config))
    else:
        print(summary(config))
    return 0
