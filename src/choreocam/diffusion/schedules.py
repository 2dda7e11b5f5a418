"""Beta schedules as pure float64 functions and the :class:`NoiseSchedule` built from them.

Conventions (dancecamera3d.md §5.3, dance.md §5.3):

* ``T`` training steps; the tensor index ``t ∈ 0 … T-1`` holds ᾱ after ``t + 1`` forward steps, so
  ``alphas_cumprod[0] < 1`` (0.99996 for the cosine schedule, 0.99915 for scaled-linear).
* Everything is computed in float64 and cast to the sample's dtype/device on use (lucidrains builds in
  float64 too; diffusers builds in float32, which the parity tests tolerate).
* Timesteps are integers (int64 tensors or Python ints).

References: cosine — Nichol & Dhariwal 2021, eq. (17); linear — Ho et al. 2020; scaled-linear — the
Stable Diffusion / latent-diffusion schedule (diffusers ``beta_schedule="scaled_linear"``).
"""

from __future__ import annotations

import math
from typing import Literal

import torch
from torch import Tensor

from choreocam.core.errors import ConfigError

__all__ = [
    "NoiseSchedule",
    "cosine_alpha_bar",
    "cosine_betas",
    "linear_betas",
    "scaled_linear_betas",
]

ScheduleKind = Literal["cosine", "linear", "scaled_linear"]


def _check_steps(num_steps: int, where: str) -> int:
    if isinstance(num_steps, bool) or not isinstance(num_steps, int) or num_steps < 1:
        raise ConfigError(f"{where}: num_train_timesteps must be a positive int, got {num_steps!r}")
    return num_steps


def cosine_alpha_bar(u: Tensor, *, s: float = 0.008) -> Tensor:
    """The continuous cosine ᾱ(u) = cos²(((u + s)/(1 + s))·π/2) / cos²(s/(1 + s)·π/2), u = t/T ∈ [0, 1].

    Args:
        u: normalized times, any shape.
        s: the offset (0.008 in the reference).

    Returns:
        ᾱ(u) in float64, same shape as ``u``.
    """
    u = torch.as_tensor(u, dtype=torch.float64)
    f = torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2
    return f / math.cos(s / (1 + s) * math.pi / 2) ** 2


def cosine_betas(num_train_timesteps: int = 1000, *, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """Cosine betas β_t = clip(1 − ᾱ(t/T)/ᾱ((t−1)/T), 0, max_beta), t = 1 … T (reference §5.3).

    Args:
        num_train_timesteps: T.
        s: cosine offset.
        max_beta: upper clip (0.999 keeps the last step invertible).

    Returns:
        ``(T,)`` float64 betas.

    Raises:
        ConfigError: T < 1, s < 0 or max_beta outside (0, 1].
    """
    n = _check_steps(num_train_timesteps, "cosine_betas")
    if not s >= 0:
        raise ConfigError(f"cosine_betas: s must be >= 0, got {s!r}")
    if not 0 < max_beta <= 1:
        raise ConfigError(f"cosine_betas: max_beta must be in (0, 1], got {max_beta!r}")
    a = cosine_alpha_bar(torch.arange(n + 1, dtype=torch.float64) / n, s=s)
    return (1 - a[1:] / a[:-1]).clamp(0, max_beta)


def linear_betas(num_train_timesteps: int = 1000, *, beta_start: float = 1e-4, beta_end: float = 0.02) -> Tensor:
    """Linear betas β = linspace(beta_start, beta_end, T) (Ho et al. 2020).

    Returns:
        ``(T,)`` float64 betas.

    Raises:
        ConfigError: T < 1 or betas outside (0, 1).
    """
    n = _check_steps(num_train_timesteps, "linear_betas")
    _check_beta_range(beta_start, beta_end, "linear_betas")
    return torch.linspace(beta_start, beta_end, n, dtype=torch.float64)


def scaled_linear_betas(
    num_train_timesteps: int = 1000, *, beta_start: float = 0.00085, beta_end: float = 0.012
) -> Tensor:
    """Scaled-linear betas β = linspace(√beta_start, √beta_end, T)² (EnchantDance, dance.md §5.3).

    Returns:
        ``(T,)`` float64 betas.

    Raises:
        ConfigError: T < 1 or betas outside (0, 1).
    """
    n = _check_steps(num_train_timesteps, "scaled_linear_betas")
    _check_beta_range(beta_start, beta_end, "scaled_linear_betas")
    return torch.linspace(beta_start**0.5, beta_end**0.5, n, dtype=torch.float64) ** 2


def _check_beta_range(beta_start: float, beta_end: float, where: str) -> None:
    for name, b in (("beta_start", beta_start), ("beta_end", beta_end)):
        if not 0 < b < 1:
            raise ConfigError(f"{where}: {name} must be in (0, 1), got {b!r}")


class NoiseSchedule:
    """ᾱ_t of a discrete diffusion process, in float64, with the forward-process helpers.

    Args:
        betas: ``(T,)`` betas in (0, 1]; stored as float64.

    Attributes:
        betas, alphas, alphas_cumprod: ``(T,)`` float64 tensors on the CPU.
        num_train_timesteps: T.

    Raises:
        ConfigError: betas not 1-D, empty, non-finite or outside (0, 1].
    """

    def __init__(self, betas: Tensor) -> None:
        betas = torch.as_tensor(betas).detach().to("cpu", torch.float64)
        if betas.ndim != 1 or betas.numel() == 0:
            raise ConfigError(f"NoiseSchedule: betas must be a non-empty 1-D tensor, got shape {tuple(betas.shape)}")
        if not torch.isfinite(betas).all() or (betas <= 0).any() or (betas > 1).any():
            raise ConfigError("NoiseSchedule: every beta must be finite and in (0, 1]")
        self.betas = betas
        self.alphas = 1 - betas
        self.alphas_cumprod = torch.cumprod(self.alphas, 0)
        self.num_train_timesteps = int(betas.numel())

    @classmethod
    def cosine(cls, num_train_timesteps: int = 1000, *, s: float = 0.008) -> NoiseSchedule:
        """The DanceCamera3D / EDGE schedule (T = 1000, s = 0.008; ᾱ[999] ≈ 2.4e−9)."""
        return cls(cosine_betas(num_train_timesteps, s=s))

    @classmethod
    def scaled_linear(
        cls, num_train_timesteps: int = 1000, *, beta_start: float = 0.00085, beta_end: float = 0.012
    ) -> NoiseSchedule:
        """The EnchantDance schedule (0.00085 → 0.012; ᾱ[0] = 0.99915, ᾱ[999] ≈ 0.00466)."""
        return cls(scaled_linear_betas(num_train_timesteps, beta_start=beta_start, beta_end=beta_end))

    @classmethod
    def linear(
        cls, num_train_timesteps: int = 1000, *, beta_start: float = 1e-4, beta_end: float = 0.02
    ) -> NoiseSchedule:
        """The DDPM linear schedule (1e−4 → 0.02)."""
        return cls(linear_betas(num_train_timesteps, beta_start=beta_start, beta_end=beta_end))

    @classmethod
    def from_name(cls, kind: ScheduleKind, num_train_timesteps: int = 1000) -> NoiseSchedule:
        """Builds ``"cosine"``, ``"linear"`` or ``"scaled_linear"`` with its default parameters."""
        builders = {"cosine": cls.cosine, "linear": cls.linear, "scaled_linear": cls.scaled_linear}
        if kind not in builders:
            raise ConfigError(f"NoiseSchedule.from_name: kind must be one of {sorted(builders)}, got {kind!r}")
        return builders[kind](num_train_timesteps)

    def _index(self, t: Tensor | int, where: str) -> Tensor:
        t = torch.as_tensor(t)
        if t.dtype.is_floating_point or t.dtype == torch.bool or t.is_complex():
            raise ConfigError(f"{where}: timesteps must be integers, got dtype {t.dtype}")
        t = t.long()
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.num_train_timesteps):
            raise ConfigError(
                f"{where}: timesteps must be in 0 … {self.num_train_timesteps - 1}, got range "
                f"{int(t.min())} … {int(t.max())}"
            )
        return t

    def alpha_bar(self, t: Tensor | int, *, like: Tensor | None = None) -> Tensor:
        """ᾱ at integer timesteps ``t`` (any shape), cast to ``like``'s dtype/device (float64 CPU without it).

        A timestep of ``-1`` is NOT accepted here; samplers handle the "clean" end themselves.
        """
        t = self._index(t, "NoiseSchedule.alpha_bar")
        a = self.alphas_cumprod[t.cpu()]
        return a if like is None else a.to(device=like.device, dtype=like.dtype)

    def _broadcast(self, t: Tensor | int, x: Tensor, where: str) -> Tensor:
        t = self._index(t, where)
        if t.ndim == 0:
            t = t.expand(x.shape[0]) if x.ndim else t
        if t.ndim != 1 or (x.ndim and t.shape[0] != x.shape[0]):
            raise ConfigError(f"{where}: timesteps of shape {tuple(t.shape)} do not match batch of x {tuple(x.shape)}")
        a = self.alphas_cumprod[t.cpu()]
        return a.view(-1, *([1] * (x.ndim - 1)))

    def add_noise(self, x0: Tensor, noise: Tensor, t: Tensor | int) -> Tensor:
        """Forward process x_t = √ᾱ_t·x₀ + √(1−ᾱ_t)·ε (Ho et al. 2020, eq. 4), per sample.

        Args:
            x0: ``(B, ...)`` clean samples.
            noise: ε, same shape as ``x0``.
            t: ``(B,)`` or scalar integer timesteps.

        Returns:
            x_t in ``x0``'s dtype (coefficients computed in float64, then cast).

        Raises:
            ConfigError: shapes differ, non-integer or out-of-range timesteps.
        """
        if x0.shape != noise.shape:
            raise ConfigError(f"add_noise: x0 {tuple(x0.shape)} and noise {tuple(noise.shape)} must have one shape")
        a = self._broadcast(t, x0, "add_noise")
        c0 = a.sqrt().to(device=x0.device, dtype=x0.dtype)
        c1 = (1 - a).sqrt().to(device=x0.device, dtype=x0.dtype)
        return c0 * x0 + c1 * noise

    def snr(self, t: Tensor | int) -> Tensor:
        """Signal-to-noise ratio ᾱ_t / (1 − ᾱ_t) at integer timesteps (float64)."""
        a = self.alpha_bar(t)
        return a / (1 - a)

    def __repr__(self) -> str:
        a = self.alphas_cumprod
        return f"NoiseSchedule(T={self.num_train_timesteps}, alphas_cumprod[0]={a[0]:.6g}, [-1]={a[-1]:.3g})"
