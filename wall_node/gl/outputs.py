"""Outputs: where a wall's eye images go once the renderer has drawn them into targets.

The renderer always draws each eye into an offscreen target (``wall_node.gl.targets``); an
output says how big each target is and which eyes a frame needs, then presents them:

* :class:`OffscreenOutput`: keeps them for reading back (``cave render``, tests, benchmarks);
* :class:`PngOutput`: also writes every K-th presented frame as ``frame<N>_<eye>.png``;
* :class:`ProjectorOutputs`: a wall shown by several projector outputs (``walls[].outputs``),
  headless: each output renders its own region of the wall (its own off-axis frustum, the wall's
  projection cropped: :func:`cave.projectors.crop_matrix`) and draws it through its warp, blend and
  colour (:mod:`wall_node.gl.present`) into its own framebuffer, read back per output and eye or
  written as ``frame<N>_<output>_<eye>.png``;
* :class:`wall_node.gl.window.WindowOutput`: draws them by the stereo table into the wall's
  window, each output in its viewport, or into the output's own window (``monitor``/``window``).

An output may say which images it wants drawn with :meth:`views` (key -> :class:`View`: eye, size,
crop); one without it gets one image per eye of :meth:`target_sizes` (:func:`views_of`).
Sizes are (width, height) in pixels; ``parity`` is the master's frame parity (0 or 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import moderngl
import numpy as np

from cave.errors import CaveError
from cave.projectors import OutputPlan, crop_matrix, plan_outputs
from wall_node.gl.context import park
from wall_node.gl.present import OutputPass, fold_matrix, foldable_keystone
from wall_node.gl.targets import OffscreenTarget


class OutputError(CaveError, ValueError):
    """An output asked for something it cannot hold (an empty image size)."""


class Output(Protocol):
    """What :class:`wall_node.gl.renderer.GLRenderer` asks of an output."""

    @property
    def ctx(self) -> moderngl.Context | None: ...  # a window brings its own; None: any context will do

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]: ...

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]: ...

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None: ...

    def present(self, number: int) -> None: ...

    def waiting(self, text: str) -> None: ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class View:
    """One image the renderer draws: an eye, at a size, with the wall's projection cropped."""

    eye: str
    size: tuple[int, int]
    crop: np.ndarray | None = None  # 4x4 clip-space crop (cave.projectors.crop_matrix); None = the whole wall
    output: str = ""  # the projector output it is for ("" = the wall's one output)
    folded: bool = False  # the crop holds the output's keystone (wall_node.gl.present.fold_matrix)

    def apply(self, ev: Any) -> Any:
        """The eye view with this view's projection (the off-axis frustum of its region)."""
        return ev if self.crop is None else replace(ev, projection=self.crop @ ev.projection)


def views_of(output: Any, eyes: tuple[str, ...]) -> dict[str, View]:
    """The images ``output`` wants drawn, by key: its :meth:`views`, else one per eye."""
    views = getattr(output, "views", None)
    if views is not None:
        return views(eyes)
    sizes = output.target_sizes(eyes)
    return {eye: View(eye, tuple(sizes[eye])) for eye in eyes}


def view_key(output: str, eye: str) -> str:
    """The key of an output's eye image: ``<output>/<eye>``."""
    return f"{output}/{eye}"


def output_views(plans: tuple[OutputPlan, ...], sizes: Mapping[tuple[str, str], tuple[int, int]],
                 fold: bool = True) -> dict[str, View]:  # fmt: skip
    """One view per output and eye (``sizes[(output, eye)]``), each cropped to its output's region.

    ``fold``: a keystone that can be folded (:func:`wall_node.gl.present.foldable_keystone`) goes
    into the view's projection, so the eye is rendered in output pixels and needs no resampling.
    """
    out = {}
    for plan in plans:
        crop = None if plan.region == (0.0, 0.0, 1.0, 1.0) else crop_matrix(plan.region)
        h = foldable_keystone(plan) if fold else None
        if h is not None:
            crop = fold_matrix(h) @ (np.eye(4) if crop is None else crop)
        for (name, eye), size in sizes.items():
            if name == plan.name:
                out[view_key(name, eye)] = View(eye, (size[0], size[1]), crop, name, h is not None)
    return out


class OffscreenOutput:
    """Every eye at one size, every frame; the images stay in the targets for reading back."""

    ctx: moderngl.Context | None = None

    def __init__(self, size: tuple[int, int]):
        w, h = (int(v) for v in size)
        if w < 1 or h < 1:
            raise OutputError(f"image size must be at least 1x1 pixels, got {w}x{h}")
        self.size = (w, h)
        self.shown: Mapping[str, OffscreenTarget] = {}

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        return {eye: self.size for eye in eyes}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        return eyes

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        self.shown = targets

    def present(self, number: int) -> None:
        pass

    def waiting(self, text: str) -> None:
        pass

    def close(self) -> None:
        self.shown = {}


class PngOutput(OffscreenOutput):
    """Writes the eyes of every ``every``-th presented frame to ``folder/frame<N>_<eye>.png``."""

    def __init__(self, folder: str | Path, size: tuple[int, int], every: int = 1):
        super().__init__(size)
        self.folder, self.every = Path(folder), max(1, every)

    def present(self, number: int) -> None:
        if self.shown and number % self.every == 0:
            self.write(number)

    def write(self, number: int) -> list[Path]:
        """Write the last shown eyes as frame ``number``; returns the paths written."""
        from PIL import Image

        self.folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for eye, target in self.shown.items():
            path = self.folder / f"frame{number:06d}_{eye}.png"
            Image.fromarray(target.read()).save(path, compress_level=1)
            paths.append(path)
        return paths


class ProjectorOutputs:
    """A wall's projector outputs, headless: per output, its region rendered and presented.

    ``scale`` multiplies every output's size (``cave wall --resolution``); ``folder`` (optional)
    receives every ``every``-th presented frame as ``frame<N>_<output>_<eye>.png``; ``fold``:
    keystones go into the projection where they can (:func:`output_views`), else a warp pass.
    """

    ctx: moderngl.Context | None = None

    def __init__(self, wall: Any, scale: tuple[float, float] = (1.0, 1.0), folder: str | Path | None = None,
                 every: int = 1, fold: bool = True):  # fmt: skip
        self.wall, self.plans, self.fold = wall, plan_outputs(wall, scale), fold
        self.folder, self.every = (Path(folder) if folder else None), max(1, every)
        self.size = self.plans[0].size  # for describe_output: the first output's size
        self._passes: dict[str, OutputPass] = {}
        self._fbos: dict[str, moderngl.Framebuffer] = {}
        self.shown: dict[str, tuple[str, str]] = {}  # key -> (output, eye) shown last

    # ------------------------------------------------------------------ the output seam
    def views(self, eyes: tuple[str, ...]) -> dict[str, View]:
        return output_views(self.plans, {(p.name, eye): p.size for p in self.plans for eye in eyes}, self.fold)

    def target_sizes(self, eyes: tuple[str, ...]) -> dict[str, tuple[int, int]]:
        return {key: v.size for key, v in self.views(eyes).items()}

    def eyes_shown(self, eyes: tuple[str, ...], parity: int) -> tuple[str, ...]:
        return eyes

    def show(self, targets: Mapping[str, OffscreenTarget], parity: int) -> None:
        plans = {p.name: p for p in self.plans}
        for key, target in targets.items():
            name, eye = key.split("/", 1)
            plan = plans[name]
            ctx = target.ctx
            if key not in self._passes:
                folded = self.views((eye,))[key].folded
                self._passes[key] = OutputPass(ctx, plan, target.size, folded)
                tex = ctx.texture(plan.size, 4)
                self._fbos[key] = ctx.framebuffer(color_attachments=[tex])
            fbo = self._fbos[key]
            fbo.use()
            self._passes[key].draw(target.texture, (0, 0, *plan.size), target.resolved)
            self.shown[key] = (name, eye)

    def image(self, output: str, eye: str, components: int = 3) -> np.ndarray:
        """The last presented image of one output and eye, rows top to bottom, uint8."""
        fbo = self._fbos[view_key(output, eye)]
        w, h = fbo.size
        data = fbo.read(components=components)
        return np.frombuffer(data, np.uint8).reshape(h, w, components)[::-1].copy()

    def present(self, number: int) -> None:
        if self.folder is not None and self.shown and number % self.every == 0:
            self.write(number)

    def write(self, number: int) -> list[Path]:
        """Write the last presented images as frame ``number``; returns the paths written."""
        from PIL import Image

        assert self.folder is not None
        self.folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for name, eye in self.shown.values():
            path = self.folder / f"frame{number:06d}_{name}_{eye}.png"
            Image.fromarray(self.image(name, eye)).save(path, compress_level=1)
            paths.append(path)
        return paths

    def waiting(self, text: str) -> None:
        pass

    def close(self) -> None:
        for key, fbo in self._fbos.items():
            park(fbo.ctx)
            for a in fbo.color_attachments:
                a.release()
            fbo.release()
            self._passes[key].release()
        self._fbos, self._passes, self.shown = {}, {}, {}


def headless_output(wall: Any, size: tuple[int, int] | None = None, folder: str | Path | None = None,
                    every: int = 1) -> Output:  # fmt: skip
    """The headless output of a wall: offscreen (PNG files into ``folder``), or its projector outputs.

    ``size`` overrides the wall's resolution (the outputs' sizes scale with it).
    """
    if not wall.outputs:
        size = size or tuple(wall.resolution)
        return PngOutput(folder, size, every) if folder else OffscreenOutput(size)
    scale = (1.0, 1.0) if size is None else (size[0] / wall.resolution[0], size[1] / wall.resolution[1])
    return ProjectorOutputs(wall, scale, folder, every)
