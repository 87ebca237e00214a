"""One measured factor of this machine's speed, for the few deadlines a test must have.

A test waits on events (a log line, a process's exit, a socket), never for a fixed time; but
each wait has a deadline so that a hung process fails the test instead of hanging the suite.
A deadline that suits a quiet machine is missed on a loaded one, so every deadline in the
suite goes through :func:`scaled`: ``seconds`` on a machine as fast as the one they were
written on, proportionally longer on a slower or busier one.

:data:`SLOWNESS` is measured once per test run (tests/conftest.py's ``pytest_configure``, in
the controller before any xdist worker starts) by a calibration loop: the median wall-clock time
of a fixed pure-Python workload against its time on a quiet machine of this project's size. It
is handed to the workers and to every subprocess in ``CAVE_TEST_SLOWNESS``; setting that
variable by hand fixes it (e.g. ``CAVE_TEST_SLOWNESS=4`` for a machine you know to be slow).
The factor is never below 1 (deadlines never shrink) and at most :data:`MAX_SLOWNESS`.
"""

from __future__ import annotations

import os
import statistics
import time

ENV = "CAVE_TEST_SLOWNESS"
#: seconds the calibration workload takes on a quiet 2-core machine (Python 3.11, 2026)
REFERENCE_S = 0.025
MAX_SLOWNESS = 20.0


def _workload() -> int:
    total = 0
    for i in range(200_000):
        total += (i * i) % 7
    return total


def measure(repeats: int = 9) -> float:
    """The calibration: median wall time of the workload over ``repeats`` runs / the reference.

    The median (not the minimum) so that a machine busy with other processes reads as slow: a
    CPU hog beside the suite takes half of each core's time, and so of each run's."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _workload()
        times.append(time.perf_counter() - t0)
    return min(MAX_SLOWNESS, max(1.0, statistics.median(times) / REFERENCE_S))


def slowness() -> float:
    """:data:`SLOWNESS`: the factor in ``CAVE_TEST_SLOWNESS``, else measured now and stored there."""
    text = os.environ.get(ENV)
    if text:
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"{ENV}={text!r} is not a number") from None
        if not 1.0 <= value <= 1000.0:
            raise ValueError(f"{ENV}={text!r} is outside [1, 1000]")
        return value
    value = measure()
    os.environ[ENV] = f"{value:.3f}"
    return value


SLOWNESS = slowness()


def scaled(seconds: float) -> float:
    """A deadline of ``seconds`` on a quiet machine, scaled to this one."""
    return seconds * SLOWNESS
