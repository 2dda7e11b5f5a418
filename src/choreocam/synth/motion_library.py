"""A motion library: real dance motion cut at its beats, stored compactly, with a transition graph between bars.

The library dancer (:mod:`choreocam.synth.library_dancer`) assembles dances from it. A library is built
from SMPL motions whose beat grid is known (tempo and phase), e.g. the AIST++ training split
(:func:`choreocam.pipelines.motion_library.build_motion_library`); this module holds the format, the
resampling onto beats, the per-bar descriptors and the graph, on plain arrays.

**Beat time.** Each source sequence is resampled to ``samples_per_beat`` samples per beat of its own grid
(sample ``k`` is at ``phase + k · period / samples_per_beat`` seconds of the source), rotations by a
cubic spline on sign-continuous quaternions, the translation by a cubic spline. A dancer plays the library
on any tempo by reading it at beat positions; a motion beat lands on every multiple of ``samples_per_beat``.

**Bars** (the library's clips, :data:`BAR_BEATS` beats each) start on every fourth beat of a sequence.
For each bar the library keeps its genre, tempo (its sequence's), energy (mean joint speed, m/s, and its
percentile within the genre), the foot contacts of every sample, and a start and an end descriptor: the
positions of :data:`FEATURE_JOINTS` relative to the pelvis' floor point and their velocities in metres per
beat (the unit that stays comparable once both sides play at the same tempo). The **graph** lists, for
each bar, the ``K`` bars of the same genre whose start descriptor is nearest to its end descriptor
(standardised squared distance per dimension), leaving out its own natural successor and the bars just
around it (a bar's natural successor is always a transition of cost 0).

**Frame** (as :mod:`choreocam.synth.smpl_dance`): y up, metres, the translation is the pelvis position of
forward kinematics with ``add_pelvis_rest=False``; every sequence's floor is moved to ``y = 0`` (its planted
ankles at :data:`~choreocam.synth.smpl_dance.ANKLE_HEIGHT`).

**Storage** is one ``.safetensors`` file (no pickle; the same input gives the same bytes): arrays named in
:data:`ARRAYS`, and a JSON document under the metadata key ``choreocam_library`` (format, version, skeleton,
sequences, genres, provenance and license text). Rotations are float16 axis-angle of the joints that move
(the others are zero); translations float32.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.paths import PathLike, atomic_write_bytes, require_file
from choreocam.geometry.rotations import axis_angle_to_quaternion, quaternion_to_axis_angle
from choreocam.geometry.smpl import SMPL_N_JOINTS, smpl_forward_kinematics

__all__ = [
    "ARRAYS",
    "BAR_BEATS",
    "CONTACT_BITS",
    "FEATURE_JOINTS",
    "LIBRARY_FORMAT",
    "LIBRARY_SKELETON",
    "LIBRARY_VERSION",
    "LibrarySequence",
    "MotionLibrary",
    "SourceMotion",
    "assemble_library",
    "bundled_library_path",
    "foot_contacts",
    "load_bundled_library",
    "read_motion_library",
    "resample_to_beats",
    "write_motion_library",
]

LIBRARY_FORMAT = "choreocam.motion-library"
LIBRARY_VERSION = 1
LIBRARY_SKELETON = "smpl24"
#: Beats per bar (the clips' unit).
BAR_BEATS = 4
#: Joints of the start/end descriptors: pelvis, hips, knees, ankles, toes, neck, head, shoulders, elbows, wrists.
FEATURE_JOINTS = (0, 1, 2, 4, 5, 7, 8, 10, 11, 12, 15, 16, 17, 18, 19, 20, 21)
#: Bit of each contact in :attr:`MotionLibrary.contacts`: left ankle, right ankle, left toe, right toe.
CONTACT_BITS = {"left_ankle": 1, "right_ankle": 2, "left_toe": 4, "right_toe": 8}
_CONTACT_JOINTS = (7, 8, 10, 11)
_META_KEY = "choreocam_library"
#: Every array of the file: name → (dtype, number of dimensions).
ARRAYS: Mapping[str, tuple[str, int]] = {
    "poses": ("float16", 3), "trans": ("float32", 2), "contacts": ("uint8", 1), "seq_start": ("int64", 1),
    "seq_length": ("int64", 1), "seq_bpm": ("float32", 1), "seq_genre": ("int16", 1), "bar_sample": ("int64", 1),
    "bar_seq": ("int32", 1), "bar_energy": ("float32", 1), "bar_rank": ("float32", 1),
    "bar_start_feature": ("float16", 2), "bar_end_feature": ("float16", 2), "feature_scale": ("float32", 1),
    "graph_next": ("int32", 2), "graph_cost": ("float16", 2), "joints": ("int16", 1),
}


@dataclass(frozen=True)
class LibrarySequence:
    """One source motion of a library: ``name``, ``genre`` code, tempo ``bpm``, ``start`` and ``length`` in samples."""

    name: str
    genre: str
    bpm: float
    start: int
    length: int


@dataclass(frozen=True, eq=False)
class SourceMotion:
    """A motion to put into a library, already on its beat grid (:func:`resample_to_beats`).

    Attributes:
        name: a unique name (e.g. the AIST++ sequence).
        genre: its genre code (e.g. ``"BR"``); the dancer's ``--genre`` chooses among them.
        bpm: the tempo of its beat grid.
        poses: ``(n, 24, 3)`` axis-angle local rotations, one row per beat sample.
        trans: ``(n, 3)`` pelvis position, metres, floor at ``y = 0``.
        contacts: ``(n,)`` uint8 contact bits (:data:`CONTACT_BITS`).
        usable: ``(n,)`` bool, False on samples near a capture glitch (a bar touching one is left out); None: all.
    """

    name: str
    genre: str
    bpm: float
    poses: np.ndarray
    trans: np.ndarray
    contacts: np.ndarray
    usable: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class MotionLibrary:
    """A motion library in memory (module docstring for the layout and units).

    Attributes:
        poses: float16 ``(N, J, 3)`` axis-angle rotations of the stored :attr:`joints` (others are zero).
        joints: the SMPL joint of each stored column.
        trans: float32 ``(N, 3)`` pelvis positions.
        contacts: uint8 ``(N,)`` contact bits.
        samples_per_beat: samples per beat of every sequence.
        sequences: the source motions, in sample order.
        genres: the genre codes of :attr:`seq_genre`.
        seq_genre: int ``(Q,)`` index into :attr:`genres` per sequence.
        bar_sample: int ``(B,)`` first sample of each bar; bar ``b`` spans ``BAR_BEATS · samples_per_beat + 1``
            samples from there (its last sample is the next bar's first).
        bar_seq: int ``(B,)`` its sequence.
        bar_energy: ``(B,)`` mean joint speed over the bar, m/s at the source tempo.
        bar_rank: ``(B,)`` the energy's percentile (0..1) among the bars of its genre.
        bar_start_feature, bar_end_feature: float16 ``(B, D)`` standardised descriptors (module docstring).
        feature_scale: ``(D,)`` the per-dimension scale they were divided by.
        graph_next: int ``(B, K)`` the nearest start descriptors to each end descriptor (``-1`` pads).
        graph_cost: float16 ``(B, K)`` their costs (mean squared standardised difference).
        meta: the JSON document (provenance, license, build settings).
        path: the file it was read from (None when built in memory).
    """

    poses: np.ndarray
    joints: tuple[int, ...]
    trans: np.ndarray
    contacts: np.ndarray
    samples_per_beat: int
    sequences: tuple[LibrarySequence, ...]
    genres: tuple[str, ...]
    seq_genre: np.ndarray
    bar_sample: np.ndarray
    bar_seq: np.ndarray
    bar_energy: np.ndarray
    bar_rank: np.ndarray
    bar_start_feature: np.ndarray
    bar_end_feature: np.ndarray
    feature_scale: np.ndarray
    graph_next: np.ndarray
    graph_cost: np.ndarray
    meta: Mapping[str, Any] = field(default_factory=dict)
    path: Path | None = None

    @property
    def n_bars(self) -> int:
        return int(self.bar_sample.shape[0])

    @property
    def bar_samples(self) -> int:
        """Samples from a bar's first beat to the next bar's first beat."""
        return BAR_BEATS * self.samples_per_beat

    @functools.cached_property
    def bar_genre(self) -> np.ndarray:
        """int ``(B,)`` genre index of each bar."""
        return self.seq_genre[self.bar_seq]

    @functools.cached_property
    def bar_bpm(self) -> np.ndarray:
        seq_bpm = np.array([s.bpm for s in self.sequences], np.float64)
        return seq_bpm[self.bar_seq]

    @functools.cached_property
    def bar_successor(self) -> np.ndarray:
        """int ``(B,)``: the bar that follows each bar in its source (``-1`` at a sequence's end)."""
        nxt = np.arange(1, self.n_bars + 1)
        ok = np.zeros(self.n_bars, bool)
        ok[:-1] = (self.bar_seq[1:] == self.bar_seq[:-1]) & (self.bar_sample[1:] == self.bar_sample[:-1]
                                                             + self.bar_samples)
        return np.where(ok, nxt, -1)

    @functools.cached_property
    def quaternions(self) -> np.ndarray:
        """float32 ``(N, 24, 4)`` all joints' rotations as unit quaternions (x, y, z, w), sign-continuous in time."""
        full = np.zeros((self.poses.shape[0], SMPL_N_JOINTS, 3), np.float32)
        full[:, list(self.joints)] = self.poses.astype(np.float32)
        q = np.asarray(axis_angle_to_quaternion(full), np.float32)
        return _continuous(q)

    def genre_index(self, genre: str) -> int:
        """The index of a genre code (``"BR"`` or ``"gBR"``).

        Raises:
            ConfigError: a genre this library does not hold (the message lists the ones it has).
        """
        code = genre[1:] if len(genre) == 3 and genre.startswith("g") else genre
        if code not in self.genres:
            where = f"{self.path}: " if self.path is not None else ""
            raise ConfigError(f"{where}the motion library has no genre {genre!r}; it has {' '.join(self.genres)}")
        return self.genres.index(code)


# -- building blocks -----------------------------------------------------------------------------------------
def _continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs along axis 0 so consecutive rows are in the same hemisphere."""
    if q.shape[0] < 2:
        return q
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    sign = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
    out = q.copy()
    out[1:] *= sign[..., None].astype(q.dtype)
    return out


def resample_to_beats(poses: np.ndarray, trans: np.ndarray, *, fps: float, bpm: float, phase_s: float,
                      samples_per_beat: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Resample a motion onto its beat grid.

    Args:
        poses: ``(F, 24, 3)`` axis-angle local rotations at ``fps``.
        trans: ``(F, 3)`` translations.
        fps: the motion's frame rate.
        bpm, phase_s: the beat grid: beats at ``phase_s + k · 60 / bpm`` seconds (any phase; the first beat used
            is the first at or after 0).
        samples_per_beat: samples per beat.

    Returns:
        ``(poses (n, 24, 3), trans (n, 3), times (n,))``: the samples from the first beat to the last sample inside
        the motion (cubic splines; rotations on sign-continuous quaternions, renormalised).

    Raises:
        ConfigError: bad shapes or values, or a motion shorter than one beat.
    """
    from scipy.interpolate import CubicSpline

    p = np.asarray(poses, np.float64)
    t = np.asarray(trans, np.float64)
    if p.ndim != 3 or p.shape[1:] != (SMPL_N_JOINTS, 3) or t.shape != (p.shape[0], 3):
        raise ConfigError(f"poses must be (F, 24, 3) and trans (F, 3), got {p.shape} and {t.shape}")
    if not (np.isfinite(p).all() and np.isfinite(t).all()):
        raise ConfigError("poses and trans must be finite")
    for name, v in (("fps", fps), ("bpm", bpm)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ConfigError(f"{name} must be a positive number, got {v!r}")
    if not (isinstance(samples_per_beat, int) and 1 <= samples_per_beat <= 64):
        raise ConfigError(f"samples_per_beat must be an integer in 1..64, got {samples_per_beat!r}")
    period = 60.0 / float(bpm)
    first = float(phase_s) % period
    end = (p.shape[0] - 1) / float(fps)
    n = int(math.floor((end - first) / (period / samples_per_beat) + 1e-9)) + 1
    if end - first < period or p.shape[0] < 4:
        raise ConfigError(f"the motion ({p.shape[0]} frames at {fps:g} fps) is shorter than one beat after its "
                          f"first beat ({first:.3f} s, {bpm:g} BPM)")
    times = first + np.arange(n) * (period / samples_per_beat)
    src = np.arange(p.shape[0]) / float(fps)
    q = _continuous(np.asarray(axis_angle_to_quaternion(p)))
    qs = CubicSpline(src, q, axis=0)(times)
    qs /= np.linalg.norm(qs, axis=-1, keepdims=True)
    ts = CubicSpline(src, t, axis=0)(times)
    return np.asarray(quaternion_to_axis_angle(qs)), ts, times


def foot_contacts(joints: np.ndarray, *, fps: float, height: float = 0.05, speed: float = 0.3) -> np.ndarray:
    """Contact bits (:data:`CONTACT_BITS`) per frame: a foot joint within ``height`` m of its own lowest level
    (5th percentile) and moving slower than ``speed`` m/s horizontally.

    Args:
        joints: ``(F, 24, 3)`` positions, y up.
        fps: their frame rate.
    """
    j = np.asarray(joints, np.float64)[:, _CONTACT_JOINTS]  # (F, 4, 3)
    if j.shape[0] < 2:
        return np.zeros(j.shape[0], np.uint8)
    low = np.percentile(j[..., 1], 5, axis=0)
    vel = np.zeros(j.shape[:2])
    step = np.linalg.norm(np.diff(j[..., [0, 2]], axis=0), axis=-1) * float(fps)
    vel[1:-1] = 0.5 * (step[1:] + step[:-1])
    vel[0], vel[-1] = step[0], step[-1]
    on = (j[..., 1] < low + height) & (vel < speed)
    bits = np.array([1, 2, 4, 8], np.uint8)
    return (on.astype(np.uint8) * bits).sum(axis=1).astype(np.uint8)


def _descriptors(joints: np.ndarray, trans: np.ndarray, at: np.ndarray, samples_per_beat: int) -> np.ndarray:
    """``(len(at), 2 · 3 · len(FEATURE_JOINTS))`` positions relative to the pelvis' floor point and velocities
    (metres per beat, central differences) at sample indices ``at`` of one sequence."""
    fj = joints[:, FEATURE_JOINTS]  # (n, J, 3)
    rel = fj - np.concatenate([trans[:, None, :1], np.zeros_like(trans[:, None, :1]), trans[:, None, 2:]], axis=-1)
    lo = np.clip(at - 1, 0, len(fj) - 1)
    hi = np.clip(at + 1, 0, len(fj) - 1)
    vel = (fj[hi] - fj[lo]) / np.maximum(hi - lo, 1)[:, None, None] * samples_per_beat
    width = 3 * len(FEATURE_JOINTS)
    return np.concatenate([rel[at].reshape(len(at), width), vel.reshape(len(at), width)], axis=1)


def assemble_library(motions: Sequence[SourceMotion], *, samples_per_beat: int, neighbours: int = 12,
                     still_joint_rad: float = 0.02, meta: Mapping[str, Any] | None = None) -> MotionLibrary:
    """Cut motions into bars and build the library (module docstring).

    Args:
        motions: the sources, each at least one bar long (shorter ones are an error).
        samples_per_beat: their common sampling.
        neighbours: ``K``, transitions kept per bar.
        still_joint_rad: joints whose mean |rotation| over the whole library is below this are not stored
            (AIST++'s fits leave the ankles, toes, wrists and hands at ≈ 0); ``0`` stores every joint.
        meta: extra JSON entries (provenance, license).

    Raises:
        ConfigError: no motion, duplicate names, bad arrays, a motion shorter than a bar.
    """
    if not motions:
        raise ConfigError("a motion library needs at least one motion")
    names = [m.name for m in motions]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"two motions are named {dup!r}")
    bar = BAR_BEATS * samples_per_beat
    for m in motions:
        n = np.asarray(m.poses).shape[0]
        if np.asarray(m.poses).shape != (n, SMPL_N_JOINTS, 3) or np.asarray(m.trans).shape != (n, 3) \
                or np.asarray(m.contacts).shape != (n,):
            raise ConfigError(f"{m.name}: poses (n, 24, 3), trans (n, 3) and contacts (n,) must agree")
        if m.usable is not None and np.asarray(m.usable).shape != (n,):
            raise ConfigError(f"{m.name}: usable must be (n,) like the poses")
        if n < bar + 1:
            raise ConfigError(f"{m.name}: {n} samples is shorter than one bar ({bar + 1} samples)")
    genres = tuple(sorted({m.genre for m in motions}))
    poses64 = np.concatenate([np.asarray(m.poses, np.float64) for m in motions])
    mean_abs = np.abs(poses64).mean(axis=(0, 2))
    keep = tuple(int(j) for j in np.flatnonzero(mean_abs >= still_joint_rad)) if still_joint_rad > 0 \
        else tuple(range(SMPL_N_JOINTS))
    if 0 not in keep:
        keep = (0, *keep)
    poses16 = poses64[:, list(keep)].astype(np.float16)
    decoded = np.zeros_like(poses64)
    decoded[:, list(keep)] = poses16.astype(np.float64)

    starts, lengths, seqs = [], [], []
    bar_sample, bar_seq, bar_energy, feats_s, feats_e = [], [], [], [], []
    offset = 0
    err_sum, err_n = 0.0, 0
    dropped = 0
    for q, m in enumerate(motions):
        n = m.poses.shape[0]
        p = decoded[offset:offset + n]
        tr = np.asarray(m.trans, np.float64)
        j = np.asarray(smpl_forward_kinematics(p, tr))
        j_true = np.asarray(smpl_forward_kinematics(np.asarray(m.poses, np.float64), tr))
        err_sum += float(np.linalg.norm(j - j_true, axis=-1).sum())
        err_n += j.shape[0] * j.shape[1]
        first = np.arange(0, n - bar, bar)  # bars that end inside the motion
        if m.usable is not None:  # leave out bars within half a beat of a glitch (a cross-fade reads that far)
            bad = np.concatenate([[0], np.cumsum(~np.asarray(m.usable, bool))])
            lo = np.clip(first - samples_per_beat // 2, 0, n)
            hi = np.clip(first + bar + samples_per_beat // 2 + 1, 0, n)
            keep_bar = bad[hi] - bad[lo] == 0
            dropped += int((~keep_bar).sum())
            first = first[keep_bar]
        speed = np.linalg.norm(np.diff(j, axis=0), axis=-1).mean(axis=1) * samples_per_beat * m.bpm / 60.0
        csum = np.concatenate([[0.0], np.cumsum(speed)])
        bar_energy.append((csum[first + bar] - csum[first]) / bar)
        feats_s.append(_descriptors(j, tr, first, samples_per_beat))
        feats_e.append(_descriptors(j, tr, first + bar, samples_per_beat))
        bar_sample.append(first + offset)
        bar_seq.append(np.full(first.size, q))
        starts.append(offset)
        lengths.append(n)
        seqs.append(LibrarySequence(name=m.name, genre=m.genre, bpm=float(m.bpm), start=offset, length=n))
        offset += n
    fs, fe = np.concatenate(feats_s), np.concatenate(feats_e)
    scale = np.maximum(np.concatenate([fs, fe]).std(axis=0), 1e-3)
    fs, fe = fs / scale, fe / scale
    b_seq = np.concatenate(bar_seq).astype(np.int32)
    b_sample = np.concatenate(bar_sample).astype(np.int64)
    energy = np.concatenate(bar_energy).astype(np.float32)
    seq_genre = np.array([genres.index(m.genre) for m in motions], np.int16)
    b_genre = seq_genre[b_seq]
    rank = np.zeros(energy.size, np.float32)
    for g in range(len(genres)):
        idx = np.flatnonzero(b_genre == g)
        order = np.argsort(energy[idx], kind="stable")
        rank[idx[order]] = (np.arange(idx.size) + 0.5) / idx.size
    graph_next, graph_cost = _graph(fs.astype(np.float16), fe.astype(np.float16), b_genre, b_seq, b_sample,
                                    bar, neighbours)
    info = dict(meta or {})
    info["joint_error_float16_mm"] = round(1000.0 * err_sum / max(err_n, 1), 4)
    info["stored_joints"] = list(keep)
    info["bars_left_out_near_glitches"] = dropped
    if not b_sample.size:
        raise ConfigError("no bar is left: every bar touches a glitch")
    return MotionLibrary(
        poses=poses16, joints=keep, trans=np.concatenate([np.asarray(m.trans) for m in motions]).astype(np.float32),
        contacts=np.concatenate([np.asarray(m.contacts, np.uint8) for m in motions]),
        samples_per_beat=int(samples_per_beat), sequences=tuple(seqs), genres=genres, seq_genre=seq_genre,
        bar_sample=b_sample, bar_seq=b_seq, bar_energy=energy, bar_rank=rank,
        bar_start_feature=fs.astype(np.float16), bar_end_feature=fe.astype(np.float16),
        feature_scale=scale.astype(np.float32), graph_next=graph_next, graph_cost=graph_cost, meta=info)


def _graph(fs: np.ndarray, fe: np.ndarray, genre: np.ndarray, seq: np.ndarray, sample: np.ndarray, bar: int,
           k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest start descriptors (same genre) to each end descriptor; a bar's own successor, itself
    and the bars within two of it in its sequence are left out."""
    n, d = fs.shape
    nxt = np.full((n, k), -1, np.int32)
    cost = np.full((n, k), np.inf, np.float32)
    s32, e32 = fs.astype(np.float32), fe.astype(np.float32)
    for g in np.unique(genre):
        idx = np.flatnonzero(genre == g)
        a, b = e32[idx], s32[idx]
        dist = ((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T) / d
        near = (seq[idx][:, None] == seq[idx][None, :]) & (np.abs(sample[idx][None, :] - sample[idx][:, None]
                                                                  - bar) <= 2 * bar)
        dist = np.where(near, np.inf, np.maximum(dist, 0.0))
        kk = min(k, idx.size)
        part = np.argpartition(dist, kk - 1, axis=1)[:, :kk]
        pd = np.take_along_axis(dist, part, axis=1)
        order = np.lexsort((part, pd), axis=1)  # by cost, ties by index: deterministic
        part, pd = np.take_along_axis(part, order, axis=1), np.take_along_axis(pd, order, axis=1)
        ok = np.isfinite(pd)
        nxt[idx, :kk] = np.where(ok, idx[part], -1)
        cost[idx, :kk] = np.where(ok, pd, np.inf)
    cost = np.where(nxt < 0, np.float32(65504), cost)
    return nxt, cost.astype(np.float16)


# -- file -----------------------------------------------------------------------------------------------------
def write_motion_library(library: MotionLibrary, path: PathLike) -> Path:
    """Write a library as one ``.safetensors`` file, atomically; the same library gives the same bytes."""
    from safetensors.numpy import save

    p = Path(path)
    if p.suffix.lower() != ".safetensors":
        raise ConfigError(f"{p}: a motion library is written as a .safetensors file")
    arrays = {
        "poses": library.poses, "trans": library.trans, "contacts": library.contacts,
        "seq_start": np.array([s.start for s in library.sequences], np.int64),
        "seq_length": np.array([s.length for s in library.sequences], np.int64),
        "seq_bpm": np.array([s.bpm for s in library.sequences], np.float32),
        "seq_genre": library.seq_genre.astype(np.int16), "bar_sample": library.bar_sample,
        "bar_seq": library.bar_seq, "bar_energy": library.bar_energy, "bar_rank": library.bar_rank,
        "bar_start_feature": library.bar_start_feature, "bar_end_feature": library.bar_end_feature,
        "feature_scale": library.feature_scale, "graph_next": library.graph_next, "graph_cost": library.graph_cost,
        "joints": np.array(library.joints, np.int16),
    }
    arrays = {k: np.ascontiguousarray(v, dtype=ARRAYS[k][0]) for k, v in arrays.items()}
    doc = {**{k: v for k, v in library.meta.items() if k not in ("format", "version", "skeleton")},
           "format": LIBRARY_FORMAT, "version": LIBRARY_VERSION, "skeleton": LIBRARY_SKELETON,
           "samples_per_beat": library.samples_per_beat, "bar_beats": BAR_BEATS, "genres": list(library.genres),
           "sequences": [s.name for s in library.sequences]}
    data = save(arrays, metadata={_META_KEY: json.dumps(doc, sort_keys=True, ensure_ascii=False)})
    return atomic_write_bytes(p, data)


def read_motion_library(path: PathLike) -> MotionLibrary:
    """Read and check a library file.

    Raises:
        UsageError: no such file.
        FormatError: not a safetensors file, not a choreocam motion library, another version or skeleton, missing
            or malformed arrays, indices out of range (the message names the file and the field).
    """
    p = require_file(path, what="motion library")
    try:
        from safetensors import safe_open

        with safe_open(str(p), framework="numpy") as fh:
            meta = fh.metadata() or {}
            arrays = {k: fh.get_tensor(k) for k in fh.keys()}  # noqa: SIM118 - safe_open has no __iter__
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own error types for corrupt files
        raise FormatError(f"{p}: not a motion library (safetensors: {str(exc).splitlines()[0] if str(exc) else exc})"
                          ) from None
    if _META_KEY not in meta:
        raise FormatError(f"{p}: not a choreocam motion library (no {_META_KEY!r} metadata)")
    try:
        doc = json.loads(meta[_META_KEY])
    except json.JSONDecodeError as exc:
        raise FormatError(f"{p}: metadata {_META_KEY!r} is not JSON ({exc.msg})") from None
    if not isinstance(doc, dict) or doc.get("format") != LIBRARY_FORMAT:
        raise FormatError(f"{p}: metadata format is {doc.get('format') if isinstance(doc, dict) else doc!r}, "
                          f"expected {LIBRARY_FORMAT!r}")
    if doc.get("version") != LIBRARY_VERSION:
        raise FormatError(f"{p}: motion library version {doc.get('version')!r}, this choreocam reads version "
                          f"{LIBRARY_VERSION}")
    if doc.get("skeleton") != LIBRARY_SKELETON:
        raise FormatError(f"{p}: a motion library for the skeleton {doc.get('skeleton')!r}; the dancer needs "
                          f"{LIBRARY_SKELETON!r} (SMPL, 24 joints)")
    for name, (dtype, ndim) in ARRAYS.items():
        a = arrays.get(name)
        if a is None:
            raise FormatError(f"{p}: array {name!r} is missing")
        if str(a.dtype) != dtype or a.ndim != ndim:
            raise FormatError(f"{p}: array {name!r} is {a.dtype} with {a.ndim} dimensions, expected {dtype} with "
                              f"{ndim}")
    return _checked(p, doc, arrays)


def _checked(p: Path, doc: dict[str, Any], a: dict[str, np.ndarray]) -> MotionLibrary:
    def bad(field_: str, what: str) -> FormatError:
        return FormatError(f"{p}: {field_}: {what}")

    spb = doc.get("samples_per_beat")
    if not isinstance(spb, int) or not 1 <= spb <= 64:
        raise bad("samples_per_beat", f"expected an integer in 1..64, got {spb!r}")
    if doc.get("bar_beats") != BAR_BEATS:
        raise bad("bar_beats", f"expected {BAR_BEATS}, got {doc.get('bar_beats')!r}")
    genres, names = doc.get("genres"), doc.get("sequences")
    if not (isinstance(genres, list) and genres and all(isinstance(g, str) for g in genres)):
        raise bad("genres", "expected a non-empty list of genre codes")
    n_seq = a["seq_start"].shape[0]
    if not (isinstance(names, list) and len(names) == n_seq and all(isinstance(s, str) for s in names)):
        raise bad("sequences", f"expected {n_seq} sequence names")
    joints = tuple(int(j) for j in a["joints"])
    if not joints or len(set(joints)) != len(joints) or min(joints) < 0 or max(joints) >= SMPL_N_JOINTS:
        raise bad("joints", f"expected distinct SMPL joints in 0..{SMPL_N_JOINTS - 1}, got {list(joints)}")
    n = a["poses"].shape[0]
    if n == 0 or a["poses"].shape[1:] != (len(joints), 3):
        raise bad("poses", f"expected shape (N > 0, {len(joints)}, 3), got {a['poses'].shape}")
    for k in ("trans", "contacts"):
        if a[k].shape[0] != n or (k == "trans" and a[k].shape[1] != 3):
            raise bad(k, f"expected {n} rows, got shape {a[k].shape}")
    if not (np.isfinite(a["poses"].astype(np.float32)).all() and np.isfinite(a["trans"]).all()):
        raise bad("poses/trans", "non-finite values")
    for k in ("seq_length", "seq_bpm", "seq_genre"):
        if a[k].shape != (n_seq,):
            raise bad(k, f"expected ({n_seq},), got {a[k].shape}")
    start, length = a["seq_start"], a["seq_length"]
    bar = BAR_BEATS * spb
    expect = np.concatenate([[0], np.cumsum(length)[:-1]]) if n_seq else np.zeros(0)
    if n_seq == 0 or (length <= bar).any() or not np.array_equal(start, expect) or int(length.sum()) != n:
        raise bad("seq_start/seq_length", f"the sequences must tile the {n} samples in order, each longer than a bar")
    if not (np.isfinite(a["seq_bpm"]).all() and (a["seq_bpm"] > 0).all()):
        raise bad("seq_bpm", "tempi must be positive")
    if a["seq_genre"].min() < 0 or a["seq_genre"].max() >= len(genres):
        raise bad("seq_genre", f"indices must be in 0..{len(genres) - 1}")
    nb = a["bar_sample"].shape[0]
    if nb == 0:
        raise bad("bar_sample", "the library has no bar")
    for k in ("bar_seq", "bar_energy", "bar_rank"):
        if a[k].shape != (nb,):
            raise bad(k, f"expected ({nb},), got {a[k].shape}")
    bs, bq = a["bar_sample"], a["bar_seq"]
    if bq.min() < 0 or bq.max() >= n_seq:
        raise bad("bar_seq", f"indices must be in 0..{n_seq - 1}")
    if (bs < start[bq]).any() or (bs + bar > start[bq] + length[bq] - 1).any():
        raise bad("bar_sample", "a bar reaches outside its sequence")
    d = a["feature_scale"].shape[0]
    for k in ("bar_start_feature", "bar_end_feature"):
        if a[k].shape != (nb, d):
            raise bad(k, f"expected ({nb}, {d}), got {a[k].shape}")
    gn, gc = a["graph_next"], a["graph_cost"]
    if gn.shape[0] != nb or gc.shape != gn.shape or gn.min(initial=0) < -1 or gn.max(initial=0) >= nb:
        raise bad("graph_next/graph_cost", f"expected ({nb}, K) with bar indices or -1")
    seqs = tuple(LibrarySequence(name=names[i], genre=genres[int(a["seq_genre"][i])], bpm=float(a["seq_bpm"][i]),
                                 start=int(start[i]), length=int(length[i])) for i in range(n_seq))
    meta = {k: v for k, v in doc.items() if k != "sequences"}
    return MotionLibrary(poses=a["poses"], joints=joints, trans=a["trans"], contacts=a["contacts"],
                         samples_per_beat=spb, sequences=seqs, genres=tuple(genres), seq_genre=a["seq_genre"],
                         bar_sample=bs, bar_seq=bq, bar_energy=a["bar_energy"], bar_rank=a["bar_rank"],
                         bar_start_feature=a["bar_start_feature"], bar_end_feature=a["bar_end_feature"],
                         feature_scale=a["feature_scale"], graph_next=gn, graph_cost=gc, meta=meta, path=p)


def bundled_library_path() -> Path:
    """The library shipped with choreocam (built from the AIST++ training split; see its ``NOTICE``)."""
    return Path(str(resources.files("choreocam.synth") / "library" / "aistpp_train.safetensors"))


@functools.lru_cache(maxsize=2)
def _cached(path: str, mtime: float) -> MotionLibrary:
    return read_motion_library(path)


def load_bundled_library(path: PathLike | None = None) -> MotionLibrary:
    """:func:`read_motion_library` of ``path`` (default :func:`bundled_library_path`), cached per file.

    Raises:
        FormatError: as :func:`read_motion_library`; UsageError: the file is missing.
    """
    p = Path(path) if path is not None else bundled_library_path()
    p = require_file(p, what="motion library")
    return _cached(str(p), p.stat().st_mtime)
