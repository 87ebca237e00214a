"""The walls' clocks and swap times, as the master sees them (pure; fed by the conductor).

Every READY of a wall that sends the timing block (``READY_TIMING``) is one four-timestamp
exchange: the FRAME's send time ``t0`` (master), its arrival at the wall ``t1`` and the READY's
send time ``t2`` (wall), the READY's arrival ``t3`` (master). Each wall's
:class:`cluster.clock.RemoteClock` turns them into an offset and a drift, and every time a wall
reports on its own clock is mapped onto the master's through it before it is subtracted from a
master time: the FRAME's arrival (``frame_latency_ms``), when its swap returned (``swap_ms``) and
when the GL finished drawing (``gpu_done_ms``), each in ms after the FRAME was published.

A wall whose estimated offset is within its least round-trip delay (or :data:`SAME_CLOCK_S`) of
0 cannot be told apart from a wall on the master's own clock (each exchange bounds the true
offset within half its delay of its estimate), and on one host the monotonic clocks are the same
clock: its times are used as they are (``same_clock`` in the summary), so the spread between
walls on one host carries no estimation noise; a wall on another host whose clock happened to be
that close is then off by less than that bound.

A wall reports frame N's swap in its READY for frame N + 1, so frame N's swap spread is known
once frame N + 1's barrier closed (the stats row of frame N is written then).
"""

from __future__ import annotations

from cave.wire.protocol import Ready
from cluster.clock import RemoteClock

#: frames whose send times and swap reports are kept (a late READY of an older frame is dropped)
KEPT_FRAMES = 8
#: an estimated offset this close to 0 (s), or within the round-trip delay, is taken as the same clock
SAME_CLOCK_S = 0.5e-3


class WallTiming:
    """The walls' clocks (``clocks``: wall -> :class:`RemoteClock`) and their reported times."""

    def __init__(self, walls: list[str] | None = None):
        self.walls = set(walls) if walls is not None else None  # None: any name (tests)
        self.clocks: dict[str, RemoteClock] = {}
        self._sent: dict[int, float] = {}  # frame -> when its FRAME was published (master clock)
        self._times: dict[int, dict[str, dict[str, float]]] = {}  # frame -> kind -> wall -> master time
        self.last_spread_ms = -1.0  # swap spread of the newest frame with two or more swaps known

    def opened(self, frame: int, sent: float) -> None:
        """Frame ``frame``'s FRAME was published at ``sent``."""
        self._sent[frame] = sent
        for old in [f for f in self._sent if f < frame - KEPT_FRAMES]:
            del self._sent[old]
            self._times.pop(old, None)

    def local(self, wall: str, t: float) -> float:
        """A time of ``wall``'s clock on the master's (as it is where the two are one clock)."""
        clock = self.clocks.get(wall)
        if clock is None or self.same_clock(wall):
            return t
        return clock.to_local(t)

    def same_clock(self, wall: str) -> bool:
        clock = self.clocks.get(wall)
        e = clock.estimate() if clock is not None else None
        return e is None or abs(e.offset_s) <= max(e.delay_s, SAME_CLOCK_S)

    def ready(self, frame: int, body: Ready, sent_t: float, now: float) -> None:
        """A READY for ``frame`` sent at ``sent_t`` (the wall's clock), received ``now`` (master)."""
        name = body.name
        if not body.timed or (self.walls is not None and name not in self.walls):
            return
        clock = self.clocks.setdefault(name, RemoteClock())
        t0 = self._sent.get(frame)
        if t0 is not None and body.received_t is not None:
            clock.add(t0, body.received_t, sent_t, now)
            self._note(frame, "received", name, self.local(name, body.received_t))
        if body.swap_frame in self._sent:
            if body.swap_t is not None:
                self._note(body.swap_frame, "swap", name, self.local(name, body.swap_t))
            if body.gpu_t is not None:
                self._note(body.swap_frame, "gpu", name, self.local(name, body.gpu_t))

    def _note(self, frame: int, kind: str, wall: str, t: float) -> None:
        self._times.setdefault(frame, {}).setdefault(kind, {})[wall] = t

    def swap_spread_ms(self, frame: int) -> float | None:
        """First to last swap of ``frame`` across the walls (ms); None with fewer than two known."""
        swaps = self._times.get(frame, {}).get("swap", {})
        if len(swaps) < 2:
            return None
        return (max(swaps.values()) - min(swaps.values())) * 1e3

    def closed(self, frame: int) -> None:
        """Frame ``frame``'s barrier closed: the previous frame's swaps are in (for the overlay)."""
        spread = self.swap_spread_ms(frame - 1)
        if spread is not None:
            self.last_spread_ms = spread

    def row(self, frame: int) -> dict:
        """Frame ``frame``'s figures for its stats row (ms after its FRAME was published)."""
        sent = self._sent.get(frame)
        times = self._times.get(frame, {})
        if sent is None:
            return {}

        def ms(kind: str) -> dict[str, float]:
            return {w: round((t - sent) * 1e3, 3) for w, t in sorted(times.get(kind, {}).items())}

        spread = self.swap_spread_ms(frame)
        return {"swap_ms": ms("swap"), "swap_spread_ms": None if spread is None else round(spread, 3),
                "gpu_done_ms": ms("gpu"), "frame_latency_ms": ms("received")}  # fmt: skip

    def estimates(self) -> dict[str, dict]:
        """Each wall's clock: offset (ms), drift (ppm), least delay (ms), exchanges, same_clock."""
        out = {}
        for wall, clock in sorted(self.clocks.items()):
            e = clock.estimate()
            if e is not None:
                out[wall] = {**e.as_dict(), "same_clock": self.same_clock(wall)}
        return out
