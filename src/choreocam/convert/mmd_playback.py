"""Play a VMD motion on an MMD model as MMD does: in-betweening, append bones, IK, forward kinematics.

The evaluation follows MMD (as reproduced by babylon-mmd, whose trunk and arm playback matches MMD):

1. Keys are in-betweened per channel (:func:`choreocam.geometry.interpolation.sample_bones`);
   VMD keys drive the model bone whose name has the same cp932 bytes (cut to the 15-byte field).
   A bone with a fixed axis (twist bones) keeps only the part of its keyed rotation about that
   axis: the keyed rotation's angle, signed by whether its axis points along the fixed axis.
2. Bones are evaluated in MMD's transform order: before-physics bones, then after-physics bones,
   each group by deform layer and then by index (a stable sort). For each bone:

   * append (付与): the source is the append parent's own append result if it has one, else its
     keyed rotation (translation); an IK link source also carries its IK rotation; the source is
     scaled by the ratio (slerp from identity for rotations, so negative ratios invert) and
     composed after the bone's own keyed value (``q = q_keyed · q_append``). With the local flag
     the source is the append parent's world rotation (world displacement for translation);
   * local transform: rest offset from the parent + translation, rotation ``q_ik · q``;
   * world = parent world · local;
   * an IK bone, when enabled (VMD IK section; enabled before its first IK key), runs its solver
     right away: CCD over the links with the bone's loop count (at most 256) and its limit angle
     (× the link's position in the chain), per-link Euler limits (with MMD's reflection of
     out-of-range angles during the first half of the iterations and the single-axis solve for
     knee-like links), stopping when the effector is within 1e-4 units of the goal; links and
     everything below them are then re-evaluated.
3. Physics is not simulated: bones driven by rigid bodies follow their parents and keys.

All of it runs vectorized over frames; the only Python loops are over bones, IK iterations and
links. Computation is in MMD's left-handed coordinates (as the files store them); outputs are
converted to right-handed (z negated).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.limits import check_fps, check_memory, check_vmd_frame
from choreocam.formats.binary import MMD_ENCODING
from choreocam.formats.mmd_model import MmdModel
from choreocam.formats.vmd import VmdMotion, bone_curves, camera_curves
from choreocam.geometry.camera import CameraPose, mmd_camera_pose
from choreocam.geometry.coordinates import mmd_to_rh_matrix
from choreocam.geometry.interpolation import (
    MMD_FPS,
    BoneKeys,
    CameraKeys,
    CameraSamples,
    check_first_frame,
    frame_count,
    sample_bones,
    sample_camera,
    sample_times,
)
from choreocam.geometry.rotations import (
    axis_angle_to_quaternion,
    quaternion_apply,
    quaternion_conjugate,
    quaternion_invert,
    quaternion_multiply,
    quaternion_slerp,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
)
from choreocam.geometry.skeletons import DCM_JOINTS, DCM_PARENTS

__all__ = [
    "BakedMotion",
    "CameraTrack",
    "DCM_FALLBACKS",
    "bake_motion",
    "bone_keys_for_model",
    "camera_keys",
    "dcm_joint_positions",
    "ik_enabled",
    "played_frames",
    "sample_camera_track",
    "warn_unmatched_bones",
]

_IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])
#: Peak bytes :func:`bake_motion` holds per bone and output frame (samples, IK state, float64 and float32 matrices).
_BYTES_PER_BONE_FRAME = 720
_IK_DONE_SQ = 1.0e-8  # squared distance at which an IK chain counts as solved (babylon-mmd's threshold)
# A link stops turning when the effector and the goal are this close to parallel as seen from it
# (|sin|² of the angle). babylon-mmd uses 1e-8, which stalls CCD about 1e-3 units short of a
# reachable goal; a smaller value lets it converge and changes nothing visible.
_PARALLEL_SQ = 1.0e-14
_EULER_LIMIT = math.radians(88.0)  # middle Euler angle clamp in the limit decomposition


# -- keys ----------------------------------------------------------------------------------------
def _field_bytes(name: str, width: int = 15) -> bytes:
    try:
        raw = name.encode(MMD_ENCODING)
    except UnicodeEncodeError:
        return b""
    return raw[:width]


def bone_keys_for_model(motion: VmdMotion, bone_names: list[str]) -> tuple[BoneKeys, list[str]]:
    """The motion's bone keys as arrays, each mapped to the model bone it drives.

    Matching compares raw cp932 bytes (a model name is cut to the 15-byte field as MMD cuts it).

    Returns:
        ``(keys, unmatched)``: keys with ``bone`` = -1 where no model bone matches, and the sorted
        distinct names of the motion's bones that the model lacks.
    """
    lookup: dict[bytes, int] = {}
    for i, name in enumerate(bone_names):
        lookup.setdefault(_field_bytes(name), i)
    raw = motion.bones["name"]
    uniq, inverse = np.unique(raw, return_inverse=True)
    mapped = np.array([lookup.get(bytes(u).split(b"\x00", 1)[0], -1) for u in uniq], dtype=np.int64)
    bone = mapped[inverse.ravel()] if len(raw) else np.zeros(0, np.int64)
    names = motion.bone_names()
    unmatched = sorted({names[i] for i in np.nonzero(bone < 0)[0].tolist()})
    keys = BoneKeys(
        bone=bone,
        frame=motion.bones["frame"].astype(np.int64),
        translation=motion.bones["position"].astype(np.float64),
        rotation=motion.bones["rotation"].astype(np.float64),
        curves=bone_curves(motion.bones),
    )
    return keys, unmatched


def camera_keys(motion: VmdMotion) -> CameraKeys:
    """The motion's camera keys as arrays (values as stored)."""
    c = motion.cameras
    return CameraKeys(
        frame=c["frame"].astype(np.int64), distance=c["distance"].astype(np.float64),
        target=c["target"].astype(np.float64), rotation=c["rotation"].astype(np.float64),
        fov=c["fov"].astype(np.float64), perspective=c["perspective"].copy(), curves=camera_curves(c),
    )


def ik_enabled(motion: VmdMotion, bone_names: list[str], n_frames: int, *, fps: float = MMD_FPS,
               first_frame: int = 0) -> np.ndarray:
    """(F, B) bool: whether each bone's IK is on at each output frame, from the VMD IK section.

    An IK key switches its bones from its frame on; before the first key every IK is on. Output
    frame i is frame ``first_frame + i`` of the timeline (VMD time ``(first_frame + i) · 30 / fps``).
    """
    times = sample_times(n_frames, fps, first_frame=first_frame)
    on = np.ones((n_frames, len(bone_names)), bool)
    if not motion.ik:
        return on
    lookup = {_field_bytes(n, 20): i for i, n in enumerate(bone_names)}
    for key in sorted(motion.ik, key=lambda k: k.frame):
        from_frame = times >= key.frame
        for raw, enabled in zip(key.bones["name"].tolist(), key.bones["enabled"].tolist(), strict=True):
            b = lookup.get(raw.split(b"\x00", 1)[0])
            if b is not None:
                on[from_frame, b] = bool(enabled)
    return on


# -- cameras -------------------------------------------------------------------------------------
@dataclass
class CameraTrack:
    """A sampled camera: raw key values per frame and the right-handed pose."""

    samples: CameraSamples
    pose: CameraPose


def sample_camera_track(
    motion: VmdMotion, *, fps: float = MMD_FPS, mode: str = "mmd", convention: str | None = None
) -> CameraTrack:
    """Sample a camera motion and compute its pose; ``convention`` defaults to the mode's own."""
    source = motion.source or "the motion"
    if len(motion.cameras) == 0:
        raise FormatError(f"{source}: the motion has no camera keys (is it a camera VMD?)")
    check_fps(fps)
    _check_finite(motion.cameras, ("distance", "target", "rotation"), source=source, what="camera key")
    check_vmd_frame(int(motion.cameras["frame"].max()), source=source)
    n = frame_count(int(motion.cameras["frame"].max()), fps)
    check_memory(n * 400.0, what=f"{source}: sampling {n} camera frames")
    samples = sample_camera(camera_keys(motion), fps=fps, mode=mode)  # type: ignore[arg-type]
    pose = mmd_camera_pose(samples.distance, samples.target, samples.rotation,
                           convention=(convention or mode))  # type: ignore[arg-type]
    return CameraTrack(samples=samples, pose=pose)


# -- the skeleton, prepared for evaluation -------------------------------------------------------
@dataclass
class _Link:
    bone: int
    limit_min: np.ndarray | None
    limit_max: np.ndarray | None
    order: str = "XZY"  # decomposition order of the limit check
    axis: int = -2  # -2: free, -1: fixed (never rotates), 0/1/2: single-axis solve
    path: list[int] = field(default_factory=list)  # bones below the link down to the effector, top-down


@dataclass
class _Solver:
    bone: int
    target: int
    iterations: int
    limit_angle: float
    links: list[_Link]
    affected: list[int] = field(default_factory=list)  # every bone below any link, in evaluation order


def _prepare_link(bone: int, lo: np.ndarray | None, hi: np.ndarray | None) -> _Link:
    if lo is None or hi is None:
        return _Link(bone, None, None)
    lo, hi = np.minimum(lo, hi).astype(np.float64), np.maximum(lo, hi).astype(np.float64)
    half = math.pi / 2
    if -half < lo[0] and hi[0] < half:
        order = "YXZ"
    elif -half < lo[1] and hi[1] < half:
        order = "ZYX"
    else:
        order = "XZY"
    nonzero = (lo != 0) | (hi != 0)
    if not nonzero.any():
        axis = -1
    elif nonzero.sum() == 1:
        axis = int(np.argmax(nonzero))
    else:
        axis = -2
    return _Link(bone, lo, hi, order, axis)


class _Skeleton:
    """Per-bone constants of a model in evaluation form (left-handed, float64)."""

    def __init__(self, model: MmdModel) -> None:
        sk = model.skeleton
        n = len(sk)
        self.n = n
        self.names = list(sk.names)
        self.parents = np.asarray(sk.parents, dtype=np.int64)
        bad = np.nonzero((self.parents < -1) | (self.parents >= n) | (self.parents == np.arange(n)))[0]
        if len(bad):
            b = int(bad[0])
            raise FormatError(f"model bone {b} ({self.names[b]!r}) has invalid parent {self.parents[b]}")
        self._check_cycles()
        self.rest = np.asarray(sk.positions, dtype=np.float64)
        par_rest = np.where(self.parents[:, None] >= 0, self.rest[np.maximum(self.parents, 0)], 0.0)
        self.rest_local = self.rest - par_rest
        self.order = self._evaluation_order(np.asarray(sk.layers), sk.after_physics)
        position = np.empty(n, np.int64)
        position[self.order] = np.arange(n)
        self.position_in_order = position
        self.append_parent = np.asarray(sk.append_parents, dtype=np.int64)
        self.append_ratio = np.asarray(sk.append_ratios, dtype=np.float64)
        has_parent = (self.append_parent >= 0) & (self.append_parent < n) & (self.append_parent != np.arange(n))
        self.append_rot = sk.append_rotate & has_parent
        self.append_trans = sk.append_translate & has_parent
        self.append_local = sk.append_local
        fixed = sk.has_flag("fixed_axis")
        axes = np.asarray(sk.fixed_axes, dtype=np.float64)
        norms = np.linalg.norm(axes, axis=1)
        self.fixed_axis = np.where((fixed & (norms > 0))[:, None], axes / np.maximum(norms, 1e-12)[:, None], 0.0)
        self.has_fixed_axis = fixed & (norms > 0)
        self.children: list[list[int]] = [[] for _ in range(n)]
        for b, p in enumerate(self.parents.tolist()):
            if p >= 0:
                self.children[p].append(b)
        self.solvers: dict[int, _Solver] = {}
        self.is_link = np.zeros(n, bool)
        for chain in sk.ik:
            if not (0 <= chain.bone < n and 0 <= chain.target < n):
                raise FormatError(f"IK chain of bone {chain.bone} has target {chain.target} outside the skeleton")
            links = []
            for link in chain.links:
                if not 0 <= link.bone < n:
                    raise FormatError(
                        f"IK chain of {self.names[chain.bone]!r} links bone {link.bone} outside the skeleton"
                    )
                lk = _prepare_link(link.bone, link.limit_min, link.limit_max)
                lk.path = self._path(link.bone, chain.target)
                links.append(lk)
                self.is_link[link.bone] = True
            below = np.unique(np.concatenate([self._descendants(lk.bone) for lk in links] or [np.zeros(0, np.int64)]))
            below = below[np.argsort(self.position_in_order[below], kind="stable")]
            self.solvers[chain.bone] = _Solver(chain.bone, chain.target, min(int(chain.loop_count), 256),
                                               float(chain.limit_angle), links, below.tolist())

    def _evaluation_order(self, layers: np.ndarray, after_physics: np.ndarray) -> np.ndarray:
        """MMD's transform order (after-physics last, then layer, then index), with every bone after its parent.

        A bone that the sort would place before its parent waits until the parent is done (MMD
        models normally never need this; PMD tip bones and some root orders do).
        """
        ranked = np.lexsort((np.arange(self.n), layers, after_physics.astype(np.int64))).tolist()
        done = np.zeros(self.n, bool)
        waiting: dict[int, list[int]] = {}
        order: list[int] = []
        for b in ranked:
            p = int(self.parents[b])
            if p >= 0 and not done[p]:
                waiting.setdefault(p, []).append(b)
                continue
            stack = [b]
            while stack:
                c = stack.pop()
                done[c] = True
                order.append(c)
                stack.extend(reversed(waiting.pop(c, [])))
        return np.array(order, dtype=np.int64)

    def _check_cycles(self) -> None:
        depth = np.zeros(self.n, np.int64)
        cur = self.parents.copy()
        for _ in range(self.n + 1):
            alive = cur >= 0
            if not alive.any():
                return
            depth += alive
            cur = np.where(alive, self.parents[np.maximum(cur, 0)], -1)
        b = int(np.argmax(cur >= 0))
        raise FormatError(f"model bone {b} ({self.names[b]!r}) is in a parent cycle")

    def _path(self, link: int, target: int) -> list[int]:
        """Bones from just below ``link`` down to ``target`` (empty when ``link`` is not above ``target``)."""
        out: list[int] = []
        b = target
        while b >= 0 and b != link:
            out.append(b)
            b = int(self.parents[b])
        return out[::-1] if b == link else []

    def _descendants(self, bone: int) -> np.ndarray:
        out: list[int] = []
        stack = list(self.children[bone])
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(self.children[b])
        out_arr = np.array(sorted(set(out)), dtype=np.int64)
        return out_arr[np.argsort(self.position_in_order[out_arr], kind="stable")] if len(out_arr) else out_arr


# -- evaluation ----------------------------------------------------------------------------------
def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return quaternion_multiply(a, b)


def _axis_quat(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    return axis_angle_to_quaternion(axis * angle[..., None])


def _elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    v = np.zeros((*angle.shape, 3))
    v[..., axis] = 1.0
    return _axis_quat(v, angle)


def _limit(angle: np.ndarray, lo: float, hi: float, use_axis: bool) -> np.ndarray:
    """MMD's angle limit: out-of-range angles are reflected into range while ``use_axis``, else clamped."""
    below = 2.0 * lo - angle
    above = 2.0 * hi - angle
    out = np.where(angle < lo, np.where((below <= hi) & use_axis, below, lo), angle)
    return np.where(angle > hi, np.where((above >= lo) & use_axis, above, hi), out)


class _State:
    """Animation state of all frames being evaluated (left-handed), bone-major: arrays are (B, F, ...)."""

    def __init__(self, sk: _Skeleton, anim_q: np.ndarray, anim_t: np.ndarray) -> None:
        n, f = anim_q.shape[:2]
        self.sk = sk
        self.anim_q = anim_q
        self.anim_t = anim_t
        self.app_q = np.broadcast_to(_IDENTITY_Q, (n, f, 4)).copy()
        self.app_t = np.zeros((n, f, 3))
        self.ik_q = np.broadcast_to(_IDENTITY_Q, (n, f, 4)).copy()
        self.local_q = np.broadcast_to(_IDENTITY_Q, (n, f, 4)).copy()
        self.local_t = np.zeros((n, f, 3))
        self.world_q = np.broadcast_to(_IDENTITY_Q, (n, f, 4)).copy()  # world rotations as quaternions
        self.world_p = np.broadcast_to(sk.rest[:, None, :], (n, f, 3)).copy()

    def _place(self, b: int, fi: np.ndarray | slice, q: np.ndarray, t: np.ndarray) -> None:
        local_p = self.sk.rest_local[b] + t
        p = self.sk.parents[b]
        if p >= 0:
            pq = self.world_q[p, fi]
            self.world_q[b, fi] = _qmul(pq, q)
            self.world_p[b, fi] = quaternion_apply(pq, local_p) + self.world_p[p, fi]
        else:
            self.world_q[b, fi] = q
            self.world_p[b, fi] = local_p

    def update(self, b: int, fi: np.ndarray | slice) -> None:
        """Append, local and world transform of bone ``b`` on frames ``fi``."""
        sk = self.sk
        q = self.anim_q[b, fi]
        t = self.anim_t[b, fi]
        src_bone = sk.append_parent[b]
        if sk.append_rot[b]:
            if sk.append_local[b]:
                src = self.world_q[src_bone, fi]
            else:
                src = self.app_q[src_bone, fi] if sk.append_rot[src_bone] else self.anim_q[src_bone, fi]
                if sk.is_link[src_bone]:
                    src = _qmul(self.ik_q[src_bone, fi], src)
            ratio = sk.append_ratio[b]
            if ratio != 1.0:
                src = quaternion_slerp(np.broadcast_to(_IDENTITY_Q, src.shape), src, ratio)
            q = _qmul(q, src)
            self.app_q[b, fi] = q
        if sk.append_trans[b]:
            if sk.append_local[b]:
                src = self.world_p[src_bone, fi] - sk.rest[src_bone]
            else:
                src = self.app_t[src_bone, fi] if sk.append_trans[src_bone] else self.anim_t[src_bone, fi]
            t = src * sk.append_ratio[b] + t
            self.app_t[b, fi] = t
        if sk.is_link[b]:
            self.local_q[b, fi] = q
            self.local_t[b, fi] = t
            q = _qmul(self.ik_q[b, fi], q)
        self._place(b, fi, q, t)

    def update_link(self, link: _Link, fi: np.ndarray | slice) -> None:
        """Re-place an IK link from its stored local values and IK rotation, then the bones down to the effector.

        Other bones below the link do not influence the solve; :meth:`solve` updates them once at the end.
        """
        b = link.bone
        self._place(b, fi, _qmul(self.ik_q[b, fi], self.local_q[b, fi]), self.local_t[b, fi])
        for d in link.path:
            self.update(d, fi)

    # -- IK --------------------------------------------------------------------------------------
    # Frame selections are ``slice(None)`` (every frame: views, no copies) or index arrays.
    def _count(self, fi: np.ndarray | slice) -> int:
        return self.anim_q.shape[1] if isinstance(fi, slice) else len(fi)

    def _narrow(self, fi: np.ndarray | slice, keep: np.ndarray) -> np.ndarray | slice:
        if keep.all():
            return fi
        base = np.arange(self.anim_q.shape[1]) if isinstance(fi, slice) else fi
        return base[keep]

    def solve(self, solver: _Solver, fi: np.ndarray | slice) -> None:
        """CCD IK of one solver on frames ``fi`` (babylon-mmd's reproduction of MMD's solver)."""
        if not solver.links or self._count(fi) == 0:
            return
        for link in solver.links:
            self.ik_q[link.bone, fi] = _IDENTITY_Q
        self._iterate(solver, fi)
        for b in solver.affected:  # everything below the links, once, in evaluation order
            self.update(b, fi)

    def _still_open(self, solver: _Solver, fi: np.ndarray | slice, goal: np.ndarray
                    ) -> tuple[np.ndarray | slice, np.ndarray]:
        active = np.sum((goal - self.world_p[solver.target, fi]) ** 2, axis=-1) >= _IK_DONE_SQ
        return self._narrow(fi, active), (goal if active.all() else goal[active])

    def _iterate(self, solver: _Solver, fi: np.ndarray | slice) -> None:
        goal = self.world_p[solver.bone, fi].copy()
        self.update(solver.target, fi)
        fi, goal = self._still_open(solver, fi, goal)
        for link in reversed(solver.links):
            self.update(link.bone, fi)
        self.update(solver.target, fi)
        fi, goal = self._still_open(solver, fi, goal)
        half = solver.iterations >> 1
        for it in range(solver.iterations):
            if self._count(fi) == 0:
                return
            for k, link in enumerate(solver.links):
                if link.axis != -1:
                    self._solve_link(solver, k, link, fi, goal, use_axis=it < half)
            fi, goal = self._still_open(solver, fi, goal)

    def _solve_link(self, solver: _Solver, k: int, link: _Link, fi: np.ndarray | slice, goal: np.ndarray,
                    *, use_axis: bool) -> None:
        b = link.bone
        pos = self.world_p[b, fi]
        effector = self.world_p[solver.target, fi]
        to_effector = _normalize(pos - effector)
        to_goal = _normalize(pos - goal)
        axis = np.cross(to_effector, to_goal)
        moving = np.sum(axis * axis, axis=-1) >= _PARALLEL_SQ
        if not moving.any():
            return
        if not moving.all():
            fi, axis = self._narrow(fi, moving), axis[moving]
            to_effector, to_goal = to_effector[moving], to_goal[moving]
        n = self._count(fi)
        p = self.sk.parents[b]
        parent_q = self.world_q[p, fi] if p >= 0 else np.broadcast_to(_IDENTITY_Q, (n, 4))
        if link.limit_min is not None and use_axis and link.axis >= 0:
            unit = np.zeros(3)
            unit[link.axis] = 1.0
            dot = np.sum(axis * quaternion_apply(parent_q, np.broadcast_to(unit, (n, 3))), axis=-1)
            axis = np.zeros((n, 3))
            axis[:, link.axis] = np.where(dot >= 0, 1.0, -1.0)
        else:
            axis = _normalize(quaternion_apply(quaternion_conjugate(parent_q), axis))  # into the parent's frame
        cos = np.clip(np.sum(to_effector * to_goal, axis=-1), -1.0, 1.0)
        angle = np.minimum(solver.limit_angle * (k + 1), np.arccos(cos))
        ik_q = _qmul(_axis_quat(axis, angle), self.ik_q[b, fi])
        if link.limit_min is not None:
            local_q = self.local_q[b, fi]
            m = quaternion_to_matrix(_qmul(ik_q, local_q))
            ik_q = _qmul(self._limited(m, link, use_axis), quaternion_invert(local_q))
        self.ik_q[b, fi] = ik_q
        self.update_link(link, fi)

    @staticmethod
    def _limited(m: np.ndarray, link: _Link, use_axis: bool) -> np.ndarray:
        """Decompose a link's rotation in its limit order, limit each angle, rebuild the quaternion."""
        lo, hi = link.limit_min, link.limit_max
        assert lo is not None and hi is not None
        if link.order == "YXZ":
            rx = np.clip(np.arcsin(np.clip(-m[:, 1, 2], -1, 1)), -_EULER_LIMIT, _EULER_LIMIT)
            ry = np.arctan2(m[:, 0, 2], m[:, 2, 2])
            rz = np.arctan2(m[:, 1, 0], m[:, 1, 1])
        elif link.order == "ZYX":
            ry = np.clip(np.arcsin(np.clip(-m[:, 2, 0], -1, 1)), -_EULER_LIMIT, _EULER_LIMIT)
            rx = np.arctan2(m[:, 2, 1], m[:, 2, 2])
            rz = np.arctan2(m[:, 1, 0], m[:, 0, 0])
        else:  # XZY
            rz = np.clip(np.arcsin(np.clip(-m[:, 0, 1], -1, 1)), -_EULER_LIMIT, _EULER_LIMIT)
            rx = np.arctan2(m[:, 2, 1], m[:, 1, 1])
            ry = np.arctan2(m[:, 0, 2], m[:, 0, 0])
        rx = _limit(rx, lo[0], hi[0], use_axis)
        ry = _limit(ry, lo[1], hi[1], use_axis)
        rz = _limit(rz, lo[2], hi[2], use_axis)
        qx, qy, qz = _elementary(0, rx), _elementary(1, ry), _elementary(2, rz)
        if link.order == "YXZ":
            return _qmul(_qmul(qy, qx), qz)
        if link.order == "ZYX":
            return _qmul(_qmul(qz, qy), qx)
        return _qmul(_qmul(qx, qz), qy)


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _project_fixed_axes(q: np.ndarray, sk: _Skeleton) -> np.ndarray:
    """Keep only the rotation about each fixed-axis bone's axis (MMD's twist-bone rule)."""
    idx = np.nonzero(sk.has_fixed_axis)[0]
    if len(idx) == 0:
        return q
    axis = sk.fixed_axis[idx]  # (n, 3)
    aa = quaternion_to_axis_angle(q[:, idx])  # (F, n, 3)
    angle = np.linalg.norm(aa, axis=-1)
    sign = np.where(np.sum(aa * axis, axis=-1) < 0, -1.0, 1.0)
    out = q.copy()
    out[:, idx] = axis_angle_to_quaternion(axis * (angle * sign)[..., None])
    return out


# -- the public bake -----------------------------------------------------------------------------
@dataclass
class BakedMotion:
    """A motion played on a model: per-frame world transforms, right-handed, MMD units.

    Attributes:
        fps: frame rate; frame f is VMD time f · 30 / fps.
        bone_names: (B,) model bone names.
        world: (F, B, 4, 4) float32 bone world matrices (column vectors, right-handed).
        positions: (F, B, 3) float32 bone world positions (right-handed).
        unmatched_bones: names of bones the motion keys but the model lacks.
        first_frame: the timeline frame of row 0 (a window baked from ``first_frame`` on; 0 for a whole bake).
    """

    fps: float
    bone_names: list[str]
    world: np.ndarray
    positions: np.ndarray
    unmatched_bones: list[str]
    first_frame: int = 0

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def _check_finite(keys: np.ndarray, fields: tuple[str, ...], *, source: str, what: str) -> None:
    """Refuse keys holding NaN or infinite values (they would play as NaN poses or eyes)."""
    for name in fields:
        values = np.asarray(keys[name], np.float64).reshape(len(keys), -1)
        bad = ~np.isfinite(values).all(axis=1)
        if bad.any():
            i = int(np.argmax(bad))
            raise FormatError(f"{source}: {what} {i} (frame {int(keys['frame'][i])}): {name} is not a finite "
                              f"number ({values[i].tolist()})")


def warn_unmatched_bones(baked: BakedMotion, motion: object) -> None:
    """One warning line when keyed bones of the dance are not in the model (they do not move it)."""
    missing = list(baked.unmatched_bones)
    if missing:
        shown = ", ".join(missing[:8]) + (", …" if len(missing) > 8 else "")
        warnings.warn(f"{motion}: {len(missing)} keyed bones are not in the model and do not move it ({shown})",
                      stacklevel=2)


def _last_played_key(keys: BoneKeys) -> int:
    matched = keys.bone >= 0
    return int(keys.frame[matched].max()) if matched.any() else 0


def played_frames(model: MmdModel, motion: VmdMotion, *, fps: float = MMD_FPS) -> int:
    """Output frames of a whole bake of ``motion`` on ``model`` (VMD frames 0..the last key of a bone the model has).

    What :func:`bake_motion` plays by default; it costs no playback, so a caller can bake a window of it.

    Raises:
        ConfigError: bad ``fps``, or a key past :data:`choreocam.core.limits.MAX_VMD_FRAME`.
    """
    check_fps(fps)
    if len(motion.bones):
        check_vmd_frame(int(motion.bones["frame"].max()), source=motion.source or "the motion")
    keys, _ = bone_keys_for_model(motion, list(model.skeleton.names))
    return frame_count(_last_played_key(keys), fps)


def bake_motion(
    model: MmdModel,
    motion: VmdMotion,
    *,
    fps: float = MMD_FPS,
    n_frames: int | None = None,
    ik: bool = True,
    first_frame: int = 0,
) -> BakedMotion:
    """Evaluate ``motion`` on ``model`` for every output frame (see the module docstring).

    Args:
        model: the skeleton to drive (PMD or PMX, :func:`choreocam.formats.model.read_model`).
        motion: a motion VMD.
        fps: output frame rate.
        n_frames: output frames; default covers VMD frames 0..the last bone key (:func:`played_frames`),
            from ``first_frame`` on (none when it is past the last key).
        ik: solve IK (on by default; the VMD IK section can still switch single bones off).
        first_frame: bake a window: output frame i is frame ``first_frame + i`` of the timeline (VMD time
            ``(first_frame + i) · 30 / fps``), equal to that frame of a whole bake; memory and time are those
            of the window only.

    Raises:
        FormatError: the model's skeleton is inconsistent (bad parents, cycles, IK outside it).
        ConfigError: bad ``fps``, ``n_frames`` or ``first_frame``, or a window over the memory budget.
    """
    source = motion.source or "the motion"
    check_fps(fps)
    first_frame = check_first_frame(first_frame, fps)
    if len(motion.bones):
        _check_finite(motion.bones, ("position", "rotation"), source=source, what="bone key")
        check_vmd_frame(int(motion.bones["frame"].max()), source=source)
    sk = _Skeleton(model)
    keys, unmatched = bone_keys_for_model(motion, sk.names)
    if n_frames is None:
        n_frames = max(0, frame_count(_last_played_key(keys), fps) - first_frame)
    if isinstance(n_frames, bool) or int(n_frames) != n_frames or n_frames < 0:
        raise ConfigError(f"n_frames must be a whole number >= 0, got {n_frames!r}")
    n_frames = int(n_frames)
    # the working set: sampled keys, IK state and the float64 world matrices before the float32 copies
    check_memory(n_frames * sk.n * _BYTES_PER_BONE_FRAME, what=f"{source}: playing {n_frames} frames × {sk.n} bones")
    samples = sample_bones(keys, sk.n, fps=fps, n_frames=n_frames, first_frame=first_frame)
    anim_q = np.ascontiguousarray(np.swapaxes(_project_fixed_axes(samples.rotation, sk), 0, 1))
    state = _State(sk, anim_q, np.ascontiguousarray(np.swapaxes(samples.translation, 0, 1)))
    enabled = (ik_enabled(motion, sk.names, n_frames, fps=fps, first_frame=first_frame) if ik
               else np.zeros((n_frames, sk.n), bool))
    every = slice(None)
    for b in sk.order.tolist():
        state.update(b, every)
        solver = sk.solvers.get(b)
        if solver is not None:
            on = enabled[:, b]
            state.solve(solver, every if on.all() else np.nonzero(on)[0])
    world = np.zeros((n_frames, sk.n, 4, 4))
    world[..., :3, :3] = quaternion_to_matrix(np.swapaxes(state.world_q, 0, 1))
    world[..., :3, 3] = np.swapaxes(state.world_p, 0, 1)
    world[..., 3, 3] = 1.0
    world = mmd_to_rh_matrix(world)
    return BakedMotion(fps=float(fps), bone_names=sk.names, world=world.astype(np.float32),
                       positions=np.ascontiguousarray(world[..., :3, 3]).astype(np.float32),
                       unmatched_bones=unmatched, first_frame=first_frame)


# -- the 60 DCM joints ---------------------------------------------------------------------------
#: How a DCM joint the model lacks is placed: ("lerp", a, b, t) = a + t·(b − a), or ("copy", a).
#: Tried in order; the first rule whose bones exist wins. Otherwise the nearest existing DCM
#: ancestor (DCM parent table) is copied.
DCM_FALLBACKS: dict[str, list[tuple]] = {
    "上半身2": [("lerp", "上半身", "首", 0.35)],
    "両目": [("lerp", "左目", "右目", 0.5), ("copy", "頭")],
    "左目": [("copy", "両目"), ("copy", "頭")],
    "右目": [("copy", "両目"), ("copy", "頭")],
    **{f"{s}肩P": [("copy", f"{s}肩")] for s in "左右"},
    **{f"{s}腕捩": [("lerp", f"{s}腕", f"{s}ひじ", 0.5)] for s in "左右"},
    **{f"{s}手捩": [("lerp", f"{s}ひじ", f"{s}手首", 0.5)] for s in "左右"},
    **{f"{s}親指０": [("lerp", f"{s}手首", f"{s}親指１", 0.5)] for s in "左右"},
    **{f"{s}つま先": [("copy", f"{s}つま先ＩＫ"), ("copy", f"{s}足首")] for s in "左右"},
}


def dcm_joint_positions(baked: BakedMotion, *, warn: bool = True) -> np.ndarray:
    """(F, 60, 3) float32 positions of the DCM joints (order and names of ``DCM_JOINTS``), right-handed.

    Joints the model lacks are placed by :data:`DCM_FALLBACKS` (then the nearest existing DCM
    ancestor); with ``warn`` one warning lists them.

    Raises:
        FormatError: a joint has no usable fallback (the model lacks 下半身 or 上半身, for example).
    """
    index = {n: i for i, n in enumerate(baked.bone_names)}
    pos = baked.positions
    out = np.zeros((pos.shape[0], len(DCM_JOINTS), 3), np.float32)
    done: dict[str, np.ndarray] = {}
    missing: list[str] = []

    def get(name: str) -> np.ndarray | None:
        if name in done:
            return done[name]
        if name in index:
            return pos[:, index[name]]
        return None

    for j, name in enumerate(DCM_JOINTS):
        value = get(name)
        if value is None:
            missing.append(name)
            for rule in DCM_FALLBACKS.get(name, []):
                if rule[0] == "copy" and get(rule[1]) is not None:
                    value = get(rule[1])
                    break
                if rule[0] == "lerp" and get(rule[1]) is not None and get(rule[2]) is not None:
                    a, b = get(rule[1]), get(rule[2])
                    value = a + rule[3] * (b - a)
                    break
            p = DCM_PARENTS[j]
            while value is None and p >= 0:
                value = done.get(DCM_JOINTS[p])
                p = DCM_PARENTS[p]
            if value is None:
                raise FormatError(f"the model has no bone {name!r} (a DCM joint) and nothing to place it from")
        done[name] = value
        out[:, j] = value
    if missing and warn:
        warnings.warn(f"the model lacks {len(missing)} of the 60 DCM joints, placed by fallbacks: "
                      f"{', '.join(missing)}", stacklevel=2)
    return out

