"""DanceCamera3D inference for whole songs: long-mode sampling, post-processing and an editable camera VMD.

:func:`generate_camera` runs the camera denoiser (:mod:`choreocam.models.camera_denoiser`) over
150-frame windows every 75 frames that cover the **whole** sequence (the last window is aligned to
the end, :func:`choreocam.convert.long_mode.long_windows`; the reference drops the tail), all windows
of a song in one batch: after every DDIM step the overlaps are in-painted from the earlier window
(one gather, :func:`~choreocam.convert.long_mode.inpaint_sources`), the guidance weights ramp up over
the first half of the steps (spec dancecamera3d.md §7.1), and the final windows are cross-faded
(:func:`~choreocam.convert.long_mode.blend_windows`). The strong–weak separated guidance runs its
three branches in one batched forward and the condition encoders once per call
(:func:`choreocam.diffusion.loop.sample`).

Cameras are the polar representation ``[d, px, py, pz, rx, ry, rz, fov]`` in the DCM convention (raw
MMD key values, the saba rotation order); :func:`camera_to_vmd` turns the dense result into MMD keys
with fitted curves: cuts from the post-processing's keyframes (spec §7.2) become key pairs one
frame apart, each shot is re-expressed in MMD's own rotation convention (so the VMD plays in MMD as
generated), view angles are rounded to whole degrees before the fit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from choreocam.convert.camera_filter import postprocess_camera
from choreocam.convert.long_mode import blend_windows, inpaint_sources, long_windows
from choreocam.convert.mmd_playback import sample_camera_track
from choreocam.core.errors import ConfigError
from choreocam.director.keys import camera_motion, fit_keys
from choreocam.formats.vmd import VmdMotion
from choreocam.geometry.camera import CameraPose, mmd_camera_pose, pose_to_mmd_camera

__all__ = ["CameraGenerationOptions", "GeneratedCamera", "camera_to_vmd", "finish_camera", "generate_camera",
           "replay"]

WINDOW = 150
HOP = 75


@dataclass(frozen=True)
class CameraGenerationOptions:
    """Sampling settings (the reference's defaults).

    Attributes:
        steps: DDIM steps (50).
        eta: DDIM η (1: the reference's stochastic DDIM).
        gw1, gw2: separated guidance weights on the dance and on the music (1.75 / 1).
        ramp: fraction of the steps over which the weights ramp up from 0 (0.5).
        seed: seed of the torch generator.
        postprocess: detect cuts and smooth between them (spec §7.2).
        naive: run the three branches as separate passes and re-encode the conditions every step
            (the straightforward implementation, for benchmarks and equality tests).
    """

    steps: int = 50
    eta: float = 1.0
    gw1: float = 1.75
    gw2: float = 1.0
    ramp: float = 0.5
    seed: int = 0
    postprocess: bool = True
    naive: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.steps, bool) or int(self.steps) != self.steps or not 1 <= self.steps <= 1000:
            raise ConfigError(f"steps must be an integer in 1..1000, got {self.steps!r}")
        if not 0.0 <= self.eta <= 1.0:
            raise ConfigError(f"eta must be in [0, 1], got {self.eta!r}")


@dataclass(frozen=True, eq=False)
class GeneratedCamera:
    """The result: dense polar values (F, 8) as sampled, the post-processed pose and view angle, and the cuts."""

    polar: np.ndarray
    pose: CameraPose
    fov: np.ndarray
    cuts: np.ndarray

    @property
    def n_frames(self) -> int:
        return int(self.polar.shape[0])


class _WindowGather:
    """In-painting of overlapping windows of any layout: x ← x[win, frame] after every step."""

    def __init__(self, starts: np.ndarray) -> None:
        win, frame = inpaint_sources(starts, length=WINDOW)
        self.win = torch.as_tensor(win, dtype=torch.long)
        self.frame = torch.as_tensor(frame, dtype=torch.long)

    def apply(self, x: torch.Tensor, t: int, *, schedule: Any, generator: Any) -> torch.Tensor:
        return x[self.win, self.frame]

    def finalize(self, x: torch.Tensor) -> torch.Tensor:
        return x


def _windows(a: np.ndarray, starts: np.ndarray) -> np.ndarray:
    if a.shape[0] < WINDOW:  # a song shorter than one window: hold the last frame
        a = np.concatenate([a, np.repeat(a[-1:], WINDOW - a.shape[0], axis=0)])
    return np.stack([a[s:s + WINDOW] for s in starts])


def generate_camera(
    model: Any,
    normalizers: Any,
    joints: np.ndarray,
    music: np.ndarray,
    *,
    options: CameraGenerationOptions = CameraGenerationOptions(),
    progress: Any = None,
) -> GeneratedCamera:
    """Sample a camera for a whole dance.

    Args:
        model: a :class:`~choreocam.models.camera_denoiser.CameraDenoiser` with the polar target.
        normalizers: the training normalizers (:class:`~choreocam.data.dcm.DcmNormalizers`).
        joints: (F, 60, 3) the dancer's DCM joints, right-handed MMD units, 30 fps.
        music: (F, D) music features of the model's kind, on the same frames.
        options: sampling settings.
        progress: called with (step, steps).

    Raises:
        ConfigError: shapes that do not match the model, or a non-polar model.
    """
    from choreocam.diffusion.guidance import SeparatedGuidance
    from choreocam.diffusion.loop import sample
    from choreocam.diffusion.samplers import DDIMSampler
    from choreocam.diffusion.schedules import NoiseSchedule
    from choreocam.models.camera_denoiser import CameraDenoiserAdapter

    cfg = model.config
    joints = np.asarray(joints, np.float64)
    music = np.asarray(music, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (60, 3) or joints.shape[0] < 1:
        raise ConfigError(f"joints must have shape (frames, 60, 3), got {joints.shape}")
    if music.shape != (joints.shape[0], cfg.music_dim):
        raise ConfigError(f"music must have shape ({joints.shape[0]}, {cfg.music_dim}) for the model's "
                          f"{cfg.music_features} features, got {music.shape}")
    if cfg.camera_format != "polar":
        raise ConfigError(f"generate_camera needs a polar model, got {cfg.camera_format!r}")
    n = joints.shape[0]
    starts = long_windows(max(n, WINDOW), length=WINDOW, hop=HOP)
    pose = np.asarray(normalizers.pose.transform(joints.reshape(n, 180)), np.float32)
    cond = {"dance": torch.as_tensor(_windows(pose, starts), dtype=torch.float32),
            "music": torch.as_tensor(_windows(music.astype(np.float32), starts), dtype=torch.float32)}
    sampler = DDIMSampler(NoiseSchedule.cosine(), eta=options.eta, prediction="x0", clip_sample=1.0)
    sampler.set_timesteps(int(options.steps))
    guidance = SeparatedGuidance(strong="dance", weak="music", gw1=options.gw1, gw2=options.gw2, ramp=options.ramp)
    generator = torch.Generator().manual_seed(int(options.seed))
    callback = None
    if progress is not None:
        def callback(info: Any) -> None:
            progress(info.index + 1, info.num_steps)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            x0 = sample(CameraDenoiserAdapter(model), sampler, (len(starts), WINDOW, cfg.camera_dim),
                        generator=generator, conditions=cond, guidance=guidance, inpaint=_WindowGather(starts),
                        callback=callback, condition_cache=not options.naive, batch_branches=not options.naive)
    finally:
        model.train(was_training)
    blended = blend_windows(x0.numpy().astype(np.float64), starts, max(n, WINDOW))[:n]
    return finish_camera(blended, normalizers, postprocess=options.postprocess)


def finish_camera(normalised: np.ndarray, normalizers: Any, *, postprocess: bool = True) -> GeneratedCamera:
    """A model's normalised polar camera (F, 8) as a :class:`GeneratedCamera`: clipped to [−1, 1],
    un-normalised, turned into the DCM camera pose, and (``postprocess``) cut and smoothed (spec §7.2).

    Raises:
        ConfigError: not an (F, 8) array.
    """
    normalised = np.asarray(normalised, np.float64)
    if normalised.ndim != 2 or normalised.shape[1] != 8 or len(normalised) < 1:
        raise ConfigError(f"finish_camera: expected a normalised (frames, 8) polar camera, got {normalised.shape}")
    n = len(normalised)
    full = np.zeros((n, 11))  # the normalisers work on the 11-d vector [polar 8 | eye 3]
    full[:, :8] = np.clip(normalised, -1.0, 1.0)
    polar = np.asarray(normalizers.camera(full, inverse=True), np.float64)[:, :8]
    pose_ = mmd_camera_pose(polar[:, 0], polar[:, 1:4], polar[:, 4:7], convention="dcm")
    fov = polar[:, 7]
    if postprocess and n >= 3:
        f = postprocess_camera(pose_.eye, pose_.x_axis, pose_.y_axis, pose_.z_axis, fov)
        pose_ = CameraPose(eye=f.eye, x_axis=f.x_axis, y_axis=f.y_axis, z_axis=f.z_axis)
        fov, cuts = f.fov, np.asarray(f.cuts, np.int64)
    else:
        cuts = np.zeros(0, np.int64)
    return GeneratedCamera(polar=polar, pose=pose_, fov=np.asarray(fov, np.float64), cuts=cuts)


def camera_to_vmd(camera: GeneratedCamera, *, tolerance: float = 0.008) -> VmdMotion:
    """An editable MMD camera VMD of a generated camera (module docstring).

    Each shot's eye, axes and view angle are written in MMD's convention with the interest point at
    the generated distance in front of the eye; keys are fitted so that the in-betweened camera stays
    within ``tolerance`` × distance of the dense one; cuts are key pairs one frame apart.
    """
    n = camera.n_frames
    fov = np.clip(np.round(camera.fov), 1, 179)
    distance = -np.maximum(np.abs(camera.polar[:, 0]), 1.0)
    d, target, rotation = pose_to_mmd_camera(camera.pose, distance=distance, convention="mmd")
    bounds = [0, *[int(c) for c in camera.cuts if 0 < c < n], n]
    frames, values, curves = [], [], []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b <= a:
            continue
        rot = np.unwrap(np.asarray(rotation[a:b]), axis=0)  # no spins across ±π inside a shot
        channels = np.concatenate([np.asarray(target[a:b]), rot, np.asarray(d[a:b])[:, None], fov[a:b, None]],
                                  axis=1)
        scale_d = float(np.mean(np.abs(channels[:, 6])))
        scale = np.array([1.0, 1.0, 1.0, scale_d, scale_d, scale_d, 1.0, 0.1])
        fitted = fit_keys(channels, scale=scale, tolerance=tolerance * scale_d)
        frames.append(a + fitted.index)
        values.append(channels[fitted.index])
        curves.append(fitted.curves)
    return camera_motion(np.concatenate(frames), np.concatenate(values), np.concatenate(curves))


def replay(motion: VmdMotion) -> CameraPose:
    """The camera a VMD plays in MMD (per frame at 30 fps)."""
    return sample_camera_track(motion).pose
