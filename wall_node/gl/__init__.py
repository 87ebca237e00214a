"""The moderngl wall renderer, split by concept.

``context`` (the EGL context, the parking framebuffer), ``scene`` (GPU meshes, programs, class
textures), ``eye`` (one eye's plain and emphasis passes), ``targets`` (offscreen eye images),
``stereo`` (pure, no GL: mode x size x parity -> passes), ``outputs`` (offscreen, PNG),
``window`` (glfw: the stereo passes, swap), ``renderer`` (GLRenderer: eyes into targets, then an
output). The names below are imported on first use, so ``wall_node.gl.stereo`` loads without
moderngl.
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
