"""Camera metrics of DanceCamera3D: visibility masks, kinetic and shot features, DMR, LCD, FID/Dist.

Protocol: DanceCamera3D (Wang et al., CVPR 2024), ``scripts/evaluate.py`` and
``my_utils/camera_features.py`` as specified in spec dancecamera3d.md §6.2 (visibility) and §8
(evaluation). Every function reproduces the reference's formulas exactly (index sets, normalisers,
the float32 cast of the kinetic features, the 1e−20 epsilons, the dropped last frame), vectorised
over frames instead of the reference's per-frame, per-joint Python loops.

Conventions: a camera is given per frame by its eye position ``eye`` (T, 3) and the unit axes
``x_axis`` (right), ``y_axis`` (up) and ``z_axis`` (facing, the viewing direction), each (T, 3),
right-handed, MMD units (the DCM ``CameraCentric`` layout ``camera_eye``/``camera_x``/``camera_y``/
``camera_z``), and the vertical view angle ``fov`` (T,) in **degrees**. Joints are (T, J, 3) world
positions in the same frame (J = 60 DCM joints, :data:`choreocam.geometry.skeletons.DCM_JOINTS`).
Masks are (T, J) visibility masks (bool or 0/1 integers; 1 = visible). The camera runs at 30 fps.

Set-level metrics (the numbers of the paper's Table 2):

* FID_k / Dist_k — :func:`fid_k`, :func:`dist_k` over :func:`camera_kinetic_features` of all pieces;
* FID_s / Dist_s — :func:`fid_s`, :func:`dist_s` over :func:`camera_shot_features` of all pieces;
* DMR — :func:`dancer_missing_rate`; LCD — :func:`limbs_capture_difference`.

FID and Dist are computed by :func:`choreocam.evaluation.fid.frechet_distance` and
:func:`choreocam.evaluation.fid.average_pairwise_distance` with the papers' standardisation (both
sets standardised with the ground-truth mean and population std + 1e−10, §8.3).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from choreocam.core.errors import ConfigError
from choreocam.evaluation.fid import Standardize, average_pairwise_distance, frechet_distance
from choreocam.geometry.camera import CameraPose, joint_visibility

__all__ = [
    "KINETIC_FEATURE_NAMES",
    "SHOT_FEATURE_NAMES",
    "camera_kinetic_features",
    "camera_shot_features",
    "camera_visibility",
    "dancer_missing_rate",
    "dist_k",
    "dist_s",
    "fid_k",
    "fid_s",
    "limbs_capture_difference",
    "stack_features",
]

#: Column names of :func:`camera_kinetic_features` (spec §8.1 order).
KINETIC_FEATURE_NAMES: tuple[str, ...] = (
    "E_v(eye)", "E_a(eye)", "E_v(z)", "E_a(z)", "E_v(y)", "E_a(y)", "E_v(x)", "E_a(x)", "E_v(fov)", "E_a(fov)",
)
#: Column names of :func:`camera_shot_features` (spec §8.2 order).
SHOT_FEATURE_NAMES: tuple[str, ...] = ("S3/S2", "S3/S1")

#: DanceCamera3D constants (spec §8.1/§8.2).
DCM_FPS = 30.0
KINETIC_CHUNK = 75
KINETIC_WINDOW = 2
SHOT_EPS = 1e-20

# Channels of the kinetic signal (eye, z, y, x, fov) inside the stacked (.., 13) array.
_GROUPS: tuple[slice, ...] = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 13))


# --------------------------------------------------------------------------------------------------
# input validation


def _as_array(x: ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name}: expected a numeric array, got {type(x).__name__}") from exc
    return arr


def _track(
    eye: ArrayLike, x_axis: ArrayLike, y_axis: ArrayLike, z_axis: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validated float64 copies of the eye and the three axes: four finite (T, 3) arrays."""
    out = []
    for name, value in (("eye", eye), ("x_axis", x_axis), ("y_axis", y_axis), ("z_axis", z_axis)):
        arr = _as_array(value, name)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ConfigError(f"{name}: expected shape (T, 3), got {arr.shape}")
        if out and arr.shape[0] != out[0].shape[0]:
            raise ConfigError(f"{name}: has {arr.shape[0]} frames but eye has {out[0].shape[0]}")
        if not np.all(np.isfinite(arr)):
            raise ConfigError(f"{name}: contains NaN or infinite values")
        out.append(arr)
    return out[0], out[1], out[2], out[3]


def _camera(
    eye: ArrayLike, x_axis: ArrayLike, y_axis: ArrayLike, z_axis: ArrayLike, fov: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Validated float64 copies: four (T, 3) arrays and fov (T,) in degrees within (0, 180)."""
    e, x, y, z = _track(eye, x_axis, y_axis, z_axis)
    f = _as_array(fov, "fov")
    if f.ndim == 2 and f.shape[1] == 1:
        f = f[:, 0]
    if f.ndim != 1:
        raise ConfigError(f"fov: expected shape (T,) in degrees, got {f.shape}")
    if f.shape[0] != e.shape[0]:
        raise ConfigError(f"fov: has {f.shape[0]} frames but eye has {e.shape[0]}")
    if not np.all(np.isfinite(f)):
        raise ConfigError("fov: contains NaN or infinite values")
    if np.any((f <= 0) | (f >= 180)):
        raise ConfigError(f"fov: expected view angles in degrees within (0, 180), got range [{f.min()}, {f.max()}]")
    return e, x, y, z, f


def _joints(joints: ArrayLike, n_frames: int, *, truncate: bool) -> np.ndarray:
    j = _as_array(joints, "joints")
    if j.ndim != 3 or j.shape[2] != 3 or j.shape[1] < 1:
        raise ConfigError(f"joints: expected shape (T, J, 3), got {j.shape}")
    if j.shape[0] < n_frames or (not truncate and j.shape[0] != n_frames):
        need = f"at least {n_frames}" if truncate else f"exactly {n_frames}"
        raise ConfigError(f"joints: has {j.shape[0]} frames, expected {need} (the camera's frame count)")
    j = j[:n_frames]
    if not np.all(np.isfinite(j)):
        raise ConfigError("joints: contains NaN or infinite values")
    return j


def _mask(mask: ArrayLike, name: str, *, n_joints: int | None = None) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2 or m.shape[1] < 1:
        raise ConfigError(f"{name}: expected a (T, J) visibility mask, got shape {m.shape}")
    if m.dtype != np.bool_:
        if not (np.issubdtype(m.dtype, np.number) and np.all((m == 0) | (m == 1))):
            raise ConfigError(f"{name}: expected a boolean or 0/1 mask, got values other than 0 and 1")
        m = m == 1
    if n_joints is not None and m.shape[1] != n_joints:
        raise ConfigError(f"{name}: has {m.shape[1]} joints, expected {n_joints}")
    return m


def _mask_list(masks: Sequence[ArrayLike], name: str) -> list[np.ndarray]:
    if isinstance(masks, np.ndarray) and masks.ndim == 2:
        raise ConfigError(f"{name}: expected a list of per-piece (T, J) masks, got one 2-D array")
    try:
        items = list(masks)
    except TypeError as exc:
        raise ConfigError(f"{name}: expected a list of per-piece (T, J) masks, got {type(masks).__name__}") from exc
    if not items:
        raise ConfigError(f"{name}: expected at least one mask, got an empty list")
    out = [_mask(m, f"{name}[{i}]") for i, m in enumerate(items)]
    j = out[0].shape[1]
    for i, m in enumerate(out):
        if m.shape[1] != j:
            raise ConfigError(f"{name}[{i}]: has {m.shape[1]} joints but {name}[0] has {j}")
    return out


# --------------------------------------------------------------------------------------------------
# per-piece features


def camera_visibility(
    eye: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
    z_axis: ArrayLike,
    fov: ArrayLike,
    joints: ArrayLike,
    *,
    truncate_joints: bool = True,
) -> np.ndarray:
    """Which joints the camera sees in each frame: the DCM "bone mask" (spec dancecamera3d.md §6.2).

    Protocol: DanceCamera3D ``my_utils/detect_bone_mask.py`` / ``scripts/create_dataset.py``. With
    v = p − eye, v_yz = v − (v·x)x and v_xz = v − (v·y)y, a joint is visible when
    v_yz·z ≥ cos(φ/2)‖v_yz‖ and v_xz·z ≥ cos(φ/2)‖v_xz‖: a square pyramid built from the vertical
    view angle φ in both directions, no aspect ratio, no near or far plane. Computed by
    :func:`choreocam.geometry.camera.joint_visibility` with ``rule="dcm"``.

    Args:
        eye: (T, 3) eye positions.
        x_axis: (T, 3) right axes.
        y_axis: (T, 3) up axes.
        z_axis: (T, 3) facing axes (viewing direction).
        fov: (T,) vertical view angles in degrees.
        joints: (T', J, 3) joint positions; with ``truncate_joints`` the first T frames are used
            (the reference pairs a result camera with the first frames of the GT joints), T' ≥ T.
        truncate_joints: allow T' > T (default); if False, T' must equal T.

    Returns:
        (T, J) bool mask, True = visible.

    Raises:
        ConfigError: mis-shaped, non-finite or mismatched inputs, or a view angle outside (0, 180).
    """
    e, x, y, z, f = _camera(eye, x_axis, y_axis, z_axis, fov)
    j = _joints(joints, e.shape[0], truncate=truncate_joints)
    pose = CameraPose(eye=e, x_axis=x, y_axis=y, z_axis=z)
    return np.asarray(joint_visibility(j, pose, f, rule="dcm"), dtype=bool)


def _windowed_energies(s: np.ndarray, *, dt: float, window: int) -> np.ndarray:
    """E_v and E_a per channel group of chunks s (C, L, 13) float32 → (C, 10) float64 (spec §8.1).

    Mirrors the reference exactly: first differences and second differences are formed in float32
    (the input dtype), added into float64 accumulators in the order j = −w … w; the windowed vector
    is divided by its term count (and Δt) before its norm is taken.
    """
    n_chunks, length, _ = s.shape
    dt32 = np.float32(dt)  # a Python float meets a float32 array: the reference computes in float32
    d = s[:, 1:] - s[:, :-1]  # (C, L−1, 13) float32; d[:, k−1] = s_k − s_{k−1}
    vel = d / dt32  # float32, as (s_{k+1} − s_k) / frame_time in the reference
    acc_terms = (vel[:, 1:] - vel[:, :-1]) / dt32  # (C, L−2, 13) float32; [:, k−1] = second difference at k
    i = np.arange(1, length)  # the frames i = 1 … L−1 of both sums
    sum_v = np.zeros((n_chunks, length - 1, s.shape[2]), dtype=np.float64)
    sum_a = np.zeros_like(sum_v)
    n_v = np.zeros(length - 1, dtype=np.int64)
    n_a = np.zeros(length - 1, dtype=np.int64)
    for j in range(-window, window + 1):  # a loop over the 2w+1 window offsets, not over frames
        k = i + j
        ok_v = (k - 1 >= 0) & (k < length)  # J_v(i)
        sum_v[:, ok_v] += d[:, k[ok_v] - 1]
        n_v += ok_v
        ok_a = (k - 1 >= 0) & (k + 1 < length)  # J_a(i)
        sum_a[:, ok_a] += acc_terms[:, k[ok_a] - 1]
        n_a += ok_a
    mean_v = sum_v / (n_v * dt)[None, :, None]
    mean_a = sum_a / n_a[None, :, None]
    out = np.empty((n_chunks, 2 * len(_GROUPS)), dtype=np.float64)
    for g, sl in enumerate(_GROUPS):
        speed = np.sqrt(np.sum(mean_v[..., sl] ** 2, axis=-1))  # v̄_i  (C, L−1)
        accel = np.sqrt(np.sum(mean_a[..., sl] ** 2, axis=-1))  # ā_i
        out[:, 2 * g] = np.sum(speed**2, axis=1) / (length - 1.0)  # E_v: mean squared speed, no ½
        out[:, 2 * g + 1] = np.sum(accel, axis=1) / (length - 1.0)  # E_a: mean acceleration, not squared
    return out


def camera_kinetic_features(
    eye: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
    z_axis: ArrayLike,
    fov: ArrayLike,
    *,
    chunk_length: int = KINETIC_CHUNK,
    window: int = KINETIC_WINDOW,
    fps: float = DCM_FPS,
) -> np.ndarray:
    """Camera kinetic features per non-overlapping chunk (spec dancecamera3d.md §8.1, FID_k / Dist_k).

    Protocol: DanceCamera3D ``my_utils/camera_features.py``. The camera is cut into
    ⌊T / chunk_length⌋ non-overlapping chunks from frame 0 (the tail is dropped). Within a chunk of
    length L, for each signal s ∈ (eye, z, y, x, fov), Δt = 1/fps and w = ``window``:

    * v̄ᵢ = ‖Σ_{j∈J_v(i)} (s_{i+j} − s_{i+j−1})‖ / (|J_v(i)|·Δt), J_v(i) = {j ∈ [−w, w] : i+j−1 ≥ 0, i+j < L};
    * E_v = Σ_{i=1}^{L−1} v̄ᵢ² / (L − 1);
    * āᵢ = ‖Σ_{j∈J_a(i)} (s_{i+j+1} − 2s_{i+j} + s_{i+j−1}) / Δt²‖ / |J_a(i)|,
      J_a(i) = {j ∈ [−w, w] : i+j−1 ≥ 0, i+j+1 < L};
    * E_a = Σ_{i=1}^{L−1} āᵢ / (L − 1).

    Inputs are cast to float32 and the differences formed in float32, accumulations in float64, as
    in the reference. Chunks never see frames of their neighbours.

    Args:
        eye: (T, 3) eye positions.
        x_axis: (T, 3) right axes.
        y_axis: (T, 3) up axes.
        z_axis: (T, 3) facing axes.
        fov: (T,) vertical view angles in degrees.
        chunk_length: frames per chunk L (75 = 2.5 s in the protocol), ≥ 3.
        window: half-width w of the smoothing window (2 in the protocol), ≥ 1.
        fps: frame rate (30 in the protocol), Δt = 1/fps.

    Returns:
        (⌊T / chunk_length⌋, 10) float64, columns :data:`KINETIC_FEATURE_NAMES`
        (E_v(eye), E_a(eye), E_v(z), E_a(z), E_v(y), E_a(y), E_v(x), E_a(x), E_v(fov), E_a(fov)).

    Raises:
        ConfigError: mis-shaped or non-finite inputs, or a bad ``chunk_length`` / ``window`` / ``fps``.
    """
    e, x, y, z, f = _camera(eye, x_axis, y_axis, z_axis, fov)
    if isinstance(chunk_length, bool) or not isinstance(chunk_length, (int, np.integer)) or chunk_length < 3:
        raise ConfigError(f"chunk_length: expected an integer >= 3, got {chunk_length!r}")
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ConfigError(f"window: expected an integer >= 1, got {window!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps: expected a finite frame rate > 0, got {fps!r}")
    n_chunks = e.shape[0] // chunk_length
    signal = np.concatenate([e, z, y, x, f[:, None]], axis=1).astype(np.float32)
    chunks = signal[: n_chunks * chunk_length].reshape(n_chunks, chunk_length, signal.shape[1])
    return _windowed_energies(chunks, dt=1.0 / fps, window=int(window))


def camera_shot_features(
    eye: ArrayLike,
    x_axis: ArrayLike,
    y_axis: ArrayLike,
    z_axis: ArrayLike,
    fov: ArrayLike,
    joints: ArrayLike,
    mask: ArrayLike,
    *,
    drop_last: bool = True,
    truncate_joints: bool = True,
) -> np.ndarray:
    """Camera shot features per frame: (S3/S2, S3/S1) (spec dancecamera3d.md §8.2, FID_s / Dist_s).

    Protocol: DanceCamera3D ``CameraShotFeatures``. For joint j, v = pⱼ − eye, a = v·z, b = v·y,
    c = v·x and the image coordinates are Y = b / (a + 1e−20), X = c / (a + 1e−20). Then

    * S3 (body inside the shot) = area of the axis-aligned bounding box of (X, Y) over the joints
      with ``mask`` = 1 (0 if none);
    * S1 (whole body) = bounding-box area over all joints with a > 0 (0 if none);
    * S2 (screen) = (2·tan(φ/2))², a square screen at unit depth;

    and the features are S3 / (S2 + 1e−20) and S3 / (S1 + 1e−20). The reference drops the last frame
    of every file (``drop_last``). Areas are of joint bounding boxes, not meshes. For ground truth
    pass the GT mask, for results the result mask (§8.2).

    Args:
        eye: (T, 3) eye positions.
        x_axis: (T, 3) right axes.
        y_axis: (T, 3) up axes.
        z_axis: (T, 3) facing axes.
        fov: (T,) vertical view angles in degrees.
        joints: (T', J, 3) joint positions; the first T frames are used (T' ≥ T) with
            ``truncate_joints`` (the reference's "first N frames of the piece"), else T' = T.
        mask: (T, J) visibility mask (bool or 0/1), normally :func:`camera_visibility` or the stored
            ``BoneMask``.
        drop_last: drop the last frame as the reference does (default True).
        truncate_joints: allow T' > T (default True).

    Returns:
        (T − 1, 2) float64 (or (T, 2) without ``drop_last``), columns :data:`SHOT_FEATURE_NAMES`.

    Raises:
        ConfigError: mis-shaped, non-finite or mismatched inputs.
    """
    e, x, y, z, f = _camera(eye, x_axis, y_axis, z_axis, fov)
    n = e.shape[0]
    j = _joints(joints, n, truncate=truncate_joints)
    m = _mask(mask, "mask", n_joints=j.shape[1])
    if m.shape[0] != n:
        raise ConfigError(f"mask: has {m.shape[0]} frames but the camera has {n}")
    v = j - e[:, None, :]
    a = np.einsum("tjk,tk->tj", v, z)
    b = np.einsum("tjk,tk->tj", v, y)
    c = np.einsum("tjk,tk->tj", v, x)
    big_y = b / (a + SHOT_EPS)
    big_x = c / (a + SHOT_EPS)
    s3 = _bbox_area(big_x, big_y, m)
    s1 = _bbox_area(big_x, big_y, a > 0)
    s2 = (2.0 * np.tan(np.radians(f) / 2.0)) ** 2
    feats = np.stack([s3 / (s2 + SHOT_EPS), s3 / (s1 + SHOT_EPS)], axis=1)
    return feats[:-1] if drop_last else feats


def _bbox_area(px: np.ndarray, py: np.ndarray, sel: np.ndarray) -> np.ndarray:
    """Per-row area of the bounding box of the selected (px, py); 0 where nothing is selected."""
    with np.errstate(invalid="ignore"):
        w = np.max(np.where(sel, px, -np.inf), axis=1) - np.min(np.where(sel, px, np.inf), axis=1)
        h = np.max(np.where(sel, py, -np.inf), axis=1) - np.min(np.where(sel, py, np.inf), axis=1)
    return np.where(sel.any(axis=1), w * h, 0.0)


# --------------------------------------------------------------------------------------------------
# dancer fidelity (§8.4)


def dancer_missing_rate(masks: Sequence[ArrayLike]) -> float:
    """DMR: the fraction of frames in which no joint is visible (spec dancecamera3d.md §8.4).

    Protocol: DanceCamera3D ``scripts/evaluate.py``: (number of frames whose J-joint mask sums to 0)
    / (total frames), pooled over all mask files of the set (results: result masks; the GT value
    from the test masks).

    Args:
        masks: per-piece (T_i, J) visibility masks (bool or 0/1; J = 60 for DCM).

    Returns:
        DMR in [0, 1].

    Raises:
        ConfigError: an empty list, a mask that is not (T, J) binary, mismatched J, or no frames at all.
    """
    ms = _mask_list(masks, "masks")
    total = sum(m.shape[0] for m in ms)
    if total == 0:
        raise ConfigError("masks: the pieces contain no frames")
    missing = sum(int(np.count_nonzero(~m.any(axis=1))) for m in ms)
    return missing / total


def limbs_capture_difference(pred_masks: Sequence[ArrayLike], gt_masks: Sequence[ArrayLike]) -> float:
    """LCD: the mean fraction of joints whose visibility differs from the GT (spec dancecamera3d.md §8.4).

    Protocol: DanceCamera3D ``scripts/evaluate.py``:
    Σ_files Σ_frames mean_j (m_res − m_GT)² / (total result frames), pairing each result mask with
    the GT mask of the same piece truncated to the result length.

    Args:
        pred_masks: per-piece (T_i, J) result masks.
        gt_masks: per-piece (T'_i, J) GT masks of the same pieces in the same order, T'_i ≥ T_i.

    Returns:
        LCD in [0, 1] (0 for identical masks, 1 for complementary ones).

    Raises:
        ConfigError: lists of different lengths, a GT mask shorter than its result, mismatched J,
            non-binary masks, or no result frames.
    """
    pred = _mask_list(pred_masks, "pred_masks")
    gt = _mask_list(gt_masks, "gt_masks")
    if len(pred) != len(gt):
        raise ConfigError(f"gt_masks: has {len(gt)} pieces but pred_masks has {len(pred)}")
    total = 0
    diff = 0.0
    for i, (p, g) in enumerate(zip(pred, gt, strict=True)):
        if g.shape[1] != p.shape[1]:
            raise ConfigError(f"gt_masks[{i}]: has {g.shape[1]} joints but pred_masks[{i}] has {p.shape[1]}")
        if g.shape[0] < p.shape[0]:
            raise ConfigError(f"gt_masks[{i}]: has {g.shape[0]} frames, fewer than pred_masks[{i}] ({p.shape[0]})")
        diff += float(np.sum(np.mean(p != g[: p.shape[0]], axis=1)))
        total += p.shape[0]
    if total == 0:
        raise ConfigError("pred_masks: the pieces contain no frames")
    return diff / total


# --------------------------------------------------------------------------------------------------
# FID / Dist over sets of pieces (§8.3)


def stack_features(features: ArrayLike | Sequence[ArrayLike], *, width: int, name: str = "features") -> np.ndarray:
    """Concatenate per-piece feature arrays into one (N, width) set.

    Args:
        features: one (N, width) array or a sequence of per-piece (N_i, width) arrays (empty pieces,
            e.g. a camera shorter than one kinetic chunk, are allowed).
        width: the feature dimension (10 for kinetic, 2 for shot features).
        name: the argument name used in error messages.

    Returns:
        (ΣN_i, width) float64.

    Raises:
        ConfigError: a piece that is not (N_i, width) or an empty set.
    """
    if isinstance(features, np.ndarray):
        items = [features]
    else:
        try:
            items = list(features)
        except TypeError as exc:
            raise ConfigError(f"{name}: expected an array or a list of arrays, got {type(features).__name__}") from exc
        if items and np.ndim(items[0]) < 2:  # a single 2-D array given as nested lists
            items = [np.asarray(items, dtype=np.float64)]
    if not items:
        raise ConfigError(f"{name}: expected at least one piece, got none")
    arrays = []
    for i, item in enumerate(items):
        arr = _as_array(item, f"{name}[{i}]")
        if arr.ndim != 2 or arr.shape[1] != width:
            raise ConfigError(f"{name}[{i}]: expected shape (N, {width}), got {arr.shape}")
        arrays.append(arr)
    return np.concatenate(arrays, axis=0)


def fid_k(
    pred: ArrayLike | Sequence[ArrayLike],
    gt: ArrayLike | Sequence[ArrayLike],
    *,
    standardize: Standardize = "reference",
) -> float:
    """FID_k: Fréchet distance of camera kinetic features (spec dancecamera3d.md §8.1, §8.3).

    Protocol: DanceCamera3D ``scripts/evaluate.py``: all chunks of all pieces pooled, both sets
    standardised with the GT mean and population std + 1e−10, unbiased covariances
    (:func:`choreocam.evaluation.fid.frechet_distance`).

    Args:
        pred: result kinetic features, (N, 10) or per-piece (N_i, 10) from :func:`camera_kinetic_features`.
        gt: ground-truth kinetic features, same layout.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.

    Returns:
        FID_k (float).

    Raises:
        ConfigError: mis-shaped sets or fewer than 2 chunks in a set.
    """
    return frechet_distance(
        stack_features(pred, width=10, name="pred"), stack_features(gt, width=10, name="gt"), standardize=standardize
    )


def fid_s(
    pred: ArrayLike | Sequence[ArrayLike],
    gt: ArrayLike | Sequence[ArrayLike],
    *,
    standardize: Standardize = "reference",
) -> float:
    """FID_s: Fréchet distance of camera shot features (spec dancecamera3d.md §8.2, §8.3).

    Protocol: DanceCamera3D ``scripts/evaluate.py``: every frame (last frame of each file dropped)
    of all pieces is one sample; GT standardisation as in :func:`fid_k`.

    Args:
        pred: result shot features, (N, 2) or per-piece (N_i, 2) from :func:`camera_shot_features`.
        gt: ground-truth shot features, same layout.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.

    Returns:
        FID_s (float).

    Raises:
        ConfigError: mis-shaped sets or fewer than 2 frames in a set.
    """
    return frechet_distance(
        stack_features(pred, width=2, name="pred"), stack_features(gt, width=2, name="gt"), standardize=standardize
    )


def dist_k(
    feats: ArrayLike | Sequence[ArrayLike],
    *,
    reference: ArrayLike | Sequence[ArrayLike],
    standardize: Standardize = "reference",
) -> float:
    """Dist_k: mean pairwise distance of camera kinetic features (spec dancecamera3d.md §8.3).

    Protocol: DanceCamera3D ``calc_diversity``: Σ_{i<j} ‖f′ᵢ − f′ⱼ‖ / (n(n−1)/2) over the chunks of
    one set, standardised with the GT statistics. Dist_GT = ``dist_k(gt, reference=gt)``.

    Args:
        feats: the set's kinetic features, (N, 10) or per-piece.
        reference: the GT kinetic features whose statistics standardise ``feats``.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.

    Returns:
        Dist_k (float).

    Raises:
        ConfigError: mis-shaped sets or fewer than 2 chunks.
    """
    return average_pairwise_distance(
        stack_features(feats, width=10, name="feats"),
        reference=stack_features(reference, width=10, name="reference"),
        standardize=standardize,
    )


def dist_s(
    feats: ArrayLike | Sequence[ArrayLike],
    *,
    reference: ArrayLike | Sequence[ArrayLike],
    standardize: Standardize = "reference",
) -> float:
    """Dist_s: mean pairwise distance of camera shot features (spec dancecamera3d.md §8.3).

    Protocol: as :func:`dist_k` over per-frame shot features. The pair count grows with the square
    of the frames (≈ 4.5·10⁸ pairs for the 30 k frames of the DCM test set), so this is the slow
    metric of the suite.

    Args:
        feats: the set's shot features, (N, 2) or per-piece.
        reference: the GT shot features whose statistics standardise ``feats``.
        standardize: ``"reference"`` (the papers), ``"pooled"`` or ``"none"``.

    Returns:
        Dist_s (float).

    Raises:
        ConfigError: mis-shaped sets or fewer than 2 frames.
    """
    return average_pairwise_distance(
        stack_features(feats, width=2, name="feats"),
        reference=stack_features(reference, width=2, name="reference"),
        standardize=standardize,
    )
