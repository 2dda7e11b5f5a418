"""DanceCamera3D's autoregressive baselines (paper Table 2): a DanceRevolution-style LSTM and a FACT-style
causal transformer, with the dance and music encoders of the diffusion model.

Both models map a normalised camera (B, N, C) (8-d polar or 7-d centric, as
:mod:`choreocam.models.camera_denoiser`), the normalised dance (B, N, 180) and the music features (B, N, D)
of one N = ``seq_len`` (150) frame window to a camera prediction (B, N, C). **Convention for both:** output
frame f is the prediction of camera frame f and depends only on camera frames < f (and on the whole
window of conditions); the input at frame 0 is a learned start vector.

**Condition encoder** (:class:`BaselineConditionEncoder`, "the same feature encoders as our model"): dance
tokens ``P = EncP(Linear(180 → d)(pose))``, music tokens ``M = EncM(Linear(D → d)(music))`` (EncP / EncM:
:class:`~choreocam.models.camera_denoiser.RotaryEncoderLayer` stacks, rotary positions 0 … N − 1 of the
window), fused tokens ``C = Linear(2d → d)(concat(P, M))``. No condition dropout, no null tokens (the
baselines have no guidance).

**CameraLSTM** (DanceRevolution's decoder): a ``n_decoder_layers``-layer LSTM (hidden d, dropout between
layers) reads at frame f the vector ``[C_f ‖ Linear(C → d)(camera_{f−1})]`` (frame 0: ``[C_0 ‖ start]``)
and ``Linear(d → C)`` of its output is camera f. Training loss on every frame 0 … N − 1.

**CameraFactAR** (FACT-style): tokens ``h_0 = start``, ``h_f = Linear(C → d)(camera_{f−1})``, rotary positions
0 … N − 1, then ``n_decoder_layers`` pre-norm layers ``h += SelfAttn_causal(LN₁h)``,
``h += CrossAttn(LN₂h, LN(C))``, ``h += FFN(LN₃h)`` (rotary on queries and keys as in the denoiser: camera
tokens at their frame positions, memory keys at 0 … N − 1; no FiLM, no time), a final LayerNorm and
``Linear(d → C)``. Training loss on frames ``seed_frames … N − 1`` only (:attr:`CameraBaselineConfig.loss_start`):
the first ``seed_frames`` (75 = 2.5 s) frames of a window are always given at inference.

**Whole-song generation** (``generate``; F frames of any length ≥ 1, batched over songs, never over time):

* LSTM: the song is tiled into windows starting 0, N, 2N, … with the last one aligned to the song's end
  (a song shorter than N holds its last frame); the encoders run once on all windows in one batch and frame
  f takes its condition token from tile ``f // N``. One LSTM state is carried over the whole song; an optional
  seed camera (B, S, C) is teacher-forced for frames 0 … S − 1 (one ``nn.LSTM`` call) and returned as is there.
  The free-running frames step the cells with ``nn.LSTM``'s own weights (one product per layer and frame, the
  condition part of layer 0's gates precomputed for all frames, ``camera_proj`` folded into layer 0): numerically
  the teacher-forced network, without ``nn.LSTM``'s set-up cost per call.
* FACT-AR: the first ``seed_frames`` frames are the given seed camera, else zeros (the middle of every
  normaliser's range, i.e. a static mid-range camera for the first 2.5 s). Then context windows of N frames
  slide by N − seed_frames = 75: each starts where the last ``seed_frames`` frames already generated begin
  (the last window aligned to the song's end, so it may know more than 75 frames) and generates the rest of
  the window. Per window: its condition tokens (all windows encoded in one batch beforehand) and per layer
  the cross-attention keys/values once, one prefill pass over the known frames, then one token per frame
  with a preallocated self-attention key/value cache (≤ N keys per step: the cost per frame does not grow
  with the song).

Generated frames are clipped to [−clip, clip] (default 1, the normalisers' range) before they are fed
back and returned. ``generate`` runs in eval mode under ``torch.no_grad``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError
from choreocam.models.camera_denoiser import (
    CAMERA_FORMAT_DIMS,
    MUSIC_FEATURE_DIMS,
    CameraDenoiserConfig,
    CameraFormat,
    FeedForward,
    MusicFeatureKind,
    RotaryAttention,
    RotaryEmbedding,
    RotaryEncoderLayer,
)

__all__ = [
    "BASELINE_KINDS",
    "BaselineConditionEncoder",
    "BaselineKind",
    "BaselineWindowFlops",
    "CameraBaseline",
    "CameraBaselineConfig",
    "CameraFactAR",
    "CameraLSTM",
    "baseline_flops_per_window",
    "build_camera_baseline",
    "camera_baseline_preset",
]

BaselineKind = Literal["lstm", "fact-ar"]
#: The two baselines: ``"lstm"`` (DanceRevolution-style) and ``"fact-ar"`` (FACT-style causal transformer).
BASELINE_KINDS: tuple[str, ...] = ("lstm", "fact-ar")
_SIZES = ("paper", "tiny")


# -- configuration -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class CameraBaselineConfig:
    """Everything that defines a baseline camera model; saved in every checkpoint (:meth:`to_dict`).

    The defaults are the paper-size LSTM with the 35-d FACT music features; see :func:`camera_baseline_preset`.
    """

    kind: BaselineKind = "lstm"
    """``"lstm"`` (:class:`CameraLSTM`) or ``"fact-ar"`` (:class:`CameraFactAR`)."""
    music_features: MusicFeatureKind = "fact35"
    """Music feature kind: ``"fact35"`` (35-d), ``"bailando438"`` (438-d) or ``"jukebox"`` (4800-d)."""
    camera_format: CameraFormat = "polar"
    """Camera target: ``"polar"`` (8-d) or ``"centric"`` (7-d)."""
    d_model: int = 512
    """Width d of the encoders, of the fused tokens, of the transformer decoder and the LSTM's hidden size (even)."""
    n_heads: int = 8
    """Attention heads (encoders and the FACT decoder); must divide ``d_model``."""
    ffn_dim: int = 1024
    """Hidden width of every feed-forward block."""
    n_pose_encoder_layers: int = 2
    """Transformer encoder layers of the dance condition (EncP)."""
    n_music_encoder_layers: int = 2
    """Transformer encoder layers of the music condition (EncM)."""
    n_decoder_layers: int = 3
    """LSTM layers (``lstm``) or causal transformer decoder layers (``fact-ar``)."""
    dropout: float = 0.1
    """Dropout everywhere (encoders, decoder residual branches and attention weights, between LSTM layers)."""
    seq_len: int = 150
    """Frames per training window N (and per generation context / condition window)."""
    seed_frames: int = 75
    """FACT-AR: frames every context window starts from (2.5 s); the loss skips them. Unused by the LSTM's loss."""
    pose_dim: int = 180
    """Dance condition width (60 joints × 3, normalised)."""
    rotary_theta: float = 10000.0
    """Base θ₀ of the rotary frequencies θ₀^(−2k/d)."""
    layer_norm_eps: float = 1e-5
    """Epsilon of every LayerNorm."""

    def __post_init__(self) -> None:
        if self.kind not in BASELINE_KINDS:
            raise ConfigError(f"CameraBaselineConfig.kind must be one of {', '.join(BASELINE_KINDS)}, "
                              f"got {self.kind!r}")
        if self.music_features not in MUSIC_FEATURE_DIMS:
            raise ConfigError(f"CameraBaselineConfig.music_features must be one of {', '.join(MUSIC_FEATURE_DIMS)}, "
                              f"got {self.music_features!r}")
        if self.camera_format not in CAMERA_FORMAT_DIMS:
            raise ConfigError(
                f"CameraBaselineConfig.camera_format must be 'polar' or 'centric', got {self.camera_format!r}")
        for name in ("d_model", "n_heads", "ffn_dim", "n_pose_encoder_layers", "n_music_encoder_layers",
                     "n_decoder_layers", "seq_len", "seed_frames", "pose_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"CameraBaselineConfig.{name} must be a positive integer, got {value!r}")
        if self.d_model % 2 or self.d_model < 4:
            raise ConfigError(f"CameraBaselineConfig.d_model must be even and at least 4 (rotary pairs), "
                              f"got {self.d_model}")
        if self.d_model % self.n_heads:
            raise ConfigError(f"CameraBaselineConfig: n_heads={self.n_heads} does not divide d_model={self.d_model}")
        if self.seq_len < 4:
            raise ConfigError(f"CameraBaselineConfig.seq_len must be at least 4, got {self.seq_len}")
        if self.seed_frames >= self.seq_len - 2:
            raise ConfigError(f"CameraBaselineConfig.seed_frames must be below seq_len - 2 = {self.seq_len - 2} "
                              f"(the loss needs 3 predicted frames), got {self.seed_frames}")
        if not (isinstance(self.dropout, int | float) and not isinstance(self.dropout, bool)
                and 0.0 <= self.dropout < 1.0):
            raise ConfigError(f"CameraBaselineConfig.dropout must be in [0, 1), got {self.dropout!r}")
        for name in ("rotary_theta", "layer_norm_eps"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
                    and value > 0):
                raise ConfigError(f"CameraBaselineConfig.{name} must be a positive finite number, got {value!r}")
        if self.rotary_theta <= 1:
            raise ConfigError(f"CameraBaselineConfig.rotary_theta must be > 1, got {self.rotary_theta!r}")

    @property
    def music_dim(self) -> int:
        """Music condition width of :attr:`music_features`."""
        return MUSIC_FEATURE_DIMS[self.music_features]

    @property
    def camera_dim(self) -> int:
        """Camera width of :attr:`camera_format` (8 or 7)."""
        return CAMERA_FORMAT_DIMS[self.camera_format]

    @property
    def loss_start(self) -> int:
        """First frame of a window that carries loss: 0 (LSTM) or :attr:`seed_frames` (FACT-AR)."""
        return self.seed_frames if self.kind == "fact-ar" else 0

    def encoder_config(self) -> CameraDenoiserConfig:
        """The :class:`~choreocam.models.camera_denoiser.CameraDenoiserConfig` whose encoder layers these are."""
        return CameraDenoiserConfig(
            music_features=self.music_features, camera_format=self.camera_format, d_model=self.d_model,
            n_heads=self.n_heads, ffn_dim=self.ffn_dim, n_pose_encoder_layers=self.n_pose_encoder_layers,
            n_music_encoder_layers=self.n_music_encoder_layers, dropout=self.dropout, seq_len=self.seq_len,
            pose_dim=self.pose_dim, rotary_theta=self.rotary_theta, layer_norm_eps=self.layer_norm_eps)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> CameraBaselineConfig:
        """Rebuild a config written by :meth:`to_dict`; missing fields take their defaults.

        Raises:
            FormatError: ``data`` is not a mapping or has a field this version does not know.
            ConfigError: a value is out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the camera baseline config must be a JSON object, got {type(data).__name__}")
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise FormatError(f"{source}: unknown CameraBaselineConfig fields {unknown}; written by a newer version?")
        return cls(**dict(data))


def camera_baseline_preset(name: str, *, music_features: MusicFeatureKind = "fact35", size: str = "paper",
                           camera_format: CameraFormat = "polar") -> CameraBaselineConfig:
    """A named baseline architecture.

    Args:
        name: ``"lstm"`` or ``"fact-ar"``.
        music_features: music feature kind.
        size: ``"paper"`` — the diffusion model's encoders (d 512, 8 heads, FFN 1024, 2 + 2 layers, dropout 0.1)
            with a 3-layer LSTM (hidden 512) or 8 causal decoder layers; ``"tiny"`` — d 64, 2 heads, FFN 128,
            one layer each (CPU tests).
        camera_format: ``"polar"`` or ``"centric"``.

    Raises:
        ConfigError: unknown name, size, feature kind or camera format.
    """
    if name not in BASELINE_KINDS:
        raise ConfigError(f"unknown camera baseline {name!r}; expected one of {', '.join(BASELINE_KINDS)}")
    if size not in _SIZES:
        raise ConfigError(f"unknown camera baseline size {size!r}; expected one of {', '.join(_SIZES)}")
    if size == "paper":
        layers = 3 if name == "lstm" else 8
        return CameraBaselineConfig(kind=name, music_features=music_features, camera_format=camera_format,
                                    n_decoder_layers=layers)
    return CameraBaselineConfig(kind=name, music_features=music_features, camera_format=camera_format, d_model=64,
                                n_heads=2, ffn_dim=128, n_pose_encoder_layers=1, n_music_encoder_layers=1,
                                n_decoder_layers=1)


# -- shared pieces -----------------------------------------------------------------------------------
def _window_starts(n_frames: int, length: int, hop: int) -> list[int]:
    """Starts 0, hop, 2·hop, … of the windows inside ``n_frames``, plus one aligned to the end if frames are left."""
    total = max(n_frames, length)
    starts = list(range(0, total - length + 1, hop))
    if starts[-1] + length < total:
        starts.append(total - length)
    return starts


def _pad_to(x: Tensor, length: int) -> Tensor:
    """(B, F, ·) → (B, max(F, length), ·), holding the last frame."""
    if x.shape[1] >= length:
        return x
    return torch.cat([x, x[:, -1:].expand(-1, length - x.shape[1], -1)], dim=1)


class BaselineConditionEncoder(nn.Module):
    """The diffusion model's dance and music encoders and token fusion (module docstring), no null tokens.

    Args:
        config: the architecture.
        rotary: the rotary embedding of width ``d_model`` shared with the caller (registered there).
    """

    def __init__(self, config: CameraBaselineConfig, rotary: RotaryEmbedding) -> None:
        super().__init__()
        ec = config.encoder_config()
        d = config.d_model
        self.pose_proj = nn.Linear(config.pose_dim, d)
        self.pose_encoder = nn.ModuleList(RotaryEncoderLayer(ec, rotary) for _ in range(config.n_pose_encoder_layers))
        self.music_proj = nn.Linear(config.music_dim, d)
        self.music_encoder = nn.ModuleList(
            RotaryEncoderLayer(ec, rotary) for _ in range(config.n_music_encoder_layers))
        self.fuse = nn.Linear(2 * d, d)

    def forward(self, pose: Tensor, music: Tensor) -> Tensor:
        """(B, N, pose_dim), (B, N, music_dim) → (B, N, d) fused condition tokens (no validation)."""
        p = self.pose_proj(pose)
        for layer in self.pose_encoder:
            p = layer(p)
        m = self.music_proj(music)
        for layer in self.music_encoder:
            m = layer(m)
        return self.fuse(torch.cat([p, m], dim=-1))


class _BaselineBase(nn.Module):
    """Validation and the batched encoding of whole songs, shared by both baselines."""

    config: CameraBaselineConfig
    encoder: BaselineConditionEncoder

    def __init__(self, config: CameraBaselineConfig, kind: str) -> None:
        super().__init__()
        if not isinstance(config, CameraBaselineConfig):
            raise ConfigError(f"{type(self).__name__} needs a CameraBaselineConfig, got {type(config).__name__}")
        if config.kind != kind:
            raise ConfigError(f"{type(self).__name__} needs a config of kind {kind!r}, got {config.kind!r}")
        self.config = config
        self.rotary = RotaryEmbedding(config.d_model, max_positions=config.seq_len, theta=config.rotary_theta)
        self.encoder = BaselineConditionEncoder(config, self.rotary)

    # -- validation ----------------------------------------------------------------------------------
    def _check(self, x: Any, width: int, name: str, *, frames: int | None, batch: int | None = None) -> None:
        where = type(self).__name__
        if not isinstance(x, Tensor):
            raise ConfigError(f"{where}: {name} must be a tensor, got {type(x).__name__}")
        n = "F" if frames is None else str(frames)
        b = "B" if batch is None else str(batch)
        if (x.ndim != 3 or x.shape[2] != width or (frames is not None and x.shape[1] != frames)
                or (batch is not None and x.shape[0] != batch) or x.shape[1] < 1 or x.shape[0] < 1):
            raise ConfigError(f"{where}: {name} must have shape ({b}, {n}, {width}), got {tuple(x.shape)}")
        if not x.is_floating_point():
            raise ConfigError(f"{where}: {name} must be floating point, got {x.dtype}")

    def _check_window(self, camera_in: Tensor, pose: Tensor, music: Tensor) -> None:
        c = self.config
        self._check(camera_in, c.camera_dim, "camera_in", frames=c.seq_len)
        self._check(pose, c.pose_dim, "pose", frames=c.seq_len, batch=camera_in.shape[0])
        self._check(music, c.music_dim, "music", frames=c.seq_len, batch=camera_in.shape[0])

    def _check_song(self, pose: Tensor, music: Tensor, seed_camera: Tensor | None, min_seed: int) -> None:
        c = self.config
        self._check(pose, c.pose_dim, "pose", frames=None)
        self._check(music, c.music_dim, "music", frames=pose.shape[1], batch=pose.shape[0])
        if seed_camera is not None:
            self._check(seed_camera, c.camera_dim, "seed_camera", frames=None, batch=pose.shape[0])
            if seed_camera.shape[1] < min_seed:
                raise ConfigError(f"{type(self).__name__}: seed_camera needs at least {min_seed} frames, "
                                  f"got {seed_camera.shape[1]}")

    # -- conditions ----------------------------------------------------------------------------------
    def encode(self, pose: Tensor, music: Tensor) -> Tensor:
        """(B, N, pose_dim) normalised dance and (B, N, music_dim) music of one window → (B, N, d) tokens.

        Raises:
            ConfigError: wrong shapes.
        """
        c = self.config
        self._check(pose, c.pose_dim, "pose", frames=c.seq_len)
        self._check(music, c.music_dim, "music", frames=c.seq_len, batch=pose.shape[0])
        return self.encoder(pose, music)

    def _encode_windows(self, pose: Tensor, music: Tensor, starts: list[int]) -> Tensor:
        """(B, F, ·) song conditions → (W, B, N, d) tokens of the windows at ``starts``, one encoder batch."""
        n = self.config.seq_len
        pose, music = _pad_to(pose, n), _pad_to(music, n)
        idx = torch.as_tensor(starts, device=pose.device)[:, None] + torch.arange(n, device=pose.device)  # (W, N)
        b, w = pose.shape[0], len(starts)
        p = pose[:, idx].transpose(0, 1).flatten(0, 1)  # (W·B, N, pose_dim), window-major
        m = music[:, idx].transpose(0, 1).flatten(0, 1)
        return self.encoder(p, m).unflatten(0, (w, b))

    def _generate_checked(self, pose: Tensor, music: Tensor, seed_camera: Tensor | None, clip: float | None, *,
                          min_seed: int) -> Tensor:
        """Check the inputs, then run the subclass's ``_generate`` in eval mode without gradients (the training
        flag is restored afterwards)."""
        self._check_song(pose, music, seed_camera, min_seed)
        clip = _check_clip(clip)
        was_training = self.training
        self.eval()
        try:
            with torch.no_grad():
                return self._generate(pose, music, seed_camera, clip)
        finally:
            self.train(was_training)

    def _param_dtype(self) -> torch.dtype:
        return self.encoder.pose_proj.weight.dtype


# -- the LSTM baseline -------------------------------------------------------------------------------
class CameraLSTM(_BaselineBase):
    """DanceRevolution-style autoregressive LSTM camera decoder (module docstring).

    Args:
        config: a config of kind ``"lstm"``; kept as ``self.config``.
    """

    def __init__(self, config: CameraBaselineConfig) -> None:
        super().__init__(config, "lstm")
        c, d = config, config.d_model
        self.camera_proj = nn.Linear(c.camera_dim, d)
        self.start = nn.Parameter(torch.randn(1, 1, d))
        self.lstm = nn.LSTM(2 * d, d, num_layers=c.n_decoder_layers, batch_first=True,
                            dropout=c.dropout if c.n_decoder_layers > 1 else 0.0)
        self.output_proj = nn.Linear(d, c.camera_dim)

    def _previous(self, camera: Tensor) -> Tensor:
        """(B, n, C) cameras of frames 0 … n − 1 → (B, n + 1, d) LSTM inputs [start, proj(camera) …]."""
        return torch.cat([self.start.to(camera.dtype).expand(camera.shape[0], 1, -1), self.camera_proj(camera)], 1)

    def forward(self, camera_in: Tensor, pose: Tensor, music: Tensor) -> Tensor:
        """Teacher-forced prediction of one window.

        Args:
            camera_in: (B, N, C) normalised ground-truth camera (frame N − 1 is not read).
            pose: (B, N, pose_dim) normalised dance.
            music: (B, N, music_dim) music features.

        Returns:
            (B, N, C): row f predicts camera frame f from camera frames < f (every frame carries loss).

        Raises:
            ConfigError: wrong shapes.
        """
        self._check_window(camera_in, pose, music)
        cond = self.encoder(pose, music)
        out, _ = self.lstm(torch.cat([cond, self._previous(camera_in[:, :-1])], dim=-1))
        return self.output_proj(out)

    def generate(self, pose: Tensor, music: Tensor, *, seed_camera: Tensor | None = None,
                 clip: float | None = 1.0) -> Tensor:
        """Generate the camera of whole songs frame by frame, one LSTM state over the song (module docstring).

        Args:
            pose: (B, F, pose_dim) normalised dance of B songs of F ≥ 1 frames.
            music: (B, F, music_dim) music features.
            seed_camera: (B, S, C) normalised camera of frames 0 … S − 1 (S ≥ 1), teacher-forced and returned
                as given (frames beyond F ignored); None: generate from frame 0 (the start vector).
            clip: generated values are clipped to [−clip, clip] (None: not clipped).

        Returns:
            (B, F, C) normalised camera.

        Raises:
            ConfigError: wrong shapes or clip.
        """
        return self._generate_checked(pose, music, seed_camera, clip, min_seed=1)

    def _generate(self, pose: Tensor, music: Tensor, seed_camera: Tensor | None, clip: float | None) -> Tensor:
        c = self.config
        b, f_total, n = pose.shape[0], pose.shape[1], c.seq_len
        dtype = self._param_dtype()
        pose, music = pose.to(dtype), music.to(dtype)
        starts = _window_starts(f_total, n, n)
        tokens = self._encode_windows(pose, music, starts)  # (W, B, N, d)
        frames = torch.arange(f_total, device=pose.device)
        win = frames // n if f_total >= n else torch.zeros_like(frames)
        offset = frames - torch.as_tensor(starts, device=pose.device)[win]
        cond = tokens[win, :, offset].transpose(0, 1)  # (B, F, d)
        out = torch.empty(b, f_total, c.camera_dim, dtype=dtype, device=pose.device)
        lstm, d, n_layers = self.lstm, c.d_model, c.n_decoder_layers
        h = [torch.zeros(b, d, dtype=dtype, device=pose.device) for _ in range(n_layers)]
        cell = [torch.zeros_like(x) for x in h]
        s = 0
        if seed_camera is not None:  # teacher-forced through nn.LSTM in one call
            s = min(seed_camera.shape[1], f_total)
            seed = seed_camera[:, :s].to(dtype)
            out[:, :s] = seed
            _, (h_n, c_n) = lstm(torch.cat([cond[:, :s], self._previous(seed[:, : s - 1])], dim=-1))
            h, cell = list(h_n.unbind(0)), list(c_n.unbind(0))
        if s == f_total:
            return out
        # Frame by frame with nn.LSTM's own weights (nn.LSTM's set-up per call would dominate single steps): the
        # condition part of layer 0's gates for every frame in one product, camera_proj folded into layer 0.
        w_cond, w_prev = lstm.weight_ih_l0[:, :d], lstm.weight_ih_l0[:, d:]
        cond_gates = F.linear(cond[:, s:], w_cond, lstm.bias_ih_l0 + lstm.bias_hh_l0)  # (B, F − s, 4d)
        w_cam, b_cam = w_prev @ self.camera_proj.weight, w_prev @ self.camera_proj.bias
        upper = [(torch.cat([getattr(lstm, f"weight_ih_l{i}"), getattr(lstm, f"weight_hh_l{i}")], dim=1),
                  getattr(lstm, f"bias_ih_l{i}") + getattr(lstm, f"bias_hh_l{i}")) for i in range(1, n_layers)]
        if s == 0:
            prev_gates = F.linear(self.start[:, 0].to(dtype), w_prev).expand(b, -1)
        else:
            prev_gates = F.linear(out[:, s - 1], w_cam, b_cam)
        for f in range(s, f_total):
            h[0], cell[0] = _lstm_cell(cond_gates[:, f - s] + prev_gates + F.linear(h[0], lstm.weight_hh_l0), cell[0])
            for i, (w, bias) in enumerate(upper, start=1):
                h[i], cell[i] = _lstm_cell(F.linear(torch.cat([h[i - 1], h[i]], dim=-1), w, bias), cell[i])
            y = self.output_proj(h[-1])
            if clip is not None:
                y = y.clamp(-clip, clip)
            out[:, f] = y
            prev_gates = F.linear(y, w_cam, b_cam)
        return out


def _lstm_cell(gates: Tensor, cell: Tensor) -> tuple[Tensor, Tensor]:
    """One LSTM cell update from (B, 4d) pre-activations in nn.LSTM's gate order (input, forget, cell, output)."""
    i, f, g, o = gates.chunk(4, dim=-1)
    cell = torch.sigmoid(f) * cell + torch.sigmoid(i) * torch.tanh(g)
    return torch.sigmoid(o) * torch.tanh(cell), cell


# -- the FACT-style causal transformer ---------------------------------------------------------------
def _attend(attn: RotaryAttention, q: Tensor, k: Tensor, v: Tensor, *, causal: bool) -> Tensor:
    """Scaled dot-product attention of (B, H, n, hd) heads with ``attn``'s output projection → (B, n, d).

    ``causal``: query i sits at position ``n_k − n_q + i`` of the keys and sees keys up to it.
    """
    p = attn.dropout if attn.training else 0.0
    n_q, n_k = q.shape[-2], k.shape[-2]
    if not causal or n_q == 1:
        a = F.scaled_dot_product_attention(q, k, v, dropout_p=p)
    elif n_q == n_k:
        a = F.scaled_dot_product_attention(q, k, v, dropout_p=p, is_causal=True)
    else:
        rows = torch.arange(n_q, device=q.device)[:, None] + (n_k - n_q)
        mask = torch.arange(n_k, device=q.device)[None, :] <= rows
        a = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=p)
    return attn.out_proj(a.transpose(-3, -2).flatten(-2))


class CausalDecoderLayer(nn.Module):
    """Pre-norm decoder layer: causal rotary self-attention with a key/value cache, cross-attention, FFN."""

    def __init__(self, config: CameraBaselineConfig, rotary: RotaryEmbedding) -> None:
        super().__init__()
        d, eps = config.d_model, config.layer_norm_eps
        self.norm1 = nn.LayerNorm(d, eps=eps)
        self.self_attn = RotaryAttention(d, config.n_heads, dropout=config.dropout)
        self.norm2 = nn.LayerNorm(d, eps=eps)
        self.cross_attn = RotaryAttention(d, config.n_heads, dropout=config.dropout)
        self.norm3 = nn.LayerNorm(d, eps=eps)
        self.ffn = FeedForward(d, config.ffn_dim, dropout=config.dropout)
        self.dropout = nn.Dropout(config.dropout)
        self._rotary = (rotary,)  # shared, registered by the model

    def condition_kv(self, memory: Tensor) -> tuple[Tensor, Tensor]:
        """Cross-attention key and value heads of the (B, N, d) normalised memory (positions 0 … N − 1)."""
        return self.cross_attn.key(self._rotary[0](memory)), self.cross_attn.value(memory)

    def forward(self, h: Tensor, cond_k: Tensor, cond_v: Tensor, *, offset: int = 0,
                cache: tuple[Tensor, Tensor] | None = None) -> Tensor:
        """One layer on (B, n, d) tokens at positions ``offset … offset + n − 1``.

        Args:
            h: (B, n, d) camera tokens.
            cond_k, cond_v: (B, H, N, hd) cross-attention keys and values (:meth:`condition_kv`).
            offset: position of the first token (= the number of tokens already in ``cache``).
            cache: preallocated (B, H, N, hd) self-attention key and value buffers holding the earlier
                ``offset`` tokens; the new tokens' keys and values are written into them in place. None: no
                earlier tokens (``offset`` must be 0), nothing kept (training).

        Returns:
            (B, n, d) the new tokens.
        """
        rot = self._rotary[0]
        y = self.norm1(h)
        q, k = self.self_attn.query_key(rot(y, offset=offset))
        v = self.self_attn.value(y)
        if cache is not None:
            end = offset + h.shape[1]
            cache[0][:, :, offset:end] = k
            cache[1][:, :, offset:end] = v
            k, v = cache[0][:, :, :end], cache[1][:, :, :end]
        h = h + self.dropout(_attend(self.self_attn, q, k, v, causal=True))
        y = self.norm2(h)
        q = self.cross_attn.query(rot(y, offset=offset))
        h = h + self.dropout(self.cross_attn.attend(q, cond_k, cond_v))
        return h + self.ffn(self.norm3(h))


class CameraFactAR(_BaselineBase):
    """FACT-style causal transformer camera decoder with seed frames (module docstring).

    Args:
        config: a config of kind ``"fact-ar"``; kept as ``self.config``.
    """

    def __init__(self, config: CameraBaselineConfig) -> None:
        super().__init__(config, "fact-ar")
        c, d = config, config.d_model
        self.memory_norm = nn.LayerNorm(d, eps=c.layer_norm_eps)
        self.camera_proj = nn.Linear(c.camera_dim, d)
        self.start = nn.Parameter(torch.randn(1, 1, d))
        self.decoder = nn.ModuleList(CausalDecoderLayer(c, self.rotary) for _ in range(c.n_decoder_layers))
        self.final_norm = nn.LayerNorm(d, eps=c.layer_norm_eps)
        self.output_proj = nn.Linear(d, c.camera_dim)

    def condition_kv(self, tokens: Tensor) -> list[tuple[Tensor, Tensor]]:
        """Per decoder layer, the cross-attention keys and values of (B, N, d) condition tokens."""
        memory = self.memory_norm(tokens)
        return [layer.condition_kv(memory) for layer in self.decoder]

    def decode(self, x: Tensor, kv: list[tuple[Tensor, Tensor]], *, offset: int = 0,
               cache: list[tuple[Tensor, Tensor]] | None = None) -> Tensor:
        """(B, n, d) input tokens at positions ``offset …`` → (B, n, C) predictions.

        ``cache``: per layer the self-attention buffers of :meth:`new_cache` (filled up to ``offset``; the new
        tokens are added in place), or None for a whole window from position 0 (training).
        """
        for i, (layer, (k, v)) in enumerate(zip(self.decoder, kv, strict=True)):
            x = layer(x, k, v, offset=offset, cache=None if cache is None else cache[i])
        return self.output_proj(self.final_norm(x))

    def new_cache(self, batch: int, *, device: torch.device | None = None,
                  dtype: torch.dtype | None = None) -> list[tuple[Tensor, Tensor]]:
        """Empty self-attention key/value buffers (B, H, N, hd) of every decoder layer, for :meth:`decode`."""
        c = self.config
        shape = (batch, c.n_heads, c.seq_len, c.d_model // c.n_heads)
        return [(torch.empty(shape, device=device, dtype=dtype), torch.empty(shape, device=device, dtype=dtype))
                for _ in self.decoder]

    def _inputs(self, camera: Tensor) -> Tensor:
        """(B, n, C) cameras of frames 0 … n − 1 → (B, n + 1, d) tokens [start, proj(camera) …]."""
        return torch.cat([self.start.to(camera.dtype).expand(camera.shape[0], 1, -1), self.camera_proj(camera)], 1)

    def forward(self, camera_in: Tensor, pose: Tensor, music: Tensor) -> Tensor:
        """Teacher-forced prediction of one window (causal mask).

        Args:
            camera_in: (B, N, C) normalised ground-truth camera (frame N − 1 is not read).
            pose: (B, N, pose_dim) normalised dance.
            music: (B, N, music_dim) music features.

        Returns:
            (B, N, C): row f predicts camera frame f from camera frames < f. Only rows
            ``seed_frames … N − 1`` carry loss (:attr:`CameraBaselineConfig.loss_start`).

        Raises:
            ConfigError: wrong shapes.
        """
        self._check_window(camera_in, pose, music)
        kv = self.condition_kv(self.encoder(pose, music))
        return self.decode(self._inputs(camera_in[:, :-1]), kv)

    def generate(self, pose: Tensor, music: Tensor, *, seed_camera: Tensor | None = None,
                 clip: float | None = 1.0) -> Tensor:
        """Generate the camera of whole songs with sliding 150-frame contexts and a KV cache (module docstring).

        Args:
            pose: (B, F, pose_dim) normalised dance of B songs of F ≥ 1 frames.
            music: (B, F, music_dim) music features.
            seed_camera: (B, S, C) normalised camera of the first S ≥ ``seed_frames`` frames, returned as given
                (frames beyond F ignored); None: ``seed_frames`` frames of zeros (the normalisers' mid-range).
            clip: generated values are clipped to [−clip, clip] (None: not clipped).

        Returns:
            (B, F, C) normalised camera.

        Raises:
            ConfigError: wrong shapes, a seed shorter than ``seed_frames``, or a bad clip.
        """
        return self._generate_checked(pose, music, seed_camera, clip, min_seed=self.config.seed_frames)

    def _generate(self, pose: Tensor, music: Tensor, seed_camera: Tensor | None, clip: float | None) -> Tensor:
        c = self.config
        b, f_total, n = pose.shape[0], pose.shape[1], c.seq_len
        dtype = self._param_dtype()
        pose, music = pose.to(dtype), music.to(dtype)
        out = torch.zeros(b, f_total, c.camera_dim, dtype=dtype, device=pose.device)
        known = c.seed_frames if seed_camera is None else seed_camera.shape[1]
        known = min(known, f_total)
        if seed_camera is not None:
            out[:, :known] = seed_camera[:, :known].to(dtype)
        plan = []  # (window start, first unknown frame, window end)
        while known < f_total:
            s = max(0, min(known - c.seed_frames, f_total - n))
            end = min(s + n, f_total)
            plan.append((s, known, end))
            known = end
        if not plan:
            return out
        tokens = self._encode_windows(pose, music, [s for s, _, _ in plan])  # (W, B, N, d)
        cache = self.new_cache(b, device=pose.device, dtype=dtype)  # every context restarts at position 0
        for w, (s, g, end) in enumerate(plan):
            kv = self.condition_kv(tokens[w])
            y = self.decode(self._inputs(out[:, s:g]), kv, cache=cache)  # prefill: positions 0 … g − s
            for f in range(g, end):
                y = y[:, -1:]
                if clip is not None:
                    y = y.clamp(-clip, clip)
                out[:, f: f + 1] = y
                if f + 1 < end:
                    y = self.decode(self.camera_proj(y), kv, offset=f + 1 - s, cache=cache)
        return out


CameraBaseline = CameraLSTM | CameraFactAR


def build_camera_baseline(config: CameraBaselineConfig) -> CameraLSTM | CameraFactAR:
    """The model of ``config.kind`` (:class:`CameraLSTM` or :class:`CameraFactAR`), initialised from the global RNG.

    Raises:
        ConfigError: not a :class:`CameraBaselineConfig`.
    """
    if not isinstance(config, CameraBaselineConfig):
        raise ConfigError(f"build_camera_baseline needs a CameraBaselineConfig, got {type(config).__name__}")
    return CameraLSTM(config) if config.kind == "lstm" else CameraFactAR(config)


def _check_clip(clip: Any) -> float | None:
    if clip is None:
        return None
    if isinstance(clip, bool) or not isinstance(clip, int | float) or not math.isfinite(clip) or clip <= 0:
        raise ConfigError(f"clip must be a positive finite number or None, got {clip!r}")
    return float(clip)


# -- FLOPs ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BaselineWindowFlops:
    """FLOPs (2 per multiply-add, PyTorch's FLOP counter) of one ``seq_len``-frame window at batch 1."""

    encode: int
    """The condition encoders of one window."""
    forward: int
    """One teacher-forced forward (encoders + decoder), the training forward."""
    generate: int
    """Generating one window as whole-song generation does: encoders + autoregressive decoding of
    :attr:`generated_frames` frames (FACT-AR: a prefill over the 75 seed frames, then one token per frame)."""
    generated_frames: int
    """Frames produced by :attr:`generate`: N (LSTM) or N − seed_frames (FACT-AR, the hop of its contexts)."""

    @property
    def train(self) -> int:
        """Training FLOPs of one window, ≈ 3 × forward (forward + backward)."""
        return 3 * self.forward


def baseline_flops_per_window(config: CameraBaselineConfig) -> BaselineWindowFlops:
    """Count the FLOPs of one window with :class:`torch.utils.flop_counter.FlopCounterMode` on the ``meta`` device.

    Raises:
        ConfigError: not a :class:`CameraBaselineConfig`.
    """
    from torch.utils.flop_counter import FlopCounterMode

    if not isinstance(config, CameraBaselineConfig):
        raise ConfigError(f"baseline_flops_per_window needs a CameraBaselineConfig, got {type(config).__name__}")
    n = config.seq_len
    with torch.device("meta"):
        model = build_camera_baseline(config).eval()
        pose, music = torch.zeros(1, n, config.pose_dim), torch.zeros(1, n, config.music_dim)
        camera = torch.zeros(1, n, config.camera_dim)
        seed = camera[:, : config.seed_frames] if config.kind == "fact-ar" else None
        with torch.no_grad():
            with FlopCounterMode(display=False) as enc:
                model.encode(pose, music)
            with FlopCounterMode(display=False) as fwd:
                model(camera, pose, music)
            with FlopCounterMode(display=False) as gen:
                model.generate(pose, music, seed_camera=seed, clip=None)
    return BaselineWindowFlops(encode=int(enc.get_total_flops()), forward=int(fwd.get_total_flops()),
                               generate=int(gen.get_total_flops()), generated_frames=n - config.loss_start)
