"""Music structure: phrase boundaries on a beat grid, the energy curve, loudness, offsetting beats."""

from __future__ import annotations

import numpy as np
import pytest

from choreocam.audio.beats import BeatInfo
from choreocam.audio.structure import (
    frame_loudness_db,
    music_structure,
    offset_beats,
    onset_energy,
    phrase_boundaries,
)
from choreocam.core.errors import ConfigError

FPS = 30.0


def grid(n: int, *, first: int = 6, period: int = 15, onset: np.ndarray | None = None) -> BeatInfo:
    frames = np.arange(first, n, period, dtype=np.int64)
    env = np.full(n, 0.5, np.float32) if onset is None else onset.astype(np.float32)
    return BeatInfo(beat_frames=frames, downbeat_frames=frames[::4], tempo=120.0, onset_strength=env, fps=FPS)


def test_phrases_every_eight_bars_from_the_first_downbeat():
    b = grid(3000)  # 120 BPM at 30 fps: a bar is 60 frames, a phrase 480
    assert phrase_boundaries(b).tolist() == [0, 6, 486, 966, 1446, 1926, 2406, 2886]
    assert phrase_boundaries(b, bars_per_phrase=4).tolist()[:4] == [0, 6, 246, 486]
    s = music_structure(b)
    assert s.phrase_index()[[0, 5, 6, 485, 486]].tolist() == [0, 0, 1, 1, 2]


def test_the_energy_curve_chooses_the_phrase_phase():
    n = 3000
    b = grid(n)
    energy = np.zeros(n)
    downs = b.downbeat_frames
    for k in range(3, len(downs), 16):  # loud sections start at downbeat 3, 19, ... (and last 8 bars)
        energy[downs[k]:downs[min(k + 8, len(downs) - 1)]] = 1.0
    got = phrase_boundaries(b, energy=energy)
    assert got.tolist()[:3] == [0, int(downs[3]), int(downs[11])]
    with pytest.raises(ConfigError, match=r"energy must have shape \(3000,\)"):
        phrase_boundaries(b, energy=np.zeros(5))


def test_energy_rises_where_the_signal_gets_louder():
    sr, n = 8000, 600
    t = np.arange(int(sr * n / FPS)) / sr
    y = np.sin(2 * np.pi * 220 * t) * np.where(t < 10.0, 0.02, 0.5)
    b = grid(n)
    e = onset_energy(b, y, sr=sr)
    assert e.shape == (n,) and e.dtype == np.float32 and e.min() >= 0 and e.max() <= 1
    assert e[:250].mean() < 0.4 and e[350:].mean() > 0.6
    # onset strength alone: louder onsets in the second half
    onset = np.where(np.arange(n) < 300, 1.0, 4.0)
    e2 = onset_energy(grid(n, onset=onset))
    assert e2[:250].mean() < 0.1 and e2[350:].mean() > 0.9


def test_frame_loudness_of_a_sine_is_its_rms_in_db():
    sr = 15360
    y = 0.5 * np.sin(2 * np.pi * 480 * np.arange(sr) / sr)  # whole periods per frame
    db = frame_loudness_db(y, sr=sr, fps=FPS, n_frames=30)
    np.testing.assert_allclose(db, 20 * np.log10(0.5 / np.sqrt(2)), atol=1e-6)
    assert frame_loudness_db(np.zeros(sr), sr=sr, fps=FPS, n_frames=3).tolist() == [-80.0] * 3
    with pytest.raises(ConfigError, match="mono"):
        frame_loudness_db(np.zeros((2, 10)), sr=sr, fps=FPS, n_frames=1)


def test_offset_beats_moves_beats_and_onsets_onto_the_motion_timeline():
    b = grid(300, onset=np.arange(300, dtype=np.float64))
    moved = offset_beats(b, 160, n_frames=400)
    assert moved.n_frames == 400
    assert moved.beat_frames[0] == 166 and moved.beat_frames.max() < 400
    assert moved.onset_strength[159] == 0 and moved.onset_strength[160] == 0 and moved.onset_strength[161] == 1
    early = offset_beats(b, -10)
    assert early.n_frames == 290 and early.beat_frames[0] == 11
    with pytest.raises(ConfigError, match="offset must be an integer"):
        offset_beats(b, 1.5)
    with pytest.raises(ConfigError, match="n_frames must be a positive integer"):
        offset_beats(b, 0, n_frames=0)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda b: onset_energy(b, smooth_seconds=0), "smooth_seconds must be a positive"),
        (lambda b: onset_energy(b, np.zeros(100)), "sr must be a positive sample rate"),
        (lambda b: onset_energy(b, loudness_weight=2.0), r"loudness_weight must be in \[0, 1\]"),
        (lambda b: onset_energy("beats"), "beats must be a BeatInfo"),
        (lambda b: phrase_boundaries(b, bars_per_phrase=0), "bars_per_phrase must be a positive integer"),
        (lambda b: onset_energy(b, np.full(100, np.nan), sr=100), "NaN"),
    ],
)
def test_bad_inputs_raise(call, match):
    with pytest.raises(ConfigError, match=match):
        call(grid(100))


def test_no_downbeats_is_one_phrase():
    b = BeatInfo(beat_frames=np.zeros(0, np.int64), downbeat_frames=np.zeros(0, np.int64), tempo=0.0,
                 onset_strength=np.zeros(50, np.float32), fps=FPS)
    assert phrase_boundaries(b).tolist() == [0]
    assert np.all(onset_energy(b) == 0)


def test_phrase_energy_known_answer():
    from choreocam.audio.structure import phrase_energy

    e = np.concatenate([np.full(10, 0.2), np.full(10, 0.6), np.full(5, 1.0)])
    assert np.allclose(phrase_energy([0, 10, 20, 25], e), [0.0, 0.5, 1.0])
    assert np.allclose(phrase_energy([0, 10, 20], np.ones(20)), [0.5, 0.5])
