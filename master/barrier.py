"""The swap barrier: which walls must answer READY before SWAP, and who is late (pure logic).

``open(frame, now)`` starts a frame's barrier over the live walls; ``ready(...)`` records each
READY; ``complete(now)`` says whether every live wall answered or the timeout passed; ``close``
returns the frame's result and drops the walls that missed it. A dropped wall (or one never
seen) becomes live again as soon as it answers READY for the current frame. Walls' per-object
classification digests for the same frame are compared: disagreements are reported.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from cave.protocol import Ready

log = logging.getLogger("cave.master.barrier")
EYE_NAMES = ("left", "right", "centre")


@dataclass
class BarrierResult:
    frame: int
    wait_s: float
    arrivals: dict[str, float]  # wall -> seconds after the barrier opened
    render_ms: dict[str, float]
    late: list[str]  # live walls that missed the timeout (now dropped)
    rejoined: list[str]
    divergence: list[str] = field(default_factory=list)

    @property
    def skew_s(self) -> float:
        """Spread of the READY arrivals (s): how far apart the walls finished."""
        values = list(self.arrivals.values())
        return max(values) - min(values) if len(values) > 1 else 0.0


class Barrier:
    def __init__(self, walls, timeout_s: float):
        self.known = list(walls)
        self.timeout_s = timeout_s
        self.live: set[str] = set()
        self.dropped: set[str] = set()
        self.connected: set[str] = set()  # said HELLO, not yet receiving
        self.frame = -1
        self._opened = 0.0
        self._waiting: set[str] = set()
        self._arrivals: dict[str, float] = {}
        self._render: dict[str, float] = {}
        self._entries: dict[str, tuple] = {}
        self._rejoined: list[str] = []

    def join(self, name: str, receiving: bool = True) -> None:
        """A HELLO. A wall that already receives frames takes part from the next frame on; one
        that does not yet (its subscription may still be connecting) is only registered, and
        joins with its first READY: waiting for it would cost a barrier timeout."""
        if name not in self.known or name in self.live:
            return
        if not receiving:
            if name not in self.connected:
                self.connected.add(name)
                log.info("wall %s connected; it joins the barrier once it receives frames", name)
            return
        if name in self.dropped:
            self._admit(name, "HELLO")
        else:
            self.live.add(name)
            log.info("wall %s joined", name)

    def _admit(self, name: str, why: str) -> None:
        """Take a wall (back) into the barrier: it is waited for from the next frame on."""
        self.live.add(name)
        self.dropped.discard(name)
        self._rejoined.append(name)
        log.info("wall %s is back (%s)", name, why)

    def open(self, frame: int, now: float) -> None:
        self.frame, self._opened = frame, now
        self._waiting = set(self.live)
        self._arrivals, self._render, self._entries = {}, {}, {}

    def ready(self, frame: int, body: Ready, now: float) -> bool:
        """Record a READY; False if it is for another frame or from an unknown wall.

        A READY for a recent frame from a wall outside the barrier proves it receives frames and
        answers: it takes part from the next frame on.
        """
        if body.name not in self.known:
            return False
        if frame != self.frame:
            if body.name not in self.live and self.frame - 3 <= frame < self.frame:
                self._admit(body.name, f"READY for frame {frame}")
            return False
        if body.name in self._arrivals:
            return False
        self._arrivals[body.name] = now - self._opened
        self._render[body.name] = body.render_ms
        self._entries[body.name] = body.entries
        if body.name not in self.live:
            self._admit(body.name, f"READY for frame {frame}")
        return True

    def complete(self, now: float) -> bool:
        return self._waiting <= set(self._arrivals) or now - self._opened >= self.timeout_s

    def remaining(self, now: float) -> float:
        return max(0.0, self.timeout_s - (now - self._opened))

    def close(self, now: float) -> BarrierResult:
        late = sorted(self._waiting - set(self._arrivals))
        for name in late:
            self.live.discard(name)
            self.dropped.add(name)
            log.warning("wall %s missed the %.0f ms barrier of frame %d; left out until it answers",
                        name, self.timeout_s * 1000, self.frame)  # fmt: skip
        rejoined, self._rejoined = self._rejoined, []
        return BarrierResult(
            self.frame, now - self._opened, dict(self._arrivals), dict(self._render), late,
            rejoined, self._divergence(),
        )  # fmt: skip

    def _divergence(self) -> list[str]:
        seen: dict[tuple[int, int], dict[int, list[str]]] = {}
        for wall, entries in self._entries.items():
            for obj, eye, digest in entries:
                seen.setdefault((obj, eye), {}).setdefault(digest, []).append(wall)
        out = []
        for (obj, eye), digests in sorted(seen.items()):
            if len(digests) > 1:
                groups = "; ".join(f"{','.join(sorted(w))}: {d:08x}" for d, w in digests.items())
                out.append(
                    f"frame {self.frame}: object {obj} {EYE_NAMES[eye]} eye classified differently ({groups})"
                )
        return out
