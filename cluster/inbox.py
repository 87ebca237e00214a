"""Poll, receive, decode, count and log: the one receive loop of every cluster socket.

``Inbox(sock, label).drain(timeout)`` waits up to ``timeout`` s for the first message, then
takes every message already waiting (never blocking again) and returns the decoded ones in
order. A message that does not decode (:class:`cave.wire.protocol.ProtocolError`) is counted in
``bad`` and logged at WARNING, rate-limited (the first few in full, then one line with a count
per interval), and the inbox keeps serving. With ``identify=True`` each :class:`Received` also
carries the sender's CURVE public key (Z85) as the ZAP handler reported it (``User-Id``), or
None on a plaintext socket.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import zmq

from cave.wire.protocol import Message, ProtocolError, decode

log = logging.getLogger("cave.cluster")
#: the most messages one :meth:`Inbox.drain` takes; the rest wait for the next call
MOST_PER_DRAIN = 1024


@dataclass(frozen=True)
class Received:
    message: Message
    peer: str | None = None  # the sender's CURVE public key (Z85), when known


class RateLimitedWarning:
    """Log the first ``burst`` occurrences in full, then at most one line per ``interval_s``."""

    def __init__(self, logger: logging.Logger, burst: int = 5, interval_s: float = 10.0, clock=time.monotonic):
        self.logger, self.burst, self.interval_s, self.clock = logger, burst, interval_s, clock
        self.count = 0
        self._suppressed = 0
        self._last = -float("inf")

    def __call__(self, fmt: str, *args) -> None:
        self.count += 1
        now = self.clock()
        if self.count <= self.burst:
            self.logger.warning(fmt + "; %d so far", *args, self.count)
            self._last = now
        elif now - self._last >= self.interval_s:
            self.logger.warning(fmt + "; %d so far (%d more not shown)", *args, self.count, self._suppressed)
            self._suppressed, self._last = 0, now
        else:
            self._suppressed += 1


class Inbox:
    """Receive-decode-count around one receiving ZeroMQ socket."""

    def __init__(self, sock: zmq.Socket, label: str, identify: bool = False, logger: logging.Logger = log):
        self.sock, self.label, self.identify = sock, label, identify
        self.poller = zmq.Poller()
        self.poller.register(sock, zmq.POLLIN)
        self.warn = RateLimitedWarning(logger)

    @property
    def bad(self) -> int:
        """Messages that did not decode, since the inbox was made."""
        return self.warn.count

    def drain(self, timeout: float = 0.0, most: int = MOST_PER_DRAIN) -> list[Received]:
        """The decodable messages waiting now (at most ``most``: a peer that never stops sending
        cannot hold the caller here), after waiting up to ``timeout`` s for the first."""
        out: list[Received] = []
        if not self.poller.poll(max(0, int(timeout * 1000))):
            return out
        for _ in range(most):
            try:
                frame = self.sock.recv(zmq.NOBLOCK, copy=False)
            except zmq.Again:
                return out
            peer: str | None = None
            if self.identify:
                try:
                    user = frame.get("User-Id")
                except zmq.ZMQError:
                    user = None
                peer = user if isinstance(user, str) and user else None
            try:
                out.append(Received(decode(frame.bytes), peer))
            except ProtocolError as exc:
                self.warn("%s: bad message ignored (%s)", self.label, exc)
        return out

    def close(self) -> None:
        self.poller.unregister(self.sock)
        self.sock.close(linger=0)
