"""Dance generation for whole songs with EnchantDance (latent diffusion) or EDGE, editing, and the exports.

**Windows.** A song of F frames is cut into overlapping windows of W frames every ``W − overlap`` frames
that cover **every** frame (:func:`choreocam.convert.long_mode.long_windows`: the last window is aligned
to the song's end; a song shorter than a window gets one window whose music holds the last frame). All
windows of a song are sampled jointly, as ONE batch of the sampling loop (:func:`choreocam.diffusion.loop.sample`);
only the network's forward passes are split into chunks of ``max_batch`` rows when a song has more (the
condition cache is sliced per chunk), so chunking never changes the result.

**In-painting of the overlaps during sampling** (consecutive windows must agree):

* EDGE (raw 151-d motion): after every step every frame shared by several windows is copied from the
  earliest window that has it (one gather, :func:`~choreocam.convert.long_mode.inpaint_sources`; for the
  regular layout this is EDGE's long mode: the first ``overlap`` frames of window i + 1 ← the last ones of
  window i), and the guidance weight ramps up over the first half of the steps (spec dance.md §6.5).
* EnchantDance (latents, one per window): the overlap only exists after decoding, so the clean-latent
  estimate x̂₀ is projected (``project_x0`` of :func:`~choreocam.diffusion.loop.sample`): decode the x̂₀ of
  all windows (one batch), copy every shared frame from its earliest window (normalised motion), re-encode
  the changed windows with the VAE (the mean μ) and step from that latent. This runs at the steps
  ``k % inpaint_every == 0`` with ``⌊inpaint_from · steps⌋ ≤ k < inpaint_until · steps``; the default is each
  of the last 10 % of the steps (5 VAE round trips at 50 steps). Early projections are undone by the steps
  after them: with a trained tiny model on a 60-s synthetic song (4-s windows, 1-s overlaps) the windows
  disagreed on their overlaps by 18.7 cm of joint position without in-painting, 16.2 cm with every 2nd of
  the first 80 % of the steps (20 round trips), 8.9 cm with the last 10 % (5) and 4.9 cm with all 50.

**Stitching.** The windows are decoded to SMPL (local rotations projected to SO(3), y-up), then the root
translation is cross-faded linearly over every overlap and the rotations are slerped with the same
weights (:func:`~choreocam.convert.long_mode.crossfade_weights`: window i + 1 weighs ``linspace(0, 1, o)``
over its overlap with window i; where three windows meet, the weights are normalised and the slerp is
accumulated window by window), as EDGE's ``render_sample(mode="long")`` does for two.

**Editing** (:func:`edit_dance`, spec §6.6): a reference motion and an EDGE-style mask (:func:`edit_mask`)
over frames (temporal in-betweening between key poses or clips) and/or channels (joint-wise: the lower
or upper body, or a list of joints, with or without the root), on each representation's own channel
layout — 151-d: contacts 0–3, root 4–6, joint j at 7 + 6j … 7 + 6j + 5; 219-d: root 0–2, joint j at
3 + 9j … 3 + 9j + 8 (:data:`~choreocam.data.representations.EDGE_151`, ``ENCHANTDANCE_219``). EDGE keeps the
masked channels with :class:`~choreocam.diffusion.KnownSamples` (re-noised to every step, exact at the end)
and copies them from the reference after de-normalisation, so they are exact in the decoded motion. The
latent model imposes them in its x̂₀ projection at EVERY step (decode, overwrite, re-encode): the result is
close to the reference there, as close as the VAE reconstructs it.

**Exports** (:func:`write_dance`, by suffix): ``.vmd`` retargeted onto the MMD standard skeleton
(:func:`~choreocam.convert.smpl_retarget.smpl_to_vmd`, the mannequin by default, legs ``fk``), ``.bvh`` on
the SMPL skeleton, ``.npz`` AMASS-style.

Models come in already loaded (``choreocam.training.dance_run.load_dance_model`` reads run directories; pipelines sit
below training in the layers).
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from choreocam.convert.long_mode import blend_windows, crossfade_weights, inpaint_sources, long_windows
from choreocam.convert.smpl_export import check_fps, smpl_arrays, smpl_to_amass_npz, smpl_to_bvh
from choreocam.convert.smpl_retarget import LEG_MODES, smpl_to_vmd
from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike
from choreocam.data.normalize import Normalizer
from choreocam.data.representations import (
    EDGE_151,
    ENCHANTDANCE_219,
    decode_edge151,
    decode_enchantdance219,
    encode_edge151,
    encode_enchantdance219,
)
from choreocam.diffusion import ClassifierFreeGuidance, DDIMSampler, KnownSamples, NoiseSchedule, sample
from choreocam.formats.mmd_model import MmdModel
from choreocam.formats.vmd import write_vmd
from choreocam.geometry.rotations import matrix_to_quaternion, quaternion_slerp, quaternion_to_matrix
from choreocam.geometry.smpl import SMPL_FOOT_JOINTS, SMPL_N_JOINTS, smpl_forward_kinematics
from choreocam.models.dance_denoiser import LatentDenoiser, LatentDenoiserAdapter
from choreocam.models.dance_vae import DanceVAE
from choreocam.models.edge_denoiser import EdgeDenoiser, EdgeDenoiserAdapter
from choreocam.models.genre_classifier import DEFAULT_GENRES

__all__ = [
    "DANCE_SUFFIXES",
    "LOWER_BODY",
    "UPPER_BODY",
    "DanceGenerationOptions",
    "GeneratedDance",
    "edit_dance",
    "edit_mask",
    "generate_dance",
    "overlap_error",
    "stitch",
    "write_dance",
]

#: EDGE's joint sets of ``dataset/masks.py`` (spec §6.6); both also keep the root trajectory.
LOWER_BODY: tuple[int, ...] = (0, 1, 2, 4, 5, 7, 8, 10, 11)
UPPER_BODY: tuple[int, ...] = (0, 3, 6, 9, *range(12, 24))
#: What :func:`write_dance` writes.
DANCE_SUFFIXES = (".vmd", ".bvh", ".npz")
_LAYOUTS = {"edge151": EDGE_151, "enchantdance219": ENCHANTDANCE_219}


# -- options and results -------------------------------------------------------------------------------
def _int_in(value: Any, name: str, lo: int, hi: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo or (hi is not None
                                                                                          and value > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ConfigError(f"{name} must be an integer {rng}, got {value!r}")
    return int(value)


def _real(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ConfigError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class DanceGenerationOptions:
    """Sampling settings of :func:`generate_dance` / :func:`edit_dance`.

    Attributes:
        steps: DDIM steps (50).
        guidance: classifier-free guidance weight w (None: 2 for EDGE, spec §6.4; for the latent model 2 when it
            has null embeddings, else 1 — the release's conditional-only sampling).
        guidance_ramp: fraction of the steps over which w ramps up from 0 (EDGE long mode: 0.5), None for a
            constant weight; ``"auto"``: 0.5 for EDGE, None for the latent model.
        eta: DDIM η (None: EDGE 1, stochastic; latent 0, the release).
        seed: seed of the torch generator (the only randomness).
        window: frames per window (None: EDGE's ``seq_len``; latent: from the checkpoint, else 240 at ≥ 40 fps
            — AIST++'s 4 s at 60 fps — and 200 below — ChoreoSpectrum3D's 10 s at 20 fps).
        overlap: frames shared by consecutive windows (None: EDGE half a window, its 75 of 150; the latent model a
            quarter — its windows are long, 2.5 s of 10 s at 20 fps, and each one costs a full sequence).
        inpaint: in-paint the overlaps during sampling (False: independent windows, only the cross-fade).
        inpaint_every: latent model: project the overlaps at every this-many-th step …
        inpaint_until: … among the first this fraction of the steps (EDGE in-paints after every step) …
        inpaint_from: … from this fraction of the steps on (0: from the first step). Default: every one of the
            last 10 % of the steps (5 of 50), measured best per cost (see the module docstring).
        max_batch: most rows (windows × guidance branches) per network forward pass and per VAE call; more are
            run in chunks of the same sampling batch (same result, bounded memory).
        solver_steps: a distilled student's solver grid (its checkpoint's ``sampling.solver_steps``). A student
            (``guidance_embedding``) samples with diffusers' ``LCMScheduler`` in ``steps`` steps (at most
            ``solver_steps``), one forward per step with the guidance weight (ramped as the teacher's) as an
            input; the overlap in-painting and the edit constraints apply after each step as with the teacher;
            ``eta`` does not apply (LCM re-noises each step).
    """

    steps: int = 50
    guidance: float | None = None
    guidance_ramp: float | str | None = "auto"
    eta: float | None = None
    seed: int = 0
    window: int | None = None
    overlap: int | None = None
    inpaint: bool = True
    inpaint_every: int = 1
    inpaint_until: float = 1.0
    inpaint_from: float = 0.9
    max_batch: int = 64
    solver_steps: int = 50

    def __post_init__(self) -> None:
        _int_in(self.steps, "DanceGenerationOptions.steps", 1, 1000)
        if self.guidance is not None:
            _real(self.guidance, "DanceGenerationOptions.guidance")
        r = self.guidance_ramp
        if r is not None and r != "auto" and (isinstance(r, bool) or not isinstance(r, numbers.Real)
                                               or not 0 < r <= 1):
            raise ConfigError(f"DanceGenerationOptions.guidance_ramp must be 'auto', None or a fraction in (0, 1], "
                              f"got {r!r}")
        if self.eta is not None and not 0 <= _real(self.eta, "DanceGenerationOptions.eta") <= 1:
            raise ConfigError(f"DanceGenerationOptions.eta must be in [0, 1], got {self.eta!r}")
        _int_in(self.seed, "DanceGenerationOptions.seed", 0)
        if self.window is not None:
            _int_in(self.window, "DanceGenerationOptions.window", 2)
        if self.overlap is not None:
            _int_in(self.overlap, "DanceGenerationOptions.overlap", 0)
            if self.window is not None and self.overlap >= self.window:
                raise ConfigError(f"DanceGenerationOptions.overlap={self.overlap} must be shorter than the window "
                                  f"({self.window} frames)")
        if not isinstance(self.inpaint, bool):
            raise ConfigError(f"DanceGenerationOptions.inpaint must be a bool, got {self.inpaint!r}")
        _int_in(self.inpaint_every, "DanceGenerationOptions.inpaint_every", 1)
        if not 0 <= _real(self.inpaint_until, "DanceGenerationOptions.inpaint_until") <= 1:
            raise ConfigError(f"DanceGenerationOptions.inpaint_until must be in [0, 1], got {self.inpaint_until!r}")
        if not 0 <= _real(self.inpaint_from, "DanceGenerationOptions.inpaint_from") <= 1:
            raise ConfigError(f"DanceGenerationOptions.inpaint_from must be in [0, 1], got {self.inpaint_from!r}")
        _int_in(self.max_batch, "DanceGenerationOptions.max_batch", 1)
        _int_in(self.solver_steps, "DanceGenerationOptions.solver_steps", 2, 1000)


@dataclass(frozen=True, eq=False)
class GeneratedDance:
    """A generated SMPL dance (y-up, metres), usable wherever an ``SmplFrames`` is (``rotations``,
    ``translation``, ``up``).

    Attributes:
        rotations: ``(F, 24, 3, 3)`` local joint rotations, proper rotation matrices.
        trans: ``(F, 3)`` root translation, metres, y-up.
        fps: frame rate.
        genre: the genre the model was conditioned on (a name, or None: the unconditional / null genre).
        contacts: ``(F, 4)`` EDGE's foot contacts (0/1), None for the latent model.
        starts: ``(W,)`` window starts; ``window``: frames per window.
        overlap_error: mean distance (metres) between the joint positions (FK) of consecutive windows on the
            frames they share, before the cross-fade: what a hard cut between them would jump by.
    """

    rotations: np.ndarray
    trans: np.ndarray
    fps: float
    genre: str | None
    contacts: np.ndarray | None
    starts: np.ndarray
    window: int
    overlap_error: float

    @property
    def translation(self) -> np.ndarray:
        return self.trans

    @property
    def up(self) -> str:
        return "y"

    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    def joints(self) -> np.ndarray:
        """``(F, 24, 3)`` joint positions (EDGE's FK, pelvis at the translation)."""
        return np.asarray(smpl_forward_kinematics(self.rotations, self.trans, rotation_format="matrix"))


# -- masks -------------------------------------------------------------------------------------------------
def _layout(layout: Any) -> Any:
    if isinstance(layout, str):
        if layout not in _LAYOUTS:
            raise ConfigError(f"layout must be one of {', '.join(_LAYOUTS)}, got {layout!r}")
        return _LAYOUTS[layout]
    if layout is EDGE_151 or layout is ENCHANTDANCE_219 or type(layout) in (type(EDGE_151), type(ENCHANTDANCE_219)):
        return layout
    raise ConfigError(f"layout must be 'edge151', 'enchantdance219' or their layout objects, got {layout!r}")


def _joint_set(joints: Any) -> tuple[tuple[int, ...], bool]:
    """(joint indices, whether the set is one of EDGE's named ones)."""
    if isinstance(joints, str):
        if joints == "lower":
            return LOWER_BODY, True
        if joints == "upper":
            return UPPER_BODY, True
        if joints == "all":
            return tuple(range(SMPL_N_JOINTS)), True
        raise ConfigError(f"joints must be 'lower', 'upper', 'all' or a list of SMPL joint indices, got {joints!r}")
    from choreocam.geometry.smpl import smpl_index

    out = []
    for j in joints:
        if isinstance(j, str):
            out.extend(smpl_index(j))  # ConfigError naming the joint
        elif isinstance(j, bool) or not isinstance(j, numbers.Integral) or not 0 <= j < SMPL_N_JOINTS:
            raise ConfigError(f"joints: {j!r} is not an SMPL joint index in [0, 24)")
        else:
            out.append(int(j))
    if not out:
        raise ConfigError("joints: the joint list is empty")
    return tuple(sorted(set(out))), False


def _frame_mask(frames: Any, n_frames: int) -> np.ndarray:
    a = np.asarray(frames)
    if a.dtype == np.bool_:
        if a.shape != (n_frames,):
            raise ConfigError(f"frames: a boolean frame mask must have shape ({n_frames},), got {a.shape}")
        return a.copy()
    if a.ndim != 1 or (a.size and not np.issubdtype(a.dtype, np.integer)):
        raise ConfigError(f"frames must be a ({n_frames},) bool mask or a list of frame indices, got {a.dtype} "
                          f"{a.shape}")
    if a.size and (a.min() < 0 or a.max() >= n_frames):
        raise ConfigError(f"frames: indices must lie in 0..{n_frames - 1}, got {int(a.min())}..{int(a.max())}")
    m = np.zeros(n_frames, bool)
    m[a.astype(np.int64)] = True
    return m


def edit_mask(layout: Any, n_frames: int, *, frames: Any = None, joints: Any = None,
              root: bool | None = None) -> np.ndarray:
    """EDGE-style constraint mask ``(n_frames, C)`` (True = keep the reference) on a representation's layout.

    * ``frames`` only: every channel of those frames (temporal in-betweening: key poses / clips).
    * ``joints`` only: the joints' rotation channels (and the root's, see ``root``) on every frame.
    * both: the joints' channels on those frames.

    EDGE 151-d: the foot contacts (0–3) are kept with whole frames, and with the joints when the joint set holds
    all four foot joints (7, 8, 10, 11; e.g. the lower body).

    Args:
        layout: ``"edge151"`` / ``"enchantdance219"`` (or :data:`EDGE_151` / :data:`ENCHANTDANCE_219`).
        n_frames: frames of the motion.
        frames: ``(n_frames,)`` bool mask or frame indices.
        joints: ``"lower"`` (:data:`LOWER_BODY`), ``"upper"`` (:data:`UPPER_BODY`), ``"all"``, or SMPL joint
            indices / names.
        root: keep the root translation with the joints (None: True for the named sets, as EDGE's masks, False
            for a joint list).

    Raises:
        ConfigError: neither ``frames`` nor ``joints``, or a bad value.
    """
    lay = _layout(layout)
    n = _int_in(n_frames, "n_frames", 1)
    if frames is None and joints is None:
        raise ConfigError("edit_mask: give frames, joints or both (nothing to keep)")
    rows = np.ones(n, bool) if frames is None else _frame_mask(frames, n)
    cols = np.zeros(lay.dim, bool)
    if joints is None:
        cols[:] = True
    else:
        js, named = _joint_set(joints)
        keep_root = named if root is None else bool(root)
        for j in js:  # a loop over joints
            cols[lay.rotation(j)] = True
        if keep_root:
            cols[lay.root] = True
        if lay is EDGE_151 and set(SMPL_FOOT_JOINTS) <= set(js):
            cols[EDGE_151.contacts] = True
    return rows[:, None] & cols[None, :]


# -- helpers -----------------------------------------------------------------------------------------------
def _check_music(music: Any, dim: int) -> np.ndarray:
    if isinstance(music, Tensor):
        music = music.detach().cpu().numpy()
    a = np.asarray(music, dtype=np.float32)
    if a.ndim != 2 or a.shape[0] < 1:
        raise ConfigError(f"music must be (frames, features), got shape {a.shape}")
    if a.shape[1] != dim:
        raise ConfigError(f"music has {a.shape[1]} features per frame, the model expects {dim}")
    if not np.isfinite(a).all():
        raise ConfigError("music features contain NaN or infinite values")
    return a


def _windows(a: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(W, length, …) slices of a (F, …) array; a song shorter than one window holds its last frame."""
    if a.shape[0] < length:
        a = np.concatenate([a, np.repeat(a[-1:], length - a.shape[0], axis=0)])
    idx = starts[:, None] + np.arange(length)[None, :]
    return a[idx]


class _Gather:
    """Overlap in-painting for any window layout: after every step x ← x[owner window, owner frame]."""

    def __init__(self, starts: np.ndarray, length: int, dim: int = 1) -> None:
        win, frame = inpaint_sources(starts, length=length)
        self.win = torch.as_tensor(win, dtype=torch.long)
        self.frame = torch.as_tensor(frame, dtype=torch.long)
        self.changed = torch.as_tensor((win != np.arange(len(win))[:, None]).any(axis=1))

    def __call__(self, x: Tensor) -> Tensor:
        if self.win.device != x.device:
            self.win, self.frame = self.win.to(x.device), self.frame.to(x.device)
        return x[self.win, self.frame]


class _Constraints:
    """The loop's in-painting: known samples (edit masks, a chunk's carried window) then the overlap gather."""

    def __init__(self, known: KnownSamples | None, gather: _Gather | None) -> None:
        self.known, self.gather = known, gather

    def apply(self, x: Tensor, t: int, *, schedule: Any, generator: Any) -> Tensor:
        if self.known is not None:
            x = self.known.apply(x, t, schedule=schedule, generator=generator)
        return self.gather(x) if self.gather is not None else x

    def finalize(self, x: Tensor) -> Tensor:
        return self.known.finalize(x) if self.known is not None else x


def _ramp(options: DanceGenerationOptions, default: float | None) -> float | None:
    return default if options.guidance_ramp == "auto" else options.guidance_ramp  # type: ignore[return-value]


def _to_numpy(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, Tensor) else np.asarray(x)


@dataclass
class _Job:
    """The sampling batch: music windows, window starts, the edit constraint windows."""

    music: Tensor
    starts: np.ndarray
    value: Tensor | None  # (B, W, C) normalised reference, or None
    mask: Tensor | None  # (B, W, C) bool


class _Chunked:
    """A denoiser whose forward passes run on at most ``rows`` rows at a time (the cache sliced per chunk)."""

    def __init__(self, inner: Any, rows: int) -> None:
        self.inner, self.rows = inner, rows

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> Any:
        return self.inner.encode(conditions, keep)

    def __call__(self, x_t: Tensor, t: Tensor, cache: Any) -> Tensor:
        n = x_t.shape[0]
        if n <= self.rows:
            return self.inner(x_t, t, cache)
        outs = []
        for a in range(0, n, self.rows):  # a loop over chunks of rows
            idx = torch.arange(a, min(n, a + self.rows))
            outs.append(self.inner(x_t[idx], t[idx], cache.index_select(idx)))
        return torch.cat(outs)


class _Student:
    """A guidance-distilled dance denoiser as the loop's denoiser: one branch with every condition, and at each step
    the weight the teacher's guidance would use then (ramped over the first ``ramp`` of the steps)."""

    def __init__(self, inner: Any, timesteps: tuple[int, ...], *, weight: float, ramp: float | None) -> None:
        from choreocam.diffusion.guidance import guidance_weight

        self.inner, n = inner, len(timesteps)
        self.weights = {int(t): guidance_weight(weight, step_index=k, num_steps=n, ramp=ramp)
                        for k, t in enumerate(timesteps)}

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> Any:
        return self.inner.encode(conditions, keep)

    def __call__(self, x_t: Tensor, t: Tensor, cache: Any) -> Tensor:
        return self.inner.model.denoise(x_t, t, cache, guidance=self.weights[int(t.reshape(-1)[0])])


def _lcm_sampler(schedule: NoiseSchedule, options: DanceGenerationOptions, *, clip: float | None,
                 prediction: str) -> Any:
    from choreocam.diffusion.distill import lcm_scheduler
    from choreocam.diffusion.samplers import DiffusersSampler

    if options.steps > options.solver_steps:
        raise ConfigError(f"a distilled dance model samples in at most its {options.solver_steps} solver steps, "
                          f"got steps={options.steps}")
    sampler = DiffusersSampler(lcm_scheduler(schedule, solver_steps=options.solver_steps, clip=clip,
                                             prediction=prediction))
    sampler.set_timesteps(options.steps)
    return sampler


def _in_chunks(fn: Callable[..., Any], x: Tensor, rows: int, *args: Any) -> Tensor:
    """``fn(x)`` (first output) over chunks of ``rows`` rows, concatenated."""
    outs = []
    for a in range(0, x.shape[0], rows):  # a loop over chunks of rows
        out = fn(x[a:a + rows], *args)
        outs.append(out[0] if isinstance(out, tuple) else out)
    return torch.cat(outs)


class _EdgeFamily:
    def __init__(self, model: EdgeDenoiser, normalizer: Normalizer | None, options: DanceGenerationOptions) -> None:
        c = model.config
        if c.motion_dim != EDGE_151.dim:
            raise ConfigError(f"generate_dance: the EDGE model has motion_dim={c.motion_dim}, expected 151")
        if options.window is not None and options.window != c.seq_len:
            raise ConfigError(f"generate_dance: the EDGE model's windows have {c.seq_len} frames, "
                              f"options.window={options.window}")
        self.model, self.normalizer, self.options = model, normalizer, options
        self.window, self.music_dim, self.layout, self.dim = c.seq_len, c.music_dim, EDGE_151, EDGE_151.dim
        self.default_overlap = c.seq_len // 2

    def encode_reference(self, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
        raw = np.asarray(encode_edge151(rot, trans, rotation_format="matrix"), np.float32)
        return raw

    def normalize(self, raw: np.ndarray) -> np.ndarray:
        return raw if self.normalizer is None else np.asarray(self.normalizer.transform(raw), np.float32)

    def sample(self, job: _Job, genre: Tensor | None, generator: torch.Generator, callback: Any) -> Tensor:
        o, c = self.options, self.model.config
        b = job.music.shape[0]
        w = 2.0 if o.guidance is None else float(o.guidance)
        ramp = _ramp(o, 0.5)
        denoiser: Any = EdgeDenoiserAdapter(self.model)
        if c.guidance_embedding:  # a distilled student: LCM, the weight as an input
            sampler: Any = _lcm_sampler(NoiseSchedule.cosine(1000), o, clip=1.0, prediction="x0")
            denoiser, guidance = _Student(denoiser, sampler.timesteps, weight=w, ramp=ramp), None
        else:
            guidance = None if w == 1.0 and ramp is None else ClassifierFreeGuidance(("music",), scale=w, ramp=ramp)
            sampler = DDIMSampler(NoiseSchedule.cosine(1000), eta=1.0 if o.eta is None else o.eta, prediction="x0",
                                  clip_sample=1.0, spacing="reference")
            sampler.set_timesteps(o.steps)
        known = None
        if job.mask is not None and bool(job.mask.any()):
            known = KnownSamples(job.value, job.mask)
        gather = _Gather(job.starts, self.window) if o.inpaint and b > 1 else None
        return sample(_Chunked(denoiser, o.max_batch), sampler, (b, c.seq_len, c.motion_dim),
                      generator=generator,
                      conditions={"music": job.music}, guidance=guidance, inpaint=_Constraints(known, gather),
                      callback=callback, device=job.music.device)

    def decode(self, x: Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
        x = x.cpu()
        raw = _to_numpy(x if self.normalizer is None else self.normalizer.inverse(x)).astype(np.float64)
        return raw, *self.frames(raw)

    @staticmethod
    def frames(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        f = decode_edge151(raw, up="y")
        return np.asarray(f.rotations), np.asarray(f.translation), np.asarray(f.contacts)


class _LatentFamily:
    def __init__(self, model: Any, normalizer: Normalizer | None, options: DanceGenerationOptions,
                 fps: float) -> None:
        vae = model.vae.config
        if vae.input_dim not in (ENCHANTDANCE_219.dim, 216):
            raise ConfigError(f"generate_dance: the Dance VAE has input_dim={vae.input_dim}; generation needs the "
                              f"219-d (or 216-d) vector")
        w = options.window if options.window is not None else (240 if fps >= 40 else 200)
        if w > vae.max_frames:
            raise ConfigError(f"generate_dance: window={w} frames exceeds the VAE's {vae.max_frames}")
        self.model, self.normalizer, self.options = model, normalizer, options
        self.window, self.music_dim, self.layout = w, model.denoiser.config.music_dim, ENCHANTDANCE_219
        self.default_overlap = w // 4
        self.dim = vae.input_dim

    def encode_reference(self, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
        raw = np.asarray(encode_enchantdance219(rot, trans, rotation_format="matrix"), np.float32)
        return raw if self.dim == ENCHANTDANCE_219.dim else raw[:, ENCHANTDANCE_219.rotations]

    def normalize(self, raw: np.ndarray) -> np.ndarray:
        return raw if self.normalizer is None else np.asarray(self.normalizer.transform(raw), np.float32)

    def sample(self, job: _Job, genre: Tensor | None, generator: torch.Generator, callback: Any) -> Tensor:
        o = self.options
        vae, den = self.model.vae, self.model.denoiser
        b, win = job.music.shape[0], self.window
        w = (2.0 if den.config.cfg_null else 1.0) if o.guidance is None else float(o.guidance)
        if w != 1.0 and not den.config.cfg_null:
            raise ConfigError("generate_dance: this denoiser has no null embeddings (release variant); use "
                              "guidance=1")
        conditions: dict[str, Tensor] = {"music": job.music}
        if genre is not None:
            conditions["genre"] = genre[:b] if genre.shape[0] >= b else genre.expand(b)
        ramp = _ramp(o, None)
        denoiser: Any = LatentDenoiserAdapter(den)
        if den.config.guidance_embedding:  # a distilled student: LCM, the weight as an input
            sampler: Any = _lcm_sampler(_latent_schedule(), o, clip=None, prediction=den.config.prediction)
            denoiser, guidance = _Student(denoiser, sampler.timesteps, weight=w, ramp=ramp), None
        else:
            guidance = None if w == 1.0 and ramp is None else ClassifierFreeGuidance(tuple(conditions), scale=w,
                                                                                      ramp=ramp)
            sampler = _latent_sampler(o.steps, 0.0 if o.eta is None else o.eta, den.config.prediction)
        gather = _Gather(job.starts, win) if o.inpaint and b > 1 else None
        n_proj, first_proj = o.inpaint_until * o.steps, math.floor(o.inpaint_from * o.steps)
        edit_rows = None if job.mask is None else job.mask.flatten(1).any(dim=1)
        rows_per_call = o.max_batch

        def project(z0: Tensor, k: int, t: int) -> Tensor:
            overlap = gather is not None and k % o.inpaint_every == 0 and first_proj <= k < n_proj
            if not (overlap or edit_rows is not None):
                return z0
            x = _in_chunks(vae.decode, z0, rows_per_call, win)
            rows = torch.zeros(b, dtype=torch.bool, device=z0.device)
            if overlap:
                x = gather(x)
                rows |= gather.changed.to(z0.device)
            if edit_rows is not None:
                x = torch.where(job.mask, job.value, x)
                rows |= edit_rows
            mu = _in_chunks(vae.encode, x, rows_per_call)
            return torch.where(rows[:, None, None], mu, z0)

        return sample(_Chunked(denoiser, o.max_batch), sampler, (b, *den.config.latent_shape),
                      generator=generator, conditions=conditions, guidance=guidance, callback=callback,
                      project_x0=project, device=job.music.device)

    def decode(self, z: Tensor) -> tuple[np.ndarray, np.ndarray, np.ndarray, None]:
        x = _in_chunks(self.model.vae.decode, z, self.options.max_batch, self.window).cpu()
        raw = _to_numpy(x if self.normalizer is None else self.normalizer.inverse(x)).astype(np.float64)
        return raw, *self.frames(raw)

    def frames(self, raw: np.ndarray) -> tuple[np.ndarray, np.ndarray, None]:
        if raw.shape[-1] == 216:
            raw = np.concatenate([np.zeros(raw.shape[:-1] + (3,)), raw], axis=-1)
        f = decode_enchantdance219(raw, project=True)
        return np.asarray(f.rotations), np.asarray(f.translation), None


def _is_latent(model: Any) -> bool:
    """A latent model: a frozen Dance VAE ``.vae`` and a latent denoiser ``.denoiser`` (``DanceLatentModel``)."""
    return isinstance(getattr(model, "vae", None), DanceVAE) and isinstance(getattr(model, "denoiser", None),
                                                                            LatentDenoiser)


def _latent_schedule() -> NoiseSchedule:
    """EnchantDance's scaled-linear betas 0.00085 → 0.012 over 1000 steps (spec §5.3)."""
    return NoiseSchedule.scaled_linear(1000, beta_start=0.00085, beta_end=0.012)


def _latent_sampler(steps: int, eta: float, prediction: str = "eps") -> DDIMSampler:
    """EnchantDance's DDIM (spec §5.3): scaled-linear betas 0.00085 → 0.012 over 1000 steps, ε-prediction (or the
    denoiser's ``prediction``), no clipping, "leading" spacing with offset 1, the last step onto ᾱ₀ —
    ``latent_dance_sampler(backend="native")`` of :mod:`choreocam.training.dance_tasks` (pipelines sit below
    training), with η."""
    sampler = DDIMSampler(_latent_schedule(), eta=eta, prediction=prediction, clip_sample=None, spacing="leading",
                          steps_offset=1, set_alpha_to_one=False)
    sampler.set_timesteps(steps)
    return sampler


def _family(model: Any, normalizer: Any, options: DanceGenerationOptions, fps: float) -> Any:
    if not isinstance(options, DanceGenerationOptions):
        raise ConfigError(f"options must be DanceGenerationOptions, got {type(options).__name__}")
    if normalizer is not None and not isinstance(normalizer, Normalizer):
        raise ConfigError(f"normalizer must be a choreocam Normalizer or None, got {type(normalizer).__name__}")
    if isinstance(model, EdgeDenoiser):
        fam: Any = _EdgeFamily(model, normalizer, options)
    elif _is_latent(model):
        fam = _LatentFamily(model, normalizer, options, fps)
    else:
        raise ConfigError(f"generate_dance needs a DanceLatentModel or an EdgeDenoiser, got {type(model).__name__}")
    if normalizer is not None and normalizer.n_channels != fam.dim:
        raise ConfigError(f"the normalizer has {normalizer.n_channels} channels, the model's motion {fam.dim}")
    return fam


def _genre(model: Any, genre: Any) -> tuple[Tensor | None, str | None]:
    if genre is None:
        return None, None
    if isinstance(model, EdgeDenoiser) or not model.denoiser.has_genre:
        warnings.warn(f"genre {genre!r} ignored: the model has no genre condition", stacklevel=3)
        return None, None
    n = model.denoiser.config.n_genres
    names = DEFAULT_GENRES if n == len(DEFAULT_GENRES) else tuple(f"genre{i}" for i in range(n))
    if isinstance(genre, str):
        if genre not in names:
            raise ConfigError(f"unknown genre {genre!r}; the model knows {', '.join(names)}")
        index = names.index(genre)
    elif isinstance(genre, bool) or not isinstance(genre, numbers.Integral) or not 0 <= genre < n:
        raise ConfigError(f"genre must be a genre name ({', '.join(names)}), an index in 0..{n - 1} or None, "
                          f"got {genre!r}")
    else:
        index = int(genre)
    return torch.tensor([index], dtype=torch.long), names[index]


def _reference(reference: Any, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    rot, trans, up = smpl_arrays(reference)
    if up != "y":
        raise ConfigError("the reference motion must be y-up (decode EDGE vectors with up='y')")
    if rot.shape[0] != n_frames:
        raise ConfigError(f"the reference motion has {rot.shape[0]} frames, the music {n_frames}")
    return rot, trans


def stitch(rotations: np.ndarray, trans: np.ndarray, starts: np.ndarray, n_frames: int) -> tuple[np.ndarray,
                                                                                                  np.ndarray]:
    """Whole-sequence rotations ``(n, 24, 3, 3)`` and translation ``(n, 3)`` from windows ``(W, L, 24, 3, 3)`` /
    ``(W, L, 3)``: linear cross-fade of the root, slerp of the rotations with the same weights (module docstring).
    ``n_frames`` must be covered by the windows."""
    length = rotations.shape[1]
    w = crossfade_weights(starts, n_frames, length=length)
    t_full = blend_windows(trans, starts, n_frames)
    q = np.asarray(matrix_to_quaternion(rotations))  # (W, L, 24, 4)
    acc_q = np.zeros((n_frames, SMPL_N_JOINTS, 4))
    acc_w = np.zeros(n_frames)
    for i, s in enumerate(np.asarray(starts, np.int64).tolist()):  # a loop over windows
        m = min(length, n_frames - s)
        g = slice(s, s + m)
        wi, prev = w[i, :m], acc_w[g]
        total = prev + wi
        t = np.where(prev > 0, wi / np.where(total > 0, total, 1.0), 1.0)
        t = np.where(wi > 0, t, np.where(prev > 0, 0.0, 1.0))
        mixed = np.asarray(quaternion_slerp(acc_q[g], q[i, :m], t[:, None]))
        acc_q[g] = np.where((prev > 0)[:, None, None], mixed, q[i, :m])
        acc_w[g] = total
    return np.asarray(quaternion_to_matrix(acc_q)), t_full


def overlap_error(rotations: np.ndarray, trans: np.ndarray, starts: np.ndarray) -> float:
    """Mean joint-position distance (metres) of consecutive windows ``(W, L, 24, 3, 3)`` / ``(W, L, 3)`` on the
    frames they share (0 for one window)."""
    starts = np.asarray(starts, np.int64)
    if len(starts) < 2:
        return 0.0
    length = rotations.shape[1]
    joints = np.asarray(smpl_forward_kinematics(rotations, trans, rotation_format="matrix"))
    errs = []
    for i in range(1, len(starts)):  # a loop over windows
        o = int(starts[i - 1] + length - starts[i])
        if o <= 0:
            continue
        a = joints[i - 1, length - o:]
        b = joints[i, :o]
        errs.append(np.linalg.norm(a - b, axis=-1).mean())
    return float(np.mean(errs)) if errs else 0.0


def _run(model: Any, normalizer: Any, music: Any, *, fps: Any, genre: Any, options: DanceGenerationOptions,
         progress: Callable[[int, int], None] | None, edit: tuple[Any, np.ndarray | None, Any, Any, Any] | None,
         ) -> GeneratedDance:
    fps = check_fps(fps)
    fam = _family(model, normalizer, options, fps)
    music_a = _check_music(music, fam.music_dim)
    n = music_a.shape[0]
    win = fam.window
    overlap = fam.default_overlap if options.overlap is None else options.overlap
    if overlap >= win:
        raise ConfigError(f"overlap={overlap} must be shorter than the window ({win} frames)")
    total = max(n, win)
    starts = long_windows(total, length=win, hop=win - overlap)
    genre_t, genre_name = _genre(model, genre)
    device = next(model.parameters()).device  # the model's device (CPU, or a GPU)
    genre_t = None if genre_t is None else genre_t.to(device)
    music_w = torch.as_tensor(_windows(music_a, starts, win)).to(device)
    value_w = mask_w = None
    raw_ref = full_mask = None
    if edit is not None:
        reference, frames, joints, root, _ = edit
        rot, trans = _reference(reference, n)
        full_mask = edit_mask(fam.layout, n, frames=frames, joints=joints, root=root)
        if fam.dim == 216:
            full_mask = full_mask[:, ENCHANTDANCE_219.rotations]
        raw_ref = fam.encode_reference(rot, trans)
        pad = np.zeros((total, fam.dim), bool)
        pad[:n] = full_mask
        value_w = torch.as_tensor(_windows(fam.normalize(raw_ref), starts, win)).to(device)
        mask_w = torch.as_tensor(pad[starts[:, None] + np.arange(win)[None, :]]).to(device)
    generator = torch.Generator().manual_seed(int(options.seed))
    callback = None
    if progress is not None:
        def callback(info: Any) -> None:
            progress(info.index + 1, info.num_steps)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            job = _Job(music=music_w, starts=starts, value=value_w, mask=mask_w)
            x = fam.sample(job, genre_t, generator, callback)
            raw, rot_w, trans_w, contacts_w = fam.decode(x)
    finally:
        model.train(was_training)
    if edit is not None and edit[4]:  # copy the kept channels from the reference (exact constraints)
        ref_w = _windows(raw_ref.astype(np.float64), starts, win)
        raw = np.where(mask_w.cpu().numpy(), ref_w, raw)
        rot_w, trans_w, contacts_w = fam.frames(raw)
    err = overlap_error(rot_w, trans_w, starts)
    rot, trans = stitch(rot_w, trans_w, starts, total)
    contacts = None
    if contacts_w is not None:
        contacts = (blend_windows(contacts_w, starts, total)[:n] > 0.5).astype(np.float64)
    return GeneratedDance(rotations=rot[:n], trans=trans[:n], fps=fps, genre=genre_name, contacts=contacts,
                          starts=starts, window=win, overlap_error=err)


def generate_dance(
    model: Any,
    normalizer: Normalizer | None,
    music: Any,
    *,
    fps: float,
    genre: str | int | None = None,
    options: DanceGenerationOptions = DanceGenerationOptions(),
    progress: Callable[[int, int], None] | None = None,
) -> GeneratedDance:
    """Generate a dance for a whole song (module docstring: windows, in-painting, stitching).

    Args:
        model: a ``DanceLatentModel`` (EnchantDance: ``.vae`` and ``.denoiser``; :mod:`choreocam.training.dance_tasks`,
            ``load_latent_dance``) or an
            :class:`~choreocam.models.edge_denoiser.EdgeDenoiser` (EDGE); run in eval mode here.
        normalizer: the checkpoint's motion normaliser (None: the model works on raw vectors).
        music: ``(F, D)`` music features of the model's kind, one row per motion frame at ``fps``.
        fps: the motion frame rate (the one the model was trained at).
        genre: a genre name of the model (e.g. ``"pop"``) or index; None: the unconditional (null) genre.
            Ignored, with a warning, by models without a genre condition (EDGE).
        options: sampling settings (:class:`DanceGenerationOptions`).
        progress: called with ``(step, total steps)`` after every sampling step.

    Returns:
        A :class:`GeneratedDance` of exactly F frames.

    Raises:
        ConfigError: a model of another type, music of the wrong width or non-finite, bad options, a genre the
            model does not know, or a normaliser of the wrong width.
    """
    return _run(model, normalizer, music, fps=fps, genre=genre, options=options, progress=progress, edit=None)


def edit_dance(
    model: Any,
    normalizer: Normalizer | None,
    music: Any,
    reference: Any,
    *,
    fps: float,
    frames: Any = None,
    joints: Any = None,
    root: bool | None = None,
    genre: str | int | None = None,
    copy_kept: bool | None = None,
    options: DanceGenerationOptions = DanceGenerationOptions(),
    progress: Callable[[int, int], None] | None = None,
) -> GeneratedDance:
    """Generate a dance that keeps parts of a reference motion (module docstring, spec §6.6).

    Args:
        model, normalizer, music, fps, genre, options, progress: as in :func:`generate_dance`.
        reference: the motion to keep parts of, y-up, F frames: a :class:`GeneratedDance`, an ``SmplFrames``,
            an ``SmplSequence`` or a ``(rotations (F, 24, 3, 3) | (F, 24, 3), translation (F, 3))`` pair.
        frames: frames to keep (``(F,)`` bool or indices): key poses / clips to in-between.
        joints: joints to keep: ``"lower"``, ``"upper"``, ``"all"`` or SMPL joint indices / names.
        root: keep the root translation with ``joints`` (:func:`edit_mask`).
        copy_kept: after sampling, copy the kept channels of the decoded vectors from the reference (exact
            constraints). None: True for EDGE (the in-painting already keeps them; this only undoes the
            normaliser's clipping), False for the latent model (the kept parts then are as close as the VAE
            reconstructs them, and never jump).

    Raises:
        ConfigError: as :func:`generate_dance`, plus a reference of another length or a bad mask.
    """
    if copy_kept is None:
        copy_kept = isinstance(model, EdgeDenoiser)
    return _run(model, normalizer, music, fps=fps, genre=genre, options=options, progress=progress,
                edit=(reference, frames, joints, root, bool(copy_kept)))


# -- exports -----------------------------------------------------------------------------------------------
def write_dance(dance: Any, path: PathLike, *, model: MmdModel | None = None, legs: str = "planted",
                fps: float | None = None) -> Path:
    """Write a dance by the file's suffix, atomically.

    * ``.vmd``: retargeted onto the MMD standard skeleton (:func:`~choreocam.convert.smpl_retarget.smpl_to_vmd`)
      of ``model`` (default: the mannequin), ``legs`` ``"planted"`` (default: FK legs with the ankles on the dance's
      ankles), ``"fk"`` or ``"ik"``; 30 fps keys.
    * ``.bvh``: the SMPL skeleton, centimetres, y-up (:func:`~choreocam.convert.smpl_export.smpl_to_bvh`).
    * ``.npz``: AMASS-style (:func:`~choreocam.convert.smpl_export.smpl_to_amass_npz`).

    Args:
        dance: a :class:`GeneratedDance` (or any SMPL motion :func:`smpl_arrays` reads, with ``fps``).
        path: the output file.
        model: the MMD model to retarget onto (``.vmd`` only).
        legs: ``"planted"``, ``"fk"`` or ``"ik"`` (``.vmd`` only; :data:`~choreocam.convert.smpl_retarget.LEG_MODES`).
        fps: frame rate (default ``dance.fps``).

    Returns:
        The path written.

    Raises:
        UsageError: an unknown suffix, or the destination folder does not exist.
        ConfigError: a bad dance, fps or legs.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in DANCE_SUFFIXES:
        raise UsageError(f"{p}: a dance is written as {', '.join(DANCE_SUFFIXES)}, not {p.suffix or 'no suffix'!r}")
    if not p.parent.is_dir():
        raise UsageError(f"{p.parent}: the output folder does not exist")
    rate = getattr(dance, "fps", None) if fps is None else fps
    if rate is None:
        raise ConfigError("write_dance: give fps (the dance has no fps attribute)")
    rate = check_fps(rate)
    if suffix == ".vmd":
        if legs not in LEG_MODES:
            raise ConfigError(f"legs must be one of {', '.join(LEG_MODES)}, got {legs!r}")
        write_vmd(smpl_to_vmd(dance, fps=rate, model=model, legs=legs), p)  # type: ignore[arg-type]
        return p
    if suffix == ".bvh":
        return smpl_to_bvh(dance, p, fps=rate)
    return smpl_to_amass_npz(dance, p, fps=rate)
