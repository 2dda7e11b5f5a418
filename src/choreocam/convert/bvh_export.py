"""A motion played on an MMD model, as BVH on the model's own skeleton (for Blender and other tools).

The hierarchy is the model's bones in depth-first order (every bone, IK and helper bones included,
so the pose is exact); offsets are rest positions relative to the parent. Coordinates are
right-handed and y-up (MMD's z negated, as everywhere in choreocam), in MMD units times ``scale``
(``0.08`` gives metres). Every joint has rotation channels ``Zrotation Xrotation Yrotation``
(R = R_z·R_x·R_y, degrees, unwrapped over time so that angles do not jump by 360°); roots and bones
whose translation is keyed (センター, IK targets, …) also get ``Xposition Yposition Zposition``,
which hold the joint's whole local translation (they replace the offset, the convention of the BVH
root and of Blender's importer). :func:`bvh_joint_positions` evaluates a BVH file with the same
conventions, so an export can be checked against the baked motion.
"""

from __future__ import annotations

import re

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.formats.bvh import BvhFile, BvhJoint
from choreocam.formats.mmd_model import MmdModel
from choreocam.geometry.rotations import euler_to_matrix, matrix_to_euler

__all__ = ["ROTATION_CHANNELS", "baked_to_bvh", "bvh_joint_positions"]

ROTATION_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
_POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
#: A bone whose local translation strays further than this from its rest offset gets position channels.
_MOVING = 1e-4


def _dfs_order(parents: np.ndarray) -> list[int]:
    children: dict[int, list[int]] = {}
    for b, p in enumerate(parents.tolist()):
        children.setdefault(p, []).append(b)
    order: list[int] = []
    stack = list(reversed(children.get(-1, [])))
    while stack:
        b = stack.pop()
        order.append(b)
        stack.extend(reversed(children.get(b, [])))
    return order


def _joint_names(names: list[str]) -> list[str]:
    out, seen = [], set()
    for i, n in enumerate(names):
        base = re.sub(r"\s+", "_", n.strip()) or f"bone{i}"
        name, k = base, 1
        while name in seen:
            k += 1
            name = f"{base}_{k}"
        seen.add(name)
        out.append(name)
    return out


def baked_to_bvh(world: np.ndarray, model: MmdModel, *, fps: float, scale: float = 1.0) -> BvhFile:
    """Convert baked bone world matrices to a BVH file on ``model``'s skeleton.

    Args:
        world: (F, B, 4, 4) bone world matrices, right-handed (:attr:`BakedMotion.world`).
        model: the model the motion was baked on (its bone names, parents and rest positions).
        fps: frame rate of ``world``.
        scale: length unit factor (``0.08`` for metres).

    Raises:
        ConfigError: shapes that do not match the model, a bad fps or scale.
    """
    sk = model.skeleton
    world = np.asarray(world, np.float64)
    if world.ndim != 4 or world.shape[1:] != (len(sk), 4, 4) or world.shape[0] < 1:
        raise ConfigError(f"world matrices must have shape (frames, {len(sk)}, 4, 4), got {world.shape}")
    if not (np.isfinite(fps) and fps > 0) or not (np.isfinite(scale) and scale > 0):
        raise ConfigError(f"fps and scale must be positive, got fps={fps!r}, scale={scale!r}")
    parents = np.asarray(sk.parents, np.int64)
    rest = np.asarray(sk.positions, np.float64) * [1.0, 1.0, -1.0]
    has_parent = parents >= 0
    par = np.where(has_parent, parents, 0)
    rest_local = np.where(has_parent[:, None], rest - rest[par], rest)
    # local transforms: parent⁻¹ · world (rotations are orthonormal)
    pr = np.where(has_parent[None, :, None, None], world[:, par][..., :3, :3], np.eye(3))
    pt = np.where(has_parent[None, :, None], world[:, par][..., :3, 3], 0.0)  # (F, B, 3)
    local_r = np.einsum("fbji,fbjk->fbik", pr, world[..., :3, :3])
    local_t = np.einsum("fbji,fbj->fbi", pr, world[..., :3, 3] - pt)
    euler = np.degrees(np.unwrap(matrix_to_euler(local_r, "ZXY"), axis=0))
    moving = ~has_parent | (np.abs(local_t - rest_local[None]).max(axis=(0, 2)) > _MOVING)
    order = _dfs_order(parents)
    index = {b: i for i, b in enumerate(order)}
    names = _joint_names(list(sk.names))
    joints, columns = [], []
    for b in order:
        channels = (_POSITION_CHANNELS if moving[b] else ()) + ROTATION_CHANNELS
        joints.append(BvhJoint(name=names[b], parent=index[parents[b]] if parents[b] >= 0 else -1,
                               offset=rest_local[b] * scale, channels=channels))
        if moving[b]:
            columns.append(local_t[:, b] * scale)
        columns.append(euler[:, b])
    return BvhFile(joints=joints, frame_time=1.0 / fps, motion=np.concatenate(columns, axis=1))


def bvh_joint_positions(bvh: BvhFile) -> np.ndarray:
    """(F, J, 3) world positions of every joint (End Sites included) of a BVH file.

    Position channels replace the offset; rotation channels apply in their file order (intrinsic),
    after the translation, as in :func:`baked_to_bvh`. Joints must follow their parents.
    """
    n_frames = bvh.n_frames
    pos = np.zeros((n_frames, len(bvh.joints), 3))
    rot = np.zeros((n_frames, len(bvh.joints), 3, 3))
    for j, joint in enumerate(bvh.joints):
        values = bvh.motion[:, bvh.channel_slice(j)]
        t = np.broadcast_to(joint.offset, (n_frames, 3)).copy()
        r = np.broadcast_to(np.eye(3), (n_frames, 3, 3)).copy()
        rot_axes = "".join(ch[0] for ch in joint.channels if ch.endswith("rotation"))
        rot_cols = [k for k, ch in enumerate(joint.channels) if ch.endswith("rotation")]
        for k, ch in enumerate(joint.channels):
            if ch.endswith("position"):
                t[:, "XYZ".index(ch[0])] = values[:, k]
        if rot_axes:
            if len(rot_axes) != 3:
                raise ConfigError(f"joint {joint.name!r}: expected 0 or 3 rotation channels, got {len(rot_axes)}")
            r = euler_to_matrix(np.radians(values[:, rot_cols]), rot_axes)
        if joint.parent < 0:
            pos[:, j], rot[:, j] = t, r
        else:
            pr = rot[:, joint.parent]
            pos[:, j] = pos[:, joint.parent] + np.einsum("fij,fj->fi", pr, t)
            rot[:, j] = pr @ r
    return pos
