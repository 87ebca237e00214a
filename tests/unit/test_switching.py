import math

import numpy as np
import pytest

from cave.model.switching import LEFT, NO_EYE, RIGHT, EyeSwitch, angle_acos, line_of_sight_angle

TARGET = np.array([0.0, 1.2, -1.0])
EYE = np.array([0.0, 1.6, 0.0])


def gaze_at(angle):
    """A gaze direction at ``angle`` (rad) from the direction to TARGET, turning about y."""
    o = (TARGET - EYE) / np.linalg.norm(TARGET - EYE)
    k = np.cross(o, [1.0, 0.0, 0.0])
    k /= np.linalg.norm(k)
    return o * math.cos(angle) + np.cross(k, o) * math.sin(angle)  # Rodrigues, k is normal to o


def test_atan2_angle_is_precise_near_zero_and_pi():
    d = np.array([1.0, 0.0, 0.0])
    for theta in (1e-9, 1e-6, 0.3, math.pi - 1e-9):
        o = np.array([math.cos(theta), math.sin(theta), 0.0])
        assert line_of_sight_angle(o, d) == pytest.approx(theta, rel=1e-9)
    o = np.array([math.cos(1e-9), math.sin(1e-9), 0.0])
    assert angle_acos(o, d) == 0.0  # the paper's acos loses the whole angle


def test_angle_rejects_zero_and_non_finite():
    for o, d in (([0, 0, 0], [1, 0, 0]), ([1, 0, 0], [0, 0, 0]), ([np.nan, 0, 0], [1, 0, 0])):
        with pytest.raises(ValueError):
            line_of_sight_angle(o, d)


def test_angle_huge_vectors_do_not_overflow():
    assert line_of_sight_angle([1e300, 1e300, 0], [1e300, 0, 0]) == pytest.approx(math.pi / 4)


def run(sw, times, angles):
    return [sw.update(t, EYE, gaze_at(a), TARGET) for t, a in zip(times, angles)]


def test_slow_motion_never_switches():
    sw = EyeSwitch()
    t = np.arange(0, 2, 1 / 120)
    states = run(sw, t, 0.5 * np.sin(t))  # at most 0.5 rad/s
    assert all(s.suppressed == NO_EYE for s in states)


def test_fast_motion_alternates_every_step_from_the_left():
    sw = EyeSwitch(threshold=2 * math.pi, step=0.2, min_dt=0.0)
    t = np.arange(0, 1.0, 1 / 100)
    # theta grows at 10 rad/s (wrapping back inside [0, pi] is avoided: small range)
    angles = 0.01 + 0.0 * t
    angles[10:] = 0.01 + 10.0 * (t[10:] - t[10]) * 0.25  # 2.5 rad/s: below the threshold
    states = run(sw, t, angles)
    assert all(s.suppressed == NO_EYE for s in states)
    sw = EyeSwitch(threshold=2 * math.pi, step=0.2, min_dt=0.0, whole_steps=False)
    fast = 0.01 + 8.0 * t * (t < 0.35)  # 8 rad/s for 0.35 s, then still
    fast[t >= 0.35] = fast[t < 0.35][-1]
    states = run(sw, t, fast)
    start = next(s for s in states if s.switching)
    assert start.t == pytest.approx(0.01) and start.suppressed == LEFT
    by_time = {round(s.t, 2): s.suppressed for s in states}
    assert by_time[0.2] == LEFT and by_time[0.21] == RIGHT and by_time[0.34] == RIGHT
    assert by_time[0.36] == NO_EYE and by_time[0.9] == NO_EYE


def test_whole_steps_hold_the_eye_to_the_step_boundary():
    t = np.arange(0, 1.0, 0.01)
    fast = 0.01 + 8.0 * t * (t < 0.25)  # fast for 0.25 s only
    fast[t >= 0.25] = fast[t < 0.25][-1]
    states = run(EyeSwitch(min_dt=0.0), t, fast)
    by_time = {round(s.t, 2): s.suppressed for s in states}
    # switching began at 0.01: steps end at 0.21, 0.41; omega fell at 0.25 -> stop at 0.41
    assert by_time[0.2] == LEFT and by_time[0.3] == RIGHT and by_time[0.4] == RIGHT
    assert by_time[0.41] == NO_EYE
    noisy = 0.01 + 6.4 * t + np.where(np.arange(len(t)) % 2, 0.004, -0.004)  # jitter at threshold
    plain = run(EyeSwitch(min_dt=0.0, whole_steps=False), t, noisy)
    whole = run(EyeSwitch(min_dt=0.0), t, noisy)
    flips = lambda ss: sum(a.switching != b.switching for a, b in zip(ss, ss[1:]))  # noqa: E731
    assert flips(plain) > 10 and flips(whole) <= 2


def test_bad_dt_and_inputs_leave_state_unchanged():
    sw = EyeSwitch(min_dt=0.0)
    sw.update(0.0, EYE, gaze_at(0.1), TARGET)
    s1 = sw.update(0.01, EYE, gaze_at(0.2), TARGET)  # 10 rad/s: switching
    assert s1.switching
    for t, eye, gaze, target in (
        (0.01, EYE, gaze_at(0.5), TARGET),  # dt = 0
        (0.005, EYE, gaze_at(0.5), TARGET),  # dt < 0
        (math.nan, EYE, gaze_at(0.5), TARGET),
        (0.02, EYE, [0, 0, 0], TARGET),  # zero-length D
        (0.02, TARGET, gaze_at(0.5), TARGET),  # zero-length O (eye at the object)
        (0.02, [np.nan] * 3, gaze_at(0.5), TARGET),
        (0.02, EYE, [np.inf, 0, 0], TARGET),
    ):
        assert sw.update(t, eye, gaze, target) is s1
    assert sw.rejected == 7


def test_tiny_dt_cannot_fake_a_fast_turn():
    sw = EyeSwitch()  # default min_dt = 5 ms
    sw.update(0.0, EYE, gaze_at(0.1), TARGET)
    s = sw.update(1e-9, EYE, gaze_at(0.1 + 1e-5), TARGET)  # 1e4 rad/s if differenced
    assert not s.switching and math.isfinite(s.omega)
    raw = EyeSwitch(min_dt=0.0)
    raw.update(0.0, EYE, gaze_at(0.1), TARGET)
    assert raw.update(1e-9, EYE, gaze_at(0.1 + 1e-5), TARGET).switching  # why min_dt exists


def test_hysteresis_keeps_switching_through_a_dip():
    t = np.arange(0, 0.4, 0.01)  # theta stays below pi: 0.01 + 0.4 * 7 < 3
    rate = np.where((t > 0.2) & (t < 0.25), 5.5, 7.0)  # dips just below 2 pi for 50 ms
    angles = 0.01 + np.concatenate([[0], np.cumsum(rate[1:] * 0.01)])
    plain = run(EyeSwitch(min_dt=0.0, whole_steps=False), t, angles)
    hyst = run(EyeSwitch(min_dt=0.0, hysteresis=0.2, whole_steps=False), t, angles)
    assert any(not s.switching for s in plain[22:25])
    assert all(s.switching for s in hyst[1:])


def test_invalid_parameters():
    with pytest.raises(ValueError):
        EyeSwitch(threshold=0)
    with pytest.raises(ValueError):
        EyeSwitch(hysteresis=1.0)


def test_angle3_is_line_of_sight_angle_for_one_pair():
    from cave.model.switching import AngleError, angle3

    rng = np.random.default_rng(9)
    for _ in range(2000):
        o = rng.normal(size=3) * 10.0 ** rng.uniform(-300, 300)
        d = rng.normal(size=3) * 10.0 ** rng.uniform(-300, 300)
        assert abs(angle3(o, d) - float(line_of_sight_angle(o, d))) < 1e-14
    for bad in (((0, 0, 0), (1, 0, 0)), ((1, 0, 0), (float("inf"), 0, 0))):
        with pytest.raises(AngleError):
            angle3(*bad)
