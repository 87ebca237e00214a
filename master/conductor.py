"""The master's half of the cluster contract: publish a frame, run the barrier, release it.

One :class:`Conductor` per session, used by :meth:`master.master.Master.step` and by ``cave
replay`` (which publishes recorded FRAMEs instead of composed ones). It owns everything between
the bound sockets (:class:`cluster.sockets.MasterLink`) and the :class:`~master.barrier.Barrier`:

* every wall message: HELLO joins the barrier, READY answers the open frame, BYE leaves it;
  with CURVE, a message that names another wall than the one whose key signed it is dropped
  and counted (:meth:`speaker_ok`: the ZAP handler reports the sender's key);
* the start-up wait for every wall's HELLO (:meth:`wait_for_walls`, with a heartbeat the walls
  can receive and answer);
* one frame (:meth:`conduct`): publish at the send time, collect READY until every live wall
  answered or ``cluster.barrier_timeout_ms`` passed, SWAP; divergences are logged, late walls
  and divergences counted;
* the session's end (:meth:`finish`: BYE flagged :data:`~cave.wire.protocol.SESSION_OVER`);
* the walls' clocks and swap times (``timing``, :class:`master.timing.WallTiming`: each READY's
  timing block is a clock exchange and the wall's previous swap); each SWAP carries the
  barrier's figures for the walls' statistics overlay (:class:`~cave.wire.protocol.SwapStats`).

Times are the injected clock's seconds.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from cave.config import Config
from cave.wire.protocol import (
    HELLO_RECEIVING,
    ROLE_MONITOR,
    SESSION_OVER,
    Bye,
    Hello,
    Message,
    Ready,
    Swap,
    SwapStats,
)
from cluster.inbox import RateLimitedWarning
from cluster.sockets import MasterLink
from master.barrier import Barrier, BarrierResult
from master.timing import WallTiming

log = logging.getLogger("cave.master")


class Conductor:
    """Publish, barrier, swap over ``link`` for ``barrier``'s walls; counts what it drops.

    Counters: ``impostors`` (messages signed by a key not the named wall's), ``divergences``,
    ``late`` (wall -> frames it missed the barrier); ``digests``: wall -> READY digest of the
    READYs the barrier took for the frame open now (or last closed).
    """

    def __init__(self, link: MasterLink, barrier: Barrier, clock: Callable[[], float],
                 logger: logging.Logger = log):  # fmt: skip
        """``logger``: where walls leaving, divergences and impostors are reported."""
        self.link, self.barrier, self.clock, self.log = link, barrier, clock, logger
        self.impostors = 0
        self.divergences = 0
        self.late: dict[str, int] = {}
        self.digests: dict[str, int] = {}
        self._open = -1
        self._impostor = RateLimitedWarning(logger)
        self.timing = WallTiming(list(barrier.known) if barrier is not None else [])  # the walls' clocks and swap times

    @classmethod
    def configured(cls, link: MasterLink, config: Config, clock: Callable[[], float],
                   logger: logging.Logger = log) -> Conductor:  # fmt: skip
        """The conductor of ``config``'s walls, with its ``cluster`` barrier timeout and readmission."""
        c = config.cluster
        barrier = Barrier([w.name for w in config.walls], c.barrier_timeout_ms / 1000.0, c.readmit_frames,
                          c.readmit_frames_max)  # fmt: skip
        return cls(link, barrier, clock, logger)

    # ------------------------------------------------------------------ incoming
    def speaker_ok(self, name: str, peer: str | None) -> bool:
        """With CURVE: does the key that signed the message belong to the wall it names?"""
        if not self.link.curve:
            return True
        owner = self.link.wall_keys.get(peer or "")
        if owner == name:
            return True
        self.impostors += 1
        self._impostor("a message naming wall %s was signed by %s: ignored", name,
                       f"wall {owner}'s key" if owner else "an unknown key")  # fmt: skip
        return False

    def handle(self, m: Message, peer: str | None, now: float) -> None:
        """One wall message (``peer``: the CURVE key that signed it, None in plaintext)."""
        b = m.body
        if isinstance(b, (Hello, Ready, Bye)) and not self.speaker_ok(b.name, peer):
            return
        if isinstance(b, Hello):
            self.barrier.join(b.name, bool(m.flags & HELLO_RECEIVING))
        elif isinstance(b, Ready):
            self.timing.ready(m.frame, b, m.send_time, now)
            if self.barrier.ready(m.frame, b, now) and m.frame == self._open:
                self.digests[b.name] = b.digest
        elif isinstance(b, Bye):
            self.barrier.leave(b.name)
            self.log.info("wall %s left", b.name)

    def drain(self, timeout: float = 0.0) -> None:
        """Handle every waiting wall message (waiting up to ``timeout`` s for the first)."""
        for r in self.link.inbox.drain(timeout):
            self.handle(r.message, r.peer, self.clock())

    @property
    def bad_messages(self) -> int:
        """Messages that did not decode (counted by the inbox)."""
        return self.link.inbox.bad

    def missing(self) -> list[str]:
        """The configured walls that are not live, sorted."""
        return sorted(set(self.barrier.known) - self.barrier.live)

    def wait_for_walls(self, timeout: float) -> list[str]:
        """Wait until every configured wall said HELLO (or the timeout); returns the missing."""
        deadline = self.clock() + timeout
        while self.missing() and self.clock() < deadline:
            # a heartbeat the walls can receive: they answer HELLO flagged "receiving"
            self.link.out.send(Message(Hello("master", ROLE_MONITOR), send_time=self.clock()))
            self.drain(min(0.1, max(0.0, deadline - self.clock())))
        return self.missing()

    # ------------------------------------------------------------------ one frame
    def conduct(self, number: int, publish: Callable[[float], object]) -> tuple[float, BarrierResult]:
        """Frame ``number``: ``publish(send_time)`` sends its FRAME, then the barrier, then SWAP.

        Returns (the send time, the barrier's result); the counters are updated.
        """
        self.digests = {}
        self._open = number
        sent = self.clock()
        publish(sent)
        self.barrier.open(number, sent)
        self.timing.opened(number, sent)
        while not self.barrier.complete(self.clock()):
            self.drain(self.barrier.remaining(self.clock()))
        result = self.barrier.close(self.clock())
        self.timing.closed(number)
        a = result.arrivals
        stats = SwapStats(result.wait_s * 1e3, result.skew_s * 1e3, self.timing.last_spread_ms,
                          max(a, key=a.__getitem__) if a else "")  # fmt: skip
        self.link.out.send(Message(Swap(stats), frame=number, send_time=self.clock()))
        for line in result.divergence:
            self.log.warning("divergence: %s", line)
        self.divergences += len(result.divergence)
        for name in result.late:
            self.late[name] = self.late.get(name, 0) + 1
        return sent, result

    def finish(self, frame: int) -> None:
        """Tell the walls the session is over (BYE; kept up to 0.5 s to reach them)."""
        self.link.out.send_last(Message(Bye("master"), frame=frame, flags=SESSION_OVER))
