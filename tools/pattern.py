"""``cave pattern``: test patterns per wall and output, as PNG files or on the real windows.

Kinds (``cave.projectors.patterns``): ``grid`` (alignment grid in CAVE metres, continuous across seams and
overlaps), ``regions`` (the outputs' regions and overlaps), ``eyes`` (L in the left eye, R in the
right), ``phase`` (frame-sequential phase), ``crosstalk`` (compensated by the wall's
coefficients), ``ramps`` (grey and colour), or ``all``.

PNG files in ``--out``, per wall (and per output of a wall made of several):

* ``<wall>_<kind>_<eye>.png``: the eye's image at the size the stereo table gives it;
* ``<wall>_<kind>_window<P>_<buffer>.png``: the wall's window at frame parity P (0, 1) as the
  stereo table lays the eyes out, with the wall's ``swap_eyes`` (buffer ``back``, or
  ``back_left``/``back_right`` for quad-buffer stereo): what the projector shows;
* ``<wall>.<output>_<kind>_<eye>.png``: one output's region of the wall at its resolution.

``--window`` shows the patterns on the wall's real window instead (one wall per process, as on
its render node), switching kind every ``--seconds`` and the frame parity every frame.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

from cave.config import Config, Wall, default_config_path, load_config_or_report
from cave.errors import CaveError
from cave.projectors import patterns as pt
from tools import options
from wall_node.gl import stereo

KIND_CHOICES = (*pt.KINDS, "all")


def parse_args(argv):
    p = options.parser("cave pattern", "Test patterns per wall and output: PNG files, or on the real windows.")
    p.add_argument("--config", default=str(default_config_path()), help="walls.yaml (default: the bundled one)")
    p.add_argument("--wall", help="only this wall (default: every wall; --window needs one)")
    p.add_argument("--kind", choices=KIND_CHOICES, default="all", help="which pattern (default: all)")
    p.add_argument("--out", type=options.output_folder, help="folder for the PNG files")
    p.add_argument("--window", action="store_true", help="show the patterns on the wall's window instead of PNG files")
    p.add_argument("--seconds", type=options.positive_float, default=5.0,
                   help="with --window: seconds per pattern kind (default 5)")  # fmt: skip
    p.add_argument("--cycles", type=options.positive_int, default=1,
                   help="with --window: how many times to show every kind (default 1)")  # fmt: skip
    p.add_argument("--export-mpcdi", type=options.output_folder, metavar="FOLDER",
                   help="write each wall's outputs (keystones, warp maps, blend, black level) as FOLDER/<wall>.mpcdi, "
                   "a VESA MPCDI package (2D profile) other software reads, and draw no patterns")  # fmt: skip
    return p.parse_args(argv)


class PatternUsageError(CaveError, ValueError):
    """A ``cave pattern`` option that cannot be used with the others."""


def _outputs(wall: Wall) -> list[tuple[str, tuple[float, float, float, float], tuple[int, int]]]:
    """(name, region x0, y0, x1, y1 as fractions from the lower left, pixels) of each output."""
    found: list[tuple[str, tuple[float, float, float, float], tuple[int, int]]] = []
    for o in getattr(wall, "outputs", ()) or ():
        x0, y0, x1, y1 = o.region
        res = o.resolution or (max(1, round((x1 - x0) * wall.resolution[0])), max(1, round((y1 - y0) * wall.resolution[1])))
        found.append((o.name, (x0, y0, x1, y1), (res[0], res[1])))
    return found


def region_frame(wall: Wall, region: tuple[float, float, float, float]
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """``(origin, du, dv)`` of a region of the wall (fractions from its lower-left corner)."""
    b = wall.basis
    x0, y0, x1, y1 = region
    w, h = b.right * b.width, b.up * b.height
    return b.pa + x0 * w + y0 * h, (x1 - x0) * w, (y1 - y0) * h


def eye_images(wall: Wall, kind: str, size: tuple[int, int], region=(0.0, 0.0, 1.0, 1.0)) -> dict[str, np.ndarray]:
    """Every eye's image of one pattern ``kind`` at ``size``, for the wall's ``region``."""
    eyes = [str(e) for e in wall.eyes]
    frame = region_frame(wall, region)
    if kind == "grid":
        img = _curved_grid(wall, size, region) if wall.surface is not None else pt.grid(*frame, size)
        return {e: img for e in eyes}
    if kind == "ramps":
        img = pt.ramps(size)
        return {e: img for e in eyes}
    if kind == "regions":
        img = _regions_image(wall, size, region)
        return {e: img for e in eyes}
    if kind == "eyes":
        return {e: pt.eye_symbol(size, e) for e in eyes}
    if kind == "phase":
        return {e: pt.phase(size, e) for e in eyes}
    if kind == "crosstalk":
        if len(eyes) == 1:
            return {eyes[0]: pt.crosstalk(size)["left"]}
        return pt.crosstalk(size, wall.crosstalk)
    raise PatternUsageError(f"--kind must be one of {', '.join(KIND_CHOICES)}, got {kind!r}")


def _curved_grid(wall: Wall, size: tuple[int, int], region) -> np.ndarray:
    """A curved wall's grid in its surface's coordinates (:func:`cave.geometry.curved.surface_grid`)."""
    from cave.geometry.curved import surface_grid

    assert wall.surface is not None
    return surface_grid(wall.surface, size, region)


def _regions_image(wall: Wall, size: tuple[int, int], region) -> np.ndarray:
    """The ``regions`` pattern of the whole wall, cropped to ``region`` at ``size`` pixels."""
    x0, y0, x1, y1 = region
    w, h = size
    full_w, full_h = max(1, round(w / (x1 - x0))), max(1, round(h / (y1 - y0)))
    rects = [(round(a * full_w), round((1 - d) * full_h), round((c - a) * full_w), round((d - b) * full_h))
             for _, (a, b, c, d), _ in _outputs(wall)] or [(0, 0, full_w, full_h)]  # fmt: skip
    img = pt.regions((full_w, full_h), rects)
    left, top = round(x0 * full_w), round((1 - y1) * full_h)
    crop = img[top : top + h, left : left + w]
    if crop.shape[:2] != (h, w):  # rounding at the far edge: pad with its last row or column
        crop = np.pad(crop, ((0, h - crop.shape[0]), (0, w - crop.shape[1]), (0, 0)), mode="edge")
    return crop


def prewarp(img: np.ndarray, to_image: np.ndarray) -> np.ndarray:
    """``img`` (rows top down) as a folded output shows it: each output pixel takes the image pixel
    at ``to_image`` of it (nearest; black outside the image), like a render in output pixels."""
    from cave.projectors import apply_homography

    h, w = img.shape[:2]
    u, v = np.meshgrid((np.arange(w) + 0.5) / w, 1.0 - (np.arange(h) + 0.5) / h)
    st = apply_homography(np.asarray(to_image, dtype=np.float64), np.stack([u, v], axis=-1))
    inside = np.isfinite(st).all(axis=-1) & (st >= 0).all(axis=-1) & (st <= 1).all(axis=-1)
    st = np.nan_to_num(st)
    cols = np.clip((st[..., 0] * w).astype(int), 0, w - 1)
    rows = np.clip(((1.0 - st[..., 1]) * h).astype(int), 0, h - 1)
    out = img[rows, cols]
    out[~inside] = 0
    return out


def view_images(wall: Wall, kind: str, views: dict, plans: dict) -> dict[str, np.ndarray]:
    """The pattern image of each of a window's views (by view key), for its output's region.

    A view whose keystone is folded into its projection is shown without resampling, so its image
    is drawn here in output pixels (:func:`prewarp`), as the renderer would render it.
    """
    out = {}
    for key, view in views.items():
        plan = plans.get(getattr(view, "output", ""))
        region = plan.region if plan is not None else (0.0, 0.0, 1.0, 1.0)
        img = eye_images(wall, kind, tuple(view.size), region)[str(view.eye)]
        if getattr(view, "folded", False) and plan is not None and plan.to_image is not None:
            img = prewarp(img, plan.to_image)
        out[key] = img
    return out


def window_images(wall: Wall, kind: str, parity: int) -> dict[str, np.ndarray]:
    """The wall's window (draw buffer -> image) at ``parity`` as the stereo table lays out the eyes."""
    w, h = wall.resolution
    sizes = stereo.eye_sizes(wall.stereo, (w, h))
    by_eye = {str(e): eye_images(wall, kind, sizes[e])[str(e)] for e in sizes}
    out: dict[str, np.ndarray] = {}
    for p in stereo.passes(wall.stereo, (w, h), parity, wall.swap_eyes):
        x, y, vw, vh = p.viewport
        img = out.setdefault(p.draw_buffer, np.zeros((h, w, 3), np.uint8))
        img[h - y - vh : h - y, x : x + vw] = by_eye[str(p.eye)]
    return out


class Progress:
    """How far a job of planned steps is: one line per step on ``stream`` (stderr), with the
    seconds so far and an estimate of those left.

    ``plan``: (label, group, weight) per step, in order; a step's weight is the work it does
    (pixels). The estimate takes each group's own seconds per weight once a step of it is done
    (a crosstalk pattern costs more per pixel than a grid), else the average of the steps done."""

    def __init__(self, plan: list[tuple[str, str, float]], clock: Callable[[], float] = time.monotonic,
                 stream: IO[str] | None = None):  # fmt: skip
        self.plan, self.clock, self.stream = list(plan), clock, stream
        self.started = self.last = clock()
        self.count = 0
        self.spent: dict[str, list[float]] = {}  # group -> [seconds, weight] done

    def left(self) -> float:
        """Seconds left, estimated (nan before the first step)."""
        seconds = sum(s for s, _ in self.spent.values())
        weight = sum(w for _, w in self.spent.values())
        if weight <= 0:
            return math.nan
        rate = {g: s / w for g, (s, w) in self.spent.items() if w > 0}
        return sum(w * rate.get(g, seconds / weight) for _, g, w in self.plan[self.count :])

    def step(self) -> None:
        """The next planned step is done."""
        now = self.clock()
        label, group, weight = self.plan[self.count]
        spent = self.spent.setdefault(group, [0.0, 0.0])
        spent[0] += now - self.last
        spent[1] += weight
        self.last, self.count = now, self.count + 1
        print(f"cave pattern: {label} done ({self.count} of {len(self.plan)}), {now - self.started:.0f} s, "
              f"about {self.left():.0f} s left", file=self.stream or sys.stderr, flush=True)  # fmt: skip


def step_pixels(wall: Wall) -> int:
    """Pixels one kind of pattern makes for ``wall``: its eyes, its window at both parities, its outputs."""
    w, h = wall.resolution
    eyes = sum(a * b for a, b in stereo.eye_sizes(wall.stereo, (w, h)).values())
    buffers = {p.draw_buffer for p in stereo.passes(wall.stereo, (w, h), 0, wall.swap_eyes)}
    return eyes + 2 * w * h * len(buffers) + sum(
        r[0] * r[1] * len(wall.eyes) for _, _, r in _outputs(wall))


def pattern_plan(walls: list[Wall], kinds: list[str]) -> list[tuple[str, str, float]]:
    """The steps of :func:`write_pngs` for :class:`Progress`: (``"<wall> <kind>"``, kind, pixels)."""
    return [(f"{w.name} {kind}", kind, float(step_pixels(w))) for w in walls for kind in kinds]


def write_pngs(config: Config, walls: list[Wall], kinds: list[str], out: Path,
               progress: Progress | None = None) -> list[Path]:  # fmt: skip
    """Every PNG of ``kinds`` for ``walls`` into ``out``; ``progress`` (planned as
    :func:`pattern_plan`) hears of each wall and kind."""
    from PIL import Image

    out.mkdir(parents=True, exist_ok=True)
    written = []

    def save(img: np.ndarray, name: str) -> None:
        path = out / name
        Image.fromarray(img).save(path)
        written.append(path)

    for wall in walls:
        sizes = stereo.eye_sizes(wall.stereo, wall.resolution)
        for kind in kinds:
            for eye, size in sizes.items():
                save(eye_images(wall, kind, size)[str(eye)], f"{wall.name}_{kind}_{eye}.png")
            for parity in (0, 1):
                for buffer, img in window_images(wall, kind, parity).items():
                    save(img, f"{wall.name}_{kind}_window{parity}_{buffer}.png")
            if kind != "regions":
                for name, region, res in _outputs(wall):
                    for e, img in eye_images(wall, kind, res, region).items():
                        save(img, f"{wall.name}.{name}_{kind}_{e}.png")
            if progress is not None:
                progress.step()
    return written


def show_on_window(wall: Wall, kinds: list[str], seconds: float, cycles: int) -> int:
    """Show each kind for ``seconds`` on the wall's window, the parity alternating every frame."""
    from wall_node.gl.targets import OffscreenTarget
    from wall_node.local import window_output

    window = window_output(wall)
    eyes = tuple(str(e) for e in wall.eyes)
    views = window.views(eyes)  # by view key: the eye, or an output's eye
    plans = {p.name: p for p in getattr(window, "plans", ())}
    targets = {key: OffscreenTarget(window.ctx, v.size, 0) for key, v in views.items()}
    frames = 0
    try:
        for _ in range(cycles):
            for kind in kinds:
                for key, rgb in view_images(wall, kind, views, plans).items():
                    rgba = np.concatenate([rgb, np.full(rgb.shape[:2] + (1,), 255, np.uint8)], axis=2)
                    targets[key].texture.write(np.ascontiguousarray(rgba[::-1]).tobytes())
                print(f"wall {wall.name}: pattern {kind}", flush=True)
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    parity = frames % 2
                    shown = window.eyes_shown(eyes, parity)
                    window.show({k: t for k, t in targets.items() if str(views[k].eye) in shown}, parity)
                    window.present(frames)
                    frames += 1
    finally:
        for t in targets.values():
            t.release()
        window.close()
    return 0


def export_mpcdi(walls: list[Wall], folder: Path) -> int:
    """Each wall with outputs as ``folder/<wall>.mpcdi`` (:func:`cave.projectors.write_package`)."""
    from cave.projectors import WarpError, write_package
    from wall_node.gl.present import read_blend_image

    walls = [w for w in walls if w.outputs]
    if not walls:
        print("error: --export-mpcdi: no wall has outputs (a package holds a wall's projector outputs)", file=sys.stderr)
        return 2
    folder.mkdir(parents=True, exist_ok=True)
    for wall in walls:
        path = folder / f"{wall.name}.mpcdi"
        try:
            ids = write_package(path, wall, read_image=read_blend_image)
        except WarpError as exc:
            print(f"error: --export-mpcdi: wall {wall.name}: {exc}", file=sys.stderr)
            return 2
        print(f"{path}  (regions {', '.join(ids)})")
    return 0


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    config = load_config_or_report(a.config)
    if config is None:
        return 2
    try:
        walls = [config.wall(a.wall)] if a.wall else list(config.walls)
    except CaveError as exc:
        print(f"error: --wall: {exc}", file=sys.stderr)
        return 2
    if a.export_mpcdi:
        return export_mpcdi(walls, Path(a.export_mpcdi))
    kinds = list(pt.KINDS) if a.kind == "all" else [a.kind]
    if a.window:
        if len(walls) != 1:
            print("error: --window shows one wall's window: name it with --wall", file=sys.stderr)
            return 2
        return show_on_window(walls[0], kinds, a.seconds, a.cycles)
    if not a.out:
        print("error: --out is required (a folder for the PNG files), or use --window", file=sys.stderr)
        return 2
    plan = pattern_plan(walls, kinds)
    print(f"cave pattern: {len(walls)} wall{'s' if len(walls) != 1 else ''} x {len(kinds)} kind"
          f"{'s' if len(kinds) != 1 else ''} into {a.out} ({sum(w for _, _, w in plan) / 1e6:.0f} Mpixels; "
          "a line per wall and kind)", file=sys.stderr, flush=True)  # fmt: skip
    for path in write_pngs(config, walls, kinds, Path(a.out), Progress(plan)):
        print(path)
    return 0
