"""Benchmark of true swap times and clocks across hosts: swap spread next to READY spread, clock errors.

    python benchmarks/bench_swap.py [--quick] [--frames N] [--screenshot PNG]

Table 1 runs ``cave run --frames N`` on the bundled CAVE (three GL walls on this machine, headless
PNG output, or ``--window`` windows under a private Xvfb) and prints, from its ``stats.json``,
per frame: the READY spread (first to last READY at the master), the swap spread (first to last
of the times the walls' swaps returned, each mapped onto the master's clock) and, per wall, when
its swap returned and when its GL finished the frame (GL_TIMESTAMP), in ms after the FRAME was
published (p50, p99, max over the frames).

Table 2 runs the master and three null walls with the ``front`` wall in a Linux time namespace
whose ``CLOCK_MONOTONIC`` is 3 h ahead (``unshare --time --monotonic``: it stands for a wall on
another host; skipped with the reason where namespaces are not permitted) and prints the master's
clock estimate of each wall against the true offset, and the error of the latencies it reports
for that wall (FRAME publish -> the wall received it, and -> its swap returned) against the
wall's own records with the namespace's exact offset taken off.

``--screenshot PNG`` (with ``--window``): while the windowed run is half done, the Xvfb screen is
saved to PNG (Pillow's ``ImageGrab`` over XCB): the three walls' windows with their statistics
overlay (``cave run --overlay``).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
AHEAD_S = 3 * 3600


def pct(values: list[float]) -> tuple[str, str, str]:
    v = sorted(values)
    if not v:
        return "-", "-", "-"
    return tuple(f"{x:.3f}" for x in (v[len(v) // 2], v[min(len(v) - 1, int(0.99 * len(v)))], v[-1]))  # type: ignore[return-value]


def xvfb(width: int, height: int) -> tuple[subprocess.Popen, str]:
    read, write = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", f"{width}x{height}x24", "-nolisten",
                             "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)  # fmt: skip
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    return proc, f":{number}"


def table1(frames: int, window: bool, screenshot: Path | None, resolution: str) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench_swap_"))
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    server = None
    argv = [sys.executable, "-m", "tools.cli", "run", "--frames", str(frames), "--out", str(out / "run"),
            "--overwrite", "--resolution", resolution, "--every", str(max(1, frames))]  # fmt: skip
    if window:
        w, h = (int(v) for v in resolution.split("x"))
        server, display = xvfb(20 + 3 * (w + 16), 40 + h + 20)
        env["DISPLAY"] = display
        argv += ["--window", "--overlay", "--stereo", "mono"]
    try:
        run = subprocess.Popen(
            argv, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        if screenshot is not None and window:
            from PIL import ImageGrab

            rows = out / "run" / "logs" / "frames.jsonl"
            while run.poll() is None:  # the shot once half the frames are done (polled: a script, not a test)
                if rows.is_file() and sum(1 for _ in rows.open()) >= frames // 2:
                    ImageGrab.grab(xdisplay=env["DISPLAY"]).save(screenshot)
                    print(f"screenshot: {screenshot}")
                    break
                time.sleep(0.2)
        text, _ = run.communicate(timeout=600)
        if run.returncode != 0:
            print(text[-3000:])
            raise SystemExit(f"cave run failed ({run.returncode})")
        stats = json.loads((out / "run" / "stats.json").read_text())
    finally:
        if server is not None:
            server.terminate()
            server.wait(10)
    rows = stats["per_frame"]
    walls = stats["walls"]
    how = "windows under Xvfb, overlay on" if window else "headless PNG"
    print(f"\nTable 1: cave run --frames {frames} ({how}, {resolution}), {stats['fps']} fps; ms")
    print(f"{'figure':<34}{'p50':>9}{'p99':>9}{'max':>9}")
    lines = [("READY spread", [r["ready_spread_ms"] for r in rows]),
             ("swap spread", [r["swap_spread_ms"] for r in rows if r["swap_spread_ms"] is not None]),
             ("FRAME -> SWAP (barrier wait)", [r["barrier_wait_ms"] for r in rows])]  # fmt: skip
    for wall in walls:
        lines.append(
            (f"FRAME -> {wall} swap returned", [r["swap_ms"][wall] for r in rows if wall in r["swap_ms"]])
        )
        lines.append(
            (f"FRAME -> {wall} GL done", [r["gpu_done_ms"][wall] for r in rows if wall in r["gpu_done_ms"]])
        )
    for name, values in lines:
        print(f"{name:<34}" + "".join(f"{x:>9}" for x in pct(values)))
    print("clocks: " + ", ".join(f"{w} {c['offset_ms']:+.3f} ms (same clock: {c['same_clock']})"
                                 for w, c in stats["clocks"].items()))  # fmt: skip
    shutil.rmtree(out, ignore_errors=True)


def table2(frames: int) -> None:
    from tests.integration.test_swap_clock import _time_namespaces

    why = _time_namespaces()
    if why:
        print(f"\nTable 2: skipped: {why}")
        return
    import yaml

    from cluster.sockets import free_port

    tmp = Path(tempfile.mkdtemp(prefix="bench_clock_"))
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["cluster"]["master"] = f"tcp://127.0.0.1:{free_port()}"
    data["cluster"]["ready"] = f"tcp://127.0.0.1:{free_port()}"
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    config = tmp / "walls.yaml"
    config.write_text(yaml.safe_dump(data))
    cave = [sys.executable, "-m", "tools.cli"]
    procs = []
    for name in ("left", "front", "right"):
        prefix = (
            ["unshare", "--time", "--fork", "--kill-child", "--monotonic", str(AHEAD_S)]
            if name == "front"
            else []
        )
        procs.append(subprocess.Popen([*prefix, *cave, "wall", name, "--config", str(config), "--renderer", "null",
                                       "--exit-on-bye", "--presented", str(tmp / f"presented_{name}.jsonl")],
                                      cwd=ROOT, stderr=subprocess.DEVNULL))  # fmt: skip
    master = subprocess.run([*cave, "master", "--config", str(config), "--frames", str(frames), "--wait-walls", "60",
                             "--stats", str(tmp / "stats.jsonl"), "--summary", str(tmp / "summary.json")],
                            cwd=ROOT, capture_output=True, text=True, timeout=600)  # fmt: skip
    for p in procs:
        p.wait(60)
    if master.returncode != 0:
        raise SystemExit(master.stderr[-2000:])
    rows = [json.loads(line) for line in (tmp / "stats.jsonl").read_text().splitlines()]
    summary = json.loads((tmp / "summary.json").read_text())
    log = {
        r["frame"]: r
        for r in map(json.loads, (tmp / "presented_front.jsonl").read_text().splitlines())
        if "frame" in r
    }
    print(f"\nTable 2: master and 3 null walls, front in a time namespace {AHEAD_S} s ahead, {frames} frames")
    print(
        f"{'wall':<8}{'true offset ms':>16}{'estimate ms':>16}{'error ms':>10}{'delay ms':>10}{'drift ppm':>11}"
    )
    for wall, c in summary["clocks"].items():
        true = AHEAD_S * 1e3 if wall == "front" else 0.0
        shown = c["offset_ms"] if not c["same_clock"] else 0.0
        print(
            f"{wall:<8}{true:>16.3f}{shown:>16.3f}{shown - true:>10.4f}{c['delay_ms']:>10.3f}{c['drift_ppm']:>11.2f}"
        )
    lat, swap = [], []
    for r in rows[20:-1]:
        truth = log.get(r["frame"])
        if truth is None or "front" not in r["swap_ms"]:
            continue
        lat.append(abs(r["frame_latency_ms"]["front"] - (truth["frame_latency_s"] - AHEAD_S) * 1e3))
        swap.append(abs(r["swap_ms"]["front"] - (truth["t"] - AHEAD_S - r["publish_t"]) * 1e3))
    print(f"{'front: error of the master figure (ms)':<44}{'p50':>9}{'p99':>9}{'max':>9}")
    print(f"{'  FRAME publish -> received':<44}" + "".join(f"{x:>9}" for x in pct(lat)))
    print(f"{'  FRAME publish -> swap returned':<44}" + "".join(f"{x:>9}" for x in pct(swap)))
    raw = [r["frame_latency_s"] * 1e3 for r in log.values()]
    print(f"(the wall's own frame_latency_s, two clocks subtracted: p50 {pct(raw)[0]} ms)")
    shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames")
    p.add_argument("--frames", type=int, default=300)
    p.add_argument(
        "--window", action="store_true", help="Table 1 in windows under a private Xvfb, overlay on"
    )
    p.add_argument("--screenshot", type=Path, help="with --window: save the screen half-way through here")
    p.add_argument("--resolution", default="480x384")
    a = p.parse_args()
    frames = 90 if a.quick else a.frames
    table1(frames, a.window, a.screenshot, a.resolution)
    table2(frames)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
