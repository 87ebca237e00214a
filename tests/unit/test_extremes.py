"""One table of stiff and extreme inputs: every function returns finite values or its own error."""

import math

import numpy as np
import pytest

from cave.color import darken, hls_to_rgb, rgb_to_hls
from cave.config import Light, Material
from cave.highlight import classify, table2_darkening
from cave.meshes import MeshError, make_mesh, sphere
from cave.poses import eye_positions, quat_normalize, slerp
from cave.projection import EyeBehindScreenError, EyeOnScreenError, FrustumError, off_axis
from cave.switching import EyeSwitch, line_of_sight_angle

PA, PB, PC = [-1.5, 0, -1.5], [1.5, 0, -1.5], [-1.5, 2.4, -1.5]
MESH = sphere(2)
MODEL = np.diag([0.3, 0.3, 0.3, 1.0])
LIGHT = [Light((0.0, 1.0, 2.0))]


def _switch_after(t1):
    sw = EyeSwitch(min_dt=0.0)
    sw.update(1.0, [0, 0, 0], [0, 0, -1], [0, 0.1, -1])
    return sw.update(t1, [0, 0, 0], [0, 0, -1], [0, 0.2, -1])


CASES = [
    ("eye on the screen plane", lambda: off_axis(PA, PB, PC, [0, 1, -1.5], 0.05, 10), EyeOnScreenError),
    ("eye 1e-9 m in front", lambda: off_axis(PA, PB, PC, [0, 1, -1.5 + 1e-9], 0.05, 10), EyeOnScreenError),
    ("eye 1e-9 m behind", lambda: off_axis(PA, PB, PC, [0, 1, -1.5 - 1e-9], 0.05, 10), EyeOnScreenError),
    ("eye behind the screen", lambda: off_axis(PA, PB, PC, [0, 1, -2.0], 0.05, 10), EyeBehindScreenError),
    ("eye 1e5 m away", lambda: off_axis(PA, PB, PC, [1e5, 1e5, 1e5], 0.05, 1e6), None),
    ("eye NaN", lambda: off_axis(PA, PB, PC, [math.nan, 1, 0], 0.05, 10), FrustumError),
    ("eye inf", lambda: off_axis(PA, PB, PC, [0, math.inf, 0], 0.05, 10), FrustumError),
    ("theta 1e-9", lambda: line_of_sight_angle([1, 1e-9, 0], [1, 0, 0]), None),
    ("theta pi - 1e-9", lambda: line_of_sight_angle([-1, 1e-9, 0], [1, 0, 0]), None),
    ("theta NaN", lambda: line_of_sight_angle([math.nan, 0, 0], [1, 0, 0]), ValueError),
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
    ("quat zero", lambda: quat_normalize([0, 0, 0, 0]), ValueError),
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
