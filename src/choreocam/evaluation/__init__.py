"""Metrics as pure functions on arrays: dance and camera features, FID / diversity, beat alignment, foot contact.

Dance metrics (spec dance.md §6.7, §7): :mod:`.motion_features` (kinetic 72-d / geometric 32-d features),
:mod:`.fid` (Fréchet distance and mean pairwise distance with the ground-truth standardisation),
:mod:`.beat_align` (Bailando's and FACT's Beat Align Score), :mod:`.foot_contact` (EDGE's PFC, foot
skating) and :mod:`.dance_extras` (freezing score, jitter). Camera metrics (DanceCamera3D):
:mod:`.camera_features` (visibility masks, kinetic and shot features, dancer missing rate, limbs capture
difference). The names below are re-exported lazily, so importing one submodule does not import the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "dance_kinetic_features": "motion_features",
    "dance_geometric_features": "motion_features",
    "apply_zero_start": "motion_features",
    "frechet_distance": "fid",
    "average_pairwise_distance": "fid",
    "standardize_features": "fid",
    "feature_statistics": "fid",
    "beat_align_score": "beat_align",
    "motion_beats": "beat_align",
    "physical_foot_contact": "foot_contact",
    "pfc_dataset_score": "foot_contact",
    "foot_skating_ratio": "foot_contact",
    "freezing_score": "dance_extras",
    "motion_jitter": "dance_extras",
    "mean_joint_speed": "dance_extras",
    "camera_visibility": "camera_features",
    "camera_kinetic_features": "camera_features",
    "camera_shot_features": "camera_features",
    "dancer_missing_rate": "camera_features",
    "limbs_capture_difference": "camera_features",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
