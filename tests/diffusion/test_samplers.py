"""DDIM / DDPM samplers: timestep grids, oracle inversion, Gaussian convergence, diffusers parity, bad inputs."""

from __future__ import annotations

import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.diffusion.loop import FunctionDenoiser, sample
from choreocam.diffusion.samplers import DDIMSampler, DDPMSampler, DiffusersSampler, timestep_grid
from choreocam.diffusion.schedules import NoiseSchedule

COSINE = NoiseSchedule.cosine(1000)


def run(sampler, fn, shape, seed):
    return sample(
        FunctionDenoiser(lambda x, t, c, k: fn(x, t)), sampler, shape, generator=torch.Generator().manual_seed(seed)
    )


def test_reference_grid() -> None:
    ts = timestep_grid(50, 1000)
    assert ts == tuple(range(999, 0, -20))  # 999, 979, …, 19 (dancecamera3d.md §5.5)
    ts7 = timestep_grid(7, 1000)
    assert ts7[0] == 999 and len(set(ts7)) == 7 and list(ts7) == sorted(ts7, reverse=True)
    assert timestep_grid(1000, 1000) == tuple(range(999, -1, -1))
    s = DDIMSampler(COSINE)
    s.set_timesteps(50)
    assert s.previous_timestep(19) == -1 and s.previous_timestep(999) == 979


@pytest.mark.parametrize(
    ("spacing", "offset", "n"), [("leading", 1, 50), ("leading", 0, 30), ("trailing", 0, 50), ("trailing", 0, 7)]
)
def test_grids_match_diffusers(spacing: str, offset: int, n: int) -> None:
    from diffusers import DDIMScheduler

    ref = DDIMScheduler(timestep_spacing=spacing, steps_offset=offset)
    ref.set_timesteps(n)
    assert timestep_grid(n, 1000, spacing=spacing, steps_offset=offset) == tuple(int(t) for t in ref.timesteps)


def oracle_x0(x0: torch.Tensor):
    return lambda x, t: x0.expand_as(x)


@pytest.mark.parametrize("prediction", ["x0", "eps", "v"])
def test_ddim_eta0_oracle_recovers_x0_and_keeps_the_noise(prediction: str) -> None:
    g = torch.Generator().manual_seed(3)
    x0 = torch.rand(2, 5, 3, generator=g, dtype=torch.float64) * 1.6 - 0.8
    sampler = DDIMSampler(COSINE, eta=0.0, prediction=prediction)
    sampler.set_timesteps(10)

    def fn(x, t):
        a = COSINE.alphas_cumprod[t].view(-1, 1, 1)
        eps = (x - a.sqrt() * x0) / (1 - a).sqrt()
        return {"x0": x0.expand_as(x), "eps": eps, "v": a.sqrt() * eps - (1 - a).sqrt() * x0}[prediction]

    x_T = torch.randn(2, 5, 3, generator=g, dtype=torch.float64)
    a_T = COSINE.alphas_cumprod[999]
    eps0 = (x_T - a_T.sqrt() * x0) / (1 - a_T).sqrt()
    seen = []

    def check(info):
        if info.t_prev >= 0:
            expected = COSINE.add_noise(x0, eps0, info.t_prev)  # deterministic DDIM keeps ε̂ fixed
            torch.testing.assert_close(info.output.prev_sample, expected, rtol=1e-9, atol=1e-9)
        seen.append(info.t_prev)

    out = sample(
        FunctionDenoiser(lambda x, t, c, k: fn(x, t)), sampler, x_T.shape, generator=None, x_T=x_T, callback=check
    )
    torch.testing.assert_close(out, x0, rtol=1e-9, atol=1e-9)
    assert seen[-1] == -1 and len(seen) == 10


def gaussian_x0(mu: float, s: float, schedule: NoiseSchedule):
    """Exact E[x0 | x_t] for x0 ~ N(mu, s²) (the optimal x0-predictor)."""

    def fn(x, t):
        a = schedule.alphas_cumprod[t].to(x.dtype).view(-1, *([1] * (x.ndim - 1)))
        gain = a.sqrt() * s**2 / (a * s**2 + 1 - a)
        return mu + gain * (x - a.sqrt() * mu)

    return fn


@pytest.mark.parametrize(
    ("sampler", "n"),
    [
        (DDIMSampler(COSINE, eta=0.0, clip_sample=None), 200),
        (DDIMSampler(COSINE, eta=1.0, clip_sample=None), 500),
        (DDPMSampler(COSINE, clip_sample=None), 1000),
        (DDPMSampler(NoiseSchedule.linear(), clip_sample=None), 1000),
    ],
)
def test_gaussian_toy_converges_to_data_distribution(sampler, n: int) -> None:
    # Stochastic samplers with fixed-small variance need fine steps to be exact (coarse ones lose
    # the x̂₀ uncertainty: η = 1 at 50 steps gives std 0.27 for 0.3), hence 500/1000 steps
    # here; deterministic DDIM is within 5 % from ~100 steps.
    mu, s = 0.5, 0.3
    sampler.set_timesteps(n)
    out = run(sampler, gaussian_x0(mu, s, sampler.schedule), (2000, 2), seed=11)
    assert float(out.mean()) == pytest.approx(mu, abs=0.02)
    assert float(out.std()) == pytest.approx(s, rel=0.05)


def toy_x0_model(x, t):
    return torch.tanh(1.5 * x) * 1.2 + 0.001 * t.view(-1, *([1] * (x.ndim - 1))).to(x.dtype) / 1000


def test_ddim_reference_step_formula_with_clamp() -> None:
    """One η = 1 step equals dancecamera3d.md §5.5 written out (clamped x̂₀, ε̂ re-derived from it)."""
    sampler = DDIMSampler(COSINE, eta=1.0)
    sampler.set_timesteps(50)
    g = torch.Generator().manual_seed(5)
    x = torch.randn(3, 4, generator=g, dtype=torch.float64)
    t, t_next = 499, 479
    raw = toy_x0_model(x, torch.full((3,), t))
    out = sampler.step(raw, t, x, generator=torch.Generator().manual_seed(9))
    a, an = COSINE.alphas_cumprod[t], COSINE.alphas_cumprod[t_next]
    x0 = raw.clamp(-1, 1)
    eps = ((1 / a).sqrt() * x - x0) / (1 / a - 1).sqrt()
    sigma = ((1 - a / an) * (1 - an) / (1 - a)).sqrt()
    c = (1 - an - sigma**2).sqrt()
    z = torch.randn(3, 4, generator=torch.Generator().manual_seed(9), dtype=torch.float64)
    torch.testing.assert_close(out.prev_sample, an.sqrt() * x0 + c * eps + sigma * z, rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(out.pred_x0, x0)


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_ddim_reference_50_equals_diffusers_trailing(eta: float) -> None:
    ours = DDIMSampler(COSINE, eta=eta)
    ours.set_timesteps(50)
    theirs = DiffusersSampler(ours.to_diffusers(), eta=eta)
    theirs.set_timesteps(50)
    assert theirs.timesteps == ours.timesteps
    a = run(ours, toy_x0_model, (4, 6, 3), seed=21)
    b = run(theirs, toy_x0_model, (4, 6, 3), seed=21)
    torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-4)


def test_ddim_enchantdance_config_equals_diffusers() -> None:
    """dance.md §5.3: scaled-linear, ε-prediction, leading + offset 1, set_alpha_to_one False, η = 0, 50 steps."""
    from diffusers import DDIMScheduler

    ref = DDIMScheduler(
        num_train_timesteps=1000,
        beta_start=0.00085,
        beta_end=0.012,
        beta_schedule="scaled_linear",
        clip_sample=False,
        set_alpha_to_one=False,
        steps_offset=1,
    )
    theirs = DiffusersSampler(ref)
    theirs.set_timesteps(50)
    ours = DDIMSampler(
        NoiseSchedule.scaled_linear(),
        prediction="eps",
        clip_sample=None,
        spacing="leading",
        steps_offset=1,
        set_alpha_to_one=False,
    )
    ours.set_timesteps(50)
    assert ours.timesteps == theirs.timesteps and ours.timesteps[0] == 981 and ours.timesteps[-1] == 1

    def eps_model(x, t):
        return 0.5 * torch.sin(x) + 1e-4 * t.view(-1, 1, 1).float()

    torch.testing.assert_close(
        run(ours, eps_model, (3, 8, 4), 4), run(theirs, eps_model, (3, 8, 4), 4), rtol=1e-4, atol=1e-4
    )


def test_ddpm_equals_diffusers() -> None:
    ours = DDPMSampler(COSINE)
    ours.set_timesteps(20)
    theirs = DiffusersSampler(ours.to_diffusers())
    theirs.set_timesteps(20)
    assert ours.timesteps == theirs.timesteps
    torch.testing.assert_close(
        run(ours, toy_x0_model, (4, 5), 8), run(theirs, toy_x0_model, (4, 5), 8), rtol=1e-4, atol=1e-4
    )


def test_same_seed_same_samples_and_determinism() -> None:
    s = DDIMSampler(COSINE, eta=1.0)
    s.set_timesteps(8)
    a, b = run(s, toy_x0_model, (2, 3), 1), run(s, toy_x0_model, (2, 3), 1)
    assert torch.equal(a, b)
    assert not torch.equal(a, run(s, toy_x0_model, (2, 3), 2))


def test_sampler_bad_inputs() -> None:
    s = DDIMSampler(COSINE, eta=1.0)
    with pytest.raises(ConfigError, match=r"num_steps must be an int in 1 … 1000, got 0"):
        s.set_timesteps(0)
    with pytest.raises(ConfigError, match="num_steps must be an int"):
        s.set_timesteps(1001)
    with pytest.raises(ConfigError, match="num_steps must be an int"):
        s.set_timesteps(2.5)
    with pytest.raises(ConfigError, match="eta must be a float >= 0"):
        DDIMSampler(COSINE, eta=-0.1)
    with pytest.raises(ConfigError, match="prediction must be one of"):
        DDIMSampler(COSINE, prediction="epsilon")
    with pytest.raises(ConfigError, match="spacing must be one of"):
        DDPMSampler(COSINE, spacing="linspace")
    with pytest.raises(ConfigError, match="clip_sample must be None or > 0"):
        DDPMSampler(COSINE, clip_sample=0.0)
    with pytest.raises(ConfigError, match="schedule must be a NoiseSchedule"):
        DDIMSampler("cosine")
    s.set_timesteps(7)
    with pytest.raises(ConfigError, match="timestep 500 is not in this sampler's timesteps"):
        s.step(torch.zeros(2), 500, torch.zeros(2))
    with pytest.raises(ConfigError, match="must have the sample's shape"):
        s.step(torch.zeros(3), 999, torch.zeros(2))
    with pytest.raises(ConfigError, match="only for a step count dividing 1000, got 7"):
        s.to_diffusers()
    with pytest.raises(ConfigError, match="timesteps outside"):
        timestep_grid(50, 1000, spacing="leading", steps_offset=30)
