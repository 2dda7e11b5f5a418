"""The work behind ``choreocam train dance-vae`` / ``train dance`` and ``choreocam dance generate``: dance run
directories (training, loading) and whole-song generation from them.

Plain functions that return the text the command line prints (:mod:`choreocam.cli.main` only parses and calls
them); ``film --dance-model`` films the dance of :func:`song_dance_maker`. Without ``--checkpoint``,
``dance generate`` dances with the library dancer (:func:`choreocam.pipelines.library_dance.song_library_dance`)
or the procedural one (``--dancer``).

**Run directories.** ``train dance-vae -o RUN`` trains the Dance VAE into ``RUN/vae``. ``train dance -o RUN``
(presets ``paper`` / ``tiny``, EnchantDance) trains the latent diffusion stage into ``RUN/diffusion`` on the
VAE of ``RUN/vae`` when there is one (its EMA weights, frozen), otherwise both stages one after the other
(``--max-steps`` applies to each stage, ``--max-minutes`` is split evenly between them). ``--preset edge``
(or ``edge-tiny``, for tests) trains EDGE into ``RUN/edge``. ``--resume`` continues the stage being trained
(for two stages: the diffusion stage if it has started, else the VAE). Every checkpoint carries a
``"generation"`` metadata entry (frame rate, window, music features, layout) so that ``dance generate
--checkpoint RUN`` needs nothing else (:func:`load_dance_model`).

**Layouts.** ``aistpp`` (EnchantDance's protocol: 219-d, 240 frames at 60 fps; EDGE's: 151-d, 150 frames at
30 fps; music features computed from the wavs), ``choreospectrum`` (219-d, 200 frames at 20 fps, the folder's
own features: ``--music-features`` must name their kind), ``synthetic`` (a folder of ``choreocam data synth``
in either layout, detected; its genres are read from the names).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.audio.features import FEATURE_DIMS
from choreocam.core.errors import ChoreocamError, ConfigError, UsageError
from choreocam.core.paths import PathLike
from choreocam.data.normalize import Normalizer
from choreocam.models.edge_denoiser import EdgeDenoiser
from choreocam.training.dance_tasks import (
    DANCE_EDGE_KIND,
    DANCE_LATENT_KIND,
    DANCE_VAE_KIND,
    DanceVAETask,
    EdgeTask,
    LatentDiffusionTask,
    load_edge_dance,
    load_latent_dance,
)

__all__ = [
    "DANCE_LAYOUTS",
    "DANCE_PRESETS",
    "RUN_INFO_KEY",
    "DanceVAERunTask",
    "EdgeRunTask",
    "LatentDiffusionRunTask",
    "LoadedDanceModel",
    "dance_generate",
    "describe_dance",
    "generate_song_dance",
    "load_dance_model",
    "song_dance_maker",
    "train_dance",
]

DANCE_PRESETS = ("paper", "tiny", "edge", "edge-tiny")
DANCE_LAYOUTS = ("aistpp", "choreospectrum", "synthetic")
PRECISIONS = {"32": "32", "bf16": "bf16-mixed", "16": "16-mixed"}
#: Checkpoint metadata key of the generation facts (fps, window, music features, layout).
RUN_INFO_KEY = "generation"
#: Sub-folders of a dance run directory, in the order :func:`load_dance_model` looks for a generator.
STAGE_DIRS = ("diffusion", "edge")
VAE_DIR = "vae"


# -- run-info tasks and loading ------------------------------------------------------------------------------
class _RunInfo:
    run_info: dict[str, Any]

    def checkpoint_spec(self) -> Any:
        spec = super().checkpoint_spec()  # type: ignore[misc]
        return dataclasses.replace(spec, metadata={**spec.metadata, RUN_INFO_KEY: dict(self.run_info)})


class DanceVAERunTask(_RunInfo, DanceVAETask):
    """:class:`~choreocam.training.dance_tasks.DanceVAETask` whose checkpoints carry ``run_info``
    (metadata ``"generation"``: ``fps``, ``window``, ``music_features``, ``layout``)."""

    def __init__(self, *args: Any, run_info: Mapping[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.run_info = dict(run_info)


class LatentDiffusionRunTask(_RunInfo, LatentDiffusionTask):
    """:class:`~choreocam.training.dance_tasks.LatentDiffusionTask` with ``run_info`` in its checkpoints."""

    def __init__(self, *args: Any, run_info: Mapping[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.run_info = dict(run_info)


class EdgeRunTask(_RunInfo, EdgeTask):
    """:class:`~choreocam.training.dance_tasks.EdgeTask` with ``run_info`` in its checkpoints."""

    def __init__(self, *args: Any, run_info: Mapping[str, Any], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.run_info = dict(run_info)


@dataclass(frozen=True, eq=False)
class LoadedDanceModel:
    """What :func:`load_dance_model` returns: the generator, its motion normaliser and how to feed it.

    Attributes:
        model: a :class:`~choreocam.training.dance_tasks.DanceLatentModel` or an
            :class:`~choreocam.models.edge_denoiser.EdgeDenoiser` (eval mode, CPU).
        normalizer: the motion normaliser of the checkpoint (None: none).
        kind: ``"dance_latent"`` or ``"dance_edge"``.
        fps: the frame rate it was trained at; ``window``: its window length in frames.
        music_features: the music feature kind it was trained on.
        path: the checkpoint's run folder; ``step``: its training step.
        music: what it was trained with: ``"dataset"`` (the dataset's songs), ``"stand-in"`` (procedural stand-in
            songs, ``choreocam data standin-music``) or ``"none"``.
        sampling: how a distilled student samples (its checkpoint's ``sampling``: scheduler, steps, solver steps),
            or None for a diffusion model sampled with DDIM.
    """

    model: Any
    normalizer: Normalizer | None
    kind: str
    fps: float
    window: int
    music_features: str
    path: Path
    step: int
    music: str = "dataset"
    sampling: Mapping[str, Any] | None = None

    @property
    def distilled(self) -> bool:
        """Whether the model is a guidance-distilled few-step student (``train dance-distill``)."""
        cfg = self.model.config if isinstance(self.model, EdgeDenoiser) else self.model.denoiser.config
        return bool(cfg.guidance_embedding)

    @property
    def default_steps(self) -> int:
        """The model's own step count: its checkpoint's ``sampling.steps`` for a student, else 50 DDIM steps."""
        steps = (self.sampling or {}).get("steps")
        return int(steps) if self.distilled and isinstance(steps, int) and steps > 0 else 50

    @property
    def solver_steps(self) -> int:
        """A student's solver grid (50 when its checkpoint does not say)."""
        n = (self.sampling or {}).get("solver_steps")
        return int(n) if isinstance(n, int) and n >= 2 else 50


def _is_run(path: Path) -> bool:
    from choreocam.training.engine import latest_checkpoint

    return path.is_dir() and (latest_checkpoint(path) is not None or (path / "model.safetensors").is_file())


def load_dance_model(path: PathLike, *, ema: bool = True) -> LoadedDanceModel:
    """The dance generator of a run directory of ``choreocam train dance`` (its ``diffusion/`` or ``edge/``
    stage), or of a ``dance_latent`` / ``dance_edge`` run or checkpoint folder itself.

    Without the ``"generation"`` metadata (a checkpoint trained through the API) EDGE is taken at 30 fps;
    the latent model at 20 fps with 200-frame windows (ChoreoSpectrum3D), with a warning.

    Raises:
        UsageError: no generator there (the message says when only a VAE was trained).
        FormatError: a damaged checkpoint or one of another kind.
    """
    from choreocam.training.engine import read_checkpoint

    root = Path(path)
    if not root.is_dir():
        raise UsageError(f"{root}: the dance model run directory does not exist")
    found = next((root / d for d in STAGE_DIRS if _is_run(root / d)), None)
    if found is None:
        if _is_run(root / VAE_DIR) and not _is_run(root):
            raise UsageError(f"{root}: holds only a trained Dance VAE; run `choreocam train dance -o {root}` to "
                             f"train the diffusion stage on top of it")
        found = root
    kind = read_checkpoint(found).kind  # UsageError when nothing is there
    if kind == DANCE_LATENT_KIND:
        model, norm, meta = load_latent_dance(found, ema=ema)
    elif kind == DANCE_EDGE_KIND:
        model, norm, meta = load_edge_dance(found, ema=ema)
    elif kind == DANCE_VAE_KIND:
        raise UsageError(f"{found}: a Dance VAE alone cannot generate; train the diffusion stage on it with "
                         f"`choreocam train dance`")
    else:
        raise UsageError(f"{found}: holds a {kind!r} model, not a dance generator (dance_latent or dance_edge)")
    info = meta.get(RUN_INFO_KEY)
    if isinstance(model, EdgeDenoiser):
        default = {"fps": 30.0, "window": model.config.seq_len, "music_features": model.config.music_features}
    else:
        dim = model.denoiser.config.music_dim
        kinds = [k for k, d in FEATURE_DIMS.items() if d == dim]
        default = {"fps": 20.0, "window": 200, "music_features": kinds[0] if kinds else f"{dim}-d"}
    if not isinstance(info, Mapping):
        if not isinstance(model, EdgeDenoiser):
            warnings.warn(f"{found}: the checkpoint does not say its frame rate and window; assuming 20 fps and "
                          f"200-frame windows (ChoreoSpectrum3D)", stacklevel=2)
        info = default
    info = {**default, **info}
    return LoadedDanceModel(model=model, normalizer=norm, kind=kind, fps=float(info["fps"]),
                            window=int(info["window"]), music_features=str(info["music_features"]), path=found,
                            step=int(meta.get("step", 0)), music=str(info.get("music", "dataset")),
                            sampling=meta.get("sampling") if isinstance(meta.get("sampling"), Mapping) else None)




# -- training -------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Data:
    train: Any
    val: Any
    layout: str
    fps: float
    window: int
    genre_map: tuple[int, ...] | None


def _detect_layout(data: Path | None, layout: str) -> str:
    if layout not in DANCE_LAYOUTS:
        raise UsageError(f"--layout must be one of {', '.join(DANCE_LAYOUTS)}, got {layout!r}")
    if layout != "synthetic":
        return layout
    if data is None:
        return "aistpp"
    if (data / "motions").is_dir() and (data / "splits").is_dir():
        return "aistpp"
    if (data / "smpl").is_dir() and (data / "feature").is_dir():
        return "choreospectrum"
    raise UsageError(f"{data}: neither a synthetic AIST++ folder (motions/, splits/) nor a synthetic "
                     f"ChoreoSpectrum3D folder (smpl/, feature/); make one with `choreocam data synth`")


def _synthetic_names(names: list[str]) -> bool:
    from choreocam.pipelines.synth_smpl import synth_genre_of

    try:
        for n in names:
            synth_genre_of(n)
    except ConfigError:
        return False
    return bool(names)


def _geometry(layout: str, edge: bool) -> tuple[float, int]:
    """(fps, window) of a layout's training windows."""
    from choreocam.data.choreospectrum import CHOREOSPECTRUM_FPS, CHOREOSPECTRUM_ITEM
    from choreocam.data.windows import EDGE_AISTPP, ENCHANTDANCE_AISTPP

    if layout == "choreospectrum":
        return CHOREOSPECTRUM_FPS, CHOREOSPECTRUM_ITEM.length
    w = EDGE_AISTPP if edge else ENCHANTDANCE_AISTPP
    return w.fps, w.length


def _datasets(data: Path, layout: str, *, edge: bool, music_features: str, need_music: bool = True) -> _Data:
    """The train (and val) windows; without ``need_music`` (the VAE stage alone) an AIST++ folder without its music
    is enough: no features are computed and, when the songs are missing, windows are not capped by them."""
    from choreocam.training.dance_tasks import aistpp_genre_map

    if not data.is_dir():
        raise UsageError(f"{data}: dataset folder does not exist or is not a folder")
    fps, window = _geometry(layout, edge)
    if layout == "aistpp":
        from choreocam.data.aistpp import AistppWindowDataset, aistpp_music_dir

        protocol = "edge" if edge else "enchantdance"
        kw: dict[str, Any] = {"music_kind": music_features}
        if not need_music:
            has_music = aistpp_music_dir(data).is_dir()
            kw = {"music_kind": None, "cap_by_audio": has_music}
            if not has_music:
                warnings.warn(f"{data}: no music folder (music/ or wavs/): the VAE trains on the motion alone, its "
                              "windows not cut at the songs' ends", stacklevel=3)
        if need_music:
            from choreocam.data.aistpp import read_standin_marker

            if read_standin_marker(aistpp_music_dir(data)) is not None:
                warnings.warn(f"{aistpp_music_dir(data)}: stand-in songs (standin.json), not the AIST Dance DB: the "
                              "run is recorded as trained on stand-in music; label its results so", stacklevel=3)
        train = AistppWindowDataset(data, split="train", protocol=protocol, **kw)
        try:
            val = AistppWindowDataset(data, split="val", protocol=protocol, **kw)
        except ChoreocamError:
            val = None
        genre_map: tuple[int, ...] | None = aistpp_genre_map()
    else:
        if edge:
            raise UsageError("--preset edge trains on AIST++ (151-d vectors at 30 fps); use --layout aistpp")
        from choreocam.data.choreospectrum import ChoreoSpectrumDataset, choreospectrum_sequences
        from choreocam.pipelines.synth_smpl import synth_genre_of

        names = choreospectrum_sequences(data, "train")
        synthetic = _synthetic_names(names)
        genre_of = synth_genre_of if synthetic else None
        train = ChoreoSpectrumDataset(data, split="train", genre_of=genre_of)
        try:
            val = ChoreoSpectrumDataset(data, split="test", genre_of=genre_of)
        except ChoreocamError:
            val = None
        genre_map = aistpp_genre_map() if synthetic else None
        if len(train):
            width = int(train[0].music.shape[1])
            if width != FEATURE_DIMS[music_features]:
                kinds = [k for k, d in FEATURE_DIMS.items() if d == width]
                hint = f"pass --music-features {kinds[0]}" if kinds else "recompute them"
                raise UsageError(f"{data}: the folder's music features are {width}-d, not {music_features} "
                                 f"({FEATURE_DIMS[music_features]}-d); {hint}")
    if len(train) == 0:
        raise UsageError(f"{data}: the training split has no {window}-frame windows")
    if val is not None and len(val) == 0:
        val = None
    return _Data(train=train, val=val, layout=layout, fps=fps, window=window, genre_map=genre_map)


def _music_source(data: Path, layout: str, stages: list[str]) -> str:
    """What the run's music was: ``"none"`` (a VAE), ``"stand-in"`` (``data standin-music``) or ``"dataset"``."""
    if stages == ["vae"]:
        return "none"
    if layout == "aistpp":
        from choreocam.data.aistpp import aistpp_music_dir, read_standin_marker

        if read_standin_marker(aistpp_music_dir(data)) is not None:
            return "stand-in"
    return "dataset"


def _music_stats(windows: Any, most: int = 2048) -> Any:
    """Per-channel music statistics of (at most ``most`` evenly spread) training windows, for ``music_norm``."""
    from choreocam.models.dance_denoiser import music_feature_stats

    idx = np.unique(np.linspace(0, len(windows) - 1, min(len(windows), most)).round().astype(np.int64))
    return music_feature_stats(windows[int(i)].music for i in idx)


def _configs(preset: str, music_features: str, vae_overrides: Mapping[str, Any] | None = None) -> tuple[Any, Any, Any]:
    """(VAE config, latent denoiser config) or (None, None, EDGE config) of a preset (VAE fields overridden)."""
    if preset.startswith("edge"):
        from choreocam.models.edge_denoiser import edge_denoiser_preset

        return None, None, edge_denoiser_preset(preset, music_features=music_features)
    from choreocam.models.dance_denoiser import latent_denoiser_preset
    from choreocam.models.dance_vae import dance_vae_preset

    vae = dance_vae_preset(preset, **dict(vae_overrides or {}))
    den = latent_denoiser_preset(preset, music_dim=FEATURE_DIMS[music_features], d_model=vae.d_model,
                                 n_latent_tokens=vae.n_latent_tokens, music_norm=True)
    return vae, den, None


def _dry_run(stage: str, preset: str, music_features: str, window: int, vae_cfg: Any, den_cfg: Any,
             edge_cfg: Any, steps: int = 50) -> str:
    from choreocam.training.dance_tasks import dance_vae_report, edge_model_report, latent_diffusion_report

    g = 1e9
    if edge_cfg is not None:
        r = edge_model_report(edge_cfg)
        return (f"{preset} EDGE denoiser ({music_features} music, 151-d motion): {r['parameters']:,} parameters; "
                f"{r['forward_flops'] / g:.2f} GFLOP per {r['seq_len']}-frame window forward "
                f"({r['encode_flops'] / g:.2f} music encoding + {r['denoise_flops'] / g:.2f} denoising), ≈ "
                f"{r['train_flops'] / g:.2f} GFLOP per training window; sampling one window with {steps} guided "
                f"steps ≈ {(r['encode_flops'] * 2 + 2 * steps * r['denoise_flops']) / g:.1f} GFLOP")
    v = dance_vae_report(vae_cfg, n_frames=window)
    lines = [f"{preset} Dance VAE (219-d motion): {v['parameters']:,} parameters; {v['forward_flops'] / g:.2f} "
             f"GFLOP per {window}-frame window forward ({v['encode_flops'] / g:.2f} encode + "
             f"{v['decode_flops'] / g:.2f} decode), ≈ {v['train_flops'] / g:.2f} GFLOP per training window"]
    if stage == "dance":
        r = latent_diffusion_report(den_cfg, vae_config=vae_cfg, n_frames=window)
        lines.append(
            f"{preset} latent denoiser ({music_features} music, {den_cfg.n_genres} genres): "
            f"{r['trainable_parameters']:,} trainable parameters (+ {r['vae_parameters']:,} frozen VAE); "
            f"{r['forward_flops'] / g:.3f} GFLOP per {window}-frame window forward ({r['encode_flops'] / g:.3f} "
            f"condition encoding + {r['denoise_flops'] / g:.3f} denoising), ≈ {r['train_flops'] / g:.2f} GFLOP per "
            f"training window; sampling one window with {steps} guided steps ≈ "
            f"{(2 * r['encode_flops'] + 2 * steps * r['denoise_flops'] + r['decode_flops']) / g:.1f} GFLOP")
    return "\n".join(lines)


def _train_config(*, edge: bool, devices: int, precision: str, max_steps: int | None, max_minutes: float | None,
                  batch_size: int, seed: int, lr: float | None = None) -> Any:
    from choreocam.training.config import TrainConfig

    base = TrainConfig() if edge else TrainConfig(optimizer="adamw", lr=1e-4, weight_decay=0.01)  # spec §6.3 / §5.6
    if lr is not None:
        base = dataclasses.replace(base, lr=lr)
    return dataclasses.replace(base, devices=devices, precision=PRECISIONS[precision], max_steps=max_steps,
                               max_minutes=max_minutes, batch_size=batch_size, seed=seed, ema_warmup=True)


def _summary(name: str, result: Any) -> str:
    last = next((r for r in reversed(result.history) if "train/loss" in r), {})
    loss = f", last training loss {last['train/loss']:.4f}" if last else ""
    return (f"{name}: trained {result.step - result.start_step} steps (now at step {result.step}) in "
            f"{result.seconds:.0f} s{loss}; checkpoint {result.checkpoint}")


def train_dance(stage: str, data: Path | None, out: Path, *, layout: str, preset: str, music_features: str = "fact35",
                devices: int = 1, precision: str = "32", max_steps: int | None = None,
                max_minutes: float | None = None, batch_size: int = 64, resume: bool = False, dry_run: bool = False,
                seed: int = 0, latent_tokens: int | None = None, latent_layout: str | None = None,
                prediction: str | None = None, lr: float | None = None) -> str:
    """``choreocam train dance-vae`` (``stage="dance-vae"``) and ``train dance`` (``stage="dance"``).

    Args:
        stage: ``"dance-vae"`` or ``"dance"`` (module docstring: which stages run).
        data: the dataset folder (may be None with ``dry_run``).
        out: the run directory (``vae/``, ``diffusion/`` or ``edge/`` inside).
        layout: ``aistpp``, ``choreospectrum`` or ``synthetic``.
        preset: ``paper``, ``tiny`` (EnchantDance), ``edge`` or ``edge-tiny`` (EDGE, ``train dance`` only).
        music_features: ``fact35`` (default), ``bailando438`` or ``jukebox``.
        devices, precision, max_steps, max_minutes, batch_size, resume, seed: as ``train camera``.
        dry_run: print the parameters and FLOPs per window and exit.
        latent_tokens, latent_layout: the VAE's ``n_latent_tokens`` and ``latent_layout`` (``global`` / ``local``)
            instead of the preset's (the VAE stage only; the diffusion stage follows the trained VAE, and with a
            local latent puts each latent token at its segment's music position and adds the segment's mean music
            token to it: ``latent_frames``, ``latent_music``).
        prediction: the latent denoiser's ``prediction`` (``eps``, the paper's; ``v``; ``x0``) instead of the
            preset's (the diffusion stage only; EDGE predicts x₀).
        lr: the learning rate of every stage instead of the recipe's (1e-4 AdamW for EnchantDance, spec §5.6;
            2e-4 Adan for EDGE).

    Raises:
        UsageError: bad options, a dataset of another layout, no step or time limit, a non-empty stage folder
            without ``resume``.
    """
    from choreocam.audio.features import check_kind

    if stage not in ("dance-vae", "dance"):
        raise UsageError(f"stage must be 'dance-vae' or 'dance', got {stage!r}")
    if preset not in DANCE_PRESETS:
        raise UsageError(f"--preset must be one of {', '.join(DANCE_PRESETS)}, got {preset!r}")
    edge = preset.startswith("edge")
    vae_overrides: dict[str, Any] = {}
    if latent_tokens is not None:
        if isinstance(latent_tokens, bool) or not isinstance(latent_tokens, int) or latent_tokens < 1:
            raise UsageError(f"--latent-tokens must be a positive integer, got {latent_tokens!r}")
        vae_overrides["n_latent_tokens"] = latent_tokens
    if latent_layout is not None:
        if latent_layout not in ("global", "local"):
            raise UsageError(f"--latent-layout must be global or local, got {latent_layout!r}")
        vae_overrides["latent_layout"] = latent_layout
    if vae_overrides and edge:
        raise UsageError("--latent-tokens / --latent-layout are Dance VAE options; EDGE has no latent")
    if prediction is not None:
        from choreocam.diffusion.parameterization import PREDICTIONS

        if prediction not in PREDICTIONS:
            raise UsageError(f"--prediction must be eps, v or x0, got {prediction!r}")
        if edge:
            raise UsageError("--prediction is a latent denoiser option; EDGE always predicts x0")
        if stage == "dance-vae":
            raise UsageError("--prediction applies to the diffusion stage: `choreocam train dance`")
    if stage == "dance-vae" and edge:
        raise UsageError("EDGE has no VAE stage; train it with `choreocam train dance --preset edge`")
    if lr is not None and (isinstance(lr, bool) or not isinstance(lr, (int, float)) or not math.isfinite(lr)
                           or not 0 < lr <= 1):
        raise UsageError(f"--lr must be a number in (0, 1], got {lr!r}")
    if precision not in PRECISIONS:
        raise UsageError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    try:
        check_kind(music_features)
    except ConfigError as err:
        raise UsageError(f"--music-features: {err}") from None
    data = None if data is None else Path(data)
    lay = _detect_layout(data, layout)
    vae_cfg, den_cfg, edge_cfg = _configs(preset, music_features, vae_overrides)
    if prediction is not None and den_cfg is not None:
        den_cfg = dataclasses.replace(den_cfg, prediction=prediction)
    if dry_run:
        return _dry_run(stage, preset, music_features, _geometry(lay, edge)[1], vae_cfg, den_cfg, edge_cfg)
    if data is None:
        raise UsageError("--data is required unless --dry-run")
    if max_steps is None and max_minutes is None:
        raise UsageError("give --max-steps or --max-minutes (training has no natural end)")
    if max_minutes is not None and not (math.isfinite(max_minutes) and max_minutes > 0):
        raise UsageError(f"--max-minutes must be a positive number, got {max_minutes!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: the run directory is a file")
    vae_dir, diff_dir, edge_dir = out / VAE_DIR, out / STAGE_DIRS[0], out / STAGE_DIRS[1]
    if edge:
        stages = ["edge"]
    elif stage == "dance-vae":
        stages = ["vae"]
    else:
        stages = ["diffusion"] if _is_run(vae_dir) else ["vae", "diffusion"]
    if vae_overrides and "vae" not in stages:
        raise UsageError(f"{vae_dir}: holds a trained Dance VAE, whose latent is fixed; --latent-tokens / "
                         f"--latent-layout apply to a VAE stage only")
    if stages == ["vae", "diffusion"] and vae_dir.exists() and any(vae_dir.iterdir()) and not resume:
        raise UsageError(f"{vae_dir}: holds an unfinished VAE run without a checkpoint; continue it with "
                         f"`choreocam train dance-vae --resume` or choose a new run directory")
    from choreocam.training.dance_tasks import fit_motion_normalizer
    from choreocam.training.engine import fit

    logging.basicConfig(level=logging.INFO, format="%(message)s")
    d = _datasets(data, lay, edge=edge, music_features=music_features, need_music=stages != ["vae"])
    info = {"fps": d.fps, "window": d.window, "music_features": music_features, "layout": d.layout,
            "dataset": str(data), "preset": preset, "music": _music_source(data, lay, stages)}
    minutes = None if max_minutes is None else max_minutes / len(stages)
    cfg = _train_config(edge=edge, devices=devices, precision=precision, max_steps=max_steps, max_minutes=minutes,
                        batch_size=batch_size, seed=seed, lr=lr)
    from choreocam.training.dance_tasks import (
        DanceVAETaskConfig,
        DanceWindowBatches,
        EdgeTaskConfig,
        LatentTaskConfig,
        load_dance_vae,
    )

    train = DanceWindowBatches(d.train)
    val = None if d.val is None else DanceWindowBatches(d.val)
    lines = [f"{lay} data: {len(d.train)} training windows of {d.window} frames at {d.fps:g} fps"
             + ("" if d.val is None else f", {len(d.val)} validation windows")]
    for s in stages:  # a loop over the training stages
        if s == "edge":
            norm = fit_motion_normalizer(d.train)
            task: Any = EdgeRunTask(EdgeTaskConfig(model=edge_cfg), normalizer=norm, run_info=info)
            lines.append(_summary("EDGE", fit(task, train, val, cfg, edge_dir, resume=resume)))
        elif s == "vae":
            task = DanceVAERunTask(DanceVAETaskConfig(model=vae_cfg), run_info=info)
            lines.append(_summary("Dance VAE", fit(task, train, val, cfg, vae_dir, resume=resume)))
        else:
            vae, norm, meta = load_dance_vae(vae_dir)
            vae_info = meta.get(RUN_INFO_KEY, {})
            if isinstance(vae_info, Mapping) and vae_info.get("window") not in (None, d.window):
                warnings.warn(f"{vae_dir}: the VAE was trained on {vae_info.get('window')}-frame windows, the "
                              f"diffusion stage gets {d.window}", stacklevel=2)
            local = vae.config.latent_layout == "local"  # each token at its segment's music, with its mean added
            den = dataclasses.replace(den_cfg, d_model=vae.config.d_model, n_latent_tokens=vae.config.n_latent_tokens,
                                      latent_frames=d.window if local else 0, latent_music=local)
            lcfg = LatentTaskConfig(denoiser=den, genre_map=d.genre_map)
            task = LatentDiffusionRunTask(lcfg, vae, normalizer=norm, run_info=info,
                                          music_stats=_music_stats(d.train))
            lines.append(_summary("latent diffusion", fit(task, train, val, cfg, diff_dir,
                                                          resume=resume or False)))
    return "\n".join(lines)


# -- generation -----------------------------------------------------------------------------------------------
def _resolve_genre(genre: str, genre_checkpoint: Path | None, y: np.ndarray, sr: float, model: Any) -> str | None:
    has_genre = not isinstance(model, EdgeDenoiser) and model.denoiser.has_genre
    if genre in ("none", "null"):
        return None
    if genre != "auto":
        return genre
    if not has_genre:
        return None
    if genre_checkpoint is None:
        warnings.warn("--genre auto without --genre-checkpoint: generating with the unconditional (null) genre",
                      stacklevel=3)
        return None
    from choreocam.models.genre_classifier import DEFAULT_GENRES
    from choreocam.training.checkpoint import load_genre_classifier, predict_genre

    probs = predict_genre(load_genre_classifier(Path(genre_checkpoint)), y, sr)
    best = max(probs, key=probs.get)
    if model.denoiser.config.n_genres != len(DEFAULT_GENRES) or best not in DEFAULT_GENRES:
        warnings.warn(f"the genre network predicts {best!r}, which the dance model does not know; generating with "
                      f"the unconditional (null) genre", stacklevel=3)
        return None
    return best


def generate_song_dance(music: Path, checkpoint: Path | LoadedDanceModel, *, genre: str, genre_checkpoint: Path | None,
                        seconds: float | None, seed: int, steps: int | None, guidance: float | None,
                        progress: Any = None) -> tuple[Any, Any]:
    """A dance for the song ``music`` (its first ``seconds``) from a run (or a loaded one):
    ``(GeneratedDance, LoadedDanceModel)``; the options are checked before the song is decoded. ``steps`` None:
    the model's own (:attr:`LoadedDanceModel.default_steps`)."""
    from choreocam.audio.features import music_features as features
    from choreocam.audio.io import load_audio
    from choreocam.core.limits import check_seconds
    from choreocam.core.paths import require_file
    from choreocam.pipelines.dance import DanceGenerationOptions, generate_dance

    if seconds is not None:
        check_seconds(seconds, name="--seconds")
    require_file(music, what="song")
    loaded = checkpoint if isinstance(checkpoint, LoadedDanceModel) else load_dance_model(checkpoint)
    steps = loaded.default_steps if steps is None else steps
    options = DanceGenerationOptions(steps=steps, guidance=guidance, seed=seed,  # checked before the song is read
                                     window=None if loaded.kind == DANCE_EDGE_KIND else loaded.window,
                                     solver_steps=loaded.solver_steps)
    y, sr = load_audio(music, sr=None, duration=seconds, min_duration=1.0 / loaded.fps)
    feats = features(y, sr=sr, fps=loaded.fps, kind=loaded.music_features)
    g = _resolve_genre(genre, genre_checkpoint, y, sr, loaded.model)
    dance = generate_dance(loaded.model, loaded.normalizer, feats, fps=loaded.fps, genre=g, options=options,
                           progress=progress)
    return dance, loaded


def describe_dance(dance: Any, loaded: Any, steps: int | None, seed: int) -> str:
    family = "EDGE" if loaded.kind == DANCE_EDGE_KIND else "EnchantDance"
    steps = loaded.default_steps if steps is None else steps
    sampler = "LCM steps of a distilled student" if loaded.distilled else "DDIM steps"
    standin = " trained on STAND-IN music," if loaded.music == "stand-in" else ""
    return (f"{dance.n_frames / dance.fps:.1f} s of dance at {dance.fps:g} fps ({family} from {loaded.path},{standin} "
            f"step "
            f"{loaded.step}; genre {dance.genre or 'unconditional'}; {len(dance.starts)} windows of {dance.window} "
            f"frames, {steps} {sampler}, seed {seed}; window disagreement before the cross-fade "
            f"{100 * dance.overlap_error:.1f} cm)")


def song_dance_maker(dance_model: Path, *, genre: str = "auto", genre_checkpoint: Path | None = None,
                     steps: int | None = None, legs: str = "planted", seed: int = 0) -> Any:
    """``film --dance-model RUN``: the run is loaded (and checked) now; returns the ``dance_fn`` of
    :func:`choreocam.pipelines.film.film`: ``(song analysis, MMD model) → (dance VMD, report entry)``, the dance
    generated for the whole song, retargeted, starting with the song (at its music offset; before it holds its
    first pose)."""
    from choreocam.convert.smpl_retarget import LEG_MODES, smpl_to_vmd

    if legs not in LEG_MODES:
        raise UsageError(f"--legs must be one of {', '.join(LEG_MODES)}, got {legs!r}")
    loaded = load_dance_model(Path(dance_model))

    def make(song: Any, mmd_model: Any) -> tuple[Any, dict[str, Any]]:
        dance, _ = generate_song_dance(Path(song.path), loaded, genre=genre, genre_checkpoint=genre_checkpoint,
                                       seconds=None, seed=seed, steps=steps, guidance=None)
        motion = smpl_to_vmd(dance, fps=dance.fps, model=mmd_model, legs=legs)  # type: ignore[arg-type]
        motion.bones["frame"] += int(song.offset)
        return motion, {"dance": "model", "run": str(dance_model),
                        "summary": describe_dance(dance, loaded, steps, seed)}

    return make


def _generate_unlearned(music: Path, output: Path, *, dancer: str, library: Path | None, genre: str,
                        genre_checkpoint: Path | None, intensity: float, seconds: float | None, seed: int,
                        mmd_model: Any, legs: str) -> str:
    from choreocam.core.paths import require_file
    from choreocam.pipelines.dance import write_dance
    from choreocam.pipelines.library_dance import DANCERS, describe_library_dance, song_library_dance

    require_file(music, what="song")
    if dancer not in DANCERS:
        raise UsageError(f"--dancer must be one of {', '.join(DANCERS)}, got {dancer!r}")
    if dancer == "procedural":
        from choreocam.audio.io import load_audio
        from choreocam.pipelines.library_dance import song_beats
        from choreocam.synth.smpl_dance import generate_smpl_dance, genre_style

        code = "PO" if genre in ("auto", "any", "none") else genre_style(genre).code
        y, sr = load_audio(music, sr=None, duration=seconds, min_duration=0.5)
        grid = song_beats(y, sr, fps=60.0)
        dance = generate_smpl_dance(beat_times=grid.beat_times, downbeat_times=grid.downbeat_times,
                                    sections=grid.sections, duration_s=grid.duration, genre=code, seed=seed,
                                    fps=30.0)
        write_dance((dance.poses, dance.trans), output, model=mmd_model, legs=legs, fps=dance.fps)
        return (f"wrote {output}: {dance.n_frames / dance.fps:.1f} s of dance at {dance.fps:g} fps (procedural "
                f"dancer, genre {code}, seed {seed})")
    probs = None
    if genre == "auto" and genre_checkpoint is not None:
        from choreocam.audio.io import load_audio
        from choreocam.training.checkpoint import load_genre_classifier, predict_genre

        net = load_genre_classifier(Path(genre_checkpoint))
        y, sr = load_audio(music, sr=None, duration=seconds)
        probs = predict_genre(net, y, sr)
    dance, lib = song_library_dance(music, library=library, genre=genre, genre_probs=probs, intensity=intensity,
                                    seed=seed, fps=30.0, seconds=seconds)
    write_dance(dance, output, model=mmd_model, legs=legs)
    return f"wrote {output}: " + describe_library_dance(dance, lib, seed)


def dance_generate(music: Path, checkpoint: Path | None, output: Path, *, genre: str = "auto",
                   genre_checkpoint: Path | None = None, seconds: float | None = None, seed: int = 0,
                   steps: int | None = None, guidance: float | None = None, model: Path | None = None,
                   legs: str = "planted",
                   progress: Any = None, force: bool = False, dancer: str = "library", library: Path | None = None,
                   intensity: float = 0.5) -> str:
    """``choreocam dance generate``: a dance for a song, written by suffix (``.vmd`` retargeted onto ``model`` or
    the mannequin, ``.bvh`` SMPL skeleton, ``.npz`` AMASS): from a ``train dance`` run (``checkpoint``), else from
    the library dancer (default) or the procedural dancer (``dancer``).

    Args:
        music: the song.
        checkpoint: the run directory (or a ``dance_latent`` / ``dance_edge`` checkpoint); None: ``dancer``.
        output: ``dance.vmd``, ``dance.bvh`` or ``dance.npz``.
        genre: with a run: ``auto`` (the genre network's prediction with ``genre_checkpoint``, else the
            unconditional genre with a warning), ``none``, or a genre name of the model (pop, ballet, latin, house).
            With the library dancer: ``auto`` (the genre network's with ``genre_checkpoint``, else by tempo),
            ``any`` or an AIST++ genre code of the library (PO, BR, …); the procedural dancer: a code.
        genre_checkpoint: a run of ``choreocam genre train``.
        seconds: only the first this many seconds of the song (default: all of it).
        seed, steps, guidance: sampling (steps None: the model's own, 50 DDIM steps or a distilled student's
            default; guidance None: the model family's default).
        model: PMX/PMD to retarget a ``.vmd`` onto. legs: ``planted`` (default), ``fk`` or ``ik`` (``.vmd``).
        progress: called with ``(step, total)``.
        dancer: without a run: ``library`` or ``procedural``. library: the library dancer's library file
            (default the shipped one). intensity: the library dancer's, 0..1.

    Raises:
        UsageError: a bad suffix or option, output equal to an input, a run without a generator.
    """
    from choreocam.core.paths import check_output
    from choreocam.pipelines.dance import DANCE_SUFFIXES, write_dance

    output = Path(output)
    if output.suffix.lower() not in DANCE_SUFFIXES:
        raise UsageError(f"{output}: -o must end in {', '.join(DANCE_SUFFIXES)}")
    from choreocam.convert.smpl_retarget import LEG_MODES

    if legs not in LEG_MODES:
        raise UsageError(f"--legs must be one of {', '.join(LEG_MODES)}, got {legs!r}")
    check_output(output, force=force, inputs=[music, model])
    mmd_model = None
    if model is not None:
        from choreocam.formats.model import read_model

        mmd_model = read_model(model)
    if checkpoint is None:
        return _generate_unlearned(music, output, dancer=dancer, library=library, genre=genre,
                                   genre_checkpoint=genre_checkpoint, intensity=intensity, seconds=seconds, seed=seed,
                                   mmd_model=mmd_model, legs=legs)
    dance, loaded = generate_song_dance(music, checkpoint, genre=genre, genre_checkpoint=genre_checkpoint,
                                        seconds=seconds, seed=seed, steps=steps, guidance=guidance, progress=progress)
    write_dance(dance, output, model=mmd_model, legs=legs)
    return f"wrote {output}: " + describe_dance(dance, loaded, steps, seed)
