"""Benchmark of the cluster (issue 4): master time, FRAME latency, barrier round trip, max rate, memory.

    python benchmarks/bench_cluster.py [--quick] [--only-2b] [--only-path] [--against DIR] [--barrier-against DIR]

Real processes on this machine (2 cores): one master and N wall nodes with the null renderer,
over ZeroMQ on 127.0.0.1. The scene's object is made matte so that walls do no highlight
classification: what is measured is the synchronisation. The bare ZeroMQ loopback round trip is
measured in the same run for comparison, and so is the barrier's floor: N do-nothing pyzmq
subscriber processes that answer each FRAME-sized message at once (Table 2b, interleaved with
the cluster runs). ``--only-2b`` runs Tables 2 and 2b only.

Table 0 (issue 23) times the wall's own Python path from FRAME to READY in process, per wall,
on the bundled walls.yaml and session (``--only-path``; ``--against DIR`` times another
checkout, such as ``git archive`` of an older commit, in interleaved rounds and compares the
READYs). Table 2c (``--barrier-against DIR``) runs the barrier of this tree and DIR's round by
round with the floor.

Both sides of Table 2b measure the same interval: publish -> the last READY (answer) received by
the master. The barrier's figure starts just before the master encodes FRAME (a few us) and
includes what every wall does before READY (decode, frusta, visibility, the null draw, encode):
the column "wall work" is the walls' own figure for that work (READY ``render_ms``), which the
do-nothing floor does not do. With N walls on 2 cores that work runs at most two at a time.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
import zmq

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cluster.sockets import free_port  # noqa: E402

#: cluster and floor runs alternate this many times per wall count
ROUNDS = 4


def pct(values, q):
    values = sorted(values)
    return values[min(len(values) - 1, int(q * len(values)))] if values else math.nan


def config_for(tmp: Path, n_walls: int, frame_rate: float) -> Path:
    data = yaml.safe_load((ROOT / "config" / "walls.yaml").read_text())
    data["cluster"].update(master=f"tcp://127.0.0.1:{free_port()}", ready=f"tcp://127.0.0.1:{free_port()}",
                           frame_rate=frame_rate)  # fmt: skip
    data["tracking"]["log"] = str(ROOT / "config" / "demo_tracklog.jsonl")
    data["scene"]["objects"][0]["material"]["specular"] = [0.0, 0.0, 0.0]
    if n_walls != 3:  # panels on a circle facing the centre, 1 m wide, not touching
        walls = []
        for k in range(n_walls):
            a = 2 * math.pi * k / n_walls
            c, s = math.cos(a), math.sin(a)
            centre = (2.0 * s, 1.2, -2.0 * c)
            right = (c, 0.0, s)  # seen from inside, facing the panel
            ll = [centre[0] - 0.5 * right[0], 0.7, centre[2] - 0.5 * right[2]]
            lr = [centre[0] + 0.5 * right[0], 0.7, centre[2] + 0.5 * right[2]]
            walls.append({"name": f"w{k}", "corners": {"lower_left": ll, "lower_right": lr,
                          "upper_left": [ll[0], 1.7, ll[2]]}, "resolution": [320, 320], "stereo": "quad_buffer"})  # fmt: skip
        data["walls"] = walls
    path = tmp / f"walls{n_walls}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run_cluster(tmp: Path, n_walls: int, frames: int, frame_rate: float, root: Path = ROOT):
    """A master and ``n_walls`` null walls of the tree ``root`` (this one unless told)."""
    config = config_for(tmp, n_walls, frame_rate)
    names = [w["name"] for w in yaml.safe_load(config.read_text())["walls"]]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    walls = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tools.cli",
                "wall",
                n,
                "--config",
                str(config),
                "--renderer",
                "null",
                "--exit-on-bye",
                "--presented",
                str(tmp / f"p_{n}.jsonl"),
            ],
            cwd=root,
            env=env,
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        for n in names
    ]
    stats = tmp / f"stats{n_walls}.jsonl"
    t0 = time.monotonic()
    subprocess.run([sys.executable, "-m", "tools.cli", "master", "--config", str(config), "--frames", str(frames),
                    "--wait-walls", "30", "--stats", str(stats)], cwd=root, env=env, stderr=subprocess.DEVNULL,
                   check=True, timeout=600)  # fmt: skip
    for w in walls:
        w.wait(30)
    rows = [json.loads(x) for x in stats.read_text().splitlines()]
    elapsed = rows[-1]["publish_t"] - rows[0]["publish_t"]
    latencies = []
    for n in names:
        for line in (tmp / f"p_{n}.jsonl").read_text().splitlines():
            r = json.loads(line)
            if "frame_latency_s" in r:
                latencies.append(r["frame_latency_s"] * 1e6)
    return rows, latencies, (len(rows) - 1) / elapsed, time.monotonic() - t0


def loopback_rtt(n=2000, gap_s=0.0):
    """Round trip of one small ZeroMQ message to an echo process and back (PUSH/PULL pairs).

    ``gap_s`` idles between pings (1/60 s: both processes sleep between frames, as walls do).
    """
    a, b = free_port(), free_port()
    echo = (
        "import zmq,sys\nc=zmq.Context()\ni=c.socket(zmq.PULL);i.connect(sys.argv[1])\n"
        "o=c.socket(zmq.PUSH);o.connect(sys.argv[2])\nwhile True:\n m=i.recv()\n o.send(m)\n if m==b'q':break\n"
    )
    p = subprocess.Popen([sys.executable, "-c", echo, f"tcp://127.0.0.1:{a}", f"tcp://127.0.0.1:{b}"])
    ctx = zmq.Context()
    out, back = ctx.socket(zmq.PUSH), ctx.socket(zmq.PULL)
    out.bind(f"tcp://127.0.0.1:{a}")
    back.bind(f"tcp://127.0.0.1:{b}")
    rtts = []
    idle = zmq.Poller()
    for k in range(n + 100):
        if gap_s:
            idle.poll(int(gap_s * 1000))  # nothing registered: a bounded idle wait
        t = time.perf_counter()
        out.send(b"x" * 64)
        back.recv()
        if k >= 100:
            rtts.append((time.perf_counter() - t) * 1e6)
    out.send(b"q")
    back.recv()
    p.wait(10)
    ctx.destroy(linger=0)
    return rtts


FLOOR_WALL = (
    "import sys,zmq\nc=zmq.Context()\ns=c.socket(zmq.SUB);s.setsockopt(zmq.SUBSCRIBE,b'');s.connect(sys.argv[1])\n"
    "o=c.socket(zmq.PUSH);o.connect(sys.argv[2])\nwhile True:\n m=s.recv()\n if m==b'q':break\n o.send(m[:16])\n"
)


def floor_barrier(n_walls: int, frames: int, frame_rate: float = 60.0, size: int = 600) -> list[float]:
    """The do-nothing floor of the barrier: N subscriber processes that answer each FRAME-sized
    PUB message at once on PUSH (nothing else); publish -> last answer, us, paced at ``frame_rate``."""
    a, b = free_port(), free_port()
    ctx = zmq.Context()
    pub, pull = ctx.socket(zmq.PUB), ctx.socket(zmq.PULL)
    pub.bind(f"tcp://127.0.0.1:{a}")
    pull.bind(f"tcp://127.0.0.1:{b}")
    procs = [subprocess.Popen([sys.executable, "-c", FLOOR_WALL, f"tcp://127.0.0.1:{a}", f"tcp://127.0.0.1:{b}"])
             for _ in range(n_walls)]  # fmt: skip
    poller = zmq.Poller()
    poller.register(pull, zmq.POLLIN)
    # wait until every subscriber answers one round (a slow joiner misses PUB messages)
    deadline = time.monotonic() + 30
    k, answers = 0, 0
    while answers < n_walls:
        if time.monotonic() > deadline:
            raise RuntimeError("the floor's subscribers did not answer within 30 s")
        k += 1
        hello = b"H%015d" % k
        pub.send(hello)
        answers = 0
        while poller.poll(50):
            answers += pull.recv() == hello
    waits = []
    period = 1.0 / frame_rate
    next_t = time.monotonic()
    for f in range(frames):
        next_t += period
        idle = next_t - time.monotonic()
        if idle > 0:
            zmq.Poller().poll(int(idle * 1000))  # nothing registered: a bounded idle wait
        body = b"F%015d" % f + b"x" * (size - 16)
        t = time.perf_counter()
        pub.send(body)
        got = 0
        while got < n_walls:
            if not poller.poll(2000):
                raise RuntimeError(f"floor frame {f}: {got} of {n_walls} answers within 2 s")
            if pull.recv()[:16] == body[:16]:
                got += 1
        waits.append((time.perf_counter() - t) * 1e6)
    pub.send(b"q")
    for proc in procs:
        proc.wait(10)
    ctx.destroy(linger=0)
    return waits


#: Table 0's worker, run as ``python -c PATH_WORKER ROOT MATTE FRAMES PACED`` in the tree ROOT
#: (this one, or another checkout given with ``--against``): it builds one WallNode per wall of
#: that tree's bundled walls.yaml (null renderer, READY captured instead of sent), composes the
#: bundled session's FRAMEs, and times the wall's path per FRAME, decode -> READY encoded.
PATH_WORKER = r"""
import json, sys, tempfile, time, zlib
from pathlib import Path
root, matte, count, paced = Path(sys.argv[1]), sys.argv[2] == "1", int(sys.argv[3]), sys.argv[4] == "1"
sys.path.insert(0, str(root))
import yaml
import cave
assert Path(cave.__file__).resolve().is_relative_to(root.resolve()), cave.__file__
from cave.config import load_config
from cave.frame.compose import FrameComposer
from cave.wire.protocol import Message, decode, encode
from cave.wire.tracklog import iter_log
import wall_node.compute
from wall_node.node import WallNode
from wall_node.renderer import NullRenderer

data = yaml.safe_load((root / "config" / "walls.yaml").read_text())
data["tracking"]["log"] = str(root / "config" / data["tracking"]["log"])
if matte:
    data["scene"]["objects"][0]["material"]["specular"] = [0.0, 0.0, 0.0]
path = Path(tempfile.mkdtemp()) / "walls.yaml"
path.write_text(yaml.safe_dump(data))
config = load_config(path)
composer, frames, last = FrameComposer(config), [], None
for s in iter_log(config.tracking.log):
    composer.update(s)
    if last is None or s.t - last >= 1 / 60:
        last = s.t
        frames.append(encode(Message(composer.compose(len(frames)), frame=len(frames), send_time=1.0)))
frames = frames[:count]

class Out:
    def __init__(self):
        self.sent = []
    def send(self, m):
        self.sent.append(encode(m))
        return True

class Link:
    def __init__(self):
        self.out = Out()
    def close(self):
        pass

nodes = [WallNode(config, w.name, Link, NullRenderer()) for w in config.walls]
stage = {"compute": 0, "classify": 0, "app": 0, "encode": 0}
def timed(name, fn):
    def run(*a, **k):
        t = time.perf_counter_ns()
        try:
            return fn(*a, **k)
        finally:
            stage[name] += time.perf_counter_ns() - t
    return run
wall_node.compute.classify = timed("classify", wall_node.compute.classify)  # the deferred ones run in the digest
for n in nodes:
    n.computer.compute = timed("compute", n.computer.compute)
    n.app.receive = timed("app", n.app.receive)
    n.link.out.send = timed("encode", n.link.out.send)
for data in frames[:60]:  # warm: first frames, lazily built caches
    for n in nodes:
        n._frame(decode(data), 0.0)
for n in nodes:
    n.link.out.sent.clear()
for k in stage:
    stage[k] = 0
times, decode_ns = [], 0
for data in frames:
    if paced:
        time.sleep(1 / 60)  # benchmark only: the walls idle between frames as in a run
    for n in nodes:
        t0 = time.perf_counter_ns()
        m = decode(data)
        t1 = time.perf_counter_ns()
        n._frame(m, 0.0)
        t2 = time.perf_counter_ns()
        times.append(t2 - t0)
        decode_ns += t1 - t0
crc = 0
for n in nodes:
    for raw in n.link.out.sent:
        r = decode(raw)
        crc = zlib.crc32(repr((r.frame, r.flags, r.body.name, r.body.digest, r.body.entries)).encode(), crc)
total = sum(times)
shares = {"decode": decode_ns / total, **{k: v / total for k, v in stage.items()}}
shares["rest"] = 1.0 - sum(shares.values())  # the digests, the null draw, the node's own steps
print(json.dumps({"us": [t / 1e3 for t in times], "shares": shares, "ready_crc": crc, "walls": len(nodes)}))
"""


def wall_path(root: Path, matte: bool, frames: int, paced: bool) -> dict:
    """One worker's run of :data:`PATH_WORKER` in the tree ``root``."""
    out = subprocess.run([sys.executable, "-c", PATH_WORKER, str(root), "1" if matte else "0", str(frames),
                          "1" if paced else "0"], cwd=root, capture_output=True, text=True, check=False,
                         timeout=600)  # fmt: skip
    if out.returncode:
        raise RuntimeError(f"the wall-path worker in {root} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.splitlines()[-1])


def path_table(against: Path | None, rounds: int, frames: int) -> None:
    """Table 0: the wall's Python path FRAME -> READY per wall, in process, interleaved rounds."""
    trees = [("this tree", ROOT)] + ([(f"{against}", against)] if against else [])
    print(f"\nTable 0. FRAME -> READY Python path per wall (decode, WallComputer.compute, the application's "
          f"frame, null draw, digest, READY encoded), in process, bundled walls.yaml and session, 3 walls, "
          f"{rounds} interleaved rounds per row")  # fmt: skip
    print(f"{'scene':<22} {'pacing':<13} {'tree':<26} {'us p50':>7} {'p10':>6} {'p90':>6} {'round p50s':>22} "
          f"{'READY crc':>10}  shares (decode compute classify app encode rest)")  # fmt: skip
    for matte in (True, False):
        for paced in (False, True):
            n = frames if not paced else min(frames, 240)
            got: dict[str, list[dict]] = {name: [] for name, _ in trees}
            for _ in range(rounds):
                for name, root in trees:
                    got[name].append(wall_path(root, matte, n, paced))
            for name, _ in trees:
                runs = got[name]
                us = [v for r in runs for v in r["us"]]
                crcs = {r["ready_crc"] for r in runs}
                sh = runs[-1]["shares"]
                scene = "matte (as Tables 2)" if matte else "bundled (specular)"
                medians = " ".join(f"{pct(r['us'], 0.5):.0f}" for r in runs)
                crc = f"{crcs.pop():08x}" if len(crcs) == 1 else "differ"
                parts = " ".join(f"{sh[k]:.2f}" for k in ("decode", "compute", "classify", "app", "encode", "rest"))
                pacing = "60 Hz" if paced else "back to back"
                print(f"{scene:<22} {pacing:<13} {name[-26:]:<26} {pct(us, 0.5):>7.1f} {pct(us, 0.1):>6.1f} "
                      f"{pct(us, 0.9):>6.1f} {medians:>22} {crc:>10}  {parts}")  # fmt: skip


def barrier_against(tmp: Path, against: Path, frames: int, rounds: int) -> None:
    """Table 2c: Table 2b's barrier for this tree and ``against`` (another checkout), cluster runs
    of the two and the floor interleaved round by round, so that both see the machine's same load."""
    cores = os.cpu_count() or 1
    print(f"\nTable 2c. The barrier, this tree against the other checkout (--barrier-against), {frames} frames at "
          f"60 Hz per wall count, {rounds} rounds interleaved: this tree, the other, the floor")  # fmt: skip
    print(f"{'walls':>5} {'tree':<26} {'barrier us p50':>15} {'p99':>7} {'floor us p50':>13} {'excess us p50':>14} "
          f"{'round excesses':>28} {'ceil(N/cores) x path + 500':>27} {'wall work us p50':>17}")  # fmt: skip
    trees = [("this tree", ROOT), (str(against), against)]
    for n in (3, 8):
        got: dict[str, list[tuple[list[float], list[float]]]] = {name: [] for name, _ in trees}
        paths: dict[str, list[float]] = {name: [] for name, _ in trees}
        floors = []
        for _ in range(rounds):
            for name, root in trees:
                rows, _, _, _ = run_cluster(tmp, n, frames // rounds, 60.0, root)
                got[name].append(([x["barrier_wait_ms"] * 1e3 for x in rows],
                                  [v * 1e3 for x in rows for v in x["render_ms"].values()]))  # fmt: skip
                paths[name].append(pct(wall_path(root, True, 120, True)["us"], 0.5))
            floors.append(floor_barrier(n, frames // rounds))
        floor_all = [v for f in floors for v in f]
        for name, _ in trees:
            waits = [v for w, _ in got[name] for v in w]
            work = [v for _, k in got[name] for v in k]
            each = " ".join(f"{pct(w, 0.5) - pct(f, 0.5):.0f}" for (w, _), f in zip(got[name], floors))
            allowed = math.ceil(n / cores) * pct(paths[name], 0.5) + 500.0
            print(f"{n:>5} {name[-26:]:<26} {pct(waits, 0.5):>15.0f} {pct(waits, 0.99):>7.0f} "
                  f"{pct(floor_all, 0.5):>13.0f} {pct(waits, 0.5) - pct(floor_all, 0.5):>14.0f} {each:>28} "
                  f"{allowed:>27.0f} {pct(work, 0.5):>17.0f}")  # fmt: skip


def master_memory(tmp: Path, seconds: float):
    """Master RSS while one of three walls is stopped (SIGSTOP: it never reads again)."""
    config = config_for(tmp, 3, 60.0)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    walls = [subprocess.Popen([sys.executable, "-m", "tools.cli", "wall", n, "--config", str(config), "--renderer",
                               "null", "--exit-on-bye"], cwd=ROOT, env=env, stderr=subprocess.DEVNULL)
             for n in ("left", "front", "right")]  # fmt: skip
    master = subprocess.Popen([sys.executable, "-m", "tools.cli", "master", "--config", str(config), "--duration",
                               str(seconds + 5), "--loop", "--wait-walls", "30"], cwd=ROOT, env=env,
                              stderr=subprocess.DEVNULL)  # fmt: skip
    rss = []

    def sample():
        for line in Path(f"/proc/{master.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024.0
        return math.nan

    poller = zmq.Poller()
    poller.poll(4000)  # let it start (nothing registered: a bounded wait)
    walls[0].send_signal(signal.SIGSTOP)
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        rss.append((time.monotonic() - start, sample()))
        poller.poll(1000)
    walls[0].send_signal(signal.SIGCONT)
    master.wait(60)
    for w in walls:
        w.wait(30)
    return rss


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer frames and shorter runs (default: off)")
    p.add_argument("--only-2b", action="store_true", help="run only Tables 2 and 2b (default: all tables)")
    p.add_argument("--only-path", action="store_true", help="run only Table 0, the wall's path (default: all)")
    p.add_argument("--against", type=Path, default=None,
                   help="Table 0 also times this checkout (another commit's tree), interleaved (default: none)")
    p.add_argument("--barrier-against", type=Path, default=None,
                   help="run only Table 2c: the barrier of this tree and of this checkout, interleaved (default: off)")
    a = p.parse_args()
    if a.barrier_against:
        barrier_against(Path(tempfile.mkdtemp(prefix="cave-bench-")), a.barrier_against, 300 if a.quick else 1200,
                        2 if a.quick else ROUNDS)  # fmt: skip
        return 0
    if not a.only_2b:
        path_table(a.against, 2 if a.quick else ROUNDS, 300 if a.quick else 1200)
    if a.only_path:
        return 0
    frames = 300 if a.quick else 1200
    tmp = Path(tempfile.mkdtemp(prefix="cave-bench-"))
    paced = loopback_rtt(150 if a.quick else 600, gap_s=1 / 60)
    if not a.only_2b:
        rtt = loopback_rtt(500 if a.quick else 3000)
        print("\nTable 1. Bare ZeroMQ loopback round trip (64-byte message to an echo process and back)")
        print(f"{'pacing':<22} {'p50 us':>8} {'p99 us':>8}")
        print(f"{'back to back':<22} {pct(rtt, 0.5):>8.0f} {pct(rtt, 0.99):>8.0f}")
        print(f"{'one per 1/60 s':<22} {pct(paced, 0.5):>8.0f} {pct(paced, 0.99):>8.0f}")
    print(f"\nTable 2. Synchronisation at 60 Hz, null renderers, {frames} frames")
    print(f"{'walls':>5} {'master us p50':>14} {'p99':>6} {'FRAME->wall us p50':>19} {'p99':>6} "
          f"{'barrier us p50':>15} {'p99':>7} {'p99 / paced loopback p99':>25} {'late':>5}")  # fmt: skip
    floors: dict[int, tuple[list[float], list[float], list[float]]] = {}
    for n in (3, 8):
        rows, lat, waits, floor = [], [], [], []
        for _ in range(ROUNDS):  # interleaved: cluster, floor, cluster, floor, ...
            r, la, _, _ = run_cluster(tmp, n, frames // ROUNDS, 60.0)
            rows += r
            lat += la
            waits += [x["barrier_wait_ms"] * 1e3 for x in r]
            floor += floor_barrier(n, frames // ROUNDS)
        floors[n] = (waits, floor, [v * 1e3 for r in rows for v in r["render_ms"].values()])
        late = sum(len(r["late"]) for r in rows)
        master_us = _master_times(rows)
        print(f"{n:>5} {pct(master_us, 0.5):>14.0f} {pct(master_us, 0.99):>6.0f} {pct(lat, 0.5):>19.0f} "
              f"{pct(lat, 0.99):>6.0f} {pct(waits, 0.5):>15.0f} {pct(waits, 0.99):>7.0f} "
              f"{pct(waits, 0.99) / pct(paced, 0.99):>24.1f}x {late:>5}")  # fmt: skip
    print(f"\nTable 2b. The barrier against its floor: N do-nothing pyzmq subscribers answering each FRAME-sized "
          f"message at once, measured in the same run, {ROUNDS} interleaved rounds")  # fmt: skip
    # issue 23's target: barrier p50 - floor p50 <= ceil(walls / cores) x the wall's FRAME -> READY
    # path (Table 0's matte row at 60 Hz, measured here again) + 0.5 ms
    path_us = pct(wall_path(ROOT, True, 240, True)["us"], 0.5)
    cores = os.cpu_count() or 1
    print(f"{'walls':>5} {'barrier us p50':>15} {'p99':>7} {'floor us p50':>13} {'p99':>7} {'p50 ratio':>10} "
          f"{'p99 ratio':>10} {'target':>7} {'wall work us p50':>17} {'excess us p50':>14} "
          f"{'ceil(N/cores) x path + 500':>27}")  # fmt: skip
    for n, (waits, floor, work) in floors.items():
        target = 1.5 if n <= 3 else 2.0
        excess, allowed = pct(waits, 0.5) - pct(floor, 0.5), math.ceil(n / cores) * path_us + 500.0
        print(f"{n:>5} {pct(waits, 0.5):>15.0f} {pct(waits, 0.99):>7.0f} {pct(floor, 0.5):>13.0f} "
              f"{pct(floor, 0.99):>7.0f} {pct(waits, 0.5) / pct(floor, 0.5):>9.2f}x "
              f"{pct(waits, 0.99) / pct(floor, 0.99):>9.2f}x {target:>6.1f}x {pct(work, 0.5):>17.0f} "
              f"{excess:>14.0f} {allowed:>27.0f}")  # fmt: skip
    print(f"(path: {path_us:.0f} us per wall-frame, Table 0 matte at 60 Hz; cores: {cores})")
    if a.only_2b:
        return 0
    rows, _, fps, _ = run_cluster(tmp, 3, frames, 1000.0)
    print("\nTable 3. Highest frame rate the synchronisation alone sustains (3 walls, frame_rate 1000)")
    print(f"{'frames':>7} {'fps':>8} {'barrier p50 us':>15}")
    print(f"{len(rows):>7} {fps:>8.0f} {pct([r['barrier_wait_ms'] * 1e3 for r in rows], 0.5):>15.0f}")
    seconds = 15.0 if a.quick else 60.0
    rss = master_memory(tmp, seconds)
    print(f"\nTable 4. Master memory with one of three walls stalled (SIGSTOP) for {seconds:.0f} s")
    print(f"{'t s':>5} {'RSS MiB':>8}")
    for t, m in rss[:: max(1, len(rss) // 8)] + [rss[-1]]:
        print(f"{t:>5.0f} {m:>8.1f}")
    return 0


def _master_times(rows):
    """Master processing per frame: compose the state, encode and publish FRAME (us)."""
    return [r["master_us"] for r in rows]


if __name__ == "__main__":
    raise SystemExit(main())
