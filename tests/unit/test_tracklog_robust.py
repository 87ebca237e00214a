"""The tracking-log reader against every kind of bad line, and a fixed-seed fuzz of its line parser."""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from cave.wire.tracklog import KINDS, BadLineError, TrackLogError, parse_line, read_header, read_log
from tracking.sources import ReplaySource

DEMO = Path(__file__).resolve().parents[2] / "config" / "demo_tracklog.jsonl"
HEADER = json.dumps({"format": "cave-tracklog", "version": 1, "units": "m", "frame": "cave"}).encode()


def good(t: float) -> bytes:
    return json.dumps({"t": t, "sensor": "head", "pos": [0, 1.6, 0], "quat": [0, 0, 0, 1], "axes": []}).encode()


BAD = {
    "axes is a number": b'{"t": 1, "sensor": "head", "pos": [0, 1, 0], "axes": 0}',
    "400 digits": b'{"t": 1' + b"0" * 400 + b', "sensor": "head", "pos": [0, 1, 0]}',
    "5000 digits": b'{"t": 1' + b"0" * 5000 + b', "sensor": "head", "pos": [0, 1, 0]}',
    "deep nesting": b"[" * 4000 + b"]" * 4000,
    "too long": b"[" * 100000 + b"]" * 100000,
    "NaN": b'{"t": 1, "sensor": "head", "pos": [NaN, 1, 0]}',
    "Infinity": b'{"t": 1, "sensor": "head", "pos": [0, -Infinity, 0]}',
    "1e999": b'{"t": 1e999, "sensor": "head", "pos": [0, 1, 0]}',
    "bad bytes": b'{"t": 1, "sensor": "h\xff\xfead", "pos": [0, 1, 0]}',
    "boolean time": b'{"t": true, "sensor": "head", "pos": [0, 1, 0]}',
    "pos of dicts": b'{"t": 1, "sensor": "head", "pos": [{}, 1, 0]}',
    "buttons huge": b'{"t": 1, "sensor": "head", "pos": [0, 1, 0], "buttons": 99999999999999999999}',
    "sensor list": b'{"t": 1, "sensor": ["head"], "pos": [0, 1, 0]}',
    "not an object": b"[1, 2, 3]",
    "garbage": b"\x00\x01\x02 hello",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_each_bad_line_is_a_bad_line_error(name: str) -> None:
    with pytest.raises(BadLineError) as info:
        parse_line(BAD[name])
    assert info.value.kind in KINDS


def test_every_kind_of_bad_line_is_skipped_numbered_and_the_replay_reaches_the_end(tmp_path: Path) -> None:
    lines = [HEADER, good(0.0)]
    expected_numbers = []
    for k, name in enumerate(sorted(BAD)):
        lines.append(BAD[name])
        expected_numbers.append(len(lines))
        lines.append(good(0.01 * (k + 1)))
    p = tmp_path / "bad.jsonl"
    p.write_bytes(b"\n".join(lines) + b"\n" + b'{"t": 9.0, "sensor": "he')  # and a torn tail
    expected_numbers.append(len(lines) + 1)
    replay = ReplaySource(str(p), speed=0)
    got = []
    for _ in range(100):
        got += replay.read(0.0)
        if replay.finished:
            break
    assert replay.finished and len(got) == len(BAD) + 1
    problems = replay.log_problems
    numbers = [int(line.split(":")[1]) for line in problems.lines]
    assert numbers == expected_numbers
    assert problems.total == len(BAD) + 1 and problems.torn_tail
    assert problems.kinds["torn last line"] == 1 and problems.kinds["non-finite value"] == 3
    assert problems.kinds["not UTF-8 text"] == 1 and problems.kinds["too deeply nested"] == 1
    assert set(problems.kinds) <= set(KINDS)
    assert sum(problems.kinds.values()) == problems.total
    assert replay.problems == list(problems.lines)


def test_a_bad_byte_near_the_start_blames_its_own_line(tmp_path: Path) -> None:
    p = tmp_path / "bytes.jsonl"
    lines = [HEADER, good(0.0), good(0.1), good(0.2), b'{"t": 0.3, "sensor": "h\xe9ad", "pos": [0, 1, 0]}', good(0.4)]
    p.write_bytes(b"\n".join(lines) + b"\n")
    assert read_header(p)["format"] == "cave-tracklog"  # the header alone is fine
    samples, problems = read_log(p)
    assert [s.t for s in samples] == [0.0, 0.1, 0.2, 0.4]
    assert len(problems.lines) == 1 and problems.lines[0].startswith(f"{p}:5: not UTF-8 text")
    p.write_bytes(b'{"format": "cave-tr\xe9cklog"}\n' + good(0.0) + b"\n")
    with pytest.raises(TrackLogError, match=":1: not UTF-8"):
        read_log(p)


def test_problems_are_bounded_and_counted(tmp_path: Path) -> None:
    p = tmp_path / "many.jsonl"
    p.write_bytes(HEADER + b"\n" + b"not json\n" * 20000 + good(1.0) + b"\n")
    samples, problems = read_log(p)
    assert len(samples) == 1 and problems.total == 20000
    assert len(problems.lines) == 100 and problems.kinds == {"invalid JSON": 20000}


def _mutate(rng: random.Random, line: bytes) -> bytes:
    b = bytearray(line)
    op = rng.randrange(9)
    if op == 0 and b:  # flip bytes
        for _ in range(rng.randint(1, 4)):
            b[rng.randrange(len(b))] = rng.randrange(256)
    elif op == 1 and b:  # truncate
        del b[rng.randrange(len(b)):]
    elif op == 2:  # insert random bytes
        at = rng.randrange(len(b) + 1)
        b[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8)))
    elif op == 3 and b:  # delete a slice
        at = rng.randrange(len(b))
        del b[at:at + rng.randint(1, 10)]
    elif op == 4:  # a number replaced by something extreme
        token = rng.choice([b"NaN", b"Infinity", b"-Infinity", b"1e999", b"9" * rng.randint(20, 6000), b"true",
                            b"null", b'"x"', b"[]", b"{}", b"-0", b"1e-400", b"[" * 3000 + b"]" * 3000])
        digits = [i for i, c in enumerate(b) if 48 <= c <= 57]
        if digits:
            at = rng.choice(digits)
            b[at:at + 1] = token
    elif op == 5:  # keys swapped for other keys
        b = bytearray(bytes(b).replace(rng.choice([b'"pos"', b'"quat"', b'"axes"', b'"t"', b'"buttons"']),
                                       rng.choice([b'"pos"', b'"quat"', b'"axes"', b'"t"', b'"sensor"', b'"x"'])))
    elif op == 6:  # duplicated
        b = b + b
    elif op == 7:  # nested
        depth = rng.randint(1, 5000)
        b = bytearray(b"[" * depth + bytes(b) + b"]" * depth)
    return bytes(b)


@pytest.mark.slow
def test_fuzz_the_line_reader_with_a_fixed_seed(tmp_path: Path) -> None:
    rng = random.Random(20240610)
    demo = DEMO.read_bytes().splitlines()[1:]
    lines = []
    for k in range(20000):
        if k % 5 == 0:
            lines.append(bytes(rng.randrange(256) for _ in range(rng.randint(0, 300))))
        else:
            lines.append(_mutate(rng, rng.choice(demo)))
    accepted = rejected = 0
    kinds: dict[str, int] = {}
    for line in lines:
        try:
            s = parse_line(line)
        except BadLineError as exc:  # the one documented error type
            rejected += 1
            kinds[exc.kind] = kinds.get(exc.kind, 0) + 1
            continue
        assert s.validate() is s
        accepted += 1
    assert rejected > 10000 and accepted > 500  # the mutations reach both sides
    assert {"invalid JSON", "not UTF-8 text", "non-finite value", "too deeply nested", "invalid sample"} <= set(kinds)
    # the same lines through a whole file: nothing but counts, never an exception, never the end
    p = tmp_path / "fuzz.jsonl"
    body = [line.replace(b"\n", b" ").replace(b"\r", b" ") for line in lines]
    p.write_bytes(HEADER + b"\n" + b"\n".join(body) + b"\n" + good(99.0) + b"\n")
    samples, problems = read_log(p)
    nonblank = sum(1 for line in body if line.strip()) + 1
    assert len(samples) + problems.total == nonblank
    assert samples[-1].t == 99.0
