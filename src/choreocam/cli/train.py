"""``choreocam train camera``: train DanceCamera3D's camera diffusion model on a DCM release (Lightning).

Plain functions that return the text to print; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from pathlib import Path
from typing import Any

from choreocam.core.errors import MissingDependencyError, UsageError
from choreocam.training.config import TrainCallback

__all__ = ["CAMERA_PRESETS", "PRECISIONS", "CameraPreview", "train_camera", "train_camera_distill"]

CAMERA_PRESETS = ("paper", "tiny", "lstm", "fact-ar", "lstm-tiny", "fact-ar-tiny")
_SHOWN_PRESETS = "paper, tiny, lstm, fact-ar (lstm-tiny, fact-ar-tiny for tests)"
PRECISIONS = {"32": "32", "bf16": "bf16-mixed", "16": "16-mixed"}


class CameraPreview(TrainCallback):
    """Preview samples during training: at every checkpoint, the EMA model films the first validation piece
    (at most ``seconds`` of it) with ``steps`` DDIM steps; ``camera.vmd`` and ``storyboard.png`` go to
    ``run_dir/previews/step-N/``. Without OpenGL only the VMD is written (one warning)."""

    def __init__(self, piece: Any, normalizers: Any, *, steps: int = 20, seconds: float = 20.0) -> None:
        n = min(piece.gt.n_frames, max(1, int(seconds * 30)))
        self.joints, self.music = piece.joints[:n], piece.music[:n]
        self.name = piece.gt.name
        self.normalizers, self.steps = normalizers, steps
        self.render = True

    def on_preview(self, step: int, model: Any, out_dir: Path) -> None:
        from choreocam.pipelines.camera import CameraGenerationOptions
        from choreocam.pipelines.camera_eval import camera_generator, write_camera_preview

        generate = camera_generator(model.to("cpu"), self.normalizers, postprocess=True,
                                    options=CameraGenerationOptions(steps=self.steps, seed=0))
        camera = generate(self.joints, self.music)
        try:
            write_camera_preview(camera, self.joints, out_dir, title=f"step {step} · {self.name}",
                                 render=self.render)
        except MissingDependencyError as err:
            self.render = False
            warnings.warn(f"training previews without storyboards: {err}", stacklevel=2)


def train_camera(data: Path, out: Path, *, preset: str, music_features: str, devices: int, precision: str,
                 max_steps: int | None, max_minutes: float | None, batch_size: int, resume: bool, dry_run: bool,
                 seed: int, camera_format: str = "polar", preview: bool = True) -> str:
    if preset not in CAMERA_PRESETS:
        raise UsageError(f"--preset must be one of {_SHOWN_PRESETS}, got {preset!r}")
    if precision not in PRECISIONS:
        raise UsageError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    baseline = preset.split("-tiny")[0] if preset.startswith(("lstm", "fact-ar")) else None
    if baseline is not None:
        from choreocam.models.camera_baselines import camera_baseline_preset
        from choreocam.training.camera_baseline_task import (
            CameraBaselineTask,
            CameraBaselineTaskConfig,
            camera_baseline_report,
        )

        base_cfg = camera_baseline_preset(baseline, music_features=music_features, camera_format=camera_format,
                                          size="tiny" if preset.endswith("-tiny") else "paper")
        if dry_run:
            r = camera_baseline_report(base_cfg)
            name = {"lstm": "DanceRevolution-style LSTM", "fact-ar": "FACT-style autoregressive"}[baseline]
            return (f"{preset}: {name} camera baseline ({music_features} music, {camera_format} camera): "
                    f"{r['parameters']:,} parameters; {r['forward_flops'] / 1e9:.2f} GFLOP per {r['seq_len']}-frame "
                    f"window forward ({r['encode_flops'] / 1e9:.2f} condition encoding), ≈ "
                    f"{r['train_flops'] / 1e9:.2f} GFLOP per training window")
    else:
        from choreocam.models.camera_denoiser import camera_denoiser_preset
        from choreocam.training.camera_task import CameraDiffusionTask, CameraTaskConfig, camera_model_report

        model_cfg = camera_denoiser_preset(preset, music_features=music_features, camera_format=camera_format)
        if dry_run:
            r = camera_model_report(model_cfg)
            return (f"{preset} camera denoiser ({music_features} music, {camera_format} camera): "
                    f"{r['parameters']:,} parameters; {r['forward_flops'] / 1e9:.2f} GFLOP per {r['seq_len']}-frame "
                    f"window forward ({r['encode_flops'] / 1e9:.2f} condition encoding + "
                    f"{r['denoise_flops'] / 1e9:.2f} denoising), ≈ {r['train_flops'] / 1e9:.2f} GFLOP per training "
                    "window")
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
    if baseline is not None:
        task = CameraBaselineTask(CameraBaselineTaskConfig(model=base_cfg), normalizers)
    else:
        task = CameraDiffusionTask(CameraTaskConfig(model=model_cfg), normalizers)
    cfg = dataclasses.replace(TrainConfig(), devices=devices, precision=PRECISIONS[precision], max_steps=max_steps,
                              max_minutes=max_minutes, batch_size=batch_size, seed=seed)
    callbacks = []
    if preview and camera_format == "polar":
        from choreocam.pipelines.camera_eval import load_eval_pieces

        split = "Validation" if val is not None else "Train"
        first = load_eval_pieces(data, split=split, music=music_features, limit=1)[0]
        callbacks.append(CameraPreview(first, normalizers))
    result = fit(task, train, val, cfg, out, resume=resume, callbacks=callbacks)
    last = next((r for r in reversed(result.history) if "train/loss" in r), {})
    loss = f", last training loss {last['train/loss']:.4f}" if last else ""
    return (f"trained {result.step - result.start_step} steps (now at step {result.step}) in {result.seconds:.0f} s"
            f"{loss}; checkpoint {result.checkpoint}")


def train_camera_distill(teacher: Path, data: Path, out: Path, *, steps: int, solver_steps: int, devices: int,
                         precision: str, max_steps: int | None, max_minutes: float | None, batch_size: int,
                         resume: bool, seed: int, teacher_weights: str = "ema") -> str:
    from choreocam.training.camera_distill import distill_camera

    if precision not in PRECISIONS:
        raise UsageError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if not 1 <= steps <= solver_steps:
        raise UsageError(f"--steps must be in 1..--solver-steps ({solver_steps}), got {steps}")
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    result = distill_camera(teacher, data, out, solver_steps=solver_steps, sample_steps=steps, devices=devices,
                            precision=PRECISIONS[precision], max_steps=max_steps, max_minutes=max_minutes,
                            batch_size=batch_size, resume=resume, seed=seed, teacher_weights=teacher_weights)
    last = next((r for r in reversed(result.history) if "train/loss" in r), {})
    loss = f", last distillation loss {last['train/loss']:.4f}" if last else ""
    return (f"distilled {result.step - result.start_step} steps (now at step {result.step}) in {result.seconds:.0f} s"
            f"{loss}; student checkpoint {result.checkpoint} (samples in {steps} steps, one forward each: "
            f"camera generate --checkpoint {out})")
