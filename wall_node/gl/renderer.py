"""GLRenderer: the wall renderer behind :class:`wall_node.renderer.Renderer`.

One path for every wall: each eye the frame needs is drawn (off-axis, with the emphasised
highlight: ``wall_node.gl.eye``; reversed-Z float depth with no far plane where the GL allows:
``wall_node.gl.depth``) into its own offscreen target (multisampled, then resolved:
``wall_node.gl.targets``); an *output* (``wall_node.gl.outputs``, ``wall_node.gl.window``) then
presents the targets: kept for reading back, written as PNG files, or copied into a window by the
wall's stereo table (``wall_node.gl.stereo``). :meth:`GLRenderer.render` draws (before READY),
:meth:`GLRenderer.present` shows (on SWAP). The statistics overlay (``render.overlay``, ``cave
run --overlay``, the window's O key: :mod:`wall_node.overlay`) is drawn over the images last,
and each frame's GL completion is timed (:mod:`wall_node.gl.stats_overlay`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import moderngl
import numpy as np

from cave.config import Config, Wall
from cave.errors import CaveError
from cave.geometry.projection import reversed_infinite, with_depth_range
from wall_node.compute import EyeView, SceneItem, WallFrame
from wall_node.gl import swapgroup
from wall_node.gl.app_draw import release_app_host
from wall_node.gl.context import standalone_context
from wall_node.gl.depth import depth_mode
from wall_node.gl.eye import EyeRenderer
from wall_node.gl.outputs import OffscreenOutput, Output, views_of
from wall_node.gl.post import EyePost
from wall_node.gl.scene import GLScene
from wall_node.gl.stats_overlay import FrameTimer, StatsOverlay
from wall_node.gl.targets import OffscreenTarget, decode_face_ids
from wall_node.host import configured_msaa


class RendererSetupError(CaveError, ValueError):
    """GLRenderer's arguments contradict each other."""


class GLRenderer:
    """Draws a wall's eyes into targets and presents them through an output.

    ``output`` defaults to an :class:`OffscreenOutput` of ``size`` (default: the wall's
    resolution); give one or the other. ``ctx`` defaults to the output's own context (a window)
    or a new headless EGL context. ``msaa`` (samples per pixel of the targets) defaults to
    ``config.render.msaa`` (4 where unset: :mod:`wall_node.host`). ``cull`` False draws closed meshes two-sided too (to compare).
    """

    def __init__(
        self,
        config: Config,
        wall: Wall,
        items: list[SceneItem],
        ctx: moderngl.Context | None = None,
        size: tuple[int, int] | None = None,
        msaa: int | None = None,
        output: Output | None = None,
        per_vertex: bool = False,
        emphasis: bool = True,
        cull: bool = True,
    ):
        if output is not None and size is not None:
            raise RendererSetupError(f"wall {wall.name}: give the image size to the output, not to the renderer")
        self.config, self.wall, self.items = config, wall, items
        self.output: Output = output if output is not None else OffscreenOutput(size or wall.resolution)
        own = self.output.ctx
        if ctx is not None and own is not None and ctx is not own:
            raise RendererSetupError(f"wall {wall.name}: the output draws in its own GL context, not in ctx")
        self.ctx = ctx or own or standalone_context()
        self.msaa = configured_msaa(config.render.msaa) if msaa is None else msaa
        self.depth = depth_mode(self.ctx)  # reversed-Z float depth where the GL allows (wall_node.gl.depth)
        self.scene = GLScene(self.ctx, items)
        self.eye_renderer = EyeRenderer(config, self.scene, items, per_vertex, emphasis, cull)
        eyes = tuple(wall.eyes)
        self.eyes = eyes
        self.views = views_of(self.output, eyes)  # key -> View(eye, size, crop); key == eye for one output
        self.targets = {key: OffscreenTarget(self.ctx, v.size, self.msaa) for key, v in self.views.items()}
        self.last: WallFrame | None = None
        self.eye_passes = 0
        self.post = EyePost(self.ctx, config, wall)  # screen protector, crosstalk (wall_node.gl.post)
        self.swap_lock = swapgroup.attach(self.output, wall.name, config.cluster.swap_group, config.cluster.swap_barrier)
        self.per_vertex, self.emphasis, self.cull = per_vertex, emphasis, cull
        self.app_host: Any = None  # the application's wall side (attach_app); None: the built-in scene only
        self.app_meshes: Any = None
        self.overlay: Any = None
        self._scene_drawn = False  # whether this frame's application drew the walls.yaml scene
        self.overlay_on = config.render.overlay  # the statistics overlay (the window's O key flips it)
        self.overlay_stats: Any = None  # wall_node.overlay.OverlayStats of the frame drawn next (the node's)
        self._stats_overlay: StatsOverlay | None = None
        self.timer = FrameTimer(self.ctx)  # GL_TIMESTAMP of each frame's completion
        self.classifier = None  # highlight.classify: gpu (wall_node.gl.classify)
        if config.highlight.classify == "gpu":
            from wall_node.gl.classify import EyeClassifier

            self.classifier = EyeClassifier(self.ctx, config, items, wall.name, per_vertex, samples=self.msaa)

    def attach_app(self, host: Any) -> None:
        """Run an application's wall side here (:class:`wall_node.app_host.WallAppHost`): its
        ``gl_setup`` now, its ``draw`` and ``overlay`` per eye, its ``gl_cleanup`` at close."""
        from wall_node.gl.app_draw import attach_app_host

        attach_app_host(self, host, self.per_vertex, self.emphasis, self.cull)

    def set_darkening(self, name: str, fraction: float | None) -> None:
        """Change a walls.yaml object's neighbour darkening (None: walls.yaml's own)."""
        from wall_node.gl.app_draw import set_item_darkening

        set_item_darkening(self.items, self.config, self.wall.name, name, fraction, RendererSetupError)
    def _draw_eye(self, wf: WallFrame, view, size: tuple[int, int]) -> None:
        host = self.app_host
        if host is None:
            self.eye_renderer.draw(wf, view)
            return
        from wall_node.gl.app_draw import EyeDraw

        eye = EyeDraw(wf, view, size, lambda: self.eye_renderer.draw(wf, view), self.app_meshes, host.context.state)
        if not host.call("draw", eye) and not eye.scene_drawn:
            self.eye_renderer.draw(wf, view)  # the application's draw failed: the scene is still shown
            eye.scene_drawn = True
        self._scene_drawn = self._scene_drawn or eye.scene_drawn
        if self.overlay is not None:
            self.overlay.size, self.overlay.eye = size, view.eye
            host.call("overlay", self.overlay)

    def depth_view(self, ev: EyeView) -> EyeView:
        """The eye with the depth it is drawn with: reversed-Z from its fitted near plane and no far
        plane (:func:`cave.geometry.projection.reversed_infinite`) where the context reverses depth, else its
        fitted range for a fixed-point buffer (``fixed_near``, ``far``:
        :func:`cave.geometry.projection.with_depth_range`)."""
        if self.depth.reversed:
            return replace(ev, projection=reversed_infinite(ev.projection, ev.near))
        return replace(ev, projection=with_depth_range(ev.projection, ev.fixed_near, ev.far))

    def render(self, wf: WallFrame) -> None:
        """Draw the eyes this frame shows into their targets, then hand them to the output."""
        bg = self.config.scene.background
        parity = self.swap_lock.parity(wf.frame.parity)  # the hardware frame counter's, where one exists
        shown = self.output.eyes_shown(self.eyes, parity)
        self._scene_drawn = False
        for ev in wf.eyes:
            if ev.eye not in shown:
                continue
            ev = self.depth_view(ev)
            keys = [key for key, v in self.views.items() if v.eye == ev.eye]  # one per projector output
            if self.classifier is not None:
                self.classifier.fill(wf, ev, self.targets[keys[0]].size)
            for key in keys:
                target = self.targets[key]
                target.begin(bg, self.depth.clear_depth)
                self._draw_eye(wf, self.views[key].apply(ev), target.size)
                target.finish()
                self.eye_passes += 1
        if self.app_host is not None and not self._scene_drawn:
            for ev in wf.eyes:  # an application that draws no walls.yaml scene: its classification is not needed
                ev.pending.clear()
        shown_targets = {key: self.targets[key] for key, v in self.views.items() if v.eye in shown}
        images = self.post.apply(wf, shown_targets, self.targets, self.views)
        if self.overlay_stats is not None and self.overlay_on != bool(getattr(self.output, "overlay_flips", 0) % 2):
            if self._stats_overlay is None:
                self._stats_overlay = StatsOverlay(self.ctx)
            self._stats_overlay.draw(images.values(), self.overlay_stats)
        self.output.show(images, parity)
        self.last = wf

    def present(self, number: int) -> None:
        self.timer.mark(number)  # after the frame's last command, before the swap
        self.output.present(number)

    def completed_at(self, number: int) -> float | None:
        """When the GL finished drawing frame ``number`` (monotonic s), None without a timer query."""
        return self.timer.completed_at(number)

    def waiting(self, text: str) -> None:
        self.output.waiting(text)

    def image(self, eye: str) -> np.ndarray:
        """The last rendered image of an eye, rows top to bottom, RGB uint8."""
        return self.targets[eye].read()

    def face_ids(self, wf: WallFrame, eye: str) -> tuple[np.ndarray, np.ndarray]:
        """(object, face) index images of an eye: -1 where no object (for tests and analysis)."""
        ev = self.depth_view(next(e for e in wf.eyes if e.eye == eye))
        target = OffscreenTarget(self.ctx, self.targets[eye].size, 0)
        target.begin((0.0, 0.0, 0.0), self.depth.clear_depth)
        self.eye_renderer.draw(wf, ev, face_ids=True)
        rgba = target.read(4)
        target.release()
        return decode_face_ids(rgba)

    def close(self) -> None:
        release_app_host(self)
        for t in self.targets.values():
            t.release()
        if self.classifier is not None:
            self.classifier.release()
        self.post.release()
        if self._stats_overlay is not None:
            self._stats_overlay.release()
        self.timer.release()
        self.scene.release()
        self.swap_lock.leave()
        self.output.close()
