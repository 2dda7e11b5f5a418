"""The classical camera director: rule-based cinematography backed by a closed-form framing solve.

Dancer joints + the music's beats (and its phrases and energy, :mod:`choreocam.audio.structure`)
→ an editable MMD camera VMD with few keys, fitted Bezier curves, cuts on beats and integer view
angles (:func:`direct_camera`). :func:`shot_statistics` and :func:`classify_shots` measure any camera
— the director's or an animator's — against the same dance.
"""

from choreocam.director.analysis import (
    classify_shots,
    cut_starts,
    dancer_missing_rate,
    rule_of_180_violations,
    shot_statistics,
)
from choreocam.director.config import DirectorConfig
from choreocam.director.direct import DirectedCamera, direct_camera
from choreocam.director.shots import FRAMING, MOVES, SHOT_SIZES, TIGHT_SIZES, FramingTarget, Shot

__all__ = [
    "FRAMING",
    "MOVES",
    "SHOT_SIZES",
    "TIGHT_SIZES",
    "DirectedCamera",
    "DirectorConfig",
    "FramingTarget",
    "Shot",
    "classify_shots",
    "cut_starts",
    "dancer_missing_rate",
    "direct_camera",
    "rule_of_180_violations",
    "shot_statistics",
]
