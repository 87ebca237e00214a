"""Offscreen eye targets: a multisampled framebuffer resolved into a single-sample one.

Every eye of every wall renders into one of these; an output then presents the resolved image
(read back for PNG files, or drawn into a window by the stereo table). Sizes are (width,
height) in pixels; images read back are RGB(A) uint8, rows top to bottom (GL's rows go
bottom-up); the resolved colour is an RGBA8 texture, nearest-filtered, for the window to draw.
Depth is float32 where the context reverses depth (:mod:`wall_node.gl.depth`).
"""

from __future__ import annotations

import moderngl
import numpy as np

from wall_node.gl.context import park
from wall_node.gl.depth import depth_renderbuffer


class OffscreenTarget:
    """A multisampled framebuffer resolved into a single-sample one for reading back or drawing."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int):
        self.ctx, self.size = ctx, (int(size[0]), int(size[1]))
        size = self.size
        samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.texture = ctx.texture(size, 4)
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        # with samples the resolved image needs no depth: resolving colour only measured 0.55x the time
        # of colour and depth at 1280x1024 on llvmpipe
        self.resolved = ctx.framebuffer(color_attachments=[self.texture],
                                        depth_attachment=None if samples else depth_renderbuffer(ctx, size))  # fmt: skip
        self.multi: moderngl.Framebuffer | None = None
        if samples:
            self.multi = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, samples=samples)],
                                         depth_attachment=depth_renderbuffer(ctx, size, samples))  # fmt: skip

    def begin(self, background: tuple[float, float, float], depth: float = 1.0) -> None:
        """Bind the target, set the viewport to all of it and clear it to ``background`` (RGB 0-1)
        and ``depth`` (0 for a reversed-Z eye: :mod:`wall_node.gl.depth`)."""
        fbo = self.multi or self.resolved
        fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        fbo.clear(*background, 1.0, depth=depth)

    def finish(self) -> None:
        """Resolve the samples into the readable image."""
        if self.multi is not None:
            self.ctx.copy_framebuffer(self.resolved, self.multi)

    def read(self, components: int = 3) -> np.ndarray:
        """The resolved image, rows top to bottom, uint8 with ``components`` channels."""
        data = self.resolved.read(components=components)
        img = np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], components)
        return img[::-1].copy()  # GL rows go bottom-up

    def release(self) -> None:
        park(self.ctx)
        for fbo in (self.resolved, self.multi):
            if fbo is not None:
                for a in (*fbo.color_attachments, fbo.depth_attachment):
                    if a is not None:
                        a.release()
                fbo.release()


def decode_face_ids(rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(object, face) index images from a face-id pass's RGBA (the face + 1 in r, g, b, the object
    + 1 in a; :data:`wall_node.shaders` FACE_ID): -1 where no object."""
    rgba = rgba.astype(np.int64)
    face = rgba[..., 0] | (rgba[..., 1] << 8) | (rgba[..., 2] << 16)
    return np.where(face > 0, rgba[..., 3] - 1, -1), face - 1
