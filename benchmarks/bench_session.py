"""Benchmark of session recording (issue 14): what ``--record-session`` costs the master per frame.

    python benchmarks/bench_session.py [--quick]

In one process: a PUB socket bound on 127.0.0.1 with one SUB connected (drained by a thread, as
a wall would), the master's :class:`cluster.sockets.Outbox` against
:class:`cluster.recording.RecordingOutbox` writing a session file on this machine's disk (one
flushed line per message). Per frame the master sends a FRAME and a SWAP and receives one READY
per wall (3 here; a recording writes those too), so "per frame" adds those five messages.
Then the reader: records per second of :func:`cave.wire.session.iter_session` (decoding every
message with the protocol's decoder).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zmq  # noqa: E402

from cave.wire.protocol import Frame, Message, ObjectState, Ready, Swap, encode  # noqa: E402
from cave.wire.session import SessionWriter, iter_session  # noqa: E402
from cluster.recording import RecordingOutbox, _Recorder  # noqa: E402
from cluster.sockets import Outbox  # noqa: E402


def frame(k: int, objects: int, payload: int) -> Message:
    model = (1.0, 0.0, 0.0, 0.001 * k, 0.0, 1.0, 0.0, 1.2, 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, 1.0)
    app = json.dumps({"app": "bench", "v": 1, "state": {"pad": "x" * payload}, "events": []}).encode() if payload else b""
    body = Frame(0.016 * k, (0.0, 1.65, 0.3), (0.0, 0.0, 0.0, 1.0), (-0.032, 1.6, 0.3), (0.032, 1.6, 0.3),
                 objects=tuple(ObjectState(model, omega=0.5) for _ in range(objects)), app=app)  # fmt: skip
    return Message(body, frame=k, send_time=time.monotonic())


def per_frame_us(out, frames: list[Message], inbox_write, walls: int = 3) -> list[float]:
    """Microseconds per frame: send FRAME, (record the walls' READYs), send SWAP."""
    ready = [encode(Message(Ready(f"wall{w}", 123, 4.0, ((0, 0, 5), (0, 1, 6))), frame=0)) for w in range(walls)]
    times = []
    for m in frames:
        t0 = time.perf_counter()
        out.send(m)
        for r in ready:
            inbox_write(r)
        out.send(Message(Swap(), frame=m.frame, send_time=0.0))
        times.append((time.perf_counter() - t0) * 1e6)
    return times


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    n = 500 if a.quick else 5000
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    port = pub.bind_to_random_port("tcp://127.0.0.1")
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(f"tcp://127.0.0.1:{port}")
    stop = threading.Event()

    def drain() -> None:
        poller = zmq.Poller()
        poller.register(sub, zmq.POLLIN)
        while not stop.is_set():
            if poller.poll(50):
                while True:
                    try:
                        sub.recv(zmq.NOBLOCK)
                    except zmq.Again:
                        break

    thread = threading.Thread(target=drain, daemon=True)
    thread.start()
    time.sleep(0.3)  # the subscription settles (a benchmark, not a test)
    print(f"{'FRAME':<28} {'bytes':>7} {'plain us/frame':>15} {'recorded us/frame':>18} {'overhead us':>12} {'file KB/frame':>14}")
    with tempfile.TemporaryDirectory() as tmp:
        for objects, payload in ((3, 0), (32, 0), (3, 4096), (128, 65536)):
            frames = [frame(k, objects, payload) for k in range(n)]
            plain = Outbox(pub)
            base = per_frame_us(plain, frames, lambda b: None)
            path = Path(tmp) / f"s{objects}_{payload}.jsonl"
            writer = SessionWriter(path)
            recorder = _Recorder(writer)
            recording = RecordingOutbox(Outbox(pub), recorder)
            rec = per_frame_us(recording, frames, lambda b: recorder.write(b, True))
            writer.close()
            size = path.stat().st_size / n / 1024
            b, r = statistics.median(base), statistics.median(rec)
            label = f"{objects} objects" + (f", {payload // 1024} KiB app" if payload else "")
            print(f"{label:<28} {len(encode(frames[0])):>7} {b:>15.1f} {r:>18.1f} {r - b:>12.1f} {size:>14.2f}")
            if objects == 3 and payload == 0:
                t0 = time.perf_counter()
                count = sum(1 for _ in iter_session(path))
                dt = time.perf_counter() - t0
                reading = f"reader: {count} records in {dt:.2f} s = {count / dt:,.0f} records/s (3 objects, decoded)"
    stop.set()
    thread.join()
    sub.close(0)
    pub.close(0)
    ctx.term()
    print(reading)
    return 0


if __name__ == "__main__":
    sys.exit(main())
