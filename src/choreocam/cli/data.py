"""``choreocam data ...``: build the DCM release from raw files, generate synthetic datasets, check a download.

Plain functions that return ``(text, exit code)`` or text; the wiring lives in :mod:`choreocam.cli.main`.
"""

from __future__ import annotations

import json
from pathlib import Path

from choreocam.core.errors import UsageError

__all__ = ["CHECK_LAYOUTS", "SYNTH_LAYOUTS", "check", "dcm_build", "standin_music", "synth"]

SYNTH_LAYOUTS = ("dcm", "aistpp", "choreospectrum")
CHECK_LAYOUTS = ("dcm", "dcm-raw", "aistpp", "choreospectrum")


def dcm_build(raw: Path, model: Path, splits: Path, output: Path, *, check_sizes: bool, force: bool,
              workers: int | None, progress=None) -> str:  # noqa: ANN001
    from choreocam.data.dcm_build import build_dcm

    report = build_dcm(raw, model=model, splits_dir=splits, out_dir=output, check_sizes=check_sizes,
                       progress=progress, workers=workers, force=force)
    c = report.counts
    lines = [f"wrote the DCM release {report.out_dir}: " + ", ".join(f"{k} {v}" for k, v in c.items())]
    lines += [f"  {split}: {len(names)} pieces" for split, names in report.pieces.items()]
    lines += [f"  warning: {w}" for w in report.warnings[:20]]
    lines.append("  seconds: " + ", ".join(f"{k} {v:.1f}" for k, v in report.seconds.items()))
    return "\n".join(lines)


def synth(layout: str, output: Path, *, minutes: float | None, preset: str, seed: int, force: bool,
          progress=None) -> str:  # noqa: ANN001
    if layout not in SYNTH_LAYOUTS:
        raise UsageError(f"--layout must be one of {', '.join(SYNTH_LAYOUTS)}, got {layout!r}")
    if layout == "dcm":
        from choreocam.pipelines.synth_dcm import synth_dcm

        report = synth_dcm(output, minutes=minutes, preset=preset, seed=seed, progress=progress, force=force)
        pieces = {k: len(v) for k, v in report.pieces.items()}
        return (f"wrote a synthetic DCM dataset in {report.out_dir}: {len(report.sequences)} songs, "
                f"{report.minutes:.1f} minutes; raw layout {report.raw_dir}, splits {report.splits_dir}, model "
                f"{report.model_path}, release {report.release_dir} (pieces {json.dumps(pieces)})")
    if output.exists() and any(output.iterdir()) and not force:
        raise UsageError(f"{output}: the folder is not empty; use --force to write into it")
    from choreocam.pipelines.synth_smpl import synth_aistpp, synth_choreospectrum

    run = synth_aistpp if layout == "aistpp" else synth_choreospectrum
    report = run(output, minutes=minutes, preset=preset, seed=seed)
    splits = {k: len(v) for k, v in report.splits.items()}
    return (f"wrote a synthetic {layout} dataset in {report.root}: {len(report.frames)} sequences, "
            f"{report.motion_seconds / 60:.1f} minutes of dance at {report.fps:g} fps, splits {json.dumps(splits)}")


def standin_music(root: Path, output: Path, *, seed: int, force: bool, progress=None) -> str:  # noqa: ANN001
    import numpy as np

    from choreocam.pipelines.aistpp_standin import make_aistpp_standin_music

    phases = make_aistpp_standin_music(root, output, seed=seed, force=force, progress=progress)
    c = np.array([p.contrast for p in phases])
    songs = len({p.music_id for p in phases})
    return (f"wrote {len(phases)} stand-in songs (procedural, {songs} music ids at their AIST++ tempi) in {output}, "
            f"each phase-aligned to its sequence's motion beats (beat contrast: median {np.median(c):.2f}, "
            f"{(c < 0.1).mean():.0%} of the sequences below 0.1); not the AIST Dance DB: label what you train or "
            f"score with them as stand-in")


def check(root: Path, layout: str, *, as_json: bool = False) -> tuple[str, int]:
    if layout not in CHECK_LAYOUTS:
        raise UsageError(f"--layout must be one of {', '.join(CHECK_LAYOUTS)}, got {layout!r}")
    if not Path(root).is_dir():
        raise UsageError(f"{root}: dataset folder does not exist or is not a folder")
    if layout == "dcm":
        from choreocam.data.dcm import check_dcm as run
    elif layout == "dcm-raw":
        from choreocam.data.dcm import check_dcm_raw as run
    elif layout == "aistpp":
        from choreocam.data.aistpp import check_aistpp as run
    else:
        from choreocam.data.choreospectrum import check_choreospectrum as run
    report = run(root)
    text = json.dumps(report.to_dict(), indent=1, ensure_ascii=False) if as_json else report.summary()
    return text, 0 if report.ok else 2
