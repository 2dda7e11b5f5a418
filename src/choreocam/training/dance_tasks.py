"""Training tasks and sampling helpers of the dance models: EnchantDance's VAE and latent diffusion, and EDGE.

Every task is an ``nn.Module`` with a ``model`` attribute (what checkpoints store), ``forward(batch) ->
LossOutput``, ``checkpoint_spec()`` and a matching ``load_*`` function; randomness comes from torch's global
RNG, which :func:`choreocam.training.engine.fit` seeds per step and rank. A batch is a mapping with
``motion (B, T, D)`` raw frame vectors (:class:`~choreocam.data.aistpp.DanceWindow` s stacked; no
normalisation), ``music (B, T, M)``, optionally ``genre (B,)`` int64 (dataset genre indices, negative =
unknown) and ``mask (B, T)`` bool (True = valid frame), or a :class:`~choreocam.data.aistpp.DanceBatch`.
:class:`DanceWindowBatches` turns a window dataset (AIST++ or ChoreoSpectrum3D) into such batches for the
engine.

* :class:`DanceVAETask` (spec dance.md §5.1): ``rec_weight``·reconstruction (SmoothL1, β = 1, by default —
  the release; ``"l2"`` — the paper) over valid frames + ``kl_weight`` (1e−4)·mean KL(N(μ, σ²) ‖ N(0, I)),
  plus the optional ``velocity_weight``·MSE of frame differences and ``fk_weight``·MSE of SMPL joint
  positions (FK of the de-normalised 219-d vectors, each matrix orthonormalised from its first two rows by
  Gram–Schmidt — smooth, unlike an SVD projection whose gradient explodes near rotations).
* :class:`LatentDiffusionTask` (§5.2–§5.4): the VAE is frozen inside ``task.model``
  (:class:`DanceLatentModel`, so the checkpoint is self-contained): no gradients, kept in eval mode, and
  left out of the optimizer (the engine optimises the parameters with ``requires_grad`` only). Targets are
  sampled latents z₀ = μ + σ·ε of the frozen encoder; t ~ U{0 … T−1}; the scaled-linear schedule
  (0.00085 → 0.012); ε-prediction, MSE. Condition dropout (classifier-free guidance; the release has none):
  music and genre dropped independently with ``music_drop`` / ``genre_drop`` (0.1 each), and both together with
  ``null_drop`` (0.1): the rows guidance uses as its unconditional branch (no music tokens with the denoiser's
  ``short_unconditional``). The denoiser's ``prediction`` sets the target (ε, the paper's; v; z₀). Optional
  decoded losses (ours, as EDGE's on the motion): ``decoded_weight``·MSE and ``decoded_velocity_weight``·MSE of
  frame differences between the frozen decoder's frames of the predicted ẑ₀ and the window's normalised frames.
* :class:`EdgeTask` (§6.2): x₀-prediction on the min–max normalised 151-d vectors, cosine schedule, music
  dropped with p = 0.25, ``L = 0.636·L_simple + 2.964·L_vel + 0.646·L_FK + 10.942·L_foot``: L_simple = MSE
  over all 151 channels, L_vel = MSE of frame differences of channels 4–150, L_FK = MSE of FK joints from
  root (4–6) + 6D (7–150), L_foot = mean of the squared predicted foot velocities (joints 7, 8, 10, 11)
  where the predicted contact channel (0–3) exceeds 0.95, zero elsewhere. FK runs on the normalised values
  as EDGE does (``fk_space="normalized"``), or on de-normalised ones (``"raw"``).

Sampling (:func:`sample_latent_dance`, :func:`sample_edge_dance`) runs :func:`choreocam.diffusion.loop.sample`
on one window per batch row (no stitching; in-painting constraints are passed through).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from choreocam.audio.aistpp import AISTPP_GENRES
from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.aistpp import DanceBatch, DanceWindow, collate_dance_windows
from choreocam.data.genre_dataset import AISTPP_GENRE_MAP
from choreocam.data.normalize import MinMaxNormalizer, Normalizer, ZScoreNormalizer
from choreocam.data.representations import EDGE_151, ENCHANTDANCE_219, rotation_6d_rows_to_matrix
from choreocam.diffusion import (
    ClassifierFreeGuidance,
    DDIMSampler,
    DiffusersSampler,
    NoiseSchedule,
    condition_keep_masks,
    sample,
)
from choreocam.diffusion.guidance import InpaintConstraint
from choreocam.diffusion.parameterization import (
    DIFFUSERS_PREDICTION,
    check_prediction,
    split_prediction,
    training_target,
)
from choreocam.geometry.smpl import SMPL_FOOT_JOINTS, SMPL_N_JOINTS, smpl_forward_kinematics
from choreocam.models.dance_denoiser import LatentDenoiser, LatentDenoiserAdapter, LatentDenoiserConfig
from choreocam.models.dance_vae import DanceVAE, DanceVAEConfig, frame_mask
from choreocam.models.edge_denoiser import EdgeDenoiser, EdgeDenoiserAdapter, EdgeDenoiserConfig
from choreocam.models.genre_classifier import DEFAULT_GENRES
from choreocam.training.config import CheckpointSpec
from choreocam.training.tasks import LossOutput

__all__ = [
    "DANCE_EDGE_KIND",
    "DANCE_LATENT_KIND",
    "DANCE_VAE_KIND",
    "DanceLatentModel",
    "DanceVAETask",
    "DanceVAETaskConfig",
    "DanceWindowBatches",
    "EdgeTask",
    "EdgeTaskConfig",
    "LatentDanceSample",
    "LatentDiffusionTask",
    "LatentTaskConfig",
    "LatentWindowBatches",
    "aistpp_genre_map",
    "dance_vae_report",
    "edge_model_report",
    "fit_motion_normalizer",
    "latent_diffusion_report",
    "latent_dance_sampler",
    "load_dance_vae",
    "load_edge_dance",
    "load_latent_dance",
    "sample_edge_dance",
    "sample_latent_dance",
]

#: :attr:`CheckpointSpec.kind` of the three dance model families.
DANCE_VAE_KIND = "dance_vae"
DANCE_LATENT_KIND = "dance_latent"
DANCE_EDGE_KIND = "dance_edge"
_MOTION = "motion"  # the normaliser's name in checkpoints


# -- small shared helpers ----------------------------------------------------------------------------
def _check_prob(value: Any, name: str) -> None:
    if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
            and 0 <= value <= 1):
        raise ConfigError(f"{name} must be a probability in [0, 1], got {value!r}")


def _check_weight(value: Any, name: str) -> None:
    if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a finite number >= 0, got {value!r}")


def _check_timesteps(value: Any, name: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 2:
        raise ConfigError(f"{name} must be an integer >= 2, got {value!r}")


def _from_dict(cls: type, data: Any, source: str, nested: Mapping[str, Any]) -> Any:
    if not isinstance(data, Mapping):
        raise FormatError(f"{source}: the {cls.__name__} must be a JSON object, got {type(data).__name__}")
    unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise FormatError(f"{source}: unknown {cls.__name__} fields {unknown}")
    d = dict(data)
    for key, sub in nested.items():
        if key in d:
            d[key] = sub.from_dict(d[key], source=source)
    for key, value in d.items():
        if isinstance(value, list):
            d[key] = tuple(value)
    return cls(**d)


def _check_normalizer(normalizer: Any, dim: int, where: str) -> None:
    if normalizer is None:
        return
    if not isinstance(normalizer, MinMaxNormalizer | ZScoreNormalizer):
        raise ConfigError(f"{where}: normalizer must be a MinMaxNormalizer or ZScoreNormalizer, "
                          f"got {type(normalizer).__name__}")
    if normalizer.n_channels != dim:
        raise ConfigError(f"{where}: the normalizer has {normalizer.n_channels} channels, the model {dim}")


def _batch_fields(batch: Any, where: str, *, need_music: bool) -> tuple[Tensor, Tensor | None, Tensor | None,
                                                                         Tensor | None]:
    """(motion, music, genre, mask) of a mapping batch or a DanceBatch."""
    if isinstance(batch, DanceBatch):
        batch = {"motion": batch.motion, "music": batch.music, "genre": batch.genre}
    if not isinstance(batch, Mapping):
        raise ConfigError(f"{where}: a batch must be a mapping of tensors or a DanceBatch, got {type(batch).__name__}")
    motion = batch.get("motion")
    if not isinstance(motion, Tensor) or motion.ndim != 3:
        shape = tuple(motion.shape) if isinstance(motion, Tensor) else type(motion).__name__
        raise ConfigError(f"{where}: the batch needs 'motion' of shape (B, T, D), got {shape}")
    music = batch.get("music")
    if need_music and not isinstance(music, Tensor):
        raise ConfigError(f"{where}: the batch lacks 'music' (build the dataset with music features)")
    return motion.float(), None if music is None else music.float(), batch.get("genre"), batch.get("mask")


def _masked_mean(values: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``values (B, T, ...)`` over the valid frames ``mask (B, T)`` (every trailing element counts)."""
    m = mask.to(values.dtype).reshape(mask.shape + (1,) * (values.ndim - 2))
    per = values[0, 0].numel() if values.ndim > 2 else 1
    return (values * m).sum() / (m.sum() * per).clamp(min=1.0)


def _velocity_mse(pred: Tensor, target: Tensor, valid: Tensor) -> Tensor:
    """MSE of the frame differences of ``pred`` and ``target (B, T, D)`` over pairs of valid frames."""
    pair = valid[:, 1:] & valid[:, :-1]
    return _masked_mean(((pred[:, 1:] - pred[:, :-1]) - (target[:, 1:] - target[:, :-1])) ** 2, pair)


def _fk_219(vectors: Tensor) -> Tensor:
    """Joints (..., T, 24, 3) of 219-d (or 216-d, at the origin) vectors; matrices by Gram–Schmidt of rows 0–1."""
    if vectors.shape[-1] == ENCHANTDANCE_219.dim:
        trans, mats = vectors[..., ENCHANTDANCE_219.root], vectors[..., ENCHANTDANCE_219.rotations]
    else:
        trans, mats = torch.zeros_like(vectors[..., :3]), vectors
    rows = mats.unflatten(-1, (SMPL_N_JOINTS, 3, 3))[..., :2, :].flatten(-2)
    return smpl_forward_kinematics(rotation_6d_rows_to_matrix(rows), trans, rotation_format="matrix")


def _fk_151(vectors: Tensor) -> Tensor:
    """Joints (..., T, 24, 3) of 151-d vectors (root 4–6, 6D rows 7–150), in the vectors' own (z-up) frame."""
    d6 = vectors[..., EDGE_151.rotations].unflatten(-1, (SMPL_N_JOINTS, 6))
    return smpl_forward_kinematics(rotation_6d_rows_to_matrix(d6), vectors[..., EDGE_151.root],
                                   rotation_format="matrix")


def model_genres(genre: Any, batch: int, device: torch.device, table: Tensor | None, *, where: str) -> Tensor:
    """``(batch,)`` int64 model genre indices of a batch's dataset genres: None → all −1 (unknown, the null genre);
    ``table`` maps dataset index → model index (−1: unknown), None: the identity.

    Raises:
        ConfigError: not a ``(batch,)`` integer tensor, or an index past the table.
    """
    if genre is None:
        return torch.full((batch,), -1, dtype=torch.long, device=device)
    if not isinstance(genre, Tensor) or tuple(genre.shape) != (batch,) or genre.is_floating_point():
        raise ConfigError(f"{where}: genre must be a ({batch},) integer tensor")
    g = genre.to(device=device, dtype=torch.long)
    if table is None:
        return g
    table = table.to(device)
    if bool((g >= table.shape[0]).any()):
        raise ConfigError(f"{where}: genre indices {g.tolist()} exceed the genre_map's {table.shape[0]} entries")
    return torch.where(g >= 0, table[g.clamp(min=0)], g)


def aistpp_genre_map() -> tuple[int, ...]:
    """AIST++ genre index (:data:`~choreocam.audio.aistpp.AISTPP_GENRES`) → index into the four coarse genres
    :data:`~choreocam.models.genre_classifier.DEFAULT_GENRES` (spec §5.5, :data:`AISTPP_GENRE_MAP`): house → 3,
    every other genre → pop (0). Pass it as :attr:`LatentTaskConfig.genre_map` when training on AIST++."""
    return tuple(DEFAULT_GENRES.index(AISTPP_GENRE_MAP[code]) for code in AISTPP_GENRES)


class DanceWindowBatches(torch.utils.data.Dataset):
    """A dataset of :class:`~choreocam.data.aistpp.DanceWindow` s with ``get_batch`` for :func:`~choreocam.training
    .engine.fit`: batches are dicts ``{"motion", "genre", ["music"]}`` (what the dance tasks read).

    Args:
        windows: an ``AistppWindowDataset``, a ``ChoreoSpectrumDataset`` or any map-style dataset of DanceWindow.
    """

    def __init__(self, windows: Any) -> None:
        if not (hasattr(windows, "__len__") and hasattr(windows, "__getitem__")):
            raise ConfigError(f"DanceWindowBatches needs a map-style dataset, got {type(windows).__name__}")
        self.windows = windows

    def __len__(self) -> int:
        return len(self.windows)

    def get_batch(self, indices: Any) -> dict[str, Tensor]:
        """The windows ``indices`` stacked.

        Raises:
            ConfigError: an item is not a DanceWindow, or the items disagree on music.
        """
        items = [self.windows[int(i)] for i in np.asarray(indices, dtype=np.int64).reshape(-1)]
        bad = [type(it).__name__ for it in items if not isinstance(it, DanceWindow)]
        if bad:
            raise ConfigError(f"DanceWindowBatches: items must be DanceWindow, got {bad[0]}")
        b = collate_dance_windows(items)
        out = {"motion": b.motion, "genre": b.genre}
        if b.music is not None:
            out["music"] = b.music
        return out

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        return {k: v[0] for k, v in self.get_batch([index]).items()}


class LatentWindowBatches(torch.utils.data.Dataset):
    """:class:`DanceWindowBatches` with the frozen VAE's posterior of every window computed once, for
    :class:`LatentDiffusionTask` (which then skips its per-step encoder pass, about a third of a step's cost).

    Batches are dicts ``{"latent_mean", "latent_logvar", "motion", "genre", "music"}``: the posterior
    ``(B, L, d)`` of the normalised windows with the base batches' raw windows and conditions (used by the
    task's decoded losses; music and motion stay in the window dataset, so memory grows by ``2·L·d`` numbers
    per window only). The task samples z₀ = μ + σ·ε from them each step, as it would from
    its own encoder pass. Build it with the VAE and normaliser the task holds.

    Args:
        windows: a window dataset or a :class:`DanceWindowBatches`.
        vae: the trained (frozen) Dance VAE.
        normalizer: the normaliser the VAE was trained with (None: none).
        chunk: windows encoded per forward pass.

    Raises:
        ConfigError: not a DanceVAE, an empty dataset, a bad ``chunk``, or windows the VAE cannot encode.
    """

    def __init__(self, windows: Any, vae: DanceVAE, *, normalizer: Normalizer | None = None,
                 chunk: int = 256) -> None:
        if not isinstance(vae, DanceVAE):
            raise ConfigError(f"LatentWindowBatches needs a DanceVAE, got {type(vae).__name__}")
        _check_normalizer(normalizer, vae.config.input_dim, "LatentWindowBatches")
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise ConfigError(f"LatentWindowBatches: chunk must be a positive int, got {chunk!r}")
        self.base = windows if isinstance(windows, DanceWindowBatches) else DanceWindowBatches(windows)
        n = len(self.base)
        if n == 0:
            raise ConfigError("LatentWindowBatches: the window dataset is empty")
        means, logvars = [], []
        was_training = vae.training
        vae.eval()
        try:
            with torch.no_grad():
                for a in range(0, n, chunk):
                    x = self.base.get_batch(np.arange(a, min(a + chunk, n)))["motion"].float()
                    mu, logvar = vae.encode(x if normalizer is None else normalizer.transform(x))
                    means.append(mu)
                    logvars.append(logvar)
        finally:
            vae.train(was_training)
        self.mean, self.logvar = torch.cat(means), torch.cat(logvars)

    def __len__(self) -> int:
        return len(self.base)

    def get_batch(self, indices: Any) -> dict[str, Tensor]:
        """The windows ``indices``: their cached posteriors and their conditions."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        out = self.base.get_batch(idx)
        t = torch.from_numpy(idx)
        out["latent_mean"], out["latent_logvar"] = self.mean[t], self.logvar[t]
        return out

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        return {k: v[0] for k, v in self.get_batch([index]).items()}


def fit_motion_normalizer(windows: Any, *, kind: Literal["minmax", "zscore"] = "minmax",
                          max_windows: int | None = None) -> Normalizer:
    """Fit a per-channel normaliser on the motion of a window dataset (EDGE: min–max over every training frame).

    Args:
        windows: a map-style dataset of DanceWindow (or of dicts with ``"motion"``).
        kind: ``"minmax"`` (EDGE's scaler) or ``"zscore"``.
        max_windows: use only the first this many windows (None: all).

    Raises:
        ConfigError: an empty dataset, an unknown kind, or items without motion.
    """
    if kind not in ("minmax", "zscore"):
        raise ConfigError(f"fit_motion_normalizer: kind must be 'minmax' or 'zscore', got {kind!r}")
    n = len(windows) if max_windows is None else min(len(windows), int(max_windows))
    if n < 1:
        raise ConfigError("fit_motion_normalizer: no windows to fit on")
    frames = []
    for i in range(n):
        it = windows[i]
        motion = it.motion if isinstance(it, DanceWindow) else (it.get("motion") if isinstance(it, Mapping) else None)
        if not isinstance(motion, Tensor):
            raise ConfigError(f"fit_motion_normalizer: item {i} has no motion tensor")
        frames.append(motion.reshape(-1, motion.shape[-1]).numpy())
    data = np.concatenate(frames)
    return MinMaxNormalizer.fit(data) if kind == "minmax" else ZScoreNormalizer.fit(data)


# -- the Dance VAE task --------------------------------------------------------------------------------
@dataclass(frozen=True)
class DanceVAETaskConfig:
    """The Dance VAE task: the architecture and the loss weights."""

    model: DanceVAEConfig = field(default_factory=DanceVAEConfig)
    """The VAE architecture."""
    reconstruction: Literal["smooth_l1", "l2"] = "smooth_l1"
    """``"smooth_l1"`` (β = 1, the release) or ``"l2"`` (MSE, the paper's statement)."""
    rec_weight: float = 1.0
    """Weight of the reconstruction term."""
    kl_weight: float = 1e-4
    """Weight of the mean KL term."""
    velocity_weight: float = 0.0
    """Weight of the MSE of frame differences (0: off)."""
    fk_weight: float = 0.0
    """Weight of the MSE of FK joint positions in metres (0: off; needs a 219- or 216-d model)."""

    def __post_init__(self) -> None:
        if not isinstance(self.model, DanceVAEConfig):
            raise ConfigError(f"DanceVAETaskConfig.model must be a DanceVAEConfig, got {type(self.model).__name__}")
        if self.reconstruction not in ("smooth_l1", "l2"):
            raise ConfigError(f"DanceVAETaskConfig.reconstruction must be 'smooth_l1' or 'l2', "
                              f"got {self.reconstruction!r}")
        for name in ("rec_weight", "kl_weight", "velocity_weight", "fk_weight"):
            _check_weight(getattr(self, name), f"DanceVAETaskConfig.{name}")
        if self.fk_weight > 0 and self.model.input_dim not in (ENCHANTDANCE_219.dim, 216):
            raise ConfigError(f"DanceVAETaskConfig: the FK loss needs 219-d (or 216-d) vectors, the model has "
                              f"input_dim={self.model.input_dim}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> DanceVAETaskConfig:
        """Rebuild :meth:`to_dict` output (FormatError: not a mapping / unknown fields; ConfigError: bad values)."""
        return _from_dict(cls, data, source, {"model": DanceVAEConfig})


class DanceVAETask(nn.Module):
    """Training of the Dance VAE (module docstring).

    Args:
        config: the task configuration.
        normalizer: per-channel normaliser the task applies to the raw motion (stored in checkpoints; the FK
            loss de-normalises with it), or None (EnchantDance: no normalisation).
        model: an existing VAE of ``config.model`` (default: a new one from the global RNG).
    """

    def __init__(self, config: DanceVAETaskConfig, *, normalizer: Normalizer | None = None,
                 model: DanceVAE | None = None) -> None:
        super().__init__()
        if not isinstance(config, DanceVAETaskConfig):
            raise ConfigError(f"DanceVAETask needs a DanceVAETaskConfig, got {type(config).__name__}")
        _check_normalizer(normalizer, config.model.input_dim, "DanceVAETask")
        if model is not None and (not isinstance(model, DanceVAE) or model.config != config.model):
            raise ConfigError("DanceVAETask: the given model must be a DanceVAE of config.model")
        self.config, self.normalizer = config, normalizer
        self.model = model if model is not None else DanceVAE(config.model)

    def forward(self, batch: Any) -> LossOutput:
        """The loss of one batch; ``metrics``: ``mu_abs`` (mean |μ|) and ``sigma`` (mean σ)."""
        c = self.config
        raw, _, _, mask = _batch_fields(batch, "DanceVAETask", need_music=False)
        if raw.shape[-1] != c.model.input_dim:
            raise ConfigError(f"DanceVAETask: motion has {raw.shape[-1]} channels, the model {c.model.input_dim}")
        valid = frame_mask(raw.shape[0], raw.shape[1], mask=mask, device=raw.device)
        x = raw if self.normalizer is None else self.normalizer.transform(raw)
        x_hat, mu, logvar, _ = self.model(x, mask=valid)
        if c.reconstruction == "smooth_l1":
            rec = _masked_mean(F.smooth_l1_loss(x_hat, x, reduction="none", beta=1.0), valid)
        else:
            rec = _masked_mean((x_hat - x) ** 2, valid)
        kl = (0.5 * (mu**2 + logvar.exp() - 1.0 - logvar)).mean()
        terms = {"reconstruction": rec, "kl": kl}
        total = c.rec_weight * rec + c.kl_weight * kl
        if c.velocity_weight > 0:
            vel = _velocity_mse(x_hat, x, valid)
            terms["velocity"] = vel
            total = total + c.velocity_weight * vel
        if c.fk_weight > 0:
            pred_raw = x_hat if self.normalizer is None else self.normalizer.inverse(x_hat)
            fk = _masked_mean((_fk_219(pred_raw) - _fk_219(raw)) ** 2, valid)
            terms["fk"] = fk
            total = total + c.fk_weight * fk
        with torch.no_grad():
            metrics = {"mu_abs": mu.abs().mean(), "sigma": (0.5 * logvar).exp().mean()}
        return LossOutput(total=total, terms=terms, metrics=metrics)

    def checkpoint_spec(self) -> CheckpointSpec:
        """Kind ``dance_vae``: the VAE config, the task config, the normaliser (if any)."""
        return CheckpointSpec(kind=DANCE_VAE_KIND, config=self.config.model.to_dict(),
                              metadata={"task": self.config.to_dict(), "input_dim": self.config.model.input_dim},
                              normalizers={} if self.normalizer is None else {_MOTION: self.normalizer})


# -- latent diffusion --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LatentTaskConfig:
    """The latent diffusion task: the denoiser, the schedule and the condition dropout."""

    denoiser: LatentDenoiserConfig = field(default_factory=LatentDenoiserConfig)
    """The denoiser architecture (its latent shape must be the VAE's)."""
    num_train_timesteps: int = 1000
    """T of the scaled-linear schedule."""
    beta_start: float = 0.00085
    """β of the first timestep."""
    beta_end: float = 0.012
    """β of the last timestep."""
    music_drop: float = 0.1
    """Probability of dropping the music of a window (classifier-free guidance)."""
    genre_drop: float = 0.1
    """Probability of dropping the genre of a window (ignored without a genre condition)."""
    null_drop: float = 0.1
    """Probability of dropping music and genre together (on top of the two independent drops): the
    unconditional branch of guidance gets ``null_drop + (1 − null_drop)·music_drop·genre_drop`` of the rows."""
    genre_map: tuple[int, ...] | None = None
    """Dataset genre index → model genre index (−1: unknown), e.g. :func:`aistpp_genre_map`; None: identity."""
    latent_target: Literal["sample", "mean"] = "sample"
    """Diffusion targets: ``"sample"`` z₀ = μ + σ·ε (the release) or ``"mean"`` μ."""
    decoded_weight: float = 0.0
    """Weight of the MSE between the frozen decoder's frames of the predicted clean latent ẑ₀ and the window's
    normalised frames (0: off, the paper). Goes past the paper, as EDGE's losses on the motion."""
    decoded_velocity_weight: float = 0.0
    """Weight of the MSE of frame differences of the same decoded frames (EDGE's L_vel through the decoder;
    0: off). ẑ₀ comes from the prediction: direct for ``x0``, √ᾱ·z_t − √(1−ᾱ)·v̂ for ``v``, and
    (z_t − √(1−ᾱ)·ε̂)/√ᾱ for ``eps`` (which amplifies ε̂'s error by up to 1/√ᾱ ≈ 15 at the last timestep)."""

    def __post_init__(self) -> None:
        if not isinstance(self.denoiser, LatentDenoiserConfig):
            raise ConfigError(f"LatentTaskConfig.denoiser must be a LatentDenoiserConfig, "
                              f"got {type(self.denoiser).__name__}")
        _check_timesteps(self.num_train_timesteps, "LatentTaskConfig.num_train_timesteps")
        for name in ("beta_start", "beta_end"):
            b = getattr(self, name)
            if not (isinstance(b, int | float) and not isinstance(b, bool) and 0 < b < 1):
                raise ConfigError(f"LatentTaskConfig.{name} must be in (0, 1), got {b!r}")
        _check_prob(self.music_drop, "LatentTaskConfig.music_drop")
        _check_prob(self.genre_drop, "LatentTaskConfig.genre_drop")
        _check_prob(self.null_drop, "LatentTaskConfig.null_drop")
        dropping = self.music_drop > 0 or self.null_drop > 0 or (self.genre_drop > 0 and self.denoiser.n_genres)
        if dropping and not self.denoiser.cfg_null:
            raise ConfigError("LatentTaskConfig: condition dropout needs a denoiser with null embeddings "
                              "(cfg_null=True); set music_drop, genre_drop and null_drop to 0 for the release variant")
        if self.genre_map is not None:
            g = self.denoiser.n_genres
            if not isinstance(self.genre_map, tuple) or not self.genre_map or any(
                    isinstance(v, bool) or not isinstance(v, int) or not -1 <= v < g for v in self.genre_map):
                raise ConfigError(f"LatentTaskConfig.genre_map must be a non-empty tuple of ints in -1 … {g - 1}, "
                                  f"got {self.genre_map!r}")
        if self.latent_target not in ("sample", "mean"):
            raise ConfigError(f"LatentTaskConfig.latent_target must be 'sample' or 'mean', got {self.latent_target!r}")
        for name in ("decoded_weight", "decoded_velocity_weight"):
            _check_weight(getattr(self, name), f"LatentTaskConfig.{name}")

    @property
    def decodes(self) -> bool:
        """Whether the loss decodes the predicted latent (a decoded term has a positive weight)."""
        return self.decoded_weight > 0 or self.decoded_velocity_weight > 0

    def schedule(self) -> NoiseSchedule:
        """The training noise schedule."""
        return NoiseSchedule.scaled_linear(self.num_train_timesteps, beta_start=self.beta_start,
                                           beta_end=self.beta_end)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["denoiser"] = self.denoiser.to_dict()
        d["genre_map"] = None if self.genre_map is None else list(self.genre_map)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> LatentTaskConfig:
        """Rebuild :meth:`to_dict` output (FormatError: not a mapping / unknown fields; ConfigError: bad values)."""
        return _from_dict(cls, data, source, {"denoiser": LatentDenoiserConfig})


class DanceLatentModel(nn.Module):
    """A frozen Dance VAE and a latent denoiser: what a latent-diffusion checkpoint stores (both weights).

    The VAE's parameters have ``requires_grad=False`` and the VAE stays in eval mode whatever ``train()`` is
    called with (no dropout in the frozen encoder's targets).

    Args:
        vae: the trained VAE (frozen here, in place).
        denoiser: the denoiser; its latent shape must be the VAE's.
    """

    def __init__(self, vae: DanceVAE, denoiser: LatentDenoiser) -> None:
        super().__init__()
        if not isinstance(vae, DanceVAE) or not isinstance(denoiser, LatentDenoiser):
            raise ConfigError(f"DanceLatentModel needs a DanceVAE and a LatentDenoiser, got {type(vae).__name__} "
                              f"and {type(denoiser).__name__}")
        if vae.config.latent_shape != denoiser.config.latent_shape:
            raise ConfigError(f"DanceLatentModel: the VAE's latent is {vae.config.latent_shape}, the denoiser's "
                              f"{denoiser.config.latent_shape}")
        self.vae, self.denoiser = vae, denoiser
        self.vae.requires_grad_(False)
        self.vae.eval()

    def train(self, mode: bool = True) -> DanceLatentModel:
        super().train(mode)
        self.vae.eval()
        return self

    @property
    def config(self) -> dict[str, Any]:
        """``{"vae": …, "denoiser": …}``: the checkpoint's model config."""
        return {"vae": self.vae.config.to_dict(), "denoiser": self.denoiser.config.to_dict()}


class LatentDiffusionTask(nn.Module):
    """ε-prediction latent diffusion with a frozen VAE (module docstring).

    Args:
        config: the task configuration.
        vae: the trained Dance VAE (frozen in place).
        denoiser: an existing denoiser of ``config.denoiser`` (default: a new one from the global RNG).
        normalizer: the normaliser the VAE was trained with (None: none).
        music_stats: ``(mean, std)`` of the training set's music features
            (:func:`~choreocam.models.dance_denoiser.music_feature_stats`), set on the denoiser; required when its
            config has ``music_norm`` and it has none yet.

    Raises:
        ConfigError: bad config, VAE, denoiser or normaliser; ``music_norm`` without statistics.
    """

    def __init__(self, config: LatentTaskConfig, vae: DanceVAE, *, denoiser: LatentDenoiser | None = None,
                 normalizer: Normalizer | None = None, music_stats: tuple[Tensor, Tensor] | None = None) -> None:
        super().__init__()
        if not isinstance(config, LatentTaskConfig):
            raise ConfigError(f"LatentDiffusionTask needs a LatentTaskConfig, got {type(config).__name__}")
        if not isinstance(vae, DanceVAE):
            raise ConfigError(f"LatentDiffusionTask needs a DanceVAE, got {type(vae).__name__}")
        if denoiser is not None and (not isinstance(denoiser, LatentDenoiser) or denoiser.config != config.denoiser):
            raise ConfigError("LatentDiffusionTask: the given denoiser must be a LatentDenoiser of config.denoiser")
        _check_normalizer(normalizer, vae.config.input_dim, "LatentDiffusionTask")
        self.config, self.normalizer = config, normalizer
        self.model = DanceLatentModel(vae, denoiser if denoiser is not None else LatentDenoiser(config.denoiser))
        if music_stats is not None:
            if not (isinstance(music_stats, tuple) and len(music_stats) == 2):
                raise ConfigError("LatentDiffusionTask: music_stats must be a (mean, std) pair")
            self.model.denoiser.set_music_stats(*music_stats)
        if not self.model.denoiser.music_stats_set:
            raise ConfigError("LatentDiffusionTask: the denoiser standardises its music (music_norm=True) but has no "
                              "statistics: pass music_stats=music_feature_stats(<the training windows' music>)")
        self.schedule = config.schedule()
        gm = config.genre_map
        self.register_buffer("_genre_map", torch.tensor(gm if gm is not None else [], dtype=torch.long),
                             persistent=False)

    def _genres(self, genre: Any, batch: int, device: torch.device) -> Tensor | None:
        if not self.model.denoiser.has_genre:
            return None
        return model_genres(genre, batch, device, None if self.config.genre_map is None else self._genre_map,
                            where="LatentDiffusionTask")

    def _cached_posterior(self, batch: Mapping[str, Any]) -> tuple[Tensor, Tensor, Tensor, Any]:
        """(mu, logvar, music, genre) of a :class:`LatentWindowBatches` batch."""
        mu, logvar, music = batch.get("latent_mean"), batch.get("latent_logvar"), batch.get("music")
        shape = self.model.vae.config.latent_shape
        for name, v in (("latent_mean", mu), ("latent_logvar", logvar)):
            if not isinstance(v, Tensor) or v.ndim != 3 or tuple(v.shape[1:]) != tuple(shape):
                got = tuple(v.shape) if isinstance(v, Tensor) else type(v).__name__
                raise ConfigError(f"LatentDiffusionTask: the batch's {name!r} must be (B, {shape[0]}, {shape[1]}) "
                                  f"(this VAE's latent), got {got}")
        if mu.shape != logvar.shape:
            raise ConfigError("LatentDiffusionTask: 'latent_mean' and 'latent_logvar' differ in shape")
        if not isinstance(music, Tensor) or music.ndim != 3 or music.shape[0] != mu.shape[0]:
            raise ConfigError("LatentDiffusionTask: the batch lacks 'music' (B, T, M) for its cached latents")
        return mu.float(), logvar.float(), music.float(), batch.get("genre")

    def forward(self, batch: Any) -> LossOutput:
        """The loss of one batch (motion windows, or the cached posteriors of :class:`LatentWindowBatches`);
        ``metrics["t_mean"]`` is the mean drawn timestep / T."""
        c = self.config
        vae, den = self.model.vae, self.model.denoiser
        x, mask = None, None
        if isinstance(batch, Mapping) and "latent_mean" in batch:
            mu, logvar, music, genre = self._cached_posterior(batch)
            if c.decodes:
                raw, _, _, mask = _batch_fields(batch, "LatentDiffusionTask (decoded losses)", need_music=False)
                x = raw if self.normalizer is None else self.normalizer.transform(raw)
        else:
            raw, music, genre, mask = _batch_fields(batch, "LatentDiffusionTask", need_music=True)
            assert music is not None  # noqa: S101 - checked by _batch_fields
            x = raw if self.normalizer is None else self.normalizer.transform(raw)
            with torch.no_grad():
                mu, logvar = vae.encode(x, mask=mask)
        b, dev = mu.shape[0], mu.device
        with torch.no_grad():
            z0 = vae.sample(mu, logvar) if c.latent_target == "sample" else mu
        t = torch.randint(0, c.num_train_timesteps, (b,))
        noise = torch.randn_like(z0)
        z_t = self.schedule.add_noise(z0, noise, t)
        drops = {"music": c.music_drop, "genre": c.genre_drop} if den.has_genre else {"music": c.music_drop}
        keep = condition_keep_masks(b, drops, generator=None, device=dev)
        if c.null_drop > 0:
            some = condition_keep_masks(b, {"any": c.null_drop}, generator=None, device=dev)["any"]
            keep = {k: v & some for k, v in keep.items()}
        out = den(z_t, t.to(dev), music, self._genres(genre, b, dev), keep["music"], keep.get("genre"))
        pred = den.config.prediction
        a = self.schedule.alphas_cumprod[t].to(device=dev, dtype=z0.dtype).view(-1, 1, 1)
        mse = F.mse_loss(out, training_target(z0, noise, a, prediction=pred))
        terms = {f"{pred}_mse": mse}
        total = mse
        if c.decodes:
            assert x is not None  # noqa: S101 - set above whenever c.decodes
            if x.shape[-1] != vae.config.input_dim:
                raise ConfigError(f"LatentDiffusionTask: motion has {x.shape[-1]} channels, the VAE "
                                  f"{vae.config.input_dim}")
            z0_hat = split_prediction(out, z_t, a, prediction=pred)[0]
            valid = frame_mask(x.shape[0], x.shape[1], mask=mask, device=dev)
            x_hat = vae.decode(z0_hat, x.shape[1], mask=valid)
            if c.decoded_weight > 0:
                terms["decoded"] = _masked_mean((x_hat - x) ** 2, valid)
                total = total + c.decoded_weight * terms["decoded"]
            if c.decoded_velocity_weight > 0:
                terms["decoded_velocity"] = _velocity_mse(x_hat, x, valid)
                total = total + c.decoded_velocity_weight * terms["decoded_velocity"]
        metrics = {"t_mean": t.float().mean().to(dev) / c.num_train_timesteps, "latent_std": z0.std().detach()}
        return LossOutput(total=total, terms=terms, metrics=metrics)

    def checkpoint_spec(self) -> CheckpointSpec:
        """Kind ``dance_latent``: the VAE and denoiser configs (the weights of both are in the model state)."""
        d = self.config.denoiser
        return CheckpointSpec(kind=DANCE_LATENT_KIND, config=self.model.config,
                              metadata={"task": self.config.to_dict(), "music_dim": d.music_dim,
                                        "n_genres": d.n_genres, "latent_shape": list(d.latent_shape),
                                        "input_dim": self.model.vae.config.input_dim},
                              normalizers={} if self.normalizer is None else {_MOTION: self.normalizer})


# -- EDGE --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class EdgeTaskConfig:
    """EDGE's diffusion task (spec §6.2)."""

    model: EdgeDenoiserConfig = field(default_factory=EdgeDenoiserConfig)
    """The denoiser architecture (``motion_dim`` must be 151)."""
    num_train_timesteps: int = 1000
    """T of the cosine schedule."""
    music_drop: float = 0.25
    """Probability of dropping the music of a window."""
    simple_weight: float = 0.636
    """Weight of L_simple (MSE over all channels)."""
    velocity_weight: float = 2.964
    """Weight of L_vel (frame differences of channels 4–150)."""
    fk_weight: float = 0.646
    """Weight of L_FK (joint positions)."""
    foot_weight: float = 10.942
    """Weight of L_foot (foot velocity where the predicted contact is on)."""
    contact_threshold: float = 0.95
    """A predicted (normalised) contact channel above this marks the foot static."""
    fk_space: Literal["normalized", "raw"] = "normalized"
    """FK on the normalised vectors (EDGE's code) or on de-normalised ones (needs the normaliser)."""

    def __post_init__(self) -> None:
        if not isinstance(self.model, EdgeDenoiserConfig):
            raise ConfigError(f"EdgeTaskConfig.model must be an EdgeDenoiserConfig, got {type(self.model).__name__}")
        if self.model.motion_dim != EDGE_151.dim:
            raise ConfigError(f"EdgeTaskConfig: EDGE's losses need the 151-d vector, the model has "
                              f"motion_dim={self.model.motion_dim}")
        _check_timesteps(self.num_train_timesteps, "EdgeTaskConfig.num_train_timesteps")
        _check_prob(self.music_drop, "EdgeTaskConfig.music_drop")
        for name in ("simple_weight", "velocity_weight", "fk_weight", "foot_weight"):
            _check_weight(getattr(self, name), f"EdgeTaskConfig.{name}")
        ct = self.contact_threshold
        if not (isinstance(ct, int | float) and not isinstance(ct, bool) and math.isfinite(ct)):
            raise ConfigError(f"EdgeTaskConfig.contact_threshold must be a finite number, got {ct!r}")
        if self.fk_space not in ("normalized", "raw"):
            raise ConfigError(f"EdgeTaskConfig.fk_space must be 'normalized' or 'raw', got {self.fk_space!r}")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["model"] = self.model.to_dict()
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> EdgeTaskConfig:
        """Rebuild :meth:`to_dict` output (FormatError: not a mapping / unknown fields; ConfigError: bad values)."""
        return _from_dict(cls, data, source, {"model": EdgeDenoiserConfig})


class EdgeTask(nn.Module):
    """EDGE's x₀-prediction training with its four losses (module docstring).

    Args:
        config: the task configuration.
        normalizer: the 151-channel min–max normaliser the task applies to the raw motion (EDGE fits it on the
            training frames: :func:`fit_motion_normalizer`), or None when batches are already normalised.
        model: an existing denoiser of ``config.model`` (default: a new one from the global RNG).
    """

    def __init__(self, config: EdgeTaskConfig, *, normalizer: Normalizer | None = None,
                 model: EdgeDenoiser | None = None) -> None:
        super().__init__()
        if not isinstance(config, EdgeTaskConfig):
            raise ConfigError(f"EdgeTask needs an EdgeTaskConfig, got {type(config).__name__}")
        _check_normalizer(normalizer, EDGE_151.dim, "EdgeTask")
        if config.fk_space == "raw" and normalizer is None:
            raise ConfigError("EdgeTask: fk_space='raw' needs the normalizer to de-normalise the prediction")
        if model is not None and (not isinstance(model, EdgeDenoiser) or model.config != config.model):
            raise ConfigError("EdgeTask: the given model must be an EdgeDenoiser of config.model")
        self.config, self.normalizer = config, normalizer
        self.model = model if model is not None else EdgeDenoiser(config.model)
        self.schedule = NoiseSchedule.cosine(config.num_train_timesteps)

    def losses(self, pred: Tensor, target: Tensor) -> dict[str, Tensor]:
        """EDGE's four terms of a predicted and a target normalised x₀ ``(B, N, 151)`` (module docstring)."""
        c = self.config
        simple = F.mse_loss(pred, target)
        p, q = pred[..., EDGE_151.contacts.stop:], target[..., EDGE_151.contacts.stop:]
        vel = F.mse_loss(p[:, 1:] - p[:, :-1], q[:, 1:] - q[:, :-1])
        if c.fk_space == "raw":
            assert self.normalizer is not None  # noqa: S101 - checked in __init__
            pred_fk, target_fk = self.normalizer.inverse(pred), self.normalizer.inverse(target)
        else:
            pred_fk, target_fk = pred, target
        joints_pred, joints_target = _fk_151(pred_fk), _fk_151(target_fk)
        fk = F.mse_loss(joints_pred, joints_target)
        feet = joints_pred[..., list(SMPL_FOOT_JOINTS), :]  # (B, N, 4, 3)
        foot_v = torch.cat([feet[:, 1:] - feet[:, :-1], torch.zeros_like(feet[:, :1])], dim=1)
        static = pred[..., EDGE_151.contacts] > c.contact_threshold
        foot = (foot_v * static[..., None].to(foot_v.dtype)).pow(2).mean()
        return {"simple": simple, "velocity": vel, "fk": fk, "foot": foot}

    def forward(self, batch: Any) -> LossOutput:
        """The loss of one batch; ``metrics["t_mean"]`` is the mean drawn timestep / T."""
        c = self.config
        raw, music, _, _ = _batch_fields(batch, "EdgeTask", need_music=True)
        assert music is not None  # noqa: S101
        if raw.shape[-1] != EDGE_151.dim:
            raise ConfigError(f"EdgeTask: motion must have 151 channels, got {raw.shape[-1]}")
        x0 = raw if self.normalizer is None else self.normalizer.transform(raw)
        b, dev = x0.shape[0], x0.device
        t = torch.randint(0, c.num_train_timesteps, (b,))
        x_t = self.schedule.add_noise(x0, torch.randn_like(x0), t)
        keep = condition_keep_masks(b, {"music": c.music_drop}, generator=None, device=dev)
        pred = self.model(x_t, t.to(dev), music, keep["music"])
        terms = self.losses(pred, x0)
        total = (c.simple_weight * terms["simple"] + c.velocity_weight * terms["velocity"]
                 + c.fk_weight * terms["fk"] + c.foot_weight * terms["foot"])
        return LossOutput(total=total, terms=terms,
                          metrics={"t_mean": t.float().mean().to(dev) / c.num_train_timesteps})

    def checkpoint_spec(self) -> CheckpointSpec:
        """Kind ``dance_edge``: the denoiser config, the task config, the normaliser."""
        m = self.config.model
        return CheckpointSpec(kind=DANCE_EDGE_KIND, config=m.to_dict(),
                              metadata={"task": self.config.to_dict(), "music_features": m.music_features,
                                        "seq_len": m.seq_len},
                              normalizers={} if self.normalizer is None else {_MOTION: self.normalizer})


# -- loading -----------------------------------------------------------------------------------------------
def _read(path: Path, kind: str) -> Any:
    from choreocam.training.engine import read_checkpoint

    ck = read_checkpoint(path)
    if ck.kind != kind:
        raise FormatError(f"{ck.path}: holds a {ck.kind!r} model, not a {kind}")
    return ck


def _load_weights(model: nn.Module, ck: Any, ema: bool) -> None:
    try:
        model.load_state_dict(ck.ema_weights if ema else ck.weights, strict=True)
    except RuntimeError as err:
        raise FormatError(f"{ck.path}: the weights do not fit the config: {err}") from None


def _normalizer_of(ck: Any) -> Normalizer | None:
    norm = ck.normalizers.get(_MOTION)
    if norm is not None and not isinstance(norm, MinMaxNormalizer | ZScoreNormalizer):
        raise FormatError(f"{ck.path}: the motion normaliser has an unknown type {type(norm).__name__}")
    return norm


def load_dance_vae(path: Path, *, ema: bool = True) -> tuple[DanceVAE, Normalizer | None, dict[str, Any]]:
    """Rebuild the VAE of a ``dance_vae`` checkpoint (folder, or run directory → its newest checkpoint).

    Returns:
        ``(vae, normalizer or None, metadata incl. "step")``; the model in eval mode on the CPU.

    Raises:
        UsageError: not a checkpoint. FormatError: another kind, or weights that do not fit.
    """
    ck = _read(Path(path), DANCE_VAE_KIND)
    model = DanceVAE(DanceVAEConfig.from_dict(ck.model_config, source=str(ck.path)))
    _load_weights(model, ck, ema)
    return model.eval(), _normalizer_of(ck), {**ck.metadata, "step": ck.step}


def load_latent_dance(path: Path, *, ema: bool = True) -> tuple[DanceLatentModel, Normalizer | None, dict[str, Any]]:
    """Rebuild the VAE + denoiser of a ``dance_latent`` checkpoint (self-contained: both weights are in it).

    Returns:
        ``(model, normalizer or None, metadata incl. "step")``; eval mode, CPU.

    Raises:
        UsageError: not a checkpoint. FormatError: another kind, a malformed config, or weights that do not fit.
    """
    ck = _read(Path(path), DANCE_LATENT_KIND)
    cfg = ck.model_config
    if not isinstance(cfg, Mapping) or set(cfg) != {"vae", "denoiser"}:
        raise FormatError(f"{ck.path}: a dance_latent config must hold 'vae' and 'denoiser'")
    vae = DanceVAE(DanceVAEConfig.from_dict(cfg["vae"], source=str(ck.path)))
    den = LatentDenoiser(LatentDenoiserConfig.from_dict(cfg["denoiser"], source=str(ck.path)))
    model = DanceLatentModel(vae, den)
    _load_weights(model, ck, ema)
    return model.eval(), _normalizer_of(ck), {**ck.metadata, "step": ck.step}


def load_edge_dance(path: Path, *, ema: bool = True) -> tuple[EdgeDenoiser, Normalizer | None, dict[str, Any]]:
    """Rebuild the denoiser of a ``dance_edge`` checkpoint.

    Returns:
        ``(model, normalizer or None, metadata incl. "step")``; eval mode, CPU.

    Raises:
        UsageError: not a checkpoint. FormatError: another kind, or weights that do not fit.
    """
    ck = _read(Path(path), DANCE_EDGE_KIND)
    model = EdgeDenoiser(EdgeDenoiserConfig.from_dict(ck.model_config, source=str(ck.path)))
    _load_weights(model, ck, ema)
    return model.eval(), _normalizer_of(ck), {**ck.metadata, "step": ck.step}


# -- reports (--dry-run) ---------------------------------------------------------------------------------
def _count(model: nn.Module) -> tuple[int, int]:
    return (sum(p.numel() for p in model.parameters()),
            sum(p.numel() for p in model.parameters() if p.requires_grad))


def dance_vae_report(config: DanceVAEConfig, *, n_frames: int = 240) -> dict[str, Any]:
    """Parameters and FLOPs of one ``n_frames`` window (batch 1) of a VAE config; nothing is allocated.

    Returns:
        ``{"parameters", "trainable_parameters", "encode_flops", "decode_flops", "forward_flops",
        "train_flops" (≈ 3 × forward), "n_frames"}``.
    """
    from choreocam.models.dance_vae import dance_vae_flops

    if not isinstance(config, DanceVAEConfig):
        raise ConfigError(f"dance_vae_report needs a DanceVAEConfig, got {type(config).__name__}")
    with torch.device("meta"):
        n, nt = _count(DanceVAE(config))
    f = dance_vae_flops(config, n_frames)
    fwd = f.encode + f.decode
    return {"parameters": n, "trainable_parameters": nt, "encode_flops": f.encode, "decode_flops": f.decode,
            "forward_flops": fwd, "train_flops": 3 * fwd, "n_frames": n_frames}


def latent_diffusion_report(config: LatentDenoiserConfig, *, vae_config: DanceVAEConfig | None = None,
                            n_frames: int = 240) -> dict[str, Any]:
    """Parameters (denoiser + frozen VAE) and FLOPs of one ``n_frames`` window of the latent diffusion stage.

    Returns:
        ``{"parameters", "trainable_parameters" (the denoiser), "vae_parameters", "encode_flops" (music path),
        "denoise_flops" (one step), "forward_flops", "train_flops" (3 × denoiser forward + the VAE encode),
        "decode_flops" (the VAE decode, once per sample), "n_frames"}``.
    """
    from choreocam.models.dance_denoiser import latent_denoiser_flops
    from choreocam.models.dance_vae import dance_vae_flops

    if not isinstance(config, LatentDenoiserConfig):
        raise ConfigError(f"latent_diffusion_report needs a LatentDenoiserConfig, got {type(config).__name__}")
    vae_config = vae_config if vae_config is not None else DanceVAEConfig(n_latent_tokens=config.n_latent_tokens,
                                                                         d_model=config.d_model)
    with torch.device("meta"):
        nd, _ = _count(LatentDenoiser(config))
        nv, _ = _count(DanceVAE(vae_config))
    f = latent_denoiser_flops(config, n_frames)
    v = dance_vae_flops(vae_config, n_frames)
    return {"parameters": nd + nv, "trainable_parameters": nd, "vae_parameters": nv, "encode_flops": f["encode"],
            "denoise_flops": f["denoise"], "forward_flops": f["forward"], "train_flops": 3 * f["forward"] + v.encode,
            "decode_flops": v.decode, "n_frames": n_frames}


def edge_model_report(config: EdgeDenoiserConfig) -> dict[str, Any]:
    """Parameters and FLOPs of one ``seq_len`` window (batch 1) of an EDGE config; nothing is allocated.

    Returns:
        ``{"parameters", "trainable_parameters", "encode_flops", "denoise_flops", "forward_flops", "train_flops",
        "seq_len"}``.
    """
    from choreocam.models.edge_denoiser import edge_denoiser_flops

    if not isinstance(config, EdgeDenoiserConfig):
        raise ConfigError(f"edge_model_report needs an EdgeDenoiserConfig, got {type(config).__name__}")
    with torch.device("meta"):
        n, nt = _count(EdgeDenoiser(config))
    f = edge_denoiser_flops(config)
    return {"parameters": n, "trainable_parameters": nt, "encode_flops": f["encode"], "denoise_flops": f["denoise"],
            "forward_flops": f["forward"], "train_flops": 3 * f["forward"], "seq_len": config.seq_len}


# -- sampling --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LatentDanceSample:
    """What :func:`sample_latent_dance` returns."""

    motion: Tensor
    """``(B, T, input_dim)`` decoded frame vectors (de-normalised when a normaliser was given)."""
    latents: Tensor
    """``(B, L, d)`` the sampled latents z₀."""


def latent_dance_sampler(steps: int = 50, *, backend: Literal["diffusers", "native"] = "diffusers",
                         num_train_timesteps: int = 1000, beta_start: float = 0.00085,
                         beta_end: float = 0.012, prediction: str = "eps") -> DiffusersSampler | DDIMSampler:
    """EnchantDance's inference sampler with its timesteps set (spec §5.3): DDIM, η = 0, ε-prediction, no clipping,
    "leading" spacing with ``steps_offset = 1`` (981, 961, …, 1 for 50 steps), last step onto ᾱ₀.

    Args:
        steps: DDIM steps.
        backend: ``"diffusers"`` (its ``DDIMScheduler`` with ``beta_schedule="scaled_linear"``) or ``"native"``
            (:class:`~choreocam.diffusion.DDIMSampler`, the same arithmetic in float64).
        prediction: what the denoiser outputs (``LatentDenoiserConfig.prediction``: ``"eps"``, ``"v"``, ``"x0"``).

    Raises:
        ConfigError: bad step count, backend or prediction. MissingDependencyError-like ImportError: no diffusers.
    """
    if backend == "diffusers":
        from diffusers import DDIMScheduler

        sched = DDIMScheduler(num_train_timesteps=num_train_timesteps, beta_start=beta_start, beta_end=beta_end,
                              beta_schedule="scaled_linear", clip_sample=False, set_alpha_to_one=False,
                              steps_offset=1, prediction_type=DIFFUSERS_PREDICTION[check_prediction(
                                  prediction, "latent_dance_sampler")], timestep_spacing="leading")
        sampler: DiffusersSampler | DDIMSampler = DiffusersSampler(sched, eta=0.0)
    elif backend == "native":
        schedule = NoiseSchedule.scaled_linear(num_train_timesteps, beta_start=beta_start, beta_end=beta_end)
        sampler = DDIMSampler(schedule, eta=0.0, prediction=check_prediction(prediction, "latent_dance_sampler"),
                              clip_sample=None, spacing="leading", steps_offset=1, set_alpha_to_one=False)
    else:
        raise ConfigError(f"latent_dance_sampler: backend must be 'diffusers' or 'native', got {backend!r}")
    sampler.set_timesteps(steps)
    return sampler


def _check_guidance(guidance: Any, where: str) -> float:
    if isinstance(guidance, bool) or not isinstance(guidance, int | float) or not math.isfinite(guidance):
        raise ConfigError(f"{where}: guidance must be a finite number, got {guidance!r}")
    return float(guidance)


def sample_latent_dance(
    model: DanceLatentModel,
    music: Tensor,
    genre: Tensor | None = None,
    *,
    steps: int = 50,
    guidance: float = 2.0,
    generator: torch.Generator | None = None,
    n_frames: int | None = None,
    normalizer: Normalizer | None = None,
    inpaint: InpaintConstraint | None = None,
    backend: Literal["diffusers", "native"] = "diffusers",
    x_T: Tensor | None = None,
) -> LatentDanceSample:
    """Sample one latent per music window and decode it (EnchantDance inference, spec §5.3–§5.4).

    Args:
        model: a :class:`DanceLatentModel` (e.g. from :func:`load_latent_dance`); run in eval mode here.
        music: ``(B, T, music_dim)`` features of each window.
        genre: ``(B,)`` int64 genre indices of the model's genres (negative: unknown → null genre), or None
            (null genre everywhere).
        steps: DDIM steps (50).
        guidance: classifier-free guidance weight w: ε̂ = ε̂_u + w·(ε̂_c − ε̂_u) with ε̂_u dropping music and genre;
            1 runs the conditional branch only (the release's behaviour).
        generator: source of the initial noise (the DDIM steps are deterministic).
        n_frames: frames to decode (default T).
        normalizer: the motion normaliser of the checkpoint, to de-normalise the decoded vectors (None: none).
        inpaint: a constraint on the latents, passed to :func:`choreocam.diffusion.sample`.
        backend: the sampler (:func:`latent_dance_sampler`).
        x_T: initial noise ``(B, L, d)`` (drawn from ``generator`` when omitted).

    Raises:
        ConfigError: bad shapes, guidance on a model without null embeddings, or a bad step count.
    """
    if not isinstance(model, DanceLatentModel):
        raise ConfigError(f"sample_latent_dance needs a DanceLatentModel, got {type(model).__name__}")
    w = _check_guidance(guidance, "sample_latent_dance")
    den = model.denoiser
    den._check_music(music)
    b, t_music = music.shape[0], music.shape[1]
    n_frames = t_music if n_frames is None else n_frames
    if w != 1.0 and not den.config.cfg_null:
        raise ConfigError("sample_latent_dance: this denoiser has no null embeddings (release variant); use "
                          "guidance=1")
    conditions: dict[str, Tensor] = {"music": music}
    if genre is not None:
        conditions["genre"] = den._check_genre(genre, b)  # type: ignore[assignment]
    cfg = None if w == 1.0 else ClassifierFreeGuidance(conditions=tuple(conditions), scale=w)
    sampler = latent_dance_sampler(steps, backend=backend, prediction=model.denoiser.config.prediction)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            z = sample(LatentDenoiserAdapter(den), sampler, (b, *den.config.latent_shape), generator=generator,
                       conditions=conditions, guidance=cfg, inpaint=inpaint, x_T=x_T, dtype=music.dtype,
                       device=music.device)
            motion = model.vae.decode(z, n_frames)
    finally:
        model.train(was_training)
    if normalizer is not None:
        motion = normalizer.inverse(motion)
    return LatentDanceSample(motion=motion, latents=z)


def sample_edge_dance(
    model: EdgeDenoiser,
    music: Tensor,
    *,
    steps: int = 50,
    guidance: float = 2.0,
    eta: float = 1.0,
    generator: torch.Generator | None = None,
    normalizer: Normalizer | None = None,
    inpaint: InpaintConstraint | None = None,
    guidance_ramp: float | None = None,
    x_T: Tensor | None = None,
) -> Tensor:
    """Sample one EDGE window per music window (spec §6.4: DDIM 50 steps, η = 1, x̂₀ clamped to [−1, 1], w = 2).

    Args:
        model: an :class:`EdgeDenoiser` (run in eval mode here).
        music: ``(B, N, music_dim)`` features.
        steps: DDIM steps on the reference grid (999, 979, …, 19).
        guidance: weight w of x̂ = x̂_u + w·(x̂_c − x̂_u); 1 runs the conditional branch only.
        eta: DDIM η (EDGE: 1, stochastic).
        generator: the only source of randomness.
        normalizer: the checkpoint's min–max normaliser to de-normalise the result (None: normalised output).
        inpaint: a constraint in normalised space (e.g. :class:`~choreocam.diffusion.KnownSamples`,
            :class:`~choreocam.diffusion.WindowOverlap`), passed to :func:`choreocam.diffusion.sample`.
        guidance_ramp: EDGE long mode's ramp fraction (0.5), or None.
        x_T: initial noise ``(B, N, 151)``.

    Returns:
        ``(B, N, 151)`` motion vectors.

    Raises:
        ConfigError: bad shapes or arguments.
    """
    if not isinstance(model, EdgeDenoiser):
        raise ConfigError(f"sample_edge_dance needs an EdgeDenoiser, got {type(model).__name__}")
    w = _check_guidance(guidance, "sample_edge_dance")
    c = model.config
    model._check_seq(music, c.music_dim, "music")
    cfg = None if w == 1.0 and guidance_ramp is None else ClassifierFreeGuidance(("music",), scale=w,
                                                                                  ramp=guidance_ramp)
    sampler = DDIMSampler(NoiseSchedule.cosine(1000), eta=eta, prediction="x0", clip_sample=1.0,
                          spacing="reference")
    sampler.set_timesteps(steps)
    was_training = model.training
    model.eval()
    try:
        with torch.no_grad():
            x = sample(EdgeDenoiserAdapter(model), sampler, (music.shape[0], c.seq_len, c.motion_dim),
                       generator=generator, conditions={"music": music}, guidance=cfg, inpaint=inpaint, x_T=x_T,
                       dtype=music.dtype, device=music.device)
    finally:
        model.train(was_training)
    return x if normalizer is None else normalizer.inverse(x)
