"""wall_node.gl: the moderngl wall renderer (OpenGL 3.3 core; 4.3 for the GPU classification).

The main entry point is :class:`~wall_node.gl.renderer.GLRenderer` (a wall's eyes into
targets, then post passes, then an output), made by :mod:`wall_node.local` for ``cave wall`` and
every tool that draws; :func:`~wall_node.gl.context.standalone_context` opens the EGL context.
Split by concept:

* ``context`` (the EGL context, the parking framebuffer), ``scene`` (GPU meshes, programs, class
  textures), ``eye`` (one eye's plain and emphasis passes), ``targets`` (MSAA eye targets),
  ``depth`` (reversed-Z float depth where the GL allows), ``flush`` (``glFlush``),
  ``classify`` (the exact classification on the GPU), ``app_draw`` (an application's meshes
  through the same passes, the overlay).
* ``post`` and ``crosstalk`` (the screen protector grid and the crosstalk pass between render and
  output), ``present`` (an output's final pass: warp, blend, colour), ``outputs`` (offscreen,
  PNG), ``window`` (glfw: each output's viewport by the stereo table, swap), ``swapgroup``
  (GLX_NV_swap_group through ctypes), ``stereo`` (pure, no GL: mode x size x parity -> passes).

The names below are imported on first use, so ``wall_node.gl.stereo`` loads without moderngl.
Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): ``cave``, ``cluster`` and ``wall_node``;
never ``master``, ``tracking`` or ``tools``; no zmq or serial ports.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from wall_node.gl.context import DisplayError, standalone_context
    from wall_node.gl.outputs import OffscreenOutput, Output, PngOutput
    from wall_node.gl.renderer import GLRenderer
    from wall_node.gl.window import WindowOutput

_EXPORTS = {
    "DisplayError": "context",
    "standalone_context": "context",
    "OffscreenOutput": "outputs",
    "Output": "outputs",
    "PngOutput": "outputs",
    "GLRenderer": "renderer",
    "WindowOutput": "window",
}
__all__ = ["DisplayError", "GLRenderer", "OffscreenOutput", "Output", "PngOutput", "WindowOutput",
           "standalone_context"]  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"wall_node.gl.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'wall_node.gl' has no attribute {name!r}")
