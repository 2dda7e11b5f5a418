"""Dense camera channels → sparse MMD camera keys with fitted Bezier curves, and the camera VMD.

Channels are MMD's stored values per frame, in :meth:`choreocam.geometry.interpolation.CameraKeys.channels`
order: [target x, y, z (left-handed), rotation x, y, z (radians), distance, view angle (degrees)].
MMD eases each key segment with one curve per *curve channel* stored on the segment's end key:
target X, Y, Z, rotation (shared by the three Euler angles), distance and view angle
(:data:`CURVE_GROUPS`); a curve is (x1, x2, y1, y2) in 0..127.

Fitting (:func:`fit_keys`) is greedy refinement: start with keys at both ends of a shot; for each
segment choose, per curve channel, the candidate curve of a 7⁴ grid of control points that minimises
the squared error of the eased in-between against the dense channels (a closed-form sum over frames,
vectorized over candidates); where the worst frame is off by more than the tolerance, insert a key at
that frame and refit both halves. Keys inside a shot stay at least two frames apart, because MMD treats
keys one frame apart as a cut.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.formats.vmd import CAMERA_KEY_DTYPE, LINEAR_CURVE, VmdMotion, encode_camera_curves
from choreocam.geometry.interpolation import bezier_ease

__all__ = ["CURVE_GROUPS", "FittedKeys", "camera_motion", "fit_keys"]

#: Channel indices eased by each of MMD's six camera curves.
CURVE_GROUPS: tuple[tuple[int, ...], ...] = ((0,), (1,), (2,), (3, 4, 5), (6,), (7,))
_GRID = np.array([0, 21, 42, 64, 85, 106, 127])
#: (8, 6) 0/1 matrix: channel c belongs to curve channel g.
_GROUPS = np.array([[c in g for g in CURVE_GROUPS] for c in range(8)], np.float64)
_TABLE_POINTS = 256
_FIT_SAMPLES = 32


@lru_cache(maxsize=1)
def _candidates() -> tuple[np.ndarray, np.ndarray]:
    """(C, 4) candidate curves (x1, x2, y1, y2) and their (C, 257) eased values on a uniform x grid."""
    g = np.stack(np.meshgrid(_GRID, _GRID, _GRID, _GRID, indexing="ij"), axis=-1).reshape(-1, 4)
    g = np.concatenate([np.array([LINEAR_CURVE]), g])  # the exact linear curve first: ties pick it
    x = np.linspace(0.0, 1.0, _TABLE_POINTS + 1)
    table = bezier_ease(x[None, :], g[:, None, :])
    return g.astype(np.uint8), table


def _eval_table(table: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Rows of ``table`` linearly interpolated at progress ``x``: (rows, len(x))."""
    pos = np.clip(x, 0.0, 1.0) * _TABLE_POINTS
    i0 = np.minimum(pos.astype(np.int64), _TABLE_POINTS - 1)
    f = pos - i0
    return table[:, i0] * (1.0 - f) + table[:, i0 + 1] * f


class FittedKeys:
    """Keys of one shot: ``index`` (k,) positions in the dense track, ``curves`` (k, 6, 4) on each key.

    The first key's curves are linear (nothing is eased into a shot's first key).
    """

    def __init__(self, index: np.ndarray, curves: np.ndarray) -> None:
        self.index = index
        self.curves = curves


@lru_cache(maxsize=512)
def _segment_samples(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sampled interior frames (m,) of an n-frame segment, every candidate's eased values there (C, m) and
    their squared sums (C,): the same for every segment of that length (cached; shots repeat lengths)."""
    _, table = _candidates()
    interior = np.arange(1, n)
    if interior.size > _FIT_SAMPLES:
        interior = np.unique(np.linspace(1, n - 1, _FIT_SAMPLES).round().astype(np.int64))
    y = _eval_table(table, interior / n)
    return interior, y, (y ** 2).sum(axis=1)


def _fit_segment(values: np.ndarray, a: int, b: int, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Best curves (6, 4) of segment a → b and the per-frame scaled error (b − a + 1,) of the eased result."""
    curves, table = _candidates()
    seg = values[a:b + 1]
    n = b - a
    v0, delta = seg[0], seg[-1] - seg[0]
    interior, y, ysq = _segment_samples(n)
    best = np.zeros(len(CURVE_GROUPS), np.int64)
    if interior.size:
        # per curve channel g: Σ_{c∈g} s_c² Σ_m (v0_c + δ_c·y_m − v_c,m)² = ysq·Σ s²δ² − 2·y·(r·s²δ) + const; the
        # constant (Σ r² s²) is the same for every candidate and is left out of the argmin
        w2 = scale ** 2
        a6 = (delta ** 2 * w2) @ _GROUPS
        r6 = ((seg[interior] - v0) * (2.0 * delta * w2)) @ _GROUPS  # (m, 6)
        best = np.argmin(ysq[:, None] * a6[None, :] - y @ r6, axis=0)
    chosen = table[best]  # (6, 257)
    w6 = _eval_table(chosen, np.arange(n + 1) / n)  # (6, n + 1)
    w = w6[[0, 1, 2, 3, 3, 3, 4, 5]].T  # (n + 1, 8)
    err = (np.abs(v0 + delta * w - seg) * scale).max(axis=1)
    return curves[best], err


def fit_keys(channels: np.ndarray, *, scale: np.ndarray, tolerance: float, min_gap: int = 2) -> FittedKeys:
    """Fit sparse keys with Bezier curves to one shot's dense channels (module docstring).

    Args:
        channels: (n, 8) dense channels of the shot's frames.
        scale: (8,) weight of each channel's error (e.g. the distance for the rotation angles, so that
            every error is in MMD units at the aim point).
        tolerance: the largest scaled error allowed at any frame.
        min_gap: the least number of frames between two keys of the shot (>= 2: one frame apart is a cut).

    Returns:
        :class:`FittedKeys`; the first and the last frame are always keys.
    """
    v = np.asarray(channels, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 8 or v.shape[0] < 1:
        raise ConfigError(f"channels must have shape (frames >= 1, 8), got {v.shape}")
    if min_gap < 2:
        raise ConfigError(f"min_gap must be >= 2 (keys one frame apart are a cut), got {min_gap}")
    scale = np.asarray(scale, dtype=np.float64)
    n = v.shape[0]
    linear = np.tile(np.array(LINEAR_CURVE, np.uint8), (6, 1))
    if n == 1:
        return FittedKeys(np.array([0]), linear[None])
    if n - 1 < min_gap:  # too short to ease: hold the first frame, jump to the last on the last frame
        return FittedKeys(np.array([0, n - 1]), np.stack([linear, linear]))
    done: dict[int, np.ndarray] = {0: linear}
    stack = [(0, n - 1)]
    while stack:
        a, b = stack.pop()
        curves, err = _fit_segment(v, a, b, scale)
        if err.max() <= tolerance or b - a < 2 * min_gap:
            done[b] = curves
            continue
        inner = err[min_gap:b - a - min_gap + 1]
        k = a + min_gap + int(np.argmax(inner))
        stack.append((k, b))
        stack.append((a, k))
    index = np.array(sorted(done), dtype=np.int64)
    return FittedKeys(index, np.stack([done[i] for i in index.tolist()]))


def camera_motion(frames: np.ndarray, values: np.ndarray, curves: np.ndarray) -> VmdMotion:
    """A camera VMD (``VmdMotion.new_camera()``) from key frames, (K, 8) channel values and (K, 6, 4) curves.

    View angles are rounded to integer degrees; the perspective flag is 0 (perspective).

    Raises:
        ConfigError: mismatched shapes, repeated or negative frames, or non-finite values.
    """
    frames = np.asarray(frames, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    k = frames.shape[0]
    if values.shape != (k, 8) or np.shape(curves) != (k, 6, 4):
        raise ConfigError(f"camera keys need (K,) frames, (K, 8) values and (K, 6, 4) curves; got {frames.shape}, "
                          f"{values.shape}, {np.shape(curves)}")
    if k and (frames.min() < 0 or np.unique(frames).size != k):
        raise ConfigError("camera key frames must be non-negative and distinct")
    if not np.isfinite(values).all():
        raise ConfigError("camera key values contain NaN or infinite numbers")
    keys = np.zeros(k, CAMERA_KEY_DTYPE)
    keys["frame"] = frames
    keys["target"] = values[:, 0:3]
    keys["rotation"] = values[:, 3:6]
    keys["distance"] = values[:, 6]
    keys["fov"] = np.rint(values[:, 7]).astype(np.int64)
    keys["interpolation"] = encode_camera_curves(np.asarray(curves))
    keys["perspective"] = 0
    motion = VmdMotion.new_camera()
    motion.cameras = keys
    return motion
