"""music_features: frame-count rule, parity with direct librosa calls (dance.md §4.1, §4.2), chroma, silence."""

from __future__ import annotations

import librosa
import numpy as np
import pytest

from choreocam.audio.features import (
    BAILANDO438_LAYOUT,
    FACT35_LAYOUT,
    FEATURE_DIMS,
    feature_rate,
    frame_times,
    music_features,
    n_frames,
    onehot,
    resample_to_feature_rate,
)
from choreocam.cli.music import write_features
from choreocam.core.errors import ConfigError, UsageError
from tests.fixtures.audio_builders import chord, click_track, silence, white_noise, write_audio

#: The kinds computed with librosa here (jukebox has its own tests with a stand-in backbone).
LIBROSA_KINDS = {k: d for k, d in FEATURE_DIMS.items() if k != "jukebox"}

SR = 22050


def _mix(duration: float, *, sr: int = SR) -> np.ndarray:
    return click_track(120, sr=sr, duration=duration) + chord((0, 4, 7), sr=sr, duration=duration) + white_noise(
        sr=sr, duration=duration, amplitude=0.01)


@pytest.mark.parametrize(
    ("duration", "fps", "expected"),
    [(5.0, 30, 150), (5.0, 60, 300), (2.37, 30, 71), (1.0, 20, 20), (0.1, 30, 3), (0.0, 30, 0), (1 / 30, 30, 1),
     (1 / 30 - 1e-6, 30, 0), (0.57, 100, 57)],
)
def test_n_frames_counts_frames_starting_inside_the_audio(duration, fps, expected):
    assert n_frames(duration, fps) == expected


def test_frame_times_and_feature_rate():
    np.testing.assert_array_equal(frame_times(4, 30), np.arange(4) / 30)
    assert feature_rate(30) == 15360 and isinstance(feature_rate(30), int) and feature_rate(60) == 30720
    assert feature_rate(29.97) == pytest.approx(29.97 * 512)
    with pytest.raises(ConfigError, match=r"fps must be a frame rate in \(0, 240\]"):
        feature_rate(0)
    with pytest.raises(ConfigError, match="non-negative integer"):
        frame_times(-1, 30)


@pytest.mark.parametrize("fps", [20, 30, 60])
@pytest.mark.parametrize("duration", [1.0, 2.37, 5.0])
def test_row_count_is_n_frames_for_both_kinds(duration, fps):
    y = _mix(duration)
    for kind, dims in LIBROSA_KINDS.items():
        feats = music_features(y, sr=SR, fps=fps, kind=kind)
        assert feats.shape == (n_frames(len(y) / SR, fps), dims) and feats.dtype == np.float32
        assert np.isfinite(feats).all()


def _direct_fact35(y_f, sr_f, start_bpm):
    env = librosa.onset.onset_strength(y=y_f, sr=sr_f)
    mfcc = librosa.feature.mfcc(y=y_f, sr=sr_f, n_mfcc=20)
    chroma = librosa.feature.chroma_cens(y=y_f, sr=sr_f, hop_length=512, n_chroma=12)
    peaks = librosa.onset.onset_detect(onset_envelope=env, sr=sr_f, hop_length=512)
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=sr_f, hop_length=512, start_bpm=start_bpm, tightness=100)
    peak_hot = np.zeros_like(env)
    peak_hot[peaks] = 1.0
    beat_hot = np.zeros_like(env)
    beat_hot[beats] = 1.0
    return np.concatenate([env[:, None], mfcc.T, chroma.T, peak_hot[:, None], beat_hot[:, None]], axis=-1)


def _direct_bailando(y_f, sr_f):
    mel_db = librosa.power_to_db(librosa.feature.melspectrogram(y=y_f, sr=sr_f), ref=np.max)
    mfcc = librosa.feature.mfcc(S=mel_db)
    delta = librosa.feature.delta(mfcc, width=3)
    harmonic, percussive = librosa.effects.hpss(y_f)
    chroma = librosa.feature.chroma_cqt(y=harmonic, sr=sr_f, n_octaves=7 if sr_f == 30720 else 5)
    env = librosa.onset.onset_strength(y=percussive, aggregate=np.median, sr=sr_f)
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=sr_f)
    tempogram = librosa.feature.tempogram(onset_envelope=env, sr=sr_f)
    beat_hot = np.zeros_like(env)
    beat_hot[beats] = 1.0
    return np.concatenate([mfcc.T, delta.T, chroma.T, env[:, None], beat_hot[:, None], tempogram.T], axis=-1)


@pytest.mark.parametrize("fps", [30, 60])
def test_fact35_equals_direct_librosa_calls(fps):
    y = _mix(4.0)
    y_f, sr_f = resample_to_feature_rate(y, sr=SR, fps=fps)
    n = n_frames(len(y) / SR, fps)
    ref = _direct_fact35(y_f, sr_f, 100.0)
    assert ref.shape[0] == 1 + len(y_f) // 512 > n
    got = music_features(y, sr=SR, fps=fps, kind="fact35", start_bpm=100.0)
    np.testing.assert_array_equal(got, ref[:n].astype(np.float32))
    assert got[:, FACT35_LAYOUT["beat"]].sum() >= 6


@pytest.mark.parametrize("fps", [30, 60])
def test_bailando438_equals_direct_librosa_calls(fps):
    y = _mix(4.0)
    y_f, sr_f = resample_to_feature_rate(y, sr=SR, fps=fps)
    n = n_frames(len(y) / SR, fps)
    ref = _direct_bailando(y_f, sr_f)
    got = music_features(y, sr=SR, fps=fps, kind="bailando438")
    np.testing.assert_array_equal(got, ref[:n].astype(np.float32))
    assert got[:, 53].sum() >= 6 and BAILANDO438_LAYOUT["beat"] == slice(53, 54)


def test_features_at_the_feature_rate_are_not_resampled():
    y = _mix(2.0, sr=15360)
    y_f, sr_f = resample_to_feature_rate(y, sr=15360, fps=30)
    assert sr_f == 15360 and np.array_equal(y_f, y)


@pytest.mark.parametrize("pitch_classes", [(0, 4, 7), (9, 0, 4), (2, 6, 9)])
def test_sustained_chord_peaks_at_its_pitch_classes(pitch_classes):
    y = chord(pitch_classes, sr=SR, duration=3.0)
    fact = music_features(y, sr=SR, fps=30, kind="fact35")
    bail = music_features(y, sr=SR, fps=30, kind="bailando438")
    for table in (fact[:, FACT35_LAYOUT["chroma_cens"]], bail[:, BAILANDO438_LAYOUT["chroma_cqt"]]):
        mean = table[15:-15].mean(axis=0)
        assert set(np.argsort(mean)[-3:].tolist()) == set(pitch_classes)


@pytest.mark.parametrize("kind", sorted(LIBROSA_KINDS))
def test_silence_gives_finite_features_and_no_beats(kind):
    feats = music_features(silence(sr=SR, duration=3.0), sr=SR, fps=30, kind=kind)
    assert feats.shape == (90, FEATURE_DIMS[kind]) and np.isfinite(feats).all()
    layout = FACT35_LAYOUT if kind == "fact35" else BAILANDO438_LAYOUT
    assert feats[:, layout["beat"]].sum() == 0


def test_features_are_deterministic():
    y = _mix(2.0)
    for kind in LIBROSA_KINDS:
        a = music_features(y, sr=SR, fps=30, kind=kind)
        b = music_features(y.copy(), sr=SR, fps=30, kind=kind)
        np.testing.assert_array_equal(a, b)


def test_one_frame_of_audio_gives_one_row():
    y = white_noise(sr=15360, duration=512 / 15360)
    with pytest.warns(UserWarning):  # librosa: n_fft too large for the signal
        feats = music_features(y, sr=15360, fps=30, kind="fact35")
    assert feats.shape == (1, 35)


def test_bailando438_needs_three_frames():
    y = white_noise(sr=15360, duration=1535 / 15360)
    with pytest.raises(ConfigError, match=r"bailando438 features need at least 3 motion frames .*got 2"):
        music_features(y, sr=15360, fps=30, kind="bailando438")
    with pytest.warns(UserWarning):
        feats = music_features(white_noise(sr=15360, duration=0.1), sr=15360, fps=30, kind="bailando438")
    assert feats.shape == (3, 438)


def test_onehot_ignores_out_of_range_frames():
    np.testing.assert_array_equal(onehot(np.array([0, 2, 5, -1]), 4), [1, 0, 1, 0])


def test_bad_inputs():
    y = _mix(1.0)
    with pytest.raises(ConfigError, match=r"unknown music feature kind 'mel'.*'fact35'.*'jukebox'"):
        music_features(y, sr=SR, fps=30, kind="mel")
    with pytest.raises(ConfigError, match=r"mono samples of shape \(samples,\), got shape \(2, "):
        music_features(np.stack([y, y]), sr=SR, fps=30, kind="fact35")
    with pytest.raises(ConfigError, match="shorter than one motion frame at 30 fps"):
        music_features(y[:100], sr=SR, fps=30, kind="fact35")
    bad = y.copy()
    bad[10] = np.inf
    with pytest.raises(ConfigError, match="NaN or infinite"):
        music_features(bad, sr=SR, fps=30, kind="fact35")
    with pytest.raises(ConfigError, match="start_bpm must be a positive"):
        music_features(y, sr=SR, fps=30, kind="fact35", start_bpm=0)
    with pytest.raises(ConfigError, match=r"fps must be a frame rate in \(0, 240\]"):
        music_features(y, sr=SR, fps=-30, kind="fact35")
    with pytest.raises(ConfigError, match=r"fps must be a frame rate in \(0, 240\] frames per second, got 1000"):
        music_features(y, sr=SR, fps=1000, kind="fact35")  # 512 kHz audio: refused before any allocation
    with pytest.raises(ConfigError, match=r"fact35 features failed .* at 5 fps"):
        music_features(y, sr=SR, fps=5, kind="fact35")  # 2560 Hz: too low for a 7-octave chroma


def test_write_features_saves_an_npy_atomically(tmp_path):
    y = _mix(2.0)
    song = write_audio(tmp_path / "mBR3.wav", y, sr=SR)
    out = tmp_path / "feats.npy"
    line = write_features(song, out, kind="fact35", fps=30, start_bpm=None)
    assert line.startswith(f"wrote {out}: 60 frames × 35 fact35 features at 30 fps") and "prior 110 BPM" in line
    saved = np.load(out)
    assert saved.dtype == np.float32
    y30, sr30 = _load(song, 30)
    np.testing.assert_array_equal(saved, music_features(y30, sr=sr30, fps=30, kind="fact35", start_bpm=110))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["feats.npy", "mBR3.wav"]  # no temporary left


def _load(song, fps):
    from choreocam.audio.io import load_audio

    y, sr = load_audio(song, sr=feature_rate(fps))
    return y, sr


def test_write_features_refuses_bad_outputs(tmp_path):
    song = write_audio(tmp_path / "song.wav", _mix(1.0), sr=SR)
    with pytest.raises(UsageError, match=r"out\.txt: the output must be a \.npy file"):
        write_features(song, tmp_path / "out.txt", kind="fact35", fps=30, start_bpm=None)
    fake = tmp_path / "song.npy"
    fake.write_bytes(song.read_bytes())
    with pytest.raises(UsageError, match="would overwrite the input"):
        write_features(fake, fake, kind="fact35", fps=30, start_bpm=None)
    with pytest.raises(ConfigError, match="unknown music feature kind"):
        write_features(song, tmp_path / "x.npy", kind="mel", fps=30, start_bpm=None)
    assert not (tmp_path / "x.npy").exists()
