"""cave: the shared core of a CAVE cluster renderer with emphasised metallic highlights.

Pure numpy (plus PyYAML for the configuration and trimesh for mesh files and topology): no GL,
no sockets, no serial ports. The parts that touch hardware live in ``master``, ``wall_node``
and ``tracking``. Conventions (CAVE frame, quaternion order, column vectors) are stated once in
:mod:`cave.geometry.screens`, :mod:`cave.geometry.poses` and :mod:`cave.geometry.projection`.
"""

__version__ = "0.1.0"
