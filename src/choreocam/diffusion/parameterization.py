"""Conversions between the ε, x₀ and v parameterizations, and the training target of each.

With a = ᾱ_t (the schedule's ``alphas_cumprod[t]``) and x_t = √a·x₀ + √(1−a)·ε:

* ε → x₀: x₀ = (x_t − √(1−a)·ε)/√a          (Ho et al. 2020, eq. 15)
* x₀ → ε: ε = (x_t − √a·x₀)/√(1−a)           (written (√(1/a)·x_t − x₀)/√(1/a − 1) in the reference)
* v = √a·ε − √(1−a)·x₀; x₀ = √a·x_t − √(1−a)·v; ε = √(1−a)·x_t + √a·v   (Salimans & Ho 2022)

Names: ``"eps"`` (diffusers ``"epsilon"``), ``"x0"`` (diffusers ``"sample"``), ``"v"`` (diffusers
``"v_prediction"``). ``a`` is a tensor broadcastable to the samples (samplers pass float64-built
values cast to the sample dtype).
"""

from __future__ import annotations

from typing import Literal

from torch import Tensor

from choreocam.core.errors import ConfigError

__all__ = [
    "DIFFUSERS_PREDICTION",
    "PREDICTIONS",
    "Prediction",
    "check_prediction",
    "eps_from_x0",
    "split_prediction",
    "training_target",
    "v_from_x0_eps",
    "x0_from_eps",
]

Prediction = Literal["eps", "x0", "v"]
PREDICTIONS: tuple[str, ...] = ("eps", "x0", "v")
#: our prediction name → diffusers' ``prediction_type``.
DIFFUSERS_PREDICTION = {"eps": "epsilon", "x0": "sample", "v": "v_prediction"}


def check_prediction(prediction: str, where: str) -> str:
    """Returns ``prediction`` if it is one of ``"eps"``, ``"x0"``, ``"v"``; raises ConfigError otherwise."""
    if prediction not in PREDICTIONS:
        raise ConfigError(f"{where}: prediction must be one of {list(PREDICTIONS)}, got {prediction!r}")
    return prediction


def x0_from_eps(x_t: Tensor, eps: Tensor, alpha_bar: Tensor) -> Tensor:
    """x₀ = (x_t − √(1−ᾱ)·ε)/√ᾱ."""
    return (x_t - (1 - alpha_bar).sqrt() * eps) / alpha_bar.sqrt()


def eps_from_x0(x_t: Tensor, x0: Tensor, alpha_bar: Tensor) -> Tensor:
    """ε = (x_t − √ᾱ·x₀)/√(1−ᾱ)."""
    return (x_t - alpha_bar.sqrt() * x0) / (1 - alpha_bar).sqrt()


def v_from_x0_eps(x0: Tensor, eps: Tensor, alpha_bar: Tensor) -> Tensor:
    """v = √ᾱ·ε − √(1−ᾱ)·x₀."""
    return alpha_bar.sqrt() * eps - (1 - alpha_bar).sqrt() * x0


def split_prediction(
    model_output: Tensor, x_t: Tensor, alpha_bar: Tensor, *, prediction: Prediction
) -> tuple[Tensor, Tensor]:
    """Turns a model output of any parameterization into the pair (x̂₀, ε̂).

    Args:
        model_output: the network output, shape of ``x_t``.
        x_t: the noisy sample it was computed from.
        alpha_bar: ᾱ_t broadcastable to ``x_t``.
        prediction: ``"eps"``, ``"x0"`` or ``"v"``.

    Returns:
        (x̂₀, ε̂), both shaped like ``x_t``.

    Raises:
        ConfigError: unknown prediction type or shape mismatch.
    """
    check_prediction(prediction, "split_prediction")
    if model_output.shape != x_t.shape:
        raise ConfigError(
            f"split_prediction: model output {tuple(model_output.shape)} must have the shape of x_t {tuple(x_t.shape)}"
        )
    if prediction == "eps":
        return x0_from_eps(x_t, model_output, alpha_bar), model_output
    if prediction == "x0":
        return model_output, eps_from_x0(x_t, model_output, alpha_bar)
    a, s = alpha_bar.sqrt(), (1 - alpha_bar).sqrt()
    return a * x_t - s * model_output, s * x_t + a * model_output


def training_target(x0: Tensor, noise: Tensor, alpha_bar: Tensor, *, prediction: Prediction) -> Tensor:
    """What a network of the given parameterization is trained to output for x_t = √ᾱ·x₀ + √(1−ᾱ)·ε.

    Args:
        x0: clean samples.
        noise: ε used to make x_t.
        alpha_bar: ᾱ_t broadcastable to ``x0`` (unused for ``"eps"`` and ``"x0"``).
        prediction: ``"eps"`` → ε, ``"x0"`` → x₀, ``"v"`` → √ᾱ·ε − √(1−ᾱ)·x₀.

    Raises:
        ConfigError: unknown prediction type or shape mismatch.
    """
    check_prediction(prediction, "training_target")
    if x0.shape != noise.shape:
        raise ConfigError(f"training_target: x0 {tuple(x0.shape)} and noise {tuple(noise.shape)} must have one shape")
    if prediction == "eps":
        return noise
    if prediction == "x0":
        return x0
    return v_from_x0_eps(x0, noise, alpha_bar)
