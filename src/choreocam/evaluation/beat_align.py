"""Beat Align Score (BAS) between a dance and its music, in Bailando's and in FACT's form.

Sources (spec dance.md §7.6): Bailando ``utils/beat_align_score.py`` and FACT/AIST++
``google-research/mint: tools/calculate_beat_scores.py``. The two are **not comparable**:

* ``direction="music_to_dance"`` (Bailando, also EnchantDance eq. 7): motion beats are the strict local
  minima (order 1, endpoints excluded) of the Gaussian-smoothed (σ = 5 frames, ``mode="reflect"``,
  truncate 4) **mean** joint speed ``s_t = mean_j ‖p_{t+1,j} − p_{t,j}‖`` (t = 0…T−2); music beats at
  frames ≥ T−1 are dropped; score = mean over music beats of ``exp(−min_d (d − b)² / (2σ²))``, σ = 3.
* ``direction="dance_to_music"`` (FACT): motion beats are the local minima with ``order = 10`` of the
  unsmoothed **sum** of joint speeds ``e_t = Σ_j ‖p_{t,j} − p_{t−1,j}‖`` (``e_0 = 0``); score = mean over
  motion beats of the Gaussian of the distance to the nearest music beat, 0 if there is no motion beat.

Frames are those of the motion. All window sizes of the reference (σ = 3 and 5, order 10) are in frames
**at 60 fps**; for another ``fps`` they are scaled by ``fps/60`` (the same durations: 50 ms, 83 ms,
167 ms), which the references leave to the user (spec §7.7 item 4). At 60 fps nothing is rescaled.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.ndimage
import scipy.signal
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError

__all__ = ["beat_align_score", "motion_beats", "motion_speed_envelope"]

Detector = Literal["bailando", "fact"]
Direction = Literal["music_to_dance", "dance_to_music"]

_REFERENCE_FPS = 60.0
_BAILANDO_SMOOTH_SIGMA = 5.0  # frames at 60 fps
_FACT_ORDER = 10  # frames at 60 fps


def _as_joints(joints: ArrayLike) -> np.ndarray:
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"joints: expected a numeric (T, J, 3) array, got {type(joints).__name__}") from exc
    if arr.ndim == 2 and arr.shape[1] % 3 == 0 and arr.shape[1] > 0:
        arr = arr.reshape(arr.shape[0], -1, 3)  # Bailando's pred_position (T, 72)
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[1] < 1:
        raise ConfigError(f"joints: expected shape (T, J, 3) or (T, 3J), got {arr.shape}")
    if arr.shape[0] < 3:
        raise ConfigError(f"joints: expected at least 3 frames, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("joints: joint positions contain NaN or infinite values")
    return arr


def _check_fps(fps: float) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not fps > 0:
        raise ConfigError(f"fps: expected a positive frame rate, got {fps!r}")
    if not np.isfinite(fps):
        raise ConfigError(f"fps: expected a finite frame rate, got {fps!r}")
    return float(fps)


def _check_detector(detector: str) -> None:
    if detector not in ("bailando", "fact"):
        raise ConfigError(f"detector: expected 'bailando' or 'fact', got {detector!r}")


def motion_speed_envelope(joints: ArrayLike, *, detector: Detector = "bailando", fps: float = 60) -> np.ndarray:
    """The per-frame speed curve whose minima are the motion beats.

    Source: Bailando ``calc_db`` / FACT ``motion_peak_onehot`` (spec dance.md §7.6).

    Args:
        joints: (T, J, 3) joint positions (metres), or Bailando's flat (T, 3J).
        detector: ``"bailando"``: Gaussian-smoothed mean joint speed in metres/frame, (T−1,), entry t
            for the step t → t+1; ``"fact"``: unsmoothed sum of joint speeds, (T,), entry t for the step
            t−1 → t and entry 0 = 0.
        fps: frame rate; the smoothing σ (5 frames at 60 fps) is scaled by ``fps/60``.

    Returns:
        The envelope as float64.

    Raises:
        ConfigError: bad joints, detector or fps.
    """
    _check_detector(detector)
    scale = _check_fps(fps) / _REFERENCE_FPS
    p = _as_joints(joints)
    # the references' arithmetic, in float64 (the minima sit on near-flat plateaus, so rounding matters)
    speed = np.sqrt(np.sum((p[1:] - p[:-1]) ** 2, axis=2))  # (T−1, J)
    if detector == "bailando":
        return scipy.ndimage.gaussian_filter(speed.mean(axis=1), sigma=_BAILANDO_SMOOTH_SIGMA * scale)
    return np.concatenate([[0.0], speed.sum(axis=1)])


def motion_beats(joints: ArrayLike, *, detector: Detector = "bailando", fps: float = 60) -> np.ndarray:
    """Motion beats (kinematic beats) of a dance: frames where the speed envelope has a local minimum.

    Source: Bailando ``calc_db`` (strict minima of the smoothed mean speed, ``argrelextrema(np.less)``,
    order 1) and FACT ``motion_peak_onehot`` (minima of the summed speed with ``order=10`` at 60 fps),
    spec dance.md §7.6. Endpoints are never beats.

    Args:
        joints: (T, J, 3) joint positions (metres), or Bailando's flat (T, 3J).
        detector: ``"bailando"`` or ``"fact"``.
        fps: frame rate; the detectors' windows (defined at 60 fps) are scaled by ``fps/60``.

    Returns:
        (K,) int64 frame indices, increasing.

    Raises:
        ConfigError: bad joints, detector or fps.
    """
    env = motion_speed_envelope(joints, detector=detector, fps=fps)
    order = 1 if detector == "bailando" else max(1, int(round(_FACT_ORDER * float(fps) / _REFERENCE_FPS)))
    return scipy.signal.argrelextrema(env, np.less, order=order)[0].astype(np.int64)


def _as_beats(music_beats: ArrayLike) -> np.ndarray:
    try:
        arr = np.asarray(music_beats)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"music_beats: expected frame indices, got {type(music_beats).__name__}") from exc
    if arr.dtype == bool:
        raise ConfigError("music_beats: expected frame indices, got a boolean mask (use np.flatnonzero(mask))")
    arr = np.asarray(arr, dtype=np.float64).reshape(-1) if arr.size else np.zeros(0)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr != np.round(arr)):
        raise ConfigError("music_beats: expected non-negative integer frame indices")
    return arr


def beat_align_score(
    joints: ArrayLike,
    music_beats: ArrayLike,
    *,
    direction: Direction = "music_to_dance",
    sigma: float = 3.0,
    fps: float = 60,
    skip_frames: int = 0,
) -> float:
    """Beat Align Score of one dance against its music's beats.

    Source: ``direction="music_to_dance"`` is Bailando ``utils/beat_align_score.py`` (``calc_db`` +
    ``BA``): for every music beat b < T−1 the Gaussian ``exp(−min_d (d − b)² / (2σ²))`` of the distance
    to the nearest Bailando motion beat, averaged over music beats. ``direction="dance_to_music"`` is
    FACT ``tools/calculate_beat_scores.py`` (``alignment_score``): for every FACT motion beat the
    Gaussian of the distance to the nearest music beat, averaged over motion beats; 0 without motion
    beats (spec dance.md §7.6). The dataset BAS is the unweighted mean over sequences.

    Args:
        joints: (T, J, 3) joint positions (metres, any up axis), full length; or Bailando's (T, 3J).
        music_beats: music beat frame indices at the motion's frame rate (e.g. from
            ``choreocam.audio.beats.beats(..., fps=fps).beat_frames``).
        direction: ``"music_to_dance"`` (Bailando, with its detector) or ``"dance_to_music"`` (FACT, with
            its detector).
        sigma: Gaussian width in frames at 60 fps (3 = 50 ms); scaled by ``fps/60`` like the detectors.
        fps: frame rate of ``joints`` and ``music_beats``.
        skip_frames: beats (motion and music) before this frame are ignored after detection; FACT's
            evaluation drops its 120 seed frames (pass 120 there). 0 for Bailando.

    Returns:
        The score in [0, 1].

    Raises:
        ConfigError: bad joints / beats / options; ``"music_to_dance"`` with no music beat inside the
            motion or no motion beat (the reference divides by zero / fails there).
    """
    if direction not in ("music_to_dance", "dance_to_music"):
        raise ConfigError(f"direction: expected 'music_to_dance' or 'dance_to_music', got {direction!r}")
    if not (isinstance(sigma, (int, float, np.integer, np.floating)) and np.isfinite(sigma) and sigma > 0):
        raise ConfigError(f"sigma: expected a positive number of frames, got {sigma!r}")
    if isinstance(skip_frames, bool) or not isinstance(skip_frames, (int, np.integer)) or skip_frames < 0:
        raise ConfigError(f"skip_frames: expected a non-negative integer, got {skip_frames!r}")
    fps = _check_fps(fps)
    p = _as_joints(joints)
    mb = _as_beats(music_beats)
    sig = float(sigma) * fps / _REFERENCE_FPS
    detector: Detector = "bailando" if direction == "music_to_dance" else "fact"
    db = motion_beats(p, detector=detector, fps=fps).astype(np.float64)
    db = db[db >= skip_frames]
    mb = mb[mb >= skip_frames]
    if direction == "music_to_dance":
        mb = mb[mb < p.shape[0] - 1]  # Bailando keeps the music beats of the first T−1 frames
        if mb.size == 0:
            raise ConfigError(f"music_beats: no music beat inside the motion's first {p.shape[0] - 1} frames")
        if db.size == 0:
            raise ConfigError("joints: the motion has no kinematic beat (no local minimum of its speed)")
        src, dst = mb, db
    else:
        if db.size == 0:
            return 0.0
        if mb.size == 0:
            raise ConfigError("music_beats: expected at least one music beat")
        src, dst = db, mb
    dist2 = np.min((src[:, None] - dst[None, :]) ** 2, axis=1)
    return float(np.mean(np.exp(-dist2 / (2.0 * sig**2))))
