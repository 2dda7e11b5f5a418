"""Music genre classifier: EnchantDance's genre prediction network and its ResNet baseline.

EnchantDance (paper only, spec ``dance.md`` §5.5) predicts one of four coarse genres from 10 s of
music with an Audio Spectrogram Transformer (AST, Gong et al. 2021), "a simple CNN block" on the AST
output combined with it by a skip connection, and an MLP classifier; its baseline is four ResNet
blocks (kernel 3, 50 channels) on the same spectrogram. The paper leaves the CNN block, the token
reduction and the join unspecified; this module decides them as follows.

``backbone="ast"`` (:class:`GenreClassifier` with ``transformers``' :class:`~transformers.ASTModel`):

1. AST encodes the ``(B, n_frames, n_mels)`` log-mel input into ``2 + f·t`` tokens of width ``H``:
   the CLS and distillation tokens, then the patch tokens of an ``f × t`` (frequency × time) grid,
   ``f = (n_mels - patch) // frequency_stride + 1``, ``t = (n_frames - patch) // time_stride + 1``
   (token ``2 + i·t + j`` is frequency patch ``i``, time patch ``j``).
2. **CNN block** (:class:`TokenConvAdapter`) on the patch-token grid seen as an ``H``-channel image
   ``(B, H, f, t)``: LayerNorm over ``H`` → 1×1 conv down to ``adapter_channels`` → GELU →
   ``adapter_kernel``×``adapter_kernel`` conv (padding "same") over frequency and time → GELU → 1×1
   conv back up to ``H``. The up-projection starts at zero, so the block starts as the identity:
   the low-rank, zero-initialised residual is the "draws on LoRA" of the paper's discussion, and a
   pre-trained AST's features reach the classifier unchanged at the first step.
3. **Skip connection**: ``grid ← grid + cnn(grid)``, on the patch tokens (before pooling).
4. **Token reduction**: the mean of the (skip-joined) patch tokens over the whole grid, concatenated
   with AST's own pooled token ``(CLS + distillation) / 2`` (what
   :class:`~transformers.ASTForAudioClassification` classifies), giving a ``2H`` vector.
5. **MLP classifier**: LayerNorm(2H) → Linear(2H, ``mlp_hidden``) → GELU → Dropout(``head_dropout``)
   → Linear(``mlp_hidden``, G).

``backbone="resnet"`` (the paper's baseline): the spectrogram as a one-channel image
``(B, 1, n_mels, n_frames)`` → stem 3×3 conv to ``resnet_channels`` (BatchNorm, ReLU) →
``resnet_blocks`` basic residual blocks (two ``resnet_kernel`` convs with BatchNorm, identity skip, or
a 1×1 projection where the block strides), each with stride ``resnet_stride`` in both axes so that a
10-s spectrogram stays affordable → global average pool → the same MLP classifier (LayerNorm(C) →
Linear → GELU → Dropout → Linear), so the two backbones differ only in the backbone.

Input spectrograms are the Kaldi-style log-mel filter banks of AST (see
:mod:`choreocam.data.genre_dataset`), normalised with ``(x - fbank_mean) / (2 · fbank_std)``.

Pretrained AST weights load only from a local directory (:func:`build_genre_classifier` with
``pretrained_dir``): ``ASTModel.from_pretrained(dir, local_files_only=True)``. Nothing downloads.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch
from torch import Tensor, nn

from choreocam.core.errors import ConfigError, FormatError, UsageError

__all__ = [
    "AST_FRAME_LENGTH",
    "AST_FRAME_SHIFT",
    "DEFAULT_GENRES",
    "GENRE_PRESETS",
    "Backbone",
    "GenreClassifier",
    "GenreClassifierConfig",
    "SpectrogramResNet",
    "TokenConvAdapter",
    "build_genre_classifier",
    "check_pretrained_dir",
    "genre_classifier_preset",
]

Backbone = Literal["ast", "resnet"]

#: The four coarse genres of ChoreoSpectrum3D / EnchantDance, in label order.
DEFAULT_GENRES: tuple[str, ...] = ("pop", "ballet", "latin", "house")

#: Kaldi fbank window of AST at 16 kHz: 25 ms = 400 samples.
AST_FRAME_LENGTH = 400
#: Kaldi fbank hop of AST at 16 kHz: 10 ms = 160 samples.
AST_FRAME_SHIFT = 160
#: The only sample rate AST's fbank (400/160-sample frames, 512-point FFT) is defined for.
AST_SAMPLE_RATE = 16000

#: AST config fields that must agree between :class:`GenreClassifierConfig` and a pretrained directory.
_AST_SHAPE_FIELDS = {
    "hidden_size": "hidden_size",
    "num_layers": "num_hidden_layers",
    "num_heads": "num_attention_heads",
    "intermediate_size": "intermediate_size",
    "patch_size": "patch_size",
    "frequency_stride": "frequency_stride",
    "time_stride": "time_stride",
    "n_frames": "max_length",
    "n_mels": "num_mel_bins",
}


@dataclass(frozen=True)
class GenreClassifierConfig:
    """Everything that defines a genre classifier's architecture and input; saved in checkpoints.

    Fields of the backbone that is not selected are kept (and saved) but unused.
    """

    backbone: Backbone = "ast"
    """``"ast"`` (EnchantDance's AST + CNN + skip + MLP) or ``"resnet"`` (the paper's baseline)."""
    genres: tuple[str, ...] = DEFAULT_GENRES
    """Genre names in label order: logit ``k`` is ``genres[k]``; dataset folders must use these names."""
    clip_seconds: float = 10.0
    """Length of one classifier input clip in seconds (the paper: 10 s)."""
    sample_rate: int = AST_SAMPLE_RATE
    """Audio sample rate in Hz the spectrogram is computed at; AST's fbank is defined for 16000 only."""
    n_mels: int = 128
    """Mel bins of the log-mel filter bank (AST: 128)."""
    n_frames: int = 1024
    """Spectrogram frames fed to the network (10 ms hop); a clip's frames are zero-padded up to it."""
    fbank_mean: float = -4.2677393
    """Mean subtracted from the log-mel values (AudioSet statistics of AST)."""
    fbank_std: float = 4.5689974
    """Standard deviation of the log-mel values; inputs are ``(x - mean) / (2 * std)`` as in AST."""
    hidden_size: int = 768
    """AST token width H."""
    num_layers: int = 12
    """AST transformer layers."""
    num_heads: int = 12
    """AST attention heads (must divide ``hidden_size``)."""
    intermediate_size: int = 3072
    """AST feed-forward width."""
    patch_size: int = 16
    """AST square patch side, in mel bins and frames."""
    frequency_stride: int = 10
    """AST patch stride along the mel axis."""
    time_stride: int = 10
    """AST patch stride along the frame axis."""
    ast_dropout: float = 0.0
    """AST hidden and attention dropout probability (AST's own default: 0)."""
    adapter_channels: int = 64
    """Bottleneck channels of the CNN block on the AST patch-token grid."""
    adapter_kernel: int = 3
    """Kernel side of the CNN block's spatial conv over (frequency patches, time patches); odd."""
    resnet_channels: int = 50
    """ResNet baseline channels (the paper: 50)."""
    resnet_blocks: int = 4
    """ResNet baseline residual blocks (the paper: 4)."""
    resnet_kernel: int = 3
    """ResNet baseline conv kernel side (the paper: 3); odd."""
    resnet_stride: int = 2
    """Stride of each ResNet block's first conv, in both axes (not given by the paper)."""
    mlp_hidden: int = 256
    """Hidden width of the MLP classifier."""
    head_dropout: float = 0.1
    """Dropout probability inside the MLP classifier."""

    def __post_init__(self) -> None:
        if self.backbone not in ("ast", "resnet"):
            raise ConfigError(f"GenreClassifierConfig.backbone must be 'ast' or 'resnet', got {self.backbone!r}")
        genres = tuple(self.genres)
        object.__setattr__(self, "genres", genres)
        if len(genres) < 2:
            raise ConfigError(f"GenreClassifierConfig.genres needs at least two genres, got {genres!r}")
        for g in genres:
            if not isinstance(g, str) or not g or g != g.strip() or "/" in g or "\\" in g or g.startswith("."):
                raise ConfigError(
                    f"GenreClassifierConfig.genres: {g!r} is not a usable genre name (a non-empty folder name "
                    "without slashes, surrounding spaces or a leading dot)"
                )
        if len(set(genres)) != len(genres):
            raise ConfigError(f"GenreClassifierConfig.genres has duplicates: {genres!r}")
        if self.sample_rate != AST_SAMPLE_RATE:
            raise ConfigError(
                f"GenreClassifierConfig.sample_rate must be {AST_SAMPLE_RATE} Hz: AST's Kaldi fbank uses "
                f"25 ms / 10 ms frames of {AST_FRAME_LENGTH}/{AST_FRAME_SHIFT} samples at that rate, "
                f"got {self.sample_rate!r}"
            )
        if not (isinstance(self.clip_seconds, int | float) and math.isfinite(self.clip_seconds)):
            raise ConfigError(f"GenreClassifierConfig.clip_seconds must be a number, got {self.clip_seconds!r}")
        if self.clip_samples < AST_FRAME_LENGTH:
            raise ConfigError(
                f"GenreClassifierConfig.clip_seconds={self.clip_seconds!r} is shorter than one 25-ms fbank frame"
            )
        positive = ("n_mels", "n_frames", "hidden_size", "num_layers", "num_heads", "intermediate_size", "patch_size",
                    "frequency_stride", "time_stride", "adapter_channels", "adapter_kernel", "resnet_channels",
                    "resnet_blocks", "resnet_kernel", "resnet_stride", "mlp_hidden")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"GenreClassifierConfig.{name} must be a positive integer, got {value!r}")
        for name in ("ast_dropout", "head_dropout"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 <= value < 1.0):
                raise ConfigError(f"GenreClassifierConfig.{name} must be in [0, 1), got {value!r}")
        if not (math.isfinite(self.fbank_mean) and math.isfinite(self.fbank_std) and self.fbank_std > 0):
            raise ConfigError(
                f"GenreClassifierConfig: fbank_mean must be finite and fbank_std > 0, got "
                f"{self.fbank_mean!r}, {self.fbank_std!r}"
            )
        if self.clip_frames > self.n_frames:
            raise ConfigError(
                f"GenreClassifierConfig: a {self.clip_seconds:g}-s clip has {self.clip_frames} fbank frames, "
                f"more than n_frames={self.n_frames}; raise n_frames or shorten clip_seconds"
            )
        for name in ("adapter_kernel", "resnet_kernel"):
            if getattr(self, name) % 2 == 0:
                raise ConfigError(
                    f"GenreClassifierConfig.{name} must be odd (for 'same' padding), got {getattr(self, name)}"
                )
        if self.backbone == "ast":
            if self.hidden_size % self.num_heads:
                raise ConfigError(
                    f"GenreClassifierConfig: num_heads={self.num_heads} does not divide hidden_size={self.hidden_size}"
                )
            if self.patch_size > self.n_mels or self.patch_size > self.n_frames:
                raise ConfigError(
                    f"GenreClassifierConfig: patch_size={self.patch_size} is larger than the spectrogram "
                    f"({self.n_mels} mels × {self.n_frames} frames)"
                )

    # -- derived quantities -------------------------------------------------------------------------
    @property
    def num_genres(self) -> int:
        """Number of classes G."""
        return len(self.genres)

    @property
    def clip_samples(self) -> int:
        """Samples in one clip at ``sample_rate``: ``round(clip_seconds * sample_rate)``."""
        return int(round(self.clip_seconds * self.sample_rate))

    @property
    def clip_frames(self) -> int:
        """Fbank frames of one full clip (Kaldi ``snip_edges``): ``1 + (samples - 400) // 160``."""
        return 1 + (self.clip_samples - AST_FRAME_LENGTH) // AST_FRAME_SHIFT

    @property
    def patch_grid(self) -> tuple[int, int]:
        """AST patch grid ``(f, t)``: frequency patches × time patches."""
        f = (self.n_mels - self.patch_size) // self.frequency_stride + 1
        t = (self.n_frames - self.patch_size) // self.time_stride + 1
        return f, t

    def ast_config(self) -> Any:
        """The :class:`transformers.ASTConfig` of the backbone (imports ``transformers``)."""
        from transformers import ASTConfig

        return ASTConfig(
            hidden_size=self.hidden_size,
            num_hidden_layers=self.num_layers,
            num_attention_heads=self.num_heads,
            intermediate_size=self.intermediate_size,
            hidden_dropout_prob=float(self.ast_dropout),
            attention_probs_dropout_prob=float(self.ast_dropout),
            patch_size=self.patch_size,
            frequency_stride=self.frequency_stride,
            time_stride=self.time_stride,
            max_length=self.n_frames,
            num_mel_bins=self.n_mels,
        )

    # -- JSON form ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict of every field (``genres`` as a list)."""
        d = dataclasses.asdict(self)
        d["genres"] = list(self.genres)
        return d

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "config") -> GenreClassifierConfig:
        """Rebuild a config written by :meth:`to_dict`; missing fields take their defaults.

        Raises:
            FormatError: ``data`` is not a mapping, or it has a field this version does not know.
            ConfigError: a value is out of range.
        """
        if not isinstance(data, Mapping):
            raise FormatError(f"{source}: the model config must be a JSON object, got {type(data).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise FormatError(f"{source}: unknown GenreClassifierConfig fields {unknown}; written by a newer version?")
        kwargs = dict(data)
        if "genres" in kwargs:
            if not isinstance(kwargs["genres"], list | tuple):
                raise FormatError(f"{source}: 'genres' must be a list of names, got {kwargs['genres']!r}")
            kwargs["genres"] = tuple(kwargs["genres"])
        return cls(**kwargs)


def genre_classifier_preset(
    name: str, *, backbone: Backbone = "ast", genres: tuple[str, ...] = DEFAULT_GENRES
) -> GenreClassifierConfig:
    """A named configuration: ``"paper"`` (AudioSet AST base, 10-s clips) or ``"tiny"`` (CPU tests, 2-s clips).

    Args:
        name: a key of :data:`GENRE_PRESETS`.
        backbone: ``"ast"`` or ``"resnet"``.
        genres: genre names in label order.

    Raises:
        ConfigError: unknown preset name.
    """
    if name not in GENRE_PRESETS:
        raise ConfigError(f"unknown genre classifier preset {name!r}; expected one of {', '.join(GENRE_PRESETS)}")
    return dataclasses.replace(GENRE_PRESETS[name], backbone=backbone, genres=tuple(genres))


#: Named configurations. ``paper``: AST base as pre-trained on AudioSet (12 layers, 768 wide, 12
#: heads, 16×16 patches with stride 10, 1024 frames × 128 mels; 86,187,264 backbone parameters) on
#: 10-s clips. ``tiny``: 2 layers, 64 wide, 4 heads, 2-s clips (198 frames, padded to 200) for CPU tests.
GENRE_PRESETS: Mapping[str, GenreClassifierConfig] = {
    "paper": GenreClassifierConfig(),
    "tiny": GenreClassifierConfig(
        clip_seconds=2.0,
        n_frames=200,
        hidden_size=64,
        num_layers=2,
        num_heads=4,
        intermediate_size=128,
        adapter_channels=16,
        resnet_channels=16,
        mlp_hidden=64,
    ),
}


class TokenConvAdapter(nn.Module):
    """The CNN block on AST's patch-token grid: a zero-initialised, low-rank convolutional residual.

    ``forward`` returns the residual only; the caller adds it to its input (the skip connection).
    """

    def __init__(self, hidden_size: int, *, channels: int, kernel_size: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden_size)
        self.down = nn.Conv2d(hidden_size, channels, kernel_size=1)
        self.conv = nn.Conv2d(channels, channels, kernel_size=kernel_size, padding=kernel_size // 2)
        self.up = nn.Conv2d(channels, hidden_size, kernel_size=1)
        self.act = nn.GELU()
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, grid: Tensor) -> Tensor:
        """Residual for ``grid`` of shape ``(B, H, f, t)``; same shape, zero at initialisation."""
        x = self.norm(grid.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)
        x = self.act(self.down(x))
        x = self.act(self.conv(x))
        return self.up(x)


class _ResidualBlock(nn.Module):
    """Basic ResNet block: conv-BN-ReLU-conv-BN plus a skip (1×1 projection when the shape changes)."""

    def __init__(self, in_ch: int, out_ch: int, *, kernel_size: int, stride: int) -> None:
        super().__init__()
        pad = kernel_size // 2
        self.conv1 = nn.Conv2d(in_ch, out_ch, kernel_size, stride=stride, padding=pad, bias=False)
        self.bn1 = nn.BatchNorm2d(out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, kernel_size, padding=pad, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_ch != out_ch:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, kernel_size=1, stride=stride, bias=False), nn.BatchNorm2d(out_ch)
            )

    def forward(self, x: Tensor) -> Tensor:
        y = torch.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return torch.relu(y + self.shortcut(x))


class SpectrogramResNet(nn.Module):
    """The paper's baseline backbone: a stem conv and ``blocks`` residual blocks, global average pooled."""

    def __init__(self, *, channels: int, blocks: int, kernel_size: int, stride: int) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(1, channels, kernel_size, padding=kernel_size // 2, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(),
        )
        self.blocks = nn.Sequential(
            *[_ResidualBlock(channels, channels, kernel_size=kernel_size, stride=stride) for _ in range(blocks)]
        )

    def forward(self, spec: Tensor) -> Tensor:
        """``(B, n_frames, n_mels)`` spectrogram → ``(B, channels)`` pooled features."""
        x = spec.transpose(1, 2).unsqueeze(1)  # (B, 1, n_mels, n_frames): frequency × time image
        x = self.blocks(self.stem(x))
        return x.mean(dim=(2, 3))


def _mlp_head(in_features: int, *, hidden: int, num_classes: int, dropout: float) -> nn.Sequential:
    return nn.Sequential(
        nn.LayerNorm(in_features),
        nn.Linear(in_features, hidden),
        nn.GELU(),
        nn.Dropout(dropout),
        nn.Linear(hidden, num_classes),
    )


class GenreClassifier(nn.Module):
    """Genre logits from normalised log-mel spectrograms; randomly initialised (see :func:`build_genre_classifier`).

    Args:
        config: the architecture; kept as ``self.config``.
    """

    def __init__(self, config: GenreClassifierConfig) -> None:
        super().__init__()
        self.config = config
        self.backbone: nn.Module
        if config.backbone == "ast":
            from transformers import ASTModel

            self.backbone = ASTModel(config.ast_config())
            self.adapter: TokenConvAdapter | None = TokenConvAdapter(
                config.hidden_size, channels=config.adapter_channels, kernel_size=config.adapter_kernel
            )
            features = 2 * config.hidden_size
        else:
            self.backbone = SpectrogramResNet(
                channels=config.resnet_channels,
                blocks=config.resnet_blocks,
                kernel_size=config.resnet_kernel,
                stride=config.resnet_stride,
            )
            self.adapter = None
            features = config.resnet_channels
        self.head = _mlp_head(
            features, hidden=config.mlp_hidden, num_classes=config.num_genres, dropout=config.head_dropout
        )

    @property
    def genres(self) -> tuple[str, ...]:
        """Genre names in logit order."""
        return self.config.genres

    def features(self, spec: Tensor) -> Tensor:
        """The vector the MLP classifier sees: ``(B, 2H)`` for AST, ``(B, resnet_channels)`` for the ResNet."""
        cfg = self.config
        if spec.ndim != 3 or spec.shape[1:] != (cfg.n_frames, cfg.n_mels):
            raise ConfigError(
                f"GenreClassifier expects spectrograms of shape (batch, {cfg.n_frames}, {cfg.n_mels}), "
                f"got {tuple(spec.shape)}"
            )
        if self.adapter is None:
            return self.backbone(spec)
        tokens = self.backbone(input_values=spec).last_hidden_state  # (B, 2 + f*t, H)
        f, t = cfg.patch_grid
        b, _, h = tokens.shape
        pooled = 0.5 * (tokens[:, 0] + tokens[:, 1])  # AST's (CLS + distillation) / 2
        grid = tokens[:, 2:].transpose(1, 2).reshape(b, h, f, t)  # patch 2 + i*t + j → grid[:, :, i, j]
        grid = grid + self.adapter(grid)  # CNN block joined by the skip connection
        return torch.cat([pooled, grid.mean(dim=(2, 3))], dim=1)

    def forward(self, spec: Tensor) -> Tensor:
        """Logits ``(B, G)`` for normalised log-mel spectrograms ``(B, n_frames, n_mels)``."""
        return self.head(self.features(spec))

    def backbone_parameter_count(self) -> int:
        """Parameters of the backbone alone (AST or ResNet), without the CNN block and the classifier."""
        return sum(p.numel() for p in self.backbone.parameters())


def _first_line(err: BaseException) -> str:
    lines = str(err).strip().splitlines()
    return (lines[0] if lines else type(err).__name__)[:200]


#: Weight files of a ``save_pretrained`` folder, in the order transformers looks for them.
_WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin",
                 "pytorch_model.bin.index.json")
_EXPECTED_LAYOUT = "a folder written by save_pretrained: config.json and model.safetensors or pytorch_model.bin"
_MAX_SAFETENSORS_HEADER = 100 << 20  # the safetensors library's own limit on the JSON header


def _check_safetensors(path: Path) -> None:
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(8)
        n = int.from_bytes(head, "little") if len(head) == 8 else -1
        if n < 2 or n > min(size - 8, _MAX_SAFETENSORS_HEADER):
            raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a safetensors file "
                              f"(truncated, or its header length {n} does not fit the {size}-byte file)")
        try:
            header = json.loads(fh.read(n))
        except (ValueError, UnicodeDecodeError) as err:
            raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a safetensors file "
                              f"(its header is not JSON: {_first_line(err)})") from None
    if not isinstance(header, dict):
        raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a safetensors file "
                          "(its header is not a JSON object)")
    end = 0
    for name, info in header.items():
        if name == "__metadata__":
            continue
        offsets = info.get("data_offsets") if isinstance(info, dict) else None
        if (not isinstance(offsets, list) or len(offsets) != 2 or not all(type(o) is int for o in offsets)
                or not 0 <= offsets[0] <= offsets[1]):
            raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a safetensors file "
                              f"(tensor {name!r:.80} has no valid data_offsets)")
        end = max(end, offsets[1])
    if 8 + n + end > size:
        raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is truncated (its header describes "
                          f"{8 + n + end} bytes, the file has {size})")


def _check_torch_bin(path: Path) -> None:
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as zf:
                if any(name.endswith("data.pkl") for name in zf.namelist()):
                    return
        else:
            with path.open("rb") as fh:
                if fh.read(2) == b"\x80\x02":  # torch's legacy (pre-1.6) format: a pickle
                    return
    except (OSError, zipfile.BadZipFile, ValueError) as err:
        raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a PyTorch checkpoint "
                          f"({_first_line(err)})") from None
    raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a PyTorch checkpoint (expected "
                      "the zip archive torch.save writes; it is truncated or something else)")


def _check_weight_index(path: Path) -> None:
    try:
        index = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a weight index (expected "
                          f"JSON with a weight_map; {_first_line(err)})") from None
    weight_map = index.get("weight_map") if isinstance(index, dict) else None
    if not isinstance(weight_map, dict) or not all(isinstance(v, str) for v in weight_map.values()):
        raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} is not a weight index (expected "
                          "a JSON object with a weight_map of file names)")
    for shard in sorted(set(weight_map.values())):
        shard_path = path.parent / shard
        if Path(shard).name != shard or not shard_path.is_file():
            raise FormatError(f"{path.parent}: cannot load AST weights: {path.name} lists the weight file "
                              f"{shard!r:.80}, which is not in the folder")
        (_check_safetensors if shard.endswith(".safetensors") else _check_torch_bin)(shard_path)


def check_pretrained_dir(config: GenreClassifierConfig, pretrained_dir: Path) -> None:
    """Check a pretrained AST folder without loading its weights (cheap: call it before any other work).

    Checks that it is a folder holding a ``config.json`` of an Audio Spectrogram Transformer of the
    shape ``config`` asks for, and a weight file that is complete as far as its header tells
    (``model.safetensors``, ``pytorch_model.bin`` or a sharded index with its shards, the first
    present in the order transformers uses).

    Raises:
        UsageError: ``config`` is not the AST backbone, or ``pretrained_dir`` is not a directory.
        FormatError: ``config.json`` or the weights are missing, unreadable, truncated or of another model.
        ConfigError: the directory's AST shape differs from ``config`` (the message lists the fields).
    """
    pretrained_dir = Path(pretrained_dir)
    if config.backbone != "ast":
        raise UsageError(f"{pretrained_dir}: pretrained weights are for the AST backbone, not {config.backbone!r}")
    if not pretrained_dir.is_dir():
        raise UsageError(f"{pretrained_dir}: pretrained AST directory does not exist or is not a directory")
    config_file = pretrained_dir / "config.json"
    if not config_file.is_file():
        raise FormatError(f"{pretrained_dir}: not a saved AST: no config.json; expected {_EXPECTED_LAYOUT}")
    try:
        saved = json.loads(config_file.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise FormatError(f"{pretrained_dir}: not a saved AST: config.json is not readable JSON ({_first_line(err)}); "
                          f"expected {_EXPECTED_LAYOUT}") from None
    if not isinstance(saved, dict):
        raise FormatError(f"{pretrained_dir}: not a saved AST: config.json holds a {type(saved).__name__}, "
                          "expected a JSON object (a saved AST config)")
    from transformers import ASTConfig

    model_type = saved.get("model_type")
    if model_type != ASTConfig.model_type:
        raise FormatError(
            f"{config_file}: model_type is {model_type!r:.80}, not an Audio Spectrogram Transformer "
            f"({ASTConfig.model_type!r})"
        )
    try:
        theirs = ASTConfig.from_pretrained(str(pretrained_dir), local_files_only=True)
    except Exception as err:  # noqa: BLE001 - whatever transformers raises for a bad config is a format problem
        raise FormatError(f"{pretrained_dir}: not a saved AST: config.json is not an AST config "
                          f"({_first_line(err)})") from None
    mismatched = [
        f"{ours}={getattr(config, ours)!r} vs {name}={getattr(theirs, name, None)!r}"
        for ours, name in _AST_SHAPE_FIELDS.items()
        if getattr(config, ours) != getattr(theirs, name, None)
    ]
    if mismatched:
        raise ConfigError(f"{pretrained_dir}: pretrained AST does not match the config: {'; '.join(mismatched)}")
    weights = next((pretrained_dir / n for n in _WEIGHT_FILES if (pretrained_dir / n).is_file()), None)
    if weights is None:
        raise FormatError(f"{pretrained_dir}: cannot load AST weights: no model.safetensors or pytorch_model.bin; "
                          f"expected {_EXPECTED_LAYOUT}")
    if weights.name.endswith(".index.json"):
        _check_weight_index(weights)
    elif weights.suffix == ".safetensors":
        _check_safetensors(weights)
    else:
        _check_torch_bin(weights)


def build_genre_classifier(
    config: GenreClassifierConfig, *, pretrained_dir: Path | None = None
) -> GenreClassifier:
    """A :class:`GenreClassifier`, with AST weights from a local directory when one is given.

    Args:
        config: the architecture.
        pretrained_dir: a folder written by ``save_pretrained`` of an ``ASTModel`` or
            ``ASTForAudioClassification`` (e.g. a local copy of the AudioSet AST), read with
            ``local_files_only=True``; its AST shape must match ``config``. ``None``: random weights.
            It is checked with :func:`check_pretrained_dir` before the model is built.

    Raises:
        UsageError: ``pretrained_dir`` is given for the ResNet backbone, or is not a directory.
        FormatError: the directory holds no loadable AST (every failure of the weights is one line
            naming the folder).
        ConfigError: the directory's AST shape differs from ``config`` (the message lists the fields).
    """
    if pretrained_dir is None:
        return GenreClassifier(config)
    pretrained_dir = Path(pretrained_dir)
    check_pretrained_dir(config, pretrained_dir)
    model = GenreClassifier(config)
    from transformers import ASTModel
    from transformers.utils import logging as hf_logging

    bars, verbosity = hf_logging.is_progress_bar_enabled(), hf_logging.get_verbosity()
    hf_logging.disable_progress_bar()
    hf_logging.set_verbosity_error()  # its load report lists the unused classification head of a fine-tuned AST
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "some weights were not used" for a checkpoint with a head
            ast, info = ASTModel.from_pretrained(str(pretrained_dir), local_files_only=True, output_loading_info=True)
    except MemoryError:
        raise FormatError(f"{pretrained_dir}: cannot load AST weights: out of memory") from None
    except Exception as err:  # noqa: BLE001 - safetensors, torch.load and pickle errors of a corrupt file alike
        raise FormatError(f"{pretrained_dir}: cannot load AST weights ({type(err).__name__}: "
                          f"{_first_line(err)})") from None
    finally:
        hf_logging.set_verbosity(verbosity)
        if bars:
            hf_logging.enable_progress_bar()
    if info.get("missing_keys") or info.get("mismatched_keys"):
        raise FormatError(
            f"{pretrained_dir}: AST weights are incomplete: missing {sorted(info.get('missing_keys', ()))[:5]}, "
            f"mismatched {sorted(info.get('mismatched_keys', ()))[:5]}"
        )
    try:
        model.backbone.load_state_dict(ast.state_dict(), strict=True)
    except RuntimeError as err:
        raise FormatError(f"{pretrained_dir}: AST weights do not fit the model ({_first_line(err)})") from None
    return model
