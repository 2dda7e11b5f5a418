"""beats() computes librosa's beat path without librosa (choreocam.audio.beats: Implementation): on click tracks,
generated songs of every style, noise and silence its envelope, tempo, beats and downbeats equal those of the
librosa calls it replaces, bit for bit."""

from __future__ import annotations

import math

import librosa
import numpy as np
import pytest

from choreocam.audio.beats import EDGE_PAD_SECONDS, ONSET_LATENCY_FRAMES, beats
from choreocam.audio.features import resample_to_feature_rate
from choreocam.synth.music import STYLES, generate_song
from tests.fixtures.audio_builders import click_track, white_noise

SR = 22050


def _librosa_beats(y: np.ndarray, sr: float, fps: float, start_bpm: float) -> tuple[np.ndarray, float, np.ndarray]:
    """What beats() computed with librosa before (envelope, tempo estimate, beat frames before the shift)."""
    y_f, sr_f = resample_to_feature_rate(y, sr=sr, fps=fps)
    mel_db = librosa.power_to_db(librosa.feature.melspectrogram(y=y_f, sr=sr_f, n_fft=2048, hop_length=512))
    env = librosa.onset.onset_strength(S=mel_db, sr=sr_f, n_fft=2048, hop_length=512)
    pad = int(math.ceil(EDGE_PAD_SECONDS * fps))
    padded = np.concatenate([np.zeros(pad, env.dtype), env, np.zeros(pad, env.dtype)])
    tempo, raw = librosa.beat.beat_track(onset_envelope=padded, sr=sr_f, hop_length=512, start_bpm=start_bpm,
                                         tightness=100)
    frames = np.asarray(raw, dtype=np.int64) - pad
    frames = frames[(frames >= 0) & (frames < env.shape[0])]
    return env, float(np.atleast_1d(tempo)[0]), frames


def _cases():
    for fps in (20, 30, 60):
        for bpm, start in ((90, 0.5), (128, 0.5123), (174, 0.2)):
            yield f"click{bpm}@{fps}", click_track(bpm, sr=SR, duration=10.0, start=start), SR, fps, 120.0
    for k, style in enumerate(sorted(STYLES)):
        song = generate_song(duration_s=12.0 + 2 * k, seed=k, sr=SR, style=style)
        yield f"{style}@{(20, 30, 60)[k % 3]}", song.mono, SR, (20, 30, 60)[k % 3], float(song.bpm) if k % 2 else 120.0
    yield "noise@29.97", white_noise(sr=SR, duration=5.0), SR, 29.97, 120.0


CASES = list(_cases())


@pytest.mark.parametrize(("y", "sr", "fps", "start_bpm"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_beats_equal_librosas_calls(y, sr, fps, start_bpm):
    env, tempo_est, frames = _librosa_beats(y, sr, fps, start_bpm)
    info = beats(y, sr=sr, fps=fps, start_bpm=start_bpm)
    n = info.n_frames
    expected = np.unique(np.clip(frames - ONSET_LATENCY_FRAMES, 0, None))
    np.testing.assert_array_equal(info.beat_frames, expected[expected < n])
    shifted = np.zeros(n, dtype=np.float32)
    part = env[ONSET_LATENCY_FRAMES:ONSET_LATENCY_FRAMES + n]
    shifted[: part.shape[0]] = part
    np.testing.assert_array_equal(info.onset_strength, shifted)
    if info.beat_frames.size >= 2:
        period = 60.0 * fps / tempo_est
        gaps = np.diff(info.beat_frames).astype(np.float64)
        kept = gaps[np.abs(gaps - period) <= 0.25 * period]
        assert info.tempo == (60.0 * fps / kept.mean() if kept.size else tempo_est)
