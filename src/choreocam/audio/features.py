"""Music features with one row per motion frame: FACT-style 35-d and Bailando 438-d (dance.md §4.1, §4.2).

Alignment rule (used by every module that pairs audio with motion, camera or feature frames):

* Motion frame ``k`` of a sequence at ``fps`` frames per second starts at time ``k / fps`` seconds of
  the audio (sample 0 is time 0).
* A clip of ``duration`` seconds has ``n_frames(duration, fps) = floor(duration * fps + 1e-9)``
  frames: exactly the frames whose start time lies inside the audio, ``0 <= k / fps < duration``
  (the ``1e-9`` only absorbs floating-point error, so 5 s at 30 fps is 150 frames, not 149). A 5-s
  slice therefore has 150 frames at 30 fps and 300 at 60 fps, as in EDGE and Bailando; a window of
  ``w`` frames starting at frame ``s`` covers audio ``[s / fps, (s + w) / fps)``, so motion windows,
  camera windows and feature windows cut from the same song line up frame for frame.
* Features are computed at the sample rate ``feature_rate(fps) = fps * 512`` with hop 512, so one
  feature frame is one motion frame. librosa's analysis (``center=True``) centres frame ``k`` on
  sample ``512 * k``, i.e. on time ``k / fps``, and yields ``1 + len(y) // 512`` frames, one
  more than :func:`n_frames`. :func:`music_features` computes every librosa feature on the whole
  resampled signal, exactly as the reference scripts do, and then keeps the first ``n_frames`` rows
  (the extra trailing frame starts at or after the end of the audio). Padding is never needed with
  ``center=True``; if it ever were, the last row would be repeated.

The librosa calls and their parameters follow the spec exactly; column layouts are named in
:data:`FACT35_LAYOUT` and :data:`BAILANDO438_LAYOUT`.
"""

from __future__ import annotations

import math

import librosa
import numpy as np

from choreocam.audio.io import resample
from choreocam.core.errors import ConfigError
from choreocam.core.limits import MAX_FPS

__all__ = [
    "BAILANDO438_LAYOUT",
    "DEFAULT_START_BPM",
    "FACT35_LAYOUT",
    "FEATURE_DIMS",
    "HOP_LENGTH",
    "MIN_FRAMES",
    "check_kind",
    "feature_rate",
    "frame_times",
    "music_features",
    "n_frames",
    "onehot",
    "resample_to_feature_rate",
]

#: Hop between feature frames, in samples at :func:`feature_rate` (one hop = one motion frame).
HOP_LENGTH = 512
#: Width of each feature kind (``"jukebox"`` needs jukemirlib and local weights: :mod:`choreocam.audio.jukebox`).
FEATURE_DIMS = {"fact35": 35, "bailando438": 438, "jukebox": 4800}
#: Tempo prior of librosa's beat tracker when no ``start_bpm`` is given (librosa's own default).
DEFAULT_START_BPM = 120.0
#: Fewest motion frames each kind can be computed on (librosa's ΔMFCC and CQT fail on shorter audio).
MIN_FRAMES = {"fact35": 1, "bailando438": 3, "jukebox": 1}
#: Sample rate at which Bailando asks ``chroma_cqt`` for 7 octaves instead of 5 (60 fps × 512).
_BAILANDO_7_OCTAVE_SR = 30720

#: Columns of the 35-d FACT/EDGE "baseline" features, in order (dance.md §4.1).
FACT35_LAYOUT = {
    "onset_envelope": slice(0, 1),
    "mfcc": slice(1, 21),
    "chroma_cens": slice(21, 33),
    "onset_peak": slice(33, 34),
    "beat": slice(34, 35),
}
#: Columns of the 438-d Bailando features, in order (dance.md §4.2); BAS reads ``beat`` (column 53).
BAILANDO438_LAYOUT = {
    "mfcc": slice(0, 20),
    "mfcc_delta": slice(20, 40),
    "chroma_cqt": slice(40, 52),
    "onset_envelope": slice(52, 53),
    "beat": slice(53, 54),
    "tempogram": slice(54, 438),
}


def feature_rate(fps: float) -> float:
    """Sample rate at which one hop of 512 samples is one motion frame: ``fps * 512`` Hz.

    Returns an ``int`` when ``fps * 512`` is integral (30 fps → 15360, 60 fps → 30720).

    Raises:
        ConfigError: ``fps`` is not a positive finite number.
    """
    _check_fps(fps)
    rate = float(fps) * HOP_LENGTH
    return int(rate) if rate.is_integer() else rate


def n_frames(duration_seconds: float, fps: float) -> int:
    """Number of motion frames in ``duration_seconds`` of audio: ``floor(duration * fps + 1e-9)``.

    These are the frames ``k`` whose start time ``k / fps`` lies inside ``[0, duration)``; see the
    module docstring for why every window and feature array uses this rule.

    Raises:
        ConfigError: ``fps`` is not positive or ``duration_seconds`` is negative or not finite.
    """
    _check_fps(fps)
    if not (math.isfinite(duration_seconds) and duration_seconds >= 0):
        raise ConfigError(f"duration must be a finite number of seconds >= 0, got {duration_seconds!r}")
    return int(math.floor(duration_seconds * fps + 1e-9))


def frame_times(n: int, fps: float) -> np.ndarray:
    """Start times ``k / fps`` (seconds, float64) of motion frames ``k = 0 … n - 1``.

    Raises:
        ConfigError: ``n`` is negative or ``fps`` is not positive.
    """
    _check_fps(fps)
    if int(n) != n or n < 0:
        raise ConfigError(f"frame count must be a non-negative integer, got {n!r}")
    return np.arange(int(n), dtype=np.float64) / float(fps)


def check_kind(kind: str) -> int:
    """Return the width of feature ``kind``.

    Raises:
        ConfigError: unknown kind; the message lists the kinds available.
    """
    if kind not in FEATURE_DIMS:
        kinds = ", ".join(f"{k!r} ({d}-d)" for k, d in FEATURE_DIMS.items())
        raise ConfigError(f"unknown music feature kind {kind!r}; available: {kinds}")
    return FEATURE_DIMS[kind]


def resample_to_feature_rate(y: np.ndarray, *, sr: float, fps: float) -> tuple[np.ndarray, float]:
    """Validate mono samples and resample them (soxr "HQ") to :func:`feature_rate` ``(fps)``.

    Args:
        y: mono samples, shape ``(samples,)``, finite.
        sr: the rate of ``y`` in Hz.
        fps: motion frame rate.

    Returns:
        ``(y_f, sr_f)``: float32 samples at ``sr_f = fps * 512`` (``y`` converted to float32, not
        resampled, when ``sr`` already equals it) and that rate.

    Raises:
        ConfigError: ``y`` is not 1-D, holds non-finite values, is shorter than one motion frame,
            or ``sr``/``fps`` is not positive.
    """
    sr_f = feature_rate(fps)
    if not (math.isfinite(sr) and sr > 0):
        raise ConfigError(f"sample rate sr must be a positive number of Hz, got {sr!r}")
    y = np.asarray(y)
    if y.ndim != 1:
        raise ConfigError(
            f"music features need mono samples of shape (samples,), got shape {y.shape}; load with mono=True"
        )
    if not np.issubdtype(y.dtype, np.floating):
        raise ConfigError(f"music samples must be floating point, got dtype {y.dtype}")
    if n_frames(len(y) / sr, fps) < 1:
        raise ConfigError(
            f"audio of {len(y)} samples ({len(y) / sr:.4f} s at {sr:g} Hz) is shorter than one motion frame "
            f"at {fps:g} fps ({1 / fps:.4f} s)"
        )
    if not np.isfinite(y).all():
        raise ConfigError("music samples contain NaN or infinite values")
    y = np.ascontiguousarray(y, dtype=np.float32)
    return resample(y, orig_sr=sr, target_sr=sr_f), sr_f


def music_features(
    y: np.ndarray,
    *,
    sr: float,
    fps: float,
    kind: str,
    start_bpm: float | None = None,
    jukebox_weights: str | None = None,
    jukebox_backbone: object | None = None,
) -> np.ndarray:
    """Music features with exactly one row per motion frame.

    ``y`` is resampled to ``fps * 512`` Hz (if ``sr`` differs) and every librosa feature is computed
    with hop 512 on the whole signal, then trimmed to ``n_frames(len(y) / sr, fps)`` rows (module
    docstring). Deterministic.

    Args:
        y: mono samples, shape ``(samples,)``.
        sr: the rate of ``y`` in Hz.
        fps: motion frame rate (EDGE 30, FACT and Bailando 60).
        kind: ``"fact35"`` (dance.md §4.1: onset envelope, 20 MFCC, 12 chroma CENS, onset-peak
            one-hot, beat one-hot; layout :data:`FACT35_LAYOUT`) or ``"bailando438"`` (§4.2: 20
            MFCC of the max-referenced mel dB, 20 ΔMFCC, 12 chroma CQT of the harmonic part, median
            onset envelope of the percussive part, beat one-hot at column 53, 384 tempogram;
            layout :data:`BAILANDO438_LAYOUT`).
        jukebox_weights, jukebox_backbone: for ``kind="jukebox"`` only (4800-d, dance.md §4.3): the
            local folder of the Jukebox weights, or a backbone callable; see
            :func:`choreocam.audio.jukebox.jukebox_features`.
        start_bpm: tempo prior of the beat tracker in BPM. ``None`` means librosa's default, 120
            (:data:`DEFAULT_START_BPM`), which is what Bailando uses; FACT and EDGE pass the AIST++
            tempo of the music id (:func:`choreocam.audio.aistpp.aistpp_music_bpm`).

    Returns:
        float32 array of shape ``(n_frames, FEATURE_DIMS[kind])``.

    Raises:
        ConfigError: unknown ``kind`` (the message lists the kinds), bad ``y``/``sr``/``fps``/
            ``start_bpm``, audio shorter than :data:`MIN_FRAMES` frames, or a frame rate too low for
            the analysis (``fact35``'s 7-octave chroma needs ``fps >= 17``).
    """
    check_kind(kind)
    if kind == "jukebox":
        from choreocam.audio.jukebox import jukebox_features  # noqa: PLC0415 - optional path

        return jukebox_features(y, sr=sr, fps=fps, weights_dir=jukebox_weights,
                                backbone=jukebox_backbone)  # type: ignore[arg-type]
    bpm = _start_bpm(start_bpm)
    y_f, sr_f = resample_to_feature_rate(y, sr=sr, fps=fps)
    n = n_frames(len(y) / sr, fps)
    if n < MIN_FRAMES[kind]:
        raise ConfigError(
            f"{kind} features need at least {MIN_FRAMES[kind]} motion frames of audio "
            f"({MIN_FRAMES[kind] / fps:.3f} s at {fps:g} fps), got {n}"
        )
    try:
        table = _fact35(y_f, sr_f, bpm) if kind == "fact35" else _bailando438(y_f, sr_f, bpm)
    except librosa.util.exceptions.ParameterError as err:
        raise ConfigError(
            f"{kind} features failed for {len(y) / sr:.3f} s of audio at {fps:g} fps "
            f"(analysis rate {sr_f:g} Hz): {err}"
        ) from None
    return _fit_rows(table, n).astype(np.float32, copy=False)


def onehot(frames: np.ndarray, n: int) -> np.ndarray:
    """A float32 ``(n,)`` vector with 1 at each of ``frames`` inside ``[0, n)`` and 0 elsewhere."""
    out = np.zeros(n, dtype=np.float32)
    frames = np.asarray(frames, dtype=np.int64)
    out[frames[(frames >= 0) & (frames < n)]] = 1.0
    return out


def _fact35(y: np.ndarray, sr: float, start_bpm: float) -> np.ndarray:
    """dance.md §4.1, untrimmed: ``(1 + len(y) // 512, 35)``."""
    # onset_strength(y) and mfcc(y) both start from power_to_db(melspectrogram(y)) with librosa's
    # defaults (n_fft 2048, hop 512, 128 mels, ref 1.0); computing it once gives identical values.
    mel_db = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=sr, hop_length=HOP_LENGTH))
    envelope = librosa.onset.onset_strength(S=mel_db, sr=sr, hop_length=HOP_LENGTH)
    mfcc = librosa.feature.mfcc(S=mel_db, sr=sr, n_mfcc=20)
    chroma = librosa.feature.chroma_cens(y=y, sr=sr, hop_length=HOP_LENGTH, n_chroma=12)
    m = envelope.shape[-1]
    peaks = librosa.onset.onset_detect(onset_envelope=envelope, sr=sr, hop_length=HOP_LENGTH)
    _, beats = librosa.beat.beat_track(
        onset_envelope=envelope, sr=sr, hop_length=HOP_LENGTH, start_bpm=start_bpm, tightness=100
    )
    m = min(m, mfcc.shape[-1], chroma.shape[-1])
    return np.concatenate(
        [envelope[None, :m], mfcc[:, :m], chroma[:, :m], onehot(peaks, m)[None], onehot(beats, m)[None]], axis=0
    ).T


def _bailando438(y: np.ndarray, sr: float, start_bpm: float) -> np.ndarray:
    """dance.md §4.2, untrimmed: ``(1 + len(y) // 512, 438)``."""
    mel = librosa.feature.melspectrogram(y=y, sr=sr)
    mel_db = librosa.power_to_db(mel, ref=np.max)
    mfcc = librosa.feature.mfcc(S=mel_db)
    mfcc_delta = librosa.feature.delta(mfcc, width=3)
    harmonic, percussive = librosa.effects.hpss(y)
    chroma = librosa.feature.chroma_cqt(y=harmonic, sr=sr, n_octaves=7 if sr == _BAILANDO_7_OCTAVE_SR else 5)
    onset_env = librosa.onset.onset_strength(y=percussive, aggregate=np.median, sr=sr)
    _, beats = librosa.beat.beat_track(onset_envelope=onset_env, sr=sr, start_bpm=start_bpm)
    tempogram = librosa.feature.tempogram(onset_envelope=onset_env, sr=sr)
    m = min(mfcc.shape[-1], chroma.shape[-1], onset_env.shape[-1], tempogram.shape[-1])
    return np.concatenate(
        [mfcc[:, :m], mfcc_delta[:, :m], chroma[:, :m], onset_env[None, :m], onehot(beats, m)[None],
         tempogram[:, :m]],
        axis=0,
    ).T


def _fit_rows(table: np.ndarray, n: int) -> np.ndarray:
    """Keep the first ``n`` rows; repeat the last row if there are fewer (unreachable with center=True)."""
    if table.shape[0] >= n:
        return table[:n]
    return np.concatenate([table, np.repeat(table[-1:], n - table.shape[0], axis=0)], axis=0)


def _start_bpm(start_bpm: float | None) -> float:
    if start_bpm is None:
        return DEFAULT_START_BPM
    if not (math.isfinite(start_bpm) and start_bpm > 0):
        raise ConfigError(f"start_bpm must be a positive tempo in BPM or None, got {start_bpm!r}")
    return float(start_bpm)


def _check_fps(fps: float) -> None:
    if isinstance(fps, bool) or not isinstance(fps, int | float | np.integer | np.floating) or not (
        math.isfinite(fps) and 0 < fps <= MAX_FPS
    ):
        raise ConfigError(f"fps must be a frame rate in (0, {MAX_FPS:g}] frames per second, got {fps!r}")
