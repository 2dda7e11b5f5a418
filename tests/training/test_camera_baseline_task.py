"""The camera baseline training task (LSTM, FACT-AR) with the ``tiny`` size: on the in-memory stand-in DCM windows of
the diffusion task's tests (fast) and on a tiny synthetic DCM dataset (slow: generating it takes ~30 s)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.models.camera_baselines import CameraFactAR, CameraLSTM, build_camera_baseline, camera_baseline_preset
from choreocam.training.camera_baseline_task import (
    CameraBaselineTask,
    CameraBaselineTaskConfig,
    camera_baseline_report,
    load_camera_baseline,
)
from choreocam.training.camera_losses import CameraLossConfig
from choreocam.training.engine import fit, read_checkpoint
from tests.training.test_camera_task import StandInWindows, _normalizers, _train_cfg

pytestmark = pytest.mark.usefixtures("one_torch_thread")

KINDS = ["lstm", "fact-ar"]


def _task(kind: str, seed: int = 0, **kw) -> CameraBaselineTask:
    torch.manual_seed(seed)
    return CameraBaselineTask(CameraBaselineTaskConfig(model=camera_baseline_preset(kind, size="tiny"), **kw),
                              _normalizers())


@pytest.mark.parametrize("kind", KINDS)
def test_forward_is_finite_and_uses_every_parameter(kind: str) -> None:
    task = _task(kind)
    out = task(StandInWindows(4).get_batch(np.arange(4)))
    assert torch.isfinite(out.total) and out.total.ndim == 0
    assert {"reconstruction", "velocity", "acceleration", "body_attention"} <= set(out.terms)
    assert 0 <= float(out.metrics["visible_kept"]) <= 1
    out.total.backward()
    assert [k for k, p in task.model.named_parameters() if p.grad is None] == []  # DDP needs every parameter


@pytest.mark.parametrize("kind", KINDS)
def test_loss_is_the_camera_loss_on_the_frames_that_carry_it(kind: str) -> None:
    """Known answer: the LSTM's loss covers all 150 frames, FACT-AR's frames 75 … 149 only (prediction, target,
    dance and mask cut alike), with the diffusion model's weights 2 / 5 / 5 / 0.0015."""
    task = _task(kind).eval()
    batch = StandInWindows(3).get_batch(np.arange(3))
    cam, pose, mask = batch["camera_polar"], batch["pose"], batch["mask"]
    pred = task.model(cam, pose, batch["music"])
    s = 75 if kind == "fact-ar" else 0
    want = task.loss(pred[:, s:], cam[:, s:], pose=pose[:, s:], mask=mask[:, s:])
    got = task(batch)
    torch.testing.assert_close(got.total, want.total)
    cfg = task.config.loss
    assert (cfg.reconstruction_weight, cfg.velocity_weight, cfg.acceleration_weight,
            cfg.body_attention_weight) == (2.0, 5.0, 5.0, 0.0015)
    early = dict(batch)
    early["mask"] = mask.clone()
    early["mask"][:, :75] = 1 - early["mask"][:, :75]  # the mask only enters the loss
    with torch.no_grad():
        changed = float(task(early).total) != float(got.total)
    assert changed == (kind == "lstm")


@pytest.mark.parametrize("kind", KINDS)
def test_a_few_steps_and_the_checkpoint_rebuilds_the_model(kind: str, tmp_path: Path) -> None:
    res = fit(_task(kind), StandInWindows(12), StandInWindows(4, seed=1),
              _train_cfg(optimizer="adamw", max_steps=3), tmp_path / "run")
    assert res.step == 3
    losses = [r["train/loss"] for r in res.history if "train/loss" in r]
    assert len(losses) == 3 and np.isfinite(losses).all()
    assert np.isfinite([r["val/loss"] for r in res.history if "val/loss" in r]).all()
    ck = read_checkpoint(tmp_path / "run")
    assert ck.kind == "camera_baseline" and ck.model_config["kind"] == kind
    raw, norms, meta = load_camera_baseline(tmp_path / "run", ema=False)
    assert isinstance(raw, CameraLSTM if kind == "lstm" else CameraFactAR) and not raw.training
    assert raw.config == camera_baseline_preset(kind, size="tiny") and norms == _normalizers()
    assert meta["baseline"] == kind and meta["music_features"] == "fact35" and meta["camera_format"] == "polar"
    assert meta["seed_frames"] == 75 and meta["step"] == 3
    assert CameraBaselineTaskConfig.from_dict(meta["task"]) == res.task.config
    # checkpoint → load → identical generation
    trained = res.task.model.cpu().eval()
    g = torch.Generator().manual_seed(0)
    pose, music = torch.rand(1, 230, 180, generator=g) * 2 - 1, torch.randn(1, 230, 35, generator=g)
    assert torch.equal(raw.generate(pose, music), trained.generate(pose, music))
    ema, _, _ = load_camera_baseline(tmp_path / "run")
    assert any(not torch.equal(v, raw.state_dict()[k]) for k, v in ema.state_dict().items())
    assert ema.generate(pose, music).shape == (1, 230, 8)


def test_bad_configs_and_loads(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="predicts the polar camera but the loss expects centric"):
        CameraBaselineTaskConfig(loss=CameraLossConfig(camera_format="centric"))
    with pytest.raises(ConfigError, match="model must be a CameraBaselineConfig"):
        CameraBaselineTaskConfig(model={"kind": "lstm"})
    with pytest.raises(FormatError, match=r"unknown CameraBaselineTaskConfig fields \['steps'\]"):
        CameraBaselineTaskConfig.from_dict({"steps": 2})
    with pytest.raises(FormatError, match="must be a JSON object"):
        CameraBaselineTaskConfig.from_dict("lstm")
    with pytest.raises(ConfigError, match=r"the batch lacks \['camera_polar', 'music', 'mask'\]"):
        _task("lstm")({"pose": torch.zeros(1, 150, 180)})
    with pytest.raises(ConfigError, match="needs DcmNormalizers"):
        CameraBaselineTask(CameraBaselineTaskConfig(), {})
    other = build_camera_baseline(camera_baseline_preset("fact-ar", size="tiny"))
    with pytest.raises(ConfigError, match="must be a camera baseline of config.model"):
        CameraBaselineTask(CameraBaselineTaskConfig(model=camera_baseline_preset("lstm", size="tiny")), _normalizers(),
                           model=other)
    with pytest.raises(UsageError):
        load_camera_baseline(tmp_path / "nothing")
    for kind in KINDS:
        cfg = CameraBaselineTaskConfig(model=camera_baseline_preset(kind, size="tiny", camera_format="centric"),
                                       loss=CameraLossConfig(camera_format="centric"))
        assert CameraBaselineTaskConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_centric_task_reads_the_centric_camera() -> None:
    torch.manual_seed(0)
    cfg = CameraBaselineTaskConfig(model=camera_baseline_preset("fact-ar", size="tiny", camera_format="centric"),
                                   loss=CameraLossConfig(camera_format="centric"))
    out = CameraBaselineTask(cfg, _normalizers())(StandInWindows(2).get_batch(np.arange(2)))
    assert torch.isfinite(out.total)


def test_dry_run_report() -> None:
    cfg = camera_baseline_preset("lstm", size="tiny")  # both kinds' FLOPs: tests/models/test_camera_baselines.py
    rep = camera_baseline_report(cfg)
    assert rep["kind"] == "lstm" and rep["seq_len"] == 150 and rep["generated_frames"] == 150
    assert rep["parameters"] == rep["trainable_parameters"] == sum(
        p.numel() for p in build_camera_baseline(cfg).parameters())
    assert rep["train_flops"] == 3 * rep["forward_flops"] and rep["generate_flops"] > rep["encode_flops"] > 0
    with pytest.raises(ConfigError, match="needs a CameraBaselineConfig"):
        camera_baseline_report(CameraBaselineTaskConfig())


# -- on a tiny synthetic DCM dataset ---------------------------------------------------------------------
@pytest.mark.slow
def test_tiny_baselines_on_synthetic_dcm(tmp_path: Path) -> None:
    from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
    from choreocam.pipelines.synth_dcm import synth_dcm

    report = synth_dcm(tmp_path / "dcm", preset="tiny", seed=0)
    train = DcmWindowDataset(report.release_dir, split="Train", music="fact35")
    norms = fit_dcm_normalizers(train)
    train.set_normalizers(norms)
    val = DcmWindowDataset(report.release_dir, split="Validation", music="fact35", normalizers=norms)
    for kind in KINDS:
        torch.manual_seed(0)
        task = CameraBaselineTask(CameraBaselineTaskConfig(model=camera_baseline_preset(kind, size="tiny")), norms)
        res = fit(task, train, val, _train_cfg(max_steps=4, val_every=2, checkpoint_every=2), tmp_path / kind)
        losses = [r["train/loss"] for r in res.history if "train/loss" in r]
        assert len(losses) == 4 and np.isfinite(losses).all()
        assert np.isfinite([r["val/loss"] for r in res.history if "val/loss" in r]).all()
        model, loaded, _ = load_camera_baseline(res.run_dir)
        assert loaded == norms and model.config.kind == kind
