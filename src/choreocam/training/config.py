"""Engine-agnostic training configuration: :class:`TrainConfig`, the checkpoint description a task gives
(:class:`CheckpointSpec`) and the callback interface of :func:`choreocam.training.engine.fit`
(:class:`TrainCallback`).

Nothing here imports the training engine, so tasks, presets and the CLI can use these types without it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from torch import nn

from choreocam.core.errors import ConfigError, FormatError

__all__ = [
    "OPTIMIZER_DEFAULT_BETAS",
    "PRECISIONS",
    "STRATEGIES",
    "CheckpointSpec",
    "TrainCallback",
    "TrainConfig",
]

OptimizerName = Literal["adan", "adamw"]
Precision = Literal["32", "bf16-mixed", "16-mixed"]
Strategy = Literal["auto", "ddp", "ddp_spawn", "ddp_fork"]

#: Betas each optimizer uses when :attr:`TrainConfig.betas` is ``None``. Adan's are in the paper's notation
#: (β₁, β₂, β₃) = (0.98, 0.92, 0.99), which is lucidrains' (0.02, 0.08, 0.01) in its "1 − β" convention.
OPTIMIZER_DEFAULT_BETAS: Mapping[str, tuple[float, ...]] = {"adan": (0.98, 0.92, 0.99), "adamw": (0.9, 0.999)}
PRECISIONS: tuple[str, ...] = ("32", "bf16-mixed", "16-mixed")
STRATEGIES: tuple[str, ...] = ("auto", "ddp", "ddp_spawn", "ddp_fork")
_LOGGERS = ("csv", "tensorboard")


def _positive_int(name: str, value: Any, *, allow_none: bool = False, minimum: int = 1) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"TrainConfig.{name} must be an integer >= {minimum}{' or None' if allow_none else ''}, "
                          f"got {value!r}")


def _number(name: str, value: Any, *, lo: float, hi: float = math.inf, lo_open: bool = False,
            hi_open: bool = False, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        lo_s, hi_s = ("(" if lo_open else "[") + f"{lo:g}", f"{hi:g}" + (")" if hi_open else "]")
        raise ConfigError(f"TrainConfig.{name} must be a finite number in {lo_s}, {hi_s}"
                          f"{' or None' if allow_none else ''}, got {value!r}")


@dataclass(frozen=True)
class TrainConfig:
    """How :func:`choreocam.training.engine.fit` trains (DanceCamera3D's settings, spec §9, by default).

    Steps are optimizer steps. ``batch_size`` is per device (as in the reference, 128 per process): a
    run on W devices takes ``W · batch_size`` windows per step, and DDP averages the gradients.
    """

    optimizer: OptimizerName = "adan"
    """``"adan"`` (``pytorch_optimizer.Adan``, decoupled weight decay applied as θ/(1 + lr·wd) like the
    reference's lucidrains implementation) or ``"adamw"`` (``torch.optim.AdamW``)."""
    lr: float = 2e-4
    """Learning rate (constant: no schedule, as the reference)."""
    weight_decay: float = 0.02
    """Weight decay of every parameter."""
    betas: tuple[float, ...] | None = None
    """Optimizer betas; ``None``: :data:`OPTIMIZER_DEFAULT_BETAS` (three for Adan, two for AdamW)."""
    eps: float = 1e-8
    """Optimizer epsilon."""
    batch_size: int = 128
    """Windows per step and device."""
    max_steps: int | None = None
    """Stop after this many optimizer steps of the whole run (a resumed run counts its earlier steps)."""
    max_minutes: float | None = None
    """Stop after this many minutes of this session (checked after every step); at least one limit is needed."""
    ema_decay: float = 0.9999
    """Decay of the parameter EMA, updated after every optimizer step."""
    ema_warmup: bool = False
    """Use ``min(ema_decay, (1 + n)/(10 + n))`` after n updates (the reference has no warm-up)."""
    precision: Precision = "32"
    """Lightning precision: ``"32"``, ``"bf16-mixed"`` or ``"16-mixed"`` (GPU; loss scaling)."""
    accelerator: str = "auto"
    """Lightning accelerator: ``"auto"``, ``"cpu"``, ``"gpu"``, ``"cuda"``, ``"mps"``."""
    devices: int | str = 1
    """Devices (processes) to train on, or ``"auto"``."""
    strategy: Strategy = "auto"
    """``"auto"`` (one device: none; several: ``"ddp"``), ``"ddp"`` (re-launches the command for each rank),
    ``"ddp_spawn"`` or ``"ddp_fork"`` (worker processes; the task and data must pickle). CPU runs use gloo."""
    find_unused_parameters: bool = False
    """DDP's ``find_unused_parameters`` (only for tasks whose graph skips parameters; slower)."""
    gradient_clip_norm: float | None = None
    """Clip the gradient norm to this value (None: no clipping, as the reference)."""
    seed: int = 0
    """Seeds initialisation-independent randomness: data order, and every step's noise/dropout
    (re-derived per step and rank, so that a resumed run repeats the uninterrupted one)."""
    log_every: int = 50
    """Write the running means of the loss terms every this many steps."""
    checkpoint_every: int = 1000
    """Write a checkpoint every this many steps (and always at the end)."""
    keep_checkpoints: int | None = 3
    """Keep the newest this many checkpoints (None: all)."""
    preview_every: int | None = None
    """Call :meth:`TrainCallback.on_preview` every this many steps (None: at every checkpoint)."""
    val_every: int | None = 1000
    """Validate every this many steps and at the end (None: never; also never without validation data)."""
    val_batch_size: int | None = None
    """Validation windows per batch and device (None: ``batch_size``)."""
    val_max_batches: int | None = None
    """Validate on at most this many batches per device (None: the whole validation set)."""
    validate_ema: bool = True
    """Also report the validation loss of the EMA weights (``val_ema/…``)."""
    num_workers: int = 0
    """DataLoader worker processes (in-memory windows: 0 is usually best)."""
    loggers: tuple[str, ...] = ("csv", "tensorboard")
    """``"csv"`` and/or ``"tensorboard"`` (skipped with a warning when tensorboard is not installed)."""
    progress_bar: bool = False
    """Show Lightning's progress bar."""

    def __post_init__(self) -> None:
        if self.optimizer not in OPTIMIZER_DEFAULT_BETAS:
            raise ConfigError(f"TrainConfig.optimizer must be one of {', '.join(OPTIMIZER_DEFAULT_BETAS)}, "
                              f"got {self.optimizer!r}")
        _number("lr", self.lr, lo=0, lo_open=True)
        _number("weight_decay", self.weight_decay, lo=0)
        _number("eps", self.eps, lo=0)
        if self.betas is not None:
            if not isinstance(self.betas, tuple):
                object.__setattr__(self, "betas", tuple(self.betas))  # e.g. a JSON list
            want = len(OPTIMIZER_DEFAULT_BETAS[self.optimizer])
            if len(self.betas) != want:
                raise ConfigError(f"TrainConfig.betas: {self.optimizer} needs {want} betas, got {self.betas!r}")
            for b in self.betas:
                _number("betas", b, lo=0, hi=1, hi_open=True)
        _positive_int("batch_size", self.batch_size)
        _positive_int("max_steps", self.max_steps, allow_none=True)
        _number("max_minutes", self.max_minutes, lo=0, lo_open=True, allow_none=True)
        _number("ema_decay", self.ema_decay, lo=0, hi=1)
        if not isinstance(self.ema_warmup, bool):
            raise ConfigError(f"TrainConfig.ema_warmup must be a bool, got {self.ema_warmup!r}")
        if self.precision not in PRECISIONS:
            raise ConfigError(f"TrainConfig.precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if not isinstance(self.accelerator, str) or not self.accelerator:
            raise ConfigError(f"TrainConfig.accelerator must be a non-empty string, got {self.accelerator!r}")
        if self.devices != "auto":
            _positive_int("devices", self.devices)
        if self.strategy not in STRATEGIES:
            raise ConfigError(f"TrainConfig.strategy must be one of {', '.join(STRATEGIES)}, got {self.strategy!r}")
        for name in ("find_unused_parameters", "validate_ema", "progress_bar"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"TrainConfig.{name} must be a bool, got {getattr(self, name)!r}")
        _number("gradient_clip_norm", self.gradient_clip_norm, lo=0, lo_open=True, allow_none=True)
        _positive_int("seed", self.seed, minimum=0)
        for name in ("log_every", "checkpoint_every"):
            _positive_int(name, getattr(self, name))
        for name in ("keep_checkpoints", "preview_every", "val_every", "val_batch_size", "val_max_batches"):
            _positive_int(name, getattr(self, name), allow_none=True)
        _positive_int("num_workers", self.num_workers, minimum=0)
        if not isinstance(self.loggers, tuple):
            object.__setattr__(self, "loggers", tuple(self.loggers))
        bad = [x for x in self.loggers if x not in _LOGGERS]
        if bad:
            raise ConfigError(f"TrainConfig.loggers: unknown logger(s) {bad}; expected some of {list(_LOGGERS)}")

    @property
    def resolved_betas(self) -> tuple[float, ...]:
        """:attr:`betas`, or the optimizer's defaults."""
        return self.betas if self.betas is not None else OPTIMIZER_DEFAULT_BETAS[self.optimizer]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field (tuples as lists)."""
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> TrainConfig:
        """Rebuild a config written by :meth:`to_dict`; missing fields take their defaults.

        Raises:
            FormatError: ``data`` is not a mapping or has unknown fields.
            ConfigError: a value is out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the training config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown TrainConfig fields {unknown}; written by a newer version?")
        return cls(**dict(data))


@dataclass(frozen=True)
class CheckpointSpec:
    """What a task tells the engine so that a checkpoint can rebuild its model without the task.

    A task passed to :func:`~choreocam.training.engine.fit` has a ``model`` attribute (the network whose
    weights the checkpoint stores) and may define ``checkpoint_spec() -> CheckpointSpec``; without it the
    engine uses ``kind = type(task.model).__name__`` and ``task.model.config.to_dict()`` when that exists.
    """

    kind: str
    """Name of the model family, e.g. ``"camera_denoiser"``: which config class and builder read ``config``."""
    config: Mapping[str, Any]
    """JSON-able model configuration (e.g. ``CameraDenoiserConfig.to_dict()``)."""
    metadata: Mapping[str, Any] = field(default_factory=dict)
    """Other JSON-able facts a loader needs (feature kind, camera format, the task's own config, …)."""
    normalizers: Mapping[str, Any] = field(default_factory=dict)
    """Named :mod:`choreocam.data.normalize` normalisers, saved as tensors beside the weights."""

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not self.kind:
            raise ConfigError(f"CheckpointSpec.kind must be a non-empty string, got {self.kind!r}")
        for name in ("config", "metadata", "normalizers"):
            if not isinstance(getattr(self, name), Mapping):
                raise ConfigError(f"CheckpointSpec.{name} must be a mapping, got {type(getattr(self, name)).__name__}")


class TrainCallback:
    """Engine-agnostic hooks of :func:`~choreocam.training.engine.fit`, all called on the rank-zero process only.

    Subclass and override what you need; every hook does nothing by default. Exceptions propagate and
    stop the run.
    """

    def on_log(self, step: int, metrics: Mapping[str, float]) -> None:
        """After the metrics of ``step`` (train running means, or validation) were written to the loggers."""

    def on_checkpoint(self, step: int, checkpoint_dir: Path) -> None:
        """After the checkpoint of ``step`` was completely written to ``checkpoint_dir``."""

    def on_preview(self, step: int, model: nn.Module, out_dir: Path) -> None:
        """Make preview samples: ``model`` is a copy of the task's model holding the EMA weights (eval
        mode, on the training device); ``out_dir`` (``run_dir/previews/step-NNNNNNNN``) exists."""
