"""The move vocabulary of the procedural dance (:mod:`choreocam.synth.dance`), as data.

A :class:`Move` is a few key poses (:class:`Pose`) on beat offsets. Nothing here is code per
move: the generator reads the poses and turns them into VMD keys, so the same vocabulary can be
retargeted to another skeleton (the SMPL skeleton of the synthetic datasets) by mapping bone
names and the angle convention below.

Conventions of the data (the MMD model frame of :mod:`choreocam.convert.mannequin`: left-handed,
y up, the dancer faces −z, its left side at +x; MMD units of a 20-unit-tall figure):

* **Bone angles** are Euler angles in degrees ``(x, y, z)``, offsets from the generator's base pose
  (:data:`BASE_POSE`, itself an offset from the model's rest pose), applied in the bone's parent
  frame as ``R = Ry · Rx · Rz`` (``z`` first). For the trunk and head (上半身, 上半身2, 首, 頭,
  下半身): ``x < 0`` bends forward, ``y > 0`` twists towards the dancer's right, ``z > 0`` leans
  to the dancer's right. Bones of a side (names starting with 左 or 右) are written in the
  **left-side form** for both sides, so a symmetric pose has equal numbers on both sides: for
  腕 (upper arm) ``z > 0`` raises the arm sideways (the rest pose hangs 35° below horizontal;
  65 brings a base-pose arm to horizontal), ``y > 0`` swings it forwards; for ひじ (elbow)
  ``y > 0`` bends the forearm forwards, ``z > 0`` raises it in the frontal plane; for 肩
  (shoulder) ``z > 0`` shrugs. The generator turns a right-side triple ``(x, y, z)`` into the
  MMD rotation ``(x, −y, −z)`` (the mirror image through the x = 0 plane).
* **center** ``(x, y, z)``: offset of センター in the dancer's frame (turned with the dancer),
  MMD units (``x > 0``: towards the dancer's left; ``y < 0``: down; ``z < 0``: forwards).
* **turn**: the dancer's heading in degrees relative to the move's start (MMD's rotation of
  センター about y; positive turns the dancer towards its right).
* **feet**: per foot (``"左"``, ``"右"``) an offset ``(x, lift, z)`` of the ankle from its stance
  position in the dancer's frame, MMD units. A listed foot is placed there at the pose (on the
  floor when ``lift == 0``); an unlisted foot stays where it is (planted), except at the move's
  first pose, where unlisted feet go back to their stance. Moving a foot between two poses on the
  floor is a step: the generator lifts it during the last half beat before the pose.

Offsets (angles, center, feet) are scaled by the amplitude the section's energy asks for; turns
are not. A move's :attr:`Move.energy` (0..1) is the section energy it suits best.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from choreocam.core.errors import ConfigError

__all__ = [
    "BASE_POSE",
    "FEET",
    "MOVES",
    "SIDED_PREFIXES",
    "VOCABULARIES",
    "Move",
    "Pose",
    "mirror_move",
    "vocabulary",
]

Euler = tuple[float, float, float]
Vec3 = tuple[float, float, float]

#: The foot keys of :attr:`Pose.feet` (left, right).
FEET = ("左", "右")
#: Name prefixes of the bones of a side (left, right).
SIDED_PREFIXES = ("左", "右")
_ZERO: Vec3 = (0.0, 0.0, 0.0)


def _frozen(mapping: Mapping[str, Vec3] | None) -> Mapping[str, Vec3]:
    items = {} if mapping is None else mapping
    return MappingProxyType({str(k): (float(v[0]), float(v[1]), float(v[2])) for k, v in items.items()})


@dataclass(frozen=True)
class Pose:
    """One key pose of a move.

    Attributes:
        beat: offset from the move's start, in beats (a multiple of 0.5, ``0 <= beat < Move.beats``).
        bones: bone name → Euler offset in degrees (module docstring); bones not listed take the base pose.
        center: センター offset ``(x, y, z)`` in the dancer's frame, MMD units.
        turn: heading relative to the move's start, degrees.
        feet: ``"左"``/``"右"`` → ankle offset ``(x, lift, z)`` from stance, dancer's frame, MMD units.
    """

    beat: float
    bones: Mapping[str, Euler] = field(default_factory=dict)
    center: Vec3 = _ZERO
    turn: float = 0.0
    feet: Mapping[str, Vec3] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "bones", _frozen(self.bones))
        object.__setattr__(self, "feet", _frozen(self.feet))
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))
        if not (math.isfinite(self.beat) and self.beat >= 0 and (2 * self.beat) == round(2 * self.beat)):
            raise ConfigError(f"Pose.beat {self.beat!r}: expected a non-negative multiple of 0.5")
        bad = sorted(set(self.feet) - set(FEET))
        if bad:
            raise ConfigError(f"Pose.feet has keys {bad}: expected only {FEET}")
        if any(v[1] < 0 for v in self.feet.values()):
            raise ConfigError(f"Pose.feet at beat {self.beat}: a foot lift must be >= 0")


@dataclass(frozen=True)
class Move:
    """A move: key poses over ``beats`` beats.

    Attributes:
        name: unique name in a vocabulary.
        kind: category (``"sway"``, ``"step"``, ``"arms"``, ``"turn"``, ``"jump"``, ``"hit"``, ``"kick"``, ...).
        beats: length in beats; the generator repeats or cuts the move to fill a phrase chunk.
        energy: section energy (0..1) the move suits best.
        poses: key poses in increasing :attr:`Pose.beat`, the first at beat 0.
        mirror: whether the mirror image is allowed (the generator alternates it on repeats).
    """

    name: str
    kind: str
    beats: int
    energy: float
    poses: tuple[Pose, ...]
    mirror: bool = True

    def __post_init__(self) -> None:
        if self.beats < 1:
            raise ConfigError(f"move {self.name!r}: beats must be >= 1, got {self.beats}")
        if not 0.0 <= self.energy <= 1.0:
            raise ConfigError(f"move {self.name!r}: energy {self.energy} outside 0..1")
        beats = [p.beat for p in self.poses]
        if not beats or beats[0] != 0.0 or any(b >= a for a, b in zip(beats[1:], beats[:-1], strict=False)) \
                or beats[-1] >= self.beats:
            raise ConfigError(f"move {self.name!r}: pose beats {beats} must increase from 0 and stay below "
                              f"{self.beats}")
        if any(abs(b.turn - a.turn) > 90.0 for a, b in zip(self.poses[:-1], self.poses[1:], strict=True)):
            raise ConfigError(f"move {self.name!r}: consecutive poses may turn by at most 90 degrees")


def _mirror_name(bone: str) -> str:
    if bone.startswith("左"):
        return "右" + bone[1:]
    if bone.startswith("右"):
        return "左" + bone[1:]
    return bone


def _mirror_pose(pose: Pose, *, beat: float | None = None) -> Pose:
    bones = {}
    for name, (x, y, z) in pose.bones.items():
        sided = name[:1] in SIDED_PREFIXES
        bones[_mirror_name(name)] = (x, y, z) if sided else (x, -y, -z)
    feet = {_mirror_name(side): (-x, lift, z) for side, (x, lift, z) in pose.feet.items()}
    cx, cy, cz = pose.center
    return Pose(beat=pose.beat if beat is None else beat, bones=bones, center=(-cx, cy, cz), turn=-pose.turn,
                feet=feet)


def mirror_move(move: Move) -> Move:
    """The mirror image of ``move`` (left ↔ right; twists, side leans, sideways offsets and turns negated)."""
    return Move(name=move.name, kind=move.kind, beats=move.beats, energy=move.energy,
                poses=tuple(_mirror_pose(p) for p in move.poses), mirror=move.mirror)


# -- helpers for writing the data -----------------------------------------------------------------
def _both(bone: str, angles: Euler) -> dict[str, Euler]:
    """The same (left-side form) angles on both sides' ``bone``."""
    return {"左" + bone: angles, "右" + bone: angles}


def _p(beat: float, bones: Mapping[str, Euler] | None = None, *, center: Vec3 = _ZERO, turn: float = 0.0,
       feet: Mapping[str, Vec3] | None = None) -> Pose:
    return Pose(beat=beat, bones=dict(bones or {}), center=center, turn=turn, feet=dict(feet or {}))


def _alternate(first: Pose, beats: list[float]) -> list[Pose]:
    """``first`` and its mirror image alternating at ``beats``."""
    out = []
    for k, b in enumerate(beats):
        out.append(_mirror_pose(first, beat=b) if k % 2 else Pose(b, first.bones, first.center, first.turn,
                                                                    first.feet))
    return out


#: Offsets from the model's rest pose that every pose starts from (not scaled by energy): arms
#: lowered from the A-pose and elbows slightly bent, a relaxed standing pose.
BASE_POSE: Mapping[str, Euler] = MappingProxyType({**_both("腕", (0.0, 8.0, -30.0)),
                                                   **_both("ひじ", (0.0, 20.0, 0.0))})

_SWAY_L = _p(0, {"上半身": (0, -6, -4), "頭": (0, 0, 4), "下半身": (0, 0, 3), "左腕": (0, -10, 8),
                 "右腕": (0, 18, -4), "右ひじ": (0, 15, 0)}, center=(0.55, 0, 0))
_NOD = {"頭": (-14, 0, 0), "首": (-5, 0, 0), "上半身": (-4, 0, 0), **_both("肩", (0, 0, 8))}
_NOD_UP = {"頭": (5, 0, 0), "上半身": (2, 0, 0), **_both("肩", (0, 0, -2))}
_CLAP_OPEN = {**_both("腕", (0, 55, 25)), **_both("ひじ", (0, 35, 0)), "上半身": (2, 0, 0)}
_CLAP_SHUT = {**_both("腕", (0, 62, 22)), **_both("ひじ", (0, 52, 0)), "上半身": (-6, 0, 0), "頭": (-6, 0, 0)}
_PUMP_UP = {"右腕": (0, 25, 125), "右ひじ": (0, 55, 0), "上半身": (-4, -8, 2), "頭": (6, 0, 0), "左腕": (0, 20, 10)}
_PUMP_DOWN = {"右腕": (0, 35, 65), "右ひじ": (0, 100, 0), "上半身": (-8, -4, 0), "頭": (-6, 0, 0),
              "左腕": (0, 15, 5)}
_V_POSE = {**_both("腕", (0, -5, 115)), **_both("ひじ", (0, -15, 0)), "上半身": (6, 0, 0), "頭": (10, 0, 0)}
_POINT = {"右腕": (0, 80, 75), "右ひじ": (0, -15, 0), "左腕": (0, -25, 5), "左ひじ": (0, 60, 0),
          "上半身": (-3, -18, 0), "頭": (0, -12, 0), "下半身": (0, 8, 0)}
_ROLL = [(-9, 0, 0), (0, 0, 7), (8, 0, 0), (0, 0, -7)]

MOVES: tuple[Move, ...] = (
    Move("sway", "sway", 4, 0.1, tuple(_alternate(_SWAY_L, [0, 1, 2, 3]))),
    Move("nod_groove", "groove", 4, 0.2, tuple(
        _p(b / 2, _NOD if b % 2 == 0 else {**_NOD_UP, "上半身": (2, 8 if b % 4 == 1 else -8, 0)},
           center=(0, 0, -0.15 if b % 2 == 0 else 0))
        for b in range(8)), mirror=False),
    Move("body_roll", "sway", 4, 0.3, tuple(
        _p(b, {"上半身": _ROLL[b], "上半身2": tuple(0.7 * a for a in _ROLL[(b + 3) % 4]),  # type: ignore[misc]
               "頭": tuple(-0.5 * a for a in _ROLL[b]), **_both("腕", (0, 10, 5 + 6 * (b % 2)))},  # type: ignore[misc]
           center=(0.45 * (b == 1) - 0.45 * (b == 3), 0, 0.35 * (b == 0) - 0.35 * (b == 2)))
        for b in range(4))),
    Move("arm_wave", "arms", 4, 0.3, (
        _p(0, {"左腕": (0, 0, 65), "左ひじ": (0, 0, -35), "左手首": (0, 0, -25)}, center=(0.3, 0, 0)),
        _p(0.5, {"左腕": (0, 0, 75), "左ひじ": (0, 0, 35), "左手首": (0, 0, 30), "右腕": (0, 0, 30)}),
        _p(1, {"左腕": (0, 0, 40), "左ひじ": (0, 0, 25), "右腕": (0, 0, 65), "右ひじ": (0, 0, -35),
               "右手首": (0, 0, -25), "上半身": (0, 0, 3)}, center=(-0.3, 0, 0)),
        _p(1.5, {"右腕": (0, 0, 75), "右ひじ": (0, 0, 35), "右手首": (0, 0, 30), "左腕": (0, 0, 30)}),
        _p(2, {"右腕": (0, 0, 40), "右ひじ": (0, 0, 25), "左腕": (0, 0, 65), "左ひじ": (0, 0, -35),
               "左手首": (0, 0, -25), "上半身": (0, 0, -3)}, center=(0.3, 0, 0)),
        _p(3, {**_both("腕", (0, 30, 55)), **_both("ひじ", (0, 20, 30)), "上半身": (4, 0, 0), "頭": (6, 0, 0)}),
    )),
    Move("step_touch", "step", 4, 0.35, (
        _p(0, {"左腕": (0, 25, 15), "右腕": (0, -10, 5), "上半身": (0, 6, -3)}, center=(0.7, -0.2, 0),
           feet={"左": (1.3, 0, 0)}),
        _p(1, _CLAP_SHUT, center=(1.3, -0.1, 0), feet={"右": (1.3, 0, 0)}),
        _p(2, {"右腕": (0, 25, 15), "左腕": (0, -10, 5), "上半身": (0, -6, 3)}, center=(0.6, -0.2, 0),
           feet={"右": (0, 0, 0)}),
        _p(3, _CLAP_SHUT, center=(0, -0.1, 0), feet={"左": (0, 0, 0)}),
    )),
    Move("clap", "arms", 4, 0.4, tuple(
        _p(b / 2, _CLAP_SHUT if b % 2 else _CLAP_OPEN, center=(0.25 * ((b // 2) % 2 * 2 - 1), 0, 0))
        for b in range(8))),
    Move("step_out_in", "step", 4, 0.45, (
        _p(0, {**_both("腕", (0, 0, 30)), "上半身": (0, 0, -3)}, center=(0.35, -0.1, 0), feet={"左": (1.2, 0, 0)}),
        _p(1, {**_both("腕", (0, -5, 62)), **_both("ひじ", (0, -10, 0)), "頭": (6, 0, 0)}, center=(0, -0.3, 0),
           feet={"右": (-1.2, 0, 0)}),
        _p(2, {**_both("腕", (0, 30, 25)), "上半身": (0, 0, 3)}, center=(-0.35, -0.1, 0), feet={"左": (0, 0, 0)}),
        _p(3, _CLAP_SHUT, center=(0, 0, 0), feet={"右": (0, 0, 0)}),
    )),
    Move("march", "step", 4, 0.5, tuple(
        _p(b / 2, ({"右腕": (0, 35, 5), "左腕": (0, -25, 5), "右ひじ": (0, 40, 0), "上半身": (0, -5, 0)}
                   if b % 4 == 0 else {"左腕": (0, 35, 5), "右腕": (0, -25, 5), "左ひじ": (0, 40, 0),
                                        "上半身": (0, 5, 0)} if b % 4 == 2 else {}),
           center=((-0.3, -0.1, -0.1) if b % 4 == 0 else (0.3, -0.1, -0.1) if b % 4 == 2 else (0, -0.3, 0)),
           feet=({"左": (0, 1.5, -0.9)} if b % 4 == 0 else {"右": (0, 1.5, -0.9)} if b % 4 == 2
                 else {"左": (0, 0, 0), "右": (0, 0, 0)}))
        for b in range(8))),
    Move("hit_pose", "hit", 4, 0.55, (
        _p(0, _V_POSE, center=(0, -0.7, 0), feet={"左": (0.6, 0, 0), "右": (-0.6, 0, 0)}),
        _p(1.5, _V_POSE, center=(0, -0.5, 0), feet={"左": (0.6, 0, 0), "右": (-0.6, 0, 0)}),
        _p(2, _POINT, center=(-0.3, -0.4, 0)),
        _p(3, _POINT, center=(-0.3, -0.3, 0)),
    )),
    Move("turn", "turn", 4, 0.6, tuple(
        _p(k / 2, {**_both("腕", (0, 5, 22 + 8 * (k % 2))), "頭": (0, -6, 0), "上半身": (0, -4, 0)},
           turn=360.0 * k / 7, center=(0, -0.25, 0), feet=({FEET[(k + 1) % 2]: (0, 0, 0)} if k else {}))
        for k in range(8))),
    Move("arm_pump", "arms", 4, 0.7, (
        _p(0, _PUMP_UP, center=(0.2, -0.3, 0)), _p(0.5, _PUMP_DOWN, center=(0.1, -0.1, 0)),
        _p(1, _PUMP_UP, center=(0.2, -0.3, 0)), _p(1.5, _PUMP_DOWN, center=(0.1, -0.1, 0)),
        _mirror_pose(_p(2, _PUMP_UP, center=(0.2, -0.3, 0))),
        _mirror_pose(_p(2.5, _PUMP_DOWN, center=(0.1, -0.1, 0))),
        _mirror_pose(_p(3, _PUMP_UP, center=(0.2, -0.3, 0))),
        _mirror_pose(_p(3.5, _PUMP_DOWN, center=(0.1, -0.1, 0))),
    )),
    Move("kick", "kick", 4, 0.75, (
        _p(0, {**_both("腕", (0, 0, 30))}, center=(-0.45, -0.3, 0)),
        _p(0.5, {**_both("腕", (0, -10, 50)), "上半身": (7, 0, 0)}, center=(-0.5, -0.2, 0.2),
           feet={"左": (0, 2.0, -2.6)}),
        _p(1, {**_both("腕", (0, 0, 30))}, center=(0, -0.35, 0), feet={"左": (0, 0, 0)}),
        _p(2, {**_both("腕", (0, 0, 30))}, center=(0.45, -0.3, 0)),
        _p(2.5, {**_both("腕", (0, -10, 50)), "上半身": (7, 0, 0)}, center=(0.5, -0.2, 0.2),
           feet={"右": (0, 2.0, -2.6)}),
        _p(3, {**_both("腕", (0, 0, 30))}, center=(0, -0.35, 0), feet={"右": (0, 0, 0)}),
    ), mirror=True),
    Move("jump", "jump", 4, 0.85, tuple(
        p for j in (0, 2) for p in (
            _p(j, {**_both("腕", (0, -35, 5)), **_both("ひじ", (0, 20, 0)), "上半身": (-12, 0, 0), "頭": (8, 0, 0)},
               center=(0, -1.3, -0.2)),
            _p(j + 0.5, {**_both("腕", (0, 25, 105)), "上半身": (5, 0, 0), "頭": (6, 0, 0)}, center=(0, 0.9, 0),
               feet={"左": (0, 1.1, 0), "右": (0, 1.1, 0)}),
            _p(j + 1, {**_both("腕", (0, 10, 20)), "上半身": (-8, 0, 0)}, center=(0, -1.1, -0.1),
               feet={"左": (0, 0, 0), "右": (0, 0, 0)}),
            _p(j + 1.5, {**_both("腕", (0, 5, 35))}, center=(0, -0.2, 0)),
        )), mirror=False),
)

#: Named move sets; ``"standard"`` is every move, ``"calm"`` leaves out turns, kicks and jumps.
VOCABULARIES: Mapping[str, tuple[Move, ...]] = MappingProxyType({
    "standard": MOVES,
    "calm": tuple(m for m in MOVES if m.kind not in ("turn", "kick", "jump")),
})


def vocabulary(name: str) -> tuple[Move, ...]:
    """The moves of the vocabulary ``name`` (a key of :data:`VOCABULARIES`).

    Raises:
        ConfigError: unknown name.
    """
    try:
        return VOCABULARIES[name]
    except KeyError:
        raise ConfigError(f"unknown move vocabulary {name!r}: expected one of {sorted(VOCABULARIES)}") from None
