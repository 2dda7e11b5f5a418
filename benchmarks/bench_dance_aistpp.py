"""Dance generators scored against real AIST++ motion, Bailando protocol (issue 20 §2). Prints two tables.

    python benchmarks/bench_dance_aistpp.py --aistpp ../data/aistpp_standin --latent RUN [--edge RUN] \\
        [--out ../data/eval_dance] [--steps 50] [--samples ../shared/samples]

``--aistpp`` is an AIST++ folder with music: the AIST Dance DB songs, or the **stand-in songs** of
``choreocam data standin-music`` (``music/standin.json``; every number of such a run is labelled stand-in in the
table's title). For each GT dance of the protocol (crossmodal test + val, the val split derived by FACT's rule
when the folder has none) the song of that dance conditions one generated dance as long as the song, for:

* **untrained**: the latent run with its denoiser's weights re-initialised (the trained VAE kept);
* **latent**: the EnchantDance latent diffusion run (``--latent``), genre from the AIST++ name (spec §5.5 map);
* **EDGE**: the EDGE baseline run (``--edge``);
* **procedural**: :func:`choreocam.synth.smpl_dance.generate_smpl_dance` on the song's beat grid (the stand-in's
  exact grid from ``standin.json``, or the beat tracker's on real songs), in the dance's AIST++ genre;
* **GT**: the ground-truth dances themselves.

Each set is written as ``<out>/<label>/<sequence>.npz`` (joints, 60 fps, y-up) and scored by
:func:`choreocam.pipelines.evaluate.evaluate_dance_dirs` (Bailando protocol: FID_k / FID_g against every used
AIST++ sequence, Div over the set, BAS music → dance with the beat tracker, PFC). **BAS shuffled** scores the same
dances against the beats of another dance's song (the test dances rotated by half the set): the control BAS must
beat.

With ``--samples`` (default ``../shared/samples`` when present), the latent and EDGE runs also dance the real
songs there (WAVEFILE and the animator pieces with audio, their first ``--sample-seconds``): BAS against the
song's tracked beats and against another sample's, and the motion-only metrics against AIST++.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from choreocam.audio.aistpp import AISTPP_GENRES, aistpp_music_bpm, parse_aistpp_name  # noqa: E402
from choreocam.audio.beats import beats as track_beats  # noqa: E402
from choreocam.audio.features import music_features  # noqa: E402
from choreocam.audio.io import load_audio  # noqa: E402
from choreocam.data.aistpp import (  # noqa: E402
    aistpp_music_dir,
    aistpp_music_path,
    aistpp_sequences,
    aistpp_used_sequences,
    read_aistpp_motion,
    read_standin_marker,
)
from choreocam.evaluation.beat_align import beat_align_score  # noqa: E402
from choreocam.evaluation.suite import GT_LABEL, DanceSequence, evaluate_dance  # noqa: E402
from choreocam.geometry.smpl import smpl_forward_kinematics  # noqa: E402
from choreocam.models.genre_classifier import DEFAULT_GENRES  # noqa: E402
from choreocam.pipelines.dance import DanceGenerationOptions, generate_dance  # noqa: E402
from choreocam.pipelines.evaluate import derived_val_names, evaluate_dance_dirs  # noqa: E402
from choreocam.synth.smpl_dance import generate_smpl_dance  # noqa: E402
from choreocam.training.dance_run import load_dance_model  # noqa: E402
from choreocam.training.dance_tasks import aistpp_genre_map  # noqa: E402

COLUMNS = ("FID_k", "FID_g", "Div_k", "Div_g", "BAS", "PFC")


def gt_names(root: Path) -> list[str]:
    names = aistpp_sequences(root, "test")
    if (root / "splits" / "crossmodal_val.txt").is_file():
        return names + [n for n in aistpp_sequences(root, "val") if n not in names]
    return names + derived_val_names(names)


def model_genre(name: str) -> str:
    return DEFAULT_GENRES[aistpp_genre_map()[AISTPP_GENRES.index(parse_aistpp_name(name).genre)]]


def save(out: Path, name: str, joints: np.ndarray, fps: float) -> None:
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / f"{name}.npz", joints=joints.astype(np.float32), fps=np.float64(fps), up=np.str_("y"))


def untrained(run: Path, seed: int = 0):  # noqa: ANN201
    loaded = load_dance_model(run)
    torch.manual_seed(seed)
    for m in loaded.model.denoiser.modules():
        if hasattr(m, "reset_parameters"):
            m.reset_parameters()
    return loaded


def generate(loaded, wav: Path, *, genre: str | None, seed: int, steps: int, bpm: float | None = None,
             seconds: float | None = None):  # noqa: ANN001, ANN201
    """One dance for a song from a loaded run (the tempo prior ``bpm`` for the FACT features, as in training)."""
    options = DanceGenerationOptions(steps=steps, guidance=None, seed=seed,
                                     window=None if loaded.kind == "dance_edge" else loaded.window)
    y, sr = load_audio(wav, sr=None, duration=seconds)
    feats = music_features(y, sr=sr, fps=loaded.fps, kind=loaded.music_features, start_bpm=bpm)
    return generate_dance(loaded.model, loaded.normalizer, feats, fps=loaded.fps,
                          genre=None if loaded.kind == "dance_edge" else genre, options=options)


def generate_set(label: str, loaded, names: list[str], music_dir: Path, out: Path, steps: int) -> float:  # noqa: ANN001
    """Generate one dance per GT name into ``out/label``; seconds spent."""
    t0 = time.perf_counter()
    for k, name in enumerate(names):
        dance = generate(loaded, aistpp_music_path(name, music_dir), genre=model_genre(name), seed=k, steps=steps,
                         bpm=aistpp_music_bpm(parse_aistpp_name(name).music_id))
        save(out / label, name, dance.joints(), dance.fps)
    return time.perf_counter() - t0


def procedural_set(names: list[str], music_dir: Path, out: Path) -> float:
    t0 = time.perf_counter()
    marker = read_standin_marker(music_dir)
    grid = {s["name"]: s for s in marker["sequences"]} if marker else {}
    for k, name in enumerate(names):
        wav = aistpp_music_path(name, music_dir)
        y, sr = load_audio(wav, sr=None)
        seconds = len(y) / sr
        music_id = parse_aistpp_name(name).music_id
        bpm = aistpp_music_bpm(music_id)
        if name in grid:
            beat_times = np.arange(grid[name]["phase_s"], seconds, 60.0 / bpm)
        else:
            beat_times = np.asarray(track_beats(y, sr=sr, fps=60.0, start_bpm=bpm).beat_frames) / 60.0
        d = generate_smpl_dance(beat_times=beat_times, downbeat_times=beat_times[::4],
                                sections=[(0.0, seconds, 0.7)], duration_s=seconds,
                                genre=parse_aistpp_name(name).genre, seed=k, fps=60.0)
        j = np.asarray(smpl_forward_kinematics(d.rotation_matrices(), d.trans, rotation_format="matrix"))
        save(out / "procedural", name, j, 60.0)
    return time.perf_counter() - t0


def shuffled_music(names: list[str], music_dir: Path, tmp: Path) -> Path:
    """A music folder where each name's wav is the song of the name half the set away (another song)."""
    d = tmp / "shuffled"
    d.mkdir()
    n = len(names)
    for k, name in enumerate(names):
        (d / f"{name}.wav").symlink_to(aistpp_music_path(names[(k + n // 2) % n], music_dir).resolve())
    return d


def row(rep, label: str) -> dict[str, float]:  # noqa: ANN001
    r = rep.rows[label]
    return {c: float(r[c]) if c in r and r[c] is not None else float("nan") for c in COLUMNS}


def reference_loaders(root: Path) -> list:
    """Lazy loaders of every used AIST++ sequence's joints (60 fps): the FID/Div reference set."""
    def loader(name: str):  # noqa: ANN202
        def load() -> DanceSequence:
            m = read_aistpp_motion(root / "motions" / f"{name}.pkl")
            return DanceSequence(np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True)),
                                 fps=60.0, name=name)
        return load

    return [loader(n) for n in aistpp_used_sequences(root)]


def sample_songs(samples: Path) -> list[Path]:
    found = sorted({*samples.rglob("*.wav"), *samples.rglob("*.mp3"), *samples.rglob("*.ogg")})
    return [p for p in found if p.stat().st_size > 10_000]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--aistpp", default=os.environ.get("CHOREOCAM_AISTPP"), type=Path)
    ap.add_argument("--latent", type=Path, required=True)
    ap.add_argument("--edge", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT.parent / "data" / "eval_dance")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--samples", type=Path, default=ROOT.parent / "shared" / "samples")
    ap.add_argument("--sample-seconds", type=float, default=30.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    root = args.aistpp
    music_dir = aistpp_music_dir(root)
    standin = read_standin_marker(music_dir) is not None
    names = gt_names(root)
    warnings.simplefilter("ignore")
    times: dict[str, float] = {}
    runs = {"untrained": untrained(args.latent), "latent": load_dance_model(args.latent)}
    if args.edge is not None:
        runs["EDGE"] = load_dance_model(args.edge)
    for label, loaded in runs.items():
        times[label] = generate_set(label, loaded, names, music_dir, args.out, args.steps)
    times["procedural"] = procedural_set(names, music_dir, args.out)
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as t:
        shuffled = shuffled_music(names, music_dir, Path(t))
        for label in times:
            rep = evaluate_dance_dirs(args.out / label, root, protocol="bailando", beat_source="tracker",
                                      label=label, extras=False, plots=False)
            ctl = evaluate_dance_dirs(args.out / label, root, protocol="bailando", beat_source="tracker",
                                      music_dir=shuffled, label=label, extras=False, plots=False)
            results[label] = {**row(rep, label), "BAS_shuffled": row(ctl, label)["BAS"]}
            results.setdefault(GT_LABEL, {**row(rep, GT_LABEL), "BAS_shuffled": row(ctl, GT_LABEL)["BAS"]})
    music = "STAND-IN music (procedural songs at each song's tempo, beats on the motion's)" if standin else \
        "the AIST Dance DB music"
    print(f"Bailando protocol, {len(names)} GT dances (crossmodal test + val), {music}; BAS with the beat "
          f"tracker; {args.steps} DDIM steps\n")
    print("| set | FID_k | FID_g | Div_k | Div_g | BAS | BAS shuffled music | PFC | generation s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label in [*times, GT_LABEL]:
        r = results[label]
        print(f"| {label} | {r['FID_k']:.2f} | {r['FID_g']:.2f} | {r['Div_k']:.2f} | {r['Div_g']:.2f} | "
              f"{r['BAS']:.4f} | {r['BAS_shuffled']:.4f} | {r['PFC']:.3f} | {times.get(label, 0.0):.0f} |")
    (args.out / "results.json").write_text(json.dumps({"standin": standin, "results": results, "seconds": times},
                                                      indent=1))
    songs = sample_songs(args.samples) if args.samples.is_dir() else []
    if not songs:
        return
    reference = reference_loaders(root)
    print(f"\nReal songs ({len(songs)}, first {args.sample_seconds:g} s each): BAS against the song's tracked beats "
          "and against the next song's; FID/Div against every AIST++ sequence (Bailando protocol)\n")
    print("| model | song | BAS | BAS other song |")
    print("|---|---|---|---|")
    song_beats = {}
    for s in songs:
        y, sr = load_audio(s, sr=None, duration=args.sample_seconds)
        song_beats[s] = np.asarray(track_beats(y, sr=sr, fps=60.0).beat_frames)
    summary = []
    for label in [lb for lb in ("latent", "EDGE") if lb in runs]:
        dances = []
        for k, s in enumerate(songs):
            dance = generate(runs[label], s, genre="pop", seed=k, steps=args.steps, seconds=args.sample_seconds)
            j = dance.joints()
            if dance.fps != 60.0:  # BAS at 60 fps, like the beats
                src = np.arange(len(j)) / dance.fps
                dst = np.arange(int(len(j) * 60.0 / dance.fps)) / 60.0
                j = np.stack([np.stack([np.interp(dst, src, j[:, a, c]) for c in range(3)], -1)
                              for a in range(j.shape[1])], 1)
            own = beat_align_score(j, song_beats[s])
            other = beat_align_score(j, song_beats[songs[(k + 1) % len(songs)]])
            print(f"| {label} | {s.name} | {own:.4f} | {other:.4f} |")
            dances.append(DanceSequence(j, fps=60.0, name=s.stem))
        rep = evaluate_dance(dances, reference, protocol="bailando", label=label, extras=False)
        summary.append((label, row(rep, label)))
    print("\n| model | FID_k | FID_g | Div_k | Div_g | PFC |")
    print("|---|---|---|---|---|---|")
    for label, r in summary:
        print(f"| {label} | {r['FID_k']:.2f} | {r['FID_g']:.2f} | {r['Div_k']:.2f} | {r['Div_g']:.2f} | "
              f"{r['PFC']:.3f} |")


if __name__ == "__main__":
    main()
