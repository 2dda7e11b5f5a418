"""Kinetic (72-d) and geometric (32-d) dance features of the Bailando / AIST++ evaluation protocol.

Sources: Bailando ``utils/features/kinetic.py``, ``utils/features/manual_new.py`` and
``utils/features/utils.py`` (= the AIST++ API ``aist_plusplus/features``), spec dance.md §7.1–§7.3.
The reference loops over frames and joints in Python; here every feature is computed with whole-array
NumPy operations over frames and joints (and over a leading batch axis when given one).

Input convention (spec §7.1): 24 SMPL joints in SMPL order, **metres, y-up, 60 fps**. The protocol's
"zero start" (subtract the frame-0 root position from every joint of every frame) is applied by
:func:`dance_kinetic_features` unless ``zero_start=False``; it matters only for the reference's
energy term, which is a position feature because of the precedence bug kept by
``variant="bailando"``. The geometric feature is translation invariant.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError

__all__ = [
    "GEOMETRIC_FEATURE_NAMES",
    "KINETIC_FEATURE_NAMES",
    "SMPL_FEATURE_JOINT_NAMES",
    "dance_geometric_features",
    "dance_kinetic_features",
    "apply_zero_start",
]

#: The 24 joint names the reference extractors use, in SMPL order (spec §2.1, "EDGE/Bailando name").
SMPL_FEATURE_JOINT_NAMES: tuple[str, ...] = (
    "root", "lhip", "rhip", "belly", "lknee", "rknee", "spine", "lankle", "rankle", "chest", "ltoes", "rtoes",
    "neck", "linshoulder", "rinshoulder", "head", "lshoulder", "rshoulder", "lelbow", "relbow", "lwrist",
    "rwrist", "lhand", "rhand",
)  # fmt: skip

#: Names of the 72 kinetic entries, joint-major: ``<joint>_h`` (horizontal kinetic energy),
#: ``<joint>_v`` (vertical kinetic energy), ``<joint>_e`` (energy expenditure).
KINETIC_FEATURE_NAMES: tuple[str, ...] = tuple(
    f"{name}_{kind}" for name in SMPL_FEATURE_JOINT_NAMES for kind in ("h", "v", "e")
)

# Reference rest-pose coordinates hard-coded in the AIST++ / Bailando manual extractor (SMPL male, beta 0;
# spec §2.1, §7.3). The body constants are distances between them.
_REF_LSHOULDER = np.array([1.99113488e-01, 2.36807942e-01, -1.80702247e-02])
_REF_LELBOW = np.array([4.54445392e-01, 2.21158922e-01, -4.10167128e-02])
_REF_RSHOULDER = np.array([-1.91692337e-01, 2.36928746e-01, -1.23055102e-02])
_REF_LHIP = np.array([5.64076714e-02, -3.23069185e-01, 1.09197125e-02])
_REF_RHIP = np.array([-6.24834076e-02, -3.31302464e-01, 1.50412619e-02])
_HL = float(np.linalg.norm(_REF_LSHOULDER - _REF_LELBOW))  # humerus length 0.256838
_SW = float(np.linalg.norm(_REF_LSHOULDER - _REF_RSHOULDER))  # shoulder width 0.390848
_HW = float(np.linalg.norm(_REF_LHIP - _REF_RHIP))  # hip width 0.119247

# Virtual points appended after the 24 joints (spec §7.3).
_VIRTUAL = ("zero", "y_unit", "minus_y_unit", "y_min")
_IDX = {name: i for i, name in enumerate(SMPL_FEATURE_JOINT_NAMES + _VIRTUAL)}

# The 32 relational tests of manual_new.py, in output order (spec §7.3 table). ``move`` lists only the three
# joints it uses (the reference's fourth argument is ignored).
_GEOMETRIC_TESTS: tuple[tuple[str, tuple[str, ...], object], ...] = (
    ("nmove", ("neck", "rhip", "lhip", "rwrist"), 1.8 * _HL),
    ("nmove", ("neck", "lhip", "rhip", "lwrist"), 1.8 * _HL),
    ("nplane", ("chest", "neck", "neck", "rwrist"), 0.2 * _HL),
    ("nplane", ("chest", "neck", "neck", "lwrist"), 0.2 * _HL),
    ("move", ("belly", "chest", "chest"), 1.8 * _HL),
    ("move", ("belly", "chest", "chest"), 1.8 * _HL),
    ("angle", ("relbow", "rshoulder", "relbow", "rwrist"), (0.0, 110.0)),
    ("angle", ("lelbow", "lshoulder", "lelbow", "lwrist"), (0.0, 110.0)),
    ("nplane", ("lshoulder", "rshoulder", "lwrist", "rwrist"), 2.5 * _SW),
    ("move", ("lwrist", "rwrist", "rwrist"), 1.4 * _HL),
    ("move", ("rwrist", "root", "lwrist"), 1.4 * _HL),
    ("move", ("lwrist", "root", "rwrist"), 1.4 * _HL),
    ("fast", ("rwrist",), 2.5 * _HL),
    ("fast", ("lwrist",), 2.5 * _HL),
    ("plane", ("root", "lhip", "ltoes", "rankle"), 0.38 * _HL),
    ("plane", ("root", "rhip", "rtoes", "lankle"), 0.38 * _HL),
    ("nplane", ("zero", "y_unit", "y_min", "rankle"), 1.2 * _HL),
    ("nplane", ("zero", "y_unit", "y_min", "lankle"), 1.2 * _HL),
    ("nplane", ("lhip", "rhip", "lankle", "rankle"), 2.1 * _HW),
    ("angle", ("rknee", "rhip", "rknee", "rankle"), (0.0, 110.0)),
    ("angle", ("lknee", "lhip", "lknee", "lankle"), (0.0, 110.0)),
    ("fast", ("rankle",), 2.5 * _HL),
    ("fast", ("lankle",), 2.5 * _HL),
    ("angle", ("neck", "root", "rshoulder", "relbow"), (25.0, 180.0)),
    ("angle", ("neck", "root", "lshoulder", "lelbow"), (25.0, 180.0)),
    ("angle", ("neck", "root", "rhip", "rknee"), (50.0, 180.0)),
    ("angle", ("neck", "root", "lhip", "lknee"), (50.0, 180.0)),
    ("plane", ("rankle", "neck", "lankle", "root"), 0.5 * _HL),
    ("angle", ("neck", "root", "zero", "y_unit"), (70.0, 110.0)),
    ("nplane", ("zero", "minus_y_unit", "y_min", "rwrist"), -1.2 * _HL),
    ("nplane", ("zero", "minus_y_unit", "y_min", "lwrist"), -1.2 * _HL),
    ("fast", ("root",), 2.3 * _HL),
)

#: Readable names of the 32 geometric entries (``test(joints...)``).
GEOMETRIC_FEATURE_NAMES: tuple[str, ...] = tuple(f"{kind}({','.join(args)})" for kind, args, _ in _GEOMETRIC_TESTS)


def _as_joints(joints: ArrayLike, *, min_frames: int, name: str = "joints") -> np.ndarray:
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a numeric (T, 24, 3) joint array, got {type(joints).__name__}") from exc
    if arr.ndim < 3 or arr.shape[-2:] != (24, 3):
        raise ConfigError(f"{name}: expected shape (T, 24, 3) or (B, T, 24, 3) (SMPL joints, metres), got {arr.shape}")
    if arr.shape[-3] < min_frames:
        raise ConfigError(f"{name}: expected at least {min_frames} frames, got {arr.shape[-3]}")
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"{name}: joint positions contain NaN or infinite values")
    return arr


def _check_fps(fps: float) -> float:
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not fps > 0:
        raise ConfigError(f"fps: expected a positive frame rate, got {fps!r}")
    if not np.isfinite(fps):
        raise ConfigError(f"fps: expected a finite frame rate, got {fps!r}")
    return float(fps)


def apply_zero_start(joints: ArrayLike) -> np.ndarray:
    """Subtract the frame-0 root position from every joint of every frame (the protocol's "zero start").

    Source: Bailando ``utils/metrics_new.py`` / ``extract_aist_features.py`` (spec dance.md §7.1).

    Args:
        joints: (T, 24, 3) or (B, T, 24, 3) joint positions, metres.

    Returns:
        float64 array of the same shape with ``joints[..., 0, 0, :]`` moved to the origin.

    Raises:
        ConfigError: ``joints`` is not a finite (…, T, 24, 3) array.
    """
    arr = _as_joints(joints, min_frames=1)
    return arr - arr[..., :1, :1, :]


def _window_sum(x: np.ndarray, out_len: int, *, radius: int = 2) -> np.ndarray:
    """``out[k] = Σ_{o=-radius..radius} x[k+o]`` over valid indices of ``x`` (axis -3), k = 0…out_len−1."""
    n = x.shape[-3]
    pad = [(0, 0)] * x.ndim
    pad[-3] = (radius, out_len + radius - n)
    xp = np.pad(x, pad)
    out = xp[..., 0:out_len, :, :].copy()
    for o in range(1, 2 * radius + 1):
        out += xp[..., o : o + out_len, :, :]
    return out


def _window_count(n: int, out_len: int, *, radius: int = 2) -> np.ndarray:
    k = np.arange(out_len)
    return (np.minimum(k + radius, n - 1) - np.maximum(k - radius, 0) + 1).astype(np.float64)


def dance_kinetic_features(
    joints: ArrayLike,
    *,
    fps: float = 60,
    variant: Literal["bailando", "fixed"] = "bailando",
    zero_start: bool = True,
) -> np.ndarray:
    """Kinetic feature vector of one dance (72-d) as the Bailando / AIST++ protocol computes it.

    Source: Bailando ``utils/features/kinetic.py`` + ``utils/features/utils.py`` (spec dance.md §7.2);
    window w = 2 frames, Δt = 1/fps (1/60 in the protocol). Per joint, in joint-major order
    ``[h_0, v_0, e_0, h_1, …]``:

    * ``h`` = mean over i = 1…T−1 of ‖V_i,xz‖², ``v`` = mean of V_i,y², where V_i is the mean velocity of
      the displacements ``p_m − p_{m−1}`` with m ∈ [i−2, i+2] ∩ [1, T−1];
    * ``e`` = mean over i of ‖mean over m ∈ [i−2, i+2] ∩ [1, T−2] of (v₂ − v₁)/Δt‖ with
      v₂ = (p_{m+1} − p_m)/Δt and, for ``variant="bailando"``, the reference's
      ``v₁ = p_m − p_{m−1}/Δt`` (operator-precedence bug: published numbers need it; ``e`` is then
      ≈ 3600 × the mean distance from the first-frame root), for ``variant="fixed"`` the intended
      ``v₁ = (p_m − p_{m−1})/Δt`` (the later AIST++ API fix, a true mean acceleration magnitude).

    Args:
        joints: (T, 24, 3) SMPL joint positions, metres, y-up, T >= 3; or (B, T, 24, 3) for a batch of
            equal-length dances.
        fps: frame rate of ``joints`` (the protocol resamples to 60 fps first).
        variant: ``"bailando"`` (reference bug kept) or ``"fixed"``.
        zero_start: subtract the frame-0 root position first (the protocol does; only ``e`` of
            ``"bailando"`` depends on it).

    Returns:
        (72,) float32 (or (B, 72)).

    Raises:
        ConfigError: bad shape / non-finite joints, fewer than 3 frames, bad ``fps`` or ``variant``.
    """
    if variant not in ("bailando", "fixed"):
        raise ConfigError(f"variant: expected 'bailando' or 'fixed', got {variant!r}")
    dt = 1.0 / _check_fps(fps)
    p = _as_joints(joints, min_frames=3)
    if zero_start:
        p = p - p[..., :1, :1, :]
    t = p.shape[-3]
    d = p[..., 1:, :, :] - p[..., :-1, :, :]  # (…, T−1, J, 3), d[k] = p[k+1] − p[k]
    vel = _window_sum(d, t - 1) / (_window_count(t - 1, t - 1)[:, None, None] * dt)
    h = (vel[..., 0] ** 2 + vel[..., 2] ** 2).mean(axis=-2)  # (…, J)
    v = (vel[..., 1] ** 2).mean(axis=-2)
    # acceleration terms for m = 1…T−2 (index m−1)
    v2 = d[..., 1:, :, :] / dt
    if variant == "bailando":
        v1 = p[..., 1:-1, :, :] - p[..., :-2, :, :] / dt
    else:
        v1 = d[..., :-1, :, :] / dt
    acc = (v2 - v1) / dt  # (…, T−2, J, 3)
    acc_sum = _window_sum(acc, t - 1)
    acc_count = _window_count(t - 2, t - 1)
    e = np.linalg.norm(acc_sum / acc_count[:, None, None], axis=-1).mean(axis=-2)
    out = np.stack([h, v, e], axis=-1)  # (…, J, 3)
    return out.reshape(*out.shape[:-2], 72).astype(np.float32)


def _dot(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Dot product over the component axis (-2) of (…, 3, N) arrays."""
    return u[..., 0, :] * n[..., 0, :] + u[..., 1, :] * n[..., 1, :] + u[..., 2, :] * n[..., 2, :]


def _norm(u: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(u, u))


def _unit_dot(u: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(u · n) / ‖n‖ (NaN / ±inf where ‖n‖ = 0, as the reference)."""
    return _dot(u, n) / _norm(n)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the component axis (-2) of (…, 3, N) arrays."""
    a0, a1, a2 = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    b0, b1, b2 = b[..., 0, :], b[..., 1, :], b[..., 2, :]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-2)


def dance_geometric_features(
    joints: ArrayLike,
    *,
    fps: float = 60,
    frame_time: float | None = None,
) -> np.ndarray:
    """Geometric ("manual") feature vector of one dance (32-d), the fixed AIST++ extractor.

    Source: AIST++ API ``aist_plusplus/features/manual.py`` = Bailando ``utils/features/manual_new.py``
    (spec dance.md §7.3). 32 boolean relational tests (``move``, ``nmove``, ``plane``, ``nplane``,
    ``angle``, ``fast``) per frame n = 1…T−1 (frame n against n−1), averaged over frames → fractions in
    [0, 1]. Thresholds are multiples of the SMPL-male humerus length, shoulder width and hip width. The
    reference's quirks are kept: ``move`` ignores its fourth joint, and velocities are divided by a
    frame time of 1/120 s (a fairmotion default) although the data are 60 fps.

    Args:
        joints: (T, 24, 3) SMPL joint positions, metres, y-up, T >= 2; or (B, T, 24, 3).
        fps: frame rate of ``joints`` (the protocol: 60).
        frame_time: seconds the velocity tests divide displacements by. ``None`` keeps the reference's
            factor: ``1/(2·fps)``, i.e. exactly 1/120 s at the protocol's 60 fps. Pass ``1/fps`` for true
            velocities.

    Returns:
        (32,) float32 fractions (or (B, 32)).

    Raises:
        ConfigError: bad shape / non-finite joints, fewer than 2 frames, bad ``fps`` or ``frame_time``.
    """
    fps = _check_fps(fps)
    if frame_time is None:
        frame_time = 1.0 / (2.0 * fps)
    elif not (isinstance(frame_time, (int, float)) and np.isfinite(frame_time) and frame_time > 0):
        raise ConfigError(f"frame_time: expected a positive number of seconds or None, got {frame_time!r}")
    x = _as_joints(joints, min_frames=2)
    lead = x.shape[:-2]  # (…, T)
    virtual = np.zeros((*lead, 4, 3))
    virtual[..., 1, 1] = 1.0
    virtual[..., 2, 1] = -1.0
    virtual[..., 3, 1] = x[..., :, 1].min(axis=-1)
    x = np.concatenate([x, virtual], axis=-2)  # (…, T, 28, 3)
    x = np.ascontiguousarray(np.moveaxis(x, -3, -1))  # (…, 28, 3, T): time innermost for fast per-joint slices
    cur, prev = x[..., 1:], x[..., :-1]
    results = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for kind, names, thr in _GEOMETRIC_TESTS:
            idx = [_IDX[n] for n in names]
            pts = [cur[..., i, :, :] for i in idx]
            if kind == "move":
                a, b, c = pts
                u = (c - a) - (prev[..., idx[2], :, :] - prev[..., idx[0], :, :])
                res = _unit_dot(u, b - a) / frame_time > thr
            elif kind == "nmove":
                a, b, c, d = pts
                u = (d - a) - (prev[..., idx[3], :, :] - prev[..., idx[0], :, :])
                res = _unit_dot(u, _cross(c - a, b - a)) / frame_time > thr
            elif kind == "plane":
                a, b, c, d = pts
                res = _unit_dot(d - a, _cross(c - a, b - a)) > thr
            elif kind == "nplane":
                a, b, c, d = pts
                res = _unit_dot(d - c, b - a) > thr
            elif kind == "angle":
                a, b, c, d = pts
                j, k = b - a, d - c
                cosine = _dot(j, k) / (_norm(j) * _norm(k))
                ang = np.degrees(np.arccos(cosine))
                lo, hi = thr  # type: ignore[misc]
                res = (ang > lo) & (ang < hi)
            else:  # fast
                (a,) = pts
                res = _norm(a - prev[..., idx[0], :, :]) / frame_time > thr
            results.append(res.mean(axis=-1))
    return np.stack(results, axis=-1).astype(np.float32)
