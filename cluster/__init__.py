"""cluster: the ZeroMQ layer that the master, the walls and the tracking server share.

The only package that imports ``zmq``. It knows sockets, CURVE keys and the wire codec
(:mod:`cave.protocol`), never master, wall or tracker logic:

* :mod:`cluster.sockets`: the master's, a wall's and the SAMPLE sockets, with high-water
  marks, message-size limits and ``IMMEDIATE`` set in one place; contexts are passed in.
* :mod:`cluster.inbox`: poll, receive, decode, count and log bad messages (all receivers).
* :mod:`cluster.curve`: CURVE key files, their loading and generation.
"""
