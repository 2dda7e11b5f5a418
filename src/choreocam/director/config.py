"""Style knobs of the classical director (a frozen dataclass; change it with ``dataclasses.replace``)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from choreocam.core.errors import ConfigError
from choreocam.director.shots import SHOT_SIZES

__all__ = ["DirectorConfig"]


@dataclass(frozen=True)
class DirectorConfig:
    """How the director films.

    Attributes:
        mean_shot_seconds: mean shot length at medium energy (the cut rate: 60 / this ≈ shots per minute).
        min_shot_seconds: no shot is shorter (except a song shorter than this, which is one shot).
        max_shot_seconds: shots longer than this are avoided when beats allow (the default lets a quiet
            passage have a phrase-long shot: 8 bars at 120 BPM are 16 s).
        energy_cut_gain: how much the music's energy changes the shot length, in [0, 1): shots last
            ``mean · (1 + gain · (1 − 2·energy))`` on average — shorter when loud, longer when quiet.
        shot_length_spread: in (0, 3], how varied the shot lengths are: σ of the log-normal weights of
            1, 2, 3, 4 and phrase-long shots around that mean (:func:`choreocam.director.plan.shot_bars`).
        size_mix: relative weights of the shot sizes ``long, full, medium, closeup, face`` (SHOT_SIZES order).
        energy_size_gain: in [0, 1], how strongly loud passages favour wide shots and quiet ones tight shots.
        motion_intensity: in [0, 1]; 0 keeps every camera static, 1 makes moves frequent and large.
        max_move_share: in (0, 1], the largest fraction of the shots one camera move may take (the edit
            balances the moves; a move is only drawn past this when nothing else is allowed).
        neutral_degrees: a camera within this many degrees of the line of action is neutral (frontal or
            behind) and resets the 180-degree rule.
        neutral_probability: chance that a shot is a deliberate frontal (neutral) shot.
        margin: the framed part stays within this fraction of the frame (|X|, |Y| ≤ margin, DCM units).
        key_tolerance: largest in-between error of the fitted keys, as a fraction of the camera distance.
        downbeat_only: cut only on downbeats (else any beat, downbeats and phrase starts preferred).
        dutch_probability: chance that a shot is a Dutch angle (rolled by ``dutch_degrees``, either way; a
            third of them roll during the shot); 0 never (the classical style).
        dutch_degrees: (min, max) roll of a Dutch shot in degrees.
        low_angle_probability, high_angle_probability: chance that a shot looks up at the dancer from below
            (elevation −20..−6°) or down from above (25..40°) instead of its size's own range.
        zoom_probability: chance that a shot's move is an in-shot zoom (in or out by a factor 1.25–1.6 of the
            view angle, the camera holding); dolly_zoom_probability: a dolly-zoom (Vertigo) instead;
            orbit_crane_probability, push_in_probability, whip_probability: an orbit with crane, a push-in on the
            beats, a whip into the cut (:func:`choreocam.director.plan.choose_special`). These five add up to at
            most 1.
        fov_scale: in [0.5, 2], multiplies each size's view-angle range (MMD animators film wider than 30°;
            the framing solve moves the camera closer so the size stays).
        seed: seed of the numpy Generator behind every choice; the same seed gives the same camera.
    """

    mean_shot_seconds: float = 3.5
    min_shot_seconds: float = 1.5
    max_shot_seconds: float = 16.0
    energy_cut_gain: float = 0.45
    shot_length_spread: float = 0.5
    size_mix: tuple[float, float, float, float, float] = (0.14, 0.38, 0.24, 0.14, 0.10)
    energy_size_gain: float = 0.6
    motion_intensity: float = 0.5
    max_move_share: float = 0.4
    neutral_degrees: float = 15.0
    neutral_probability: float = 0.2
    margin: float = 0.85
    key_tolerance: float = 0.008
    downbeat_only: bool = False
    dutch_probability: float = 0.0
    dutch_degrees: tuple[float, float] = (8.0, 22.0)
    low_angle_probability: float = 0.0
    high_angle_probability: float = 0.0
    zoom_probability: float = 0.0
    dolly_zoom_probability: float = 0.0
    orbit_crane_probability: float = 0.0
    push_in_probability: float = 0.0
    whip_probability: float = 0.0
    fov_scale: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        def number(name: str, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> float:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ConfigError(f"DirectorConfig.{name} must be a finite number, got {v!r}")
            if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
                a, b = ("(" if lo_open else "["), (")" if hi_open else "]")
                raise ConfigError(f"DirectorConfig.{name} must be in {a}{lo}, {hi}{b}, got {v!r}")
            return float(v)

        number("mean_shot_seconds", 0.0, 600.0, lo_open=True)
        number("min_shot_seconds", 0.0, 600.0, lo_open=True)
        number("max_shot_seconds", 0.0, 3600.0, lo_open=True)
        if not self.min_shot_seconds <= self.mean_shot_seconds <= self.max_shot_seconds:
            raise ConfigError(
                "DirectorConfig needs min_shot_seconds <= mean_shot_seconds <= max_shot_seconds, got "
                f"{self.min_shot_seconds}, {self.mean_shot_seconds}, {self.max_shot_seconds}")
        number("energy_cut_gain", 0.0, 1.0, hi_open=True)
        number("shot_length_spread", 0.0, 3.0, lo_open=True)
        number("energy_size_gain", 0.0, 1.0)
        number("motion_intensity", 0.0, 1.0)
        number("max_move_share", 0.0, 1.0, lo_open=True)
        number("neutral_degrees", 0.0, 45.0, lo_open=True)
        number("neutral_probability", 0.0, 1.0)
        number("margin", 0.3, 1.0)
        number("key_tolerance", 0.0, 0.1, lo_open=True)
        number("fov_scale", 0.5, 2.0)
        specials = ("zoom_probability", "dolly_zoom_probability", "orbit_crane_probability", "push_in_probability",
                    "whip_probability")
        for name in ("dutch_probability", "low_angle_probability", "high_angle_probability", *specials):
            number(name, 0.0, 1.0)
        if self.low_angle_probability + self.high_angle_probability > 1.0:
            raise ConfigError("DirectorConfig.low_angle_probability + high_angle_probability must be at most 1")
        if sum(getattr(self, name) for name in specials) > 1.0:
            raise ConfigError("DirectorConfig: zoom, dolly_zoom, orbit_crane, push_in and whip probabilities must add "
                              "up to at most 1")
        dd = self.dutch_degrees
        if (not isinstance(dd, tuple) or len(dd) != 2 or not all(isinstance(v, numbers.Real) for v in dd)
                or not 0.0 < dd[0] <= dd[1] <= 45.0):
            raise ConfigError(f"DirectorConfig.dutch_degrees must be (min, max) with 0 < min <= max <= 45, got {dd!r}")
        mix = self.size_mix
        if (not isinstance(mix, tuple) or len(mix) != len(SHOT_SIZES)
                or any(isinstance(w, bool) or not isinstance(w, numbers.Real) or not w >= 0 for w in mix)
                or not sum(mix) > 0):
            raise ConfigError(f"DirectorConfig.size_mix must be {len(SHOT_SIZES)} non-negative weights for "
                              f"{SHOT_SIZES} with a positive sum, got {mix!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise ConfigError(f"DirectorConfig.seed must be a non-negative integer, got {self.seed!r}")
        if not isinstance(self.downbeat_only, bool):
            raise ConfigError(f"DirectorConfig.downbeat_only must be a bool, got {self.downbeat_only!r}")
