"""EnchantDance's latent denoiser: a transformer over [latent tokens, time token, music tokens] predicting ε.

Written from spec dance.md §5.2–§5.4 and the paper's method section. With ``d = d_model``, ``L`` latent
tokens of width d (the Dance VAE's latent), a noisy latent ``z_t (B, L, d)``, an integer timestep ``t``,
per-frame music features ``m (B, T, music_dim)`` and optionally a genre index ``g (B,)``:

1. Time token: sinusoid of width ``time_embed_dim`` (half = H, frequencies exp(−ln(10⁴)·k/H), k < H,
   flipped to **[cos, sin]**; the release's 4800 = its music width), then Linear → SiLU → Linear(d → d).
2. Music tokens, two variants:

   * ``music_encoder=True`` (the paper's path, ``paper`` preset): per frame, the music features
     concatenated with the genre one-hot of ``n_genres`` (the paper's ĝ ‖ M̄) →
     ``Linear(music_dim + n_genres → music_encoder_dim)`` (512) → ``n_music_encoder_layers`` (2) pre-norm
     transformer encoder layers (8 heads, FFN 1024, GELU, dropout; fixed sinusoidal positions added to their
     input), chained — each layer consumes the previous one's output — → ``Linear(512 → d)``.
     The concatenation is computed as ``W_m·m + W_g·onehot(g) + b`` with the one Linear's weight split by
     columns, so that classifier-free guidance can swap each part for a learned null: where the music is
     dropped ``W_m·m`` is replaced by ``null_music`` (a learned 512-vector on every frame), where the genre
     is dropped (or unknown, ``g < 0``) ``W_g·onehot(g)`` by ``null_genre``. The two keep masks are
     independent ("music" and "genre").
   * ``music_encoder=False`` (the release's path, ``release`` preset): ``ReLU`` on the raw features, then
     ``Linear(music_dim → d)`` per frame; no genre. With a drop probability the dropped rows get
     ``null_music`` (a learned d-vector on every frame) — the release itself has no condition dropout,
     so its parameter count (9 631 744) excludes it: ``cfg_null=False``.

3. Sequence ``[z_t (L tokens), time (1), music (T)]``; fixed sinusoidal positions (sin on even, cos on odd
   channels, base 10⁴) are added, then dropout. Positions ``0 … L + T``, or with ``latent_frames`` (a
   time-local latent, our option) latent token k at its segment centre's music position
   ``L + 1 + ⌊(k + ½)·latent_frames/L⌋``.
4. ``n_layers`` (9) ``torch.nn.TransformerEncoderLayer`` (post-norm, or pre-norm with ``norm_first``; d,
   ``n_heads`` 4, FFN 1024, GELU, dropout), no final norm, no mask.
5. Output tokens ``0 … L − 1`` are the predicted noise ε̂ ``(B, L, d)``.

**Speed structure.** The music path (the encoder included) depends only on the conditions and the drop
masks: :meth:`LatentDenoiser.encode_conditions` computes it once into a :class:`MusicCache` and
:meth:`LatentDenoiser.denoise` runs the time embedding and the 9-layer transformer per step (every token
attends to every other one, so nothing after the music path can be cached).

**Unconditional rows** (``short_unconditional``, our decision: neither the paper nor the release has condition
dropout): a row that drops every condition — the unconditional branch of classifier-free guidance — has no
music tokens at all; its sequence is ``[z_t, time]`` (positions 0 … L), in training and in sampling alike. A
guided step then costs ``(L + 1)/(L + 1 + T)`` more than an unguided one instead of twice as much (T = 200:
1 %), and the prediction does not depend on T. With ``short_unconditional=False`` those rows carry T null
music tokens, encoded once in eval mode (they are identical for every window of one length).
:class:`LatentDenoiserAdapter` is the denoiser protocol of :mod:`choreocam.diffusion.loop`, with
conditions ``{"music": (B, T, music_dim), "genre": (B,) int64}`` (genre optional).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.camera_denoiser import embed_guidance, guidance_mlp

__all__ = [
    "LATENT_DENOISER_PRESETS",
    "LatentDenoiser",
    "LatentDenoiserAdapter",
    "LatentDenoiserConfig",
    "MusicCache",
    "latent_denoiser_flops",
    "latent_denoiser_preset",
    "music_feature_stats",
    "sinusoidal_positions",
    "timestep_embedding_cos_sin",
]


@dataclass(frozen=True)
class LatentDenoiserConfig:
    """Everything that defines a latent denoiser; saved in every checkpoint (:meth:`to_dict`).

    The defaults are the ``paper`` preset with 4800-d Jukebox features and the 4 ChoreoSpectrum3D genres.
    """

    d_model: int = 256
    """Width d; equal to the Dance VAE's latent token width."""
    n_latent_tokens: int = 1
    """Latent tokens L (the Dance VAE's ``n_latent_tokens``)."""
    n_layers: int = 9
    """Transformer encoder layers of the main stack."""
    n_heads: int = 4
    """Heads of the main stack (must divide ``d_model``)."""
    ffn_dim: int = 1024
    """FFN width of the main stack."""
    dropout: float = 0.1
    """Dropout everywhere."""
    music_dim: int = 4800
    """Music feature width per frame (Jukebox 4800; 35 / 438 for the librosa features)."""
    n_genres: int = 4
    """Genre one-hot width G (0: no genre condition). Only with ``music_encoder``."""
    music_encoder: bool = True
    """The paper's music encoder path (True) or the release's ReLU + Linear (False)."""
    music_encoder_dim: int = 512
    """Width of the music encoder."""
    n_music_encoder_layers: int = 2
    """Pre-norm layers of the music encoder."""
    music_encoder_heads: int = 8
    """Heads of the music encoder."""
    music_encoder_ffn_dim: int = 1024
    """FFN width of the music encoder."""
    time_embed_dim: int = 4800
    """Width of the sinusoidal timestep embedding (the release ties it to its music width, 4800)."""
    cfg_null: bool = True
    """Learned null embeddings for classifier-free guidance (always with ``music_encoder``)."""
    norm_first: bool = False
    """Pre-norm main-stack layers instead of the release's post-norm ones (no final norm either way: the output
    tokens are ε̂)."""
    short_unconditional: bool = True
    """Rows that drop every condition (music, and genre when the model has one) have no music tokens: their
    sequence is ``[z_t, time]`` only. False: they carry T null music tokens like any other dropped row (the
    behaviour of checkpoints written before this field). Only with ``cfg_null``."""
    music_norm: bool = False
    """Standardise each music feature channel, ``(m − mean) / std`` with the training set's statistics (persistent
    buffers ``music_mean`` / ``music_std``, set by :meth:`LatentDenoiser.set_music_stats` before training), before
    the music path. Our decision, off in the presets: the references feed the features raw (spec §1.6, §1.8), and
    the raw librosa MFCCs are about 100× larger than the onset, peak and beat channels of ``fact35`` (and the genre
    one-hot added beside them), which Adam's per-weight steps then cannot make up within a short training."""
    latent_frames: int = 0
    """0 (the paper's): the latent tokens take positions ``0 … L − 1``. T > 0, for a time-local latent of
    T-frame windows (``DanceVAEConfig.latent_layout="local"``; our option): latent token k takes the position of
    the music frame at the centre of its segment, ``L + 1 + ⌊(k + ½)·T/L⌋``, so that each latent token and the
    music it must follow share one time code."""
    prediction: str = "eps"
    """What the network outputs: ``"eps"`` (the paper's ε), ``"v"`` (v = √ᾱ·ε − √(1−ᾱ)·z₀) or ``"x0"`` (our
    options). The ε loss weights the clean latent's error by ᾱ/(1 − ᾱ) (≈ 0.005 at t = 999), so the noisiest
    steps, where a sample's layout in time is decided, teach it almost nothing; v and x₀ weight them fully."""
    latent_music: bool = False
    """With ``latent_frames`` (our option): each latent token also gets the mean of the music tokens of its own
    segment (frames t with ``⌊t·L/T⌋ = k``) added to its input, a direct frame-aligned path from the music to the
    latent token that has to follow it (attention alone must first learn to find those frames)."""
    guidance_embedding: bool = False
    """A guidance-distilled student (``train dance-distill``): the classifier-free guidance weight w is an input,
    embedded like a timestep and added to the time token (Meng et al. 2023); one forward with the music (and
    genre) gives what the teacher's guided two-branch prediction would. Needs ``cfg_null`` (a teacher without null
    embeddings has no guidance to distil)."""
    max_positions: int = 5000
    """Rows of the precomputed sinusoidal position table (longer sequences are computed on the fly)."""
    layer_norm_eps: float = 1e-5
    """Epsilon of every LayerNorm."""

    def __post_init__(self) -> None:
        positive = ("d_model", "n_latent_tokens", "n_layers", "n_heads", "ffn_dim", "music_dim", "music_encoder_dim",
                    "n_music_encoder_layers", "music_encoder_heads", "music_encoder_ffn_dim", "time_embed_dim",
                    "max_positions")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"LatentDenoiserConfig.{name} must be a positive integer, got {value!r}")
        if isinstance(self.latent_frames, bool) or not isinstance(self.latent_frames, int) or not (
                self.latent_frames == 0 or self.latent_frames >= self.n_latent_tokens):
            raise ConfigError(f"LatentDenoiserConfig.latent_frames must be 0 or an integer >= n_latent_tokens "
                              f"({self.n_latent_tokens}), got {self.latent_frames!r}")
        if self.prediction not in ("eps", "v", "x0"):
            raise ConfigError(f"LatentDenoiserConfig.prediction must be 'eps', 'v' or 'x0', got {self.prediction!r}")
        if self.latent_music is True and not self.latent_frames:
            raise ConfigError("LatentDenoiserConfig: latent_music needs a time-local latent (latent_frames > 0)")
        if isinstance(self.n_genres, bool) or not isinstance(self.n_genres, int) or self.n_genres < 0:
            raise ConfigError(f"LatentDenoiserConfig.n_genres must be an integer >= 0, got {self.n_genres!r}")
        for flag in ("music_encoder", "cfg_null", "short_unconditional", "norm_first", "music_norm", "latent_music",
                     "guidance_embedding"):
            if not isinstance(getattr(self, flag), bool):
                raise ConfigError(f"LatentDenoiserConfig.{flag} must be a bool, got {getattr(self, flag)!r}")
        if self.n_genres and not self.music_encoder:
            raise ConfigError("LatentDenoiserConfig: the genre condition needs the music encoder (music_encoder=True)")
        if self.guidance_embedding and not self.cfg_null:
            raise ConfigError("LatentDenoiserConfig: guidance_embedding needs the null embeddings (cfg_null=True)")
        if self.short_unconditional and not self.cfg_null:
            raise ConfigError("LatentDenoiserConfig: short_unconditional needs the null embeddings (cfg_null=True)")
        if self.music_encoder and not self.cfg_null:
            raise ConfigError("LatentDenoiserConfig: the music encoder path always has its null embeddings "
                              "(cfg_null=True)")
        if self.d_model % self.n_heads:
            raise ConfigError(f"LatentDenoiserConfig: n_heads={self.n_heads} does not divide d_model={self.d_model}")
        if self.music_encoder_dim % self.music_encoder_heads:
            raise ConfigError(f"LatentDenoiserConfig: music_encoder_heads={self.music_encoder_heads} does not divide "
                              f"music_encoder_dim={self.music_encoder_dim}")
        for name in ("d_model", "music_encoder_dim", "time_embed_dim"):
            if getattr(self, name) % 2:
                raise ConfigError(f"LatentDenoiserConfig.{name} must be even (sin/cos pairs), "
                                  f"got {getattr(self, name)}")
        if not (isinstance(self.dropout, int | float) and not isinstance(self.dropout, bool)
                and 0.0 <= self.dropout < 1.0):
            raise ConfigError(f"LatentDenoiserConfig.dropout must be in [0, 1), got {self.dropout!r}")
        eps = self.layer_norm_eps
        if not (isinstance(eps, int | float) and not isinstance(eps, bool) and math.isfinite(eps) and eps > 0):
            raise ConfigError(f"LatentDenoiserConfig.layer_norm_eps must be a positive finite number, got {eps!r}")

    @property
    def latent_shape(self) -> tuple[int, int]:
        """``(L, d_model)``."""
        return (self.n_latent_tokens, self.d_model)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> LatentDenoiserConfig:
        """Rebuild :meth:`to_dict` output; missing fields take their defaults.

        Raises:
            FormatError: not a mapping, or unknown fields.
            ConfigError: a value out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the latent denoiser config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown LatentDenoiserConfig fields {unknown}; written by a newer version?")
        fields = dict(data)
        fields.setdefault("short_unconditional", False)  # written before the field existed: null music tokens
        return cls(**fields)


#: Named architectures. ``paper``: spec §5.2 main stack with the paper's music encoder and 4-genre one-hot
#: (Jukebox features). ``release``: the release's path (ReLU + Linear(4800 → 256), no genre, no null embeddings):
#: 9 631 744 parameters. ``tiny``: d 32, 2 layers, music encoder 32-d × 1 layer, for CPU tests (music_dim 16).
LATENT_DENOISER_PRESETS: Mapping[str, LatentDenoiserConfig] = {
    "paper": LatentDenoiserConfig(),
    "release": LatentDenoiserConfig(n_genres=0, music_encoder=False, cfg_null=False, short_unconditional=False),
    "tiny": LatentDenoiserConfig(d_model=32, n_layers=2, n_heads=2, ffn_dim=64, music_dim=16, music_encoder_dim=32,
                                 n_music_encoder_layers=1, music_encoder_heads=2, music_encoder_ffn_dim=64,
                                 time_embed_dim=32),
}


def latent_denoiser_preset(name: str, **overrides: Any) -> LatentDenoiserConfig:
    """A named architecture (:data:`LATENT_DENOISER_PRESETS`) with fields replaced by ``overrides``
    (e.g. ``music_dim=35``, ``n_latent_tokens=4``).

    Raises:
        ConfigError: unknown preset or field, or a value out of range.
    """
    if name not in LATENT_DENOISER_PRESETS:
        raise ConfigError(f"unknown latent denoiser preset {name!r}; expected one of "
                          f"{', '.join(LATENT_DENOISER_PRESETS)}")
    bad = sorted(set(overrides) - {f.name for f in dataclasses.fields(LatentDenoiserConfig)})
    if bad:
        raise ConfigError(f"latent_denoiser_preset: unknown LatentDenoiserConfig fields {bad}")
    return dataclasses.replace(LATENT_DENOISER_PRESETS[name], **overrides)


# -- building blocks ---------------------------------------------------------------------------------
def timestep_embedding_cos_sin(t: Tensor, dim: int, *, base: float = 10000.0) -> Tensor:
    """(B,) timesteps → (B, dim): [cos(t·ω_k), sin(t·ω_k)], ω_k = exp(−ln(base)·k/(dim/2)), k < dim/2.

    diffusers' ``Timesteps(dim, flip_sin_to_cos=True, downscale_freq_shift=0)`` (EnchantDance's). Float32.
    """
    if dim % 2 or dim < 2:
        raise ConfigError(f"timestep_embedding_cos_sin: dim must be even and positive, got {dim}")
    half = dim // 2
    exponent = -math.log(base) * torch.arange(half, device=t.device, dtype=torch.float32) / half  # diffusers' order
    arg = t.to(torch.float32)[:, None] * torch.exp(exponent)[None, :]
    return torch.cat([arg.cos(), arg.sin()], dim=-1)


def music_feature_stats(music: Any) -> tuple[Tensor, Tensor]:
    """Per-channel mean and standard deviation ``(M,)`` of music features: a ``(..., T, M)`` tensor/array or an
    iterable of ``(T, M)`` ones (e.g. every training window's), over all their frames. The parts are merged one
    at a time (Chan et al.'s pairwise update, float64), so memory stays that of one part.

    Raises:
        ConfigError: no frames, ragged channel counts, or non-finite values.
    """
    parts = [music] if isinstance(music, Tensor | np.ndarray) else music
    count, mean, m2 = 0, None, None
    for a in parts:
        t = torch.as_tensor(np.asarray(a.detach().cpu() if isinstance(a, Tensor) else a), dtype=torch.float64)
        if t.ndim < 2:
            raise ConfigError(f"music_feature_stats: expected (..., T, M) features, got shape {tuple(t.shape)}")
        t = t.reshape(-1, t.shape[-1])
        if mean is not None and t.shape[1] != mean.shape[0]:
            raise ConfigError(f"music_feature_stats: the features disagree on their channel count "
                              f"({mean.shape[0]} and {t.shape[1]})")
        if not bool(torch.isfinite(t).all()):
            raise ConfigError("music_feature_stats: the features contain NaN or infinite values")
        n = t.shape[0]
        if n == 0:
            continue
        part_mean = t.mean(0)
        part_m2 = (t - part_mean).square().sum(0)
        if mean is None:
            count, mean, m2 = n, part_mean, part_m2
            continue
        delta, total = part_mean - mean, count + n
        mean = mean + delta * (n / total)
        m2 = m2 + part_m2 + delta.square() * (count * n / total)
        count = total
    if mean is None or m2 is None:
        raise ConfigError("music_feature_stats: no music frames")
    return mean.float(), (m2 / count).sqrt().float()


def sinusoidal_positions(n: int, dim: int, *, base: float = 10000.0, device: torch.device | None = None) -> Tensor:
    """(n, dim) fixed positions: sin on even channels, cos on odd ones, frequency base^(−2i/dim) (Vaswani et al.)."""
    if dim % 2:
        raise ConfigError(f"sinusoidal_positions: dim must be even, got {dim}")
    pos = torch.arange(n, dtype=torch.float64, device=device)[:, None]
    freq = torch.exp(torch.arange(0, dim, 2, dtype=torch.float64, device=device) * (-math.log(base) / dim))
    table = torch.zeros(n, dim, dtype=torch.float64, device=device)
    table[:, 0::2] = torch.sin(pos * freq)
    table[:, 1::2] = torch.cos(pos * freq)
    return table.to(torch.float32)


@dataclass(frozen=True)
class MusicCache:
    """What :meth:`LatentDenoiser.denoise` needs of the conditions: the music tokens with their positions.

    Attributes:
        tokens: ``(N, T, d)`` music tokens, positions ``L + 1 … L + T`` already added (before dropout); zeros on
            the ``short`` rows.
        keep_music, keep_genre: ``(N,)`` bool, which rows used the real music / genre.
        short: ``(N,)`` bool, the rows without music tokens (``short_unconditional``: every condition dropped),
            or None: none.
    """

    tokens: Tensor
    keep_music: Tensor
    keep_genre: Tensor
    short: Tensor | None = None

    @property
    def batch_size(self) -> int:
        return int(self.tokens.shape[0])

    def index_select(self, index: Tensor) -> MusicCache:
        """The cache of the rows ``index``."""
        i = index.to(self.tokens.device)
        return MusicCache(self.tokens.index_select(0, i), self.keep_music.index_select(0, i),
                          self.keep_genre.index_select(0, i),
                          None if self.short is None else self.short.index_select(0, i))


class LatentDenoiser(nn.Module):
    """ε-predicting latent denoiser (module docstring).

    Args:
        config: the architecture; kept as ``self.config``.
    """

    def __init__(self, config: LatentDenoiserConfig) -> None:
        super().__init__()
        if not isinstance(config, LatentDenoiserConfig):
            raise ConfigError(f"LatentDenoiser needs a LatentDenoiserConfig, got {type(config).__name__}")
        self.config = c = config
        d, eps = c.d_model, c.layer_norm_eps
        self.time_mlp = nn.Sequential(nn.Linear(c.time_embed_dim, d), nn.SiLU(), nn.Linear(d, d))
        if c.music_encoder:
            e = c.music_encoder_dim
            self.music_in = nn.Linear(c.music_dim + c.n_genres, e)
            self.music_layers = nn.ModuleList(
                nn.TransformerEncoderLayer(e, c.music_encoder_heads, c.music_encoder_ffn_dim, c.dropout,
                                           activation="gelu", layer_norm_eps=eps, batch_first=True, norm_first=True)
                for _ in range(c.n_music_encoder_layers))
            self.music_out = nn.Linear(e, d)
            self.null_music = nn.Parameter(torch.randn(e))
            self.null_genre = nn.Parameter(torch.randn(e)) if c.n_genres else None
        else:
            self.music_proj = nn.Linear(c.music_dim, d)
            self.null_music = nn.Parameter(torch.randn(d)) if c.cfg_null else None
            self.null_genre = None
        self.dropout = nn.Dropout(c.dropout)
        self.layers = nn.ModuleList(
            nn.TransformerEncoderLayer(d, c.n_heads, c.ffn_dim, c.dropout, activation="gelu", layer_norm_eps=eps,
                                       batch_first=True, norm_first=c.norm_first)
            for _ in range(c.n_layers))
        if c.guidance_embedding:
            self.guidance_mlp = guidance_mlp(d, d)
        if c.music_norm:  # NaN until set_music_stats: a model that was never given statistics refuses to run
            self.register_buffer("music_mean", torch.full((c.music_dim,), math.nan))
            self.register_buffer("music_std", torch.full((c.music_dim,), math.nan))
        self.register_buffer("positions", sinusoidal_positions(c.max_positions, d), persistent=False)
        if c.music_encoder:
            self.register_buffer("music_positions", sinusoidal_positions(c.max_positions, c.music_encoder_dim),
                                 persistent=False)

    # -- validation ----------------------------------------------------------------------------------
    @property
    def has_genre(self) -> bool:
        return self.config.n_genres > 0

    @property
    def music_stats_set(self) -> bool:
        """True when the model standardises nothing (``music_norm=False``) or has its statistics."""
        return not self.config.music_norm or bool(torch.isfinite(self.music_std).all())

    def set_music_stats(self, mean: Tensor, std: Tensor, *, min_std: float = 1e-3) -> None:
        """Set the per-channel music statistics of a ``music_norm`` model (e.g. from :func:`music_feature_stats`
        of its training windows). Channels with ``std < min_std`` (constant in the data) get ``std = 1``.

        Raises:
            ConfigError: the model has ``music_norm=False``, or the statistics are not finite ``(music_dim,)``
                vectors with ``std >= 0``.
        """
        c = self.config
        if not c.music_norm:
            raise ConfigError("LatentDenoiser.set_music_stats: this model has music_norm=False")
        vals = []
        for name, v in (("mean", mean), ("std", std)):
            t = torch.as_tensor(v, dtype=torch.float32) if not isinstance(v, Tensor) else v.float()
            if tuple(t.shape) != (c.music_dim,) or not bool(torch.isfinite(t).all()):
                raise ConfigError(f"LatentDenoiser.set_music_stats: {name} must be a finite ({c.music_dim},) vector, "
                                  f"got shape {tuple(t.shape)}")
            vals.append(t)
        if bool((vals[1] < 0).any()):
            raise ConfigError("LatentDenoiser.set_music_stats: std must be >= 0")
        with torch.no_grad():
            self.music_mean.copy_(vals[0])
            self.music_std.copy_(torch.where(vals[1] < min_std, torch.ones_like(vals[1]), vals[1]))

    def _standardise(self, music: Tensor) -> Tensor:
        if not self.config.music_norm:
            return music
        if self.music_std.device.type != "meta" and not self.music_stats_set:  # (meta: FLOP counting)
            raise ConfigError("LatentDenoiser: music_norm=True but no music statistics were set (call "
                              "set_music_stats with the training set's, or load a trained checkpoint)")
        return (music - self.music_mean.to(music.dtype)) / self.music_std.to(music.dtype)

    def _check_music(self, music: Tensor) -> None:
        c = self.config
        if not isinstance(music, Tensor) or music.ndim != 3 or music.shape[2] != c.music_dim or music.shape[1] < 1:
            shape = tuple(music.shape) if isinstance(music, Tensor) else type(music).__name__
            raise ConfigError(f"LatentDenoiser: music must have shape (B, T, {c.music_dim}) with T >= 1, got {shape}")
        if not music.is_floating_point():
            raise ConfigError(f"LatentDenoiser: music must be floating point, got {music.dtype}")

    def _check_genre(self, genre: Tensor | None, batch: int) -> Tensor | None:
        if genre is None:
            return None
        if not self.has_genre:
            raise ConfigError("LatentDenoiser: this model has no genre condition (n_genres=0); pass genre=None")
        if not isinstance(genre, Tensor) or tuple(genre.shape) != (batch,) or genre.is_floating_point() \
                or genre.dtype == torch.bool:
            shape = tuple(genre.shape) if isinstance(genre, Tensor) else type(genre).__name__
            raise ConfigError(f"LatentDenoiser: genre must be a ({batch},) integer tensor, got {shape}")
        if bool((genre >= self.config.n_genres).any()):
            raise ConfigError(f"LatentDenoiser: genre indices must be < n_genres={self.config.n_genres} "
                              f"(negative = unknown), got {genre.tolist()}")
        return genre.long()

    @staticmethod
    def _keep(keep: Tensor | None, rows: int, name: str, device: torch.device) -> Tensor:
        if keep is None:
            return torch.ones(rows, dtype=torch.bool, device=device)
        if not isinstance(keep, Tensor) or tuple(keep.shape) != (rows,):
            shape = tuple(keep.shape) if isinstance(keep, Tensor) else type(keep).__name__
            raise ConfigError(f"LatentDenoiser: {name} must be a ({rows},) bool tensor, got {shape}")
        return keep.to(device=device, dtype=torch.bool)

    def _head_positions(self) -> Tensor:
        """``(L + 1, d)`` positions of the latent tokens and the time token (``latent_frames``)."""
        c = self.config
        n_latent = c.n_latent_tokens
        if not c.latent_frames:
            return self._positions(0, n_latent + 1, c.d_model, self.positions)
        rows = [n_latent + 1 + (2 * k + 1) * c.latent_frames // (2 * n_latent) for k in range(n_latent)] + [n_latent]
        table = self._positions(0, max(rows) + 1, c.d_model, self.positions)
        return table.index_select(0, torch.tensor(rows, device=table.device))

    def _positions(self, start: int, n: int, dim: int, table: Tensor) -> Tensor:
        if start + n <= table.shape[0]:
            return table[start:start + n]
        return sinusoidal_positions(start + n, dim, device=table.device)[start:]

    # -- conditions ----------------------------------------------------------------------------------
    def _encoder_input(self, music: Tensor, genre: Tensor | None, keep_music: Tensor, keep_genre: Tensor,
                       window: Tensor) -> Tensor:
        """(N, T, e) music encoder input rows: W_m·m (or null) + W_g·onehot (or null) + b."""
        c = self.config
        w, b = self.music_in.weight, self.music_in.bias
        hm = F.linear(music, w[:, : c.music_dim]).index_select(0, window)  # each window projected once
        assert self.null_music is not None  # noqa: S101 - the encoder path always has it
        h = torch.where(keep_music[:, None, None], hm, self.null_music.to(hm.dtype)) + b.to(hm.dtype)
        if self.has_genre:
            assert self.null_genre is not None  # noqa: S101
            if genre is None:
                g_rows = torch.full_like(keep_genre, -1, dtype=torch.long)
            else:
                g_rows = genre.index_select(0, window)
            known = keep_genre & (g_rows >= 0)
            cols = w[:, c.music_dim:].t()  # (G, e): W_g·onehot(g) is column g
            hg = torch.where(known[:, None], cols.index_select(0, g_rows.clamp(min=0)), self.null_genre.to(h.dtype))
            h = h + hg[:, None, :].to(h.dtype)
        return h

    def _run_encoder(self, h: Tensor) -> Tensor:
        c = self.config
        n = h.shape[1]
        y = h + self._positions(0, n, c.music_encoder_dim, self.music_positions).to(h.dtype)
        for layer in self.music_layers:
            y = layer(y)
        return self.music_out(y)

    def encode_conditions(self, music: Tensor, genre: Tensor | None = None, keep_music: Tensor | None = None,
                          keep_genre: Tensor | None = None) -> MusicCache:
        """The music tokens of ``N = K·B`` rows (``K`` branch-major copies of ``B`` windows).

        Args:
            music: ``(B, T, music_dim)`` features, each window once.
            genre: ``(B,)`` int64 genre indices (negative: unknown → null genre), or None (null genre everywhere).
            keep_music, keep_genre: ``(N,)`` bool, False where the condition is replaced by its null embedding;
                ``None`` keeps every row (``N = B``). A mask's length must be a multiple of B.

        Raises:
            ConfigError: wrong shapes, a genre out of range, or dropping a condition on a model without nulls.
        """
        c = self.config
        self._check_music(music)
        music = self._standardise(music)
        b, n, dev = music.shape[0], music.shape[1], music.device
        genre = self._check_genre(genre, b)
        rows = b
        for name, keep in (("keep_music", keep_music), ("keep_genre", keep_genre)):
            if keep is not None:
                if not isinstance(keep, Tensor) or keep.ndim != 1 or keep.shape[0] == 0 or keep.shape[0] % b:
                    shape = tuple(keep.shape) if isinstance(keep, Tensor) else type(keep).__name__
                    raise ConfigError(f"LatentDenoiser: {name} must be a (K·{b},) bool tensor, got {shape}")
                rows = keep.shape[0]
        km = self._keep(keep_music, rows, "keep_music", dev)
        kg = self._keep(keep_genre, rows, "keep_genre", dev)
        window = torch.arange(rows, device=dev) % b
        masked = keep_music is not None or keep_genre is not None  # (no data-dependent checks otherwise: meta)
        if self.has_genre:
            no_genre = ~kg if genre is None else (~kg | (genre.index_select(0, window) < 0))
            both_null = ~km & no_genre
        else:
            both_null = ~km
        if self.null_music is None and masked and not bool(km.all()):
            raise ConfigError("LatentDenoiser: this model has no null embeddings (cfg_null=False); it cannot drop "
                              "the music")
        short = both_null if c.short_unconditional and masked and bool(both_null.any()) else None
        if short is not None:  # music tokens only for the other rows
            rest = (~short).nonzero().squeeze(-1)
            tokens = music.new_zeros(rows, n, c.d_model)
            if rest.numel():
                part = self._music_tokens(music, genre, km.index_select(0, rest), kg.index_select(0, rest),
                                          window.index_select(0, rest), dedupe=None)
                tokens = tokens.index_copy(0, rest, part)
        else:
            tokens = self._music_tokens(music, genre, km, kg, window, dedupe=both_null if masked else None)
        pos = self._positions(c.n_latent_tokens + 1, n, c.d_model, self.positions).to(tokens.dtype)
        tokens = tokens + pos if short is None else torch.where(short[:, None, None], tokens, tokens + pos)
        return MusicCache(tokens=tokens, keep_music=km, keep_genre=kg, short=short)

    def _music_tokens(self, music: Tensor, genre: Tensor | None, km: Tensor, kg: Tensor, window: Tensor,
                      dedupe: Tensor | None) -> Tensor:
        """(N, T, d) music tokens of the rows ``window`` (no positions); ``dedupe`` marks rows that are all equal
        (music and genre dropped), encoded once in eval mode."""
        if not self.config.music_encoder:
            tokens = self.music_proj(F.relu(music)).index_select(0, window)
            if self.null_music is not None:
                tokens = torch.where(km[:, None, None], tokens, self.null_music.to(tokens.dtype))
            return tokens
        h = self._encoder_input(music, genre, km, kg, window)
        if self.training or dedupe is None or int(dedupe.sum()) <= 1:
            return self._run_encoder(h)
        rest = (~dedupe).nonzero().squeeze(-1)  # the unconditional rows are all equal: encode one of them
        first = dedupe.nonzero()[:1].squeeze(-1)
        enc = self._run_encoder(torch.cat([h.index_select(0, rest), h.index_select(0, first)]))
        order = torch.full((h.shape[0],), rest.shape[0], dtype=torch.long, device=h.device)
        order[rest] = torch.arange(rest.shape[0], device=h.device)
        return enc.index_select(0, order)

    # -- denoising -----------------------------------------------------------------------------------
    def denoise(self, z_t: Tensor, t: Tensor | int, cache: MusicCache,
                guidance: Tensor | float | None = None) -> Tensor:
        """The prediction ``(N, L, d)`` (ε̂, v̂ or ẑ₀ by ``config.prediction``) of the noisy latents given the cache.

        Args:
            z_t: ``(N, L, d)`` noisy latents.
            t: ``(N,)`` or scalar integer timesteps (0-based), or an int.
            cache: :meth:`encode_conditions` of the same N rows.
            guidance: a guidance-distilled student's weight w (a number, ``(N,)`` or ``(N, 1)``); required by such
                a model, refused by any other.

        Raises:
            ConfigError: wrong shapes; the weight missing for a student or given to another model.
        """
        c = self.config
        n_rows = cache.batch_size
        if not isinstance(z_t, Tensor) or tuple(z_t.shape) != (n_rows, *c.latent_shape):
            shape = tuple(z_t.shape) if isinstance(z_t, Tensor) else type(z_t).__name__
            raise ConfigError(f"LatentDenoiser: z_t must have shape ({n_rows}, {c.n_latent_tokens}, {c.d_model}), "
                              f"got {shape}")
        t = torch.as_tensor(t, device=z_t.device)
        if t.ndim == 0:
            t = t.expand(n_rows)
        if tuple(t.shape) != (n_rows,):
            raise ConfigError(f"LatentDenoiser: t must be a scalar or have shape ({n_rows},), got {tuple(t.shape)}")
        time = self.time_mlp(timestep_embedding_cos_sin(t, c.time_embed_dim).to(z_t.dtype))[:, None, :]
        head = torch.cat([z_t, time], dim=1) + self._head_positions().to(z_t.dtype)
        if c.guidance_embedding:  # added to the latent and time tokens alike (the output is read off the latents)
            if guidance is None:
                raise ConfigError("LatentDenoiser: a guidance-distilled model needs its guidance weight w")
            head = head + embed_guidance(self.guidance_mlp, guidance, n_rows, c.d_model, name="LatentDenoiser",
                                         dtype=z_t.dtype)[:, None, :]
        elif guidance is not None:
            raise ConfigError("LatentDenoiser: this model takes no guidance weight (guidance_embedding is off)")
        short = None if cache.short is None else cache.short.to(z_t.device)
        if short is None or not bool(short.any()):
            return self._stack(self._sequence(head, cache.tokens.to(z_t.dtype)))
        full, part = (~short).nonzero().squeeze(-1), short.nonzero().squeeze(-1)
        out = z_t.new_zeros(z_t.shape).index_copy(0, part, self._stack(head.index_select(0, part)))
        if full.numel():
            seq = self._sequence(head.index_select(0, full), cache.tokens.index_select(0, full).to(z_t.dtype))
            out = out.index_copy(0, full, self._stack(seq))
        return out

    def _sequence(self, head: Tensor, tokens: Tensor) -> Tensor:
        """``[head, music tokens]``; with ``latent_music`` each latent token plus its segment's mean music token."""
        if not self.config.latent_music:
            return torch.cat([head, tokens], dim=1)
        n_latent, n_frames = self.config.n_latent_tokens, tokens.shape[1]
        if n_frames < n_latent:
            raise ConfigError(f"LatentDenoiser: latent_music needs at least {n_latent} music frames, got {n_frames}")
        segments = [t * n_latent // n_frames for t in range(n_frames)]
        count = torch.tensor([segments.count(k) for k in range(n_latent)], device=tokens.device, dtype=tokens.dtype)
        seg = torch.tensor(segments, device=tokens.device)
        pooled = tokens.new_zeros(tokens.shape[0], n_latent, tokens.shape[2]).index_add(1, seg, tokens)
        return torch.cat([head[:, :n_latent] + pooled / count[:, None], head[:, n_latent:], tokens], dim=1)

    def _stack(self, x: Tensor) -> Tensor:
        """Dropout, the main transformer stack, the latent tokens of its output."""
        x = self.dropout(x)
        for layer in self.layers:
            x = layer(x)
        return x[:, : self.config.n_latent_tokens]

    def forward(self, z_t: Tensor, t: Tensor | int, music: Tensor, genre: Tensor | None = None,
                keep_music: Tensor | None = None, keep_genre: Tensor | None = None) -> Tensor:
        """``denoise(z_t, t, encode_conditions(music, genre, keep_music, keep_genre))`` → ε̂ ``(B, L, d)``."""
        return self.denoise(z_t, t, self.encode_conditions(music, genre, keep_music, keep_genre))


class LatentDenoiserAdapter:
    """A :class:`LatentDenoiser` as the denoiser protocol of :mod:`choreocam.diffusion.loop`.

    ``conditions`` holds ``music_key: (B, T, music_dim)`` and optionally ``genre_key: (B,)`` int64; ``keep``
    one ``(K·B,)`` mask per given condition (branch-major). Without a genre condition every row gets the
    null genre. ``adapter(z_t, t, cache)`` is :meth:`LatentDenoiser.denoise` on the K·B rows.

    Args:
        model: the denoiser (eval mode for sampling).
        music_key, genre_key: the condition names.
    """

    def __init__(self, model: LatentDenoiser, *, music_key: str = "music", genre_key: str = "genre") -> None:
        if not isinstance(model, LatentDenoiser):
            raise ConfigError(f"LatentDenoiserAdapter needs a LatentDenoiser, got {type(model).__name__}")
        if music_key == genre_key:
            raise ConfigError(f"LatentDenoiserAdapter: music_key and genre_key must differ, both are {music_key!r}")
        self.model, self.music_key, self.genre_key = model, music_key, genre_key

    def encode(self, conditions: Mapping[str, Tensor], keep: Mapping[str, Tensor]) -> MusicCache:
        """The cache of every branch row.

        Raises:
            ConfigError: the music is missing, an unknown condition is given, a mask is missing, or shapes are wrong.
        """
        allowed = {self.music_key, self.genre_key}
        extra = sorted(set(conditions) - allowed)
        if self.music_key not in conditions or extra:
            raise ConfigError(f"LatentDenoiserAdapter.encode: conditions must hold {self.music_key!r} and optionally "
                              f"{self.genre_key!r}, got {sorted(conditions)}")
        missing = sorted(set(conditions) - set(keep))
        if missing:
            raise ConfigError(f"LatentDenoiserAdapter.encode: keep lacks masks for {missing}")
        genre = conditions.get(self.genre_key)
        km = keep[self.music_key]
        kg = keep.get(self.genre_key, torch.zeros_like(km, dtype=torch.bool))
        return self.model.encode_conditions(conditions[self.music_key], genre, km, kg)

    def __call__(self, z_t: Tensor, t: Tensor, cache: MusicCache) -> Tensor:
        """ε̂ of every row, ``(K·B, L, d)``."""
        return self.model.denoise(z_t, t, cache)


def latent_denoiser_flops(config: LatentDenoiserConfig, n_frames: int) -> dict[str, int]:
    """FLOPs of one ``n_frames``-window at batch 1: ``{"encode", "denoise", "forward", "denoise_unconditional"}``
    (meta device).

    ``encode`` is the music path (once per sample), ``denoise`` one conditional step, ``forward`` their sum;
    ``denoise_unconditional`` one step of a row that drops every condition (with ``short_unconditional`` its
    sequence has no music tokens; otherwise it equals ``denoise``).

    Raises:
        ConfigError: not a config or a bad frame count.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(config, LatentDenoiserConfig):
        raise ConfigError(f"latent_denoiser_flops needs a LatentDenoiserConfig, got {type(config).__name__}")
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1:
        raise ConfigError(f"latent_denoiser_flops: n_frames must be a positive integer, got {n_frames!r}")
    with torch.device("meta"):
        model = LatentDenoiser(config).eval()  # grad mode on: PyTorch's fused path (not counted) stays off
        music = torch.zeros(1, n_frames, config.music_dim)
        z = torch.zeros(1, *config.latent_shape)
        t = torch.zeros(1, dtype=torch.long)
        with FlopCounterMode(display=False) as enc:
            cache = model.encode_conditions(music)  # the null genre costs what a real one does
        with FlopCounterMode(display=False) as den:
            model.denoise(z, t, cache)
        if config.short_unconditional:  # the time MLP and the stack over [z_t, time]
            with FlopCounterMode(display=False) as unc:
                model.time_mlp(timestep_embedding_cos_sin(t, config.time_embed_dim))
                model._stack(torch.zeros(1, config.n_latent_tokens + 1, config.d_model))
            u = int(unc.get_total_flops())
        else:
            u = int(den.get_total_flops())
    e, d = int(enc.get_total_flops()), int(den.get_total_flops())
    return {"encode": e, "denoise": d, "forward": e + d, "denoise_unconditional": u}
