"""The headless OpenGL context (EGL) and the parking framebuffer of a context."""

from __future__ import annotations

import moderngl


def standalone_context() -> moderngl.Context:
    """A headless OpenGL 3.3+ context through EGL (Mesa llvmpipe is enough)."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception as exc:  # moderngl raises plain Exception when EGL is missing
        raise RuntimeError(f"cannot create a headless OpenGL context through EGL: {exc}") from None


_PARKING: dict[int, moderngl.Framebuffer] = {}


def park(ctx: moderngl.Context) -> None:
    """Bind a tiny framebuffer kept for this purpose before releasing the one in use.

    A standalone context has no default framebuffer, and moderngl restores the binding it found
    when it creates the next framebuffer: had that one been released, GL reports an error.
    """
    fbo = _PARKING.get(id(ctx))
    if fbo is None:
        fbo = _PARKING[id(ctx)] = ctx.framebuffer(color_attachments=[ctx.renderbuffer((1, 1))])
    fbo.use()


