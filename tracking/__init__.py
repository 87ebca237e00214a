"""tracking: trackers turned into ``TrackerSample(t, sensor, pos, quat, buttons, axes)`` values.

Metres in the CAVE frame, quaternions (x, y, z, w), ``time.monotonic()`` seconds, behind one
protocol, :class:`tracking.sources.TrackerSource` (``read(timeout)``, ``status``, ``problems``;
``read`` never raises). The registry of sources (``fastrak``, ``isense``, ``flock``, ``dtrack``,
``vrpn``, ``replay``, ``server``, ``simulator``) is in :mod:`tracking.sources`.

* Codecs, pure functions over bytes with resync: :mod:`tracking.records`,
  :mod:`tracking.fastrak`, :mod:`tracking.flock` (serial), :mod:`tracking.dtrack`,
  :mod:`tracking.vrpn` (network, with their receivers).
* Drivers: :mod:`tracking.serial_protocols` (one object per device),
  :mod:`tracking.serial_driver` (the port, watchdog, reconnection), :mod:`tracking.links`
  (back-off, silence).
* :mod:`tracking.calibration`, :mod:`tracking.filters`: tracker -> CAVE, one-euro filtering.
* :mod:`tracking.server`: ``cave track`` (``run(args) -> int``; its command line is :mod:`tools.roles`), the tracking server and recorder.
* Fakes for tests and desks: :mod:`tracking.emulator`, :mod:`tracking.dtrack_emulator`,
  :mod:`tracking.vrpn_emulator`; :mod:`tracking.demo` writes the bundled demo log;
  :mod:`tracking.simulator` is the desktop simulator's input and its source.

Imports (DESIGN.md §1, ``tests/unit/test_layering.py``): ``cave`` and ``cluster`` only; no zmq
(publishing goes through :mod:`cluster`), no GL except in :mod:`tracking.simulator`, which opens
its glfw window inside ``SimulatorSource`` (importing the module loads neither). The details:
docs/tracking.md.
"""
