"""The framing solver: from a shot's plan and the dancer's joints to a dense camera, solved in closed form.

Camera model (right-handed, y up, MMD units; angles in degrees): the camera sits in the direction
o = (cos φ sin ψ, sin φ, cos φ cos ψ) from where it looks, with yaw ψ (0 = on the +z side, which is
in front of a dancer who faces +z) and elevation φ (positive: above, looking down). Its axes are
facing z = −o, right x = (cos ψ, 0, −sin ψ) and up y = o × x; a Dutch angle rolls x and y about z by ρ
(x' = cos ρ·x + sin ρ·y, y' = cos ρ·y − sin ρ·x). In MMD key values (convention ``"mmd"`` of
:mod:`choreocam.geometry.camera`) this is rotation (−φ, ψ, −ρ) in radians, distance −D and interest
point = the aim point A with z negated. The solve below uses the rolled axes and a per-frame view angle,
so a rolled, rolling, zooming or dolly-zooming shot keeps the same guarantee.

Framing a part (solved, not guessed): the framed part's centre C must appear at image position
(u, v) (DanceCamera3D's tan-normalised units, ±1 = the square visibility frame of spec §6.2), so
eye = C − D·z − D·t·(u·x + v·y) with t = tan(fov/2) and the aim point A = C − D·t·(u·x + v·y).
For a joint p with q = p − C, staying inside a margin m (|X|, |Y| ≤ m) is linear in D:

    D ≥ (q·x − m·t·q·z) / (t·(m − u))   and   D ≥ (−q·x − m·t·q·z) / (t·(m + u))

(and the same with y and v), so the smallest distance that keeps every joint of the part inside is
a maximum over joints — exact and vectorized over frames (:func:`required_distance`).

Look-ahead smoothing without losing the guarantee: the aim follows a centred Hann low-pass of C
(half of its window looks ahead). The distance is the Hann low-pass (half-width w) of
max(composition distance, running maximum of the required distance over ±w frames). A
normalised non-negative kernel of half-width w applied to a ±w running maximum never drops below
the original signal, so the smoothed camera still keeps the part inside in every frame, and it
starts backing off before a fast move arrives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import convolve1d, maximum_filter1d

from choreocam.core.errors import ConfigError
from choreocam.director.shots import FRAMING, PICTURE_ASPECT, Body, tan_half, wrap_degrees

__all__ = [
    "ShotCamera",
    "camera_axes",
    "camera_sides",
    "ease_weights",
    "line_of_action",
    "mmd_channels",
    "required_distance",
    "rolled_axes",
    "smooth",
    "solve_shot",
]

#: The closest the camera comes to what it frames, as a fraction of the dancer's height.
MIN_DISTANCE_FRACTION = 0.25
#: The eyes, the head top and the head sphere stay within this fraction of the frame (unless ``margin`` is larger).
HEAD_MARGIN = 0.88
#: Medium and closeup aims follow the running maximum of the head height over ± (smoothing half-width / this).
HEAD_LOOKAHEAD_DIVISOR = 3


def smooth(x: np.ndarray, width: int) -> np.ndarray:
    """Centred Hann low-pass of ``width`` frames (made odd) along axis 0, edges held at the end values."""
    x = np.asarray(x, dtype=np.float64)
    width = int(width) | 1
    if width <= 1 or x.shape[0] < 2:
        return x.copy()
    w = np.hanning(width + 2)[1:-1]
    return convolve1d(x, w / w.sum(), axis=0, mode="nearest")


def camera_axes(yaw: np.ndarray, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and facing axes and the eye direction o for yaw/elevation in degrees: each (..., 3)."""
    psi = np.radians(np.asarray(yaw, dtype=np.float64))
    phi = np.radians(np.asarray(pitch, dtype=np.float64))
    o = np.stack([np.cos(phi) * np.sin(psi), np.sin(phi), np.cos(phi) * np.cos(psi)], axis=-1)
    x = np.stack([np.cos(psi), np.zeros_like(psi), -np.sin(psi)], axis=-1)
    y = np.cross(o, x)
    return x, y, -o, o


def required_distance(
    points: np.ndarray, centre: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray, t: float | np.ndarray,
    *, u: float, v: float, margin: float, margin_x: float | None = None,
) -> np.ndarray:
    """Smallest camera distance per frame that keeps every point inside ``margin`` (module docstring).

    Args:
        points: (n, K, 3) points that must stay inside.
        centre: (n, 3) the framed centre C, which appears at (u, v).
        x, y, z: (n, 3) camera right, up and facing axes.
        t: tan of half the vertical view angle, scalar or (n,).
        u, v: image position of C (|u| < margin_x, |v| < margin).
        margin: the frame edge used, in (0, 1] of the half height.
        margin_x: the horizontal edge in the same units (default ``margin``: the DCM square;
            ``margin · 16/9`` is the 16:9 picture).

    Returns:
        (n,) distances (may be negative when any distance works).
    """
    mx = margin if margin_x is None else float(margin_x)
    if not (abs(u) < mx and abs(v) < margin):
        raise ConfigError(f"the framed centre ({u}, {v}) must lie inside the margin {margin}")
    q = points - centre[:, None, :]
    qx = np.einsum("nkc,nc->nk", q, x)
    qy = np.einsum("nkc,nc->nk", q, y)
    qz = np.einsum("nkc,nc->nk", q, z)
    t = np.asarray(t, dtype=np.float64)
    tt = t[:, None] if t.ndim else t
    mtq = margin * tt * qz
    mxq = mx * tt * qz
    d = np.maximum.reduce([
        (qx - mxq) / (tt * (mx - u)), (-qx - mxq) / (tt * (mx + u)),
        (qy - mtq) / (tt * (margin - v)), (-qy - mtq) / (tt * (margin + v)),
    ])
    return d.max(axis=1)


def mmd_channels(aim: np.ndarray, yaw: np.ndarray, pitch: np.ndarray, distance: np.ndarray,
                 fov: np.ndarray, roll: np.ndarray | float = 0.0) -> np.ndarray:
    """(n, 8) MMD channels [target x, y, z (left-handed), rotation x, y, z, distance, fov] (module docstring);
    ``roll`` (degrees) turns the picture clockwise as seen by the viewer (MMD rotation z = −roll)."""
    n = aim.shape[0]
    return np.column_stack([
        aim[:, 0], aim[:, 1], -aim[:, 2],
        -np.radians(np.broadcast_to(pitch, (n,))), np.radians(np.broadcast_to(yaw, (n,))),
        -np.radians(np.broadcast_to(roll, (n,))),
        -np.broadcast_to(distance, (n,)), np.broadcast_to(fov, (n,)).astype(np.float64),
    ])


def rolled_axes(x: np.ndarray, y: np.ndarray, roll: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """The right and up axes of a camera rolled by ``roll`` degrees about its facing (``mmd_channels``' roll)."""
    r = np.radians(np.asarray(roll, dtype=np.float64))[..., None]
    return np.cos(r) * x + np.sin(r) * y, np.cos(r) * y - np.sin(r) * x


def line_of_action(body: Body, *, fps: float, window_seconds: float = 1.0) -> np.ndarray:
    """(F,) heading of the line of action in degrees: the dancer's facing, smoothed over ``window_seconds``.

    The heading h means the facing direction (sin h, 0, cos h). Where the smoothed facing is
    ill-defined (a spin), the dancer's mean facing over the whole dance (the stage front) is used.
    """
    f = body.facing()
    mean = f.mean(axis=0)
    front = mean / np.linalg.norm(mean) if np.linalg.norm(mean) > 0.2 else np.array([0.0, 0.0, 1.0])
    s = smooth(f, int(round(window_seconds * fps)))
    norm = np.linalg.norm(s, axis=-1)
    s = np.where(norm[:, None] > 0.3, s / np.maximum(norm, 1e-12)[:, None], front)
    return np.degrees(np.arctan2(s[:, 0], s[:, 2]))


def camera_sides(eye: np.ndarray, body: Body, frames: np.ndarray, heading: np.ndarray, *,
                 neutral_degrees: float) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (degrees from the line of action, + toward the dancer's left) and side (−1, 0, +1) of eyes.

    Args:
        eye: (n, 3) camera positions.
        body: the dancer.
        frames: (n,) frames whose dancer position and line of action are used.
        heading: (F,) line-of-action headings (:func:`line_of_action`).
        neutral_degrees: cameras within this many degrees of the line (in front or behind) are neutral.
    """
    centre = body.core_xz()[frames]
    d = eye[:, [0, 2]] - centre
    az = wrap_degrees(np.degrees(np.arctan2(d[:, 0], d[:, 1])) - heading[frames])
    side = np.sign(az).astype(np.int64)
    side[(np.abs(az) < neutral_degrees) | (np.abs(az) > 180.0 - neutral_degrees)] = 0
    return az, side


@dataclass(frozen=True)
class ShotCamera:
    """A shot's dense camera: MMD channels per frame and the pose they describe.

    Attributes:
        channels: (n, 8) [target x, y, z (LH), rotation x, y, z (rad), distance, fov (deg)].
        eye: (n, 3) right-handed eye positions.
        distance: (n,) distance from the eye to the aim point.
        nominal_distance: the composition distance of the framing target.
    """

    channels: np.ndarray
    eye: np.ndarray
    distance: np.ndarray
    nominal_distance: float


def ease_weights(n: int) -> np.ndarray:
    """(n,) smoothstep ease 0 → 1 over n frames (the progress of every move; 0 for a single frame)."""
    x = np.linspace(0.0, 1.0, n) if n > 1 else np.zeros(max(n, 0))
    return x * x * (3.0 - 2.0 * x)


def solve_shot(
    body: Body, start: int, end: int, *, size: str, move: str, yaw: float, elevation: float, fov: int,
    thirds_sign: float, fps: float, margin: float, yaw_delta: float = 0.0, elevation_end: float | None = None,
    dolly_ratio: float = 1.0, smoothing_scale: float = 1.0, head_margin: float | None = None,
    roll: float = 0.0, roll_end: float | None = None, fov_end: float | None = None,
    whip_degrees: float = 0.0, whip_frames: int = 8, push_in: float = 0.0, beat_frames: np.ndarray | None = None,
    aim: str | None = None,
) -> ShotCamera:
    """Solve the camera of one shot over frames ``start .. end − 1`` (module docstring).

    Args:
        body: the dancer.
        start, end: the shot's frames (end exclusive).
        size: shot size (its :data:`~choreocam.director.shots.FRAMING` target applies).
        move: ``static`` (nothing moves; the distance holds the whole shot's dancer), ``follow`` (the
            camera travels with the dancer), ``dolly_in`` / ``dolly_out`` (the distance eases between
            ``dolly_ratio`` × and 1 × the composition distance), ``orbit`` (the yaw eases by ``yaw_delta``)
            or ``crane`` (the elevation eases to ``elevation_end``), ``zoom_in`` / ``zoom_out`` (the camera
            holds, as static, while the view angle eases from ``fov`` to ``fov_end``; the tightest moment
            frames the size) or ``dolly_zoom`` (the view angle eases to ``fov_end`` while the distance keeps
            the dancer's size: the background stretches). Every move but static and the zooms follows the
            dancer.
        yaw, elevation: degrees at the shot start (:func:`camera_axes`).
        fov: integer vertical view angle in degrees.
        thirds_sign: −1, 0 or +1: which side the tight sizes put the dancer (×FramingTarget.thirds).
        fps: frame rate.
        margin: the part must stay within this fraction of the frame (|X|, |Y| ≤ margin).
        smoothing_scale: multiplies the size's smoothing window.
        head_margin: the eyes, the head top and the head sphere stay within this fraction of the frame
            (default :data:`HEAD_MARGIN`; never less than ``margin``).
        roll, roll_end: Dutch angle in degrees at the start, and at the end (a rolling Dutch; default: held).
        fov_end: the view angle at the end of a zoom or dolly-zoom (default: ``fov`` throughout).
            ``orbit_crane`` eases the yaw by ``yaw_delta`` and the elevation to ``elevation_end`` together.
        whip_degrees, whip_frames: a ``whip`` follows the dancer and, in the shot's last ``whip_frames`` frames,
            swings around the dancer by ``whip_degrees`` with an accelerating ease (a whip into the cut; the dancer
            stays framed throughout).
        push_in, beat_frames: a ``push_in`` follows the dancer and steps in on every beat of ``beat_frames``
            (frames of the timeline) inside the shot: the distance shrinks by the fraction ``push_in`` per beat,
            each step eased over a sixth of a second, ending on the size's own distance.
        aim: a joint name of ``body``: the camera aims at its horizontal position instead of the size's own
            centre (the containment rules still hold).
    """
    fr = FRAMING[size]
    n = end - start
    sl = slice(start, end)
    top = body.level("head_top")[sl]
    bottom = body.level(fr.bottom)[sl]
    extent = np.maximum(top - bottom, 0.12 * body.height)
    extent_nom = float(np.percentile(extent, 75))
    xz = body.core_xz()[sl]
    if aim is not None:
        if aim not in body.index:
            raise ConfigError(f"aim joint {aim!r} is not a joint of the dancer")
        xz = body.joint(aim)[sl][:, [0, 2]]
    elif size == "face":
        xz = body.head_centre[sl][:, [0, 2]]
    elif size == "closeup":
        xz = 0.5 * (body.head_centre[sl][:, [0, 2]] + body.joint("首")[sl][:, [0, 2]])
    # medium and closeup hang the frame from the head top; face (its part is the head) and the wide sizes
    # centre the framed part
    hang = size in ("medium", "closeup")
    height = top - 0.5 * extent_nom if hang else 0.5 * (top + bottom)
    centre = np.column_stack([xz[:, 0], height, xz[:, 1]])
    width = max(1, int(round(fr.smoothing * smoothing_scale * fps)))
    half = width // 2
    holds = move in ("static", "zoom_in", "zoom_out")
    if holds:
        centre_s = np.repeat(centre.mean(axis=0, keepdims=True), n, axis=0)
    else:
        if hang and half >= 2:
            # look a little ahead and behind for the highest head: the aim rises before the head does and
            # the head top rarely climbs above its place (the distance guard below handles the rest)
            centre[:, 1] = maximum_filter1d(centre[:, 1], size=2 * (half // HEAD_LOOKAHEAD_DIVISOR) + 1,
                                            mode="nearest")
        centre_s = smooth(centre, width)
    ease = ease_weights(n)
    zooms = fov_end is not None and move in ("zoom_in", "zoom_out", "dolly_zoom")
    fov_t = float(fov) + (float(fov_end) - float(fov)) * ease if zooms else np.full(n, float(fov))
    t = np.asarray(tan_half(fov_t), dtype=np.float64)
    if move == "dolly_zoom":
        d_nom_t = extent_nom / (2.0 * fr.fill * t)  # the dancer's size held as the view angle changes
        d_nom = float(d_nom_t[0])
    else:
        d_nom = extent_nom / (2.0 * fr.fill * float(t.min()))  # a zoom's tightest moment frames the size
        d_nom_t = np.full(n, d_nom)
    roll_t = roll + ((roll_end - roll) * ease if roll_end is not None else 0.0) * np.ones(n)
    yaw_t = yaw + (yaw_delta * ease if move in ("orbit", "orbit_crane") else 0.0)
    if move == "whip" and whip_degrees:
        k = min(max(int(whip_frames), 2), n)
        swing = np.zeros(n)
        swing[n - k:] = (np.arange(1, k + 1) / k) ** 3  # accelerating into the cut
        yaw_t = yaw + whip_degrees * swing
    e_end = elevation if elevation_end is None or move not in ("crane", "orbit_crane") else elevation_end
    pitch_t = elevation + (e_end - elevation) * ease
    shape = np.ones(n)
    if move == "dolly_in":
        shape = 1.0 + (dolly_ratio - 1.0) * (1.0 - ease)
    elif move == "dolly_out":
        shape = 1.0 + (dolly_ratio - 1.0) * ease
    elif move == "push_in" and push_in > 0 and beat_frames is not None:
        inside = np.asarray(beat_frames, np.int64)
        inside = inside[(inside > start) & (inside < end)] - start
        ramp = max(2, int(round(fps / 6.0)))
        u = np.clip((np.arange(n)[None, :] - inside[:, None]) / ramp, 0.0, 1.0)
        steps = (u * u * (3.0 - 2.0 * u)).sum(axis=0)  # 0 before the first beat, one more after each
        shape = (1.0 - push_in) ** (steps - float(inside.size))
    x, y, z, _ = camera_axes(np.broadcast_to(yaw_t, (n,)), np.broadcast_to(pitch_t, (n,)))
    if np.any(roll_t != 0.0):
        x, y = rolled_axes(x, y, roll_t)
    u, v = thirds_sign * fr.thirds, fr.centre_v
    req = required_distance(body.part_points(fr.contain, with_head=False)[sl], centre_s, x, y, z, t, u=u, v=v,
                            margin=margin)
    # the eyes and the head top stay inside the head margin; the whole head (hair included) stays in
    # the 16:9 picture: its sphere's extreme points
    hm = max(margin, HEAD_MARGIN if head_margin is None else head_margin)
    req = np.maximum.reduce([
        req,
        required_distance(body.head_points()[sl], centre_s, x, y, z, t, u=u, v=v, margin=hm),
        required_distance(body.head_sphere(x, y, frames=sl), centre_s, x, y, z, t, u=u, v=v, margin=hm,
                          margin_x=hm * PICTURE_ASPECT),
    ])
    d_min = MIN_DISTANCE_FRACTION * body.height
    if holds:
        dist = np.full(n, max(d_nom, float(req.max()), d_min))
    else:
        guard = maximum_filter1d(req, size=2 * half + 1, mode="nearest") if half else req
        if move == "push_in":  # the beat steps stay sharp; the guard is smoothed alone (still >= req)
            dist = np.maximum(smooth(np.maximum(guard, d_min), width), d_nom_t * shape)
        else:
            dist = smooth(np.maximum.reduce([d_nom_t * shape, guard, np.full(n, d_min)]), width)
    aim = centre_s - (dist * t)[:, None] * (u * x + v * y)
    eye = aim - dist[:, None] * z
    channels = mmd_channels(aim, np.broadcast_to(yaw_t, (n,)), np.broadcast_to(pitch_t, (n,)), dist, fov_t,
                            roll=roll_t)
    return ShotCamera(channels=channels, eye=eye, distance=dist, nominal_distance=d_nom)


def degrees_between(a: float, b: float) -> float:
    """Smallest absolute difference of two angles in degrees."""
    return float(abs(wrap_degrees(a - b)))

