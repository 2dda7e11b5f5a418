"""SMPL motion → a VMD motion retargeted onto the MMD standard skeleton (the mannequin or any MMD model).

How (all vectorized over frames; loops run over joints and bones only):

1. **Input** (:func:`choreocam.convert.smpl_export.smpl_arrays`): local rotations ``(F, 24, 3, 3)`` and the
   pelvis translation ``(F, 3)`` in metres, y-up (z-up input is rotated first), right-handed, the dancer
   facing +z with its left at +x. The MMD model, once its z is negated (:mod:`choreocam.geometry.coordinates`),
   faces +z with its left (左) at +x too, so no other axis change is needed. Input at ``fps`` ≠ 30 is
   resampled to VMD's 30 fps (rotations slerped, the translation lerped between the two nearest frames).
2. **World rotations** ``G_j`` of the SMPL joints (forward kinematics, every SMPL joint has the world
   axes at rest).
3. **Rest-pose alignment**: every mapped MMD bone ``b`` (:data:`BONE_MAP`) is driven by one SMPL joint
   ``j`` and compares one MMD rest direction ``d_b`` (e.g. 左腕 → 左ひじ, the A-pose arm) with one SMPL
   rest direction ``s_j`` (L_Shoulder → L_Elbow, the T-pose arm). ``A_b`` is the smallest rotation with
   ``A_b d_b ∥ s_j``; the bone's world rotation is ``W_b = G_j · A_b``, so ``W_b d_b ∥ G_j s_j``: the
   posed MMD bone points exactly where the posed SMPL bone points (at the SMPL rest pose the MMD arms
   rise from the A-pose to the T-pose). Directions: 下半身 the hip axis 右足 → 左足 (R_Hip → L_Hip);
   頭 the up axis (its rotation is copied, ``A = I``); つま先 keeps the foot's ``A``; the others bone →
   child. The VMD rotation is local: ``L_b = W_a⁻¹ W_b`` with ``a`` the nearest mapped ancestor
   (unmapped bones in between — 腰, 肩P/肩C, 腕捩, 手捩, グルーブ — stay at rest).
4. **Bone map** SMPL → MMD: pelvis → 下半身 (rotation) and センター (translation); spine1 → 上半身,
   spine3 → 上半身2 (a model without 上半身2: spine2 → 上半身); neck → 首; head → 頭; collars → 左肩/右肩;
   shoulders → 左腕/右腕; elbows → 左ひじ/右ひじ; wrists → 左手首/右手首; hips → 左足/右足; knees →
   左ひざ/右ひざ; ankles → 左足首/右足首; feet → 左つま先/右つま先 (``legs="fk"`` only). Bones the
   model lacks are skipped (a warning names them); 下半身, 上半身 and センター are required.
5. **Root**: SMPL points map to MMD points by ``X = h_mmd + scale · (x − h_ref)``: ``h_mmd`` is the
   model's rest hip midpoint (左足, 右足), ``h_ref`` the SMPL rest hip midpoint of a T-pose standing with
   its ankles ``ankle_height`` above the floor ``y = 0`` (0.09 m: the planted-ankle height of choreocam's
   SMPL dances). The センター translation puts the model's hip midpoint on the mapped SMPL hip midpoint
   (with ``groove=True`` and a グルーブ bone, the vertical part goes to グルーブ). ``scale`` (MMD units
   per metre) defaults to the ratio of the leg lengths (thigh + shin) of the model and of SMPL.
6. **Legs**: ``legs="fk"`` writes the leg rotations and an IK-off record (VMD IK section, frame 0) for
   every IK chain of the model that moves a mapped bone (左足ＩＫ, 右足ＩＫ, つま先ＩＫ, …), so the FK
   rotations play as written. The MMD legs' proportions differ from SMPL's (thigh/shin ratio, hip width), so FK
   feet slide where the SMPL feet are planted (real AIST++: about 4–7 % of the planted frames faster than 20 cm/s).
   ``legs="planted"`` (the default) starts from the FK legs and turns 足 and ひざ in closed form (two-bone IK) so
   that each ankle lands on the mapped SMPL ankle: the knee stays in the plane of the hip, the ankle and the FK
   knee (it bends where the SMPL knee bends, never flips), 足首 keeps its FK world rotation, and the IK-off record
   is written as with ``fk``. ``legs="ik"`` writes no leg rotations: 左足ＩＫ/右足ＩＫ are translated to
   the mapped SMPL ankle positions and rotated like the SMPL foot (``W_足首``), which swings their child
   つま先ＩＫ so the toes point where the SMPL foot points; the model's own IK solves the legs
   (``seed_ik=True`` also writes the FK leg rotations as the solver's starting pose).
7. **Handedness**: the computation is right-handed; keys are written left-handed (positions
   ``(x, y, −z)``, quaternions ``(−x, −y, z, w)``), one key per bone per 30-fps frame, linear curves.

:func:`retarget_report` plays the result on the model through :func:`choreocam.convert.mmd_playback.bake_motion`
and measures how well it follows the SMPL motion (direction cosines, ankle and root position errors).
"""

from __future__ import annotations

import math
import numbers
import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.convert.smpl_export import check_fps, smpl_arrays, to_y_up
from choreocam.core.errors import ConfigError, FormatError
from choreocam.formats.binary import encode_fixed_name
from choreocam.formats.mmd_model import MmdModel
from choreocam.formats.vmd import BONE_KEY_DTYPE, IK_BONE_DTYPE, LINEAR_CURVE, VmdIkKey, VmdMotion, encode_bone_curves
from choreocam.geometry.coordinates import rh_to_mmd_position, rh_to_mmd_quaternion
from choreocam.geometry.rotations import (
    matrix_to_quaternion,
    quaternion_slerp,
    quaternion_to_matrix,
)
from choreocam.geometry.smpl import SMPL_N_JOINTS, SMPL_PARENTS, SMPL_REST_OFFSETS, SMPL_REST_POSITIONS

__all__ = [
    "BONE_MAP",
    "DEFAULT_ANKLE_HEIGHT",
    "LEG_MODES",
    "VMD_FPS",
    "BoneMapping",
    "RetargetReport",
    "default_scale",
    "retarget_report",
    "smpl_to_vmd",
]

VMD_FPS = 30.0
#: The ``legs`` modes of :func:`smpl_to_vmd`.
LEG_MODES = ("fk", "planted", "ik")
#: Height of a planted SMPL ankle joint above the floor, metres (choreocam's SMPL dances).
DEFAULT_ANKLE_HEIGHT = 0.09
_UP = np.array([0.0, 1.0, 0.0])
_S = np.array([1.0, 1.0, -1.0])  # MMD file (left-handed) ↔ right-handed: negate z


@dataclass(frozen=True)
class BoneMapping:
    """How one MMD bone follows one SMPL joint.

    Attributes:
        bone: the MMD bone (standard Japanese name).
        joint: the SMPL joint (index into ``SMPL_JOINTS``) whose world rotation drives it.
        smpl_dir: ``(from, to)`` SMPL joints of the rest direction (``to`` children of ``joint``), or
            ``None`` for the up axis.
        mmd_dir: ``(from, to)`` MMD bones of the rest direction, or ``None`` for the up axis.
        mode: ``"align"`` (the rest directions are aligned), ``"copy"`` (``A = I``, the head) or
            ``"inherit"`` (the nearest mapped ancestor's ``A``, the toes).
        fk_only: mapped only with ``legs="fk"``.
        leg: a leg bone (not keyed with ``legs="ik"``).
    """

    bone: str
    joint: int
    smpl_dir: tuple[int, int] | None
    mmd_dir: tuple[str, str] | None
    mode: Literal["align", "copy", "inherit"] = "align"
    fk_only: bool = False
    leg: bool = False


def _side_maps(side: str, k: int) -> list[BoneMapping]:
    """Arm and leg mappings of one side (``k`` = 0 left, 1 right in SMPL's pairs)."""
    collar, shoulder, elbow, wrist, hand = 13 + k, 16 + k, 18 + k, 20 + k, 22 + k
    hip, knee, ankle, foot = 1 + k, 4 + k, 7 + k, 10 + k
    s = side
    return [
        BoneMapping(s + "肩", collar, (collar, shoulder), (s + "肩", s + "腕")),
        BoneMapping(s + "腕", shoulder, (shoulder, elbow), (s + "腕", s + "ひじ")),
        BoneMapping(s + "ひじ", elbow, (elbow, wrist), (s + "ひじ", s + "手首")),
        BoneMapping(s + "手首", wrist, (wrist, hand), (s + "手首", s + "中指１")),
        BoneMapping(s + "足", hip, (hip, knee), (s + "足", s + "ひざ"), leg=True),
        BoneMapping(s + "ひざ", knee, (knee, ankle), (s + "ひざ", s + "足首"), leg=True),
        BoneMapping(s + "足首", ankle, (ankle, foot), (s + "足首", s + "つま先"), leg=True),
        BoneMapping(s + "つま先", foot, None, None, mode="inherit", fk_only=True, leg=True),
    ]


#: The bone map for a model with 上半身2 (see the module docstring); :func:`smpl_to_vmd` uses spine2 → 上半身
#: (上半身 → 首) instead when the model has no 上半身2.
BONE_MAP: tuple[BoneMapping, ...] = (
    BoneMapping("下半身", 0, (2, 1), ("右足", "左足")),
    BoneMapping("上半身", 3, (3, 6), ("上半身", "上半身2")),
    BoneMapping("上半身2", 9, (9, 12), ("上半身2", "首")),
    BoneMapping("首", 12, (12, 15), ("首", "頭")),
    BoneMapping("頭", 15, None, None, mode="copy"),
    *_side_maps("左", 0),
    *_side_maps("右", 1),
)
_SINGLE_TORSO = BoneMapping("上半身", 6, (6, 9), ("上半身", "首"))
_REQUIRED = ("センター", "下半身", "上半身")


# -- math helpers ----------------------------------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _align(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction ``u`` to direction ``v``."""
    return _align_batch(np.asarray(u, np.float64)[None], np.asarray(v, np.float64)[None])[0]


def _align_batch(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotations (F, 3, 3) taking directions ``u`` (F, 3) to ``v`` (F, 3) (Rodrigues)."""
    u, v = _unit(u), _unit(v)
    axis = np.cross(u, v)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(u * v, axis=-1)
    anti = (s < 1e-9) & (c < 0)
    # antiparallel: half a turn about a unit axis perpendicular to u (R = I + 2[a]ₓ²)
    perp = np.cross(u, np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]]))
    axis = np.where(anti[:, None], _unit(perp), axis)
    k = np.zeros(u.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 2] = -axis[..., 2], axis[..., 1], -axis[..., 0]
    k = k - np.swapaxes(k, -1, -2)
    # R = I + [a]ₓ + [a]ₓ² (1 − c)/s², with a = u × v (|a| = s = sin θ)
    factor = np.where(anti, 2.0, np.where(s < 1e-12, 0.0, (1.0 - c) / np.where(s < 1e-12, 1.0, s) ** 2))
    linear = np.where(anti, 0.0, 1.0)
    return np.eye(3) + k * linear[:, None, None] + (k @ k) * factor[:, None, None]


def _smpl_fk(rot: np.ndarray, trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (F, 24, 3, 3) and positions (F, 24, 3) (EDGE's FK: pelvis at the translation)."""
    g = np.empty_like(rot)
    p = np.empty(rot.shape[:2] + (3,))
    g[:, 0], p[:, 0] = rot[:, 0], trans
    for j in range(1, SMPL_N_JOINTS):  # parents first
        a = SMPL_PARENTS[j]
        g[:, j] = g[:, a] @ rot[:, j]
        p[:, j] = p[:, a] + g[:, a] @ SMPL_REST_OFFSETS[j]
    return g, p


def _resample(rot: np.ndarray, trans: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Resample to 30 fps: slerp of the local rotations, lerp of the translation (frame k at k / 30 s)."""
    n = rot.shape[0]
    if fps == VMD_FPS:
        return rot, trans
    n_out = int(math.floor((n - 1) * VMD_FPS / fps + 1e-9)) + 1
    x = np.arange(n_out) * (fps / VMD_FPS)
    i0 = np.minimum(np.floor(x + 1e-9).astype(np.int64), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = np.clip(x - i0, 0.0, 1.0)
    q = np.asarray(matrix_to_quaternion(rot))
    qs = np.asarray(quaternion_slerp(q[i0], q[i1], np.broadcast_to(w[:, None], (n_out, SMPL_N_JOINTS))))
    ts = trans[i0] + (trans[i1] - trans[i0]) * w[:, None]
    return np.asarray(quaternion_to_matrix(qs)), ts


# -- the plan: the model side, computed once ------------------------------------------------------
@dataclass
class _Plan:
    names: list[str]
    index: dict[str, int]
    rest: np.ndarray  # (B, 3) right-handed rest positions
    parents: np.ndarray
    maps: list[BoneMapping]
    align: dict[str, np.ndarray]  # A_b
    ancestor: dict[str, str | None]  # nearest mapped ancestor
    scale: float
    hip_mmd: np.ndarray  # (3,) rest hip midpoint, right-handed
    hip_ref: np.ndarray  # (3,) SMPL reference hip midpoint (metres)
    legs: str
    groove: bool
    ik_bones: list[str]  # IK bones to switch off (fk) or to key (ik: the two 足ＩＫ)


def _ancestor(plan_index: dict[str, int], parents: np.ndarray, names: list[str], bone: str,
              mapped: set[str]) -> str | None:
    p = int(parents[plan_index[bone]])
    seen = 0
    while p >= 0 and seen <= len(names):
        if names[p] in mapped:
            return names[p]
        p = int(parents[p])
        seen += 1
    return None


def _leg_length_mmd(index: dict[str, int], rest: np.ndarray) -> float:
    lengths = []
    for s in ("左", "右"):
        if all(s + n in index for n in ("足", "ひざ", "足首")):
            a, b, c = (rest[index[s + n]] for n in ("足", "ひざ", "足首"))
            lengths.append(float(np.linalg.norm(b - a) + np.linalg.norm(c - b)))
    if not lengths:
        raise FormatError("the model has no complete leg (足, ひざ, 足首) to measure its scale from; pass scale=")
    return float(np.mean(lengths))


def _smpl_leg_length() -> float:
    o = SMPL_REST_OFFSETS
    return float(np.mean([np.linalg.norm(o[4]) + np.linalg.norm(o[7]), np.linalg.norm(o[5]) + np.linalg.norm(o[8])]))


def default_scale(model: MmdModel | None = None) -> float:
    """MMD units per metre for ``model`` (default the mannequin): its leg length (thigh + shin) over SMPL's.

    Raises:
        FormatError: the model has no complete leg.
    """
    model = build_mannequin() if model is None else model
    sk = model.skeleton
    index = {n: i for i, n in enumerate(sk.names)}
    rest = np.asarray(sk.positions, np.float64) * _S
    return _leg_length_mmd(index, rest) / _smpl_leg_length()


def _check_choice(name: str, value: object, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ConfigError(f"{name} = {value!r}: expected one of {', '.join(repr(c) for c in choices)}")
    return str(value)


def _positive(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise ConfigError(f"{name} = {value!r}: expected a positive finite number")
    return float(value)


def _make_plan(model: MmdModel, *, legs: str, scale: float | None, ankle_height: float, groove: bool,
               seed_ik: bool = False) -> _Plan:
    if not isinstance(model, MmdModel):
        raise ConfigError(f"model: expected an MmdModel (choreocam.formats.model.read_model), "
                          f"got {type(model).__name__}")
    legs = _check_choice("legs", legs, LEG_MODES)
    if isinstance(ankle_height, bool) or not isinstance(ankle_height, numbers.Real) or not math.isfinite(ankle_height):
        raise ConfigError(f"ankle_height = {ankle_height!r}: expected a finite number of metres")
    sk = model.skeleton
    names = list(sk.names)
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        index.setdefault(n, i)
    missing = [n for n in _REQUIRED if n not in index]
    if missing:
        raise FormatError(f"the model lacks the bones {', '.join(missing)} that a retargeted motion needs")
    rest = np.asarray(sk.positions, np.float64) * _S
    parents = np.asarray(sk.parents, np.int64)
    maps: list[BoneMapping] = []
    skipped: list[str] = []
    for m in BONE_MAP:
        if m.bone == "上半身2" and m.bone not in index:
            continue  # spine2 → 上半身 takes over (_SINGLE_TORSO)
        if m.bone == "上半身" and "上半身2" not in index:
            m = _SINGLE_TORSO
        if m.fk_only and legs == "ik":
            continue
        if m.leg and legs == "ik" and not seed_ik:
            continue
        if m.bone not in index:
            skipped.append(m.bone)
            continue
        maps.append(m)
    if skipped and any(not n.endswith("つま先") for n in skipped):
        warnings.warn(f"the model lacks {len(skipped)} mapped bones, which are not keyed: {', '.join(skipped)}",
                      stacklevel=3)
    mapped = {m.bone for m in maps}
    ancestor = {m.bone: _ancestor(index, parents, names, m.bone, mapped) for m in maps}

    def tail_dir(bone: str) -> np.ndarray | None:
        b = index[bone]
        t = int(sk.tail_bones[b])
        d = rest[t] - rest[b] if 0 <= t < len(names) else np.asarray(sk.tail_offsets[b], np.float64) * _S
        return d if np.linalg.norm(d) > 1e-6 else None

    align: dict[str, np.ndarray] = {}
    for m in maps:  # BONE_MAP lists parents before children
        if m.mode == "copy":
            align[m.bone] = np.eye(3)
            continue
        if m.mode == "inherit" or m.smpl_dir is None or m.mmd_dir is None:
            anc = ancestor[m.bone]
            align[m.bone] = align.get(anc, np.eye(3)) if anc is not None else np.eye(3)
            continue
        a, b = m.mmd_dir
        d = rest[index[b]] - rest[index[a]] if a in index and b in index else tail_dir(m.bone)
        if d is None or np.linalg.norm(d) < 1e-6:
            anc = ancestor[m.bone]
            align[m.bone] = align.get(anc, np.eye(3)) if anc is not None else np.eye(3)
            continue
        align[m.bone] = _align(d, SMPL_REST_POSITIONS[m.smpl_dir[1]] - SMPL_REST_POSITIONS[m.smpl_dir[0]])
    scale = _leg_length_mmd(index, rest) / _smpl_leg_length() if scale is None else _positive("scale", scale)
    hips = [s + "足" for s in ("左", "右") if s + "足" in index]
    if len(hips) == 2:
        hip_mmd = (rest[index["左足"]] + rest[index["右足"]]) / 2
    else:
        hip_mmd = rest[index["下半身"]].copy()
    o = SMPL_REST_OFFSETS
    hip_off = (o[1] + o[2]) / 2
    ankle_drop = ((o[1] + o[4] + o[7]) + (o[2] + o[5] + o[8]))[1] / 2  # pelvis → mean ankle, y
    hip_ref = hip_off + np.array([0.0, ankle_height - ankle_drop, 0.0])
    if legs == "planted" and not all(s + n in index for s in ("左", "右") for n in ("足", "ひざ", "足首")):
        raise FormatError("legs='planted' needs the bones 足, ひざ and 足首 of both legs; use legs='fk'")
    if legs in ("fk", "planted"):
        link_bones = {index[m.bone] for m in maps}
        ik_bones = [names[c.bone] for c in sk.ik if any(lk.bone in link_bones for lk in c.links)
                    or c.target in link_bones]
    else:
        ik_bones = [s + "足ＩＫ" for s in ("左", "右") if s + "足ＩＫ" in index]
        if len(ik_bones) < 2 or not all(s + "足首" in index for s in ("左", "右")):
            raise FormatError("legs='ik' needs the bones 左足ＩＫ, 右足ＩＫ, 左足首 and 右足首; use legs='fk'")
    return _Plan(names=names, index=index, rest=rest, parents=parents, maps=maps, align=align, ancestor=ancestor,
                 scale=scale, hip_mmd=hip_mmd, hip_ref=hip_ref, legs=legs, groove=bool(groove), ik_bones=ik_bones)


def _to_mmd_points(plan: _Plan, x: np.ndarray) -> np.ndarray:
    """SMPL points (metres, y-up) → MMD points (right-handed, model units)."""
    return plan.hip_mmd + plan.scale * (x - plan.hip_ref)


@dataclass
class _Retarget:
    rot: np.ndarray  # (F, 24, 3, 3) SMPL local, y-up, 30 fps
    trans: np.ndarray
    g: np.ndarray  # SMPL world rotations
    p: np.ndarray  # SMPL world positions (metres)
    world: dict[str, np.ndarray]  # W_b (F, 3, 3), right-handed
    local: dict[str, np.ndarray]  # L_b (F, 3, 3)
    center: np.ndarray  # (F, 3) right-handed センター translation (with groove: horizontal only)
    groove: np.ndarray | None  # (F, 3) グルーブ translation
    ik_translation: dict[str, np.ndarray]
    ik_rotation: dict[str, np.ndarray]


def _retarget(plan: _Plan, frames: Any, fps: float, up: str | None) -> _Retarget:
    rot, trans, up_ = smpl_arrays(frames, up=up)
    rot, trans = to_y_up(rot, trans, up_)
    rot, trans = _resample(rot, trans, fps)
    g, p = _smpl_fk(rot, trans)
    world = {m.bone: g[:, m.joint] @ plan.align[m.bone] for m in plan.maps}
    # root: the model's hip midpoint on the mapped SMPL hip midpoint
    target_hip = _to_mmd_points(plan, (p[:, 1] + p[:, 2]) / 2)
    lower = plan.rest[plan.index["下半身"]]
    w_lower = world["下半身"]
    center = target_hip - lower - np.einsum("fij,j->fi", w_lower, plan.hip_mmd - lower)
    groove = None
    if plan.groove and "グルーブ" in plan.index:
        groove = np.zeros_like(center)
        groove[:, 1] = center[:, 1]
        center = center.copy()
        center[:, 1] = 0.0
    if plan.legs == "planted":
        _plant_legs(plan, world, center, groove, p)
    local = {}
    for m in plan.maps:
        anc = plan.ancestor[m.bone]
        local[m.bone] = world[m.bone] if anc is None else np.swapaxes(world[anc], -1, -2) @ world[m.bone]
    ik_t: dict[str, np.ndarray] = {}
    ik_r: dict[str, np.ndarray] = {}
    if plan.legs == "ik":
        for k, s in enumerate(("左", "右")):
            bone = s + "足ＩＫ"
            ankle = _to_mmd_points(plan, p[:, 7 + k])
            ik_t[bone] = ankle - plan.rest[plan.index[bone]]
            foot_align = _align(plan.rest[plan.index[s + "つま先"]] - plan.rest[plan.index[s + "足首"]],
                                SMPL_REST_OFFSETS[10 + k]) if s + "つま先" in plan.index else np.eye(3)
            ik_r[bone] = g[:, 7 + k] @ foot_align
    return _Retarget(rot, trans, g, p, world, local, center, groove, ik_t, ik_r)


def _bone_origin(plan: _Plan, world: dict[str, np.ndarray], translations: dict[str, np.ndarray],
                 bone: str, n: int) -> np.ndarray:
    """World origins (F, 3) of ``bone`` on the model: its ancestors' rest offsets, turned by their world rotations
    (a mapped bone's ``W``; an unmapped bone at rest turns like its parent) and moved by their translation keys."""
    chain = []
    b = plan.index[bone]
    while b >= 0 and len(chain) <= len(plan.names):
        chain.append(b)
        b = int(plan.parents[b])
    pos = np.zeros((n, 3))
    rot = np.broadcast_to(np.eye(3), (n, 3, 3))
    parent = -1
    for b in reversed(chain):
        name = plan.names[b]
        offset = plan.rest[b] - (plan.rest[parent] if parent >= 0 else 0.0)
        if name in translations:
            offset = offset + translations[name]
        pos = pos + np.einsum("fij,fj->fi", rot, np.broadcast_to(offset, (n, 3)))
        rot = world.get(name, rot)
        parent = b
    return pos


def _plant_legs(plan: _Plan, world: dict[str, np.ndarray], center: np.ndarray, groove: np.ndarray | None,
                p: np.ndarray) -> None:
    """``legs="planted"``: turn 足 and ひざ of the FK pose so that each ankle lands on the mapped SMPL ankle.

    Two-bone IK in closed form, frame by frame (vectorized): the knee stays in the plane of the hip, the target
    ankle and the FK knee (so it bends where the SMPL knee bends: no flips), the thigh and the shin swing by the
    smallest rotations (their twist stays the FK one), 足首 keeps its FK world rotation (the foot points where the
    SMPL foot points). A target out of the leg's reach is approached along the hip → target line.
    """
    n = center.shape[0]
    translations = {"センター": center} | ({"グルーブ": groove} if groove is not None else {})
    forward = np.einsum("fij,j->fi", world["下半身"], [0.0, 0.0, 1.0])
    for k, s in enumerate(("左", "右")):
        hip_b, knee_b, ankle_b = (plan.index[s + b] for b in ("足", "ひざ", "足首"))
        thigh_rest = plan.rest[knee_b] - plan.rest[hip_b]
        shin_rest = plan.rest[ankle_b] - plan.rest[knee_b]
        l1, l2 = float(np.linalg.norm(thigh_rest)), float(np.linalg.norm(shin_rest))
        hip = _bone_origin(plan, world, translations, s + "足", n)
        target = _to_mmd_points(plan, p[:, 7 + k])
        w_hip, w_knee = world[s + "足"], world[s + "ひざ"]
        thigh_fk = np.einsum("fij,j->fi", w_hip, thigh_rest)
        d = target - hip
        dist = np.linalg.norm(d, axis=-1)
        u = d / np.maximum(dist, 1e-12)[:, None]
        dc = np.clip(dist, abs(l1 - l2) + 1e-6 * (l1 + l2), (l1 + l2) * (1 - 1e-6))
        cos_a = np.clip((l1**2 + dc**2 - l2**2) / (2 * l1 * dc), -1.0, 1.0)
        sin_a = np.sqrt(1.0 - cos_a**2)
        pole = thigh_fk - np.sum(thigh_fk * u, axis=-1, keepdims=True) * u
        fallback = forward - np.sum(forward * u, axis=-1, keepdims=True) * u  # a straight FK leg: bend forward
        weak = np.linalg.norm(pole, axis=-1) < 1e-3 * l1
        pole = np.where(weak[:, None], fallback, pole)
        v = pole / np.maximum(np.linalg.norm(pole, axis=-1, keepdims=True), 1e-12)
        knee = hip + l1 * (cos_a[:, None] * u + sin_a[:, None] * v)
        ankle = hip + dc[:, None] * u
        r1 = _align_batch(thigh_fk, knee - hip)
        new_hip = r1 @ w_hip
        shin_carried = np.einsum("fij,j->fi", r1 @ w_knee, shin_rest)
        new_knee = _align_batch(shin_carried, ankle - knee) @ (r1 @ w_knee)
        world[s + "足"], world[s + "ひざ"] = new_hip, new_knee


# -- VMD keys --------------------------------------------------------------------------------------
def _bone_keys(name: str, translation: np.ndarray, rotation_rh: np.ndarray) -> np.ndarray:
    """Keys of one bone on frames 0..F-1: right-handed translation (F, 3) and rotation matrices (F, 3, 3)."""
    n = len(translation)
    keys = np.zeros(n, BONE_KEY_DTYPE)
    keys["name"] = encode_fixed_name(name, 15, what="VMD bone name")
    keys["frame"] = np.arange(n, dtype=np.uint32)
    keys["position"] = rh_to_mmd_position(translation).astype(np.float32)
    q = np.asarray(matrix_to_quaternion(rotation_rh))
    q = np.where(q[:, 3:4] < 0, -q, q)  # w ≥ 0, as MMD writes
    keys["rotation"] = rh_to_mmd_quaternion(q).astype(np.float32)
    keys["interpolation"] = _LINEAR_BLOCK
    return keys


_LINEAR_BLOCK = encode_bone_curves(np.array([[LINEAR_CURVE] * 4]))[0]


def smpl_to_vmd(
    frames: Any,
    *,
    fps: float,
    model: MmdModel | None = None,
    legs: Literal["fk", "planted", "ik"] = "planted",
    scale: float | None = None,
    up: str | None = None,
    model_name: str | None = None,
    ankle_height: float = DEFAULT_ANKLE_HEIGHT,
    groove: bool = False,
    seed_ik: bool = False,
) -> VmdMotion:
    """Retarget an SMPL motion onto an MMD model's standard bones as a VMD motion (module docstring for how).

    Args:
        frames: the SMPL motion: ``SmplFrames`` (its ``up`` is used), a
            :class:`~choreocam.convert.smpl_export.SmplSequence`, or a ``(rotations (F, 24, 3, 3) local,
            translation (F, 3) metres)`` pair (axis-angle ``(F, 24, 3)`` / ``(F, 72)`` also accepted).
        fps: frame rate of ``frames``; the VMD has one key per bone per 30-fps frame (resampled when ≠ 30).
        model: the target model (default :func:`~choreocam.convert.mannequin.build_mannequin`).
        legs: ``"planted"`` (default: FK leg rotations turned so the ankles land on the SMPL ankles, leg IK
            switched off), ``"fk"`` (the SMPL leg rotations as they are, leg IK switched off in the VMD IK section)
            or ``"ik"`` (足ＩＫ positions from the SMPL ankles, no leg rotations: the model's IK solves the legs).
        scale: MMD units per metre (default :func:`default_scale` of ``model``).
        up: the input's up axis (default ``frames.up``, else ``"y"``).
        model_name: the VMD's target model name (default ``model.name``; MMD ignores it).
        ankle_height: height of a planted SMPL ankle above the floor, metres; it lands at the model's
            rest ankle height.
        groove: put the vertical root motion on グルーブ (when the model has it) instead of センター.
        seed_ik: with ``legs="ik"``, also write the FK leg rotations (足, ひざ, 足首) as the IK solver's
            starting pose. MMD's CCD then lands the ankles on the targets to about 0.01 units; from the
            straight rest leg it can stop up to about 0.2 units (2 cm) short on deep, near-planar bends.

    Returns:
        A version-2 :class:`~choreocam.formats.vmd.VmdMotion` (bone keys, and IK-off keys with ``legs="fk"``).

    Raises:
        ConfigError: bad frames (shapes, non-rotation matrices, non-finite values), ``fps``, ``legs``,
            ``scale``, ``up``, ``ankle_height`` or ``model``.
        FormatError: the model lacks センター, 下半身 or 上半身 (or the IK bones for ``legs="ik"``, the leg bones for
            ``legs="planted"``).
    """
    fps = check_fps(fps)
    model = build_mannequin() if model is None else model
    plan = _make_plan(model, legs=legs, scale=scale, ankle_height=ankle_height, groove=groove, seed_ik=seed_ik)
    r = _retarget(plan, frames, fps, up)
    return _to_vmd(plan, r, model.name if model_name is None else model_name)


def _to_vmd(plan: _Plan, r: _Retarget, model_name: str) -> VmdMotion:
    n = r.rot.shape[0]
    eye = np.broadcast_to(np.eye(3), (n, 3, 3))
    zero = np.zeros((n, 3))
    parts = [_bone_keys("センター", r.center, eye)]
    if r.groove is not None:
        parts.append(_bone_keys("グルーブ", r.groove, eye))
    parts += [_bone_keys(m.bone, zero, r.local[m.bone]) for m in plan.maps]
    parts += [_bone_keys(b, r.ik_translation[b], r.ik_rotation[b]) for b in r.ik_translation]
    motion = VmdMotion.new(model_name=model_name, version=2)
    motion.bones = np.concatenate(parts)
    if plan.legs in ("fk", "planted") and plan.ik_bones:
        ik = np.zeros(len(plan.ik_bones), IK_BONE_DTYPE)
        ik["name"] = [encode_fixed_name(b, 20, what="VMD IK bone name") for b in plan.ik_bones]
        ik["enabled"] = 0
        motion.ik = [VmdIkKey(frame=0, visible=1, bones=ik)]
    return motion


# -- verification ----------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RetargetReport:
    """How a retargeted motion, played on the model, follows the SMPL motion (all at 30 fps).

    Attributes:
        bones: the measured MMD bones (the mapped bones with a direction; 頭: its up axis).
        cosine: ``(F, n)`` cosine between each baked MMD bone direction and its SMPL bone direction.
        position_error: ``(F, n)`` distance (model units) between each bone's baked origin and the mapped
            SMPL joint (``X = h_mmd + scale·(x − h_ref)``); it includes the proportion differences.
        root_error: ``(F,)`` distance between the baked hip midpoint and the mapped SMPL hip midpoint.
        ankle_error: ``(F, 2)`` distance between the baked 左足首/右足首 and the mapped SMPL ankles.
        scale: MMD units per metre used.
    """

    bones: tuple[str, ...]
    cosine: np.ndarray
    position_error: np.ndarray
    root_error: np.ndarray
    ankle_error: np.ndarray
    scale: float

    def min_cosine(self) -> dict[str, float]:
        """The smallest cosine of each bone over all frames."""
        return {b: float(self.cosine[:, k].min()) for k, b in enumerate(self.bones)}

    def max_angle_deg(self) -> dict[str, float]:
        """The largest direction error of each bone over all frames, degrees."""
        return {b: math.degrees(math.acos(min(1.0, max(-1.0, c)))) for b, c in self.min_cosine().items()}


def retarget_report(
    frames: Any,
    *,
    fps: float,
    model: MmdModel | None = None,
    motion: VmdMotion | None = None,
    legs: Literal["fk", "planted", "ik"] = "planted",
    scale: float | None = None,
    up: str | None = None,
    ankle_height: float = DEFAULT_ANKLE_HEIGHT,
    groove: bool = False,
    seed_ik: bool = False,
) -> RetargetReport:
    """Play the retargeted motion on ``model`` (:func:`~choreocam.convert.mmd_playback.bake_motion`) and measure it.

    Args:
        frames, fps, model, legs, scale, up, ankle_height, groove, seed_ik: as :func:`smpl_to_vmd`.
        motion: the VMD to measure (default: :func:`smpl_to_vmd` with the same arguments).

    Returns:
        A :class:`RetargetReport` over the 30-fps frames.

    Raises:
        ConfigError, FormatError: as :func:`smpl_to_vmd`.
    """
    fps = check_fps(fps)
    model = build_mannequin() if model is None else model
    plan = _make_plan(model, legs=legs, scale=scale, ankle_height=ankle_height, groove=groove, seed_ik=seed_ik)
    r = _retarget(plan, frames, fps, up)
    if motion is None:
        motion = _to_vmd(plan, r, model.name)
    n = r.rot.shape[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        baked = bake_motion(model, motion, fps=VMD_FPS, n_frames=n)
    pos = baked.positions.astype(np.float64)
    rots = baked.world[..., :3, :3].astype(np.float64)
    idx = plan.index
    measured = [m for m in BONE_MAP if m.bone in idx and m.mode != "inherit"]
    measured = [(_SINGLE_TORSO if (m.bone == "上半身" and "上半身2" not in idx) else m) for m in measured]
    bones, cos, perr = [], [], []
    for m in measured:
        if m.mode == "copy":
            a = rots[:, idx[m.bone]] @ _UP
            b = r.g[:, m.joint] @ _UP
        else:
            fa, fb = m.mmd_dir  # type: ignore[misc]
            if fa not in idx or fb not in idx:
                continue
            a = pos[:, idx[fb]] - pos[:, idx[fa]]
            b = r.p[:, m.smpl_dir[1]] - r.p[:, m.smpl_dir[0]]  # type: ignore[index]
        bones.append(m.bone)
        cos.append(np.sum(_unit(a) * _unit(b), axis=-1))
        perr.append(np.linalg.norm(pos[:, idx[m.bone]] - _to_mmd_points(plan, r.p[:, m.joint]), axis=-1))
    hip = (pos[:, idx["左足"]] + pos[:, idx["右足"]]) / 2 if "左足" in idx and "右足" in idx else pos[:, idx["下半身"]]
    root_err = np.linalg.norm(hip - _to_mmd_points(plan, (r.p[:, 1] + r.p[:, 2]) / 2), axis=-1)
    ankle_err = np.full((n, 2), np.nan)
    for k, s in enumerate(("左", "右")):
        if s + "足首" in idx:
            ankle_err[:, k] = np.linalg.norm(pos[:, idx[s + "足首"]] - _to_mmd_points(plan, r.p[:, 7 + k]), axis=-1)
    return RetargetReport(bones=tuple(bones), cosine=np.stack(cos, axis=1), position_error=np.stack(perr, axis=1),
                          root_error=root_err, ankle_error=ankle_err, scale=plan.scale)
