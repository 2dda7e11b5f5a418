"""The training engine adapter: the only module of choreocam that imports Lightning.

* :func:`fit` trains any task (an ``nn.Module`` mapping a batch to a
  :class:`~choreocam.training.tasks.LossOutput`) for a number of steps or minutes on one device or many
  (Lightning's DDP: gradients are averaged across processes), with a parameter EMA, CSV/TensorBoard logs,
  validation, previews and self-describing, resumable checkpoints (layout below).
* :func:`train_genre_classifier` wraps a :class:`~choreocam.training.tasks.GenreClassifierTask` in a
  small ``LightningModule`` and writes a genre checkpoint (:mod:`choreocam.training.checkpoint`).

DDP wrapping and unwrapping and all rank-zero logic live only here.

Run directory of :func:`fit`::

    run_dir/
      checkpoints/
        step-00001000/               one folder per checkpoint, written under a temporary name and renamed
          config.json                {"format": "choreocam.training_run", "format_version": 1, "step",
                                      "choreocam_version", "versions", "model": {"kind", "config"},
                                      "metadata", "train_config", "world_size", "global_batch_size",
                                      "replica_hashes", "metrics", "files": {name: {"file", "sha256"}}}
          model.safetensors          the raw weights: the unwrapped task.model state_dict (no "module." prefixes)
          ema.safetensors            the same keys with the EMA parameters
          normalizers.safetensors    the task's normalisers (choreocam.data.normalize), when it has any
          training_state.pt          {"format", "version", "step", "optimizer", "ema": {decay, warmup,
                                      num_updates}, "precision", "task_extra", "rng", "world_size",
                                      "global_batch_size"}: tensors and plain containers only, read with
                                      torch.load(weights_only=True)
        last                         the name of the newest complete checkpoint folder
      history.jsonl                  every logged record ({"step": …, "train/loss": …}), one JSON object a line
      logs/csv/version_N/metrics.csv Lightning's CSV logger, one version per session
      tensorboard/                   TensorBoard events, when tensorboard is installed
      previews/step-NNNNNNNN/        what TrainCallback.on_preview writes

**Determinism.** Step k (0-based) of rank r uses the windows ``perm_e[(k mod S)·W·B + r·B : … + B]`` with
``perm_e`` a permutation of the training set seeded by ``(seed, epoch e = k div S)``, S = steps per epoch,
W devices, B the per-device batch; before step k the global torch RNG (CPU and CUDA) is seeded from
``(seed, r, k)``. So noise, timesteps, condition dropout and dropout are a function of (seed, rank, step):
a run resumed from a checkpoint with the same devices and batch size repeats the uninterrupted run (bit for
bit on the CPU), and validation (seeded from ``(seed, rank, batch)``) does not disturb training.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import logging
import math
import os
import shutil
import time
import uuid
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import timedelta
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
from torch import Tensor, nn
from torch.utils.data import DataLoader, Dataset

from choreocam import __version__
from choreocam.core.errors import ChoreocamError, ConfigError, FormatError, UsageError
from choreocam.core.paths import atomic_write_text
from choreocam.data.genre_dataset import GenreBatch, GenreClipDataset, genre_collate, scan_genre_folders, split_songs
from choreocam.models.genre_classifier import GenreClassifier, GenreClassifierConfig, build_genre_classifier
from choreocam.training.checkpoint import clip_spec_for, save_genre_checkpoint
from choreocam.training.config import CheckpointSpec, TrainCallback, TrainConfig
from choreocam.training.ema import ParameterEMA
from choreocam.training.tasks import GenreClassifierTask, LossOutput

__all__ = [
    "RUN_FORMAT",
    "EpochStats",
    "GenreTrainResult",
    "ModelReport",
    "RunCheckpoint",
    "TrainResult",
    "checkpoint_spec_of",
    "fit",
    "latest_checkpoint",
    "load_training_state",
    "model_report",
    "read_checkpoint",
    "train_genre_classifier",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class EpochStats:
    """Metrics of one training epoch (means over the epoch's clips)."""

    epoch: int
    """1-based epoch number."""
    train_loss: float
    """Mean cross-entropy over the training clips."""
    train_accuracy: float
    """Fraction of training clips classified right (with dropout active, as trained)."""
    val_loss: float | None
    """Mean cross-entropy over the validation clips; ``None`` without a validation split."""
    val_accuracy: float | None
    """Fraction of validation clips classified right; ``None`` without a validation split."""
    seconds: float
    """Wall time of the epoch, validation included."""


@dataclass(frozen=True)
class GenreTrainResult:
    """What :func:`train_genre_classifier` returns."""

    history: list[EpochStats]
    """One entry per epoch."""
    model: GenreClassifier
    """The trained classifier, in eval mode on the CPU."""
    run_dir: Path
    """Where ``config.json`` and ``model.safetensors`` were written."""
    train_songs: list[Path]
    """Songs whose clips were trained on."""
    val_songs: list[Path]
    """Songs whose clips were validated on (disjoint from ``train_songs``)."""


def _check_run_dir(run_dir: Path, data_dir: Path) -> None:
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"{run_dir}: run directory exists and is not a folder")
    if run_dir.is_dir() and any(run_dir.iterdir()):
        raise UsageError(
            f"{run_dir}: run directory is not empty; choose a new one (earlier runs are never overwritten)"
        )
    data_abs, run_abs = data_dir.resolve(), run_dir.resolve()
    if run_abs == data_abs or data_abs in run_abs.parents:
        raise UsageError(f"{run_dir}: run directory must not lie inside the dataset folder {data_dir}")


def train_genre_classifier(
    cfg: GenreClassifierConfig,
    *,
    data_dir: Path,
    run_dir: Path,
    epochs: int,
    batch_size: int,
    lr: float = 1e-4,
    seed: int,
    accelerator: str = "auto",
    devices: int | str | list[int] = "auto",
    val_fraction: float = 0.2,
    min_last_clip: float = 0.5,
    pretrained_dir: Path | None = None,
    num_workers: int = 0,
) -> GenreTrainResult:
    """Train a genre classifier on ``data_dir/<genre>/<song>`` and write a checkpoint to ``run_dir``.

    Cross-entropy, Adam (torch defaults besides ``lr``; the paper: lr 1e-4, 100 epochs), songs split
    by :func:`~choreocam.data.genre_dataset.split_songs`, every clip in memory. The run is seeded
    with Lightning's ``seed_everything(seed)`` (model initialisation, dropout) and the shuffling of
    the training clips uses its own generator seeded with ``seed``. Each epoch logs one INFO line
    (``choreocam.training.engine``) with the train and validation loss and accuracy.

    Args:
        cfg: model and input configuration.
        data_dir: dataset folder; its sub-folder names must be genres of ``cfg``.
        run_dir: output folder: must not exist yet or be empty, and must not be inside ``data_dir``.
        epochs: training epochs (>= 1).
        batch_size: clips per step (>= 1).
        lr: Adam learning rate (> 0).
        seed: seed of the split, the initialisation and the shuffling.
        accelerator: Lightning accelerator (``"auto"``, ``"cpu"``, ``"gpu"``, ...).
        devices: Lightning devices.
        val_fraction: fraction of each genre's songs held out for validation, in ``[0, 1)``.
        min_last_clip: keep a song's last partial clip if at least this fraction of a clip.
        pretrained_dir: local folder with pretrained AST weights (see
            :func:`~choreocam.models.genre_classifier.build_genre_classifier`); ``None``: random init.
        num_workers: DataLoader worker processes (the clips are in memory; 0 is usually best).

    Returns:
        The per-epoch history, the trained model and the split.

    Raises:
        ConfigError: an argument is out of range.
        UsageError: bad ``data_dir`` (missing, no audio, unknown genre folder) or ``run_dir``.
        FormatError: a song cannot be decoded.
    """
    data_dir, run_dir = Path(data_dir), Path(run_dir)
    for name, value in (("epochs", epochs), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"train_genre_classifier: {name} must be an integer >= 1, got {value!r}")
    if not (isinstance(lr, int | float) and math.isfinite(lr) and lr > 0):
        raise ConfigError(f"train_genre_classifier: lr must be > 0, got {lr!r}")
    if not data_dir.is_dir():
        raise UsageError(f"{data_dir}: dataset folder does not exist or is not a folder")
    _check_run_dir(run_dir, data_dir)
    spec = clip_spec_for(cfg, min_last_clip=min_last_clip)
    songs = scan_genre_folders(data_dir, genres=cfg.genres)
    train_songs, val_songs = split_songs(songs, val_fraction=val_fraction, seed=seed)
    # Seed, then build the model before decoding any audio, so that a bad pretrained_dir fails fast.
    pl.seed_everything(seed, workers=True, verbose=False)
    model = build_genre_classifier(cfg, pretrained_dir=pretrained_dir)
    t0 = time.perf_counter()
    train_set = GenreClipDataset(train_songs, spec=spec)
    val_set = GenreClipDataset(val_songs, spec=spec)
    if len(train_set) == 0:
        raise UsageError(f"{data_dir}: the training songs give no clips")
    logger.info(
        "genre data: %d train songs (%d clips), %d validation songs (%d clips), loaded in %.1f s",
        len(train_songs), len(train_set), len(val_songs), len(val_set), time.perf_counter() - t0,
    )

    task = GenreClassifierTask(model)
    lit = _LitTask(task, lr=lr)
    history_cb = _History(epochs=epochs)
    shuffle_gen = torch.Generator().manual_seed(seed)
    train_loader = DataLoader(
        train_set, batch_size=batch_size, shuffle=True, generator=shuffle_gen, collate_fn=genre_collate,
        num_workers=num_workers,
    )
    val_loader = (
        DataLoader(val_set, batch_size=batch_size, shuffle=False, collate_fn=genre_collate, num_workers=num_workers)
        if len(val_set) else None
    )
    run_dir.mkdir(parents=True, exist_ok=True)
    t_fit = time.perf_counter()
    with _quiet_lightning():
        trainer = pl.Trainer(
            accelerator=accelerator,
            devices=devices,
            max_epochs=epochs,
            logger=False,
            enable_checkpointing=False,
            enable_progress_bar=False,
            enable_model_summary=False,
            num_sanity_val_steps=0,
            limit_val_batches=None if val_loader is not None else 0,
            callbacks=[history_cb],
            default_root_dir=run_dir,
        )
        logger.info(
            "genre training: %s backbone, %d epochs, batch %d, lr %g, seed %d on %s × %d",
            cfg.backbone, epochs, batch_size, lr, seed, type(trainer.accelerator).__name__, trainer.num_devices,
        )
        trainer.fit(lit, train_dataloaders=train_loader, val_dataloaders=val_loader)
    fit_seconds = time.perf_counter() - t_fit
    model = task.model.to("cpu").eval()  # the unwrapped module: no DDP / Lightning prefixes

    history = history_cb.history
    last = history[-1] if history else None
    summary: dict[str, Any] = {
        "epochs": epochs,
        "batch_size": batch_size,
        "optimizer": "Adam",
        "lr": lr,
        "seed": seed,
        "val_fraction": val_fraction,
        "min_last_clip": min_last_clip,
        "data_dir": str(data_dir.resolve()),
        "pretrained_dir": None if pretrained_dir is None else str(Path(pretrained_dir).resolve()),
        "train_songs": len(train_songs),
        "val_songs": len(val_songs),
        "train_clips": len(train_set),
        "val_clips": len(val_set),
        "val_song_files": [str(s.path.relative_to(data_dir)) for s in val_songs],
        "final_train_accuracy": None if last is None else last.train_accuracy,
        "final_val_accuracy": None if last is None else last.val_accuracy,
        "fit_seconds": round(fit_seconds, 3),
        "accelerator": type(trainer.accelerator).__name__,
        "devices": trainer.num_devices,
        "versions": _versions(),
        "history": [asdict(h) for h in history],
    }
    if trainer.is_global_zero:
        save_genre_checkpoint(model, run_dir, training=summary)
        logger.info("genre classifier written to %s", run_dir)
    return GenreTrainResult(
        history=history,
        model=model,
        run_dir=run_dir,
        train_songs=[s.path for s in train_songs],
        val_songs=[s.path for s in val_songs],
    )


@contextlib.contextmanager
def _quiet_lightning() -> Iterator[None]:
    """Silence Lightning's start-up banner (INFO) and its warnings that do not apply here, for one fit."""
    banner = logging.getLogger("lightning.pytorch.utilities.rank_zero")
    level = banner.level
    banner.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            # The clips are tensors in memory: DataLoader workers would not help.
            warnings.filterwarnings("ignore", message=r".*does not have many workers.*")
            warnings.filterwarnings("ignore", message=r".*number of training batches.*")
            # val_fraction=0: no validation loader on purpose.
            warnings.filterwarnings("ignore", message=r".*no `val_dataloader`.*")
            # Lightning 2.6 on torch >= 2.10 (its own code, nothing to do on our side).
            warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
            yield
    finally:
        banner.setLevel(level)


def _versions() -> dict[str, str]:
    import lightning
    import transformers


    return {"torch": torch.__version__, "transformers": transformers.__version__, "lightning": lightning.__version__}


class _LitTask(pl.LightningModule):
    """Lightning shell around an engine-agnostic task: the optimizer and per-epoch logging only."""

    def __init__(self, task: GenreClassifierTask, *, lr: float) -> None:
        super().__init__()
        self.task = task
        self.lr = lr

    def _step(self, batch: GenreBatch, stage: str) -> torch.Tensor:
        out = self.task(batch)
        n = len(batch)
        self.log(f"{stage}/loss", out.total.detach(), on_step=False, on_epoch=True, batch_size=n, sync_dist=True)
        for name, value in out.metrics.items():
            self.log(f"{stage}/{name}", value, on_step=False, on_epoch=True, batch_size=n, sync_dist=True)
        return out.total

    def training_step(self, batch: GenreBatch, batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: GenreBatch, batch_idx: int) -> None:
        self._step(batch, "val")

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(self.task.parameters(), lr=self.lr)


class _History(pl.Callback):
    """Collects one :class:`EpochStats` per epoch and logs it (on rank zero)."""

    def __init__(self, *, epochs: int) -> None:
        self.epochs = epochs
        self.history: list[EpochStats] = []
        self._t = 0.0

    def on_train_epoch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        self._t = time.perf_counter()

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        m = trainer.callback_metrics

        def get(key: str) -> float | None:
            return float(m[key]) if key in m else None

        stats = EpochStats(
            epoch=trainer.current_epoch + 1,
            train_loss=float(m["train/loss"]),
            train_accuracy=float(m["train/accuracy"]),
            val_loss=get("val/loss"),
            val_accuracy=get("val/accuracy"),
            seconds=time.perf_counter() - self._t,
        )
        self.history.append(stats)
        if trainer.is_global_zero:
            val = (
                "no validation" if stats.val_loss is None
                else f"val loss {stats.val_loss:.4f} acc {stats.val_accuracy:.3f}"
            )
            logger.info(
                "genre epoch %d/%d: train loss %.4f acc %.3f, %s (%.1f s)",
                stats.epoch, self.epochs, stats.train_loss, stats.train_accuracy, val, stats.seconds,
            )


# ==================================================================================================
# The generic engine: fit(task, train_data, val_data, config, run_dir)
# ==================================================================================================
RUN_FORMAT = "choreocam.training_run"
RUN_FORMAT_VERSION = 1
STATE_FORMAT = "choreocam.training_state"
STATE_FORMAT_VERSION = 1
CHECKPOINTS_DIR = "checkpoints"
LAST_FILE = "last"
HISTORY_FILE = "history.jsonl"
_RUN_CONFIG = "config.json"
_FILES = {"model": "model.safetensors", "ema": "ema.safetensors", "normalizers": "normalizers.safetensors",
          "training_state": "training_state.pt"}
_UNBOUNDED_STEPS = 2**40  # the length of the batch stream when only max_minutes bounds the run


@dataclass(frozen=True)
class TrainResult:
    """What :func:`fit` returns."""

    run_dir: Path
    """The run directory."""
    checkpoint: Path | None
    """The newest checkpoint folder (written at the end of the session)."""
    step: int
    """Optimizer steps completed in the whole run."""
    start_step: int
    """The step this session started from (0 for a fresh run, the checkpoint's step when resumed)."""
    history: list[dict[str, float]]
    """Every logged record of the run (``history.jsonl``), each with its ``step``."""
    seconds: float
    """Wall time of this session's ``Trainer.fit``."""
    task: nn.Module
    """The task given to :func:`fit`, holding the final raw weights (train mode, on the CPU)."""


@dataclass(frozen=True)
class RunCheckpoint:
    """A checkpoint folder read back by :func:`read_checkpoint` (everything but the training state)."""

    path: Path
    """The checkpoint folder."""
    step: int
    """Optimizer steps behind these weights."""
    kind: str
    """Model family (:attr:`CheckpointSpec.kind`)."""
    model_config: dict[str, Any]
    """The model configuration as saved (build the model from it)."""
    metadata: dict[str, Any]
    """The task's metadata (feature kind, camera format, …)."""
    train_config: TrainConfig
    """How the run was trained."""
    weights: dict[str, Tensor]
    """Raw weights (the model's state_dict)."""
    ema_weights: dict[str, Tensor]
    """EMA weights, same keys."""
    normalizers: dict[str, Any]
    """Named normalisers (empty when the task had none)."""
    info: dict[str, Any] = field(repr=False)
    """The whole ``config.json``."""


@dataclass(frozen=True)
class ModelReport:
    """What ``--dry-run`` prints: size and cost of a model."""

    parameters: int
    """All parameters."""
    trainable_parameters: int
    """Parameters with ``requires_grad``."""
    forward_flops: int | None
    """FLOPs (2 per multiply-add) of one forward over one window, when an example was given."""

    @property
    def train_flops(self) -> int | None:
        """≈ 3 × forward (forward + backward) per window."""
        return None if self.forward_flops is None else 3 * self.forward_flops

    def to_dict(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "trainable_parameters": self.trainable_parameters,
                "forward_flops": self.forward_flops, "train_flops": self.train_flops}


def model_report(model: nn.Module, *, example: Callable[[nn.Module], Any] | None = None) -> ModelReport:
    """Parameter count and FLOPs per window of ``model`` (for ``--dry-run``).

    Args:
        model: the network (any device, ``meta`` included).
        example: ``example(model)`` runs one forward of one window (batch 1); its FLOPs are counted with
            :class:`torch.utils.flop_counter.FlopCounterMode` under ``torch.no_grad``. None: no FLOPs.

    Raises:
        ConfigError: ``model`` is not a module or ``example`` is not callable.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(model, nn.Module):
        raise ConfigError(f"model_report needs an nn.Module, got {type(model).__name__}")
    if example is not None and not callable(example):
        raise ConfigError(f"model_report: example must be callable, got {type(example).__name__}")
    n = sum(p.numel() for p in model.parameters())
    nt = sum(p.numel() for p in model.parameters() if p.requires_grad)
    flops = None
    if example is not None:
        with torch.no_grad(), FlopCounterMode(display=False) as counter:
            example(model)
        flops = int(counter.get_total_flops())
    return ModelReport(parameters=int(n), trainable_parameters=int(nt), forward_flops=flops)


# -- tasks and their checkpoint description --------------------------------------------------------
def _task_model(task: nn.Module) -> nn.Module:
    model = getattr(task, "model", None)
    if not isinstance(model, nn.Module):
        raise ConfigError(f"fit: the task {type(task).__name__} needs a `model` attribute (the nn.Module whose "
                          "weights the checkpoints store)")
    return model


def checkpoint_spec_of(task: nn.Module) -> CheckpointSpec:
    """The task's :class:`~choreocam.training.config.CheckpointSpec`: ``task.checkpoint_spec()`` if it has
    one, else ``kind = type(task.model).__name__`` and ``task.model.config.to_dict()`` (or ``{}``).

    Raises:
        ConfigError: no ``model`` attribute, or ``checkpoint_spec()`` returns something else.
    """
    model = _task_model(task)
    fn = getattr(task, "checkpoint_spec", None)
    if callable(fn):
        spec = fn()
        if not isinstance(spec, CheckpointSpec):
            raise ConfigError(f"{type(task).__name__}.checkpoint_spec() must return a CheckpointSpec, "
                              f"got {type(spec).__name__}")
    else:
        cfg = getattr(model, "config", None)
        spec = CheckpointSpec(kind=type(model).__name__,
                              config=cfg.to_dict() if hasattr(cfg, "to_dict") else {})
    try:
        json.dumps({"config": spec.config, "metadata": spec.metadata}, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{type(task).__name__}: checkpoint config and metadata must be JSON-able: {err}") from None
    return spec


def _json_roundtrip(x: Any) -> Any:
    return json.loads(json.dumps(x, allow_nan=False))


# -- deterministic data order and seeds ------------------------------------------------------------
def _derive_seed(*parts: int) -> int:
    """A 63-bit seed from integers (numpy's SeedSequence hashing: independent streams)."""
    return int(np.random.SeedSequence([int(p) & 0xFFFFFFFFFFFFFFFF for p in parts]).generate_state(1, np.uint64)[0]
               >> np.uint64(1))


_DATA_STREAM, _STEP_STREAM, _VAL_STREAM = 0x64617461, 0x73746570, 0x76616C


def _fetch(data: Any, idx: np.ndarray) -> Any:
    get_batch = getattr(data, "get_batch", None)
    if callable(get_batch):
        return get_batch(idx)
    from torch.utils.data import default_collate

    return default_collate([data[int(i)] for i in idx])


class _StepBatches(Dataset):
    """Item i = this rank's batch of global step ``first_step + i`` (module docstring, Determinism)."""

    def __init__(self, data: Any, *, batch_size: int, world: int, rank: int, seed: int, first_step: int,
                 n_steps: int) -> None:
        self.data, self.batch_size, self.world, self.rank = data, batch_size, world, rank
        self.seed, self.first_step, self.n_steps = seed, first_step, n_steps
        self.n = len(data)
        self.global_batch = batch_size * world
        self.steps_per_epoch = self.n // self.global_batch
        self._epoch, self._perm = -1, np.zeros(0, np.int64)

    def __len__(self) -> int:
        return self.n_steps

    def indices(self, step: int) -> np.ndarray:
        epoch, j = divmod(step, self.steps_per_epoch)
        if epoch != self._epoch:
            g = torch.Generator().manual_seed(_derive_seed(self.seed, _DATA_STREAM, epoch))
            self._perm, self._epoch = torch.randperm(self.n, generator=g).numpy(), epoch
        a = j * self.global_batch + self.rank * self.batch_size
        return self._perm[a: a + self.batch_size]

    def __getitem__(self, i: int) -> Any:
        return _fetch(self.data, self.indices(self.first_step + int(i)))


def _val_batches(data: Any, *, batch_size: int, rank: int, world: int, max_batches: int | None) -> Iterator[Any]:
    idx = np.arange(rank, len(data), world, dtype=np.int64)
    n = math.ceil(len(idx) / batch_size)
    for b in range(n if max_batches is None else min(n, max_batches)):
        yield _fetch(data, idx[b * batch_size: (b + 1) * batch_size])


def _batch_size_of(batch: Any) -> int:
    if isinstance(batch, Tensor):
        return int(batch.shape[0]) if batch.ndim else 1
    if isinstance(batch, Mapping):
        for v in batch.values():
            return _batch_size_of(v)
    if isinstance(batch, list | tuple) and batch:
        return _batch_size_of(batch[0])
    n = getattr(batch, "__len__", None)
    return int(n()) if callable(n) else 1


# -- checkpoint files ------------------------------------------------------------------------------
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def _cpu_state(state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    # clone: state_dicts may share storage between keys, which safetensors refuses
    return {k: v.detach().to("cpu").contiguous().clone() for k, v in state.items()}


def _save_safetensors(state: Mapping[str, Tensor], path: Path, kind: str) -> None:
    from safetensors.torch import save_file

    save_file(_cpu_state(state), str(path), metadata={"format": RUN_FORMAT, "content": kind})


def _load_safetensors(path: Path, expected_sha: str | None) -> dict[str, Tensor]:
    from safetensors.torch import load as load_bytes

    if not path.is_file():
        raise FormatError(f"{path}: checkpoint file is missing")
    blob = path.read_bytes()
    if expected_sha is not None and hashlib.sha256(blob).hexdigest() != expected_sha:
        raise FormatError(f"{path}: checksum does not match {_RUN_CONFIG}; the file is damaged or replaced")
    try:
        return load_bytes(blob)
    except Exception as err:  # noqa: BLE001 - safetensors raises a bare SafetensorError among others
        raise FormatError(f"{path}: not a readable safetensors file: {err}") from None


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The newest complete checkpoint folder of a run directory (``checkpoints/last``), or None.

    Raises:
        FormatError: ``last`` names a folder that does not exist.
    """
    root = Path(run_dir) / CHECKPOINTS_DIR
    last = root / LAST_FILE
    if not last.is_file():
        return None
    name = last.read_text(encoding="utf-8").strip()
    path = root / name
    if not name or "/" in name or not (path / _RUN_CONFIG).is_file():
        raise FormatError(f"{last}: names checkpoint {name!r}, which is missing or incomplete")
    return path


def _resolve_checkpoint(path: Path) -> Path:
    path = Path(path)
    if (path / _RUN_CONFIG).is_file() and (path / _FILES["model"]).is_file():
        return path
    if path.is_dir():
        found = latest_checkpoint(path)
        if found is not None:
            return found
    raise UsageError(f"{path}: neither a training checkpoint folder nor a run directory with checkpoints")


def _read_run_info(ckpt: Path) -> dict[str, Any]:
    path = ckpt / _RUN_CONFIG
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise FormatError(f"{path}: not readable JSON: {err}") from None
    if not isinstance(doc, dict) or doc.get("format") != RUN_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise FormatError(f"{path}: not a training checkpoint (format {got!r}, expected {RUN_FORMAT!r})")
    version = doc.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= RUN_FORMAT_VERSION:
        raise FormatError(f"{path}: checkpoint format_version {version!r} is not supported "
                          f"(this choreocam reads 1..{RUN_FORMAT_VERSION})")
    for key, kind in (("model", dict), ("files", dict), ("train_config", dict), ("metadata", dict), ("step", int)):
        if not isinstance(doc.get(key), kind):
            raise FormatError(f"{path}: field {key!r} is missing or not a JSON {kind.__name__}")
    if not isinstance(doc["model"].get("kind"), str) or not isinstance(doc["model"].get("config"), dict):
        raise FormatError(f"{path}: field 'model' needs a string 'kind' and an object 'config'")
    return doc


def read_checkpoint(path: Path) -> RunCheckpoint:
    """Read a checkpoint folder, or the newest checkpoint of a run directory: the configs, both weight sets
    (checksums verified) and the normalisers. Nothing is unpickled.

    Build the model with the config of its kind, e.g.
    ``CameraDenoiser(CameraDenoiserConfig.from_dict(ck.model_config)).load_state_dict(ck.ema_weights)``.

    Raises:
        UsageError: ``path`` is neither a checkpoint folder nor a run directory with checkpoints.
        FormatError: a file is missing, damaged or of another format.
    """
    from choreocam.data.normalize import load_normalizers

    ckpt = _resolve_checkpoint(path)
    doc = _read_run_info(ckpt)
    files = doc["files"]

    def entry(name: str) -> dict[str, Any] | None:
        e = files.get(name)
        if e is None:
            return None
        if not isinstance(e, dict) or not isinstance(e.get("file"), str) or "/" in e["file"]:
            raise FormatError(f"{ckpt / _RUN_CONFIG}: files.{name} must be an object with a plain file name")
        return e

    weights_e, ema_e = entry("model"), entry("ema")
    if weights_e is None or ema_e is None:
        raise FormatError(f"{ckpt / _RUN_CONFIG}: files must list 'model' and 'ema'")
    weights = _load_safetensors(ckpt / weights_e["file"], weights_e.get("sha256"))
    ema_weights = _load_safetensors(ckpt / ema_e["file"], ema_e.get("sha256"))
    if set(weights) != set(ema_weights):
        raise FormatError(f"{ckpt}: the raw and EMA weights hold different tensors")
    norm_e = entry("normalizers")
    normalizers: dict[str, Any] = {}
    if norm_e is not None:
        npath = ckpt / norm_e["file"]
        if npath.is_file() and norm_e.get("sha256") and _sha256(npath) != norm_e["sha256"]:
            raise FormatError(f"{npath}: checksum does not match {_RUN_CONFIG}")
        normalizers = load_normalizers(npath)
    if doc.get("choreocam_version") != __version__:
        logger.info("%s: written by choreocam %s, read by %s", ckpt, doc.get("choreocam_version"), __version__)
    return RunCheckpoint(
        path=ckpt, step=int(doc["step"]), kind=doc["model"]["kind"], model_config=doc["model"]["config"],
        metadata=doc["metadata"], train_config=TrainConfig.from_dict(doc["train_config"], source=str(ckpt)),
        weights=weights, ema_weights=ema_weights, normalizers=normalizers, info=doc,
    )


def load_training_state(path: Path) -> dict[str, Any]:
    """The resumable training state of a checkpoint folder (or of a run directory's newest checkpoint), read
    with ``torch.load(weights_only=True)`` onto the CPU: tensors and plain containers only.

    Raises:
        UsageError: not a checkpoint folder or run directory.
        FormatError: the file is missing, damaged, holds objects other than tensors and containers, or is of
            another format.
    """
    ckpt = _resolve_checkpoint(path)
    doc = _read_run_info(ckpt)
    e = doc["files"].get("training_state")
    if not isinstance(e, dict) or not isinstance(e.get("file"), str):
        raise FormatError(f"{ckpt / _RUN_CONFIG}: this checkpoint has no training state (weights only)")
    p = ckpt / e["file"]
    if not p.is_file():
        raise FormatError(f"{p}: training state file is missing")
    if e.get("sha256") and _sha256(p) != e["sha256"]:
        raise FormatError(f"{p}: checksum does not match {_RUN_CONFIG}; the file is damaged or replaced")
    try:
        state = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - the unpickler raises many types for foreign content
        raise FormatError(f"{p}: not a plain-tensor training state ({type(err).__name__}: {err})") from None
    if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
        raise FormatError(f"{p}: not a choreocam training state")
    if not isinstance(state.get("version"), int) or not 1 <= state["version"] <= STATE_FORMAT_VERSION:
        raise FormatError(f"{p}: training state version {state.get('version')!r} is not supported")
    return state


def _run_versions() -> dict[str, str]:
    import lightning

    out = {"choreocam": __version__, "torch": torch.__version__, "lightning": lightning.__version__}
    with contextlib.suppress(Exception):
        import importlib.metadata as md

        out["pytorch_optimizer"] = md.version("pytorch_optimizer")
    return out


def _params_hash(model: nn.Module) -> str:
    h = hashlib.sha256()
    for name, p in model.named_parameters():
        h.update(name.encode())
        h.update(p.detach().to("cpu").contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


# -- the Lightning shell ---------------------------------------------------------------------------
def _build_optimizer(params: Sequence[nn.Parameter], config: TrainConfig) -> torch.optim.Optimizer:
    betas = config.resolved_betas
    if config.optimizer == "adamw":
        return torch.optim.AdamW(params, lr=config.lr, betas=betas, eps=config.eps, weight_decay=config.weight_decay)
    try:
        from pytorch_optimizer import Adan
    except ImportError as err:
        from choreocam.core.errors import MissingDependencyError

        raise MissingDependencyError(
            "the Adan optimizer needs the 'pytorch-optimizer' package (pip install pytorch-optimizer), "
            "or use optimizer='adamw'"
        ) from err
    # weight_decouple=False: θ ← (θ − lr·update) / (1 + lr·wd), the reference's (lucidrains') form.
    return Adan(params, lr=config.lr, betas=betas, eps=config.eps, weight_decay=config.weight_decay,
                weight_decouple=False)


class _LitRun(pl.LightningModule):
    """Lightning shell of :func:`fit`: data order, seeding, optimizer, EMA, logging, validation, checkpoints."""

    def __init__(self, task: nn.Module, *, config: TrainConfig, run_dir: Path, spec: CheckpointSpec,
                 train_data: Any, val_data: Any, start_step: int, n_steps: int, resume_state: Path | None,
                 callbacks: Sequence[TrainCallback]) -> None:
        super().__init__()
        self.task = task
        self.cfg, self.run_dir, self.spec = config, run_dir, spec
        self.train_data, self.val_data = train_data, val_data
        self.start_step, self.n_steps, self.resume_state = start_step, n_steps, resume_state
        self.user_callbacks = list(callbacks)
        self.ema: ParameterEMA | None = None
        self._sums: dict[str, Tensor] = {}
        self._count = 0
        self._samples = 0
        self._t_log = 0.0
        self._last_ckpt = -1
        self._last_val = -1
        self._last_log = -1
        self._last_preview = -1
        self._last_metrics: dict[str, float] = {}
        self._steps_per_epoch = 1

    # -- helpers ---------------------------------------------------------------------------------
    @property
    def step(self) -> int:
        """Optimizer steps completed in the whole run."""
        return self.start_step + int(self.trainer.global_step)

    def _world(self) -> tuple[int, int]:
        return int(self.trainer.global_rank), int(self.trainer.world_size)

    def _reduce_mean(self, values: dict[str, Tensor], weight: float) -> dict[str, float]:
        """Weighted mean over ranks of per-rank sums: ``values`` are sums, ``weight`` their count here."""
        names = sorted(values)
        if not names:
            return {}
        vec = torch.stack([values[k].detach().float().reshape(()) for k in names]
                          + [torch.tensor(float(weight), device=self.device)])
        vec = self.trainer.strategy.reduce(vec.to(self.device), reduce_op="sum")
        total = float(vec[-1])
        return {k: float(vec[i]) / max(total, 1e-12) for i, k in enumerate(names)}

    def _log(self, metrics: dict[str, float]) -> None:
        if not self.trainer.is_global_zero:
            return
        step = self.step
        record = {"step": step, **{k: float(v) for k, v in metrics.items()}}
        for lg in self.trainer.loggers:
            lg.log_metrics(metrics, step=step)
            lg.save()
        with (self.run_dir / HISTORY_FILE).open("a", encoding="utf-8") as fh:
            fh.write(json.dumps(record, allow_nan=True) + "\n")
        self._last_metrics.update(metrics)
        for cb in self.user_callbacks:
            cb.on_log(step, dict(metrics))

    # -- Lightning hooks -------------------------------------------------------------------------
    def train_dataloader(self) -> DataLoader:
        rank, world = self._world()
        batches = _StepBatches(self.train_data, batch_size=self.cfg.batch_size, world=world, rank=rank,
                               seed=self.cfg.seed, first_step=self.start_step, n_steps=self.n_steps)
        if batches.steps_per_epoch < 1:
            raise ConfigError(f"fit: the training set has {batches.n} windows, fewer than one step's "
                              f"{batches.global_batch} ({world} device(s) × batch {self.cfg.batch_size})")
        self._steps_per_epoch = batches.steps_per_epoch
        return DataLoader(batches, batch_size=None, shuffle=False, num_workers=self.cfg.num_workers,
                          persistent_workers=self.cfg.num_workers > 0)

    def configure_optimizers(self) -> torch.optim.Optimizer:
        opt = _build_optimizer([p for p in self.task.parameters() if p.requires_grad], self.cfg)
        if self.resume_state is not None:
            state = load_training_state(self.resume_state)
            try:
                opt.load_state_dict(state["optimizer"])
            except (ValueError, KeyError, RuntimeError) as err:
                raise FormatError(f"{self.resume_state}: the optimizer state does not fit this model and "
                                  f"optimizer ({self.cfg.optimizer}): {err}") from None
        return opt

    def on_fit_start(self) -> None:
        model = _task_model(self.task)
        self.ema = ParameterEMA(model, decay=self.cfg.ema_decay, warmup=self.cfg.ema_warmup)
        if self.resume_state is not None:
            state = load_training_state(self.resume_state)
            ck = read_checkpoint(self.resume_state)
            shadow = {k: ck.ema_weights[k] for k in self.ema.shadow}
            self.ema.load_state_dict({**state["ema"], "shadow": shadow})
            self.ema.decay, self.ema.warmup = self.cfg.ema_decay, self.cfg.ema_warmup
            prec = state.get("precision") or {}
            if prec:
                self.trainer.precision_plugin.load_state_dict(prec)
        self._t_log = time.perf_counter()
        if self.trainer.is_global_zero:
            flat = {k: (json.dumps(v) if isinstance(v, list | dict) else v) for k, v in self.cfg.to_dict().items()}
            for lg in self.trainer.loggers:
                lg.log_hyperparams(flat)

    def on_train_batch_start(self, batch: Any, batch_idx: int) -> None:
        rank, _ = self._world()
        torch.manual_seed(_derive_seed(self.cfg.seed, _STEP_STREAM, rank, self.step))

    def training_step(self, batch: Any, batch_idx: int) -> Tensor:
        out = self.task(batch)
        if not isinstance(out, LossOutput):
            raise ConfigError(f"fit: {type(self.task).__name__}(batch) must return a LossOutput, "
                              f"got {type(out).__name__}")
        n = _batch_size_of(batch)
        with torch.no_grad():
            vals = {"loss": out.total.detach(), **{k: v.detach() for k, v in out.terms.items()},
                    **{k: v.detach() for k, v in out.metrics.items()}}
            for k, v in vals.items():
                v = v.float().reshape(())
                self._sums[k] = self._sums[k] + v if k in self._sums else v.clone()
        self._count += 1
        self._samples += n
        return out.total

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        assert self.ema is not None
        self.ema.update(_task_model(self.task))
        step = self.step
        if step % self.cfg.log_every == 0:
            self._log_train()
        if self.cfg.val_every is not None and step % self.cfg.val_every == 0:
            self._validate()
        if step % self.cfg.checkpoint_every == 0:
            self._checkpoint()
        if self.cfg.preview_every is not None and step % self.cfg.preview_every == 0:
            self._preview()

    def on_train_end(self) -> None:
        step = self.step
        if self._count and self._last_log != step:
            self._log_train()
        if self.cfg.val_every is not None and self._last_val != step:
            self._validate()
        if self._last_ckpt != step:
            self._checkpoint()
        if self.cfg.preview_every is not None and self._last_preview != step:
            self._preview()

    # -- the periodic work -----------------------------------------------------------------------
    def _log_train(self) -> None:
        step = self.step
        means = self._reduce_mean({k: v for k, v in self._sums.items()}, float(self._count))
        now = time.perf_counter()
        samples = self._reduce_mean({"n": torch.tensor(float(self._samples), device=self.device)}, 1.0)["n"]
        metrics = {f"train/{k}": v for k, v in means.items()}
        metrics["train/samples_per_s"] = samples * self._world()[1] / max(now - self._t_log, 1e-9)
        metrics["train/epoch"] = step / self._steps_per_epoch
        metrics["lr"] = float(self.trainer.optimizers[0].param_groups[0]["lr"])
        if torch.cuda.is_available() and self.device.type == "cuda":
            metrics["memory/max_allocated_gib"] = torch.cuda.max_memory_allocated(self.device) / 2**30
        self._sums, self._count, self._samples, self._t_log = {}, 0, 0, now
        self._last_log = step
        self._log(metrics)
        if self.trainer.is_global_zero:
            logger.info("step %d: loss %.5g (%.1f samples/s)", step, metrics.get("train/loss", math.nan),
                        metrics["train/samples_per_s"])

    def _val_pass(self) -> dict[str, float]:
        rank, world = self._world()
        bs = self.cfg.val_batch_size or self.cfg.batch_size
        sums: dict[str, Tensor] = {}
        n = 0
        for b, batch in enumerate(_val_batches(self.val_data, batch_size=bs, rank=rank, world=world,
                                               max_batches=self.cfg.val_max_batches)):
            torch.manual_seed(_derive_seed(self.cfg.seed, _VAL_STREAM, rank, b))
            batch = self.trainer.strategy.batch_to_device(batch)
            m = _batch_size_of(batch)
            with self.trainer.precision_plugin.val_step_context():
                out = self.task(batch)
            vals = {"loss": out.total, **out.terms, **out.metrics}
            for k, v in vals.items():
                v = v.detach().float().reshape(()) * m
                sums[k] = sums[k] + v if k in sums else v
            n += m
        if n == 0:  # fewer validation windows than ranks: take part in the reduction with weight 0
            batch = self.trainer.strategy.batch_to_device(_fetch(self.val_data, np.zeros(1, np.int64)))
            with self.trainer.precision_plugin.val_step_context():
                out = self.task(batch)
            sums = {k: v.detach().float().reshape(()) * 0.0
                    for k, v in {"loss": out.total, **out.terms, **out.metrics}.items()}
        return self._reduce_mean(sums, float(n))

    def _validate(self) -> None:
        self._last_val = self.step
        if self.val_data is None or len(self.val_data) == 0:
            return
        rng = torch.get_rng_state()
        cuda_rng = torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None
        was_training = self.task.training
        self.task.eval()
        try:
            with torch.no_grad():
                metrics = {f"val/{k}": v for k, v in self._val_pass().items()}
                if self.cfg.validate_ema and self.ema is not None:
                    with self.ema.swapped(_task_model(self.task)):
                        metrics.update({f"val_ema/{k}": v for k, v in self._val_pass().items()})
        finally:
            self.task.train(was_training)
            torch.set_rng_state(rng)
            if cuda_rng is not None:
                torch.cuda.set_rng_state_all(cuda_rng)
        self._log(metrics)
        if self.trainer.is_global_zero:
            logger.info("step %d: validation loss %.5g%s", self.step, metrics.get("val/loss", math.nan),
                        f", EMA {metrics['val_ema/loss']:.5g}" if "val_ema/loss" in metrics else "")

    def _checkpoint(self) -> None:
        step = self.step
        self._last_ckpt = step
        model = _task_model(self.task)
        # every rank: a fingerprint of its replica, gathered on rank 0 (DDP must keep them identical)
        digest = bytes.fromhex(_params_hash(model))
        mine = torch.frombuffer(bytearray(digest), dtype=torch.int64).to(self.device)
        gathered = self.trainer.strategy.all_gather(mine)
        rows = gathered.reshape(-1, 4).cpu()
        hashes = [b"".join(int(x).to_bytes(8, "little", signed=True) for x in row).hex() for row in rows]
        if not self.trainer.is_global_zero:
            return
        if len(set(hashes)) > 1:
            logger.error("step %d: the DDP replicas hold different weights: %s", step, hashes)
        assert self.ema is not None
        opt = self.trainer.optimizers[0]
        task_extra = {k: v for k, v in self.task.state_dict().items() if not k.startswith("model.")}
        state = {
            "format": STATE_FORMAT, "version": STATE_FORMAT_VERSION, "step": step,
            "optimizer": opt.state_dict(),
            "ema": {"decay": self.ema.decay, "warmup": self.ema.warmup, "num_updates": self.ema.num_updates},
            "precision": self.trainer.precision_plugin.state_dict(),
            "task_extra": _cpu_state(task_extra),
            "rng": {"scheme": "per-step seeds from (seed, rank, step)", "seed": self.cfg.seed,
                    "torch_cpu": torch.get_rng_state(),
                    "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else []},
            "world_size": self._world()[1], "global_batch_size": self.cfg.batch_size * self._world()[1],
        }
        path = _write_checkpoint(
            self.run_dir, step, model_state=model.state_dict(), ema_state=self.ema.model_state_dict(model),
            training_state=state, spec=self.spec, config=self.cfg, world_size=self._world()[1],
            replica_hashes=hashes, metrics=self._last_metrics,
        )
        logger.info("step %d: checkpoint %s", step, path)
        for cb in self.user_callbacks:
            cb.on_checkpoint(step, path)
        if self.cfg.preview_every is None:
            self._preview(force=True)

    def _preview(self, *, force: bool = False) -> None:
        step = self.step
        self._last_preview = step
        if not self.trainer.is_global_zero or self.ema is None:
            return
        wanted = [cb for cb in self.user_callbacks if type(cb).on_preview is not TrainCallback.on_preview]
        if not wanted:
            return
        model = copy.deepcopy(_task_model(self.task))
        self.ema.copy_to(model)
        model.eval()
        out_dir = self.run_dir / "previews" / f"step-{step:08d}"
        out_dir.mkdir(parents=True, exist_ok=True)
        rng = torch.get_rng_state()
        try:
            for cb in wanted:
                cb.on_preview(step, model, out_dir)
        finally:
            torch.set_rng_state(rng)


def _write_checkpoint(run_dir: Path, step: int, *, model_state: Mapping[str, Tensor],
                      ema_state: Mapping[str, Tensor], training_state: dict[str, Any], spec: CheckpointSpec,
                      config: TrainConfig, world_size: int, replica_hashes: list[str],
                      metrics: Mapping[str, float]) -> Path:
    """Write one checkpoint folder under a temporary name, rename it into place, then point ``last`` at it."""
    from choreocam.data.normalize import save_normalizers

    root = run_dir / CHECKPOINTS_DIR
    root.mkdir(parents=True, exist_ok=True)
    name = f"step-{step:08d}"
    tmp = root / f".{name}.{uuid.uuid4().hex[:8]}.tmp"
    tmp.mkdir()
    try:
        _save_safetensors(model_state, tmp / _FILES["model"], "model")
        _save_safetensors(ema_state, tmp / _FILES["ema"], "ema")
        files = {k: {"file": _FILES[k]} for k in ("model", "ema")}
        if spec.normalizers:
            save_normalizers(dict(spec.normalizers), tmp / _FILES["normalizers"])
            files["normalizers"] = {"file": _FILES["normalizers"]}
        torch.save(training_state, tmp / _FILES["training_state"])
        files["training_state"] = {"file": _FILES["training_state"]}
        for e in files.values():
            e["sha256"] = _sha256(tmp / e["file"])
        doc = {
            "format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "step": step,
            "choreocam_version": __version__, "versions": _run_versions(),
            "model": {"kind": spec.kind, "config": _json_roundtrip(dict(spec.config)),
                      "parameters": int(sum(v.numel() for v in model_state.values()))},
            "metadata": _json_roundtrip(dict(spec.metadata)),
            "train_config": config.to_dict(), "world_size": world_size,
            "global_batch_size": config.batch_size * world_size, "replica_hashes": replica_hashes,
            "metrics": {k: (float(v) if math.isfinite(float(v)) else None) for k, v in metrics.items()},
            "files": files,
        }
        (tmp / _RUN_CONFIG).write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        final = root / name
        if final.exists():  # left by a killed session beyond its last pointer: that timeline is gone
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    atomic_write_text(root / LAST_FILE, name + "\n")
    keep = config.keep_checkpoints
    if keep is not None:
        done = sorted(p for p in root.iterdir() if p.is_dir() and p.name.startswith("step-"))
        for old in done[:-keep]:
            if old.name != name:
                shutil.rmtree(old, ignore_errors=True)
    return final


def _read_history(run_dir: Path) -> list[dict[str, float]]:
    path = run_dir / HISTORY_FILE
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def _truncate_history(run_dir: Path, step: int) -> None:
    """Drop the records a killed session wrote after its last checkpoint (they are repeated on resume)."""
    path = run_dir / HISTORY_FILE
    if path.is_file():
        kept = [json.dumps(r) for r in _read_history(run_dir) if r.get("step", 0) <= step]
        atomic_write_text(path, "".join(line + "\n" for line in kept))


def _make_loggers(config: TrainConfig, run_dir: Path) -> list[Any]:
    from lightning.pytorch.loggers import CSVLogger, TensorBoardLogger

    out: list[Any] = []
    if "csv" in config.loggers:
        out.append(CSVLogger(save_dir=str(run_dir), name="logs/csv"))
    if "tensorboard" in config.loggers:
        try:
            out.append(TensorBoardLogger(save_dir=str(run_dir), name="tensorboard", version="",
                                         default_hp_metric=False))
        except (ImportError, ModuleNotFoundError) as err:
            logger.warning("TensorBoard logging skipped: %s (pip install tensorboard); CSV logs only", err)
    return out


def _strategy(config: TrainConfig) -> Any:
    from lightning.pytorch.strategies import DDPStrategy

    if config.strategy == "auto":
        if config.devices == 1:
            return "auto"
        start = "popen"
    else:
        start = {"ddp": "popen", "ddp_spawn": "spawn", "ddp_fork": "fork"}[config.strategy]
    return DDPStrategy(start_method=start, find_unused_parameters=config.find_unused_parameters)


def _is_launcher_process() -> bool:
    """False in the processes that Lightning's "ddp" strategy re-launches for ranks > 0."""
    return os.environ.get("LOCAL_RANK", "0") == "0" and os.environ.get("NODE_RANK", "0") == "0"


def fit(
    task: nn.Module,
    train_data: Any,
    val_data: Any,
    config: TrainConfig,
    run_dir: Path,
    *,
    resume: bool = False,
    callbacks: Sequence[Any] = (),
) -> TrainResult:
    """Train ``task`` on ``train_data`` until ``config.max_steps`` / ``config.max_minutes`` (module docstring).

    Every step: this rank's batch (a ``get_batch(indices)`` of the dataset when it has one, else the default
    collate of its items), ``task(batch) → LossOutput``, backward of ``total`` (DDP averages the gradients
    over the devices), one optimizer step, one EMA update. Every ``log_every`` steps the running means of
    ``total`` (``train/loss``), the terms and metrics are written (averaged over ranks); every ``val_every``
    steps and at the end the validation loss of the raw and EMA weights; every ``checkpoint_every`` steps and
    at the end a checkpoint. All writing happens on rank zero.

    Args:
        task: an ``nn.Module`` with a ``model`` attribute (the network the checkpoints store); may define
            ``checkpoint_spec()`` (:class:`~choreocam.training.config.CheckpointSpec`). It is trained in place.
        train_data: a map-style dataset (``len``, ``[i]``; optionally ``get_batch``) of training windows.
        val_data: the same for validation, or None.
        config: the training settings.
        run_dir: the run directory; must be empty or absent unless ``resume``.
        resume: continue from the newest checkpoint of ``run_dir`` (optimizer, EMA, step, seeds): the same run
            goes on. With no checkpoint there yet, start a fresh run (so a job can always pass it).
        callbacks: :class:`~choreocam.training.config.TrainCallback` objects (rank zero) and/or Lightning
            ``Callback`` objects (every rank; Lightning's hooks).

    Returns:
        A :class:`TrainResult`.

    Raises:
        ConfigError: no step or time limit, a task without ``model``, a training set smaller than one step's
            batch, or a setting Lightning rejects.
        UsageError: ``run_dir`` is a file or not empty (without ``resume``), or the checkpoint to resume holds
            another model.
        FormatError: the checkpoint to resume is damaged.
    """
    if not isinstance(task, nn.Module):
        raise ConfigError(f"fit: task must be an nn.Module, got {type(task).__name__}")
    if not isinstance(config, TrainConfig):
        raise ConfigError(f"fit: config must be a TrainConfig, got {type(config).__name__}")
    if config.max_steps is None and config.max_minutes is None:
        raise ConfigError("fit: set TrainConfig.max_steps or max_minutes (the run would never stop)")
    for name, data in (("train_data", train_data), ("val_data", val_data)):
        if data is not None and not (hasattr(data, "__len__") and hasattr(data, "__getitem__")):
            raise ConfigError(f"fit: {name} must be a map-style dataset (len and indexing), got {type(data).__name__}")
    if train_data is None or len(train_data) == 0:
        raise ConfigError("fit: the training set is empty")
    own = [c for c in callbacks if isinstance(c, TrainCallback)]
    lightning_cbs = [c for c in callbacks if isinstance(c, pl.Callback)]
    bad = [type(c).__name__ for c in callbacks if not isinstance(c, TrainCallback | pl.Callback)]
    if bad:
        raise ConfigError(f"fit: callbacks must be TrainCallback or Lightning Callback objects, got {bad}")
    model = _task_model(task)
    spec = checkpoint_spec_of(task)
    run_dir = Path(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UsageError(f"{run_dir}: run directory exists and is not a folder")

    resume_from = latest_checkpoint(run_dir) if resume and run_dir.is_dir() else None
    if resume_from is None and _is_launcher_process() and run_dir.is_dir() and any(run_dir.iterdir()):
        raise UsageError(f"{run_dir}: run directory is not empty and holds no checkpoint to resume; choose a new "
                         "one (earlier runs are never overwritten)" if resume else
                         f"{run_dir}: run directory is not empty; pass resume=True (--resume) to continue its "
                         "run, or choose a new one")
    start_step = 0
    if resume_from is not None:
        ck = read_checkpoint(resume_from)
        now = _json_roundtrip(dict(spec.config))
        if ck.kind != spec.kind or ck.model_config != now:
            diff = sorted(k for k in set(now) | set(ck.model_config) if now.get(k) != ck.model_config.get(k))
            raise UsageError(f"{resume_from}: the checkpoint holds a {ck.kind} model of another configuration "
                             f"than this task's {spec.kind} (differs in {diff[:5]}); resume with the same model "
                             "settings")
        try:
            model.load_state_dict(ck.weights, strict=True)
        except RuntimeError as err:
            raise FormatError(f"{resume_from}: the weights do not fit the model: {err}") from None
        state = load_training_state(resume_from)
        extra = state.get("task_extra") or {}
        if extra:
            missing, unexpected = task.load_state_dict(extra, strict=False)
            if unexpected:
                raise FormatError(f"{resume_from}: unexpected task state {unexpected[:3]}")
        start_step = ck.step
        old = ck.train_config
        for name in ("batch_size", "devices", "seed", "optimizer"):
            if getattr(old, name) != getattr(config, name):
                logger.warning("resuming %s with %s=%r (the run used %r): the run goes on, but is not the "
                               "uninterrupted one", run_dir, name, getattr(config, name), getattr(old, name))
        if _is_launcher_process():
            _truncate_history(run_dir, start_step)
        logger.info("resuming %s from step %d (%s)", run_dir, start_step, resume_from.name)

    if config.max_steps is not None and start_step >= config.max_steps:
        logger.info("%s: already at step %d of max_steps %d; nothing to train", run_dir, start_step, config.max_steps)
        return TrainResult(run_dir=run_dir, checkpoint=resume_from, step=start_step, start_step=start_step,
                           history=_read_history(run_dir), seconds=0.0, task=task)
    n_steps = config.max_steps - start_step if config.max_steps is not None else _UNBOUNDED_STEPS
    run_dir.mkdir(parents=True, exist_ok=True)
    lit = _LitRun(task, config=config, run_dir=run_dir, spec=spec, train_data=train_data, val_data=val_data,
                  start_step=start_step, n_steps=n_steps, resume_state=resume_from, callbacks=own)
    t0 = time.perf_counter()
    with _quiet_lightning(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*smaller than the logging interval.*")
        warnings.filterwarnings("ignore", message=r".*`training_step` returned.*")
        warnings.filterwarnings("ignore", message=r".*Experiment logs directory.*")
        warnings.filterwarnings("ignore", message=r".*module\(s\) in eval mode.*")  # frozen parts (a VAE) stay eval
        try:
            trainer = pl.Trainer(
                accelerator=config.accelerator, devices=config.devices, strategy=_strategy(config),
                precision=config.precision, max_steps=n_steps if config.max_steps is not None else -1,
                max_epochs=-1 if config.max_steps is not None else None,
                max_time=None if config.max_minutes is None else timedelta(minutes=config.max_minutes),
                logger=_make_loggers(config, run_dir) or False, enable_checkpointing=False,
                enable_progress_bar=config.progress_bar, enable_model_summary=False, num_sanity_val_steps=0,
                limit_val_batches=0, use_distributed_sampler=False, log_every_n_steps=config.log_every,
                gradient_clip_val=config.gradient_clip_norm, callbacks=lightning_cbs, default_root_dir=run_dir,
            )
        except ChoreocamError:
            raise
        except (ValueError, TypeError, RuntimeError) as err:
            raise ConfigError(f"fit: Lightning rejects the settings "
                              f"(accelerator={config.accelerator!r}, devices={config.devices!r}, "
                              f"strategy={config.strategy!r}, precision={config.precision!r}): {err}") from None
        logger.info("training %s for %s steps%s, batch %d × %d device(s), %s lr %g, seed %d",
                    spec.kind, "∞" if config.max_steps is None else config.max_steps,
                    "" if config.max_minutes is None else f" / {config.max_minutes:g} min", config.batch_size,
                    trainer.num_devices, config.optimizer, config.lr, config.seed)
        trainer.fit(lit)
    seconds = time.perf_counter() - t0
    last = latest_checkpoint(run_dir)
    step = start_step
    if last is not None:
        ck = read_checkpoint(last)
        step = ck.step
        model.load_state_dict(ck.weights, strict=True)  # the final raw weights, whatever the strategy
    task.to("cpu")
    return TrainResult(run_dir=run_dir, checkpoint=last, step=step, start_step=start_step,
                       history=_read_history(run_dir), seconds=seconds, task=task)
