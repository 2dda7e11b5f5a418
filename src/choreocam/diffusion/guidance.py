"""Classifier-free guidance (plain and strong–weak separated), condition dropout and in-painting constraints.

Guidance is described by *branches*: each :class:`Branch` names the conditions it drops (replaces by
the model's null embedding). :func:`choreocam.diffusion.loop.sample` stacks the branches into ONE
batched forward (rows branch-major, see the loop's protocol) and hands the split predictions, in
branch order, to ``combine``. The combination is applied to the raw model output (x̂₀ for an
x₀-model — before the sampler's clamp, as the reference does — or ε̂ for an ε-model).

* :class:`SeparatedGuidance` (dancecamera3d.md §5.4): branches u = f(∅, ∅), p = f(strong, ∅),
  pm = f(strong, weak); x̂ = u + gw1·(p − u) + gw2·(pm − p). Defaults gw1 = 1.75 on the first
  (strong, dance) condition, gw2 = 1 on the second (weak, music).
* :class:`ClassifierFreeGuidance`: branches u (all named conditions dropped) and c;
  x̂ = u + w·(c − u) (Ho & Salimans 2022).
* Both take an optional ramp (§5.5 long mode): w(k) = w·min(k / (ramp·(n − 1)), 1) for step k of n,
  so ``ramp=0.5`` is the reference's min(2·w·k/49, w) at 50 steps.
* :func:`condition_keep_masks`: the training-time condition dropout (0.25 / 0.25, independent per
  sample and condition), drawn from an explicit generator.
* In-painting: :class:`KnownSamples` (a known value re-noised to the current step under a mask,
  exact at the end) and :class:`WindowOverlap` (EDGE-style: the head of window i+1 is overwritten
  by the tail of window i after every step).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import torch
from torch import Tensor

from choreocam.core.errors import ConfigError
from choreocam.diffusion.schedules import NoiseSchedule

__all__ = [
    "Branch",
    "ClassifierFreeGuidance",
    "Guidance",
    "InpaintConstraint",
    "KnownSamples",
    "SeparatedGuidance",
    "WindowOverlap",
    "classifier_free_guidance",
    "condition_keep_masks",
    "guidance_weight",
    "separated_guidance",
    "tile_batch",
]


@dataclass(frozen=True)
class Branch:
    """One guidance branch: the conditions replaced by their null embedding (every other one is kept).

    Attributes:
        name: label (``"u"``, ``"p"``, ``"pm"``, ``"cond"``, …).
        drop: names of dropped conditions.
    """

    name: str
    drop: frozenset[str] = field(default_factory=frozenset)


class Guidance(Protocol):
    """What the loop needs: the branches to evaluate and how to combine their predictions."""

    branches: tuple[Branch, ...]

    def combine(self, outputs: Sequence[Tensor], *, step_index: int, num_steps: int) -> Tensor: ...


def _check_weight(w: float, name: str, where: str) -> float:
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w):
        raise ConfigError(f"{where}: {name} must be a finite number, got {w!r}")
    return float(w)


def _check_ramp(ramp: float | None, where: str) -> float | None:
    if ramp is None:
        return None
    if isinstance(ramp, bool) or not isinstance(ramp, (int, float)) or not 0 < ramp <= 1:
        raise ConfigError(f"{where}: ramp must be None or a fraction in (0, 1], got {ramp!r}")
    return float(ramp)


def guidance_weight(weight: float, *, step_index: int, num_steps: int, ramp: float | None = None) -> float:
    """The guidance weight at step ``step_index`` of ``num_steps``: w·min(k/(ramp·(n−1)), 1), or w without ramp.

    Raises:
        ConfigError: step index outside 0 … n−1 or a bad ramp.
    """
    if not 0 <= step_index < num_steps:
        raise ConfigError(f"guidance_weight: step_index must be in 0 … {num_steps - 1}, got {step_index!r}")
    ramp = _check_ramp(ramp, "guidance_weight")
    if ramp is None or num_steps == 1:
        return float(weight)
    return float(weight) * min(step_index / (ramp * (num_steps - 1)), 1.0)


def _check_same_shape(tensors: Sequence[Tensor], where: str) -> None:
    shapes = {tuple(t.shape) for t in tensors}
    if len(shapes) != 1:
        raise ConfigError(f"{where}: branch predictions must share one shape, got {sorted(shapes)}")


def separated_guidance(u: Tensor, p: Tensor, pm: Tensor, *, gw1: float | Tensor = 1.75,
                       gw2: float | Tensor = 1.0) -> Tensor:
    """Strong–weak condition separation: u + gw1·(p − u) + gw2·(pm − p) (dancecamera3d.md §5.4).

    Args:
        u: prediction with both conditions dropped.
        p: prediction with only the strong (first) condition.
        pm: prediction with both conditions.
        gw1: weight of the strong condition (a number, or a tensor broadcastable to ``u``: per-row weights).
        gw2: weight of the weak condition on top of the strong one (likewise).

    Raises:
        ConfigError: shapes differ or weights not finite.
    """
    _check_same_shape((u, p, pm), "separated_guidance")

    def weight(w: float | Tensor, name: str) -> float | Tensor:
        if isinstance(w, Tensor):
            if not bool(torch.isfinite(w).all()):
                raise ConfigError(f"separated_guidance: {name} must be finite")
            return w.to(u.dtype)
        return _check_weight(w, name, "separated_guidance")

    w1, w2 = weight(gw1, "gw1"), weight(gw2, "gw2")
    return u + w1 * (p - u) + w2 * (pm - p)


def classifier_free_guidance(u: Tensor, c: Tensor, *, scale: float) -> Tensor:
    """Plain classifier-free guidance u + scale·(c − u).

    Raises:
        ConfigError: shapes differ or the scale is not finite.
    """
    _check_same_shape((u, c), "classifier_free_guidance")
    scale = _check_weight(scale, "scale", "classifier_free_guidance")
    return u + scale * (c - u)


def _check_names(names: Sequence[str], where: str) -> tuple[str, ...]:
    names = tuple(names)
    if not names or any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(names):
        raise ConfigError(f"{where}: condition names must be distinct non-empty strings, got {names!r}")
    return names


@dataclass(frozen=True)
class SeparatedGuidance:
    """Strong–weak separated guidance over two named conditions, with an optional weight ramp.

    Attributes:
        strong: name of the first condition (gw1), e.g. ``"dance"``.
        weak: name of the second condition (gw2), e.g. ``"music"``.
        gw1: strong weight (1.75 in the release).
        gw2: weak weight (1 in the release).
        ramp: None for constant weights, or the fraction of steps over which both weights rise
            linearly from 0 (0.5 in the reference's long mode).

    Raises:
        ConfigError: equal/empty names, non-finite weights or a bad ramp.
    """

    strong: str = "dance"
    weak: str = "music"
    gw1: float = 1.75
    gw2: float = 1.0
    ramp: float | None = None

    def __post_init__(self) -> None:
        _check_names((self.strong, self.weak), "SeparatedGuidance")
        _check_weight(self.gw1, "gw1", "SeparatedGuidance")
        _check_weight(self.gw2, "gw2", "SeparatedGuidance")
        _check_ramp(self.ramp, "SeparatedGuidance")

    @property
    def branches(self) -> tuple[Branch, ...]:
        """(u, p, pm): both dropped, weak dropped, none dropped."""
        return (
            Branch("u", frozenset({self.strong, self.weak})),
            Branch("p", frozenset({self.weak})),
            Branch("pm", frozenset()),
        )

    def combine(self, outputs: Sequence[Tensor], *, step_index: int, num_steps: int) -> Tensor:
        """u + gw1(k)·(p − u) + gw2(k)·(pm − p) for the predictions (u, p, pm) at step k."""
        if len(outputs) != 3:
            raise ConfigError(
                f"SeparatedGuidance.combine: expected 3 branch predictions (u, p, pm), got {len(outputs)}"
            )
        w1 = guidance_weight(self.gw1, step_index=step_index, num_steps=num_steps, ramp=self.ramp)
        w2 = guidance_weight(self.gw2, step_index=step_index, num_steps=num_steps, ramp=self.ramp)
        return separated_guidance(*outputs, gw1=w1, gw2=w2)


@dataclass(frozen=True)
class ClassifierFreeGuidance:
    """Single-weight classifier-free guidance: all ``conditions`` dropped together in the unconditional branch.

    Attributes:
        conditions: names dropped in the unconditional branch (e.g. ``("music", "genre")``).
        scale: guidance weight w (1 = conditional prediction only).
        ramp: optional ramp fraction (see :func:`guidance_weight`).

    Raises:
        ConfigError: bad names, non-finite scale or a bad ramp.
    """

    conditions: tuple[str, ...] = ("music",)
    scale: float = 2.0
    ramp: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "conditions", _check_names(self.conditions, "ClassifierFreeGuidance"))
        _check_weight(self.scale, "scale", "ClassifierFreeGuidance")
        _check_ramp(self.ramp, "ClassifierFreeGuidance")

    @property
    def branches(self) -> tuple[Branch, ...]:
        """(u, c): all named conditions dropped, none dropped."""
        return (Branch("u", frozenset(self.conditions)), Branch("cond", frozenset()))

    def combine(self, outputs: Sequence[Tensor], *, step_index: int, num_steps: int) -> Tensor:
        """u + w(k)·(c − u) for the predictions (u, c) at step k."""
        if len(outputs) != 2:
            raise ConfigError(
                f"ClassifierFreeGuidance.combine: expected 2 branch predictions (u, cond), got {len(outputs)}"
            )
        w = guidance_weight(self.scale, step_index=step_index, num_steps=num_steps, ramp=self.ramp)
        return classifier_free_guidance(outputs[0], outputs[1], scale=w)


def condition_keep_masks(
    batch: int,
    drop_prob: Mapping[str, float],
    *,
    generator: torch.Generator | None,
    device: torch.device | str | None = None,
) -> dict[str, Tensor]:
    """Training-time condition dropout: keep[name] ~ Bernoulli(1 − p) per sample, independent per condition.

    Draws one ``torch.rand(batch)`` per condition from ``generator`` (on the generator's device), in
    the order of ``drop_prob``. ``p = 1`` drops all rows, ``p = 0`` none. The reference uses 0.25 for
    the dance and 0.25 for the music (both dropped with probability 1/16).

    Args:
        batch: B.
        drop_prob: condition name → dropout probability in [0, 1].
        generator: source of randomness.
        device: device of the returned masks (default: the generator's).

    Returns:
        name → ``(B,)`` bool tensor, True = keep.

    Raises:
        ConfigError: batch < 1 or a probability outside [0, 1].
    """
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigError(f"condition_keep_masks: batch must be a positive int, got {batch!r}")
    gen_device = generator.device if generator is not None else torch.device("cpu")
    out = {}
    for name, p in drop_prob.items():
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0 <= p <= 1:
            raise ConfigError(f"condition_keep_masks: drop probability of {name!r} must be in [0, 1], got {p!r}")
        u = torch.rand(batch, generator=generator, device=gen_device)
        out[name] = (u < 1 - p).to(device if device is not None else gen_device)
    return out


def tile_batch(x: Tensor, num_rows: int) -> Tensor:
    """Repeats a ``(B, ...)`` condition tensor to ``(N, ...)`` rows in the loop's branch-major layout (N = K·B).

    Raises:
        ConfigError: ``num_rows`` is not a positive multiple of B.
    """
    b = x.shape[0]
    if num_rows < b or num_rows % b:
        raise ConfigError(f"tile_batch: num_rows {num_rows} must be a positive multiple of the batch {b}")
    return x.repeat(num_rows // b, *([1] * (x.ndim - 1)))


class InpaintConstraint(Protocol):
    """Applied by the loop after every step that lands on a timestep ≥ 0, and once at the end."""

    def apply(self, x: Tensor, t: int, *, schedule: NoiseSchedule, generator: torch.Generator | None) -> Tensor: ...

    def finalize(self, x: Tensor) -> Tensor: ...


class KnownSamples:
    """Replaces the masked part of the sample by the known value, noised to the current level.

    After a step that lands on timestep t: x ← where(mask, √ᾱ_t·v + √(1−ᾱ_t)·z, x) with fresh z from
    the generator; at the end x ← where(mask, v, x), so the known part is exact (EDGE's DDPM
    ``inpaint_loop`` does not re-impose it on the final step; we do).

    Args:
        value: the known samples, shape of the whole sample (entries outside the mask are ignored).
        mask: bool (or 0/1) tensor broadcastable to ``value``; True = known.

    Raises:
        ConfigError: mask not broadcastable, or not boolean / 0–1.
    """

    def __init__(self, value: Tensor, mask: Tensor) -> None:
        if mask.dtype != torch.bool:
            if not ((mask == 0) | (mask == 1)).all():
                raise ConfigError("KnownSamples: mask must be boolean or contain only 0 and 1")
            mask = mask.bool()
        try:
            mask = torch.broadcast_to(mask, value.shape)
        except RuntimeError:
            raise ConfigError(
                f"KnownSamples: mask of shape {tuple(mask.shape)} does not broadcast to value {tuple(value.shape)}"
            ) from None
        self.value = value
        self.mask = mask

    def _check(self, x: Tensor) -> None:
        if x.shape != self.value.shape:
            raise ConfigError(
                f"KnownSamples: sample shape {tuple(x.shape)} differs from value {tuple(self.value.shape)}"
            )

    def apply(self, x: Tensor, t: int, *, schedule: NoiseSchedule, generator: torch.Generator | None) -> Tensor:
        self._check(x)
        gen_device = generator.device if generator is not None else x.device
        z = torch.randn(tuple(x.shape), generator=generator, device=gen_device, dtype=x.dtype).to(x.device)
        value = self.value.to(device=x.device, dtype=x.dtype)
        t_vec = torch.full((x.shape[0],), int(t), dtype=torch.long)
        noisy = schedule.add_noise(value, z, t_vec)
        return torch.where(self.mask.to(x.device), noisy, x)

    def finalize(self, x: Tensor) -> Tensor:
        self._check(x)
        return torch.where(self.mask.to(x.device), self.value.to(device=x.device, dtype=x.dtype), x)


class WindowOverlap:
    """EDGE / DanceCamera3D long-mode in-painting of overlapping windows (dancecamera3d.md §5.5).

    The batch holds consecutive windows of one sequence (window i+1 starts ``length − overlap``
    frames after window i). After every step landing on t ≥ 0: x[i+1, :overlap] ← x[i, −overlap:]
    along ``dim`` (window 0's head and the last window's tail stay free). The final x̂₀ is left
    alone (``finalize`` is the identity); the overlaps are cross-faded afterwards by the caller.

    Args:
        overlap: frames shared by consecutive windows (75 for 150-frame windows with a 75-frame hop).
        dim: the time axis of the samples (1 for ``(B, T, C)``); the batch axis is 0.

    Raises:
        ConfigError: overlap < 1, dim < 1, or (on use) overlap not shorter than the window.
    """

    def __init__(self, overlap: int, *, dim: int = 1) -> None:
        if isinstance(overlap, bool) or not isinstance(overlap, int) or overlap < 1:
            raise ConfigError(f"WindowOverlap: overlap must be a positive int, got {overlap!r}")
        if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
            raise ConfigError(f"WindowOverlap: dim must be an int >= 1 (0 is the window axis), got {dim!r}")
        self.overlap = overlap
        self.dim = dim

    def apply(self, x: Tensor, t: int, *, schedule: NoiseSchedule, generator: torch.Generator | None) -> Tensor:
        if x.ndim <= self.dim:
            raise ConfigError(f"WindowOverlap: sample of shape {tuple(x.shape)} has no dim {self.dim}")
        length = x.shape[self.dim]
        if self.overlap >= length:
            raise ConfigError(
                f"WindowOverlap: overlap {self.overlap} must be shorter than the window ({length} frames)"
            )
        if x.shape[0] < 2:
            return x
        out = x.clone()
        head = out.narrow(self.dim, 0, self.overlap)
        head[1:] = x.narrow(self.dim, length - self.overlap, self.overlap)[:-1]
        return out

    def finalize(self, x: Tensor) -> Tensor:
        return x
