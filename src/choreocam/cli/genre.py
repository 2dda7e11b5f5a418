"""``choreocam genre train`` / ``choreocam genre predict``: the genre classifier from the command line.

Plain functions that return the text to print; the command-line wiring (and the mapping of
:class:`~choreocam.core.errors.ChoreocamError` to exit code 2) lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

import json
from pathlib import Path

from choreocam.core.errors import UsageError

__all__ = ["predict", "train"]


def train(
    data_dir: Path,
    run_dir: Path,
    *,
    backbone: str = "ast",
    preset: str = "paper",
    epochs: int = 100,
    batch_size: int = 16,
    seed: int = 1234,
    lr: float = 1e-4,
    val_fraction: float = 0.2,
    pretrained_dir: Path | None = None,
    accelerator: str = "auto",
) -> str:
    """Train a genre classifier on ``DATA_DIR/<genre>/<song>`` and write it to ``run_dir``.

    Args:
        data_dir: dataset folder; its sub-folders are named after the genres (pop, ballet, latin, house).
        run_dir: new (or empty) output folder for ``config.json`` and ``model.safetensors``.
        backbone: ``"ast"`` (EnchantDance) or ``"resnet"`` (the paper's baseline).
        preset: ``"paper"`` (AST base, 10-s clips) or ``"tiny"`` (a small model on 2-s clips).
        epochs: training epochs (the paper: 100).
        batch_size: clips per step.
        seed: seed of the split, the initialisation and the shuffling.
        lr: Adam learning rate (the paper: 1e-4).
        val_fraction: fraction of each genre's songs held out for validation.
        pretrained_dir: local folder with pretrained AST weights (``save_pretrained`` layout).
        accelerator: Lightning accelerator (``auto``, ``cpu``, ``gpu``, ...).

    Returns:
        One line per epoch, then where the checkpoint was written.

    Raises:
        ChoreocamError: bad folders, options or audio files (one-line messages).
    """
    from choreocam.models.genre_classifier import check_pretrained_dir, genre_classifier_preset

    data_dir, run_dir = Path(data_dir), Path(run_dir)
    if not data_dir.is_dir():
        raise UsageError(f"{data_dir}: dataset folder does not exist or is not a folder")
    cfg = genre_classifier_preset(preset, backbone=backbone)  # an unknown backbone raises ConfigError there
    if pretrained_dir is not None:  # before any song is decoded or the trainer is imported
        check_pretrained_dir(cfg, Path(pretrained_dir))
    from choreocam.training.engine import train_genre_classifier

    result = train_genre_classifier(
        cfg,
        data_dir=data_dir,
        run_dir=run_dir,
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        seed=seed,
        accelerator=accelerator,
        val_fraction=val_fraction,
        pretrained_dir=pretrained_dir,
    )
    lines = [
        f"{len(result.train_songs)} training songs, {len(result.val_songs)} validation songs; "
        f"{cfg.backbone} backbone, preset {preset}, genres {', '.join(cfg.genres)}"
    ]
    for h in result.history:
        val = "" if h.val_accuracy is None else f", val loss {h.val_loss:.4f}, val accuracy {h.val_accuracy:.3f}"
        lines.append(f"epoch {h.epoch}: train loss {h.train_loss:.4f}, train accuracy {h.train_accuracy:.3f}{val}")
    lines.append(f"wrote {run_dir / 'config.json'} and {run_dir / 'model.safetensors'}")
    return "\n".join(lines)


def predict(song: Path, checkpoint: Path) -> str:
    """Genre probabilities of ``song`` (averaged over its clips) as JSON text, in the model's genre order.

    Args:
        song: an audio file.
        checkpoint: a run folder written by :func:`train`.

    Raises:
        ChoreocamError: missing or unreadable song or checkpoint.
    """
    from choreocam.audio.io import load_audio
    from choreocam.training.checkpoint import load_genre_classifier, predict_genre

    model = load_genre_classifier(Path(checkpoint))
    y, sr = load_audio(song, sr=model.config.sample_rate, min_duration=0.025)
    probs = predict_genre(model, y, sr)
    return json.dumps(probs, indent=2)
