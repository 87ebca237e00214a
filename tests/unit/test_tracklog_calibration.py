import json
import math

import numpy as np
import pytest

from cave.geometry.poses import quat_from_axis_angle, quat_to_matrix, tool_position
from cave.geometry.samples import TrackerSample, make_sample
from cave.wire.tracklog import TrackLogError, TrackLogWriter, read_log
from tracking.calibration import Calibration
from tracking.filters import OneEuro
from tracking.sources import ReplaySource


def samples(n=50):
    return [make_sample(k / 120, "head" if k % 2 else "wand", (k * 0.01, 1.6, -k * 0.001),
                        quat_from_axis_angle([0, 1, 0], k * 0.01), k % 3, (0.25, -0.5)) for k in range(n)]  # fmt: skip


def test_log_round_trip_is_identical(tmp_path):
    p = tmp_path / "a.jsonl"
    with TrackLogWriter(p) as w:
        for s in samples():
            w.write(s)
    back, problems = read_log(p)
    assert problems.lines == []
    assert back == samples()  # identical, to the last bit


def test_torn_last_line_is_reported_and_every_earlier_line_kept(tmp_path):
    p = tmp_path / "a.jsonl"
    with TrackLogWriter(p) as w:
        for s in samples(10):
            w.write(s)
    with p.open("a") as f:
        f.write('{"t": 1.0, "sensor": "head", "pos": [0, 1')  # the crash
    back, problems = read_log(p)
    assert len(back) == 10 and problems.torn_tail
    assert len(problems.lines) == 1 and ":12: torn last line" in problems.lines[0]


def test_malformed_line_reported_with_its_number(tmp_path):
    p = tmp_path / "a.jsonl"
    lines = [json.dumps({"format": "cave-tracklog", "version": 1, "units": "m", "frame": "cave"})]
    lines += [json.dumps({"t": 0.0, "sensor": "head", "pos": [0, 1, 0], "quat": [0, 0, 0, 1]})]
    lines += ['{"t": 0.1, "sensor": "head", "pos": [0, 1], "quat": [0, 0, 0, 1]}']
    lines += ['{"t": 0.2, "sensor": "head", "pos": [0, 1, 0], "quat": [0, 0, 0, 2]}']
    lines += ["not json"]
    lines += [json.dumps({"t": 0.3, "sensor": "head", "pos": [0, 1, 0]})]
    p.write_text("\n".join(lines) + "\n")
    back, problems = read_log(p)
    assert [s.t for s in back] == [0.0, 0.3]
    assert [line.split(":")[1] for line in problems.lines] == ["3", "4", "5"]


def test_not_a_log(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text('{"hello": 1}\n')
    with pytest.raises(TrackLogError, match="not a cave tracking log"):
        read_log(p)
    with pytest.raises(TrackLogError, match="cannot read"):
        read_log(tmp_path / "missing.jsonl")


def test_replay_paces_by_an_injected_clock(tmp_path):
    p = tmp_path / "a.jsonl"
    with TrackLogWriter(p) as w:
        for s in samples(20):
            w.write(s)
    now = [100.0]
    slept = []

    def sleep(dt):
        slept.append(dt)
        now[0] += dt

    r = ReplaySource(str(p), speed=2.0, clock=lambda: now[0], sleep=sleep)
    out = []
    while not r.finished:
        out += r.read(0.01)
    assert len(out) == 20
    assert out[-1].t == pytest.approx(100.0 + (19 / 120) / 2.0)  # half the log's duration
    assert now[0] == pytest.approx(out[-1].t, abs=0.011)
    fast = ReplaySource(str(p), speed=0, clock=lambda: 5.0, sleep=lambda dt: pytest.fail("slept"))
    assert len(fast.read(0.0)) == 20


def test_calibration_order_with_non_commuting_transforms():
    cal = Calibration(tuple(quat_from_axis_angle([0, 0, 1], math.pi / 2)), (1.0, 0.0, 0.0), 0.5)
    s = TrackerSample(0.0, "wand", (2.0, 0.0, 0.0), tuple(quat_from_axis_angle([0, 1, 0], math.pi / 2)))
    c = cal.to_cave(s)
    # scale first (2 -> 1), then rotate about z (x -> y), then translate: (1, 1, 0)
    assert c.pos == pytest.approx((1.0, 1.0, 0.0))
    # the tool offset is in the sensor frame: sensor rotated about y then the CAVE rotation about z
    tip = tool_position(c.pos, c.quat, (0.0, 0.0, -0.1))
    r = quat_to_matrix(cal.rotation) @ quat_to_matrix(s.quat)
    assert tip == pytest.approx(np.array(c.pos) + r @ [0, 0, -0.1])
    assert not np.allclose(
        tip, np.array(c.pos) + quat_to_matrix(s.quat) @ quat_to_matrix(cal.rotation) @ [0, 0, -0.1]
    )
    wrong = quat_to_matrix(cal.rotation) @ (np.array(s.pos) + [1, 0, 0]) * 0.5  # translate-first order
    assert not np.allclose(wrong, c.pos)


def test_one_euro_reduces_noise_and_beta_reduces_lag():
    rng = np.random.default_rng(0)

    def run(beta, speed):
        f = OneEuro(min_cutoff=1.0, beta=beta)
        raw_err, filt_err = [], []
        for k in range(600):
            t = k / 120
            true = np.array([speed * t, 1.6, 0.0])
            noisy = TrackerSample(t, "head", tuple(true + rng.normal(0, 0.002, 3)))
            out = f(noisy)
            if k > 120:
                raw_err.append(np.linalg.norm(np.subtract(noisy.pos, true)))
                filt_err.append(np.linalg.norm(np.subtract(out.pos, true)))
        return np.mean(raw_err), np.mean(filt_err), f

    raw, filtered, f = run(0.0, 0.0)
    assert filtered < 0.3 * raw  # still: the noise is smoothed away
    _, lag_slow, _ = run(0.0, 0.5)
    _, lag_adaptive, _ = run(5.0, 0.5)
    assert lag_adaptive < 0.5 * lag_slow  # moving: beta raises the cutoff, so less lag
    last = f.last
    assert f(TrackerSample(last.t, "head", (9.0, 9.0, 9.0))) is last  # dt = 0: unchanged
    assert f(TrackerSample(last.t - 1, "head", (9.0, 9.0, 9.0))) is last
    p = f.predict(0.02)
    assert p.t == pytest.approx(last.t + 0.02) and np.isfinite(p.pos).all()


def test_prediction_leads_a_moving_sensor():
    from tracking.filters import PoseFilters

    f = PoseFilters("none", predict_s=0.05)
    out = None
    for k in range(240):
        out = f(TrackerSample(k / 120, "head", (0.5 * k / 120, 1.6, 0.0)))
    assert out.t == pytest.approx(239 / 120)
    assert out.pos[0] == pytest.approx(0.5 * 239 / 120 + 0.5 * 0.05, abs=2e-3)  # 50 ms ahead
    assert PoseFilters("none")(TrackerSample(0.0, "head", (1.0, 2.0, 3.0))).pos == (1.0, 2.0, 3.0)
