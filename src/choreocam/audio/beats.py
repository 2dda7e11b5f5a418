"""Beats, downbeats and tempo at the motion frame rate.

Alignment rule: the song is analysed at ``fps * 512`` Hz with hop 512 (as in
:mod:`choreocam.audio.features`), so analysis frame ``k`` is motion frame ``k``, starting at time
``k / fps``; :attr:`BeatInfo.onset_strength` has exactly ``n_frames(len(y) / sr, fps)`` entries.

Latency compensation: librosa's onset envelope (``onset_strength`` with ``center=True``, n_fft 2048,
hop 512) reports an onset 0.4–1.4 frames *after* it happens (mean ≈ 0.9 frame on click tracks at
30 and 60 fps: a centred 2048-sample window first sees a click one to two hops before its centre
reaches it, and librosa then shifts the envelope by ``1 + n_fft // (2 * hop) = 3`` frames). The
shift is a fixed number of frames at any ``fps`` because the window and hop scale with the rate.
:func:`beats` therefore moves the envelope and the beat frames :data:`ONSET_LATENCY_FRAMES` = 1
frame earlier, which puts clicks within about ±0.7 frame of their true time.

Edge padding: librosa's dynamic programme misplaces or drops the first and last beat or two of a
signal (errors of 2–8 frames on click tracks whose first or last click is less than a beat from an
end, and a spurious beat on the very last frame). :func:`beats` therefore pads the onset envelope
with :data:`EDGE_PAD_SECONDS` of zeros on both sides before tracking and drops beats that fall in
the padding. The beat one-hot columns of :func:`choreocam.audio.features.music_features` keep
librosa's plain call (they must match the reference features); on the same audio and
``start_bpm`` they equal ``beat_frames + 1`` away from the first and last couple of beats.

Downbeats: every ``beats_per_bar``-th beat (4 by default). Of the ``beats_per_bar`` possible phases,
the one chosen has the largest mean *low-frequency* onset strength (mel bands centred below
:data:`DOWNBEAT_LOW_HZ`, where kick drums and bass notes sit) at its beats, each beat taking the
maximum over its frame and the frames either side; ties (e.g. no low-frequency content at all) go
to the full-band onset strength, then to the earliest phase.

Implementation: librosa's beat path (``melspectrogram`` → ``power_to_db`` → ``onset.onset_strength`` →
``beat.beat_track``: the tempo from the autocorrelation tempogram, the dynamic programme, the trimming of weak
end beats) is computed here with numpy/scipy, the same operations in the same order, so that the envelope and the
beats are librosa's (tests/audio/test_beats.py compares them with librosa's own calls). librosa's versions are
numba-compiled: importing them compiles about 25 s of code on the first run after an install (most of it eagerly,
when ``librosa.util`` and ``librosa.beat`` are imported, and ``beat_track``'s local score again in every process,
since librosa does not cache it), which the beat tracker, ``film`` and ``demo`` no longer pay. The dynamic
programme is vectorised over blocks of half a beat: a frame's predecessors lie at least half a beat back.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.signal

from choreocam.audio.features import DEFAULT_START_BPM, HOP_LENGTH, n_frames, resample_to_feature_rate
from choreocam.core.errors import ConfigError

__all__ = ["DOWNBEAT_LOW_HZ", "EDGE_PAD_SECONDS", "ONSET_LATENCY_FRAMES", "BeatInfo", "beats"]

#: Frames by which librosa's onset envelope lags the audio at hop 512 / n_fft 2048 (module docstring).
ONSET_LATENCY_FRAMES = 1
#: Seconds of zeros added to each end of the onset envelope before beat tracking (module docstring).
EDGE_PAD_SECONDS = 2.0
#: Mel bands centred below this frequency (Hz) make the low-frequency onset envelope for downbeats.
DOWNBEAT_LOW_HZ = 200.0
#: Beat intervals further than this fraction from librosa's period are ignored when refining the tempo.
_INTERVAL_TOLERANCE = 0.25
_N_FFT = 2048
_N_MELS = 128  # librosa's melspectrogram defaults: 128 Slaney mel bands up to sr / 2, Slaney-normalised
_TOP_DB = 80.0  # librosa.power_to_db's defaults: ref 1, amin 1e-10, top_db 80
_AMIN = 1e-10
_TEMPO_WINDOW_S = 8.0  # librosa.feature.tempo: 8-s autocorrelation window, log-normal prior (1 octave), ≤ 320 BPM
_MAX_TEMPO = 320.0
_TIGHTNESS = 100.0
_STFT_BLOCK = 256  # frames per FFT call (STFT and tempogram): small temporaries whatever the song's length


@dataclass(frozen=True, eq=False)
class BeatInfo:
    """Beats of a song at the motion frame rate (arrays are read-only).

    Attributes:
        beat_frames: int64 ``(n_beats,)``, increasing motion-frame indices in ``[0, n_frames)``.
        downbeat_frames: int64, the subset of ``beat_frames`` that start a bar (module docstring).
        tempo: BPM; 0.0 when no beat was found (silence). The mean of the beat intervals that lie
            within 25 % of librosa's tempo estimate, so it is not quantised to whole-frame periods
            (librosa's own estimate is, e.g. 138.5 or 128.6 BPM for a 136-BPM song at 30 fps).
        onset_strength: float32 ``(n_frames,)``, librosa's default onset envelope, moved
            :data:`ONSET_LATENCY_FRAMES` earlier (the last frame is 0).
        fps: motion frame rate.
    """

    beat_frames: np.ndarray
    downbeat_frames: np.ndarray
    tempo: float
    onset_strength: np.ndarray
    fps: float

    @property
    def n_frames(self) -> int:
        """Number of motion frames of the song (``n_frames(duration, fps)``)."""
        return int(self.onset_strength.shape[0])

    @property
    def beat_times(self) -> np.ndarray:
        """Beat start times in seconds (float64): ``beat_frames / fps``."""
        return self.beat_frames / float(self.fps)

    @property
    def downbeat_times(self) -> np.ndarray:
        """Downbeat start times in seconds (float64): ``downbeat_frames / fps``."""
        return self.downbeat_frames / float(self.fps)


def beats(
    y: np.ndarray, *, sr: float, fps: float, start_bpm: float | None = None, beats_per_bar: int = 4
) -> BeatInfo:
    """Track beats and downbeats, in motion frames at ``fps``.

    The onset envelope is librosa's default (``onset_strength`` on the mel spectrogram in dB) at
    ``fps * 512`` Hz, hop 512; beats come from librosa's ``beat.beat_track`` on that envelope with
    ``start_bpm`` and ``tightness=100`` (the settings of the FACT/EDGE 35-d features), run on the
    envelope padded with :data:`EDGE_PAD_SECONDS` of zeros at both ends, then moved
    :data:`ONSET_LATENCY_FRAMES` earlier (module docstring). Silence gives no beats and tempo 0. Both are
    computed with numpy, without librosa's numba code (module docstring: Implementation).

    Args:
        y: mono samples, shape ``(samples,)``.
        sr: the rate of ``y`` in Hz.
        fps: motion frame rate.
        start_bpm: tempo prior in BPM; ``None`` is librosa's default, 120. For AIST++ music pass
            :func:`choreocam.audio.aistpp.aistpp_music_bpm` of the music id.
        beats_per_bar: beats per bar for the downbeat grid (>= 1).

    Returns:
        A :class:`BeatInfo`.

    Raises:
        ConfigError: bad ``y``, ``sr``, ``fps``, ``start_bpm`` or ``beats_per_bar``, or audio shorter
            than one motion frame.
    """
    if isinstance(beats_per_bar, bool) or int(beats_per_bar) != beats_per_bar or beats_per_bar < 1:
        raise ConfigError(f"beats_per_bar must be a positive integer, got {beats_per_bar!r}")
    if start_bpm is not None and not (math.isfinite(start_bpm) and start_bpm > 0):
        raise ConfigError(f"start_bpm must be a positive tempo in BPM or None, got {start_bpm!r}")
    bpm = DEFAULT_START_BPM if start_bpm is None else float(start_bpm)
    y_f, sr_f = resample_to_feature_rate(y, sr=sr, fps=fps)
    n = n_frames(len(y) / sr, fps)

    mel_db = _power_to_db(_melspectrogram(y_f, sr_f))
    # librosa.onset.onset_strength(y=y_f, sr=sr_f): the same mel spectrogram on the same dB scale.
    envelope = _onset_strength(mel_db)
    centres = _mel_frequencies(mel_db.shape[0] + 2, 0.0, sr_f / 2.0)[1:-1]
    low_bands = centres < DOWNBEAT_LOW_HZ
    low = _onset_strength(mel_db[low_bands]) if low_bands.any() else np.zeros_like(envelope)
    pad = int(math.ceil(EDGE_PAD_SECONDS * fps))
    padded = np.concatenate([np.zeros(pad, envelope.dtype), envelope, np.zeros(pad, envelope.dtype)])
    tempo_est, raw = _beat_track(padded, sr_f, bpm)

    shift = ONSET_LATENCY_FRAMES
    beat_frames = np.asarray(raw, dtype=np.int64) - pad
    beat_frames = beat_frames[(beat_frames >= 0) & (beat_frames < envelope.shape[0])]  # not in the padding
    beat_frames = np.unique(np.clip(beat_frames - shift, 0, None))
    beat_frames = beat_frames[beat_frames < n]
    onset = _aligned(envelope, n, shift)
    low_onset = _aligned(low, n, shift)
    tempo = _refined_tempo(beat_frames, float(np.atleast_1d(tempo_est)[0]), fps) if beat_frames.size else 0.0
    downbeat_frames = _downbeats(beat_frames, low_onset, onset, int(beats_per_bar))
    for arr in (beat_frames, downbeat_frames, onset):
        arr.setflags(write=False)
    return BeatInfo(beat_frames=beat_frames, downbeat_frames=downbeat_frames, tempo=tempo,
                    onset_strength=onset, fps=float(fps))


def _aligned(envelope: np.ndarray, n: int, shift: int) -> np.ndarray:
    """``envelope[k + shift]`` for ``k < n`` (0 past its end), as float32."""
    out = np.zeros(n, dtype=np.float32)
    part = envelope[shift:shift + n]
    out[: part.shape[0]] = part
    return out


def _refined_tempo(beat_frames: np.ndarray, tempo_est: float, fps: float) -> float:
    """Mean interval of the beats whose spacing is within 25 % of librosa's period, as BPM."""
    if beat_frames.size < 2 or tempo_est <= 0:
        return max(tempo_est, 0.0)
    period = 60.0 * fps / tempo_est
    gaps = np.diff(beat_frames).astype(np.float64)
    kept = gaps[np.abs(gaps - period) <= _INTERVAL_TOLERANCE * period]
    return float(60.0 * fps / kept.mean()) if kept.size else tempo_est


def _downbeats(beat_frames: np.ndarray, low: np.ndarray, full: np.ndarray, per_bar: int) -> np.ndarray:
    """Every ``per_bar``-th beat, phase chosen by the low-band (then full-band) onset at the beats."""
    if beat_frames.size == 0:
        return beat_frames.copy()
    n = low.shape[0]

    def peak(env: np.ndarray) -> np.ndarray:  # max over each beat's frame and its two neighbours
        lo, hi = np.clip(beat_frames - 1, 0, n - 1), np.clip(beat_frames + 1, 0, n - 1)
        return np.maximum(np.maximum(env[lo], env[beat_frames]), env[hi])

    low_at, full_at = peak(low), peak(full)
    best_key, best_phase = None, 0
    for phase in range(min(per_bar, beat_frames.size)):
        key = (float(low_at[phase::per_bar].mean()), float(full_at[phase::per_bar].mean()))
        if best_key is None or key > best_key:
            best_key, best_phase = key, phase
    return beat_frames[best_phase::per_bar].copy()


# -- librosa's beat path in numpy (module docstring: Implementation) ----------------------------------------
def _melspectrogram(y: np.ndarray, sr: float) -> np.ndarray:
    """``librosa.feature.melspectrogram(y=y, sr=sr, n_fft=2048, hop_length=512)``: the power of the centred,
    zero-padded Hann STFT (float32, Fortran order as librosa's) on 128 Slaney mel bands."""
    half = _N_FFT // 2
    frames = np.lib.stride_tricks.sliding_window_view(np.pad(y, half), _N_FFT)[::HOP_LENGTH].T  # (n_fft, T)
    window = scipy.signal.get_window("hann", _N_FFT, fftbins=True)[:, None]
    n = frames.shape[1]
    complex_type = np.promote_types(y.dtype, np.complex64)  # librosa's STFT is complex64 for float32 samples
    power = np.empty((half + 1, n), dtype=np.finfo(complex_type).dtype, order="F")
    for a in range(0, n, _STFT_BLOCK):  # block by block: the complex STFT is never held whole
        b = min(a + _STFT_BLOCK, n)
        power[:, a:b] = np.abs(np.fft.rfft(window * frames[:, a:b], axis=-2).astype(complex_type)) ** 2.0
    return np.einsum("...ft,mf->...mt", power, _mel_basis(float(sr)), optimize=True)


def _hz_to_mel(hz: float) -> np.ndarray:
    """Slaney's mel scale (librosa's ``hz_to_mel`` for one frequency)."""
    f = np.asanyarray(hz)
    f_sp, min_log_hz = 200.0 / 3, 1000.0
    mels = f / f_sp
    if f >= min_log_hz:
        mels = min_log_hz / f_sp + np.log(f / min_log_hz) / (np.log(6.4) / 27.0)
    return mels


def _mel_to_hz(mels: np.ndarray) -> np.ndarray:
    """The inverse of :func:`_hz_to_mel` (librosa's ``mel_to_hz`` for an array)."""
    f_sp, min_log_hz = 200.0 / 3, 1000.0
    min_log_mel = min_log_hz / f_sp
    hz = f_sp * mels
    log_t = mels >= min_log_mel
    hz[log_t] = min_log_hz * np.exp(np.log(6.4) / 27.0 * (mels[log_t] - min_log_mel))
    return hz


def _mel_frequencies(n: int, fmin: float, fmax: float) -> np.ndarray:
    """``n`` frequencies evenly spaced on the mel scale from ``fmin`` to ``fmax`` (librosa's ``mel_frequencies``)."""
    return _mel_to_hz(np.linspace(_hz_to_mel(fmin), _hz_to_mel(fmax), n))


@functools.lru_cache(maxsize=8)
def _mel_basis(sr: float) -> np.ndarray:
    """librosa's ``filters.mel(sr=sr, n_fft=2048)``: (128, 1025) float32 triangles, Slaney-normalised; read-only."""
    fft_hz = np.fft.rfftfreq(n=_N_FFT, d=1.0 / sr)
    mel_hz = _mel_frequencies(_N_MELS + 2, 0.0, float(sr) / 2)
    gaps = np.diff(mel_hz)
    ramps = np.subtract.outer(mel_hz, fft_hz)
    rising, falling = -ramps[:-2] / gaps[:-1, None], ramps[2:] / gaps[1:, None]
    weights = np.maximum(0, np.minimum(rising, falling)).astype(np.float32)
    weights *= (2.0 / (mel_hz[2:] - mel_hz[:-2]))[:, np.newaxis]
    weights.setflags(write=False)
    return weights


def _power_to_db(power: np.ndarray) -> np.ndarray:
    """``librosa.power_to_db(power)``: 10·log10(max(1e-10, power)), floored 80 dB below its peak."""
    db = 10.0 * np.log10(np.maximum(_AMIN, power))
    return np.maximum(db, db.max() - _TOP_DB)


def _onset_strength(mel_db: np.ndarray) -> np.ndarray:
    """``librosa.onset.onset_strength(S=mel_db)``: the mean over bands of the positive first difference, delayed
    by 1 + n_fft / (2·hop) frames (zeros first) to the length of ``mel_db``."""
    rise = np.maximum(0.0, mel_db[..., 1:] - mel_db[..., :-1])
    envelope = np.mean(rise, axis=-2)
    delay = 1 + _N_FFT // (2 * HOP_LENGTH)
    return np.pad(envelope, (delay, 0))[: mel_db.shape[-1]]


def _tempo(envelope: np.ndarray, sr: float, start_bpm: float) -> float:
    """``librosa.feature.tempo(onset_envelope=envelope, sr=sr, start_bpm=start_bpm)``: the lag of the
    time-averaged, max-normalised autocorrelation tempogram (8-s Hann windows) with a log-normal tempo prior."""
    n = envelope.shape[-1]
    win = int(_TEMPO_WINDOW_S * sr) // HOP_LENGTH
    ramped = np.pad(envelope, win // 2, mode="linear_ramp", end_values=0)
    frames = np.lib.stride_tricks.sliding_window_view(ramped, win).T[:, :n]  # (win, n), one per frame
    hann = scipy.signal.get_window("hann", win, fftbins=True)[:, None]
    size = scipy.fft.next_fast_len(2 * win - 1, real=True)
    tempogram = np.empty((win, n))
    for a in range(0, n, _STFT_BLOCK):  # column blocks: the FFT temporaries stay small
        b = min(a + _STFT_BLOCK, n)
        spectrum = np.fft.rfft(frames[:, a:b] * hann, n=size, axis=-2)
        autocorr = np.fft.irfft(spectrum.real**2 + spectrum.imag**2, n=size, axis=-2)[:win]
        peak = np.max(np.abs(autocorr), axis=-2, keepdims=True)
        peak[peak < np.finfo(autocorr.dtype).tiny] = 1.0
        tempogram[:, a:b] = autocorr / peak
    mean = np.mean(tempogram, axis=-1, keepdims=True)
    bpms = np.zeros(win, dtype=np.float64)
    bpms[0] = np.inf
    bpms[1:] = 60.0 * sr / (HOP_LENGTH * np.arange(1.0, win))
    log_prior = -0.5 * (np.log2(bpms) - np.log2(start_bpm)) ** 2  # lag 0 (infinite tempo) gets −∞
    log_prior[: int(np.argmax(bpms < _MAX_TEMPO))] = -np.inf
    return float(bpms[int(np.argmax(np.log1p(1e6 * mean) + log_prior[:, None], axis=-2)[0])])


def _beat_track(envelope: np.ndarray, sr: float, start_bpm: float) -> tuple[float, np.ndarray]:
    """``librosa.beat.beat_track(onset_envelope=envelope, sr=sr, hop_length=512, start_bpm=start_bpm,
    tightness=100)``: (tempo, beat frames). No onset at all: (0.0, no beats); fewer than two frames per beat
    (a tempo the frame rate cannot hold): no beats."""
    if not envelope.any():
        return 0.0, np.array([], dtype=np.int64)
    tempo = _tempo(envelope, sr, start_bpm)
    period = float(np.round(float(sr) / HOP_LENGTH * 60.0 / tempo))  # frames per beat
    if period < 2:
        return tempo, np.array([], dtype=np.int64)
    onsets = envelope / (envelope.std(ddof=1, axis=-1, keepdims=True) + np.finfo(envelope.dtype).tiny)
    score = _local_score(onsets.astype(np.float64), period)
    cumulative, backlink = _beat_dp(score, period)
    beats = np.zeros(score.shape[0], dtype=bool)
    n = _last_beat(cumulative)
    while n >= 0:  # back along the chosen predecessors: once per beat
        beats[n] = True
        n = int(backlink[n])
    return tempo, np.flatnonzero(_trim_beats(score, beats))


def _local_score(onsets: np.ndarray, period: float) -> np.ndarray:
    """The onsets smoothed by a Gaussian of ±``period`` frames (σ = period / 32), summed in librosa's order; like
    librosa, the first frame's onset is left out of every sum."""
    n, half = onsets.shape[0], int(period)
    window = [math.exp(-0.5 * (k * 32.0 / period) ** 2) for k in np.arange(-period, period + 1)]
    score = np.zeros(n)
    for k, w in enumerate(window):  # score[i] += w[k] · onsets[i + half − k] for 1 ≤ i + half − k ≤ n − 1
        lo, hi = max(0, k - half + 1), min(n, k - half + n)
        if lo < hi:
            score[lo:hi] += w * onsets[lo + half - k: hi + half - k]
    return score


def _beat_dp(score: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """librosa's dynamic programme: cumulative[i] = score[i] + max over predecessors i − d, d in
    [round(period / 2), 2·period], of cumulative[i − d] − 100·(log d − log period)²; backlink the best one
    (−1 before the first frame whose score reaches 1 % of the maximum). Blocks of round(period / 2) frames depend
    only on earlier blocks, so each block is one vectorised step."""
    n = score.shape[0]
    near = int(np.round(period / 2))
    gaps = np.arange(near, int(2 * period) + 1)  # the nearest predecessor first: ties go to it, as in librosa
    penalty = np.array([_TIGHTNESS * (math.log(d) - math.log(period)) ** 2 for d in gaps])
    cumulative = score.copy()  # frames before ``near`` have no predecessor
    backlink = np.full(n, -1, dtype=np.int64)
    for start in range(near, n, near):
        frames = np.arange(start, min(start + near, n))
        pred = frames[:, None] - gaps[None, :]
        candidates = np.where(pred >= 0, cumulative[np.maximum(pred, 0)] - penalty, -np.inf)
        best = np.argmax(candidates, axis=1)
        rows = np.arange(frames.shape[0])
        cumulative[frames] = score[frames] + candidates[rows, best]
        backlink[frames] = pred[rows, best]
    started = score >= 0.01 * score.max()
    backlink[: int(np.argmax(started)) if started.any() else n] = -1
    return cumulative, backlink


def _last_beat(cumulative: np.ndarray) -> int:
    """The last local maximum of ``cumulative`` at or above half the median of its local maxima (librosa's)."""
    peaks = np.zeros(cumulative.shape[0], dtype=bool)
    peaks[1:-1] = (cumulative[1:-1] > cumulative[:-2]) & (cumulative[1:-1] >= cumulative[2:])
    peaks[-1] = cumulative[-1] > cumulative[-2]
    median = np.ma.median(np.ma.masked_array(data=cumulative, mask=~peaks), axis=-1)
    ok = np.flatnonzero(peaks & (cumulative >= 0.5 * np.ma.getdata(median)))
    return int(ok[-1]) if ok.size else cumulative.shape[0] - 1


def _trim_beats(score: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """Drops the beats of the leading and trailing frames whose score is at most half the RMS of the smoothed
    beat scores (librosa's ``trim=True``)."""
    smooth = np.convolve(score[beats], np.hanning(5))[2: score.shape[0] + 2]
    squares = smooth**2
    threshold = 0.5 * (np.cumsum(squares)[-1] / squares.size) ** 0.5  # a sequential mean, as librosa's numba code
    above = np.flatnonzero(score > threshold)
    out = beats.copy()
    if above.size == 0:
        out[:] = False
        return out
    out[: above[0]] = False
    out[above[-1] + 1:] = False
    return out
