"""True swap times and clocks across hosts (issue 24): real processes over 127.0.0.1.

The walls report when their swap returned and when each FRAME arrived (READY's timing block);
the master maps those times onto its clock and writes them per frame. A wall run in a Linux time
namespace whose monotonic clock is hours ahead stands for a wall on another host: its offset
must be found, and its latencies and swap times must be right within 1 ms (the namespace's
offset is known exactly, so each figure has a true value to compare with).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from tests.integration.helpers import ROOT, Proc, cluster_config, jsonl
from tests.timing import scaled

WALLS = ("left", "front", "right")
AHEAD_S = 3 * 3600  # the namespaced wall's monotonic clock, ahead of the host's


def wall(start, config, name, tmp_path, *extra):
    return start("wall", name, "--config", str(config), "--renderer", "null", "--exit-on-bye",
                 "--presented", str(tmp_path / f"presented_{name}.jsonl"), *extra)  # fmt: skip


def presented(tmp_path, name):
    return {r["frame"]: r for r in jsonl(tmp_path / f"presented_{name}.jsonl") if "frame" in r}


def run_master(procs, config, tmp_path, frames):
    master = procs("master", "--config", str(config), "--frames", str(frames), "--wait-walls", f"{scaled(20):.1f}",
                   "--stats", str(tmp_path / "stats.jsonl"), "--summary", str(tmp_path / "summary.json"))  # fmt: skip
    assert master.wait(scaled(60)) == 0, master.text
    return jsonl(tmp_path / "stats.jsonl"), json.loads((tmp_path / "summary.json").read_text())


def test_every_frame_has_the_walls_swap_times_next_to_the_ready_spread(procs, tmp_path):
    config = cluster_config(tmp_path)
    walls = [wall(procs, config, n, tmp_path) for n in WALLS]
    rows, summary = run_master(procs, config, tmp_path, 60)
    for w in walls:
        assert w.wait(scaled(30)) == 0, w.text
    assert [r["frame"] for r in rows] == list(range(60))
    logs = {n: presented(tmp_path, n) for n in WALLS}
    for r in rows[:-1]:  # the last frame's swaps would come with a READY that never comes
        assert set(r["swap_ms"]) == set(WALLS), r
        # on one host the clocks are one: each swap is exactly the wall's own record of it
        for n in WALLS:
            assert r["swap_ms"][n] == pytest.approx((logs[n][r["frame"]]["t"] - r["publish_t"]) * 1e3, abs=2e-3)
            # a wall swaps after the SWAP, which follows the barrier; it received the FRAME before its READY
            assert r["swap_ms"][n] >= r["barrier_wait_ms"] - 1e-3
            assert 0 <= r["frame_latency_ms"][n] <= r["ready_ms"][n] + 1e-3
        spread = max(r["swap_ms"].values()) - min(r["swap_ms"].values())
        assert r["swap_spread_ms"] == pytest.approx(spread, abs=2e-3)
    assert rows[-1]["swap_ms"] == {} and rows[-1]["swap_spread_ms"] is None
    assert set(summary["clocks"]) == set(WALLS)
    assert all(c["same_clock"] and c["exchanges"] >= 30 for c in summary["clocks"].values()), summary["clocks"]


def _time_namespaces() -> str | None:
    """Why a wall cannot run in a time namespace here (None: it can)."""
    if not sys.platform.startswith("linux") or shutil.which("unshare") is None:
        return "time namespaces need Linux and unshare(1)"
    probe = [sys.executable, "-c", "import time; print(time.monotonic())"]
    try:
        ahead = subprocess.run(["unshare", "--time", "--fork", "--monotonic", str(AHEAD_S), *probe],
                               capture_output=True, text=True, timeout=30)  # fmt: skip
        here = subprocess.run(probe, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"unshare --time failed: {exc}"
    if ahead.returncode != 0:
        return f"unshare --time is not permitted here: {ahead.stderr.strip()[:200]}"
    if float(ahead.stdout) - float(here.stdout) < AHEAD_S - 60:
        return "unshare --time ran, but the monotonic clock was not moved (no kernel support)"
    return None


class AheadProc(Proc):
    """A ``cave`` subprocess in a new time namespace whose CLOCK_MONOTONIC is ``AHEAD_S`` ahead."""

    def __init__(self, *args: str):
        import os
        import queue
        import threading

        self.args = args
        self.p = subprocess.Popen(
            ["unshare", "--time", "--fork", "--kill-child", "--monotonic", str(AHEAD_S),
             sys.executable, "-m", "tools.cli", *args], cwd=ROOT, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"),
        )  # fmt: skip
        self.lines = []
        self._q = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()


def test_a_wall_hours_ahead_in_a_time_namespace_has_its_latencies_right_within_1_ms(procs, tmp_path):
    why = _time_namespaces()
    if why:
        pytest.skip(why)
    config = cluster_config(tmp_path)
    ahead: list[Proc] = []

    def start(*args):
        p = AheadProc(*args) if args[1] == "front" else procs(*args)
        if args[1] == "front":
            ahead.append(p)
        return p

    try:
        walls = [wall(start, config, n, tmp_path) for n in WALLS]
        rows, summary = run_master(procs, config, tmp_path, 150)
        for w in walls:
            assert w.wait(scaled(30)) == 0, w.text
    finally:
        for p in ahead:
            p.kill()
    # 1 ms on a quiet machine; the estimate's error is half the round trip of its best exchange,
    # which a loaded machine lengthens: the tolerance grows with the measured slowness (tests/timing.py)
    tol_ms = scaled(1.0)
    clock = summary["clocks"]["front"]
    assert not clock["same_clock"] and clock["offset_ms"] == pytest.approx(AHEAD_S * 1e3, abs=tol_ms), clock
    assert summary["clocks"]["left"]["same_clock"]
    log = presented(tmp_path, "front")
    checked = 0
    # after three filter windows (48 exchanges): the first windows hold the start-up's long round
    # trips (and, under pytest-xdist, a neighbour test's load), which bound the estimate's error
    # only to half of them (a clean-clone run: 1.15 ms off at frame 20; 0.04 ms from frame 50)
    for r in rows[50:-1]:
        truth = log[r["frame"]]
        # the wall's own record, on its clock, with the namespace's exact offset taken off
        true_swap_ms = (truth["t"] - AHEAD_S - r["publish_t"]) * 1e3
        true_latency_ms = (truth["frame_latency_s"] - AHEAD_S) * 1e3
        assert r["swap_ms"]["front"] == pytest.approx(true_swap_ms, abs=tol_ms), r
        assert r["frame_latency_ms"]["front"] == pytest.approx(true_latency_ms, abs=tol_ms), r
        assert r["swap_ms"]["front"] >= r["barrier_wait_ms"] - 1.0
        checked += 1
    assert checked >= 90
