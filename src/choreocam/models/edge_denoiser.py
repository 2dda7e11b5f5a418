"""EDGE's dance denoiser ("DanceDecoder"): x₀-prediction on the 151-d motion with one music condition.

Written from spec dance.md §6.1. It is the block structure of
:class:`~choreocam.models.camera_denoiser.CameraDenoiser` with a single condition stream, built from that
module's :class:`~choreocam.models.camera_denoiser.RotaryEmbedding`,
:class:`~choreocam.models.camera_denoiser.RotaryEncoderLayer` and
:class:`~choreocam.models.camera_denoiser.FiLMDecoderLayer` (pre-norm, rotary positions applied to the
d-wide attention inputs, FiLM on every residual branch). With ``d = d_model``, ``N = seq_len`` (150) and
``x_t`` a noisy normalised motion ``(B, N, motion_dim)``:

1. ``h = Linear(motion_dim → d)(x_t)`` (no absolute positions).
2. Music tokens ``C = EncM(Linear(music_dim → d)(music))``, EncM = ``n_music_encoder_layers`` (2) rotary
   pre-norm encoder layers; dropped rows get the learned ``null_music_tokens`` (1 × N × d, N(0, 1) init).
3. Pooled vector ``c_pool = MLP(mean_time(C))``, MLP = LayerNorm → Linear(d, d) → SiLU → Linear(d, d);
   dropped rows get ``null_music_hidden`` (1 × d).
4. Time: ``τ = Mish(Linear(d → 4d)(SinEmb(t)))`` (sines first, ω_k = exp(−k·ln(10⁴)/(d/2 − 1)));
   FiLM vector ``f = Linear(4d → d)(τ) + c_pool``; two time tokens ``Linear(4d → 2d)(τ)`` → 2 × d.
5. Memory ``M = LayerNorm([C ; time tokens])`` (N + 2 tokens; rotary positions 0 … N + 1).
6. ``n_decoder_layers`` (8) FiLM decoder layers; 7. ``x̂₀ = Linear(d → motion_dim)(h)``.

With Jukebox features (4800-d) the ``edge`` preset has 49 464 471 parameters (spec §9.1).

The condition-only work (encoder, null substitution, pooled vector, memory LayerNorm and every layer's
cross-attention keys/values of the N music tokens) is computed once by
:meth:`EdgeDenoiser.encode_conditions` into an :class:`EdgeConditionCache`; :meth:`EdgeDenoiser.denoise`
runs the per-step part. :class:`EdgeDenoiserAdapter` is the loop's denoiser protocol (condition
``"music"``; the unconditional guidance rows, identical for every window, are encoded once in eval mode).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.camera_denoiser import (
    MUSIC_FEATURE_DIMS,
    CameraDenoiserConfig,
    FiLMDecoderLayer,
    MusicFeatureKind,
    RotaryEmbedding,
    RotaryEncoderLayer,
    embed_guidance,
    film_decode,
    guidance_mlp,
)

__all__ = [
    "EDGE_DENOISER_PRESETS",
    "EdgeConditionCache",
    "EdgeDenoiser",
    "EdgeDenoiserAdapter",
    "EdgeDenoiserConfig",
    "edge_denoiser_flops",
    "edge_denoiser_preset",
]


@dataclass(frozen=True)
class EdgeDenoiserConfig:
    """Everything that defines an EDGE denoiser; saved in every checkpoint (:meth:`to_dict`).

    Defaults: the ``edge`` preset with Jukebox features.
    """

    music_features: MusicFeatureKind = "jukebox"
    """``"jukebox"`` (4800-d, EDGE's), ``"fact35"`` (EDGE's "baseline" features) or ``"bailando438"``."""
    motion_dim: int = 151
    """Motion channels per frame (EDGE's 151-d vector)."""
    seq_len: int = 150
    """Frames per window N (5 s at 30 fps); the null token tensor has this length."""
    d_model: int = 512
    """Width d (even: rotary pairs)."""
    n_heads: int = 8
    """Attention heads."""
    ffn_dim: int = 1024
    """FFN hidden width."""
    n_decoder_layers: int = 8
    """FiLM decoder layers."""
    n_music_encoder_layers: int = 2
    """Rotary encoder layers of the music condition."""
    dropout: float = 0.1
    """Dropout everywhere."""
    time_mlp_mult: int = 4
    """The time MLP's hidden width is ``time_mlp_mult · d_model`` (2048)."""
    n_time_tokens: int = 2
    """Time tokens appended to the memory."""
    rotary_theta: float = 10000.0
    """Rotary frequency base."""
    time_embedding_base: float = 10000.0
    """Base of the sinusoidal timestep embedding."""
    layer_norm_eps: float = 1e-5
    """Epsilon of every LayerNorm."""
    guidance_embedding: bool = False
    """A guidance-distilled student (``train dance-distill``): the classifier-free guidance weight w is an input,
    embedded like the timestep and added to the time vector (Meng et al. 2023); one forward with the music gives
    the guided x̂₀."""

    def __post_init__(self) -> None:
        if not isinstance(self.guidance_embedding, bool):
            raise ConfigError(f"EdgeDenoiserConfig.guidance_embedding must be a bool, got {self.guidance_embedding!r}")
        if self.music_features not in MUSIC_FEATURE_DIMS:
            raise ConfigError(f"EdgeDenoiserConfig.music_features must be one of {', '.join(MUSIC_FEATURE_DIMS)}, "
                              f"got {self.music_features!r}")
        if not isinstance(self.motion_dim, int) or isinstance(self.motion_dim, bool) or self.motion_dim < 1:
            raise ConfigError(f"EdgeDenoiserConfig.motion_dim must be a positive integer, got {self.motion_dim!r}")
        self.block_config()  # validates the shared block fields with the camera denoiser's rules

    def block_config(self) -> CameraDenoiserConfig:
        """The camera-denoiser config that the shared blocks read (width, heads, FFN, dropout, eps, N, …).

        Raises:
            ConfigError: a shared field is out of range (the message names CameraDenoiserConfig's field).
        """
        return CameraDenoiserConfig(
            music_features=self.music_features, d_model=self.d_model, n_heads=self.n_heads, ffn_dim=self.ffn_dim,
            n_decoder_layers=self.n_decoder_layers, n_music_encoder_layers=self.n_music_encoder_layers,
            dropout=self.dropout, seq_len=self.seq_len, time_mlp_mult=self.time_mlp_mult,
            n_time_tokens=self.n_time_tokens, rotary_theta=self.rotary_theta,
            time_embedding_base=self.time_embedding_base, layer_norm_eps=self.layer_norm_eps)

    @property
    def music_dim(self) -> int:
        return MUSIC_FEATURE_DIMS[self.music_features]

    @property
    def memory_len(self) -> int:
        return self.seq_len + self.n_time_tokens

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> EdgeDenoiserConfig:
        """Rebuild :meth:`to_dict` output; missing fields take their defaults.

        Raises:
            FormatError: not a mapping, or unknown fields.
            ConfigError: a value out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the EDGE denoiser config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown EdgeDenoiserConfig fields {unknown}; written by a newer version?")
        return cls(**dict(data))


#: ``edge``: spec §6.1 (d 512, 8 heads, FFN 1024, 8 decoder + 2 music encoder layers, 150 frames).
#: ``edge-tiny``: d 32, 2 heads, FFN 64, 2 decoder + 1 encoder layers, 150 frames, for CPU tests.
EDGE_DENOISER_PRESETS: Mapping[str, EdgeDenoiserConfig] = {
    "edge": EdgeDenoiserConfig(),
    "edge-tiny": EdgeDenoiserConfig(d_model=32, n_heads=2, ffn_dim=64, n_decoder_layers=2, n_music_encoder_layers=1),
}


def edge_denoiser_preset(name: str, *, music_features: MusicFeatureKind = "jukebox",
                         **overrides: Any) -> EdgeDenoiserConfig:
    """A named architecture (:data:`EDGE_DENOISER_PRESETS`) with the given features and field overrides.

    Raises:
        ConfigError: unknown preset, feature kind or field.
    """
    if name not in EDGE_DENOISER_PRESETS:
        raise ConfigError(f"unknown EDGE denoiser preset {name!r}; expected one of {', '.join(EDGE_DENOISER_PRESETS)}")
    bad = sorted(set(overrides) - {f.name for f in dataclasses.fields(EdgeDenoiserConfig)})
    if bad:
        raise ConfigError(f"edge_denoiser_preset: unknown EdgeDenoiserConfig fields {bad}")
    return dataclasses.replace(EDGE_DENOISER_PRESETS[name], music_features=music_features, **overrides)


@dataclass(frozen=True)
class EdgeConditionCache:
    """The condition-only part of :meth:`EdgeDenoiser.denoise`.

    Attributes:
        memory: ``(B, N, d)`` LayerNorm of the music tokens.
        hidden: ``(B, d)`` pooled music vector c_pool (or its null).
        keys, values: per decoder layer ``(B, H, N, hd)`` cross-attention keys (rotated) and values of the memory.
        keep_music: ``(B,)`` bool.
    """

    memory: Tensor
    hidden: Tensor
    keys: tuple[Tensor, ...]
    values: tuple[Tensor, ...]
    keep_music: Tensor

    @property
    def batch_size(self) -> int:
        return int(self.memory.shape[0])

    def index_select(self, index: Tensor) -> EdgeConditionCache:
        """The cache of the rows ``index``."""
        def sel(x: Tensor) -> Tensor:
            return x.index_select(0, index.to(x.device))

        return EdgeConditionCache(memory=sel(self.memory), hidden=sel(self.hidden),
                                  keys=tuple(sel(k) for k in self.keys), values=tuple(sel(v) for v in self.values),
                                  keep_music=sel(self.keep_music))


class EdgeDenoiser(nn.Module):
    """EDGE's x₀-predicting dance denoiser (module docstring; spec §6.1).

    Args:
        config: the architecture; kept as ``self.config``.
    """

    def __init__(self, config: EdgeDenoiserConfig) -> None:
        super().__init__()
        if not isinstance(config, EdgeDenoiserConfig):
            raise ConfigError(f"EdgeDenoiser needs an EdgeDenoiserConfig, got {type(config).__name__}")
        self.config = c = config
        blocks = c.block_config()
        d, n, eps = c.d_model, c.seq_len, c.layer_norm_eps
        self.rotary = RotaryEmbedding(d, max_positions=c.memory_len, theta=c.rotary_theta)
        self.input_proj = nn.Linear(c.motion_dim, d)
        self.music_proj = nn.Linear(c.music_dim, d)
        self.music_encoder = nn.ModuleList(RotaryEncoderLayer(blocks, self.rotary)
                                           for _ in range(c.n_music_encoder_layers))
        self.null_music_tokens = nn.Parameter(torch.randn(1, n, d))
        self.null_music_hidden = nn.Parameter(torch.randn(1, d))
        self.music_pool = nn.Sequential(nn.LayerNorm(d, eps=eps), nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))
        self.time_mlp = nn.Linear(d, c.time_mlp_mult * d)
        self.time_cond = nn.Linear(c.time_mlp_mult * d, d)
        self.time_tokens = nn.Linear(c.time_mlp_mult * d, c.n_time_tokens * d)
        self.memory_norm = nn.LayerNorm(d, eps=eps)
        self.decoder = nn.ModuleList(FiLMDecoderLayer(blocks, self.rotary) for _ in range(c.n_decoder_layers))
        self.output_proj = nn.Linear(d, c.motion_dim)
        if c.guidance_embedding:
            self.guidance_mlp = guidance_mlp(d, c.time_mlp_mult * d)

    def guidance_vector(self, guidance: Tensor | float, batch: int) -> Tensor:
        """The guidance weight w — a number, ``(B,)`` or ``(B, 1)`` — as the ``(B, time width)`` vector added to the
        time vector.

        Raises:
            ConfigError: the model has no guidance embedding, or a wrong shape.
        """
        if not self.config.guidance_embedding:
            raise ConfigError("EdgeDenoiser: this model takes no guidance weight (guidance_embedding is off)")
        return embed_guidance(self.guidance_mlp, guidance, batch, self.config.d_model, name="EdgeDenoiser",
                              dtype=self.output_proj.weight.dtype)

    def _check_seq(self, x: Tensor, width: int, name: str, batch: int | None = None) -> None:
        n = self.config.seq_len
        if not isinstance(x, Tensor) or x.ndim != 3 or x.shape[1] != n or x.shape[2] != width:
            shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
            raise ConfigError(f"EdgeDenoiser: {name} must have shape (B, {n}, {width}), got {shape}")
        if batch is not None and x.shape[0] != batch:
            raise ConfigError(f"EdgeDenoiser: {name} has batch {x.shape[0]}, expected {batch}")
        if not x.is_floating_point():
            raise ConfigError(f"EdgeDenoiser: {name} must be floating point, got {x.dtype}")

    def _encode_music(self, music: Tensor) -> Tensor:
        y = self.music_proj(music)
        for layer in self.music_encoder:
            y = layer(y)
        return y

    def _fuse(self, tokens: Tensor, keep: Tensor) -> EdgeConditionCache:
        hidden = self.music_pool(tokens.mean(dim=1))
        hidden = torch.where(keep[:, None], hidden, self.null_music_hidden.to(hidden.dtype))
        memory = self.memory_norm(tokens)
        kv = [layer.condition_kv(memory) for layer in self.decoder]
        return EdgeConditionCache(memory=memory, hidden=hidden, keys=tuple(k for k, _ in kv),
                                  values=tuple(v for _, v in kv), keep_music=keep)

    def encode_conditions(self, music: Tensor, keep_music: Tensor | None = None) -> EdgeConditionCache:
        """The cache of ``N = K·B`` rows (``K`` branch-major copies of the ``B`` windows).

        Args:
            music: ``(B, N, music_dim)`` features, each window once.
            keep_music: ``(K·B,)`` bool (False: null embeddings), or None (every row kept, K = 1).

        Raises:
            ConfigError: wrong shapes or mask.
        """
        self._check_seq(music, self.config.music_dim, "music")
        b, dev = music.shape[0], music.device
        if keep_music is None:
            tokens = self._encode_music(music)
            return self._fuse(tokens, torch.ones(b, dtype=torch.bool, device=dev))
        if not isinstance(keep_music, Tensor) or keep_music.ndim != 1 or keep_music.shape[0] == 0 \
                or keep_music.shape[0] % b:
            shape = tuple(keep_music.shape) if isinstance(keep_music, Tensor) else type(keep_music).__name__
            raise ConfigError(f"EdgeDenoiser: keep_music must be a (K·{b},) bool tensor, got {shape}")
        keep = keep_music.to(device=dev, dtype=torch.bool)
        rows = keep.shape[0]
        window = torch.arange(rows, device=dev) % b
        null = self.null_music_tokens.to(music.dtype)
        if self.training:  # every parameter in the graph (DDP)
            tokens = torch.where(keep[:, None, None], self._encode_music(music).index_select(0, window), null)
            return self._fuse(tokens, keep)
        used = keep.view(rows // b, b).any(0)
        enc = torch.zeros(b, *null.shape[1:], dtype=music.dtype, device=dev)
        if bool(used.any()):
            idx = used.nonzero().squeeze(-1)
            enc = enc.index_put((idx,), self._encode_music(music.index_select(0, idx)))
        tokens = torch.where(keep[:, None, None], enc.index_select(0, window), null)
        dropped = ~keep
        if not bool(dropped.any()) or bool(dropped.all()) or int(dropped.sum()) == 1:
            return self._fuse(tokens, keep)
        rest, first = keep.nonzero().squeeze(-1), dropped.nonzero()[:1].squeeze(-1)
        parts = [self._fuse(tokens.index_select(0, rest), keep[rest]),
                 self._fuse(tokens.index_select(0, first), keep[first])]
        cat = EdgeConditionCache(
            memory=torch.cat([p.memory for p in parts]), hidden=torch.cat([p.hidden for p in parts]),
            keys=tuple(torch.cat(k) for k in zip(*(p.keys for p in parts), strict=True)),
            values=tuple(torch.cat(v) for v in zip(*(p.values for p in parts), strict=True)),
            keep_music=torch.cat([p.keep_music for p in parts]))
        order = torch.full((rows,), rest.shape[0], dtype=torch.long, device=dev)
        order[rest] = torch.arange(rest.shape[0], device=dev)
        return cat.index_select(order)

    def denoise(self, x_t: Tensor, t: Tensor | int, cache: EdgeConditionCache,
                guidance: Tensor | float | None = None) -> Tensor:
        """Predicted clean motion x̂₀ ``(B, N, motion_dim)``.

        Args:
            x_t: ``(B, N, motion_dim)`` noisy normalised motion.
            t: ``(B,)`` / scalar integer timesteps, or an int.
            cache: :meth:`encode_conditions` of the same rows.
            guidance: a guidance-distilled student's weight w (a number, ``(B,)`` or ``(B, 1)``); required by such a
                model, refused by any other.

        Raises:
            ConfigError: wrong shapes; the weight missing for a student or given to another model.
        """
        self._check_seq(x_t, self.config.motion_dim, "x_t", batch=cache.batch_size)
        extra = None
        if self.config.guidance_embedding:
            if guidance is None:
                raise ConfigError("EdgeDenoiser: a guidance-distilled model needs its guidance weight w")
            extra = self.guidance_vector(guidance, x_t.shape[0])
        elif guidance is not None:
            raise ConfigError("EdgeDenoiser: this model takes no guidance weight (guidance_embedding is off)")
        return film_decode(self, x_t, t, cache, name="EdgeDenoiser", extra=extra)

    def forward(self, x_t: Tensor, t: Tensor | int, music: Tensor, keep_music: Tensor | None = None) -> Tensor:
        """``denoise(x_t, t, encode_conditions(music, keep_music))``."""
        return self.denoise(x_t, t, self.encode_conditions(music, keep_music))


class EdgeDenoiserAdapter:
    """An :class:`EdgeDenoiser` as the loop's denoiser protocol: ``conditions = {music_key: (B, N, music_dim)}``.

    Args:
        model: the denoiser (eval mode for sampling).
        music_key: the condition name.
    """

    def __init__(self, model: EdgeDenoiser, *, music_key: str = "music") -> None:
        if not isinstance(model, EdgeDenoiser):
            raise ConfigError(f"EdgeDenoiserAdapter needs an EdgeDenoiser, got {type(model).__name__}")
        self.model, self.music_key = model, music_key

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> EdgeConditionCache:
        """The cache of every branch row.

        Raises:
            ConfigError: conditions other than the music, or a missing mask.
        """
        if set(conditions) != {self.music_key}:
            raise ConfigError(f"EdgeDenoiserAdapter.encode: conditions must be exactly [{self.music_key!r}], "
                              f"got {sorted(conditions)}")
        if self.music_key not in keep:
            raise ConfigError(f"EdgeDenoiserAdapter.encode: keep lacks the mask for {self.music_key!r}")
        return self.model.encode_conditions(conditions[self.music_key], keep[self.music_key])

    def __call__(self, x_t: Tensor, t: Tensor, cache: EdgeConditionCache) -> Tensor:
        """x̂₀ of every row."""
        return self.model.denoise(x_t, t, cache)


def edge_denoiser_flops(config: EdgeDenoiserConfig) -> dict[str, int]:
    """FLOPs of one window at batch 1: ``{"encode", "denoise", "forward"}`` (meta device, attention counted).

    Raises:
        ConfigError: not a config.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(config, EdgeDenoiserConfig):
        raise ConfigError(f"edge_denoiser_flops needs an EdgeDenoiserConfig, got {type(config).__name__}")
    with torch.device("meta"):
        model = EdgeDenoiser(config).eval()
        n = config.seq_len
        music, x_t = torch.zeros(1, n, config.music_dim), torch.zeros(1, n, config.motion_dim)
        with torch.no_grad():
            with FlopCounterMode(display=False) as enc:
                cache = model.encode_conditions(music)
            with FlopCounterMode(display=False) as den:
                model.denoise(x_t, torch.zeros(1, dtype=torch.long), cache)
    e, d = int(enc.get_total_flops()), int(den.get_total_flops())
    return {"encode": e, "denoise": d, "forward": e + d}

