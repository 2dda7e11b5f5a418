"""EDGE's dance denoiser (spec dance.md §6.1): parameter parity, shared blocks, null rows, caching, errors."""

from __future__ import annotations

import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.diffusion import ClassifierFreeGuidance, DDIMSampler, NoiseSchedule, sample
from choreocam.models.camera_denoiser import FiLMDecoderLayer, RotaryEncoderLayer
from choreocam.models.edge_denoiser import (
    EdgeDenoiser,
    EdgeDenoiserAdapter,
    EdgeDenoiserConfig,
    edge_denoiser_flops,
    edge_denoiser_preset,
)


def test_parameter_count_and_flops_of_the_jukebox_model():
    with torch.device("meta"):
        model = EdgeDenoiser(edge_denoiser_preset("edge"))
    assert sum(p.numel() for p in model.parameters()) == 49_464_471  # spec §9.1
    assert sum(p.numel() for p in model.decoder[0].parameters()) == 4_730_368
    assert isinstance(model.decoder[0], FiLMDecoderLayer) and isinstance(model.music_encoder[0], RotaryEncoderLayer)
    flops = edge_denoiser_flops(edge_denoiser_preset("edge"))
    assert round(flops["forward"] / 1e9, 2) == 10.48  # spec §9.2


def test_config_round_trip_and_errors():
    cfg = edge_denoiser_preset("edge", music_features="fact35")
    assert EdgeDenoiserConfig.from_dict(cfg.to_dict()) == cfg and cfg.music_dim == 35
    with pytest.raises(FormatError, match="unknown EdgeDenoiserConfig fields"):
        EdgeDenoiserConfig.from_dict({"layers": 3})
    with pytest.raises(ConfigError, match="music_features"):
        EdgeDenoiserConfig(music_features="mfcc")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="does not divide"):
        EdgeDenoiserConfig(n_heads=7)
    with pytest.raises(ConfigError, match="motion_dim"):
        EdgeDenoiserConfig(motion_dim=0)
    with pytest.raises(ConfigError, match="unknown EDGE denoiser preset"):
        edge_denoiser_preset("edge-huge")


@pytest.fixture
def model() -> EdgeDenoiser:
    torch.manual_seed(5)
    return EdgeDenoiser(edge_denoiser_preset("edge-tiny", music_features="fact35")).eval()


def _inputs(b: int = 3, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(b, 150, 151, generator=g), torch.randint(0, 1000, (b,), generator=g),
            torch.randn(b, 150, 35, generator=g))


def test_null_rows_ignore_the_music(model):
    x, t, music = _inputs()
    keep = torch.tensor([True, False, False])
    out = model(x, t, music, keep)
    assert out.shape == (3, 150, 151)
    out2 = model(x, t, torch.randn(3, 150, 35), keep)
    torch.testing.assert_close(out[1:], out2[1:])
    assert not torch.allclose(out[0], out2[0])
    x_same = x[:1].expand(2, -1, -1)
    same = model(x_same, t[:1].expand(2), music[:2], torch.tensor([False, False]))
    torch.testing.assert_close(same[0], same[1])


def test_cache_and_branches_equal_separate_forwards(model):
    x, t, music = _inputs(b=2)
    zeros, ones = torch.zeros(2, dtype=torch.bool), torch.ones(2, dtype=torch.bool)
    cache = model.encode_conditions(music, torch.cat([zeros, ones]))
    both = model.denoise(torch.cat([x, x]), torch.cat([t, t]), cache)
    torch.testing.assert_close(both[2:], model(x, t, music), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(both[:2], model(x, t, music, zeros), atol=1e-5, rtol=1e-5)
    model.train()  # training mode runs the encoder on every row (DDP); the same result without dropout
    for mod in model.modules():
        if isinstance(mod, torch.nn.Dropout):
            mod.p = 0.0
        if hasattr(mod, "dropout") and isinstance(mod.dropout, float):
            mod.dropout = 0.0
    torch.testing.assert_close(model.denoise(torch.cat([x, x]), torch.cat([t, t]),
                                             model.encode_conditions(music, torch.cat([zeros, ones]))), both,
                               atol=1e-5, rtol=1e-5)
    model.eval()
    sampler = DDIMSampler(NoiseSchedule.cosine(), eta=1.0)
    sampler.set_timesteps(2)
    kw = dict(conditions={"music": music[:1]}, guidance=ClassifierFreeGuidance(("music",), scale=2.0), x_T=x[:1])
    with torch.no_grad():
        a = sample(EdgeDenoiserAdapter(model), sampler, (1, 150, 151), generator=torch.Generator().manual_seed(1),
                   **kw)
        b = sample(EdgeDenoiserAdapter(model), sampler, (1, 150, 151), generator=torch.Generator().manual_seed(1),
                   condition_cache=False, batch_branches=False, **kw)
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)


def test_bad_inputs(model):
    x, t, music = _inputs()
    with pytest.raises(ConfigError, match=r"music must have shape \(B, 150, 35\)"):
        model(x, t, music[:, :100])
    with pytest.raises(ConfigError, match="x_t has batch 2"):
        model(x[:2], t, music)
    with pytest.raises(ConfigError, match="keep_music must be"):
        model(x, t, music, torch.ones(4, dtype=torch.bool))
    with pytest.raises(ConfigError, match="t must be a scalar"):
        model(x, t[:2], music)
    with pytest.raises(ConfigError, match="exactly"):
        EdgeDenoiserAdapter(model).encode({"music": music, "dance": x}, {})
    with pytest.raises(ConfigError, match="keep lacks"):
        EdgeDenoiserAdapter(model).encode({"music": music}, {})
