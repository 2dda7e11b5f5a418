"""Schedules and parameterizations: known answers, diffusers parity, round trips, bad inputs."""

from __future__ import annotations

import math

import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.diffusion.parameterization import (
    eps_from_x0,
    split_prediction,
    training_target,
    v_from_x0_eps,
    x0_from_eps,
)
from choreocam.diffusion.schedules import (
    NoiseSchedule,
    cosine_alpha_bar,
    cosine_betas,
    linear_betas,
    scaled_linear_betas,
)


def test_cosine_alpha_bar_formula_and_reference_values() -> None:
    sched = NoiseSchedule.cosine(1000)
    a = sched.alphas_cumprod
    assert a.dtype == torch.float64 and a.shape == (1000,)
    s = 0.008
    t = torch.arange(1, 1000, dtype=torch.float64)  # no beta is clipped before the last step
    f = torch.cos(((t / 1000 + s) / (1 + s)) * math.pi / 2) ** 2 / math.cos(s / (1 + s) * math.pi / 2) ** 2
    torch.testing.assert_close(a[:-1], f, rtol=1e-12, atol=1e-15)
    assert float(cosine_betas(1000)[-1]) == pytest.approx(0.999)  # the clip is active at t = T
    # dancecamera3d.md §5.3
    assert float(a[0]) == pytest.approx(0.99996, abs=5e-6)
    assert float(a[19]) == pytest.approx(0.99825, abs=5e-6)
    assert float(a[499]) == pytest.approx(0.4938, abs=5e-5)
    assert float(a[999]) == pytest.approx(2.4e-9, rel=0.05)
    assert float(cosine_alpha_bar(torch.tensor(0.0))) == pytest.approx(1.0)
    assert (a[1:] < a[:-1]).all()


def test_scaled_linear_reference_values() -> None:
    a = NoiseSchedule.scaled_linear().alphas_cumprod
    assert float(a[0]) == pytest.approx(0.99915, abs=1e-6)  # dance.md §5.3
    assert float(a[999]) == pytest.approx(0.004660, abs=2e-6)
    assert (a[1:] < a[:-1]).all()
    b = scaled_linear_betas(10, beta_start=0.01, beta_end=0.04)
    assert float(b[0]) == pytest.approx(0.01) and float(b[-1]) == pytest.approx(0.04)
    assert float(b[5]) == pytest.approx((0.1 + 5 / 9 * 0.1) ** 2)


@pytest.mark.parametrize(
    ("ours", "kwargs"),
    [
        (NoiseSchedule.cosine, {"beta_schedule": "squaredcos_cap_v2"}),
        (NoiseSchedule.linear, {"beta_schedule": "linear", "beta_start": 1e-4, "beta_end": 0.02}),
        (NoiseSchedule.scaled_linear, {"beta_schedule": "scaled_linear", "beta_start": 0.00085, "beta_end": 0.012}),
    ],
)
def test_schedules_match_diffusers(ours, kwargs) -> None:
    from diffusers import DDPMScheduler

    ref = DDPMScheduler(num_train_timesteps=1000, **kwargs)
    sched = ours(1000)
    torch.testing.assert_close(sched.betas.float(), ref.betas, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(sched.alphas_cumprod.float(), ref.alphas_cumprod, rtol=2e-4, atol=1e-8)


def test_from_name_and_linear() -> None:
    assert torch.equal(NoiseSchedule.from_name("linear", 50).betas, linear_betas(50))
    with pytest.raises(ConfigError, match="kind must be one of"):
        NoiseSchedule.from_name("sigmoid")


def test_add_noise_formula_identity_at_zero_and_dtype() -> None:
    g = torch.Generator().manual_seed(0)
    sched = NoiseSchedule.cosine()
    x0 = torch.randn(4, 6, 3, generator=g)
    eps = torch.randn(4, 6, 3, generator=g)
    t = torch.tensor([0, 10, 500, 999])
    xt = sched.add_noise(x0, eps, t)
    assert xt.dtype == torch.float32
    a = sched.alphas_cumprod[t].view(-1, 1, 1)
    torch.testing.assert_close(
        xt.double(), a.sqrt() * x0.double() + (1 - a).sqrt() * eps.double(), rtol=1e-6, atol=1e-6
    )
    torch.testing.assert_close(sched.add_noise(x0, eps, 0), x0, atol=0.03, rtol=0)  # √(1-ᾱ[0]) = 0.0064
    from diffusers import DDPMScheduler

    ref = DDPMScheduler(beta_schedule="squaredcos_cap_v2")
    torch.testing.assert_close(xt, ref.add_noise(x0, eps, t), rtol=1e-5, atol=1e-5)
    x64 = sched.add_noise(x0.double(), eps.double(), t)
    assert x64.dtype == torch.float64


def test_snr() -> None:
    sched = NoiseSchedule.cosine()
    a = sched.alphas_cumprod[499]
    assert float(sched.snr(499)) == pytest.approx(float(a / (1 - a)))
    assert (sched.snr(torch.arange(1000)).diff() < 0).all()


def test_schedule_bad_inputs() -> None:
    sched = NoiseSchedule.cosine(100)
    x = torch.zeros(2, 3)
    with pytest.raises(ConfigError, match="timesteps must be integers"):
        sched.add_noise(x, x, torch.tensor([1.0, 2.0]))
    with pytest.raises(ConfigError, match=r"timesteps must be in 0 … 99"):
        sched.add_noise(x, x, torch.tensor([0, 100]))
    with pytest.raises(ConfigError, match="do not match batch"):
        sched.add_noise(x, x, torch.tensor([0, 1, 2]))
    with pytest.raises(ConfigError, match="must have one shape"):
        sched.add_noise(x, torch.zeros(2, 4), 0)
    with pytest.raises(ConfigError, match="in \\(0, 1\\]"):
        NoiseSchedule(torch.tensor([0.1, 0.0]))
    with pytest.raises(ConfigError, match="non-empty 1-D"):
        NoiseSchedule(torch.zeros(2, 2))
    with pytest.raises(ConfigError, match="num_train_timesteps must be a positive int"):
        cosine_betas(0)
    with pytest.raises(ConfigError, match="beta_end must be in"):
        linear_betas(10, beta_end=1.5)


@pytest.mark.parametrize("prediction", ["eps", "x0", "v"])
def test_parameterization_round_trip(prediction: str) -> None:
    g = torch.Generator().manual_seed(1)
    sched = NoiseSchedule.cosine()
    x0 = torch.randn(5, 7, dtype=torch.float64, generator=g)
    eps = torch.randn(5, 7, dtype=torch.float64, generator=g)
    t = torch.tensor([3, 100, 400, 800, 990])
    xt = sched.add_noise(x0, eps, t)
    a = sched.alphas_cumprod[t].view(-1, 1)
    target = training_target(x0, eps, a, prediction=prediction)
    x0_hat, eps_hat = split_prediction(target, xt, a, prediction=prediction)
    torch.testing.assert_close(x0_hat, x0, rtol=1e-7, atol=1e-7)
    torch.testing.assert_close(eps_hat, eps, rtol=1e-7, atol=1e-7)


def test_parameterization_helpers() -> None:
    a = torch.tensor(0.36, dtype=torch.float64)
    x0, eps = torch.tensor([1.0], dtype=torch.float64), torch.tensor([-2.0], dtype=torch.float64)
    xt = 0.6 * x0 + 0.8 * eps
    torch.testing.assert_close(x0_from_eps(xt, eps, a), x0)
    torch.testing.assert_close(eps_from_x0(xt, x0, a), eps)
    torch.testing.assert_close(v_from_x0_eps(x0, eps, a), 0.6 * eps - 0.8 * x0)
    assert training_target(x0, eps, a, prediction="eps") is eps
    with pytest.raises(ConfigError, match="prediction must be one of"):
        training_target(x0, eps, a, prediction="sample")
    with pytest.raises(ConfigError, match="must have the shape of x_t"):
        split_prediction(torch.zeros(2), xt, a, prediction="x0")
