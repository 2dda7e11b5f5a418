"""DanceCamera3D's camera denoiser: a pre-norm FiLM transformer decoder with separated dance and music conditions.

The network of spec ``dancecamera3d.md`` §5.1 (the reference's ``DanceCameraDecoder_SepCFG``), written
from the spec. With ``d = d_model``, ``N = seq_len`` and ``x_t`` a noisy normalised camera
``(B, N, camera_dim)`` (8-d polar ``[d, px, py, pz, rx, ry, rz, fov]`` or 7-d centric
``[rx, ry, rz, fov, ex, ey, ez]``), it predicts the clean camera x̂₀:

1. ``h = Linear(camera_dim → d)(x_t)``.
2. Dance tokens ``P = EncP(Linear(pose_dim → d)(pose))``; rows whose ``keep_pose`` is false get the
   learned ``null_pose_tokens`` (1 × N × d) instead. Music tokens likewise:
   ``M = EncM(Linear(music_dim → d)(music))`` or ``null_music_tokens``. EncP and EncM are separate
   stacks of pre-norm transformer encoder layers (rotary self-attention, FFN d → ffn_dim → d).
3. Fused tokens ``C = Linear(2d → d)(concat(P, M))``.
4. Pooled vectors ``hp = MLPp(mean_time(P))``, ``hm = MLPm(mean_time(M))`` with
   MLP = LayerNorm → Linear(d, d) → SiLU → Linear(d, d); dropped rows get ``null_pose_hidden`` /
   ``null_music_hidden`` (1 × d). ``hc = Linear(2d → d)(concat(hp, hm))``.
5. Time: ``th = Mish(Linear(d → 4d)(SinEmb(t)))``, SinEmb(t) = [sin(t·ω_k), cos(t·ω_k)],
   ω_k = exp(−k·ln(10000)/(d/2 − 1)), k = 0 … d/2 − 1 (sines first). FiLM vector
   ``c_t = Linear(4d → d)(th) + hc``; two time tokens ``T2 = reshape(Linear(4d → 2d)(th), 2 × d)``.
6. Memory ``mem = LayerNorm(concat_time(C, T2))`` (B × (N + 2) × d).
7. ``n_decoder_layers`` FiLM decoder layers, pre-norm:
   ``h ← h + FiLM₁(SelfAttn(LN₁(h)))``, ``h ← h + FiLM₂(CrossAttn(LN₂(h), mem))``,
   ``h ← h + FiLM₃(FFN(LN₃(h)))``, FiLMᵢ(u) = (1 + sᵢ)·u + bᵢ with (sᵢ, bᵢ) = split(Linear(d → 2d)(Mish(c_t))).
   FFN = Linear → GELU (erf) → Dropout → Linear → Dropout; attention outputs are followed by Dropout;
   attention weights have their own dropout (as ``nn.MultiheadAttention``).
8. ``x̂₀ = Linear(d → camera_dim)(h)``.

**Rotary positions** (:class:`RotaryEmbedding`): applied to the whole d-wide layer input of the
queries and keys, before the multi-head projections, never to the values: for 0-based position n,
each pair (u₂ₖ, u₂ₖ₊₁) becomes (u₂ₖ cos θ − u₂ₖ₊₁ sin θ, u₂ₖ₊₁ cos θ + u₂ₖ sin θ), θ = n·θ₀^(−2k/d),
θ₀ = ``rotary_theta`` (10000). In cross-attention the queries use positions 0 … N − 1 and the memory
keys 0 … N − 1 for C and N, N + 1 for the time tokens. No absolute positional encoding.

**Speed structure.** Everything that depends only on the conditions and the drop masks — the two
encoders, the null substitutions, the fused tokens C and their memory LayerNorm, the pooled vector hc
and, per decoder layer, the cross-attention keys and values of the N condition tokens — is computed
once by :meth:`CameraDenoiser.encode_conditions` into a :class:`ConditionCache`.
:meth:`CameraDenoiser.denoise` then runs only what depends on ``t`` and ``x_t``: the time MLP, c_t = …
+ hc, the FiLM vectors, the two time tokens (normalised, rotated, projected) and the decoder.
``forward`` is exactly ``denoise(x_t, t, encode_conditions(...))``. In eval mode the encoders run only on
the rows whose condition is kept; in training mode they run on every row (so that every parameter
always takes part in the graph, which DDP needs) and dropped rows are replaced afterwards.
:meth:`CameraDenoiser.encode_branches` builds the cache of several condition-dropout branches stacked in one
batch (the three classifier-free-guidance branches: unconditional, dance only, dance + music) while running
each encoder once per window; :class:`CameraDenoiserAdapter` exposes it as the denoiser protocol of
:mod:`choreocam.diffusion.loop`.

Initialisation is PyTorch's default for every layer (attention projections as ``nn.MultiheadAttention``:
Xavier-uniform input projection, zero biases); the four null tensors are drawn from N(0, 1).
The parameter names are this module's own (not the reference's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError

__all__ = [
    "CAMERA_DENOISER_PRESETS",
    "CAMERA_FORMAT_DIMS",
    "MUSIC_FEATURE_DIMS",
    "CameraDenoiser",
    "CameraDenoiserAdapter",
    "CameraDenoiserConfig",
    "CameraFormat",
    "ConditionCache",
    "MusicFeatureKind",
    "RotaryEmbedding",
    "WindowFlops",
    "camera_denoiser_preset",
    "embed_guidance",
    "guidance_mlp",
    "film_decode",
    "flops_per_window",
    "sinusoidal_time_embedding",
]

MusicFeatureKind = Literal["fact35", "bailando438", "jukebox"]
CameraFormat = Literal["polar", "centric"]

#: Width of each music feature kind (the same numbers as ``choreocam.audio.features.FEATURE_DIMS``,
#: repeated here because models may not import ``audio``; a test checks that they agree).
MUSIC_FEATURE_DIMS: Mapping[str, int] = {"fact35": 35, "bailando438": 438, "jukebox": 4800}
#: Width of each camera target: polar ``[d, px, py, pz, rx, ry, rz, fov]``, centric ``[rx, ry, rz, fov, ex, ey, ez]``.
CAMERA_FORMAT_DIMS: Mapping[str, int] = {"polar": 8, "centric": 7}


# -- configuration -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraDenoiserConfig:
    """Everything that defines a camera denoiser; saved in every checkpoint (:meth:`to_dict`).

    The defaults are the reference architecture (``paper``) with the 35-d FACT music features.
    """

    music_features: MusicFeatureKind = "fact35"
    """Music feature kind: ``"fact35"`` (35-d), ``"bailando438"`` (438-d) or ``"jukebox"`` (4800-d)."""
    camera_format: CameraFormat = "polar"
    """Camera target: ``"polar"`` (8-d MMD key values) or ``"centric"`` (7-d Euler, fov, eye)."""
    d_model: int = 512
    """Model width d (even: rotary pairs)."""
    n_heads: int = 8
    """Attention heads; must divide ``d_model``."""
    ffn_dim: int = 1024
    """Hidden width of every feed-forward block."""
    n_decoder_layers: int = 8
    """FiLM decoder layers."""
    n_pose_encoder_layers: int = 2
    """Transformer encoder layers of the dance condition (EncP)."""
    n_music_encoder_layers: int = 2
    """Transformer encoder layers of the music condition (EncM)."""
    dropout: float = 0.1
    """Dropout probability everywhere (residual branches, FFN hidden, attention weights)."""
    seq_len: int = 150
    """Frames per window N; the null token tensors have this length, so inputs must too."""
    pose_dim: int = 180
    """Dance condition width (60 joints × 3, normalised)."""
    time_mlp_mult: int = 4
    """The time MLP's hidden width is ``time_mlp_mult · d_model`` (reference: 4 → 2048)."""
    n_time_tokens: int = 2
    """Time tokens appended to the cross-attention memory."""
    rotary_theta: float = 10000.0
    """Base θ₀ of the rotary frequencies θ₀^(−2k/d)."""
    time_embedding_base: float = 10000.0
    """Base of the sinusoidal timestep embedding ω_k = exp(−k·ln(base)/(d/2 − 1))."""
    layer_norm_eps: float = 1e-5
    """Epsilon of every LayerNorm."""
    guidance_embedding: bool = False
    """A guidance-distilled student (``train camera-distill``): the separated-guidance weights (gw1, gw2) are an
    input, embedded like the timestep and added to the time vector (Meng et al. 2023), and one forward with both
    conditions gives the guided x̂₀."""

    def __post_init__(self) -> None:
        if self.music_features not in MUSIC_FEATURE_DIMS:
            raise ConfigError(
                f"CameraDenoiserConfig.music_features must be one of {', '.join(MUSIC_FEATURE_DIMS)}, "
                f"got {self.music_features!r}"
            )
        if self.camera_format not in CAMERA_FORMAT_DIMS:
            raise ConfigError(
                f"CameraDenoiserConfig.camera_format must be 'polar' or 'centric', got {self.camera_format!r}"
            )
        positive = ("d_model", "n_heads", "ffn_dim", "n_decoder_layers", "n_pose_encoder_layers",
                    "n_music_encoder_layers", "seq_len", "pose_dim", "time_mlp_mult", "n_time_tokens")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"CameraDenoiserConfig.{name} must be a positive integer, got {value!r}")
        if self.d_model % 2 or self.d_model < 4:
            raise ConfigError(
                f"CameraDenoiserConfig.d_model must be even and at least 4 (rotary pairs, sin/cos halves), "
                f"got {self.d_model}"
            )
        if self.d_model % self.n_heads:
            raise ConfigError(
                f"CameraDenoiserConfig: n_heads={self.n_heads} does not divide d_model={self.d_model}"
            )
        if not (isinstance(self.dropout, int | float) and not isinstance(self.dropout, bool)
                and 0.0 <= self.dropout < 1.0):
            raise ConfigError(f"CameraDenoiserConfig.dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("rotary_theta", "time_embedding_base", "layer_norm_eps"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0):
                raise ConfigError(f"CameraDenoiserConfig.{name} must be a positive finite number, got {value!r}")
        if not isinstance(self.guidance_embedding, bool):
            raise ConfigError(f"CameraDenoiserConfig.guidance_embedding must be a bool, "
                              f"got {self.guidance_embedding!r}")
        if self.rotary_theta <= 1 or self.time_embedding_base <= 1:
            raise ConfigError("CameraDenoiserConfig: rotary_theta and time_embedding_base must be > 1")

    @property
    def music_dim(self) -> int:
        """Music condition width of :attr:`music_features`."""
        return MUSIC_FEATURE_DIMS[self.music_features]

    @property
    def camera_dim(self) -> int:
        """Camera width of :attr:`camera_format` (8 or 7)."""
        return CAMERA_FORMAT_DIMS[self.camera_format]

    @property
    def head_dim(self) -> int:
        return self.d_model // self.n_heads

    @property
    def memory_len(self) -> int:
        """Cross-attention memory length N + time tokens (reference: 152)."""
        return self.seq_len + self.n_time_tokens

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> CameraDenoiserConfig:
        """Rebuild a config written by :meth:`to_dict`; missing fields take their defaults.

        Raises:
            FormatError: ``data`` is not a mapping or has a field this version does not know.
            ConfigError: a value is out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the camera denoiser config must be a JSON object, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise FormatError(f"{source}: unknown CameraDenoiserConfig fields {unknown}; written by a newer version?")
        return cls(**dict(data))


#: Named architectures. ``paper``: the reference size (d 512, 8 heads, FFN 1024, 8 decoder layers,
#: 2 + 2 encoder layers, dropout 0.1, 150 frames): 55 269 384 parameters with Jukebox features and the
#: polar target. ``tiny``: d 64, 4 heads, FFN 128, 2 decoder layers, 1 + 1 encoder layers, for CPU tests.
CAMERA_DENOISER_PRESETS: Mapping[str, CameraDenoiserConfig] = {
    "paper": CameraDenoiserConfig(),
    "tiny": CameraDenoiserConfig(d_model=64, n_heads=4, ffn_dim=128, n_decoder_layers=2, n_pose_encoder_layers=1,
                                 n_music_encoder_layers=1),
}


def camera_denoiser_preset(
    name: str, *, music_features: MusicFeatureKind = "fact35", camera_format: CameraFormat = "polar"
) -> CameraDenoiserConfig:
    """A named architecture (:data:`CAMERA_DENOISER_PRESETS`) with the given music features and camera target.

    Raises:
        ConfigError: unknown preset, feature kind or camera format.
    """
    if name not in CAMERA_DENOISER_PRESETS:
        raise ConfigError(
            f"unknown camera denoiser preset {name!r}; expected one of {', '.join(CAMERA_DENOISER_PRESETS)}"
        )
    return dataclasses.replace(CAMERA_DENOISER_PRESETS[name], music_features=music_features,
                               camera_format=camera_format)


#: Guidance weights are embedded as sinusoids of ``GUIDANCE_SCALE · w`` (like a timestep: 0 … 3 → 0 … 300).
GUIDANCE_SCALE = 100.0


# -- building blocks ---------------------------------------------------------------------------------
def sinusoidal_time_embedding(t: Tensor, dim: int, *, base: float = 10000.0) -> Tensor:
    """(B,) timesteps → (B, dim) embedding [sin(t·ω_k), cos(t·ω_k)], ω_k = exp(−k·ln(base)/(dim/2 − 1)).

    The sine block comes first; ``dim`` must be even and ≥ 4. Computed in float32.
    """
    if dim % 2 or dim < 4:
        raise ConfigError(f"sinusoidal_time_embedding: dim must be even and >= 4, got {dim}")
    half = dim // 2
    k = torch.arange(half, device=t.device, dtype=torch.float32)
    omega = torch.exp(k * (-math.log(base) / (half - 1)))
    arg = t.to(torch.float32)[:, None] * omega[None, :]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


def guidance_mlp(d: int, width: int, *, n_weights: int = 1) -> nn.Sequential:
    """The guidance embedding of a distilled student: ``n_weights`` sinusoids of width ``d`` → ``width``, its last
    layer at zero (a new student starts as its teacher's conditional branch)."""
    mlp = nn.Sequential(nn.Linear(n_weights * d, d), nn.Mish(), nn.Linear(d, width))
    nn.init.zeros_(mlp[-1].weight)
    nn.init.zeros_(mlp[-1].bias)
    return mlp


def embed_guidance(mlp: nn.Module, guidance: Tensor | float, batch: int, d: int, *, name: str,
                   dtype: torch.dtype, n_weights: int = 1) -> Tensor:
    """Guidance weights — a number (one weight), ``(n_weights,)``, ``(B,)`` (one weight) or ``(B, n_weights)`` —
    through :func:`guidance_mlp`'s ``mlp``: the ``(B, width)`` vector added to the time vector; each weight w is
    embedded as the sinusoids of ``GUIDANCE_SCALE · w``.

    Raises:
        ConfigError: a shape that is none of those.
    """
    g = torch.as_tensor(guidance, dtype=torch.float32)
    if g.ndim == 0 and n_weights == 1:
        g = g.reshape(1, 1).expand(batch, 1)
    elif g.ndim == 1 and g.shape[0] == n_weights:
        g = g.reshape(1, n_weights).expand(batch, n_weights)
    elif g.ndim == 1 and n_weights == 1 and g.shape[0] == batch:
        g = g.reshape(batch, 1)
    if tuple(g.shape) != (batch, n_weights):
        raise ConfigError(f"{name}: guidance must be {n_weights} weight(s) per row, ({n_weights},) or "
                          f"({batch}, {n_weights}), got shape {tuple(g.shape)}")
    dev = next(mlp.parameters()).device
    emb = torch.cat([sinusoidal_time_embedding(g[:, k].to(dev) * GUIDANCE_SCALE, d) for k in range(n_weights)], dim=-1)
    return mlp(emb.to(dtype))


class RotaryEmbedding(nn.Module):
    """Rotary position embedding over the whole feature width (interleaved pairs; module docstring).

    Args:
        dim: feature width (even).
        max_positions: positions precomputed (more are computed on the fly).
        theta: frequency base θ₀; pair k turns by n·θ₀^(−2k/dim) at position n.

    The cos/sin tables are non-persistent buffers: they follow ``.to(device)`` but are not in the
    state dict and not parameters.
    """

    def __init__(self, dim: int, *, max_positions: int, theta: float = 10000.0) -> None:
        super().__init__()
        if dim % 2 or dim < 2:
            raise ConfigError(f"RotaryEmbedding: dim must be even and positive, got {dim}")
        self.dim = dim
        self.theta = float(theta)
        cos, sin = self._tables(max_positions, None)
        self.register_buffer("cos_table", cos, persistent=False)
        self.register_buffer("sin_table", sin, persistent=False)

    def _tables(self, n: int, device: torch.device | None, offset: int = 0) -> tuple[Tensor, Tensor]:
        k = torch.arange(self.dim // 2, dtype=torch.float64, device=device)
        freqs = self.theta ** (-2.0 * k / self.dim)
        pos = torch.arange(offset, offset + n, dtype=torch.float64, device=device)
        angle = (pos[:, None] * freqs[None, :]).repeat_interleave(2, dim=-1)  # (n, dim): pair (2k, 2k+1) shares θ
        return angle.cos().to(torch.float32), angle.sin().to(torch.float32)

    def cos_sin(self, n: int, *, offset: int = 0, dtype: torch.dtype | None = None) -> tuple[Tensor, Tensor]:
        """(n, dim) cosines and sines of positions ``offset … offset + n − 1``."""
        if offset + n <= self.cos_table.shape[0]:
            cos, sin = self.cos_table[offset:offset + n], self.sin_table[offset:offset + n]
        else:
            cos, sin = self._tables(n, self.cos_table.device, offset)
        if dtype is not None:
            cos, sin = cos.to(dtype), sin.to(dtype)
        return cos, sin

    def forward(self, u: Tensor, *, offset: int = 0) -> Tensor:
        """Rotate ``(..., n, dim)`` features at positions ``offset … offset + n − 1`` (along dim −2)."""
        if u.shape[-1] != self.dim:
            raise ConfigError(f"RotaryEmbedding: expected (..., n, {self.dim}), got {tuple(u.shape)}")
        cos, sin = self.cos_sin(u.shape[-2], offset=offset, dtype=u.dtype)
        pairs = u.unflatten(-1, (self.dim // 2, 2))
        turned = torch.stack((-pairs[..., 1], pairs[..., 0]), dim=-1).flatten(-2)  # (u0, u1) → (−u1, u0)
        return u * cos + turned * sin


class RotaryAttention(nn.Module):
    """Multi-head attention with the parameters of ``nn.MultiheadAttention`` (packed input projection, biases).

    Rotary positions are applied by the caller to the query and key *inputs*; values are not rotated.
    """

    def __init__(self, d_model: int, n_heads: int, *, dropout: float) -> None:
        super().__init__()
        self.d_model, self.n_heads, self.dropout = d_model, n_heads, float(dropout)
        self.in_proj_weight = nn.Parameter(torch.empty(3 * d_model, d_model))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * d_model))
        self.out_proj = nn.Linear(d_model, d_model)
        nn.init.xavier_uniform_(self.in_proj_weight)
        nn.init.zeros_(self.out_proj.bias)

    def _heads(self, x: Tensor) -> Tensor:
        return x.unflatten(-1, (self.n_heads, -1)).transpose(-3, -2)  # (B, n, d) → (B, H, n, hd)

    def project(self, x: Tensor, which: slice) -> Tensor:
        """(B, n, d) inputs → (B, H, n, hd) projections with the rows ``which`` of the packed weight."""
        return self._heads(F.linear(x, self.in_proj_weight[which], self.in_proj_bias[which]))

    def query_key(self, qk: Tensor) -> tuple[Tensor, Tensor]:
        """Query and key heads of one (already rotated) input, in one matrix product."""
        d = self.d_model
        both = F.linear(qk, self.in_proj_weight[: 2 * d], self.in_proj_bias[: 2 * d])
        return self._heads(both[..., :d]), self._heads(both[..., d:])

    def query(self, x: Tensor) -> Tensor:
        return self.project(x, slice(0, self.d_model))

    def key(self, x: Tensor) -> Tensor:
        return self.project(x, slice(self.d_model, 2 * self.d_model))

    def value(self, x: Tensor) -> Tensor:
        return self.project(x, slice(2 * self.d_model, 3 * self.d_model))

    def attend(self, q: Tensor, k: Tensor, v: Tensor) -> Tensor:
        """Scaled dot-product attention of (B, H, n, hd) heads, merged and output-projected → (B, n, d)."""
        p = self.dropout if self.training else 0.0
        a = F.scaled_dot_product_attention(q, k, v, dropout_p=p)
        return self.out_proj(a.transpose(-3, -2).flatten(-2))


class FeedForward(nn.Module):
    """Linear → GELU (erf) → Dropout → Linear → Dropout."""

    def __init__(self, d_model: int, ffn_dim: int, *, dropout: float) -> None:
        super().__init__()
        self.linear1 = nn.Linear(d_model, ffn_dim)
        self.linear2 = nn.Linear(ffn_dim, d_model)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x: Tensor) -> Tensor:
        return self.dropout(self.linear2(self.dropout(F.gelu(self.linear1(x)))))


class RotaryEncoderLayer(nn.Module):
    """Pre-norm transformer encoder layer with rotary self-attention: x += SA(LN₁x); x += FFN(LN₂x)."""

    def __init__(self, config: CameraDenoiserConfig, rotary: RotaryEmbedding) -> None:
        super().__init__()
        d, eps = config.d_model, config.layer_norm_eps
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.self_attn = RotaryAttention(d, config.n_heads, dropout=config.dropout)
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.ffn = FeedForward(d, config.ffn_dim, dropout=config.dropout)
        self.dropout = nn.Dropout(config.dropout)
        self._rotary = (rotary,)  # shared, not registered as a child module twice

    def forward(self, x: Tensor) -> Tensor:
        y = self.norm1(x)
        q, k = self.self_attn.query_key(self._rotary[0](y))
        x = x + self.dropout(self.self_attn.attend(q, k, self.self_attn.value(y)))
        return x + self.ffn(self.norm2(x))


class FiLMDecoderLayer(nn.Module):
    """Pre-norm decoder layer whose three residual branches are FiLM-modulated by Mish(c_t) (module docstring)."""

    def __init__(self, config: CameraDenoiserConfig, rotary: RotaryEmbedding) -> None:
        super().__init__()
        d, eps = config.d_model, config.layer_norm_eps
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.self_attn = RotaryAttention(d, config.n_heads, dropout=config.dropout)
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.cross_attn = RotaryAttention(d, config.n_heads, dropout=config.dropout)
        self.norm3 = nn.LayerNorm(d, eps=eps)
        self.ffn = FeedForward(d, config.ffn_dim, dropout=config.dropout)
        self.film1 = nn.Linear(d, 2 * d)
        self.film2 = nn.Linear(d, 2 * d)
        self.film3 = nn.Linear(d, 2 * d)
        self.dropout = nn.Dropout(config.dropout)
        self._rotary = (rotary,)

    def condition_kv(self, memory: Tensor) -> tuple[Tensor, Tensor]:
        """Cross-attention key and value heads of the N normalised condition tokens (positions 0 … N − 1)."""
        return self.cross_attn.key(self._rotary[0](memory)), self.cross_attn.value(memory)

    @staticmethod
    def _film(film: nn.Linear, mish_ct: Tensor, u: Tensor) -> Tensor:
        scale, shift = film(mish_ct).unsqueeze(-2).chunk(2, dim=-1)
        return (1.0 + scale) * u + shift

    def forward(self, h: Tensor, mish_ct: Tensor, cond_k: Tensor, cond_v: Tensor, time_rot: Tensor,
                time_tokens: Tensor) -> Tensor:
        """One layer.

        Args:
            h: (B, N, d) camera tokens.
            mish_ct: (B, d) Mish(c_t).
            cond_k, cond_v: (B, H, N, hd) cached keys and values of the condition memory tokens.
            time_rot: (B, n_time, d) normalised time tokens rotated at positions N, N + 1, ….
            time_tokens: (B, n_time, d) normalised time tokens (unrotated, for the values).
        """
        rot = self._rotary[0]
        y = self.norm1(h)
        q, k = self.self_attn.query_key(rot(y))
        a = self.dropout(self.self_attn.attend(q, k, self.self_attn.value(y)))
        h = h + self._film(self.film1, mish_ct, a)

        y = self.norm2(h)
        q = self.cross_attn.query(rot(y))
        k = torch.cat([cond_k, self.cross_attn.key(time_rot)], dim=-2)
        v = torch.cat([cond_v, self.cross_attn.value(time_tokens)], dim=-2)
        a = self.dropout(self.cross_attn.attend(q, k, v))
        h = h + self._film(self.film2, mish_ct, a)

        return h + self._film(self.film3, mish_ct, self.ffn(self.norm3(h)))


def film_decode(model: nn.Module, x_t: Tensor, t: Tensor | int, cache: Any, *, name: str,
                extra: Tensor | None = None) -> Tensor:
    """The FiLM decoder pass of EDGE-style denoisers (spec dancecamera3d.md §5.1 steps 7–10, dance.md §6.1).

    ``model`` has ``time_mlp``, ``time_cond``, ``time_tokens``, ``memory_norm``, ``rotary``, ``input_proj``,
    ``decoder`` (:class:`FiLMDecoderLayer` s) and ``output_proj``, and a config with ``d_model``,
    ``time_embedding_base``, ``n_time_tokens`` and ``seq_len``; ``cache`` has ``hidden`` (B, d) and per-layer
    ``keys``/``values`` of the condition memory (x_t's shape is the caller's to check).

    Raises:
        ConfigError: ``t`` neither a scalar nor one timestep per row.
    """
    c = model.config
    b = cache.batch_size
    t = torch.as_tensor(t, device=x_t.device)
    if t.ndim == 0:
        t = t.expand(b)
    if tuple(t.shape) != (b,):
        raise ConfigError(f"{name}: t must be a scalar or have shape ({b},), got {tuple(t.shape)}")
    th = F.mish(model.time_mlp(sinusoidal_time_embedding(t, c.d_model, base=c.time_embedding_base).to(x_t.dtype)))
    if extra is not None:  # a (B, time width) vector added to the time vector (a guidance embedding)
        th = th + extra.to(th.dtype)
    mish_ct = F.mish(model.time_cond(th) + cache.hidden)
    tokens = model.memory_norm(model.time_tokens(th).unflatten(-1, (c.n_time_tokens, c.d_model)))
    tokens_rot = model.rotary(tokens, offset=c.seq_len)
    h = model.input_proj(x_t)
    for layer, k, v in zip(model.decoder, cache.keys, cache.values, strict=True):
        h = layer(h, mish_ct, k, v, tokens_rot, tokens)
    return model.output_proj(h)


def _pooled_mlp(d: int, eps: float) -> nn.Sequential:
    return nn.Sequential(nn.LayerNorm(d, eps=eps), nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))


# -- the condition cache -----------------------------------------------------------------------------
@dataclass(frozen=True)
class ConditionCache:
    """What :meth:`CameraDenoiser.denoise` needs of the conditions: independent of ``t`` and ``x_t``.

    Attributes:
        memory: (B, N, d) the condition part of the cross-attention memory, LayerNorm(C).
        hidden: (B, d) pooled condition vector hc (added to the time vector to make c_t).
        keys, values: one (B, H, N, hd) tensor per decoder layer: cross-attention keys (of the rotated
            memory) and values of the N condition tokens.
        keep_pose, keep_music: (B,) bool, which rows used the real dance / music (False: null embeddings).
    """

    memory: Tensor
    hidden: Tensor
    keys: tuple[Tensor, ...]
    values: tuple[Tensor, ...]
    keep_pose: Tensor
    keep_music: Tensor

    @property
    def batch_size(self) -> int:
        return int(self.memory.shape[0])

    def index_select(self, index: Tensor) -> ConditionCache:
        """The cache of the rows ``index`` (a (K,) int64 tensor), e.g. to drop finished windows."""
        def sel(x: Tensor) -> Tensor:
            return x.index_select(0, index.to(x.device))

        return ConditionCache(memory=sel(self.memory), hidden=sel(self.hidden),
                              keys=tuple(sel(k) for k in self.keys), values=tuple(sel(v) for v in self.values),
                              keep_pose=sel(self.keep_pose), keep_music=sel(self.keep_music))

    @staticmethod
    def cat(caches: Sequence[ConditionCache]) -> ConditionCache:
        """Caches of one model stacked along the batch (in the given order)."""
        if not caches:
            raise ConfigError("ConditionCache.cat needs at least one cache")
        n_layers = {len(c.keys) for c in caches}
        if len(n_layers) != 1:
            raise ConfigError(f"ConditionCache.cat: caches come from models with {sorted(n_layers)} decoder layers")
        return ConditionCache(
            memory=torch.cat([c.memory for c in caches]), hidden=torch.cat([c.hidden for c in caches]),
            keys=tuple(torch.cat([c.keys[i] for c in caches]) for i in range(len(caches[0].keys))),
            values=tuple(torch.cat([c.values[i] for c in caches]) for i in range(len(caches[0].values))),
            keep_pose=torch.cat([c.keep_pose for c in caches]), keep_music=torch.cat([c.keep_music for c in caches]),
        )


# -- the model ---------------------------------------------------------------------------------------
class CameraDenoiser(nn.Module):
    """DanceCamera3D's x₀-predicting camera denoiser (module docstring; spec §5.1).

    Args:
        config: the architecture; kept as ``self.config``.
    """

    def __init__(self, config: CameraDenoiserConfig) -> None:
        super().__init__()
        if not isinstance(config, CameraDenoiserConfig):
            raise ConfigError(f"CameraDenoiser needs a CameraDenoiserConfig, got {type(config).__name__}")
        self.config = config
        c = config
        d, n, eps = c.d_model, c.seq_len, c.layer_norm_eps
        self.rotary = RotaryEmbedding(d, max_positions=c.memory_len, theta=c.rotary_theta)
        self.input_proj = nn.Linear(c.camera_dim, d)
        self.pose_proj = nn.Linear(c.pose_dim, d)
        self.music_proj = nn.Linear(c.music_dim, d)
        self.pose_encoder = nn.ModuleList(RotaryEncoderLayer(c, self.rotary) for _ in range(c.n_pose_encoder_layers))
        self.music_encoder = nn.ModuleList(
            RotaryEncoderLayer(c, self.rotary) for _ in range(c.n_music_encoder_layers)
        )
        self.null_pose_tokens = nn.Parameter(torch.randn(1, n, d))
        self.null_music_tokens = nn.Parameter(torch.randn(1, n, d))
        self.null_pose_hidden = nn.Parameter(torch.randn(1, d))
        self.null_music_hidden = nn.Parameter(torch.randn(1, d))
        self.fuse_tokens = nn.Linear(2 * d, d)
        self.pose_pool = _pooled_mlp(d, eps)
        self.music_pool = _pooled_mlp(d, eps)
        self.fuse_hidden = nn.Linear(2 * d, d)
        self.time_mlp = nn.Linear(d, c.time_mlp_mult * d)
        self.time_cond = nn.Linear(c.time_mlp_mult * d, d)
        self.time_tokens = nn.Linear(c.time_mlp_mult * d, c.n_time_tokens * d)
        self.memory_norm = nn.LayerNorm(d, eps=eps)
        self.decoder = nn.ModuleList(FiLMDecoderLayer(c, self.rotary) for _ in range(c.n_decoder_layers))
        self.output_proj = nn.Linear(d, c.camera_dim)
        if c.guidance_embedding:
            self.guidance_mlp = guidance_mlp(d, c.time_mlp_mult * d, n_weights=2)

    def guidance_vector(self, guidance: Tensor, batch: int) -> Tensor:
        """(B, 2) or (2,) weights (gw1, gw2) → the (B, time width) vector added to the time vector.

        Raises:
            ConfigError: the model has no guidance embedding, or a wrong shape.
        """
        if not self.config.guidance_embedding:
            raise ConfigError("CameraDenoiser: this model takes no guidance weights (guidance_embedding is off)")
        return embed_guidance(self.guidance_mlp, guidance, batch, self.config.d_model, name="CameraDenoiser",
                              dtype=self.output_proj.weight.dtype, n_weights=2)

    # -- validation ----------------------------------------------------------------------------------
    def _check_seq(self, x: Tensor, width: int, name: str, batch: int | None = None) -> None:
        if not isinstance(x, Tensor):
            raise ConfigError(f"CameraDenoiser: {name} must be a tensor, got {type(x).__name__}")
        n = self.config.seq_len
        if x.ndim != 3 or x.shape[1] != n or x.shape[2] != width:
            raise ConfigError(f"CameraDenoiser: {name} must have shape (B, {n}, {width}), got {tuple(x.shape)}")
        if batch is not None and x.shape[0] != batch:
            raise ConfigError(f"CameraDenoiser: {name} has batch {x.shape[0]}, expected {batch}")
        if not x.is_floating_point():
            raise ConfigError(f"CameraDenoiser: {name} must be floating point, got {x.dtype}")

    @staticmethod
    def _keep(keep: Tensor, batch: int, name: str, device: torch.device) -> Tensor:
        if not isinstance(keep, Tensor) or tuple(keep.shape) != (batch,):
            shape = tuple(keep.shape) if isinstance(keep, Tensor) else type(keep).__name__
            raise ConfigError(f"CameraDenoiser: {name} must be a ({batch},) bool tensor, got {shape}")
        return keep.to(device=device, dtype=torch.bool)

    # -- conditions ----------------------------------------------------------------------------------
    def _encode_stream(self, x: Tensor, keep: Tensor | None, proj: nn.Linear, layers: nn.ModuleList,
                       null: Tensor) -> Tensor:
        """Encoder tokens of the kept rows, null tokens elsewhere (``keep=None``: every row kept)."""

        def run(inp: Tensor) -> Tensor:
            y = proj(inp)
            for layer in layers:
                y = layer(y)
            return y

        if keep is None:
            return run(x)
        null = null.to(x.dtype).expand(x.shape[0], -1, -1)
        if self.training:
            return torch.where(keep[:, None, None], run(x), null)
        if bool(keep.all()):
            return run(x)
        if not bool(keep.any()):
            return null
        idx = keep.nonzero().squeeze(-1)
        return null.index_put((idx,), run(x.index_select(0, idx)))

    def encode_pose(self, pose: Tensor) -> Tensor:
        """(B, N, pose_dim) normalised joints → (B, N, d) dance tokens P (every row kept)."""
        self._check_seq(pose, self.config.pose_dim, "pose")
        return self._encode_stream(pose, None, self.pose_proj, self.pose_encoder, self.null_pose_tokens)

    def encode_music(self, music: Tensor) -> Tensor:
        """(B, N, music_dim) features → (B, N, d) music tokens M (every row kept)."""
        self._check_seq(music, self.config.music_dim, "music")
        return self._encode_stream(music, None, self.music_proj, self.music_encoder, self.null_music_tokens)

    def fuse(self, pose_tokens: Tensor, music_tokens: Tensor, keep_pose: Tensor, keep_music: Tensor) -> ConditionCache:
        """The cache from dance and music tokens in which dropped rows already hold the null tokens.

        Args:
            pose_tokens, music_tokens: (B, N, d).
            keep_pose, keep_music: (B,) bool; dropped rows' pooled vectors become the null hidden vectors.
        """
        hp = self.pose_pool(pose_tokens.mean(dim=1))
        hm = self.music_pool(music_tokens.mean(dim=1))
        hp = torch.where(keep_pose[:, None], hp, self.null_pose_hidden.to(hp.dtype))
        hm = torch.where(keep_music[:, None], hm, self.null_music_hidden.to(hm.dtype))
        hidden = self.fuse_hidden(torch.cat([hp, hm], dim=-1))
        memory = self.memory_norm(self.fuse_tokens(torch.cat([pose_tokens, music_tokens], dim=-1)))
        kv = [layer.condition_kv(memory) for layer in self.decoder]
        return ConditionCache(memory=memory, hidden=hidden, keys=tuple(k for k, _ in kv),
                              values=tuple(v for _, v in kv), keep_pose=keep_pose, keep_music=keep_music)

    def encode_conditions(self, pose: Tensor, music: Tensor, keep_pose: Tensor | None = None,
                          keep_music: Tensor | None = None) -> ConditionCache:
        """Everything that depends only on the conditions and the drop masks (module docstring).

        Args:
            pose: (B, N, pose_dim) normalised joint positions.
            music: (B, N, music_dim) music features.
            keep_pose, keep_music: (B,) bool, False where the condition is dropped (null embeddings);
                ``None`` keeps every row.

        Raises:
            ConfigError: wrong shapes or masks.
        """
        c = self.config
        self._check_seq(pose, c.pose_dim, "pose")
        self._check_seq(music, c.music_dim, "music", batch=pose.shape[0])
        b, dev = pose.shape[0], pose.device
        kp = None if keep_pose is None else self._keep(keep_pose, b, "keep_pose", dev)
        km = None if keep_music is None else self._keep(keep_music, b, "keep_music", dev)
        p = self._encode_stream(pose, kp, self.pose_proj, self.pose_encoder, self.null_pose_tokens)
        m = self._encode_stream(music, km, self.music_proj, self.music_encoder, self.null_music_tokens)
        ones = torch.ones(b, dtype=torch.bool, device=dev)
        return self.fuse(p, m, ones if kp is None else kp, ones if km is None else km)

    def encode_branches(self, pose: Tensor, music: Tensor, keep_pose: Tensor, keep_music: Tensor) -> ConditionCache:
        """The cache of ``K`` condition-dropout branches of ``B`` windows, each encoder run once per window.

        Rows are branch-major (row ``k·B + b`` is branch ``k`` of window ``b``), the layout of
        :mod:`choreocam.diffusion.loop`. In eval mode each encoder runs only on the windows whose
        condition some branch keeps, and the rows that drop both conditions (the unconditional branch,
        identical for every window) are fused once and repeated.

        Args:
            pose: (B, N, pose_dim); music: (B, N, music_dim) — each window once, not per branch.
            keep_pose, keep_music: (K·B,) bool.

        Raises:
            ConfigError: wrong shapes, or masks whose length is not a multiple of B.
        """
        c = self.config
        self._check_seq(pose, c.pose_dim, "pose")
        self._check_seq(music, c.music_dim, "music", batch=pose.shape[0])
        b, dev = pose.shape[0], pose.device
        for name, keep in (("keep_pose", keep_pose), ("keep_music", keep_music)):
            if not isinstance(keep, Tensor) or keep.ndim != 1 or keep.shape[0] % b or keep.shape[0] == 0:
                shape = tuple(keep.shape) if isinstance(keep, Tensor) else type(keep).__name__
                raise ConfigError(f"CameraDenoiser: {name} must be a (K·{b},) bool tensor, got {shape}")
        if keep_pose.shape != keep_music.shape:
            raise ConfigError(f"CameraDenoiser: keep_pose {tuple(keep_pose.shape)} and keep_music "
                              f"{tuple(keep_music.shape)} must have the same shape")
        kp, km = keep_pose.to(device=dev, dtype=torch.bool), keep_music.to(device=dev, dtype=torch.bool)
        n_rows = kp.shape[0]
        k = n_rows // b
        if k == 1:
            return self.encode_conditions(pose, music, kp, km)
        window = torch.arange(n_rows, device=dev) % b
        p = self._encode_stream(pose, kp.view(k, b).any(0), self.pose_proj, self.pose_encoder, self.null_pose_tokens)
        m = self._encode_stream(music, km.view(k, b).any(0), self.music_proj, self.music_encoder,
                                self.null_music_tokens)
        p_rows = torch.where(kp[:, None, None], p.index_select(0, window), self.null_pose_tokens.to(p.dtype))
        m_rows = torch.where(km[:, None, None], m.index_select(0, window), self.null_music_tokens.to(m.dtype))
        both_null = ~(kp | km)
        if self.training or not bool(both_null.any()) or bool(both_null.all()):
            return self.fuse(p_rows, m_rows, kp, km)
        rest = (~both_null).nonzero().squeeze(-1)
        first_null = both_null.nonzero()[:1].squeeze(-1)
        fused = ConditionCache.cat([
            self.fuse(p_rows[rest], m_rows[rest], kp[rest], km[rest]),
            self.fuse(p_rows[first_null], m_rows[first_null], kp[first_null], km[first_null]),
        ])
        order = torch.full((n_rows,), rest.shape[0], dtype=torch.long, device=dev)  # both-null rows → the shared one
        order[rest] = torch.arange(rest.shape[0], device=dev)
        return fused.index_select(order)

    def encode_guided(self, pose: Tensor, music: Tensor) -> ConditionCache:
        """:meth:`encode_branches` for the three guidance branches of spec §5.4: rows [0, B) unconditional,
        [B, 2B) dance only, [2B, 3B) dance + music."""
        b, dev = pose.shape[0], pose.device
        ones, zeros = torch.ones(b, dtype=torch.bool, device=dev), torch.zeros(b, dtype=torch.bool, device=dev)
        return self.encode_branches(pose, music, torch.cat([zeros, ones, ones]), torch.cat([zeros, zeros, ones]))

    # -- denoising -----------------------------------------------------------------------------------
    def denoise(self, x_t: Tensor, t: Tensor | int, cache: ConditionCache, guidance: Tensor | None = None) -> Tensor:
        """Predicted clean camera x̂₀ (B, N, camera_dim) from the noisy camera and the condition cache.

        Args:
            x_t: (B, N, camera_dim) noisy normalised camera.
            t: (B,) or () integer diffusion timesteps (0-based), or an int for every row.
            cache: :meth:`encode_conditions` of the same batch (B rows).
            guidance: a guidance-distilled student's weights (gw1, gw2), (2,) or (B, 2); required by such a model.

        Raises:
            ConfigError: wrong shapes; guidance weights missing for a student or given to another model.
        """
        self._check_seq(x_t, self.config.camera_dim, "x_t", batch=cache.batch_size)
        extra = None
        if self.config.guidance_embedding:
            if guidance is None:
                raise ConfigError("CameraDenoiser: a guidance-distilled model needs its guidance weights (gw1, gw2)")
            extra = self.guidance_vector(guidance.to(x_t.device), x_t.shape[0])
        elif guidance is not None:
            raise ConfigError("CameraDenoiser: this model takes no guidance weights (guidance_embedding is off)")
        return film_decode(self, x_t, t, cache, name="CameraDenoiser", extra=extra)

    def forward(self, x_t: Tensor, t: Tensor | int, pose: Tensor, music: Tensor, keep_pose: Tensor | None = None,
                keep_music: Tensor | None = None, guidance: Tensor | None = None) -> Tensor:
        """``denoise(x_t, t, encode_conditions(pose, music, keep_pose, keep_music), guidance)`` → (B, N, C) x̂₀."""
        return self.denoise(x_t, t, self.encode_conditions(pose, music, keep_pose, keep_music), guidance)


# -- the diffusion-loop adapter ----------------------------------------------------------------------
class CameraDenoiserAdapter:
    """A :class:`CameraDenoiser` as the denoiser protocol of :mod:`choreocam.diffusion.loop`.

    ``encode(conditions, keep)`` takes ``conditions = {dance_key: (B, N, pose_dim), music_key: (B, N,
    music_dim)}`` (each window once) and ``keep`` with one (K·B,) bool mask per key, branch-major, and
    returns the :class:`ConditionCache` of all K·B rows (:meth:`CameraDenoiser.encode_branches`: each
    encoder once per window, the unconditional rows fused once). ``adapter(x_t, t, cache)`` is
    :meth:`CameraDenoiser.denoise` on the K·B stacked rows — so the three guidance branches of spec §5.4
    (unconditional, dance only, dance + music) run as one batched forward per step. With K = 1 this is
    exactly the training path, ``model.denoise(x_t, t, model.encode_conditions(pose, music, keep...))``.

    Args:
        model: the denoiser (eval mode for sampling).
        dance_key, music_key: the condition names.
    """

    def __init__(self, model: CameraDenoiser, *, dance_key: str = "dance", music_key: str = "music") -> None:
        if not isinstance(model, CameraDenoiser):
            raise ConfigError(f"CameraDenoiserAdapter needs a CameraDenoiser, got {type(model).__name__}")
        if dance_key == music_key:
            raise ConfigError(f"CameraDenoiserAdapter: dance_key and music_key must differ, both are {dance_key!r}")
        self.model, self.dance_key, self.music_key = model, dance_key, music_key

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> ConditionCache:
        """The cache of every branch row (class docstring).

        Raises:
            ConfigError: a condition or mask is missing, an unknown condition is given, or shapes are wrong.
        """
        names = {self.dance_key, self.music_key}
        if set(conditions) != names:
            raise ConfigError(f"CameraDenoiserAdapter.encode: conditions must be exactly {sorted(names)}, "
                              f"got {sorted(conditions)}")
        missing = sorted(names - set(keep))
        if missing:
            raise ConfigError(f"CameraDenoiserAdapter.encode: keep lacks masks for {missing}")
        return self.model.encode_branches(conditions[self.dance_key], conditions[self.music_key],
                                          keep[self.dance_key], keep[self.music_key])

    def __call__(self, x_t: Tensor, t: Tensor, cache: ConditionCache) -> Tensor:
        """x̂₀ of every row, (K·B, N, camera_dim)."""
        return self.model.denoise(x_t, t, cache)


# -- FLOPs ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WindowFlops:
    """FLOPs (2 per multiply-add, PyTorch's FLOP counter) of one window (batch 1, ``seq_len`` frames)."""

    encode: int
    """:meth:`CameraDenoiser.encode_conditions` with both conditions kept."""
    denoise: int
    """One :meth:`CameraDenoiser.denoise` call (one network evaluation per step and branch)."""

    @property
    def forward(self) -> int:
        """One full forward, encode + denoise."""
        return self.encode + self.denoise


def flops_per_window(config: CameraDenoiserConfig) -> WindowFlops:
    """Count the FLOPs of one window with :class:`torch.utils.flop_counter.FlopCounterMode`.

    The model is built on the ``meta`` device (no memory, no arithmetic), so this is fast even for
    ``paper``; attention kernels are counted.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(config, CameraDenoiserConfig):
        raise ConfigError(f"flops_per_window needs a CameraDenoiserConfig, got {type(config).__name__}")
    with torch.device("meta"):
        model = CameraDenoiser(config).eval()
        n = config.seq_len
        pose, music = torch.zeros(1, n, config.pose_dim), torch.zeros(1, n, config.music_dim)
        x_t, t = torch.zeros(1, n, config.camera_dim), torch.zeros(1, dtype=torch.long)
        with torch.no_grad():
            with FlopCounterMode(display=False) as enc:
                cache = model.encode_conditions(pose, music)
            with FlopCounterMode(display=False) as den:
                model.denoise(x_t, t, cache)
    return WindowFlops(encode=int(enc.get_total_flops()), denoise=int(den.get_total_flops()))
