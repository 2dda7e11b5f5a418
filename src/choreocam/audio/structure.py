"""Music structure at the motion frame rate: phrase boundaries and an onset-energy curve (torch-free).

Alignment rule: everything is indexed by motion frames at ``beats.fps``, like
:class:`choreocam.audio.beats.BeatInfo`: frame ``k`` covers the audio from ``k / fps`` to
``(k + 1) / fps``. The loudness of frame ``k`` is the RMS of the samples
``[round(k · sr / fps), round((k + 1) · sr / fps))``.

* **Phrases**: a phrase is ``bars_per_phrase`` bars (8 by default, the usual length of a dance
  "eight-eight"). Boundaries are every ``bars_per_phrase``-th downbeat. The phase (which downbeat
  starts the first full phrase) is the first downbeat, unless an energy curve is given: then the phase
  whose boundaries show the largest mean energy change (one bar after minus one bar before) wins —
  sections of a song usually change loudness at phrase starts. Frame 0 is always a boundary.
* **Energy**: a per-frame curve in [0, 1]. It mixes the onset strength of the beat tracker with the
  frame loudness (RMS in dB) when the audio is given, smooths both with a centred Hann window of
  ``smooth_seconds`` and maps the 5th..95th percentiles to 0..1 (clipped); a term that is flat (no
  information, e.g. a constant onset envelope) is left out and the other takes its weight.

:func:`offset_beats` moves a :class:`BeatInfo` onto a motion's timeline when the music starts
``offset`` frames after motion frame 0 (MMD projects often do).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from choreocam.audio.beats import BeatInfo
from choreocam.core.errors import ConfigError

__all__ = [
    "MusicStructure", "frame_loudness_db", "music_structure", "offset_beats", "onset_energy", "phrase_boundaries",
    "phrase_energy",
]

_DB_FLOOR = -80.0  # dB relative to full scale for digital silence
_PERCENTILES = (5.0, 95.0)


@dataclass(frozen=True, eq=False)
class MusicStructure:
    """Phrases and energy of a song, in motion frames.

    Attributes:
        phrase_frames: int64 ``(n_phrases,)`` increasing start frames of the phrases; the first is 0.
        energy: float32 ``(n_frames,)`` onset energy in [0, 1] (module docstring).
        bars_per_phrase: bars per phrase used for ``phrase_frames``.
        fps: motion frame rate.
    """

    phrase_frames: np.ndarray
    energy: np.ndarray
    bars_per_phrase: int
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.energy.shape[0])

    def phrase_index(self) -> np.ndarray:
        """int64 ``(n_frames,)``: the phrase each frame belongs to."""
        return np.searchsorted(self.phrase_frames, np.arange(self.n_frames), side="right") - 1


def _check_beats(beats: object) -> BeatInfo:
    if not isinstance(beats, BeatInfo):
        raise ConfigError(f"beats must be a BeatInfo (choreocam.audio.beats.beats), got {type(beats).__name__}")
    return beats


def _check_positive_int(value: object, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _hann_smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred Hann low-pass of odd ``width`` frames, edges padded with the end values."""
    if width <= 1 or x.size == 0:
        return x.astype(np.float64)
    w = np.hanning(width + 2)[1:-1]
    w /= w.sum()
    half = width // 2
    padded = np.concatenate([np.full(half, x[0]), x, np.full(half, x[-1])])
    return np.convolve(padded, w, mode="valid")


def _normalise(x: np.ndarray) -> np.ndarray | None:
    """5th..95th percentiles → 0..1 (clipped); ``None`` for a flat curve, which carries no information."""
    lo, hi = np.percentile(x, _PERCENTILES) if x.size else (0.0, 0.0)
    if not hi > lo:
        return None
    return np.clip((x - lo) / (hi - lo), 0.0, 1.0)


def frame_loudness_db(y: np.ndarray, *, sr: float, fps: float, n_frames: int) -> np.ndarray:
    """RMS loudness in dB (floor −80) of each motion frame of ``y`` (module docstring), ``(n_frames,)``."""
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 1:
        raise ConfigError(f"audio y must be mono with shape (samples,), got {y.shape}")
    if not np.isfinite(y).all():
        raise ConfigError("audio y contains NaN or infinite samples")
    edges = np.round(np.arange(n_frames + 1) * (float(sr) / float(fps))).astype(np.int64)
    edges = np.clip(edges, 0, y.size)
    csum = np.concatenate([[0.0], np.cumsum(y * y)])
    count = np.maximum(edges[1:] - edges[:-1], 1)
    power = (csum[edges[1:]] - csum[edges[:-1]]) / count
    return np.maximum(10.0 * np.log10(np.maximum(power, 1e-30)), _DB_FLOOR)


def onset_energy(
    beats: BeatInfo,
    y: np.ndarray | None = None,
    *,
    sr: float | None = None,
    smooth_seconds: float = 1.0,
    loudness_weight: float = 0.5,
) -> np.ndarray:
    """Per-frame onset energy in [0, 1] (module docstring).

    Args:
        beats: the song's beats (its ``onset_strength`` and ``fps`` are used).
        y: optional mono samples ``(samples,)`` of the same song, starting at frame 0.
        sr: sample rate of ``y`` in Hz (required with ``y``).
        smooth_seconds: width of the centred Hann smoothing window (> 0).
        loudness_weight: share of the loudness term in [0, 1] when ``y`` is given.

    Returns:
        float32 ``(beats.n_frames,)``.

    Raises:
        ConfigError: bad ``beats``, ``y``, ``sr``, ``smooth_seconds`` or ``loudness_weight``.
    """
    beats = _check_beats(beats)
    if not (isinstance(smooth_seconds, numbers.Real) and math.isfinite(smooth_seconds) and smooth_seconds > 0):
        raise ConfigError(f"smooth_seconds must be a positive number of seconds, got {smooth_seconds!r}")
    if not (isinstance(loudness_weight, numbers.Real) and 0.0 <= loudness_weight <= 1.0):
        raise ConfigError(f"loudness_weight must be in [0, 1], got {loudness_weight!r}")
    n = beats.n_frames
    width = max(1, int(round(smooth_seconds * beats.fps)) | 1)
    onset = np.asarray(beats.onset_strength, dtype=np.float64)
    if not np.isfinite(onset).all():
        raise ConfigError("beats.onset_strength contains NaN or infinite values")
    terms = [(1.0 - loudness_weight if y is not None else 1.0, _normalise(_hann_smooth(onset, width)))]
    if y is not None:
        if sr is None or not (isinstance(sr, numbers.Real) and math.isfinite(sr) and sr > 0):
            raise ConfigError(f"sr must be a positive sample rate in Hz when y is given, got {sr!r}")
        terms.append((loudness_weight,
                      _normalise(_hann_smooth(frame_loudness_db(y, sr=sr, fps=beats.fps, n_frames=n), width))))
    used = [(w, c) for w, c in terms if c is not None and w > 0]
    if not used:
        return np.zeros(n, np.float32)
    total = sum(w for w, _ in used)
    return (sum(w * c for w, c in used) / total).astype(np.float32)


def phrase_boundaries(
    beats: BeatInfo, *, bars_per_phrase: int = 8, energy: np.ndarray | None = None
) -> np.ndarray:
    """Start frames of the musical phrases: frame 0, then every ``bars_per_phrase``-th downbeat.

    Args:
        beats: the song's beats and downbeats.
        bars_per_phrase: bars per phrase (>= 1).
        energy: optional ``(beats.n_frames,)`` energy curve that chooses the phase (module docstring).

    Returns:
        int64 increasing frames, the first 0. A song without downbeats is one phrase.

    Raises:
        ConfigError: bad ``beats``, ``bars_per_phrase`` or ``energy``.
    """
    beats = _check_beats(beats)
    per = _check_positive_int(bars_per_phrase, "bars_per_phrase")
    down = np.asarray(beats.downbeat_frames, dtype=np.int64)
    phase = 0
    if energy is not None:
        e = np.asarray(energy, dtype=np.float64)
        if e.shape != (beats.n_frames,):
            raise ConfigError(f"energy must have shape ({beats.n_frames},) like the beats, got {e.shape}")
        if not np.isfinite(e).all():
            raise ConfigError("energy contains NaN or infinite values")
        if down.size > per and e.size:
            bar = int(np.median(np.diff(down))) if down.size > 1 else int(round(4 * beats.fps * 60 / 120))
            csum = np.concatenate([[0.0], np.cumsum(e)])

            def mean(a: np.ndarray, b: np.ndarray) -> np.ndarray:
                a, b = np.clip(a, 0, e.size), np.clip(b, 0, e.size)
                return (csum[b] - csum[a]) / np.maximum(b - a, 1)

            contrast = np.abs(mean(down, down + bar) - mean(down - bar, down))
            scores = [contrast[p::per].mean() for p in range(min(per, down.size))]
            phase = int(np.argmax(np.round(scores, 9)))  # ties → the earliest phase
    starts = down[phase::per]
    return np.unique(np.concatenate([[0], starts[(starts > 0) & (starts < max(beats.n_frames, 1))]])).astype(np.int64)


def music_structure(
    beats: BeatInfo,
    y: np.ndarray | None = None,
    *,
    sr: float | None = None,
    bars_per_phrase: int = 8,
    smooth_seconds: float = 1.0,
) -> MusicStructure:
    """Phrases and energy of a song (:func:`onset_energy`, then :func:`phrase_boundaries` phased by it).

    Raises:
        ConfigError: as :func:`onset_energy` and :func:`phrase_boundaries`.
    """
    energy = onset_energy(beats, y, sr=sr, smooth_seconds=smooth_seconds)
    phrases = phrase_boundaries(beats, bars_per_phrase=bars_per_phrase, energy=energy)
    for arr in (energy, phrases):
        arr.setflags(write=False)
    return MusicStructure(phrase_frames=phrases, energy=energy, bars_per_phrase=int(bars_per_phrase),
                          fps=float(beats.fps))


def offset_beats(beats: BeatInfo, offset: int, *, n_frames: int | None = None) -> BeatInfo:
    """The beats on a motion timeline where the music starts at motion frame ``offset``.

    Beat and downbeat frames move by ``offset`` (beats outside ``[0, n_frames)`` are dropped); the
    onset strength is shifted the same way, zero where there is no music.

    Args:
        beats: beats of the music alone.
        offset: motion frame at which the music starts (may be negative: the music starts earlier).
        n_frames: length of the motion timeline; default ``beats.n_frames + offset``.

    Raises:
        ConfigError: bad ``beats``, ``offset`` or ``n_frames``.
    """
    beats = _check_beats(beats)
    if isinstance(offset, bool) or not isinstance(offset, numbers.Integral):
        raise ConfigError(f"offset must be an integer number of frames, got {offset!r}")
    offset = int(offset)
    n = beats.n_frames + offset if n_frames is None else n_frames
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise ConfigError(f"n_frames must be a positive integer, got {n!r}")
    n = int(n)
    onset = np.zeros(n, dtype=np.float32)
    src = np.arange(n) - offset
    ok = (src >= 0) & (src < beats.n_frames)
    onset[ok] = np.asarray(beats.onset_strength)[src[ok]]

    def move(frames: np.ndarray) -> np.ndarray:
        f = np.asarray(frames, dtype=np.int64) + offset
        return f[(f >= 0) & (f < n)]

    beat_frames, downbeat_frames = move(beats.beat_frames), move(beats.downbeat_frames)
    for arr in (beat_frames, downbeat_frames, onset):
        arr.setflags(write=False)
    return BeatInfo(beat_frames=beat_frames, downbeat_frames=downbeat_frames, tempo=beats.tempo,
                    onset_strength=onset, fps=beats.fps)


def phrase_energy(bounds: Sequence[int], energy: np.ndarray) -> np.ndarray:
    """Mean energy of each phrase ``bounds[k] .. bounds[k + 1]`` (frames), min-max normalised to 0..1 over the
    song (0.5 everywhere when the phrases do not differ)."""
    e = np.asarray(energy)
    means = np.array([float(e[a:b].mean()) if b > a else 0.0 for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
    lo, hi = float(means.min()), float(means.max())
    return (means - lo) / (hi - lo) if hi - lo > 1e-6 else np.full_like(means, 0.5)
