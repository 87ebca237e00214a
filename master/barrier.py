"""The swap barrier: which walls must answer READY before SWAP, and who is late (pure logic).

``open(frame, now)`` starts a frame's barrier over the live walls; ``ready(...)`` records each
READY; ``complete(now)`` says whether every live wall answered or the timeout passed; ``close``
returns the frame's result and drops the walls that missed it. Walls' per-object
classification digests for the same frame are compared: disagreements are reported.

Re-admission with back-off: a wall never seen becomes live with its first READY (or a HELLO that
says it receives frames). A *dropped* wall is on probation: it is not waited for, and it becomes
live again only once it has met the barrier (a READY within the timeout of its frame) for
``readmit_frames`` frames in a row. Every drop doubles the count that wall needs next time, up
to ``readmit_frames_max``, so one lossy or slow link cannot make the whole CAVE wait out a
timeout every few frames; a wall that then stays live for ``readmit_frames_max`` frames is
forgiven (its count goes back to ``readmit_frames``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from cave.wire.protocol import Ready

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
    probation: list[str] = field(default_factory=list)  # dropped walls proving themselves

    @property
    def skew_s(self) -> float:
        """Spread of the READY arrivals (s): how far apart the walls finished."""
        values = list(self.arrivals.values())
        return max(values) - min(values) if len(values) > 1 else 0.0


class Barrier:
    def __init__(self, walls, timeout_s: float, readmit_frames: int = 1, readmit_frames_max: int = 1):
        self.known = list(walls)
        self.timeout_s = timeout_s
        self.readmit_frames, self.readmit_frames_max = readmit_frames, max(readmit_frames, readmit_frames_max)
        self.drops: dict[str, int] = {}  # wall -> times it was left out
        self._need: dict[str, int] = {}  # dropped wall -> consecutive frames it must meet
        self._streak: dict[str, tuple[int, int]] = {}  # dropped wall -> (last frame met, run length)
        self._live_since: dict[str, int] = {}  # live wall -> frame it became live
        self._opened_at: dict[int, float] = {}  # recent frames -> when their barrier opened
        self.live: set[str] = set()
        self.dropped: set[str] = set()
        self.connected: set[str] = set()  # said HELLO, not yet receiving
        self.frame = -1
        self._opened = 0.0
        self._waiting: set[str] = set()
        self._pending: set[str] = set()  # waited for and not yet answered: complete() is O(1)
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
            return  # on probation: it comes back by meeting the barrier, not by saying so
        self.live.add(name)
        self._live_since[name] = self.frame + 1
        log.info("wall %s joined", name)

    def _admit(self, name: str, why: str) -> None:
        """Take a wall (back) into the barrier: it is waited for from the next frame on."""
        self.live.add(name)
        self.dropped.discard(name)
        self._streak.pop(name, None)
        self._live_since[name] = self.frame + 1
        self._rejoined.append(name)
        log.info("wall %s is back (%s)", name, why)

    def _met(self, name: str, frame: int) -> None:
        """A dropped wall answered ``frame`` within its timeout: one more frame of probation."""
        last, run = self._streak.get(name, (-2, 0))
        if frame <= last:
            return
        run = run + 1 if frame == last + 1 else 1
        self._streak[name] = (frame, run)
        need = self._need.get(name, self.readmit_frames)
        if run >= need:
            self._admit(name, f"met {run} barriers in a row" if need > 1 else f"READY for frame {frame}")

    def open(self, frame: int, now: float) -> None:
        self.frame, self._opened = frame, now
        self._opened_at[frame] = now
        for old in [f for f in self._opened_at if f < frame - 3]:
            del self._opened_at[old]
        self._waiting = set(self.live)
        self._pending = set(self.live)
        self._arrivals, self._render, self._entries = {}, {}, {}

    def ready(self, frame: int, body: Ready, now: float) -> bool:
        """Record a READY; False if it is for another frame or from an unknown wall.

        A READY for a recent frame from a wall outside the barrier proves it receives frames and
        answers: it takes part from the next frame on.
        """
        name = body.name
        if name not in self.known:
            return False
        if frame != self.frame:
            opened = self._opened_at.get(frame)
            if name not in self.live and opened is not None and frame < self.frame:
                if name in self.dropped:
                    if now - opened <= self.timeout_s:
                        self._met(name, frame)
                else:
                    self._admit(name, f"READY for frame {frame}")
            return False
        if name in self._arrivals:
            return False
        self._arrivals[name] = now - self._opened
        self._render[name] = body.render_ms
        self._entries[name] = body.entries
        self._pending.discard(name)
        if name in self.dropped:
            if now - self._opened <= self.timeout_s:
                self._met(name, frame)
        elif name not in self.live:
            self._admit(name, f"READY for frame {frame}")
        return True

    def complete(self, now: float) -> bool:
        return not self._pending or now - self._opened >= self.timeout_s

    def remaining(self, now: float) -> float:
        return max(0.0, self.timeout_s - (now - self._opened))

    def close(self, now: float) -> BarrierResult:
        late = sorted(self._pending)
        for name in late:
            self._drop(name)
        for name in list(self._need):  # long enough live: forgiven
            since = self._live_since.get(name)
            if name in self.live and since is not None and self.frame - since >= self.readmit_frames_max:
                del self._need[name]
        rejoined, self._rejoined = self._rejoined, []
        return BarrierResult(
            self.frame, now - self._opened, dict(self._arrivals), dict(self._render), late,
            rejoined, self._divergence(), sorted(self.dropped),
        )  # fmt: skip

    def _drop(self, name: str) -> None:
        self.live.discard(name)
        self.dropped.add(name)
        self.drops[name] = self.drops.get(name, 0) + 1
        need = self._need.get(name)
        need = self.readmit_frames if need is None else min(self.readmit_frames_max, 2 * need)
        self._need[name] = need
        self._streak.pop(name, None)
        log.warning("wall %s missed the %.0f ms barrier of frame %d; left out until it meets %d in a row",
                    name, self.timeout_s * 1000, self.frame, need)  # fmt: skip

    def leave(self, name: str) -> None:
        """A wall said BYE: it is no longer waited for, and rejoins like a new wall."""
        self.live.discard(name)
        self.connected.discard(name)
        self._waiting.discard(name)  # not waited for in the frame now open either
        self._pending.discard(name)
        self.dropped.discard(name)
        self._streak.pop(name, None)

    def _divergence(self) -> list[str]:
        """One line per (object, eye) that two walls classified differently; one dict lookup per
        entry while they agree (the usual case), the grouping only for the pairs that differ."""
        first: dict[tuple[int, int], int] = {}
        differ: set[tuple[int, int]] = set()
        for entries in self._entries.values():
            for obj, eye, digest in entries:
                key = (obj, eye)
                if first.setdefault(key, digest) != digest:
                    differ.add(key)
        if not differ:
            return []
        seen: dict[tuple[int, int], dict[int, list[str]]] = {}
        for wall, entries in self._entries.items():
            for obj, eye, digest in entries:
                if (obj, eye) in differ:
                    seen.setdefault((obj, eye), {}).setdefault(digest, []).append(wall)
        out = []
        for (obj, eye), digests in sorted(seen.items()):
            if len(digests) > 1:
                groups = "; ".join(f"{','.join(sorted(w))}: {d:08x}" for d, w in digests.items())
                out.append(
                    f"frame {self.frame}: object {obj} {EYE_NAMES[eye]} eye classified differently ({groups})"
                )
        return out
