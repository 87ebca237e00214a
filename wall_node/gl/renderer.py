"""GLRenderer: the wall renderer behind :class:`wall_node.renderer.Renderer`, headless or window.

Headless (EGL, no display): each eye renders into its own offscreen framebuffer (multisampled,
then resolved) and can be read back or written as PNG. Window (glfw): see ``wall_node.gl.window``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import moderngl
import numpy as np

from cave.config import Config, Wall
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl.context import standalone_context
from wall_node.gl.eye import EyeRenderer
from wall_node.gl.scene import GLScene
from wall_node.gl.targets import OffscreenTarget
from wall_node.gl.window import WindowOutput


class GLRenderer:
    """The wall renderer behind :class:`wall_node.renderer.Renderer` (headless or window)."""

    def __init__(
        self,
        config: Config,
        wall: Wall,
        items: list[SceneItem],
        ctx: moderngl.Context | None = None,
        size: tuple[int, int] | None = None,
        msaa: int | None = None,
        out_dir: str | None = None,
        every: int = 1,
        window=None,
        per_vertex: bool = False,
        emphasis: bool = True,
    ):
        self.config, self.wall, self.items = config, wall, items
        self.window = window
        self.ctx = ctx or (window.ctx if window is not None else standalone_context())
        self.size = size or wall.resolution
        self.msaa = config.render.msaa if msaa is None else msaa
        self.scene = GLScene(self.ctx, items)
        self.eye_renderer = EyeRenderer(config, self.scene, items, per_vertex, emphasis)
        self.out_dir = Path(out_dir) if out_dir else None
        self.every = max(1, every)
        self.targets: dict[str, OffscreenTarget] = {}
        if window is None:
            self.targets = {eye: OffscreenTarget(self.ctx, self.size, self.msaa) for eye in wall.eyes}
        self.last: WallFrame | None = None
        self.eye_passes = 0

    # ------------------------------------------------------------------ drawing
    def render(self, wf: WallFrame) -> None:
        bg = self.config.scene.background
        if self.window is None:
            for ev in wf.eyes:
                target = self.targets[ev.eye]
                target.begin(bg)
                self.eye_renderer.draw(wf, ev)
                target.finish()
                self.eye_passes += 1
        else:
            self.window.draw(self, wf, bg)
        self.last = wf

    def draw_eye_into_viewport(self, wf: WallFrame, ev: EyeView, viewport) -> None:
        self.ctx.viewport = viewport
        self.eye_renderer.draw(wf, ev)
        self.eye_passes += 1

    def image(self, eye: str) -> np.ndarray:
        """The last rendered image of an eye (headless), rows top to bottom, RGB uint8."""
        return self.targets[eye].read()

    def face_ids(self, wf: WallFrame, eye: str) -> np.ndarray:
        """(object, face) index image of an eye: -1 where no object (for tests and analysis)."""
        ev = next(e for e in wf.eyes if e.eye == eye)
        target = OffscreenTarget(self.ctx, self.size, 0)
        target.begin((0.0, 0.0, 0.0))
        self.eye_renderer.draw(wf, ev, face_ids=True)
        rgba = target.read(4).astype(np.int64)
        target.release()
        face = rgba[..., 0] | (rgba[..., 1] << 8) | (rgba[..., 2] << 16)
        obj = rgba[..., 3] - 1
        return np.where(face > 0, obj, -1), face - 1

    def present(self, number: int) -> None:
        if self.window is not None:
            self.window.swap()
            return
        if self.out_dir is not None and self.last is not None and number % self.every == 0:
            self.write_images(number)

    def write_images(self, number: int) -> list[Path]:
        from PIL import Image

        folder = self.out_dir / self.wall.name
        folder.mkdir(parents=True, exist_ok=True)
        paths = []
        for eye in self.targets:
            path = folder / f"frame{number:06d}_{eye}.png"
            Image.fromarray(self.image(eye)).save(path, compress_level=1)
            paths.append(path)
        return paths

    def waiting(self, text: str) -> None:
        if self.window is not None:
            self.window.show_waiting()

    def close(self) -> None:
        for t in self.targets.values():
            t.release()
        self.scene.release()
        if self.window is not None:
            self.window.close()


def make_gl_renderer(args, config: Config, wall: Wall, items: list[SceneItem]) -> GLRenderer:
    """The renderer a ``cave wall`` command line asks for."""
    size = None
    if getattr(args, "resolution", None):
        try:
            w, h = (int(v) for v in args.resolution.lower().split("x"))
            size = (w, h)
        except ValueError:
            raise ValueError(f"--resolution must look like 640x512, got {args.resolution!r}") from None
    window_mode = args.window or (wall.display == "window" and not args.headless)
    if window_mode:
        at = getattr(args, "window_at", None)
        if at:
            try:
                x, y = (int(v) for v in at.split(","))
            except ValueError:
                raise ValueError(f"--window-at must look like 40,60, got {at!r}") from None
            w, h = size or wall.resolution
            wall = replace(wall, window=(x, y, w, h))
        return GLRenderer(config, wall, items, window=WindowOutput(wall, size, msaa=config.render.msaa))
    return GLRenderer(config, wall, items, size=size, out_dir=args.out, every=args.every)
