"""The Dance VAE (spec dance.md §5.1): parameter parity with the release, skip stacks, masks, shapes, errors."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.dance_vae import (
    DanceVAE,
    DanceVAEConfig,
    dance_vae_flops,
    dance_vae_preset,
    frame_mask,
)


def _count(config: DanceVAEConfig) -> int:
    with torch.device("meta"):
        return sum(p.numel() for p in DanceVAE(config).parameters())


def test_parameter_count_of_the_release_and_of_the_paper_vector():
    assert _count(dance_vae_preset("paper", input_dim=216)) == 18_008_024  # spec §9.1, the release
    # the paper's 219-d vector adds 3 input columns and 3 output rows: 3·256 + 3·256 + 3
    assert _count(dance_vae_preset("paper")) == 18_008_024 + 3 * 256 + 3 * 257


def test_flops_match_the_spec():
    f200 = dance_vae_flops(dance_vae_preset("paper", input_dim=216), 200)
    f240 = dance_vae_flops(dance_vae_preset("paper", input_dim=216), 240)
    assert round(f200.encode / 1e9, 2) == 3.47 and round(f200.decode / 1e9, 2) == 3.91  # spec §9.2
    assert round(f240.encode / 1e9, 2) == 4.25 and round(f240.decode / 1e9, 2) == 4.78
    with pytest.raises(ConfigError, match="n_frames"):
        dance_vae_flops(dance_vae_preset("paper"), 499)


def test_skip_stack_layout_and_xavier_init():
    torch.manual_seed(0)
    vae = DanceVAE(dance_vae_preset("paper"))
    for stack in (vae.encoder, vae.decoder):
        assert len(stack.input_blocks) == 4 and len(stack.output_blocks) == 4 and len(stack.skip_linears) == 4
        w = stack.skip_linears[0].weight.detach()  # Xavier-uniform: bound sqrt(6 / (fan_in + fan_out)) = sqrt(6 / 768)
        assert float(w.abs().max()) <= (6 / 768) ** 0.5 + 1e-6 and float(w.abs().max()) > 0.8 * (6 / 768) ** 0.5
    assert isinstance(vae.encoder.middle_block, torch.nn.TransformerEncoderLayer)
    assert not vae.encoder.middle_block.norm_first  # post-norm
    assert vae.latent_positions is None
    # the input Linear keeps PyTorch's default init: U(±1/sqrt(fan_in))
    assert float(vae.input_proj.weight.detach().abs().max()) <= 1 / 219**0.5


def test_config_round_trip_and_errors():
    cfg = dance_vae_preset("paper", n_latent_tokens=4)
    assert DanceVAEConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(FormatError, match="unknown DanceVAEConfig fields"):
        DanceVAEConfig.from_dict({**cfg.to_dict(), "depth": 3})
    with pytest.raises(FormatError, match="JSON object"):
        DanceVAEConfig.from_dict([1, 2])
    with pytest.raises(ConfigError, match="n_layers must be odd"):
        DanceVAEConfig(n_layers=8)
    with pytest.raises(ConfigError, match="does not divide"):
        DanceVAEConfig(n_heads=3)
    with pytest.raises(ConfigError, match="dropout"):
        DanceVAEConfig(dropout=1.0)
    with pytest.raises(ConfigError, match="unknown Dance VAE preset"):
        dance_vae_preset("huge")
    with pytest.raises(ConfigError, match="unknown DanceVAEConfig fields"):
        dance_vae_preset("tiny", width=3)
    with pytest.raises(ConfigError, match="position_init must be"):
        DanceVAEConfig(position_init="learned")
    with pytest.raises(ConfigError, match="norm_first must be a bool"):
        DanceVAEConfig(norm_first=1)
    with pytest.raises(ConfigError, match="logvar_offset must be a finite"):
        DanceVAEConfig(logvar_offset=float("nan"))


def test_training_speed_options():
    """Pre-norm layers, sinusoidal position init and the log σ² offset: same parameters, the stated effects."""
    torch.manual_seed(0)
    base = dance_vae_preset("tiny", norm_first=False, position_init="uniform", logvar_offset=0.0)
    fast = dance_vae_preset("tiny")  # pre-norm, sinusoidal init, offset −6
    a, b = DanceVAE(base), DanceVAE(fast)
    assert [(k, v.shape) for k, v in a.state_dict().items()] == [(k, v.shape) for k, v in b.state_dict().items()]
    assert all(layer.norm_first for layer in b.encoder.input_blocks)
    assert not any(layer.norm_first for layer in a.decoder.output_blocks)
    torch.testing.assert_close(b.decoder_positions[:3, :2], torch.tensor([[0.0, 1.0], [0.8415, 0.5403],
                                                                            [0.9093, -0.4161]]), atol=1e-4, rtol=0)
    assert 0 <= float(a.decoder_positions.detach().min()) and float(a.decoder_positions.detach().max()) <= 1  # U(0, 1)
    x = torch.randn(2, 6, 219)
    a.eval()  # the offset is a constant, not a parameter:
    mu_a, lv_a = a.encode(x)
    c = DanceVAE(dataclasses.replace(base, logvar_offset=-6.0)).eval()
    c.load_state_dict(a.state_dict())
    mu_c, lv_c = c.encode(x)
    torch.testing.assert_close(mu_c, mu_a)
    torch.testing.assert_close(lv_c, lv_a - 6.0)


@pytest.fixture
def vae() -> DanceVAE:
    torch.manual_seed(1)
    return DanceVAE(dance_vae_preset("tiny")).eval()


def test_shapes_and_reparameterisation(vae):
    x = torch.randn(3, 40, 219)
    mu, logvar = vae.encode(x)
    assert mu.shape == logvar.shape == (3, 1, 32)
    g = torch.Generator().manual_seed(5)
    z1 = vae.sample(mu, logvar, generator=g)
    z2 = vae.sample(mu, logvar, generator=torch.Generator().manual_seed(5))
    assert torch.equal(z1, z2)
    eps = torch.randn(mu.shape, generator=torch.Generator().manual_seed(5))
    torch.testing.assert_close(z1, mu + torch.exp(0.5 * logvar) * eps)
    assert vae.decode(z1, 55).shape == (3, 55, 219)
    x_hat, *_ = vae(x)
    assert x_hat.shape == x.shape


def test_several_latent_tokens_are_ordered():
    torch.manual_seed(2)
    vae = DanceVAE(dance_vae_preset("tiny", n_latent_tokens=3)).eval()
    mu, logvar = vae.encode(torch.randn(2, 30, 219))
    assert mu.shape == (2, 3, 32) and vae.latent_positions is not None
    swapped = mu[:, [1, 0, 2]]
    assert not torch.allclose(vae.decode(mu, 30), vae.decode(swapped, 30))  # the latent tokens have positions


def test_padded_frames_do_not_change_valid_results(vae):
    x = torch.randn(2, 30, 219)
    lengths = torch.tensor([30, 17])
    mu, logvar = vae.encode(x, lengths=lengths)
    junk = x.clone()
    junk[1, 17:] = 1e3  # anything in the padded frames
    mu_j, logvar_j = vae.encode(junk, lengths=lengths)
    mu_short, _ = vae.encode(x[1:, :17])
    torch.testing.assert_close(mu_j, mu)
    torch.testing.assert_close(logvar_j, logvar)
    torch.testing.assert_close(mu_short[0], mu[1], atol=1e-5, rtol=1e-5)
    out = vae.decode(mu, 30, lengths=lengths)
    assert torch.count_nonzero(out[1, 17:]) == 0
    torch.testing.assert_close(out[1, :17], vae.decode(mu[1:], 17)[0], atol=1e-5, rtol=1e-5)
    mask = torch.arange(30)[None] < lengths[:, None]
    torch.testing.assert_close(vae.encode(x, mask=mask)[0], mu)


def test_bad_inputs(vae):
    with pytest.raises(ConfigError, match=r"\(B, T, 219\)"):
        vae.encode(torch.randn(2, 10, 216))
    with pytest.raises(ConfigError, match="1 … 498 frames"):
        vae.encode(torch.randn(1, 499, 219))
    with pytest.raises(ConfigError, match="lengths must be in"):
        vae.encode(torch.randn(2, 10, 219), lengths=torch.tensor([10, 0]))
    with pytest.raises(ConfigError, match="not both"):
        vae.encode(torch.randn(1, 10, 219), lengths=torch.tensor([3]), mask=torch.ones(1, 10, dtype=torch.bool))
    with pytest.raises(ConfigError, match="latents must have shape"):
        vae.decode(torch.randn(2, 2, 32), 10)
    with pytest.raises(ConfigError, match="n_frames"):
        vae.decode(torch.randn(2, 1, 32), 0)
    with pytest.raises(ConfigError, match="floating point"):
        vae.encode(torch.ones(1, 4, 219, dtype=torch.long))
    with pytest.raises(ConfigError, match="mask must be"):
        frame_mask(2, 5, mask=torch.ones(2, 4, dtype=torch.bool))
    with pytest.raises(ConfigError, match="at least one valid frame"):
        frame_mask(1, 3, mask=torch.zeros(1, 3, dtype=torch.bool))
    with pytest.raises(ConfigError, match="DanceVAEConfig"):
        DanceVAE(dataclasses.asdict(dance_vae_preset("tiny")))  # type: ignore[arg-type]


def test_local_latent_layout_is_local():
    """latent_layout="local": token k encodes segment k only; a latent token reaches the frames of the segments
    within n_layers × local_reach of its own (self-attention adds local_reach per layer)."""
    torch.manual_seed(3)
    cfg = dance_vae_preset("tiny", n_latent_tokens=8, latent_layout="local")
    vae = DanceVAE(cfg).eval()
    four = DanceVAE(dataclasses.replace(cfg, n_latent_tokens=4))
    assert four.segments(10).tolist() == [0, 0, 0, 1, 1, 2, 2, 2, 3, 3]  # ⌊t·L/T⌋
    x = torch.randn(2, 40, 219)  # 8 segments of 5 frames
    mu, logvar = vae.encode(x)
    x2 = x.clone()
    x2[:, 10:15] += 1.0  # segment 2
    mu2, logvar2 = vae.encode(x2)
    changed = ((mu2 - mu).abs().amax(dim=(0, 2)) > 0) | ((logvar2 - logvar).abs().amax(dim=(0, 2)) > 0)
    assert changed.tolist() == [k == 2 for k in range(8)]
    z = mu.clone()
    z[:, 1] += 1.0
    diff = (vae.decode(z, 40) - vae.decode(mu, 40)).abs().amax(dim=(0, 2)).reshape(8, 5).amax(dim=1)
    reach = cfg.n_layers * cfg.local_reach  # 3
    assert (diff[: 1 + reach + 1] > 0).all() and (diff[1 + reach + 1:] == 0).all()
    glob = DanceVAE(dataclasses.replace(cfg, latent_layout="global")).eval()
    glob.load_state_dict(vae.state_dict())  # same parameters: the layout is only a mask
    assert not torch.allclose(glob.encode(x)[0], mu)


def test_local_latent_layout_with_padding():
    torch.manual_seed(4)
    vae = DanceVAE(dance_vae_preset("tiny", n_latent_tokens=4, latent_layout="local", local_reach=0)).eval()
    x = torch.randn(2, 20, 219)
    lengths = torch.tensor([20, 3])  # row 1: segments 1–3 are all padding
    mu, logvar = vae.encode(x, lengths=lengths)
    junk = x.clone()
    junk[1, 3:] = 1e3
    mu_j, _ = vae.encode(junk, lengths=lengths)
    assert torch.isfinite(mu).all() and torch.isfinite(logvar).all()
    torch.testing.assert_close(mu_j, mu)
    out = vae.decode(mu, 20, lengths=lengths)
    assert torch.isfinite(out).all() and torch.count_nonzero(out[1, 3:]) == 0
    vae.train()
    x_hat, *_ = vae(x, lengths=lengths)
    x_hat.sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in vae.parameters() if p.grad is not None)


def test_local_latent_layout_errors():
    with pytest.raises(ConfigError, match="latent_layout must be 'global' or 'local'"):
        DanceVAEConfig(latent_layout="temporal")
    with pytest.raises(ConfigError, match="local_reach must be an integer >= 0"):
        DanceVAEConfig(local_reach=-1)
    vae = DanceVAE(dance_vae_preset("tiny", n_latent_tokens=4, latent_layout="local"))
    with pytest.raises(ConfigError, match="needs windows of at least 4 frames, got 3"):
        vae.encode(torch.randn(1, 3, 219))
    with pytest.raises(ConfigError, match="needs windows of at least 4 frames, got 2"):
        vae.decode(torch.randn(1, 4, 32), 2)
    assert DanceVAEConfig.from_dict({"n_latent_tokens": 2}).latent_layout == "global"  # older checkpoints
