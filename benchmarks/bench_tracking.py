"""Benchmark of tracking (issue 3): parser throughput, server latency, one-euro error vs lag.

python benchmarks/bench_tracking.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from cave.geometry.poses import eye_positions, gaze_direction, quat_angle
from cave.model.switching import EyeSwitch
from tracking import demo
from tracking.dtrack import parse_dtrack
from tracking.fastrak import FastrakFormat, encode_fastrak, parse_fastrak
from tracking.filters import OneEuro
from tracking.flock import POSITION_QUATERNION, FlockFormat, encode_flock, parse_flock
from tracking.natnet import decode as natnet_decode
from tracking.natnet import layout_for
from tracking.natnet_emulator import demo_frame as natnet_frame
from tracking.natnet_emulator import encode_frame
from tracking.records import Record
from tracking.vrpn import (
    POS_QUAT_TYPE,
    TYPE_DESCRIPTION,
    VrpnTracker,
    encode_description,
    encode_pos_quat,
    parse_messages,
)


def records(n):
    rng = np.random.default_rng(0)
    out = []
    for k in range(n):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        out.append(
            Record(1 + k % 2, tuple(rng.uniform(-0.5, 0.5, 3)), tuple(q), k % 2, (0.0, 0.0), k * 0.004)
        )
    return out


def throughput(name, stream, parse, count_records, nbytes=None):
    parse(stream)  # warm
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        n = count_records(parse(stream))
        best = min(best, time.perf_counter() - t0)
    rate = n / best
    nbytes = len(stream) if nbytes is None else nbytes
    print(
        f"{name:<28} {n:>8} {rate:>12,.0f} {nbytes / best / 1e6:>8.2f} {rate / 240:>9.0f}x {rate / 300:>9.0f}x {rate / 1000:>9.0f}x"
    )


def table_parsers(n):
    print("\nTable 1. Parser throughput, pure Python (best of 3), against tracker rates")
    print(
        f"{'protocol':<28} {'records':>8} {'records/s':>12} {'MB/s':>8} {'Liberty240':>10} {'DTrack300':>10} {'1 kHz':>10}"
    )
    recs = records(n)
    for label, fmt in (
        ("FASTRAK binary 2,11,16,0", FastrakFormat((2, 11, 16, 0), True)),
        ("FASTRAK ASCII 2,11,16,0", FastrakFormat((2, 11, 16, 0), False)),
        ("FASTRAK ASCII 2,4,1 (Euler)", FastrakFormat((2, 4, 1), False)),
        ("IS-900 binary 2,11,21,22,23,0", FastrakFormat((2, 11, 21, 22, 23, 0), True)),
    ):
        stream = b"".join(encode_fastrak(r, fmt) for r in recs)
        throughput(label, stream, lambda b, fmt=fmt: parse_fastrak(b, fmt), lambda r: len(r.records))
    ff = FlockFormat(POSITION_QUATERNION, group=True)
    stream = b"".join(encode_flock(r, ff) for r in recs)
    throughput("Flock pos/quat, group mode", stream, lambda b: parse_flock(b, ff), lambda r: len(r.records))
    eye = "1 0 0 0 1 0 0 0 1"
    dgram = f"fr 1\nts 1.0\n6d 2 [0 1.0][1 2 3][{eye}] [1 1.0][4 5 6][{eye}]\n".encode()
    datagrams = [dgram] * (n // 2)
    throughput("DTrack datagrams (2 bodies)", dgram * 0, lambda _b: [parse_dtrack(d) for d in datagrams],
               lambda r: 2 * len(r), len(dgram) * len(datagrams))  # fmt: skip
    vr = encode_description(0, -1, "Tracker0") + encode_description(1, TYPE_DESCRIPTION, POS_QUAT_TYPE)
    vr += b"".join(encode_pos_quat(0, 1, k % 2, r.pos, r.quat) for k, r in enumerate(recs))

    def vrpn(b):
        t = VrpnTracker("Tracker0")
        msgs, _ = parse_messages(b)
        return [x for x in (t.handle(m) for m in msgs) if x is not None]

    throughput("VRPN Pos_Quat over TCP", vr, vrpn, len)
    for version in ((3, 1), (4, 1)):  # a whole Motive frame: head and wand, every other section too
        layout = layout_for(version)
        frames = [encode_frame(natnet_frame(k, k / 120.0, layout), version) for k in range(n // 2)]
        throughput(f"NatNet {version[0]}.{version[1]} frames (2 bodies)", b"", lambda _b, v=version, f=frames:
                   [natnet_decode(d, v) for d in f], lambda r: sum(len(d.frame.rigid_bodies) for d in r),
                   sum(map(len, frames)))  # fmt: skip


def table_server_latency(count):
    """Arrival (driver time stamp) -> published, through the real driver, codec and PUB socket."""
    from cave.wire.protocol import Message
    from cluster.sockets import new_context, sample_publisher
    from tracking.emulator import Emulator
    from tracking.serial_driver import SerialTracker

    emu = Emulator("fastrak", rate=240.0)
    d = SerialTracker(emu.path, "fastrak")
    d.open()
    ctx = new_context()
    pub = sample_publisher(ctx, "tcp://127.0.0.1:*")
    lat = []
    while len(lat) < count:
        for s in d.read(0.05):
            now = time.monotonic()
            pub.send(Message(s, frame=len(lat), send_time=now))
            lat.append((time.monotonic() - s.t) * 1e6)
    d.close()
    emu.close()
    pub.close()
    ctx.term()
    lat.sort()
    print("\nTable 2. Tracking server: sample arrival -> SAMPLE published (FASTRAK on a pty, 240 Hz)")
    print(f"{'samples':>8} {'p50 us':>8} {'p99 us':>8} {'max us':>8}")
    print(f"{len(lat):>8} {lat[len(lat) // 2]:>8.0f} {lat[int(len(lat) * 0.99)]:>8.0f} {lat[-1]:>8.0f}")


def _switch_onsets(head, viewer=(0.064, (0.0, -0.08, -0.05)), whole_steps=True):
    sw = EyeSwitch(whole_steps=whole_steps)
    onsets, prev = [], False
    for s in head:
        e = eye_positions(s.pos, s.quat, viewer[0], viewer[1])["centre"]
        st = sw.update(s.t, e, gaze_direction(s.quat), demo.OBJECT)
        if st.switching and not prev:
            onsets.append(s.t)
        prev = st.switching
    return onsets


def _match(onsets, truth_onsets, tol=0.15):
    false = sum(1 for t in onsets if not any(abs(t - u) <= tol for u in truth_onsets))
    missed = sum(1 for u in truth_onsets if not any(abs(t - u) <= tol for t in onsets))
    return false, missed


def table_filters(seconds):
    print(
        f"\nTable 3. One-euro filter on the demo head motion ({seconds:g} s, 120 Hz, FASTRAK noise) against the noise-free truth"
    )
    print(
        "         lag: the time shift of the truth that best matches the output; switching onsets vs the truth's onsets"
    )
    raw = [s for s in demo.generate(seconds, 120.0, 7) if s.sensor == "head"]
    truth = [demo.truth(s.t)["head"] for s in raw]
    grid_t = np.arange(0.0, seconds, 0.001)
    grid = (grid_t, np.array([demo.head_truth(t)[0] for t in grid_t]))
    truth_onsets = _switch_onsets(truth)
    truth_plain = _switch_onsets(truth, whole_steps=False)
    head = "{:<26} {:>9} {:>10} {:>8} {:>14} {:>16}"
    print(head.format("setting", "pos RMS", "angle RMS", "lag ms", "false/missed", "(per-sample mode)"))
    print(head.format("", "mm", "deg", "", f"of {len(truth_onsets)} onsets", f"of {len(truth_plain)}"))
    settings = [("raw samples", None), ("min_cutoff 1, beta 0", (1.0, 0.0)), ("min_cutoff 1, beta 0.5", (1.0, 0.5)),
                ("min_cutoff 2, beta 1", (2.0, 1.0)), ("min_cutoff 5, beta 1", (5.0, 1.0)), ("min_cutoff 10, beta 2", (10.0, 2.0))]  # fmt: skip
    for label, params in settings:
        if params is None:
            out = raw
        else:
            f = OneEuro(*params)
            out = [f(s) for s in raw]
        p_err = np.array([np.subtract(o.pos, t.pos) for o, t in zip(out, truth)])
        a_err = np.array([quat_angle(o.quat, t.quat) for o, t in zip(out, truth)])
        best = min(range(0, 250, 2), key=lambda ms: _shifted_rms(out, ms / 1000.0, grid))
        false, missed = _match(_switch_onsets(out), truth_onsets)
        false_p, missed_p = _match(_switch_onsets(out, whole_steps=False), truth_plain)
        print(head.format(label, f"{np.sqrt((p_err**2).sum(1).mean()) * 1e3:.2f}", f"{np.degrees(np.sqrt((a_err**2).mean())):.3f}",
                          best, f"{false}/{missed}", f"{false_p}/{missed_p}"))  # fmt: skip


def _shifted_rms(out, lag, grid):
    """RMS distance between the output and the truth ``lag`` s earlier (truth on a 1 ms grid)."""
    t_grid, p_grid = grid
    t = np.array([o.t for o in out]) - lag
    keep = t >= 0
    pos = np.array([o.pos for o in out])[keep]
    truth = np.column_stack([np.interp(t[keep], t_grid, p_grid[:, k]) for k in range(3)])
    return float(np.sqrt(np.mean(np.sum((pos - truth) ** 2, axis=1))))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    a = p.parse_args()
    table_parsers(5000 if a.quick else 20000)
    table_server_latency(300 if a.quick else 2000)
    table_filters(10.0 if a.quick else 30.0)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
