"""Exponential moving average of a model's parameters (spec dancecamera3d.md §5.3: decay 0.9999, every step).

After each optimizer step, every floating-point parameter θ of the model updates its shadow s as

    s ← d·s + (1 − d)·θ      (computed as ``s.lerp_(θ, 1 − d)``)

with ``d = decay`` (or ``min(decay, (1 + n)/(10 + n))`` after n updates with ``warmup=True``). The
shadow starts as a copy of the parameters. Buffers are not averaged: :meth:`ParameterEMA.model_state_dict`
takes them from the model. The state is plain tensors and numbers (:meth:`ParameterEMA.state_dict`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError

__all__ = ["ParameterEMA", "ema_update_"]


def _check_decay(decay: float) -> float:
    if not (isinstance(decay, int | float) and not isinstance(decay, bool) and math.isfinite(decay)
            and 0.0 <= decay <= 1.0):
        raise ConfigError(f"ParameterEMA: decay must be a number in [0, 1], got {decay!r}")
    return float(decay)


class ParameterEMA:
    """EMA shadow of ``model``'s floating-point parameters (module docstring).

    Args:
        model: the (unwrapped) module whose ``named_parameters()`` are tracked; the shadow lives on
            their devices, in float32 or the parameter's dtype if wider.
        decay: d in [0, 1] (1 freezes the shadow, 0 copies the parameters).
        warmup: use ``min(decay, (1 + n)/(10 + n))``.

    Attributes:
        shadow: parameter name → averaged tensor.
        num_updates: updates so far.
    """

    def __init__(self, model: nn.Module, *, decay: float = 0.9999, warmup: bool = False) -> None:
        if not isinstance(model, nn.Module):
            raise ConfigError(f"ParameterEMA needs an nn.Module, got {type(model).__name__}")
        self.decay = _check_decay(decay)
        self.warmup = bool(warmup)
        self.num_updates = 0
        self.shadow: dict[str, Tensor] = {}
        for name, p in model.named_parameters():
            if p.is_floating_point():
                dtype = torch.promote_types(p.dtype, torch.float32)
                self.shadow[name] = p.detach().to(dtype=dtype, copy=True)
        if not self.shadow:
            raise ConfigError("ParameterEMA: the model has no floating-point parameters")

    def current_decay(self) -> float:
        """The decay the next :meth:`update` uses."""
        if self.warmup:
            n = self.num_updates
            return min(self.decay, (1.0 + n) / (10.0 + n))
        return self.decay

    def _params(self, model: nn.Module) -> list[tuple[Tensor, Tensor]]:
        params = dict(model.named_parameters())
        missing = [k for k in self.shadow if k not in params]
        if missing:
            raise ConfigError(f"ParameterEMA: the model lacks tracked parameters {missing[:3]}")
        return [(self.shadow[k], params[k]) for k in self.shadow]

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        """One EMA step towards ``model``'s current parameters."""
        w = 1.0 - self.current_decay()
        pairs = self._params(model)
        shadows = [s for s, _ in pairs]
        values = [p.detach().to(s.dtype) for s, p in pairs]
        if w == 1.0:
            torch._foreach_copy_(shadows, values)
        elif w != 0.0:
            torch._foreach_lerp_(shadows, values, w)
        self.num_updates += 1

    @torch.no_grad()
    def copy_to(self, model: nn.Module) -> None:
        """Write the shadow into ``model``'s parameters (in their dtype)."""
        for s, p in self._params(model):
            p.copy_(s.to(p.dtype))

    @contextlib.contextmanager
    def swapped(self, model: nn.Module) -> Iterator[nn.Module]:
        """Within the block, ``model`` holds the EMA weights; its own weights are restored afterwards."""
        backup = {k: p.detach().clone() for k, p in model.named_parameters() if k in self.shadow}
        self.copy_to(model)
        try:
            yield model
        finally:
            with torch.no_grad():
                for k, p in model.named_parameters():
                    if k in backup:
                        p.copy_(backup[k])

    def model_state_dict(self, model: nn.Module) -> dict[str, Tensor]:
        """``model.state_dict()`` with every tracked parameter replaced by its shadow (detached, on the CPU,
        in the parameter's dtype): the weights of the averaged model."""
        state = {k: v.detach() for k, v in model.state_dict().items()}
        for k, s in self.shadow.items():
            if k in state:
                state[k] = s.to(state[k].dtype)
        return {k: v.to("cpu").contiguous() for k, v in state.items()}

    def to(self, device: torch.device | str) -> ParameterEMA:
        """Move the shadow to ``device`` (in place); returns self."""
        self.shadow = {k: v.to(device) for k, v in self.shadow.items()}
        return self

    def state_dict(self) -> dict[str, Any]:
        """``{"decay", "warmup", "num_updates", "shadow": {name: tensor}}`` (CPU tensors, plain numbers)."""
        return {"decay": self.decay, "warmup": self.warmup, "num_updates": self.num_updates,
                "shadow": {k: v.detach().to("cpu").clone() for k, v in self.shadow.items()}}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output (the shadow goes to the devices of the current one).

        Raises:
            FormatError: missing keys, other parameter names, or other shapes.
        """
        if not isinstance(state, Mapping) or not {"num_updates", "shadow"} <= set(state):
            raise FormatError("ParameterEMA.load_state_dict: expected a mapping with 'num_updates' and 'shadow'")
        shadow = state["shadow"]
        if set(shadow) != set(self.shadow):
            extra, lack = sorted(set(shadow) - set(self.shadow)), sorted(set(self.shadow) - set(shadow))
            raise FormatError(f"ParameterEMA.load_state_dict: parameter names differ (unexpected {extra[:3]}, "
                              f"missing {lack[:3]})")
        for k, v in shadow.items():
            if tuple(v.shape) != tuple(self.shadow[k].shape):
                raise FormatError(f"ParameterEMA.load_state_dict: {k} has shape {tuple(v.shape)}, "
                                  f"the model needs {tuple(self.shadow[k].shape)}")
        if "decay" in state:
            self.decay = _check_decay(state["decay"])
        if "warmup" in state:
            self.warmup = bool(state["warmup"])
        self.num_updates = int(state["num_updates"])
        self.shadow = {k: shadow[k].to(device=self.shadow[k].device, dtype=self.shadow[k].dtype).clone()
                       for k in self.shadow}


@torch.no_grad()
def ema_update_(target: nn.Module, source: nn.Module, decay: float) -> None:
    """θ_target ← decay·θ_target + (1 − decay)·θ_source, parameter by parameter (e.g. a consistency
    distillation's target network θ⁻).

    Raises:
        ConfigError: a decay outside [0, 1], or modules whose parameters differ in number.
    """
    mu = _check_decay(decay)
    pairs = list(zip(target.parameters(), source.parameters(), strict=False))
    if len(pairs) != sum(1 for _ in target.parameters()) or len(pairs) != sum(1 for _ in source.parameters()):
        raise ConfigError("ema_update_: the target and the source have different parameters")
    for pt, ps in pairs:
        pt.mul_(mu).add_(ps.detach(), alpha=1.0 - mu)
