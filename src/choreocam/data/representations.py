"""Per-frame motion vectors of the dance models, with named slices: EDGE's 151-d and EnchantDance's 219-d.

Both are computed from SMPL motion — local axis-angle rotations or matrices ``(..., T, 24, ·)``
plus a root translation ``(..., T, 3)`` in metres, **y-up** (AIST++'s frame after dividing by the
scaling; :mod:`choreocam.geometry.smpl`) — and decode back to it. NumPy arrays and torch tensors
are both accepted (through :mod:`array_api_compat`); torch keeps its autograd graph.

**EDGE 151-d** (spec dance.md §3.1; :data:`EDGE_151`), 30 fps, **z-up**:

* ``contacts`` (4): foot contact labels of L_Ankle, R_Ankle, L_Foot, R_Foot
  (:data:`~choreocam.geometry.smpl.SMPL_FOOT_JOINTS`): 1 where the joint moves less than
  :data:`EDGE_CONTACT_THRESHOLD` (0.01 m) to the next frame, the last frame always 1;
* ``root`` (3): root position, z-up metres — the y-up translation rotated by ``R_x(+90°)``,
  ``(x, y, z) → (x, −z, y)`` (spec §1.2 step 5);
* ``rotations`` (144): 24 joints × 6D, joint-major (joint ``j`` at ``EDGE_151.rotation(j)``), in
  **pytorch3d's convention — the first two rows of the local matrix**, ``(R00, R01, R02, R10, R11,
  R12)`` (:func:`matrix_to_rotation_6d_rows`; note :mod:`choreocam.geometry.rotations` uses Zhou's
  columns), with the root rotation re-oriented ``R_root ← R_x(90°)·R_root``.

EDGE fits a per-channel min–max normaliser on the training frames afterwards; that is not done
here (the vectors are raw, contacts in {0, 1}).

**EnchantDance 219-d** (spec §3.2; :data:`ENCHANTDANCE_219`), y-up, 60 fps on AIST++ and 20 fps on
ChoreoSpectrum3D: ``root`` (3) = root translation in metres (kept, unlike the reference loader,
which drops it), then ``rotations`` (216) = 24 local 3×3 matrices flattened row-major
(``R00, R01, R02, R10, …``). Decoding projects each matrix to SO(3) (:func:`project_to_so3`),
since a network's output need not be orthogonal.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import array_api_compat
import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.geometry.rotations import (
    Array,
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_rotation_6d,
    rotation_6d_to_matrix,
)
from choreocam.geometry.smpl import SMPL_FOOT_JOINTS, SMPL_N_JOINTS, Y_UP_TO_Z_UP, smpl_forward_kinematics

__all__ = [
    "EDGE_151",
    "EDGE_CONTACT_THRESHOLD",
    "ENCHANTDANCE_219",
    "Edge151Layout",
    "EnchantDance219Layout",
    "SmplFrames",
    "decode_edge151",
    "decode_enchantdance219",
    "encode_edge151",
    "encode_enchantdance219",
    "foot_contacts",
    "matrix_to_rotation_6d_rows",
    "project_to_so3",
    "rotation_6d_rows_to_matrix",
]

#: EDGE's contact rule: a foot joint moving less than this many metres to the next frame is in contact.
EDGE_CONTACT_THRESHOLD = 0.01


@dataclass(frozen=True)
class Edge151Layout:
    """Named channels of EDGE's 151-d frame vector (spec dance.md §3.1)."""

    dim: int = 151
    """Channels per frame."""
    fps: float = 30.0
    """Frame rate the vectors are defined at."""
    up: str = "z"
    """Up axis of ``root`` and of the root rotation."""
    contacts: ClassVar[slice] = slice(0, 4)
    """Foot contacts of L_Ankle, R_Ankle, L_Foot, R_Foot (0/1)."""
    root: ClassVar[slice] = slice(4, 7)
    """Root position, metres, z-up."""
    rotations: ClassVar[slice] = slice(7, 151)
    """24 joints × 6D (first two matrix rows), joint-major."""
    rotation_width: int = 6
    """Channels per joint rotation."""

    def rotation(self, joint: int) -> slice:
        """Channels of one joint's 6D rotation: ``7 + 6·joint … 7 + 6·joint + 5``."""
        _check_joint(joint)
        start = self.rotations.start + self.rotation_width * int(joint)
        return slice(start, start + self.rotation_width)


@dataclass(frozen=True)
class EnchantDance219Layout:
    """Named channels of EnchantDance's 219-d frame vector (spec dance.md §3.2)."""

    dim: int = 219
    """Channels per frame."""
    up: str = "y"
    """Up axis (the data's own: AIST++ and ChoreoSpectrum3D are y-up)."""
    root: ClassVar[slice] = slice(0, 3)
    """Root translation, metres (dropped by the reference loader; kept here)."""
    rotations: ClassVar[slice] = slice(3, 219)
    """24 local rotation matrices, each flattened row-major."""
    rotation_width: int = 9
    """Channels per joint rotation."""

    def rotation(self, joint: int) -> slice:
        """Channels of one joint's flattened matrix: ``3 + 9·joint … 3 + 9·joint + 8``."""
        _check_joint(joint)
        start = self.rotations.start + self.rotation_width * int(joint)
        return slice(start, start + self.rotation_width)


#: EDGE's 151-d layout.
EDGE_151 = Edge151Layout()
#: EnchantDance's 219-d layout.
ENCHANTDANCE_219 = EnchantDance219Layout()


def _check_joint(joint: int) -> None:
    if isinstance(joint, bool) or not isinstance(joint, (int, np.integer)) or not 0 <= int(joint) < SMPL_N_JOINTS:
        raise ConfigError(f"joint must be an SMPL joint index in [0, 24), got {joint!r}")


@dataclass(frozen=True)
class SmplFrames:
    """SMPL motion decoded from a frame vector.

    Attributes:
        rotations: ``(..., T, 24, 3, 3)`` local rotation matrices (joint 0 = global orientation).
        translation: ``(..., T, 3)`` root translation, metres, in the frame named by ``up``.
        up: ``"y"`` or ``"z"``.
        contacts: ``(..., T, 4)`` foot contacts (EDGE only), else ``None``.
    """

    rotations: Array
    translation: Array
    up: str
    contacts: Array | None = None

    def axis_angle(self) -> Array:
        """``(..., T, 24, 3)`` local rotation vectors (AIST++'s ``smpl_poses`` reshaped)."""
        return matrix_to_axis_angle(self.rotations)

    def joints(self, *, add_pelvis_rest: bool = False) -> Array:
        """``(..., T, 24, 3)`` joint positions by :func:`~choreocam.geometry.smpl.smpl_forward_kinematics`."""
        return smpl_forward_kinematics(self.rotations, self.translation, rotation_format="matrix",
                                       add_pelvis_rest=add_pelvis_rest)


# -- helpers ---------------------------------------------------------------------------------------------


def _float(x: Any, name: str) -> Array:
    if isinstance(x, np.ndarray):
        return x if x.dtype.kind == "f" else x.astype(np.float64)
    if not array_api_compat.is_array_api_obj(x) or isinstance(x, np.generic):
        try:
            return np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{name} must be a numeric array: {exc}") from None
    xp = array_api_compat.array_namespace(x)
    return x if xp.isdtype(x.dtype, "real floating") else xp.astype(x, xp.float64)


def _xp(*arrays: Array) -> Any:
    try:
        return array_api_compat.array_namespace(*arrays)
    except TypeError as exc:
        raise ConfigError(f"all arrays must come from one library (numpy or torch): {exc}") from None


def _const(xp: Any, value: np.ndarray, ref: Array) -> Array:
    return xp.asarray(np.array(value), dtype=ref.dtype, device=array_api_compat.device(ref))


def _swap(xp: Any, m: Array) -> Array:
    return xp.matrix_transpose(m)


def _local_matrices(poses: Array, rotation_format: str) -> Array:
    xp = _xp(poses)
    shape = tuple(poses.shape)
    if rotation_format == "axis_angle":
        if shape[-1:] == (72,):
            poses = xp.reshape(poses, shape[:-1] + (SMPL_N_JOINTS, 3))
        elif shape[-2:] != (SMPL_N_JOINTS, 3):
            raise ConfigError(f"axis-angle poses must have shape (..., T, 24, 3) or (..., T, 72), got {shape}")
        return axis_angle_to_matrix(poses)
    if rotation_format == "matrix":
        if shape[-1:] == (216,):
            return xp.reshape(poses, shape[:-1] + (SMPL_N_JOINTS, 3, 3))
        if shape[-3:] != (SMPL_N_JOINTS, 3, 3):
            raise ConfigError(f"rotation matrices must have shape (..., T, 24, 3, 3) or (..., T, 216), got {shape}")
        return poses
    raise ConfigError(f"rotation_format must be 'axis_angle' or 'matrix', got {rotation_format!r}")


def _check_frames(rot: Array, trans: Array) -> None:
    if tuple(trans.shape[-1:]) != (3,):
        raise ConfigError(f"translation must have shape (..., T, 3), got {tuple(trans.shape)}")
    if tuple(rot.shape[:-3]) != tuple(trans.shape[:-1]):
        raise ConfigError(f"poses have {tuple(rot.shape[:-3])} (batch…, frames) but translation has "
                          f"{tuple(trans.shape[:-1])}; they must agree")
    if len(trans.shape) < 2 or trans.shape[-2] < 1:
        raise ConfigError(f"motion needs at least one frame along axis -2 of translation, got {tuple(trans.shape)}")


def _check_vectors(x: Array, dim: int, name: str) -> None:
    if len(x.shape) < 1 or x.shape[-1] != dim:
        raise ConfigError(f"{name} vectors must have shape (..., T, {dim}), got {tuple(x.shape)}")


def _rotate_root(xp: Any, rot: Array, trans: Array, r: np.ndarray) -> tuple[Array, Array]:
    """Left-multiply the root rotation and the translation by the constant rotation ``r``."""
    rc = _const(xp, r, rot)
    root = xp.matmul(rc, rot[..., 0, :, :])
    rot = xp.concat([root[..., None, :, :], rot[..., 1:, :, :]], axis=-3)
    return rot, xp.matmul(trans, xp.matrix_transpose(rc))


# -- public functions ---------------------------------------------------------------------------------------


def matrix_to_rotation_6d_rows(matrix: Array) -> Array:
    """pytorch3d's (EDGE's) 6D: the first two **rows** ``(R00, R01, R02, R10, R11, R12)`` of ``(..., 3, 3)``.

    Raises:
        ConfigError: the last two dimensions are not ``(3, 3)``.
    """
    m = _float(matrix, "matrix")
    if tuple(m.shape[-2:]) != (3, 3):
        raise ConfigError(f"matrix must have shape (..., 3, 3), got {tuple(m.shape)}")
    return matrix_to_rotation_6d(_swap(_xp(m), m))


def rotation_6d_rows_to_matrix(d6: Array) -> Array:
    """Inverse of :func:`matrix_to_rotation_6d_rows` (pytorch3d): rows ``b1, b2, b1 × b2`` by Gram–Schmidt.

    Args:
        d6: ``(..., 6)``: first row then second row (need not be normalised or orthogonal).

    Returns:
        ``(..., 3, 3)`` rotation matrices.

    Raises:
        ConfigError: the last dimension is not 6.
    """
    d = _float(d6, "d6")
    if tuple(d.shape[-1:]) != (6,):
        raise ConfigError(f"d6 must have shape (..., 6), got {tuple(d.shape)}")
    return _swap(_xp(d), rotation_6d_to_matrix(d))


def project_to_so3(matrix: Array) -> Array:
    """Nearest rotation to each ``(..., 3, 3)`` matrix: ``U · diag(1, 1, det(U Vᵀ)) · Vᵀ`` from the SVD.

    Differentiable for torch inputs whose singular values are distinct (any network output, almost
    surely); at an exact rotation (all singular values 1) the SVD's gradient is undefined (NaN), so
    differentiate through exact rotations with ``decode_enchantdance219(..., project=False)``.

    Raises:
        ConfigError: the last two dimensions are not ``(3, 3)``.
    """
    m = _float(matrix, "matrix")
    if tuple(m.shape[-2:]) != (3, 3):
        raise ConfigError(f"matrix must have shape (..., 3, 3), got {tuple(m.shape)}")
    xp = _xp(m)
    u, _, vt = xp.linalg.svd(m)
    det = xp.linalg.det(xp.matmul(u, vt))
    ones = xp.ones_like(det)
    d = xp.stack([ones, ones, det], axis=-1)
    return xp.matmul(u * d[..., None, :], vt)


def foot_contacts(joints: Array, *, threshold: float = EDGE_CONTACT_THRESHOLD) -> Array:
    """EDGE's foot contact labels from joint positions (spec dance.md §3.1).

    For each foot joint (:data:`~choreocam.geometry.smpl.SMPL_FOOT_JOINTS`),
    ``v_t = ‖P_{t+1} − P_t‖`` for ``t < T − 1`` and ``v_{T−1} = 0``; contact = 1 where ``v_t < threshold``.

    Args:
        joints: ``(..., T, 24, 3)`` positions in metres, at the frame rate the threshold is meant for
            (EDGE: 30 fps, 0.01 m/frame).
        threshold: metres per frame.

    Returns:
        ``(..., T, 4)`` contacts (0.0 or 1.0) in the dtype of ``joints``.

    Raises:
        ConfigError: ``joints`` is not ``(..., T, 24, 3)`` with T ≥ 1, or ``threshold`` is not positive.
    """
    j = _float(joints, "joints")
    if len(j.shape) < 3 or tuple(j.shape[-2:]) != (SMPL_N_JOINTS, 3) or j.shape[-3] < 1:
        raise ConfigError(f"joints must have shape (..., T, 24, 3) with T >= 1, got {tuple(j.shape)}")
    if not (np.isfinite(threshold) and threshold > 0):
        raise ConfigError(f"threshold must be a positive number of metres, got {threshold!r}")
    xp = _xp(j)
    feet = xp.stack([j[..., k, :] for k in SMPL_FOOT_JOINTS], axis=-2)  # (..., T, 4, 3)
    step = feet[..., 1:, :, :] - feet[..., :-1, :, :]
    speed = xp.sqrt(xp.sum(step * step, axis=-1))
    speed = xp.concat([speed, xp.zeros_like(feet[..., :1, :, 0])], axis=-2)
    return xp.astype(speed < threshold, j.dtype)


def encode_edge151(
    poses: Array,
    translation: Array,
    *,
    rotation_format: Literal["axis_angle", "matrix"] = "axis_angle",
    contact_threshold: float = EDGE_CONTACT_THRESHOLD,
) -> Array:
    """EDGE's 151-d vectors (layout :data:`EDGE_151`) from y-up SMPL motion at 30 fps.

    Re-orients to z-up (``R_root ← R_x(90°)·R_root``, root ``(x, y, z) → (x, −z, y)``), runs FK
    (:func:`~choreocam.geometry.smpl.smpl_forward_kinematics`) for the contacts
    (:func:`foot_contacts`, computed over the given ``T`` frames, so the last frame is in contact:
    encode each training window separately to reproduce EDGE exactly), then concatenates contacts,
    root position and the 6D rows of the 24 local rotations.

    Args:
        poses: ``(..., T, 24, 3)`` / ``(..., T, 72)`` axis-angle, or with ``rotation_format="matrix"``
            ``(..., T, 24, 3, 3)`` / ``(..., T, 216)`` matrices; local rotations, y-up.
        translation: ``(..., T, 3)`` root translation, metres, y-up.
        rotation_format: ``"axis_angle"`` or ``"matrix"``.
        contact_threshold: metres per frame (EDGE: 0.01 at 30 fps).

    Returns:
        ``(..., T, 151)`` in the dtype of ``poses``.

    Raises:
        ConfigError: shapes disagree or are wrong.
    """
    rot = _local_matrices(_float(poses, "poses"), rotation_format)
    trans = _float(translation, "translation")
    _check_frames(rot, trans)
    xp = _xp(rot, trans)
    trans = xp.astype(trans, rot.dtype) if trans.dtype != rot.dtype else trans
    rot_z, trans_z = _rotate_root(xp, rot, trans, Y_UP_TO_Z_UP)
    joints = smpl_forward_kinematics(rot_z, trans_z, rotation_format="matrix")
    contacts = foot_contacts(joints, threshold=contact_threshold)
    d6 = matrix_to_rotation_6d_rows(rot_z)
    d6 = xp.reshape(d6, tuple(d6.shape[:-2]) + (SMPL_N_JOINTS * 6,))
    return xp.concat([contacts, trans_z, d6], axis=-1)


def decode_edge151(vectors: Array, *, up: Literal["y", "z"] = "y") -> SmplFrames:
    """SMPL motion from EDGE's 151-d vectors (the inverse of :func:`encode_edge151`).

    6D rows → matrices by Gram–Schmidt (:func:`rotation_6d_rows_to_matrix`); with ``up="y"`` the
    z-up re-orientation is undone (``R_root ← R_x(−90°)·R_root``, root ``(x, y, z) → (x, z, −y)``).

    Args:
        vectors: ``(..., T, 151)`` (de-normalised).
        up: frame of the result: ``"y"`` (AIST++, Bailando's metrics) or ``"z"`` (EDGE's own outputs).

    Returns:
        :class:`SmplFrames` with rotations, translation and contacts.

    Raises:
        ConfigError: the last dimension is not 151, or ``up`` is not ``"y"``/``"z"``.
    """
    x = _float(vectors, "EDGE 151-d")
    _check_vectors(x, EDGE_151.dim, "EDGE 151-d")
    if up not in ("y", "z"):
        raise ConfigError(f"up must be 'y' or 'z', got {up!r}")
    xp = _xp(x)
    d6 = x[..., EDGE_151.rotations]
    d6 = xp.reshape(d6, tuple(d6.shape[:-1]) + (SMPL_N_JOINTS, 6))
    rot = rotation_6d_rows_to_matrix(d6)
    trans = x[..., EDGE_151.root]
    if up == "y":
        rot, trans = _rotate_root(xp, rot, trans, Y_UP_TO_Z_UP.T)
    return SmplFrames(rotations=rot, translation=trans, up=up, contacts=x[..., EDGE_151.contacts])


def encode_enchantdance219(
    poses: Array,
    translation: Array,
    *,
    rotation_format: Literal["axis_angle", "matrix"] = "axis_angle",
) -> Array:
    """EnchantDance's 219-d vectors (layout :data:`ENCHANTDANCE_219`): translation ‖ 24 row-major matrices.

    No change of up axis (the data's y-up frame is kept).

    Args:
        poses: local rotations as in :func:`encode_edge151`.
        translation: ``(..., T, 3)`` root translation, metres.
        rotation_format: ``"axis_angle"`` or ``"matrix"``.

    Returns:
        ``(..., T, 219)`` in the dtype of ``poses``.

    Raises:
        ConfigError: shapes disagree or are wrong.
    """
    rot = _local_matrices(_float(poses, "poses"), rotation_format)
    trans = _float(translation, "translation")
    _check_frames(rot, trans)
    xp = _xp(rot, trans)
    trans = xp.astype(trans, rot.dtype) if trans.dtype != rot.dtype else trans
    flat = xp.reshape(rot, tuple(rot.shape[:-3]) + (SMPL_N_JOINTS * 9,))
    return xp.concat([trans, flat], axis=-1)


def decode_enchantdance219(vectors: Array, *, project: bool = True) -> SmplFrames:
    """SMPL motion from EnchantDance's 219-d vectors (the inverse of :func:`encode_enchantdance219`).

    Args:
        vectors: ``(..., T, 219)``.
        project: project each matrix to SO(3) with :func:`project_to_so3` (spec §3.2: a decoder's
            output is not orthogonal); ``False`` returns the matrices as stored (use it to
            back-propagate through exactly orthogonal matrices, where the SVD gradient is NaN).

    Returns:
        :class:`SmplFrames` (y-up, no contacts).

    Raises:
        ConfigError: the last dimension is not 219.
    """
    x = _float(vectors, "EnchantDance 219-d")
    _check_vectors(x, ENCHANTDANCE_219.dim, "EnchantDance 219-d")
    xp = _xp(x)
    m = x[..., ENCHANTDANCE_219.rotations]
    rot = xp.reshape(m, tuple(m.shape[:-1]) + (SMPL_N_JOINTS, 3, 3))
    if project:
        rot = project_to_so3(rot)
    return SmplFrames(rotations=rot, translation=x[..., ENCHANTDANCE_219.root], up="y")
