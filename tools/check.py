"""``cave check``: validate a walls.yaml, load its meshes and print what it describes.

Errors (one ``error:`` line each, naming the key or object and the file) go to stderr and the
exit status is 2; the summary (walls, seams, objects with their size in metres and mesh
warnings) goes to stdout. Mesh warnings are the problems that stop the neighbour rings of the
emphasised highlight: unconnected triangles, boundary edges (open seams), non-manifold edges.
``--gl`` also creates a headless OpenGL context and names its renderer (GPU or llvmpipe);
without GL it says so and still passes.

``cave check --dump`` prints instead the whole configuration as YAML: every key with the value
it takes (defaults filled in, paths absolute), the text :func:`cave.config.dump_config` writes.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cave.config import Config, default_config_path, dump_config, load_config_or_report
from cave.errors import CaveError
from cave.geometry.curved import surface_seams
from cave.geometry.meshes import MeshError, MeshReport, inspect_mesh, load_mesh
from cave.geometry.screens import find_seams
from cave.projectors import Keystone, MpcdiRegion, WarpMap
from tools import options


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in np.asarray(v, float) + 0.0) + ")"


@dataclass
class MeshCheck:
    """Every object's mesh loaded: its report, or the error that stopped it."""

    reports: dict[str, MeshReport] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def check_meshes(config: Config) -> MeshCheck:
    """Load each object's mesh as the walls will, and inspect the edges the neighbour rings use."""
    out = MeshCheck()
    for i, o in enumerate(config.scene.objects):
        where = f"{config.path}: scene.objects[{i}] {o.name!r}"
        try:
            report = inspect_mesh(load_mesh(o.mesh))
        except MeshError as exc:
            out.errors.append(f"{where}: {exc}")
            continue
        out.reports[o.name] = report
        out.warnings += [f"scene.objects[{i}] {o.name!r} ({o.mesh}): {w}" for w in report.warnings()]
    return out


def check_blend_masks(config: Config) -> list[str]:
    """Decode every output's blend mask image as its wall will (the load read only its header)."""
    from cave.projectors import WarpError, plan_outputs

    masks = [(i, j, o) for i, w in enumerate(config.walls) for j, o in enumerate(w.outputs)
             if o.blend not in ("auto", "none")]  # fmt: skip
    if not masks:
        return []
    try:
        from wall_node.gl.present import read_blend_image
    except ImportError:  # no GL stack here: the header check at load is what there is
        return []
    errors = []
    for i, j, o in masks:
        plan = plan_outputs(config.walls[i])[j]
        try:
            read_blend_image(o.blend, plan.size)
        except WarpError as exc:
            errors.append(f"{config.path}: walls[{i}].outputs[{j}].blend: {exc}")
    return errors


def gl_renderer() -> str:
    """The GL renderer a wall on this host would get (headless EGL), or why there is none."""
    try:
        from wall_node.gl import standalone_context

        ctx = standalone_context()
    except Exception as exc:  # noqa: BLE001 - no GL at all is an answer, not a failure of check
        return f"none ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
    try:
        return f"{ctx.info['GL_RENDERER']} (OpenGL {ctx.info['GL_VERSION']})"
    finally:
        ctx.release()


def outputs_table(config: Config) -> list[str]:
    """The projector outputs of the walls that have them: regions, sizes, warps, overlaps."""
    from cave.projectors import coverage, plan_outputs

    walls = [w for w in config.walls if w.outputs]
    if not walls:
        return []
    head = f"{'output':<16} {'region (fractions)':>26} {'size (m)':>11} {'pixels':>10} {'warp':<17} {'blend':<6} {'host'}"
    lines = ["", head, "-" * len(head)]
    for wall in walls:
        b = wall.basis
        for o, plan in zip(wall.outputs, plan_outputs(wall)):
            x0, y0, x1, y1 = o.region
            warp = ("mesh" if isinstance(o.warp, WarpMap) else "keystone" if isinstance(o.warp, Keystone)
                    else f"mpcdi:{o.warp.region}" if isinstance(o.warp, MpcdiRegion) else "none")  # fmt: skip
            warp += "" if o.mirror == "none" else f"+mirror-{o.mirror}"
            blend = "mpcdi" if plan.alpha is not None else (o.blend if o.blend in ("auto", "none") else "image")
            lines.append(f"{wall.name + '.' + o.name:<16} {f'[{x0:.3g}, {y0:.3g}, {x1:.3g}, {y1:.3g}]':>26} "
                         f"{(x1 - x0) * b.width:>5.2f}x{(y1 - y0) * b.height:<5.2f} "
                         f"{f'{plan.size[0]}x{plan.size[1]}':>10} {warp:<17} {blend:<6} {o.host or wall.host}")  # fmt: skip
        cov = coverage([o.region for o in wall.outputs])
        lines.append(f"  {wall.name}: outputs cover {100 * (1 - cov.uncovered):.1f} % of the wall, "
                     f"{len(cov.overlaps)} overlap(s)")  # fmt: skip
        for i, j, (ox0, oy0, ox1, oy1) in cov.overlaps:
            lines.append(f"    overlap {wall.outputs[i].name} / {wall.outputs[j].name}: "
                         f"{(ox1 - ox0) * b.width:.3f} m x {(oy1 - oy0) * b.height:.3f} m")  # fmt: skip
    return lines


def curved_table(config: Config) -> list[str]:
    """The curved walls (``walls[].surface``, docs/curved-screens.md): type, extent, pixel size at
    the centre, the planar facets they are drawn through, and their outputs' coverage and overlaps
    on the surface (the walls table's size and normal are those of the plane standing for each)."""
    from cave.geometry.curved import CylinderSurface, SphereSurface, describe, facets, read_screen_mesh
    from cave.projectors import coverage

    walls = [w for w in config.walls if w.surface is not None]
    if not walls:
        return []
    lines = ["", f"curved walls: {len(walls)} (the table above: the plane standing for each)"]
    for wall in walls:
        s = wall.surface
        assert s is not None
        mesh = read_screen_mesh(s.path) if not isinstance(s, CylinderSurface | SphereSurface) else None
        kind, extent, (mu, mv) = describe(s, wall.resolution, mesh)
        fs = facets(s, wall.resolution, mesh)
        lines.append(f"  {wall.name}: {kind}, {extent}; pixel at the centre {mu:.2f}x{mv:.2f} mm; "
                     f"{len(fs)} facets ({', '.join(f'{f.size[0]}x{f.size[1]}' for f in fs)} pixels)")  # fmt: skip
        if not wall.outputs:
            continue
        if isinstance(s, CylinderSurface):
            span = (s.angle_range_deg[1] - s.angle_range_deg[0], s.height_range[1] - s.height_range[0])
            units = ("deg", "m")
        elif isinstance(s, SphereSurface):
            span = (s.azimuth_range_deg[1] - s.azimuth_range_deg[0], s.elevation_range_deg[1] - s.elevation_range_deg[0])
            units = ("deg", "deg")
        else:
            span, units = (1.0, 1.0), ("of u", "of v")
        cov = coverage([o.region for o in wall.outputs])
        lines.append(f"    outputs cover {100 * (1 - cov.uncovered):.1f} % of the surface, {len(cov.overlaps)} overlap(s)")
        for i, j, (ox0, oy0, ox1, oy1) in cov.overlaps:
            lines.append(f"    overlap {wall.outputs[i].name} / {wall.outputs[j].name}: {(ox1 - ox0) * span[0]:.3g} "
                         f"{units[0]} x {(oy1 - oy0) * span[1]:.3g} {units[1]} of the surface")  # fmt: skip
    return lines


def log_warnings(config: Config) -> list[str]:
    """``tracking.log`` read as a replay reads it: a file that is no cave tracking log is a warning
    (a missing one is the loader's)."""
    from cave.wire.tracklog import TrackLogError, read_header

    if not Path(config.tracking.log).is_file():
        return []
    try:
        read_header(config.tracking.log)
    except TrackLogError as exc:
        return [f"tracking.log: {exc} (cave run and --source replay refuse it)"]
    return []


def summary(config: Config, meshes: MeshCheck | None = None) -> str:
    """A human-readable table of the walls, the seams between them, the objects and the warnings."""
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
    lines += outputs_table(config)
    lines += curved_table(config)
    seams, _ = find_seams([(name, b) for (name, b), w in zip(bases, config.walls) if w.surface is None])
    curved_seams = surface_seams([(w.name, w.surface) for w in config.walls if w.surface is not None])
    lines += ["", f"seams: {len(seams) + len(curved_seams)}"] + [f"  {line}" for line in curved_seams]
    for s in seams:
        lines.append(
            f"  {s.wall_a}.{s.edge_a} = {s.wall_b}.{s.edge_b}: {s.length:.2f} m, "
            f"{s.angle_deg:.1f} deg between normals"
        )
    if meshes is not None and meshes.reports:
        lines += ["", f"{'object':<12} {'size (m)':>20} {'triangles':>10} {'boundary':>9} {'non-manifold':>13}  mesh"]
        for o in config.scene.objects:
            r = meshes.reports.get(o.name)
            if r is None:
                continue
            size = "x".join(f"{v * o.scale:.3g}" for v in r.extent)
            lines.append(f"{o.name:<12} {size:>20} {r.faces:>10} {r.boundary_edges:>9} "
                         f"{r.nonmanifold_edges:>13}  {o.mesh}")  # fmt: skip
    hl = config.highlight
    dark = "auto (paper's Table 2)" if hl.darkening is None else (
        f"{hl.darkening:.3f}" if isinstance(hl.darkening, float) else f"from study {hl.darkening.from_study}")
    lines += [
        "",
        f"highlight: threshold {hl.threshold_omega:.4f} rad/s, step {hl.switch_step:g} s, "
        f"darkening {dark}, {hl.neighbour_rings} neighbour ring(s)",
    ]
    warnings = list(config.warnings) + log_warnings(config) + (meshes.warnings if meshes is not None else [])
    lines += ["", f"warnings: {len(warnings)}"] + [f"  {w}" for w in warnings]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = options.parser("cave check", "Validate a walls.yaml, load its meshes and summarise it.")
    parser.add_argument(
        "config",
        nargs="?",
        default=str(default_config_path()),
        help="configuration file (default: the bundled CAVE, config/walls.yaml)",
    )
    parser.add_argument("--config", dest="config_option", metavar="CONFIG",
                        help="the same as the positional config (as in the other commands)")  # fmt: skip
    parser.add_argument(
        "--dump", action="store_true", help="print every key with its value (defaults filled in) as YAML"
    )
    parser.add_argument(
        "--gl", action="store_true", help="also create a headless OpenGL context and name its renderer"
    )
    args = parser.parse_args(argv)
    if args.config_option is not None:
        if args.config != parser.get_default("config") and args.config != args.config_option:
            print(f"error: two configuration files given: {args.config} and --config {args.config_option}",
                  file=sys.stderr)  # fmt: skip
            return 2
        args.config = args.config_option
    config = load_config_or_report(args.config, sys.stderr)
    if config is None:
        return 2
    if args.dump:
        sys.stdout.write(dump_config(config))
        return 0
    meshes = check_meshes(config)
    errors = meshes.errors + check_blend_masks(config)
    app_line = ""
    try:
        from cave.app import load_application

        app = load_application(config.app.name, config.app.options)  # imports it, as every process will
        app_line = f"application: {app.name} ({config.app.name or 'built-in'}), payload version {app.payload_version}"
    except CaveError as exc:
        errors.append(f"{config.path}: app.name: {exc}")
    for line in errors:
        print(f"error: {line}", file=sys.stderr)
    if errors:
        return 2
    print(summary(config, meshes))
    print(f"\n{app_line}")
    if args.gl:
        print(f"\nGL renderer: {gl_renderer()}")
    return 0
