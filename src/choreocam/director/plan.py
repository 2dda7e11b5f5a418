"""Cut and shot planning: where to cut (beats, downbeats, phrases, energy) and what each shot is.

Cuts (:func:`plan_cuts`) are placed the way an editor counts bars. Where the timeline runs on past the song
(a dance longer than its music) or starts before it, the beat grid is continued at the song's tempo, so the
edit goes on cutting on the pulse to the end. From each cut, the next shot's
length is drawn in bars from {1, 2, 3, 4, phrase (8 bars)} (and one or two beats, ¼ and ½ bar, when they are
no shorter than ``min_shot_seconds``) with weights
``exp(−ln²(k / c) / (2σ²))`` (σ = ``shot_length_spread``), where c is set so that the expected length
is the target T = mean_shot · (1 + energy_cut_gain · (1 − 2ē)) of the energy ē of the next two
bars: loud passages get short shots, quiet ones long ones, and the mix varies with the seed; below
half energy the phrase-long shot gets an extra probability weight 0.15 · (1 − 2ē) (the mean stays T
where it can). The
drawn length is snapped to the best cut candidate — every beat (every downbeat with
``downbeat_only``), at least ``min_shot_seconds`` from the last cut and from the end and at most
``max_shot_seconds`` after it — by a cost: distance to the drawn length in bars, plus 0.6 on a plain
beat (0 on a downbeat), −0.8 on a phrase start, minus 0.8 × the energy change there (mean energy one
bar after minus one bar before, over its maximum), plus a small seeded jitter. A phrase start that
comes before the drawn length (and after the minimum length) is cut on: a new phrase gets a new shot.
Occasionally (probability 0.15 × ē) a shot is drawn half a bar longer and plain beats cost no more
than downbeats for that cut, so that a loud passage gets an off-downbeat cut on the third beat.
Variety: after two shots of the same length, that length is drawn a fifth as often and a cut that would
repeat it costs three bars more.

Shots: sizes follow :class:`~choreocam.director.config.DirectorConfig.size_mix`, tilted toward wide
sizes when the music is loud and tight sizes when it is quiet; a cut never keeps the size, and inside a
phrase it prefers one- or two-step cut-ins/cut-outs, at a phrase start bigger changes. Moves are drawn
per size and energy, scaled by ``motion_intensity``, and balanced over the edit: a move that already has
more than its share of the shots so far is drawn less, and none is drawn past ``max_move_share``
(unless nothing else is allowed). Azimuths keep the camera on the side of the line of action the
previous shot ended on (180-degree rule) unless the shot is a deliberate frontal shot; tight shots
stay nearer the front (:data:`MAX_AZIMUTH`), and their azimuth is the allowed one nearest the drawn
azimuth that sees the face best over the whole shot, however the dancer turns (:func:`face_azimuth`);
a tight size whose best view still shows the face in less than 70 % of the shot is replaced by a wide
one (the director's loop): a dancer who turns away is filmed full-length. Variety (in the director's loop):
sizes never go A-B-A-B, a move drawn for two shots in a row is not drawn for the third, and a Dutch shot after
a Dutch shot leans the other way.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.director.config import DirectorConfig
from choreocam.director.shots import FRAMING, MOVES, SHOT_SIZES, wrap_degrees

__all__ = [
    "HIGH_ANGLE", "LOW_ANGLE", "MAX_AZIMUTH", "WHIP_FRAMES", "MovePlan", "allowed_azimuths", "choose_azimuth",
    "choose_move", "choose_size", "choose_special", "choose_style", "face_azimuth", "face_view", "plan_cuts",
    "shot_bars",
]

_BEAT_COST = 0.6
_DOWNBEAT_COST = 0.0
_PHRASE_COST = -0.8
_ENERGY_CHANGE_BONUS = 0.8
_JITTER = 0.25
_BAR_COST = 1.0  # cost of a bar of difference between the drawn and the cut length
_OFFBEAT_PROBABILITY = 0.15  # × energy: chance of a shot half a bar longer (an off-downbeat cut)
_PHRASE_SHOT_WEIGHT = 0.15  # × (1 − 2 energy)+: extra weight of a phrase-long shot in quiet passages
_FACE_FULL, _FACE_NONE = 60.0, 100.0  # face_view: full within 60 degrees, nothing beyond 100
_FACE_PULL = 0.1  # face_azimuth: a score point is worth 900 degrees of moving away from the drawn azimuth
_BALANCE = 4.0  # moves above their fair share of the shots so far are drawn exp(−4 · excess) as often
_REPEAT_COST = 3.0  # plan_cuts: extra cost of a third shot as long as the two before it
_REPEAT_WEIGHT = 0.2  # plan_cuts: a length drawn for the last two shots is drawn this much less for the third
_CAP_FROM = 5  # the max_move_share cap applies from the fifth shot on
#: Shot lengths an editor counts, in bars (the last is a phrase of ``bars_per_phrase`` bars).
SHOT_BARS = (1, 2, 3, 4)
#: Shorter lengths (one beat, two beats), drawn only when they are at least the style's shortest shot.
SHORT_BARS = (0.25, 0.5)
_PHRASE_BARS = 8

#: Largest azimuth from the line of action (degrees) per shot size: the face stays visible in tight shots.
MAX_AZIMUTH: dict[str, float] = {"long": 100.0, "full": 100.0, "medium": 75.0, "closeup": 60.0, "face": 45.0}

#: Moves each size may use.
_SIZE_MOVES: dict[str, tuple[str, ...]] = {
    "long": ("static", "orbit", "crane", "dolly_in", "follow"),
    "full": ("static", "orbit", "crane", "dolly_in", "dolly_out", "follow"),
    "medium": ("static", "follow", "dolly_in", "dolly_out", "orbit", "crane"),
    "closeup": ("static", "follow", "dolly_in", "dolly_out", "orbit"),
    "face": ("static", "follow", "dolly_in"),
}
#: Largest dolly ratio per size: a long shot never starts so wide that the dancer is a speck.
_MAX_DOLLY: dict[str, float] = {"long": 1.2, "full": 1.4, "medium": 1.5, "closeup": 1.5, "face": 1.4}
#: Elevation ranges (degrees, positive looks down) of a low angle (the camera below, looking up) and a high one.
LOW_ANGLE = (-20.0, -6.0)
HIGH_ANGLE = (25.0, 40.0)


def shot_bars(target_bars: float, *, spread: float, choices: tuple[float, ...], long_bonus: float = 0.0
              ) -> np.ndarray:
    """Probabilities of shot lengths ``choices`` (bars) whose mean is ``target_bars`` (module docstring).

    Args:
        target_bars: the wanted mean length in bars (> 0); clipped to the range of ``choices``.
        spread: σ of the log-normal weights (> 0): larger gives a more varied edit.
        choices: the lengths in bars, increasing.
        long_bonus: extra probability (>= 0) of the longest choice, added to the normalised log-normal
            weights before normalising again (the mean is still ``target_bars`` where the bonus allows):
            quiet passages get phrase-long shots.

    Returns:
        (len(choices),) probabilities summing to 1.

    Raises:
        ConfigError: non-positive ``target_bars`` or ``spread``, or no choices.
    """
    k = np.asarray(choices, dtype=np.float64)
    if k.size == 0 or not np.all(k > 0):
        raise ConfigError(f"shot length choices must be positive bar counts, got {choices!r}")
    if not (np.isfinite(target_bars) and target_bars > 0):
        raise ConfigError(f"target_bars must be a positive number of bars, got {target_bars!r}")
    if not (np.isfinite(spread) and spread > 0):
        raise ConfigError(f"spread must be positive, got {spread!r}")
    goal = float(np.clip(target_bars, k.min(), k.max()))

    if not (np.isfinite(long_bonus) and long_bonus >= 0):
        raise ConfigError(f"long_bonus must be a non-negative weight, got {long_bonus!r}")

    def probs(log_c: float) -> np.ndarray:
        w = np.exp(-((np.log(k) - log_c) ** 2) / (2.0 * spread ** 2))
        w = w / w.sum()
        w[-1] += long_bonus  # after normalising: the mean still grows with c
        return w / w.sum()

    lo, hi = float(np.log(k.min())) - 3.0 * spread, float(np.log(k.max())) + 3.0 * spread
    for _ in range(40):  # the mean grows with log c: bisect
        mid = 0.5 * (lo + hi)
        if float(probs(mid) @ k) < goal:
            lo = mid
        else:
            hi = mid
    return probs(0.5 * (lo + hi))


def _continued_grid(beats: np.ndarray, down: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """The beat and downbeat grids continued to the timeline's ends at the median period of their last (first) eight
    beats, so a dance longer than its song is still cut on the song's pulse after (before) the music."""
    if beats.size < 2:
        return beats, down
    tail = float(np.median(np.diff(beats[-9:])))
    head = float(np.median(np.diff(beats[:9])))
    after = beats[-1] + tail * np.arange(1, int((n_frames - 1 - beats[-1]) / tail) + 1)
    before = beats[0] - head * np.arange(int(beats[0] / head), 0, -1)
    per_bar = 4
    if down.size:
        per_bar = max(1, int(round(float(np.median(np.diff(down))) / tail))) if down.size > 1 else 4
    new_after = np.rint(after).astype(np.int64)
    new_before = np.rint(before).astype(np.int64)
    grid = np.unique(np.concatenate([new_before, beats, new_after]))
    grid = grid[(grid >= 0) & (grid < n_frames)]
    if down.size:  # every per_bar-th continued beat from the last (first) downbeat
        last = int(np.searchsorted(beats, down[-1]))
        k_after = np.arange(1, new_after.size + 1) + (beats.size - 1 - last)
        first = int(np.searchsorted(beats, down[0]))
        k_before = np.arange(new_before.size, 0, -1) + first
        down = np.unique(np.concatenate([new_before[k_before % per_bar == 0], down,
                                         new_after[k_after % per_bar == 0]]))
        down = down[(down >= 0) & (down < n_frames)]
    return grid, down


def plan_cuts(
    n_frames: int, *, beat_frames: np.ndarray, downbeat_frames: np.ndarray, phrase_frames: np.ndarray,
    energy: np.ndarray, fps: float, config: DirectorConfig, rng: np.random.Generator,
) -> np.ndarray:
    """Start frames of the shots (module docstring): int64, increasing, the first 0.

    Raises:
        ConfigError: no beat to cut on (``beat_frames`` empty).
    """
    beat_frames = np.unique(np.asarray(beat_frames, dtype=np.int64))
    if beat_frames.size == 0:
        raise ConfigError("the music has no beats to cut on (beats.beat_frames is empty)")
    down = np.unique(np.asarray(downbeat_frames, dtype=np.int64))
    beat_frames, down = _continued_grid(beat_frames, down, n_frames)
    cand = down if config.downbeat_only and down.size else beat_frames
    min_len = max(2, int(round(config.min_shot_seconds * fps)))
    max_len = config.max_shot_seconds * fps
    cand = cand[(cand >= min_len) & (cand <= n_frames - min_len)]
    phrases = np.unique(np.asarray(phrase_frames, dtype=np.int64))
    phrases = phrases[phrases > 0]

    e = np.asarray(energy, dtype=np.float64)
    csum = np.concatenate([[0.0], np.cumsum(e)])

    def mean_e(a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        a, b = np.clip(a, 0, n_frames), np.clip(b, 0, n_frames)
        return (csum[b] - csum[a]) / np.maximum(b - a, 1)

    if down.size > 1:
        bar = float(np.median(np.diff(down)))
    elif beat_frames.size > 1:
        bar = 4.0 * float(np.median(np.diff(beat_frames)))
    else:
        bar = 2.0 * fps
    bar_i = max(1, int(round(bar)))
    change = np.abs(mean_e(cand, cand + bar_i) - mean_e(cand - bar_i, cand))
    node_cost = np.where(np.isin(cand, down), _DOWNBEAT_COST, _BEAT_COST)
    node_cost = np.where(np.isin(cand, phrases), _PHRASE_COST, node_cost)
    if change.size:
        node_cost = node_cost - _ENERGY_CHANGE_BONUS * change / max(float(change.max()), 1e-9)
    jitter = rng.uniform(0.0, _JITTER, size=cand.size)
    node_cost = node_cost + jitter

    phrase_bars = _PHRASE_BARS
    if phrases.size > 1:
        phrase_bars = max(int(round(float(np.median(np.diff(phrases))) / bar)), max(SHOT_BARS) + 1)
    short = tuple(c for c in SHORT_BARS if c * bar >= min_len)  # one- and two-beat shots when the style allows
    choices = (*short, *SHOT_BARS, phrase_bars)
    starts = [0]
    pos = 0
    drawn: list[int] = []
    while True:
        ahead = cand[(cand >= pos + min_len) & (cand - pos <= max_len)]
        if n_frames - pos <= max_len and (ahead.size == 0 or n_frames - pos < min_len + bar_i // 2):
            break
        if ahead.size == 0:
            ahead = cand[cand >= pos + min_len][:1]  # beats too sparse: the next one that is allowed
            if ahead.size == 0:
                break
        e_next = float(mean_e(pos, pos + 2 * bar_i))
        target = config.mean_shot_seconds * fps * (1.0 + config.energy_cut_gain * (1.0 - 2.0 * e_next))
        p = shot_bars(target / bar, spread=config.shot_length_spread, choices=choices,
                      long_bonus=_PHRASE_SHOT_WEIGHT * max(0.0, 1.0 - 2.0 * e_next))
        if len(drawn) >= 2 and drawn[-1] == drawn[-2]:  # variety: no third shot of the same length in a row
            p = p.copy()
            p[drawn[-1]] *= _REPEAT_WEIGHT
            p = p / p.sum()
        pick = int(rng.choice(len(choices), p=p))
        drawn.append(pick)
        length = float(choices[pick]) * bar
        offbeat = rng.random() < _OFFBEAT_PROBABILITY * e_next
        if offbeat:
            length += 0.5 * bar  # a cut on the third beat: plain beats cost no more than downbeats
        goal = pos + length
        if n_frames - goal < min_len and n_frames - pos <= max_len:
            break  # the drawn shot reaches the end: it is the last
        nxt = phrases[(phrases >= pos + min_len) & (phrases <= goal + bar_i // 2)]
        if nxt.size and np.isin(nxt[0], ahead):
            pos = int(nxt[0])  # a new phrase gets a new shot
        else:
            idx = np.searchsorted(cand, ahead)
            nodes = np.minimum(node_cost[idx], jitter[idx]) if offbeat else node_cost[idx]
            cost = _BAR_COST * np.abs(ahead - goal) / bar + nodes
            if len(starts) >= 3 and abs((starts[-1] - starts[-2]) - (starts[-2] - starts[-3])) <= 1:
                # variety: the last two shots were equally long, a third of that length costs three bars more
                cost = cost + _REPEAT_COST * (np.abs((ahead - pos) - (starts[-1] - starts[-2])) <= 1)
            pos = int(ahead[int(np.argmin(cost))])
        starts.append(pos)
    return np.asarray(starts, dtype=np.int64)


def _energy_preference(size_index: int, energy: float, gain: float) -> float:
    ideal = 1.0 - energy  # loud → 0 (long), quiet → 1 (face)
    pos = size_index / (len(SHOT_SIZES) - 1)
    return (1.0 - gain) + gain * float(np.exp(-((pos - ideal) ** 2) / (2 * 0.3 ** 2)))


def choose_size(previous: str | None, energy: float, *, at_phrase: bool, config: DirectorConfig,
                rng: np.random.Generator, exclude: Collection[str] = ()) -> str:
    """A shot size: the configured mix × an energy preference × a cut-in/cut-out preference; never ``previous``.

    Sizes in ``exclude`` are not drawn (unless nothing else has weight).
    """
    w = np.array([config.size_mix[k] * _energy_preference(k, energy, config.energy_size_gain)
                  for k in range(len(SHOT_SIZES))])
    keep = np.array([k not in exclude for k in SHOT_SIZES])
    if (w * keep).sum() > 0:
        w = w * keep
    if previous is not None:
        p = SHOT_SIZES.index(previous)
        steps = np.abs(np.arange(len(SHOT_SIZES)) - p)
        step_w = (np.array([0.0, 0.6, 1.0, 1.0, 0.8]) if at_phrase else np.array([0.0, 1.0, 0.7, 0.25, 0.1]))[steps]
        if (w * step_w).sum() > 0:
            w = w * step_w
    return SHOT_SIZES[int(rng.choice(len(SHOT_SIZES), p=w / w.sum()))]


@dataclass(frozen=True)
class MovePlan:
    """A move's parameters: ``yaw_delta`` (orbit, orbit_crane: degrees), ``elevation_end`` (crane, orbit_crane),
    ``dolly_ratio``, ``fov_end`` (zooms and dolly-zooms: the view angle at the shot's end), ``push_in`` (fraction
    closer per beat), ``whip_degrees`` (the swing into the cut)."""

    move: str
    yaw_delta: float = 0.0
    elevation_end: float | None = None
    dolly_ratio: float = 1.0
    fov_end: float | None = None
    push_in: float = 0.0
    whip_degrees: float = 0.0


def choose_style(size: str, fov: int, *, config: DirectorConfig, rng: np.random.Generator,
                 previous_roll: float = 0.0) -> tuple[tuple[float, float] | None, tuple[float, float] | None]:
    """A shot's angle and roll beyond the classical director's, each drawn only when its probability is positive.

    Returns:
        ``(elevation, roll)``: the elevation range of a low or high angle (None: the size's own range); the roll
        ``(start, end)`` in degrees of a Dutch angle (None: level; a third of them roll through level to the other
        side, the rest hold). Variety: a Dutch shot right after a Dutch shot leans the other way.
    """
    elevation = None
    if config.low_angle_probability + config.high_angle_probability > 0:
        r = rng.random()
        if r < config.low_angle_probability:
            elevation = LOW_ANGLE
        elif r < config.low_angle_probability + config.high_angle_probability:
            elevation = HIGH_ANGLE if size not in ("closeup", "face") else (12.0, 25.0)
    roll = None
    if config.dutch_probability > 0 and rng.random() < config.dutch_probability:
        sign = 1 if rng.random() < 0.5 else -1
        if previous_roll:
            sign = -1 if previous_roll > 0 else 1
        start = float(sign * rng.uniform(*config.dutch_degrees))
        roll = (start, -start if rng.random() < 1 / 3 else start)
    return elevation, roll


#: Frames of a whip's swing at the end of its shot (0.27 s at 30 fps).
WHIP_FRAMES = 8


def choose_special(size: str, fov: int, elevation: float, energy: float, *, config: DirectorConfig,
                   rng: np.random.Generator, exclude: Collection[str] = ()) -> MovePlan | None:
    """A move beyond the classical director's, drawn with the configured probabilities (none drawn when they are 0):
    an in-shot zoom (in or out by 1.25–1.6 × the view angle, the camera holding), a dolly-zoom, an orbit with crane
    (±20–45° around the dancer while rising or sinking 8–18°), a beat-timed push-in (3–7 % closer on every beat,
    more when loud) or a whip (the shot ends in a ±60–100° swing around the dancer over :data:`WHIP_FRAMES` frames).

    Returns:
        The :class:`MovePlan`, or None (:func:`choose_move` decides).
    """
    weights = {"zoom": config.zoom_probability, "dolly_zoom": config.dolly_zoom_probability,
               "orbit_crane": config.orbit_crane_probability, "push_in": config.push_in_probability,
               "whip": config.whip_probability}
    if sum(weights.values()) <= 0:
        return None
    r = rng.random()
    acc = 0.0
    pick = None
    for name, w in weights.items():
        acc += w
        if r < acc:
            pick = name
            break
    if pick is None or pick in exclude or (pick == "zoom" and {"zoom_in", "zoom_out"} & set(exclude)):
        return None
    if pick in ("zoom", "dolly_zoom"):
        ratio = float(rng.uniform(1.25, 1.6))
        wider = rng.random() < 0.5
        end = float(np.clip(fov * ratio if wider else fov / ratio, 8.0, 70.0))
        return MovePlan(("zoom_out" if wider else "zoom_in") if pick == "zoom" else "dolly_zoom", fov_end=end)
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if pick == "orbit_crane":
        rise = float(rng.uniform(8.0, 18.0)) * (1.0 if rng.random() < 0.5 else -1.0)
        lo, hi = FRAMING[size].elevation
        return MovePlan("orbit_crane", yaw_delta=sign * float(rng.uniform(20.0, 45.0)),
                        elevation_end=float(np.clip(elevation + rise, lo - 8.0, hi + 20.0)))
    if pick == "push_in":
        return MovePlan("push_in", push_in=float(0.03 + 0.04 * np.clip(energy, 0.0, 1.0)))
    return MovePlan("whip", whip_degrees=sign * float(rng.uniform(60.0, 100.0)))


def choose_move(size: str, energy: float, elevation: float, *, config: DirectorConfig, rng: np.random.Generator,
                counts: Mapping[str, int] | None = None, exclude: Collection[str] = ()) -> MovePlan:
    """A camera move for a shot of ``size`` at ``energy`` (module docstring).

    Args:
        size: the shot size (its allowed moves apply).
        energy: the shot's mean energy in [0, 1].
        elevation: the shot's start elevation in degrees (a crane rises or sinks from it).
        config: style knobs (``motion_intensity``, ``max_move_share``).
        rng: the director's generator.
        counts: how many shots so far took each move: moves above their share are drawn less, and a
            move is not drawn past ``max_move_share`` of the shots while another is allowed.
        exclude: moves that cannot be used for this shot (e.g. ``static`` when the dancer travels).

    Returns:
        The move and its parameters; ``follow`` when nothing else is allowed.
    """
    intensity = config.motion_intensity
    weights = {
        "static": (1.0 - intensity) * (1.3 - energy) + 0.05,
        "follow": 0.45 * intensity + 0.05,
        "dolly_in": 0.35 * intensity,
        "dolly_out": 0.25 * intensity,
        "orbit": intensity * (0.3 + 0.5 * energy),
        "crane": intensity * (0.25 + 0.4 * energy),
    }
    allowed = [m for m in _SIZE_MOVES[size] if m not in exclude]
    w = np.array([weights[m] for m in allowed])
    if counts is not None and allowed:
        total = sum(int(counts.get(m, 0)) for m in MOVES)
        if total:
            fair = np.array([weights[m] for m in allowed]) / sum(weights.values())
            share = np.array([int(counts.get(m, 0)) for m in allowed]) / total
            w = w * np.exp(-_BALANCE * (share - fair))
            capped = np.array([(int(counts.get(m, 0)) + 1) / (total + 1) > config.max_move_share for m in allowed])
            if total + 1 >= _CAP_FROM and (w * ~capped).sum() > 0:
                w = w * ~capped
    if not allowed or not w.sum() > 0:
        return MovePlan("follow")
    move = allowed[int(rng.choice(len(allowed), p=w / w.sum()))]
    amount = intensity * (0.5 + energy)  # 0 .. 1.5
    if move == "orbit":
        return MovePlan(move, yaw_delta=float(rng.choice([-1.0, 1.0]) * (15.0 + 30.0 * amount)))
    if move == "crane":
        lo, hi = FRAMING[size].elevation
        rise = 10.0 + 12.0 * amount
        end = elevation - rise if rng.random() < 0.5 else elevation + rise
        return MovePlan(move, elevation_end=float(np.clip(end, lo - 5.0, hi + 20.0)))
    if move in ("dolly_in", "dolly_out"):
        return MovePlan(move, dolly_ratio=float(min(1.15 + 0.3 * amount, _MAX_DOLLY[size])))
    return MovePlan(move)


def face_view(head_heading: np.ndarray, camera_yaw: np.ndarray) -> np.ndarray:
    """How well a camera sees the face, per frame, in [0, 1].

    Args:
        head_heading: (n,) degrees the head faces (the heading convention of
            :func:`~choreocam.director.framing.line_of_action`).
        camera_yaw: (n,) or scalar camera yaw in degrees (where the camera sits around the dancer).

    Returns:
        (n,) 1 where the head faces within 60 degrees of the camera, 0 beyond 100 degrees (seen from
        behind or edge-on), linear in between.
    """
    d = np.abs(wrap_degrees(np.asarray(head_heading, np.float64) - np.asarray(camera_yaw, np.float64)))
    return np.clip((_FACE_NONE - d) / (_FACE_NONE - _FACE_FULL), 0.0, 1.0)


def allowed_azimuths(side: int, *, size: str, config: DirectorConfig, step: float = 5.0) -> np.ndarray:
    """Azimuths (degrees from the line of action) a shot of ``size`` may take after a shot that ended on ``side``.

    The frontal zone (within a third of ``neutral_degrees``) and, on the allowed side(s), from
    ``neutral_degrees + 8`` to :data:`MAX_AZIMUTH` of ``size`` every ``step`` degrees.
    """
    lo = config.neutral_degrees + 8.0
    one = np.arange(lo, max(MAX_AZIMUTH[size], lo) + 1e-9, step)
    front = np.linspace(-config.neutral_degrees / 3.0, config.neutral_degrees / 3.0, 3)
    sides = [one, -one] if side == 0 else [side * one]
    return np.concatenate([front, *sides])


def face_azimuth(drawn: float, side: int, *, heading: float, head_heading: np.ndarray, yaw_offsets: np.ndarray,
                 size: str, config: DirectorConfig) -> tuple[float, float]:
    """The allowed azimuth that shows the face best over a shot, preferring the one drawn.

    Args:
        drawn: the azimuth :func:`choose_azimuth` drew (degrees from the line of action).
        side: the side the previous shot ended on (0: free).
        heading: the line of action at the shot start (degrees).
        head_heading: (n,) where the head faces in each frame of the shot (degrees).
        yaw_offsets: (n,) the move's yaw change from the start (an orbit), degrees.
        size: the shot size (:data:`MAX_AZIMUTH`).
        config: style knobs.

    Returns:
        ``(azimuth, score)``: score is the mean :func:`face_view` over the shot.
    """
    cand = np.concatenate([[drawn], allowed_azimuths(side, size=size, config=config)])
    yaw = heading + cand[:, None] + np.asarray(yaw_offsets, np.float64)[None, :]
    view = face_view(np.asarray(head_heading, np.float64)[None, :], yaw).mean(axis=1)
    score = view - _FACE_PULL * np.abs(cand - drawn) / 90.0
    k = int(np.argmax(score))
    return float(cand[k]), float(view[k])


def choose_azimuth(side: int, *, config: DirectorConfig, rng: np.random.Generator, force_neutral: bool = False,
                   size: str = "full") -> float:
    """Degrees from the line of action for a new shot that must not cross to the side ``−side``.

    ``side`` is the side the previous shot ended on (0: free). With probability ``neutral_probability``
    (or ``force_neutral``) the shot is frontal, within a third of ``neutral_degrees``. Otherwise the
    magnitude is drawn from ``neutral_degrees + 8`` to 70 degrees (85 %) or 70 to 100 degrees, and at
    most :data:`MAX_AZIMUTH` of ``size``.
    """
    if size not in MAX_AZIMUTH:
        raise ConfigError(f"size must be one of {SHOT_SIZES}, got {size!r}")
    if force_neutral or rng.random() < config.neutral_probability:
        return float(rng.uniform(-1.0, 1.0) * config.neutral_degrees / 3.0)
    s = side if side != 0 else (1 if rng.random() < 0.5 else -1)
    lo = config.neutral_degrees + 8.0
    magnitude = rng.uniform(lo, 70.0) if rng.random() < 0.85 else rng.uniform(70.0, 100.0)
    top = max(MAX_AZIMUTH[size], lo)
    if magnitude > top:
        magnitude = lo + (magnitude - lo) * (top - lo) / (100.0 - lo)  # squeeze into [lo, top]
    return float(s * magnitude)
