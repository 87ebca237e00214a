"""Navigation maths (cave.frame.navigation) and its place in the scene and the FRAME (cave.frame.scene, cave.frame.compose).

Expected values are computed independently here: from pose matrices built with numpy
(``cave.geometry.poses.pose_matrix``), from the definitions in the module docstring (distance = speed *
dt along the pointing direction, rotation about the vertical, the tip's world point fixed).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from cave.config import ConfigError, Navigation, load_config, parse_config
from cave.errors import CaveError
from cave.frame.compose import FrameComposer
from cave.frame.navigation import (
    MAX_DT,
    RIGID_TOLERANCE,
    NavigationError,
    Navigator,
    Similarity,
    dead_zone,
)
from cave.geometry.poses import (
    pose_matrix,
    quat_from_axis_angle,
    quat_from_euler,
    quat_multiply,
    quat_to_matrix,
)
from cave.geometry.samples import TrackerSample
from cave.wire.protocol import FRAME_EXTENDED, IDENTITY, Frame, Message, decode, encode

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "walls.yaml"
UNIT = (0.0, 0.0, 0.0, 1.0)
GRAB, SCALE, RESET = 1, 2, 3  # buttons (bits) used below


def nav(**kw) -> Navigator:
    tip = kw.pop("tip", (0.0, 0.0, 0.0))
    return Navigator(Navigation(**kw), tip)


def yaw_pitch(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Wand orientation: pitched up by ``pitch`` about x, then turned left by ``yaw`` about y."""
    return quat_from_euler((yaw_deg, pitch_deg, 0.0), "yxz", degrees=True)


def pointing(q) -> np.ndarray:
    return -quat_to_matrix(q)[:, 2]


def world_point_in_cave(n: Navigator, p) -> np.ndarray:
    return (n.matrix @ np.append(np.asarray(p, float), 1.0))[:3]


def assert_similarity(m: np.ndarray) -> None:
    """A rigid motion with a uniform scale, to rounding."""
    a = m[:3, :3]
    s = np.cbrt(np.linalg.det(a))
    assert np.allclose((a / s).T @ (a / s), np.eye(3), atol=1e-12) and np.array_equal(m[3], [0, 0, 0, 1])


# -- Similarity ------------------------------------------------------------------------------


def test_similarity_matrix_inverse_and_product_agree_with_numpy():
    a = Similarity(2.5, quat_from_axis_angle((1, 2, 3), 0.7), (0.3, -1.0, 2.0))
    b = Similarity(0.4, quat_from_axis_angle((0, 1, 0), -1.2), (5.0, 0.1, -0.2))
    assert np.allclose((a @ b).matrix(), a.matrix() @ b.matrix(), atol=1e-12)
    assert np.allclose(a.inverse().matrix(), np.linalg.inv(a.matrix()), atol=1e-12)
    p = np.array([0.2, -0.7, 1.9])
    assert np.allclose(a.apply(p), (a.matrix() @ np.append(p, 1))[:3]) and np.allclose(a.apply_inverse(a.apply(p)), p)
    back = Similarity.from_matrix(a.matrix())
    assert np.allclose(back.matrix(), a.matrix(), atol=1e-12) and back.scale == pytest.approx(2.5)
    assert Similarity().is_identity and not a.is_identity


# -- grab the world --------------------------------------------------------------------------


def test_grab_the_world_follows_the_wand_rigidly():
    n = nav(grab_world_button=GRAB, translate=(0.1, 0.0, -0.3), rotate_deg=(0, 20, 0), scale=1.5)
    n0 = n.matrix
    qa, pa = yaw_pitch(10, 5), np.array([0.2, 1.1, -0.4])
    qb, pb = quat_multiply(quat_from_axis_angle((0.3, 1, 0.2), 0.9), qa), np.array([-0.5, 1.4, 0.3])
    assert n.update_wand(0.0, pa, qa, 1 << GRAB) == ["navigation grab"]
    assert np.array_equal(n.matrix, n0)  # the press itself moves nothing
    n.update_wand(0.01, pb, qb, 1 << GRAB)
    expected = pose_matrix(pb, qb) @ np.linalg.inv(pose_matrix(pa, qa)) @ n0
    assert np.allclose(n.matrix, expected, atol=1e-12)
    assert_similarity(n.matrix)
    # a world point held in the wand's frame stays there: its wand-frame coordinates do not change
    p_world = np.array([0.7, -0.2, 0.4])
    in_wand = lambda q, p: np.linalg.inv(pose_matrix(p, q)) @ n.matrix @ np.append(p_world, 1)  # noqa: E731
    held = np.linalg.inv(pose_matrix(pa, qa)) @ n0 @ np.append(p_world, 1)
    assert np.allclose(in_wand(qb, pb), held, atol=1e-12)
    assert n.update_wand(0.02, pb, qb, 0) == ["navigation release"]
    after = n.matrix
    n.update_wand(0.03, pa, qa, 0)  # released: the wand moves alone
    assert np.array_equal(n.matrix, after) and n.scale == pytest.approx(1.5)


# -- fly -------------------------------------------------------------------------------------


def test_fly_moves_speed_times_dt_along_the_pointing_direction():
    n = nav(mode="fly", speed=2.0, dead_zone=0.1)
    q = yaw_pitch(30, 20)
    d = pointing(q)
    origin = world_point_in_cave(n, (0, 0, 0))
    n.update_wand(10.0, (0, 1, 0), q, 0, (0.0, 1.0))  # the first sample: no dt yet
    assert np.array_equal(world_point_in_cave(n, (0, 0, 0)), origin)
    n.update_wand(10.05, (0, 1, 0), q, 0, (0.0, 1.0))
    moved = world_point_in_cave(n, (0, 0, 0)) - origin
    assert np.allclose(moved, -2.0 * 0.05 * d, atol=1e-12)  # the world comes toward the user
    n.update_wand(10.10, (0, 1, 0), q, 0, (0.0, -0.55))  # backward at (0.55 - 0.1) / 0.9 = half
    assert np.allclose(world_point_in_cave(n, (0, 0, 0)) - origin, -2.0 * 0.05 * d * 0.5, atol=1e-12)
    before = n.matrix
    n.update_wand(10.15, (0, 1, 0), q, 0, (0.9, 0.09))  # inside the dead zone; axis 0 does nothing in fly
    assert np.array_equal(n.matrix, before)
    n.update_wand(10.20, (0, 1, 0), q, 0, ())  # a wand without a joystick
    assert np.array_equal(n.matrix, before)


def test_the_dead_zone_is_continuous_and_clipped():
    assert dead_zone(0.1, 0.1) == 0.0 and dead_zone(-0.05, 0.1) == 0.0
    assert dead_zone(1.0, 0.1) == 1.0 and dead_zone(-3.0, 0.1) == -1.0
    assert dead_zone(0.1 + 1e-9, 0.1) == pytest.approx(0.0, abs=1e-8) and dead_zone(0.55, 0.1) == pytest.approx(0.5)


# -- walk ------------------------------------------------------------------------------------


def test_walk_stays_on_the_floor_plane():
    n = nav(mode="walk", speed=1.5, dead_zone=0.0)
    q = yaw_pitch(-40, 45)  # pointing up and to the right
    d = pointing(q) * (1, 0, 1)
    d /= np.linalg.norm(d)
    n.update_wand(0.0, (0, 1, 0), q, 0, (0.0, 1.0))
    n.update_wand(0.08, (0, 1, 0), q, 0, (0.0, 1.0))
    moved = world_point_in_cave(n, (0.3, 1.0, -2.0)) - np.array([0.3, 1.0, -2.0])
    assert moved[1] == 0.0 and np.allclose(moved, -1.5 * 0.08 * d, atol=1e-12)
    up = Navigator(Navigation(mode="walk"))
    up.update_wand(0.0, (0, 1, 0), quat_from_axis_angle((1, 0, 0), math.pi / 2), 0, (0.0, 1.0))
    up.update_wand(0.05, (0, 1, 0), quat_from_axis_angle((1, 0, 0), math.pi / 2), 0, (0.0, 1.0))
    assert np.array_equal(up.matrix, np.eye(4))  # straight up: nowhere to walk


def test_walk_turns_about_the_vertical_through_the_head():
    n = nav(mode="walk", turn_rate=90.0, dead_zone=0.0)
    head = np.array([0.4, 1.7, 0.2])
    n.update_head(head)
    n.update_wand(0.0, (0.5, 1.0, -0.3), UNIT, 0, (1.0, 0.0))
    n.update_wand(0.1, (0.5, 1.0, -0.3), UNIT, 0, (1.0, 0.0))  # turn right for 0.1 s: 9 degrees
    m = n.matrix
    assert np.allclose(m[1], [0, 1, 0, 0], atol=1e-15) and np.allclose(m[:3, 1], [0, 1, 0], atol=1e-15)
    angle = math.atan2(m[0, 2], m[0, 0])  # the world's rotation about +y
    assert angle == pytest.approx(math.radians(9.0), abs=1e-12)
    assert np.allclose(world_point_in_cave(n, head), head, atol=1e-12)  # the head's vertical stays put
    ahead = world_point_in_cave(n, head + (0, 0, -1))  # what was straight ahead of the head ...
    assert ahead[0] < head[0]  # ... is now to the left: the user turned right


# -- scale -----------------------------------------------------------------------------------


def test_scale_about_the_tip_keeps_the_tip_world_point_fixed():
    tip = (0.0, 0.0, -0.2)
    n = nav(scale_button=SCALE, scale_rate=2.0, scale_min=0.1, scale_max=10.0, translate=(0.3, 0.0, 0.1), tip=tip)
    q, pos = yaw_pitch(15, -10), np.array([0.1, 1.2, -0.5])
    tip_cave = pos + quat_to_matrix(q) @ np.array(tip)
    tip_world = np.linalg.inv(n.matrix) @ np.append(tip_cave, 1)
    assert n.update_wand(0.0, pos, q, 1 << SCALE) == []
    n.update_wand(0.1, pos + (0.05, 0.3, 0.02), q, 1 << SCALE)  # raised 0.3 m (and moved sideways)
    assert n.scale == pytest.approx(math.exp(2.0 * 0.3), rel=1e-12)
    assert np.allclose(n.matrix @ tip_world, np.append(tip_cave, 1), atol=1e-12)
    n.update_wand(0.2, pos + (0, 10.0, 0), q, 1 << SCALE)
    assert n.scale == pytest.approx(10.0, rel=1e-14)  # bounded
    n.update_wand(0.3, pos - (0, 10.0, 0), q, 1 << SCALE)
    assert n.scale == pytest.approx(0.1, rel=1e-12)
    assert np.allclose(n.matrix @ tip_world, np.append(tip_cave, 1), atol=1e-12)
    assert n.update_wand(0.4, pos, q, 0) == ["navigation scale 0.1"]
    assert_similarity(n.matrix)


def test_grab_the_world_wins_over_scale_and_travel():
    n = nav(mode="fly", grab_world_button=GRAB, scale_button=SCALE, dead_zone=0.0)
    n.update_wand(0.0, (0, 1, 0), UNIT, (1 << GRAB) | (1 << SCALE), (0.0, 1.0))
    n.update_wand(0.05, (0, 1.5, 0), UNIT, (1 << GRAB) | (1 << SCALE), (0.0, 1.0))
    assert np.allclose(n.matrix, pose_matrix((0, 0.5, 0), UNIT), atol=1e-15)  # grab only: no scale, no flight


# -- reset -----------------------------------------------------------------------------------


def test_reset_puts_the_world_back_at_the_initial_transform_on_a_press():
    n = nav(mode="fly", reset_button=RESET, dead_zone=0.0, translate=(1.0, 0.0, -2.0), rotate_deg=(0, 90, 0), scale=2.0)
    initial = pose_matrix((1.0, 0.0, -2.0), quat_from_axis_angle((0, 1, 0), math.pi / 2), 2.0)
    assert np.allclose(n.matrix, initial, atol=1e-15)
    for k in range(5):
        n.update_wand(k * 0.05, (0, 1, 0), UNIT, 0, (0.0, 1.0))
    assert not np.allclose(n.matrix, initial)
    assert n.update_wand(0.3, (0, 1, 0), UNIT, 1 << RESET) == ["navigation reset"]
    assert np.allclose(n.matrix, initial, atol=1e-15)
    n.update_wand(0.35, (0, 1, 0), UNIT, 1 << RESET, (0.0, 1.0))  # held: no second reset, it flies again
    assert not np.allclose(n.matrix, initial)
    n.reset()
    assert np.allclose(n.matrix, initial, atol=1e-15) and np.allclose(n.inverse @ n.matrix, np.eye(4), atol=1e-12)


# -- time ------------------------------------------------------------------------------------


def flown(times: list[float]) -> float:
    """Distance the world origin moves flying at 1 m/s forward over samples at ``times``."""
    n = nav(mode="fly", speed=1.0, dead_zone=0.0)
    for t in times:
        n.update_wand(t, (0, 1, 0), UNIT, 0, (0.0, 1.0))
    return float(n.matrix[2, 3])  # pointing -z: the world moves +z


def test_repeated_older_and_far_apart_sample_times_never_jump():
    assert flown([5.0, 5.0, 5.0]) == 0.0  # dt = 0
    assert flown([5.0, 5.02, 4.99, 5.03]) == pytest.approx(0.03)  # out of order: 0, and the clock stays at 5.02
    assert flown([5.0, 5.02, 0.0, 0.03]) == pytest.approx(0.05)  # a clock that restarts (> 1 s back) starts afresh
    assert flown([5.0, 105.0]) == pytest.approx(MAX_DT)  # a 100 s gap travels MAX_DT
    assert flown([1e300, 1e300 + 1e290]) == pytest.approx(MAX_DT)
    assert flown([-1e300, 1e300]) == pytest.approx(MAX_DT)  # the difference overflows: still MAX_DT


# -- guards ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "t, pos, quat, axes",
    [
        (math.nan, (0, 1, 0), UNIT, (0.0, 1.0)),
        (math.inf, (0, 1, 0), UNIT, (0.0, 1.0)),
        (0.1, (0, math.nan, 0), UNIT, (0.0, 1.0)),
        (0.1, (0, 1, 0), (0, 0, 0, math.inf), (0.0, 1.0)),
        (0.1, (0, 1, 0), (0, 0, 0, 0), (0.0, 1.0)),
        (0.1, (0, 1, 0), UNIT, (0.0, math.nan)),
        (0.1, (0, 1), UNIT, (0.0, 1.0)),
    ],
)
def test_non_finite_or_malformed_samples_are_ignored_and_counted(t, pos, quat, axes):
    n = nav(mode="fly", grab_world_button=GRAB, dead_zone=0.0)
    n.update_wand(0.0, (0, 1, 0), UNIT, 0, (0.0, 1.0))
    before = n.matrix
    assert n.update_wand(t, pos, quat, 1 << GRAB, axes) == []
    assert n.rejected == 1 and np.array_equal(n.matrix, before)
    n.update_wand(0.05, (0, 1, 0), UNIT, 0, (0.0, 1.0))  # the next good sample flies from the last good time
    assert n.matrix[2, 3] == pytest.approx(0.05)


def test_a_step_out_of_bounds_is_held():
    n = nav(grab_world_button=GRAB)
    n.update_wand(0.0, (0, 1, 0), UNIT, 1 << GRAB)
    n.update_wand(0.1, (1e300, 1, 0), UNIT, 1 << GRAB)  # the world would go 1e300 m away
    assert n.held == 1 and np.array_equal(n.matrix, np.eye(4))
    n.update_wand(0.2, (0.5, 1, 0), UNIT, 1 << GRAB)
    assert np.allclose(n.matrix, pose_matrix((0.5, 0, 0), UNIT), atol=1e-15)


def test_many_small_steps_never_drift_from_rigid_with_uniform_scale():
    n = nav(mode="walk", turn_rate=37.0, speed=0.7, dead_zone=0.0, scale=1.3)
    q = yaw_pitch(23, 11)
    for k in range(20000):
        n.update_wand(k * 0.011, (0.1, 1.0, 0.2), q, 0, (0.61, 0.83))
    m = n.matrix
    r = m[:3, :3] / n.scale
    assert n.scale == 1.3 and np.abs(r.T @ r - np.eye(3)).max() < 1e-14
    assert np.allclose(m[1, :3], [0, 1.3, 0], atol=1e-12)  # still upright after 20000 turns


# -- set -------------------------------------------------------------------------------------


def shear() -> np.ndarray:
    m = np.eye(4)
    m[0, 1] = 0.1
    return m


@pytest.mark.parametrize(
    "matrix, says",
    [
        (np.full((4, 4), np.nan), "not every value is finite"),
        (np.eye(3), "expected 4x4"),
        ("identity", "expected a 4x4"),
        (np.diag([1.0, 2.0, 1.0, 1.0]), "not a rotation with a uniform scale"),
        (shear(), "not a rotation with a uniform scale"),
        (np.diag([-1.0, 1.0, 1.0, 1.0]), "mirrored or singular"),
        (np.diag([0.0, 0.0, 0.0, 1.0]), "mirrored or singular"),
        (np.diag([1.0, 1.0, 1.0, 2.0]), "last row"),
        (np.diag([1e-9, 1e-9, 1e-9, 1.0]), "scale"),
        (pose_matrix((2e9, 0, 0), UNIT), "translation"),
    ],
)
def test_set_refuses_what_is_not_a_rigid_motion_with_a_uniform_scale(matrix, says):
    n = nav()
    n.set(pose_matrix((1, 0, 0), UNIT))
    with pytest.raises(NavigationError, match=says) as info:
        n.set(matrix)
    assert isinstance(info.value, CaveError) and isinstance(info.value, ValueError)
    assert np.array_equal(n.matrix, pose_matrix((1, 0, 0), UNIT))  # unchanged


def test_set_takes_a_matrix_or_16_values_and_removes_rounding():
    m = pose_matrix((0.5, -0.2, 3.0), quat_from_axis_angle((1, 1, 0), 0.4), 0.25)
    noisy = m + np.vstack([np.full((3, 4), RIGID_TOLERANCE * 0.05), np.zeros((1, 4))])
    n = nav()
    n.set(noisy)
    assert np.allclose(n.matrix, m, atol=1e-6) and n.scale == pytest.approx(0.25, rel=1e-5)
    assert_similarity(n.matrix)
    n.set(tuple(m.ravel()))
    assert np.allclose(n.matrix, m, atol=1e-14) and n.as_tuple() == tuple(n.matrix.ravel())


def test_set_during_a_grab_goes_on_from_the_new_transform():
    n = nav(grab_world_button=GRAB)
    n.update_wand(0.0, (0, 1, 0), UNIT, 1 << GRAB)
    n.set(pose_matrix((0, 0, -5), UNIT))
    n.update_wand(0.1, (0.2, 1, 0), UNIT, 1 << GRAB)
    assert np.allclose(n.matrix, pose_matrix((0.2, 0, -5), UNIT), atol=1e-15)


# -- config ----------------------------------------------------------------------------------


def test_navigation_buttons_and_scale_bounds_are_checked_by_the_loader():
    data = yaml.safe_load(CONFIG.read_text())
    data["navigation"] = {"grab_world_button": 0, "scale_button": 40, "reset_button": 2, "scale_min": 5.0,
                          "scale_max": 1.0}  # fmt: skip
    data["navigation"]["scale_button"] = 2
    with pytest.raises(ConfigError) as info:
        parse_config(data, base=ROOT / "config", path="t.yaml")
    assert info.value.errors == [
        "t.yaml: navigation.grab_world_button: button 0 is the object grab (cave.frame.scene); expected 1..31 or -1 (off)",
        "t.yaml: navigation.reset_button: button 2 is already navigation.scale_button",
        "t.yaml: navigation.scale_max: must be at least scale_min (5), got 1",
    ]
    data["navigation"] = {"reset_button": 32}
    with pytest.raises(ConfigError, match=r"navigation.reset_button: expected a wand button 1..31 or -1 \(off\), got 32"):
        parse_config(data, base=ROOT / "config", path="t.yaml")


def test_the_bundled_cave_does_not_navigate():
    c = load_config(CONFIG)
    assert c.navigation == Navigation() and not Navigator(c.navigation).active


# -- the scene and the FRAME -----------------------------------------------------------------


def composer(**navigation) -> FrameComposer:
    c = load_config(CONFIG)
    return FrameComposer(replace(c, navigation=Navigation(**navigation)))


def wand(t, pos, quat=UNIT, buttons=0, axes=()) -> TrackerSample:
    return TrackerSample(t, "wand", tuple(float(v) for v in pos), tuple(float(v) for v in quat), buttons, axes)


def wire(frame: Frame) -> Frame:
    """The frame as a wall receives it."""
    body = decode(encode(Message(frame, frame=1))).body
    assert isinstance(body, Frame)
    return body


def test_without_navigation_the_frame_is_what_it_was():
    fc = composer()
    fc.update(TrackerSample(0.0, "head", (0.0, 1.6, 0.4)))
    frame = fc.compose(1)
    assert frame.navigation == IDENTITY and not frame.extended
    o = fc.scene.objects[0]
    assert frame.objects[0].model == tuple(o.model.ravel().tolist())


def test_the_frame_carries_n_and_the_objects_in_the_cave_frame():
    fc = composer(mode="fly", speed=2.0, dead_zone=0.0)
    q = yaw_pitch(30, 0)
    for k in range(11):  # 0.5 s of full speed in 50 ms steps
        fc.update(wand(k * 0.05, (0, 1, 0), q, 0, (0.0, 1.0)))
    frame = wire(fc.compose(7))
    n = np.array(frame.navigation).reshape(4, 4)
    assert np.allclose(n[:3, 3], -2.0 * 0.5 * pointing(q), atol=1e-12) and frame.extended
    world = fc.scene.objects[0].model
    assert np.allclose(frame.objects[0].matrix, n @ world, atol=1e-12)
    assert np.array_equal(world[:3, 3], load_config(CONFIG).scene.objects[0].position)  # the world pose is kept
    assert encode(Message(fc.compose(8), frame=8))[6] & FRAME_EXTENDED


def test_a_grabbed_object_stays_on_the_wand_while_the_world_moves():
    fc = composer(mode="fly", speed=1.0, dead_zone=0.0, grab_world_button=GRAB, scale_button=SCALE)
    tip = np.array(fc.config.tracking.wand_to_tip)
    o = fc.scene.objects[0]
    start = o.position.copy()
    q0 = yaw_pitch(0, 0)
    fc.update(wand(0.0, start - tip, q0, 0, (0.0, 1.0)))
    fc.update(wand(0.2, start - tip, q0, 0, (0.0, 1.0)))  # fly: the object comes 0.1 m closer (dt clamped)
    in_cave = lambda: fc.compose(0).objects[0].matrix  # noqa: E731
    assert np.allclose(in_cave()[:3, 3], start + (0, 0, MAX_DT), atol=1e-12)
    p = start + (0, 0, MAX_DT) - tip  # the tip on the object's CAVE centre
    fc.update(wand(0.25, p, q0, 1, (0.0, 1.0)))  # grab it (button 0) while flying on
    assert o.grabbed and "grab metal" in fc.interaction_events
    offset = np.linalg.inv(pose_matrix(p, q0)) @ in_cave()
    path = [(p + (0.1 * k, 0.02 * k, -0.05 * k), quat_from_axis_angle((0, 1, 0.2), 0.1 * k)) for k in range(1, 6)]
    for k, (pos, q) in enumerate(path):
        fc.update(wand(0.3 + 0.05 * k, pos, q, 1 | (1 << SCALE) * (k >= 3), (0.0, 1.0)))
        assert np.allclose(in_cave(), pose_matrix(pos, q) @ offset, atol=1e-12)  # follows the wand, in the CAVE
    assert fc.navigation.scale != 1.0  # the world was scaled under it too
    assert_similarity(fc.navigation.matrix)
    world_at_release = o.model.copy()
    fc.update(wand(0.6, path[-1][0], path[-1][1], 0, (0.0, 0.0)))
    assert not o.grabbed and np.array_equal(o.model, world_at_release)  # released: it stays put in the world
    assert np.allclose(in_cave(), fc.navigation.matrix @ world_at_release, atol=1e-15)


def test_flying_past_an_object_turns_its_omega_like_moving_it():
    def omega(axes) -> float:
        fc = composer(mode="fly", speed=20.0, dead_zone=0.0)
        side = quat_from_axis_angle((0, 1, 0), -math.pi / 2)  # pointing +x
        for k in range(4):
            t = k * 0.01
            fc.update(TrackerSample(t, "head", (0.0, 1.3, 0.5)))
            fc.update(wand(t + 0.005, (0, 1, 0), side, 0, axes))
        return fc.compose(0).objects[0].omega

    assert omega((0.0, 0.0)) == 0.0
    assert omega((0.0, 1.0)) > 2 * math.pi  # 20 m/s sideways, 0.7 m away: fast enough to switch the eyes
