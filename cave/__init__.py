"""cave: the shared core of a CAVE cluster renderer with emphasised metallic highlights.

Pure numpy (plus PyYAML for the configuration and trimesh for mesh files and topology): no GL,
no sockets, no serial ports. The parts that touch hardware live in ``master``, ``wall_node``
and ``tracking``; every one of them imports this core, which imports none of them.

The core, by concept, one floor per line; a unit imports only the units on the floors below
it (``tests/unit/test_layering.py`` checks it on every import)::

    frame/       app/       study/       the master's frame state | the application API |
       |           |           |         the paper's experiment (§3.3)
    config/        |           |         walls.yaml as frozen dataclasses
       |           |           |
    wire/     projectors/   model/       the wire codec and recorded files | a wall's projector
       |           |           |         outputs | the paper's model (§2: highlight, eye switch)
    geometry/                            the CAVE frame: poses, samples, screens, projection, meshes
       |
    files/                               reading what someone else wrote (JSON Lines, YAML, numbers)
       |
    errors.py                            the one error root

The arrows, exactly: ``files`` -> errors; ``geometry`` -> files; ``wire``, ``projectors`` and
``model`` -> geometry, files (never each other); ``config`` -> wire, projectors, model;
``frame`` -> config and everything below it; ``app`` -> model, geometry, files (not wire,
config or frame); ``study`` -> config, model, geometry, files. Command lines are not the core's: their option
types are :mod:`tools.options`, and ``cave master|wall|track`` are parsed in :mod:`tools.roles`.

Where the paper is: §2.2 (highlighted and neighbour faces, Table 2's darkening) in
:mod:`cave.model.highlight`, :mod:`cave.model.saturation` and :mod:`cave.model.color`; §2.3 (ω
and the eye switch) in :mod:`cave.model.switching`; §3.3 (the experiment) in :mod:`cave.study`.
Conventions (CAVE frame, quaternion order, column vectors) are stated once in
:mod:`cave.geometry` (:mod:`~cave.geometry.screens`, :mod:`~cave.geometry.poses`,
:mod:`~cave.geometry.projection`).
"""

__version__ = "0.1.0"
