"""Depth range (issue 21, point 9): reversed-Z with no far plane, the near plane fitted to what
each eye sees, culling with no far plane, one log line when something must be clipped.

Pure maths: the depth a float32 GL pipeline computes is simulated in numpy (the mvp cast to
float32 as the renderer casts it, the vertex transform and the divide in float32).
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from cave.geometry.projection import (
    FIXED_POINT_RATIO,
    MIN_NEAR_M,
    FrustumError,
    fit_depth_range,
    frustum_planes,
    is_reversed,
    off_axis,
    reversed_infinite,
    sphere_visible,
    with_depth_range,
)
from tests.integration import glscene as gs
from wall_node.compute import WallComputer, load_scene

PA, PB, PC = [-1.5, 0.0, -1.5], [1.5, 0.0, -1.5], [-1.5, 2.4, -1.5]
EYE = np.array([0.1, 1.2, 0.4])


def frustum(eye=EYE, near=0.05, far=100.0):
    return off_axis(PA, PB, PC, eye, near, far)


def f32_depth(projection, view, model, point):
    """Window depth (0..1, GL_ZERO_TO_ONE) of ``point`` (object frame) as a float32 GL pipeline makes it."""
    mvp = (np.asarray(projection) @ (np.asarray(view) @ np.asarray(model))).astype(np.float32)
    clip = mvp @ np.append(np.asarray(point, np.float32), np.float32(1.0))
    return clip[2] / clip[3]


@pytest.mark.parametrize("distance", [2e-3, 1.0, 1e3, 1e6, 1e9])
def test_reversed_depth_is_near_over_distance(distance):
    p, v = frustum()
    rp = reversed_infinite(p, 1e-3)
    point = EYE + np.array([0.0, 0.0, -distance])  # straight ahead (the front wall's normal is +z)
    clip = rp @ v @ np.append(point, 1.0)
    assert clip[2] / clip[3] == pytest.approx(1e-3 / distance, rel=1e-12)
    assert 0.0 < clip[2] / clip[3] <= 1.0


def test_reversed_keeps_the_xy_and_w_rows_bit_for_bit():
    p, _ = frustum()
    rp = reversed_infinite(p, 1e-3)
    assert np.array_equal(rp[[0, 1, 3]], p[[0, 1, 3]])
    assert is_reversed(rp) and not is_reversed(p)
    assert np.array_equal(p, frustum()[0])  # the input is not changed


def test_with_depth_range_is_the_frustum_of_that_range():
    p, _ = frustum()
    assert np.array_equal(with_depth_range(p, 0.05, 100.0), p)
    assert np.allclose(with_depth_range(p, 2.0, 9.0), frustum(near=2.0, far=9.0)[0], rtol=1e-12, atol=0)


def test_bad_near_is_refused():
    p, _ = frustum()
    for near in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(FrustumError):
            reversed_infinite(p, near)
    with pytest.raises(FrustumError):
        with_depth_range(p, 5.0, 1.0)


@pytest.mark.parametrize("distance", [1.0, 100.0, 1e3, 1e6])
def test_float32_depth_orders_surfaces_1e5_apart_at_every_distance(distance):
    """Two points on one eye ray, 1e-5 of the distance apart: the nearer has the greater depth."""
    p, v = frustum()
    rp = reversed_infinite(p, MIN_NEAR_M)
    model = np.eye(4)
    model[:3, :3] *= distance  # an object of size ~ distance, so it covers the same pixels at every distance
    model[:3, 3] = EYE + np.array([0.0, 0.0, -distance])
    near_point, far_point = [0.01, 0.02, 0.0], [0.01 * 1.00001, 0.02 * 1.00001, -1e-5]  # same ray, 1e-5 farther
    d_near, d_far = f32_depth(rp, v, model, near_point), f32_depth(rp, v, model, far_point)
    assert d_near > d_far > 0.0


def test_culling_planes_of_the_reversed_frustum_have_no_far_plane():
    p, v = frustum()
    planes = frustum_planes(reversed_infinite(p, MIN_NEAR_M), v)
    ahead = EYE + np.array([0.0, 0.0, -1.0])
    assert sphere_visible(planes, EYE + np.array([0.0, 0.0, -1e12]), 1.0)
    assert sphere_visible(planes, ahead, 0.01)
    assert not sphere_visible(planes, EYE + np.array([0.0, 0.0, -0.4 * MIN_NEAR_M]), 0.1 * MIN_NEAR_M)
    assert not sphere_visible(planes, EYE + np.array([0.0, 0.0, 1.0]), 0.5)  # behind the eye
    assert not sphere_visible(planes, EYE + np.array([50.0, 0.0, -1.0]), 1.0)  # beside the wall's window


def test_fit_follows_the_nearest_sphere_down_to_the_minimum():
    _, v = frustum()
    close = (EYE + [0.0, 0.0, -0.03], 0.01)  # 2 cm from the eye: the configured 5 cm near would slice it
    r = fit_depth_range(v, EYE, [close], 0.05, 100.0)
    assert r.near == pytest.approx(0.02) and r.far == 100.0 and r.clipped == ()
    inside = (EYE + [0.0, 0.0, -0.001], 0.0008)  # reaches 0.2 mm from the eye
    r = fit_depth_range(v, EYE, [close, None, inside], 0.05, 100.0)
    assert r.near == MIN_NEAR_M and r.clipped == (2,)


def test_fit_keeps_the_configured_range_when_everything_is_within_it():
    _, v = frustum()
    r = fit_depth_range(v, EYE, [(EYE + [0.0, 0.0, -1.5], 0.3), None], 0.05, 100.0)
    assert (r.near, r.far, r.clipped) == (0.05, 100.0, ())
    assert fit_depth_range(v, EYE, [], 0.05, 100.0) == fit_depth_range(v, EYE, [None], 0.05, 100.0)


def test_fit_reaches_the_farthest_sphere_and_skips_what_is_behind():
    _, v = frustum()
    far_one = (EYE + [0.0, 0.0, -1e6], 2e5)
    behind = (EYE + [0.0, 0.0, 5.0], 1.0)
    r = fit_depth_range(v, EYE, [far_one, behind], 0.05, 100.0)
    assert r.far >= 1.2e6 and r.near == 0.05 and r.clipped == ()


def test_fit_is_defined_for_far_away_eyes():
    eye = np.array([0.0, 1.2, 9e6])
    _, v = frustum(eye)
    r = fit_depth_range(v, eye, [([0.0, 1.2, -2.0], 0.5), ([1e300, 0.0, 0.0], 1e300)], 0.05, 100.0)
    assert np.isfinite([r.near, r.far]).all() and r.far >= 9e6


# ---------------------------------------------------------------- the wall's computer


def wall(objects):
    cfg = gs.config(objects=[{"name": n, "mesh": "builtin:sphere"} for n in objects])
    return cfg, WallComputer(cfg, cfg.wall("front"), load_scene(cfg))


def step(cfg, computer, models, number=0, eye=EYE):
    fr = gs.frame(cfg, eye, eye, models)
    return computer.compute(number, fr)


def test_an_object_beyond_the_configured_far_plane_is_visible_and_in_range():
    cfg, computer = wall(["far"])
    radius = computer.scene[0].radius
    wf = step(cfg, computer, [gs.translate(*(EYE + [0.0, 0.0, -150.0]), scale=10.0)])
    for ev in wf.eyes:
        assert ev.visible == [True]
        assert ev.far >= 150.0 + 10.0 * radius and ev.near == cfg.render.near


def test_an_object_three_centimetres_from_the_eye_gets_a_nearer_near_plane():
    cfg, computer = wall(["close"])
    radius = computer.scene[0].radius
    scale = 0.01 / radius  # radius 1 cm, centre 3 cm ahead: its front is 2 cm from the eye
    wf = step(cfg, computer, [gs.translate(*(EYE + [0.0, 0.0, -0.03]), scale=scale)])
    for ev in wf.eyes:
        assert ev.visible == [True] and ev.near == pytest.approx(0.02, rel=1e-6)


def test_clipping_at_the_minimum_near_plane_is_logged_once_per_episode(caplog):
    cfg, computer = wall(["touching", "away"])
    radius = computer.scene[0].radius
    touching = gs.translate(*(EYE + [0.0, 0.0, -0.0005]), scale=0.001 / radius)  # reaches behind the eye
    away = gs.translate(0.0, 1.2, -2.0, scale=0.3)
    with caplog.at_level(logging.INFO, logger="wall_node.compute"):
        for n in range(5):
            wf = step(cfg, computer, [touching, away], n)
        assert all(ev.near == MIN_NEAR_M for ev in wf.eyes)
        for n in range(5, 8):
            step(cfg, computer, [away, away], n)
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    infos = [r for r in caplog.records if r.levelno == logging.INFO]
    assert len(warnings) == 1 and "'touching'" in warnings[0].getMessage() and "frame 0" in warnings[0].getMessage()
    assert len(infos) == 1 and "after 5 frames" in infos[0].getMessage()
    assert computer.clipped == [5, 0]


def test_the_fixed_point_near_plane_keeps_the_range_within_the_ratio_the_objects_allow():
    _, v = frustum()
    default = fit_depth_range(v, EYE, [(EYE + [0.0, 0.0, -1.5], 0.3)], 0.05, 100.0)
    assert default.fixed_near == 0.05  # the bundled scene: the configured range as it was
    far_one = fit_depth_range(v, EYE, [(EYE + [0.0, 0.0, -1e3], 0.5)], 0.05, 100.0)
    assert far_one.fixed_near == pytest.approx(1000.5 / FIXED_POINT_RATIO)
    assert far_one.near == 0.05  # reversed-Z keeps the configured near: its precision does not need more
    both = fit_depth_range(v, EYE, [(EYE + [0.0, 0.0, -1e3], 0.5), (EYE + [0.0, 0.0, -0.2], 0.05)], 0.05, 100.0)
    assert both.fixed_near == pytest.approx(0.15)  # never beyond the nearest visible front


def test_part_spheres_bound_each_connected_part():
    from cave.geometry.meshes import load_mesh, part_spheres

    beads = load_mesh("builtin:beads")
    centres, radii = part_spheres(beads.vertices, beads.faces)
    assert len(centres) == 10 and np.allclose(radii, 0.15, rtol=1e-6)  # ten beads of 0.15 m
    assert np.allclose(np.linalg.norm(centres[:, [0, 2]], axis=1), 1.0) and np.allclose(centres[:, 1], 0.0)
    label = np.argmin(np.linalg.norm(beads.vertices[:, None] - centres[None], axis=2), axis=1)
    assert (np.linalg.norm(beads.vertices - centres[label], axis=1) <= radii[label] + 1e-12).all()


def test_beads_around_the_viewer_are_not_clipped_and_a_bead_at_the_eye_is(caplog):
    """The bundled scene: the beads' one sphere holds the eye, but no bead comes near it."""
    cfg = gs.config(objects=[{"name": "beads", "mesh": "builtin:beads"}])
    computer = WallComputer(cfg, cfg.wall("front"), load_scene(cfg))
    eye = np.array([0.0, 1.65, 0.3])
    around = gs.translate(0.0, 1.3, -0.2)  # the bundled position: the circle's centre 0.5 m ahead
    with caplog.at_level(logging.WARNING, logger="wall_node.compute"):
        wf = step(cfg, computer, [around], 0, eye)
    assert caplog.records == [] and computer.clipped == [0]
    for ev in wf.eyes:  # the nearest bead in view: the one at x = 1, z = -0.2, 0.5 m ahead, 0.15 m radius
        assert ev.visible == [True] and ev.near == pytest.approx(cfg.render.near)
    bead = np.array([np.sin(np.pi / 10), 0.0, -np.cos(np.pi / 10)])  # the first bead, object frame
    at_eye = gs.translate(*(eye - bead))  # the circle moved so that the first bead holds the eye
    with caplog.at_level(logging.WARNING, logger="wall_node.compute"):
        wf = step(cfg, computer, [at_eye], 1, eye)
    assert all(ev.near == MIN_NEAR_M for ev in wf.eyes) and computer.clipped == [1]
    (line,) = [r.getMessage() for r in caplog.records]
    assert "'beads'" in line and "frame 1" in line
