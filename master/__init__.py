"""master: the one process that owns the frame clock (``cave master``, on the tracker's host).

It reads head and wand samples from a :class:`tracking.sources.TrackerSource`, composes each
frame's state (eyes, object poses, ω and the eye switch, navigation, the application's
payload), publishes FRAME to every wall, waits on the swap barrier for their READY and releases
the frame with SWAP; it writes the per-frame statistics and the run's summary.

* :mod:`master.main`: ``cave master``'s start-up (``run(args) -> int``; its command line is :mod:`tools.roles`).
* :mod:`master.master`: :class:`~master.master.Master`: read, compose, stale tracking, stats.
* :mod:`master.conductor`: :class:`~master.conductor.Conductor`, the frame loop: wall messages
  and the CURVE sender check, publish -> barrier -> SWAP (also ``cave replay``'s loop).
* :mod:`master.barrier`: :class:`~master.barrier.Barrier`, pure: who must answer, timeouts,
  re-admission with back-off.
* :mod:`master.app_host`: :class:`~master.app_host.MasterAppHost`, the application's master side.
* :mod:`master.stats`: ``FrameStats`` rows and the ``Summary``: one schema, writer and reader.

Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): ``cave``, ``cluster`` and ``tracking``;
never ``wall_node`` (the two meet only on the wire) and never ``tools``; no zmq (sockets come
from :mod:`cluster`), GL, serial ports or images.
"""
