"""DanceCamera3D camera metrics (spec dancecamera3d.md §6.2, §8): known answers and literal-loop parity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.camera_features import (
    KINETIC_FEATURE_NAMES,
    camera_kinetic_features,
    camera_shot_features,
    camera_visibility,
    dancer_missing_rate,
    dist_k,
    dist_s,
    fid_k,
    fid_s,
    limbs_capture_difference,
    stack_features,
)
from choreocam.evaluation.fid import average_pairwise_distance, frechet_distance

# --------------------------------------------------------------------------------------------------
# helpers


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)):
    """Right-handed camera axes (x right, y up, z facing) looking from eye (T, 3) at target (T, 3)."""
    z = target - eye
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(z, np.broadcast_to(np.asarray(up, dtype=float), z.shape))
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(x, z)
    return x, y, z


def random_camera(rng: np.random.Generator, n: int, *, offset: float = 0.0):
    """A random-walk camera that roughly looks at the origin, as (eye, x, y, z, fov)."""
    eye = offset + np.array([0.0, 10.0, 40.0]) + np.cumsum(rng.normal(scale=0.5, size=(n, 3)), axis=0)
    target = np.array([0.0, 10.0, 0.0]) + rng.normal(scale=2.0, size=(n, 3))
    x, y, z = look_at(eye, target)
    fov = 30.0 + np.cumsum(rng.normal(scale=0.3, size=n))
    return eye, x, y, z, fov


def random_joints(rng: np.random.Generator, n: int, j: int = 60) -> np.ndarray:
    return np.array([0.0, 10.0, 0.0]) + rng.normal(scale=6.0, size=(n, j, 3))


def static_camera(n: int, eye=(0.0, 0.0, 10.0), target=(0.0, 0.0, 0.0), fov=90.0):
    e = np.tile(np.asarray(eye, dtype=float), (n, 1))
    x, y, z = look_at(e, np.tile(np.asarray(target, dtype=float), (n, 1)))
    return e, x, y, z, np.full(n, fov)


# --------------------------------------------------------------------------------------------------
# literal transcriptions of the spec's formulas (slow loops, the reference's structure)


def literal_visibility(eye, x, y, z, fov, joints):
    """§6.2, one joint at a time."""
    t_n, j_n = joints.shape[:2]
    out = np.zeros((t_n, j_n), dtype=int)
    for t in range(t_n):
        c = math.cos(math.radians(fov[t]) / 2)
        for j in range(j_n):
            v = joints[t, j] - eye[t]
            v_yz = v - np.dot(v, x[t]) * x[t]
            v_xz = v - np.dot(v, y[t]) * y[t]
            vertical = np.dot(v_yz, z[t]) >= c * np.linalg.norm(v_yz)
            horizontal = np.dot(v_xz, z[t]) >= c * np.linalg.norm(v_xz)
            out[t, j] = int(vertical and horizontal)
    return out


def _literal_velocity(positions, i, k, sliding_window, frame_time):
    current_window = 0
    average_velocity = np.zeros(len(positions[0][k]))
    for j in range(-sliding_window, sliding_window + 1):
        if i + j - 1 < 0 or i + j >= len(positions):
            continue
        average_velocity += positions[i + j][k] - positions[i + j - 1][k]
        current_window += 1
    return np.linalg.norm(average_velocity / (current_window * frame_time))


def _literal_acceleration(positions, i, k, sliding_window, frame_time):
    current_window = 0
    average_acceleration = np.zeros(len(positions[0][k]))
    for j in range(-sliding_window, sliding_window + 1):
        if i + j - 1 < 0 or i + j + 1 >= len(positions):
            continue
        v2 = (positions[i + j + 1][k] - positions[i + j][k]) / frame_time
        v1 = (positions[i + j][k] - positions[i + j - 1][k]) / frame_time
        average_acceleration += (v2 - v1) / frame_time
        current_window += 1
    return np.linalg.norm(average_acceleration / current_window)


def literal_kinetic(eye, x, y, z, fov, *, chunk=75, window=2, frame_time=1 / 30):
    """§8.1 as the reference loops it: float32 signals, float64 accumulators, per frame and window offset."""
    signals = [eye, z, y, x, fov[:, None]]
    feats = []
    for c in range(len(eye) // chunk):
        row = []
        for s in signals:
            positions = [[frame.astype(np.float32)] for frame in s[c * chunk:(c + 1) * chunk]]
            e_v = 0.0
            e_a = 0.0
            for i in range(1, len(positions)):
                e_v += _literal_velocity(positions, i, 0, window, frame_time) ** 2
                e_a += _literal_acceleration(positions, i, 0, window, frame_time)
            row += [e_v / (len(positions) - 1.0), e_a / (len(positions) - 1.0)]
        feats.append(row)
    return np.array(feats).reshape(-1, 10)


def literal_shot(eye, x, y, z, fov, joints, mask):
    """§8.2 one frame and one joint at a time, last frame dropped."""
    rows = []
    for t in range(len(eye) - 1):
        vis, front = [], []
        for j in range(joints.shape[1]):
            v = joints[t, j] - eye[t]
            a, b, c = np.dot(v, z[t]), np.dot(v, y[t]), np.dot(v, x[t])
            pt = (c / (a + 1e-20), b / (a + 1e-20))
            if mask[t, j] == 1:
                vis.append(pt)
            if a > 0:
                front.append(pt)

        def area(pts):
            if not pts:
                return 0.0
            xs, ys = [p[0] for p in pts], [p[1] for p in pts]
            return (max(xs) - min(xs)) * (max(ys) - min(ys))

        s3, s1 = area(vis), area(front)
        s2 = (2 * math.tan(math.radians(fov[t]) / 2)) ** 2
        rows.append((s3 / (s2 + 1e-20), s3 / (s1 + 1e-20)))
    return np.array(rows).reshape(-1, 2)


# --------------------------------------------------------------------------------------------------
# visibility (§6.2)


def test_visibility_matches_literal_rule(rng):
    cam = random_camera(rng, 40)
    joints = random_joints(rng, 40)
    mask = camera_visibility(*cam, joints)
    assert mask.shape == (40, 60) and mask.dtype == bool
    np.testing.assert_array_equal(mask, literal_visibility(*cam, joints) == 1)
    assert 0 < mask.mean() < 1  # the random case exercises both outcomes


def test_visibility_square_pyramid_known_points():
    cam = static_camera(1, fov=60.0)  # eye (0,0,10) looking at the origin; half angle 30°
    t = math.tan(math.radians(30.0))
    pts = np.array([[[0, 0, 0], [0, 0, 20], [0.99 * 10 * t, 0, 0], [1.01 * 10 * t, 0, 0], [0, -1.01 * 10 * t, 0],
                     [0, 0, 9.999]]], dtype=float)
    # horizontally the *vertical* FOV applies (no aspect ratio); no near plane
    np.testing.assert_array_equal(camera_visibility(*cam, pts)[0], [True, False, True, False, False, True])


def test_visibility_uses_first_frames_of_longer_joints(rng):
    cam = random_camera(rng, 10)
    joints = random_joints(rng, 25)
    np.testing.assert_array_equal(camera_visibility(*cam, joints), camera_visibility(*cam, joints[:10]))
    with pytest.raises(ConfigError, match="joints: has 25 frames, expected exactly 10"):
        camera_visibility(*cam, joints, truncate_joints=False)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"eye": np.zeros((10, 2))}, r"eye: expected shape \(T, 3\)"),
        ({"z_axis": np.zeros((9, 3))}, "z_axis: has 9 frames but eye has 10"),
        ({"fov": np.full(10, 190.0)}, r"fov: expected view angles in degrees within \(0, 180\)"),
        ({"fov": np.full(11, 30.0)}, "fov: has 11 frames but eye has 10"),
        ({"joints": np.zeros((5, 60, 3))}, "joints: has 5 frames, expected at least 10"),
        ({"joints": np.zeros((10, 60))}, r"joints: expected shape \(T, J, 3\)"),
        ({"eye": np.full((10, 3), np.nan)}, "eye: contains NaN"),
    ],
)
def test_visibility_bad_inputs(rng, change, match):
    e, x, y, z, f = random_camera(rng, 10)
    args = {"eye": e, "x_axis": x, "y_axis": y, "z_axis": z, "fov": f, "joints": random_joints(rng, 10)}
    args.update(change)
    with pytest.raises(ConfigError, match=match):
        camera_visibility(**args)


# --------------------------------------------------------------------------------------------------
# DMR and LCD (§8.4)


def test_camera_aimed_away_has_dmr_one(rng):
    joints = random_joints(rng, 90, 60) * 0.1 + np.array([0.0, 10.0, 0.0])  # a dancer near (0, 10, 0)
    away = static_camera(90, eye=(0.0, 10.0, 40.0), target=(0.0, 10.0, 80.0), fov=40.0)
    toward = static_camera(90, eye=(0.0, 10.0, 40.0), target=(0.0, 10.0, 0.0), fov=40.0)
    m_away, m_toward = camera_visibility(*away, joints), camera_visibility(*toward, joints)
    assert dancer_missing_rate([m_away]) == 1.0
    assert dancer_missing_rate([m_toward]) == 0.0
    assert dancer_missing_rate([m_away, m_toward, m_toward]) == pytest.approx(1 / 3)  # pooled over frames


def test_dmr_counts_frames_with_no_visible_joint():
    m = np.ones((10, 60), dtype=int)
    m[[1, 4, 7]] = 0
    m[2, :59] = 0  # one joint still visible: not missing
    assert dancer_missing_rate([m, np.zeros((5, 60), dtype=int)]) == pytest.approx(8 / 15)


def test_lcd_identical_complementary_and_partial(rng):
    gt = [rng.random((30, 60)) < 0.5, rng.random((45, 60)) < 0.5]
    assert limbs_capture_difference(gt, gt) == 0.0
    assert limbs_capture_difference([~m for m in gt], gt) == 1.0
    pred = np.ones((20, 60), dtype=int)
    ref = np.ones((20, 60), dtype=int)
    ref[:10, :15] = 0  # 15 of 60 joints differ in half the frames
    assert limbs_capture_difference([pred], [ref]) == pytest.approx(0.125)


def test_lcd_truncates_gt_and_normalises_by_result_frames():
    pred = [np.ones((10, 60), dtype=int), np.zeros((30, 60), dtype=int)]
    gt = [np.concatenate([np.zeros((10, 60), int), np.ones((50, 60), int)]), np.zeros((30, 60), int)]
    # piece 0: 10 frames all different (GT frames past 10 ignored); piece 1: identical → 10 / 40
    assert limbs_capture_difference(pred, gt) == pytest.approx(0.25)


@pytest.mark.parametrize(
    ("pred", "gt", "match"),
    [
        ([np.ones((10, 60))], [np.ones((5, 60))], r"gt_masks\[0\]: has 5 frames, fewer than pred_masks\[0\]"),
        ([np.ones((10, 60))], [np.ones((10, 60))] * 2, "gt_masks: has 2 pieces but pred_masks has 1"),
        ([np.full((10, 60), 2)], [np.ones((10, 60))], r"pred_masks\[0\]: expected a boolean or 0/1 mask"),
        ([np.ones((10, 60))], [np.ones((10, 59))], r"gt_masks\[0\]: has 59 joints but pred_masks\[0\] has 60"),
        ([], [], "pred_masks: expected at least one mask"),
        (np.ones((10, 60)), [np.ones((10, 60))], "pred_masks: expected a list of per-piece"),
    ],
)
def test_lcd_bad_inputs(pred, gt, match):
    with pytest.raises(ConfigError, match=match):
        limbs_capture_difference(pred, gt)


def test_dmr_bad_inputs():
    with pytest.raises(ConfigError, match=r"masks\[1\]: expected a \(T, J\) visibility mask"):
        dancer_missing_rate([np.ones((3, 60)), np.ones(60)])
    with pytest.raises(ConfigError, match="masks: the pieces contain no frames"):
        dancer_missing_rate([np.ones((0, 60))])


# --------------------------------------------------------------------------------------------------
# kinetic features (§8.1)


@pytest.mark.parametrize("n", [0, 74, 75, 149, 150, 900, 1000])
def test_chunk_count_is_floor_t_over_75(n):
    feats = camera_kinetic_features(*static_camera(n))
    assert feats.shape == (n // 75, 10)
    assert len(KINETIC_FEATURE_NAMES) == 10


def test_static_camera_has_zero_kinetic_features():
    feats = camera_kinetic_features(*static_camera(300, eye=(1.3, 7.1, 33.3), target=(0.2, 9.0, 0.0), fov=27.0))
    np.testing.assert_array_equal(feats, 0.0)


def test_constant_speed_by_hand():
    n = 150
    k = np.arange(n, dtype=float)
    # values exactly representable in float32, so the float32 cast adds no rounding
    eye = np.stack([5.0 + 0.25 * k, np.full(n, 10.0), -0.5 * k], axis=1)  # 0.25 and −0.5 units / frame
    fov = 20.0 + 0.125 * k  # degrees / frame
    x, y, z = look_at(eye, eye + np.array([0.0, 0.0, -1.0]))  # constant axes
    feats = camera_kinetic_features(eye, x, y, z, fov)
    speed = math.hypot(0.25, 0.5) * 30.0  # units / s
    expected = np.zeros(10)
    expected[0] = speed**2  # E_v(eye) = mean squared speed (no ½)
    expected[8] = (0.125 * 30.0) ** 2  # E_v(fov)
    np.testing.assert_allclose(feats, np.tile(expected, (2, 1)), rtol=1e-12, atol=0)


def test_constant_acceleration_by_hand():
    k = np.arange(75, dtype=float)
    eye = np.stack([0.25 * k**2, np.zeros(75), np.zeros(75)], axis=1)  # a = 0.5 units / frame²
    cam = static_camera(75)
    feats = camera_kinetic_features(eye, *cam[1:])
    assert feats[0, 1] == pytest.approx(0.5 * 30.0**2, rel=1e-5)  # E_a = mean |ā| = 450 units / s²
    assert np.all(feats[0, 2:] == 0)


def test_rotating_axes_follow_the_window_index_sets():
    """A camera panning at constant angular speed ω: the windowed sum of chord vectors telescopes to a chord
    of n·ω, so v̄ᵢ = 2 sin(nᵢω/2) / (nᵢΔt) with nᵢ = |J_v(i)| = 3, 4, 5, …, 5, 4, 3 (spec §8.1)."""
    n, omega, dt = 75, 0.02, 1 / 30
    ang = omega * np.arange(n)
    z = np.stack([np.sin(ang), np.zeros(n), -np.cos(ang)], axis=1)
    x = np.stack([np.cos(ang), np.zeros(n), np.sin(ang)], axis=1)
    y = np.tile([0.0, 1.0, 0.0], (n, 1))
    feats = camera_kinetic_features(np.zeros((n, 3)), x, y, z, np.full(n, 30.0))
    counts = np.array([3, 4] + [5] * (n - 5) + [4, 3])
    assert counts.size == n - 1
    v_bar = 2 * np.sin(counts * omega / 2) / (counts * dt)
    e_v = np.sum(v_bar**2) / (n - 1)
    np.testing.assert_allclose(feats[0, [2, 6]], e_v, rtol=1e-5)  # z and x turn, y does not
    # ā: the second differences of a rotating unit vector have norm 4 sin²(ω/2)/Δt², their windowed mean
    # is shorter because the vectors turn; the literal loop checks the exact values, here just bounds
    assert 0 < feats[0, 3] <= 4 * math.sin(omega / 2) ** 2 / dt**2 + 1e-3
    assert feats[0, 4] == 0 and feats[0, 5] == 0


def test_kinetic_matches_literal_loop(rng):
    cam = random_camera(rng, 160, offset=500.0)  # large coordinates make the float32 cast visible
    got = camera_kinetic_features(*cam)
    want = literal_kinetic(*cam)
    assert got.shape == (2, 10)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


def test_kinetic_float32_cast_is_observable(rng):
    """Sanity of the parity test above: a float64 transcription disagrees at the 1e-12 level."""
    cam = random_camera(rng, 75, offset=500.0)

    def speed64(s):  # E_v of the eye in float64 with the same index sets
        d = np.diff(s, axis=0)
        out = 0.0
        for i in range(1, 75):
            js = [j for j in range(-2, 3) if i + j - 1 >= 0 and i + j < 75]
            out += (np.linalg.norm(sum(d[i + j - 1] for j in js)) / (len(js) / 30)) ** 2
        return out / 74

    e64 = speed64(cam[0])
    got = camera_kinetic_features(*cam)[0, 0]
    assert got == pytest.approx(e64, rel=1e-3)
    assert abs(got - e64) / e64 > 1e-10


def test_kinetic_options_match_literal_loop(rng):
    cam = random_camera(rng, 50)
    got = camera_kinetic_features(*cam, chunk_length=20, window=3, fps=60.0)
    np.testing.assert_allclose(got, literal_kinetic(*cam, chunk=20, window=3, frame_time=1 / 60.0), rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"chunk_length": 2}, "chunk_length: expected an integer >= 3"),
        ({"chunk_length": 75.0}, "chunk_length: expected an integer >= 3"),
        ({"window": 0}, "window: expected an integer >= 1"),
        ({"fps": 0.0}, "fps: expected a finite frame rate > 0"),
    ],
)
def test_kinetic_bad_options(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        camera_kinetic_features(*static_camera(100), **kwargs)


# --------------------------------------------------------------------------------------------------
# shot features (§8.2)


def box_dancer(n: int, rng: np.random.Generator) -> np.ndarray:
    """60 joints filling the box x ∈ [−2, 2], y ∈ [−5, 5] on the plane z = 0 (corners and the y = 0 edge included)."""
    pts = np.column_stack([rng.uniform(-2, 2, 60), rng.uniform(-5, 5, 60), np.zeros(60)])
    pts[:6, :2] = [[-2, -5], [2, 5], [-2, 5], [2, -5], [-2, 0], [2, 0]]
    return np.tile(pts, (n, 1, 1))


def test_shot_features_of_a_known_box(rng):
    n = 6
    cam = static_camera(n, eye=(0.0, 0.0, 10.0), fov=90.0)  # depth 10, tan(45°) = 1, S2 = 4
    joints = box_dancer(n, rng)
    mask = camera_visibility(*cam, joints)
    assert mask.all()
    feats = camera_shot_features(*cam, joints, mask)
    assert feats.shape == (n - 1, 2)  # the last frame is dropped
    # X ∈ [−0.2, 0.2], Y ∈ [−0.5, 0.5]: S1 = S3 = 0.4
    np.testing.assert_allclose(feats, np.tile([0.4 / 4, 1.0], (n - 1, 1)), rtol=1e-12)
    upper = mask & (joints[..., 1] >= 0)  # only the upper half visible: S3 = 0.4 · 0.5
    np.testing.assert_allclose(camera_shot_features(*cam, joints, upper), np.tile([0.05, 0.5], (n - 1, 1)))
    none = camera_shot_features(*cam, joints, np.zeros_like(mask))
    np.testing.assert_array_equal(none, 0.0)
    assert camera_shot_features(*cam, joints, mask, drop_last=False).shape == (n, 2)


def test_shot_features_ignore_joints_behind_the_camera(rng):
    cam = static_camera(3, eye=(0.0, 0.0, 10.0), fov=90.0)
    joints = box_dancer(3, rng)
    joints[:, 10] = [100.0, 100.0, 20.0]  # behind the eye: not in S1
    feats = camera_shot_features(*cam, joints, camera_visibility(*cam, joints))
    np.testing.assert_allclose(feats, np.tile([0.1, 1.0], (2, 1)), rtol=1e-12)


def test_shot_features_match_literal_loop(rng):
    cam = random_camera(rng, 30)
    joints = random_joints(rng, 30)
    joints[::3, :5, 2] += 80.0  # some joints behind the camera
    mask = camera_visibility(*cam, joints)
    mask[5] = False  # a frame with nothing visible
    got = camera_shot_features(*cam, joints, mask.astype(int))
    np.testing.assert_allclose(got, literal_shot(*cam, joints, mask.astype(int)), rtol=1e-12, atol=1e-300)
    assert np.all(got[5] == 0) and np.all(got[:, 1] <= 1.0 + 1e-12)


def test_shot_features_bad_inputs(rng):
    cam = random_camera(rng, 10)
    joints = random_joints(rng, 10)
    with pytest.raises(ConfigError, match="mask: has 9 frames but the camera has 10"):
        camera_shot_features(*cam, joints, np.ones((9, 60)))
    with pytest.raises(ConfigError, match="mask: has 59 joints, expected 60"):
        camera_shot_features(*cam, joints, np.ones((10, 59)))
    with pytest.raises(ConfigError, match="mask: expected a boolean or 0/1 mask"):
        camera_shot_features(*cam, joints, np.full((10, 60), 0.5))


# --------------------------------------------------------------------------------------------------
# FID / Dist over sets (§8.3)


def test_fid_and_dist_helpers_pool_the_pieces(rng):
    gt = [rng.normal(size=(12, 10)), rng.normal(size=(7, 10)), np.zeros((0, 10))]  # an empty piece is allowed
    pred = [rng.normal(loc=0.5, size=(15, 10))]
    gt_all, pred_all = np.concatenate(gt), np.concatenate(pred)
    assert fid_k(gt, gt) == pytest.approx(0.0, abs=1e-6)
    assert fid_k(pred, gt) == pytest.approx(frechet_distance(pred_all, gt_all), rel=1e-12)
    assert dist_k(pred, reference=gt) == pytest.approx(average_pairwise_distance(pred_all, reference=gt_all))
    assert dist_k(gt_all, reference=gt_all) == pytest.approx(average_pairwise_distance(gt_all, reference=gt_all))
    s_gt, s_pred = rng.random((40, 2)), rng.random((30, 2))
    assert fid_s(s_pred, s_gt) == pytest.approx(frechet_distance(s_pred, s_gt), rel=1e-12)
    assert dist_s(s_pred, reference=s_gt) == pytest.approx(average_pairwise_distance(s_pred, reference=s_gt))
    assert fid_s(s_pred, s_gt, standardize="none") == pytest.approx(
        frechet_distance(s_pred, s_gt, standardize="none"), rel=1e-12
    )


def test_fid_helpers_bad_inputs(rng):
    with pytest.raises(ConfigError, match=r"pred\[0\]: expected shape \(N, 10\)"):
        fid_k([rng.normal(size=(5, 2))], [rng.normal(size=(5, 10))])
    with pytest.raises(ConfigError, match="gt: expected at least one piece"):
        fid_s(rng.random((5, 2)), [])
    with pytest.raises(ConfigError, match=r"features\[1\]: expected shape \(N, 2\)"):
        stack_features([np.zeros((2, 2)), np.zeros(2)], width=2)
