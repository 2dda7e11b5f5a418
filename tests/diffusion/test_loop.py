"""The sampling loop: denoiser protocol, batched branches, condition caching, seeds, in-painting, bad inputs."""

from __future__ import annotations

import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.diffusion.guidance import ClassifierFreeGuidance, KnownSamples, SeparatedGuidance, WindowOverlap
from choreocam.diffusion.loop import Denoiser, FunctionDenoiser, sample
from choreocam.diffusion.samplers import DDIMSampler, DDPMSampler
from choreocam.diffusion.schedules import NoiseSchedule

SCHED = NoiseSchedule.cosine(1000)
B, T, C = 3, 8, 4


class ToyDenoiser:
    """A conditional x₀-model: condition encoders run in ``encode`` (counted), the step part is cheap."""

    def __init__(self) -> None:
        g = torch.Generator().manual_seed(0)
        self.wd = torch.randn(5, C, generator=g) * 0.3
        self.wm = torch.randn(2, C, generator=g) * 0.3
        self.null_d = torch.randn(C, generator=g) * 0.1
        self.null_m = torch.randn(C, generator=g) * 0.1
        self.encodes: list[dict[str, torch.Tensor]] = []

    def encode(self, conditions, keep):
        self.encodes.append({k: v.clone() for k, v in keep.items()})
        n = next(iter(keep.values())).shape[0]
        reps = n // conditions["dance"].shape[0]
        d = torch.tanh(conditions["dance"] @ self.wd).repeat(reps, 1, 1)
        m = torch.tanh(conditions["music"] @ self.wm).repeat(reps, 1, 1)
        d = torch.where(keep["dance"].view(-1, 1, 1), d, self.null_d)
        m = torch.where(keep["music"].view(-1, 1, 1), m, self.null_m)
        return d + 0.5 * m

    def __call__(self, x_t, t, cache):
        return torch.tanh(0.5 * x_t + cache + 1e-4 * t.view(-1, 1, 1).float())


def conds(seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return {"dance": torch.randn(B, T, 5, generator=g), "music": torch.randn(B, T, 2, generator=g)}


def ddim(n: int = 6, eta: float = 1.0) -> DDIMSampler:
    s = DDIMSampler(SCHED, eta=eta)
    s.set_timesteps(n)
    return s


def run(model, seed=5, **kw):
    return sample(model, ddim(), (B, T, C), generator=torch.Generator().manual_seed(seed), conditions=conds(), **kw)


def test_protocol_and_keep_layout() -> None:
    m = ToyDenoiser()
    assert isinstance(m, Denoiser)
    run(m, guidance=SeparatedGuidance())
    assert len(m.encodes) == 1  # once per sample call, not per step
    keep = m.encodes[0]
    f, t = [False] * B, [True] * B
    assert keep["dance"].tolist() == f + t + t  # branches u, p, pm, branch-major
    assert keep["music"].tolist() == f + f + t
    m2 = ToyDenoiser()
    run(m2)
    assert m2.encodes[0]["dance"].tolist() == t


def test_batched_cached_equals_separate_uncached_passes() -> None:
    g = SeparatedGuidance(gw1=1.75, gw2=1.0)
    fast_model, slow_model = ToyDenoiser(), ToyDenoiser()
    fast = run(fast_model, guidance=g)
    slow = run(slow_model, guidance=g, batch_branches=False, condition_cache=False)
    torch.testing.assert_close(fast, slow, rtol=1e-6, atol=1e-6)
    assert len(fast_model.encodes) == 1 and len(slow_model.encodes) == 6 * 3  # steps × branches
    assert all(k["dance"].shape == (B,) for k in slow_model.encodes)


def test_batched_branches_equal_three_manual_calls() -> None:
    """The loop's guided prediction at one step equals u + gw1(p − u) + gw2(pm − p) from three separate calls."""
    m = ToyDenoiser()
    c = conds()
    x = torch.randn(B, T, C, generator=torch.Generator().manual_seed(3))
    tt = torch.full((B,), 999)

    def one(kd: bool, km: bool):
        keep = {"dance": torch.full((B,), kd), "music": torch.full((B,), km)}
        return m(x, tt, m.encode(c, keep))

    u, p, pm = one(False, False), one(True, False), one(True, True)
    seen = {}
    sampler = ddim(1, eta=0.0)
    out = sample(
        m,
        sampler,
        (B, T, C),
        generator=None,
        conditions=c,
        guidance=SeparatedGuidance(gw1=2.0, gw2=0.5),
        x_T=x,
        callback=lambda info: seen.setdefault("x0", info.output.pred_x0),
    )
    expected = (u + 2.0 * (p - u) + 0.5 * (pm - p)).clamp(-1, 1)
    torch.testing.assert_close(seen["x0"], expected, rtol=1e-6, atol=1e-6)
    torch.testing.assert_close(out, expected)


def test_cfg_scale_one_equals_unguided_and_seed_reproducibility() -> None:
    a = run(ToyDenoiser(), guidance=ClassifierFreeGuidance(conditions=("dance", "music"), scale=1.0))
    b = run(ToyDenoiser())
    torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-6)
    assert torch.equal(run(ToyDenoiser(), seed=9), run(ToyDenoiser(), seed=9))
    assert not torch.equal(run(ToyDenoiser(), seed=9), run(ToyDenoiser(), seed=10))


def test_inpainting_keeps_known_part_exactly() -> None:
    value = torch.full((B, T, C), 0.25)
    mask = torch.zeros(1, T, 1, dtype=torch.bool)
    mask[:, :3] = True
    for sampler in (ddim(6), DDPMSampler(SCHED)):
        if not sampler.timesteps:
            sampler.set_timesteps(10)
        out = sample(
            ToyDenoiser(),
            sampler,
            (B, T, C),
            generator=torch.Generator().manual_seed(0),
            conditions=conds(),
            guidance=SeparatedGuidance(),
            inpaint=KnownSamples(value, mask),
        )
        assert torch.equal(out[:, :3], value[:, :3])
        assert not torch.allclose(out[:, 3:], value[:, 3:])


def test_window_overlap_in_loop_and_callback() -> None:
    infos = []
    ov = 3
    sample(
        ToyDenoiser(),
        ddim(6),
        (B, T, C),
        generator=torch.Generator().manual_seed(0),
        conditions=conds(),
        guidance=SeparatedGuidance(ramp=0.5),
        inpaint=WindowOverlap(ov),
        callback=infos.append,
    )
    assert [i.index for i in infos] == list(range(6)) and infos[-1].t_prev == -1
    assert [i.t for i in infos] == list(ddim(6).timesteps)
    for info in infos[:-1]:
        x = info.output.prev_sample
        assert torch.equal(x[1:, :ov], x[:-1, -ov:])
    final = infos[-1].output.prev_sample
    assert not torch.equal(final[1:, :ov], final[:-1, -ov:])  # final x̂₀ overlaps are blended by the caller


def test_function_denoiser_unconditional() -> None:
    s = ddim(4, eta=0.0)
    out = sample(FunctionDenoiser(lambda x, t, c, k: torch.zeros_like(x)), s, (2, 3), generator=torch.Generator())
    assert torch.equal(out, torch.zeros(2, 3))


def test_loop_bad_inputs() -> None:
    m, s = ToyDenoiser(), ddim()
    g = torch.Generator().manual_seed(0)
    with pytest.raises(ConfigError, match="call sampler.set_timesteps"):
        sample(m, DDIMSampler(SCHED), (B, T, C), generator=g, conditions=conds())
    with pytest.raises(ConfigError, match=r"guidance drops condition\(s\) \['dance'\]"):
        sample(m, s, (B, T, C), generator=g, conditions={"music": conds()["music"]}, guidance=SeparatedGuidance())
    with pytest.raises(ConfigError, match="condition 'dance' has shape"):
        sample(m, s, (B + 1, T, C), generator=g, conditions=conds())
    with pytest.raises(ConfigError, match="must implement encode"):
        sample(lambda x, t: x, s, (B, T, C), generator=g)
    with pytest.raises(ConfigError, match="x_T has shape"):
        sample(m, s, (B, T, C), generator=g, conditions=conds(), x_T=torch.zeros(B, T))
    with pytest.raises(ConfigError, match="shape must be a non-empty tuple"):
        sample(m, s, (B, 0, C), generator=g, conditions=conds())
    with pytest.raises(ConfigError, match="fn must be callable"):
        FunctionDenoiser(3)


@pytest.mark.parametrize("prediction", ["x0", "eps", "v"])
def test_project_x0_steers_the_clean_estimate(prediction: str) -> None:
    def model(x_t, t, conditions, keep):  # any network output in the sampler's parameterization
        return torch.tanh(x_t + conditions["dance"][..., :C])

    def run_with(project, eta=0.0):
        s = DDIMSampler(SCHED, eta=eta, prediction=prediction)
        s.set_timesteps(5)
        return sample(FunctionDenoiser(model), s, (B, T, C), generator=torch.Generator().manual_seed(2),
                      conditions=conds(), project_x0=project)

    base = run_with(None)
    seen = []
    same = run_with(lambda x0, k, t: (seen.append((k, t)), x0)[1])
    torch.testing.assert_close(same, base)
    assert [k for k, _ in seen] == [0, 1, 2, 3, 4] and seen[0][1] > seen[-1][1]
    target = torch.full((B, T, C), 0.25)
    # projecting every estimate onto a constant: DDIM's final sample is that constant
    torch.testing.assert_close(run_with(lambda x0, k, t: target.clone()), target, atol=1e-4, rtol=0)
    torch.testing.assert_close(run_with(lambda x0, k, t: target.clone(), eta=1.0), target, atol=1e-4, rtol=0)
    with pytest.raises(ConfigError, match="project_x0 must return a tensor of shape"):
        run_with(lambda x0, k, t: x0[:1])
