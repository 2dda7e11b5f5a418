"""Dance metrics beyond the papers (issue 8 §3): a freezing score and jitter.

Neither comes from a paper's code; both are defined here so that their values are reproducible:

* :func:`freezing_score` — the fraction of (overlapping) time windows in which the body is nearly still,
  which catches generators that stall into a static pose (a failure FID_k partly hides because of the
  energy-expenditure bug of the Bailando protocol, spec dance.md §7.7).
* :func:`motion_jitter` — the mean magnitude of the third time derivative of the joint positions (jerk),
  which catches high-frequency noise that raises the music→dance BAS (spec §7.7 item 4).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError

__all__ = ["freezing_score", "mean_joint_speed", "motion_jitter"]


def _as_joints(joints: ArrayLike, *, min_frames: int) -> np.ndarray:
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"joints: expected a numeric (T, J, 3) joint array, got {type(joints).__name__}") from exc
    if arr.ndim != 3 or arr.shape[1] < 1 or arr.shape[2] != 3:
        raise ConfigError(f"joints: expected shape (T, J, 3) (joint positions, metres), got {arr.shape}")
    if arr.shape[0] < min_frames:
        raise ConfigError(f"joints: expected at least {min_frames} frames, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("joints: joint positions contain NaN or infinite values")
    return arr


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(f"{name}: expected a positive number, got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise ConfigError(f"{name}: expected a positive finite number, got {value!r}")
    return float(value)


def mean_joint_speed(joints: ArrayLike, *, fps: float = 60) -> np.ndarray:
    """Mean joint speed per frame step, metres per second.

    ``s_t = fps · mean_j ‖p_{t+1,j} − p_{t,j}‖`` for t = 0…T−2 — Bailando's BAS envelope (spec dance.md
    §7.6 step 1) before smoothing, expressed per second.

    Args:
        joints: (T, J, 3) joint positions, metres, T >= 2.
        fps: frame rate.

    Returns:
        (T−1,) float64 speeds.

    Raises:
        ConfigError: bad joints or ``fps``.
    """
    fps = _positive("fps", fps)
    p = _as_joints(joints, min_frames=2)
    return np.linalg.norm(p[1:] - p[:-1], axis=-1).mean(axis=1) * fps


def freezing_score(
    joints: ArrayLike,
    *,
    fps: float = 60,
    window_s: float = 1.0,
    hop_s: float = 0.5,
    speed_threshold: float = 0.1,
) -> float:
    """Fraction of near-static windows: how much of a dance is spent frozen.

    choreocam's metric (issue 8 §3). The sequence is cut into windows of ``window_s`` seconds every
    ``hop_s`` seconds (the last partial window dropped; a sequence shorter than one window is one window);
    a window is *near-static* when the mean joint speed (:func:`mean_joint_speed`, m/s) averaged over the
    window is below ``speed_threshold``. Returns the fraction of near-static windows: 0 for a dance that
    never stops, 1 for a statue. AIST++ dances move their joints at roughly 0.5–1.5 m/s on average, so the
    default 0.1 m/s flags only real pauses.

    Args:
        joints: (T, J, 3) joint positions, metres, T >= 2.
        fps: frame rate.
        window_s: window length, seconds.
        hop_s: window stride, seconds.
        speed_threshold: mean joint speed below which a window counts as frozen, m/s.

    Returns:
        The fraction in [0, 1].

    Raises:
        ConfigError: bad joints, ``fps``, window, hop or threshold.
    """
    fps = _positive("fps", fps)
    window_s = _positive("window_s", window_s)
    hop_s = _positive("hop_s", hop_s)
    speed_threshold = _positive("speed_threshold", speed_threshold)
    speed = mean_joint_speed(joints, fps=fps)
    n = speed.shape[0]
    win = min(n, max(1, int(round(window_s * fps))))
    hop = max(1, int(round(hop_s * fps)))
    starts = np.arange(0, n - win + 1, hop)
    csum = np.concatenate([[0.0], np.cumsum(speed)])
    means = (csum[starts + win] - csum[starts]) / win
    return float(np.mean(means < speed_threshold))


def motion_jitter(joints: ArrayLike, *, fps: float = 60) -> float:
    """Jitter: mean jerk magnitude of the joints, metres per second cubed.

    choreocam's metric (issue 8 §3), the usual jerk-based smoothness measure:
    ``mean_{t,j} ‖Δ³p_{t,j}‖ · fps³`` with Δ³ the third forward difference (t = 0…T−4). Smooth motion
    scores low; frame-level noise of amplitude a raises it by about ``a · fps³`` (jerk scales with the
    cube of the frame rate, so compare values at the same fps or resample first).

    Args:
        joints: (T, J, 3) joint positions, metres, T >= 4.
        fps: frame rate.

    Returns:
        Mean jerk magnitude (float, >= 0).

    Raises:
        ConfigError: bad joints (fewer than 4 frames) or ``fps``.
    """
    fps = _positive("fps", fps)
    p = _as_joints(joints, min_frames=4)
    jerk = np.diff(p, n=3, axis=0) * fps**3
    return float(np.linalg.norm(jerk, axis=-1).mean())
