"""Tests of choreocam.synth.smpl_dance: genre-styled procedural dances on the SMPL skeleton."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.audio.aistpp import AISTPP_GENRES, aistpp_music_bpm
from choreocam.core.errors import ConfigError
from choreocam.geometry.smpl import SMPL_REST_OFFSETS
from choreocam.synth.music import generate_song
from choreocam.synth.smpl_dance import (
    ANKLE_HEIGHT,
    GENRES,
    SMPL_MOVES,
    GenreStyle,
    generate_smpl_dance,
    genre_style,
    smpl_dance_for_song,
)

_TEST_DIGIT = {"BR": 0, "PO": 1, "LO": 2, "MH": 3, "LH": 4, "HO": 5, "WA": 0, "KR": 2, "JS": 3, "JB": 5}


def _grid(bpm: float, seconds: float) -> dict:
    beats = np.arange(0.0, seconds - 1e-9, 60.0 / bpm)
    return {"beat_times": beats, "downbeat_times": beats[::4],
            "sections": [(0.0, seconds / 2, 0.3), (seconds / 2, seconds, 0.8)], "duration_s": seconds}


def _dance(genre: str = "HO", seed: int = 0, fps: float = 60.0, seconds: float = 12.0, digit: int | None = None):
    d = _TEST_DIGIT[genre] if digit is None else digit
    return generate_smpl_dance(**_grid(aistpp_music_bpm(f"m{genre}{d}"), seconds), genre=genre, seed=seed, fps=fps)


def test_deterministic_per_seed_and_seed_matters() -> None:
    a, b, c = _dance(seed=3), _dance(seed=3), _dance(seed=4)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.trans, b.trans)
    np.testing.assert_array_equal(a.contacts, b.contacts)
    assert [m.name for m in a.moves] == [m.name for m in b.moves]
    assert not np.allclose(a.poses, c.poses)


def test_shapes_frames_and_flat_layout() -> None:
    d = _dance(fps=60.0, seconds=10.0)
    assert d.n_frames == 600 and d.poses.shape == (600, 24, 3) and d.trans.shape == (600, 3)
    assert d.smpl_poses.shape == (600, 72) and d.contacts.shape == (600, 2)
    np.testing.assert_array_equal(d.smpl_poses[:, 3:6], d.poses[:, 1])
    assert _dance(fps=20.0, seconds=10.0).n_frames == 200
    r = d.rotation_matrices()
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)


@pytest.mark.parametrize("genre", AISTPP_GENRES)
def test_finite_above_floor_and_planted_feet_do_not_slide(genre: str) -> None:
    d = _dance(genre, seed=1)
    j = d.joints()
    assert np.isfinite(j).all() and np.isfinite(d.poses).all()
    assert j[..., 1].min() > -0.01, "a joint went below the floor"
    assert j[:, [10, 11], 1].min() > -0.005
    ankles = j[:, [7, 8]]
    for side in range(2):
        planted = d.contacts[:-1, side]
        assert planted.mean() > 0.2, "a foot is hardly ever planted"
        step = np.linalg.norm(np.diff(ankles[:, side], axis=0), axis=-1)
        assert step[planted].max() < 1e-6, "a planted foot slides"
        np.testing.assert_allclose(ankles[d.contacts[:, side], side, 1], ANKLE_HEIGHT, atol=1e-6)


def test_feet_step_and_lift_somewhere() -> None:
    d = _dance("HO", seed=2)
    j = d.joints()
    assert (~d.contacts).any(axis=0).all()
    assert j[:, [7, 8], 1].max() > ANKLE_HEIGHT + 0.02


def test_base_pose_arms_retargeted_from_the_a_pose() -> None:
    """Arms raised 65° from MMD's A-pose base pose (and elbows unbent) are horizontal, along the T-pose bones."""
    still = GenreStyle("XX", "still", "pop", {"sway": 1.0}, intensity=1e-6, bounce=0.0, plie=0.0,
                       arms=(0.0, -8.0, 65.0), elbows=(0.0, -20.0, 0.0))
    d = generate_smpl_dance(**_grid(100.0, 6.0), genre=still, seed=0, fps=30.0)
    j = d.joints()[10]
    for shoulder, elbow, wrist in ((16, 18, 20), (17, 19, 21)):
        upper = (j[elbow] - j[shoulder]) / np.linalg.norm(j[elbow] - j[shoulder])
        rest = SMPL_REST_OFFSETS[elbow] / np.linalg.norm(SMPL_REST_OFFSETS[elbow])
        assert np.degrees(np.arccos(np.clip(upper @ rest, -1, 1))) < 1.0
        fore = (j[wrist] - j[elbow]) / np.linalg.norm(j[wrist] - j[elbow])
        rest_f = SMPL_REST_OFFSETS[wrist] / np.linalg.norm(SMPL_REST_OFFSETS[wrist])
        assert np.degrees(np.arccos(np.clip(fore @ rest_f, -1, 1))) < 1.0
    # the default base pose hangs the arms down and bends the elbows forwards
    d = _dance("MH")
    j = d.joints()
    assert (j[:, 20, 1] < j[:, 16, 1]).mean() > 0.8 and (j[:, 21, 1] < j[:, 17, 1]).mean() > 0.8
    assert np.median(j[:, 4, 2] - j[:, 7, 2]) > 0.0, "knees should bend forwards"


def _speed_minima(d) -> np.ndarray:
    j = d.joints()
    speed = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(axis=1)
    speed = np.convolve(speed, np.ones(3) / 3, mode="same")
    return np.nonzero((speed[1:-1] < speed[:-2]) & (speed[1:-1] <= speed[2:]))[0] + 1


def _alignment(minima: np.ndarray, beats: np.ndarray, sigma: float) -> float:
    d = np.abs(minima[:, None] - beats[None, :]).min(axis=1)
    return float(np.mean(np.exp(-(d ** 2) / (2 * sigma ** 2))))


@pytest.mark.parametrize("genre", ["BR", "HO", "PO", "JB"])
def test_joint_speed_minima_fall_on_beats(genre: str) -> None:
    bpm = aistpp_music_bpm(f"m{genre}{_TEST_DIGIT[genre]}")
    d = generate_smpl_dance(**_grid(bpm, 16.0), genre=genre, seed=5, fps=60.0)
    minima = _speed_minima(d)
    beat = 60.0 * 60.0 / bpm  # frames per beat
    on = _alignment(minima, d.beat_frames.astype(float), sigma=3.0)
    off = _alignment(minima, d.beat_frames + 0.25 * beat, sigma=3.0)  # quarter-beat shifted grid
    assert on > 0.3 and on > 2.0 * off, (on, off)  # minima also fall on half beats (poses there)


def _features(d) -> np.ndarray:
    j = d.joints()
    v = np.linalg.norm(np.diff(j, axis=0), axis=-1) * d.fps  # (F-1, 24) m/s
    pelvis_y = d.trans[:, 1]
    wrist = j[:, [20, 21], 1] - j[:, [16, 17], 1]
    trunk = j[:, 12] - j[:, 0]
    lean = trunk[:, 2] / np.linalg.norm(trunk, axis=1)
    elbow = np.linalg.norm(j[:, 20] - j[:, 16], axis=1)
    spec = np.abs(np.fft.rfft(v.mean(axis=1) - v.mean()))
    freqs = np.fft.rfftfreq(v.shape[0], 1.0 / d.fps)
    band = (freqs > 0.8) & (freqs < 5.0)
    tempo = freqs[band][np.argmax(spec[band])]
    return np.array([v.mean(), v.std(), v[:, [20, 21]].mean(), v[:, [7, 8]].mean(), pelvis_y.mean(),
                     pelvis_y.std(), wrist.mean(), lean.mean(), elbow.mean(), d.contacts.mean(), tempo])


def test_genres_are_separable_by_a_nearest_centroid_classifier() -> None:
    x_tr, y_tr, x_te, y_te = [], [], [], []
    for gi, g in enumerate(AISTPP_GENRES):
        for seed in range(4):
            digit = (_TEST_DIGIT[g] + seed) % 6
            f = _features(_dance(g, seed=100 + seed, fps=20.0, seconds=12.0, digit=digit))
            (x_tr if seed < 2 else x_te).append(f)
            (y_tr if seed < 2 else y_te).append(gi)
    x_tr, x_te, y_tr, y_te = np.array(x_tr), np.array(x_te), np.array(y_tr), np.array(y_te)
    mu, sd = x_tr.mean(0), x_tr.std(0) + 1e-9
    z_tr, z_te = (x_tr - mu) / sd, (x_te - mu) / sd
    centroids = np.stack([z_tr[y_tr == k].mean(0) for k in range(len(AISTPP_GENRES))])
    pred = np.argmin(((z_te[:, None] - centroids[None]) ** 2).sum(-1), axis=1)
    acc = float((pred == y_te).mean())
    assert acc >= 0.5, f"nearest-centroid accuracy {acc:.2f} (chance 0.10)"


def test_move_vocabularies_differ_between_genres() -> None:
    hist = {}
    for g in ("BR", "WA", "KR", "JB"):
        names = [m.name for s in range(3) for m in _dance(g, seed=s, fps=20.0, seconds=20.0).moves]
        hist[g] = max(set(names), key=names.count)
        assert set(names) <= set(GENRES[g].weights)
    assert len(set(hist.values())) == 4, hist
    assert {m.name for m in SMPL_MOVES} >= {w for g in GENRES.values() for w in g.weights}


def test_dance_for_song_follows_the_song() -> None:
    song = generate_song(duration_s=7.0, seed=2, style="house", bpm=120.0, sr=16000)
    d = smpl_dance_for_song(song, genre="gHO", seed=1, fps=30.0)
    assert d.n_frames == 210 and d.genre == "HO"
    np.testing.assert_array_equal(d.beat_frames, np.floor(song.beat_times * 30 + 0.5).astype(int))
    cut = smpl_dance_for_song(song, genre="HO", seed=1, fps=30.0, duration_s=5.0)
    assert cut.n_frames == 150
    np.testing.assert_array_equal(cut.poses, d.poses[:150])
    assert all(m.start_frame < 150 for m in cut.moves)
    assert d.moves[0].start_frame == 0
    assert all(a.end_frame == b.start_frame for a, b in zip(d.moves[:-1], d.moves[1:], strict=True))


def test_genre_style_lookup() -> None:
    assert genre_style("gKR") is GENRES["KR"] and genre_style("KR") is GENRES["KR"]
    assert tuple(GENRES) == AISTPP_GENRES
    with pytest.raises(ConfigError, match="unknown genre 'XX'"):
        genre_style("XX")


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"genre": "gXY"}, "unknown genre"),
    ({"fps": 0.0}, r"fps = 0\.0: expected a positive"),
    ({"duration_s": -1.0}, "duration_s = -1.0"),
    ({"seed": -2}, "seed = -2"),
    ({"beat_times": [0.0, 1.0, 0.5]}, "strictly increasing"),
    ({"beat_times": [0.0, 0.05, 0.1]}, "at least 0.1333 s apart"),
    ({"sections": []}, "sections is empty"),
    ({"downbeat_times": [0.3]}, "not on a beat"),
])
def test_bad_inputs_raise_config_error(kwargs: dict, match: str) -> None:
    args = {**_grid(120.0, 4.0), "genre": "PO", "seed": 0, "fps": 60.0, **kwargs}
    with pytest.raises(ConfigError, match=match):
        generate_smpl_dance(**args)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"weights": {"moonwalk": 1.0}}, "unknown moves"),
    ({"weights": {"sway": 0.0}}, "positive numbers"),
    ({"music_style": "polka"}, "music_style 'polka'"),
    ({"ease": 1.0}, r"ease = 1\.0"),
    ({"time_scale": 3}, "time_scale must be 1 or 2"),
])
def test_bad_genre_styles_raise_config_error(kwargs: dict, match: str) -> None:
    args = {"code": "XX", "name": "x", "music_style": "pop", "weights": {"sway": 1.0}, **kwargs}
    with pytest.raises(ConfigError, match=match):
        GenreStyle(**args)


def test_song_argument_checked() -> None:
    with pytest.raises(ConfigError, match="expected a choreocam.synth.music.Song"):
        smpl_dance_for_song(object(), genre="BR", seed=0)
    song = generate_song(duration_s=4.0, seed=0, style="pop", bpm=120.0, sr=8000)
    with pytest.raises(ConfigError, match=r"duration_s = 9\.0"):
        smpl_dance_for_song(song, genre="BR", seed=0, duration_s=9.0)
