"""Distil a trained camera denoiser into a few-step, one-forward student (``choreocam train camera-distill``).

The student is the teacher's architecture with a guidance embedding (:attr:`CameraDenoiserConfig.guidance_embedding`),
initialised from the teacher's weights (the new embedding starts at zero, so the untrained student is the teacher's
dance + music branch). Per batch of DCM windows (:mod:`choreocam.diffusion.distill` for the maths):

1. t_hi on the solver grid, t_lo one solver step below, x_hi = q(x₀, t_hi), weights w ~ :class:`GuidanceRange`
   (gw2 = 0 for windows of pieces without music, whose music branch the teacher never learnt);
2. the teacher's three branches at x_hi in one batched forward, combined by separated guidance into x̂₀ʷ, and the
   DDIM step x_lo (no gradient);
3. loss = ‖f_θ(x_hi, t_hi, w) − f_θ⁻(x_lo, t_lo, w)‖² (consistency, θ⁻ an EMA of θ with ``target_decay``)
   + ``direct_weight`` · ‖F_θ(x_hi, t_hi, w) − x̂₀ʷ‖² (the guided prediction itself: guidance distillation, which
   makes a short CPU run useful from the first steps).

The teacher and the target network are frozen parts of the task (not in the optimiser, not in the model checkpoint;
their weights travel in the training state, so a resumed run goes on with the same target). Checkpoints are ordinary
``camera_denoiser`` checkpoints whose config has the guidance embedding and whose metadata say what they were distilled
from (``distilled_from``: the teacher's run, step and config hash; ``distillation``: method, solver steps, weight
ranges; ``sampling``: the default step count), so :func:`~choreocam.training.camera_task.load_camera_denoiser` and
every command that takes a camera checkpoint use them as any other.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError
from choreocam.data.dcm import DcmNormalizers
from choreocam.diffusion import NoiseSchedule, separated_guidance
from choreocam.diffusion.distill import GuidanceRange, boundary_scalings, ddim_jump, solver_grid, solver_pairs
from choreocam.models.camera_denoiser import CameraDenoiser
from choreocam.training.camera_task import CAMERA_MODEL_KIND, CameraTaskConfig
from choreocam.training.config import CheckpointSpec
from choreocam.training.ema import ema_update_
from choreocam.training.tasks import LossOutput

__all__ = ["CameraDistillConfig", "CameraDistillTask", "student_of"]

_CAMERA_KEYS = {"polar": "camera_polar", "centric": "camera_centric"}


@dataclass(frozen=True)
class CameraDistillConfig:
    """Settings of the distillation (module docstring)."""

    solver_steps: int = 50
    """N of the teacher's DDIM solver grid (the student samples with any step count up to N)."""
    sample_steps: int = 4
    """The student's default step count (written into its checkpoints)."""
    guidance: GuidanceRange = field(default_factory=GuidanceRange)
    """Weights the student learns; the teacher's release weights (1.75, 1) must be inside."""
    target_decay: float = 0.95
    """EMA decay of the target network θ⁻ (LCM: 0.95)."""
    direct_weight: float = 0.5
    """Weight of the guided-prediction term."""

    def __post_init__(self) -> None:
        if isinstance(self.sample_steps, bool) or not isinstance(self.sample_steps, int) \
                or not 1 <= self.sample_steps <= self.solver_steps:
            raise ConfigError(f"CameraDistillConfig.sample_steps must be in 1..solver_steps ({self.solver_steps}), "
                              f"got {self.sample_steps!r}")
        if not isinstance(self.guidance, GuidanceRange):
            raise ConfigError("CameraDistillConfig.guidance must be a GuidanceRange")
        for name, lo, hi in (("target_decay", 0.0, 1.0), ("direct_weight", 0.0, 100.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"CameraDistillConfig.{name} must be in [{lo}, {hi}], got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return {"solver_steps": self.solver_steps, "sample_steps": self.sample_steps,
                "guidance": {"gw1": list(self.guidance.gw1), "gw2": list(self.guidance.gw2)},
                "target_decay": self.target_decay, "direct_weight": self.direct_weight}


def student_of(teacher: CameraDenoiser) -> CameraDenoiser:
    """A student of ``teacher``: its config with the guidance embedding, its weights (the embedding at zero)."""
    if not isinstance(teacher, CameraDenoiser):
        raise ConfigError(f"student_of needs a CameraDenoiser teacher, got {type(teacher).__name__}")
    if teacher.config.guidance_embedding:
        raise ConfigError("the teacher is already a distilled student (it takes guidance weights); distil from the "
                          "50-step run it came from")
    student = CameraDenoiser(dataclasses.replace(teacher.config, guidance_embedding=True))
    missing, unexpected = student.load_state_dict(teacher.state_dict(), strict=False)
    if unexpected or any(not k.startswith("guidance_mlp.") for k in missing):
        raise ConfigError(f"student_of: the teacher's weights do not fit the student ({missing}, {unexpected})")
    for name in ("null_pose_tokens", "null_music_tokens", "null_pose_hidden", "null_music_hidden"):
        getattr(student, name).requires_grad_(False)  # the student always sees both conditions
    return student


class CameraDistillTask(nn.Module):
    """Guided consistency distillation of a camera denoiser (module docstring).

    Args:
        teacher: the trained denoiser (its EMA weights, eval mode); frozen.
        normalizers: the teacher's DCM normalisers (the data must be normalised with them; checkpoints store them).
        config: distillation settings.
        teacher_info: what the checkpoint metadata say of the teacher (run path, step, task config).

    Attributes:
        model: the student (what checkpoints store).
    """

    def __init__(self, teacher: CameraDenoiser, normalizers: DcmNormalizers, config: CameraDistillConfig = CameraDistillConfig(),  # noqa: B008, E501
                 *, teacher_info: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        if not isinstance(config, CameraDistillConfig):
            raise ConfigError(f"CameraDistillTask needs a CameraDistillConfig, got {type(config).__name__}")
        if not isinstance(normalizers, DcmNormalizers):
            raise ConfigError(f"CameraDistillTask needs DcmNormalizers, got {type(normalizers).__name__}")
        self.config = config
        self.normalizers = normalizers
        self.teacher_info = dict(teacher_info or {})
        self.model = student_of(teacher)
        self.teacher = teacher.eval()
        self.target = copy.deepcopy(self.model).eval()
        for p in (*self.teacher.parameters(), *self.target.parameters()):
            p.requires_grad_(False)
        task = self.teacher_info.get("task")
        steps = CameraTaskConfig.from_dict(task).num_train_timesteps if isinstance(task, Mapping) else 1000
        self.schedule = NoiseSchedule.cosine(steps)
        self.grid = solver_grid(steps, config.solver_steps)
        self.camera_key = _CAMERA_KEYS[teacher.config.camera_format]

    def train(self, mode: bool = True) -> CameraDistillTask:
        super().train(mode)
        self.teacher.eval()  # the teacher and the target never use dropout
        self.target.eval()
        return self

    def _update_target(self) -> None:
        ema_update_(self.target, self.model, self.config.target_decay)

    def _consistency(self, net: CameraDenoiser, x: Tensor, t: Tensor, cache: Any, w: Tensor) -> tuple[Tensor, Tensor]:
        raw = net.denoise(x, t.to(x.device), cache, guidance=w)
        c_skip, c_out = boundary_scalings(t, like=x)
        return c_skip * x + c_out * raw, raw

    def forward(self, batch: Mapping[str, Tensor]) -> LossOutput:
        """The distillation loss of one batch (module docstring)."""
        if not isinstance(batch, Mapping):
            raise ConfigError(f"CameraDistillTask: a batch must be a mapping of tensors, got {type(batch).__name__}")
        missing = [k for k in (self.camera_key, "pose", "music") if k not in batch]
        if missing:
            raise ConfigError(f"CameraDistillTask: the batch lacks {missing} (a DcmWindowDataset with music)")
        x0, pose, music = (batch[k].float() for k in (self.camera_key, "pose", "music"))
        b, dev = x0.shape[0], x0.device
        if self.training:
            self._update_target()
        t_hi, t_lo = solver_pairs(self.grid, b)
        x_hi = self.schedule.add_noise(x0, torch.randn_like(x0), t_hi)
        w = self.config.guidance.sample(b, device=dev)
        available = batch.get("music_available")
        if available is not None:  # no music: the teacher's dance branch (gw2 = 0)
            w = torch.where(torch.as_tensor(available, device=dev).reshape(-1, 1).bool(), w,
                            torch.stack([w[:, 0], torch.zeros_like(w[:, 1])], dim=1))
        with torch.no_grad():
            cache3 = self.teacher.encode_guided(pose, music)
            pred = self.teacher.denoise(x_hi.repeat(3, 1, 1), t_hi.repeat(3).to(dev), cache3)
            u, p, pm = pred.split(b)
            guided = separated_guidance(u, p, pm, gw1=w[:, :1, None], gw2=w[:, 1:, None]).clamp(-1.0, 1.0)
            x_lo = ddim_jump(x_hi, guided, t_hi, t_lo, self.schedule)
            target, _ = self._consistency(self.target, x_lo, t_lo, self.target.encode_conditions(pose, music), w)
        cache = self.model.encode_conditions(pose, music)
        f, raw = self._consistency(self.model, x_hi, t_hi, cache, w)
        consistency = torch.mean((f - target) ** 2)
        direct = torch.mean((raw - guided) ** 2)
        total = consistency + self.config.direct_weight * direct
        return LossOutput(total=total, terms={"consistency": consistency, "guided": direct},
                          metrics={"t_mean": t_hi.float().mean().to(dev) / self.schedule.num_train_timesteps})

    def checkpoint_spec(self) -> CheckpointSpec:
        """A ``camera_denoiser`` checkpoint of the student, saying what it was distilled from."""
        m = self.model.config
        task = self.teacher_info.get("task")
        return CheckpointSpec(
            kind=CAMERA_MODEL_KIND, config=m.to_dict(),
            metadata={"music_features": m.music_features, "camera_format": m.camera_format, "seq_len": m.seq_len,
                      **({"task": task} if isinstance(task, Mapping) else {}),
                      "distilled_from": {k: v for k, v in self.teacher_info.items() if k != "task"},
                      "distillation": {"method": "guided consistency distillation (LCM)", **self.config.to_dict()},
                      "sampling": {"scheduler": "lcm", "steps": self.config.sample_steps,
                                   "solver_steps": self.config.solver_steps}},
            normalizers=self.normalizers.as_dict(),
        )


def teacher_info(path: Path, metadata: Mapping[str, Any]) -> dict[str, Any]:
    """What a student's checkpoint records of its teacher's checkpoint."""
    return {"run": str(path), "step": metadata.get("step"), "task": metadata.get("task")}


def distill_camera(teacher_run: Path, data: Path, out: Path, *, solver_steps: int = 50, sample_steps: int = 4,
                   devices: int = 1, precision: str = "32", max_steps: int | None = None,
                   max_minutes: float | None = None, batch_size: int = 64, resume: bool = False, seed: int = 0,
                   lr: float | None = None, teacher_weights: str = "ema") -> Any:
    """Distil a ``train camera`` run on a DCM release (its Train split, normalised with the teacher's normalisers;
    its Validation split for the validation loss when there is one) with :func:`choreocam.training.engine.fit`.
    ``teacher_weights``: ``"ema"`` (what the teacher samples with) or ``"raw"`` (a short teacher run whose EMA has
    not caught up yet). The student's own EMA uses decay 0.999 with warm-up (a distillation is short).

    Returns:
        The engine's :class:`~choreocam.training.engine.TrainResult`.

    Raises:
        UsageError: no step or time limit; FormatError: not a camera denoiser checkpoint.
        ConfigError: a teacher that is already a student.
    """
    from choreocam.core.errors import UsageError
    from choreocam.data.dcm import DcmWindowDataset
    from choreocam.training.camera_task import load_camera_denoiser
    from choreocam.training.config import TrainConfig
    from choreocam.training.engine import fit

    if max_steps is None and max_minutes is None:
        raise UsageError("give --max-steps or --max-minutes (distillation has no natural end)")
    if teacher_weights not in ("ema", "raw"):
        raise UsageError(f"--teacher-weights must be ema or raw, got {teacher_weights!r}")
    teacher, normalizers, meta = load_camera_denoiser(Path(teacher_run), ema=teacher_weights == "ema")
    music = teacher.config.music_features
    train = DcmWindowDataset(data, split="Train", music=music, normalizers=normalizers)
    try:
        val = DcmWindowDataset(data, split="Validation", music=music, normalizers=normalizers)
    except Exception:  # noqa: BLE001 - a release without a validation split distils without validation
        val = None
    task = CameraDistillTask(teacher, normalizers, CameraDistillConfig(solver_steps=solver_steps,
                                                                       sample_steps=sample_steps),
                             teacher_info={**teacher_info(Path(teacher_run), meta), "weights": teacher_weights})
    base = TrainConfig()
    cfg = dataclasses.replace(base, devices=devices, precision=precision, max_steps=max_steps,
                              max_minutes=max_minutes, batch_size=batch_size, seed=seed, ema_decay=0.999,
                              ema_warmup=True,
                              **({"lr": lr} if lr is not None else {}))
    return fit(task, train, val, cfg, Path(out), resume=resume)
