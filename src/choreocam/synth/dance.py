"""A beat-locked procedural dance on the MMD standard skeleton, written as motion VMD keys.

:func:`generate_dance` takes the music as plain arrays — a beat grid, downbeats and sections
with an energy each — and returns a :class:`ProceduralDance`: a :class:`~choreocam.formats.vmd.VmdMotion`
for the mannequin of :func:`choreocam.convert.mannequin.build_mannequin` (or any model with the
MMD standard bones and similar proportions), the moves it placed, and the feet's contact states.

How it is built (every step is deterministic for a given seed):

1. **Phrase plan.** Bars start on the downbeats (a downbeat is snapped to its nearest beat; without
   downbeats every fourth beat starts a bar; beats before the first downbeat form a pickup
   chunk). Bars are grouped into chunks of one or two bars (two less often at high energy, never
   across a section change). Each chunk gets one move of the vocabulary (:mod:`choreocam.synth.moves`),
   drawn with weights ``exp(−(E_move − e)² / 2σ²)`` around the section's energy ``e`` (σ =
   :attr:`DanceConfig.energy_width`, the previous move penalised), mirrored at random, repeated
   (mirrored on every other repeat) or cut to fill the chunk. The amplitude of every offset is
   ``intensity · (min_amplitude + (1 − min_amplitude) · e)``, jittered by ±``jitter``.
2. **Upper body** (trunk, head, shoulders, arms): one key per move pose, on the pose's beat or half
   beat.
3. **Lower body** (センター and both 足ＩＫ): keys on the quarter-beat grid. センター carries the
   move's weight shifts and turns, a bounce (lowest on every beat, highest on every half beat,
   depth growing with energy) and a constant knee bend (:attr:`DanceConfig.plie`); its height is
   then capped where needed so that both ankles' IK targets stay within :attr:`DanceConfig.reach`
   of the leg length from the hip (the centre comes down when the feet are apart). Feet are
   placed in world space: a planted foot's 足ＩＫ key does not change (足ＩＫ hangs from 全ての親
   through 足IK親, not from センター), a foot that moves between two poses on the floor steps —
   lifted during the last half beat before the pose — and turns are stepped around.
4. **Curves.** Each key's Bezier curve (per channel X, Y, Z, rotation) eases into a key where the
   channel stops or reverses and runs through a key where it keeps its direction, so the motion
   stops on the poses (beats) without stopping at every key.

Times: a fractional beat index ``j`` is at ``interp(j, arange(n), beat_times)`` seconds; a key is
at VMD frame ``floor(t · 30 + 0.5)``. Before the first beat the first pose is held, after the last
beat a neutral pose is held until ``duration_s`` (the motion's last key).

Coordinates are MMD's (left-handed, y up, MMD units, the dancer facing −z), as the file stores them.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from choreocam.convert.mannequin import build_mannequin
from choreocam.core.errors import ConfigError
from choreocam.formats.vmd import BONE_KEY_DTYPE, IK_BONE_DTYPE, VmdIkKey, VmdMotion, encode_bone_curves
from choreocam.geometry.interpolation import MMD_FPS, frame_count, sample_times
from choreocam.geometry.rotations import euler_to_quaternion
from choreocam.synth.moves import BASE_POSE, FEET, SIDED_PREFIXES, Move, Pose, mirror_move, vocabulary

__all__ = [
    "DEFAULT_MODEL_NAME", "DanceConfig", "MovePlacement", "ProceduralDance", "bar_start_indices", "beat_grid_times",
    "foot_step_breakpoints", "generate_dance", "song_sections",
]

#: Model name written into the VMD header: the mannequin's name.
DEFAULT_MODEL_NAME = "マネキン"
_CENTER, _IK = "センター", "足ＩＫ"
_IK_BONES = ("左足ＩＫ", "右足ＩＫ", "左つま先ＩＫ", "右つま先ＩＫ")
_MIN_BEAT_INTERVAL = 4.0 / MMD_FPS  # s: quarter beats at least one VMD frame apart
_QUARTERS = 4  # lower-body keys per beat
_LINEAR_THIRD = 42  # Bezier control at 1/3: a straight segment
_TIE = 1e-9


# -- configuration and results --------------------------------------------------------------------
@dataclass(frozen=True)
class DanceConfig:
    """Style knobs of :func:`generate_dance` (none depends on the seed).

    Attributes:
        vocabulary: move set, a key of :data:`choreocam.synth.moves.VOCABULARIES`.
        intensity: overall scale of the move amplitudes (0 < intensity <= 2).
        min_amplitude: amplitude at energy 0, relative to energy 1 (0..1).
        energy_width: σ of the move sampler's energy weighting (> 0); smaller follows energy more strictly.
        repeat_penalty: weight factor of the previous chunk's move (0..1; 0 forbids repeats when possible).
        two_bar_probability: probability of a two-bar chunk at energy 0 (falls linearly to 0 at energy 1).
        bounce: depth of the centre's dip on every beat at energy 1, MMD units (>= 0).
        plie: constant lowering of the centre so the knees stay bent, MMD units (>= 0).
        step_height: foot lift of a step at amplitude 1, MMD units (>= 0).
        ease: Bezier ease strength at keys where a channel stops (0.05..0.95; 1/3 is no easing).
        reach: largest hip-to-ankle distance as a fraction of the leg length (0.5..0.99).
        jitter: relative random variation of each chunk's amplitude (0..0.5).
    """

    vocabulary: str = "standard"
    intensity: float = 1.0
    min_amplitude: float = 0.45
    energy_width: float = 0.2
    repeat_penalty: float = 0.2
    two_bar_probability: float = 0.6
    bounce: float = 0.45
    plie: float = 1.1
    step_height: float = 0.8
    ease: float = 0.42
    reach: float = 0.89
    jitter: float = 0.1

    def __post_init__(self) -> None:
        vocabulary(self.vocabulary)
        ranges = {
            "intensity": (0.0, 2.0, False), "min_amplitude": (0.0, 1.0, True), "energy_width": (0.0, 10.0, False),
            "repeat_penalty": (0.0, 1.0, True), "two_bar_probability": (0.0, 1.0, True), "bounce": (0.0, 5.0, True),
            "plie": (0.0, 5.0, True), "step_height": (0.0, 5.0, True), "ease": (0.05, 0.95, True),
            "reach": (0.5, 0.99, True), "jitter": (0.0, 0.5, True),
        }
        for name, (lo, hi, closed) in ranges.items():
            v = getattr(self, name)
            ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) and \
                (lo <= v if closed else lo < v) and v <= hi
            if not ok:
                bracket = "[" if closed else "("
                raise ConfigError(f"DanceConfig.{name} = {v!r}: expected a number in {bracket}{lo}, {hi}]")


@dataclass(frozen=True)
class MovePlacement:
    """One phrase chunk of the dance.

    Attributes:
        name: the move's name (:attr:`choreocam.synth.moves.Move.name`).
        start_frame: first output frame (at the dance's ``fps``) of the chunk, on a bar start.
        end_frame: output frame where the next chunk (or the final pose) starts.
        section: index of the section the chunk starts in.
        mirrored: whether the move's mirror image opens the chunk.
        amplitude: scale applied to the move's offsets.
    """

    name: str
    start_frame: int
    end_frame: int
    section: int
    mirrored: bool
    amplitude: float


@dataclass(frozen=True)
class ProceduralDance:
    """The result of :func:`generate_dance`.

    Attributes:
        motion: the motion VMD (bone keys with curves and an IK key enabling the leg IK at frame 0);
            write it with :func:`choreocam.formats.vmd.write_vmd`.
        moves: the chunks in time order.
        contacts: (F, 2) bool, whether the left / right foot is planted at each output frame
            (F = :func:`~choreocam.geometry.interpolation.frame_count` of the last key at ``fps``, the
            frame count :func:`choreocam.convert.mmd_playback.bake_motion` gives by default).
        model_name: the model name in the VMD header.
        fps: output frame rate of ``contacts`` and the move frames.
    """

    motion: VmdMotion
    moves: tuple[MovePlacement, ...]
    contacts: np.ndarray
    model_name: str
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.contacts.shape[0])


# -- the skeleton's proportions -------------------------------------------------------------------
@dataclass(frozen=True)
class _Rest:
    center: np.ndarray  # (3,) センター rest position
    hip: np.ndarray  # (2, 3) 足 (hip joint) relative to センター, left / right
    ankle: np.ndarray  # (2, 3) 足首 rest positions
    leg: np.ndarray  # (2,) hip → knee → ankle length


@functools.lru_cache(maxsize=1)
def _rest() -> _Rest:
    sk = build_mannequin().skeleton
    pos = {n: np.asarray(p, np.float64) for n, p in zip(sk.names, sk.positions, strict=True)}
    center = pos[_CENTER]
    hip = np.stack([pos[s + "足"] - center for s in FEET])
    ankle = np.stack([pos[s + "足首"] for s in FEET])
    leg = np.array([np.linalg.norm(pos[s + "ひざ"] - pos[s + "足"]) + np.linalg.norm(pos[s + "足首"] - pos[s + "ひざ"])
                    for s in FEET])
    return _Rest(center=center, hip=hip, ankle=ankle, leg=leg)


# -- input validation -----------------------------------------------------------------------------
def beat_grid_times(name: str, values: object, *, allow_empty: bool) -> np.ndarray:
    """Validated (N,) float64 times in seconds, finite and strictly increasing (``name`` is quoted in errors).

    Raises:
        ConfigError: not numbers, not 1-d, not finite, not increasing, or empty when not ``allow_empty``.
    """
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a 1-d sequence of times in seconds, "
                          f"got {type(values).__name__}") from None
    if arr.ndim != 1:
        raise ConfigError(f"{name}: expected a 1-d array of times in seconds, got shape {arr.shape}")
    if not allow_empty and len(arr) < 2:
        raise ConfigError(f"{name} is empty or has a single beat: expected at least 2 beat times")
    if not np.isfinite(arr).all():
        raise ConfigError(f"{name}: every time must be finite")
    if len(arr) > 1 and not (np.diff(arr) > 0).all():
        k = int(np.argmax(np.diff(arr) <= 0))
        raise ConfigError(f"{name} must be strictly increasing: entry {k + 1} ({arr[k + 1]:.4f} s) follows "
                          f"{arr[k]:.4f} s")
    return arr


def song_sections(sections: object, duration: float, last_beat: float, tol: float) -> np.ndarray:
    """Validated (S, 3) float64 rows (start s, end s, energy) covering 0 .. at least ``last_beat`` without gaps.

    ``sections`` are triples or objects with ``start_s``, ``end_s`` and ``energy``; ``tol`` is the
    tolerance in seconds of the coverage checks.

    Raises:
        ConfigError: malformed, unsorted, overlapping or gapped sections, or energy outside 0..1.
    """
    rows = []
    try:
        items = list(sections)  # type: ignore[call-overload]
    except TypeError:
        raise ConfigError(f"sections: expected a sequence of (start_s, end_s, energy), got "
                          f"{type(sections).__name__}") from None
    for k, s in enumerate(items):
        if all(hasattr(s, a) for a in ("start_s", "end_s", "energy")):
            row = (s.start_s, s.end_s, s.energy)
        else:
            try:
                row = tuple(s)
            except TypeError:
                row = ()
        try:
            vals = [float(v) for v in row]
        except (TypeError, ValueError):
            vals = []
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
            raise ConfigError(f"sections[{k}] = {s!r}: expected (start_s, end_s, energy) finite numbers")
        rows.append(vals)
    if not rows:
        raise ConfigError("sections is empty: expected sections (start_s, end_s, energy) covering the song")
    arr = np.array(rows)
    for k, (a, b, e) in enumerate(arr):
        if not b > a:
            raise ConfigError(f"sections[{k}] ends at {b} s, not after its start {a} s")
        if not 0.0 <= e <= 1.0:
            raise ConfigError(f"sections[{k}] has energy {e}: expected 0..1")
    gaps = np.abs(arr[1:, 0] - arr[:-1, 1])
    if arr[0, 0] > tol or arr[-1, 1] < last_beat - tol or arr[-1, 1] > duration + tol or (gaps > tol).any():
        raise ConfigError(f"sections do not cover the song without gaps or overlaps: they must run in time order "
                          f"from 0 to at least the last beat ({last_beat:.4f} s) and at most duration_s = "
                          f"{duration} s, each starting where the previous one ends "
                          f"(got {[(float(a), float(b)) for a, b, _ in arr]})")
    return arr


def bar_start_indices(downbeats: np.ndarray, beats: np.ndarray) -> np.ndarray:
    """int64 indices into ``beats`` of the beats nearest each downbeat (bar starts), unique and sorted.

    Raises:
        ConfigError: a downbeat further than a quarter beat (plus a frame) from every beat.
    """
    if len(downbeats) == 0:
        return np.zeros(0, np.int64)
    idx = np.clip(np.searchsorted(beats, downbeats), 1, len(beats) - 1)
    nearest = np.where(np.abs(beats[idx - 1] - downbeats) <= np.abs(beats[idx] - downbeats), idx - 1, idx)
    interval = np.diff(beats)[np.clip(nearest, 0, len(beats) - 2)]
    off = np.abs(beats[nearest] - downbeats)
    bad = np.nonzero(off > 0.25 * interval + 1.0 / MMD_FPS)[0]
    if len(bad):
        k = int(bad[0])
        raise ConfigError(f"downbeat_times[{k}] = {downbeats[k]:.4f} s is not on a beat (nearest beat "
                          f"{beats[nearest[k]]:.4f} s): downbeats must be a subset of beat_times")
    return np.unique(nearest)


def _positive(name: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{name} = {v!r}: expected a positive finite number")
    return float(v)


# -- planning -------------------------------------------------------------------------------------
@dataclass
class _Chunk:
    start: int  # beat index
    end: int
    move: Move  # as placed (mirrored if ``mirrored``)
    mirrored: bool
    section: int
    energy: float
    amplitude: float


def _plan(beats: np.ndarray, bar_starts: np.ndarray, sections: np.ndarray, moves: tuple[Move, ...],
          cfg: DanceConfig, rng: np.random.Generator) -> list[_Chunk]:
    last = len(beats) - 1
    if len(bar_starts) == 0:
        bar_starts = np.arange(0, last, 4)
    starts = [int(s) for s in bar_starts if s < last]
    if not starts or starts[0] > 0:
        starts.insert(0, 0)  # the pickup before the first downbeat
    bounds = starts + [last]

    def section_at(beat: int) -> int:
        return int(np.clip(np.searchsorted(sections[:, 0], beats[beat], side="right") - 1, 0, len(sections) - 1))

    energies = np.array([m.energy for m in moves])
    chunks: list[_Chunk] = []
    previous = -1
    k = 0
    while k < len(starts):
        sec = section_at(bounds[k])
        e = float(sections[sec, 2])
        n_bars = 1
        if k + 2 < len(bounds) and section_at(bounds[k + 1]) == sec:
            if rng.random() < cfg.two_bar_probability * (1.0 - e):
                n_bars = 2
        w = np.exp(-0.5 * ((energies - e) / cfg.energy_width) ** 2) + 1e-6
        if previous >= 0:
            w[previous] *= cfg.repeat_penalty
        w = w / w.sum() if w.sum() > 0 else np.full(len(moves), 1.0 / len(moves))
        choice = int(rng.choice(len(moves), p=w))
        mirrored = bool(moves[choice].mirror and rng.random() < 0.5)
        jitter = 1.0 + cfg.jitter * (2.0 * rng.random() - 1.0)
        amplitude = cfg.intensity * (cfg.min_amplitude + (1.0 - cfg.min_amplitude) * e) * jitter
        move = mirror_move(moves[choice]) if mirrored else moves[choice]
        chunks.append(_Chunk(bounds[k], bounds[k + n_bars], move, mirrored, sec, e, amplitude))
        previous = choice
        k += n_bars
    return chunks


@dataclass
class _Event:
    """A pose placed in the dance."""

    beat: float  # absolute beat index
    pose: Pose
    first: bool  # the first pose of a move repetition (unlisted feet return to stance)
    yaw: float  # heading, degrees (MMD rotation about y)
    amplitude: float


def _events(chunks: list[_Chunk], last_beat: int) -> list[_Event]:
    events: list[_Event] = []
    base = 0.0
    for ch in chunks:
        length = ch.end - ch.start
        reps = math.ceil(length / ch.move.beats)
        alt = mirror_move(ch.move) if ch.move.mirror else ch.move
        yaw = base
        for r in range(reps):
            move = alt if r % 2 else ch.move
            first = True
            for pose in move.poses:
                offset = r * move.beats + pose.beat
                if offset >= length:
                    break
                yaw = base + pose.turn
                events.append(_Event(ch.start + offset, pose, first, yaw, ch.amplitude))
                first = False
            base = 360.0 * round(yaw / 360.0)
    events.append(_Event(float(last_beat), Pose(0.0), True, base, 0.0))
    return events


# -- tracks ---------------------------------------------------------------------------------------
def _yaw_rotate(yaw_deg: np.ndarray, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate (x, z) by MMD's rotation about y (the same formula the playback applies)."""
    a = np.radians(yaw_deg)
    c, s = np.cos(a), np.sin(a)
    return x * c + z * s, -x * s + z * c


def _foot_track(events: list[_Event], side: int, rest: _Rest, step_height: float) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (beat, [x, z, lift, yaw]) of one foot's ankle target, piecewise linear in beats."""
    key = FEET[side]
    stance = rest.ankle[side]
    vals = []
    x, z, yaw = float(stance[0]), float(stance[2]), 0.0
    for ev in events:
        offset = ev.pose.feet.get(key)
        if offset is None and ev.first:
            offset = (0.0, 0.0, 0.0)
        if offset is None:
            lift = 0.0
        else:
            lx = stance[0] + ev.amplitude * offset[0]
            lz = stance[2] + ev.amplitude * offset[2]
            xs, zs = _yaw_rotate(np.array(ev.yaw), np.array(lx), np.array(lz))
            x, z, yaw, lift = float(xs), float(zs), ev.yaw, ev.amplitude * offset[1]
        vals.append((ev.beat, x, z, lift, yaw, ev.amplitude))
    return foot_step_breakpoints(vals, step_height=step_height, full_step=1.2)


def foot_step_breakpoints(vals: list[tuple[float, ...]], *, step_height: float, full_step: float
                          ) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints of a foot from its targets per event, with a lifted step between planted positions.

    Args:
        vals: per event ``(beat, x, z, lift, yaw, amplitude)``, in time order.
        step_height: lift at the middle of a full step (length units of x, z).
        full_step: a step this long (or longer) is lifted by the whole ``step_height``; shorter ones
            by proportionally less, at least half.

    Returns:
        ``(beats (K,), points (K, 4))``: x, z, lift, yaw at each breakpoint, piecewise linear in beats.
        A foot that moves or turns between two planted events stays put until half a beat before
        the second, is lifted at a quarter beat before it and lands on it.
    """
    beats: list[float] = [vals[0][0]]
    points: list[tuple[float, ...]] = [vals[0][1:5]]
    for (b0, x0, z0, l0, y0, _), (b1, x1, z1, l1, y1, amp1) in zip(vals[:-1], vals[1:], strict=True):
        dist = math.hypot(x1 - x0, z1 - z0)
        if l0 == 0.0 and l1 == 0.0 and (dist > 1e-9 or abs(y1 - y0) > 1e-9):
            s = min(0.5, b1 - b0)
            if b1 - s > b0 + _TIE:
                beats.append(b1 - s)
                points.append((x0, z0, 0.0, y0))
            h = step_height * max(amp1, 0.3) * min(1.0, max(0.5, dist / full_step))
            beats.append(b1 - s / 2)
            points.append(((x0 + x1) / 2, (z0 + z1) / 2, h, (y0 + y1) / 2))
        beats.append(b1)
        points.append((x1, z1, l1, y1))
    return np.array(beats), np.array(points)


@dataclass
class _Track:
    """Keys of one bone before encoding."""

    beats: np.ndarray  # (K,) beat index of each key
    translation: np.ndarray  # (K, 3)
    euler: np.ndarray  # (K, 3) degrees (x, y, z), MMD convention, R = Ry Rx Rz


def _lower_body(events: list[_Event], chunks: list[_Chunk], n_beats: int, rest: _Rest, cfg: DanceConfig
                ) -> tuple[dict[str, _Track], np.ndarray]:
    """センター and 足ＩＫ tracks on the quarter-beat grid, plus the feet's lift (2, G)."""
    last = n_beats - 1
    grid = np.arange(last * _QUARTERS + 1) / _QUARTERS
    eb = np.array([ev.beat for ev in events])
    center = np.array([[ev.amplitude * c for c in ev.pose.center] for ev in events])  # (E, 3) dancer frame
    cx, cy, cz = (np.interp(grid, eb, center[:, k]) for k in range(3))
    yaw = np.interp(grid, eb, np.array([ev.yaw for ev in events]))
    starts = np.array([c.start for c in chunks])
    dip = np.array([cfg.bounce * cfg.intensity * (0.3 + 0.7 * c.energy) for c in chunks])
    dip_at = np.where(grid < last, dip[np.clip(np.searchsorted(starts, grid, side="right") - 1, 0, None)], 0.0)
    frac = grid - np.floor(grid)
    bounce = -dip_at * np.abs(1.0 - 2.0 * frac)
    tx, tz = _yaw_rotate(yaw, cx, cz)
    ty = cy + bounce - cfg.plie

    tracks: dict[str, _Track] = {}
    lifts = np.zeros((2, len(grid)))
    goals = []
    for side in range(2):
        fb, fp = _foot_track(events, side, rest, cfg.step_height * cfg.intensity)
        fx, fz, fl, fyaw = (np.interp(grid, fb, fp[:, k]) for k in range(4))
        gy = rest.ankle[side, 1] + fl
        goals.append((fx, gy, fz))
        lifts[side] = fl
        trans = np.stack([fx - rest.ankle[side, 0], fl, fz - rest.ankle[side, 2]], axis=1)
        euler = np.zeros((len(grid), 3))
        euler[:, 1] = fyaw
        tracks[FEET[side] + _IK] = _Track(grid, trans, euler)
    # cap the centre's height so both IK targets stay within reach of the hips
    for side, (gx, gy, gz) in enumerate(goals):
        hx, hz = _yaw_rotate(yaw, np.full_like(yaw, rest.hip[side, 0]), np.full_like(yaw, rest.hip[side, 2]))
        horiz2 = (tx + rest.center[0] + hx - gx) ** 2 + (tz + rest.center[2] + hz - gz) ** 2
        r = cfg.reach * rest.leg[side]
        cap = gy + np.sqrt(np.maximum(r * r - horiz2, 0.0)) - (rest.center[1] + rest.hip[side, 1])
        ty = np.minimum(ty, cap)
    euler = np.zeros((len(grid), 3))
    euler[:, 1] = yaw
    tracks[_CENTER] = _Track(grid, np.stack([tx, ty, tz], axis=1), euler)
    return tracks, lifts


def _upper_body(events: list[_Event], bones: list[str]) -> dict[str, _Track]:
    eb = np.array([ev.beat for ev in events])
    tracks = {}
    for bone in bones:
        base = np.array(BASE_POSE.get(bone, (0.0, 0.0, 0.0)))
        euler = np.array([base + ev.amplitude * np.array(ev.pose.bones.get(bone, (0.0, 0.0, 0.0)))
                          for ev in events])
        tracks[bone] = _Track(eb, np.zeros((len(events), 3)), euler)
    return tracks


# -- keys -----------------------------------------------------------------------------------------
def _continuing(signal: np.ndarray) -> np.ndarray:
    """(K,) bool: whether the channel keeps its direction through each key (False at both ends)."""
    k = signal.shape[0]
    out = np.zeros(k, bool)
    if k < 3:
        return out
    d = np.diff(signal, axis=0)
    a, b = d[:-1], d[1:]
    dot = np.sum(a * b, axis=-1)
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    out[1:-1] = (na > 1e-9) & (nb > 1e-9) & (dot > 0.5 * na * nb)
    return out


def _curves(track_t: np.ndarray, track_r: np.ndarray, ease: float) -> np.ndarray:
    """(K, 4, 4) curves (X, Y, Z, rotation; x1, x2, y1, y2) from each channel's continuity."""
    k = track_t.shape[0]
    a = int(round(127 * ease))
    out = np.empty((k, 4, 4), np.int64)
    signals = [track_t[:, 0:1], track_t[:, 1:2], track_t[:, 2:3], track_r]
    for c, sig in enumerate(signals):
        cont = _continuing(sig)
        start_eased = ~cont[:-1]  # segment j (stored on key j+1) leaves key j
        end_eased = ~cont[1:]
        x1 = np.where(start_eased, a, _LINEAR_THIRD)
        y1 = np.where(start_eased, 0, _LINEAR_THIRD)
        x2 = np.where(end_eased, 127 - a, 127 - _LINEAR_THIRD)
        y2 = np.where(end_eased, 127, 127 - _LINEAR_THIRD)
        out[0, c] = (20, 107, 20, 107)
        out[1:, c, 0], out[1:, c, 1], out[1:, c, 2], out[1:, c, 3] = x1, x2, y1, y2
    return out.astype(np.uint8)


def _bone_rows(name: str, frames: np.ndarray, track: _Track, ease: float, end_frame: int) -> np.ndarray:
    """Structured bone keys of one track: deduplicated frames, held ends, curves, constant runs pruned."""
    # keys rounding onto one frame: the later wins (as in playback)
    keep = np.ones(len(frames), bool)
    keep[:-1] = frames[1:] != frames[:-1]
    frames, t, e = frames[keep], track.translation[keep], track.euler[keep]
    if frames[0] > 0:
        frames, t, e = np.concatenate([[0], frames]), np.concatenate([t[:1], t]), np.concatenate([e[:1], e])
    if frames[-1] < end_frame:
        frames = np.concatenate([frames, [end_frame]])
        t, e = np.concatenate([t, t[-1:]]), np.concatenate([e, e[-1:]])
    curves = _curves(t, e, ease)
    same = np.all(t[1:] == t[:-1], axis=1) & np.all(e[1:] == e[:-1], axis=1)
    redundant = np.zeros(len(frames), bool)
    redundant[1:-1] = same[:-1] & same[1:]
    sel = ~redundant
    rows = np.zeros(int(sel.sum()), BONE_KEY_DTYPE)
    rows["name"] = name.encode("cp932")
    rows["frame"] = frames[sel]
    rows["position"] = t[sel]
    sided_right = name.startswith(SIDED_PREFIXES[1]) and name not in _IK_BONES
    ex, ey, ez = e[sel, 0], e[sel, 1], e[sel, 2]
    if sided_right:  # left-side form → the right bone's MMD rotation
        ey, ez = -ey, -ez
    rows["rotation"] = euler_to_quaternion(np.radians(np.stack([ey, ex, ez], axis=1)), "YXZ")
    rows["interpolation"] = encode_bone_curves(curves[sel])
    return rows


def _contacts(frames: np.ndarray, lift: np.ndarray, translation: np.ndarray, n_frames: int, fps: float
              ) -> np.ndarray:
    """(F,) bool: the foot is on the floor and its target does not move (from its deduplicated keys)."""
    u = sample_times(n_frames, fps)
    idx = np.clip(np.searchsorted(frames, u, side="right") - 1, 0, len(frames) - 1)
    on_key = np.isclose(frames[idx], u)
    still = np.zeros(len(frames), bool)
    still[:-1] = np.all(translation[1:] == translation[:-1], axis=1) & (lift[1:] == 0) & (lift[:-1] == 0)
    still[-1] = lift[-1] == 0
    return np.where(on_key | (u >= frames[-1]) | (u < frames[0]), lift[idx] == 0, still[idx])


# -- the public function --------------------------------------------------------------------------
def generate_dance(
    *,
    beat_times: Sequence[float] | np.ndarray,
    downbeat_times: Sequence[float] | np.ndarray,
    sections: Sequence[object] | np.ndarray,
    duration_s: float,
    seed: int | np.random.Generator,
    config: DanceConfig | None = None,
    fps: float = MMD_FPS,
    model_name: str = DEFAULT_MODEL_NAME,
) -> ProceduralDance:
    """Generate a dance locked to a beat grid (see the module docstring for how).

    Args:
        beat_times: (N,) beat times in seconds, strictly increasing, N >= 2, inside ``[0, duration_s]``,
            at least 4 VMD frames (0.133 s) apart.
        downbeat_times: (M,) bar starts in seconds, each on one of the beats (may be empty: bars of 4 beats).
        sections: the song's sections as ``(start_s, end_s, energy)`` triples (or objects with those
            attributes), energy in 0..1, in time order without gaps or overlaps, from 0 to at least the
            last beat and at most ``duration_s`` (a tail after the last beat, where the dance holds its
            final pose, need not be covered).
        duration_s: song length in seconds (> 0); the motion's last key is at this time.
        seed: seed of the numpy Generator (or a Generator) driving every random choice.
        config: style knobs (default :class:`DanceConfig()`).
        fps: frame rate of the returned contacts and move frames (the VMD keys are always at 30 fps).
        model_name: model name in the VMD header.

    Returns:
        A :class:`ProceduralDance`.

    Raises:
        ConfigError: an input is empty, unsorted, non-finite, outside the song, or ``sections`` do not
            cover the song; the message names the value.
    """
    cfg = DanceConfig() if config is None else config
    if not isinstance(cfg, DanceConfig):
        raise ConfigError(f"config: expected a DanceConfig, got {type(cfg).__name__}")
    duration = _positive("duration_s", duration_s)
    fps = _positive("fps", fps)
    tol = 0.5 / MMD_FPS
    beats = beat_grid_times("beat_times", beat_times, allow_empty=False)
    if beats[0] < -tol or beats[-1] > duration + tol:
        raise ConfigError(f"beat_times must lie in [0, duration_s = {duration}] s, got {beats[0]:.4f}.."
                          f"{beats[-1]:.4f} s")
    gaps = np.diff(beats)
    if gaps.min() < _MIN_BEAT_INTERVAL - 1e-9:
        k = int(np.argmin(gaps))
        raise ConfigError(f"beat_times {k} and {k + 1} are {gaps[k]:.4f} s apart: beats must be at least "
                          f"{_MIN_BEAT_INTERVAL:.4f} s (4 VMD frames) apart")
    downbeats = beat_grid_times("downbeat_times", downbeat_times, allow_empty=True)
    bar_starts = bar_start_indices(downbeats, beats)
    secs = song_sections(sections, duration, float(beats[-1]), tol)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral | np.random.Generator) or \
            (isinstance(seed, numbers.Integral) and seed < 0):
        raise ConfigError(f"seed = {seed!r}: expected a non-negative integer or a numpy Generator")
    rng = np.random.default_rng(seed)
    moves = vocabulary(cfg.vocabulary)
    rest = _rest()

    chunks = _plan(beats, bar_starts, secs, moves, cfg, rng)
    n = len(beats)
    events = _events(chunks, n - 1)
    upper_names = sorted({b for m in moves for p in m.poses for b in p.bones} | set(BASE_POSE))
    tracks = _upper_body(events, upper_names)
    lower, lifts = _lower_body(events, chunks, n, rest, cfg)
    tracks.update(lower)

    beat_index = np.arange(n, dtype=np.float64)

    def vmd_frame(b: np.ndarray) -> np.ndarray:
        return np.floor(np.interp(b, beat_index, beats) * MMD_FPS + 0.5).astype(np.int64)

    end_frame = max(int(math.floor(duration * MMD_FPS + 0.5)), int(vmd_frame(np.array([n - 1.0]))[0]))
    rows = [_bone_rows(name, vmd_frame(tr.beats), tr, cfg.ease, end_frame) for name, tr in tracks.items()]
    motion = VmdMotion.new(model_name=model_name)
    motion.bones = np.concatenate(rows)
    ik = np.zeros(len(_IK_BONES), IK_BONE_DTYPE)
    ik["name"] = [b.encode("cp932") for b in _IK_BONES]
    ik["enabled"] = 1
    motion.ik = [VmdIkKey(frame=0, visible=1, bones=ik)]

    n_frames = frame_count(end_frame, fps)
    contacts = np.zeros((n_frames, 2), bool)
    for side in range(2):
        tr = tracks[FEET[side] + _IK]
        frames = vmd_frame(tr.beats)
        keep = np.ones(len(frames), bool)
        keep[:-1] = frames[1:] != frames[:-1]
        contacts[:, side] = _contacts(frames[keep], lifts[side][keep], tr.translation[keep], n_frames, fps)

    def out_frame(beat: int) -> int:
        return int(math.floor(float(np.interp(beat, beat_index, beats)) * fps + 0.5))

    placements = tuple(MovePlacement(name=c.move.name, start_frame=out_frame(c.start), end_frame=out_frame(c.end),
                                     section=c.section, mirrored=c.mirrored, amplitude=float(c.amplitude))
                       for c in chunks)
    return ProceduralDance(motion=motion, moves=placements, contacts=contacts, model_name=model_name, fps=fps)
