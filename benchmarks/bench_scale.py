"""Benchmark of the cluster's scale (issue 24): 3 to 64 walls per master.

    python benchmarks/bench_scale.py [--quick] [--walls 3,8,16,32,64] [--only-master] [--profile N]

Table 1 (in process, no sockets, no other process): the master's own Python per frame with N
fake walls that answer READY as fast as possible. A real :class:`master.master.Master` (its
composer, application host, conductor, barrier and a stats file) runs against a fake link:
publishing encodes the FRAME, and the READYs of all N walls (pre-encoded, with two objects'
classification digests per eye each, so the divergence check has work) are then handed to the
master's inbox path one per drain (each decoded there, as :class:`cluster.inbox.Inbox` does),
the worst case of READYs arriving one at a time. So the figure is the master's Python alone,
apart from the OS and the walls' scheduling; ``per wall`` is the growing part divided by N
(flat means linear in N: nothing is quadratic). ``--profile N`` prints cProfile's top entries
for N walls.

Table 2 (real processes, loopback): a master and N ``cave wall NAME --renderer null``
processes (matte scene: no classification), 120 Hz, and in the same run, interleaved, the floor:
N do-nothing pyzmq processes answering each FRAME-sized message at once (Table 2b of
``bench_cluster.py``). Barrier = FRAME published -> the last READY; wall work = the walls' own
READY ``render_ms``. On this 2-core machine N walls share 2 cores, so the big rows measure the
machine's scheduling as much as the cluster: they are run once, briefly.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
from bench_cluster import config_for as _bundled_config  # noqa: E402
from bench_cluster import floor_barrier, pct  # noqa: E402

from cave.config import load_config  # noqa: E402
from cave.wire.protocol import FRAME, Message, Ready, decode, encode  # noqa: E402
from cluster.inbox import Received  # noqa: E402

WALLS = (3, 8, 16, 32, 64)
RATE = 120.0


def config_for(tmp: Path, n: int, rate: float) -> Path:
    """bench_cluster's matte configuration with ``n`` panels 1 m wide on a circle around the user,
    its radius grown with ``n`` so that neighbours stay 0.5 m apart (no shared edges)."""
    path = _bundled_config(tmp, n, rate)
    data = yaml.safe_load(path.read_text())
    if n != 3:
        radius = max(2.0, 1.5 * n / (2 * math.pi))
        for k, w in enumerate(data["walls"]):
            a = 2 * math.pi * k / n
            c, s = math.cos(a), math.sin(a)
            x, z = radius * s, -radius * c
            ll = [x - 0.5 * c, 0.7, z - 0.5 * s]
            w["corners"] = {"lower_left": ll, "lower_right": [x + 0.5 * c, 0.7, z + 0.5 * s],
                            "upper_left": [ll[0], 1.7, ll[2]]}  # fmt: skip
    path.write_text(yaml.safe_dump(data))
    return path


# ---------------------------------------------------------------------- Table 1: in process
class _Out:
    """The master's PUB: encodes what is sent (the master's work); a FRAME wakes the fake walls."""

    def __init__(self, walls: _Walls):
        self.walls = walls
        self.dropped = 0

    def send(self, message: Message) -> bool:
        encode(message)
        if message.kind == FRAME:
            self.walls.answer(message.frame)
        return True

    def send_last(self, message: Message, linger_s: float = 0.5) -> None:
        encode(message)

    def close(self) -> None:
        pass


class _Walls:
    """N fake walls: their READYs for every frame are encoded before the clock runs."""

    def __init__(self, names: list[str], frames: int):
        entries = tuple((obj, eye, 0x1234ABCD + obj) for obj in range(2) for eye in (0, 1))
        self.raw = [[encode(Message(Ready(n, 7, 0.2, entries), frame=f, send_time=1.0)) for n in names]
                    for f in range(frames)]  # fmt: skip
        self.waiting: list[bytes] = []

    def answer(self, frame: int) -> None:
        self.waiting = list(reversed(self.raw[frame]))


class _Inbox:
    """The master's PULL, one READY per drain (decoded here, as the real inbox does)."""

    def __init__(self, walls: _Walls):
        self.walls = walls
        self.bad = 0

    def drain(self, timeout: float = 0.0, most: int = 1024) -> list[Received]:
        if not self.walls.waiting:
            return []
        return [Received(decode(self.walls.waiting.pop()))]

    def close(self) -> None:
        pass


class _Source:
    finished, status, problems = True, "", ()

    def read(self, timeout: float):
        return []


class _SocketOut:
    """The real master PUB, and N real PUSH sockets in this process that send their READYs as
    soon as a FRAME is published (the time they take is kept apart: it is not the master's)."""

    def __init__(self, out, walls: _Walls, pushes):
        self.out, self.walls, self.pushes = out, walls, pushes
        self.dropped = 0
        self.pushing = 0.0

    def send(self, message: Message) -> bool:
        ok = self.out.send(message)
        if message.kind == FRAME:
            t = time.perf_counter()
            for push, raw in zip(self.pushes, self.walls.raw[message.frame], strict=True):
                push.send(raw)
            self.pushing += time.perf_counter() - t
        return ok

    def send_last(self, message: Message, linger_s: float = 0.5) -> None:
        self.out.send_last(message, linger_s)

    def close(self) -> None:
        self.out.close()


def master_per_frame(n: int, frames: int, profile: bool = False, sockets: bool = False) -> tuple[list[float], str]:
    """The master's Python per frame (us) with ``n`` fake walls; cProfile's top lines if asked.
    ``sockets``: the master's real sockets on loopback and the walls' PUSH sockets in this process."""
    import zmq

    from cluster.sockets import MasterLink, master_link
    from master.master import Master

    tmp = Path(tempfile.mkdtemp(prefix="cave-scale-"))
    config = load_config(config_for(tmp, n, RATE))
    warm = 20 if sockets else 0
    walls = _Walls([w.name for w in config.walls], frames + warm)
    ctx = zmq.Context()
    pushes = []
    if sockets:
        link = master_link(ctx, config.cluster)
        for _ in range(n):
            push = ctx.socket(zmq.PUSH)
            push.connect(link.endpoints[1])
            pushes.append(push)
        out = _SocketOut(link.out, walls, pushes)
        link.out = out  # type: ignore[assignment]
    else:
        link = MasterLink(_Out(walls), _Inbox(walls))  # type: ignore[arg-type]
    master = Master(config, _Source(), link, stats_path=str(tmp / "stats.jsonl"))
    for w in config.walls:
        master.barrier.join(w.name)
    for _ in range(warm):  # the PUSH connections come up (their first READYs may miss a frame)
        master.step(0.0)
    late = sum(master.stats.late.values())
    times = []
    prof = cProfile.Profile() if profile else None
    clock = time.perf_counter
    for _ in range(frames):
        pushing = out.pushing if sockets else 0.0
        t0 = clock()
        if prof:
            prof.enable()
        master.step(0.0)
        if prof:
            prof.disable()
        times.append((clock() - t0 - ((out.pushing - pushing) if sockets else 0.0)) * 1e6)
    assert sum(master.stats.late.values()) == late and not master.stats.divergences, "every wall met the barrier"
    master.close()
    for push in pushes:
        push.close(linger=0)
    if sockets:
        link.inbox.close()
    ctx.destroy(linger=0)
    text = ""
    if prof:
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(18)
        text = s.getvalue()
    return times[frames // 10:], text  # the first tenth warms the caches


def table_master(walls: tuple[int, ...], frames: int, rounds: int, sockets: bool = False) -> dict[int, float]:
    if sockets:
        print(f"\nTable 1b. As Table 1 over the master's real sockets: its PUB and PULL on loopback, the N "
              f"walls' PUSH sockets in this process sending their READYs once FRAME is out (their send time "
              f"subtracted), {frames} frames, {rounds} interleaved rounds")  # fmt: skip
    else:
        print(f"\nTable 1. The master's Python per frame, in process: N fake walls answering READY at once, "
              f"one READY per drain, {frames} frames, {rounds} interleaved rounds")  # fmt: skip
    print(f"{'walls':>5} {'master us p50':>14} {'p99':>7} {'round p50s':>24} {'per wall us':>12}")
    got: dict[int, list[list[float]]] = {n: [] for n in walls}
    for _ in range(rounds):
        for n in walls:
            got[n].append(master_per_frame(n, frames, sockets=sockets)[0])
    p50 = {n: pct([v for r in got[n] for v in r], 0.5) for n in walls}
    base = min(walls)
    for n in walls:
        every = [v for r in got[n] for v in r]
        per = (p50[n] - p50[base]) / (n - base) if n != base else float("nan")
        rounds_text = " ".join(f"{pct(r, 0.5):.0f}" for r in got[n])
        print(f"{n:>5} {p50[n]:>14.0f} {pct(every, 0.99):>7.0f} {rounds_text:>24} {per:>12.1f}")
    print(f"(per wall: (p50 - p50 at {base} walls) / (N - {base}), the part that grows with N)")
    return p50


# ---------------------------------------------------------------------- Table 2: processes
def run_walls(tmp: Path, n: int, frames: int) -> tuple[list[dict], float]:
    """:func:`run_walls_once`, tried again once if the master failed (its log's end is printed):
    the ports are probed free before the processes bind them, and another program may take one."""
    try:
        return run_walls_once(tmp, n, frames)
    except subprocess.CalledProcessError:
        log = (tmp / f"master{n}.log").read_text(errors="replace").splitlines()
        print(f"({n} walls: the master failed, trying again; its log ended: {' | '.join(log[-3:])})", flush=True)
        return run_walls_once(tmp, n, frames)


def run_walls_once(tmp: Path, n: int, frames: int) -> tuple[list[dict], float]:
    """A master and ``n`` null walls as processes, at 120 Hz; the master's stats rows, start-up s."""
    config = config_for(tmp, n, RATE)
    data = yaml.safe_load(config.read_text())
    data["cluster"]["barrier_timeout_ms"] = 500.0  # 64 walls waking on 2 cores: measure, do not drop
    config.write_text(yaml.safe_dump(data))
    names = [w["name"] for w in data["walls"]]
    env = dict(os.environ, PYTHONUNBUFFERED="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    t0 = time.monotonic()
    walls = [subprocess.Popen([sys.executable, "-m", "tools.cli", "wall", w, "--config", str(config), "--renderer",
                               "null", "--exit-on-bye"], cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
             for w in names]  # fmt: skip
    stats = tmp / f"scale{n}.jsonl"
    try:
        subprocess.run([sys.executable, "-m", "tools.cli", "master", "--config", str(config), "--frames", str(frames),
                        "--wait-walls", "600", "--stats", str(stats)], cwd=ROOT, env=env,
                       stderr=(tmp / f"master{n}.log").open("w"), check=True, timeout=900)  # fmt: skip
    finally:
        for w in walls:
            try:
                w.wait(60)
            except subprocess.TimeoutExpired:
                w.kill()
    rows = [json.loads(x) for x in stats.read_text().splitlines()]
    return rows, time.monotonic() - t0


def table_processes(walls: tuple[int, ...], frames: int, master_p50: dict[int, float]) -> None:
    print(f"\nTable 2. Real processes on loopback at {RATE:.0f} Hz: master + N `cave wall --renderer null`, "
          f"and the floor (N do-nothing pyzmq processes) in the same run, {frames} frames each")  # fmt: skip
    print(f"{'walls':>5} {'barrier us p50':>15} {'p99':>7} {'floor us p50':>13} {'p99':>7} {'master us p50':>14} "
          f"{'in-process us':>14} {'wall work us p50':>17} {'late':>5} {'fps':>6} {'start s':>8}")  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix="cave-scale-"))
    for n in walls:
        rows, started = run_walls(tmp, n, frames)
        rows = rows[len(rows) // 10:]  # the first frames wake every wall for the first time
        floor = floor_barrier(n, frames, RATE)[frames // 10:]
        waits = [r["barrier_wait_ms"] * 1e3 for r in rows]
        work = [v * 1e3 for r in rows for v in r["render_ms"].values()]
        late = sum(len(r["late"]) for r in rows)
        fps = (len(rows) - 1) / (rows[-1]["publish_t"] - rows[0]["publish_t"])
        print(f"{n:>5} {pct(waits, 0.5):>15.0f} {pct(waits, 0.99):>7.0f} {pct(floor, 0.5):>13.0f} "
              f"{pct(floor, 0.99):>7.0f} {pct([r['master_us'] for r in rows], 0.5):>14.0f} "
              f"{master_p50.get(n, float('nan')):>14.0f} {pct(work, 0.5):>17.0f} {late:>5} {fps:>6.1f} "
              f"{started:>8.0f}", flush=True)  # fmt: skip
    print(f"(master us: the master's compose + FRAME publish (stats master_us); in-process us: Table 1's "
          f"whole frame; cores: {os.cpu_count()})")  # fmt: skip


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames (default: off)")
    p.add_argument("--walls", default=",".join(map(str, WALLS)), help="wall counts (default: 3,8,16,32,64)")
    p.add_argument("--only-master", action="store_true", help="run only Table 1, in process (default: both)")
    p.add_argument("--profile", type=int, default=0, help="print cProfile's top entries for N walls (default: 0, none)")
    a = p.parse_args()
    walls = tuple(int(x) for x in a.walls.split(","))
    if a.profile:
        _, text = master_per_frame(a.profile, 600, profile=True)
        print(text)
        return 0
    master_p50 = table_master(walls, 300 if a.quick else 1200, 2 if a.quick else 4)
    table_master(walls, 300 if a.quick else 1200, 2 if a.quick else 4, sockets=True)
    if not a.only_master:
        table_processes(walls, 240 if a.quick else 1200, master_p50)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
