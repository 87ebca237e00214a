"""The eye targets' depth: reversed-Z in a float32 buffer with no far plane, where the GL allows.

Today's GPUs and llvmpipe (GL 4.5, or ``GL_ARB_clip_control``) draw every eye with:

* a ``GL_DEPTH_COMPONENT32F`` depth buffer (:func:`float_depth_renderbuffer`),
* ``glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)`` while an eye is drawn (:meth:`DepthMode.begin`
  / :meth:`DepthMode.end`: set and put back around each eye, so other passes on the same context,
  which draw in GL's default [-1, 1] depth, are untouched),
* the projection's depth row from :func:`cave.geometry.projection.reversed_infinite` (depth =
  ``near / distance``), cleared to 0 and tested with GREATER (GEQUAL for the equal-depth passes).

Floats are dense near 0, so depth keeps about 2^-24 of the distance at 1 mm and at 1e6 m alike
(a fixed-point buffer with ``near / far = 0.05 / 100`` keeps 2^-24 of the *range* near the far
plane, and nothing beyond it). Without clip control (GL < 4.5 without the extension, or no
``glClipControl`` to be found) depth stays GL's usual LESS on [-1, 1], with the depth range
fitted to the visible objects (:func:`cave.geometry.projection.fit_depth_range`, ``EyeView.near/far``),
said once in one log line.

``glClipControl`` is not in moderngl: it is called through ctypes, from glvnd's
``libOpenGL.so.0`` (dispatching to whichever context is current, EGL or GLX) or else from
``eglGetProcAddress``; a mode that does not read back as set is not used.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
from typing import Any

import moderngl

log = logging.getLogger(__name__)

GL_RENDERBUFFER = 0x8D41
GL_DEPTH_COMPONENT32F = 0x8CAC
GL_LOWER_LEFT = 0x8CA1
GL_NEGATIVE_ONE_TO_ONE = 0x935E
GL_ZERO_TO_ONE = 0x935F
GL_CLIP_DEPTH_MODE = 0x935D

_ATTR = "_cave_depth_mode"  # the context's DepthMode, held on the context object (as its parking framebuffer)
_U, _I = ctypes.c_uint, ctypes.c_int


def _functions() -> dict[str, Any] | None:
    """glClipControl, glGetIntegerv, glBindRenderbuffer, glRenderbufferStorageMultisample, or None."""
    types = {
        "glClipControl": ctypes.CFUNCTYPE(None, _U, _U),
        "glGetIntegerv": ctypes.CFUNCTYPE(None, _U, ctypes.POINTER(_I)),
        "glBindRenderbuffer": ctypes.CFUNCTYPE(None, _U, _U),
        "glRenderbufferStorageMultisample": ctypes.CFUNCTYPE(None, _U, _I, _U, _I, _I),
    }
    for lib_name in ("libOpenGL.so.0", "libEGL.so.1"):
        try:
            lib = ctypes.CDLL(lib_name)
        except OSError:
            continue
        out: dict[str, Any] = {}
        for name, proto in types.items():
            address = None
            if lib_name.startswith("libOpenGL"):
                address = ctypes.cast(getattr(lib, name, None) or 0, ctypes.c_void_p).value
            else:
                get = lib.eglGetProcAddress
                get.restype, get.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
                address = get(name.encode())
            if not address:
                break
            out[name] = proto(address)
        else:
            return out
    return None


class DepthMode:
    """How a context draws eye depth (module docstring): ``reversed`` True for reversed-Z float depth."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._gl = _functions() if ctx.version_code >= 450 or "GL_ARB_clip_control" in ctx.extensions else None
        self.reversed = False
        if self._gl is not None:
            self._gl["glClipControl"](GL_LOWER_LEFT, GL_ZERO_TO_ONE)
            ok = self._mode() == GL_ZERO_TO_ONE
            self._gl["glClipControl"](GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE)
            self.reversed = ok and self._mode() == GL_NEGATIVE_ONE_TO_ONE and ctx.error == "GL_NO_ERROR"
        if not self.reversed:
            log.info("this GL (%s) has no usable glClipControl: eye depth is fixed-range, fitted to the visible "
                     "objects per eye and frame", ctx.info.get("GL_RENDERER", "?"))  # fmt: skip

    def _mode(self) -> int:
        value = _I(0)
        assert self._gl is not None
        self._gl["glGetIntegerv"](GL_CLIP_DEPTH_MODE, ctypes.byref(value))
        return value.value

    @property
    def clear_depth(self) -> float:
        return 0.0 if self.reversed else 1.0

    def begin(self) -> None:
        """Before an eye is drawn with a reversed projection: depth on [0, 1]."""
        if self.reversed:
            assert self._gl is not None
            self._gl["glClipControl"](GL_LOWER_LEFT, GL_ZERO_TO_ONE)

    def end(self) -> None:
        """After it: GL's default [-1, 1] again."""
        if self.reversed:
            assert self._gl is not None
            self._gl["glClipControl"](GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE)

    def float_depth(self, rb: moderngl.Renderbuffer, samples: int = 0) -> moderngl.Renderbuffer:
        """``rb`` (a moderngl depth renderbuffer) re-stored as ``GL_DEPTH_COMPONENT32F`` (reversed mode only)."""
        if self.reversed:
            assert self._gl is not None
            self._gl["glBindRenderbuffer"](GL_RENDERBUFFER, rb.glo)
            self._gl["glRenderbufferStorageMultisample"](GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT32F, *rb.size)
            self._gl["glBindRenderbuffer"](GL_RENDERBUFFER, 0)
        return rb


def depth_mode(ctx: moderngl.Context) -> DepthMode:
    """The context's :class:`DepthMode`, made on first use and kept on ``ctx``."""
    mode = getattr(ctx, _ATTR, None)
    if mode is None:
        mode = DepthMode(ctx)
        setattr(ctx, _ATTR, mode)
    return mode


def depth_renderbuffer(ctx: moderngl.Context, size: tuple[int, int], samples: int = 0) -> moderngl.Renderbuffer:
    """A depth renderbuffer for an eye: float32 where the context reverses depth, else moderngl's own."""
    rb = ctx.depth_renderbuffer(size, samples=samples)
    return depth_mode(ctx).float_depth(rb, samples)


def depth_funcs(reversed_z: bool) -> tuple[str, str]:
    """(the main pass's depth test, the equal-depth passes' test)."""
    return (">", ">=") if reversed_z else ("<", "<=")
