"""Foot-contact metrics: EDGE's Physical Foot Contact score (PFC) and a foot-skating ratio.

Sources: EDGE ``eval/eval_pfc.py`` (spec dance.md §6.7) for :func:`physical_foot_contact` /
:func:`pfc_dataset_score`; the foot-skating ratio is choreocam's ("beyond the papers", issue 8 §3), in
the spirit of the skate ratio of motion-diffusion work: the fraction of frame steps in which a foot joint
near the floor slides horizontally.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError

__all__ = ["PFC_FOOT_JOINTS", "foot_skating_ratio", "pfc_dataset_score", "physical_foot_contact"]

Axis = Literal["x", "y", "z"]

#: The foot joints of EDGE's PFC, in its order: L_Ankle, L_Foot, R_Ankle, R_Foot (SMPL indices).
PFC_FOOT_JOINTS: tuple[int, int, int, int] = (7, 10, 8, 11)

_AXES = {"x": 0, "y": 1, "z": 2}


def _as_joints(joints: ArrayLike, *, min_frames: int, name: str = "joints") -> np.ndarray:
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a numeric (T, 24, 3) joint array, got {type(joints).__name__}") from exc
    if arr.ndim != 3 or arr.shape[1] < 12 or arr.shape[2] != 3:
        raise ConfigError(f"{name}: expected shape (T, 24, 3) (SMPL joints, metres), got {arr.shape}")
    if arr.shape[0] < min_frames:
        raise ConfigError(f"{name}: expected at least {min_frames} frames, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: joint positions contain NaN or infinite values")
    return arr


def _check_fps(fps: float) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not fps > 0:
        raise ConfigError(f"fps: expected a positive frame rate, got {fps!r}")
    if not np.isfinite(fps):
        raise ConfigError(f"fps: expected a finite frame rate, got {fps!r}")
    return float(fps)


def _up_axis(up: str) -> int:
    if up not in _AXES:
        raise ConfigError(f"up: expected 'x', 'y' or 'z', got {up!r}")
    return _AXES[up]


def physical_foot_contact(
    joints: ArrayLike, *, fps: float = 30, up: Axis = "z", still_acceleration: float = 1e-8
) -> float:
    """EDGE's Physical Foot Contact term of one sequence (before the dataset's ×10⁴).

    Source: EDGE ``eval/eval_pfc.py`` (spec dance.md §6.7), protocol 30 fps, z-up:
    root acceleration by two finite differences (Δt = 1/fps) with its up component clamped at 0 from
    below, normalised by the sequence maximum of its norm (ā); horizontal foot speeds in metres **per
    frame** for L_Ankle, L_Foot, R_Ankle, R_Foot; per foot the slower joint; score = mean over frames of
    ``ℓ · r · ā``. Lower is more physical. A sequence whose root never accelerates (a still body, or a
    constant velocity) scores 0 here: when the largest root acceleration is at most ``still_acceleration``
    (rounding level) the term is 0, where the reference divides 0 by 0 (NaN) or max-normalises rounding
    noise into an arbitrary value.

    Args:
        joints: (S, 24, 3) SMPL joint positions, metres, S >= 3.
        fps: frame rate (EDGE: 30; only the acceleration uses Δt, and the max-normalisation cancels it).
        up: the vertical axis (EDGE: ``"z"``; y-up data such as Bailando's need ``"y"``).
        still_acceleration: root accelerations up to this (m/s²) count as none (the still-body guard).

    Returns:
        The per-sequence score (float, >= 0).

    Raises:
        ConfigError: bad joints, fewer than 3 frames, bad ``fps`` or ``up``.
    """
    dt = 1.0 / _check_fps(fps)
    ax = _up_axis(up)
    if not (isinstance(still_acceleration, (int, float)) and np.isfinite(still_acceleration)
            and still_acceleration >= 0):
        raise ConfigError(f"still_acceleration: expected a finite value >= 0, got {still_acceleration!r}")
    p = _as_joints(joints, min_frames=3)
    flat = [i for i in range(3) if i != ax]
    root_v = (p[1:, 0, :] - p[:-1, 0, :]) / dt  # (S−1, 3)
    root_a = (root_v[1:] - root_v[:-1]) / dt  # (S−2, 3)
    root_a[:, ax] = np.maximum(root_a[:, ax], 0.0)
    acc = np.linalg.norm(root_a, axis=-1)
    peak = acc.max()
    if not peak > still_acceleration:
        return 0.0
    acc = acc / peak
    feet = p[:, list(PFC_FOOT_JOINTS)][:, :, flat]  # (S, 4, 2)
    foot_v = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)  # (S−2, 4)
    left = np.minimum(foot_v[:, 0], foot_v[:, 1])
    right = np.minimum(foot_v[:, 2], foot_v[:, 3])
    return float(np.mean(left * right * acc))


def pfc_dataset_score(sequences: Sequence[ArrayLike | float], *, fps: float = 30, up: Axis = "z") -> float:
    """Dataset PFC: 10⁴ × the mean of the per-sequence terms (the number EDGE's paper reports).

    Source: EDGE ``eval/eval_pfc.py`` (spec dance.md §6.7). The reference's subsampling of 1000 files when
    more are given (which crashes there) is not reproduced: every sequence counts.

    Args:
        sequences: per-sequence inputs, each either an (S, 24, 3) joint array (scored with
            :func:`physical_foot_contact`) or an already computed per-sequence term (a number).
        fps: frame rate of the joint arrays.
        up: vertical axis of the joint arrays.

    Returns:
        10⁴ × mean per-sequence term.

    Raises:
        ConfigError: an empty list, a bad element, or bad ``fps`` / ``up``.
    """
    if isinstance(sequences, np.ndarray) and sequences.ndim == 3:
        raise ConfigError("sequences: expected a list of sequences, got a single (S, 24, 3) array")
    items = list(sequences)
    if not items:
        raise ConfigError("sequences: expected at least one sequence, got none")
    scores = []
    for i, item in enumerate(items):
        arr = np.asarray(item) if not isinstance(item, (int, float)) else np.asarray(float(item))
        if arr.ndim == 0:
            val = float(arr)
            if not (np.isfinite(val) and val >= 0):
                raise ConfigError(f"sequences[{i}]: expected a finite non-negative per-sequence PFC, got {val!r}")
            scores.append(val)
        else:
            try:
                scores.append(physical_foot_contact(arr, fps=fps, up=up))
            except ConfigError as exc:
                raise ConfigError(f"sequences[{i}]: {exc}") from exc
    return 1e4 * float(np.mean(scores))


def foot_skating_ratio(
    joints: ArrayLike,
    *,
    fps: float = 60,
    up: Axis = "y",
    height_threshold: float = 0.05,
    speed_threshold: float = 0.5,
    foot_joints: Sequence[int] = PFC_FOOT_JOINTS,
    floor: float | None = None,
) -> float:
    """Fraction of frame steps in which some foot joint touches the floor while sliding (foot skating).

    choreocam's metric (issue 8 §3), not from a paper's code. A foot joint is *in contact* during the step
    t → t+1 when its height above the floor is below ``height_threshold`` at both frames; it *skates* when,
    in contact, its horizontal speed exceeds ``speed_threshold``. The ratio counts the steps in which at
    least one foot joint skates, over all T−1 steps. The floor is the lowest height any foot joint reaches
    in the sequence unless given. Defaults (5 cm, 0.5 m/s = 2.5 cm per frame at 20 fps) follow the skate
    ratio used in motion-diffusion evaluations; speeds are per second, so the ratio does not change with
    the frame rate for the same motion.

    Args:
        joints: (T, J, 3) joint positions, metres, T >= 2 (SMPL joints by default).
        fps: frame rate.
        up: the vertical axis (choreocam / Bailando: ``"y"``; EDGE: ``"z"``).
        height_threshold: contact height above the floor, metres.
        speed_threshold: horizontal speed above which a contact slides, metres per second.
        foot_joints: indices of the foot joints tested (default ankles and feet, SMPL 7, 10, 8, 11).
        floor: floor height, metres; ``None`` = the minimum foot-joint height of the sequence.

    Returns:
        The ratio in [0, 1].

    Raises:
        ConfigError: bad joints, thresholds, joint indices, ``fps`` or ``up``.
    """
    fps = _check_fps(fps)
    ax = _up_axis(up)
    p = _as_joints(joints, min_frames=2)
    idx = list(foot_joints)
    if not idx or any(isinstance(i, bool) or not isinstance(i, (int, np.integer)) for i in idx):
        raise ConfigError(f"foot_joints: expected a non-empty list of joint indices, got {foot_joints!r}")
    if any(i < 0 or i >= p.shape[1] for i in idx):
        raise ConfigError(f"foot_joints: indices must lie in [0, {p.shape[1]}), got {foot_joints!r}")
    for name, val in (("height_threshold", height_threshold), ("speed_threshold", speed_threshold)):
        if not (isinstance(val, (int, float)) and np.isfinite(val) and val >= 0):
            raise ConfigError(f"{name}: expected a finite non-negative number, got {val!r}")
    if floor is not None and not (isinstance(floor, (int, float)) and np.isfinite(floor)):
        raise ConfigError(f"floor: expected a finite height or None, got {floor!r}")
    feet = p[:, idx]  # (T, F, 3)
    height = feet[..., ax]
    base = float(height.min()) if floor is None else float(floor)
    low = (height - base) < height_threshold  # (T, F)
    contact = low[1:] & low[:-1]
    flat = [i for i in range(3) if i != ax]
    speed = np.linalg.norm(feet[1:, :, flat] - feet[:-1, :, flat], axis=-1) * fps  # (T−1, F)
    skating = (contact & (speed > speed_threshold)).any(axis=1)
    return float(skating.mean())
