"""master.timing: the walls' times onto the master's clock, the swap spread, same-clock walls."""

from __future__ import annotations

import pytest

from cave.wire.protocol import Ready
from master.timing import WallTiming

PERIOD, UP, WORK, DOWN, SWAP_AFTER = 1 / 60, 0.3e-3, 4e-3, 0.3e-3, 6e-3


def session(offsets: dict[str, float], frames: int = 40, late: dict[str, float] | None = None) -> WallTiming:
    """Walls whose clocks are ``offsets`` (s) ahead of the master's; each swaps SWAP_AFTER (+ its
    ``late`` s) after the FRAME was published and reports it in its next READY."""
    late = late or {}
    timing = WallTiming(list(offsets))
    swapped: dict[str, tuple[int, float]] = {}
    for f in range(frames):
        t0 = 100.0 + f * PERIOD
        timing.opened(f, t0)
        for k, (wall, off) in enumerate(offsets.items()):
            t1 = t0 + UP + off
            t2 = t1 + WORK
            t3 = t2 - off + DOWN + k * 1e-4  # the legs differ by 0.1 ms per wall
            frame, swap_t = swapped.get(wall, (0, None))
            timing.ready(f, Ready(wall, 0, 1.0, (), t1, frame, swap_t, None), t2, t3)
            swapped[wall] = (f, t0 + SWAP_AFTER + late.get(wall, 0.0) + off)
        timing.closed(f)
    return timing


def test_a_wall_hours_ahead_is_mapped_onto_the_masters_clock():
    t = session({"left": 0.0, "front": 3 * 3600.0})
    est = t.estimates()
    assert not est["front"]["same_clock"] and est["front"]["offset_ms"] == pytest.approx(3 * 3600e3, abs=0.06)  # half the legs' asymmetry
    assert est["left"]["same_clock"]
    row = t.row(35)  # (the master asks for a row one frame after it; older frames are forgotten)
    for wall in ("left", "front"):
        assert row["frame_latency_ms"][wall] == pytest.approx(UP * 1e3, abs=0.06)
        assert row["swap_ms"][wall] == pytest.approx(SWAP_AFTER * 1e3, abs=0.06)
    assert row["swap_spread_ms"] == pytest.approx(0.0, abs=0.06)
    assert row["gpu_done_ms"] == {}


def test_the_swap_spread_is_the_lagging_walls_delay_and_reaches_the_overlay():
    t = session({"left": 0.0, "front": 0.0, "right": 0.0}, late={"right": 2.5e-3})
    row = t.row(36)
    assert row["swap_spread_ms"] == pytest.approx(2.5, abs=1e-6)
    assert max(row["swap_ms"], key=row["swap_ms"].get) == "right"
    assert t.last_spread_ms == pytest.approx(2.5, abs=1e-6)  # what the next SWAP carries
    # the last frame's swaps never came: no spread; an unknown frame: no row
    assert t.row(39)["swap_spread_ms"] is None and t.row(39)["swap_ms"] == {}
    assert t.row(12345) == {}


def test_older_walls_and_unknown_names_are_ignored():
    t = WallTiming(["left"])
    t.opened(0, 1.0)
    t.ready(0, Ready("left", 0, 1.0), 1.01, 1.02)  # an older wall: no timing block
    t.ready(0, Ready("stranger", 0, 1.0, (), 1.0, 0, 1.0), 1.01, 1.02)
    assert t.estimates() == {} and t.row(0)["swap_ms"] == {}
