"""What crosses a process boundary or outlives one: the wire codec and the recorded files.

* :mod:`~cave.wire.protocol` -- the cluster's wire protocol (HELLO, FRAME, READY, SWAP, BYE,
  SAMPLE): a pure, versioned codec, ``encode(message) -> bytes`` / ``decode(bytes)``, its byte
  table in the module docstring;
* :mod:`~cave.wire.tracklog` -- the tracking log (JSON Lines, appendable, readable after a crash);
* :mod:`~cave.wire.session` -- the session file: everything the master published, replayable.

May import: :mod:`cave.errors`, :mod:`cave.files` and :mod:`cave.geometry` (tracker samples,
poses). No sockets here: :mod:`cluster` sends these bytes.
"""
