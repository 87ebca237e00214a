"""The master: tracker samples in, one FRAME per frame out, SWAP when the walls are ready.

Per frame (DESIGN §1, §4):

1. wait for the frame's time (``cluster.frame_rate``; a slow barrier paces it instead), reading
   the tracker meanwhile and keeping only the newest sample per sensor (the data lock);
2. head pose -> eyes (``viewer``), wand -> tip (``tracking.wand_to_tip``) -> grab interaction,
   omega and the eye-switch state of every object (:mod:`cave.model.switching`, on head sample time);
3. publish FRAME (the full state: a wall that joins late is right from its first FRAME);
4. collect READY from every live wall, up to ``cluster.barrier_timeout_ms``; walls that miss it
   are reported and left out until they answer again; digests that disagree are reported;
5. publish SWAP; write the frame's statistics as one JSON line (:mod:`master.stats`), one frame
   late: a wall reports frame N's swap time in its READY of frame N + 1 (:mod:`master.timing`).

Tracking that fails never stops the frame clock: when no head sample has arrived for
``tracking.stale_s`` the master keeps the last good poses, flags every such FRAME
(``FRAME_TRACKING_STALE``) and its stats row, logs one line when the outage starts and one when
it ends, and counts each outage (frames and seconds) in the summary.

Steps 3 to 5 and the walls' messages are the :class:`master.conductor.Conductor`'s (also used by
``cave replay``): with CURVE, every HELLO, READY and BYE must name the wall whose key signed it;
a message that speaks for another wall is dropped and counted.
"""

from __future__ import annotations

import collections
import logging
import time
from collections.abc import Callable
from dataclasses import replace

from cave.app import Application, load_application
from cave.config import Config
from cave.frame.compose import FrameComposer
from cave.wire.protocol import FRAME_TRACKING_STALE, Frame, Message
from cluster.sockets import MasterLink
from master.app_host import MasterAppHost
from master.barrier import BarrierResult
from master.conductor import Conductor
from master.stats import FrameStats, FrameStatsWriter, ObjectStats, Outage, Summary, rounded

log = logging.getLogger("cave.master")


#: Newest interaction events kept for the summary (the log has them all).
EVENTS_KEPT = 1000


class Master:
    """One CAVE session's master: reads the tracker, composes, publishes, runs the barrier.

    ``source`` is a :class:`tracking.sources.TrackerSource`, ``link`` the bound sockets
    (:func:`cluster.sockets.master_link`); ``clock`` is injectable for tests.
    """

    def __init__(
        self,
        config: Config,
        source,
        link: MasterLink,
        clock: Callable[[], float] = time.monotonic,
        stats_path: str | None = None,
        app: Application | None = None,
    ):
        """``app``: the application (``cave.app``); default: the one walls.yaml names."""
        self.config, self.source, self.link, self.clock = config, source, link, clock
        self.composer = FrameComposer(config)
        if app is None:
            app = load_application(config.app.name, config.app.options)
        self.app = MasterAppHost(config, app, self.composer)
        self.frame_number = 0
        self.stats = Summary()
        self.interaction_log: collections.deque[dict] = collections.deque(maxlen=EVENTS_KEPT)
        self._writer = FrameStatsWriter(stats_path) if stats_path else None
        self._pending: FrameStats | None = None  # the last frame's row, written once its swaps are known
        self.process_us: collections.deque[float] = collections.deque(maxlen=4096)  # bounded
        self._last_head_arrival: float | None = None
        self._outage_start: tuple[int, float] | None = None  # (first frame, when) of a running outage
        self.conductor = Conductor.configured(link, config, clock)  # publish, barrier, swap, sender checks
        self.barrier = self.conductor.barrier

    # ------------------------------------------------------------------ incoming
    def drain(self, timeout: float = 0.0) -> None:
        """Handle every waiting wall message (waiting up to ``timeout`` s for the first)."""
        self.conductor.drain(timeout)
        self._count()

    def _count(self) -> None:
        c = self.conductor
        self.stats.bad_messages, self.stats.impostors = c.bad_messages, c.impostors
        self.stats.divergences, self.stats.late = c.divergences, dict(c.late)

    def wait_for_walls(self, timeout: float) -> list[str]:
        """Wait until every configured wall said HELLO (or the timeout); returns the missing."""
        missing = self.conductor.wait_for_walls(timeout)
        self._count()
        return missing

    def wait_for_tracking(self, timeout: float) -> bool:
        """Read the tracker (serving the walls) until its first usable head sample, or the timeout;
        whether one came. What it read is kept, as in any frame: the first frame shows it."""
        deadline = self.clock() + timeout
        while self.stats.first_head_t is None and not self.source.finished and self.clock() < deadline:
            self._read_tracker(min(deadline, self.clock() + 0.1))
        return self.stats.first_head_t is not None

    # ------------------------------------------------------------------ one frame
    def _read_tracker(self, until: float) -> None:
        """Until ``until``: keep the newest sample per sensor and serve the walls' messages."""
        while True:
            remaining = until - self.clock()
            if self.source.finished:
                self.drain(max(0.0, remaining))
            else:
                for s in self.source.read(max(0.0, min(remaining, 0.05))):
                    if not self.composer.update(s):
                        continue
                    self.app.sample(s)  # press / release / axis events for the application
                    if s.sensor == "head":  # only a usable sample is news
                        self._last_head_arrival = self.clock()
                        if self.stats.first_head_t is None:
                            self.stats.first_head_t = s.t
                self.drain(0.0)
            if self.clock() >= until:
                return

    def compose(self) -> Frame:
        number = self.frame_number
        self.app.update(number, self.composer.latest)  # before composing: what it moves is in this frame
        frame = self.composer.compose(number)
        payload = self.app.payload(number, frame.sample_time)
        if payload:
            frame = replace(frame, app=payload)
        for e in self.composer.interaction_events:
            log.info("%s", e)
            self.interaction_log.append({"frame": self.frame_number, "event": e})
        self.composer.interaction_events.clear()
        for o in self.composer.take_outside_events():
            (log.warning if o.kind == "outside" else log.info)("%s", o.text)
            if o.kind == "outside":
                self.stats.outside_episodes += 1
                if len(self.stats.outside_events) < 20:
                    self.stats.outside_events.append(o.text)
        return frame

    def _tracking_stale(self, now: float) -> bool:
        """Whether this frame's poses are held (no head sample for ``tracking.stale_s``)."""
        if self.source.finished:
            self._end_outage(now)  # a replay that ended is not an outage
            return False
        last = self._last_head_arrival
        stale = last is None or now - last > self.config.tracking.stale_s
        if stale and self._outage_start is None:
            self._outage_start = (self.frame_number, now)
            status = self.source.status
            since = "no head sample yet" if last is None else f"no head sample for {now - last:.1f} s"
            log.warning("tracking stale: %s%s; holding the last good poses", since,
                        f" (source {status})" if status else "")  # fmt: skip
        elif not stale and self._outage_start is not None:
            self._end_outage(now)
        if stale:
            self.stats.stale_frames += 1
        return stale

    def _end_outage(self, now: float) -> None:
        if self._outage_start is None:
            return
        first, since = self._outage_start
        seconds = now - since
        self.stats.outages.append(Outage(first, self.frame_number - 1, round(seconds, 3)))
        del self.stats.outages[:-EVENTS_KEPT]
        log.info("tracking back after %.1f s (%d frames held)", seconds, self.frame_number - first)
        self._outage_start = None

    def step(self, frame_time: float) -> BarrierResult:
        self._read_tracker(frame_time)
        started = self.clock()
        frame = self.compose()
        stale = self._tracking_stale(started)
        number = self.frame_number
        flags = FRAME_TRACKING_STALE if stale else 0
        sent, result = self.conductor.conduct(
            number, lambda t: self.link.out.send(Message(frame, frame=number, send_time=t, flags=flags))
        )
        self._count()
        self.process_us.append((sent - started) * 1e6)
        if self._writer:
            self._write_pending()  # the previous frame: its walls' swaps came with this frame's READYs
            self._pending = self._row(frame, number, sent, result, stale)
        self.frame_number += 1
        self.stats.frames += 1
        return result

    def _write_pending(self) -> None:
        row, self._pending = self._pending, None
        if row is not None and self._writer:
            self._writer.write(replace(row, **self.conductor.timing.row(row.frame)))

    def _row(self, frame: Frame, number: int, sent: float, r: BarrierResult, stale: bool) -> FrameStats:
        valid = frame.head_valid
        return FrameStats(
            frame=number,
            publish_t=round(sent, 6),
            sample_t=round(frame.sample_time, 6) if valid else None,
            sample_age_ms=rounded((sent - frame.sample_time) * 1e3) if valid else None,
            master_us=round(self.process_us[-1], 1),
            barrier_wait_ms=round(r.wait_s * 1e3, 3),
            swap_skew_ms=round(r.skew_s * 1e3, 3),
            ready_ms={k: round(v * 1e3, 3) for k, v in r.arrivals.items()},
            render_ms={k: round(v, 3) for k, v in r.render_ms.items()},
            late=r.late,
            rejoined=r.rejoined,
            live=sorted(self.barrier.live),
            divergence=r.divergence,
            objects=[
                ObjectStats(o.name, round(s.omega, 4), s.suppressed, s.switching, s.grabbed)
                for o, s in zip(self.config.scene.objects, frame.objects)
            ],  # fmt: skip
            tracking_stale=stale,
            probation=r.probation,
        )

    # ------------------------------------------------------------------ the loop
    def run(self, frames: int | None = None, duration: float | None = None, should_stop=lambda: False) -> int:
        period = 1.0 / self.config.cluster.frame_rate
        self.app.start()
        try:
            self._loop(period, frames, duration, should_stop)
        finally:
            self.app.stop()
        self._end_outage(self.clock())
        return 0

    def _loop(self, period: float, frames: int | None, duration: float | None, should_stop) -> None:
        start = next_t = self.clock()
        while not should_stop():
            if frames is not None and self.stats.frames >= frames:
                break
            if duration is not None and self.clock() - start >= duration:
                break
            if self.source.finished and frames is None:
                break
            self.step(next_t)
            next_t += period
            now = self.clock()
            if next_t < now - period:  # the barrier was slower than a frame: no catch-up burst
                next_t = now

    def summary(self) -> Summary:
        """The session's outcome (read by ``cave run`` and its tests)."""
        c, s = self.composer, self.stats
        s.last_head_t = c.latest["head"].t if "head" in c.latest else None
        s.drops = dict(self.barrier.drops)
        a = self.app
        s.app, s.app_errors, s.app_payload_errors, s.app_dropped_messages = (
            a.app.name, a.errors, a.payload_errors, a.dropped_messages)  # fmt: skip
        s.app_errors_by_callback = dict(a.callbacks.by_callback)
        s.app_failed_updates = a.failed_updates
        # the composer's restarts and a replayed log's own jumps (it goes on at its pace)
        s.clock_restarts = c.clock_restarts + int(getattr(self.source, "clock_jumps", 0))
        s.clocks = self.conductor.timing.estimates()
        s.switch_events = list(c.switch_events)
        s.interaction_events = list(self.interaction_log)
        problems = self.source.problems
        s.tracking_problems = list(problems)[:20]
        s.tracking_problem_count = int(getattr(problems, "total", len(problems)))
        kept = list(problems)
        skipped = sum(1 for line in kept if line.endswith("line skipped"))
        # a replay's problems are its skipped lines; the first ones are kept, all are counted
        s.skipped_log_lines = s.tracking_problem_count if kept and skipped == len(kept) else skipped
        return s

    def write_summary(self, path: str) -> None:
        self.summary().write(path)

    def close(self) -> None:
        """Tell the walls the session is over (BYE; kept up to 0.5 s to reach them)."""
        self.conductor.finish(self.frame_number)
        if self._writer:
            self._write_pending()  # the last frame, without the swaps no READY will report
            self._writer.close()
