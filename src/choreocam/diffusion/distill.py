"""Few-step students of a guided x₀ diffusion model: guided consistency distillation (the LCM recipe).

A *student* f_θ(x_t, t, w) takes the guidance weights w = (gw1, gw2) as an input and is trained so that one
forward gives what the teacher's separated guidance (three branches) would lead to, and so that a handful of
steps suffice (Luo et al. 2023, "Latent Consistency Models"; Song et al. 2023, consistency distillation; the
w-input of Meng et al. 2023). Per training window:

1. a solver grid of ``solver_steps`` timesteps t_n = (n + 1)·⌊T / N⌋ − 1 (diffusers' ``LCMScheduler`` origin
   steps); n uniform, t_hi = t_n, t_lo = max(t_hi − ⌊T / N⌋, 0);
2. x_hi = √ᾱ_hi·x₀ + √(1 − ᾱ_hi)·ε; w uniform in :class:`GuidanceRange`;
3. the teacher's guided x̂₀ at x_hi (:func:`~choreocam.diffusion.guidance.separated_guidance` of its three
   branches) and one deterministic DDIM step to t_lo (:func:`ddim_jump`);
4. the consistency function f(x, t) = c_skip(t)·x + c_out(t)·F(x, t) (:func:`boundary_scalings`: LCM's discrete
   boundary condition, f(x, 0) = x), the loss between f_θ(x_hi, t_hi, w) and the target network's
   f_θ⁻(x_lo, t_lo, w) (θ⁻ an EMA of θ).

Sampling is diffusers' ``LCMScheduler`` (:func:`lcm_scheduler`, ``prediction_type="sample"``) inside
:func:`choreocam.diffusion.loop.sample`: any step count up to the solver's, in-painting constraints (window
overlaps, known samples) applied after every step as with the teacher, and the guidance ramp given to the student
as the weights of each step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from choreocam.core.errors import ConfigError
from choreocam.diffusion.schedules import NoiseSchedule

__all__ = ["SIGMA_DATA", "TIMESTEP_SCALING", "GuidanceRange", "boundary_scalings", "ddim_jump", "lcm_scheduler",
           "solver_grid", "solver_pairs"]

#: LCM's boundary-condition constants (diffusers ``LCMScheduler``: σ_data = 0.5, timestep scaling 10).
SIGMA_DATA = 0.5
TIMESTEP_SCALING = 10.0


@dataclass(frozen=True)
class GuidanceRange:
    """The guidance weights a student is trained for: gw1 uniform in ``gw1``, gw2 uniform in ``gw2``."""

    gw1: tuple[float, float] = (0.0, 3.0)
    gw2: tuple[float, float] = (0.0, 2.0)

    def __post_init__(self) -> None:
        for name in ("gw1", "gw2"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi <= 10.0):
                raise ConfigError(f"GuidanceRange.{name} must be (lo, hi) with 0 <= lo <= hi <= 10, got {(lo, hi)}")

    def sample(self, batch: int, *, device: torch.device | None = None) -> Tensor:
        """(batch, 2) weights drawn from the global torch generator."""
        u = torch.rand(batch, 2)
        lo = torch.tensor([self.gw1[0], self.gw2[0]])
        hi = torch.tensor([self.gw1[1], self.gw2[1]])
        return (lo + u * (hi - lo)).to(device)

    def contains(self, gw1: float, gw2: float) -> bool:
        return self.gw1[0] <= gw1 <= self.gw1[1] and self.gw2[0] <= gw2 <= self.gw2[1]


def solver_grid(num_train_timesteps: int, solver_steps: int) -> Tensor:
    """(N,) int64 solver timesteps t_n = (n + 1)·⌊T/N⌋ − 1, the ``LCMScheduler`` origin steps.

    Raises:
        ConfigError: ``solver_steps`` outside 2 … T.
    """
    if isinstance(solver_steps, bool) or not isinstance(solver_steps, int) \
            or not 2 <= solver_steps <= num_train_timesteps:
        raise ConfigError(f"solver_steps must be an integer in 2..{num_train_timesteps}, got {solver_steps!r}")
    k = num_train_timesteps // solver_steps
    return torch.arange(1, solver_steps + 1, dtype=torch.long) * k - 1


def solver_pairs(grid: Tensor, batch: int) -> tuple[Tensor, Tensor]:
    """``(t_hi, t_lo)`` (batch,) int64: a uniform grid point and the one a solver step below it (0 at the bottom)."""
    k = int(grid[0]) + 1
    idx = torch.randint(0, grid.numel(), (batch,))
    t_hi = grid[idx]
    return t_hi, torch.clamp(t_hi - k, min=0)


def _alpha(schedule: NoiseSchedule, t: Tensor, like: Tensor) -> Tensor:
    a = schedule.alphas_cumprod[t.cpu()].to(dtype=like.dtype, device=like.device)
    return a.reshape(-1, *([1] * (like.ndim - 1)))


def ddim_jump(x_t: Tensor, x0: Tensor, t: Tensor, t_prev: Tensor, schedule: NoiseSchedule) -> Tensor:
    """One deterministic DDIM step from ``t`` to ``t_prev`` (per row) given the x̂₀ prediction:
    x_prev = √ᾱ_prev·x̂₀ + √(1 − ᾱ_prev)·ε̂ with ε̂ = (x_t − √ᾱ_t·x̂₀) / √(1 − ᾱ_t).

    Raises:
        ConfigError: shapes that differ.
    """
    if x_t.shape != x0.shape:
        raise ConfigError(f"ddim_jump: x_t {tuple(x_t.shape)} and x0 {tuple(x0.shape)} differ")
    a, a_prev = _alpha(schedule, t, x_t), _alpha(schedule, t_prev, x_t)
    eps = (x_t - a.sqrt() * x0) / (1.0 - a).clamp_min(1e-12).sqrt()
    return a_prev.sqrt() * x0 + (1.0 - a_prev).sqrt() * eps


def boundary_scalings(t: Tensor, *, like: Tensor | None = None) -> tuple[Tensor, Tensor]:
    """LCM's discrete boundary condition, per row: c_skip = σ² / ((10 t)² + σ²), c_out = 10 t / √((10 t)² + σ²)
    (σ = 0.5), so f(x, 0) = x; diffusers ``LCMScheduler.get_scalings_for_boundary_condition_discrete``."""
    s = t.double() * TIMESTEP_SCALING
    c_skip = SIGMA_DATA ** 2 / (s ** 2 + SIGMA_DATA ** 2)
    c_out = s / (s ** 2 + SIGMA_DATA ** 2).sqrt()
    if like is not None:
        shape = (-1, *([1] * (like.ndim - 1)))
        return (c_skip.to(dtype=like.dtype, device=like.device).reshape(shape),
                c_out.to(dtype=like.dtype, device=like.device).reshape(shape))
    return c_skip, c_out


def lcm_scheduler(schedule: NoiseSchedule, *, solver_steps: int, clip: float | None = 1.0,  # noqa: ANN201
                  prediction: str = "x0"):
    """diffusers' ``LCMScheduler`` on ``schedule``'s betas, for a student distilled on ``solver_steps`` solver
    steps that predicts ``prediction`` (``"x0"``, ``"eps"`` or ``"v"``, its teacher's parameterization); ``clip``
    clamps x̂₀ to ±clip (None: no clamp).

    Raises:
        ConfigError: an unknown prediction.
    """
    from diffusers import LCMScheduler

    from choreocam.diffusion.parameterization import DIFFUSERS_PREDICTION, check_prediction

    kind = DIFFUSERS_PREDICTION[check_prediction(prediction, "lcm_scheduler")]
    return LCMScheduler(num_train_timesteps=schedule.num_train_timesteps, trained_betas=schedule.betas.numpy(),
                        original_inference_steps=int(solver_steps), prediction_type=kind,
                        clip_sample=clip is not None, clip_sample_range=float(clip or 1.0), set_alpha_to_one=True,
                        timestep_scaling=TIMESTEP_SCALING)
