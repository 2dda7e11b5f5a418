"""Skeleton constants: the 60-joint DCM / DanceCamera3D skeleton (names, order, parents).

Constants only. Names are MMD's Japanese standard bone names exactly as DCM uses them: finger
digits are full-width (０１２３), ``上半身2`` uses an ASCII ``2`` and ``肩P`` an ASCII ``P``. The joint
order is the order of the 180-d pose vector of DanceCamera3D (joint-major x0, y0, z0, x1, ...).
Parents index this same list (-1: the joint's real parent, 腰, is not one of the 60).
"""

from __future__ import annotations

__all__ = ["DCM_JOINTS", "DCM_PARENTS", "DCM_JOINT_GROUPS", "SMPL_JOINTS", "SMPL_PARENTS", "dcm_index"]


def _side(s: str) -> list[str]:
    fingers = [f"{s}{f}{d}" for f in ("人指", "中指", "薬指", "小指") for d in ("１", "２", "３")]
    return [f"{s}肩P", f"{s}肩", f"{s}腕", f"{s}ひじ", f"{s}手首", f"{s}腕捩", f"{s}手捩",
            f"{s}親指０", f"{s}親指１", f"{s}親指２", *fingers]


#: The 60 DCM joints in pose-vector order.
DCM_JOINTS: tuple[str, ...] = (
    "下半身", "上半身", "上半身2", "首", "頭", "両目", "左目", "右目",
    "左足", "左ひざ", "左足首", "左つま先", "右足", "右ひざ", "右足首", "右つま先",
    *_side("左"), *_side("右"),
)


def _arm_parents(base: int) -> list[int]:
    # 肩P→上半身2, 肩→肩P, 腕→肩, ひじ→腕捩, 手首→手捩, 腕捩→腕, 手捩→ひじ, 親指０→手首, 親指１→親指０, 親指２→親指１,
    # then each finger: 1→手首, 2→1, 3→2.
    b = base
    out = [2, b, b + 1, b + 5, b + 6, b + 2, b + 3, b + 4, b + 7, b + 8]
    for k in range(4):
        first = b + 10 + 3 * k
        out += [b + 4, first, first + 1]
    return out


#: Parent of each DCM joint within :data:`DCM_JOINTS` (-1 for 下半身 and 上半身, whose parent 腰 is not listed).
DCM_PARENTS: tuple[int, ...] = (
    -1, -1, 1, 2, 3, 4, 4, 4,
    0, 8, 9, 10, 0, 12, 13, 14,
    *_arm_parents(16), *_arm_parents(38),
)

#: Drawing groups of the reference visualisation: (name, first joint, end joint).
DCM_JOINT_GROUPS: tuple[tuple[str, int, int], ...] = (
    ("torso", 0, 3), ("head", 3, 8), ("left_leg", 8, 12), ("right_leg", 12, 16),
    ("left_arm", 16, 38), ("right_arm", 38, 60),
)

assert len(DCM_JOINTS) == 60 and len(DCM_PARENTS) == 60 and len(set(DCM_JOINTS)) == 60


def dcm_index(name: str) -> int:
    """Index of a DCM joint by name; raises KeyError naming the joint when it is not one of the 60."""
    try:
        return DCM_JOINTS.index(name)
    except ValueError:
        raise KeyError(f"{name!r} is not one of the 60 DCM joints") from None


#: The 24 SMPL joints in SMPL's order (spec dance.md §2.1), y-up, facing +z, left side at +x.
SMPL_JOINTS: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hand", "right_hand",
)

#: SMPL kinematic tree: parent of each of :data:`SMPL_JOINTS` (-1 for the pelvis).
SMPL_PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)
