"""``glFlush`` for moderngl, which has only ``finish`` (glFinish, which waits).

A flush hands what has been drawn so far to the rasteriser without waiting for it: on Mesa's
llvmpipe (22.x) the calling thread bins triangles (vertex shading, setup) while its worker threads
rasterise the scenes already flushed, so flushing a long draw in parts overlaps the two, and
Python work after a flush (a classification) overlaps the rasterisation of what came before it.

The entry point comes from the GL dispatch library of the process (libglvnd's ``libOpenGL`` or
``libGL``), which dispatches to the context current on the calling thread (EGL or GLX alike).
Without either library :func:`flush` does nothing: correct, only without the overlap.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable


def _load() -> Callable[[], None]:
    for name in ("libOpenGL.so.0", "libGL.so.1", ctypes.util.find_library("OpenGL"), ctypes.util.find_library("GL")):
        if not name:
            continue
        try:
            fn = ctypes.CDLL(name).glFlush
        except (OSError, AttributeError):
            continue
        fn.restype, fn.argtypes = None, []
        return fn
    return lambda: None


flush: Callable[[], None] = _load()
