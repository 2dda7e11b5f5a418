"""The SMPL 24-joint skeleton without SMPL model files, and its forward kinematics (spec dance.md §2).

Conventions:

* **Frame**: right-handed, **y-up**, metres, the body facing +z with its left side at +x (AIST++,
  Bailando, FACT; spec §1.1). EDGE's z-up frame is reached with :data:`Y_UP_TO_Z_UP`
  (``R_x(+90°)``: ``(x, y, z) → (x, −z, y)``, spec §1.2 step 5); :data:`Z_UP_TO_Y_UP` is its inverse.
* **Joints** are :data:`~choreocam.geometry.skeletons.SMPL_JOINTS` in SMPL's order, with parents
  :data:`~choreocam.geometry.skeletons.SMPL_PARENTS` (every parent precedes its children).
* **Rotations** are *local* (relative to the parent joint's frame); joint 0's is the global
  orientation. Axis-angle vectors are ``angle · unit_axis`` (radians); matrices act on column vectors.
* **Rest skeleton**: :data:`SMPL_REST_OFFSETS` (joint minus parent in the T-pose, metres) are EDGE's
  hard-coded offsets, which are the SMPL-male β=0 rest skeleton (spec §2.1). :data:`SMPL_PELVIS_REST`
  is the pelvis rest location ``J0``; :data:`SMPL_REST_POSITIONS` = offsets accumulated along the
  tree + ``J0`` (the "derived rest position" column of spec §2.1).

Forward kinematics (:func:`smpl_forward_kinematics`) follows EDGE's procedure (spec §2.2): the root
joint sits exactly at the translation, ``P_0 = p`` (no ``J0``), and for ``j = 1 … 23`` in index
order ``P_j = P_parent + Q_parent · o_j`` with ``Q_j = Q_parent · q_j``. EDGE composes unit
quaternions; this module composes the equal rotation matrices (same result to rounding, ~1e-15
in float64). ``add_pelvis_rest=True`` adds ``J0`` un-rotated to every joint, which gives the true
SMPL joints (``smplx SMPL(...).joints[:, :24]``, male, betas = 0) that the Bailando/AIST++ metrics
use (spec §2.2, §7.1). AIST++ stores the translation in scaled capture units: pass
``scaling=smpl_scaling`` (or divide beforehand) to get metres (spec §1.1: ``smpl_trans / smpl_scaling``).

Works on NumPy arrays and PyTorch tensors alike (through :mod:`array_api_compat`, like
:mod:`choreocam.geometry.rotations`): the output has the input's type, dtype and device and keeps
torch's autograd graph.
"""

from __future__ import annotations

from typing import Any, Literal

import array_api_compat
import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.geometry.rotations import Array, axis_angle_to_matrix
from choreocam.geometry.skeletons import SMPL_JOINTS, SMPL_PARENTS

__all__ = [
    "SMPL_FOOT_JOINTS",
    "SMPL_JOINTS",
    "SMPL_N_JOINTS",
    "SMPL_PARENTS",
    "SMPL_PELVIS_REST",
    "SMPL_REST_OFFSETS",
    "SMPL_REST_POSITIONS",
    "Y_UP_TO_Z_UP",
    "Z_UP_TO_Y_UP",
    "smpl_forward_kinematics",
    "smpl_index",
    "y_up_to_z_up",
    "z_up_to_y_up",
]

#: Number of SMPL body joints.
SMPL_N_JOINTS = 24

#: Rest offsets, joint minus parent, metres, y-up, T-pose (spec dance.md §2.1; EDGE's ``smpl_offsets``).
#: Row 0 (the pelvis) is zero. Read-only float64 ``(24, 3)``.
SMPL_REST_OFFSETS: np.ndarray = np.array(
    [
        [0.00000000, 0.00000000, 0.00000000],
        [0.05858135, -0.08228004, -0.01766408],
        [-0.06030973, -0.09051332, -0.01354254],
        [0.00443945, 0.12440352, -0.03838522],
        [0.04345142, -0.38646945, 0.00803700],
        [-0.04325663, -0.38368791, -0.00484304],
        [0.00448844, 0.13795640, 0.02682033],
        [-0.01479032, -0.42687458, -0.03742800],
        [0.01905555, -0.42004550, -0.03456167],
        [-0.00226458, 0.05603239, 0.00285505],
        [0.04105436, -0.06028581, 0.12204243],
        [-0.03483987, -0.06210566, 0.13032329],
        [-0.01339020, 0.21163553, -0.03346758],
        [0.07170245, 0.11399969, -0.01889817],
        [-0.08295366, 0.11247234, -0.02370739],
        [0.01011321, 0.08893734, 0.05040987],
        [0.12292141, 0.04520509, -0.01904600],
        [-0.11322832, 0.04685326, -0.00847207],
        [0.25533190, -0.01564902, -0.02294649],
        [-0.26012748, -0.01436928, -0.03126873],
        [0.26570925, 0.01269811, -0.00737473],
        [-0.26910836, 0.00679372, -0.00602676],
        [0.08669055, -0.01063603, -0.01559429],
        [-0.08875370, -0.00865157, -0.01010708],
    ],
    dtype=np.float64,
)
SMPL_REST_OFFSETS.setflags(write=False)

#: Pelvis rest location J0 of the SMPL-male β=0 template, metres, y-up (spec §2.1). Read-only ``(3,)``.
SMPL_PELVIS_REST: np.ndarray = np.array([-0.002174, -0.240789, 0.028584], dtype=np.float64)
SMPL_PELVIS_REST.setflags(write=False)


def _accumulate_rest(offsets: np.ndarray) -> np.ndarray:
    out = np.zeros_like(offsets)
    for j in range(1, SMPL_N_JOINTS):  # loop over bones, parents first
        out[j] = out[SMPL_PARENTS[j]] + offsets[j]
    return out


#: T-pose joint positions of SMPL (offsets accumulated + J0), metres, y-up; read-only ``(24, 3)``.
SMPL_REST_POSITIONS: np.ndarray = _accumulate_rest(SMPL_REST_OFFSETS) + SMPL_PELVIS_REST
SMPL_REST_POSITIONS.setflags(write=False)

#: ``R_x(+90°)``: y-up → z-up, ``(x, y, z) → (x, −z, y)`` (EDGE, spec §1.2 step 5). Read-only ``(3, 3)``.
Y_UP_TO_Z_UP: np.ndarray = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
Y_UP_TO_Z_UP.setflags(write=False)
#: ``R_x(−90°)``: z-up → y-up, ``(x, y, z) → (x, z, −y)`` (spec §2.2). Read-only ``(3, 3)``.
Z_UP_TO_Y_UP: np.ndarray = np.ascontiguousarray(Y_UP_TO_Z_UP.T)
Z_UP_TO_Y_UP.setflags(write=False)

#: Mapping joint → children count (only joints with children propagate a world rotation).
_HAS_CHILDREN = tuple(j in SMPL_PARENTS for j in range(SMPL_N_JOINTS))


def smpl_index(*names: str) -> tuple[int, ...]:
    """Indices of SMPL joints by name (:data:`SMPL_JOINTS`), e.g. ``smpl_index("left_ankle", "right_ankle")``.

    Raises:
        ConfigError: a name is not one of the 24 SMPL joints.
    """
    out = []
    for name in names:
        if name not in SMPL_JOINTS:
            raise ConfigError(f"{name!r} is not an SMPL joint; expected one of {', '.join(SMPL_JOINTS)}")
        out.append(SMPL_JOINTS.index(name))
    return tuple(out)


#: The four foot joints whose contacts EDGE labels, in its channel order: L_Ankle, R_Ankle, L_Foot, R_Foot.
SMPL_FOOT_JOINTS: tuple[int, ...] = smpl_index("left_ankle", "right_ankle", "left_foot", "right_foot")


def _namespace(*arrays: Any) -> Any:
    try:
        return array_api_compat.array_namespace(*arrays)
    except TypeError as exc:
        raise ConfigError(f"all array arguments must come from one library (numpy or torch): {exc}") from None


def _as_float(x: Any, name: str) -> Array:
    if isinstance(x, np.ndarray):
        return x if x.dtype.kind == "f" else x.astype(np.float64)
    if not array_api_compat.is_array_api_obj(x) or isinstance(x, np.generic):
        try:
            return np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{name} must be a numeric array, got {type(x).__name__}: {exc}") from None
    xp = array_api_compat.array_namespace(x)
    return x if xp.isdtype(x.dtype, "real floating") else xp.astype(x, xp.float64)


def _like(xp: Any, value: np.ndarray, ref: Array) -> Array:
    """A constant array in the namespace, dtype and device of ``ref``."""
    return xp.asarray(np.array(value), dtype=ref.dtype, device=array_api_compat.device(ref))


def y_up_to_z_up(points: Array) -> Array:
    """Rotate ``(..., 3)`` points or vectors from y-up to z-up: ``(x, y, z) → (x, −z, y)``.

    Raises:
        ConfigError: the last dimension is not 3.
    """
    p = _as_float(points, "points")
    if tuple(p.shape[-1:]) != (3,):
        raise ConfigError(f"points must have shape (..., 3), got {tuple(p.shape)}")
    xp = _namespace(p)
    return xp.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def z_up_to_y_up(points: Array) -> Array:
    """Rotate ``(..., 3)`` points or vectors from z-up to y-up: ``(x, y, z) → (x, z, −y)``.

    Raises:
        ConfigError: the last dimension is not 3.
    """
    p = _as_float(points, "points")
    if tuple(p.shape[-1:]) != (3,):
        raise ConfigError(f"points must have shape (..., 3), got {tuple(p.shape)}")
    xp = _namespace(p)
    return xp.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1)


def _local_matrices(rotations: Array, rotation_format: str) -> Array:
    xp = _namespace(rotations)
    shape = tuple(rotations.shape)
    if rotation_format == "axis_angle":
        if shape[-1:] == (3 * SMPL_N_JOINTS,):
            rotations = xp.reshape(rotations, shape[:-1] + (SMPL_N_JOINTS, 3))
        elif shape[-2:] != (SMPL_N_JOINTS, 3):
            raise ConfigError(f"axis-angle rotations must have shape (..., 24, 3) or (..., 72), got {shape}")
        return axis_angle_to_matrix(rotations)
    if rotation_format == "matrix":
        if shape[-1:] == (9 * SMPL_N_JOINTS,):
            return xp.reshape(rotations, shape[:-1] + (SMPL_N_JOINTS, 3, 3))
        if shape[-3:] != (SMPL_N_JOINTS, 3, 3):
            raise ConfigError(f"rotation matrices must have shape (..., 24, 3, 3) or (..., 216), got {shape}")
        return rotations
    raise ConfigError(f"rotation_format must be 'axis_angle' or 'matrix', got {rotation_format!r}")


def smpl_forward_kinematics(
    rotations: Array,
    translation: Array,
    *,
    rotation_format: Literal["axis_angle", "matrix"] = "axis_angle",
    offsets: Array | None = None,
    add_pelvis_rest: bool = False,
    scaling: float | None = None,
) -> Array:
    """World joint positions of the SMPL skeleton from local rotations and a root translation.

    EDGE's procedure (spec dance.md §2.2, module docstring): the pelvis is placed at the
    translation and every child at ``P_parent + R_parent_world @ o_j``.

    Args:
        rotations: local joint rotations, joint 0 = global orientation. ``rotation_format="axis_angle"``:
            ``(..., 24, 3)`` or flat ``(..., 72)`` rotation vectors (radians; AIST++'s ``smpl_poses``).
            ``rotation_format="matrix"``: ``(..., 24, 3, 3)`` or row-major flat ``(..., 216)``.
        translation: ``(..., 3)`` root translation, metres, y-up (broadcastable with the batch shape
            of ``rotations``), or in scaled units when ``scaling`` is given.
        rotation_format: ``"axis_angle"`` or ``"matrix"``.
        offsets: ``(24, 3)`` rest offsets (joint minus parent, metres); default :data:`SMPL_REST_OFFSETS`.
        add_pelvis_rest: add the pelvis rest location :data:`SMPL_PELVIS_REST` (un-rotated) to
            every joint, giving true SMPL joints instead of EDGE's pelvis-at-translation joints.
        scaling: if given, ``translation`` is divided by it first (AIST++'s ``smpl_scaling``).

    Returns:
        ``(..., 24, 3)`` joint positions, metres, in the frame of the inputs (y-up for AIST++ data),
        same array type, dtype and device as ``rotations``.

    Raises:
        ConfigError: wrong shapes, an unknown ``rotation_format``, a non-positive ``scaling``, or
            arrays from different libraries.
    """
    rot = _as_float(rotations, "rotations")
    trans = _as_float(translation, "translation")
    xp = _namespace(rot, trans)
    if tuple(trans.shape[-1:]) != (3,):
        raise ConfigError(f"translation must have shape (..., 3), got {tuple(trans.shape)}")
    if trans.dtype != rot.dtype:
        trans = xp.astype(trans, rot.dtype)
    if scaling is not None:
        s = float(scaling)
        if not (np.isfinite(s) and s > 0):
            raise ConfigError(f"scaling must be a positive finite number, got {scaling!r}")
        trans = trans / s
    local = _local_matrices(rot, rotation_format)
    if offsets is None:
        off_np = SMPL_REST_OFFSETS
    else:
        off_np = offsets
    off = _like(xp, off_np, local) if isinstance(off_np, np.ndarray) else xp.astype(off_np, local.dtype)
    if tuple(off.shape) != (SMPL_N_JOINTS, 3):
        raise ConfigError(f"offsets must have shape (24, 3), got {tuple(off.shape)}")
    batch = tuple(local.shape[:-3])
    try:
        trans = xp.broadcast_to(trans, batch + (3,)) if tuple(trans.shape[:-1]) != batch else trans
    except (ValueError, RuntimeError):
        raise ConfigError(
            f"translation of shape {tuple(trans.shape)} does not broadcast to the rotations' batch shape {batch}"
        ) from None

    world_rot: list[Array | None] = [None] * SMPL_N_JOINTS
    pos: list[Array] = [trans] + [trans] * (SMPL_N_JOINTS - 1)
    world_rot[0] = local[..., 0, :, :]
    for j in range(1, SMPL_N_JOINTS):  # loop over bones (parents first), vectorized over frames
        p = SMPL_PARENTS[j]
        r_parent = world_rot[p]
        pos[j] = pos[p] + xp.matmul(r_parent, off[j][:, None])[..., 0]
        if _HAS_CHILDREN[j]:
            world_rot[j] = xp.matmul(r_parent, local[..., j, :, :])
    joints = xp.stack(pos, axis=-2)
    if add_pelvis_rest:
        joints = joints + _like(xp, SMPL_PELVIS_REST, joints)
    return joints
