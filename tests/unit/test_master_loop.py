"""The master's loop against a fake clock, source and link: stale tracking, identity, stats."""

from __future__ import annotations

import logging

import pytest

from cave.config import load_config
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import FRAME, FRAME_TRACKING_STALE, HELLO_RECEIVING, Hello, Message, Ready
from cluster.inbox import Received
from master.master import Master
from master.stats import Summary, read_frame_stats


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FakeOut:
    def __init__(self) -> None:
        self.sent: list[Message] = []

    def send(self, m: Message) -> bool:
        self.sent.append(m)
        return True

    def send_last(self, m: Message, linger_s: float = 0.5) -> None:
        self.sent.append(m)


class FakeInbox:
    def __init__(self, clock: Clock) -> None:
        self.clock, self.queue, self.bad = clock, [], 0

    def drain(self, timeout: float = 0.0) -> list[Received]:
        out, self.queue = self.queue, []
        if not out:
            self.clock.t += timeout
        return out


class FakeLink:
    def __init__(self, clock: Clock, wall_keys=None) -> None:
        self.out, self.inbox, self.wall_keys = FakeOut(), FakeInbox(clock), dict(wall_keys or {})
        self.curve = wall_keys is not None


class GappySource:
    """Head samples every 10 ms, except between ``gap`` (s, source time); time is the fake clock's."""

    finished = False

    def __init__(self, clock: Clock, gap: tuple[float, float]):
        self.clock, self.gap, self.status = clock, gap, "running"
        self.problems: list[str] = []

    def read(self, timeout: float) -> list[TrackerSample]:
        self.clock.t += max(timeout, 0.01)
        rel = self.clock.t - 100.0
        if self.gap[0] <= rel < self.gap[1]:
            self.status = "lost"
            return []
        self.status = "running"
        return [TrackerSample(self.clock.t, "head", (0.0, 1.6, 0.0), (0.0, 0.0, 0.0, 1.0))]

    def close(self) -> None:
        pass


@pytest.fixture
def config(default_config_path):
    return load_config(default_config_path)


def test_an_outage_holds_the_poses_flags_frames_and_is_logged_once_each_way(config, tmp_path, caplog):
    clock = Clock()
    link = FakeLink(clock)
    m = Master(config, GappySource(clock, (1.0, 3.0)), link, clock=clock, stats_path=str(tmp_path / "s.jsonl"))
    with caplog.at_level(logging.INFO, logger="cave.master"):
        m.run(frames=300)  # 5 s at 60 Hz; the tracker is silent from 1 s to 3 s
    m.close()
    frames = [x for x in link.out.sent if x.kind == FRAME]
    stale = [x.frame for x in frames if x.flags & FRAME_TRACKING_STALE]
    assert len(frames) == 300
    # stale from about 1.0 + stale_s (0.5) to 3.0 s: one contiguous run of about 90 frames
    assert stale == list(range(stale[0], stale[-1] + 1)) and 80 <= len(stale) <= 100
    held = {x.body.sample_time for x in frames if x.flags & FRAME_TRACKING_STALE}
    assert len(held) == 1  # the last good pose, held for the whole outage
    rows = read_frame_stats(tmp_path / "s.jsonl")
    assert [r.frame for r in rows if r.tracking_stale] == stale
    s = m.summary()
    assert s.stale_frames == len(stale) and len(s.outages) == 1
    assert s.outages[0].first_frame == stale[0] and s.outages[0].last_frame == stale[-1]
    assert s.outages[0].seconds == pytest.approx(1.5, abs=0.1)
    starts = [r for r in caplog.records if "tracking stale" in r.getMessage()]
    ends = [r for r in caplog.records if "tracking back after" in r.getMessage()]
    assert len(starts) == 1 and len(ends) == 1 and "source lost" in starts[0].getMessage()


def test_summary_round_trips_through_its_file(config, tmp_path):
    clock = Clock()
    m = Master(config, GappySource(clock, (0.5, 1.5)), FakeLink(clock), clock=clock)
    m.run(frames=120)
    m.write_summary(str(tmp_path / "summary.json"))
    back = Summary.read(tmp_path / "summary.json")
    assert back == m.summary() and back.frames == 120 and back.outages
    assert Summary.read(tmp_path / "missing.json") == Summary()


def test_with_curve_a_wall_speaks_only_for_itself(config):
    clock = Clock()
    link = FakeLink(clock, wall_keys={"KEY-FRONT": "front", "KEY-LEFT": "left"})
    m = Master(config, GappySource(clock, (0.0, 0.0)), link, clock=clock)
    link.inbox.queue = [Received(Message(Hello("left"), flags=HELLO_RECEIVING), "KEY-FRONT"),
                        Received(Message(Hello("front"), flags=HELLO_RECEIVING), "KEY-FRONT")]  # fmt: skip
    m.drain()
    assert m.barrier.live == {"front"} and m.stats.impostors == 1
    m.barrier.open(0, clock())
    link.inbox.queue = [Received(Message(Ready("left", 0, 1.0), frame=0), "KEY-FRONT"),
                        Received(Message(Ready("left", 0, 1.0), frame=0), None)]  # fmt: skip
    m.drain()
    assert "left" not in m.barrier.live and m.stats.impostors == 3
    link.inbox.queue = [Received(Message(Ready("left", 0, 1.0), frame=0), "KEY-LEFT")]
    m.drain()
    assert "left" in m.barrier.live  # its own key: admitted


def test_in_plaintext_names_are_taken_as_given(config):
    clock = Clock()
    link = FakeLink(clock)
    m = Master(config, GappySource(clock, (0.0, 0.0)), link, clock=clock)
    link.inbox.queue = [Received(Message(Hello("left"), flags=HELLO_RECEIVING), None)]
    m.drain()
    assert m.barrier.live == {"left"} and m.stats.impostors == 0


def test_the_summary_counts_a_replays_skipped_lines_beyond_those_kept(config):
    from cave.files.problems import Problems

    clock = Clock()
    source = GappySource(clock, (0.0, 0.0))
    source.problems = Problems(keep=3)
    for n in range(10):
        source.problems.add(f"log.jsonl:{n + 2}: bad line; line skipped")
    m = Master(config, source, FakeLink(clock), clock=clock)
    s = m.summary()
    assert s.skipped_log_lines == 10 and s.tracking_problem_count == 10 and len(s.tracking_problems) == 3
    mixed = GappySource(clock, (0.0, 0.0))
    mixed.problems = Problems(keep=20)
    for n in range(4):
        mixed.problems.add(f"log.jsonl:{n + 2}: bad line; line skipped")
    mixed.problems.add("DTrack UDP 0.0.0.0:5000: no data for 3.0 s")  # a link problem is no log line
    s = Master(config, mixed, FakeLink(clock), clock=clock).summary()
    assert s.skipped_log_lines == 4 and s.tracking_problem_count == 5


class WalkingOut(GappySource):
    """A head that walks through the front wall (z = -1.5) and back."""

    def read(self, timeout: float) -> list[TrackerSample]:
        self.clock.t += max(timeout, 0.01)
        rel = self.clock.t - 100.0
        z = -1.8 if 1.0 <= rel < 2.0 else 0.0
        return [TrackerSample(self.clock.t, "head", (0.0, 1.6, z), (0.0, 0.0, 0.0, 1.0))]


def test_a_head_outside_the_cave_is_logged_once_each_way(config, caplog):
    clock = Clock()
    m = Master(config, WalkingOut(clock, (0.0, 0.0)), FakeLink(clock), clock=clock)
    with caplog.at_level(logging.INFO, logger="cave.master"):
        m.run(frames=240)
    out = [r.getMessage() for r in caplog.records if "front" in r.getMessage() and r.levelno == logging.WARNING]
    back = [r.getMessage() for r in caplog.records if "back inside" in r.getMessage()]
    assert len(out) == 1 and len(back) == 1, (out, back)
    s = m.summary()
    assert s.outside_episodes == 1 and s.outside_events == out


def test_with_curve_an_admitted_key_of_no_configured_wall_speaks_for_nobody(config):
    clock = Clock()
    link = FakeLink(clock, wall_keys={})  # CURVE on, but no configured wall has a key file
    m = Master(config, GappySource(clock, (0.0, 0.0)), link, clock=clock)
    link.inbox.queue = [Received(Message(Hello("left"), flags=HELLO_RECEIVING), "SOME-ADMITTED-KEY")]
    m.drain()
    assert m.barrier.live == set() and m.stats.impostors == 1


def test_wait_for_tracking_waits_for_the_first_head_sample_and_keeps_it(config):
    """A tracking server that starts beside the master: silent for its first 2 s (fake clock)."""
    clock = Clock()
    link = FakeLink(clock)
    m = Master(config, GappySource(clock, (0.0, 2.0)), link, clock=clock)
    assert m.wait_for_tracking(10.0)
    waited = clock.t - 100.0
    assert 2.0 <= waited < 2.2  # back at the first sample, not at the deadline
    assert m.stats.first_head_t is not None and m.stats.first_head_t >= 102.0
    m.run(frames=3)
    frames = [x for x in link.out.sent if x.kind == FRAME]
    assert len(frames) == 3 and not any(x.flags & FRAME_TRACKING_STALE for x in frames)
    m.close()


def test_wait_for_tracking_gives_up_at_its_deadline(config):
    clock = Clock()
    m = Master(config, GappySource(clock, (0.0, 60.0)), FakeLink(clock), clock=clock)
    assert not m.wait_for_tracking(1.5)
    assert 1.5 <= clock.t - 100.0 < 1.7 and m.stats.first_head_t is None
    m.close()


class RestartingSource(GappySource):
    """A head whose clock restarts 50 s earlier after 1 s (a tracker rebooted, two logs joined)."""

    def read(self, timeout: float) -> list[TrackerSample]:
        (s,) = super().read(timeout)
        back = 50.0 if self.clock.t - 100.0 >= 1.0 else 0.0
        return [TrackerSample(s.t - back, "head", s.pos, s.quat)]


def test_the_summary_counts_clock_restarts_and_failed_updates(config, tmp_path):
    clock = Clock()
    m = Master(config, RestartingSource(clock, (0.0, 0.0)), FakeLink(clock), clock=clock)
    m.run(frames=120)
    s = m.summary()
    assert s.clock_restarts == 1 and s.app_failed_updates == 0
    m.app.failed_updates = 3
    m.write_summary(str(tmp_path / "summary.json"))
    back = Summary.read(tmp_path / "summary.json")
    assert back.app_failed_updates == 3 and back.clock_restarts == 1
    from tracking.sources import CalibratedSource

    inner = GappySource(clock, (0.0, 0.0))
    inner.clock_jumps = 2  # a replayed log that went on after two jumps back
    wrapped = Master(config, CalibratedSource(inner), FakeLink(clock), clock=clock)
    wrapped.run(frames=10)
    assert wrapped.summary().clock_restarts == 2  # through the calibration stage around it
