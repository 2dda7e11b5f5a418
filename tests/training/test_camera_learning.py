"""Does the camera model learn? The ``tiny`` denoiser trained a few CPU minutes on a synthetic DCM dataset
against the same network untrained, on the held-out pieces (``pytest -m learning``: ~5 minutes on 2 cores;
its small version in CI is tests/training/test_small_learning.py).

The synthetic cameras are the classical director's (cuts on beats, shot sizes, framing the dancer), so a
model that learned something moves and frames like them: FID_k (camera motion) and FID_s (shot
composition) fall well below the untrained network's. The table is printed with the ground-truth row
(``pytest -m learning -s``).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

pytestmark = [pytest.mark.learning, pytest.mark.timeout(1800)]


def test_tiny_denoiser_beats_the_untrained_one_on_held_out_pieces(tmp_path: Path) -> None:
    from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
    from choreocam.evaluation.suite import markdown_table
    from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset
    from choreocam.pipelines.camera import CameraGenerationOptions
    from choreocam.pipelines.camera_eval import camera_generator, evaluate_camera_model, load_eval_pieces
    from choreocam.pipelines.synth_dcm import synth_dcm
    from choreocam.training.camera_task import CameraDiffusionTask, CameraTaskConfig, load_camera_denoiser
    from choreocam.training.config import TrainConfig
    from choreocam.training.engine import fit

    report = synth_dcm(tmp_path / "dcm", minutes=3.0, seed=0)
    rel = report.release_dir
    train = DcmWindowDataset(rel, split="Train", music="fact35")
    norms = fit_dcm_normalizers(train)
    train.set_normalizers(norms)
    held_out = [p for split in ("Validation", "Test") for p in load_eval_pieces(rel, split=split)]
    # attention dropout costs most of a tiny model's CPU step (its Bernoulli masks); it is off for this check
    arch = dataclasses.replace(camera_denoiser_preset("tiny"), dropout=0.0)
    torch.manual_seed(0)
    untrained = CameraDenoiser(arch).eval()
    torch.manual_seed(0)
    task = CameraDiffusionTask(CameraTaskConfig(model=arch), norms)
    cfg = TrainConfig(batch_size=32, max_steps=800, lr=1e-3, accelerator="cpu", devices=1, log_every=100,
                      checkpoint_every=800, val_every=None, seed=0, loggers=("csv",))
    fit(task, train, None, cfg, tmp_path / "run")
    trained, _, _ = load_camera_denoiser(tmp_path / "run")
    opts = CameraGenerationOptions(steps=20, seed=0)
    rows = {}
    for label, model in (("untrained", untrained), ("tiny, 800 steps", trained)):
        rep = evaluate_camera_model(camera_generator(model, norms, options=opts), held_out, label=label)
        print(markdown_table(rep))
        rows["Ground Truth"] = rep.rows["Ground Truth"]
        rows[label] = rep.rows[label]
    before, after = rows["untrained"], rows["tiny, 800 steps"]
    assert after["FID_k"] < 0.6 * before["FID_k"]
    assert after["FID_s"] < before["FID_s"]
    assert after["DMR"] <= before["DMR"]
