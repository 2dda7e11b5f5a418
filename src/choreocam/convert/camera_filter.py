"""Camera post-processing of DanceCamera3D (spec dancecamera3d.md §7.2): keyframes, then smoothing between them.

A generated camera is noisy frame to frame but may contain deliberate jumps (cuts). The
post-processing of the reference (``scripts/camera_filter_multicut.py``) therefore

1. finds *keyframes* on the eye path: each eye channel is denoised with the exact 1-D
   total-variation solution (:func:`tv_denoise_1d`, λ = 10·√(N/2) for N frames); every pair of
   frames where a denoised channel changes value is a change point; change points closer than 30
   frames chain into one cluster, and each cluster gives one keyframe at its midpoint
   (:func:`detect_keyframes`, :func:`cluster_change_points`);
2. smooths every channel with a Savitzky–Golay filter on each segment between keyframes on its
   own, so that nothing is smoothed across a cut (:func:`smooth_between_keyframes`);
3. rebuilds an orthonormal camera basis (:func:`postprocess_camera`).

Where this differs from the reference, on purpose:

* **The last cluster is kept.** The reference never emits the last open cluster (spec §10.2), so
  a cut in the final stretch of a song was smoothed over; here every cluster gives a keyframe.
* **No change points is not an error** (the reference raises IndexError): the keyframes are then
  just ``[0]`` and the whole track is one segment.
* **A keyframe is the first frame of the new segment.** A change point ``i`` means the denoised
  value differs between frames ``i`` and ``i + 1``; the reference starts the new segment at the
  cluster midpoint ``i`` itself, so for a hard cut the last frame of the old shot is filtered with
  the new shot. Here the keyframe is midpoint + 1 — for a single change point, exactly the first
  frame after the jump — which also rules out the zero-length first segment of the reference
  (spec §10.2). Change points are looked for on every adjacent pair, including the last one
  (the reference stops one pair short, at i = N − 3).
* **An option, off by default: the keyframe at the largest jump** (``anchor="jump"``). Next to a
  hard cut the TV dual is saturated, so a moving shot gets small extra steps right after the jump;
  they join the cut's cluster and pull the reference's midpoint up to ``gap / 2`` frames into the
  new shot. Anchoring the keyframe after the cluster's largest jump keeps it on the cut.
* **Orientation is smoothed as axes, not as Euler angles.** The reference smooths the Euler angles
  (rx, ry, rz) and recomputes the axes; that breaks where an angle wraps at ±π and depends on the
  Euler convention. Here the three axis vectors are smoothed channel by channel and each frame is
  projected back to the nearest rotation (polar decomposition), which is convention-free and
  agrees with the reference to first order for small changes.

Conventions: frames along axis 0; the eye is in MMD units (right-handed), axes are unit vectors
with ``x_axis × y_axis = −z_axis`` (``z_axis`` is the facing direction, :mod:`choreocam.geometry.camera`),
the view angle in degrees. Everything is numpy/scipy; the only loop over frames is the TV solver,
which is inherently sequential (one O(N) pass per channel on Python floats).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from choreocam.core.errors import ConfigError

__all__ = [
    "CLUSTER_GAP",
    "SG_ORDER",
    "SG_WINDOW",
    "FilteredCamera",
    "cluster_change_points",
    "detect_keyframes",
    "postprocess_camera",
    "smooth_between_keyframes",
    "tv_denoise_1d",
    "tv_lambda",
]

#: Change points less than this many frames apart chain into one cluster (spec §7.2).
CLUSTER_GAP = 30
#: Largest Savitzky–Golay window (frames, odd) and the polynomial order (spec §7.2).
SG_WINDOW = 75
SG_ORDER = 2


# --------------------------------------------------------------------------------------------- validation


def _int(value: object, name: str, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or int(value) < minimum:
        raise ConfigError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _lam(lam: object) -> float:
    if isinstance(lam, bool) or not isinstance(lam, numbers.Real) or math.isnan(float(lam)) or float(lam) < 0:
        raise ConfigError(f"lam (the TV weight) must be a real number >= 0 (inf allowed), got {lam!r}")
    return float(lam)


def _finite(x: object, name: str, *, ndim: int | None = None, tail: tuple[int, ...] = ()) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array, got {type(x).__name__}") from exc
    if ndim is not None and a.ndim != ndim:
        raise ConfigError(f"{name} must have {ndim} dimension(s), got shape {a.shape}")
    if tail and (a.ndim != 1 + len(tail) or a.shape[1:] != tail):
        want = ", ".join(["N", *map(str, tail)])
        raise ConfigError(f"{name} must have shape ({want}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{name} must be finite; frame {int(np.argwhere(~np.isfinite(a))[0][0])} is not")
    return a


# --------------------------------------------------------------------------------------------- TV denoising


def tv_lambda(n_frames: int) -> float:
    """The reference's TV weight for a track of ``n_frames`` frames: λ = ½·(√(N/2)/5·100) = 10·√(N/2).

    E.g. 900 frames (30 s at 30 fps) → λ ≈ 212.1; 5400 frames (3 min) → λ ≈ 519.6.
    """
    n = _int(n_frames, "n_frames", minimum=1)
    return 10.0 * math.sqrt(n / 2.0)


def tv_denoise_1d(y: object, lam: float) -> np.ndarray:
    """Exact 1-D total-variation denoising: argmin_x ½‖x − y‖² + λ·Σ_i |x_{i+1} − x_i|.

    Condat's direct algorithm (L. Condat, "A direct algorithm for 1-D total variation denoising",
    IEEE Signal Processing Letters 20(11), 2013), in the form with the corrected right boundary. It
    scans the signal once, keeping the current segment's start, the interval [v_min, v_max] its
    value can still take, and the two running dual values u_min, u_max (the cumulative residual
    Σ (v − y) for the two bounds). When a bound can no longer be continued without the dual leaving
    [−λ, λ], the segment is closed with that bound as its value and the scan restarts behind it.
    The result is exactly piecewise constant: every segment value is one float, assigned once, so
    ``x[i + 1] != x[i]`` is a reliable change test (an iterative solver would leave tiny spurious
    steps). Optimality is the dual certificate u_k = Σ_{i≤k} (x_i − y_i) ∈ [−λ, λ] with
    u_k = λ·sign(x_{k+1} − x_k) at every jump and Σ (x − y) = 0 (tested).

    Args:
        y: (N,) signal.
        lam: λ ≥ 0. λ = 0 returns ``y``; λ = ∞ (or any λ ≥ max_k |Σ_{i≤k}(y_i − ȳ)|) the mean.

    Returns:
        (N,) float64 minimiser.

    Raises:
        ConfigError: ``y`` is not a finite 1-D array, or λ is negative or NaN.
    """
    y = _finite(y, "y", ndim=1)
    lam = _lam(lam)
    n = len(y)
    if n == 0 or lam == 0.0:
        return y.copy()
    if math.isinf(lam):
        return np.full(n, y.mean())
    return np.asarray(_condat(y.tolist(), lam), dtype=np.float64)


def _condat(y: list[float], lam: float) -> list[float]:
    """Condat's direct TV algorithm on Python floats (λ > 0 finite, len(y) ≥ 1)."""
    n = len(y)
    x = [0.0] * n
    last = n - 1
    k = k0 = k_lo = k_hi = 0  # current sample, segment start, last positions where u_min = λ / u_max = −λ
    v_lo, v_hi = y[0] - lam, y[0] + lam  # the segment value lies in [v_lo, v_hi]
    u_lo, u_hi = lam, -lam  # dual values belonging to v_lo and v_hi
    two_lam = 2.0 * lam
    while True:
        while k == last:  # right boundary: the dual must end at 0
            if u_lo < 0.0:  # v_lo too high: close [k0, k_lo] at v_lo, a negative jump follows
                x[k0 : k_lo + 1] = [v_lo] * (k_lo + 1 - k0)
                k = k_lo = k0 = k_lo + 1
                v_lo, u_lo = y[k0], lam
                u_hi = v_lo + u_lo - v_hi
            elif u_hi > 0.0:  # v_hi too low: close [k0, k_hi] at v_hi, a positive jump follows
                x[k0 : k_hi + 1] = [v_hi] * (k_hi + 1 - k0)
                k = k_hi = k0 = k_hi + 1
                v_hi, u_hi = y[k0], -lam
                u_lo = v_hi + u_hi - v_lo
            else:  # the last segment: its value makes the dual end at exactly 0
                v_lo += u_lo / (k - k0 + 1)
                x[k0 : k + 1] = [v_lo] * (k + 1 - k0)
                return x
        u_lo += y[k + 1] - v_lo
        if u_lo < -lam:  # negative jump after k_lo
            x[k0 : k_lo + 1] = [v_lo] * (k_lo + 1 - k0)
            k = k_lo = k_hi = k0 = k_lo + 1
            v_lo = y[k0]
            v_hi = v_lo + two_lam
            u_lo, u_hi = lam, -lam
            continue
        u_hi += y[k + 1] - v_hi
        if u_hi > lam:  # positive jump after k_hi
            x[k0 : k_hi + 1] = [v_hi] * (k_hi + 1 - k0)
            k = k_lo = k_hi = k0 = k_hi + 1
            v_hi = y[k0]
            v_lo = v_hi - two_lam
            u_lo, u_hi = lam, -lam
            continue
        k += 1  # no jump: extend the segment, tightening the bounds where the dual saturates
        if u_lo >= lam:
            k_lo = k
            v_lo += (u_lo - lam) / (k - k0 + 1)
            u_lo = lam
        if u_hi <= -lam:
            k_hi = k
            v_hi += (u_hi + lam) / (k - k0 + 1)
            u_hi = -lam


# --------------------------------------------------------------------------------------------- keyframes


def cluster_change_points(changes: object, *, gap: int = CLUSTER_GAP, jumps: object | None = None) -> np.ndarray:
    """Keyframes (segment starts, first 0) from change points by the reference's greedy chaining.

    Sorted unique change points chain while each is less than ``gap`` frames after the previous
    one. By default (the reference's rule) a chain [left, right] gives the keyframe
    ⌊(left + right)/2⌋ + 1 — the first frame after the chain's midpoint change (a change point
    ``i`` separates frames ``i`` and ``i + 1``). With ``jumps``, the keyframe follows the change
    with the largest jump instead (first of equals), which puts a hard cut on its frame even when
    the TV solution adds small steps around it. Unlike the reference, the last chain is kept and an
    empty set is allowed.

    Args:
        changes: (K,) non-negative integer change points (any order; repeats allowed without ``jumps``).
        gap: chaining distance in frames (≥ 1).
        jumps: optional (K,) non-negative jump sizes, one per change point (then no repeats).

    Returns:
        (M,) int64 strictly increasing keyframes, ``[0, …]``.
    """
    gap = _int(gap, "gap", minimum=1)
    c = np.asarray(changes)
    if c.ndim != 1 or (c.size and not np.issubdtype(c.dtype, np.integer)) or (c.size and c.min() < 0):
        raise ConfigError(f"changes must be a 1-D array of non-negative integers, got {c.dtype} {c.shape}")
    c = c.astype(np.int64)
    if jumps is not None:
        j = _finite(jumps, "jumps", ndim=1)
        if len(j) != len(c) or np.any(j < 0) or len(np.unique(c)) != len(c):
            raise ConfigError(
                f"jumps must be {len(c)} non-negative sizes, one per distinct change point, got shape {j.shape}"
            )
        order = np.argsort(c, kind="stable")
        c, j = c[order], j[order]
    else:
        c = np.unique(c)
    if c.size == 0:
        return np.zeros(1, np.int64)
    breaks = np.flatnonzero(np.diff(c) >= gap)
    first = np.concatenate([[0], breaks + 1])
    last = np.concatenate([breaks, [c.size - 1]])
    if jumps is None:
        keys = (c[first] + c[last]) // 2 + 1
    else:  # a loop over clusters
        keys = np.array([c[a + int(np.argmax(j[a : b + 1]))] + 1 for a, b in zip(first, last, strict=True)])
    return np.unique(np.concatenate([[0], keys]))


def detect_keyframes(
    eye: object, *, lam: float | None = None, gap: int = CLUSTER_GAP, anchor: str = "midpoint"
) -> np.ndarray:
    """Keyframes (segment starts) of a camera from its eye path (spec §7.2 keyframe detection).

    Each eye channel is TV-denoised with λ (default :func:`tv_lambda` (N)); the change points of
    the three channels are pooled (a frame pair where any denoised channel changes) and clustered
    by :func:`cluster_change_points`.

    Args:
        eye: (N, 3) eye positions (MMD units).
        lam: TV weight; ``None`` → 10·√(N/2).
        gap: clustering distance in frames.
        anchor: where a cluster's keyframe goes: ``"midpoint"`` (the reference) or ``"jump"``
            (after its largest jump of the denoised eye, in the Euclidean norm).

    Returns:
        (M,) int64 keyframes: 0 first, strictly increasing, all < N. ``keys[1:]`` are the cuts.
    """
    eye = _finite(eye, "eye", tail=(3,))
    n = len(eye)
    if n == 0:
        raise ConfigError("eye must have at least one frame, got 0")
    if anchor not in ("midpoint", "jump"):
        raise ConfigError(f"anchor must be 'midpoint' or 'jump', got {anchor!r}")
    lam = tv_lambda(n) if lam is None else _lam(lam)
    steps = np.diff(np.stack([tv_denoise_1d(eye[:, c], lam) for c in range(3)], axis=1), axis=0)  # (N − 1, 3)
    changes = np.flatnonzero(np.any(steps != 0.0, axis=1))
    jumps = np.linalg.norm(steps[changes], axis=1) if anchor == "jump" else None
    keys = cluster_change_points(changes, gap=gap, jumps=jumps)
    return keys[keys < n]


# --------------------------------------------------------------------------------------------- smoothing


def _keyframes(keyframes: object, n: int) -> np.ndarray:
    k = np.asarray(keyframes)
    if k.ndim != 1 or (k.size and not np.issubdtype(k.dtype, np.integer)):
        raise ConfigError(f"keyframes must be a 1-D integer array, got {k.dtype} {k.shape}")
    k = k.astype(np.int64)
    if k.size and (np.any(np.diff(k) <= 0) or k[0] < 0 or k[-1] >= n):
        raise ConfigError(f"keyframes must be strictly increasing frames in [0, {n}), got {k.tolist()}")
    return k if k.size and k[0] == 0 else np.concatenate([[0], k])


def smooth_between_keyframes(
    track: object, keyframes: object, *, window: int = SG_WINDOW, order: int = SG_ORDER
) -> np.ndarray:
    """Savitzky–Golay smoothing of every segment between keyframes on its own (spec §7.2).

    Segment j is frames [k_j, k_{j+1}) (the last runs to the end). Its window is the segment
    length, minus one if even, capped at ``window``; the order is ``order``, lowered to window − 1
    for short segments (so a segment of one or two frames is left as it is).
    ``scipy.signal.savgol_filter`` with its default ``mode="interp"`` filters along frames; every
    channel independently. Polynomials up to degree ``order`` pass unchanged.

    Args:
        track: (N, ...) values per frame (any trailing shape).
        keyframes: segment starts, strictly increasing in [0, N); 0 is added if missing.
        window: largest window, odd ≥ 1.
        order: polynomial order ≥ 0.

    Returns:
        float64 array shaped like ``track``.
    """
    track = _finite(track, "track")
    if track.ndim == 0 or len(track) == 0:
        raise ConfigError(f"track must have shape (N, ...) with N >= 1, got {track.shape}")
    window = _int(window, "window", minimum=1)
    if window % 2 == 0:
        raise ConfigError(f"window must be odd, got {window}")
    order = _int(order, "order", minimum=0)
    n = len(track)
    keys = _keyframes(keyframes, n)
    out = track.copy()
    bounds = np.append(keys, n)
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):  # one call per segment
        w = min(b - a if (b - a) % 2 else b - a - 1, window)
        p = min(order, w - 1)
        if w > 1 and p < w - 1:  # p = w − 1 would reproduce the data exactly
            out[a:b] = savgol_filter(track[a:b], w, p, axis=0)
    return out


# --------------------------------------------------------------------------------------------- the camera


@dataclass(frozen=True)
class FilteredCamera:
    """A post-processed camera track: (N, 3) arrays, (N,) view angle, the keyframes used and the cuts.

    Attributes:
        eye: (N, 3) smoothed eye positions.
        x_axis, y_axis, z_axis: (N, 3) orthonormal right / up / facing axes, x × y = −z.
        fov: (N,) smoothed vertical view angle in degrees.
        keyframes: (M,) segment starts, 0 first.
        cuts: (M − 1,) ``keyframes[1:]``: frames where a new segment starts.
    """

    eye: np.ndarray
    x_axis: np.ndarray
    y_axis: np.ndarray
    z_axis: np.ndarray
    fov: np.ndarray
    keyframes: np.ndarray
    cuts: np.ndarray


def _nearest_rotation(m: np.ndarray) -> np.ndarray:
    """(N, 3, 3) → nearest proper rotations in the Frobenius norm (polar decomposition via SVD)."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    u[:, :, 2] *= d[:, None]
    return u @ vt


def postprocess_camera(
    eye: object,
    x_axis: object,
    y_axis: object,
    z_axis: object,
    fov: object,
    *,
    keyframes: object | None = None,
    lam: float | None = None,
    gap: int = CLUSTER_GAP,
    anchor: str = "midpoint",
    window: int = SG_WINDOW,
    order: int = SG_ORDER,
) -> FilteredCamera:
    """Keyframe detection and Savitzky–Golay smoothing of a whole camera track (spec §7.2).

    The keyframes come from :func:`detect_keyframes` on the eye (or are given). Eye, view angle and
    the three axis vectors are smoothed by :func:`smooth_between_keyframes`; each frame's smoothed
    basis [x, y, −z] is then replaced by the nearest rotation, so the output axes are orthonormal
    and right-handed (module docstring: the reference smooths Euler angles instead).

    Args:
        eye: (N, 3) eye positions.
        x_axis, y_axis, z_axis: (N, 3) right / up / facing axes of a right-handed camera.
        fov: (N,) vertical view angle in degrees.
        keyframes: segment starts to use instead of detecting them.
        lam, gap, anchor: passed to :func:`detect_keyframes`.
        window, order: passed to :func:`smooth_between_keyframes`.

    Returns:
        :class:`FilteredCamera`.

    Raises:
        ConfigError: shapes differ, values are not finite, or a frame's axes are not right-handed.
    """
    eye = _finite(eye, "eye", tail=(3,))
    n = len(eye)
    if n == 0:
        raise ConfigError("eye must have at least one frame, got 0")
    axes = [_finite(a, name, tail=(3,)) for a, name in ((x_axis, "x_axis"), (y_axis, "y_axis"), (z_axis, "z_axis"))]
    fov = _finite(fov, "fov", ndim=1)
    for a, name in zip([*axes, fov], ["x_axis", "y_axis", "z_axis", "fov"], strict=True):
        if len(a) != n:
            raise ConfigError(f"{name} has {len(a)} frames but eye has {n}")
    basis = np.stack([axes[0], axes[1], -axes[2]], axis=-1)  # columns right, up, back
    det = np.linalg.det(basis)
    if np.any(det <= 0.5):
        bad = int(np.flatnonzero(det <= 0.5)[0])
        raise ConfigError(
            f"camera axes must be a right-handed orthonormal basis with x × y = −z; frame {bad} has "
            f"det[x, y, −z] = {det[bad]:.3g}"
        )
    keys = detect_keyframes(eye, lam=lam, gap=gap, anchor=anchor) if keyframes is None else _keyframes(keyframes, n)
    smooth = smooth_between_keyframes(
        np.concatenate([eye, fov[:, None], basis.reshape(n, 9)], axis=1), keys, window=window, order=order
    )
    rot = _nearest_rotation(smooth[:, 4:].reshape(n, 3, 3))
    return FilteredCamera(
        eye=smooth[:, :3],
        x_axis=np.ascontiguousarray(rot[:, :, 0]),
        y_axis=np.ascontiguousarray(rot[:, :, 1]),
        z_axis=-rot[:, :, 2],
        fov=smooth[:, 3],
        keyframes=keys,
        cuts=keys[1:],
    )
