"""Director building blocks: the framing solve, the MMD mapping, key fitting, cut planning, shot classification."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.convert.mmd_playback import sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director import FRAMING, SHOT_SIZES, DirectorConfig, Shot, classify_shots, shot_statistics
from choreocam.director.analysis import cut_starts, dancer_missing_rate, rule_of_180_violations
from choreocam.director.framing import camera_axes, line_of_action, mmd_channels, required_distance, solve_shot
from choreocam.director.keys import camera_motion, fit_keys
from choreocam.director.plan import choose_azimuth, plan_cuts
from choreocam.director.shots import resolve_body
from choreocam.formats.vmd import LINEAR_CURVE, VmdMotion
from choreocam.geometry.camera import mmd_camera_pose
from choreocam.geometry.interpolation import bezier_ease
from tests.director.dancers import FPS, beat_grid, rest_pose, synthetic_dance


def test_required_distance_of_a_centred_segment_is_half_height_over_tan():
    # a vertical segment of height 4 centred on C, camera looking along -z: D = 2 / (m t)
    pts = np.array([[[0.0, -2.0, 0.0], [0.0, 2.0, 0.0]]])
    x, y, z, _ = camera_axes(np.array([0.0]), np.array([0.0]))
    t = np.tan(np.radians(15.0))
    d = required_distance(pts, np.zeros((1, 3)), x, y, z, t, u=0.0, v=0.0, margin=0.8)
    assert d[0] == pytest.approx(2.0 / (0.8 * t))
    # placed at v = 0.2 the top needs more room: (2 - 0) / (t (0.8 - 0.2))
    d2 = required_distance(pts, np.zeros((1, 3)), x, y, z, t, u=0.0, v=0.2, margin=0.8)
    assert d2[0] == pytest.approx(2.0 / (t * 0.6))
    with pytest.raises(ConfigError, match="inside the margin"):
        required_distance(pts, np.zeros((1, 3)), x, y, z, t, u=0.9, v=0.0, margin=0.8)


def test_channels_replay_to_the_designed_camera_in_mmd_convention():
    rng = np.random.default_rng(1)
    yaw, pitch = rng.uniform(-180, 180, 20), rng.uniform(-30, 40, 20)
    aim, dist = rng.normal(size=(20, 3)) * 5, rng.uniform(5, 60, 20)
    ch = mmd_channels(aim, yaw, pitch, dist, np.full(20, 30.0))
    pose = mmd_camera_pose(ch[:, 6], ch[:, 0:3], ch[:, 3:6], convention="mmd")
    x, y, z, o = camera_axes(yaw, pitch)
    np.testing.assert_allclose(pose.eye, aim + dist[:, None] * o, atol=1e-9)
    for got, want in ((pose.x_axis, x), (pose.y_axis, y), (pose.z_axis, z)):
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_a_solved_shot_frames_the_standing_dancer_as_its_target_says():
    j = np.repeat(rest_pose()[None], 60, axis=0)
    body = resolve_body(j)
    for size in SHOT_SIZES:
        fr = FRAMING[size]
        cam = solve_shot(body, 0, 60, size=size, move="static", yaw=0.0, elevation=0.0, fov=30, thirds_sign=0.0,
                         fps=FPS, margin=0.85)
        assert np.allclose(cam.channels, cam.channels[0])  # static: nothing moves
        # the framed part's height fills `fill` of the frame (or less when containment needs more room)
        t = np.tan(np.radians(15.0))
        fill = (body.level("head_top")[0] - body.level(fr.bottom)[0]) / (2 * t * cam.distance[0])
        assert fill == pytest.approx(fr.fill, rel=1e-6) or fill < fr.fill
        assert fill > 0.5 * fr.fill


def test_fit_keys_recovers_one_eased_segment_and_splits_a_corner():
    n = 61
    x = np.linspace(0, 1, n)
    ch = np.zeros((n, 8))
    ch[:, 0] = 10.0 * bezier_ease(x, np.array([64, 64, 0, 127]))  # an ease-in-out curve on target X
    ch[:, 6] = -30.0
    fitted = fit_keys(ch, scale=np.ones(8), tolerance=0.05)
    assert fitted.index.tolist() == [0, n - 1]
    assert tuple(fitted.curves[0, 0]) == LINEAR_CURVE
    corner = np.zeros((n, 8))
    corner[:, 1] = np.minimum(x, 0.5) * 10  # rises, then holds: needs a key near the corner
    f2 = fit_keys(corner, scale=np.ones(8), tolerance=0.02)
    assert len(f2.index) >= 3 and np.all(np.diff(f2.index) >= 2)
    # the keys with their curves replay the corner within the tolerance
    motion = camera_motion(f2.index, corner[f2.index], f2.curves)
    track = sample_camera_track(motion, fps=FPS)
    assert np.abs(track.samples.target[:, 1] - corner[:, 1]).max() < 0.02 + 1e-5
    with pytest.raises(ConfigError, match="min_gap must be >= 2"):
        fit_keys(corner, scale=np.ones(8), tolerance=0.1, min_gap=1)
    with pytest.raises(ConfigError, match="distinct"):
        camera_motion(np.array([0, 0]), corner[:2], f2.curves[:2])


def test_plan_cuts_on_beats_with_minimum_length_and_phrase_preference():
    n = 3600
    b = beat_grid(n)
    cfg = DirectorConfig()
    starts = plan_cuts(n, beat_frames=b.beat_frames, downbeat_frames=b.downbeat_frames,
                       phrase_frames=np.array([0]), energy=np.full(n, 0.5), fps=FPS, config=cfg,
                       rng=np.random.default_rng(0))
    assert starts[0] == 0 and np.isin(starts[1:], b.beat_frames).all()
    lengths = np.diff(np.concatenate([starts, [n]]))
    assert lengths.min() >= cfg.min_shot_seconds * FPS
    assert abs(lengths.mean() / FPS - cfg.mean_shot_seconds) < 1.0
    assert np.isin(starts[1:], b.downbeat_frames).mean() > 0.7  # downbeats preferred
    with pytest.raises(ConfigError, match="no beats"):
        plan_cuts(n, beat_frames=np.zeros(0), downbeat_frames=np.zeros(0), phrase_frames=np.array([0]),
                  energy=np.zeros(n), fps=FPS, config=cfg, rng=np.random.default_rng(0))


def test_plan_cuts_keeps_cutting_after_the_song_ends():
    """A 120-s dance with a 60-s song: the edit goes on cutting on the continued beat grid (it used to hold one
    shot to the end), never longer than max_shot_seconds."""
    n = 3600
    b = beat_grid(n)
    song = b.beat_frames < 1800
    cfg = DirectorConfig()
    starts = plan_cuts(n, beat_frames=b.beat_frames[song], downbeat_frames=b.downbeat_frames[b.downbeat_frames < 1800],
                       phrase_frames=np.array([0]), energy=np.where(np.arange(n) < 1800, 0.5, 0.0), fps=FPS,
                       config=cfg, rng=np.random.default_rng(0))
    lengths = np.diff(np.concatenate([starts, [n]]))
    assert lengths.max() <= cfg.max_shot_seconds * FPS + 1
    late = starts[starts > 1900]
    assert late.size >= 3
    assert np.isin(late, b.beat_frames).mean() > 0.9  # on the song's pulse, continued (±0 frames on this grid)


def test_azimuth_respects_the_side_or_goes_frontal():
    cfg = DirectorConfig(neutral_probability=0.0)
    rng = np.random.default_rng(0)
    az = [choose_azimuth(1, config=cfg, rng=rng) for _ in range(50)]
    assert min(az) > cfg.neutral_degrees
    az = [choose_azimuth(-1, config=cfg, rng=rng) for _ in range(50)]
    assert max(az) < -cfg.neutral_degrees
    assert abs(choose_azimuth(1, config=cfg, rng=rng, force_neutral=True)) < cfg.neutral_degrees


def _shots_camera(body, sizes, length=60, yaws=None):
    frames, values, curves = [], [], []
    for k, size in enumerate(sizes):
        s = k * length
        yaw = 0.0 if yaws is None else yaws[k]
        cam = solve_shot(body, s, s + length, size=size, move="static", yaw=yaw, elevation=3.0, fov=28,
                         thirds_sign=0.0, fps=FPS, margin=0.85)
        frames += [s, s + length - 1]
        values += [cam.channels[0], cam.channels[-1]]
        curves += [np.tile(np.array(LINEAR_CURVE, np.uint8), (6, 1))] * 2
    return camera_motion(np.array(frames), np.array(values), np.array(curves))


def test_classify_shots_finds_the_sizes_the_solver_framed():
    n = 60 * len(SHOT_SIZES)
    j = np.repeat(rest_pose()[None], n, axis=0)
    motion = _shots_camera(resolve_body(j), SHOT_SIZES)
    track = sample_camera_track(motion, fps=FPS)
    shots = classify_shots(track, j, cut_starts(motion))
    assert [s.size for s in shots] == list(SHOT_SIZES)
    assert all(s.move == "static" for s in shots) and [s.start_frame for s in shots] == list(range(0, n, 60))
    stats = shot_statistics(motion, joints=j)
    assert stats["n_shots"] == 5 and stats["dancer_missing_rate"] == 0.0
    assert stats["shot_size_histogram"] == {k: 1 for k in SHOT_SIZES}
    assert dancer_missing_rate(track, j) == 0.0


def test_the_180_degree_check_sees_a_camera_jump_the_line():
    j = np.repeat(rest_pose()[None], 180, axis=0)
    body = resolve_body(j)
    assert np.allclose(line_of_action(body, fps=FPS), 0.0)  # the rest pose faces +z
    motion = _shots_camera(body, ("full", "medium", "full"), yaws=[50.0, -50.0, 0.0])
    track = sample_camera_track(motion, fps=FPS)
    assert rule_of_180_violations(track, j, cut_starts(motion)) == [60]  # +50 → −50 crosses; → 0 is neutral
    shots = classify_shots(track, j, cut_starts(motion))
    assert [s.side for s in shots] == [1, -1, 0]


def test_shot_statistics_of_plain_shots_and_bad_input():
    shots = [Shot(0, 90, "full", "static"), Shot(90, 150, "face", "follow"), Shot(150, 300, "full", "orbit")]
    stats = shot_statistics(shots, fps=FPS)
    assert stats["n_shots"] == 3 and stats["duration_seconds"] == 10.0
    assert stats["shots_per_minute"] == pytest.approx(18.0)
    assert stats["mean_shot_seconds"] == pytest.approx(10.0 / 3)
    assert stats["cut_frames"] == [90, 150] and stats["cut_times"] == [3.0, 5.0]
    assert stats["shot_size_histogram"]["full"] == 2 and stats["shot_size_fraction"]["face"] == pytest.approx(0.2)
    with pytest.raises(ConfigError, match="needs the dancer's joints"):
        shot_statistics(VmdMotion.new_camera())
    with pytest.raises(ConfigError, match="camera must be a DirectedCamera"):
        shot_statistics(42)


def test_resolve_body_facing_and_head_top():
    j = synthetic_dance(60, jumps=False, spin=False)
    body = resolve_body(j)
    assert body.height == pytest.approx(body.level("head_top")[0] - body.level("feet")[0], rel=0.05)
    assert (body.head_top[:, 1] > body.joint("頭")[:, 1]).all()
    assert body.facing()[0] @ np.array([0.0, 0.0, 1.0]) > 0.9
