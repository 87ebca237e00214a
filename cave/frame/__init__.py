"""The master's state of one frame: tracker samples in, the FRAME message's contents out (pure).

* :mod:`~cave.frame.compose` -- frame composition: head and wand samples -> eyes, ω and the eye
  switch, objects, viewers, navigation -> :class:`cave.wire.protocol.Frame` (no sockets, no clocks);
* :mod:`~cave.frame.scene` -- object poses and the wand's grab interaction;
* :mod:`~cave.frame.navigation` -- where the world sits in the CAVE and the wand tools that move it;
* :mod:`~cave.frame.protector` -- which walls show the protector grid (head or wand too close).

May import: :mod:`cave.errors`, :mod:`cave.files`, :mod:`cave.geometry`, :mod:`cave.model`,
:mod:`cave.wire` and :mod:`cave.config`. Nothing in the core imports it; the master and the
walls do.
"""
