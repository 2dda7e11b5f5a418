"""The director's camera work on synthetic dancers: heads in close shots, varied cuts, varied moves, long shots."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.director import TIGHT_SIZES, DirectorConfig, direct_camera
from choreocam.director.framing import camera_axes, required_distance
from choreocam.director.plan import (
    MAX_AZIMUTH,
    allowed_azimuths,
    choose_move,
    face_azimuth,
    face_view,
    shot_bars,
)
from choreocam.director.shots import HEAD_TOP_STATURE, resolve_body
from choreocam.geometry.camera import project_points
from tests.director.dancers import FPS, beat_grid, rest_pose, synthetic_dance

N = 2700  # a minute and a half: a quiet half, then a loud one


@pytest.fixture(scope="module")
def dance() -> np.ndarray:
    return synthetic_dance(N)


@pytest.fixture(scope="module")
def beats():
    return beat_grid(N)


def head_uv(cam, dance: np.ndarray) -> np.ndarray:
    """(F, 3, 2) 16:9 image coordinates of the head top and both eyes."""
    body = resolve_body(dance)
    pts = np.concatenate([body.head_top[:, None], body.joints[:, [body.index["左目"], body.index["右目"]]]], axis=1)
    uv, depth = project_points(pts, cam.track.pose, np.asarray(cam.track.samples.fov), aspect=16 / 9)
    assert (depth > 0).all()
    return uv


def tight_frames(cam) -> np.ndarray:
    mask = np.zeros(cam.n_frames, bool)
    for s in cam.shots:
        if s.size in TIGHT_SIZES:
            mask[s.start_frame:s.end_frame] = True
    return mask


@pytest.mark.parametrize("seed", [0, 1])
def test_close_shots_never_cut_the_head_even_through_jumps_and_spins(dance, beats, seed):
    cfg = DirectorConfig(seed=seed, size_mix=(0.05, 0.15, 0.3, 0.3, 0.2))  # mostly tight shots
    cam = direct_camera(dance, beats=beats, config=cfg)
    tight = tight_frames(cam)
    assert tight.mean() > 0.4
    uv = head_uv(cam, dance)[tight]
    inside = (np.abs(uv) <= 1.0).all(axis=(1, 2))
    assert inside.mean() >= 0.99
    assert (uv[:, 0, 1] < 0.95).mean() >= 0.95  # headroom above the head top
    eyes_v = uv[:, 1:, 1].mean(axis=1)
    assert 0.0 < float(np.median(eyes_v)) < 0.6  # the eyes sit above the centre, not at the top edge


def test_the_head_top_is_estimated_for_big_heads_and_follows_a_bow():
    rest = rest_pose()
    body = resolve_body(np.repeat(rest[None], 2, axis=0))
    eyes = body.eyes()[0]
    # the neck → eyes lean is removed: the head top is straight above the eyes, by the MMD head size
    np.testing.assert_allclose(body.head_top[0, [0, 2]], eyes[[0, 2]], atol=1e-6)
    eye_height = eyes[1] - body.level("feet")[0]
    assert body.head_top[0, 1] - eyes[1] == pytest.approx(HEAD_TOP_STATURE * eye_height, rel=1e-6)
    assert body.crown.shape == (2, 6, 3) and np.allclose(body.crown[:, 0], body.head_top)
    assert body.head_centre[0, 1] - body.head_radius < eyes[1] < body.head_top[0, 1]
    # a dancer who bows (the head tipped 60 degrees forward about the eyes' axis): the head top comes forward
    j = np.repeat(rest[None], 40, axis=0)
    head = [i for i in range(j.shape[1]) if i in (body.index["頭"], body.index["左目"], body.index["右目"])]
    pivot = j[0, body.index["首"]]
    a = np.radians(60.0)
    rot = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])  # +y toward +z (forward)
    j[30:, head] = pivot + (j[30:, head] - pivot) @ rot.T
    bowed = resolve_body(j)
    assert bowed.head_top[35, 2] - bowed.eyes()[35, 2] > 0.5 * (bowed.head_top[0, 1] - bowed.eyes()[0, 1])
    with pytest.raises(ConfigError, match="camera axes for the 40 frames"):
        bowed.head_sphere(np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ConfigError, match="part must be 'body' or 'head'"):
        bowed.facing(part="feet")


def test_cut_lengths_vary_like_an_editors_shorter_when_loud(dance, beats):
    bar = 60  # 120 BPM at 30 fps
    for seed in (0, 1, 2):
        cam = direct_camera(dance, beats=beats, config=DirectorConfig(seed=seed))
        lengths = np.array([s.n_frames for s in cam.shots], dtype=np.float64)
        assert lengths.std() / lengths.mean() >= 0.3
        assert lengths.min() >= cam.config.min_shot_seconds * FPS
        assert np.abs(cam.cuts[:, None] - beats.beat_frames[None]).min(axis=1).max() <= 1
        assert len(set(np.round(lengths / bar).tolist())) >= 3  # 1, 2, 3, 4 bars, phrases
        quiet = lengths[[s.end_frame <= N // 2 for s in cam.shots]]
        loud = lengths[[s.start_frame >= N // 2 for s in cam.shots]]
        assert loud.mean() < quiet.mean()
    other = direct_camera(dance, beats=beats, config=DirectorConfig(seed=5))
    assert not np.array_equal(other.cuts, cam.cuts)  # the edit changes with the seed


def test_no_move_takes_more_than_its_share_and_long_shots_show_the_dancer(dance, beats):
    for seed in (0, 3):
        cam = direct_camera(dance, beats=beats, config=DirectorConfig(seed=seed))
        moves = Counter(s.move for s in cam.shots)
        assert max(moves.values()) <= 0.4 * len(cam.shots), moves
        assert len(moves) >= 4
    wide = direct_camera(dance, beats=beats, config=DirectorConfig(size_mix=(0.5, 0.3, 0.1, 0.05, 0.05)))
    body = resolve_body(dance)
    pts = np.concatenate([body.dancer, body.head_top[:, None]], axis=1)
    uv, _ = project_points(pts, wide.track.pose, np.asarray(wide.track.samples.fov))
    height = (uv[..., 1].max(axis=1) - uv[..., 1].min(axis=1)) / 2.0  # fraction of the frame height
    long_frames = np.concatenate([np.arange(s.start_frame, s.end_frame) for s in wide.shots if s.size == "long"])
    assert long_frames.size > 300
    assert height[long_frames].mean() >= 0.3


def test_shot_bars_keep_the_mean_and_spread_it():
    choices = (1, 2, 3, 4, 8)
    for target in (1.3, 2.0, 3.1):
        p = shot_bars(target, spread=0.5, choices=choices)
        assert p.sum() == pytest.approx(1.0) and (p > 0).all()
        assert float(p @ np.array(choices)) == pytest.approx(target, abs=1e-3)
    assert shot_bars(2.0, spread=0.2, choices=choices).max() > shot_bars(2.0, spread=0.8, choices=choices).max()
    quiet = shot_bars(2.5, spread=0.5, choices=choices, long_bonus=0.15)
    assert quiet[-1] > shot_bars(2.5, spread=0.5, choices=choices)[-1]
    assert float(quiet @ np.array(choices)) == pytest.approx(2.5, abs=1e-3)
    with pytest.raises(ConfigError, match="target_bars must be a positive"):
        shot_bars(0.0, spread=0.5, choices=choices)
    with pytest.raises(ConfigError, match="long_bonus must be a non-negative"):
        shot_bars(2.0, spread=0.5, choices=choices, long_bonus=-1.0)


def test_tight_shots_aim_at_the_face():
    assert face_view(np.array([0.0, 50.0, 80.0, 120.0]), 0.0).tolist() == [1.0, 1.0, 0.5, 0.0]
    cfg = DirectorConfig()
    # the head faces 70 degrees to the dancer's left of the line of action for the whole shot
    az, score = face_azimuth(-40.0, 0, heading=0.0, head_heading=np.full(60, 70.0), yaw_offsets=np.zeros(60),
                             size="closeup", config=cfg)
    assert az > 0 and score == 1.0
    # on side −1 (the 180-degree rule) the camera stays on the right or frontal
    az, _ = face_azimuth(-40.0, -1, heading=0.0, head_heading=np.full(60, 70.0), yaw_offsets=np.zeros(60),
                         size="closeup", config=cfg)
    assert az <= cfg.neutral_degrees / 3.0
    allowed = allowed_azimuths(1, size="face", config=cfg)
    assert allowed.max() <= MAX_AZIMUTH["face"] and allowed.min() >= -cfg.neutral_degrees / 3.0


def test_choose_move_balances_the_edit_and_respects_exclusions():
    cfg = DirectorConfig()
    rng = np.random.default_rng(0)
    counts = {"static": 0, "dolly_in": 0, "dolly_out": 0, "orbit": 0, "crane": 0, "follow": 10}
    drawn = Counter(choose_move("medium", 0.5, 0.0, config=cfg, rng=rng, counts=counts).move for _ in range(200))
    assert drawn["follow"] == 0 and len(drawn) >= 4
    drawn = Counter(choose_move("face", 0.5, 0.0, config=cfg, rng=rng, exclude={"static", "dolly_in"}).move
                    for _ in range(20))
    assert set(drawn) == {"follow"}
    long = [choose_move("long", 1.0, 10.0, config=DirectorConfig(motion_intensity=1.0), rng=rng) for _ in range(200)]
    assert max(p.dolly_ratio for p in long) <= 1.2  # a long shot never starts far too wide


def test_required_distance_with_a_wider_horizontal_margin():
    pts = np.array([[[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]])  # 6 wide, no height
    x, y, z, _ = camera_axes(np.array([0.0]), np.array([0.0]))
    t = np.tan(np.radians(15.0))
    square = required_distance(pts, np.zeros((1, 3)), x, y, z, t, u=0.0, v=0.0, margin=0.8)
    wide = required_distance(pts, np.zeros((1, 3)), x, y, z, t, u=0.0, v=0.0, margin=0.8, margin_x=0.8 * 16 / 9)
    assert square[0] == pytest.approx(3.0 / (0.8 * t)) and wide[0] == pytest.approx(square[0] * 9 / 16)


@pytest.mark.parametrize(("kw", "match"), [
    ({"shot_length_spread": 0.0}, r"shot_length_spread must be in \(0.0, 3.0\]"),
    ({"max_move_share": 0.0}, r"max_move_share must be in \(0.0, 1.0\]"),
])
def test_bad_editing_knobs_raise(kw, match):
    with pytest.raises(ConfigError, match=match):
        DirectorConfig(**kw)
