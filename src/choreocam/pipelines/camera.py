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

import dataclasses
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

__all__ = ["CameraGenerationOptions", "GeneratedCamera", "KnownCamera", "StudentAdapter", "camera_generator",
           "camera_to_vmd", "finish_camera", "generate_camera", "known_camera", "replay", "splice_kept"]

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
        solver_steps: a distilled student's solver grid (its checkpoint's ``sampling.solver_steps``); a student
            samples with diffusers' LCMScheduler in ``steps`` steps (at most ``solver_steps``), one forward per
            step with the (ramped) weights as its input; ``eta`` does not apply to it.
    """

    steps: int = 50
    eta: float = 1.0
    gw1: float = 1.75
    gw2: float = 1.0
    ramp: float = 0.5
    seed: int = 0
    postprocess: bool = True
    naive: bool = False
    solver_steps: int = 50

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
        if self.win.device != x.device:
            self.win, self.frame = self.win.to(x.device), self.frame.to(x.device)
        return x[self.win, self.frame]

    def finalize(self, x: torch.Tensor) -> torch.Tensor:
        return x


class StudentAdapter:
    """A guidance-distilled camera denoiser as the loop's denoiser: one branch with both conditions, and at each
    step the separated-guidance weights the teacher would use then (ramped over the first ``ramp`` of the steps)."""

    def __init__(self, model: Any, timesteps: tuple[int, ...], *, gw1: float, gw2: float, ramp: float | None) -> None:
        from choreocam.diffusion.guidance import guidance_weight

        self.model = model
        n = len(timesteps)
        self.weights = {int(t): torch.tensor([guidance_weight(gw1, step_index=k, num_steps=n, ramp=ramp),
                                              guidance_weight(gw2, step_index=k, num_steps=n, ramp=ramp)])
                        for k, t in enumerate(timesteps)}

    def encode(self, conditions: Any, keep: Any) -> Any:
        return self.model.encode_conditions(conditions["dance"], conditions["music"])

    def __call__(self, x_t: torch.Tensor, t: torch.Tensor, cache: Any) -> torch.Tensor:
        return self.model.denoise(x_t, t, cache, guidance=self.weights[int(t.reshape(-1)[0])])


@dataclass(frozen=True, eq=False)
class KnownCamera:
    """Frames whose camera is known: ``values`` (F, 8) normalised polar camera, ``mask`` (F,) bool, True = known."""

    values: np.ndarray
    mask: np.ndarray


def known_camera(kept: Any, normalizers: Any, *, n_frames: int) -> KnownCamera:
    """The kept spans of a :class:`~choreocam.director.control.KeptCamera` as in-painting constraints: its keys
    replayed (MMD's in-betweens), in the model's normalised polar representation ``[d, target, rotation, fov]``.

    Raises:
        ConfigError: a span past ``n_frames``.
    """
    from choreocam.convert.mmd_playback import camera_keys
    from choreocam.geometry.interpolation import sample_camera

    if kept.spans and kept.spans[-1][1] >= n_frames:
        raise ConfigError(f"{kept.source}: a kept span ends at frame {kept.spans[-1][1]}, after the dance "
                          f"({n_frames} frames)")
    motion = VmdMotion.new_camera()
    motion.cameras = kept.keys
    smp = sample_camera(camera_keys(motion), fps=30.0, mode="mmd")
    idx = np.minimum(np.arange(n_frames), len(smp.distance) - 1)  # held after the last key
    pose = mmd_camera_pose(smp.distance[idx], smp.target[idx], smp.rotation[idx], convention="dcm")
    full = np.concatenate([smp.distance[idx, None], smp.target[idx], smp.rotation[idx], smp.fov[idx, None],
                           np.asarray(pose.eye)], axis=1)
    values = np.clip(np.asarray(normalizers.camera(full), np.float64)[:, :8], -1.0, 1.0)
    mask = np.zeros(n_frames, bool)
    for a, b in kept.spans:
        mask[a:b + 1] = True
    return KnownCamera(values=values, mask=mask)


class _Inpaint:
    """The windows' overlap gather, then the known frames re-imposed (``KnownSamples`` over the windows)."""

    def __init__(self, gather: _WindowGather, known: Any) -> None:
        self.gather, self.known = gather, known

    def apply(self, x: torch.Tensor, t: int, *, schedule: Any, generator: Any) -> torch.Tensor:
        x = self.gather.apply(x, t, schedule=schedule, generator=generator)
        return x if self.known is None else self.known.apply(x, t, schedule=schedule, generator=generator)

    def finalize(self, x: torch.Tensor) -> torch.Tensor:
        x = self.gather.finalize(x)
        return x if self.known is None else self.known.finalize(x)


def splice_kept(camera: GeneratedCamera, kept: Any, *, tolerance: float = 0.008) -> VmdMotion:
    """The VMD of a camera generated with kept spans: its own keys outside them (cut at every seam) and the kept
    keys, as they are, inside them."""
    n = camera.n_frames
    seams = [f for a, b in kept.spans for f in (a, b + 1) if 0 < f < n]
    cuts = np.unique(np.concatenate([np.asarray(camera.cuts, np.int64), np.asarray(seams, np.int64)]))
    motion = camera_to_vmd(dataclasses.replace(camera, cuts=cuts), tolerance=tolerance)
    keys = motion.cameras
    inside = np.zeros(len(keys), bool)
    for a, b in kept.spans:
        inside |= (keys["frame"] >= a) & (keys["frame"] <= b)
    merged = np.concatenate([keys[~inside], kept.keys.astype(keys.dtype)])
    motion.cameras = merged[np.argsort(merged["frame"], kind="stable")]
    return motion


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
    known: KnownCamera | None = None,
) -> GeneratedCamera:
    """Sample a camera for a whole dance.

    Args:
        model: a :class:`~choreocam.models.camera_denoiser.CameraDenoiser` with the polar target.
        normalizers: the training normalizers (:class:`~choreocam.data.dcm.DcmNormalizers`).
        joints: (F, 60, 3) the dancer's DCM joints, right-handed MMD units, 30 fps.
        music: (F, D) music features of the model's kind, on the same frames.
        options: sampling settings.
        progress: called with (step, steps).
        known: frames whose camera is given (:func:`known_camera`): in-painted after every step (noised to the
            step's level, exact at the end), so the model leads into and out of them.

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
    device = next(model.parameters()).device  # the model's device (CPU, or a GPU)
    cond = {"dance": torch.as_tensor(_windows(pose, starts), dtype=torch.float32, device=device),
            "music": torch.as_tensor(_windows(music.astype(np.float32), starts), dtype=torch.float32, device=device)}
    if cfg.guidance_embedding:  # a distilled student: LCM steps, the weights as its input, one branch
        from choreocam.diffusion.distill import lcm_scheduler
        from choreocam.diffusion.samplers import DiffusersSampler

        if int(options.steps) > int(options.solver_steps):
            raise ConfigError(f"a distilled camera samples in at most its {options.solver_steps} solver steps, "
                              f"got steps={options.steps}")
        sampler = DiffusersSampler(lcm_scheduler(NoiseSchedule.cosine(), solver_steps=int(options.solver_steps)))
        sampler.set_timesteps(int(options.steps))
        guidance = None
        adapter: Any = StudentAdapter(model, sampler.timesteps, gw1=options.gw1, gw2=options.gw2, ramp=options.ramp)
    else:
        sampler = DDIMSampler(NoiseSchedule.cosine(), eta=options.eta, prediction="x0", clip_sample=1.0)
        sampler.set_timesteps(int(options.steps))
        guidance = SeparatedGuidance(strong="dance", weak="music", gw1=options.gw1, gw2=options.gw2,
                                     ramp=options.ramp)
        adapter = CameraDenoiserAdapter(model)
    generator = torch.Generator().manual_seed(int(options.seed))
    known_samples = None
    if known is not None:
        from choreocam.diffusion.guidance import KnownSamples

        if known.values.shape != (n, 8) or known.mask.shape != (n,):
            raise ConfigError(f"known camera must cover the {n} frames as (frames, 8) values and a (frames,) mask, "
                              f"got {known.values.shape} and {known.mask.shape}")
        known_samples = KnownSamples(
            torch.as_tensor(_windows(known.values.astype(np.float32), starts), dtype=torch.float32),
            torch.as_tensor(_windows(known.mask[:, None], starts)))
    callback = None
    if progress is not None:
        def callback(info: Any) -> None:
            progress(info.index + 1, info.num_steps)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            x0 = sample(adapter, sampler, (len(starts), WINDOW, cfg.camera_dim),
                        generator=generator, conditions=cond, guidance=guidance,
                        inpaint=_Inpaint(_WindowGather(starts), known_samples),
                        callback=callback, condition_cache=not options.naive, batch_branches=not options.naive,
                        device=device)
    finally:
        model.train(was_training)
    blended = blend_windows(x0.cpu().numpy().astype(np.float64), starts, max(n, WINDOW))[:n]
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


#: ``generate(joints (F, 60, 3), music (F, D), *, music_available=True, known=None) → GeneratedCamera``.
Generator = Any


def camera_generator(model: Any, normalizers: Any, *, options: Any = None, seed_camera: Any = None,
                     postprocess: bool = False) -> Generator:
    """``generate(joints, music)`` of any camera model: the diffusion denoiser (long-mode sampling with
    ``options``, :func:`choreocam.pipelines.camera.generate_camera`) or a baseline (``options.seed`` and
    ``seed_camera`` passed on). Without post-processing by default (how the metrics are computed, spec §7.2)."""
    from choreocam.models.camera_baselines import CameraFactAR, CameraLSTM
    from choreocam.models.camera_denoiser import CameraDenoiser

    if isinstance(model, CameraDenoiser):
        opts = dataclasses.replace(options or CameraGenerationOptions(), postprocess=postprocess)

        def generate(joints: np.ndarray, music: np.ndarray, *, music_available: bool = True, known: Any = None
                     ) -> Any:
            return generate_camera(model, normalizers, joints, music,
                                   options=opts if music_available else dataclasses.replace(opts, gw2=0.0),
                                   known=known)

        return generate
    if isinstance(model, CameraLSTM | CameraFactAR):
        from choreocam.pipelines.camera_baselines import generate_camera_baseline

        seed = 0 if options is None else int(options.seed)

        def generate_baseline(joints: np.ndarray, music: np.ndarray, *, music_available: bool = True) -> Any:
            if not music_available:
                music = np.zeros_like(music)
            return generate_camera_baseline(model, normalizers, joints, music, seed_camera=seed_camera,
                                            postprocess=postprocess, seed=seed)

        return generate_baseline
    raise ConfigError(f"camera_generator: not a camera model: {type(model).__name__}")
