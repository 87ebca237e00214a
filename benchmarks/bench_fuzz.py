"""Fuzz benchmark (issue 10): at least 10^6 random and mutated bytes through every input parser.

    python benchmarks/bench_fuzz.py [--bytes N] [--frames N] [--docs N] [--doc-bytes N] [--seed S] [--quick]

Targets: the serial tracker parsers (FASTRAK binary and ASCII, IS-900 binary, Flock position +
quaternion), the DTrack datagram parser, the VRPN stream and decoders, the tracking-log line
reader, the wire decoder, and decoded-but-extreme FRAMEs through every wall's compute. Each row
says how many bytes (or frames) went in, how many were refused with the parser's documented
error, how many records came out, and how many exceptions of any other type escaped (target 0)
or invalid records were produced (target 0). The tests run the same fuzzers with fixed seeds and
smaller counts.

Table 2 (issue 21) is every file and payload reader (``tools.fuzz_inputs``): the application
payload through a wall's application host, the FRAME extension, session files, study files,
study results with the report, walls.yaml, PFM warp maps, blend PNGs, calibration points (CSV
and YAML) and tracking-log files; ``--docs`` seeded documents each (fewer where ``--doc-bytes``
bytes went in first), every one refused with the reader's documented error or accepted.
"""

from __future__ import annotations

import argparse
import json
import logging
import random
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from cave.geometry.samples import SampleError, TrackerSample  # noqa: E402
from cave.wire.protocol import Frame, Hello, Message, ObjectState, ProtocolError, Ready, Swap, decode, encode  # noqa: E402
from cave.wire.tracklog import BadLineError, parse_line  # noqa: E402
from tools.fuzz_inputs import mutate  # noqa: E402
from tools.fuzz_inputs import run as fuzz_inputs  # noqa: E402
from tracking.dtrack_emulator import fuzz_dtrack  # noqa: E402
from tracking.fastrak import FastrakFormat, encode_fastrak, parse_fastrak  # noqa: E402
from tracking.flock import POSITION_QUATERNION, FlockFormat, encode_flock, parse_flock  # noqa: E402
from tracking.natnet_emulator import fuzz_natnet  # noqa: E402
from tracking.records import Record  # noqa: E402
from tracking.vrpn_emulator import fuzz_vrpn  # noqa: E402
from wall_node.fuzz import crashes, fuzz_frames  # noqa: E402


def records(n: int, rng: random.Random) -> list[Record]:
    out = []
    for _ in range(n):
        q = [rng.gauss(0, 1) for _ in range(4)]
        norm = sum(v * v for v in q) ** 0.5 or 1.0
        out.append(Record(rng.choice((1, 2)), tuple(rng.uniform(-1.5, 1.5) for _ in range(3)),
                          tuple(v / norm for v in q), rng.randrange(4)))  # fmt: skip
    return out


def valid(r: Record) -> bool:
    try:
        TrackerSample(0.0, "x", r.pos, r.quat, r.buttons, r.axes).validate()
    except (SampleError, TypeError, ValueError):
        return False
    return True


def fuzz_serial(name: str, parse, encode_one, fmt, n_bytes: int, seed: int) -> dict:
    rng = random.Random(seed)
    good = b"".join(encode_one(r, fmt) for r in records(4000, rng))
    fed = made = bad = 0
    unexpected: list[str] = []
    start = time.perf_counter()
    while fed < n_bytes:
        stream = bytes(rng.randrange(256) for _ in range(8192)) if rng.random() < 0.3 else mutate(good, rng, 2000)
        for at in range(0, len(stream), 4096):  # in chunks, as the driver reads them
            chunk = stream[at : at + 4096]
            fed += len(chunk)
            try:
                res = parse(chunk, fmt)
            except Exception as exc:  # noqa: BLE001 - counting what escapes is the point
                unexpected.append(f"{type(exc).__name__}: {exc}")
                continue
            made += len(res.records)
            bad += sum(1 for r in res.records if not valid(r))
    return {"target": name, "in": fed, "unit": "bytes", "refused": "-", "out": made,
            "unexpected": len(unexpected), "invalid": bad, "s": time.perf_counter() - start}  # fmt: skip


def fuzz_lines(n_bytes: int, seed: int) -> dict:
    rng = random.Random(seed)
    demo = (ROOT / "config" / "demo_tracklog.jsonl").read_bytes().splitlines()[1:]
    fed = refused = made = 0
    unexpected = 0
    start = time.perf_counter()
    while fed < n_bytes:
        r = rng.random()
        if r < 0.2:
            line = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300)))
        elif r < 0.25:
            depth = rng.randrange(1, 5000)
            line = b"[" * depth + rng.choice(demo) + b"]" * depth
        elif r < 0.3:
            line = rng.choice(demo).replace(b'"t":', b'"t":' + b"9" * rng.randrange(300, 500) + b",\"u\":")
        elif r < 0.4:
            line = rng.choice(demo)  # intact lines too: the reader must still accept them
        else:
            line = mutate(rng.choice(demo), rng, rng.randrange(1, 6))
        fed += len(line)
        try:
            parse_line(line)
            made += 1
        except BadLineError:
            refused += 1
        except Exception:  # noqa: BLE001
            unexpected += 1
    return {"target": "tracking-log line reader", "in": fed, "unit": "bytes", "refused": refused, "out": made,
            "unexpected": unexpected, "invalid": 0, "s": time.perf_counter() - start}  # fmt: skip


def fuzz_wire(n_bytes: int, seed: int) -> dict:
    rng = random.Random(seed)
    ident = tuple(float(v) for v in (1, 0, 0, 0, 0, 1, 0, 1.2, 0, 0, 1, -0.5, 0, 0, 0, 1))
    frame = Frame(0.0, (0, 1.6, 0.3), (0, 0, 0, 1), (-0.03, 1.5, 0.3), (0.03, 1.5, 0.3),
                  objects=(ObjectState(ident),) * 3)  # fmt: skip
    seeds = [encode(m) for m in (Message(Hello("front")), Message(Ready("left", 7, 1.5, ((0, 0, 9),))),
             Message(Swap(), frame=3), Message(frame, frame=9),
             Message(TrackerSample(1.0, "head", (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0), 1, (0.5,))))]  # fmt: skip
    fed = refused = made = unexpected = 0
    start = time.perf_counter()
    while fed < n_bytes:
        data = mutate(rng.choice(seeds), rng, rng.randrange(1, 6))
        if rng.random() < 0.2:
            data = b"CAVE\x01" + bytes([rng.randrange(1, 7)]) + bytes(rng.randrange(256) for _ in range(rng.randrange(120)))
        fed += len(data)
        try:
            m = decode(data)
            encode(m)  # whatever decodes is a valid message: it re-encodes
            made += 1
        except ProtocolError:
            refused += 1
        except Exception:  # noqa: BLE001
            unexpected += 1
    return {"target": "wire decoder (cave.wire.protocol)", "in": fed, "unit": "bytes", "refused": refused,
            "out": made, "unexpected": unexpected, "invalid": 0, "s": time.perf_counter() - start}  # fmt: skip


#: IS-900 output list: position, quaternion, time stamp, buttons, joystick (stations 1-12)
IS900 = FastrakFormat((2, 11, 21, 22, 23, 0), binary=True, stations=frozenset(range(1, 13)))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--bytes", type=int, default=1_000_000, help="bytes per byte-level target")
    p.add_argument("--frames", type=int, default=20_000, help="extreme FRAMEs through the walls' compute")
    p.add_argument("--docs", type=int, default=20_000, help="documents per file / payload reader (Table 2)")
    p.add_argument("--doc-bytes", type=int, default=50_000_000, help="or fewer, once this many bytes went in")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--quick", action="store_true", help="10^5 bytes, 2000 frames, 1000 documents")
    p.add_argument("--json", help="also write the rows here")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)  # the walls log each refused frustum once per episode
    n, frames, docs = (100_000, 2000, 1000) if a.quick else (a.bytes, a.frames, a.docs)
    rows = [
        fuzz_serial("FASTRAK binary", parse_fastrak, encode_fastrak, FastrakFormat(binary=True), n, a.seed),
        fuzz_serial("FASTRAK ASCII", parse_fastrak, encode_fastrak, FastrakFormat(binary=False), n, a.seed),
        fuzz_serial("IS-900 binary (items 21-23)", parse_fastrak, encode_fastrak, IS900, n, a.seed),
        fuzz_serial("Flock pos+quat", parse_flock, encode_flock, FlockFormat(POSITION_QUATERNION, group=True), n, a.seed),
    ]  # fmt: skip
    t = time.perf_counter()
    d = fuzz_dtrack(n, a.seed)
    rows.append({"target": "DTrack datagrams", "in": d.bytes_fed, "unit": "bytes", "refused": d.dtrack_errors,
                 "out": d.records, "unexpected": len(d.unexpected), "invalid": len(d.bad_records),
                 "s": time.perf_counter() - t})  # fmt: skip
    t = time.perf_counter()
    v = fuzz_vrpn(n, a.seed)
    rows.append({"target": "VRPN streams", "in": v.bytes, "unit": "bytes", "refused": v.vrpn_errors,
                 "out": v.records, "unexpected": len(v.unexpected), "invalid": v.invalid_records,
                 "s": time.perf_counter() - t})  # fmt: skip
    t = time.perf_counter()
    nn = fuzz_natnet(max(100, n // 1000), a.seed)  # each random or mutated message read as 3 versions
    rows.append({"target": "NatNet messages", "in": nn.messages, "unit": "msgs", "refused": nn.messages - nn.frames,
                 "out": nn.bodies, "unexpected": len(nn.unexpected), "invalid": len(nn.bad_bodies),
                 "s": time.perf_counter() - t})  # fmt: skip
    rows.append(fuzz_lines(n, a.seed))
    rows.append(fuzz_wire(n, a.seed))
    t = time.perf_counter()
    c = fuzz_frames(frames, a.seed)
    kept, fresh = c.get("kept", 0), c.get("fresh", 0)
    rows.append({"target": "extreme FRAMEs -> wall compute", "in": frames, "unit": "frames",
                 "refused": c.get("undecodable", 0), "out": kept + fresh, "unexpected": crashes(c), "invalid": 0,
                 "s": time.perf_counter() - t})  # fmt: skip
    print(f"Table 1. Fuzzing every input parser (seed {a.seed}): exceptions other than the documented type must be 0")
    print(f"{'target':<32}{'in':>12} {'unit':<7}{'refused':>9}{'out':>9}{'other exc.':>11}{'invalid':>8}{'s':>7}")
    for r in rows:
        print(f"{r['target']:<32}{r['in']:>12} {r['unit']:<7}{r['refused']!s:>9}{r['out']:>9}{r['unexpected']:>11}"
              f"{r['invalid']:>8}{r['s']:>7.1f}")  # fmt: skip
    print(f"wall compute outcomes: {dict(c)}")
    readers = fuzz_inputs(docs, a.seed, a.doc_bytes)
    print(f"\nTable 2. Fuzzing every file and payload reader (seed {a.seed}, issue 21): "
          "other exceptions must be 0")  # fmt: skip
    print(f"{'target':<28}{'documents':>10}{'bytes':>12}{'refused':>9}{'accepted':>9}{'other exc.':>11}{'s':>7}")
    for d in readers:
        print(f"{d.target:<28}{d.inputs:>10}{d.bytes:>12}{d.refused:>9}{d.accepted:>9}{d.other:>11}{d.seconds:>7.1f}")
        for example in d.examples:
            print(f"    {example}")
    if a.json:
        Path(a.json).write_text(json.dumps({"parsers": rows, "readers": [d.__dict__ for d in readers]}, indent=1))
    ok = all(r["unexpected"] == 0 and r["invalid"] == 0 for r in rows) and all(d.other == 0 for d in readers)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
