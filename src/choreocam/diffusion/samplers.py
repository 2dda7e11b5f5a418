"""DDIM and DDPM samplers with the diffusers scheduler contract (``set_timesteps`` / ``timesteps`` / ``step``).

A sampler knows the noise schedule and nothing of the network (ARCHITECTURE.md rule 9). Each sampler
walks explicit timestep pairs ``(t, t_prev)``: ``timesteps`` holds the descending integer ``t`` at
which the model is called, and :meth:`previous_timestep` the level the step lands on (``-1``: the
clean end). All coefficients are computed in float64 from the schedule and cast to the sample dtype.

Where and why these differ from diffusers (the parity tests in ``tests/diffusion/test_samplers.py``
check equality wherever an exact diffusers equivalent exists; :meth:`DDIMSampler.to_diffusers`
builds it):

* **Timestep spacing.** ``spacing="reference"`` is the DanceCamera3D / EDGE grid
  ``int(linspace(-1, T-1, n+1))`` (dancecamera3d.md §5.5: 999, 979, …, 19 for 50 steps). diffusers'
  ``"trailing"`` gives the same list only when ``n`` divides ``T``, and diffusers always steps to
  ``t - T//n``, which for other ``n`` is not the next listed timestep; we always step to the next
  listed timestep (the reference's pairs), so any step count is exact. ``"leading"`` (with
  ``steps_offset``) and ``"trailing"`` reproduce diffusers' lists (EnchantDance: leading, offset 1 →
  981, …, 1).
* **x₀ clamping.** With ``clip_sample`` the reference clamps x̂₀ and re-derives ε̂ from the clamped
  x̂₀. diffusers' DDIM re-derives it only with ``use_clipped_model_output=True`` (x₀ prediction with
  the default False keeps ε̂ from the unclamped x̂₀); ``to_diffusers`` sets it.
* **Float64.** diffusers builds the schedule in float32; ours is float64 (differences ~1e−6).
* **The last step.** At ``t_prev = -1`` with ``set_alpha_to_one`` the result is x̂₀ itself and no
  noise is drawn (the reference); diffusers draws noise and multiplies it by zero (same sample, one
  extra draw from the generator). The DDPM step draws no noise when ``t_prev < 0`` (diffusers adds
  noise of variance 1e−20 there when ``t > 0``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
import torch
from torch import Tensor

from choreocam.core.errors import ConfigError
from choreocam.diffusion.parameterization import (
    DIFFUSERS_PREDICTION,
    Prediction,
    check_prediction,
    eps_from_x0,
    split_prediction,
)
from choreocam.diffusion.schedules import NoiseSchedule

__all__ = [
    "DDIMSampler",
    "DDPMSampler",
    "DiffusersSampler",
    "Sampler",
    "Spacing",
    "StepOutput",
    "randn",
    "timestep_grid",
]

Spacing = Literal["reference", "leading", "trailing"]
SPACINGS = ("reference", "leading", "trailing")


@dataclass(frozen=True)
class StepOutput:
    """One reverse step.

    Attributes:
        prev_sample: x at ``t_prev`` (the clean sample after the final step), shape of the input.
        pred_x0: the (clamped) estimate x̂₀ the step used.
    """

    prev_sample: Tensor
    pred_x0: Tensor


class Sampler(Protocol):
    """What :func:`choreocam.diffusion.loop.sample` needs from a sampler."""

    schedule: NoiseSchedule
    timesteps: tuple[int, ...]

    def set_timesteps(self, num_steps: int) -> None: ...

    def previous_timestep(self, t: int) -> int: ...

    def step(
        self, model_output: Tensor, t: int, sample: Tensor, *, generator: torch.Generator | None = None
    ) -> StepOutput: ...


def randn(shape: tuple[int, ...], *, generator: torch.Generator | None, like: Tensor) -> Tensor:
    """N(0, I) of ``shape`` drawn on the generator's device (as diffusers' ``randn_tensor``), moved to ``like``."""
    gen_device = generator.device if generator is not None else like.device
    z = torch.randn(shape, generator=generator, device=gen_device, dtype=like.dtype)
    return z.to(like.device)


def timestep_grid(
    num_steps: int, num_train_timesteps: int, *, spacing: Spacing = "reference", steps_offset: int = 0
) -> tuple[int, ...]:
    """The descending integer timesteps at which the model is called.

    Args:
        num_steps: n, 1 … T.
        num_train_timesteps: T.
        spacing: ``"reference"`` — int(linspace(−1, T−1, n+1)) without the final −1, computed as
            the reference does (float32 ``torch.linspace``, truncation); ``"leading"`` —
            arange(n)·(T//n) + steps_offset; ``"trailing"`` — round(arange(T, 0, −T/n)) − 1.
        steps_offset: added to ``"leading"`` timesteps (diffusers ``steps_offset``).

    Returns:
        ``n`` distinct descending ints in ``0 … T−1``.

    Raises:
        ConfigError: n outside 1 … T, unknown spacing, or timesteps leaving 0 … T−1.
    """
    if isinstance(num_steps, bool) or not isinstance(num_steps, int) or not 1 <= num_steps <= num_train_timesteps:
        raise ConfigError(f"num_steps must be an int in 1 … {num_train_timesteps}, got {num_steps!r}")
    if spacing not in SPACINGS:
        raise ConfigError(f"spacing must be one of {list(SPACINGS)}, got {spacing!r}")
    n, big_t = num_steps, num_train_timesteps
    if spacing == "reference":
        grid = torch.linspace(-1, big_t - 1, n + 1).int().tolist()[1:]
    elif spacing == "leading":
        grid = [k * (big_t // n) + steps_offset for k in range(n)]
    else:
        grid = (np.round(np.arange(big_t, 0, -big_t / n)) - 1).astype(np.int64).tolist()[::-1]
    ts = tuple(int(t) for t in reversed(grid))
    if len(set(ts)) != n or min(ts) < 0 or max(ts) >= big_t:
        raise ConfigError(
            f"{spacing!r} spacing with {n} steps and steps_offset {steps_offset} gives timesteps "
            f"outside 0 … {big_t - 1} or repeated: {ts[:3]} … {ts[-3:]}"
        )
    return ts


class _GridSampler:
    """Shared timestep bookkeeping of the two samplers."""

    def __init__(
        self,
        schedule: NoiseSchedule,
        *,
        prediction: Prediction,
        clip_sample: float | None,
        spacing: Spacing,
        steps_offset: int,
        name: str,
    ) -> None:
        if not isinstance(schedule, NoiseSchedule):
            raise ConfigError(f"{name}: schedule must be a NoiseSchedule, got {type(schedule).__name__}")
        check_prediction(prediction, name)
        if clip_sample is not None and not clip_sample > 0:
            raise ConfigError(f"{name}: clip_sample must be None or > 0, got {clip_sample!r}")
        if spacing not in SPACINGS:
            raise ConfigError(f"{name}: spacing must be one of {list(SPACINGS)}, got {spacing!r}")
        if isinstance(steps_offset, bool) or not isinstance(steps_offset, int) or steps_offset < 0:
            raise ConfigError(f"{name}: steps_offset must be an int >= 0, got {steps_offset!r}")
        self.schedule = schedule
        self.prediction = prediction
        self.clip_sample = clip_sample
        self.spacing = spacing
        self.steps_offset = steps_offset
        self.timesteps: tuple[int, ...] = ()
        self._prev: dict[int, int] = {}
        self._name = name

    def set_timesteps(self, num_steps: int) -> None:
        """Fills ``timesteps`` (descending) for ``num_steps`` model calls. Raises ConfigError for bad counts."""
        try:
            ts = timestep_grid(
                num_steps, self.schedule.num_train_timesteps, spacing=self.spacing, steps_offset=self.steps_offset
            )
        except ConfigError as err:
            raise ConfigError(f"{self._name}.set_timesteps: {err}") from None
        self.timesteps = ts
        self._prev = {t: (ts[i + 1] if i + 1 < len(ts) else -1) for i, t in enumerate(ts)}

    def previous_timestep(self, t: int) -> int:
        """The timestep the step from ``t`` lands on (−1 after the last one)."""
        if int(t) not in self._prev:
            raise ConfigError(
                f"{self._name}: timestep {t!r} is not in this sampler's timesteps {self.timesteps[:3]} …"
            )
        return self._prev[int(t)]

    def _alphas(self, t: int) -> tuple[float, float]:
        t_prev = self.previous_timestep(t)
        a_t = float(self.schedule.alphas_cumprod[int(t)])
        a_prev = float(self.schedule.alphas_cumprod[t_prev]) if t_prev >= 0 else self._final_alpha()
        return a_t, a_prev

    def _final_alpha(self) -> float:
        return 1.0

    def _x0_eps(self, model_output: Tensor, t: int, sample: Tensor, a_t: float) -> tuple[Tensor, Tensor]:
        if model_output.shape != sample.shape:
            raise ConfigError(
                f"{self._name}.step: model output {tuple(model_output.shape)} must have the sample's shape "
                f"{tuple(sample.shape)}"
            )
        a = torch.tensor(a_t, dtype=sample.dtype, device=sample.device)
        x0, eps = split_prediction(model_output, sample, a, prediction=self.prediction)
        if self.clip_sample is not None:
            x0 = x0.clamp(-self.clip_sample, self.clip_sample)
            eps = eps_from_x0(sample, x0, a)  # re-derived from the clamped x̂₀, as the reference does
        return x0, eps


class DDIMSampler(_GridSampler):
    """DDIM (Song et al. 2021, eq. 12) with any step count and η.

    Args:
        schedule: the training noise schedule.
        eta: η; 0 is deterministic, 1 the reference's stochastic setting.
        prediction: what the model outputs (``"x0"`` for DanceCamera3D, ``"eps"`` for EnchantDance).
        clip_sample: clamp x̂₀ to ±this (1.0 in the reference) and re-derive ε̂; None disables.
        spacing: timestep grid (see :func:`timestep_grid`; ``"reference"`` by default).
        steps_offset: offset of ``"leading"`` grids.
        set_alpha_to_one: the last step lands on ᾱ = 1 (returns x̂₀) if True; on ᾱ[0] if False
            (diffusers ``set_alpha_to_one=False``, EnchantDance).

    Defaults reproduce dancecamera3d.md §5.5 except η (the reference samples with η = 1; pass it).

    Raises:
        ConfigError: any argument out of range.
    """

    def __init__(
        self,
        schedule: NoiseSchedule,
        *,
        eta: float = 0.0,
        prediction: Prediction = "x0",
        clip_sample: float | None = 1.0,
        spacing: Spacing = "reference",
        steps_offset: int = 0,
        set_alpha_to_one: bool = True,
    ) -> None:
        super().__init__(
            schedule,
            prediction=prediction,
            clip_sample=clip_sample,
            spacing=spacing,
            steps_offset=steps_offset,
            name="DDIMSampler",
        )
        if not isinstance(eta, (int, float)) or isinstance(eta, bool) or not 0 <= eta:
            raise ConfigError(f"DDIMSampler: eta must be a float >= 0, got {eta!r}")
        self.eta = float(eta)
        self.set_alpha_to_one = bool(set_alpha_to_one)

    def _final_alpha(self) -> float:
        return 1.0 if self.set_alpha_to_one else float(self.schedule.alphas_cumprod[0])

    def step(
        self, model_output: Tensor, t: int, sample: Tensor, *, generator: torch.Generator | None = None
    ) -> StepOutput:
        """One DDIM update from ``t`` to ``previous_timestep(t)``.

        x̂₀, ε̂ from the model output (x̂₀ clamped, ε̂ re-derived); σ = η·√((1−ᾱ_t/ᾱ_s)(1−ᾱ_s)/(1−ᾱ_t));
        x_s = √ᾱ_s·x̂₀ + √(1−ᾱ_s−σ²)·ε̂ + σ·z, z drawn from ``generator`` only when σ could be > 0.

        Raises:
            ConfigError: ``t`` not in ``timesteps`` or shape mismatch.
        """
        a_t, a_prev = self._alphas(t)
        x0, eps = self._x0_eps(model_output, t, sample, a_t)
        if self.previous_timestep(t) < 0 and self.set_alpha_to_one:
            return StepOutput(prev_sample=x0, pred_x0=x0)
        sigma = self.eta * ((1 - a_t / a_prev) * (1 - a_prev) / (1 - a_t)) ** 0.5
        c = max(1 - a_prev - sigma**2, 0.0) ** 0.5
        prev = a_prev**0.5 * x0 + c * eps
        if self.eta > 0:
            prev = prev + sigma * randn(tuple(sample.shape), generator=generator, like=sample)
        return StepOutput(prev_sample=prev, pred_x0=x0)

    def to_diffusers(self) -> Any:
        """The diffusers ``DDIMScheduler`` with this configuration (``set_timesteps`` still to be called).

        Stepped through ``DiffusersSampler(scheduler, eta=self.eta)`` (which passes
        ``use_clipped_model_output=True``) it gives this sampler's samples up to float32 rounding.

        Raises:
            ConfigError: no exact equivalent (``"reference"`` spacing for a step count not dividing T
                has none; call after ``set_timesteps`` for ``"reference"``).
        """
        from diffusers import DDIMScheduler

        spacing = self.spacing
        if spacing == "reference":
            n = len(self.timesteps)
            big_t = self.schedule.num_train_timesteps
            if n == 0 or big_t % n:
                raise ConfigError(
                    f"DDIMSampler.to_diffusers: 'reference' spacing matches diffusers 'trailing' only for a step "
                    f"count dividing {big_t}, got {n or 'none (call set_timesteps first)'}"
                )
            spacing = "trailing"
        return DDIMScheduler(
            num_train_timesteps=self.schedule.num_train_timesteps,
            trained_betas=self.schedule.betas.float().numpy(),
            clip_sample=self.clip_sample is not None,
            clip_sample_range=float(self.clip_sample or 1.0),
            set_alpha_to_one=self.set_alpha_to_one,
            steps_offset=self.steps_offset,
            prediction_type=DIFFUSERS_PREDICTION[self.prediction],
            timestep_spacing=spacing,
        )


class DDPMSampler(_GridSampler):
    """Ancestral DDPM (Ho et al. 2020) with the fixed-small posterior variance.

    The step from t to s: β' = 1 − ᾱ_t/ᾱ_s, mean = √ᾱ_s·β'/(1−ᾱ_t)·x̂₀ + √(1−β')·(1−ᾱ_s)/(1−ᾱ_t)·x_t,
    variance β'(1−ᾱ_s)/(1−ᾱ_t) clipped below at 1e−20; no noise on the final step. With all T steps
    this is the reference's ``p_sample_loop`` (x̂₀ clamped to [−1, 1]).

    Args:
        schedule: the training noise schedule.
        prediction: what the model outputs.
        clip_sample: clamp x̂₀ to ±this; None disables.
        spacing: timestep grid when ``set_timesteps(n)`` is called with n < T (``"leading"`` as diffusers).
        steps_offset: offset of ``"leading"`` grids.

    Raises:
        ConfigError: any argument out of range.
    """

    def __init__(
        self,
        schedule: NoiseSchedule,
        *,
        prediction: Prediction = "x0",
        clip_sample: float | None = 1.0,
        spacing: Spacing = "leading",
        steps_offset: int = 0,
    ) -> None:
        super().__init__(
            schedule,
            prediction=prediction,
            clip_sample=clip_sample,
            spacing=spacing,
            steps_offset=steps_offset,
            name="DDPMSampler",
        )

    def step(
        self, model_output: Tensor, t: int, sample: Tensor, *, generator: torch.Generator | None = None
    ) -> StepOutput:
        """One ancestral update from ``t`` to ``previous_timestep(t)``; noise from ``generator``.

        Raises:
            ConfigError: ``t`` not in ``timesteps`` or shape mismatch.
        """
        a_t, a_prev = self._alphas(t)
        x0, _ = self._x0_eps(model_output, t, sample, a_t)
        beta = 1 - a_t / a_prev
        c_x0 = a_prev**0.5 * beta / (1 - a_t)
        c_xt = (1 - beta) ** 0.5 * (1 - a_prev) / (1 - a_t)
        prev = c_x0 * x0 + c_xt * sample
        if self.previous_timestep(t) >= 0:
            var = max(beta * (1 - a_prev) / (1 - a_t), 1e-20)
            prev = prev + var**0.5 * randn(tuple(sample.shape), generator=generator, like=sample)
        return StepOutput(prev_sample=prev, pred_x0=x0)

    def to_diffusers(self) -> Any:
        """The diffusers ``DDPMScheduler`` (``variance_type="fixed_small"``) with the same grid rules."""
        from diffusers import DDPMScheduler

        if self.spacing == "reference":
            raise ConfigError(
                "DDPMSampler.to_diffusers: diffusers has no 'reference' spacing; use 'leading' or 'trailing'"
            )
        return DDPMScheduler(
            num_train_timesteps=self.schedule.num_train_timesteps,
            trained_betas=self.schedule.betas.float().numpy(),
            variance_type="fixed_small",
            clip_sample=self.clip_sample is not None,
            clip_sample_range=float(self.clip_sample or 1.0),
            steps_offset=self.steps_offset,
            prediction_type=DIFFUSERS_PREDICTION[self.prediction],
            timestep_spacing=self.spacing,
        )


class DiffusersSampler:
    """Wraps any diffusers scheduler (``DDIMScheduler``, ``DDPMScheduler``, …) as a :class:`Sampler`.

    Use it to run the loop with diffusers' own arithmetic (e.g. EnchantDance's inference config
    ``DDIMScheduler(beta_schedule="scaled_linear", steps_offset=1, set_alpha_to_one=False)``).
    ``previous_timestep`` is the next listed timestep (−1 after the last), used only by in-painting.

    Args:
        scheduler: a diffusers scheduler instance.
        eta: passed to ``step`` when the scheduler accepts it (DDIM).
        use_clipped_model_output: passed to ``step`` when accepted (DDIM): True re-derives ε̂ from the
            clamped x̂₀ as the reference does.

    Raises:
        ConfigError: the object lacks ``set_timesteps``/``step``/``betas``.
    """

    def __init__(self, scheduler: Any, *, eta: float = 0.0, use_clipped_model_output: bool = True) -> None:
        for attr in ("set_timesteps", "step", "betas"):
            if not hasattr(scheduler, attr):
                raise ConfigError(f"DiffusersSampler: scheduler {type(scheduler).__name__} has no {attr!r}")
        self.scheduler = scheduler
        self.schedule = NoiseSchedule(torch.as_tensor(scheduler.betas))
        params = inspect.signature(scheduler.step).parameters
        self._step_kwargs: dict[str, Any] = {}
        if "eta" in params:
            self._step_kwargs["eta"] = float(eta)
        if "use_clipped_model_output" in params:
            self._step_kwargs["use_clipped_model_output"] = bool(use_clipped_model_output)
        self.timesteps: tuple[int, ...] = ()
        self._prev: dict[int, int] = {}

    @property
    def prediction(self) -> str | None:
        """What the model outputs in choreocam's names (``"eps"``, ``"x0"``, ``"v"``), from the scheduler's
        ``prediction_type`` (None when it has none or another)."""
        kind = getattr(getattr(self.scheduler, "config", None), "prediction_type", None)
        return {v: k for k, v in DIFFUSERS_PREDICTION.items()}.get(kind)

    def set_timesteps(self, num_steps: int) -> None:
        """Calls the scheduler's ``set_timesteps`` and mirrors its timesteps as ints."""
        if isinstance(num_steps, bool) or not isinstance(num_steps, int) or num_steps < 1:
            raise ConfigError(f"DiffusersSampler.set_timesteps: num_steps must be a positive int, got {num_steps!r}")
        self.scheduler.set_timesteps(num_steps)
        ts = tuple(int(t) for t in self.scheduler.timesteps)
        self.timesteps = ts
        self._prev = {t: (ts[i + 1] if i + 1 < len(ts) else -1) for i, t in enumerate(ts)}

    def previous_timestep(self, t: int) -> int:
        if int(t) not in self._prev:
            raise ConfigError(f"DiffusersSampler: timestep {t!r} is not in the scheduler's timesteps")
        return self._prev[int(t)]

    def step(
        self, model_output: Tensor, t: int, sample: Tensor, *, generator: torch.Generator | None = None
    ) -> StepOutput:
        out = self.scheduler.step(model_output, int(t), sample, generator=generator, **self._step_kwargs)
        pred = getattr(out, "pred_original_sample", None)
        if pred is None:  # LCMScheduler: the consistency function's output
            pred = out.denoised
        return StepOutput(prev_sample=out.prev_sample, pred_x0=pred)
