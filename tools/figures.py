"""``cave figures``: the paper's figures (Watanabe & Makino, Figs. 6-11, Table 2) from any mesh.

The mesh given with ``--mesh`` takes the place of one object of the configuration (``--object``,
default: its first specular object): that object's material, position and rotation, the
configuration's lights and background, scaled so that its largest bounding-box side is
``--size`` metres. It is seen from the head pose ``--head`` (as ``cave render``: default standing
at the centre) through a *figure screen*: a rectangle through the object's centre, facing the
eye midpoint and just large enough for the object's bounding sphere, as a wall there would show
it (off-axis stereo of both eyes, the same headless GL renderer as the walls). Written to
``--out`` (PNG, rows top to bottom):

* ``fig6_left.png``, ``fig7_right.png``: each eye with its highlight, no darkening (Figs. 6, 7:
  the highlight moves between the eyes);
* ``fig6_left_suppressed.png``, ``fig7_right_suppressed.png``: the eye that switching leaves
  without the highlight in a step (docs/model.md: the specular term removed on the emphasised
  region and wherever it would saturate);
* ``mode_<mode>_left.png``, ``mode_<mode>_right.png``: both eyes under each ``highlight.mode``
  (switch, binocular, microdisparity, zero_disparity: docs/model.md), the configuration's
  darkening, no eye suppressed (the highlight's disparity in each model);
* ``dark10_left.png`` … one per ``--levels`` fraction (default 10, 20, 25 %: Figs. 9-11; the
  paper's Fig. 8 has the same 10 % caption as Fig. 9), left eye, neighbours darkened;
* ``regions_left.png``: the left eye's highlighted faces (red) and neighbour faces (green), the
  paper's Fig. 3 for this mesh;
* ``omega_trace.png``: omega, the threshold and the suppressed eye over a recorded session.
  Computed offline by the master's own logic (:class:`cave.frame.compose.FrameComposer`: every head
  sample of the log, in sample time, with this object where the configuration puts it), so it
  needs no run and equals what the master would broadcast (a run's ``stats.json`` holds the
  same per frame, sampled at the frame rate). The log: ``--log``, else ``tracking.log``, else
  the bundled demo;
* ``table2.png``: the darkening against the diffuse reflectivity (Table 2's votes, their
  vote-weighted means, the interpolation ``darkening: auto`` uses, this material marked);
* ``figures.json``: what was drawn (sizes, face counts, darkening levels and the mean HLS
  lightness of the neighbour region at each, the omega trace's summary).
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from cave.config import Config, Corners, Wall, default_config_path, demo_log_path, load_config_or_report
from cave.errors import CaveError
from cave.model.disparity import MODES
from tools import options

DEFAULT_LEVELS = (0.10, 0.20, 0.25)
#: Screen margin around the object's bounding sphere (fraction of its radius).
MARGIN = 0.1


class FiguresError(CaveError, ValueError):
    """A value ``cave figures`` cannot use."""


def levels(text: str) -> tuple[float, ...]:
    """``0.1,0.2,0.25``: darkening fractions in [0, 1]."""
    import argparse

    try:
        out = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected fractions like 0.1,0.2,0.25, got {text!r}") from None
    if not out or not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in out):
        raise argparse.ArgumentTypeError(f"every level must be a fraction in [0, 1], got {text!r}")
    return out


def parse_args(argv):
    p = options.parser("cave figures", "Render the paper's figures (Figs. 6-11, Table 2, omega) for a mesh.")
    p.add_argument("--mesh", type=options.input_file, required=True, help="mesh file (OBJ, STL, PLY, ...)")
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml: material, lights, viewer")
    p.add_argument("--object", help="the object whose material and pose the mesh takes (default: the first specular one)")
    p.add_argument("--out", type=options.output_folder, required=True, help="folder for the figures")
    p.add_argument("--log", type=options.input_file, help="tracking log of the omega trace (default: tracking.log, the demo)")
    p.add_argument("--head", help="head pose x,y,z[,qx,qy,qz,qw] in the CAVE frame (default: as cave render)")
    p.add_argument("--size", type=options.positive_float, default=0.6, help="largest side of the mesh's box, m")
    p.add_argument("--resolution", type=options.size, default="640x480", help="figure size WxH, pixels")
    p.add_argument("--levels", type=levels, default=",".join(f"{v:g}" for v in DEFAULT_LEVELS),
                   help="darkening fractions of the neighbours")  # fmt: skip
    p.add_argument("--msaa", type=int, choices=(0, 1, 2, 4, 8, 16), help="samples per pixel (default: render.msaa)")
    return p.parse_args(argv)


def figure_config(config: Config, mesh_path: str, name: str | None, size_m: float) -> tuple[Config, float]:
    """The configuration with one object: the chosen one, its mesh replaced and scaled to ``size_m``."""
    from cave.geometry.meshes import load_mesh

    objects = config.scene.objects
    if name is not None:
        chosen = next((o for o in objects if o.name == name), None)
        if chosen is None:
            known = ", ".join(o.name for o in objects) or "none"
            raise FiguresError(f"--object: no object named {name!r} in {config.path} (objects: {known})")
    else:
        chosen = next((o for o in objects if o.material.has_specular), objects[0] if objects else None)
        if chosen is None:
            raise FiguresError(f"--config: {config.path} has no scene objects to take a material from")
    if not chosen.material.has_specular:
        raise FiguresError(f"--object: {chosen.name!r} is matte (specular [0, 0, 0]): it has no highlight")
    try:
        mesh = load_mesh(mesh_path)
    except CaveError as exc:
        raise FiguresError(f"--mesh: {exc}") from None
    extent = float(np.ptp(mesh.vertices, axis=0).max())
    if not extent > 0:
        raise FiguresError(f"--mesh: {mesh_path!r} has no extent (all vertices in one point)")
    obj = replace(chosen, mesh=str(Path(mesh_path).resolve()), scale=size_m / extent)
    return replace(config, scene=replace(config.scene, objects=(obj,))), obj.scale


def figure_wall(centre, eye_mid, radius: float, resolution: tuple[int, int]) -> Wall:
    """A screen through ``centre`` facing ``eye_mid``, covering a sphere of ``radius`` (m)."""
    centre, eye_mid = np.asarray(centre, float), np.asarray(eye_mid, float)
    n = eye_mid - centre
    if not np.linalg.norm(n) > radius + 1e-3:
        raise FiguresError(f"--head: the eyes are inside the object's bounding sphere ({radius:.3g} m around its centre)")
    n /= np.linalg.norm(n)
    up = np.array([0.0, 1.0, 0.0]) - n[1] * n
    if np.linalg.norm(up) < 1e-6:  # looking straight down or up at it
        up = np.array([0.0, 0.0, -1.0]) - n[2] * n
    up /= np.linalg.norm(up)
    right = np.cross(up, n)
    w, h = resolution
    span = 2.0 * radius * (1.0 + MARGIN)
    width, height = (span * w / h, span) if w >= h else (span, span * h / w)
    pa = centre - right * width / 2 - up * height / 2
    corners = Corners(tuple(pa), tuple(pa + right * width), tuple(pa + up * height))
    return Wall("figure", corners, (int(w), int(h)))


def _lightness(img: np.ndarray) -> np.ndarray:
    rgb = img.astype(np.float64) / 255.0
    return 0.5 * (rgb.max(axis=-1) + rgb.min(axis=-1))


def region_image(obj: np.ndarray, face: np.ndarray, highlighted: np.ndarray, neighbour: np.ndarray) -> np.ndarray:
    """Red highlighted faces, green neighbours, grey rest of the object, black background."""
    out = np.zeros(obj.shape + (3,), dtype=np.uint8)
    on = obj == 0
    f = np.clip(face, 0, None)
    out[on] = (110, 110, 110)
    out[on & neighbour[f]] = (0, 200, 0)
    out[on & highlighted[f]] = (230, 0, 0)
    return out


def render_figures(config: Config, head_text: str | None, resolution, levels_: tuple[float, ...],
                   msaa: int | None, out: Path, progress=print) -> dict:  # fmt: skip
    """Render the object figures into ``out``; returns their summary (``figures.json``'s ``images``).
    ``progress`` gets each file's path as it is written."""
    from cave.frame.compose import FrameComposer
    from tools.render import head_sample
    from wall_node.compute import load_scene
    from wall_node.gl import standalone_context
    from wall_node.local import too_large

    composer = FrameComposer(config)
    composer.update(head_sample(head_text))
    frame = composer.compose(0)
    items = load_scene(config)
    item = items[0]
    model = frame.objects[0].matrix
    scale = float(np.linalg.svd(model[:3, :3], compute_uv=False).max())
    centre = model[:3, :3] @ np.asarray(item.centre) + model[:3, 3]
    eye_mid = 0.5 * (np.asarray(frame.eye_left) + np.asarray(frame.eye_right))
    wall = figure_wall(centre, eye_mid, item.radius * scale, resolution)
    ctx = standalone_context()
    try:
        problem = too_large(ctx, [wall], resolution)  # else a framebuffer error mid-way
        if problem:
            raise FiguresError(problem)
        return _render(config, frame, item, wall, ctx, msaa, levels_, out, progress)
    finally:
        ctx.release()


def _render(config: Config, frame, item, wall: Wall, ctx, msaa, levels_, out: Path, progress) -> dict:
    from PIL import Image

    from wall_node.local import LocalWall

    written: dict = {"files": [], "resolution": list(wall.resolution), "darkening": {}}

    def draw(dark: float, suppressed: str = "none", mode: str | None = None):
        fr = replace(frame, objects=(replace(frame.objects[0], suppressed=suppressed),))
        cfg = config if mode is None else replace(config, highlight=replace(config.highlight, mode=mode))
        local = LocalWall.build(cfg, wall, items=[replace(item, darkening=dark)], ctx=ctx, msaa=msaa,
                                with_app=False)  # fmt: skip
        wf = local.compute(0, fr)
        local.renderer.render(wf)
        return local.renderer, wf

    def save(img: np.ndarray, name: str) -> None:
        Image.fromarray(img).save(out / name)
        written["files"].append(name)
        progress(out / name)

    r, wf = draw(0.0)
    c = wf.eyes[0].classes[0]
    if c is None:
        raise FiguresError("the object is outside the figure screen's frustum")  # cannot happen: it is built around it
    highlighted, neighbour = c.highlighted, c.neighbour
    if not highlighted.any():  # before any file: figures of darkening with nothing darkened mislead
        r.close()
        mesh = Path(config.scene.objects[0].mesh).name
        raise FiguresError(f"--mesh: no face of {mesh!r} is highlighted in the left eye (diffuse + specular "
                           f"reaches 1 in r, g and b nowhere it is seen, material of object "
                           f"{config.scene.objects[0].name!r}): nothing to emphasise; try another --head or --object")  # fmt: skip
    for ev, name in zip(wf.eyes, ("fig6_left.png", "fig7_right.png")):
        save(r.image(ev.eye), name)
    obj, face = r.face_ids(wf, "left")
    save(region_image(obj, face, highlighted, neighbour), "regions_left.png")
    r.close()
    for eye, name in (("left", "fig6_left_suppressed.png"), ("right", "fig7_right_suppressed.png")):
        r, _ = draw(0.0, eye)
        save(r.image(eye), name)
        r.close()
    for mode in MODES:  # where each eye's specular term is seen from (cave.model.disparity), emphasis at auto
        r, _ = draw(item.darkening, mode=mode)
        for eye in ("left", "right"):
            save(r.image(eye), f"mode_{mode}_{eye}.png")
        r.close()
    mask = (obj == 0) & neighbour[np.clip(face, 0, None)]
    for level in levels_:
        r, _ = draw(level)
        img = r.image("left")
        name = f"dark{round(level * 100):d}_left.png"
        save(img, name)
        written["darkening"][name] = {"level": level, "neighbour_mean_lightness":
                                      float(_lightness(img)[mask].mean()) if mask.any() else None}  # fmt: skip
        r.close()
    written.update(
        highlighted_faces=int(highlighted.sum()), neighbour_faces=int(neighbour.sum()),
        neighbour_pixels=int(mask.sum()), faces=int(len(highlighted)),
        eyes={"left": list(frame.eye_left), "right": list(frame.eye_right)},
        screen={"lower_left": list(wall.corners.lower_left), "lower_right": list(wall.corners.lower_right),
                "upper_left": list(wall.corners.upper_left)},
    )  # fmt: skip
    return written


def omega_trace(config: Config, log_path: str) -> dict:
    """omega, threshold and suppressed eye of the (one) object at every head sample of a log."""
    from cave.frame.compose import FrameComposer
    from cave.wire.tracklog import iter_log

    composer = FrameComposer(config)
    t, omega, eye = [], [], []
    switch = composer.switches[0]
    for s in iter_log(log_path):
        if not composer.update(s) or s.sensor != "head":
            continue
        st = switch.state
        if st.t == s.t:  # an accepted head sample
            t.append(st.t)
            omega.append(st.omega)
            eye.append(st.suppressed)
    if not t:
        raise FiguresError(f"--log: {log_path!r} has no usable head samples")
    return {"t": t, "omega": omega, "suppressed": eye}


def plot_omega(trace: dict, config: Config, path: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(trace["t"]) - trace["t"][0]
    omega = np.asarray(trace["omega"])
    eye = np.array([{"none": 0, "left": 1, "right": 2}[e] for e in trace["suppressed"]])
    h = config.highlight
    fig, (a, b) = plt.subplots(2, 1, figsize=(9, 4.5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    a.plot(t, omega, lw=0.7, color="0.2", label="omega (formula 2)")
    a.axhline(h.threshold_omega, color="red", ls="--", lw=1, label=f"threshold {h.threshold_omega:.3g} rad/s")
    if h.hysteresis > 0:
        a.axhline(h.threshold_omega * (1 - h.hysteresis), color="orange", ls=":", lw=1, label="stop threshold")
    a.set_ylabel("rad/s")
    a.set_ylim(0, max(2.5 * h.threshold_omega, float(np.percentile(omega, 99.5)) * 1.1))
    a.legend(loc="upper right", fontsize=8)
    a.set_title(f"omega of {config.scene.objects[0].name!r} over the session (step {h.switch_step:g} s)")
    b.step(t, eye, where="post", lw=0.8, color="tab:blue")
    b.set_yticks([0, 1, 2], ["none", "left", "right"])
    b.set_ylabel("suppressed")
    b.set_xlabel("sample time, s")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"samples": len(t), "seconds": float(t[-1]), "omega_max": float(omega.max()),
            "switching_fraction": float((eye > 0).mean()),
            "eye_changes": int((np.diff(eye) != 0).sum())}  # fmt: skip


def plot_table2(diffuse, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cave.model.highlight import TABLE2_EMPHASIZED_VOTES, TABLE2_LEVELS, table2_darkening

    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for refl, votes in TABLE2_EMPHASIZED_VOTES.items():
        for level, n in zip(TABLE2_LEVELS, votes):
            if n:
                ax.scatter(refl, 100 * level, s=25 * n, color="tab:blue", alpha=0.35, lw=0)
                ax.annotate(str(n), (refl, 100 * level), ha="center", va="center", fontsize=7)
        mean = table2_darkening((refl,) * 3)
        ax.plot(refl, 100 * mean, "k_", ms=18, mew=2)
        ax.annotate(f"{100 * mean:.2f} %", (refl + 0.02, 100 * mean), va="center", fontsize=8)
    xs = np.linspace(0.0, 1.0, 101)
    ax.plot(xs, [100 * table2_darkening((x,) * 3) for x in xs], color="k", lw=1, label="darkening: auto")
    d = float(np.mean(diffuse))
    ax.plot(d, 100 * table2_darkening(diffuse), "r*", ms=12, label=f"this material (diffuse mean {d:.2f})")
    ax.set_xlabel("diffuse reflectivity (mean of r, g, b)")
    ax.set_ylabel("darkening of the neighbours, %")
    ax.set_title("Table 2: votes 'feel highlight emphasized' (circles) and their means")
    ax.set_xlim(0.0, 1.0)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    out = Path(a.out)
    try:
        fig_config, scale = figure_config(config, a.mesh, a.object, a.size)
        log_path = a.log or config.tracking.log or str(demo_log_path())
        out.mkdir(parents=True, exist_ok=True)
        def progress(path: Path) -> None:
            print(path, flush=True)

        summary = {"mesh": a.mesh, "object": fig_config.scene.objects[0].name, "scale": scale,
                   "images": render_figures(fig_config, a.head, a.resolution, a.levels, a.msaa, out, progress)}  # fmt: skip
        summary["omega"] = dict(plot_omega(omega_trace(fig_config, log_path), fig_config, out / "omega_trace.png"),
                                log=str(log_path))  # fmt: skip
        progress(out / "omega_trace.png")
        plot_table2(fig_config.scene.objects[0].material.diffuse, out / "table2.png")
        progress(out / "table2.png")
        summary["images"]["files"] += ["omega_trace.png", "table2.png"]
        (out / "figures.json").write_text(json.dumps(summary, indent=2) + "\n")
        progress(out / "figures.json")
    except (CaveError, OSError) as exc:
        print(f"error: cave figures: {exc}", file=sys.stderr)
        return 2
    return 0
