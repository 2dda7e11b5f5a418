"""The learned camera of a ``train camera`` run, ready to film a song: ``film --camera model``, ``camera generate
--director model``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.paths import PathLike

__all__ = ["learned_camera", "sampling_options"]

FPS = 30.0


def sampling_options(metadata: dict[str, Any], *, steps: int | None, seed: int, gw1: float = 1.75, gw2: float = 1.0
                     ) -> Any:
    """The :class:`~choreocam.pipelines.camera.CameraGenerationOptions` of a checkpoint: ``steps`` None takes its
    own default (50 DDIM steps; a distilled student its ``sampling.steps`` on its ``sampling.solver_steps`` grid)."""
    from choreocam.pipelines.camera import CameraGenerationOptions

    sampling = metadata.get("sampling") if isinstance(metadata.get("sampling"), dict) else {}
    default = int(sampling.get("steps", 50))
    return CameraGenerationOptions(steps=default if steps is None else int(steps), gw1=gw1, gw2=gw2, seed=seed,
                                   solver_steps=int(sampling.get("solver_steps", 50)))


def learned_camera(checkpoint: PathLike, *, seed: int, steps: int | None, gw1: float, gw2: float) -> Any:
    """Load the learned camera (checked now, before any other work); returns
    ``(song, joints, known=None) → (camera VMD, GeneratedCamera)`` on ``song``'s timeline. ``known`` is a
    :class:`~choreocam.director.control.KeptCamera`: its spans are in-painted and its keys written as they are.
    ``steps`` None: the checkpoint's own default (:func:`sampling_options`)."""
    from choreocam.audio.features import music_features
    from choreocam.pipelines.camera import (
        camera_generator,
        camera_to_vmd,
        known_camera,
        splice_kept,
    )
    from choreocam.training.camera_task import load_camera_model

    net, normalizers, meta = load_camera_model(Path(checkpoint))
    options = sampling_options(meta, steps=steps, seed=seed, gw1=gw1, gw2=gw2)
    generate = camera_generator(net, normalizers, postprocess=True, options=options)

    def run(song: Any, joints: np.ndarray, known: Any = None) -> tuple[Any, Any]:
        feats = music_features(song.y, sr=song.sr, fps=FPS, kind=net.config.music_features)
        aligned = np.zeros((song.n_frames, feats.shape[1]), np.float32)  # the song starts at the music offset
        src = np.arange(song.n_frames) - song.offset
        ok = (src >= 0) & (src < feats.shape[0])
        aligned[ok] = feats[src[ok]]
        if known is None:
            cam = generate(joints, aligned)
            return camera_to_vmd(cam), cam
        cam = generate(joints, aligned, known=known_camera(known, normalizers, n_frames=song.n_frames))
        return splice_kept(cam, known), cam

    return run
