"""choreocam's own camera metrics: cuts, shot sizes, on-screen time, jitter."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.camera_extras import (
    SHOT_SIZES,
    OnScreenTime,
    ShotSizeRule,
    camera_jitter,
    cuts_per_minute,
    detect_camera_cuts,
    histogram_distance,
    key_frame_cuts,
    on_screen_time,
    shot_size_classes,
    shot_size_distance,
    shot_size_histogram,
)
from choreocam.evaluation.camera_features import camera_shot_features, camera_visibility
from choreocam.geometry.skeletons import dcm_index

from .test_camera_features import look_at, static_camera


def orbit(n: int, *, radius: float = 40.0, speed: float = 0.01, phase: float = 0.0, height: float = 12.0):
    """A camera orbiting the origin at constant angular speed (radians / frame), looking at (0, 10, 0)."""
    ang = phase + speed * np.arange(n)
    eye = np.stack([radius * np.sin(ang), np.full(n, height), radius * np.cos(ang)], axis=1)
    x, y, z = look_at(eye, np.tile([0.0, 10.0, 0.0], (n, 1)))
    return eye, x, y, z, np.full(n, 30.0)


def spliced(cuts: list[int], n: int):
    """Shots of different orbits joined so that each cut f ends a shot at f and starts the next at f + 1."""
    bounds = [0, *[c + 1 for c in cuts], n]
    parts = [orbit(b - a, radius=30.0 + 8 * i, phase=1.1 * i, height=8.0 + 3 * (i % 2))
             for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:], strict=True))]
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(5))


# --------------------------------------------------------------------------------------------------
# cuts


def test_detects_cuts_between_shots_and_agrees_with_key_frames():
    cuts = [99, 240, 241 + 60, 700]
    cam = spliced(cuts, 900)
    np.testing.assert_array_equal(detect_camera_cuts(*cam), cuts)
    # the same track as VMD keys: one key at each shot start and end, a cut = keys at f and f + 1
    keys = np.array([0, 99, 100, 240, 241, 301, 302, 700, 701, 899])
    np.testing.assert_array_equal(key_frame_cuts(keys), cuts)


def test_no_cuts_in_smooth_or_still_cameras(rng):
    assert detect_camera_cuts(*orbit(900, speed=0.05)).size == 0  # a fast, smooth orbit
    eye, x, y, z, f = static_camera(300)
    noisy = eye + rng.normal(scale=0.01, size=eye.shape)
    assert detect_camera_cuts(noisy, x, y, z, f).size == 0
    # a smooth move that starts from rest is not a cut either
    k = np.arange(300)
    eye2 = eye + np.stack([np.where(k > 150, (k - 150) * 0.8, 0.0), 0 * k, 0 * k], axis=1)
    assert detect_camera_cuts(eye2, x, y, z, f).size == 0


def test_cut_by_rotation_or_view_angle_only():
    eye, x, y, z, f = static_camera(200, eye=(0.0, 10.0, 40.0), target=(0.0, 10.0, 0.0))
    x2, y2, z2 = look_at(eye, np.tile([25.0, 10.0, 0.0], (200, 1)))  # turn by about 32°
    turned = (eye, np.where(np.arange(200)[:, None] > 120, x2, x), y, np.where(np.arange(200)[:, None] > 120, z2, z))
    np.testing.assert_array_equal(detect_camera_cuts(*turned, f), [120])
    zoom = np.where(np.arange(200) > 50, 15.0, 40.0)
    np.testing.assert_array_equal(detect_camera_cuts(eye, x, y, z, zoom), [50])
    assert detect_camera_cuts(eye, x, y, z, zoom, min_fov_jump=30.0).size == 0  # the floor is a parameter


def test_a_cut_spread_over_two_frames_counts_once():
    cam = spliced([100], 300)
    eye = cam[0].copy()
    eye[101] = 0.5 * (eye[100] + eye[102])  # a blended frame in the middle of the jump
    np.testing.assert_array_equal(detect_camera_cuts(eye, *cam[1:]), [100])


def test_cuts_per_minute():
    assert cuts_per_minute(np.array([10, 200, 500]), 900) == pytest.approx(6.0)  # 3 cuts in 30 s
    assert cuts_per_minute([np.array([10, 200, 500]), np.array([5])], [900, 900]) == pytest.approx(4.0)
    assert cuts_per_minute(np.array([], dtype=int), 60, fps=60.0) == 0.0
    assert cuts_per_minute(detect_camera_cuts(*spliced([99, 400], 900)), 900) == pytest.approx(4.0)


def test_cut_bad_inputs():
    with pytest.raises(ConfigError, match=r"cut_frames\[0\]: must be in \[0, 98\] for 100 frames"):
        cuts_per_minute(np.array([99]), 100)
    with pytest.raises(ConfigError, match="cut_frames: has 1 pieces but n_frames has 2"):
        cuts_per_minute([np.array([1])], [10, 10])
    with pytest.raises(ConfigError, match="n_frames: the total duration is 0 frames"):
        cuts_per_minute(np.array([], dtype=int), 0)
    with pytest.raises(ConfigError, match="key_frames: expected a 1-D array of integer frame numbers"):
        key_frame_cuts(np.array([0.5, 1.0]))
    with pytest.raises(ConfigError, match="ratio: expected a finite number > 1"):
        detect_camera_cuts(*static_camera(10), ratio=1.0)
    with pytest.raises(ConfigError, match="min_eye_jump: expected a finite number >= 0"):
        detect_camera_cuts(*static_camera(10), min_eye_jump=-1.0)
    assert key_frame_cuts(np.array([5])).size == 0
    assert detect_camera_cuts(*static_camera(1)).size == 0


# --------------------------------------------------------------------------------------------------
# shot sizes


def test_shot_size_classes_follow_the_rule():
    feats = np.array([
        [0.0, 0.0],  # nothing visible
        [0.02, 1.0],  # whole body, 2 % of the screen
        [0.3, 0.95],  # whole body, large
        [0.4, 0.5],  # cropped, half the body
        [0.6, 0.05],  # cropped to a detail
    ])
    expected = ("absent", "extreme_long", "long", "medium", "close_up")
    np.testing.assert_array_equal(shot_size_classes(feats), [SHOT_SIZES.index(s) for s in expected])
    hist = shot_size_histogram([feats, feats[1:2]])  # pieces pooled
    np.testing.assert_allclose(hist, np.array([1, 1, 1, 2, 1]) / 6)
    strict = ShotSizeRule(whole_body=0.99)
    assert SHOT_SIZES[shot_size_classes(feats[2:3], rule=strict)[0]] == "medium"


def test_shot_sizes_of_a_dancer_at_four_distances():
    gx, gy = np.meshgrid(np.linspace(-2, 2, 6), np.linspace(-5, 5, 10))
    joints = np.tile(np.column_stack([gx.ravel(), gy.ravel(), np.zeros(60)]), (3, 1, 1))  # a 4 × 10 body
    sizes = []
    # far away; framing the whole body; y within ±3.3 visible (waist up); a detail within ±1.7
    for dist in (200.0, 15.0, 8.0, 4.0):
        cam = static_camera(3, eye=(0.0, 0.0, dist), fov=45.0)
        feats = camera_shot_features(*cam, joints, camera_visibility(*cam, joints))
        sizes.append(SHOT_SIZES[shot_size_classes(feats)[0]])
    assert sizes == ["extreme_long", "long", "medium", "close_up"]


def test_histogram_distances():
    p = np.array([1.0, 0, 0, 0, 0])
    q = np.array([0, 0, 0, 0, 1.0])
    assert histogram_distance(p, p) == 0.0
    assert histogram_distance(p, q) == pytest.approx(1.0)
    assert histogram_distance(p, q, metric="emd") == pytest.approx(1.0)
    assert histogram_distance(p, np.array([0, 1.0, 0, 0, 0]), metric="emd") == pytest.approx(0.25)
    assert histogram_distance(p, np.array([0, 1.0, 0, 0, 0])) == pytest.approx(1.0)  # TV ignores the order
    a, b = np.array([0.2, 0.3, 0.5, 0, 0]), np.array([0.1, 0.1, 0.2, 0.3, 0.3])
    assert histogram_distance(a, b, metric="emd") == pytest.approx(histogram_distance(b, a, metric="emd"))
    assert histogram_distance(a * 7, b) == pytest.approx(0.5 * np.abs(a - b).sum())  # weights are normalised


def test_shot_size_distance_to_gt():
    gt = np.array([[0.3, 1.0]] * 10)  # all long shots
    pred = np.array([[0.3, 1.0]] * 5 + [[0.4, 0.5]] * 5)  # half medium
    assert shot_size_distance(gt, gt) == 0.0
    assert shot_size_distance(pred, gt) == pytest.approx(0.5)
    assert shot_size_distance(pred, gt, metric="emd") == pytest.approx(0.5 * 1 / 4)


def test_shot_size_bad_inputs():
    with pytest.raises(ConfigError, match="metric: expected 'total_variation' or 'emd'"):
        histogram_distance(np.ones(3), np.ones(3), metric="kl")
    with pytest.raises(ConfigError, match="q: has 4 bins but p has 3"):
        histogram_distance(np.ones(3), np.ones(4))
    with pytest.raises(ConfigError, match="p: expected finite non-negative weights"):
        histogram_distance(np.array([1.0, -1.0]), np.ones(2))
    with pytest.raises(ConfigError, match=r"ShotSizeRule.medium: expected below whole_body"):
        ShotSizeRule(medium=0.95)
    with pytest.raises(ConfigError, match=r"shot_features\[0\]: expected shape \(N, 2\)"):
        shot_size_classes(np.ones((4, 3)))
    with pytest.raises(ConfigError, match="shot_features: no frames to histogram"):
        shot_size_histogram(np.zeros((0, 2)))


# --------------------------------------------------------------------------------------------------
# on-screen time


def test_on_screen_time_of_face_and_hands():
    m = np.zeros((12, 60), dtype=bool)
    m[:6, dcm_index("頭")] = True  # face (any rule) in half the frames
    m[:3, [dcm_index(j) for j in ("両目", "左目", "右目")]] = True  # all face joints in a quarter
    m[:4, dcm_index("左手首")] = True
    m[2:8, dcm_index("右手首")] = True
    t = on_screen_time([m[:5], m[5:]])
    assert isinstance(t, OnScreenTime)
    assert t.to_dict() == pytest.approx(
        {"face": 0.5, "left_hand": 4 / 12, "right_hand": 6 / 12, "any_hand": 8 / 12, "both_hands": 2 / 12}
    )
    assert on_screen_time([m], face_rule="all").face == pytest.approx(0.25)


def test_on_screen_time_from_a_camera_aimed_away(rng):
    joints = rng.normal(scale=0.5, size=(30, 60, 3)) + np.array([0.0, 10.0, 0.0])
    away = static_camera(30, eye=(0.0, 10.0, 40.0), target=(0.0, 10.0, 80.0), fov=40.0)
    t = on_screen_time([camera_visibility(*away, joints)])
    assert t.face == 0 and t.any_hand == 0


def test_on_screen_time_bad_inputs():
    with pytest.raises(ConfigError, match="masks: expected 60 DCM joints per frame, got 24"):
        on_screen_time([np.ones((3, 24))])
    with pytest.raises(ConfigError, match="face_rule: expected 'any' or 'all'"):
        on_screen_time([np.ones((3, 60))], face_rule="most")


# --------------------------------------------------------------------------------------------------
# jitter


def test_jitter_known_answers():
    n = 60
    k = np.arange(n, dtype=float)
    _, x, y, z, _ = static_camera(n)
    still = camera_jitter(np.zeros((n, 3)), x, y, z)
    assert still.eye == 0 and still.axes == 0 and still.samples == n - 3
    line = np.stack([0.25 * k, 0.5 * k**2, 0 * k], axis=1)  # constant velocity and acceleration: no jerk
    assert camera_jitter(line, x, y, z).eye == pytest.approx(0.0, abs=1e-6)
    cubic = np.stack([0.01 * k**3, 0 * k, 0 * k], axis=1)  # third difference 0.06 / frame³
    assert camera_jitter(cubic, x, y, z, fps=30.0).eye == pytest.approx((0.06 * 30**3) ** 2, rel=1e-9)


def test_jitter_of_noisy_axes_and_cut_exclusion(rng):
    eye, x, y, z, f = spliced([50], 120)
    smooth = camera_jitter(*spliced([], 120)[:4])
    with_cut = camera_jitter(eye, x, y, z)
    without = camera_jitter(eye, x, y, z, cut_frames=np.array([50]))
    assert with_cut.eye > 1e6 * max(smooth.eye, 1e-3)
    assert without.samples == 117 - 3  # samples 48, 49, 50 straddle the cut
    assert without.eye < 1e-3 * with_cut.eye
    noisy = camera_jitter(eye, x + rng.normal(scale=1e-3, size=x.shape), y, z, cut_frames=np.array([50]))
    assert noisy.axes > without.axes


def test_jitter_bad_inputs():
    _, x, y, z, _ = static_camera(3)
    with pytest.raises(ConfigError, match="eye: jerk needs at least 4 frames, got 3"):
        camera_jitter(np.zeros((3, 3)), x, y, z)
    _, x, y, z, _ = static_camera(10)
    with pytest.raises(ConfigError, match=r"cut_frames: cuts must lie in \[0, 8\]"):
        camera_jitter(np.zeros((10, 3)), x, y, z, cut_frames=np.array([9]))
    with pytest.raises(ConfigError, match="fps: expected a finite number > 0"):
        camera_jitter(np.zeros((10, 3)), x, y, z, fps=-1.0)
