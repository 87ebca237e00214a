"""cluster: the ZeroMQ layer that the master, the walls and the tracking server share.

The only package that imports ``zmq``. It knows sockets, CURVE keys and the wire codec
(:mod:`cave.wire.protocol`), never master, wall or tracker logic:

* :mod:`cluster.sockets`: the master's, a wall's and the SAMPLE sockets, with high-water
  marks, message-size limits and ``IMMEDIATE`` set in one place; contexts are passed in
  (``new_context``, ``master_link``, ``wall_link``, ``Outbox``).
* :mod:`cluster.inbox`: poll, receive, decode, count and log bad messages (all receivers).
* :mod:`cluster.curve`: CURVE key files, their loading and generation.
* :mod:`cluster.recording`: the recording outbox and inbox behind ``--record-session``.
* :mod:`cluster.endpoints`: both sides of the ``--endpoints`` file (``write_endpoints``,
  ``wait_for_endpoints``).

Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): ``cave`` only; no GL, serial ports or
images.
"""
