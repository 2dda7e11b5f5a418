"""Whole-song inference of DanceCamera3D's autoregressive baselines (LSTM, FACT-AR) → :class:`GeneratedCamera`.

:func:`generate_camera_baseline` normalises the dance with the checkpoint's pose normaliser (music stays raw,
as in training), runs the model's autoregressive ``generate`` over the whole song
(:mod:`choreocam.models.camera_baselines`: the LSTM carries one state over the song, FACT-AR slides
150-frame contexts seeded by the last 75 frames), then finishes like
:func:`choreocam.pipelines.camera.generate_camera` (:func:`~choreocam.pipelines.camera.finish_camera`: clip
to [−1, 1], un-normalise, the right-handed pose in the ``"dcm"`` convention, optionally cuts and smoothing,
spec §7.2). The result feeds :func:`choreocam.pipelines.camera.camera_to_vmd` unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from choreocam.core.errors import ConfigError
from choreocam.pipelines.camera import GeneratedCamera, finish_camera

__all__ = ["generate_camera_baseline"]

_POLAR = 8
_CAMERA_VECTOR = 11  # the normalisers work on [polar 8 | eye 3]


def _model_device(model: Any) -> torch.device:
    p = next(iter(model.parameters()), None)
    return p.device if p is not None else torch.device("cpu")


def generate_camera_baseline(
    model: Any,
    normalizers: Any,
    joints: np.ndarray,
    music: np.ndarray,
    *,
    seed_camera: np.ndarray | None = None,
    postprocess: bool = True,
    seed: int = 0,
) -> GeneratedCamera:
    """Generate a camera for a whole dance with a baseline model.

    Args:
        model: a :class:`~choreocam.models.camera_baselines.CameraLSTM` or ``CameraFactAR`` with the polar target
            (e.g. from :func:`choreocam.training.camera_baseline_task.load_camera_baseline`); run on its device.
        normalizers: the training normalisers (:class:`~choreocam.data.dcm.DcmNormalizers`).
        joints: (F, 60, 3) the dancer's DCM joints, right-handed MMD units, 30 fps, F ≥ 1.
        music: (F, D) music features of the model's kind, on the same frames.
        seed_camera: (F0, 8) raw polar camera ``[d, px, py, pz, rx, ry, rz, fov]`` (DCM convention) with
            F0 ≥ ``seed_frames`` (75): its first ``seed_frames`` frames are normalised (hence clipped to the
            normalisers' range) and given to the model, which returns them as the song's first frames. None:
            the LSTM starts from its start vector, FACT-AR from a mid-range static seed (zeros, normalised).
        postprocess: detect cuts and smooth between them (spec §7.2); without it ``cuts`` is empty.
        seed: accepted for the CLI's uniformity; the baselines are deterministic (no randomness is drawn).

    Returns:
        :class:`~choreocam.pipelines.camera.GeneratedCamera` with ``polar`` (F, 8) as generated (un-normalised),
        the (post-processed) pose and view angle, and the cut frames.

    Raises:
        ConfigError: a model that is not a baseline or not polar, shapes that do not match the model, a short or
            non-finite seed camera, or a bad ``seed``.
    """
    from choreocam.models.camera_baselines import CameraFactAR, CameraLSTM

    if not isinstance(model, CameraLSTM | CameraFactAR):
        raise ConfigError(f"generate_camera_baseline needs a CameraLSTM or CameraFactAR, got {type(model).__name__}")
    cfg = model.config
    if cfg.camera_format != "polar":
        raise ConfigError(f"generate_camera_baseline needs a polar model, got {cfg.camera_format!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ConfigError(f"seed must be a non-negative integer, got {seed!r}")
    joints = np.asarray(joints, np.float64)
    music = np.asarray(music, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (60, 3) or joints.shape[0] < 1:
        raise ConfigError(f"joints must have shape (frames, 60, 3), got {joints.shape}")
    n = joints.shape[0]
    if music.shape != (n, cfg.music_dim):
        raise ConfigError(f"music must have shape ({n}, {cfg.music_dim}) for the model's "
                          f"{cfg.music_features} features, got {music.shape}")
    if not (np.isfinite(joints).all() and np.isfinite(music).all()):
        raise ConfigError("joints and music must be finite")
    dev = _model_device(model)
    seed_t = None
    if seed_camera is not None:
        seed_camera = np.asarray(seed_camera, np.float64)
        if seed_camera.ndim != 2 or seed_camera.shape[1] != _POLAR or seed_camera.shape[0] < cfg.seed_frames:
            raise ConfigError(f"seed_camera must have shape (frames >= {cfg.seed_frames}, {_POLAR}) raw polar "
                              f"values, got {seed_camera.shape}")
        if not np.isfinite(seed_camera).all():
            raise ConfigError("seed_camera must be finite")
        full = np.zeros((cfg.seed_frames, _CAMERA_VECTOR))
        full[:, :_POLAR] = seed_camera[: cfg.seed_frames]
        normed = np.asarray(normalizers.camera(full), np.float32)[:, :_POLAR]
        seed_t = torch.as_tensor(normed, device=dev)[None]
    pose = np.asarray(normalizers.pose.transform(joints.reshape(n, 180)), np.float32)
    out = model.generate(torch.as_tensor(pose, device=dev)[None],
                         torch.as_tensor(music.astype(np.float32), device=dev)[None], seed_camera=seed_t)
    normalised = out[0].detach().to("cpu", torch.float64).numpy()
    return finish_camera(normalised, normalizers, postprocess=postprocess)
