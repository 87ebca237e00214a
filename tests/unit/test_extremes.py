"""One table of stiff and extreme inputs: every function returns finite values or its own error."""

import math
import sys

import numpy as np
import pytest

from cave.config import Light, Material, default_config_path, load_config
from cave.frame.scene import SceneState
from cave.geometry.meshes import MeshError, make_mesh, sphere
from cave.geometry.outside import constraints, locate
from cave.geometry.poses import (
    PoseError,
    eye_positions,
    quat_from_axis_angle,
    quat_normalize,
    quat_to_matrix,
    slerp,
)
from cave.geometry.projection import (
    EyeBehindScreenError,
    EyeOnScreenError,
    EyeTooFarError,
    FrustumError,
    frustum_matrix,
    frustum_planes,
    off_axis,
    sphere_visible,
)
from cave.geometry.screens import ScreenGeometryError, screen_basis
from cave.model.color import darken, hls_to_rgb, rgb_to_hls
from cave.model.highlight import classify, table2_darkening
from cave.model.switching import MAX_OMEGA, EyeSwitch, line_of_sight_angle

PA, PB, PC = [-1.5, 0, -1.5], [1.5, 0, -1.5], [-1.5, 2.4, -1.5]
BIG = sys.float_info.max
MESH = sphere(2)
MODEL = np.diag([0.3, 0.3, 0.3, 1.0])
LIGHT = [Light((0.0, 1.0, 2.0))]


def _switch_after(t1):
    sw = EyeSwitch(min_dt=0.0)
    sw.update(1.0, [0, 0, 0], [0, 0, -1], [0, 0.1, -1])
    return sw.update(t1, [0, 0, 0], [0, 0, -1], [0, 0.2, -1])


def _switch_times(t0, t1, **kw):
    sw = EyeSwitch(**kw)
    sw.update(t0, [0, 0, 0], [0, 0, -1], [0, 0.1, -1])
    return sw.update(t1, [0, 0, 0], [0, 0, -1], [0.5, 0.2, -1]).omega


def _switch_then(t0, t1, t2, threshold=2 * math.pi):
    """Switching on at t1 (a fast turn after t0), then a sample at t2 (a time jump)."""
    sw = EyeSwitch(threshold, min_dt=0.0)
    sw.update(t0, [0, 0, 0], [0, 0, -1], [0, 0.1, -1])
    assert sw.update(t1, [0, 0, 0], [0, 0, -1], [1, 0.1, -1]).switching
    return (sw.update(t2, [0, 0, 0], [0, 0, -1], [0, 0.1, -1]).omega, sw.state.switching)


def _overflowing_difference():
    sw = EyeSwitch()
    sw.update(0.0, [-BIG, -BIG, -BIG], [0, 0, -1], [BIG, BIG, BIG])
    assert sw.rejected == 1  # rejected and counted: the state stays as it was
    return sw.update(0.1, [0, 0, 0], [0, 0, -1], [0, 0, -1]).theta


def _visible_at(centre, radius):
    planes = frustum_planes(*off_axis(PA, PB, PC, [0, 1.2, 0.5], 0.05, 100))
    return sphere_visible(planes, centre, radius)


def _cave_distances(point):
    c = load_config(default_config_path())
    return np.array([d for _, d in locate(point, constraints([(w.name, w.basis) for w in c.walls])).distances])


def _grab_then_move(wand):
    c = load_config(default_config_path())
    s = SceneState(c.scene)
    centre = s.objects[0].position.copy()
    s.update_wand(centre, centre, [0, 0, 0, 1], 1)  # grab at the centre
    s.update_wand(wand, wand, [0, 0, 0, 1], 1)  # the wand jumps
    s.update_wand(np.array(wand) * -1, np.array(wand) * -1, [0, 0, 0, 1], 1)  # and back the other way
    return s.objects[0].position


CASES = [
    ("eye on the screen plane", lambda: off_axis(PA, PB, PC, [0, 1, -1.5], 0.05, 10), EyeOnScreenError),
    ("eye 1e-9 m in front", lambda: off_axis(PA, PB, PC, [0, 1, -1.5 + 1e-9], 0.05, 10), EyeOnScreenError),
    ("eye 1e-9 m behind", lambda: off_axis(PA, PB, PC, [0, 1, -1.5 - 1e-9], 0.05, 10), EyeOnScreenError),
    ("eye behind the screen", lambda: off_axis(PA, PB, PC, [0, 1, -2.0], 0.05, 10), EyeBehindScreenError),
    ("eye 1e5 m away", lambda: off_axis(PA, PB, PC, [1e5, 1e5, 1e5], 0.05, 1e6), None),
    ("eye 1e6 m in front", lambda: off_axis(PA, PB, PC, [0, 1, 1e6], 0.05, 1e7), None),
    ("eye 1e6 m to the side", lambda: off_axis(PA, PB, PC, [-1e6, 1, 1.0], 0.05, 1e7), None),
    ("eye 1e17 m to the side", lambda: off_axis(PA, PB, PC, [1e17, 1, 0], 0.05, 100), EyeTooFarError),
    ("eye 1e17 m in front", lambda: off_axis(PA, PB, PC, [0, 1, 1e17], 0.05, 100), EyeTooFarError),
    ("eye at float max", lambda: off_axis(PA, PB, PC, [BIG, -BIG, BIG], 0.05, 100), EyeTooFarError),
    ("eye 5e-324 off the plane", lambda: off_axis(PA, PB, PC, [0, 1, -1.5 + 5e-324], 0.05, 10), EyeOnScreenError),
    ("frustum left == right", lambda: frustum_matrix(1.0, 1.0, 0, 1, 0.1, 10), FrustumError),
    ("frustum overflows", lambda: frustum_matrix(-1e-300, 1e-300, -1, 1, 1e300, 1e301), FrustumError),
    ("screen corner at 1e300", lambda: screen_basis([1e300, 0, 0], [1e300 + 3e284, 0, 0], [1e300, 3e284, 0]),
     ScreenGeometryError),
    ("sphere centre at float max", lambda: _visible_at([BIG, BIG, -BIG], 1.0), None),
    ("sphere radius float max", lambda: _visible_at([0, 1, -1], BIG), None),
    ("eye NaN", lambda: off_axis(PA, PB, PC, [math.nan, 1, 0], 0.05, 10), FrustumError),
    ("eye inf", lambda: off_axis(PA, PB, PC, [0, math.inf, 0], 0.05, 10), FrustumError),
    ("theta 1e-9", lambda: line_of_sight_angle([1, 1e-9, 0], [1, 0, 0]), None),
    ("theta pi - 1e-9", lambda: line_of_sight_angle([-1, 1e-9, 0], [1, 0, 0]), None),
    ("theta NaN", lambda: line_of_sight_angle([math.nan, 0, 0], [1, 0, 0]), ValueError),
    ("theta of float-max vectors", lambda: line_of_sight_angle([BIG, -BIG, BIG], [BIG, BIG, 5e-324]), None),
    ("object minus viewpoint overflows", _overflowing_difference, None),
    ("dt = 1e-16 without min_dt", lambda: _switch_times(1.0, 1.0 + 2.3e-16, min_dt=0.0), None),
    ("dt = 1e-300, low-passed", lambda: _switch_times(0.0, 5e-324, min_dt=0.0, omega_tau=1e-300), None),
    ("time -1e308 then 1e308", lambda: _switch_times(-BIG, BIG), None),
    ("switching, then a 1e308 s jump", lambda: _switch_then(0.0, 0.01, BIG), None),
    ("switching from -1e308, then +1e308", lambda: _switch_then(-BIG, -BIG / 2, BIG, threshold=1e-320), None),
    ("dt = 0", lambda: _switch_after(1.0).omega, None),
    ("dt < 0", lambda: _switch_after(0.5).omega, None),
    ("dt = 1e-9", lambda: _switch_after(1.0 + 1e-9).omega, None),
    ("n = 0", lambda: classify(MESH, MODEL, Material(shininess=0), LIGHT, [0, 0, 2]).highlighted, None),
    ("n = 1e6", lambda: classify(MESH, MODEL, Material(shininess=1e6), LIGHT, [0, 0, 2]).highlighted, None),
    ("n = inf", lambda: classify(MESH, MODEL, Material(shininess=math.inf), LIGHT, [0, 0, 2]), ValueError),
    (
        "light NaN",
        lambda: classify(MESH, MODEL, Material(), [Light((math.nan, 0, 0))], [0, 0, 2]),
        ValueError,
    ),
    ("model NaN", lambda: classify(MESH, MODEL * math.nan, Material(), LIGHT, [0, 0, 2]), ValueError),
    ("grey HLS", lambda: rgb_to_hls([[0.5, 0.5, 0.5], [1, 1, 1], [0, 0, 0]]), None),
    ("grey darken", lambda: darken([1, 1, 1 - 1e-16], 0.3), None),
    ("HLS of s = 0", lambda: hls_to_rgb([0.3, 0.4, 0.0]), None),
    ("darken NaN colour", lambda: darken([math.nan, 0.5, 0.5], 0.1), None),
    ("Table 2 NaN", lambda: table2_darkening([math.nan, 0, 0]), ValueError),
    ("quat zero", lambda: quat_normalize([0, 0, 0, 0]), PoseError),
    ("quat 5e-324", lambda: quat_normalize([5e-324, 0, 0, 5e-324]), None),
    ("quat 1e-300", lambda: quat_to_matrix([1e-300, 0, 0, 1e-300]), None),
    ("quat 1e300", lambda: quat_to_matrix([1e300, 1e300, -1e300, 1e300]), None),
    ("quat float max", lambda: tuple(eye_positions([0, 1, 0], [BIG] * 4, 0.064, [0, 0, 0]).values()), None),
    ("axis 1e-300", lambda: quat_from_axis_angle([1e-300, 0, 0], 1.0), None),
    ("axis float max", lambda: quat_from_axis_angle([BIG, BIG, 0], 1.0), None),
    ("head at float max",
     lambda: tuple(eye_positions([BIG, -BIG, BIG], [0, 0, 0, 1], 0.064, [0, -0.08, -0.05]).values()), None),
    ("outside distances at float max", lambda: _cave_distances([BIG, -BIG, BIG]), None),
    ("outside distances at 5e-324", lambda: _cave_distances([5e-324, 0, 0]), None),
    ("grabbed object, wand at float max", lambda: _grab_then_move([BIG, BIG, BIG]), None),
    ("quat NaN", lambda: eye_positions([0, 1, 0], [math.nan, 0, 0, 1], 0.064, [0, 0, 0]), ValueError),
    ("slerp antipodal", lambda: slerp([0, 0, 0, 1], [0, 0, 0, -1], 0.5), None),
    ("mesh NaN vertex", lambda: make_mesh([[0, 0, 0], [1, 0, 0], [math.nan, 1, 0]], [[0, 1, 2]]), MeshError),
    ("mesh bad index", lambda: make_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]]), MeshError),
]


@pytest.mark.parametrize(("name", "call", "error"), CASES, ids=[c[0] for c in CASES])
def test_extreme_case(name, call, error):
    if error is not None:
        with pytest.raises(error):
            call()
        return
    result = call()
    values = result if isinstance(result, tuple) else (result,)
    for v in values:
        arr = np.asarray(v)
        if arr.dtype != bool:
            assert np.isfinite(arr).all(), f"{name}: non-finite result {arr}"


@pytest.mark.parametrize("factor", [5e-324 * 2**60, 1e-300, 1e-9, 1e9, 1e300, BIG / 2])
def test_tiny_and_huge_quaternions_mean_the_rotation_of_their_direction(factor):
    q = np.array([0.1, -0.7, 0.2, 0.6])
    assert quat_to_matrix(q * factor) == pytest.approx(quat_to_matrix(q), abs=1e-12)
    axis = np.array([0.3, -0.2, 0.9])
    assert quat_from_axis_angle(axis * factor, 0.7) == pytest.approx(quat_from_axis_angle(axis, 0.7), abs=1e-12)


def test_omega_is_capped_so_every_frame_encodes():
    omega = _switch_times(1.0, 1.0 + 2.3e-16, min_dt=0.0)
    assert 2 * math.pi < omega <= MAX_OMEGA
