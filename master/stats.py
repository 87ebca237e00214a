"""The master's statistics, in one schema: a row per frame and a summary per session.

Both are written by the master (``cave master --stats FILE --summary FILE``) and read by
``cave run``'s progress display and report (:mod:`tools.report`), so the field names live here
once. Times are seconds (``*_t`` on the master's monotonic clock) or milliseconds (``*_ms``).

* :class:`FrameStats`: one JSON line per frame, flushed as it is written, so a reader of a
  running (or killed) master sees every complete frame; a torn last line is skipped.
* :class:`Summary`: one JSON object at the end of a session.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import IO, Any


@dataclass(frozen=True)
class ObjectStats:
    name: str
    omega: float  # rad/s, the line-of-sight angular velocity
    suppressed: str  # "none", "left" or "right": the eye drawn without the highlight
    switching: bool
    grabbed: bool


@dataclass(frozen=True)
class FrameStats:
    frame: int
    publish_t: float
    sample_t: float | None  # the newest head sample's time, None without one
    sample_age_ms: float | None  # publish - sample time
    master_us: float  # the master's own work for the frame
    barrier_wait_ms: float  # FRAME published -> SWAP
    swap_skew_ms: float  # spread of the READY arrivals
    ready_ms: dict[str, float]  # wall -> FRAME published -> its READY
    render_ms: dict[str, float]  # wall -> its compute and draw
    late: list[str]  # walls that missed this frame's barrier (now left out)
    rejoined: list[str]  # walls taken back into the barrier at this frame
    live: list[str]  # walls the barrier waited for
    divergence: list[str]
    objects: list[ObjectStats]
    tracking_stale: bool = False  # the newest head sample is older than tracking.stale_s
    probation: list[str] = field(default_factory=list)  # dropped walls proving themselves
    # the walls' own times, each mapped onto the master's clock (master.timing), ms after the
    # FRAME was published; known once the next frame's READYs came (the row is written then)
    swap_ms: dict[str, float] = field(default_factory=dict)  # wall -> its swap (present) returned
    swap_spread_ms: float | None = None  # first to last swap across the walls; None with fewer than two
    gpu_done_ms: dict[str, float] = field(default_factory=dict)  # wall -> its GL finished the frame (GL_TIMESTAMP)
    frame_latency_ms: dict[str, float] = field(default_factory=dict)  # wall -> the FRAME reached it

    def to_json(self) -> str:
        """The row as one JSON line: the fields in their order, each object as its fields (what
        ``json.dumps(asdict(self))`` writes, without asdict's deep copy: 3.4 µs per wall of a
        64-wall frame went to it, bench_scale)."""
        row = {name: getattr(self, name) for name in _FRAME_FIELDS}
        row["objects"] = [{name: getattr(o, name) for name in _OBJECT_FIELDS} for o in self.objects]
        return json.dumps(row, allow_nan=False)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FrameStats:
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in d.items() if k in known}
        values["objects"] = [ObjectStats(**o) for o in d.get("objects", [])]
        return cls(**values)


_FRAME_FIELDS = tuple(f.name for f in fields(FrameStats))
_OBJECT_FIELDS = tuple(f.name for f in fields(ObjectStats))


@dataclass(frozen=True)
class Outage:
    """A stretch of frames drawn from stale tracking (the last good poses held)."""

    first_frame: int
    last_frame: int  # -1 while it lasts
    seconds: float


@dataclass
class Summary:
    frames: int = 0
    late: dict[str, int] = field(default_factory=dict)  # wall -> frames it missed
    divergences: int = 0
    bad_messages: int = 0
    first_head_t: float | None = None
    last_head_t: float | None = None
    switch_events: list[dict] = field(default_factory=list)
    interaction_events: list[dict] = field(default_factory=list)
    stale_frames: int = 0
    outages: list[Outage] = field(default_factory=list)
    drops: dict[str, int] = field(default_factory=dict)  # wall -> times it was left out (flapping)
    impostors: int = 0  # HELLO/READY/BYE naming a wall other than the key that signed it
    outside_episodes: int = 0  # times the head (or an eye) left the CAVE or met a wall's plane
    outside_events: list[str] = field(default_factory=list)  # the first few, in full
    skipped_log_lines: int = 0  # replayed tracking-log lines that could not be used
    tracking_problem_count: int = 0  # every problem the tracking source reported
    tracking_problems: list[str] = field(default_factory=list)  # the first few, in full
    app: str = ""  # the application's class name (cave.app)
    app_errors: int = 0  # master-side application callbacks that raised
    app_errors_by_callback: dict[str, int] = field(default_factory=dict)  # the same, per callback (update, start, stop)
    app_payload_errors: int = 0  # frames whose payload did not fit app.max_payload_bytes (or was not JSON)
    app_dropped_messages: int = 0  # application messages dropped with those payloads
    app_failed_updates: int = 0  # updates that raised: their frames carried the last good state
    clock_restarts: int = 0  # tracking times that jumped back by more than CLOCK_RESTART_S (a restarted clock)
    # wall -> its clock against the master's: offset_ms, drift_ppm, delay_ms, exchanges, same_clock
    clocks: dict[str, dict] = field(default_factory=dict)

    def write(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1))

    @classmethod
    def read(cls, path: str | Path) -> Summary:
        """The summary at ``path``; an empty one where the master wrote none (it crashed)."""
        p = Path(path)
        if not p.is_file():
            return cls()
        try:
            d = json.loads(p.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            return cls()
        known = {f.name for f in fields(cls)}
        values = {k: v for k, v in d.items() if k in known}
        values["outages"] = [Outage(**o) for o in d.get("outages", [])]
        return cls(**values)


class FrameStatsWriter:
    """Append :class:`FrameStats` rows to a JSON Lines file, one flushed line each."""

    def __init__(self, path: str | Path):
        self._file: IO[str] = Path(path).open("w", encoding="utf-8")  # noqa: SIM115 (closed by close())
        self.count = 0

    def write(self, row: FrameStats) -> None:
        self._file.write(row.to_json() + "\n")
        self._file.flush()
        self.count += 1

    def close(self) -> None:
        self._file.close()


def read_frame_stats(path: str | Path) -> list[FrameStats]:
    """Every complete row of a frame-stats file (a torn last line of a killed master is skipped)."""
    p = Path(path)
    if not p.is_file():
        return []
    out = []
    with p.open("rb") as f:
        for line in f:
            try:
                out.append(FrameStats.from_dict(json.loads(line)))
            except (json.JSONDecodeError, UnicodeDecodeError, TypeError):
                continue
    return out


def count_frames(path: str | Path) -> int:
    """How many complete rows the file holds, without decoding them (for progress displays)."""
    try:
        with Path(path).open("rb") as f:
            return sum(1 for line in f if line.endswith(b"\n"))
    except OSError:
        return 0


def rounded(value: float | None, digits: int = 3) -> float | None:
    """``value`` rounded for the stats files; None and non-finite values become None."""
    return None if value is None or not math.isfinite(value) else round(value, digits)
