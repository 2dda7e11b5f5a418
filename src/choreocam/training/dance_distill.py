"""Distil a trained dance model — EnchantDance's latent denoiser or the EDGE baseline — into a few-step,
one-forward student (``choreocam train dance-distill``).

The same guided consistency distillation as the camera's (:mod:`choreocam.training.camera_distill`; the maths in
:mod:`choreocam.diffusion.distill`), with the dance models' single classifier-free guidance weight w:

1. the clean sample x₀ of a training window: EDGE's normalised 151-d motion, or the latent model's z₀ (the
   frozen VAE's posterior sample or mean, as its teacher was trained: ``LatentTaskConfig.latent_target``);
2. t_hi on the solver grid, t_lo one solver step below, x_hi = q(x₀, t_hi), w uniform in ``guidance``;
3. the teacher's two branches (unconditional: music and genre dropped; conditional) at x_hi in one batched
   forward, combined as o_u + w·(o_c − o_u) in the teacher's own parameterization (ε, v or x₀), its x̂₀ (clamped
   to ±1 for EDGE, whose sampler clamps) and the DDIM step x_lo (no gradient);
4. loss = ‖f_θ(x_hi, t_hi, w) − f_θ⁻(x_lo, t_lo, w)‖² + ``direct_weight`` · ‖F_θ(x_hi, t_hi, w) − o_guided‖²,
   with f(x, t) = c_skip(t)·x + c_out(t)·x̂₀(F(x, t)) (LCM's boundary condition) and θ⁻ an EMA of θ (the teacher
and θ⁻ are frozen; their weights travel in the training state, so ``--resume`` goes on with the same target).

The student is the teacher's architecture with a guidance embedding (``guidance_embedding=True``, its last layer
at zero: the untrained student is the teacher's conditional branch) and the teacher's parameterization, so
diffusers' ``LCMScheduler`` samples it with that ``prediction_type``. Checkpoints are ordinary ``dance_latent`` /
``dance_edge`` checkpoints (the latent one self-contained with its VAE) that say what they were distilled from
(``distilled_from``), how (``distillation``) and how to sample them (``sampling``: LCM, the default step count,
the solver grid); they are written into ``OUT/diffusion`` or ``OUT/edge`` so that ``dance generate --checkpoint
OUT`` and ``film --dance-model OUT`` use them as any other run.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, UsageError
from choreocam.data.normalize import Normalizer
from choreocam.diffusion import NoiseSchedule
from choreocam.diffusion.distill import boundary_scalings, ddim_jump, solver_grid, solver_pairs
from choreocam.diffusion.parameterization import split_prediction
from choreocam.models.edge_denoiser import EdgeDenoiser
from choreocam.training.config import CheckpointSpec
from choreocam.training.dance_tasks import (
    DANCE_EDGE_KIND,
    DANCE_LATENT_KIND,
    DanceLatentModel,
    EdgeTaskConfig,
    LatentTaskConfig,
    _batch_fields,
    model_genres,
)
from choreocam.training.ema import ema_update_
from choreocam.training.tasks import LossOutput

__all__ = ["DanceDistillConfig", "DanceDistillTask", "distill_dance", "dance_student_of"]

_MOTION = "motion"


@dataclass(frozen=True)
class DanceDistillConfig:
    """Settings of a dance distillation (module docstring)."""

    solver_steps: int = 50
    """N of the teacher's DDIM solver grid (the student samples with any step count up to N)."""
    sample_steps: int = 4
    """The student's default step count (written into its checkpoints)."""
    guidance: tuple[float, float] = (0.0, 4.0)
    """The range of w the student learns, uniform; the teacher's default (2) must be inside."""
    target_decay: float = 0.95
    """EMA decay of the target network θ⁻ (LCM: 0.95)."""
    direct_weight: float = 0.5
    """Weight of the guided-prediction term."""
    velocity_weight: float = 0.0
    """EDGE only: weight of the MSE between the frame differences of the student's x̂₀ and of the teacher's guided
    x̂₀ (the motion channels after the contacts; EDGE's L_vel carried into the distillation: a few-step student's
    errors are jitter that a plain MSE underweights). 0: off."""

    def __post_init__(self) -> None:
        if isinstance(self.solver_steps, bool) or not isinstance(self.solver_steps, int) or self.solver_steps < 2:
            raise ConfigError(f"DanceDistillConfig.solver_steps must be an integer >= 2, got {self.solver_steps!r}")
        if isinstance(self.sample_steps, bool) or not isinstance(self.sample_steps, int) \
                or not 1 <= self.sample_steps <= self.solver_steps:
            raise ConfigError(f"DanceDistillConfig.sample_steps must be in 1..solver_steps ({self.solver_steps}), "
                              f"got {self.sample_steps!r}")
        g = self.guidance
        if not (isinstance(g, tuple) and len(g) == 2 and all(isinstance(v, int | float) and not isinstance(v, bool)
                                                              and math.isfinite(v) for v in g)
                and 0.0 <= g[0] <= g[1] <= 10.0):
            raise ConfigError(f"DanceDistillConfig.guidance must be (lo, hi) with 0 <= lo <= hi <= 10, got {g!r}")
        for name, lo, hi in (("target_decay", 0.0, 1.0), ("direct_weight", 0.0, 100.0),
                             ("velocity_weight", 0.0, 100.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or not lo <= v <= hi:
                raise ConfigError(f"DanceDistillConfig.{name} must be in [{lo}, {hi}], got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        return {"solver_steps": self.solver_steps, "sample_steps": self.sample_steps,
                "guidance": list(self.guidance), "target_decay": self.target_decay,
                "direct_weight": self.direct_weight, "velocity_weight": self.velocity_weight}


def dance_student_of(teacher: DanceLatentModel | EdgeDenoiser) -> DanceLatentModel | EdgeDenoiser:
    """A student of a dance teacher: its config with the guidance embedding, its weights (the embedding at zero);
    a latent student shares the teacher's frozen VAE.

    Raises:
        ConfigError: not a dance model, a teacher that is already a student, or a latent denoiser without null
            embeddings (the release variant has no guidance to distil).
    """
    if isinstance(teacher, EdgeDenoiser):
        cfg: Any = teacher.config
        net: nn.Module = teacher
    elif isinstance(teacher, DanceLatentModel):
        cfg, net = teacher.denoiser.config, teacher.denoiser
        if not cfg.cfg_null:
            raise ConfigError("the teacher's latent denoiser has no null embeddings (release variant): there is no "
                              "guidance to distil")
    else:
        raise ConfigError(f"dance_student_of needs a DanceLatentModel or an EdgeDenoiser, got "
                          f"{type(teacher).__name__}")
    if cfg.guidance_embedding:
        raise ConfigError("the teacher is already a distilled student (it takes a guidance weight); distil from the "
                          "run it came from")
    student_net = type(net)(dataclasses.replace(cfg, guidance_embedding=True))
    missing, unexpected = student_net.load_state_dict(net.state_dict(), strict=False)
    if unexpected or any(not k.startswith("guidance_mlp.") for k in missing):
        raise ConfigError(f"dance_student_of: the teacher's weights do not fit the student ({missing}, {unexpected})")
    if isinstance(teacher, EdgeDenoiser):
        for name in ("null_music_tokens", "null_music_hidden"):
            getattr(student_net, name).requires_grad_(False)  # the student always hears the music
        return student_net
    for p in (student_net.null_music, student_net.null_genre):
        if p is not None:
            p.requires_grad_(False)
    return DanceLatentModel(teacher.vae, student_net)  # type: ignore[arg-type]


class DanceDistillTask(nn.Module):
    """Guided consistency distillation of a dance model (module docstring).

    Args:
        teacher: the trained model (eval mode), frozen here: a :class:`DanceLatentModel` or an
            :class:`EdgeDenoiser`.
        task_config: the teacher's task config (:class:`LatentTaskConfig` / :class:`EdgeTaskConfig`: the schedule,
            the genre map, the latent target).
        normalizer: the motion normaliser of the teacher's checkpoint (applied to the batches' raw motion).
        config: distillation settings.
        teacher_info: what the checkpoint metadata say of the teacher (run path, step).
        run_info: the teacher's ``"generation"`` metadata (fps, window, music features, layout), carried over.

    Attributes:
        model: the student (what checkpoints store).
    """

    def __init__(self, teacher: DanceLatentModel | EdgeDenoiser, task_config: LatentTaskConfig | EdgeTaskConfig,
                 normalizer: Normalizer | None, config: DanceDistillConfig = DanceDistillConfig(),  # noqa: B008
                 *, teacher_info: Mapping[str, Any] | None = None,
                 run_info: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        if not isinstance(config, DanceDistillConfig):
            raise ConfigError(f"DanceDistillTask needs a DanceDistillConfig, got {type(config).__name__}")
        self.edge = isinstance(teacher, EdgeDenoiser)
        want = EdgeTaskConfig if self.edge else LatentTaskConfig
        if not isinstance(task_config, want):
            raise ConfigError(f"DanceDistillTask: the {type(teacher).__name__} teacher needs its {want.__name__}, got "
                              f"{type(task_config).__name__}")
        if normalizer is not None and not isinstance(normalizer, Normalizer):
            raise ConfigError(f"DanceDistillTask: normalizer must be a Normalizer or None, got "
                              f"{type(normalizer).__name__}")
        self.config, self.task_config, self.normalizer = config, task_config, normalizer
        self.teacher_info, self.run_info = dict(teacher_info or {}), dict(run_info or {})
        self.model = dance_student_of(teacher)
        self.teacher = teacher.eval()
        self.target = copy.deepcopy(self._net(self.model)).eval()
        for p in (*self.teacher.parameters(), *self.target.parameters()):
            p.requires_grad_(False)
        if self.edge:
            self.schedule = NoiseSchedule.cosine(task_config.num_train_timesteps)
            self.prediction, self.clip = "x0", 1.0
        else:
            self.schedule = task_config.schedule()  # type: ignore[union-attr]
            self.prediction, self.clip = self._net(self.model).config.prediction, None
        self.grid = solver_grid(self.schedule.num_train_timesteps, config.solver_steps)
        gm = getattr(task_config, "genre_map", None)
        self.register_buffer("_genre_map", torch.tensor(gm if gm is not None else [], dtype=torch.long),
                             persistent=False)

    @staticmethod
    def _net(model: nn.Module) -> nn.Module:
        return model.denoiser if isinstance(model, DanceLatentModel) else model

    def train(self, mode: bool = True) -> DanceDistillTask:
        super().train(mode)
        self.teacher.eval()  # the teacher and the target never use dropout
        self.target.eval()
        return self

    def _update_target(self) -> None:
        ema_update_(self.target, self._net(self.model), self.config.target_decay)

    # -- the two families ------------------------------------------------------------------------------
    def _genres(self, genre: Any, batch: int, device: torch.device) -> Tensor | None:
        if self.edge or not self._net(self.teacher).has_genre:
            return None
        table = self._genre_map if getattr(self.task_config, "genre_map", None) is not None else None
        return model_genres(genre, batch, device, table, where="DanceDistillTask")

    def _clean(self, batch: Any) -> tuple[Tensor, Tensor, Tensor | None]:
        """(x₀, music, genre) of a batch of training windows."""
        raw, music, genre, mask = _batch_fields(batch, "DanceDistillTask", need_music=True)
        assert music is not None  # noqa: S101 - checked by _batch_fields
        x = raw if self.normalizer is None else self.normalizer.transform(raw)
        if self.edge:
            if x.shape[-1] != self.teacher.config.motion_dim:
                raise ConfigError(f"DanceDistillTask: motion has {x.shape[-1]} channels, the EDGE teacher "
                                  f"{self.teacher.config.motion_dim}")
            return x.float(), music.float(), None
        vae = self.teacher.vae
        if x.shape[-1] != vae.config.input_dim:
            raise ConfigError(f"DanceDistillTask: motion has {x.shape[-1]} channels, the VAE {vae.config.input_dim}")
        with torch.no_grad():
            mu, logvar = vae.encode(x.float(), mask=mask)
            z0 = vae.sample(mu, logvar) if self.task_config.latent_target == "sample" else mu
        return z0, music.float(), self._genres(genre, x.shape[0], x.device)

    def _encode(self, net: nn.Module, music: Tensor, genre: Tensor | None, *, branches: bool = False) -> Any:
        b, dev = music.shape[0], music.device
        ones = torch.ones(b, dtype=torch.bool, device=dev)
        if self.edge:
            return net.encode_conditions(music, torch.cat([~ones, ones]) if branches else None)
        keep = torch.cat([~ones, ones]) if branches else ones
        return net.encode_conditions(music, genre, keep, keep if genre is not None else None)

    def _x0(self, out: Tensor, x_t: Tensor, t: Tensor) -> Tensor:
        a = self.schedule.alphas_cumprod[t.cpu()].to(dtype=x_t.dtype, device=x_t.device).reshape(-1, 1, 1)
        x0 = split_prediction(out, x_t, a, prediction=self.prediction)[0]  # type: ignore[arg-type]
        return x0 if self.clip is None else x0.clamp(-self.clip, self.clip)

    def _consistency(self, net: nn.Module, x: Tensor, t: Tensor, cache: Any, w: Tensor) -> tuple[Tensor, Tensor]:
        raw = net.denoise(x, t.to(x.device), cache, guidance=w)
        c_skip, c_out = boundary_scalings(t, like=x)
        return c_skip * x + c_out * self._x0(raw, x, t), raw

    def forward(self, batch: Mapping[str, Tensor]) -> LossOutput:
        """The distillation loss of one batch of training windows (module docstring)."""
        if not isinstance(batch, Mapping):
            raise ConfigError(f"DanceDistillTask: a batch must be a mapping of tensors, got {type(batch).__name__}")
        x0, music, genre = self._clean(batch)
        b, dev = x0.shape[0], x0.device
        if self.training:
            self._update_target()
        t_hi, t_lo = solver_pairs(self.grid, b)
        x_hi = self.schedule.add_noise(x0, torch.randn_like(x0), t_hi)
        lo, hi = self.config.guidance
        w = (lo + torch.rand(b) * (hi - lo)).to(dev)
        teacher = self._net(self.teacher)
        with torch.no_grad():
            cache2 = self._encode(teacher, music, genre, branches=True)
            pred = teacher.denoise(x_hi.repeat(2, 1, 1), t_hi.repeat(2).to(dev), cache2)
            u, c = pred.split(b)
            guided = u + w[:, None, None] * (c - u)
            x_lo = ddim_jump(x_hi, self._x0(guided, x_hi, t_hi), t_hi, t_lo, self.schedule)
            target, _ = self._consistency(self.target, x_lo, t_lo, self._encode(self.target, music, genre), w)
        student = self._net(self.model)
        f, raw = self._consistency(student, x_hi, t_hi, self._encode(student, music, genre), w)
        consistency = F.mse_loss(f, target)
        direct = F.mse_loss(raw, guided)
        total = consistency + self.config.direct_weight * direct
        terms = {"consistency": consistency, "guided": direct}
        if self.edge and self.config.velocity_weight > 0:
            from choreocam.data.representations import EDGE_151

            p = self._x0(raw, x_hi, t_hi)[..., EDGE_151.contacts.stop:]
            q = self._x0(guided, x_hi, t_hi)[..., EDGE_151.contacts.stop:]
            terms["velocity"] = F.mse_loss(p[:, 1:] - p[:, :-1], q[:, 1:] - q[:, :-1])
            total = total + self.config.velocity_weight * terms["velocity"]
        return LossOutput(total=total, terms=terms,
                          metrics={"t_mean": t_hi.float().mean().to(dev) / self.schedule.num_train_timesteps})

    def checkpoint_spec(self) -> CheckpointSpec:
        """A ``dance_edge`` / ``dance_latent`` checkpoint of the student, saying what it was distilled from."""
        from choreocam.training.dance_run import RUN_INFO_KEY

        common = {"task": self.task_config.to_dict(), RUN_INFO_KEY: self.run_info,
                  "distilled_from": dict(self.teacher_info),
                  "distillation": {"method": "guided consistency distillation (LCM)", **self.config.to_dict()},
                  "sampling": {"scheduler": "lcm", "steps": self.config.sample_steps,
                               "solver_steps": self.config.solver_steps}}
        norms = {} if self.normalizer is None else {_MOTION: self.normalizer}
        if self.edge:
            m = self.model.config
            return CheckpointSpec(kind=DANCE_EDGE_KIND, config=m.to_dict(),
                                  metadata={**common, "music_features": m.music_features, "seq_len": m.seq_len},
                                  normalizers=norms)
        d = self.model.denoiser.config
        return CheckpointSpec(kind=DANCE_LATENT_KIND, config=self.model.config,
                              metadata={**common, "music_dim": d.music_dim, "n_genres": d.n_genres,
                                        "latent_shape": list(d.latent_shape),
                                        "input_dim": self.model.vae.config.input_dim},
                              normalizers=norms)


def distill_dance(teacher_run: Path, out: Path, *, data: Path | None = None, solver_steps: int = 50,
                  sample_steps: int = 4, devices: int = 1, precision: str = "32", max_steps: int | None = None,
                  max_minutes: float | None = None, batch_size: int = 64, resume: bool = False, seed: int = 0,
                  lr: float | None = None, teacher_weights: str = "ema", velocity_weight: float | None = None) -> str:
    """``choreocam train dance-distill``: distil a ``train dance`` run (latent model or EDGE) on its own dataset
    (``data``: default the folder it was trained on, from its ``"generation"`` metadata) into ``out/diffusion`` or
    ``out/edge``, with :func:`choreocam.training.engine.fit` (Lightning: resumable, DDP, EMA). ``teacher_weights``:
    ``"ema"`` (what the teacher samples with) or ``"raw"`` (a short teacher run whose EMA lags).
    ``velocity_weight``: :attr:`DanceDistillConfig.velocity_weight` (None: 1 for EDGE, 0 for the latent model).

    Returns:
        The summary line the command prints.

    Raises:
        UsageError: no step or time limit, a bad option, no dataset to distil on, a teacher that is no dance run.
        FormatError: a damaged checkpoint. ConfigError: a teacher that is already a student.
    """
    from choreocam.training.dance_run import (
        PRECISIONS,
        RUN_INFO_KEY,
        STAGE_DIRS,
        _datasets,
        _detect_layout,
        _summary,
        _train_config,
        load_dance_model,
    )
    from choreocam.training.dance_tasks import DanceWindowBatches
    from choreocam.training.engine import fit, read_checkpoint

    if max_steps is None and max_minutes is None:
        raise UsageError("give --max-steps or --max-minutes (distillation has no natural end)")
    if max_minutes is not None and not (math.isfinite(max_minutes) and max_minutes > 0):
        raise UsageError(f"--max-minutes must be a positive number, got {max_minutes!r}")
    if teacher_weights not in ("ema", "raw"):
        raise UsageError(f"--teacher-weights must be ema or raw, got {teacher_weights!r}")
    if precision not in PRECISIONS:
        raise UsageError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    loaded = load_dance_model(Path(teacher_run), ema=teacher_weights == "ema")
    meta = read_checkpoint(loaded.path).metadata
    edge = loaded.kind == DANCE_EDGE_KIND
    if velocity_weight is not None and velocity_weight > 0 and not edge:
        raise UsageError("--velocity-weight applies to EDGE students (the latent model's output is a latent)")
    try:
        cfg = DanceDistillConfig(solver_steps=solver_steps, sample_steps=sample_steps,
                                 velocity_weight=(1.0 if edge else 0.0) if velocity_weight is None
                                 else float(velocity_weight))
    except ConfigError as err:
        raise UsageError(f"--solver-steps / --steps / --velocity-weight: {err}") from None
    task_dict = meta.get("task")
    if not isinstance(task_dict, Mapping):
        raise UsageError(f"{loaded.path}: the checkpoint does not record its task (schedule, genres); distil a run "
                         f"of `choreocam train dance`")
    task_config = (EdgeTaskConfig if edge else LatentTaskConfig).from_dict(task_dict, source=str(loaded.path))
    info = meta.get(RUN_INFO_KEY)
    info = dict(info) if isinstance(info, Mapping) else {}
    if data is None:
        if not info.get("dataset"):
            raise UsageError(f"{loaded.path}: the run does not say which dataset it was trained on; pass --data")
        data = Path(str(info["dataset"]))
    data = Path(data)
    layout = _detect_layout(data, str(info.get("layout", "synthetic")))
    d = _datasets(data, layout, edge=edge, music_features=loaded.music_features)
    if d.window != loaded.window:
        raise UsageError(f"{data}: its windows have {d.window} frames, the teacher's {loaded.window}")
    task = DanceDistillTask(loaded.model, task_config, loaded.normalizer, cfg,
                            teacher_info={"run": str(loaded.path), "step": loaded.step, "weights": teacher_weights},
                            run_info={**info, "dataset": str(data)})
    train_cfg = _train_config(edge=edge, devices=devices, precision=precision, max_steps=max_steps,
                              max_minutes=max_minutes, batch_size=batch_size, seed=seed, lr=lr)
    train_cfg = dataclasses.replace(train_cfg, ema_decay=0.999, ema_warmup=True)  # a distillation is short
    stage = Path(out) / STAGE_DIRS[1 if edge else 0]
    val = None if d.val is None else DanceWindowBatches(d.val)
    result = fit(task, DanceWindowBatches(d.train), val, train_cfg, stage, resume=resume)
    family = "EDGE" if edge else "latent diffusion"
    return (f"{layout} data: {len(d.train)} training windows of {d.window} frames at {d.fps:g} fps\n"
            + _summary(f"{family} student ({sample_steps} steps, distilled from {loaded.path} step {loaded.step})",
                       result))
