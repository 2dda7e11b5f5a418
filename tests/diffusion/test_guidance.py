"""Guidance formulas, ramps, condition dropout masks and in-painting constraints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from choreocam.core.errors import ConfigError
from choreocam.diffusion.guidance import (
    ClassifierFreeGuidance,
    KnownSamples,
    SeparatedGuidance,
    WindowOverlap,
    classifier_free_guidance,
    condition_keep_masks,
    guidance_weight,
    separated_guidance,
    tile_batch,
)
from choreocam.diffusion.schedules import NoiseSchedule


def three(seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(2, 5, 3, generator=g) for _ in range(3)]


def test_separated_guidance_formula_and_reductions() -> None:
    u, p, pm = three()
    out = separated_guidance(u, p, pm, gw1=1.75, gw2=1.0)
    torch.testing.assert_close(out, u + 1.75 * (p - u) + 1.0 * (pm - p))
    torch.testing.assert_close(
        separated_guidance(u, p, p, gw1=2.5, gw2=1.0), classifier_free_guidance(u, p, scale=2.5)
    )
    torch.testing.assert_close(
        separated_guidance(u, p, pm, gw1=3.0, gw2=3.0), classifier_free_guidance(u, pm, scale=3.0)
    )
    torch.testing.assert_close(classifier_free_guidance(u, p, scale=1.0), p)
    torch.testing.assert_close(classifier_free_guidance(u, p, scale=0.0), u)


def test_guidance_objects_branches_and_ramp() -> None:
    g = SeparatedGuidance()
    assert (g.strong, g.weak, g.gw1, g.gw2) == ("dance", "music", 1.75, 1.0)
    assert [b.name for b in g.branches] == ["u", "p", "pm"]
    assert [b.drop for b in g.branches] == [{"dance", "music"}, {"music"}, set()]
    u, p, pm = three(1)
    torch.testing.assert_close(g.combine([u, p, pm], step_index=3, num_steps=50), separated_guidance(u, p, pm))
    # reference long mode: w(k) = min(linspace(0, 2w, 50), w)
    ref = np.minimum(np.linspace(0, 2 * 1.75, 50), 1.75)
    ours = [guidance_weight(1.75, step_index=k, num_steps=50, ramp=0.5) for k in range(50)]
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
    ramped = SeparatedGuidance(gw1=2.0, gw2=3.0, ramp=0.5)
    torch.testing.assert_close(ramped.combine([u, p, pm], step_index=0, num_steps=50), u)
    k = 10
    torch.testing.assert_close(
        ramped.combine([u, p, pm], step_index=k, num_steps=50),
        separated_guidance(u, p, pm, gw1=2.0 * 2 * k / 49, gw2=3.0 * 2 * k / 49),
    )
    cfg = ClassifierFreeGuidance(conditions=("music", "genre"), scale=2.0)
    assert [b.drop for b in cfg.branches] == [{"music", "genre"}, set()]
    torch.testing.assert_close(cfg.combine([u, p], step_index=0, num_steps=1), u + 2.0 * (p - u))


def test_guidance_bad_inputs() -> None:
    u, p, pm = three()
    with pytest.raises(ConfigError, match="must share one shape"):
        separated_guidance(u, p, pm[:1])
    with pytest.raises(ConfigError, match="gw1 must be a finite number"):
        SeparatedGuidance(gw1=float("nan"))
    with pytest.raises(ConfigError, match="distinct non-empty strings"):
        SeparatedGuidance(strong="music", weak="music")
    with pytest.raises(ConfigError, match="ramp must be None or a fraction"):
        ClassifierFreeGuidance(ramp=0.0)
    with pytest.raises(ConfigError, match="expected 3 branch predictions"):
        SeparatedGuidance().combine([u, p], step_index=0, num_steps=1)
    with pytest.raises(ConfigError, match="step_index must be in 0 … 9"):
        guidance_weight(1.0, step_index=10, num_steps=10)


def test_condition_keep_masks_rates_independence_and_seed() -> None:
    probs = {"dance": 0.25, "music": 0.25}
    a = condition_keep_masks(40000, probs, generator=torch.Generator().manual_seed(7))
    b = condition_keep_masks(40000, probs, generator=torch.Generator().manual_seed(7))
    assert all(torch.equal(a[k], b[k]) for k in probs)
    assert a["dance"].dtype == torch.bool and a["dance"].shape == (40000,)
    assert float(a["dance"].float().mean()) == pytest.approx(0.75, abs=0.01)
    assert float(a["music"].float().mean()) == pytest.approx(0.75, abs=0.01)
    both_dropped = (~a["dance"] & ~a["music"]).float().mean()
    assert float(both_dropped) == pytest.approx(1 / 16, abs=0.005)
    assert not torch.equal(a["dance"], a["music"])
    edge = condition_keep_masks(10, {"x": 1.0, "y": 0.0}, generator=torch.Generator().manual_seed(0))
    assert not edge["x"].any() and edge["y"].all()
    with pytest.raises(ConfigError, match="drop probability of 'x' must be in \\[0, 1\\]"):
        condition_keep_masks(4, {"x": 1.5}, generator=None)
    with pytest.raises(ConfigError, match="batch must be a positive int"):
        condition_keep_masks(0, probs, generator=None)


def test_tile_batch_layout() -> None:
    x = torch.arange(2).view(2, 1)
    assert tile_batch(x, 6).view(-1).tolist() == [0, 1, 0, 1, 0, 1]
    with pytest.raises(ConfigError, match="positive multiple of the batch 2"):
        tile_batch(x, 5)


def test_known_samples_renoise_and_finalize() -> None:
    sched = NoiseSchedule.cosine(100)
    value = torch.full((2, 6, 3), 0.5)
    mask = torch.zeros(1, 6, 1, dtype=torch.bool)
    mask[:, :2] = True
    c = KnownSamples(value, mask)
    x = torch.randn(2, 6, 3, generator=torch.Generator().manual_seed(1))
    out = c.apply(x, 40, schedule=sched, generator=torch.Generator().manual_seed(2))
    z = torch.randn(2, 6, 3, generator=torch.Generator().manual_seed(2))
    expected = sched.add_noise(value, z, torch.tensor([40, 40]))
    torch.testing.assert_close(out[:, :2], expected[:, :2])
    assert torch.equal(out[:, 2:], x[:, 2:])
    fin = c.finalize(out)
    assert torch.equal(fin[:, :2], value[:, :2]) and torch.equal(fin[:, 2:], x[:, 2:])
    with pytest.raises(ConfigError, match="does not broadcast"):
        KnownSamples(value, torch.ones(3, 6, 3, dtype=torch.bool))
    with pytest.raises(ConfigError, match="only 0 and 1"):
        KnownSamples(value, torch.full((2, 6, 3), 0.5))
    with pytest.raises(ConfigError, match="differs from value"):
        c.finalize(torch.zeros(2, 5, 3))


def test_window_overlap_copies_tail_to_next_head() -> None:
    x = torch.arange(3 * 6, dtype=torch.float32).view(3, 6, 1)
    c = WindowOverlap(2)
    out = c.apply(x, 10, schedule=NoiseSchedule.cosine(100), generator=None)
    assert torch.equal(out[1:, :2], x[:-1, 4:])
    assert torch.equal(out[0], x[0]) and torch.equal(out[:, 2:], x[:, 2:])
    assert torch.equal(c.finalize(out), out)
    assert torch.equal(c.apply(x[:1], 10, schedule=NoiseSchedule.cosine(100), generator=None), x[:1])
    with pytest.raises(ConfigError, match="must be shorter than the window"):
        WindowOverlap(6).apply(x, 1, schedule=NoiseSchedule.cosine(100), generator=None)
    with pytest.raises(ConfigError, match="overlap must be a positive int"):
        WindowOverlap(0)
