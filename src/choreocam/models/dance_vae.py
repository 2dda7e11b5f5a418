"""EnchantDance's Dance VAE: transformer encoder and decoder with U-Net-style skip stacks (spec dance.md §5.1).

With ``d = d_model``, ``L = n_latent_tokens`` and ``x`` a ``(B, T, input_dim)`` batch of frame vectors
(219-d: root translation ‖ 24 row-major rotation matrices, :data:`~choreocam.data.representations.ENCHANTDANCE_219`;
the release trains on the 216 rotation channels only) and a ``(B, T)`` validity mask:

Encoder
  1. ``h = Linear(input_dim → d)(x)``.
  2. Prepend ``2L`` learned distribution tokens (N(0, 1) init): the first ``L`` become μ, the next ``L`` log σ².
  3. Add the first ``T + 2L`` rows of a learned position table (``max_positions × d``, U(0, 1) init, or the
     sin/cos table with ``position_init="sinusoidal"``).
  4. Skip stack (below) of post-norm encoder layers with a key-padding mask (the distribution tokens are
     always visible), final LayerNorm.
  5. ``μ = out[:, :L]``, ``log σ² = out[:, L:2L] + logvar_offset`` (0 in the release); :meth:`DanceVAE.sample`
     draws ``z = μ + exp(½ log σ²)·ε``.

Decoder
  1. Queries: zeros ``(B, T, d)`` plus the first ``T`` rows of a second learned position table.
  2. Skip stack of post-norm decoder layers (self-attention with the query key-padding mask →
     cross-attention to the ``L`` latent tokens → FFN), final LayerNorm.
  3. ``x̂ = Linear(d → input_dim)``; padded frames are set to 0.

**Skip stack** (the paper's "long skip connection … inspired by UNet"; the release's pattern):
``n_layers = 2k + 1`` layers as ``k`` input blocks, one middle block and ``k`` output blocks. Each input
block's output is pushed on a stack; before each output block the current state is concatenated with the
popped input-block output and mapped back by ``Linear(2d → d)``. Every matrix inside a stack (attention
projections, FFN and skip Linears) is Xavier-uniform initialised; the input and output Linears keep
PyTorch's default initialisation. Layers: d model width, ``n_heads`` heads, FFN ``ffn_dim``, GELU,
dropout everywhere, LayerNorm after every residual sum (post-norm, DETR / ``normalize_before: false``; pre-norm
with ``norm_first``, which trains faster at small budgets).

With ``L > 1`` (long windows: more information than one 256-d token) the decoder's memory gets a
learned ``L × d`` position table (N(0, 0.02²) init) so that the latent tokens are ordered; with ``L = 1``
there is none and the parameter count is the release's (18 008 024 for ``input_dim = 216``;
18 009 563 for the paper's 219).

**Local latent layout** (``latent_layout="local"``, our option; the paper's latent is global). The T frames are
cut into L contiguous segments, frame t in segment ``⌊t·L/T⌋`` (T the padded length). Every attention of the
encoder is block-diagonal by segment (token pair k and the frames of segment k see only each other), so latent
token k is a function of segment k alone. In the decoder, each frame's self- and cross-attention see the frames
and latent tokens of the segments within ``local_reach`` (r) of its own, so after n layers latent token k
reaches the frames of segments ``k ± n·r``. The parameters are the same as the global layout's; only the
attention masks differ. A time-local latent lets a denoiser line each latent token up with its music
(``LatentDenoiserConfig.latent_frames``), which a global latent, where the beat phase is entangled with the move
content, does not.

Everything runs batch-first on ``torch.nn.TransformerEncoderLayer`` / ``TransformerDecoderLayer``
(their parameter names; PyTorch's fused inference path may run them in eval mode). Padded frames
never influence valid ones: they are masked out as keys everywhere, and each frame's output depends
only on its own query and the keys.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.dance_denoiser import sinusoidal_positions

__all__ = [
    "DANCE_VAE_PRESETS",
    "DanceVAE",
    "DanceVAEConfig",
    "DanceVAEFlops",
    "SkipStack",
    "dance_vae_flops",
    "dance_vae_preset",
    "frame_mask",
]


@dataclass(frozen=True)
class DanceVAEConfig:
    """Everything that defines a Dance VAE; saved in every checkpoint (:meth:`to_dict`).

    The defaults are the paper architecture (spec §5.1) on the 219-d vector (translation kept).
    """

    input_dim: int = 219
    """Channels per frame (219: translation + 24 matrices; 216 reproduces the release)."""
    d_model: int = 256
    """Model width d, also the width of each latent token."""
    n_layers: int = 9
    """Layers per skip stack, odd: ``(n_layers − 1)/2`` input blocks, 1 middle, the same number of output blocks."""
    n_heads: int = 4
    """Attention heads (must divide ``d_model``)."""
    ffn_dim: int = 1024
    """Hidden width of each feed-forward block."""
    dropout: float = 0.1
    """Dropout probability (residual branches, FFN hidden, attention weights)."""
    n_latent_tokens: int = 1
    """Latent tokens L (the latent is L × d_model)."""
    max_positions: int = 500
    """Rows of each learned position table: windows may have up to ``max_positions − 2L`` frames."""
    layer_norm_eps: float = 1e-5
    """Epsilon of every LayerNorm."""
    position_init: str = "uniform"
    """Initial values of both learned position tables: ``"uniform"`` U(0, 1) (the release) or ``"sinusoidal"``
    (the fixed sin/cos table, still learned), which gives the decoder's zero queries a smooth time code to start
    from."""
    norm_first: bool = False
    """Pre-norm layers (LayerNorm before each sub-block) instead of the release's post-norm ones."""
    logvar_offset: float = 0.0
    """Constant added to the encoder's log σ² token (0: the release). A negative offset starts the posterior
    narrow (−6: σ ≈ 0.05 instead of ≈ 1): the final LayerNorm normalises the μ and log σ² tokens alike, so
    without it σ shrinks only as fast as the LayerNorm's bias can move, thousands of steps."""

    latent_layout: str = "global"
    """``"global"`` (the paper's): every latent token may carry any part of the window. ``"local"`` (our option):
    the window's T frames are cut into L contiguous segments (frame t in segment ``⌊t·L/T⌋``, T the padded
    length) and latent token k encodes segment k only; the decoder rebuilds each frame from the latent tokens and
    frames of the segments within ``local_reach`` of its own (module docstring). A latent laid out in time, which a
    denoiser can align with the music frame by frame (``LatentDenoiserConfig.latent_frames``)."""
    local_reach: int = 1
    """With ``latent_layout="local"``: how many neighbouring segments on each side the decoder sees (≥ 0)."""

    def __post_init__(self) -> None:
        if self.latent_layout not in ("global", "local"):
            raise ConfigError(f"DanceVAEConfig.latent_layout must be 'global' or 'local', got {self.latent_layout!r}")
        if isinstance(self.local_reach, bool) or not isinstance(self.local_reach, int) or self.local_reach < 0:
            raise ConfigError(f"DanceVAEConfig.local_reach must be an integer >= 0, got {self.local_reach!r}")
        if self.position_init not in ("uniform", "sinusoidal"):
            raise ConfigError(f"DanceVAEConfig.position_init must be 'uniform' or 'sinusoidal', "
                              f"got {self.position_init!r}")
        if self.position_init == "sinusoidal" and self.d_model % 2:
            raise ConfigError(f"DanceVAEConfig: sinusoidal positions need an even d_model, got {self.d_model}")
        if not isinstance(self.norm_first, bool):
            raise ConfigError(f"DanceVAEConfig.norm_first must be a bool, got {self.norm_first!r}")
        off = self.logvar_offset
        if not (isinstance(off, int | float) and not isinstance(off, bool) and math.isfinite(off)):
            raise ConfigError(f"DanceVAEConfig.logvar_offset must be a finite number, got {off!r}")
        for name in ("input_dim", "d_model", "n_layers", "n_heads", "ffn_dim", "n_latent_tokens", "max_positions"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"DanceVAEConfig.{name} must be a positive integer, got {value!r}")
        if self.n_layers % 2 == 0:
            raise ConfigError(f"DanceVAEConfig.n_layers must be odd (k input + 1 middle + k output blocks), "
                              f"got {self.n_layers}")
        if self.d_model % self.n_heads:
            raise ConfigError(f"DanceVAEConfig: n_heads={self.n_heads} does not divide d_model={self.d_model}")
        if not (isinstance(self.dropout, int | float) and not isinstance(self.dropout, bool)
                and 0.0 <= self.dropout < 1.0):
            raise ConfigError(f"DanceVAEConfig.dropout must be in [0, 1), got {self.dropout!r}")
        eps = self.layer_norm_eps
        if not (isinstance(eps, int | float) and not isinstance(eps, bool) and math.isfinite(eps) and eps > 0):
            raise ConfigError(f"DanceVAEConfig.layer_norm_eps must be a positive finite number, got {eps!r}")
        if self.max_positions <= 2 * self.n_latent_tokens:
            raise ConfigError(f"DanceVAEConfig.max_positions={self.max_positions} leaves no room for frames after "
                              f"the {2 * self.n_latent_tokens} distribution tokens")

    @property
    def latent_shape(self) -> tuple[int, int]:
        """``(L, d_model)``: the shape of one window's latent."""
        return (self.n_latent_tokens, self.d_model)

    @property
    def max_frames(self) -> int:
        """Longest window the encoder accepts (``max_positions − 2L``)."""
        return self.max_positions - 2 * self.n_latent_tokens

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> DanceVAEConfig:
        """Rebuild a config written by :meth:`to_dict`; missing fields take their defaults.

        Raises:
            FormatError: ``data`` is not a mapping or has a field this version does not know.
            ConfigError: a value is out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the Dance VAE config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown DanceVAEConfig fields {unknown}; written by a newer version?")
        return cls(**dict(data))


#: Named architectures. ``paper``: spec §5.1 on the 219-d vector (d 256, 9 = 4 + 1 + 4 layers, 4 heads, FFN
#: 1024, one latent token), the release's post-norm layers and U(0, 1) position tables. ``tiny``: d 32,
#: 3 = 1 + 1 + 1 layers, 2 heads, FFN 64, for CPU tests and CPU-budget runs, with the options that make it train
#: in hundreds instead of thousands of steps: pre-norm, sinusoidal position init, log σ² offset −6.
DANCE_VAE_PRESETS: Mapping[str, DanceVAEConfig] = {
    "paper": DanceVAEConfig(),
    "tiny": DanceVAEConfig(d_model=32, n_layers=3, n_heads=2, ffn_dim=64, norm_first=True,
                           position_init="sinusoidal", logvar_offset=-6.0),
}


def dance_vae_preset(name: str, **overrides: Any) -> DanceVAEConfig:
    """A named architecture (:data:`DANCE_VAE_PRESETS`), with fields replaced by ``overrides``
    (e.g. ``input_dim=216``, ``n_latent_tokens=4``).

    Raises:
        ConfigError: unknown preset or field, or a value out of range.
    """
    if name not in DANCE_VAE_PRESETS:
        raise ConfigError(f"unknown Dance VAE preset {name!r}; expected one of {', '.join(DANCE_VAE_PRESETS)}")
    known = {f.name for f in dataclasses.fields(DanceVAEConfig)}
    bad = sorted(set(overrides) - known)
    if bad:
        raise ConfigError(f"dance_vae_preset: unknown DanceVAEConfig fields {bad}")
    return dataclasses.replace(DANCE_VAE_PRESETS[name], **overrides)


def frame_mask(batch: int, n_frames: int, *, lengths: Tensor | None = None, mask: Tensor | None = None,
               device: torch.device | None = None) -> Tensor:
    """The ``(B, T)`` validity mask (True = a real frame) from ``lengths`` ``(B,)`` or ``mask`` ``(B, T)``.

    With neither, every frame is valid. Giving both is an error.

    Raises:
        ConfigError: both given, wrong shapes, lengths outside 1 … T, or a mask row without a valid frame.
    """
    if lengths is not None and mask is not None:
        raise ConfigError("give lengths or mask, not both")
    if mask is not None:
        if not isinstance(mask, Tensor) or tuple(mask.shape) != (batch, n_frames):
            shape = tuple(mask.shape) if isinstance(mask, Tensor) else type(mask).__name__
            raise ConfigError(f"mask must be a ({batch}, {n_frames}) bool tensor, got {shape}")
        m = mask.to(device=device, dtype=torch.bool)
    elif lengths is not None:
        if not isinstance(lengths, Tensor) or tuple(lengths.shape) != (batch,) or lengths.is_floating_point():
            shape = tuple(lengths.shape) if isinstance(lengths, Tensor) else type(lengths).__name__
            raise ConfigError(f"lengths must be a ({batch},) integer tensor, got {shape}")
        if bool((lengths < 1).any()) or bool((lengths > n_frames).any()):
            raise ConfigError(f"lengths must be in 1 … {n_frames}, got {lengths.tolist()}")
        m = torch.arange(n_frames, device=device)[None, :] < lengths.to(device)[:, None]
    else:
        return torch.ones(batch, n_frames, dtype=torch.bool, device=device)
    if not bool(m.any(dim=1).all()):
        raise ConfigError("every row of the mask needs at least one valid frame")
    return m


class SkipStack(nn.Module):
    """``2k + 1`` transformer layers as k input blocks, a middle block and k output blocks with skip Linears.

    Args:
        layers: the ``2k + 1`` layers (all ``TransformerEncoderLayer`` or all ``TransformerDecoderLayer``).
        d_model: width (skip Linears map 2d → d).
        eps: epsilon of the final LayerNorm.

    Every parameter with more than one dimension is Xavier-uniform initialised.
    """

    def __init__(self, layers: list[nn.Module], d_model: int, *, eps: float) -> None:
        super().__init__()
        if len(layers) % 2 == 0:
            raise ConfigError(f"SkipStack needs an odd number of layers, got {len(layers)}")
        k = len(layers) // 2
        self.input_blocks = nn.ModuleList(layers[:k])
        self.middle_block = layers[k]
        self.output_blocks = nn.ModuleList(layers[k + 1:])
        self.skip_linears = nn.ModuleList(nn.Linear(2 * d_model, d_model) for _ in range(k))
        self.norm = nn.LayerNorm(d_model, eps=eps)
        for p in self.parameters():
            if p.dim() > 1:
                nn.init.xavier_uniform_(p)

    def forward(self, x: Tensor, **kwargs: Any) -> Tensor:
        """Run the stack; ``kwargs`` go to every layer (``src_key_padding_mask``, ``memory``, …)."""
        skips = []
        for layer in self.input_blocks:
            x = layer(x, **kwargs)
            skips.append(x)
        x = self.middle_block(x, **kwargs)
        for layer, linear in zip(self.output_blocks, self.skip_linears, strict=True):
            x = layer(linear(torch.cat([x, skips.pop()], dim=-1)), **kwargs)
        return self.norm(x)


class DanceVAE(nn.Module):
    """The Dance VAE (module docstring; spec §5.1).

    Args:
        config: the architecture; kept as ``self.config``.
    """

    def __init__(self, config: DanceVAEConfig) -> None:
        super().__init__()
        if not isinstance(config, DanceVAEConfig):
            raise ConfigError(f"DanceVAE needs a DanceVAEConfig, got {type(config).__name__}")
        self.config = c = config
        d = c.d_model

        def layer_args() -> dict[str, Any]:
            return dict(d_model=d, nhead=c.n_heads, dim_feedforward=c.ffn_dim, dropout=c.dropout,
                        activation="gelu", layer_norm_eps=c.layer_norm_eps, batch_first=True,
                        norm_first=c.norm_first)

        self.input_proj = nn.Linear(c.input_dim, d)
        self.dist_tokens = nn.Parameter(torch.randn(2 * c.n_latent_tokens, d))
        self.encoder_positions = nn.Parameter(self._position_table())
        self.encoder = SkipStack([nn.TransformerEncoderLayer(**layer_args()) for _ in range(c.n_layers)], d,
                                 eps=c.layer_norm_eps)
        self.decoder_positions = nn.Parameter(self._position_table())
        self.latent_positions = (nn.Parameter(0.02 * torch.randn(c.n_latent_tokens, d))
                                 if c.n_latent_tokens > 1 else None)
        self.decoder = SkipStack([nn.TransformerDecoderLayer(**layer_args()) for _ in range(c.n_layers)], d,
                                 eps=c.layer_norm_eps)
        self.output_proj = nn.Linear(d, c.input_dim)

    def _position_table(self) -> Tensor:
        c = self.config
        if c.position_init == "uniform":
            return torch.rand(c.max_positions, c.d_model)
        return sinusoidal_positions(c.max_positions, c.d_model)

    # -- validation ---------------------------------------------------------------------------------
    def _check_motion(self, x: Tensor) -> None:
        c = self.config
        if not isinstance(x, Tensor) or x.ndim != 3 or x.shape[2] != c.input_dim:
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise ConfigError(f"DanceVAE: motion must have shape (B, T, {c.input_dim}), got {shape}")
        if not x.is_floating_point():
            raise ConfigError(f"DanceVAE: motion must be floating point, got {x.dtype}")
        if not 1 <= x.shape[1] <= c.max_frames:
            raise ConfigError(f"DanceVAE: windows must have 1 … {c.max_frames} frames (max_positions "
                              f"{c.max_positions}), got {x.shape[1]}")

    def _check_latent(self, z: Tensor) -> None:
        shape = self.config.latent_shape
        if not isinstance(z, Tensor) or z.ndim != 3 or tuple(z.shape[1:]) != shape:
            got = tuple(z.shape) if isinstance(z, Tensor) else type(z).__name__
            raise ConfigError(f"DanceVAE: latents must have shape (B, {shape[0]}, {shape[1]}), got {got}")

    def segments(self, n_frames: int, *, device: torch.device | None = None) -> Tensor:
        """``(n_frames,)`` int64: the latent segment ``⌊t·L/n_frames⌋`` of each frame (``latent_layout="local"``).

        Raises:
            ConfigError: fewer frames than latent tokens.
        """
        n_latent = self.config.n_latent_tokens
        if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < n_latent:
            raise ConfigError(f"DanceVAE: a local latent of {n_latent} tokens needs windows of at least {n_latent} "
                              f"frames, got {n_frames!r}")
        return torch.div(torch.arange(n_frames, device=device) * n_latent, n_frames, rounding_mode="floor")

    def _local_mask(self, q_seg: Tensor, k_seg: Tensor, reach: int, key_pad: Tensor | None = None) -> Tensor:
        """Attention mask (True = blocked) of queries and keys in segments more than ``reach`` apart.

        With ``key_pad`` ``(B, S)`` (self-attention, True = padded) padded keys are blocked too, except each
        query's own key (a padded query then still has a key: no NaN), as one ``(B·heads, S, S)`` mask.
        """
        blocked = (q_seg[:, None] - k_seg[None, :]).abs() > reach
        if key_pad is None or key_pad.device.type == "meta" or not bool(key_pad.any()):  # (meta: FLOP counts)
            return blocked
        eye = torch.eye(blocked.shape[0], dtype=torch.bool, device=blocked.device)
        full = (blocked[None] | key_pad[:, None, :]) & ~eye[None]
        return full.repeat_interleave(self.config.n_heads, dim=0)

    # -- the three parts ----------------------------------------------------------------------------
    def encode(self, x: Tensor, *, lengths: Tensor | None = None, mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Posterior parameters of a batch of windows.

        Args:
            x: ``(B, T, input_dim)`` frame vectors (padded frames may hold anything).
            lengths: ``(B,)`` valid frames per window, or
            mask: ``(B, T)`` bool, True = valid; neither: every frame is valid.

        Returns:
            ``(mu, logvar)``, each ``(B, L, d_model)``.

        Raises:
            ConfigError: wrong shapes, too many frames, or a bad mask.
        """
        self._check_motion(x)
        c = self.config
        b, n = x.shape[0], x.shape[1]
        valid = frame_mask(b, n, lengths=lengths, mask=mask, device=x.device)
        n_dist = 2 * c.n_latent_tokens
        h = self.input_proj(x)
        tokens = torch.cat([self.dist_tokens.to(h.dtype).expand(b, -1, -1), h], dim=1)
        tokens = tokens + self.encoder_positions[: n + n_dist].to(h.dtype)
        pad = torch.cat([torch.zeros(b, n_dist, dtype=torch.bool, device=x.device), ~valid], dim=1)
        if c.latent_layout == "global":
            out = self.encoder(tokens, src_key_padding_mask=pad)
        else:  # block-diagonal: token pair k and the frames of segment k see only each other
            lat = torch.arange(c.n_latent_tokens, device=x.device)
            seg = torch.cat([lat, lat, self.segments(n, device=x.device)])
            out = self.encoder(tokens, src_mask=self._local_mask(seg, seg, 0, pad))
        return out[:, : c.n_latent_tokens], out[:, c.n_latent_tokens: n_dist] + c.logvar_offset

    @staticmethod
    def sample(mu: Tensor, logvar: Tensor, *, generator: torch.Generator | None = None) -> Tensor:
        """Reparameterised draw ``z = μ + exp(½ log σ²)·ε`` (differentiable in μ and log σ²).

        Args:
            mu, logvar: ``(B, L, d)`` from :meth:`encode`.
            generator: source of ε (``None``: torch's global generator).

        Raises:
            ConfigError: the shapes differ.
        """
        if mu.shape != logvar.shape:
            raise ConfigError(f"DanceVAE.sample: mu {tuple(mu.shape)} and logvar {tuple(logvar.shape)} differ")
        eps = torch.randn(mu.shape, generator=generator, dtype=mu.dtype, device=mu.device)
        return mu + torch.exp(0.5 * logvar) * eps

    def decode(self, z: Tensor, n_frames: int, *, lengths: Tensor | None = None,
               mask: Tensor | None = None) -> Tensor:
        """Frame vectors from latents.

        Args:
            z: ``(B, L, d_model)`` latents.
            n_frames: T, frames to decode (at most ``max_positions``).
            lengths, mask: which of the T frames are valid (as :meth:`encode`); padded frames are 0.

        Returns:
            ``(B, T, input_dim)``.

        Raises:
            ConfigError: wrong shapes or a bad frame count.
        """
        self._check_latent(z)
        c = self.config
        if isinstance(n_frames, bool) or not isinstance(n_frames, int) or not 1 <= n_frames <= c.max_positions:
            raise ConfigError(f"DanceVAE.decode: n_frames must be an integer in 1 … {c.max_positions}, "
                              f"got {n_frames!r}")
        b = z.shape[0]
        valid = frame_mask(b, n_frames, lengths=lengths, mask=mask, device=z.device)
        queries = self.decoder_positions[:n_frames].to(z.dtype).expand(b, -1, -1)  # zeros + positions
        memory = z if self.latent_positions is None else z + self.latent_positions.to(z.dtype)
        if c.latent_layout == "global":
            out = self.decoder(queries, memory=memory, tgt_key_padding_mask=~valid)
        else:  # each frame sees the frames and latent tokens of the segments within local_reach of its own
            seg = self.segments(n_frames, device=z.device)
            lat = torch.arange(c.n_latent_tokens, device=z.device)
            out = self.decoder(queries, memory=memory, tgt_mask=self._local_mask(seg, seg, c.local_reach, ~valid),
                               memory_mask=self._local_mask(seg, lat, c.local_reach))
        return self.output_proj(out) * valid[..., None].to(z.dtype)

    def forward(self, x: Tensor, *, lengths: Tensor | None = None, mask: Tensor | None = None,
                generator: torch.Generator | None = None) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Encode, draw z, decode: ``(x̂ (B, T, input_dim), mu, logvar, z)``."""
        mu, logvar = self.encode(x, lengths=lengths, mask=mask)
        z = self.sample(mu, logvar, generator=generator)
        return self.decode(z, x.shape[1], lengths=lengths, mask=mask), mu, logvar, z


@dataclass(frozen=True)
class DanceVAEFlops:
    """FLOPs (2 per multiply-add, PyTorch's FLOP counter, attention included) of one window at batch 1."""

    encode: int
    decode: int


def dance_vae_flops(config: DanceVAEConfig, n_frames: int) -> DanceVAEFlops:
    """Count the FLOPs of :meth:`DanceVAE.encode` and :meth:`DanceVAE.decode` for one ``n_frames`` window.

    The model is built on the ``meta`` device (nothing is allocated or computed).

    Raises:
        ConfigError: not a config, or ``n_frames`` outside ``1 … max_frames``.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(config, DanceVAEConfig):
        raise ConfigError(f"dance_vae_flops needs a DanceVAEConfig, got {type(config).__name__}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or not 1 <= n_frames <= config.max_frames:
        raise ConfigError(f"dance_vae_flops: n_frames must be in 1 … {config.max_frames}, got {n_frames!r}")
    with torch.device("meta"):
        model = DanceVAE(config).eval()  # grad mode on: PyTorch's fused path (not counted) stays off
        x = torch.zeros(1, n_frames, config.input_dim)
        with FlopCounterMode(display=False) as enc:
            mu, _ = model.encode(x)
        with FlopCounterMode(display=False) as dec:
            model.decode(mu, n_frames)
    return DanceVAEFlops(encode=int(enc.get_total_flops()), decode=int(dec.get_total_flops()))
