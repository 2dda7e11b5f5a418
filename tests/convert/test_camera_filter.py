"""Known answers for the camera post-processing: exact TV denoising, keyframes, Savitzky–Golay, the whole camera."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize

from choreocam.convert.camera_filter import (
    FilteredCamera,
    cluster_change_points,
    detect_keyframes,
    postprocess_camera,
    smooth_between_keyframes,
    tv_denoise_1d,
    tv_lambda,
)
from choreocam.core.errors import ConfigError
from choreocam.geometry.camera import mmd_camera_pose

# --------------------------------------------------------------------------------------------- TV


def dual_certificate_error(y: np.ndarray, x: np.ndarray, lam: float) -> float:
    """Largest violation of the optimality conditions of min ½‖x − y‖² + λ·TV(x), relative to the data scale.

    x is optimal iff u_k = Σ_{i≤k}(x_i − y_i) satisfies u_{N−1} = 0, |u_k| ≤ λ and u_k = λ·sign(x_{k+1} − x_k)
    wherever x jumps.
    """
    u = np.cumsum(x - y)
    scale = 1.0 + np.abs(y).sum()
    errors = [abs(u[-1]) / scale, max(0.0, (np.abs(u[:-1]).max(initial=0.0) - lam)) / scale]
    d = np.diff(x)
    jumps = d != 0
    if jumps.any():
        errors.append(np.abs(u[:-1][jumps] - lam * np.sign(d[jumps])).max() / scale)
    return max(errors)


def generic_tv_solve(y: np.ndarray, lam: float) -> np.ndarray:
    """The same problem by a generic convex solver: the box-constrained dual with L-BFGS-B, x = y − Dᵀu."""
    n = len(y)
    d = np.diff(np.eye(n), axis=0)  # (N−1, N): (Dx)_i = x_{i+1} − x_i

    def dual(u):
        r = y - d.T @ u
        return 0.5 * r @ r, -(d @ r)

    res = minimize(
        dual,
        np.zeros(n - 1),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-lam, lam)] * (n - 1),
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 10_000},
    )
    return y - d.T @ res.x


def tv_objective(y: np.ndarray, x: np.ndarray, lam: float) -> float:
    return 0.5 * float(np.sum((x - y) ** 2)) + lam * float(np.abs(np.diff(x)).sum())


def test_tv_recovers_step_location(rng):
    y = np.where(np.arange(200) < 120, 0.0, 5.0) + rng.normal(0, 0.05, 200)
    x = tv_denoise_1d(y, 2.0)
    changes = np.flatnonzero(np.diff(x))
    assert changes.tolist() == [119]  # one jump, between frames 119 and 120
    # the known shrinkage: each side moves λ/length towards the other
    assert x[0] == pytest.approx(y[:120].mean() + 2.0 / 120, abs=1e-12)
    assert x[-1] == pytest.approx(y[120:].mean() - 2.0 / 80, abs=1e-12)


def test_tv_limits(rng):
    y = rng.normal(size=50)
    np.testing.assert_array_equal(tv_denoise_1d(y, 0.0), y)
    np.testing.assert_allclose(tv_denoise_1d(y, 1e-9), y, atol=1e-8)
    # λ at or above max |Σ_{i≤k}(y_i − ȳ)| gives the constant mean; so does λ = ∞
    big = np.abs(np.cumsum(y - y.mean())).max() * 1.0001
    np.testing.assert_allclose(tv_denoise_1d(y, big), np.full(50, y.mean()), atol=1e-12)
    np.testing.assert_allclose(tv_denoise_1d(y, math.inf), np.full(50, y.mean()), atol=1e-15)
    assert tv_denoise_1d([3.5], 10.0).tolist() == [3.5]
    assert tv_denoise_1d(np.zeros(0), 1.0).shape == (0,)


def test_tv_dual_certificate_and_generic_solver(rng):
    for trial in range(300):
        n = int(rng.integers(2, 16))
        y = rng.normal(size=n) * rng.choice([0.1, 1.0, 10.0])
        if trial % 3 == 0:
            y = np.round(y)  # ties and flat stretches
        lam = float(rng.choice([0.01, 0.3, 1.0, 3.0, 30.0]))
        x = tv_denoise_1d(y, lam)
        assert dual_certificate_error(y, x, lam) < 1e-12, (y, lam)
        if trial % 10 == 0:
            ref = generic_tv_solve(y, lam)
            np.testing.assert_allclose(x, ref, atol=1e-6 * (1 + np.abs(y).max()))
            assert tv_objective(y, x, lam) <= tv_objective(y, ref, lam) + 1e-12


def test_tv_long_signal_certificate(rng):
    y = np.cumsum(rng.normal(size=5000)) + np.repeat(rng.normal(0, 20, 10), 500)
    lam = tv_lambda(len(y))
    x = tv_denoise_1d(y, lam)
    assert dual_certificate_error(y, x, lam) < 1e-12
    # perturbing the solution never lowers the objective
    for _ in range(5):
        assert tv_objective(y, x, lam) <= tv_objective(y, x + rng.normal(0, 1e-3, len(y)), lam)


def test_tv_lambda_values():
    assert tv_lambda(900) == pytest.approx(212.132, abs=1e-3)
    assert tv_lambda(2) == pytest.approx(10.0)


def test_tv_bad_inputs():
    with pytest.raises(ConfigError, match="lam .* >= 0"):
        tv_denoise_1d([1.0, 2.0], -1.0)
    with pytest.raises(ConfigError, match="lam"):
        tv_denoise_1d([1.0, 2.0], float("nan"))
    with pytest.raises(ConfigError, match="y must have 1 dimension"):
        tv_denoise_1d(np.zeros((3, 2)), 1.0)
    with pytest.raises(ConfigError, match="y must be finite; frame 1"):
        tv_denoise_1d([0.0, np.nan], 1.0)
    with pytest.raises(ConfigError, match="n_frames must be an integer >= 1"):
        tv_lambda(0)


# --------------------------------------------------------------------------------------------- keyframes


def spliced_eye(rng, n=600, cut=347, sway=0.2):
    """Two slowly swaying shots, far apart, with a hard jump at frame ``cut``, plus a little jitter."""
    t = np.arange(n)[:, None]
    shot_a = np.array([0.0, 10.0, -30.0]) + sway * np.sin(2 * np.pi * t / 90 + np.array([0.0, 1.0, 2.0]))
    shot_b = np.array([25.0, 14.0, -10.0]) + sway * np.cos(2 * np.pi * t / 70 + np.array([2.0, 0.0, 1.0]))
    return np.where(t < cut, shot_a, shot_b) + rng.normal(0, 0.02, (n, 3))


def test_keyframes_of_a_spliced_camera(rng):
    for cut in (90, 347, 520):
        keys = detect_keyframes(spliced_eye(rng, cut=cut))
        assert keys[0] == 0
        assert len(keys) == 2, keys
        assert abs(int(keys[1]) - cut) <= 1


def test_keyframes_jump_anchor(rng):
    """A stronger sway adds TV steps right after a cut at 90: the midpoint drifts, the jump anchor does not."""
    eye = spliced_eye(rng, cut=90, sway=0.5)
    mid = detect_keyframes(eye)
    assert len(mid) == 2 and mid[1] > 95  # the cluster [89, ~113] has its midpoint inside the new shot
    assert detect_keyframes(eye, anchor="jump").tolist() == [0, 90]
    for cut in (347, 520):
        e = spliced_eye(rng, cut=cut, sway=0.5)
        assert detect_keyframes(e, anchor="jump").tolist() == [0, cut]


def test_keyframes_two_cuts_and_last_cluster_kept(rng):
    eye = spliced_eye(rng, n=900, cut=300)
    # a second cut, back down (between two jumps the same way the TV dual is saturated at both ends
    # and any sway makes extra steps — TV's staircasing, which the reference has as well)
    eye[820:] += np.array([0.0, -30.0, -40.0])
    keys = detect_keyframes(eye)
    # the cut at 820 is the last cluster: the reference never emits it
    assert keys.tolist() == [0, 300, 820]


def test_keyframes_no_change_points():
    assert detect_keyframes(np.ones((40, 3))).tolist() == [0]
    assert detect_keyframes(np.zeros((1, 3))).tolist() == [0]


def test_cluster_change_points_rules():
    # 10, 25, 50 chain (gaps < 30) → midpoint (10 + 50)//2 = 30 → keyframe 31; 100, 105 → 102 + 1
    assert cluster_change_points([105, 10, 50, 25, 100]).tolist() == [0, 31, 103]
    # a gap of exactly 30 splits
    assert cluster_change_points([10, 40]).tolist() == [0, 11, 41]
    assert cluster_change_points([10, 39]).tolist() == [0, 25]
    assert cluster_change_points([10, 40], gap=31).tolist() == [0, 26]
    assert cluster_change_points(np.zeros(0, np.int64)).tolist() == [0]
    # a change at frame 0 does not produce a zero-length first segment
    assert cluster_change_points([0]).tolist() == [0, 1]
    # the last cluster is emitted (the reference never emits it)
    assert cluster_change_points([500]).tolist() == [0, 501]
    # with jump sizes the keyframe follows the largest jump of each cluster
    assert cluster_change_points([10, 25, 50, 100, 105], jumps=[0.1, 3.0, 0.2, 1.0, 1.0]).tolist() == [0, 26, 101]


def test_keyframe_bad_inputs():
    with pytest.raises(ConfigError, match=r"eye must have shape \(N, 3\)"):
        detect_keyframes(np.zeros((10, 2)))
    with pytest.raises(ConfigError, match="at least one frame"):
        detect_keyframes(np.zeros((0, 3)))
    with pytest.raises(ConfigError, match="gap must be an integer >= 1"):
        detect_keyframes(np.zeros((10, 3)), gap=0)
    with pytest.raises(ConfigError, match="non-negative integers"):
        cluster_change_points([1.5, 2.0])
    with pytest.raises(ConfigError, match="non-negative integers"):
        cluster_change_points([-1, 3])
    with pytest.raises(ConfigError, match="jumps must be 2 non-negative sizes"):
        cluster_change_points([1, 3], jumps=[1.0])
    with pytest.raises(ConfigError, match="anchor must be 'midpoint' or 'jump'"):
        detect_keyframes(np.zeros((10, 3)), anchor="peak")


# --------------------------------------------------------------------------------------------- smoothing


def jerk(x: np.ndarray) -> float:
    return float(np.abs(np.diff(x, n=3, axis=0)).mean())


def test_smoothing_keeps_polynomials_and_reduces_jerk(rng):
    t = np.arange(300, dtype=float)
    line = np.stack([2 * t + 1, -0.5 * t, 0.001 * t**2], axis=1)  # degree ≤ 2 passes unchanged
    np.testing.assert_allclose(smooth_between_keyframes(line, [0, 120]), line, atol=1e-9)
    noisy = np.sin(t / 30)[:, None] + rng.normal(0, 0.05, (300, 2))
    smooth = smooth_between_keyframes(noisy, [0])
    assert jerk(smooth) < 0.05 * jerk(noisy)
    assert np.abs(smooth[40:-40, 0] - np.sin(t[40:-40] / 30)).max() < 0.03  # edges: interp mode fits a parabola
    assert np.abs(smooth[:, 0] - np.sin(t / 30)).max() < 0.15


def test_smoothing_respects_segments(rng):
    t = np.arange(200, dtype=float)
    step = np.where(t < 100, 0.0, 10.0) + rng.normal(0, 0.1, 200)
    split = smooth_between_keyframes(step, [0, 100])
    assert split[:100].max() < 0.5 and split[100:].min() > 9.5  # nothing leaks across the cut
    merged = smooth_between_keyframes(step, [0])
    assert merged[95:100].max() > 1.0  # without the keyframe the filter blurs the step


def test_smoothing_short_segments(rng):
    from scipy.signal import savgol_filter

    x = rng.normal(size=(16, 3))
    out = smooth_between_keyframes(x, [0, 1, 3, 7, 13])  # segments of 1, 2, 4, 6, 3 frames
    np.testing.assert_array_equal(out[:3], x[:3])  # 1 and 2 frames: untouched
    np.testing.assert_allclose(out[3:7], x[3:7], atol=1e-12)  # 4 frames → window 3, order 2: an exact fit
    np.testing.assert_allclose(out[7:13], savgol_filter(x[7:13], 5, 2, axis=0))  # 6 frames → window 5
    np.testing.assert_allclose(out[13:], x[13:], atol=1e-12)
    assert not np.allclose(out[7:13], x[7:13])
    # keyframes without 0 are accepted; a cap of 1 frame is the identity
    np.testing.assert_array_equal(smooth_between_keyframes(x, [5]), smooth_between_keyframes(x, [0, 5]))
    np.testing.assert_array_equal(smooth_between_keyframes(x, [0], window=1), x)


def test_smoothing_window_cap(rng):
    """A long segment is filtered with the capped window: compare with savgol_filter directly."""
    from scipy.signal import savgol_filter

    x = rng.normal(size=400)
    np.testing.assert_allclose(
        smooth_between_keyframes(x, [0, 300]),
        np.concatenate([savgol_filter(x[:300], 75, 2), savgol_filter(x[300:], 75, 2)]),
    )
    np.testing.assert_allclose(
        smooth_between_keyframes(x, [0, 40]),
        np.concatenate([savgol_filter(x[:40], 39, 2), savgol_filter(x[40:], 75, 2)]),
    )


def test_smoothing_bad_inputs():
    x = np.zeros((20, 2))
    with pytest.raises(ConfigError, match="window must be odd"):
        smooth_between_keyframes(x, [0], window=10)
    with pytest.raises(ConfigError, match="order must be an integer >= 0"):
        smooth_between_keyframes(x, [0], order=-1)
    with pytest.raises(ConfigError, match=r"strictly increasing frames in \[0, 20\)"):
        smooth_between_keyframes(x, [0, 5, 5])
    with pytest.raises(ConfigError, match=r"strictly increasing frames in \[0, 20\)"):
        smooth_between_keyframes(x, [0, 20])
    with pytest.raises(ConfigError, match="1-D integer array"):
        smooth_between_keyframes(x, [0.0, 3.0])
    with pytest.raises(ConfigError, match="track must be finite"):
        smooth_between_keyframes(np.full(4, np.inf), [0])


# --------------------------------------------------------------------------------------------- the camera


def noisy_camera(rng, n=600, cut=347):
    eye = spliced_eye(rng, n=n, cut=cut)
    t = np.arange(n)
    rotation = np.stack(
        [0.1 * np.sin(t / 40), np.where(t < cut, 0.3, 2.8) + 0.2 * np.sin(t / 55), 0.05 * np.cos(t / 30)], axis=1
    ) + rng.normal(0, 0.01, (n, 3))
    pose = mmd_camera_pose(np.zeros(n), eye * np.array([1, 1, -1]), rotation)
    fov = 30 + 5 * np.sin(t / 60) + rng.normal(0, 0.3, n)
    return pose, fov


def test_postprocess_camera(rng):
    pose, fov = noisy_camera(rng)
    out = postprocess_camera(pose.eye, pose.x_axis, pose.y_axis, pose.z_axis, fov)
    assert isinstance(out, FilteredCamera)
    assert abs(int(out.cuts[0]) - 347) <= 1 and len(out.cuts) == 1
    np.testing.assert_array_equal(out.keyframes, [0, *out.cuts])
    basis = np.stack([out.x_axis, out.y_axis, -out.z_axis], axis=-1)
    np.testing.assert_allclose(basis.transpose(0, 2, 1) @ basis, np.broadcast_to(np.eye(3), basis.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(basis), 1.0, atol=1e-12)
    c = int(out.cuts[0])
    for a, b in ((out.eye, pose.eye), (out.fov, fov), (out.z_axis, pose.z_axis)):
        for part in (slice(0, c), slice(c, None)):  # within each shot (the cut itself is kept)
            assert jerk(a[part]) < 0.2 * jerk(b[part])
    # the cut survives: the two sides stay far apart
    assert np.linalg.norm(out.eye[c] - out.eye[c - 1]) > 20


def test_postprocess_given_keyframes_and_smooth_camera_unchanged():
    n = 200
    t = np.arange(n)
    rotation = np.stack([0.002 * t, 0.5 + 0.004 * t, np.zeros(n)], axis=1)  # slowly turning, no noise
    target = np.stack([0.05 * t, np.full(n, 10.0), -0.02 * t], axis=1)
    pose = mmd_camera_pose(np.zeros(n), target, rotation)
    out = postprocess_camera(pose.eye, pose.x_axis, pose.y_axis, pose.z_axis, np.full(n, 30.0), keyframes=[0, 100])
    assert out.cuts.tolist() == [100]
    np.testing.assert_allclose(out.eye, pose.eye, atol=1e-9)  # a straight line stays
    np.testing.assert_allclose(out.z_axis, pose.z_axis, atol=1e-3)  # a slow turn: nearly unchanged
    np.testing.assert_allclose(out.fov, 30.0)


def test_postprocess_bad_inputs(rng):
    pose, fov = noisy_camera(rng, n=50, cut=25)
    args = [pose.eye, pose.x_axis, pose.y_axis, pose.z_axis]
    with pytest.raises(ConfigError, match="fov has 49 frames but eye has 50"):
        postprocess_camera(*args, fov[:-1])
    with pytest.raises(ConfigError, match="right-handed .* frame 0"):
        postprocess_camera(pose.eye, pose.x_axis, pose.y_axis, -pose.z_axis, fov)
    with pytest.raises(ConfigError, match=r"z_axis must have shape \(N, 3\)"):
        postprocess_camera(*args[:3], pose.z_axis[:, :2], fov)
    with pytest.raises(ConfigError, match="strictly increasing"):
        postprocess_camera(*args, fov, keyframes=[0, 60])
