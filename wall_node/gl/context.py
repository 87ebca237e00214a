"""The headless OpenGL context (EGL), the parking framebuffer each context keeps, and typed uniforms."""

from __future__ import annotations

from typing import cast

import moderngl

from cave.errors import CaveError

_PARKING_ATTR = "_cave_parking"  # the parking framebuffer, held on the context object itself


class DisplayError(CaveError, RuntimeError):
    """No OpenGL context or window of the kind asked for (no EGL, no display, no stereo visual)."""


def standalone_context() -> moderngl.Context:
    """A headless OpenGL 3.3+ context through EGL (Mesa llvmpipe is enough)."""
    try:
        # the stubs type ``**settings`` as dicts; moderngl takes backend="egl"
        return moderngl.create_standalone_context(backend="egl", require=330)  # type: ignore[arg-type]
    except Exception as exc:  # moderngl raises plain Exception when EGL is missing
        raise DisplayError(f"cannot create a headless OpenGL context through EGL: {exc}") from None


def parking(ctx: moderngl.Context) -> moderngl.Framebuffer:
    """The context's own 1x1 parking framebuffer, made on first use and kept on ``ctx``.

    Held on the context object, it lives and dies with it: a later context never sees it
    (a table keyed by ``id(ctx)`` could hand a new context a dead one's framebuffer, and kept
    every context it had seen alive).
    """
    fbo = getattr(ctx, _PARKING_ATTR, None)
    if fbo is None:
        fbo = ctx.framebuffer(color_attachments=[ctx.renderbuffer((1, 1))])
        setattr(ctx, _PARKING_ATTR, fbo)
    return fbo


def park(ctx: moderngl.Context) -> None:
    """Bind the context's parking framebuffer before releasing the one in use.

    A standalone context has no default framebuffer, and moderngl restores the binding it found
    when it creates the next framebuffer: had that one been released, GL reports an error.
    """
    parking(ctx).use()


def uniform(prog: moderngl.Program, name: str) -> moderngl.Uniform:
    """``prog[name]`` as the uniform it names (the stubs type a member as any of uniform, uniform
    block, attribute or varying)."""
    return cast(moderngl.Uniform, prog[name])


def largest_image(ctx: moderngl.Context) -> int:
    """The largest width or height (pixels) this context can render an image of."""
    info = ctx.info
    return min(int(info["GL_MAX_TEXTURE_SIZE"]), int(info["GL_MAX_RENDERBUFFER_SIZE"]),
               *(int(v) for v in info["GL_MAX_VIEWPORT_DIMS"]))  # fmt: skip


def desktop_window(title: str, size: tuple[int, int], who: str):
    """(glfw, window): an OpenGL 3.3 core desktop window, its context current, no vsync (the
    caller paces it): ``cave sim``'s and ``cave view --window``'s. ``who`` names the command in
    the :class:`DisplayError` a missing display or a refused window raises."""
    import glfw

    if not glfw.init():
        raise DisplayError(f"{who} needs a display: glfw could not initialise (is DISPLAY set?)")
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    window = glfw.create_window(size[0], size[1], title, None, None)
    if not window:
        glfw.terminate()
        raise DisplayError(f"{who}: the display refused an OpenGL 3.3 window of {size[0]}x{size[1]}")
    glfw.make_context_current(window)
    glfw.swap_interval(0)
    return glfw, window
