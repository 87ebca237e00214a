"""wall_node: one process per projection wall (``cave wall NAME``, on its render host).

For each FRAME it computes its screen's off-axis frusta, which objects each eye sees and the
highlight classification (the paper's §2.2), renders both eyes with the emphasis, answers READY
with its digests and presents on SWAP. A wall may start, stop or restart at any time: each FRAME
carries everything it needs.

* :mod:`wall_node.main`: ``cave wall``'s start-up (``run(args) -> int``; its command line is :mod:`tools.roles`).
* :mod:`wall_node.node`: :class:`~wall_node.node.WallNode`, FRAME -> compute -> READY -> present.
* :mod:`wall_node.compute`: :class:`~wall_node.compute.WallComputer` and ``load_scene``
  (frusta, visibility, classification; no GL).
* :mod:`wall_node.local`: :class:`~wall_node.local.LocalWall`, a wall's stack (computer,
  renderer, output, application host) assembled in one place for ``cave wall`` and every tool
  that draws.
* :mod:`wall_node.renderer`: the ``Renderer`` protocol and the null renderer;
  :mod:`wall_node.gl`: the moderngl renderer, its outputs, windows and stereo table.
* :mod:`wall_node.host`: the MSAA policy, BLAS threads, heap release;
  :mod:`wall_node.app_host`: the application's wall side; :mod:`wall_node.shaders`: GLSL
  sources; :mod:`wall_node.fuzz`: extreme FRAMEs through the compute.

Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): ``cave`` and ``cluster`` only; never
``master`` (the two meet only on the wire), ``tracking`` or ``tools``; no zmq or serial ports.
"""
