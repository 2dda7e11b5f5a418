"""Shot vocabulary: shot sizes with their framing targets, camera moves, the :class:`Shot` record and body parts.

Coordinates are right-handed, y up, MMD units (as :func:`choreocam.convert.mmd_playback.dcm_joint_positions`
gives). Image coordinates follow the DanceCamera3D visibility test (spec dancecamera3d.md §6.2): a
point at camera coordinates (x right, y up, depth a) sits at X = x / (a·tan(φ/2)), Y = y / (a·tan(φ/2))
with φ the vertical view angle, and it is visible when |X| ≤ 1 and |Y| ≤ 1 — a square frame, whose
height is the picture height. Framing targets are written in these units: the frame spans −1..1
vertically, so a part that fills a fraction ``fill`` of the height spans ``2·fill``.

Sizes, widest first: ``long`` (the whole body small in the frame, with the stage around it),
``full`` (head to toe), ``medium`` (hips up), ``closeup`` (chest up) and ``face`` (neck up).

The head (:class:`Body`): skeletons have no head-top joint, and MMD models have big heads (on
miku_v2 the hair reaches 2.35 units above the eyes, 1.6 × the neck → eyes distance, while an adult
human's crown is about 0.6 × above). The head top is therefore placed along the head's up axis at
``max(0.6 · |eyes − neck|, 0.135 · eye height)`` above the eyes, the eye height being the dancer's
standing eye level above the feet. The head's up axis is the neck → eyes direction turned back by
its median forward tilt (eyes sit in front of the neck), so it follows nods and bows. Five more
crown points — the head top ± 0.45 × that length sideways, 0.6 × behind and the two corners between
(0.8 of the side and 0.7 of the back offsets) — stand for the hair and accessories on top, which
rise when the head rolls, bows or tips back. A head sphere
(centre a fifth of the way from the eyes to the head top and a third of that length behind, radius
0.8 × the eyes → head-top length) stands for the whole head — face, hair — in the framing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.geometry.skeletons import DCM_JOINTS

__all__ = [
    "FRAMING",
    "MOVES",
    "PICTURE_ASPECT",
    "SHOT_SIZES",
    "TIGHT_SIZES",
    "Body",
    "FramingTarget",
    "Move",
    "Shot",
    "ShotSize",
    "resolve_body",
]

ShotSize = Literal["long", "full", "medium", "closeup", "face"]
Move = Literal["static", "dolly_in", "dolly_out", "orbit", "crane", "follow"]

#: Shot sizes from widest to tightest.
SHOT_SIZES: tuple[str, ...] = ("long", "full", "medium", "closeup", "face")
#: Camera moves within a shot.
MOVES: tuple[str, ...] = ("static", "dolly_in", "dolly_out", "orbit", "crane", "follow", "zoom_in", "zoom_out",
                          "dolly_zoom", "orbit_crane", "push_in", "whip")
#: Sizes that cut the body: the whole head must stay in the picture with headroom.
TIGHT_SIZES: tuple[str, ...] = ("medium", "closeup", "face")
#: Width / height of the picture the camera is composed for (16:9); the DCM frame is its central square.
PICTURE_ASPECT = 16.0 / 9.0


@dataclass(frozen=True)
class FramingTarget:
    """How a shot size frames the dancer.

    Attributes:
        size: the shot size.
        bottom: body level at the bottom of the framed part: ``"feet"``, ``"hips"``, ``"chest"`` or ``"neck"``
            (the top is always the head top). For the tight sizes the frame's bottom edge sits just below it
            (``1 − fill − headroom`` of the frame height): the frame cuts the body there. With the
            targets below the eyes of an MMD model land near the upper third in medium and closeup
            shots, near the centre in a face shot (the whole head, hair included, is in frame).
        fill: fraction of the frame height the framed part (bottom .. head top) fills.
        headroom: fraction of the frame height between the head top and the top edge (the head top
            sits at ``v = 1 − 2·headroom``).
        contain: body parts that must stay inside the frame: ``"all"`` (every joint) or ``"upper"`` (chest,
            shoulders and head), ``"chest"`` (shoulders, neck and head), ``"head"`` (see :meth:`Body.part_points`).
            Every size also keeps the head sphere in the 16:9 picture (:meth:`Body.head_sphere`).
        thirds: horizontal image offset X of the part centre in the DCM units (±1 = the edges of the
            square visibility frame; the rule-of-thirds lines of a 16:9 picture are at ±0.59); 0 = centred.
            The sign is chosen per shot to leave room on the side the dancer faces.
        fov: (min, max) integer vertical view angles in degrees.
        elevation: (min, max) camera elevation above the framed part in degrees (positive looks down).
        smoothing: seconds of the centred low-pass applied to where the camera looks.
    """

    size: str
    bottom: str
    fill: float
    headroom: float
    contain: str
    thirds: float
    fov: tuple[int, int]
    elevation: tuple[float, float]
    smoothing: float

    @property
    def centre_v(self) -> float:
        """Vertical image position (−1..1) of the framed part's centre: top at 1 − 2·headroom."""
        return 1.0 - 2.0 * self.headroom - self.fill


#: Framing target of each shot size.
FRAMING: dict[str, FramingTarget] = {
    "long": FramingTarget("long", "feet", 0.50, 0.17, "all", 0.0, (30, 42), (6.0, 18.0), 1.2),
    "full": FramingTarget("full", "feet", 0.76, 0.12, "all", 0.0, (26, 40), (0.0, 14.0), 0.9),
    "medium": FramingTarget("medium", "hips", 0.72, 0.10, "upper", 0.0, (22, 34), (-3.0, 10.0), 0.8),
    "closeup": FramingTarget("closeup", "chest", 0.76, 0.08, "chest", 0.25, (20, 30), (-3.0, 8.0), 0.6),
    "face": FramingTarget("face", "neck", 0.76, 0.07, "head", 0.3, (18, 26), (-3.0, 6.0), 0.5),
}


@dataclass(frozen=True)
class Shot:
    """One shot of a directed camera.

    Attributes:
        start_frame: first frame of the shot (inclusive).
        end_frame: frame after the last frame (exclusive), so the shot has ``end_frame − start_frame`` frames.
        size: shot size (:data:`SHOT_SIZES`).
        move: camera move (:data:`MOVES`), or ``"unknown"`` for shots classified from someone else's camera.
        azimuth: degrees of the camera around the dancer at the shot start, measured from the line of
            action (the dancer's facing): 0 frontal, positive toward the dancer's left, in (−180, 180].
        side: −1 / +1 the side of the line of action the camera starts on, 0 neutral (frontal or behind).
        fov: integer vertical view angle in degrees (at the shot start).
        elevation: camera elevation in degrees at the shot start (positive looks down).
        roll: Dutch angle in degrees at the shot start (0: level).
    """

    start_frame: int
    end_frame: int
    size: str
    move: str
    azimuth: float = 0.0
    side: int = 0
    fov: int = 30
    elevation: float = 0.0
    roll: float = 0.0

    @property
    def n_frames(self) -> int:
        return self.end_frame - self.start_frame


# -- body parts ----------------------------------------------------------------------------------
#: Joint names the director needs (DCM names); the first group is required in a joint map.
REQUIRED_JOINTS = ("下半身", "首", "頭", "左足", "右足", "左足首", "右足首", "左腕", "右腕")
OPTIONAL_JOINTS = ("上半身", "上半身2", "左目", "右目", "左ひじ", "右ひじ", "左手首", "右手首", "左つま先", "右つま先")
#: The head top sits at least this multiple of the neck → eyes distance above the eyes (human proportions).
HEAD_TOP_ABOVE_EYES = 0.6
#: ... and at least this fraction of the standing eye height (MMD proportions: big heads, hair on top).
HEAD_TOP_STATURE = 0.135
#: Head sphere: centre this fraction of the eyes → head-top length above the eyes ...
HEAD_CENTRE_UP = 0.2
#: ... and this fraction behind them (the eyes are at the front of the head); radius this fraction.
HEAD_CENTRE_BACK = 0.3
HEAD_RADIUS = 0.8
#: Crown points beside and behind the head top, as fractions of the eyes → head-top length.
CROWN_SIDE = 0.45
CROWN_BACK = 0.6


@dataclass(frozen=True, eq=False)
class Body:
    """Per-frame body landmarks of a dancer, right-handed, MMD units.

    Attributes:
        joints: (F, J', 3) the caller's J joints first, then landmarks filled in for missing optional joints.
        n_joints: J, the caller's joint count (the dancer-missing test uses exactly those).
        index: joint name → index in ``joints`` for the landmarks the director uses.
        head_top: (F, 3) estimated top of the head, hair included (module docstring).
        height: robust standing height of the dancer (feet to head top, 90th percentile).
        head_centre: (F, 3) centre of the head sphere (module docstring).
        head_radius: radius of the head sphere.
        crown: (F, 6, 3) the head top and the five other crown points (module docstring).
    """

    joints: np.ndarray
    n_joints: int
    index: Mapping[str, int]
    head_top: np.ndarray
    height: float
    head_centre: np.ndarray
    head_radius: float
    crown: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def dancer(self) -> np.ndarray:
        """(F, J, 3) the caller's joints only."""
        return self.joints[:, : self.n_joints]

    def joint(self, name: str) -> np.ndarray:
        """(F, 3) positions of a landmark."""
        return self.joints[:, self.index[name]]

    def level(self, name: str) -> np.ndarray:
        """(F,) height (y) of a body level: ``feet``, ``hips``, ``chest``, ``neck`` or ``head_top``."""
        j = self.joints
        if name == "feet":
            feet = [self.index[n] for n in ("左足首", "右足首", "左つま先", "右つま先") if n in self.index]
            return j[:, feet, 1].min(axis=1)
        if name == "head_top":
            return self.head_top[:, 1]
        return self.joint({"hips": "下半身", "chest": "上半身2", "neck": "首"}[name])[:, 1]

    def part_points(self, contain: str, *, with_head: bool = True) -> np.ndarray:
        """(F, K, 3) points that must stay in frame for a containment set (``all``/``upper``/``chest``/``head``).

        With ``with_head`` (default) they include the eyes and the head top (:meth:`head_points`);
        without, only the other joints of the set.
        """
        names = {
            "upper": ("上半身2", "首", "頭", "左腕", "右腕"),
            "chest": ("首", "頭", "左腕", "右腕"),
            "head": ("頭",),
        }
        if contain == "all":
            keep = [i for i in range(self.joints.shape[1]) if with_head or i not in self._eye_index()]
            pts = self.joints[:, keep]
        else:
            pts = self.joints[:, [self.index[n] for n in names[contain] if n in self.index]]
        return np.concatenate([pts, self.head_points()], axis=1) if with_head else pts

    def _eye_index(self) -> tuple[int, int]:
        return self.index["左目"], self.index["右目"]

    def head_points(self) -> np.ndarray:
        """(F, 8, 3) the left eye, the right eye and the six crown points: what a tight shot never cuts."""
        return np.concatenate([self.joint("左目")[:, None], self.joint("右目")[:, None], self.crown], axis=1)

    def eyes(self) -> np.ndarray:
        """(F, 3) midpoint of the eyes."""
        return 0.5 * (self.joint("左目") + self.joint("右目"))

    def head_sphere(self, x: np.ndarray, y: np.ndarray, *, frames: slice = slice(None)) -> np.ndarray:
        """(n, 4, 3) the head sphere's extreme points ``centre ± r·x``, ``centre ± r·y`` seen along camera axes.

        Args:
            x, y: (n, 3) camera right and up axes of the n frames ``frames`` selects.
            frames: which frames of the dance (a slice of n frames).
        """
        c = self.head_centre[frames]
        if c.shape[0] != x.shape[0] or x.shape != y.shape:
            raise ConfigError(f"head_sphere needs camera axes for the {c.shape[0]} frames selected, got {x.shape}")
        return c[:, None, :] + self.head_radius * np.stack([x, -x, y, -y], axis=1)

    def core_xz(self) -> np.ndarray:
        """(F, 2) horizontal centre of the trunk (hips, neck and head)."""
        idx = [self.index[n] for n in ("下半身", "首", "頭")]
        return self.joints[:, idx][:, :, [0, 2]].mean(axis=1)

    def facing(self, *, part: str = "body") -> np.ndarray:
        """(F, 3) horizontal facing direction per frame (zero where undefined): (left − right) × up.

        Args:
            part: ``"body"`` (legs and shoulders) or ``"head"`` (the eyes; the shoulders where the
                skeleton has no eyes).
        """
        if part == "head":
            across = self.joint("左目") - self.joint("右目")
            flat = np.linalg.norm(across[:, [0, 2]], axis=-1) < 1e-6
            across = np.where(flat[:, None], self.joint("左腕") - self.joint("右腕"), across)
        elif part == "body":
            across = (self.joint("左足") - self.joint("右足")) + (self.joint("左腕") - self.joint("右腕"))
        else:
            raise ConfigError(f"part must be 'body' or 'head', got {part!r}")
        f = np.stack([-across[:, 2], np.zeros(len(across)), across[:, 0]], axis=-1)  # a × ŷ = (−a_z, 0, a_x)
        n = np.linalg.norm(f, axis=-1, keepdims=True)
        return np.where(n > 1e-9, f / np.maximum(n, 1e-12), 0.0)


def resolve_body(joints: np.ndarray, joint_map: Mapping[str, int] | None = None) -> Body:
    """Validate dancer joints and build their :class:`Body`.

    Args:
        joints: (F, J, 3) finite joint positions, right-handed MMD units. Without ``joint_map`` J must
            be 60 in :data:`choreocam.geometry.skeletons.DCM_JOINTS` order.
        joint_map: DCM joint name → index into ``joints`` for other skeletons; it must name
            :data:`REQUIRED_JOINTS` (missing optional joints fall back to neighbours).

    Raises:
        ConfigError: wrong shape, NaN or infinite values, or a joint map that lacks a required name or
            points outside the joints.
    """
    j = np.asarray(joints)
    if j.ndim != 3 or j.shape[-1] != 3 or j.shape[0] < 2 or j.shape[1] < 1:
        raise ConfigError(f"joints must have shape (frames >= 2, joints, 3), got {j.shape}")
    if not np.issubdtype(j.dtype, np.number):
        raise ConfigError(f"joints must be numeric, got dtype {j.dtype}")
    j = j.astype(np.float64)
    if not np.isfinite(j).all():
        bad = np.argwhere(~np.isfinite(j))[0]
        raise ConfigError(f"joints contain NaN or infinite values (first at frame {bad[0]}, joint {bad[1]})")
    if joint_map is None:
        if j.shape[1] != len(DCM_JOINTS):
            raise ConfigError(f"joints must have {len(DCM_JOINTS)} DCM joints per frame (or pass joint_map), "
                              f"got shape {j.shape}")
        index = {n: i for i, n in enumerate(DCM_JOINTS)}
    else:
        index = {}
        for name, i in dict(joint_map).items():
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 0 <= int(i) < j.shape[1]:
                raise ConfigError(f"joint_map[{name!r}] must be an index in 0..{j.shape[1] - 1}, got {i!r}")
            index[str(name)] = int(i)
        missing = [n for n in REQUIRED_JOINTS if n not in index]
        if missing:
            raise ConfigError(f"joint_map lacks required joints {missing} (DCM names expected)")
    extra: list[np.ndarray] = []
    n_base = j.shape[1]

    def add(name: str, value: np.ndarray) -> None:
        index[name] = n_base + len(extra)
        extra.append(value)

    if "上半身" not in index:
        add("上半身", j[:, index["下半身"]])
    if "上半身2" not in index:
        add("上半身2", j[:, index["下半身"]] + 0.6 * (j[:, index["首"]] - j[:, index["下半身"]]))
    for s in "左右":
        if f"{s}目" not in index:
            add(f"{s}目", j[:, index["頭"]] + 0.5 * (j[:, index["頭"]] - j[:, index["首"]]))
        if f"{s}ひじ" not in index:
            add(f"{s}ひじ", j[:, index[f"{s}腕"]])
        if f"{s}手首" not in index:
            add(f"{s}手首", j[:, index[f"{s}ひじ"]] if f"{s}ひじ" in index else j[:, index[f"{s}腕"]])
    landmarks = j if not extra else np.concatenate([j, np.stack(extra, axis=1)], axis=1)
    crown, centre, radius = _head(landmarks, index)
    body = Body(joints=landmarks, n_joints=n_base, index=index, head_top=crown[:, 0], height=1.0,
                head_centre=centre, head_radius=radius, crown=crown)
    stand = np.percentile(body.level("head_top") - body.level("feet"), 90)
    return Body(joints=landmarks, n_joints=n_base, index=index, head_top=crown[:, 0],
                height=float(max(stand, 1e-3)), head_centre=centre, head_radius=radius, crown=crown)


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, 1e-12), fallback)


def _head(j: np.ndarray, index: Mapping[str, int]) -> tuple[np.ndarray, np.ndarray, float]:
    """Crown points (F, 6, 3; the head top first), head-sphere centre (F, 3) and radius (module docstring)."""
    up_w = np.array([0.0, 1.0, 0.0])
    eyes = 0.5 * (j[:, index["左目"]] + j[:, index["右目"]])
    neck = j[:, index["首"]]
    lateral = j[:, index["左目"]] - j[:, index["右目"]]
    shoulders = j[:, index["左腕"]] - j[:, index["右腕"]]
    lateral = np.where((np.linalg.norm(lateral, axis=-1) > 1e-6)[:, None], lateral, shoulders)
    lateral = _unit(lateral, np.array([1.0, 0.0, 0.0]))
    raw = _unit(eyes - neck, up_w)
    # the neck → eyes direction leans forward (the eyes are in front of the neck): undo its median lean
    # about the head's left-right axis, so that "up" is the head's own up axis
    fwd = _unit(np.cross(lateral, up_w), np.array([0.0, 0.0, 1.0]))
    tilt = float(np.median(np.arctan2((raw * fwd).sum(-1), raw[:, 1])))
    c, s = np.cos(-tilt), np.sin(-tilt)
    k = lateral
    up = raw * c + np.cross(k, raw) * s + k * (k * raw).sum(-1, keepdims=True) * (1.0 - c)
    up = _unit(up, up_w)
    feet_idx = [index[n] for n in ("左足首", "右足首", "左つま先", "右つま先") if n in index]
    eye_height = float(np.percentile(eyes[:, 1] - j[:, feet_idx, 1].min(axis=1), 90))
    length = np.maximum(HEAD_TOP_ABOVE_EYES * np.linalg.norm(eyes - neck, axis=-1),
                        HEAD_TOP_STATURE * max(eye_height, 0.0))
    length = np.maximum(length, 1e-3)
    back = _unit(np.cross(up, lateral), fwd)  # = −forward of the head
    head_top = eyes + length[:, None] * up
    side = (CROWN_SIDE * length)[:, None] * lateral
    behind = (CROWN_BACK * length)[:, None] * back
    crown = np.stack([head_top, head_top + side, head_top - side, head_top + behind,
                      head_top + 0.8 * side + 0.7 * behind, head_top - 0.8 * side + 0.7 * behind], axis=1)
    centre = eyes + (HEAD_CENTRE_UP * length)[:, None] * up + (HEAD_CENTRE_BACK * length)[:, None] * back
    return crown, centre, float(HEAD_RADIUS * np.median(length))


def wrap_degrees(a: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (−180, 180]."""
    a = np.asarray(a, dtype=np.float64)
    return 180.0 - np.mod(180.0 - a, 360.0)


def tan_half(fov: np.ndarray | float) -> np.ndarray:
    """tan(φ/2) of vertical view angles in degrees."""
    return np.tan(np.asarray(fov, dtype=np.float64) * (math.pi / 360.0))
