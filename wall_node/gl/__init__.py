"""The moderngl wall renderer, split by concept.

``context`` (EGL), ``scene`` (GPU meshes and programs), ``eye`` (one eye's two-pass draw),
``targets`` (offscreen eye images), ``window`` (glfw, stereo), ``renderer`` (GLRenderer).
"""

from wall_node.gl.context import standalone_context
from wall_node.gl.renderer import GLRenderer, make_gl_renderer  # noqa: F401
from wall_node.gl.window import WindowOutput

__all__ = ["GLRenderer", "WindowOutput", "make_gl_renderer", "standalone_context"]
