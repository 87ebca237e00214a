"""Replicated time and randomness (issue 24): every wall's application sees the master's t, dt and
per-frame seed, so two walls given the same FRAMEs never diverge on dt or noise."""

from __future__ import annotations

from dataclasses import replace

import pytest

from cave.app import AppError, Application, frame_seed, seeded_rng
from cave.config import load_config
from cave.frame.compose import FrameComposer
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import Frame, Message, decode, encode
from master.app_host import MasterAppHost
from wall_node.app_host import WallAppHost

CONFIG = load_config("config/walls.yaml")
#: irregular head sample times: every frame's dt differs
TIMES = [0.0, 0.011, 0.019, 0.041, 0.042, 0.070, 0.0833, 0.1, 0.131]


class Noisy(Application):
    """Records what each side saw: the clock and draws from the frame's generators."""

    def __init__(self, options=None, fail_at: int = -1):
        super().__init__(options)
        self.fail_at = fail_at
        self.seen: list[tuple] = []

    def update(self, master, update):
        master.state["n"] = update.frame
        self.seen.append((update.frame, update.t, update.dt, update.seed, update.rng().random(3).tolist(),
                          update.rng(7).integers(0, 1 << 30, 2).tolist()))  # fmt: skip
        if update.frame == self.fail_at:
            raise RuntimeError("boom")

    def frame(self, wall, frame):
        assert (wall.t, wall.dt, wall.seed) == (frame.t, frame.dt, frame.seed)
        self.seen.append((frame.number, frame.t, frame.dt, frame.seed, frame.rng().random(3).tolist(),
                          frame.rng(7).integers(0, 1 << 30, 2).tolist()))  # fmt: skip


def head(t: float) -> TrackerSample:
    return TrackerSample(t, "head", (0.0, 1.7, 0.1 * t), (0.0, 0.0, 0.0, 1.0))


def session(master_app: Application, seed: int | None = 1234) -> list[bytes]:
    """The encoded FRAMEs of a master running ``master_app`` over the head samples at TIMES."""
    composer = FrameComposer(CONFIG)
    master = MasterAppHost(CONFIG, master_app, composer, seed=seed)
    out = []
    for number, t in enumerate(TIMES):
        s = head(t)
        assert composer.update(s)
        master.sample(s)
        master.update(number, composer.latest)
        frame = composer.compose(number)
        frame = replace(frame, app=master.payload(number, frame.sample_time))
        out.append(encode(Message(frame, frame=number)))
    return out


def body(raw: bytes) -> Frame:
    b = decode(raw).body
    assert isinstance(b, Frame)
    return b


def test_two_walls_see_the_masters_t_dt_and_random_draws():
    master_app = Noisy()
    frames = session(master_app)
    walls = [WallAppHost(CONFIG, name, Noisy()) for name in ("front", "left")]
    for wall in walls:
        for number, raw in enumerate(frames):
            wall.receive(number, body(raw))  # each wall decodes its own copy of the bytes
    a, b = (w.app.seen for w in walls)  # type: ignore[attr-defined]
    assert a == b == master_app.seen  # floats compared exactly: the same bits everywhere
    dts = [row[2] for row in a]
    assert dts[0] == 0.0 and dts[1:] == [TIMES[k] - TIMES[k - 1] for k in range(1, len(TIMES))]
    assert len(set(dts[1:])) > 3 and len({row[3] for row in a}) == len(TIMES)  # dt and seed vary per frame
    assert a[0][4] != a[1][4] and a[0][4] != a[0][5]  # another frame, another stream: other numbers


def test_a_wall_that_skipped_or_lost_frames_still_gets_the_masters_dt():
    master_app = Noisy()
    frames = session(master_app)
    steady, slow = WallAppHost(CONFIG, "front", Noisy()), WallAppHost(CONFIG, "left", Noisy())
    for number, raw in enumerate(frames):
        steady.receive(number, body(raw))
        if number in (2, 3):
            slow.skipped(number, body(raw))  # arrived together with 4: only 4 is drawn
        elif number != 6:  # frame 6 lost on the way
            slow.receive(number, body(raw))
    by_frame = {row[0]: row for row in steady.app.seen}  # type: ignore[attr-defined]
    got = slow.app.seen  # type: ignore[attr-defined]
    assert [row[0] for row in got] == [0, 1, 4, 5, 7, 8]
    assert all(row == by_frame[row[0]] for row in got)
    frame4, frame7 = got[2], got[4]
    assert frame4[2] == TIMES[4] - TIMES[3] != TIMES[4] - TIMES[1]  # the master's dt, not the wall's interval
    assert frame7[2] == TIMES[7] - TIMES[6]


def test_a_frame_whose_update_failed_still_carries_its_clock():
    master_app = Noisy(fail_at=3)
    frames = session(master_app)
    wall = WallAppHost(CONFIG, "front", Noisy())
    for number, raw in enumerate(frames):
        wall.receive(number, body(raw))
    assert wall.app.seen == master_app.seen  # type: ignore[attr-defined]
    assert wall.context.state["n"] == len(TIMES) - 1


def test_the_session_seed_decides_every_frames_seed():
    same = [row[3:] for row in _seen(session(Noisy(), seed=7))]
    assert same == [row[3:] for row in _seen(session(Noisy(), seed=7))]
    other = [row[3:] for row in _seen(session(Noisy(), seed=8))]
    assert all(x != y for x, y in zip(same, other, strict=True))
    configured = replace(CONFIG, app=replace(CONFIG.app, seed=7))
    assert MasterAppHost(configured, Noisy(), FrameComposer(configured)).session_seed == 7
    fresh = {MasterAppHost(CONFIG, Noisy(), FrameComposer(CONFIG)).session_seed for _ in range(3)}  # app.seed -1
    assert len(fresh) == 3 and all(0 <= s < 1 << 63 for s in fresh)
    # the hash is part of the contract (app.seed reproduces a session): pinned
    assert frame_seed(7, 0) == frame_seed(7, 0) != frame_seed(7, 1) != frame_seed(8, 1)
    assert frame_seed(7, 3) == 8032741303977061227


def _seen(frames: list[bytes]) -> list[tuple]:
    wall = WallAppHost(CONFIG, "front", Noisy())
    for number, raw in enumerate(frames):
        wall.receive(number, body(raw))
    return wall.app.seen  # type: ignore[attr-defined]


def _with_payload(raw: bytes, payload: bytes) -> Frame:
    return body(encode(Message(replace(body(raw), app=payload), frame=4)))


def test_a_payload_without_a_clock_still_decodes_and_a_malformed_clock_is_ignored():
    raw = session(Noisy())[4]
    old = _with_payload(raw, b'{"app":"Noisy","v":1,"state":{"n":4},"events":[]}')  # a master before issue 24
    walls = [WallAppHost(CONFIG, name, Noisy()) for name in ("front", "left")]
    frames = [w.receive(4, old) for w in walls]
    assert walls[0].ignored_payloads == 0 and walls[0].context.state == {"n": 4}
    assert frames[0].t == old.sample_time and frames[0].dt == 0.0 and frames[0].seed == frame_seed(0, 4)
    assert frames[0].rng().random(2).tolist() == frames[1].rng().random(2).tolist()
    wall = walls[0]
    for clock in (b'{"t":0.1,"dt":-0.01,"seed":1}', b'{"t":0.1,"dt":0.01,"seed":-1}',
                  b'{"t":0.1,"dt":0.01,"seed":9223372036854775808}', b'{"t":"0.1","dt":0.01,"seed":1}',
                  b'{"t":0.1,"dt":0.01,"seed":true}', b'{"t":0.1,"dt":0.01}', b'[0.1,0.01,1]'):  # fmt: skip
        before = wall.ignored_payloads
        bad = _with_payload(raw, b'{"app":"Noisy","v":1,"clock":' + clock + b',"state":{"n":99},"events":[]}')
        assert wall.receive(4, bad).dt == 0.0 and wall.ignored_payloads == before + 1, clock
        assert wall.context.state == {"n": 4}  # the state of a payload that was ignored is not taken


def test_rng_streams_are_non_negative_integers():
    assert seeded_rng(5, 1, 2).random() == seeded_rng(5, 1, 2).random() != seeded_rng(5, 2, 1).random()
    for bad in (-1, 1.5, "a", True):
        with pytest.raises(AppError, match="non-negative integers"):
            seeded_rng(5, bad)  # type: ignore[arg-type]
