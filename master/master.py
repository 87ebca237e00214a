"""The master: tracker samples in, one FRAME per frame out, SWAP when the walls are ready.

Per frame (DESIGN §1, §4):

1. wait for the frame's time (``cluster.frame_rate``; a slow barrier paces it instead), reading
   the tracker meanwhile and keeping only the newest sample per sensor (the data lock);
2. head pose -> eyes (``viewer``), wand -> tip (``tracking.wand_to_tip``) -> grab interaction,
   omega and the eye-switch state of every object (:mod:`cave.switching`, on head sample time);
3. publish FRAME (the full state: a wall that joins late is right from its first FRAME);
4. collect READY from every live wall, up to ``cluster.barrier_timeout_ms``; walls that miss it
   are reported and left out until they answer again; digests that disagree are reported;
5. publish SWAP; write the frame's statistics as one JSON line.
"""

from __future__ import annotations

import collections
import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from cave.compose import FrameComposer
from cave.config import Config
from cave.protocol import (
    BYE,
    HELLO,
    HELLO_RECEIVING,
    READY,
    ROLE_MONITOR,
    SESSION_OVER,
    Bye,
    Frame,
    Hello,
    Message,
    Swap,
)
from cluster.sockets import MasterLink
from master.barrier import Barrier, BarrierResult

log = logging.getLogger("cave.master")


@dataclass
class MasterStats:
    frames: int = 0
    bad_messages: int = 0
    divergences: int = 0
    late: dict[str, int] = field(default_factory=dict)


class Master:
    def __init__(
        self,
        config: Config,
        source,
        link: MasterLink,
        clock: Callable[[], float] = time.monotonic,
        stats_path: str | None = None,
    ):
        self.config, self.source, self.link, self.clock = config, source, link, clock
        self.composer = FrameComposer(config)
        self.barrier = Barrier([w.name for w in config.walls], config.cluster.barrier_timeout_ms / 1000.0)
        self.frame_number = 0
        self.first_head_t: float | None = None
        self.interaction_log: list[dict] = []
        self.stats = MasterStats()
        self._stats_file = open(stats_path, "w", encoding="utf-8") if stats_path else None  # noqa: SIM115
        self.process_us: collections.deque[float] = collections.deque(maxlen=4096)  # bounded

    # ------------------------------------------------------------------ incoming
    def _handle(self, m: Message, now: float) -> None:
        if m.kind == HELLO:
            self.barrier.join(m.body.name, bool(m.flags & HELLO_RECEIVING))
        elif m.kind == READY:
            self.barrier.ready(m.frame, m.body, now)
        elif m.kind == BYE:
            self.barrier.live.discard(m.body.name)
            log.info("wall %s left", m.body.name)

    def drain(self, timeout: float = 0.0) -> None:
        """Handle every waiting wall message (waiting up to ``timeout`` s for the first)."""
        for r in self.link.inbox.drain(timeout):
            self._handle(r.message, self.clock())
        self.stats.bad_messages = self.link.inbox.bad

    def wait_for_walls(self, timeout: float) -> list[str]:
        """Wait until every configured wall said HELLO (or the timeout); returns the missing."""
        deadline = self.clock() + timeout
        while set(self.barrier.known) - self.barrier.live and self.clock() < deadline:
            # a heartbeat the walls can receive: they answer HELLO flagged "receiving"
            self.link.out.send(Message(Hello("master", ROLE_MONITOR), send_time=self.clock()))
            self.drain(min(0.1, max(0.0, deadline - self.clock())))
        return sorted(set(self.barrier.known) - self.barrier.live)

    # ------------------------------------------------------------------ one frame
    def _read_tracker(self, until: float) -> None:
        """Until ``until``: keep the newest sample per sensor and serve the walls' messages."""
        while True:
            remaining = until - self.clock()
            if self.source.finished:
                self.drain(max(0.0, remaining))
            else:
                for s in self.source.read(max(0.0, min(remaining, 0.05))):
                    if self.first_head_t is None and s.sensor == "head":
                        self.first_head_t = s.t
                    self.composer.update(s)
                self.drain(0.0)
            if self.clock() >= until:
                return

    def compose(self) -> Frame:
        frame = self.composer.compose(self.frame_number)
        for e in self.composer.interaction_events:
            log.info("%s", e)
            self.interaction_log.append({"frame": self.frame_number, "event": e})
        self.composer.interaction_events.clear()
        return frame

    def step(self, frame_time: float) -> BarrierResult:
        self._read_tracker(frame_time)
        started = self.clock()
        frame = self.compose()
        number = self.frame_number
        sent = self.clock()
        self.link.out.send(Message(frame, frame=number, send_time=sent))
        self.process_us.append((sent - started) * 1e6)
        self.barrier.open(number, sent)
        while not self.barrier.complete(self.clock()):
            self.drain(self.barrier.remaining(self.clock()))
        result = self.barrier.close(self.clock())
        self.link.out.send(Message(Swap(), frame=number, send_time=self.clock()))
        for line in result.divergence:
            log.warning("divergence: %s", line)
        self.stats.divergences += len(result.divergence)
        for name in result.late:
            self.stats.late[name] = self.stats.late.get(name, 0) + 1
        self._write_stats(frame, number, sent, result)
        self.frame_number += 1
        self.stats.frames += 1
        return result

    def _write_stats(self, frame: Frame, number: int, sent: float, r: BarrierResult) -> None:
        if not self._stats_file:
            return
        row = {
            "frame": number,
            "publish_t": round(sent, 6),
            "sample_t": round(frame.sample_time, 6) if frame.head_valid else None,
            "sample_age_ms": round((sent - frame.sample_time) * 1e3, 3) if frame.head_valid else None,
            "master_us": round(self.process_us[-1], 1),
            "barrier_wait_ms": round(r.wait_s * 1e3, 3),
            "swap_skew_ms": round(r.skew_s * 1e3, 3),
            "ready_ms": {k: round(v * 1e3, 3) for k, v in r.arrivals.items()},
            "render_ms": {k: round(v, 3) for k, v in r.render_ms.items()},
            "late": r.late,
            "rejoined": r.rejoined,
            "live": sorted(self.barrier.live),
            "divergence": r.divergence,
            "objects": [
                {
                    "name": o.name,
                    "omega": round(s.omega, 4),
                    "suppressed": s.suppressed,
                    "switching": s.switching,
                    "grabbed": s.grabbed,
                }
                for o, s in zip(self.config.scene.objects, frame.objects)
            ],  # fmt: skip
        }
        self._stats_file.write(json.dumps(row) + "\n")
        self._stats_file.flush()

    # ------------------------------------------------------------------ the loop
    def run(self, frames: int | None = None, duration: float | None = None, should_stop=lambda: False) -> int:
        period = 1.0 / self.config.cluster.frame_rate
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
        return 0

    def write_summary(self, path: str) -> None:
        """The run's outcome as one JSON object (read by ``cave run`` and its tests)."""
        c = self.composer
        summary = {
            "frames": self.stats.frames,
            "late": self.stats.late,
            "divergences": self.stats.divergences,
            "bad_messages": self.stats.bad_messages,
            "first_head_t": self.first_head_t,
            "last_head_t": c.latest["head"].t if "head" in c.latest else None,
            "switch_events": c.switch_events,
            "interaction_events": self.interaction_log,
        }
        Path(path).write_text(json.dumps(summary, indent=1))

    def close(self) -> None:
        """Tell the walls the session is over (BYE; kept up to 0.5 s to reach them)."""
        self.link.out.send_last(Message(Bye("master"), frame=self.frame_number, flags=SESSION_OVER))
        if self._stats_file:
            self._stats_file.close()
