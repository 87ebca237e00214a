"""cave.geometry.fit: the tracker calibration, pivot and eye offset recover known values within the noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cave.geometry.fit import (
    FitError,
    compose,
    eyes_offset,
    fit_pivot,
    fit_similarity,
    matrix_from_rotate_deg,
    mean_quaternion,
    rotate_deg_from_matrix,
    still_stretches,
)
from cave.geometry.poses import quat_to_matrix
from cave.geometry.samples import TrackerSample
from tracking.calibration import Calibration as Applied

# marked points of a 3 m CAVE: floor corners, a wall corner, the centre at head height
CAVE_POINTS = np.array([[-1.5, 0.0, -1.5], [1.5, 0.0, -1.5], [1.5, 0.0, 1.0], [-1.5, 0.0, 1.0],
                        [-1.5, 2.4, -1.5], [0.0, 1.5, 0.0]])  # fmt: skip
TRUE_DEG = (4.0, -93.0, 2.5)
TRUE_T = np.array([0.3, 1.1, -0.4])


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a.T @ b) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _readings(scale: float = 1.0, noise: float = 0.0, seed: int = 1) -> np.ndarray:
    """Tracker-frame readings of CAVE_POINTS: the inverse of p_cave = R (s p) + t, plus noise."""
    r = matrix_from_rotate_deg(TRUE_DEG)
    p = (CAVE_POINTS - TRUE_T) @ r / scale
    return p + np.random.default_rng(seed).normal(0.0, noise / scale, p.shape)


def test_rotate_deg_round_trip_matches_the_calibration_applied_to_samples():
    for deg in [(10.0, 20.0, 30.0), (-170.0, 45.0, 179.0), (0.0, 90.0, 25.0), (0.0, -90.0, -60.0)]:
        r = matrix_from_rotate_deg(deg)
        back = rotate_deg_from_matrix(r)
        assert np.allclose(matrix_from_rotate_deg(back), r, atol=1e-9)
        # the same convention as tracking.calibration (rotate_deg via cave.geometry.poses)
        from cave.config import Calibration as Config
        from cave.config import Tracking

        applied = Applied.from_config(Tracking(tracker_to_cave=Config(rotate_deg=deg)))
        out = applied.to_cave(TrackerSample(0.0, "head", (0.1, 0.2, 0.3)))
        assert np.allclose(out.pos, r @ [0.1, 0.2, 0.3], atol=1e-9)


def test_exact_points_give_the_transform_exactly():
    fit = fit_similarity(_readings(), CAVE_POINTS)
    assert np.allclose(fit.rotation, matrix_from_rotate_deg(TRUE_DEG), atol=1e-9)
    assert np.allclose(fit.translate, TRUE_T, atol=1e-9)
    assert fit.rms < 1e-9 and fit.outliers == () and fit.scale == 1.0


@pytest.mark.parametrize("noise", [0.0005, 0.002, 0.005])
def test_noisy_points_recover_the_transform_within_the_noise(noise):
    errors_t, errors_r = [], []
    for seed in range(20):
        fit = fit_similarity(_readings(noise=noise, seed=seed), CAVE_POINTS)
        errors_t.append(float(np.linalg.norm(fit.translate - TRUE_T)))
        errors_r.append(_angle_deg(fit.rotation, matrix_from_rotate_deg(TRUE_DEG)))
        assert fit.rms < 4 * noise
    assert max(errors_t) < 4 * noise
    # lever arm ~1.5 m: an angle error of noise / 1.5 rad
    assert max(errors_r) < math.degrees(4 * noise / 1.5)
    assert np.mean(errors_t) > 0  # the noise did reach the fit


def test_scale_is_fitted_when_asked_and_kept_otherwise():
    inch = 0.0254
    readings = _readings(scale=inch, noise=0.001)
    fit = fit_similarity(readings, CAVE_POINTS, fit_scale=True)
    assert fit.scale == pytest.approx(inch, rel=2e-3)
    assert np.linalg.norm(fit.translate - TRUE_T) < 0.004
    kept = fit_similarity(readings, CAVE_POINTS, scale=inch)
    assert kept.scale == inch and kept.rms < 0.004
    wrong = fit_similarity(readings, CAVE_POINTS, scale=1.0, min_spread=0.0)
    assert wrong.rms > 0.5  # readings in inches taken as metres cannot fit


def test_a_misplaced_point_is_flagged_as_the_outlier():
    readings = _readings(noise=0.001)
    readings[3] += [0.0, 0.0, 0.06]  # the sensor held 6 cm off its mark
    fit = fit_similarity(readings, CAVE_POINTS)
    assert fit.outliers == (3,)
    assert int(np.argmax(fit.residuals)) == 3
    assert int(np.argmax(fit.left_out)) == 3 and fit.left_out[3] > 0.05  # the full 6 cm shows
    assert fit_similarity(readings, CAVE_POINTS, outlier_m=1.0).outliers == ()


def test_good_points_are_rarely_flagged():
    flagged = sum(bool(fit_similarity(_readings(noise=0.0008, seed=s), CAVE_POINTS).outliers) for s in range(200))
    assert flagged <= 4  # about 0.5 % of calibrations with FASTRAK noise


def test_coplanar_points_are_fine_and_never_a_reflection():
    floor = CAVE_POINTS[:4]
    fit = fit_similarity(_readings()[:4], floor)
    assert np.linalg.det(fit.rotation) == pytest.approx(1.0)
    assert np.allclose(fit.rotation, matrix_from_rotate_deg(TRUE_DEG), atol=1e-9)


@pytest.mark.parametrize(
    "src, dst, words",
    [
        (_readings()[:3], CAVE_POINTS[:3], "at least 4"),
        (_readings()[:5], CAVE_POINTS, "one reading per point"),
        (np.where(np.eye(6, 3, dtype=bool), np.nan, _readings()), CAVE_POINTS, "not finite"),
        (_readings()[:4], [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0.001, 0]], "one line"),
        (np.zeros((6, 3)), CAVE_POINTS, "one line (or one spot)"),
        (np.ones((6, 2)), CAVE_POINTS, "3-D points"),
    ],
)
def test_degenerate_point_sets_are_refused_with_one_line(src, dst, words):
    with pytest.raises(FitError, match=None) as info:
        fit_similarity(src, dst)
    assert words in str(info.value) and "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_readings_through_an_old_calibration_compose_to_the_tracker_calibration():
    r0, t0, s0 = matrix_from_rotate_deg((0.0, 30.0, 0.0)), np.array([1.0, 0.0, 0.5]), 1.0
    through_old = (s0 * _readings()) @ r0.T + t0  # what `cave track --record` wrote
    fit = fit_similarity(through_old, CAVE_POINTS)
    r, t, s = compose(fit, r0, t0, s0)
    assert np.allclose(r, matrix_from_rotate_deg(TRUE_DEG), atol=1e-9)
    assert np.allclose(t, TRUE_T, atol=1e-9) and s == 1.0


def _pivot_poses(tip, pivot, n=200, noise=0.0, seed=3, axes=2):
    rng = np.random.default_rng(seed)
    if axes == 2:  # tilts up to ~60 deg about any axis
        v = rng.normal(0, 1, (n, 4)) * [0.5, 0.5, 0.5, 0] + [0, 0, 0, 1]
        q = v / np.linalg.norm(v, axis=1)[:, None]
    else:  # rotations about z only
        ang = rng.uniform(-1, 1, n)
        q = np.stack([np.zeros(n), np.zeros(n), np.sin(ang / 2), np.cos(ang / 2)], 1)
    rot = quat_to_matrix(q)
    pos = pivot - rot @ tip + rng.normal(0, noise, (n, 3))
    return rot, pos


def test_pivot_calibration_recovers_the_tip_within_the_noise():
    tip, pivot = np.array([0.01, -0.02, -0.18]), np.array([0.2, 0.9, -0.3])
    fit = fit_pivot(*_pivot_poses(tip, pivot))
    assert np.allclose(fit.tip, tip, atol=1e-9) and np.allclose(fit.pivot, pivot, atol=1e-9)
    noisy = fit_pivot(*_pivot_poses(tip, pivot, noise=0.001))
    assert np.linalg.norm(noisy.tip - tip) < 0.001 and 0.0005 < noisy.rms < 0.003


def test_pivot_about_one_axis_or_too_few_poses_is_refused():
    tip, pivot = np.array([0.0, 0.0, -0.18]), np.zeros(3)
    with pytest.raises(FitError, match="two different axes"):
        fit_pivot(*_pivot_poses(tip, pivot, axes=1))
    rot, pos = _pivot_poses(tip, pivot)
    with pytest.raises(FitError, match="at least 4"):
        fit_pivot(rot[:3], pos[:3])
    with pytest.raises(FitError, match="two different axes"):
        fit_pivot(np.repeat(rot[:1], 10, 0), np.repeat(pos[:1], 10, 0))


def test_eyes_offset_puts_the_eyes_back_where_they_were_measured():
    from cave.geometry.poses import eye_positions

    q = np.array([0.1, 0.7, -0.2, 0.6])
    q /= np.linalg.norm(q)
    head, eye = np.array([0.1, 1.7, 0.2]), np.array([0.05, 1.62, 0.15])
    offset = eyes_offset(head, quat_to_matrix(q), eye)
    assert np.allclose(eye_positions(head, q, 0.064, offset)["centre"], eye)


def test_still_stretches_are_found_between_moves():
    t = np.arange(0, 6, 0.01)
    p = np.zeros((len(t), 3))
    p[t >= 2, 0] = np.clip((t[t >= 2] - 2) * 0.5, 0, 0.5)  # moves 0.5 m in 1 s, then holds
    p += np.random.default_rng(0).normal(0, 0.0005, p.shape)
    found = still_stretches(t, p, 0.005, 1.0)
    assert len(found) == 2
    assert t[found[0][0]] == 0 and abs(t[found[0][1] - 1] - 2.0) < 0.05
    assert abs(t[found[1][0]] - 3.0) < 0.05 and found[1][1] == len(t)
    assert still_stretches(t, p, 0.005, 10.0) == []


def test_mean_quaternion_ignores_the_sign():
    q = np.array([0.0, 0.0, math.sin(0.1), math.cos(0.1)])
    m = mean_quaternion([q, -q, q])
    assert np.allclose(m, q)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_mirrored_readings_are_refused_not_fitted_to_the_nearest_rotation(axis):
    readings = _readings(noise=0.001)
    readings[:, axis] *= -1.0  # a left-handed tracker frame, or one axis of the points flipped
    with pytest.raises(FitError) as info:
        fit_similarity(readings, CAVE_POINTS)
    assert "mirrored" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(FitError, match="mirrored"):
        fit_similarity(readings, CAVE_POINTS, fit_scale=True)
    flipped = CAVE_POINTS * np.where(np.arange(3) == axis, -1.0, 1.0)
    with pytest.raises(FitError, match="mirrored"):
        fit_similarity(_readings(noise=0.001), flipped)
    # flipping the readings back gives the calibration again
    readings[:, axis] *= -1.0
    assert fit_similarity(readings, CAVE_POINTS).rms < 0.004


def test_coplanar_mirrored_points_still_take_the_nearest_rotation():
    """A flat set cannot tell a mirror from a rotation: the rotation is taken, as before."""
    floor = _readings()[:4]
    fit = fit_similarity(floor, CAVE_POINTS[:4])
    assert fit.rms < 1e-9 and np.linalg.det(fit.rotation) == pytest.approx(1.0)
