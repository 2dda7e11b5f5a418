"""The visible, unrolled sampling loop and the denoiser protocol it drives.

Models predict, samplers schedule, and the loop stays visible (ARCHITECTURE.md rule 9). :func:`sample`
is the whole reverse process: draw x_T, then for every timestep of the sampler ask the denoiser for a
prediction (all guidance branches in ONE batched forward), combine the branches, let the sampler step,
and apply the in-painting constraint.

The denoiser protocol (stable; models implement it)
----------------------------------------------------
A denoiser is any object with two methods::

    class Denoiser(Protocol):
        def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> Any: ...
        def __call__(self, x_t: Tensor, t: Tensor, cache: Any) -> Tensor: ...

``encode(conditions, keep) -> cache`` computes everything that depends on the conditions only
(condition encoders, null-embedding substitution, fusions, pooled vectors). :func:`sample` calls it
ONCE per call (not once per step), and the returned ``cache`` is handed unchanged to every step.

* ``conditions``: the caller's condition tensors by name (e.g. ``{"dance": (B, T, 180),
  "music": (B, T, 35)}``), each with the sample batch ``B`` on dim 0. Each is passed once, NOT
  repeated per guidance branch, so an encoder can run on ``B`` rows only.
* ``keep``: one boolean tensor of shape ``(N,)`` per key of ``conditions`` (the same keys),
  ``N = K * B`` for ``K`` guidance branches, laid out **branch-major**: row ``k * B + b`` is branch
  ``k`` of sample ``b``. ``keep[name][r]`` False means "replace condition ``name`` by the model's
  null embedding in row ``r``". Without guidance ``K = 1`` and every entry is True. The model
  finds ``K`` as ``N // B``; :func:`choreocam.diffusion.guidance.tile_batch` repeats a ``(B, ...)``
  tensor to ``(N, ...)`` in this layout.
* ``cache``: anything (a tensor, a dataclass, a dict); the loop never looks inside it. It must
  describe all ``N`` rows.

``__call__(x_t, t, cache) -> prediction`` is the per-step, time-dependent part.

* ``x_t``: ``(N, ...)`` noisy samples, the ``K`` branches stacked branch-major like ``keep``.
* ``t``: ``(N,)`` int64 timesteps, tensor indices in ``0 … T-1`` of the noise schedule.
* returns the model's raw prediction, shape of ``x_t``, in the model's own parameterization (x₀ for
  the DanceCamera3D denoiser, ε for EnchantDance); the sampler is told which (``prediction=``).

Training uses the same two calls with ``K = 1``: ``keep`` comes from
:func:`choreocam.diffusion.guidance.condition_keep_masks` (condition dropout), then
``model(x_t, t, model.encode(conditions, keep))``. One code path, so inference cannot drift from
training.

Conditions the guidance does not name are always kept. ``conditions`` may be empty (an
unconditional model); ``keep`` is then empty too.

:class:`FunctionDenoiser` turns a plain function ``fn(x_t, t, conditions, keep)`` into a denoiser (it
recomputes everything per step) for tests and simple models.

Reference behaviour kept (dancecamera3d.md §5.5, §7.1): x_T ~ N(0, I) from ``generator``; the
guidance weights may ramp with the step index; in-painting constraints are applied after every
step whose target timestep is ≥ 0 and :meth:`~choreocam.diffusion.guidance.InpaintConstraint.finalize`
runs once on the final sample.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor

from choreocam.core.errors import ConfigError
from choreocam.diffusion.guidance import Branch, Guidance, InpaintConstraint
from choreocam.diffusion.parameterization import eps_from_x0, split_prediction, v_from_x0_eps
from choreocam.diffusion.samplers import Sampler, StepOutput

__all__ = ["Denoiser", "FunctionDenoiser", "StepInfo", "sample"]


@runtime_checkable
class Denoiser(Protocol):
    """The two-method denoiser protocol of this module's docstring."""

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> Any:
        """Condition-only computation for ``N = K·B`` branch-major rows; called once per :func:`sample`."""
        ...

    def __call__(self, x_t: Tensor, t: Tensor, cache: Any) -> Tensor:
        """The prediction for ``x_t`` (N, ...) at integer timesteps ``t`` (N,)."""
        ...


@dataclass(frozen=True)
class _FunctionCache:
    conditions: Mapping[str, Tensor]
    keep: Mapping[str, Tensor]


class FunctionDenoiser:
    """Adapts ``fn(x_t, t, conditions, keep) -> prediction`` to the :class:`Denoiser` protocol.

    ``encode`` only stores its arguments; ``fn`` receives ``conditions`` with ``B`` rows and ``keep``
    with ``N`` rows exactly as :meth:`Denoiser.encode` would, and does all its work per step.

    Args:
        fn: the prediction function.
    """

    def __init__(self, fn: Callable[[Tensor, Tensor, Mapping[str, Tensor], Mapping[str, Tensor]], Tensor]) -> None:
        if not callable(fn):
            raise ConfigError(f"FunctionDenoiser: fn must be callable, got {type(fn).__name__}")
        self.fn = fn

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> _FunctionCache:
        return _FunctionCache(conditions, keep)

    def __call__(self, x_t: Tensor, t: Tensor, cache: _FunctionCache) -> Tensor:
        return self.fn(x_t, t, cache.conditions, cache.keep)


@dataclass(frozen=True)
class StepInfo:
    """What a ``callback`` sees after each step.

    Attributes:
        index: step index ``k`` in ``0 … num_steps-1``.
        num_steps: number of steps of this call.
        t: timestep the prediction was made at.
        t_prev: timestep the sample now sits at (``-1`` after the final step: the sample is x₀).
        output: the sampler's :class:`~choreocam.diffusion.samplers.StepOutput` (after in-painting).
    """

    index: int
    num_steps: int
    t: int
    t_prev: int
    output: StepOutput


def _batch_size(conditions: Mapping[str, Tensor], shape: tuple[int, ...]) -> int:
    b = shape[0]
    for name, c in conditions.items():
        if not isinstance(c, Tensor):
            raise ConfigError(f"sample: condition {name!r} must be a torch.Tensor, got {type(c).__name__}")
        if c.ndim == 0 or c.shape[0] != b:
            raise ConfigError(
                f"sample: condition {name!r} has shape {tuple(c.shape)}; expected batch {b} on dim 0 "
                f"(the batch of shape {shape})"
            )
    return b


def _keep_masks(
    conditions: Mapping[str, Tensor], branches: tuple[Branch, ...], batch: int, device: torch.device
) -> dict[str, Tensor]:
    keep = {}
    for name in conditions:
        rows = [torch.full((batch,), name not in br.drop, dtype=torch.bool, device=device) for br in branches]
        keep[name] = torch.cat(rows)
    return keep


def _projected(model_output: Tensor, x_t: Tensor, t: int, k: int, sampler: Sampler,
               project: Callable[[Tensor, int, int], Tensor]) -> Tensor:
    """The model output whose x̂₀ is ``project(x̂₀)``, in the sampler's parameterization (ε re-derived from x_t)."""
    prediction = getattr(sampler, "prediction", None)
    schedule = getattr(sampler, "schedule", None)
    if prediction is None or schedule is None:
        raise ConfigError("sample: project_x0 needs a sampler with .prediction and .schedule")
    a = schedule.alphas_cumprod[int(t)].to(dtype=x_t.dtype, device=x_t.device)
    x0, _ = split_prediction(model_output, x_t, a, prediction=prediction)
    x0p = project(x0, k, int(t))
    if not isinstance(x0p, Tensor) or x0p.shape != x0.shape:
        raise ConfigError(f"sample: project_x0 must return a tensor of shape {tuple(x0.shape)}")
    if x0p is x0:
        return model_output
    if prediction == "x0":
        return x0p
    eps = eps_from_x0(x_t, x0p, a)
    return eps if prediction == "eps" else v_from_x0_eps(x0p, eps, a)


def sample(
    denoise_fn: Denoiser,
    sampler: Sampler,
    shape: tuple[int, ...],
    *,
    generator: torch.Generator | None,
    conditions: Mapping[str, Tensor] | None = None,
    guidance: Guidance | None = None,
    inpaint: InpaintConstraint | None = None,
    callback: Callable[[StepInfo], None] | None = None,
    condition_cache: bool = True,
    batch_branches: bool = True,
    x_T: Tensor | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
    project_x0: Callable[[Tensor, int, int], Tensor] | None = None,
) -> Tensor:
    """Runs the reverse diffusion process and returns the clean samples x₀.

    Args:
        denoise_fn: a :class:`Denoiser` (``encode`` + ``__call__``, see the module docstring).
        sampler: a sampler whose ``set_timesteps`` has been called (``sampler.timesteps`` descending).
        shape: sample shape, batch first, e.g. ``(B, 150, 8)``.
        generator: the only source of randomness (initial noise, stochastic steps, re-noised
            in-painting values). ``None`` uses torch's global generator; pass one for reproducibility.
        conditions: condition tensors by name, batch ``B`` on dim 0 (see the protocol).
        guidance: a :class:`~choreocam.diffusion.guidance.Guidance` (``SeparatedGuidance``,
            ``ClassifierFreeGuidance``); ``None`` runs one branch with every condition kept.
        inpaint: a constraint applied after every step (``KnownSamples``, ``WindowOverlap``).
        callback: called with a :class:`StepInfo` after every step.
        condition_cache: if True (default) ``encode`` runs once per call; False re-encodes at every
            step (the naive reference behaviour; same result, for benchmarks and tests).
        batch_branches: if True (default) the ``K`` guidance branches run as ONE forward of ``K·B``
            rows; False runs ``K`` forwards of ``B`` rows (each with its own ``encode``).
        x_T: initial noise of ``shape``; drawn from ``generator`` when omitted.
        dtype: dtype of the drawn noise (ignored when ``x_T`` is given).
        device: device of the drawn noise (ignored when ``x_T`` is given).
        project_x0: ``project_x0(x0_hat, step_index, t) -> x0'`` applied to the guided clean-sample estimate
            before every sampler step (the sampler then steps from x0' and the ε it implies for ``x_t``).
            Constraints that live outside the sample space go here, e.g. the overlap of latent windows, which
            is only defined after decoding (choreocam.pipelines.dance). It needs ``sampler.prediction`` and
            ``sampler.schedule``; return the input unchanged to skip a step.

    Returns:
        ``(shape)`` tensor: the final sample (the sampler's last x₀ estimate, with ``inpaint.finalize``).

    Raises:
        ConfigError: bad shape, conditions not matching the batch, guidance naming a missing
            condition, sampler without timesteps, or ``x_T`` of the wrong shape.
    """
    if not isinstance(shape, (tuple, list)) or len(shape) < 1 or any(int(s) <= 0 for s in shape):
        raise ConfigError(f"sample: shape must be a non-empty tuple of positive ints, got {shape!r}")
    shape = tuple(int(s) for s in shape)
    if not isinstance(denoise_fn, Denoiser):
        raise ConfigError(
            f"sample: denoise_fn must implement encode(conditions, keep) and __call__(x_t, t, cache); got "
            f"{type(denoise_fn).__name__} (wrap a plain function with FunctionDenoiser)"
        )
    timesteps = tuple(getattr(sampler, "timesteps", ()) or ())
    if not timesteps:
        raise ConfigError("sample: sampler has no timesteps; call sampler.set_timesteps(num_steps) first")
    conditions = dict(conditions or {})
    batch = _batch_size(conditions, shape)
    branches: tuple[Branch, ...] = guidance.branches if guidance is not None else (Branch("cond", frozenset()),)
    for br in branches:
        missing = sorted(br.drop - set(conditions))
        if missing:
            raise ConfigError(
                f"sample: guidance drops condition(s) {missing} in branch {br.name!r}, but conditions has only "
                f"{sorted(conditions)}"
            )
    if x_T is None:
        gen_device = generator.device if generator is not None else device  # drawn where the generator lives
        x = torch.randn(shape, generator=generator, dtype=dtype, device=gen_device).to(device)
    else:
        if tuple(x_T.shape) != shape:
            raise ConfigError(f"sample: x_T has shape {tuple(x_T.shape)}, expected {shape}")
        x = x_T
    n_branch = len(branches)
    num_steps = len(timesteps)

    def encode_all() -> list[Any]:
        if batch_branches:
            return [denoise_fn.encode(conditions, _keep_masks(conditions, branches, batch, x.device))]
        return [denoise_fn.encode(conditions, _keep_masks(conditions, (br,), batch, x.device)) for br in branches]

    caches = encode_all() if condition_cache else None
    out: StepOutput | None = None
    for k, t in enumerate(timesteps):
        if not condition_cache:
            caches = encode_all()
        assert caches is not None  # noqa: S101 - internal invariant, not an input check
        if batch_branches:
            x_in = x.repeat(n_branch, *([1] * (x.ndim - 1))) if n_branch > 1 else x
            t_in = torch.full((n_branch * batch,), t, dtype=torch.long, device=x.device)
            pred_all = denoise_fn(x_in, t_in, caches[0])
            preds = list(pred_all.split(batch, dim=0))
        else:
            t_in = torch.full((batch,), t, dtype=torch.long, device=x.device)
            preds = [denoise_fn(x, t_in, c) for c in caches]
        model_output = guidance.combine(preds, step_index=k, num_steps=num_steps) if guidance else preds[0]
        if project_x0 is not None:
            model_output = _projected(model_output, x, t, k, sampler, project_x0)
        out = sampler.step(model_output, t, x, generator=generator)
        t_prev = sampler.previous_timestep(t)
        x = out.prev_sample
        if inpaint is not None and t_prev >= 0:
            x = inpaint.apply(x, t_prev, schedule=sampler.schedule, generator=generator)
            out = StepOutput(prev_sample=x, pred_x0=out.pred_x0)
        if callback is not None:
            callback(StepInfo(index=k, num_steps=num_steps, t=t, t_prev=t_prev, output=out))
    if inpaint is not None:
        x = inpaint.finalize(x)
    return x
