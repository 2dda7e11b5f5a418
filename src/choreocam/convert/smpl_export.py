"""SMPL motion → files for other tools: BVH on the SMPL 24-joint skeleton (Blender) and AMASS-style npz.

Input: an SMPL motion given either as an object with ``rotations`` ``(F, 24, 3, 3)`` local rotation
matrices, ``translation`` ``(F, 3)`` metres and ``up`` (``"y"`` or ``"z"``) — e.g.
:class:`choreocam.data.representations.SmplFrames` (duck-typed: this layer may not import ``data``) or
:class:`SmplSequence` — or as a ``(rotations, translation)`` pair. Rotations may also be axis-angle
``(F, 24, 3)`` / ``(F, 72)``. :func:`smpl_arrays` validates and normalises any of these.

Conventions (those of :mod:`choreocam.geometry.smpl`): right-handed, metres, local rotations (joint 0 =
global orientation), the pelvis placed at the translation (EDGE's forward kinematics, no ``J0``).

* **BVH** (:func:`smpl_to_bvh`): the 24 SMPL joints with their standard names (:data:`SMPL_BVH_NAMES`:
  ``Pelvis``, ``L_Hip``, …) in depth-first order, an ``End Site`` after each leaf (head, hands, feet:
  half the parent bone further, or 10 cm up for the head). Always written **y-up** (Blender's BVH
  importer default), z-up input is rotated first. Offsets are :data:`SMPL_REST_OFFSETS` times
  ``scale`` (default 100: centimetres). The root has ``Xposition Yposition Zposition Zrotation
  Xrotation Yrotation``: its position channels hold the translation (× ``scale``) and replace its
  offset, which is zero; every joint has three rotation channels, Euler angles in degrees, intrinsic, in the
  joint's order :data:`BVH_EULER_ORDERS` (channels ``Zrotation Xrotation Yrotation`` mean
  ``R = R_z · R_x · R_y``): ``YXZ`` for the pelvis, ``ZXY`` for collars and arms, ``XYZ`` for trunk, head
  and legs, so that the gimbal-lock (middle) axis is never the axis a knee, elbow or turn goes past 90°
  about; angles are unwrapped over time so they never jump by 360°. The BVH's forward kinematics
  (:func:`choreocam.convert.bvh_export.bvh_joint_positions`) equals the SMPL forward kinematics × scale.
* **AMASS-style npz** (:func:`smpl_to_amass_npz`): keys ``poses`` ``(F, 72)`` float64 axis-angle of the
  24 SMPL joints (the SMPL layout, *not* SMPL-H's 156: SMPL-H replaces the two hand joints by 30 finger
  joints that this motion does not have), ``trans`` ``(F, 3)`` metres, ``betas`` ``(10,)`` (zeros by
  default), ``gender`` (a string), ``mocap_framerate`` (float), and ``up`` (``"z"``). Like AMASS the
  file is **z-up**: y-up input is rotated by ``R_x(+90°)`` (root orientation and translation, EDGE's
  conversion, spec dance.md §1.2). :func:`read_amass_npz` reads it back (and the body part of real
  AMASS SMPL-H / SMPL-X files: the first 22 joints, hands at rest) without unpickling.

Writes are atomic (temporary file, then rename).
"""

from __future__ import annotations

import io
import math
import numbers
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.paths import PathLike, atomic_write_bytes, require_file
from choreocam.formats.bvh import BvhFile, BvhJoint, write_bvh
from choreocam.geometry.rotations import axis_angle_to_matrix, matrix_to_axis_angle, matrix_to_euler
from choreocam.geometry.smpl import SMPL_N_JOINTS, SMPL_PARENTS, SMPL_REST_OFFSETS, Y_UP_TO_Z_UP, Z_UP_TO_Y_UP

__all__ = [
    "AMASS_N_BETAS",
    "BVH_EULER_ORDERS",
    "SMPL_BVH_NAMES",
    "SmplSequence",
    "check_fps",
    "read_amass_npz",
    "smpl_arrays",
    "smpl_bvh",
    "smpl_to_amass_npz",
    "smpl_to_bvh",
    "to_y_up",
]

#: Standard SMPL joint names (the SMPL paper's / Blender add-on's spelling), in SMPL order.
SMPL_BVH_NAMES: tuple[str, ...] = (
    "Pelvis", "L_Hip", "R_Hip", "Spine1", "L_Knee", "R_Knee", "Spine2", "L_Ankle", "R_Ankle", "Spine3",
    "L_Foot", "R_Foot", "Neck", "L_Collar", "R_Collar", "Head", "L_Shoulder", "R_Shoulder", "L_Elbow",
    "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
)
#: Euler order of each joint's rotation channels (module docstring): the middle (gimbal-lock) axis is one the
#: joint seldom turns 90° about — the root yaws first (YXZ), the arms keep their twist axis x in the middle (ZXY),
#: trunk and legs their twist axis y (XYZ), so knees, elbows and turns never pass the lock.
BVH_EULER_ORDERS: tuple[str, ...] = tuple(
    "YXZ" if j == 0 else "ZXY" if j in (13, 14, 16, 17, 18, 19, 20, 21, 22, 23) else "XYZ" for j in range(24)
)
_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
#: Number of shape coefficients written to the npz (SMPL's 10).
AMASS_N_BETAS = 10
_GENDERS = ("neutral", "male", "female")
_ORTHO_TOL = 1e-4  # |RᵀR − I| and |det R − 1| above this: not a rotation matrix
_HEAD_END = np.array([0.0, 0.10, 0.0])  # the head's End Site, metres above the head joint
_AMASS_BODY_JOINTS = 22  # SMPL-H / SMPL-X share SMPL's first 22 joints


@dataclass(frozen=True, eq=False)
class SmplSequence:
    """An SMPL motion as plain arrays (what :func:`read_amass_npz` returns; duck-compatible with ``SmplFrames``).

    Attributes:
        rotations: float64 ``(F, 24, 3, 3)`` local rotation matrices (joint 0 = global orientation).
        translation: float64 ``(F, 3)`` root translation, metres, in the frame named by ``up``.
        up: ``"y"`` or ``"z"``.
        fps: frame rate.
        contacts: always ``None`` (the attribute ``SmplFrames`` has).
    """

    rotations: np.ndarray
    translation: np.ndarray
    up: str
    fps: float
    contacts: None = None

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])


# -- input validation ----------------------------------------------------------------------------
def check_fps(fps: object, name: str = "fps") -> float:
    """``fps`` as a float; raises :class:`ConfigError` unless it is a positive finite number."""
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not math.isfinite(fps) or fps <= 0:
        raise ConfigError(f"{name} = {fps!r}: expected a positive finite frame rate")
    return float(fps)


def _check_up(up: object) -> str:
    if up not in ("y", "z"):
        raise ConfigError(f"up = {up!r}: expected 'y' or 'z'")
    return str(up)


def _numeric(x: Any, name: str) -> np.ndarray:
    if hasattr(x, "detach"):  # a torch tensor: to host memory without importing torch
        x = x.detach().cpu().numpy()
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} must be a numeric array: {exc}") from None
    return arr


def smpl_arrays(frames: Any, *, up: str | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """Validate an SMPL motion and return ``(rotations (F, 24, 3, 3), translation (F, 3), up)`` as float64.

    Args:
        frames: an object with ``rotations``, ``translation`` and ``up`` (``SmplFrames``, :class:`SmplSequence`)
            or a ``(rotations, translation)`` pair; rotations are local matrices ``(F, 24, 3, 3)`` or
            axis-angle ``(F, 24, 3)`` / ``(F, 72)`` (radians), the translation is ``(F, 3)`` metres.
        up: the input's up axis, ``"y"`` or ``"z"``. Default: ``frames.up`` if it has one, else ``"y"``;
            an explicit value that contradicts ``frames.up`` is an error.

    Raises:
        ConfigError: wrong shapes, no frame, non-finite values, matrices that are not rotations, a bad ``up``.
    """
    if hasattr(frames, "rotations") and hasattr(frames, "translation"):
        rot_in, trans_in = frames.rotations, frames.translation
        own_up = getattr(frames, "up", None)
        if own_up is not None:
            own_up = _check_up(own_up)
            if up is not None and _check_up(up) != own_up:
                raise ConfigError(f"up = {up!r} contradicts the motion's own up axis {own_up!r}")
            up = own_up
    elif isinstance(frames, tuple | list) and len(frames) == 2:
        rot_in, trans_in = frames
    else:
        raise ConfigError(
            f"frames: expected SmplFrames (rotations, translation, up) or a (rotations, translation) pair, "
            f"got {type(frames).__name__}"
        )
    up = _check_up("y" if up is None else up)
    rot = _numeric(rot_in, "rotations")
    trans = _numeric(trans_in, "translation")
    shape = rot.shape
    if rot.ndim == 2 and shape[1] == 3 * SMPL_N_JOINTS:
        rot = rot.reshape(shape[0], SMPL_N_JOINTS, 3)
    if rot.ndim == 3 and rot.shape[1:] == (SMPL_N_JOINTS, 3):
        if not np.isfinite(rot).all():
            raise ConfigError("rotations: axis-angle values must be finite")
        rot = np.asarray(axis_angle_to_matrix(rot))
    elif rot.ndim != 4 or rot.shape[1:] != (SMPL_N_JOINTS, 3, 3):
        raise ConfigError(
            f"rotations must have shape (F, 24, 3, 3) (local matrices) or (F, 24, 3) / (F, 72) (axis-angle), "
            f"got {shape}"
        )
    n = rot.shape[0]
    if n < 1:
        raise ConfigError("rotations: the motion has no frame; expected at least 1")
    if trans.shape != (n, 3):
        raise ConfigError(f"translation must have shape ({n}, 3) for {n} frames, got {trans.shape}")
    if not np.isfinite(rot).all() or not np.isfinite(trans).all():
        raise ConfigError("rotations and translation must be finite (found NaN or inf)")
    err = np.abs(np.einsum("fjki,fjkl->fjil", rot, rot) - np.eye(3)).max(axis=(-1, -2))
    det = np.linalg.det(rot)
    bad = (err > _ORTHO_TOL) | (np.abs(det - 1.0) > _ORTHO_TOL)
    if bad.any():
        f, j = (int(v) for v in np.argwhere(bad)[0])
        raise ConfigError(
            f"rotations[{f}, {j}] ({SMPL_BVH_NAMES[j]}) is not a rotation matrix (|RᵀR − I| = {err[f, j]:.3g}, "
            f"det = {det[f, j]:.4f}); project decoder outputs onto SO(3) first"
        )
    return rot, trans, up


def to_y_up(rot: np.ndarray, trans: np.ndarray, up: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotate a z-up motion to y-up (root orientation and translation by ``R_x(−90°)``); y-up passes through."""
    if up == "y":
        return rot, trans
    rot = rot.copy()
    rot[:, 0] = Z_UP_TO_Y_UP @ rot[:, 0]
    return rot, trans @ Z_UP_TO_Y_UP.T


# -- BVH -----------------------------------------------------------------------------------------
def _dfs() -> list[int]:
    children: dict[int, list[int]] = {}
    for j, p in enumerate(SMPL_PARENTS):
        children.setdefault(p, []).append(j)
    order: list[int] = []
    stack = [0]
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children.get(j, [])))
    return order


def smpl_bvh(frames: Any, *, fps: float, up: str | None = None, scale: float = 100.0) -> BvhFile:
    """The :class:`~choreocam.formats.bvh.BvhFile` of :func:`smpl_to_bvh` (module docstring for the layout).

    Raises:
        ConfigError: bad frames (see :func:`smpl_arrays`), ``fps`` or ``scale``.
    """
    fps = check_fps(fps)
    if isinstance(scale, bool) or not isinstance(scale, numbers.Real) or not math.isfinite(scale) or scale <= 0:
        raise ConfigError(f"scale = {scale!r}: expected a positive finite number (BVH units per metre)")
    rot, trans, up = smpl_arrays(frames, up=up)
    rot, trans = to_y_up(rot, trans, up)
    euler = np.empty(rot.shape[:2] + (3,))
    for order in set(BVH_EULER_ORDERS):  # a few Euler orders, each over all its joints and frames
        js = [j for j, o in enumerate(BVH_EULER_ORDERS) if o == order]
        euler[:, js] = np.degrees(np.unwrap(np.asarray(matrix_to_euler(rot[:, js], order)), axis=0))
    order = _dfs()
    index: dict[int, int] = {}  # SMPL joint → its index in the BVH joint list (End Sites interleave)
    has_child = {p for p in SMPL_PARENTS if p >= 0}
    joints: list[BvhJoint] = []
    columns: list[np.ndarray] = []
    for j in order:
        name = SMPL_BVH_NAMES[j]
        index[j] = len(joints)
        channels = tuple(axis + "rotation" for axis in BVH_EULER_ORDERS[j])
        if j == 0:
            joints.append(BvhJoint(name, -1, np.zeros(3), _POSITION_CHANNELS + channels))
            columns += [trans * scale, euler[:, 0]]
        else:
            joints.append(BvhJoint(name, index[SMPL_PARENTS[j]], SMPL_REST_OFFSETS[j] * scale, channels))
            columns.append(euler[:, j])
        if j not in has_child:
            end = _HEAD_END if name == "Head" else 0.5 * SMPL_REST_OFFSETS[j]
            joints.append(BvhJoint(name + "_end", len(joints) - 1, end * scale, (), end_site=True))
    return BvhFile(joints=joints, frame_time=1.0 / fps, motion=np.concatenate(columns, axis=1))


def smpl_to_bvh(frames: Any, path: PathLike, *, fps: float, up: str | None = None, scale: float = 100.0,
                precision: int = 6) -> Path:
    """Write an SMPL motion as BVH on the SMPL 24-joint skeleton (y-up, ``scale`` units per metre), atomically.

    Args:
        frames: the motion (see :func:`smpl_arrays`).
        path: the ``.bvh`` file to write.
        fps: frame rate of ``frames`` (the BVH's ``Frame Time`` is ``1 / fps``).
        up: the input's up axis (default: ``frames.up``, else ``"y"``); the file is y-up either way.
        scale: BVH length units per metre (100: centimetres, Blender then imports at scale 0.01).
        precision: digits after the decimal point.

    Returns:
        The path written.

    Raises:
        ConfigError: bad frames, ``fps``, ``scale`` or ``precision``.
        UsageError: the destination folder does not exist.
    """
    return write_bvh(smpl_bvh(frames, fps=fps, up=up, scale=scale), path, precision=precision)


# -- AMASS-style npz -------------------------------------------------------------------------------
def smpl_to_amass_npz(frames: Any, path: PathLike, *, fps: float, gender: str = "neutral",
                      betas: Any = None, up: str | None = None) -> Path:
    """Write an SMPL motion as an AMASS-style ``.npz`` (z-up, 72 pose values per frame), atomically.

    Args:
        frames: the motion (see :func:`smpl_arrays`).
        path: the ``.npz`` file to write.
        fps: frame rate, stored as ``mocap_framerate``.
        gender: ``"neutral"``, ``"male"`` or ``"female"``.
        betas: ``(10,)`` shape coefficients (default zeros: the skeleton of :mod:`choreocam.geometry.smpl`).
        up: the input's up axis (default: ``frames.up``, else ``"y"``).

    Returns:
        The path written.

    Raises:
        ConfigError: bad frames, ``fps``, ``gender`` or ``betas``.
        UsageError: the destination folder does not exist.
    """
    fps = check_fps(fps)
    if gender not in _GENDERS:
        raise ConfigError(f"gender = {gender!r}: expected one of {', '.join(_GENDERS)}")
    b = np.zeros(AMASS_N_BETAS) if betas is None else _numeric(betas, "betas")
    if b.shape != (AMASS_N_BETAS,) or not np.isfinite(b).all():
        raise ConfigError(f"betas must be {AMASS_N_BETAS} finite numbers, got shape {b.shape}")
    rot, trans, up = smpl_arrays(frames, up=up)
    rot, trans = to_y_up(rot, trans, up)
    rot = rot.copy()
    rot[:, 0] = Y_UP_TO_Z_UP @ rot[:, 0]
    trans = trans @ Y_UP_TO_Z_UP.T
    poses = np.asarray(matrix_to_axis_angle(rot)).reshape(len(rot), 3 * SMPL_N_JOINTS)
    buf = io.BytesIO()
    np.savez(buf, poses=poses, trans=trans, betas=b, gender=np.array(gender), mocap_framerate=np.array(fps),
             up=np.array("z"))
    return atomic_write_bytes(path, buf.getvalue())


def _string(value: np.ndarray, key: str, path: Path) -> str:
    v = value.item() if value.shape == () or value.size == 1 else None
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if not isinstance(v, str):
        raise FormatError(f"{path}: key {key!r} must hold one string, got {value.dtype} {value.shape}")
    return v


def read_amass_npz(path: PathLike, *, up: str = "y") -> SmplSequence:
    """Read an AMASS-style ``.npz`` (this module's files, or the body of real AMASS SMPL / SMPL-H / SMPL-X files).

    Nothing is unpickled (``allow_pickle=False``). Files without an ``up`` key are taken as z-up, as AMASS is.

    Args:
        path: the file.
        up: up axis of the returned motion: ``"y"`` (choreocam's, default) or ``"z"`` (AMASS's).

    Returns:
        A :class:`SmplSequence`. ``poses`` of 72 values give all 24 joints; longer rows (156 SMPL-H,
        165 SMPL-X) give the first 22 joints and leave the two SMPL hand joints at rest.

    Raises:
        UsageError: ``path`` is not a file.
        FormatError: not an npz, keys missing, or wrong shapes / values (the message names the key).
        ConfigError: a bad ``up``.
    """
    up = _check_up(up)
    p = require_file(path, what="AMASS npz file")
    if not zipfile.is_zipfile(p):
        raise FormatError(f"{p}: not a readable .npz file (an npz is a zip archive of .npy arrays)")
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except ValueError as exc:  # object arrays need pickle
        raise FormatError(f"{p}: an array needs unpickling, which is refused ({exc})") from None
    except (OSError, EOFError) as exc:
        raise FormatError(f"{p}: not a readable .npz file ({exc})") from None
    for key in ("poses", "trans"):
        if key not in arrays:
            raise FormatError(f"{p}: key {key!r} is missing (found {', '.join(sorted(arrays)) or 'none'})")
    rate_key = next((k for k in ("mocap_framerate", "mocap_frame_rate") if k in arrays), None)
    if rate_key is None:
        raise FormatError(f"{p}: key 'mocap_framerate' is missing")
    try:
        fps = check_fps(float(arrays[rate_key]), rate_key)
    except (TypeError, ValueError, ConfigError) as exc:
        raise FormatError(f"{p}: {rate_key} must be a positive frame rate ({exc})") from None
    poses = np.asarray(arrays["poses"], np.float64)
    trans = np.asarray(arrays["trans"], np.float64)
    if poses.ndim != 2 or poses.shape[1] < 3 * _AMASS_BODY_JOINTS or poses.shape[1] % 3:
        raise FormatError(f"{p}: 'poses' must be (F, 72) or longer rows of axis-angle triples, got {poses.shape}")
    if trans.shape != (poses.shape[0], 3):
        raise FormatError(f"{p}: 'trans' must be ({poses.shape[0]}, 3), got {trans.shape}")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise FormatError(f"{p}: 'poses' and 'trans' must be finite")
    n = poses.shape[0]
    aa = np.zeros((n, SMPL_N_JOINTS, 3))
    if poses.shape[1] == 3 * SMPL_N_JOINTS:
        aa[:] = poses.reshape(n, SMPL_N_JOINTS, 3)
    else:
        aa[:, :_AMASS_BODY_JOINTS] = poses[:, : 3 * _AMASS_BODY_JOINTS].reshape(n, _AMASS_BODY_JOINTS, 3)
    rot = np.asarray(axis_angle_to_matrix(aa))
    stored_up = _string(arrays["up"], "up", p) if "up" in arrays else "z"
    if stored_up not in ("y", "z"):
        raise FormatError(f"{p}: key 'up' must be 'y' or 'z', got {stored_up!r}")
    if stored_up != up:
        conv = Z_UP_TO_Y_UP if up == "y" else Y_UP_TO_Z_UP
        rot[:, 0] = conv @ rot[:, 0]
        trans = trans @ conv.T
    return SmplSequence(rotations=rot, translation=trans, up=up, fps=fps)
