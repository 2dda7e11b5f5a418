"""The library dancer: a dance for any song assembled from the real motion of a :class:`MotionLibrary`.

:func:`library_dance` takes the music as plain arrays (beats, downbeats, sections with an energy each, as
:func:`choreocam.pipelines.film.analyse_song` and :func:`choreocam.synth.music.generate_song` give them) and
returns a :class:`LibraryDance` on the SMPL skeleton (the frame of :mod:`choreocam.synth.smpl_dance`).

How (deterministic for a seed):

1. **Beat grid.** The song's beats, extended before the first and after the last by the median beat period
   at that end, so the dance covers the whole song. Bars are four beats from the first downbeat.
2. **Path** through the library's bar graph, one decision per bar. A clip is a run of one to
   ``max_run_bars`` consecutive bars of one source (its length drawn per clip; a section change of the
   song always starts a new clip). At the end of a clip the next bar is drawn (softmax, temperature
   ``temperature``) among the graph's successors of the bar just played, by
   ``transition cost + 2·|energy rank − target| + 3·|log(tempo ratio)| + 2·max(0, distance from centre − 0.75 m)``
   (the graph's successors and the bars of the same genre nearest in pose among those within 8 % of the
   song's tempo),
   where the target rank follows the section's energy and ``intensity``; bars played in the last
   ``no_repeat_bars`` bars, bars of another genre (with ``genre`` set) and bars of sequences that end
   too soon are left out (when nothing is left, every bar of the genre is a candidate).
3. **Time warp.** A music beat ``i`` inside clip ``c`` reads the library at sample
   ``first_c + (i − i0_c) · samples_per_beat``, beat positions in between linearly: every motion beat of the
   source lands on a beat of the song. Samples are read with Catmull-Rom splines (quaternions, renormalised).
4. **Transitions**: around each clip boundary both clips are played on (the previous past its end, the
   next from before its start) and cross-faded over ``blend_s`` seconds (at most one beat): rotations by
   slerp, the root linearly. Each clip's floor position is offset so its pelvis starts where the previous
   clip's pelvis is (the facing is kept: the sources face the audience); it travels as its source does.
5. **Feet**: a foot planted (library contact bits) during a cross-fade is held where it was planted by a
   two-bone leg IK (knee in its own plane, ankle keeping its world rotation), released over a few frames.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_quaternion,
    quaternion_slerp,
    quaternion_to_axis_angle,
    quaternion_to_matrix,
)
from choreocam.geometry.skeletons import SMPL_PARENTS
from choreocam.geometry.smpl import SMPL_N_JOINTS, smpl_forward_kinematics
from choreocam.synth.motion_library import BAR_BEATS, MotionLibrary

__all__ = ["LibraryClip", "LibraryDance", "LibraryDancerOptions", "library_dance"]

_LEGS = ((1, 4, 7), (2, 5, 8))  # (hip, knee, ankle) left, right


@dataclass(frozen=True)
class LibraryDancerOptions:
    """The library dancer's knobs.

    Attributes:
        genre: an AIST++ genre code of the library (``"PO"``), or None: any (the start by tempo fit, then the
            graph keeps to the genre it started in).
        intensity: 0 (calm bars) .. 1 (the most energetic bars); 0.5 follows the song's energy.
        seed: seed of the path.
        fps: output frame rate.
        max_run_bars: longest clip, bars (clips are 1..max_run_bars bars).
        no_repeat_bars: a library bar is not played again within this many bars.
        blend_s: cross-fade length at a transition, seconds (at most one beat).
        temperature: softness of the choice among candidates (0.05: nearly always the best).
        plant_feet: hold planted feet during cross-fades with leg IK.
    """

    genre: str | None = None
    intensity: float = 0.5
    seed: int = 0
    fps: float = 30.0
    max_run_bars: int = 4
    no_repeat_bars: int = 16
    blend_s: float = 0.3
    temperature: float = 0.3
    plant_feet: bool = True

    def __post_init__(self) -> None:
        def real(name: str, lo: float, hi: float) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (lo <= float(v) <= hi):
                raise ConfigError(f"{name} must be a number in [{lo:g}, {hi:g}], got {v!r}")

        real("intensity", 0.0, 1.0)
        real("fps", 1.0, 240.0)
        real("blend_s", 0.0, 2.0)
        real("temperature", 0.01, 10.0)
        for name, lo in (("seed", 0), ("max_run_bars", 1), ("no_repeat_bars", 0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < lo:
                raise ConfigError(f"{name} must be an integer >= {lo}, got {v!r}")
        if self.genre is not None and not isinstance(self.genre, str):
            raise ConfigError(f"genre must be a genre code or None, got {self.genre!r}")


@dataclass(frozen=True)
class LibraryClip:
    """One clip of a :class:`LibraryDance`: output frames ``[start_frame, end_frame)``, from ``bars`` bars of
    ``sequence`` starting at its bar ``first_bar`` (library bar index ``library_bar``)."""

    start_frame: int
    end_frame: int
    sequence: str
    genre: str
    library_bar: int
    first_bar: int
    bars: int
    transition_cost: float


@dataclass(frozen=True, eq=False)
class LibraryDance:
    """A dance assembled from a motion library (SMPL skeleton; usable wherever an ``SmplFrames`` is).

    Attributes:
        poses: float64 ``(F, 24, 3)`` local axis-angle rotations.
        trans: float64 ``(F, 3)`` pelvis position, metres, y up, floor at 0.
        contacts: bool ``(F, 2)`` left / right foot planted (the library's contact bits).
        fps: frame rate.
        genre: the genre code(s) played, ``"+"``-joined.
        clips: the clips in time order.
        beat_frames: int ``(n,)`` the frame nearest to each song beat inside the dance.
        transition_frames: int ``(n,)`` the frames where one clip hands over to the next.
    """

    poses: np.ndarray
    trans: np.ndarray
    contacts: np.ndarray
    fps: float
    genre: str
    clips: tuple[LibraryClip, ...]
    beat_frames: np.ndarray
    transition_frames: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.poses.shape[0])

    @property
    def rotations(self) -> np.ndarray:
        """float64 ``(F, 24, 3, 3)`` local rotation matrices."""
        return np.asarray(axis_angle_to_matrix(self.poses))

    @property
    def translation(self) -> np.ndarray:
        return self.trans

    @property
    def up(self) -> str:
        return "y"

    @property
    def smpl_poses(self) -> np.ndarray:
        return self.poses.reshape(self.n_frames, 3 * SMPL_N_JOINTS)

    def joints(self) -> np.ndarray:
        """float64 ``(F, 24, 3)`` world joint positions (EDGE's forward kinematics)."""
        return np.asarray(smpl_forward_kinematics(self.poses, self.trans))


# -- music -----------------------------------------------------------------------------------------------------
def _grid(beat_times: Any, duration: float) -> np.ndarray:
    b = np.asarray(beat_times, np.float64).reshape(-1)
    if not np.isfinite(b).all():
        raise ConfigError("beat_times must be finite")
    b = np.unique(b[(b >= 0) & (b <= duration)])
    if b.size < 2:
        raise ConfigError(f"the song has {b.size} beat(s) inside its {duration:.2f} s; the dancer needs at least 2 "
                          f"(is it silent, or without a beat?)")
    d = np.diff(b)
    if d.min() < 0.15:
        b = b[np.concatenate([[True], d >= 0.15])]  # faster than 400 BPM: keep the first of two close beats
    head = float(np.median(np.diff(b[:9])))
    tail = float(np.median(np.diff(b[-9:])))
    pre = b[0] - head * np.arange(int(math.ceil(b[0] / head)) + 1, 0, -1)
    post = b[-1] + tail * np.arange(1, int(math.ceil((duration - b[-1]) / tail)) + 2)
    return np.concatenate([pre, b, post])


def _first_downbeat(grid: np.ndarray, downbeat_times: Any) -> int:
    d = np.asarray(downbeat_times if downbeat_times is not None else [], np.float64).reshape(-1)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return 0
    return int(np.argmin(np.abs(grid - d.min())))


def _section_energy(sections: Any, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per time: the section's energy (0..1, 0.5 without sections) and its index."""
    if sections is None or len(sections) == 0:
        return np.full(times.size, 0.5), np.zeros(times.size, np.int64)
    s = np.asarray(sections, np.float64)
    if s.ndim != 2 or s.shape[1] != 3 or not np.isfinite(s).all():
        raise ConfigError("sections must be (start s, end s, energy) triples")
    idx = np.clip(np.searchsorted(s[:, 0], times, side="right") - 1, 0, len(s) - 1)
    return np.clip(s[idx, 2], 0.0, 1.0), idx


# -- path ------------------------------------------------------------------------------------------------------
@dataclass
class _Plan:
    i0: list[int]  # first music beat of each clip
    bar: list[int]  # library bar it starts with
    bars: list[int]
    cost: list[float]
    offset: list[np.ndarray]  # (2,) xz offset world − source


def _plan(lib: MotionLibrary, grid: np.ndarray, first_db: int, sections: Any, opt: LibraryDancerOptions,
          genre: int | None) -> _Plan:
    rng = np.random.default_rng(int(opt.seed))
    spb, bar_len = lib.samples_per_beat, lib.bar_samples
    n_beats = grid.size
    starts = list(range(first_db % BAR_BEATS - BAR_BEATS if first_db % BAR_BEATS else 0, n_beats - 1, BAR_BEATS))
    slot_t = grid[np.clip(starts, 0, n_beats - 1)]
    energy, section = _section_energy(sections, slot_t)
    target = np.clip(0.5 + 0.8 * (energy - 0.5) + 0.8 * (opt.intensity - 0.5), 0.03, 0.97)
    period = np.diff(grid)
    slot_bpm = 60.0 / period[np.clip(np.asarray(starts) + 1, 0, period.size - 1)]
    seq_end = np.array([s.start + s.length for s in lib.sequences])
    bar_seq_end = seq_end[lib.bar_seq]
    trans_xz = lib.trans[:, [0, 2]].astype(np.float64)
    allowed = np.ones(lib.n_bars, bool) if genre is None else lib.bar_genre == genre
    # room after a bar for the cross-fade (half a beat past its end)
    allowed &= lib.bar_sample + bar_len + spb // 2 < bar_seq_end
    if not allowed.any():
        raise ConfigError("the motion library has no bar of that genre long enough to play")
    start_feat = lib.bar_start_feature.astype(np.float32)
    recent: list[int] = []
    plan = _Plan([], [], [], [], [])
    cur, run_left = -1, 0
    for k, i0 in enumerate(starts):
        nxt = int(lib.bar_successor[cur]) if cur >= 0 else -1
        new_section = k > 0 and section[k] != section[k - 1]
        if cur >= 0 and run_left > 0 and not new_section and nxt >= 0 and allowed[nxt] and nxt not in recent:
            cur, run_left = nxt, run_left - 1
            plan.bars[-1] += 1
        else:
            if cur >= 0:
                cand = lib.graph_next[cur]
                cost = lib.graph_cost[cur].astype(np.float64)
                ok = (cand >= 0) & allowed[np.maximum(cand, 0)] & ~np.isin(cand, recent)
                cand, cost = cand[ok].astype(np.int64), cost[ok]
                # and the nearest bars at the song's tempo (the graph knows no tempo)
                near = np.flatnonzero(allowed & (lib.bar_genre == lib.bar_genre[cur])
                                      & (np.abs(np.log(slot_bpm[k] / lib.bar_bpm)) < 0.08))
                near = near[~np.isin(near, recent) & ~np.isin(near, cand)]
                if near.size:
                    d = start_feat[near] - lib.bar_end_feature[cur].astype(np.float32)
                    c2 = (d * d).mean(axis=1).astype(np.float64)
                    best = np.argsort(c2, kind="stable")[: lib.graph_next.shape[1]]
                    cand, cost = np.concatenate([cand, near[best]]), np.concatenate([cost, c2[best]])
                here = trans_xz[lib.bar_sample[cur] + bar_len] + plan.offset[-1]
            else:
                cand, cost = np.zeros(0, np.int64), np.zeros(0)
                here = np.zeros(2)
            if cand.size == 0:  # the start, or no candidate left: any allowed bar
                cand = np.flatnonzero(allowed & ~np.isin(np.arange(lib.n_bars), recent))
                if cand.size == 0:
                    cand = np.flatnonzero(allowed)
                if cur >= 0:
                    d = start_feat[cand] - lib.bar_end_feature[cur].astype(np.float32)
                    cost = (d * d).mean(axis=1).astype(np.float64)
                else:
                    cost = np.zeros(cand.size)
            offset = here - trans_xz[lib.bar_sample[cand]]
            end_world = trans_xz[lib.bar_sample[cand] + bar_len] + offset
            score = (cost + 2.0 * np.abs(lib.bar_rank[cand] - target[k])
                     + 3.0 * np.abs(np.log(slot_bpm[k] / lib.bar_bpm[cand]))
                     + 2.0 * np.maximum(0.0, np.linalg.norm(end_world, axis=1) - 0.75))
            if cur < 0:
                offset = -trans_xz[lib.bar_sample[cand]]
            p = np.exp(-(score - score.min()) / float(opt.temperature))
            pick = int(rng.choice(cand.size, p=p / p.sum()))
            plan.i0.append(i0)
            plan.bar.append(int(cand[pick]))
            plan.bars.append(1)
            plan.cost.append(float(cost[pick]))
            plan.offset.append(offset[pick])
            cur = int(cand[pick])
            run_left = int(rng.integers(0, opt.max_run_bars))  # bars still to play after this one
        recent.append(cur)
        if len(recent) > opt.no_repeat_bars:
            recent.pop(0)
    return plan


# -- sampling --------------------------------------------------------------------------------------------------
def _read(lib: MotionLibrary, pos: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                           np.ndarray]:
    """Quaternions ``(n, 24, 4)``, translations ``(n, 3)`` and contact bits at fractional sample positions,
    Catmull-Rom, indices clamped to ``[lo, hi]`` (each position's sequence)."""
    pos = np.clip(pos, lo, hi)
    i = np.floor(pos).astype(np.int64)
    f = (pos - i)[:, None]
    idx = [np.clip(i + d, lo, hi).astype(np.int64) for d in (-1, 0, 1, 2)]
    q = lib.quaternions

    def cr(p0: np.ndarray, p1: np.ndarray, p2: np.ndarray, p3: np.ndarray, t: np.ndarray) -> np.ndarray:
        return 0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t ** 2
                      + (3 * p1 - p0 - 3 * p2 + p3) * t ** 3)

    qs = cr(*(q[j].astype(np.float64) for j in idx), f[:, :, None])
    qs /= np.linalg.norm(qs, axis=-1, keepdims=True)
    tr = cr(*(lib.trans[j].astype(np.float64) for j in idx), f)
    contacts = lib.contacts[np.clip(np.rint(pos), lo, hi).astype(np.int64)]
    return qs, tr, contacts


def _rodrigues_align(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` the smallest rotations taking unit vectors ``u`` to ``v``."""
    k = np.cross(u, v)
    c = np.sum(u * v, axis=-1)
    kx = np.zeros(u.shape[:-1] + (3, 3))
    kx[..., 0, 1], kx[..., 0, 2] = -k[..., 2], k[..., 1]
    kx[..., 1, 0], kx[..., 1, 2] = k[..., 2], -k[..., 0]
    kx[..., 2, 0], kx[..., 2, 1] = -k[..., 1], k[..., 0]
    return np.eye(3) + kx + kx @ kx / np.maximum(1.0 + c, 1e-9)[..., None, None]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _leg_ik(rot: np.ndarray, trans: np.ndarray, frames: np.ndarray, side: int, target: np.ndarray) -> None:
    """Turn hip and knee (in place, ``rot`` local matrices ``(F, 24, 3, 3)``) on ``frames`` so the ankle reaches
    ``target`` ``(n, 3)``: the knee stays in the plane of hip, knee and ankle, the ankle keeps its world rotation."""
    hip, knee, ankle = _LEGS[side]
    r = rot[frames]
    world = [r[:, 0]]
    for j in range(1, SMPL_N_JOINTS):
        world.append(world[SMPL_PARENTS[j]] @ r[:, j])
    pos = np.asarray(smpl_forward_kinematics(r, trans[frames], rotation_format="matrix"))
    h, kn, an = pos[:, hip], pos[:, knee], pos[:, ankle]
    a = np.linalg.norm(kn - h, axis=-1)
    b = np.linalg.norm(an - kn, axis=-1)
    to = target - h
    d = np.clip(np.linalg.norm(to, axis=-1), np.abs(a - b) + 1e-4, a + b - 1e-4)
    e = _unit(to)
    n = np.cross(kn - h, an - h)
    straight = np.linalg.norm(n, axis=-1) < 1e-8
    n[straight] = (world[hip][straight] @ np.array([1.0, 0.0, 0.0]))
    n = _unit(n)
    u = np.cross(e, n)
    u = _unit(u - np.sum(u * e, axis=-1, keepdims=True) * e)
    cos_a = np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)
    k_new = h + a[:, None] * (cos_a[:, None] * e + np.sqrt(1 - cos_a ** 2)[:, None] * u)
    r1 = _rodrigues_align(_unit(kn - h), _unit(k_new - h))
    w_hip = r1 @ world[hip]
    shin_old = _unit(np.einsum("nij,nj->ni", r1, an - kn))
    a_new = h + d[:, None] * e
    r2 = _rodrigues_align(shin_old, _unit(a_new - k_new))
    w_knee = r2 @ r1 @ world[knee]
    parent = world[SMPL_PARENTS[hip]]
    r[:, hip] = np.swapaxes(parent, -1, -2) @ w_hip
    r[:, knee] = np.swapaxes(w_hip, -1, -2) @ w_knee
    r[:, ankle] = np.swapaxes(w_knee, -1, -2) @ world[ankle]
    rot[frames] = r


def _plant(rot: np.ndarray, trans: np.ndarray, contact: np.ndarray, windows: np.ndarray, release: int) -> None:
    """Hold each foot's contact runs that overlap a cross-fade window at the run's first ankle position."""
    n = rot.shape[0]
    joints = np.asarray(smpl_forward_kinematics(rot, trans, rotation_format="matrix"))
    for side in (0, 1):
        c = contact[:, side]
        edges = np.flatnonzero(np.diff(np.concatenate([[0], c.astype(np.int8), [0]])))
        runs = edges.reshape(-1, 2)
        frames, targets = [], []
        ankle = _LEGS[side][2]
        for s, e in runs:
            if not windows[s:e].any():
                continue
            held = joints[s, ankle]
            f = np.arange(s, min(n, e + release))
            w = np.clip(1.0 - (f - (e - 1)) / (release + 1.0), 0.0, 1.0)[:, None]
            frames.append(f)
            targets.append(w * held + (1 - w) * joints[f, ankle])
        if frames:
            f = np.concatenate(frames)
            t = np.concatenate(targets)
            f, first = np.unique(f, return_index=True)  # overlapping releases: the earlier run wins
            _leg_ik(rot, trans, f, side, t[first])


# -- the dancer ------------------------------------------------------------------------------------------------
def library_dance(library: MotionLibrary, *, beat_times: Any, duration_s: float, downbeat_times: Any = None,
                  sections: Any = None, options: LibraryDancerOptions | None = None) -> LibraryDance:
    """Assemble a dance for a song from ``library`` (module docstring).

    Args:
        library: the motion library.
        beat_times: the song's beats, seconds.
        duration_s: the dance's length, seconds (``floor(duration_s · fps)`` frames).
        downbeat_times: the song's downbeats (the first one sets the bar phase; default: the first beat).
        sections: ``(start s, end s, energy 0..1)`` per section (phrase), in order; default: one section.
        options: :class:`LibraryDancerOptions`.

    Raises:
        ConfigError: fewer than two beats, a genre the library lacks, bad arguments.
    """
    opt = options or LibraryDancerOptions()
    if not isinstance(library, MotionLibrary):
        raise ConfigError(f"library: expected a MotionLibrary, got {type(library).__name__}")
    if isinstance(duration_s, bool) or not isinstance(duration_s, numbers.Real) or not (
            0 < float(duration_s) <= 24 * 3600):
        raise ConfigError(f"duration_s must be a number in (0, 86400], got {duration_s!r}")
    genre = library.genre_index(opt.genre) if opt.genre is not None else None
    duration = float(duration_s)
    grid = _grid(beat_times, duration)
    plan = _plan(library, grid, _first_downbeat(grid, downbeat_times), sections, opt, genre)

    fps = float(opt.fps)
    n_out = max(1, int(math.floor(duration * fps + 1e-9)))
    t = np.arange(n_out) / fps
    u = np.interp(t, grid, np.arange(grid.size, dtype=np.float64))  # music beat position of each frame
    spb = library.samples_per_beat
    i0 = np.asarray(plan.i0, np.float64)
    first = library.bar_sample[np.asarray(plan.bar)].astype(np.float64)
    seq = library.bar_seq[np.asarray(plan.bar)]
    lo = np.array([library.sequences[q].start for q in seq], np.float64)
    hi = np.array([library.sequences[q].start + library.sequences[q].length - 1 for q in seq], np.float64)
    offset = np.asarray(plan.offset)
    c = np.clip(np.searchsorted(i0, np.floor(u), side="right") - 1, 0, len(i0) - 1)

    def state(clip: np.ndarray, at: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q, tr, bits = _read(library, first[clip] + (at - i0[clip]) * spb, lo[clip], hi[clip])
        tr[:, 0] += offset[clip, 0]
        tr[:, 2] += offset[clip, 1]
        return q, tr, bits

    quat, trans, bits = state(c, u)
    window = np.zeros(n_out, bool)
    boundary_t = np.interp(i0[1:], np.arange(grid.size), grid)
    periods = np.diff(grid)
    for k, tb in enumerate(boundary_t, start=1):
        beat = periods[min(int(i0[k]), periods.size - 1)]
        half = 0.5 * min(float(opt.blend_s), beat)
        sel = np.flatnonzero(np.abs(t - tb) < half) if half > 0 else np.zeros(0, np.int64)
        if sel.size == 0:
            continue
        q_prev, tr_prev, b_prev = state(np.full(sel.size, k - 1), u[sel])
        q_next, tr_next, b_next = state(np.full(sel.size, k), u[sel])
        x = np.clip((t[sel] - (tb - half)) / (2 * half), 0.0, 1.0)
        w = x * x * (3 - 2 * x)
        quat[sel] = np.asarray(quaternion_slerp(q_prev, q_next, np.broadcast_to(w[:, None], q_prev.shape[:2])))
        trans[sel] = (1 - w[:, None]) * tr_prev + w[:, None] * tr_next
        bits[sel] = b_prev | b_next  # a foot planted on either side is held (else the fade slides it)
        window[sel] = True
    rot = np.asarray(quaternion_to_matrix(quat))
    contact = np.stack([(bits & 5) > 0, (bits & 10) > 0], axis=1)
    if opt.plant_feet and window.any():
        _plant(rot, trans, contact, window, release=max(2, int(round(0.1 * fps))))
    poses = np.asarray(quaternion_to_axis_angle(np.asarray(matrix_to_quaternion(rot))))
    frame0 = np.rint(np.interp(i0, np.arange(grid.size), grid) * fps).astype(np.int64)
    ends = np.append(frame0[1:], n_out)
    clips = []
    for k in range(len(plan.bar)):
        q = int(seq[k])
        s = library.sequences[q]
        bars_before = int((library.bar_sample[plan.bar[k]] - s.start) // library.bar_samples)
        clips.append(LibraryClip(start_frame=int(max(frame0[k], 0)), end_frame=int(min(ends[k], n_out)),
                                 sequence=s.name, genre=s.genre, library_bar=int(plan.bar[k]),
                                 first_bar=bars_before, bars=int(plan.bars[k]), transition_cost=plan.cost[k]))
    clips = [cl for cl in clips if cl.end_frame > cl.start_frame]
    beat_frames = np.rint(grid * fps).astype(np.int64)
    genres = "+".join(dict.fromkeys(cl.genre for cl in clips))
    return LibraryDance(poses=poses, trans=trans, contacts=contact, fps=fps, genre=genres, clips=tuple(clips),
                        beat_frames=beat_frames[(beat_frames >= 0) & (beat_frames < n_out)],
                        transition_frames=np.array([cl.start_frame for cl in clips[1:]], np.int64))
