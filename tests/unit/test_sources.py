"""The source registry, the TrackerSource protocol, recorded stages (D1), problems and bounded memory."""

from __future__ import annotations

import gc
import json
import logging
import re
import tracemalloc
from collections import deque
from dataclasses import replace
from pathlib import Path

import pytest

import cave.config
from cave.config import FilterConfig, default_config_path, load_config
from cave.geometry.samples import TrackerSample
from cave.wire.tracklog import TrackLogWriter, read_log
from tools import roles
from tracking import server
from tracking.filters import PoseFilters
from tracking.records import LinkError, Record
from tracking.sources import (
    SOURCES,
    STATUSES,
    CalibratedSource,
    RecordSource,
    ServerSource,
    Stages,
    TrackerSource,
    open_source,
    report_problems,
    servable,
)

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "config" / "demo_tracklog.jsonl"


def config_with(filter_kind: str = "none", predict_s: float = 0.0):
    c = load_config(default_config_path())
    t = replace(c.tracking, filter=replace(c.tracking.filter, kind=filter_kind), predict_s=predict_s)
    assert isinstance(t.filter, FilterConfig)
    return replace(c, tracking=t)


def test_the_registry_is_the_core_list_of_names() -> None:
    assert tuple(SOURCES) == cave.config.SOURCES
    assert "server" not in servable() and set(servable()) | {"server"} == set(cave.config.SOURCES)
    for name in servable():
        assert roles.track_args(["--source", name]).source == name
    with pytest.raises(SystemExit):
        roles.track_args(["--source", "server"])  # a tracking server cannot serve a tracking server
    assert not hasattr(server, "SOURCES")  # no second hand-written list
    with pytest.raises(ValueError, match="unknown tracking source 'polaris'"):
        open_source(config_with(), "polaris")


def test_no_caller_unwraps_a_decorator() -> None:
    for path in [*(ROOT / "tracking").glob("*.py"), ROOT / "master" / "main.py", ROOT / "master" / "master.py"]:
        assert not re.search(r"getattr\([^)]*[\"']inner[\"']", path.read_text()), path


class Fake:
    """A source that hands out given samples, with a status and problems of its own."""

    finished = False

    def __init__(self, samples: list[TrackerSample]) -> None:
        self.samples = list(samples)
        self.status = "waiting"
        self.problems = ["fake: one"]
        self.restarted = 0

    def read(self, timeout: float) -> list[TrackerSample]:
        out, self.samples = self.samples[:50], self.samples[50:]
        self.finished = not self.samples
        return out

    def restart_clock(self) -> None:
        self.restarted += 1

    def close(self) -> None:
        pass


def moving(n: int = 600) -> list[TrackerSample]:
    import math

    return [TrackerSample(k / 120, "head", (0.3 * math.sin(k / 30), 1.6 + 0.01 * math.cos(k / 7), 0.0))
            for k in range(n)]  # fmt: skip


def test_calibrated_source_forwards_the_protocol() -> None:
    fake = Fake(moving(10))
    c = CalibratedSource(fake)
    assert isinstance(c, TrackerSource) and isinstance(fake, TrackerSource)
    assert c.status == "waiting" and c.problems == ["fake: one"]
    fake.status = "lost"
    assert c.status == "lost" and c.status in STATUSES
    c.restart_clock()
    assert fake.restarted == 1


def _record(tmp_path: Path, filter_kind: str, predict_s: float) -> tuple[Path, list[TrackerSample]]:
    """What cave track --record does: the samples after CalibratedSource, its stages in the header."""
    live = CalibratedSource(Fake(moving()), None, PoseFilters(filter_kind, predict_s=predict_s))
    path = tmp_path / f"{filter_kind}.jsonl"
    out = []
    with TrackLogWriter(path, frame="cave", source="fastrak", **live.stages.header()) as w:
        while not live.finished:
            for s in live.read(0.0):
                w.write(s)
                out.append(s)
    return path, out


def test_a_filtered_recording_is_not_filtered_again_on_replay(tmp_path: Path) -> None:
    path, recorded = _record(tmp_path, "one_euro", 0.02)
    assert Stages.from_header(json.loads(path.read_text().splitlines()[0])) == Stages(True, "one_euro", 0.02)
    assert len(read_log(path)[0]) == len(recorded)
    raw = moving()
    assert any(abs(a.pos[0] - b.pos[0]) > 1e-4 for a, b in zip(recorded, raw, strict=True))  # it was filtered
    replay = open_source(config_with("one_euro", 0.02), "replay", log_path=str(path), speed=0)
    got = []
    while not replay.finished:
        got += replay.read(0.0)
    assert [s.pos for s in got] == [s.pos for s in recorded]  # exactly as recorded: not filtered twice
    assert replay.stages == Stages(True, "one_euro", 0.02)
    # a raw (unfiltered) recording is filtered on replay when the config asks for it
    path, recorded = _record(tmp_path, "none", 0.0)
    replay = open_source(config_with("one_euro", 0.0), "replay", log_path=str(path), speed=0)
    got = []
    while not replay.finished:
        got += replay.read(0.0)
    assert [s.pos for s in got] != [s.pos for s in recorded] and len(got) == len(recorded)
    assert replay.stages == Stages(True, "one_euro", 0.0)


def test_old_logs_count_as_calibrated_only_and_bad_stage_headers_are_refused(tmp_path: Path) -> None:
    from cave.wire.tracklog import TrackLogError

    assert Stages.from_header({"frame": "cave"}) == Stages(True, "none", 0.0)
    assert Stages.from_header({"frame": "tracker"}) == Stages(False, "none", 0.0)
    for bad in ({"filter": "kalman"}, {"predict_s": -1}, {"predict_s": "x"}, {"calibrated": False}):
        with pytest.raises(TrackLogError):
            Stages.from_header({"frame": "cave", **bad}, "x.jsonl")


class Receiver:
    """A network receiver as RecordSource sees it; ``fail`` makes read raise like an old one."""

    def __init__(self, fail: BaseException | None = None, with_status: bool = True) -> None:
        self.fail = fail
        if with_status:
            self.status = "waiting"
            self.problems = deque(["rx: one"], maxlen=4)
        self.pairs = [(1.0, Record(1, (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0)))]

    def read(self, timeout: float):
        if self.fail is not None:
            raise self.fail
        return self.pairs

    def close(self) -> None:
        pass


def test_record_source_never_passes_a_link_error_on() -> None:
    slept = []
    for fail in (LinkError("VRPN server closed the connection"), BlockingIOError(11, "Resource unavailable")):
        rx = Receiver(fail)
        src = RecordSource(rx, {1: "head"}, "rx", sleep=slept.append)
        for _ in range(100):
            assert src.read(0.05) == []
        assert src.status == "lost" and any("rx:" in p and str(fail.args[-1]) in p for p in src.problems)
        assert len(src.own_problems) == 100 and src.own_problems.total == 100
        rx.fail = None
        assert len(src.read(0.05)) == 1 and src.status == "waiting"  # the receiver's own word again
    assert slept == [0.05] * 200  # waited out the timeout instead of spinning
    plain = RecordSource(Receiver(with_status=False), {1: "head"})
    assert plain.status == "running" and list(plain.problems) == []
    rx = Receiver()
    assert list(RecordSource(rx, {1: "head"}).problems) == ["rx: one"]


def test_report_problems_gives_the_first_few_then_a_count(caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    p = tmp_path / "bad.jsonl"
    good = DEMO.read_text().splitlines()
    p.write_text("\n".join([good[0], *(["garbage"] * 12), *good[1:5]]) + "\n")
    src = open_source(config_with(), "replay", log_path=str(p), speed=0)
    logger = logging.getLogger("test.report")
    with caplog.at_level(logging.WARNING):
        while not src.finished:
            src.read(0.0)
        live = [r.getMessage() for r in caplog.records if r.name == "cave.tracking"]
        caplog.clear()
        assert report_problems(src, logger) == 12
    assert len(live) == 6 and live[0].endswith(":2: invalid JSON (Expecting value at column 1); line skipped")
    assert "counting them" in live[5]  # then counted, not logged one by one
    end = [r.getMessage() for r in caplog.records if r.name == "test.report"]
    assert end[:5] == live[:5] and end[5] == "... and 7 more tracking problems (12 in all)" and len(end) == 6


def container_sizes(*roots: object) -> dict[str, int]:
    """len() of every list, dict, deque, set and bytearray reachable through the roots' attributes."""
    sizes: dict[str, int] = {}
    seen: set[int] = set()
    stack: list[tuple[str, object]] = [(type(r).__name__, r) for r in roots]
    while stack:
        name, obj = stack.pop()
        if id(obj) in seen or isinstance(obj, str | bytes | int | float | type):
            continue
        seen.add(id(obj))
        if isinstance(obj, list | dict | deque | set | bytearray):
            sizes[name] = len(obj)
            items = obj.values() if isinstance(obj, dict) else obj if not isinstance(obj, bytearray) else []
            for k, v in enumerate(list(items)[:50]):
                stack.append((f"{name}[{k}]", v))
        attrs = getattr(obj, "__dict__", None)
        if isinstance(attrs, dict) and type(obj).__module__.split(".")[0] in ("tracking", "cave", "cluster"):
            for key, value in attrs.items():
                stack.append((f"{name}.{key}", value))
    return sizes


class CountingPublisher:
    def __init__(self) -> None:
        self.sent = 0

    def send(self, message) -> bool:
        self.sent += 1
        return True


@pytest.mark.slow
def test_the_server_loop_does_not_grow_per_sample(tmp_path: Path) -> None:
    # the demo log in a loop, with bad lines, published and recorded (the filters' state is per
    # sensor and bounded: test_filter_state_is_bounded_by_sensor_count)
    p = tmp_path / "with_bad.jsonl"
    lines = DEMO.read_text().splitlines()
    p.write_text("\n".join([lines[0], *lines[1:300], '{"t": 1, "axes": 0}', "\xff", *lines[300:]]) + "\n")
    source = open_source(config_with(), "replay", log_path=str(p), speed=0, loop=True)
    publisher = CountingPublisher()
    with TrackLogWriter(tmp_path / "out.jsonl", frame="cave", **source.stages.header()) as writer:
        relay = server.Relay(source, publisher, writer)
        while relay.count < 3000:
            relay.step(0.0)
        before = container_sizes(relay, source)
        gc.collect()
        tracemalloc.start()
        start, _ = tracemalloc.get_traced_memory()
        while relay.count < 15000:  # 12 000 more samples: 480 kB if each kept 40 bytes
            relay.step(0.0)
        gc.collect()
        end, _ = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        after = container_sizes(relay, source)
    assert publisher.sent == relay.count >= 15000
    assert after == before, {k: (before.get(k), v) for k, v in after.items() if before.get(k) != v}
    assert end - start < 64 * 1024, f"grew by {end - start} bytes over 12 000 samples"
    assert source.problems.total == 2  # the bad lines were counted once, on the first pass


def test_server_source_status_waiting_running_lost(tmp_path: Path) -> None:
    from cave.wire.protocol import Message
    from cluster.sockets import new_context, sample_publisher

    ctx = new_context()
    now = [0.0]
    address = "inproc://samples"
    pub = sample_publisher(ctx, address)
    src = ServerSource(address, ctx, silent_warn_s=3.0, clock=lambda: now[0])
    try:
        assert src.status == "waiting" and src.read(0.0) == []
        got = []
        for k in range(200):  # a slow joiner may miss the first few: send until one arrives
            pub.send(Message(TrackerSample(0.0, "head", (0.0, 1.6, 0.0)), frame=k, send_time=0.0))
            got += src.read(0.02)
            if got:
                break
        assert got and src.status == "running"
        now[0] = 5.0
        assert src.read(0.0) == [] and src.status == "lost"
        assert len(src.problems) == 1 and "no data for 5.0 s" in src.problems[0]
        for k in range(200):
            pub.send(Message(TrackerSample(5.0, "head", (0.0, 1.6, 0.0)), frame=1000 + k, send_time=5.0))
            if src.read(0.02):
                break
        assert src.status == "running"
    finally:
        src.close()
        pub.close()
        ctx.term()


def test_filter_state_is_bounded_by_sensor_count() -> None:
    from tracking.filters import MAX_SENSORS

    f = PoseFilters("one_euro")
    for k in range(3 * MAX_SENSORS):  # garbage station ids invent sensor names
        s = TrackerSample(0.0, f"station{k}", (0.0, 1.6, 0.0))
        assert f(s) == s
    assert len(f.filters) == MAX_SENSORS
