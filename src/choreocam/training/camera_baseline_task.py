"""Training of DanceCamera3D's autoregressive baselines (paper Table 2): teacher forcing with the diffusion loss.

For a batch of :class:`~choreocam.data.dcm.DcmWindowDataset` windows (normalised ``camera_polar`` or
``camera_centric`` x (B, N, C), ``pose`` (B, N, 180), ``music`` (B, N, D), ``mask`` (B, N, 60)):

1. x̂ = model(x, pose, music): the teacher-forced prediction, row f from camera frames < f
   (:mod:`choreocam.models.camera_baselines`);
2. :class:`~choreocam.training.camera_losses.CameraLoss` (2·rec + 5·vel + 5·acc + 0.0015·body attention, the
   diffusion model's weights, "the same losses as our model") on the frames that carry loss: all N for the
   LSTM, ``seed_frames … N − 1`` for FACT-AR (:attr:`CameraBaselineConfig.loss_start`) — prediction, target,
   dance and visibility mask are cut to those frames alike.

No noise, no condition dropout: the only randomness is dropout (global torch RNG, which
:func:`choreocam.training.engine.fit` seeds per step and rank). Checkpoints
(:meth:`CameraBaselineTask.checkpoint_spec`, kind ``camera_baseline``) hold the model config, the task config and
the six DCM normalisers; :func:`load_camera_baseline` rebuilds the model from them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.dcm import DcmNormalizers
from choreocam.models.camera_baselines import (
    CameraBaselineConfig,
    CameraFactAR,
    CameraLSTM,
    baseline_flops_per_window,
    build_camera_baseline,
)
from choreocam.training.camera_losses import CameraLoss, CameraLossConfig
from choreocam.training.config import CheckpointSpec
from choreocam.training.tasks import LossOutput

__all__ = [
    "CAMERA_BASELINE_KIND",
    "CameraBaselineTask",
    "CameraBaselineTaskConfig",
    "camera_baseline_report",
    "load_camera_baseline",
]

#: :attr:`CheckpointSpec.kind` of camera baseline checkpoints (the config's ``kind`` says which baseline).
CAMERA_BASELINE_KIND = "camera_baseline"
_CAMERA_KEYS = {"polar": "camera_polar", "centric": "camera_centric"}
_NORMALIZER_NAMES = ("pose", "distance", "position", "rotation", "fov", "eye")


@dataclass(frozen=True)
class CameraBaselineTaskConfig:
    """A baseline training task: the model and the loss weights (the diffusion model's by default)."""

    model: CameraBaselineConfig = field(default_factory=CameraBaselineConfig)
    """The baseline architecture (its ``camera_format`` must equal the loss's)."""
    loss: CameraLossConfig = field(default_factory=CameraLossConfig)
    """Loss weights (spec §6)."""

    def __post_init__(self) -> None:
        if not isinstance(self.model, CameraBaselineConfig):
            raise ConfigError(
                f"CameraBaselineTaskConfig.model must be a CameraBaselineConfig, got {type(self.model).__name__}")
        if not isinstance(self.loss, CameraLossConfig):
            raise ConfigError(
                f"CameraBaselineTaskConfig.loss must be a CameraLossConfig, got {type(self.loss).__name__}")
        if self.model.camera_format != self.loss.camera_format:
            raise ConfigError(f"CameraBaselineTaskConfig: the model predicts the {self.model.camera_format} camera "
                              f"but the loss expects {self.loss.camera_format}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (nested model and loss configs)."""
        return {"model": self.model.to_dict(), "loss": self.loss.to_dict()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> CameraBaselineTaskConfig:
        """Rebuild :meth:`to_dict` output.

        Raises:
            FormatError: not a mapping, or unknown fields.
            ConfigError: a value out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the camera baseline task config must be a JSON object, "
                              f"got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown CameraBaselineTaskConfig fields {unknown}")
        d = dict(data)
        if "model" in d:
            d["model"] = CameraBaselineConfig.from_dict(d["model"], source=source)
        if "loss" in d:
            d["loss"] = CameraLossConfig.from_dict(d["loss"], source=source)
        return cls(**d)


class CameraBaselineTask(nn.Module):
    """Teacher-forced training of a camera baseline (module docstring).

    Args:
        config: the task configuration.
        normalizers: the DCM normalisers the training windows were normalised with (the body-attention loss
            un-normalises prediction and dance with them; checkpoints store them).
        model: an existing model of ``config.model`` (default: a new one, initialised from the global RNG).

    Attributes:
        model: the :class:`~choreocam.models.camera_baselines.CameraLSTM` or ``CameraFactAR`` (what checkpoints
            store).
        loss: the :class:`~choreocam.training.camera_losses.CameraLoss`.
    """

    def __init__(self, config: CameraBaselineTaskConfig, normalizers: DcmNormalizers, *,
                 model: CameraLSTM | CameraFactAR | None = None) -> None:
        super().__init__()
        if not isinstance(config, CameraBaselineTaskConfig):
            raise ConfigError(f"CameraBaselineTask needs a CameraBaselineTaskConfig, got {type(config).__name__}")
        if not isinstance(normalizers, DcmNormalizers):
            raise ConfigError(f"CameraBaselineTask needs DcmNormalizers, got {type(normalizers).__name__}")
        if model is not None and (not isinstance(model, CameraLSTM | CameraFactAR) or model.config != config.model):
            raise ConfigError("CameraBaselineTask: the given model must be a camera baseline of config.model")
        self.config = config
        self.normalizers = normalizers
        self.model = model if model is not None else build_camera_baseline(config.model)
        self.loss = CameraLoss.from_normalizers(config.loss, normalizers)
        self.camera_key = _CAMERA_KEYS[config.model.camera_format]

    def _inputs(self, batch: Mapping[str, Tensor]) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        if not isinstance(batch, Mapping):
            raise ConfigError(f"CameraBaselineTask: a batch must be a mapping of tensors, got {type(batch).__name__}")
        missing = [k for k in (self.camera_key, "pose", "music", "mask") if k not in batch]
        if missing:
            raise ConfigError(f"CameraBaselineTask: the batch lacks {missing} (a DcmWindowDataset with music)")
        x, pose, music, mask = (batch[k] for k in (self.camera_key, "pose", "music", "mask"))
        if not isinstance(x, Tensor) or x.ndim != 3:
            raise ConfigError(f"CameraBaselineTask: {self.camera_key} must be (B, N, C), "
                              f"got {tuple(getattr(x, 'shape', ()))}")
        return x.float(), pose.float(), music.float(), mask

    def forward(self, batch: Mapping[str, Tensor]) -> LossOutput:
        """The loss of one batch on the frames that carry loss (module docstring)."""
        x, pose, music, mask = self._inputs(batch)
        pred = self.model(x, pose, music)
        s = self.config.model.loss_start
        return self.loss(pred[:, s:], x[:, s:], pose=pose[:, s:], mask=mask[:, s:])

    def checkpoint_spec(self) -> CheckpointSpec:
        """Kind ``camera_baseline``, the model config, the task config and feature facts, the normalisers."""
        m = self.config.model
        return CheckpointSpec(
            kind=CAMERA_BASELINE_KIND, config=m.to_dict(),
            metadata={"baseline": m.kind, "music_features": m.music_features, "camera_format": m.camera_format,
                      "seq_len": m.seq_len, "seed_frames": m.seed_frames, "task": self.config.to_dict()},
            normalizers=self.normalizers.as_dict(),
        )


def load_camera_baseline(path: Path, *, ema: bool = True) -> tuple[CameraLSTM | CameraFactAR, DcmNormalizers,
                                                                  dict[str, Any]]:
    """Rebuild the baseline of a training checkpoint (folder, or run directory → its newest checkpoint).

    Args:
        path: checkpoint folder or run directory of :func:`choreocam.training.engine.fit`.
        ema: load the EMA weights, else the raw weights.

    Returns:
        ``(model, normalizers, metadata)``: the model in eval mode on the CPU, the six DCM normalisers and the
        checkpoint's metadata (``baseline``, ``music_features``, ``camera_format``, ``seed_frames``, ``task``, …)
        plus its ``step``.

    Raises:
        UsageError: not a checkpoint.
        FormatError: another model kind, missing normalisers, or weights that do not fit the config.
    """
    from choreocam.data.normalize import MinMaxNormalizer
    from choreocam.training.engine import read_checkpoint

    ck = read_checkpoint(path)
    if ck.kind != CAMERA_BASELINE_KIND:
        raise FormatError(f"{ck.path}: holds a {ck.kind!r} model, not a {CAMERA_BASELINE_KIND}")
    config = CameraBaselineConfig.from_dict(ck.model_config, source=str(ck.path))
    missing = [n for n in _NORMALIZER_NAMES if n not in ck.normalizers]
    if missing or not all(isinstance(ck.normalizers[n], MinMaxNormalizer) for n in _NORMALIZER_NAMES):
        raise FormatError(f"{ck.path}: the checkpoint lacks the DCM min-max normalisers "
                          f"{missing or list(_NORMALIZER_NAMES)}")
    model = build_camera_baseline(config)
    try:
        model.load_state_dict(ck.ema_weights if ema else ck.weights, strict=True)
    except RuntimeError as err:
        raise FormatError(f"{ck.path}: the weights do not fit the config: {err}") from None
    norms = DcmNormalizers(**{n: ck.normalizers[n] for n in _NORMALIZER_NAMES})
    return model.eval(), norms, {**ck.metadata, "step": ck.step}


def camera_baseline_report(config: CameraBaselineConfig) -> dict[str, Any]:
    """``--dry-run``: parameter count and FLOPs per window of a baseline config (nothing is allocated).

    Returns:
        ``{"kind", "parameters", "trainable_parameters", "forward_flops", "train_flops", "encode_flops",
        "generate_flops", "generated_frames", "seq_len"}``: FLOPs of one ``seq_len``-frame window at batch 1
        (:func:`~choreocam.models.camera_baselines.baseline_flops_per_window`), training ≈ 3 × forward.
    """
    from choreocam.training.engine import model_report

    if not isinstance(config, CameraBaselineConfig):
        raise ConfigError(f"camera_baseline_report needs a CameraBaselineConfig, got {type(config).__name__}")
    with torch.device("meta"):
        model = build_camera_baseline(config)
    rep = model_report(model)
    flops = baseline_flops_per_window(config)
    return {"kind": config.kind, "parameters": rep.parameters, "trainable_parameters": rep.trainable_parameters,
            "forward_flops": flops.forward, "train_flops": flops.train, "encode_flops": flops.encode,
            "generate_flops": flops.generate, "generated_frames": flops.generated_frames, "seq_len": config.seq_len}
