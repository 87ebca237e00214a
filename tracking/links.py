"""Link health helpers shared by every tracker source: reconnection back-off and silence watch.

Nothing here does I/O or imports zmq/serial; both classes take an injectable clock so tests can
drive them without sleeping. All times are seconds, on the clock given (``time.monotonic`` by
default).

* ``Backoff`` decides *when* to try again after a failure: the wait starts at ``initial_s``,
  doubles after every failure up to ``max_s`` (config ``tracking.reconnect_max_s``, default 10 s)
  and resets on success. It never gives up: a source keeps trying for as long as it runs.
  ``still_trying(now)`` says, at most once per ``remind_s`` (60 s), that it is still trying.
* ``SilenceWatch`` warns once (one line) when a source has delivered nothing for ``limit_s``
  (config ``tracking.silent_warn_s``) and once more when data comes back.
* ``ProblemLog`` logs a receiver's problems: the first ``LOG_FIRST`` in full, then one summary
  line a minute (``LOG_EVERY_S``) counting the rest.

Typical use in a source's ``read()``::

    if link is None:
        if backoff.due():
            try:
                link = connect()
                backoff.succeeded()
            except OSError:
                backoff.failed()
    ...
    if got_data:
        watch.heard(now)
    watch.check(now)      # every read: warns once when silent, once when data resumes
"""

from __future__ import annotations

import logging
import select
import time
from collections.abc import Callable

Clock = Callable[[], float]


class Backoff:
    """Exponential back-off between attempts: initial_s, 2*initial_s, ... capped at max_s."""

    def __init__(self, initial_s: float = 0.5, max_s: float = 10.0, clock: Clock = time.monotonic,
                 remind_s: float = 60.0) -> None:
        if not initial_s > 0 or not max_s > 0:
            raise ValueError(f"Backoff: initial_s and max_s must be > 0, got {initial_s}, {max_s}")
        self.initial_s = float(initial_s)
        self.max_s = float(max(max_s, initial_s))
        self.remind_s = float(remind_s)
        self._clock = clock
        self.wait_s = 0.0  # current wait; 0 means "try now"
        self._next = self._clock()
        self.failures = 0  # consecutive failures since the last success
        self.down_since: float | None = None  # clock time of the first failure of this episode
        self._reminded = 0.0

    def due(self) -> bool:
        """True when the next attempt may be made now."""
        return self._clock() >= self._next

    def remaining(self) -> float:
        """Seconds until the next attempt is due (0 when due)."""
        return max(0.0, self._next - self._clock())

    def failed(self) -> None:
        """Record a failed attempt: double the wait (capped) and schedule the next attempt."""
        now = self._clock()
        if self.down_since is None:
            self.down_since = now
            self._reminded = now
        self.failures += 1
        self.wait_s = self.initial_s if self.wait_s == 0.0 else min(self.max_s, self.wait_s * 2.0)
        self._next = now + self.wait_s

    def succeeded(self) -> None:
        """Record a successful attempt: the next failure starts again from initial_s."""
        self.wait_s = 0.0
        self.failures = 0
        self.down_since = None
        self._next = self._clock()

    def still_trying(self, now: float | None = None) -> float | None:
        """Seconds down, once per remind_s while down (for a "still trying" line); else None."""
        if self.down_since is None:
            return None
        now = self._clock() if now is None else now
        if now - self._reminded >= self.remind_s:
            self._reminded = now
            return now - self.down_since
        return None


class SilenceWatch:
    """Warn once when nothing was heard for limit_s, and once when data comes back."""

    def __init__(self, limit_s: float, name: str, logger: logging.Logger | None = None,
                 clock: Clock = time.monotonic) -> None:
        if not limit_s > 0:
            raise ValueError(f"SilenceWatch {name}: limit_s must be > 0, got {limit_s}")
        self.limit_s = float(limit_s)
        self.name = name
        self.log = logger if logger is not None else logging.getLogger("cave.tracking")
        self._clock = clock
        self.last = self._clock()  # last time data was heard (or the watch started)
        self.silent = False  # True between the warning and the data that ends it
        self.episodes = 0  # how many silences were warned about
        self._gap: float | None = None  # length of the silence that the last heard() ended

    def heard(self, now: float | None = None) -> None:
        """Record that data arrived at ``now`` (the resume line is logged by the next check)."""
        now = self._clock() if now is None else now
        if self.silent and self._gap is None:
            self._gap = now - self.last
        self.last = now

    def check(self, now: float | None = None) -> bool:
        """Log "no data for N s" once per silence, "data again after N s" once it ends.

        Call it on every read, after ``heard`` when data came; returns True while silent."""
        now = self._clock() if now is None else now
        if self.silent and self._gap is not None:
            self.log.warning("%s: data again after %.1f s", self.name, self._gap)
            self.silent = False
            self._gap = None
        if not self.silent and now - self.last >= self.limit_s:
            self.silent = True
            self.episodes += 1
            self.log.warning("%s: no data for %.1f s", self.name, now - self.last)
        return self.silent


def wait_for(sock, timeout: float, write: bool = False) -> int:
    """Wait up to ``timeout`` s until ``sock`` is readable (or writable); the poll event mask, 0
    on timeout. ``poll`` rather than ``select``: it has no limit on descriptor numbers (a
    long-running master may hold more than 1023 descriptors)."""
    p = select.poll()
    p.register(sock, select.POLLOUT if write else select.POLLIN)
    events = p.poll(max(0, int(timeout * 1000)))
    return events[0][1] if events else 0


#: problems a receiver logs in full before its log is rate-limited
LOG_FIRST = 5
#: after those, one summary line at most this often (s)
LOG_EVERY_S = 60.0


class ProblemLog:
    """Logs a receiver's problems: the first :data:`LOG_FIRST` in full, then at most one summary
    line per :data:`LOG_EVERY_S` counting the rest (a stream of garbage never floods the log)."""

    def __init__(self, log: logging.Logger, name: str, clock: Clock = time.monotonic):
        self.log, self.name, self.clock = log, name, clock
        self.logged = 0
        self.suppressed = 0
        self.next_summary = 0.0

    def note(self, problem: str) -> None:
        now = self.clock()
        if self.logged < LOG_FIRST:
            self.logged += 1
            self.log.warning("%s%s", problem,
                             "" if self.logged < LOG_FIRST else " (further problems: one summary a minute)")  # fmt: skip
            self.next_summary = now + LOG_EVERY_S
            return
        self.suppressed += 1
        if now >= self.next_summary:
            self.log.warning("%s: %d more problems in the last minute (latest: %s)", self.name, self.suppressed,
                             problem)  # fmt: skip
            self.suppressed = 0
            self.next_summary = now + LOG_EVERY_S
