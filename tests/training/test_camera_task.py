"""The camera diffusion task with the ``tiny`` denoiser: on in-memory stand-in windows (fast, with DDP) and on a
tiny synthetic DCM dataset (slow: generating it takes ~25 s)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.dcm import DcmNormalizers
from choreocam.data.normalize import MinMaxNormalizer
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset
from choreocam.training.camera_losses import CameraLossConfig
from choreocam.training.camera_task import (
    CameraDiffusionTask,
    CameraTaskConfig,
    camera_model_report,
    load_camera_denoiser,
)
from choreocam.training.config import TrainConfig
from choreocam.training.engine import fit, read_checkpoint

N = 150


def _normalizers(seed: int = 0) -> DcmNormalizers:
    """Normalisers of a plausible raw camera/pose range (distance 20–60, fov 20–40°, joints within ±15)."""
    g = np.random.default_rng(seed)
    cam = np.concatenate([g.uniform(-60, -20, (500, 1)), g.uniform(-5, 5, (500, 2)), g.uniform(8, 14, (500, 1)),
                          g.uniform(-0.5, 0.5, (500, 3)), g.uniform(20, 40, (500, 1)), g.uniform(-40, 40, (500, 3))],
                         axis=1)
    pose = g.uniform(-15, 15, (500, 180))
    pose[:, 1::3] += 10.0
    return DcmNormalizers(pose=MinMaxNormalizer.fit(pose), distance=MinMaxNormalizer.fit(cam[:, 0:1]),
                          position=MinMaxNormalizer.fit(cam[:, 1:4]), rotation=MinMaxNormalizer.fit(cam[:, 4:7]),
                          fov=MinMaxNormalizer.fit(cam[:, 7:8]), eye=MinMaxNormalizer.fit(cam[:, 8:11]))


class StandInWindows(torch.utils.data.Dataset):
    """Windows shaped like DcmWindowDataset's (normalised values in [−1, 1], smooth in time)."""

    def __init__(self, n: int, *, seed: int = 0) -> None:
        g = torch.Generator().manual_seed(seed)
        phase = torch.rand(n, 1, 1, generator=g) * 6.28
        tt = torch.linspace(0, 1, N)[None, :, None]
        self.camera = 0.8 * torch.sin(tt * 3 + phase + torch.arange(11)[None, None, :])
        self.pose = 0.5 * torch.cos(tt * 2 + phase + torch.arange(180)[None, None, :] / 7)
        self.music = torch.randn(n, N, 35, generator=g)
        self.mask = (torch.rand(n, N, 60, generator=g) < 0.7).float()

    def __len__(self) -> int:
        return len(self.camera)

    def get_batch(self, idx: np.ndarray) -> dict[str, torch.Tensor]:
        i = torch.as_tensor(idx)
        cam = self.camera[i]
        return {"camera": cam, "camera_polar": cam[..., :8], "camera_centric": cam[..., 4:], "pose": self.pose[i],
                "music": self.music[i], "mask": self.mask[i]}

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        return {k: v[0] for k, v in self.get_batch(np.array([i])).items()}


def _task(seed: int = 0, **kw) -> CameraDiffusionTask:
    torch.manual_seed(seed)
    cfg = CameraTaskConfig(model=camera_denoiser_preset("tiny"), **kw)
    return CameraDiffusionTask(cfg, _normalizers())


def _train_cfg(**kw) -> TrainConfig:
    base = dict(batch_size=4, max_steps=3, accelerator="cpu", devices=1, log_every=1, checkpoint_every=3,
                val_every=3, val_batch_size=4, seed=1, loggers=("csv",))
    base.update(kw)
    return TrainConfig(**base)


def test_forward_is_finite_and_uses_every_parameter() -> None:
    task = _task()
    out = task(StandInWindows(4).get_batch(np.arange(4)))
    assert torch.isfinite(out.total) and out.total.ndim == 0
    assert {"reconstruction", "velocity", "acceleration", "body_attention"} <= set(out.terms)
    assert 0 <= float(out.metrics["t_mean"]) < 1
    out.total.backward()
    unused = [k for k, p in task.model.named_parameters() if p.grad is None]
    assert unused == []  # DDP without find_unused_parameters needs this


def test_a_few_adan_steps_and_the_checkpoint_rebuilds_the_model(tmp_path: Path) -> None:
    pytest.importorskip("pytorch_optimizer")
    res = fit(_task(), StandInWindows(16), StandInWindows(4, seed=1), _train_cfg(), tmp_path / "run")
    assert res.step == 3
    losses = [r["train/loss"] for r in res.history if "train/loss" in r]
    assert len(losses) == 3 and all(np.isfinite(losses))
    assert np.isfinite([r["val/loss"] for r in res.history if "val/loss" in r]).all()
    model, norms, meta = load_camera_denoiser(tmp_path / "run")
    assert isinstance(model, CameraDenoiser) and not model.training
    assert model.config == camera_denoiser_preset("tiny")
    assert meta["music_features"] == "fact35" and meta["camera_format"] == "polar" and meta["step"] == 3
    assert norms == _normalizers()
    raw, _, _ = load_camera_denoiser(tmp_path / "run", ema=False)
    for k, v in res.task.model.state_dict().items():
        assert torch.equal(raw.state_dict()[k], v)
    assert CameraTaskConfig.from_dict(meta["task"]) == res.task.config
    ck = read_checkpoint(tmp_path / "run")
    assert ck.kind == "camera_denoiser"


def test_ddp_two_cpu_processes_tiny_preset(tmp_path: Path) -> None:
    """Issue 9: a few steps of the tiny preset with DDP over two CPU processes leave identical replicas."""
    res = fit(_task(), StandInWindows(16), None,
              _train_cfg(optimizer="adamw", devices=2, strategy="ddp_fork", max_steps=2, val_every=None),
              tmp_path / "ddp")
    info = json.loads((res.checkpoint / "config.json").read_text())
    assert info["world_size"] == 2 and len(set(info["replica_hashes"])) == 1 and len(info["replica_hashes"]) == 2
    init = _task().model.state_dict()
    assert any(not torch.equal(v, init[k]) for k, v in res.task.model.state_dict().items())


def test_bad_configs() -> None:
    with pytest.raises(ConfigError, match="predicts the polar camera but the loss expects centric"):
        CameraTaskConfig(loss=CameraLossConfig(camera_format="centric"))
    with pytest.raises(ConfigError, match="dance_drop must be a probability"):
        CameraTaskConfig(dance_drop=1.5)
    with pytest.raises(FormatError, match="unknown CameraTaskConfig fields"):
        CameraTaskConfig.from_dict({"guidance": 2})
    with pytest.raises(ConfigError, match="lacks"):
        _task()({"pose": torch.zeros(1, N, 180)})
    cfg = CameraTaskConfig(model=camera_denoiser_preset("tiny"))
    assert CameraTaskConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_dry_run_report() -> None:
    rep = camera_model_report(camera_denoiser_preset("tiny"))
    n = sum(p.numel() for p in CameraDenoiser(camera_denoiser_preset("tiny")).parameters())
    assert rep["parameters"] == n and rep["forward_flops"] > 0 and rep["train_flops"] == 3 * rep["forward_flops"]
    paper = camera_model_report(dataclasses.replace(camera_denoiser_preset("paper"), music_features="jukebox"))
    assert paper["parameters"] == 55_269_384


# -- on a tiny synthetic DCM dataset ---------------------------------------------------------------------
@pytest.mark.slow
def test_tiny_preset_on_synthetic_dcm(tmp_path: Path) -> None:
    from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
    from choreocam.pipelines.synth_dcm import synth_dcm

    report = synth_dcm(tmp_path / "dcm", preset="tiny", seed=0)
    train = DcmWindowDataset(report.release_dir, split="Train", music="fact35")
    norms = fit_dcm_normalizers(train)
    train.set_normalizers(norms)
    val = DcmWindowDataset(report.release_dir, split="Validation", music="fact35", normalizers=norms)
    torch.manual_seed(0)
    task = CameraDiffusionTask(CameraTaskConfig(model=camera_denoiser_preset("tiny")), norms)
    res = fit(task, train, val, _train_cfg(max_steps=4, val_every=2, checkpoint_every=2), tmp_path / "run")
    losses = [r["train/loss"] for r in res.history if "train/loss" in r]
    assert len(losses) == 4 and np.isfinite(losses).all()
    assert np.isfinite([r["val/loss"] for r in res.history if "val/loss" in r]).all()
    _, loaded, _ = load_camera_denoiser(res.run_dir)
    assert loaded == norms
