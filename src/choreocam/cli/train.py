"""``choreocam train camera``: train DanceCamera3D's camera diffusion model on a DCM release (Lightning).

Plain functions that return the text to print; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

from choreocam.core.errors import UsageError

__all__ = ["CAMERA_PRESETS", "PRECISIONS", "train_camera"]

CAMERA_PRESETS = ("paper", "tiny")
PRECISIONS = {"32": "32", "bf16": "bf16-mixed", "16": "16-mixed"}


def train_camera(data: Path, out: Path, *, preset: str, music_features: str, devices: int, precision: str,
                 max_steps: int | None, max_minutes: float | None, batch_size: int, resume: bool, dry_run: bool,
                 seed: int, camera_format: str = "polar") -> str:
    from choreocam.models.camera_denoiser import camera_denoiser_preset
    from choreocam.training.camera_task import CameraDiffusionTask, CameraTaskConfig, camera_model_report

    if preset not in CAMERA_PRESETS:
        raise UsageError(f"--preset must be one of {', '.join(CAMERA_PRESETS)} (the lstm and fact-ar baselines "
                         f"are not implemented yet), got {preset!r}")
    if precision not in PRECISIONS:
        raise UsageError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    model_cfg = camera_denoiser_preset(preset, music_features=music_features, camera_format=camera_format)
    if dry_run:
        r = camera_model_report(model_cfg)
        return (f"{preset} camera denoiser ({music_features} music, {camera_format} camera): "
                f"{r['parameters']:,} parameters; {r['forward_flops'] / 1e9:.2f} GFLOP per {r['seq_len']}-frame "
                f"window forward ({r['encode_flops'] / 1e9:.2f} condition encoding + {r['denoise_flops'] / 1e9:.2f} "
                f"denoising), ≈ {r['train_flops'] / 1e9:.2f} GFLOP per training window")
    from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
    from choreocam.training.config import TrainConfig
    from choreocam.training.engine import fit

    if max_steps is None and max_minutes is None:
        raise UsageError("give --max-steps or --max-minutes (training has no natural end)")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    train = DcmWindowDataset(data, split="Train", music=music_features)
    normalizers = fit_dcm_normalizers(train)
    train.set_normalizers(normalizers)
    try:
        val = DcmWindowDataset(data, split="Validation", music=music_features, normalizers=normalizers)
    except Exception:  # noqa: BLE001 - a release without a validation split trains without validation
        val = None
    task = CameraDiffusionTask(CameraTaskConfig(model=model_cfg), normalizers)
    cfg = dataclasses.replace(TrainConfig(), devices=devices, precision=PRECISIONS[precision], max_steps=max_steps,
                              max_minutes=max_minutes, batch_size=batch_size, seed=seed)
    result = fit(task, train, val, cfg, out, resume=resume)
    last = next((r for r in reversed(result.history) if "train/loss" in r), {})
    loss = f", last training loss {last['train/loss']:.4f}" if last else ""
    return (f"trained {result.step - result.start_step} steps (now at step {result.step}) in {result.seconds:.0f} s"
            f"{loss}; checkpoint {result.checkpoint}")
