"""In-betweening of VMD keys: MMD's Bezier easing, bone and camera tracks sampled at any frame rate.

Conventions:

* Time is measured in VMD frames (1/30 s). Output frame ``f`` at ``fps`` samples VMD time
  ``u = f · 30 / fps``; the output covers every VMD frame from 0 to the last key
  (:func:`frame_count`). A window of it starts at ``first_frame``: its output frame ``i`` is
  frame ``first_frame + i`` of the whole timeline and equals it exactly, so a long motion can be
  sampled a few frames at a time. Values are returned exactly as stored in the keys (MMD left-handed
  coordinates, radians, degrees); converting to right-handed is the caller's choice
  (:mod:`choreocam.geometry.coordinates`).
* A curve is ``(x1, x2, y1, y2)`` in 0..127 (see :mod:`choreocam.formats.vmd`): the cubic
  Bezier from (0, 0) to (1, 1) with control points P1 = (x1, y1)/127 and P2 = (x2, y2)/127.
  :func:`bezier_ease` solves x → s by bisection to 1e-9 and returns y(s). Key frames are never
  evaluated through a curve: a frame on a key takes the key's values exactly.
* ``mode="mmd"`` (default) is MMD's playback: between keys A and B the curves stored on key **B**
  apply, one per channel (bones: X, Y, Z translation and the rotation, which is slerped; cameras:
  target X, Y, Z, the rotation curve for all three Euler angles, which are lerped — not slerped —,
  distance, view angle). Before the first key the first key holds, after the last the last; for
  cameras, keys one frame apart are a cut: A holds until B. Bones without keys stay at rest.
  When two keys share a bone (or camera) and a frame, the later one in the file wins.
* ``mode="dcm"`` (cameras only) reproduces the DanceCamera3D preprocessing that produced the DCM
  dataset (its ``camera_interpolation_vmd``): output frames 0 … T−1 at 30 fps, T being the last
  key's frame (which is itself not emitted); between keys A and B the target-X curve of key **A**
  drives every channel, solved by the reference's bisection (stop when |x − Bx(s)| ≤ 1e−5,
  control points in float32); cuts are not special. Use it only to regenerate DCM-derived data.
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.core.limits import MAX_VMD_FRAME, check_fps, check_vmd_frame
from choreocam.geometry.rotations import quaternion_slerp

__all__ = [
    "MMD_FPS",
    "BoneKeys",
    "BoneSamples",
    "CameraKeys",
    "CameraSamples",
    "bezier_ease",
    "bezier_ease_reference",
    "check_first_frame",
    "split_curves",
    "frame_count",
    "sample_bones",
    "sample_camera",
    "sample_times",
]

#: VMD keys are counted in frames of 1/30 s.
MMD_FPS = 30.0
_BISECTION_STEPS = 32  # 2**-32 in s: |Bx(s) - x| < 1e-9


def frame_count(last_frame: float, fps: float = MMD_FPS) -> int:
    """Output frames needed to cover VMD frames 0..``last_frame`` at ``fps``: ⌊last·fps/30⌋ + 1.

    Raises:
        ConfigError: bad ``fps``, or ``last_frame`` past :data:`choreocam.core.limits.MAX_VMD_FRAME` (10 hours).
    """
    _check_fps(fps)
    check_vmd_frame(last_frame, source="the motion")
    return int(math.floor(last_frame * fps / MMD_FPS + 1e-9)) + 1


def sample_times(n_frames: int, fps: float = MMD_FPS, *, first_frame: int = 0) -> np.ndarray:
    """VMD time (in 1/30 s frames) of output frames ``first_frame``..``first_frame + n_frames − 1``.

    Frame ``f`` is at ``f · 30 / fps`` (float64), the same value whichever window it is sampled in.

    Raises:
        ConfigError: bad ``fps`` or ``first_frame`` (:func:`check_first_frame`).
    """
    _check_fps(fps)
    first_frame = check_first_frame(first_frame, fps)
    return np.arange(first_frame, first_frame + n_frames, dtype=np.float64) * (MMD_FPS / fps)


def check_first_frame(first_frame: object, fps: float = MMD_FPS) -> int:
    """The first output frame of a window as an int: whole, ≥ 0, at most 10 hours in (as key frames are).

    Raises:
        ConfigError: not a whole number, negative, or past :data:`choreocam.core.limits.MAX_VMD_FRAME`.
    """
    ok = isinstance(first_frame, numbers.Integral) and not isinstance(first_frame, bool)
    if not ok and isinstance(first_frame, numbers.Real) and not isinstance(first_frame, bool):
        ok = math.isfinite(float(first_frame)) and float(first_frame) == int(first_frame)
    limit = frame_count(MAX_VMD_FRAME, fps) - 1
    if not ok or not 0 <= int(first_frame) <= limit:  # type: ignore[call-overload]
        raise ConfigError(f"first_frame must be a whole number of frames in 0..{limit} (10 hours at {fps:g} fps), "
                          f"got {first_frame!r}")
    return int(first_frame)  # type: ignore[call-overload]


def _check_fps(fps: float) -> None:
    check_fps(fps)


def _bezier_x(s: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    t = 1.0 - s
    return 3.0 * s * t * t * p1 + 3.0 * s * s * t * p2 + s * s * s


def bezier_ease(x: np.ndarray, curves: np.ndarray) -> np.ndarray:
    """Eased weight y for progress ``x`` ∈ [0, 1] under MMD Bezier curves.

    Args:
        x: (...) progress between two keys.
        curves: (..., 4) curves ``(x1, x2, y1, y2)`` in 0..127, broadcastable against ``x``.

    Returns:
        (...) float64 weights; exactly 0 at x = 0 and 1 at x = 1; linear curves (x1 = y1 and
        x2 = y2) return x unchanged. Only the other elements are solved (most MMD curves are linear).
    """
    curves = np.asarray(curves)
    x = np.asarray(x, dtype=np.float64)
    shape = np.broadcast_shapes(x.shape, curves.shape[:-1])
    x = np.broadcast_to(x, shape)
    c = np.broadcast_to(curves, (*shape, 4))
    out = np.array(np.clip(x, 0.0, 1.0))  # an ndarray even for 0-d input
    need = ((c[..., 0] != c[..., 2]) | (c[..., 1] != c[..., 3])) & (x > 0.0) & (x < 1.0)
    if not need.any():
        return out
    cc = c[need].astype(np.float64) / 127.0
    s = _bezier_t(x[need], cc[:, 0], cc[:, 1])  # Bx is monotone for control points in [0, 1]
    out[need] = _bezier_x(s, cc[:, 2], cc[:, 3])  # same polynomial with the y coordinates
    return out


def _bezier_t(x: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The Bezier parameter s at which the x polynomial reaches ``x`` (bisection; Bx is monotone)."""
    lo = np.zeros(np.shape(x))
    hi = np.ones(np.shape(x))
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (lo + hi)
        below = _bezier_x(mid, x1, x2) < x
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return np.where(x <= 0.0, 0.0, np.where(x >= 1.0, 1.0, 0.5 * (lo + hi)))


def split_curves(curves: np.ndarray, x_from: np.ndarray | float, x_to: np.ndarray | float) -> np.ndarray:
    """The MMD curves that ease only the part ``x_from .. x_to`` of a key segment, as a segment of its own.

    A segment eased by ``curves`` and cut at progress ``x_from`` (a new key there) and ``x_to`` keeps its in-betweens
    when the cut part is eased by the result: the cubic's piece between the parameters that reach ``x_from`` and
    ``x_to`` (de Casteljau blossoms), rescaled to the unit square and rounded to MMD's 0..127 grid (the only
    error: under 1/254 of the segment's change). A piece where the curve does not rise (y flat) becomes linear;
    a linear curve is returned as it is.

    Args:
        curves: (..., 4) curves ``(x1, x2, y1, y2)`` in 0..127.
        x_from, x_to: progress in [0, 1] with ``x_from < x_to``, broadcastable against ``curves[..., 0]``.

    Returns:
        (..., 4) uint8 curves.

    Raises:
        ValueError: progress outside [0, 1] or not increasing.
    """
    c = np.asarray(curves, dtype=np.float64) / 127.0
    a = np.asarray(x_from, dtype=np.float64)
    b = np.asarray(x_to, dtype=np.float64)
    if np.any(a < 0.0) or np.any(b > 1.0) or np.any(a >= b):
        raise ValueError(f"split_curves needs 0 <= x_from < x_to <= 1, got {a!r} and {b!r}")
    shape = np.broadcast_shapes(c.shape[:-1], a.shape, b.shape)
    c = np.broadcast_to(c, (*shape, 4))
    a, b = np.broadcast_to(a, shape), np.broadcast_to(b, shape)
    ta, tb = _bezier_t(a, c[..., 0], c[..., 1]), _bezier_t(b, c[..., 0], c[..., 1])
    points = np.stack([np.zeros((*shape, 2)), c[..., [0, 2]], c[..., [1, 3]], np.ones((*shape, 2))], axis=-2)

    def blossom(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        p = points
        for s in (u, v, w):  # one de Casteljau level per argument
            s = s[..., None, None]
            p = (1.0 - s) * p[..., :-1, :] + s * p[..., 1:, :]
        return p[..., 0, :]

    q0, q1, q2, q3 = blossom(ta, ta, ta), blossom(ta, ta, tb), blossom(ta, tb, tb), blossom(tb, tb, tb)
    span = q3 - q0
    ok = span > 1e-9
    safe = np.where(ok, span, 1.0)
    r1, r2 = (q1 - q0) / safe, (q2 - q0) / safe
    flat = ~ok.all(axis=-1)
    out = np.stack([r1[..., 0], r2[..., 0], r1[..., 1], r2[..., 1]], axis=-1)
    out = np.where(flat[..., None], np.array([20.0, 107.0, 20.0, 107.0]) / 127.0, out)
    out = np.clip(np.rint(out * 127.0), 0, 127).astype(np.uint8)
    raw = np.broadcast_to(np.asarray(curves), out.shape)
    linear = (raw[..., 0] == raw[..., 2]) & (raw[..., 1] == raw[..., 3])
    return np.where(linear[..., None], raw, out).astype(np.uint8)  # a linear curve stays as it is


def bezier_ease_reference(x: np.ndarray, curves: np.ndarray) -> np.ndarray:
    """The DanceCamera3D reference's bisection (``model/VmdBezier.py``), vectorized.

    Control points are float32 ``v/127``; starting from s = 0.5 it halves [lo, hi] while
    |x − Bx(s)| > 1e−5 and returns By(s). Used by ``mode="dcm"`` only.
    """
    c = (np.asarray(curves, dtype=np.float32) / np.float32(127.0)).astype(np.float64)
    x = np.asarray(x, dtype=np.float64)
    x1, x2, y1, y2, x = np.broadcast_arrays(c[..., 0], c[..., 1], c[..., 2], c[..., 3], x)
    lo = np.zeros(x.shape)
    hi = np.ones(x.shape)
    s = np.full(x.shape, 0.5)
    for _ in range(64):
        bx = _bezier_x(s, x1, x2)
        active = np.abs(x - bx) > 1e-5
        if not active.any():
            break
        go_down = active & (x < bx)
        go_up = active & ~(x < bx)
        hi = np.where(go_down, s, hi)
        lo = np.where(go_up, s, lo)
        s = np.where(active, 0.5 * (lo + hi), s)
    return _bezier_x(s, y1, y2)


# -- bones ---------------------------------------------------------------------------------------
@dataclass
class BoneSamples:
    """Keyed local bone animation sampled per output frame (values as stored: left-handed).

    Attributes:
        fps: output frame rate.
        times: (F,) VMD time of each output frame.
        translation: (F, B, 3) float64 translation offsets from the rest pose.
        rotation: (F, B, 4) float64 unit quaternions (x, y, z, w), identity for unkeyed bones.
        keyed: (B,) bool, whether any key drives the bone.
    """

    fps: float
    times: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    keyed: np.ndarray


def _unique_last(group: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Indices that sort by (group, frame) keeping, for duplicate (group, frame), the last in input order."""
    order = np.lexsort((np.arange(len(frames)), frames, group))
    g, f = group[order], frames[order]
    keep = np.ones(len(order), bool)
    keep[:-1] = (g[1:] != g[:-1]) | (f[1:] != f[:-1])
    return order[keep]


@dataclass
class BoneKeys:
    """Bone keys as plain arrays (decode a VMD with :mod:`choreocam.convert.mmd_playback`).

    Attributes:
        bone: (K,) int, the bone each key drives (-1: ignore the key, e.g. a name the model lacks).
        frame: (K,) int key frames.
        translation: (K, 3) translation offsets.
        rotation: (K, 4) quaternions (x, y, z, w).
        curves: (K, 4, 4) curves of the X, Y, Z and rotation channels, each (x1, x2, y1, y2).
    """

    bone: np.ndarray
    frame: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    curves: np.ndarray


def sample_bones(
    keys: BoneKeys,
    n_bones: int,
    *,
    fps: float = MMD_FPS,
    n_frames: int | None = None,
    first_frame: int = 0,
) -> BoneSamples:
    """Sample bone keys with MMD semantics (see the module docstring), vectorized over frames and bones.

    Args:
        keys: the keys, any order.
        n_bones: number of bones B of the output.
        fps: output frame rate.
        n_frames: output frames; default covers VMD frames 0..last key (:func:`frame_count`), from
            ``first_frame`` on (none when it is past the last key).
        first_frame: the timeline frame of output frame 0 (output frame i samples VMD time
            ``(first_frame + i) · 30 / fps``); the samples equal those frames of the whole timeline.

    Returns:
        :class:`BoneSamples` with (F, B, ...) arrays.

    Raises:
        ConfigError: keys of inconsistent shapes, a bone outside ``n_bones``, or a bad ``first_frame``.
    """
    bone_of_key = np.asarray(keys.bone, dtype=np.int64)
    n_keys = len(bone_of_key)
    for name, arr, tail in (("frame", keys.frame, ()), ("translation", keys.translation, (3,)),
                            ("rotation", keys.rotation, (4,)), ("curves", keys.curves, (4, 4))):
        if np.shape(arr) != (n_keys, *tail):
            raise ConfigError(f"BoneKeys.{name} must have shape {(n_keys, *tail)}, got {np.shape(arr)}")
    if n_keys and bone_of_key.max() >= n_bones:
        raise ConfigError(f"BoneKeys.bone holds bone {bone_of_key.max()} but there are only {n_bones} bones")
    valid = np.nonzero(bone_of_key >= 0)[0]
    frames_all = np.asarray(keys.frame, dtype=np.int64)
    first_frame = check_first_frame(first_frame, fps)
    if n_frames is None:
        n_frames = max(0, frame_count(int(frames_all[valid].max()) if len(valid) else 0, fps) - first_frame)
    u = sample_times(n_frames, fps, first_frame=first_frame)
    translation = np.zeros((n_frames, n_bones, 3))
    rotation = np.zeros((n_frames, n_bones, 4))
    rotation[..., 3] = 1.0
    keyed = np.zeros(n_bones, bool)
    if len(valid) == 0 or n_frames == 0:
        return BoneSamples(fps, u, translation, rotation, keyed)

    sel = valid[_unique_last(bone_of_key[valid], frames_all[valid])]
    bone = bone_of_key[sel]
    frame = frames_all[sel].astype(np.float64)
    pos = np.asarray(keys.translation, dtype=np.float64)[sel]
    quat = np.asarray(keys.rotation, dtype=np.float64)[sel]
    norm = np.linalg.norm(quat, axis=-1, keepdims=True)
    quat = np.where(norm > 0, quat / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 0.0, 1.0]))
    curves = np.asarray(keys.curves)[sel]  # (K, 4, 4)

    bones_keyed, start, count = np.unique(bone, return_index=True, return_counts=True)
    keyed[bones_keyed] = True
    span = 2.0 ** math.ceil(math.log2(max(frame.max(), u[-1]) + 2.0))
    composite = bone * span + frame
    query = bones_keyed[:, None] * span + u[None, :]  # (Bk, F)
    idx = np.searchsorted(composite, query, side="right") - 1
    first = start[:, None]
    last = (start + count - 1)[:, None]
    a = np.clip(idx, first, last)
    b = np.minimum(a + 1, last)
    fa, fb = frame[a], frame[b]
    interior = (u[None, :] > fa) & (b > a)
    x = np.where(interior, (u[None, :] - fa) / np.where(interior, fb - fa, 1.0), 0.0)
    w = bezier_ease(x[..., None], curves[b])  # (Bk, F, 4): curves of key B
    w = np.where(interior[..., None], w, 0.0)
    t = pos[a] + (pos[b] - pos[a]) * w[..., :3]
    r = quaternion_slerp(quat[a], quat[b], w[..., 3])
    translation[:, bones_keyed] = np.swapaxes(t, 0, 1)
    rotation[:, bones_keyed] = np.swapaxes(r, 0, 1)
    return BoneSamples(fps, u, translation, rotation, keyed)


# -- cameras -------------------------------------------------------------------------------------
@dataclass
class CameraSamples:
    """A camera track sampled per output frame, values as stored (left-handed target, radians, degrees).

    Attributes:
        fps: output frame rate.
        times: (F,) VMD time of each output frame.
        distance: (F,) signed distance.
        target: (F, 3) interest point.
        rotation: (F, 3) Euler angles (x, y, z) in radians.
        fov: (F,) vertical view angle in degrees (float).
        perspective: (F,) uint8 perspective flag of the key in effect (0 = perspective).
    """

    fps: float
    times: np.ndarray
    distance: np.ndarray
    target: np.ndarray
    rotation: np.ndarray
    fov: np.ndarray
    perspective: np.ndarray


@dataclass
class CameraKeys:
    """Camera keys as plain arrays (see :class:`CameraSamples` for units).

    Attributes:
        frame: (K,) int key frames.
        distance: (K,) signed distances.
        target: (K, 3) interest points.
        rotation: (K, 3) Euler angles.
        fov: (K,) view angles in degrees.
        perspective: (K,) perspective flags.
        curves: (K, 6, 4) curves of target X, Y, Z, rotation, distance and view angle, each (x1, x2, y1, y2).
    """

    frame: np.ndarray
    distance: np.ndarray
    target: np.ndarray
    rotation: np.ndarray
    fov: np.ndarray
    perspective: np.ndarray
    curves: np.ndarray

    def channels(self) -> np.ndarray:
        """(K, 8) float64 [target x, y, z, rotation x, y, z, distance, fov]."""
        return np.concatenate(
            [np.asarray(self.target), np.asarray(self.rotation), np.asarray(self.distance)[:, None],
             np.asarray(self.fov)[:, None]], axis=1,
        ).astype(np.float64)

    def select(self, index: np.ndarray) -> CameraKeys:
        return CameraKeys(*(np.asarray(getattr(self, f))[index] for f in
                            ("frame", "distance", "target", "rotation", "fov", "perspective", "curves")))


def sample_camera(
    keys: CameraKeys,
    *,
    fps: float = MMD_FPS,
    mode: Literal["mmd", "dcm"] = "mmd",
    n_frames: int | None = None,
) -> CameraSamples:
    """Sample camera keys; see the module docstring for the two modes.

    Args:
        keys: camera keys in any order.
        fps: output frame rate (``mode="dcm"`` requires 30).
        mode: ``"mmd"`` (MMD playback) or ``"dcm"`` (the DCM preprocessing).
        n_frames: output frames (``"mmd"`` only); default covers frames 0..last key.

    Raises:
        ConfigError: no keys, an unknown mode, or an fps other than 30 in ``"dcm"`` mode.
    """
    n_keys = len(keys.frame)
    for name, tail in (("distance", ()), ("target", (3,)), ("rotation", (3,)), ("fov", ()), ("perspective", ()),
                       ("curves", (6, 4))):
        if np.shape(getattr(keys, name)) != (n_keys, *tail):
            got = np.shape(getattr(keys, name))
            raise ConfigError(f"CameraKeys.{name} must have shape {(n_keys, *tail)}, got {got}")
    if n_keys == 0:
        raise ConfigError("the motion has no camera keys to sample")
    if mode not in ("mmd", "dcm"):
        raise ConfigError(f"interpolation mode must be 'mmd' or 'dcm', got {mode!r}")
    _check_fps(fps)
    frames_all = np.asarray(keys.frame, dtype=np.int64)
    check_vmd_frame(int(frames_all.max()), source="the camera motion")
    sel = _unique_last(np.zeros(n_keys, np.int64), frames_all)
    if len(sel) < n_keys:
        warnings.warn(f"{n_keys - len(sel)} camera keys share a frame with a later key; the later one is used",
                      stacklevel=2)
    k = keys.select(sel)
    frame = k.frame.astype(np.float64)
    values = k.channels()
    curves = np.asarray(k.curves)

    if mode == "dcm":
        if fps != MMD_FPS:
            raise ConfigError(f"the 'dcm' interpolation mode samples at 30 fps only, got fps={fps}")
        n = int(frame[-1])
        u = np.arange(n, dtype=np.float64)
    else:
        n = frame_count(frame[-1], fps) if n_frames is None else int(n_frames)
        u = sample_times(n, fps)
    a = np.clip(np.searchsorted(frame, u, side="right") - 1, 0, len(frame) - 1)
    b = np.minimum(a + 1, len(frame) - 1)
    fa, fb = frame[a], frame[b]
    interior = (u > fa) & (b > a)
    if mode == "mmd":
        interior &= fb - fa > 1.0  # keys one frame apart are a cut: hold A
    x = np.where(interior, (u - fa) / np.where(interior, fb - fa, 1.0), 0.0)
    if mode == "mmd":
        w6 = bezier_ease(x[:, None], curves[b])  # (F, 6) per-channel curves of key B
        w = w6[:, [0, 1, 2, 3, 3, 3, 4, 5]]
    else:
        w = np.repeat(bezier_ease_reference(x, curves[a, 0])[:, None], 8, axis=1)  # key A's target-X curve
    w = np.where(interior[:, None], w, 0.0)
    if mode == "mmd":
        v = values[a] + (values[b] - values[a]) * w
    else:
        v = values[a] * (1.0 - w) + values[b] * w  # the reference's v0·(1−w) + v1·w
    return CameraSamples(
        fps=float(fps), times=u, distance=v[:, 6], target=v[:, 0:3], rotation=v[:, 3:6], fov=v[:, 7],
        perspective=np.asarray(k.perspective)[a],
    )
