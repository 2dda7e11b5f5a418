"""Procedural, genre-styled dances on the 24-joint SMPL skeleton (the synthetic AIST++ / ChoreoSpectrum3D data).

:func:`generate_smpl_dance` takes the music as plain arrays — a beat grid, downbeats and sections
with an energy each, as :func:`choreocam.synth.music.generate_song` returns them — and an AIST++
genre, and returns a :class:`SmplDance`: per-frame local joint rotations (axis-angle, AIST++'s
``smpl_poses`` layout) and the pelvis translation, at any frame rate (60 fps for AIST++, 20 or
30 fps for the other layouts), plus the feet's contact states and the moves it placed.

Frame (the one of :mod:`choreocam.geometry.smpl`): right-handed, y up, metres, the dancer facing
+z with its left side at +x; rotations are local to the parent joint, joint 0's is the global
orientation. The translation is the pelvis position of EDGE's forward kinematics
(:func:`~choreocam.geometry.smpl.smpl_forward_kinematics` with ``add_pelvis_rest=False``); with
it the floor is the plane ``y = 0`` and a planted foot's ankle is :data:`ANKLE_HEIGHT` above it.

How it is built (deterministic for a given seed):

1. **Phrase plan** (as :mod:`choreocam.synth.dance`): bars start on the downbeats and are grouped
   into chunks of one or two bars, never across a section change; each chunk gets one move of the
   genre's vocabulary, drawn with weight ``w_genre(move) · (exp(−(E_move − e)² / 2σ²) + 0.05)``
   around the section energy ``e`` mapped through the genre's ``energy_bias``/``energy_gain``
   (σ = 0.35, the previous chunk's move penalised). Moves therefore change on bars and phrases.
2. **Poses** are the move data of :mod:`choreocam.synth.moves` (MMD bone names, Euler offsets on
   beat offsets, plus the few genre moves of :data:`EXTRA_MOVES`), placed on the beat grid
   (``time_scale`` beats per move beat) and scaled by the chunk's amplitude. Between two poses
   every channel follows the easing ``s(u) = uᵖ / (uᵖ + (1 − u)ᵖ)`` (``p`` = the genre's ``ease``),
   so the body stops on the poses, i.e. on beats and half beats, harder for hitting genres.
3. **Retargeting** MMD bones → SMPL joints (:data:`BONE_MAP`): an MMD rotation ``Ry·Rx·Rz`` of
   the left-handed file frame becomes ``S·R·S`` (``S = diag(1, 1, −1)``; Euler x and y change sign),
   right-side bones are first mirrored from the moves' left-side form; 上半身 is split over
   spine1/spine2, 下半身 turns the pelvis (spine1 compensates so the trunk follows 上半身 only),
   and the arms are converted from MMD's A-pose rest (35° below horizontal) to SMPL's T-pose
   (the upper arm gets ``R·A``, its children ``Aᵀ·R·A``).
4. **Lower body**: the pelvis carries the moves' weight shifts (1 MMD unit = :data:`MMD_UNIT_M`),
   the turns, a bounce lowest on every beat and a constant knee bend (``plie``); feet are placed in
   world space (a planted foot does not move, a foot moving between two floor poses steps, lifted
   during the last half beat). The pelvis height is capped so both ankles stay within reach, and
   an analytic two-bone IK (knee about its local x axis, hip by swing + twist so the knee points
   along the foot, ankle keeping the foot flat) puts the ankles exactly on their targets.

Times: a fractional beat index ``j`` is at ``interp(j, arange(n), beat_times)`` seconds; output
frame ``k`` is at ``k / fps`` seconds and the dance has ``floor(duration_s · fps + 1e-9)`` frames
(the alignment rule of :mod:`choreocam.audio.features`). Before the first beat the first pose is
held, after the last beat a neutral pose.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from choreocam.audio.aistpp import AISTPP_GENRES
from choreocam.core.errors import ConfigError
from choreocam.geometry.rotations import euler_to_matrix, matrix_to_axis_angle, rotation_about_axis
from choreocam.geometry.smpl import SMPL_N_JOINTS, SMPL_REST_OFFSETS, smpl_forward_kinematics
from choreocam.synth.dance import (
    MovePlacement,
    bar_start_indices,
    beat_grid_times,
    foot_step_breakpoints,
    song_sections,
)
from choreocam.synth.moves import BASE_POSE, FEET, MOVES, Move, Pose, mirror_move
from choreocam.synth.music import STYLES

__all__ = [
    "ANKLE_HEIGHT",
    "BONE_MAP",
    "EXTRA_MOVES",
    "GENRES",
    "MMD_UNIT_M",
    "SMPL_MOVES",
    "GenreStyle",
    "SmplDance",
    "generate_smpl_dance",
    "genre_style",
    "smpl_dance_for_song",
]

Euler = tuple[float, float, float]

#: Metres per MMD unit of the move data (SMPL leg length / the mannequin's leg length, ≈ 0.81 / 9.31).
MMD_UNIT_M = 0.087
#: Height of a planted ankle joint above the floor (y = 0), metres; the foot joint is then ~3 cm up.
ANKLE_HEIGHT = 0.09
#: MMD bone → ((SMPL joint, share of the rotation), ...). 下半身 drives the pelvis (joint 0).
BONE_MAP: Mapping[str, tuple[tuple[int, float], ...]] = MappingProxyType({
    "下半身": ((0, 1.0),), "上半身": ((3, 0.5), (6, 0.5)), "上半身2": ((9, 1.0),), "首": ((12, 1.0),),
    "頭": ((15, 1.0),), "左肩": ((13, 1.0),), "右肩": ((14, 1.0),), "左腕": ((16, 1.0),), "右腕": ((17, 1.0),),
    "左ひじ": ((18, 1.0),), "右ひじ": ((19, 1.0),), "左手首": ((20, 1.0),), "右手首": ((21, 1.0),),
})
_APOSE_DEG = 35.0  # MMD's rest arms hang this far below horizontal
_ARM_CHAINS = {"左": (16, 18, 20), "右": (17, 19, 21)}
_LEGS = ((1, 4, 7), (2, 5, 8))  # (hip, knee, ankle) left, right
_ENERGY_WIDTH = 0.35
_REPEAT_PENALTY = 0.3
_REACH = 0.97  # largest hip-to-ankle distance as a fraction of the straight leg
_TIE = 1e-9


# -- genre-specific moves (same data layout as choreocam.synth.moves) ------------------------------------
def _both(bone: str, angles: Euler) -> dict[str, Euler]:
    return {"左" + bone: angles, "右" + bone: angles}


def _p(beat: float, bones: Mapping[str, Euler] | None = None, *, center: Euler = (0.0, 0.0, 0.0),
       turn: float = 0.0, feet: Mapping[str, Euler] | None = None) -> Pose:
    return Pose(beat=beat, bones=dict(bones or {}), center=center, turn=turn, feet=dict(feet or {}))


def _mirrored(pose: Pose, beat: float) -> Pose:
    """The mirror image of ``pose`` (through a one-pose move and :func:`mirror_move`), placed at ``beat``."""
    one = Move("mirror", "mirror", 1, 0.5, (Pose(0.0, pose.bones, pose.center, pose.turn, pose.feet),))
    q = mirror_move(one).poses[0]
    return Pose(beat=beat, bones=q.bones, center=q.center, turn=q.turn, feet=q.feet)


_BOX = {"左腕": (0, 40, 20), "右腕": (0, 60, 10), "右ひじ": (0, 85, 0), "左ひじ": (0, 60, 0),
        "上半身": (-8, 14, 0), "頭": (-4, -6, 0)}
_TOPROCK_L = _p(0, _BOX, center=(-0.25, -0.45, -0.35), feet={"左": (-0.7, 0, -1.3)})
_OPEN = {**_both("腕", (0, -10, 42)), **_both("ひじ", (0, 30, 0)), "上半身": (4, 0, 0)}
_STOMP_UP = {"上半身": (-15, 0, 0), "上半身2": (-8, 0, 0), **_both("腕", (0, 45, 35)), **_both("ひじ", (0, 90, 0)),
             "頭": (-5, 0, 0)}
_STOMP_DOWN = {"上半身": (-22, 0, 0), "上半身2": (-10, 0, 0), **_both("腕", (0, 20, 10)), **_both("ひじ", (0, 110, 0))}
_CHEST_POP = {"上半身": (10, 0, 0), "上半身2": (12, 0, 0), **_both("腕", (0, 30, 62)), **_both("ひじ", (0, 70, 0)),
              "頭": (8, 0, 0)}
_WHACK_UP = {"左腕": (0, 20, 140), "左ひじ": (0, 100, 0), "右腕": (0, 30, 20), "上半身": (0, -6, 0)}
_WHACK_OUT = {"左腕": (0, 60, 70), "左ひじ": (0, 0, 0), "左手首": (0, 0, 25), "右腕": (0, 25, 25)}

EXTRA_MOVES: tuple[Move, ...] = (
    Move("toprock", "step", 4, 0.6, (
        _TOPROCK_L, _p(1, _OPEN, center=(0, -0.25, 0), feet={"左": (0, 0, 0)}),
        _mirrored(_TOPROCK_L, 2), _p(3, _OPEN, center=(0, -0.25, 0), feet={"右": (0, 0, 0)}),
    )),
    Move("stomp", "hit", 4, 0.8, (
        _p(0, _STOMP_UP, center=(-0.3, -0.9, -0.2), feet={"左": (0, 1.8, -0.3)}),
        _p(0.5, _STOMP_DOWN, center=(0, -1.3, -0.1), feet={"左": (0, 0, 0)}),
        _p(1, _CHEST_POP, center=(0, -0.6, 0)),
        _mirrored(_p(0, _STOMP_UP, center=(-0.3, -0.9, -0.2), feet={"左": (0, 1.8, -0.3)}), 2),
        _mirrored(_p(0, _STOMP_DOWN, center=(0, -1.3, -0.1), feet={"左": (0, 0, 0)}), 2.5),
        _p(3, _CHEST_POP, center=(0, -0.6, 0)),
    )),
    Move("whack", "arms", 4, 0.6, (
        _p(0, _WHACK_UP, center=(0.2, -0.1, 0)), _p(0.5, _WHACK_OUT, center=(0.2, -0.2, 0)),
        _mirrored(_p(0, _WHACK_UP), 1), _mirrored(_p(0, _WHACK_OUT), 1.5),
        _p(2, {**_both("腕", (0, 10, 140)), **_both("ひじ", (0, 95, 0)), "頭": (6, 0, 0)}, center=(0, -0.1, 0)),
        _p(2.5, {**_both("腕", (0, 70, 70)), **_both("ひじ", (0, 0, 0))}, center=(0, -0.3, 0)),
        _p(3, {**_both("腕", (0, 10, 140)), **_both("ひじ", (0, 95, 0))}),
        _p(3.5, {**_both("腕", (0, 40, 40)), **_both("ひじ", (0, 20, 0))}),
    )),
    Move("port_de_bras", "arms", 4, 0.3, (
        _p(0, {**_both("腕", (0, 25, 0)), **_both("ひじ", (0, 35, 0))}),
        _p(1, {**_both("腕", (0, 70, 22)), **_both("ひじ", (0, 45, 0)), "上半身": (2, 0, 0)}, center=(0, 0.2, 0)),
        _p(2, {**_both("腕", (0, 30, 135)), **_both("ひじ", (0, 30, 0)), "上半身": (7, 0, 0), "頭": (9, 0, 0)},
           center=(0, 0.3, 0)),
        _p(3, {**_both("腕", (0, 0, 66)), **_both("ひじ", (0, 10, 0)), "頭": (0, -15, 0)}, center=(0.3, 0, 0),
           feet={"右": (-0.9, 0, -0.4)}),
    )),
    Move("jack", "groove", 4, 0.5, tuple(
        _p(b / 2, {"上半身": (-13, 0, 0), "頭": (-8, 0, 0), **_both("腕", (0, 20, 12))} if b % 2 == 0 else
           {"上半身": (7, 0, 0), "頭": (5, 0, 0), **_both("腕", (0, 5, 18))},
           center=(0, -0.65, -0.25) if b % 2 == 0 else (0, -0.1, 0.15),
           feet={"左": (0.5, 0, 0)} if b == 2 else {"右": (-0.5, 0, 0)} if b == 4 else
           {"左": (0, 0, 0), "右": (0, 0, 0)} if b == 6 else None)
        for b in range(8))),
)
#: Every move a genre may use: :data:`choreocam.synth.moves.MOVES` and :data:`EXTRA_MOVES`.
SMPL_MOVES: tuple[Move, ...] = MOVES + EXTRA_MOVES
_MOVE_INDEX = {m.name: k for k, m in enumerate(SMPL_MOVES)}


# -- genres ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GenreStyle:
    """How one AIST++ genre dances.

    Attributes:
        code: AIST++ genre code (``"BR"`` …, :data:`choreocam.audio.aistpp.AISTPP_GENRES`).
        name: readable name.
        music_style: the :data:`choreocam.synth.music.STYLES` key of the songs it is paired with
            (the tempo comes from the AIST++ music id, not from the style's range).
        weights: move name (:data:`SMPL_MOVES`) → sampling weight (> 0); other moves are not danced.
        intensity: scale of every offset (0 < intensity <= 2).
        energy_bias, energy_gain: the section energy ``e`` becomes ``clip(bias + gain · e, 0, 1)``.
        ease: easing exponent ``p`` (1.5..6): larger stops harder on the poses (hits).
        bounce: pelvis dip on every beat at energy 1, metres.
        plie: constant lowering of the pelvis (knee bend), metres.
        step_height: foot lift of a step at amplitude 1, metres.
        time_scale: beats per move beat (1, or 2 for half-time dancing).
        arms, elbows: extra (left-side form) Euler offsets of both 腕 / ひじ over the base pose, degrees.
        lean: forward bend of the trunk (上半身), degrees.
        two_bar_probability: probability of a two-bar chunk at energy 0 (falls to 0 at energy 1).
    """

    code: str
    name: str
    music_style: str
    weights: Mapping[str, float]
    intensity: float = 1.0
    energy_bias: float = 0.0
    energy_gain: float = 1.0
    ease: float = 2.2
    bounce: float = 0.03
    plie: float = 0.04
    step_height: float = 0.07
    time_scale: int = 1
    arms: Euler = (0.0, 0.0, 0.0)
    elbows: Euler = (0.0, 0.0, 0.0)
    lean: float = 0.0
    two_bar_probability: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "weights", MappingProxyType({str(k): float(v) for k, v in self.weights.items()}))
        if self.music_style not in STYLES:
            raise ConfigError(f"GenreStyle {self.code!r}: music_style {self.music_style!r} is not one of "
                              f"{sorted(STYLES)}")
        unknown = sorted(set(self.weights) - set(_MOVE_INDEX))
        if unknown:
            raise ConfigError(f"GenreStyle {self.code!r}: unknown moves {unknown}; expected names from "
                              f"{sorted(_MOVE_INDEX)}")
        if not self.weights or any(not (math.isfinite(w) and w > 0) for w in self.weights.values()):
            raise ConfigError(f"GenreStyle {self.code!r}: weights must be a non-empty mapping of positive numbers")
        checks = {"intensity": (0.0, 2.0), "energy_bias": (-1.0, 1.0), "energy_gain": (0.0, 2.0),
                  "ease": (1.5, 6.0), "bounce": (0.0, 0.2), "plie": (0.0, 0.25), "step_height": (0.0, 0.3),
                  "lean": (-30.0, 30.0), "two_bar_probability": (0.0, 1.0)}
        for name, (lo, hi) in checks.items():
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and lo <= v <= hi):
                raise ConfigError(f"GenreStyle {self.code!r}: {name} = {v!r}, expected a number in [{lo}, {hi}]")
        if self.intensity <= 0:
            raise ConfigError(f"GenreStyle {self.code!r}: intensity must be > 0, got {self.intensity}")
        if self.time_scale not in (1, 2):
            raise ConfigError(f"GenreStyle {self.code!r}: time_scale must be 1 or 2, got {self.time_scale!r}")


#: The ten AIST++ genres (keys: genre codes).
GENRES: Mapping[str, GenreStyle] = MappingProxyType({g.code: g for g in (
    GenreStyle("BR", "break", "hiphop", {"toprock": 4, "kick": 2, "jump": 2, "turn": 1.5, "step_out_in": 1.5,
                                         "hit_pose": 1, "nod_groove": 1},
               intensity=1.15, energy_bias=0.15, ease=2.2, bounce=0.03, plie=0.10, lean=10,
               arms=(0, 15, 0), elbows=(0, 30, 0)),
    GenreStyle("PO", "pop", "edm", {"hit_pose": 4, "arm_wave": 3, "body_roll": 2, "nod_groove": 1.5,
                                    "step_touch": 1},
               ease=4.5, bounce=0.015, plie=0.03, arms=(0, 10, 10), elbows=(0, 40, 0)),
    GenreStyle("LO", "lock", "funk", {"hit_pose": 3, "arm_pump": 3, "clap": 2, "march": 2, "kick": 1.5,
                                      "step_out_in": 1},
               ease=3.5, bounce=0.03, plie=0.05, arms=(0, 20, 15), elbows=(0, 55, 0)),
    GenreStyle("MH", "middle hip-hop", "hiphop", {"nod_groove": 4, "step_touch": 3, "arm_pump": 2,
                                                  "body_roll": 1.5, "clap": 1},
               ease=2.0, bounce=0.055, plie=0.06, lean=6),
    GenreStyle("LH", "LA hip-hop", "hiphop", {"step_out_in": 3, "nod_groove": 2, "hit_pose": 2, "arm_pump": 2,
                                              "kick": 1.5, "toprock": 1},
               intensity=1.1, ease=2.7, bounce=0.04, plie=0.05, lean=4, elbows=(0, 25, 0)),
    GenreStyle("HO", "house", "house", {"jack": 4, "march": 3, "step_touch": 3, "step_out_in": 2, "kick": 1.5,
                                        "turn": 1},
               ease=2.0, bounce=0.06, plie=0.045, lean=5),
    GenreStyle("WA", "waack", "pop", {"whack": 5, "arm_wave": 2, "hit_pose": 2, "turn": 1, "step_touch": 1},
               intensity=1.15, ease=3.0, bounce=0.015, plie=0.02, arms=(0, 10, 30), elbows=(0, 30, 0)),
    GenreStyle("KR", "krump", "rock", {"stomp": 5, "hit_pose": 2, "arm_pump": 2, "jump": 1.5},
               intensity=1.3, energy_bias=0.3, ease=3.8, bounce=0.04, plie=0.10, lean=14,
               arms=(0, 10, 25), elbows=(0, 60, 0)),
    GenreStyle("JS", "street jazz", "pop", {"turn": 2.5, "kick": 2, "arm_wave": 2, "hit_pose": 2,
                                            "step_out_in": 2, "body_roll": 2, "port_de_bras": 1},
               ease=2.4, bounce=0.02, plie=0.03),
    GenreStyle("JB", "ballet jazz", "ballad", {"port_de_bras": 4, "turn": 3, "sway": 2, "kick": 1, "arm_wave": 1,
                                               "jump": 0.5},
               energy_gain=0.7, ease=1.6, bounce=0.005, plie=0.0, time_scale=2, arms=(0, 20, 15),
               elbows=(0, 25, 0), lean=-3),
)})
assert tuple(GENRES) == AISTPP_GENRES


def genre_style(genre: str | GenreStyle) -> GenreStyle:
    """The :class:`GenreStyle` of an AIST++ genre code (``"BR"`` or ``"gBR"``), or ``genre`` itself.

    Raises:
        ConfigError: unknown genre (the message lists the codes).
    """
    if isinstance(genre, GenreStyle):
        return genre
    code = genre[1:] if isinstance(genre, str) and len(genre) == 3 and genre.startswith("g") else genre
    if not isinstance(code, str) or code not in GENRES:
        raise ConfigError(f"unknown genre {genre!r}: expected one of {' '.join(GENRES)} (optionally prefixed g)")
    return GENRES[code]


# -- results ---------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SmplDance:
    """A dance on the SMPL skeleton (module docstring for the frame and units).

    Attributes:
        poses: float64 ``(F, 24, 3)`` local joint rotations, axis-angle (radians); joint 0 = global orientation.
        trans: float64 ``(F, 3)`` pelvis position, metres (floor at ``y = 0``).
        contacts: bool ``(F, 2)``: the left / right foot is planted (on the floor and not moving to the next frame).
        fps: frame rate.
        genre: the AIST++ genre code.
        moves: the phrase chunks in time order (frames at ``fps``).
        beat_frames: int ``(n_beats,)`` the frame nearest to each beat inside the dance.
    """

    poses: np.ndarray
    trans: np.ndarray
    contacts: np.ndarray
    fps: float
    genre: str
    moves: tuple[MovePlacement, ...]
    beat_frames: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.poses.shape[0])

    @property
    def smpl_poses(self) -> np.ndarray:
        """float64 ``(F, 72)``: :attr:`poses` flattened as AIST++ stores them."""
        return self.poses.reshape(self.n_frames, 3 * SMPL_N_JOINTS)

    def rotation_matrices(self) -> np.ndarray:
        """float64 ``(F, 24, 3, 3)`` local rotation matrices of :attr:`poses`."""
        from choreocam.geometry.rotations import axis_angle_to_matrix  # noqa: PLC0415 - tiny helper

        return np.asarray(axis_angle_to_matrix(self.poses))

    def joints(self) -> np.ndarray:
        """float64 ``(F, 24, 3)`` world joint positions (EDGE's forward kinematics, pelvis at :attr:`trans`)."""
        return np.asarray(smpl_forward_kinematics(self.poses, self.trans))


# -- skeleton ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Legs:
    knee: np.ndarray  # (2, 3) hip → knee offsets
    ankle: np.ndarray  # (2, 3) knee → ankle offsets
    hip: np.ndarray  # (2, 3) pelvis → hip offsets
    stance: np.ndarray  # (2, 3) rest ankle position relative to the pelvis
    max_reach: np.ndarray  # (2,) largest hip–ankle distance the knee solve can reach
    stand_height: float  # pelvis height with straight legs and ankles at ANKLE_HEIGHT


@functools.lru_cache(maxsize=1)
def _legs() -> _Legs:
    off = SMPL_REST_OFFSETS
    knee = np.stack([off[k] for _, k, _ in _LEGS])
    ankle = np.stack([off[a] for _, _, a in _LEGS])
    hip = np.stack([off[h] for h, _, _ in _LEGS])
    stance = hip + knee + ankle
    reach = np.array([_knee_distance(knee[s], ankle[s], np.zeros(1))[0] for s in range(2)])
    extreme = np.array([math.sqrt(max(float(np.dot(knee[s], knee[s]) + np.dot(ankle[s], ankle[s]) + 2 * (
        knee[s, 0] * ankle[s, 0] + np.hypot(*knee[s, 1:]) * np.hypot(*ankle[s, 1:]))), 0.0)) for s in range(2)])
    return _Legs(knee=knee, ankle=ankle, hip=hip, stance=stance, max_reach=np.maximum(reach, extreme * 0.999),
                 stand_height=float(ANKLE_HEIGHT - stance[:, 1].max()))


def _knee_distance(o_k: np.ndarray, o_a: np.ndarray, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    rot_a = np.stack([np.full_like(phi, o_a[0]), c * o_a[1] - s * o_a[2], s * o_a[1] + c * o_a[2]], axis=-1)
    return np.linalg.norm(o_k + rot_a, axis=-1)


# -- planning --------------------------------------------------------------------------------------------
@dataclass
class _Chunk:
    start: int
    end: int
    move: Move
    mirrored: bool
    section: int
    energy: float
    amplitude: float


def _plan(beats: np.ndarray, bar_starts: np.ndarray, sections: np.ndarray, style: GenreStyle,
          rng: np.random.Generator) -> list[_Chunk]:
    last = len(beats) - 1
    if len(bar_starts) == 0:
        bar_starts = np.arange(0, last, 4)
    starts = [int(s) for s in bar_starts if s < last]
    if not starts or starts[0] > 0:
        starts.insert(0, 0)
    bounds = starts + [last]

    def section_at(beat: int) -> int:
        return int(np.clip(np.searchsorted(sections[:, 0], beats[beat], side="right") - 1, 0, len(sections) - 1))

    names = list(style.weights)
    moves = [SMPL_MOVES[_MOVE_INDEX[n]] for n in names]
    prior = np.array([style.weights[n] for n in names])
    energies = np.array([m.energy for m in moves])
    chunks: list[_Chunk] = []
    previous, k = -1, 0
    while k < len(starts):
        sec = section_at(bounds[k])
        e = float(np.clip(style.energy_bias + style.energy_gain * sections[sec, 2], 0.0, 1.0))
        n_bars = 1
        if k + 2 < len(bounds) and section_at(bounds[k + 1]) == sec and \
                rng.random() < style.two_bar_probability * (1.0 - e):
            n_bars = 2
        w = prior * (np.exp(-0.5 * ((energies - e) / _ENERGY_WIDTH) ** 2) + 0.05)
        if previous >= 0 and len(moves) > 1:
            w[previous] *= _REPEAT_PENALTY
        choice = int(rng.choice(len(moves), p=w / w.sum()))
        mirrored = bool(moves[choice].mirror and rng.random() < 0.5)
        jitter = 1.0 + 0.1 * (2.0 * rng.random() - 1.0)
        amplitude = style.intensity * (0.45 + 0.55 * e) * jitter
        move = mirror_move(moves[choice]) if mirrored else moves[choice]
        chunks.append(_Chunk(bounds[k], bounds[k + n_bars], move, mirrored, sec, e, amplitude))
        previous = choice
        k += n_bars
    return chunks


@dataclass
class _Event:
    beat: float
    pose: Pose
    first: bool
    yaw: float  # MMD heading, degrees
    amplitude: float


def _events(chunks: list[_Chunk], last_beat: int, scale: int) -> list[_Event]:
    events: list[_Event] = []
    base = 0.0
    for ch in chunks:
        length = ch.end - ch.start
        span = ch.move.beats * scale
        alt = mirror_move(ch.move) if ch.move.mirror else ch.move
        yaw = base
        for r in range(math.ceil(length / span)):
            move = alt if r % 2 else ch.move
            first = True
            for pose in move.poses:
                offset = r * span + pose.beat * scale
                if offset >= length:
                    break
                yaw = base + pose.turn
                events.append(_Event(ch.start + offset, pose, first, yaw, ch.amplitude))
                first = False
            base = 360.0 * round(yaw / 360.0)
    events.append(_Event(float(last_beat), Pose(0.0), True, base, 0.0))
    return events


# -- interpolation ---------------------------------------------------------------------------------------
def _eased(knots: np.ndarray, values: np.ndarray, at: np.ndarray, power: float) -> np.ndarray:
    """Values ``(K, ...)`` at ``knots`` interpolated at ``at`` with the easing ``uᵖ / (uᵖ + (1 − u)ᵖ)``."""
    if len(knots) == 1:
        return np.broadcast_to(values[0], (len(at),) + values.shape[1:]).copy()
    idx = np.clip(np.searchsorted(knots, at, side="right") - 1, 0, len(knots) - 2)
    u = np.clip((at - knots[idx]) / (knots[idx + 1] - knots[idx]), 0.0, 1.0)
    a, b = u ** power, (1.0 - u) ** power
    s = (a / (a + b)).reshape((-1,) + (1,) * (values.ndim - 1))
    return values[idx] + s * (values[idx + 1] - values[idx])


def _foot_track(events: list[_Event], side: int, legs: _Legs, step_height: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Breakpoints (beat, [x, z, lift, yaw_rh]) of one ankle target in world metres (RH)."""
    key = FEET[side]
    sx, sz = float(legs.stance[side, 0]), float(legs.stance[side, 2])
    vals = []
    x, z, yaw = sx, sz, 0.0
    for ev in events:
        offset = ev.pose.feet.get(key)
        if offset is None and ev.first:
            offset = (0.0, 0.0, 0.0)
        if offset is None:
            lift = 0.0
        else:
            lx = sx + ev.amplitude * offset[0] * MMD_UNIT_M
            lz = sz - ev.amplitude * offset[2] * MMD_UNIT_M  # MMD forward is −z, ours +z
            yaw = -math.radians(ev.yaw)
            c, s = math.cos(yaw), math.sin(yaw)
            x, z = c * lx + s * lz, -s * lx + c * lz
            lift = ev.amplitude * offset[1] * MMD_UNIT_M
        vals.append((ev.beat, x, z, lift, yaw, ev.amplitude))
    return foot_step_breakpoints(vals, step_height=step_height, full_step=0.1)


# -- rotations -------------------------------------------------------------------------------------------
def _mmd_to_smpl(euler_deg: np.ndarray, right_side: bool) -> np.ndarray:
    """(..., 3) MMD Euler degrees (left-side form for a sided bone) → RH rotation matrices (..., 3, 3)."""
    x, y, z = np.radians(euler_deg[..., 0]), np.radians(euler_deg[..., 1]), np.radians(euler_deg[..., 2])
    if right_side:  # the right bone's MMD rotation is (x, −y, −z); S·R·S flips x and y
        angles = np.stack([y, -x, -z], axis=-1)
    else:
        angles = np.stack([-y, -x, z], axis=-1)
    return np.asarray(euler_to_matrix(angles, "YXZ"))


def _rotate_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 2], out[..., 1, 1], out[..., 2, 0], out[..., 2, 2] = c, s, 1.0, -s, c
    return out


def _align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(F, 3, 3) smallest rotations taking the unit vectors ``a`` onto the unit vectors ``b`` (not opposite)."""
    v = np.cross(a, b)
    c = np.sum(a * b, axis=-1)
    k = np.zeros(a.shape[:-1] + (3, 3))
    k[..., 0, 1], k[..., 0, 2], k[..., 1, 0] = -v[..., 2], v[..., 1], v[..., 2]
    k[..., 1, 2], k[..., 2, 0], k[..., 2, 1] = -v[..., 0], -v[..., 1], v[..., 0]
    return np.eye(3) + k + (k @ k) / np.maximum(1.0 + c, 1e-9)[..., None, None]


def _leg_ik(hip_world: np.ndarray, target: np.ndarray, forward: np.ndarray, side: int, legs: _Legs
            ) -> tuple[np.ndarray, np.ndarray]:
    """World hip rotation (F, 3, 3) and knee angle (F,) putting the ankle on ``target`` (analytic two-bone IK)."""
    o_k, o_a = legs.knee[side], legs.ankle[side]
    d_vec = target - hip_world
    d = np.clip(np.linalg.norm(d_vec, axis=-1), 1e-6, None)
    lo = abs(np.linalg.norm(o_k) - np.linalg.norm(o_a)) + 1e-3
    d_goal = np.clip(d, lo, legs.max_reach[side])
    # |o_k + Rx(φ) o_a|² = |o_k|² + |o_a|² + 2 (kx ax + |u||v| cos(φ + β_a − β_k)) with u, v the (y, z) parts
    u, v = o_k[1:], o_a[1:]
    nu, nv = np.hypot(*u), np.hypot(*v)
    beta = math.atan2(v[1], v[0]) - math.atan2(u[1], u[0])
    cos_t = (d_goal ** 2 - o_k @ o_k - o_a @ o_a - 2 * o_k[0] * o_a[0]) / (2 * nu * nv)
    phi = np.arccos(np.clip(cos_t, -1.0, 1.0)) - beta
    phi = np.where(phi < 0, np.arccos(np.clip(cos_t, -1.0, 1.0)) * -1 - beta + 2 * math.pi, phi)
    phi = np.clip(np.mod(phi + math.pi, 2 * math.pi) - math.pi, 0.0, math.radians(160))
    c, s = np.cos(phi), np.sin(phi)
    w = np.stack([o_k[0] + np.full_like(phi, o_a[0]), o_k[1] + c * o_a[1] - s * o_a[2],
                  o_k[2] + s * o_a[1] + c * o_a[2]], axis=-1)  # hip → ankle in the hip's frame
    w_hat = w / np.linalg.norm(w, axis=-1, keepdims=True)
    t_hat = d_vec / d[:, None]
    swing = _align(w_hat, t_hat)
    ez = np.array([0.0, 0.0, 1.0])
    ref = ez - np.sum(w_hat * ez, axis=-1, keepdims=True) * w_hat  # the leg's forward, ⟂ to hip→ankle
    ref_w = np.einsum("fij,fj->fi", swing, ref)
    f_perp = forward - np.sum(forward * t_hat, axis=-1, keepdims=True) * t_hat
    psi = np.arctan2(np.sum(t_hat * np.cross(ref_w, f_perp), axis=-1), np.sum(ref_w * f_perp, axis=-1))
    twist = np.asarray(rotation_about_axis(t_hat, psi))
    return twist @ swing, phi


# -- the public functions --------------------------------------------------------------------------------
def generate_smpl_dance(
    *,
    beat_times: Sequence[float] | np.ndarray,
    downbeat_times: Sequence[float] | np.ndarray,
    sections: Sequence[object] | np.ndarray,
    duration_s: float,
    genre: str | GenreStyle,
    seed: int | np.random.Generator,
    fps: float = 60.0,
) -> SmplDance:
    """Generate a genre-styled SMPL dance locked to a beat grid (module docstring for how).

    Args:
        beat_times: (N,) beat times in seconds, strictly increasing, N >= 2, inside ``[0, duration_s]``,
            at least 0.133 s apart.
        downbeat_times: (M,) bar starts in seconds, each on a beat (may be empty: bars of 4 beats).
        sections: ``(start_s, end_s, energy)`` triples (or objects with those attributes, e.g.
            :class:`choreocam.synth.music.Section`), energy in 0..1, covering 0 to at least the last beat.
        duration_s: song length in seconds (> 0); the dance has ``floor(duration_s · fps + 1e-9)`` frames (>= 1).
        genre: an AIST++ genre code (``"BR"``, ``"gBR"``, …) or a :class:`GenreStyle`.
        seed: non-negative integer seed (or a numpy Generator) of every random choice.
        fps: output frame rate (60 for AIST++, 20 for ChoreoSpectrum3D, 30 for EDGE).

    Returns:
        A :class:`SmplDance`.

    Raises:
        ConfigError: bad beats, downbeats, sections, duration, fps, seed or genre; the message names the value.
    """
    style = genre_style(genre)
    for name, v in (("duration_s", duration_s), ("fps", fps)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"{name} = {v!r}: expected a positive finite number")
    duration, fps = float(duration_s), float(fps)
    n_out = int(math.floor(duration * fps + 1e-9))
    if n_out < 1:
        raise ConfigError(f"duration_s = {duration_s!r} at fps = {fps:g} gives no frame: expected at least 1 / fps s")
    tol = 1.0 / 60.0
    beats = beat_grid_times("beat_times", beat_times, allow_empty=False)
    if beats[0] < -tol or beats[-1] > duration + tol:
        raise ConfigError(f"beat_times must lie in [0, duration_s = {duration}] s, got {beats[0]:.4f}.."
                          f"{beats[-1]:.4f} s")
    if np.diff(beats).min() < 4.0 / 30.0 - 1e-9:
        raise ConfigError("beat_times must be at least 0.1333 s apart (at most 450 BPM)")
    bar_starts = bar_start_indices(beat_grid_times("downbeat_times", downbeat_times, allow_empty=True), beats)
    secs = song_sections(sections, duration, float(beats[-1]), tol)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral | np.random.Generator) or \
            (isinstance(seed, numbers.Integral) and seed < 0):
        raise ConfigError(f"seed = {seed!r}: expected a non-negative integer or a numpy Generator")
    rng = np.random.default_rng(seed)
    legs = _legs()

    chunks = _plan(beats, bar_starts, secs, style, rng)
    n = len(beats)
    events = _events(chunks, n - 1, style.time_scale)
    eb = np.array([ev.beat for ev in events])
    t = np.arange(n_out) / fps
    bf = np.interp(t, beats, np.arange(n, dtype=np.float64))  # fractional beat of every frame
    p = style.ease

    # upper body: Euler offsets per bone (left-side form), base pose and genre offsets added
    extra: dict[str, np.ndarray] = {**{s + "腕": np.array(style.arms, float) for s in FEET},
                                    **{s + "ひじ": np.array(style.elbows, float) for s in FEET},
                                    "上半身": np.array([-style.lean, 0.0, 0.0])}
    bones = list(BONE_MAP)
    euler = np.zeros((len(events), len(bones), 3))
    for j, bone in enumerate(bones):
        base = np.array(BASE_POSE.get(bone, (0.0, 0.0, 0.0))) + extra.get(bone, 0.0)
        euler[:, j] = base + np.array([ev.amplitude * np.array(ev.pose.bones.get(bone, (0.0, 0.0, 0.0)))
                                       for ev in events])
    euler_f = _eased(eb, euler, bf, p)  # (F, B, 3)
    local = np.broadcast_to(np.eye(3), (n_out, SMPL_N_JOINTS, 3, 3)).copy()
    apose = {s: np.asarray(rotation_about_axis("z", math.radians(-_APOSE_DEG if s == "左" else _APOSE_DEG)))
             for s in FEET}
    for j, bone in enumerate(bones):
        right = bone.startswith("右")
        for joint, share in BONE_MAP[bone]:
            rot = _mmd_to_smpl(share * euler_f[:, j], right)
            side = bone[0] if bone[0] in _ARM_CHAINS else None
            if side is not None and joint == _ARM_CHAINS[side][0]:
                rot = rot @ apose[side]
            elif side is not None and joint in _ARM_CHAINS[side][1:]:
                rot = apose[side].T @ rot @ apose[side]
            local[:, joint] = local[:, joint] @ rot if joint in (3, 6) else rot
    lower = local[:, 0].copy()
    local[:, 3] = np.swapaxes(lower, -1, -2) @ local[:, 3]

    # pelvis: weight shifts, turns, bounce, plié; capped so the ankles stay within reach
    center = np.array([[ev.amplitude * c for c in ev.pose.center] for ev in events]) * MMD_UNIT_M
    center[:, 2] *= -1.0
    c_f = _eased(eb, center, bf, p)
    yaw = -np.radians(_eased(eb, np.array([ev.yaw for ev in events]), bf, p))
    heading = _rotate_y(yaw)
    local[:, 0] = heading @ lower
    starts = np.array([c.start for c in chunks])
    depth = np.array([style.bounce * (0.3 + 0.7 * c.energy) for c in chunks])
    dip = np.where(bf < n - 1, depth[np.clip(np.searchsorted(starts, bf, side="right") - 1, 0, None)], 0.0)
    bounce = -dip * (0.5 + 0.5 * np.cos(2.0 * math.pi * (bf - np.floor(bf))))
    trans = np.einsum("fij,fj->fi", heading, c_f)
    trans[:, 1] = legs.stand_height - style.plie + c_f[:, 1] + bounce

    targets, foot_yaw, lifts = [], [], []
    for side in range(2):
        fb, fp = _foot_track(events, side, legs, style.step_height * style.intensity)
        vals = _eased(fb, fp, bf, p)
        targets.append(np.stack([vals[:, 0], ANKLE_HEIGHT + vals[:, 2], vals[:, 1]], axis=1))
        foot_yaw.append(vals[:, 3])
        lifts.append(vals[:, 2])
    hip_off = [np.einsum("fij,j->fi", local[:, 0], legs.hip[s]) for s in range(2)]
    for side in range(2):
        g = targets[side]
        hx, hz = trans[:, 0] + hip_off[side][:, 0] - g[:, 0], trans[:, 2] + hip_off[side][:, 2] - g[:, 2]
        horiz2 = hx ** 2 + hz ** 2
        r = _REACH * legs.max_reach[side]
        cap = g[:, 1] + np.sqrt(np.maximum(r * r - horiz2, 0.0)) - hip_off[side][:, 1]
        trans[:, 1] = np.minimum(trans[:, 1], cap)

    # legs: analytic IK, feet flat along their heading
    for side, (hip, knee, ankle) in enumerate(_LEGS):
        foot_rot = _rotate_y(foot_yaw[side])
        forward = foot_rot[:, :, 2]
        hip_world, phi = _leg_ik(trans + hip_off[side], targets[side], forward, side, legs)
        local[:, hip] = np.swapaxes(local[:, 0], -1, -2) @ hip_world
        knee_rot = np.asarray(rotation_about_axis("x", phi))
        local[:, knee] = knee_rot
        local[:, ankle] = np.swapaxes(hip_world @ knee_rot, -1, -2) @ foot_rot

    poses = np.asarray(matrix_to_axis_angle(local), dtype=np.float64)
    contacts = np.zeros((n_out, 2), bool)
    for side in range(2):
        g = targets[side]
        still = np.ones(n_out, bool)
        still[:-1] = np.all(np.abs(g[1:] - g[:-1]) < 1e-9, axis=1) & (np.abs(foot_yaw[side][1:] -
                                                                            foot_yaw[side][:-1]) < 1e-9)
        contacts[:, side] = still & (lifts[side] <= 1e-12)

    def frame_of(beat: float) -> int:
        return int(math.floor(float(np.interp(beat, np.arange(n), beats)) * fps + 0.5))

    placements = tuple(MovePlacement(name=c.move.name, start_frame=frame_of(c.start), end_frame=frame_of(c.end),
                                     section=c.section, mirrored=c.mirrored, amplitude=float(c.amplitude))
                       for c in chunks)
    bfr = np.floor(beats * fps + 0.5).astype(np.int64)
    return SmplDance(poses=poses, trans=trans, contacts=contacts, fps=fps, genre=style.code, moves=placements,
                     beat_frames=bfr[(bfr >= 0) & (bfr < n_out)])


def smpl_dance_for_song(song: Any, *, genre: str | GenreStyle, seed: int | np.random.Generator,
                        fps: float = 60.0, duration_s: float | None = None) -> SmplDance:
    """:func:`generate_smpl_dance` on a :class:`choreocam.synth.music.Song`'s ground truth.

    Args:
        song: the song (its ``beat_times``, ``downbeat_times``, ``sections`` and ``duration_s`` are used).
        genre, seed, fps: as :func:`generate_smpl_dance`.
        duration_s: length of the dance (default the song's); shorter cuts the dance, never the plan.

    Raises:
        ConfigError: ``song`` lacks the ground truth, or a bad argument.
    """
    if not all(hasattr(song, a) for a in ("beat_times", "downbeat_times", "sections", "duration_s")):
        raise ConfigError(f"song: expected a choreocam.synth.music.Song, got {type(song).__name__}")
    full = float(song.duration_s)
    end = full if duration_s is None else duration_s
    if isinstance(end, bool) or not isinstance(end, numbers.Real) or not (0 < end <= full + 1e-9):
        raise ConfigError(f"duration_s = {duration_s!r}: expected a number in (0, {full:.3f}] (the song's length)")
    sections = [(s.start_s, s.end_s, s.energy) for s in song.sections]
    if sections and sections[-1][1] < full:
        a, _, e = sections[-1]
        sections[-1] = (a, full, e)
    dance = generate_smpl_dance(beat_times=song.beat_times, downbeat_times=song.downbeat_times, sections=sections,
                                duration_s=full, genre=genre, seed=seed, fps=fps)
    n = int(math.floor(float(end) * float(fps) + 1e-9))
    if n >= dance.n_frames:
        return dance
    return SmplDance(poses=dance.poses[:n], trans=dance.trans[:n], contacts=dance.contacts[:n], fps=dance.fps,
                     genre=dance.genre, moves=tuple(m for m in dance.moves if m.start_frame < n),
                     beat_frames=dance.beat_frames[dance.beat_frames < n])

