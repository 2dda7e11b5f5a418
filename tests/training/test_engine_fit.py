"""The generic training engine: a toy regression task trained on the CPU, DDP over two gloo processes,
kill-and-resume equivalence, self-describing checkpoints, the EMA and the configuration checks."""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import pytest
import torch
from torch import nn

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.data.normalize import ZScoreNormalizer
from choreocam.training.config import CheckpointSpec, TrainCallback, TrainConfig
from choreocam.training.ema import ParameterEMA
from choreocam.training.engine import (
    fit,
    latest_checkpoint,
    load_training_state,
    model_report,
    read_checkpoint,
)
from choreocam.training.tasks import LossOutput


# -- the toy task (module level: DDP spawn workers unpickle it) ---------------------------------------
@dataclass(frozen=True)
class ToyConfig:
    d_in: int = 4
    d_hidden: int = 16
    d_out: int = 2
    dropout: float = 0.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class ToyMLP(nn.Module):
    def __init__(self, config: ToyConfig) -> None:
        super().__init__()
        self.config = config
        self.net = nn.Sequential(nn.Linear(config.d_in, config.d_hidden), nn.Tanh(), nn.Dropout(config.dropout),
                                 nn.Linear(config.d_hidden, config.d_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)


class ToyTask(nn.Module):
    """MSE regression; ``input_noise`` adds N(0, σ²) to the inputs from the global RNG (like diffusion noise)."""

    def __init__(self, config: ToyConfig, *, input_noise: float = 0.0) -> None:
        super().__init__()
        self.model = ToyMLP(config)
        self.input_noise = input_noise

    def forward(self, batch: dict) -> LossOutput:
        x = batch["x"]
        if self.input_noise:
            x = x + self.input_noise * torch.randn_like(x)
        err = self.model(x) - batch["y"]
        mse = err.square().mean()
        return LossOutput(total=mse, terms={"mse": mse}, metrics={"mae": err.abs().mean().detach()})

    def checkpoint_spec(self) -> CheckpointSpec:
        norm = ZScoreNormalizer(np.arange(4, dtype=np.float32), np.full(4, 2.0, np.float32))
        return CheckpointSpec(kind="toy_mlp", config=self.model.config.to_dict(), metadata={"purpose": "test"},
                              normalizers={"x": norm})


class ToyData(torch.utils.data.Dataset):
    """y = tanh(x A) B, fixed by the seed; items are dicts of tensors (default collate)."""

    def __init__(self, n: int, *, seed: int = 0) -> None:
        g = torch.Generator().manual_seed(seed)
        self.x = torch.randn(n, 4, generator=g)
        a, b = torch.randn(4, 8, generator=g), torch.randn(8, 2, generator=g) / 3
        self.y = torch.tanh(self.x @ a) @ b

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, i: int) -> dict:
        return {"x": self.x[i], "y": self.y[i]}


class ToyBatchData(ToyData):
    """The same data with a ``get_batch`` (the engine's fast path)."""

    def get_batch(self, idx: np.ndarray) -> dict:
        i = torch.as_tensor(idx)
        return {"x": self.x[i], "y": self.y[i]}


class HashEachRank(pl.Callback):
    """Every rank writes the SHA-256 of its parameters at the end of training."""

    def __init__(self, out: Path) -> None:
        self.out = out

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        h = hashlib.sha256()
        for p in pl_module.task.model.parameters():
            h.update(p.detach().cpu().numpy().tobytes())
        (self.out / f"hash-rank{trainer.global_rank}.txt").write_text(h.hexdigest())


def _task(seed: int = 0, **kw) -> ToyTask:
    torch.manual_seed(seed)
    return ToyTask(ToyConfig(**{k: v for k, v in kw.items() if k != "input_noise"}),
                   input_noise=kw.get("input_noise", 0.0))


def _cfg(**kw) -> TrainConfig:
    base = dict(optimizer="adamw", lr=1e-2, weight_decay=0.0, batch_size=16, max_steps=20, accelerator="cpu",
                devices=1, log_every=5, checkpoint_every=10, val_every=10, ema_decay=0.9, seed=3)
    base.update(kw)
    return TrainConfig(**base)


def _state(task: ToyTask) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in task.model.state_dict().items()}


# -- training -----------------------------------------------------------------------------------------
def test_toy_loss_falls_and_logs(tmp_path: Path) -> None:
    task = _task()
    res = fit(task, ToyData(256), ToyBatchData(64, seed=1), _cfg(max_steps=150, val_every=50,
                                                                   checkpoint_every=50), tmp_path / "run")
    train = [r for r in res.history if "train/loss" in r]
    assert res.step == 150 and res.start_step == 0
    assert [r["step"] for r in train] == list(range(5, 151, 5))
    assert train[-1]["train/loss"] < 0.3 * train[0]["train/loss"]
    val = [r for r in res.history if "val/loss" in r]
    assert [r["step"] for r in val] == [50, 100, 150]
    assert val[-1]["val/loss"] < val[0]["val/loss"] and "val_ema/loss" in val[-1] and "val/mae" in val[-1]
    assert {"train/mse", "train/mae", "lr", "train/samples_per_s"} <= set(train[-1])
    csv = list((tmp_path / "run" / "logs" / "csv").glob("version_*/metrics.csv"))
    assert len(csv) == 1 and "train/loss" in csv[0].read_text().splitlines()[0]
    events = list((tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*"))  # TensorBoard (tensorboardX)
    assert len(events) == 1 and b"train/loss" in events[0].read_bytes() and b"val_ema/loss" in events[0].read_bytes()
    assert res.checkpoint == latest_checkpoint(tmp_path / "run")
    assert res.checkpoint is not None and res.checkpoint.name == "step-00000150"
    # keep_checkpoints=3 keeps 50, 100, 150
    assert sorted(p.name for p in (tmp_path / "run" / "checkpoints").glob("step-*")) == [
        "step-00000050", "step-00000100", "step-00000150"]
    # the returned task holds the final raw weights
    ck = read_checkpoint(tmp_path / "run")
    for k, v in task.model.state_dict().items():
        assert torch.equal(v, ck.weights[k])


@pytest.mark.parametrize("strategy", [
    "ddp_fork",
    # spawned workers re-import Lightning (~8 s each on 2 cores): same check, ~21 s
    pytest.param("ddp_spawn", marks=pytest.mark.slow),
])
def test_ddp_two_cpu_processes_average_gradients(tmp_path: Path, strategy: str) -> None:
    """Two gloo ranks of batch 8 end with identical replicas equal to one process of batch 16 on the same
    global batches: DDP averaged the gradients."""
    cfg = _cfg(max_steps=6, batch_size=8, checkpoint_every=100, val_every=3, log_every=3)
    run = tmp_path / "ddp"
    run.mkdir()
    ddp = fit(_task(), ToyBatchData(64), ToyBatchData(1), dataclasses.replace(cfg, devices=2, strategy=strategy),
              run, resume=True, callbacks=[HashEachRank(run)])
    hashes = [(run / f"hash-rank{r}.txt").read_text() for r in (0, 1)]
    assert hashes[0] == hashes[1]
    info = json.loads((ddp.checkpoint / "config.json").read_text())
    assert info["world_size"] == 2 and info["global_batch_size"] == 16
    assert len(info["replica_hashes"]) == 2 and len(set(info["replica_hashes"])) == 1
    assert [r["step"] for r in ddp.history if "train/loss" in r] == [3, 6]
    assert [r["step"] for r in ddp.history if "val/loss" in r] == [3, 6]  # 1 window, 2 ranks: no deadlock
    single = fit(_task(), ToyBatchData(64), None, dataclasses.replace(cfg, batch_size=16), tmp_path / "one")
    moved = 0.0
    init = _task().model.state_dict()
    for k, v in single.task.model.state_dict().items():
        torch.testing.assert_close(ddp.task.model.state_dict()[k], v, atol=2e-6, rtol=1e-5)
        moved = max(moved, float((v - init[k]).abs().max()))
    assert moved > 1e-2  # the weights did change


def test_killed_run_resumes_to_the_uninterrupted_weights(tmp_path: Path) -> None:
    """max_steps=k then resume to 2k == 2k steps in one go: Adan state, EMA, data order, noise, dropout."""
    pytest.importorskip("pytorch_optimizer")
    cfg = _cfg(optimizer="adan", lr=3e-3, weight_decay=0.02, max_steps=24, checkpoint_every=8, val_every=8,
               log_every=4)
    data, val = ToyBatchData(80), ToyBatchData(20, seed=5)  # 80 // 16 = 5 steps per epoch: epochs roll over
    whole = fit(_task(dropout=0.2, input_noise=0.1), data, val, cfg, tmp_path / "whole")
    first = fit(_task(dropout=0.2, input_noise=0.1), data, val, dataclasses.replace(cfg, max_steps=12),
                tmp_path / "cut")
    assert first.step == 12
    # a fresh task (other initial weights) resumes: everything comes from the checkpoint
    again = fit(_task(seed=99, dropout=0.2, input_noise=0.1), data, val, cfg, tmp_path / "cut", resume=True)
    assert again.start_step == 12 and again.step == 24
    for k, v in whole.task.model.state_dict().items():
        assert torch.equal(again.task.model.state_dict()[k], v), k
    a, b = read_checkpoint(tmp_path / "whole"), read_checkpoint(tmp_path / "cut")
    for k in a.ema_weights:
        assert torch.equal(a.ema_weights[k], b.ema_weights[k]), k
    sa, sb = load_training_state(a.path), load_training_state(b.path)
    assert sa["ema"]["num_updates"] == sb["ema"]["num_updates"] == 24
    for pa, pb in zip(sa["optimizer"]["state"].values(), sb["optimizer"]["state"].values(), strict=True):
        for name in pa:
            assert torch.equal(torch.as_tensor(pa[name]), torch.as_tensor(pb[name])), name
    # the history of the resumed run is the uninterrupted one's, without duplicates
    steps = [r["step"] for r in again.history if "train/loss" in r]
    assert steps == [r["step"] for r in whole.history if "train/loss" in r] == list(range(4, 25, 4))
    assert [r["train/loss"] for r in again.history if "train/loss" in r] == pytest.approx(
        [r["train/loss"] for r in whole.history if "train/loss" in r], rel=1e-6)
    # resuming a finished run trains nothing
    done = fit(_task(dropout=0.2, input_noise=0.1), data, val, cfg, tmp_path / "cut", resume=True)
    assert done.step == 24 and done.seconds == 0.0


def test_checkpoint_rebuilds_its_model_without_pickle(tmp_path: Path) -> None:
    res = fit(_task(), ToyBatchData(64), None, _cfg(max_steps=10, ema_decay=0.5), tmp_path / "run")
    ckdir = res.checkpoint
    assert ckdir is not None
    assert sorted(p.name for p in ckdir.iterdir()) == [
        "config.json", "ema.safetensors", "model.safetensors", "normalizers.safetensors", "training_state.pt"]
    # the training state is tensors and plain containers: the safe unpickler reads it
    state = torch.load(ckdir / "training_state.pt", weights_only=True)
    assert state["step"] == 10 and state["ema"]["num_updates"] == 10 and "optimizer" in state
    ck = read_checkpoint(tmp_path / "run")  # a run directory resolves to its newest checkpoint
    assert ck.kind == "toy_mlp" and ck.step == 10 and ck.metadata == {"purpose": "test"}
    assert ck.train_config == _cfg(max_steps=10, ema_decay=0.5)
    model = ToyMLP(ToyConfig(**ck.model_config))
    model.load_state_dict(ck.ema_weights)
    x = torch.randn(3, 4)
    assert not torch.equal(model(x), res.task.model(x))  # EMA differs from the raw weights
    model.load_state_dict(ck.weights)
    assert torch.equal(model(x), res.task.model(x))
    norm = ck.normalizers["x"]
    assert np.array_equal(np.asarray(norm.mean), np.arange(4, dtype=np.float32))
    info = json.loads((ckdir / "config.json").read_text())
    assert info["format"] == "choreocam.training_run" and info["versions"]["choreocam"]
    # damage is detected
    blob = bytearray((ckdir / "ema.safetensors").read_bytes())
    blob[-1] ^= 1
    (ckdir / "ema.safetensors").write_bytes(bytes(blob))
    with pytest.raises(FormatError, match="checksum does not match"):
        read_checkpoint(ckdir)
    with pytest.raises(UsageError, match="neither a training checkpoint"):
        read_checkpoint(tmp_path)


def test_max_minutes_stops_and_checkpoints(tmp_path: Path) -> None:
    res = fit(_task(), ToyBatchData(64), None, _cfg(max_steps=None, max_minutes=1e-4, checkpoint_every=10**6),
              tmp_path / "run")
    assert 1 <= res.step < 1000 and res.checkpoint is not None and res.checkpoint.name == f"step-{res.step:08d}"


class Recorder(TrainCallback):
    def __init__(self) -> None:
        self.events: list[tuple[str, int]] = []

    def on_log(self, step: int, metrics) -> None:
        self.events.append(("log", step))

    def on_checkpoint(self, step: int, checkpoint_dir: Path) -> None:
        assert (checkpoint_dir / "config.json").is_file()
        self.events.append(("checkpoint", step))

    def on_preview(self, step: int, model: nn.Module, out_dir: Path) -> None:
        assert not model.training and out_dir.is_dir()
        self.events.append(("preview", step))


def test_callbacks_are_called(tmp_path: Path) -> None:
    rec = Recorder()
    fit(_task(), ToyBatchData(64), None, _cfg(max_steps=10, log_every=5, checkpoint_every=5, val_every=None),
        tmp_path / "run", callbacks=[rec])
    assert rec.events == [("log", 5), ("checkpoint", 5), ("preview", 5), ("log", 10), ("checkpoint", 10),
                          ("preview", 10)]
    assert (tmp_path / "run" / "previews" / "step-00000010").is_dir()


# -- bad input ------------------------------------------------------------------------------------------
def test_fit_rejects_bad_input(tmp_path: Path) -> None:
    data = ToyBatchData(32)
    with pytest.raises(ConfigError, match="max_steps or max_minutes"):
        fit(_task(), data, None, _cfg(max_steps=None), tmp_path / "a")
    with pytest.raises(ConfigError, match="`model` attribute"):
        fit(nn.Linear(2, 2), data, None, _cfg(), tmp_path / "a")
    with pytest.raises(ConfigError, match="fewer than one step's 64"):
        fit(_task(), data, None, _cfg(batch_size=64), tmp_path / "b")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(UsageError, match="not empty"):
        fit(_task(), data, None, _cfg(), tmp_path / "full")
    with pytest.raises(UsageError, match="not empty and holds no checkpoint"):
        fit(_task(), data, None, _cfg(), tmp_path / "full", resume=True)
    fit(_task(), data, None, _cfg(max_steps=2), tmp_path / "c")
    with pytest.raises(UsageError, match="another configuration"):
        fit(_task(d_hidden=8), data, None, _cfg(max_steps=4), tmp_path / "c", resume=True)
    with pytest.raises(ConfigError, match="callbacks must be"):
        fit(_task(), data, None, _cfg(), tmp_path / "d", callbacks=[object()])


@pytest.mark.parametrize(("kw", "message"), [
    ({"optimizer": "sgd"}, "optimizer must be one of adan, adamw"),
    ({"lr": 0.0}, "lr must be a finite number in"),
    ({"betas": (0.9, 0.99)}, "adan needs 3 betas"),
    ({"batch_size": 0}, "batch_size must be an integer >= 1"),
    ({"precision": "bf16"}, "precision must be one of 32, bf16-mixed, 16-mixed"),
    ({"strategy": "fsdp"}, "strategy must be one of"),
    ({"ema_decay": 1.5}, "ema_decay must be a finite number in"),
    ({"loggers": ("wandb",)}, "unknown logger"),
    ({"max_minutes": -1.0}, "max_minutes must be"),
])
def test_train_config_rejects(kw: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        TrainConfig(**kw)


def test_train_config_round_trip() -> None:
    cfg = TrainConfig(optimizer="adamw", betas=(0.9, 0.95), max_steps=10, precision="bf16-mixed", devices=2)
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert TrainConfig().resolved_betas == (0.98, 0.92, 0.99)
    with pytest.raises(FormatError, match="unknown TrainConfig fields"):
        TrainConfig.from_dict({"learning_rate": 1})


# -- EMA ------------------------------------------------------------------------------------------------
def test_ema_known_answer() -> None:
    lin = nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        lin.weight.fill_(0.0)
    ema = ParameterEMA(lin, decay=0.75)
    for value in (4.0, 8.0):
        with torch.no_grad():
            lin.weight.fill_(value)
        ema.update(lin)
    # s1 = 0.75·0 + 0.25·4 = 1; s2 = 0.75·1 + 0.25·8 = 2.75
    assert float(ema.shadow["weight"]) == 2.75 and ema.num_updates == 2
    state = ema.state_dict()
    other = ParameterEMA(lin, decay=0.75)
    other.load_state_dict(state)
    assert float(other.shadow["weight"]) == 2.75 and other.num_updates == 2
    with ema.swapped(lin):
        assert float(lin.weight.detach()) == 2.75
    assert float(lin.weight.detach()) == 8.0
    assert float(ema.model_state_dict(lin)["weight"]) == 2.75
    warm = ParameterEMA(lin, decay=0.9999, warmup=True)
    assert warm.current_decay() == pytest.approx(0.1)  # (1 + 0)/(10 + 0)
    with pytest.raises(ConfigError, match="decay must be a number in"):
        ParameterEMA(lin, decay=2.0)
    with pytest.raises(FormatError, match="parameter names differ"):
        other.load_state_dict({"num_updates": 0, "shadow": {"bias": torch.zeros(1)}})


def test_model_report_counts_parameters_and_flops() -> None:
    model = ToyMLP(ToyConfig())
    rep = model_report(model, example=lambda m: m(torch.zeros(1, 4)))
    assert rep.parameters == (4 * 16 + 16) + (16 * 2 + 2) == rep.trainable_parameters
    assert rep.forward_flops == 2 * (4 * 16 + 16 * 2) and rep.train_flops == 3 * rep.forward_flops
    assert model_report(model).forward_flops is None
    with pytest.raises(ConfigError, match="needs an nn.Module"):
        model_report("model")  # type: ignore[arg-type]
