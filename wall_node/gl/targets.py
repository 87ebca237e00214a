"""Offscreen eye targets: a multisampled framebuffer resolved into a single-sample one.

Images read back are RGB(A) uint8, rows top to bottom (GL's rows go bottom-up).
"""

from __future__ import annotations

import moderngl
import numpy as np

from wall_node.gl.context import park


class OffscreenTarget:
    """A multisampled framebuffer resolved into a single-sample one for reading back."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int):
        self.ctx, self.size = ctx, size
        samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self.resolved = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4)],
                                        depth_attachment=ctx.depth_renderbuffer(size))  # fmt: skip
        self.multi = None
        if samples:
            self.multi = ctx.framebuffer(color_attachments=[ctx.renderbuffer(size, 4, samples=samples)],
                                         depth_attachment=ctx.depth_renderbuffer(size, samples=samples))  # fmt: skip

    def begin(self, background) -> None:
        fbo = self.multi or self.resolved
        fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        fbo.clear(*background, 1.0, depth=1.0)

    def finish(self) -> None:
        if self.multi is not None:
            self.ctx.copy_framebuffer(self.resolved, self.multi)

    def read(self, components: int = 3) -> np.ndarray:
        data = self.resolved.read(components=components)
        img = np.frombuffer(data, np.uint8).reshape(self.size[1], self.size[0], components)
        return img[::-1].copy()  # GL rows go bottom-up

    def release(self) -> None:
        park(self.ctx)
        for fbo in (self.resolved, self.multi):
            if fbo is not None:
                for a in (*fbo.color_attachments, fbo.depth_attachment):
                    a.release()
                fbo.release()
