"""``choreocam eval dance`` and ``choreocam eval camera``: the papers' metrics on folders of results.

Plain functions that return the text to print; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

from pathlib import Path

from choreocam.core.errors import UsageError

__all__ = ["eval_camera", "eval_camera_checkpoint", "eval_dance"]


def _runs(items: list[str]) -> dict[float, list[Path]]:
    runs: dict[float, list[Path]] = {}
    for item in items:
        weight, sep, folder = item.partition("=")
        try:
            w = float(weight)
        except ValueError:
            w = None
        if not sep or w is None or not folder:
            raise UsageError(f"--run must be WEIGHT=FOLDER (e.g. 1.5=results/w1.5), got {item!r}")
        runs.setdefault(w, []).append(Path(folder))
    return runs


def _check_out(out: Path | None, force: bool, *, tradeoff: bool = False) -> None:
    """The -o folder: its parent must exist, and earlier metrics in it are kept unless --force."""
    from choreocam.core.paths import check_output_folder

    if out is not None:
        names = ["tradeoff.json", "tradeoff.md"] if tradeoff else ["metrics.json", "metrics.md"]
        check_output_folder(out, names=names, force=force)


def _table(report) -> str:  # noqa: ANN001 - MetricReport
    from choreocam.evaluation.suite import markdown_table

    return markdown_table(report)


def _split_of(gt: Path) -> tuple[Path, str]:
    from choreocam.data.dcm import DCM_SPLITS

    return (gt.parent, gt.name) if gt.name in DCM_SPLITS else (gt, "Test")


def eval_camera_checkpoint(checkpoint: Path, gt: Path, *, out: Path | None, steps: int | None, seed: int,
                           plots: bool) -> str:
    """Generate every piece of the split with a trained camera model and score the set (``steps`` None: the
    checkpoint's own step count)."""
    from choreocam.pipelines.camera_eval import camera_generator, evaluate_camera_model, load_eval_pieces
    from choreocam.pipelines.evaluate import write_report
    from choreocam.training.camera_run import sampling_options
    from choreocam.training.camera_task import load_camera_model

    model, normalizers, meta = load_camera_model(checkpoint)
    root, split = _split_of(gt)
    pieces = load_eval_pieces(root, split=split, music=model.config.music_features)
    options = sampling_options(meta, steps=steps, seed=seed)
    steps = options.steps
    generate = camera_generator(model, normalizers, options=options)
    label = f"{meta.get('label', 'model')} (step {meta['step']})"
    report = evaluate_camera_model(generate, pieces, label=label)
    report.meta.update(checkpoint=str(checkpoint), data=str(root), split=split, steps=steps, seed=seed)
    if out is not None:
        write_report(report, out, plots=plots)
    tail = f"\n\nwrote {out}/metrics.json, metrics.md" + (" and plots" if plots else "") if out is not None else ""
    return f"{len(pieces)} {split} pieces generated with {checkpoint}\n\n" + _table(report) + tail


def eval_camera(pred: list[Path], gt: Path, *, out: Path | None, runs: list[str], vmd_mode: str,
                plots: bool, checkpoint: Path | None = None, steps: int | None = None, seed: int = 0,
                force: bool = False) -> str:
    from choreocam.pipelines.evaluate import evaluate_camera_dirs, evaluate_camera_runs

    if vmd_mode not in ("dcm", "mmd"):
        raise UsageError(f"--vmd-mode must be dcm or mmd, got {vmd_mode!r}")
    if sum([bool(pred), bool(runs), checkpoint is not None]) != 1:
        raise UsageError("give one of --pred FOLDER (repeat it for several seeds), --run WEIGHT=FOLDER or "
                         "--checkpoint RUN_DIR")
    _check_out(out, force, tradeoff=bool(runs))
    if checkpoint is not None:
        return eval_camera_checkpoint(checkpoint, gt, out=out, steps=steps, seed=seed, plots=plots)
    if runs:
        if out is None:
            raise UsageError("--run needs -o/--output for the trade-off table and plot")
        reports = evaluate_camera_runs(_runs(runs), gt, out_dir=out, vmd_mode=vmd_mode, vmd_convention=vmd_mode,
                                       plots=plots)
        lines = [f"guidance weight {w:g}:\n{_table(r)}" for w, r in sorted(reports.items())]
        return "\n\n".join(lines) + f"\n\nwrote {out}/tradeoff.json, tradeoff.md" + (", tradeoff.png" if plots else "")
    report = evaluate_camera_dirs(pred if len(pred) > 1 else pred[0], gt, out_dir=out, vmd_mode=vmd_mode,
                                  vmd_convention=vmd_mode, plots=plots)
    tail = f"\n\nwrote {out}/metrics.json, metrics.md" + (" and plots" if plots else "") if out is not None else ""
    return _table(report) + tail


def eval_dance(pred: list[Path], gt: Path, *, protocol: str, out: Path | None, music: Path | None, beats: str,
               plots: bool, force: bool = False) -> str:
    from choreocam.pipelines.evaluate import evaluate_dance_dirs

    if not pred:
        raise UsageError("give --pred FOLDER (repeat it for several seeds)")
    if beats not in ("bailando438", "tracker"):
        raise UsageError(f"--beats must be bailando438 or tracker, got {beats!r}")
    _check_out(out, force)
    report = evaluate_dance_dirs(pred if len(pred) > 1 else pred[0], gt, protocol=protocol, out_dir=out,
                                 music_dir=music, beat_source=beats, plots=plots)
    tail = f"\n\nwrote {out}/metrics.json, metrics.md" + (" and plots" if plots else "") if out is not None else ""
    return _table(report) + tail
