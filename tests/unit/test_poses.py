import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cave.geometry.poses import (
    eye_positions,
    gaze_direction,
    quat_align,
    quat_angle,
    quat_from_axis_angle,
    quat_from_euler,
    quat_from_matrix,
    quat_multiply,
    quat_normalize,
    quat_to_matrix,
    slerp,
)


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


angles = st.floats(-np.pi, np.pi)


@settings(max_examples=100, deadline=None)
@given(angles, angles, angles)
def test_euler_orders_match_matrix_products(a, b, c):
    m = quat_to_matrix(quat_from_euler((a, b, c), "zyx"))
    assert np.allclose(m, rz(a) @ ry(b) @ rx(c), atol=1e-12)
    m = quat_to_matrix(quat_from_euler((a, b, c), "xyz"))
    assert np.allclose(m, rx(a) @ ry(b) @ rz(c), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_matrix_round_trip_up_to_sign(q):
    q = quat_normalize(q)
    back = quat_from_matrix(quat_to_matrix(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-12


def test_fastrak_style_degrees():
    q = quat_from_euler((90, 0, 0), "zyx", degrees=True)
    assert np.allclose(quat_to_matrix(q) @ [1, 0, 0], [0, 1, 0])


def test_multiply_composes_rotations():
    a = quat_from_axis_angle([0, 0, 1], 0.3)
    b = quat_from_axis_angle([1, 0, 0], 1.1)
    assert np.allclose(quat_to_matrix(quat_multiply(a, b)), quat_to_matrix(a) @ quat_to_matrix(b))


def test_slerp_takes_short_arc_and_hits_endpoints():
    a = quat_from_axis_angle([0, 1, 0], 0.1)
    b = -quat_from_axis_angle([0, 1, 0], 0.5)  # same rotation as +, opposite hemisphere
    mid = slerp(a, b, 0.5)
    assert quat_angle(mid, quat_from_axis_angle([0, 1, 0], 0.3)) < 1e-12
    assert quat_angle(slerp(a, b, 0.0), a) < 1e-12 and quat_angle(slerp(a, b, 1.0), b) < 1e-7
    assert np.dot(quat_align(b, a), a) > 0


def test_normalize_rejects_zero_and_nan():
    for q in ([0, 0, 0, 0], [np.nan, 0, 0, 1]):
        with pytest.raises(ValueError):
            quat_normalize(q)


def test_eyes_from_head_pose():
    q = quat_from_axis_angle([0, 1, 0], np.pi / 2)  # head turned left: looking toward -x
    eyes = eye_positions([0, 1.7, 0], q, 0.064, [0, -0.08, -0.05])
    assert np.allclose(eyes["centre"], [-0.05, 1.62, 0])
    assert np.allclose(eyes["right"] - eyes["left"], [0, 0, -0.064])
    assert np.allclose(gaze_direction(q), [-1, 0, 0])


def test_head_frame_is_eye_positions_and_gaze_in_plain_floats():
    from cave.geometry.poses import eye_positions, gaze_direction, head_frame

    rng = np.random.default_rng(5)
    for scale in (1.0, 1e-200, 1e200, 3.0):  # unit and non-unit quaternions of any size
        for _ in range(300):
            q, p = rng.normal(size=4) * scale, rng.normal(size=3)
            left, right, centre, gaze = head_frame(p, q, 0.064, (0.0, -0.08, -0.05))
            e = eye_positions(p, q, 0.064, (0.0, -0.08, -0.05))
            for mine, ref in ((left, e["left"]), (right, e["right"]), (centre, e["centre"]), (gaze, gaze_direction(q))):
                assert np.allclose(mine, ref, rtol=0, atol=1e-14)
    with pytest.raises(ValueError):
        head_frame((0, 0, 0), (0, 0, 0, 0), 0.064, (0, 0, 0))
