import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cave.config import load_config
from cave.geometry.poses import quat_from_euler, quat_to_matrix
from cave.geometry.projection import (
    MAX_EYE_DISTANCE,
    EyeBehindScreenError,
    EyeOnScreenError,
    EyeTooFarError,
    FrustumError,
    FrustumTracker,
    eye_relative_mvp,
    frustum_matrix,
    frustum_planes,
    off_axis,
    sphere_visible,
)

PA, PB, PC = np.array([-1.5, 0, -1.5]), np.array([1.5, 0, -1.5]), np.array([-1.5, 2.4, -1.5])


def ndc(p, v, x):
    c = p @ v @ np.append(x, 1.0)
    return c[:3] / c[3]


def random_screen(rng_vals):
    ax, ay, az, w, h, ox, oy, oz = rng_vals
    r = quat_to_matrix(quat_from_euler((ax, ay, az), "zyx"))
    pa = np.array([ox, oy, oz])
    return pa, pa + r[:, 0] * w, pa + r[:, 1] * h, r


screens = st.tuples(
    st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1),
    st.floats(0.3, 5.0), st.floats(0.3, 5.0),
    st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10),
)  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(screens, st.floats(0, 1), st.floats(0, 1), st.floats(0.01, 5.0))
def test_corners_map_to_ndc_corners(screen, u, v, dist):
    pa, pb, pc, r = random_screen(screen)
    w, h = np.linalg.norm(pb - pa), np.linalg.norm(pc - pa)
    # any eye in front of the screen: over the rectangle or beside it
    eye = pa + r[:, 0] * (u * 3 - 1) * w + r[:, 1] * (v * 3 - 1) * h + r[:, 2] * dist
    p, view = off_axis(pa, pb, pc, eye, 0.001, 100.0)
    pd = pb + pc - pa
    for corner, want in ((pa, (-1, -1)), (pb, (1, -1)), (pc, (-1, 1)), (pd, (1, 1))):
        assert ndc(p, view, corner)[:2] == pytest.approx(want, abs=1e-7)


def test_centred_eye_gives_symmetric_frustum():
    eye = np.array([0.0, 1.2, 0.3])
    p, _ = off_axis(PA, PB, PC, eye, 0.1, 10.0)
    assert p[0, 2] == pytest.approx(0.0, abs=1e-15) and p[1, 2] == pytest.approx(0.0, abs=1e-15)
    off, _ = off_axis(PA, PB, PC, eye + [0.5, 0, 0], 0.1, 10.0)
    assert off[0, 2] < -0.1  # the eye moved right: the frustum skews


def test_near_far_depths():
    eye = np.array([0.2, 1.0, 0.5])
    p, v = off_axis(PA, PB, PC, eye, 0.1, 10.0)
    assert ndc(p, v, eye + [0, 0, -0.1])[2] == pytest.approx(-1.0)
    assert ndc(p, v, eye + [0, 0, -10.0])[2] == pytest.approx(1.0)


def test_shared_edge_lands_on_the_same_edge_of_both_walls(default_config_path):
    c = load_config(default_config_path)
    left, front = c.wall("left").basis, c.wall("front").basis
    rng = np.random.default_rng(1)
    for _ in range(50):
        eye = rng.uniform([-1.2, 1.0, -1.2], [1.2, 2.0, 1.2])
        pl, vl = off_axis(left.pa, left.pb, left.pc, eye, 0.05, 50)
        pf, vf = off_axis(front.pa, front.pb, front.pc, eye, 0.05, 50)
        for y in np.linspace(0, 2.4, 7):
            x = np.array([-1.5, y, -1.5])
            a, b = ndc(pl, vl, x), ndc(pf, vf, x)
            assert a[0] == pytest.approx(1.0, abs=1e-9) and b[0] == pytest.approx(-1.0, abs=1e-9)
            assert a[1] == pytest.approx(b[1], abs=1e-9)  # same height on both walls


def test_eye_on_behind_and_within_a_millimetre():
    for z, err in (
        (-1.5, EyeOnScreenError),
        (-1.5 + 1e-9, EyeOnScreenError),
        (-1.5 + 9e-4, EyeOnScreenError),
        (-1.6, EyeBehindScreenError),
    ):
        with pytest.raises(err):
            off_axis(PA, PB, PC, [0, 1, z], 0.05, 10)
    p, v = off_axis(PA, PB, PC, [0, 1, -1.5 + 1.1e-3], 0.0005, 10)
    assert np.isfinite(p).all() and np.isfinite(v).all()


def test_non_finite_inputs_raise_frustum_error():
    for eye in ([np.nan, 1, 0], [np.inf, 1, 0]):
        with pytest.raises(FrustumError):
            off_axis(PA, PB, PC, eye, 0.05, 10)
    with pytest.raises(FrustumError):
        off_axis(PA, PB, PC, [0, 1, 0], 1.0, 0.5)


def test_tracker_keeps_last_good_frustum():
    t = FrustumTracker(PA, PB, PC, 0.05, 10)
    good = t.update([0.1, 1.4, 0.2])
    assert good.fresh
    kept = t.update([0.0, 1.0, -1.5])
    assert not kept.fresh and "screen plane" in kept.reason
    assert np.array_equal(kept.projection, good.projection) and t.rejected == 1
    nan = t.update([np.nan, 0, 0])
    assert not nan.fresh and np.isfinite(nan.projection).all()


def test_orthogonalises_slightly_skewed_corners():
    pc = PC + [0.0008, 0, 0]
    p, v = off_axis(PA, PB, pc, [0, 1.2, 0.5], 0.05, 10)
    assert ndc(p, v, PA)[:2] == pytest.approx((-1, -1), abs=1e-9)


def test_large_coordinates_keep_subpixel_precision_in_float32():
    offset = np.array([1e5, 0.0, 1e5])
    pa, pb, pc = PA + offset, PB + offset, PC + offset
    eye = np.array([0.3, 1.5, 0.2]) + offset
    p, v = off_axis(pa, pb, pc, eye, 0.05, 100)
    model = np.eye(4)
    model[:3, 3] = offset + [0, 1.2, -0.5]  # an object near the screen, far from the origin
    local = np.array([0.11, 0.07, -0.05, 1.0])
    exact = p @ v @ model @ local
    exact = exact[:2] / exact[3]
    mvp = eye_relative_mvp(p, v, model)
    got = mvp @ local.astype(np.float32)
    got = got[:2] / got[3]
    pixel = 2.0 / 1400  # one pixel in NDC at 1400 px
    assert np.abs(got - exact).max() < 0.05 * pixel
    # the naive float32 path (world coordinates in float32) is off by many pixels
    naive = (p @ v).astype(np.float32) @ (model @ local).astype(np.float32)
    assert np.abs(naive[:2] / naive[3] - exact).max() > 0.05 * pixel


def test_frustum_culling_of_bounding_spheres():
    p, v = off_axis(PA, PB, PC, [0, 1.2, 0.5], 0.05, 100)
    planes = frustum_planes(p, v)
    assert sphere_visible(planes, [0, 1.2, -0.5], 0.3)
    assert not sphere_visible(planes, [0, 1.2, 3.0], 0.3)  # behind the viewer
    assert not sphere_visible(planes, [6.0, 1.2, -3.0], 0.3)  # beyond the right edge
    assert sphere_visible(planes, [6.0, 1.2, -3.0], 4.0)


@pytest.mark.parametrize("far_off", [1e3, 1e5, 1e6, 1e7])
def test_far_eyes_get_exact_frusta_up_to_the_limit(far_off):
    # far to the side and far in front: the extents come from width and height, so nothing cancels
    for eye in ([far_off, 1.2, 0.5], [-far_off, 1.2, far_off], [0.3, 1.2, far_off]):
        p, v = off_axis(PA, PB, PC, eye, 0.05, 10 * far_off)
        pd = PB + PC - PA
        for corner, want in ((PA, (-1, -1)), (PB, (1, -1)), (PC, (-1, 1)), (pd, (1, 1))):
            assert ndc(p, v, corner)[:2] == pytest.approx(want, abs=1e-6)


def test_eyes_beyond_the_limit_are_refused_and_the_tracker_keeps_the_last_eye():
    with pytest.raises(EyeTooFarError, match="from the CAVE origin"):
        off_axis(PA, PB, PC, [MAX_EYE_DISTANCE * 1.01, 1.2, 0.5], 0.05, 10)
    with pytest.raises(EyeTooFarError):
        off_axis(PA, PB, PC, [1e17, 1.6, 0.2], 0.05, 10)  # the head sample of issue 10
    t = FrustumTracker(PA, PB, PC, 0.05, 10)
    good = t.update([0.1, 1.4, 0.2])
    kept = t.update([1e17, 1.6, 0.2])
    assert not kept.fresh and isinstance(kept.error, EyeTooFarError)
    assert np.array_equal(kept.eye, [0.1, 1.4, 0.2]) and np.array_equal(kept.projection, good.projection)
    assert good.error is None and np.array_equal(good.eye, [0.1, 1.4, 0.2])


def test_frustum_matrix_refuses_what_it_cannot_build():
    for args in ((1, 1, 0, 1, 0.1, 10), (0, 1, 1, 0, 0.1, 10), (0, 1, 0, 1, 0.0, 10), (0, np.inf, 0, 1, 0.1, 10)):
        with pytest.raises(FrustumError):
            frustum_matrix(*args)
    assert np.isfinite(frustum_matrix(-1, 1, -1, 1, 0.1, 10)).all()


def test_sphere_visibility_is_defined_for_extreme_centres_and_radii():
    planes = frustum_planes(*off_axis(PA, PB, PC, [0, 1.2, 0.5], 0.05, 100))
    big = np.finfo(float).max
    assert not sphere_visible(planes, [big, big, -big], 1.0)
    assert sphere_visible(planes, [0, 1.2, -0.5], big)
    assert not sphere_visible(planes, [np.nan, 0, 0], 1.0) and not sphere_visible(planes, [0, 1, -1], np.inf)
