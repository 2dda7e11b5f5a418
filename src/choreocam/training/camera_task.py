"""DanceCamera3D's diffusion training task (spec dancecamera3d.md §5.3, §6): a batch of DCM windows → LossOutput.

For a batch of :class:`~choreocam.data.dcm.DcmWindowDataset` windows (normalised ``camera_polar`` or
``camera_centric`` x₀ (B, N, C), ``pose`` (B, N, 180), ``music`` (B, N, D), ``mask`` (B, N, 60)):

1. t ~ Uniform{0, …, T − 1} per window (T = 1000), ε ~ N(0, I);
   x_t = √ᾱ_t·x₀ + √(1 − ᾱ_t)·ε with the cosine schedule (:meth:`choreocam.diffusion.NoiseSchedule.cosine`);
2. condition dropout (:func:`choreocam.diffusion.condition_keep_masks`): the dance is dropped with
   p = 0.25 and the music with p = 0.25, independently per window; a window whose batch row has
   ``music_available`` False (a piece without its song, :class:`~choreocam.data.dcm.DcmWindowDataset`)
   always has its music dropped, so such pieces train only the dance-only and unconditional branches;
3. x̂₀ = denoiser(x_t, t, pose, music, keep_pose, keep_music) (x₀ parameterization: the target is x₀);
4. :class:`~choreocam.training.camera_losses.CameraLoss` (2·rec + 5·vel + 5·acc + 0.0015·body attention).

Randomness comes from the global torch RNG, which :func:`choreocam.training.engine.fit` seeds per step and
rank. Checkpoints (:meth:`CameraDiffusionTask.checkpoint_spec`) hold the denoiser config, the task config
and the six DCM normalisers; :func:`load_camera_denoiser` rebuilds the model from them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.dcm import DcmNormalizers
from choreocam.diffusion import NoiseSchedule, condition_keep_masks
from choreocam.models.camera_denoiser import CameraDenoiser, CameraDenoiserConfig
from choreocam.training.camera_losses import CameraLoss, CameraLossConfig
from choreocam.training.config import CheckpointSpec
from choreocam.training.tasks import LossOutput

__all__ = [
    "CAMERA_MODEL_KIND",
    "CameraDiffusionTask",
    "CameraTaskConfig",
    "camera_model_report",
    "load_camera_denoiser",
    "load_camera_model",
]

#: :attr:`CheckpointSpec.kind` of camera denoiser checkpoints.
CAMERA_MODEL_KIND = "camera_denoiser"
_CAMERA_KEYS = {"polar": "camera_polar", "centric": "camera_centric"}


@dataclass(frozen=True)
class CameraTaskConfig:
    """The camera diffusion task: the denoiser, the loss weights and the diffusion training settings."""

    model: CameraDenoiserConfig = field(default_factory=CameraDenoiserConfig)
    """The denoiser architecture (its ``camera_format`` must equal the loss's)."""
    loss: CameraLossConfig = field(default_factory=CameraLossConfig)
    """Loss weights (spec §6)."""
    num_train_timesteps: int = 1000
    """T of the cosine schedule."""
    dance_drop: float = 0.25
    """Probability of dropping the dance condition of a window."""
    music_drop: float = 0.25
    """Probability of dropping the music condition of a window."""

    def __post_init__(self) -> None:
        if not isinstance(self.model, CameraDenoiserConfig):
            raise ConfigError(
                f"CameraTaskConfig.model must be a CameraDenoiserConfig, got {type(self.model).__name__}")
        if not isinstance(self.loss, CameraLossConfig):
            raise ConfigError(f"CameraTaskConfig.loss must be a CameraLossConfig, got {type(self.loss).__name__}")
        if self.model.camera_format != self.loss.camera_format:
            raise ConfigError(f"CameraTaskConfig: the model predicts the {self.model.camera_format} camera but the "
                              f"loss expects {self.loss.camera_format}")
        t = self.num_train_timesteps
        if isinstance(t, bool) or not isinstance(t, int) or t < 2:
            raise ConfigError(f"CameraTaskConfig.num_train_timesteps must be an integer >= 2, got {t!r}")
        for name in ("dance_drop", "music_drop"):
            p = getattr(self, name)
            if not (isinstance(p, int | float) and not isinstance(p, bool) and math.isfinite(p) and 0 <= p <= 1):
                raise ConfigError(f"CameraTaskConfig.{name} must be a probability in [0, 1], got {p!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (nested model and loss configs)."""
        return {"model": self.model.to_dict(), "loss": self.loss.to_dict(),
                "num_train_timesteps": self.num_train_timesteps, "dance_drop": self.dance_drop,
                "music_drop": self.music_drop}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> CameraTaskConfig:
        """Rebuild :meth:`to_dict` output.

        Raises:
            FormatError: not a mapping, or unknown fields.
            ConfigError: a value out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the camera task config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown CameraTaskConfig fields {unknown}")
        d = dict(data)
        if "model" in d:
            d["model"] = CameraDenoiserConfig.from_dict(d["model"], source=source)
        if "loss" in d:
            d["loss"] = CameraLossConfig.from_dict(d["loss"], source=source)
        return cls(**d)


class CameraDiffusionTask(nn.Module):
    """x₀-prediction diffusion training of the camera denoiser (module docstring).

    Args:
        config: the task configuration.
        normalizers: the DCM normalisers the training windows were normalised with (the loss un-normalises
            the prediction and the pose with them; checkpoints store them).
        model: an existing denoiser of ``config.model`` (default: a new one, initialised from the global RNG).

    Attributes:
        model: the :class:`~choreocam.models.camera_denoiser.CameraDenoiser` (what checkpoints store).
        loss: the :class:`~choreocam.training.camera_losses.CameraLoss`.
        schedule: the cosine :class:`~choreocam.diffusion.NoiseSchedule`.
    """

    def __init__(self, config: CameraTaskConfig, normalizers: DcmNormalizers, *,
                 model: CameraDenoiser | None = None) -> None:
        super().__init__()
        if not isinstance(config, CameraTaskConfig):
            raise ConfigError(f"CameraDiffusionTask needs a CameraTaskConfig, got {type(config).__name__}")
        if not isinstance(normalizers, DcmNormalizers):
            raise ConfigError(f"CameraDiffusionTask needs DcmNormalizers, got {type(normalizers).__name__}")
        if model is not None and (not isinstance(model, CameraDenoiser) or model.config != config.model):
            raise ConfigError("CameraDiffusionTask: the given model must be a CameraDenoiser of config.model")
        self.config = config
        self.normalizers = normalizers
        self.model = model if model is not None else CameraDenoiser(config.model)
        self.loss = CameraLoss.from_normalizers(config.loss, normalizers)
        self.schedule = NoiseSchedule.cosine(config.num_train_timesteps)
        self.camera_key = _CAMERA_KEYS[config.model.camera_format]

    def _inputs(self, batch: Mapping[str, Tensor]) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        if not isinstance(batch, Mapping):
            raise ConfigError(f"CameraDiffusionTask: a batch must be a mapping of tensors, got {type(batch).__name__}")
        missing = [k for k in (self.camera_key, "pose", "music", "mask") if k not in batch]
        if missing:
            raise ConfigError(f"CameraDiffusionTask: the batch lacks {missing} (a DcmWindowDataset with music)")
        x0, pose, music, mask = (batch[k] for k in (self.camera_key, "pose", "music", "mask"))
        if x0.ndim != 3:
            raise ConfigError(f"CameraDiffusionTask: {self.camera_key} must be (B, N, C), got {tuple(x0.shape)}")
        return x0.float(), pose.float(), music.float(), mask

    def keep_masks(self, batch: Mapping[str, Tensor], b: int, device: torch.device) -> dict[str, Tensor]:
        """(B,) bool masks of the conditions kept: random dropout, and the music always dropped where the
        batch's ``music_available`` is False (pieces without their song)."""
        keep = condition_keep_masks(b, {"dance": self.config.dance_drop, "music": self.config.music_drop},
                                    generator=None, device=device)
        available = batch.get("music_available") if isinstance(batch, Mapping) else None
        if available is not None:
            available = torch.as_tensor(available, device=device).reshape(-1).bool()
            if available.shape[0] != b:
                raise ConfigError(f"CameraDiffusionTask: music_available has {available.shape[0]} rows, the batch {b}")
            keep = {**keep, "music": keep["music"] & available}
        return keep

    def forward(self, batch: Mapping[str, Tensor]) -> LossOutput:
        """The loss of one batch (module docstring); ``metrics["t_mean"]`` is the mean drawn timestep / T."""
        x0, pose, music, mask = self._inputs(batch)
        b, dev = x0.shape[0], x0.device
        t = torch.randint(0, self.config.num_train_timesteps, (b,))  # CPU: the schedule indexes on the CPU
        noise = torch.randn_like(x0)
        x_t = self.schedule.add_noise(x0, noise, t)
        keep = self.keep_masks(batch, b, dev)
        pred = self.model(x_t, t.to(dev), pose, music, keep["dance"], keep["music"])
        out = self.loss(pred, x0, pose=pose, mask=mask)
        metrics = {**out.metrics, "t_mean": t.float().mean().to(dev) / self.config.num_train_timesteps}
        return LossOutput(total=out.total, terms=out.terms, metrics=metrics)

    def checkpoint_spec(self) -> CheckpointSpec:
        """Kind ``camera_denoiser``, the denoiser config, the task config and feature facts, the normalisers."""
        m = self.config.model
        return CheckpointSpec(
            kind=CAMERA_MODEL_KIND, config=m.to_dict(),
            metadata={"music_features": m.music_features, "camera_format": m.camera_format,
                      "seq_len": m.seq_len, "task": self.config.to_dict()},
            normalizers=self.normalizers.as_dict(),
        )


def load_camera_denoiser(path: Path, *, ema: bool = True) -> tuple[CameraDenoiser, DcmNormalizers, dict[str, Any]]:
    """Rebuild the denoiser of a training checkpoint (folder, or run directory → its newest checkpoint).

    Args:
        path: checkpoint folder or run directory of :func:`choreocam.training.engine.fit`.
        ema: load the EMA weights (what the reference samples with), else the raw weights.

    Returns:
        ``(model, normalizers, metadata)``: the model in eval mode on the CPU, the six DCM normalisers and the
        checkpoint's metadata (``music_features``, ``camera_format``, ``task``, …) plus its ``step``.

    Raises:
        UsageError: not a checkpoint.
        FormatError: another model kind, missing normalisers, or weights that do not fit the config.
    """
    from choreocam.data.normalize import MinMaxNormalizer
    from choreocam.training.engine import read_checkpoint

    ck = read_checkpoint(path)
    if ck.kind != CAMERA_MODEL_KIND:
        raise FormatError(f"{ck.path}: holds a {ck.kind!r} model, not a {CAMERA_MODEL_KIND}")
    config = CameraDenoiserConfig.from_dict(ck.model_config, source=str(ck.path))
    names = ("pose", "distance", "position", "rotation", "fov", "eye")
    missing = [n for n in names if n not in ck.normalizers]
    if missing or not all(isinstance(ck.normalizers[n], MinMaxNormalizer) for n in names if n in ck.normalizers):
        raise FormatError(f"{ck.path}: the checkpoint lacks the DCM min-max normalisers {missing or list(names)}")
    model = CameraDenoiser(config)
    try:
        model.load_state_dict(ck.ema_weights if ema else ck.weights, strict=True)
    except RuntimeError as err:
        raise FormatError(f"{ck.path}: the weights do not fit the config: {err}") from None
    norms = DcmNormalizers(**{n: ck.normalizers[n] for n in names})
    return model.eval(), norms, {**ck.metadata, "step": ck.step}


def camera_model_report(config: CameraDenoiserConfig) -> dict[str, Any]:
    """``--dry-run``: parameter count and FLOPs per window of a denoiser config (nothing is allocated).

    Returns:
        ``{"parameters", "trainable_parameters", "forward_flops", "train_flops", "encode_flops",
        "denoise_flops", "seq_len"}``: FLOPs of one ``seq_len``-frame window at batch 1, training ≈ 3 × forward.
    """
    from choreocam.models.camera_denoiser import flops_per_window
    from choreocam.training.engine import model_report

    if not isinstance(config, CameraDenoiserConfig):
        raise ConfigError(f"camera_model_report needs a CameraDenoiserConfig, got {type(config).__name__}")
    with torch.device("meta"):
        model = CameraDenoiser(config)
    rep = model_report(model)
    flops = flops_per_window(config)
    return {"parameters": rep.parameters, "trainable_parameters": rep.trainable_parameters,
            "forward_flops": flops.forward, "train_flops": 3 * flops.forward, "encode_flops": flops.encode,
            "denoise_flops": flops.denoise, "seq_len": config.seq_len}


def load_camera_model(path: Path, *, ema: bool = True) -> tuple[nn.Module, DcmNormalizers, dict[str, Any]]:
    """Any trained camera model, by the checkpoint's kind: the diffusion denoiser or a baseline (lstm, fact-ar).

    Returns:
        ``(model, normalizers, metadata)`` as :func:`load_camera_denoiser`, with ``metadata["label"]`` naming the
        model (``"DanceCamera3D"``, ``"DanceRevolution-style LSTM"``, ``"FACT-style AR"``).

    Raises:
        UsageError: not a checkpoint.
        FormatError: not a camera model, or a damaged checkpoint.
    """
    from choreocam.training.camera_baseline_task import CAMERA_BASELINE_KIND, load_camera_baseline
    from choreocam.training.engine import read_checkpoint

    kind = read_checkpoint(path).kind
    if kind == CAMERA_MODEL_KIND:
        model, norms, meta = load_camera_denoiser(path, ema=ema)
        return model, norms, {**meta, "label": "DanceCamera3D"}
    if kind == CAMERA_BASELINE_KIND:
        model, norms, meta = load_camera_baseline(path, ema=ema)
        name = {"lstm": "DanceRevolution-style LSTM", "fact-ar": "FACT-style AR"}.get(model.config.kind,
                                                                                      model.config.kind)
        return model, norms, {**meta, "label": name}
    raise FormatError(f"{path}: holds a {kind!r} model, not a camera model ({CAMERA_MODEL_KIND} or "
                      f"{CAMERA_BASELINE_KIND})")
