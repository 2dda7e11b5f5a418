"""The library dancer judged as the papers judge dance (issue 21 §3), and its speed (§2). Prints tables.

    python benchmarks/bench_library_dancer.py --aistpp ../data/aistpp_standin [--library LIB] \\
        [--out ../data/eval_library] [--previous ../data/eval_dance/results.json] [--samples ../shared/samples]

* **Bailando protocol** against the real ground truth: for each GT dance of the protocol (crossmodal test + val)
  the library dancer dances that dance's song (the beat tracker's beats, downbeats and phrases, as a user's song
  gets them), as long as the song, seed = its index. FID_k / FID_g against every used AIST++ sequence, Div over
  the set, BAS with the beat tracker, PFC, and the extras (foot skating, jitter). ``BAS shuffled``: the same
  dances against another dance's song. The library must be built from the training split (it is checked).
  ``--previous`` adds the rows of ``bench_dance_aistpp.py`` (learned models, procedural dancer) side by side.
* **Real songs** (``--samples``): the dancer on every song there (whole songs): BAS against the song's own beats
  and another song's, FID/Div against AIST++.
* **Speed**: a 3-minute song (the pop generator's), the library load, the beat analysis and the dance, on this
  machine's cores (``--threads``).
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

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_dance_aistpp import gt_names, reference_loaders, row, sample_songs, save, shuffled_music  # noqa: E402

from choreocam.audio.beats import beats as track_beats  # noqa: E402
from choreocam.audio.io import load_audio  # noqa: E402
from choreocam.data.aistpp import (  # noqa: E402
    aistpp_music_dir,
    aistpp_music_path,
    read_standin_marker,
)
from choreocam.evaluation.beat_align import beat_align_score  # noqa: E402
from choreocam.evaluation.suite import GT_LABEL, DanceSequence, evaluate_dance  # noqa: E402
from choreocam.pipelines.evaluate import evaluate_dance_dirs  # noqa: E402
from choreocam.pipelines.library_dance import song_beats  # noqa: E402
from choreocam.synth.library_dancer import LibraryDancerOptions, library_dance  # noqa: E402
from choreocam.synth.motion_library import bundled_library_path, read_motion_library  # noqa: E402

EXTRAS = ("foot_skating", "jitter")


def library_set(lib, names: list[str], music_dir: Path, out: Path, *, genre_from_name: bool) -> float:  # noqa: ANN001
    from choreocam.audio.aistpp import parse_aistpp_name

    t0 = time.perf_counter()
    for k, name in enumerate(names):
        y, sr = load_audio(aistpp_music_path(name, music_dir), sr=None)
        grid = song_beats(y, sr, fps=60.0)
        genre = parse_aistpp_name(name).genre if genre_from_name else None
        d = library_dance(lib, beat_times=grid.beat_times, downbeat_times=grid.downbeat_times,
                          duration_s=grid.duration, sections=grid.sections,
                          options=LibraryDancerOptions(genre=genre, seed=k, fps=60.0))
        save(out, name, d.joints(), 60.0)
    return time.perf_counter() - t0


def extras_of(rep, label: str) -> dict[str, float]:  # noqa: ANN001
    r = rep.extras.get(label, {})
    return {k: float(r[k]) if r.get(k) is not None else float("nan") for k in EXTRAS}


def speed(lib_path: Path) -> list[tuple[str, float]]:
    from choreocam.synth.library_dancer import library_dance as dance_fn
    from choreocam.synth.motion_library import load_bundled_library
    from choreocam.synth.music import generate_song, write_song

    with tempfile.TemporaryDirectory() as t:
        song = generate_song(duration_s=180.0, seed=0, style="pop")
        wav = Path(t) / "song.wav"
        write_song(song, wav)
        t0 = time.perf_counter()
        lib = load_bundled_library(lib_path)
        _ = lib.quaternions
        t1 = time.perf_counter()
        y, sr = load_audio(wav, sr=None)
        grid = song_beats(y, sr, fps=30.0)
        t2 = time.perf_counter()
        d = dance_fn(lib, beat_times=grid.beat_times, downbeat_times=grid.downbeat_times, duration_s=grid.duration,
                     sections=grid.sections, options=LibraryDancerOptions(seed=0, fps=30.0))
        t3 = time.perf_counter()
    return [("library load", t1 - t0), ("song decode + beats + phrases", t2 - t1),
            (f"dance ({d.n_frames} frames at 30 fps, {len(d.clips)} clips)", t3 - t2), ("total", t3 - t0)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--aistpp", default=os.environ.get("CHOREOCAM_AISTPP"), type=Path)
    ap.add_argument("--library", type=Path, default=bundled_library_path())
    ap.add_argument("--out", type=Path, default=ROOT.parent / "data" / "eval_library")
    ap.add_argument("--previous", type=Path, default=ROOT.parent / "data" / "eval_dance" / "results.json")
    ap.add_argument("--samples", type=Path, default=ROOT.parent / "shared" / "samples")
    ap.add_argument("--any-genre", action="store_true", help="let the dancer choose the genre (default: the GT's)")
    ap.add_argument("--speed-only", action="store_true")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    print("| stage (3-minute song) | seconds |\n|---|---|")
    for label, s in speed(args.library):
        print(f"| {label} | {s:.2f} |")
    if args.speed_only:
        return
    root = args.aistpp
    lib = read_motion_library(args.library)
    if lib.meta.get("split") != "train":
        raise SystemExit(f"{args.library}: built from split {lib.meta.get('split')!r}, not train")
    music_dir = aistpp_music_dir(root)
    standin = read_standin_marker(music_dir) is not None
    names = gt_names(root)
    overlap = set(names) & {s.name for s in lib.sequences}
    if overlap:
        raise SystemExit(f"{len(overlap)} evaluation dances are in the library, e.g. {sorted(overlap)[0]}")
    seconds = library_set(lib, names, music_dir, args.out / "library", genre_from_name=not args.any_genre)
    with tempfile.TemporaryDirectory() as t:
        shuffled = shuffled_music(names, music_dir, Path(t))
        rep = evaluate_dance_dirs(args.out / "library", root, protocol="bailando", beat_source="tracker",
                                  label="library", extras=True, plots=False)
        ctl = evaluate_dance_dirs(args.out / "library", root, protocol="bailando", beat_source="tracker",
                                  music_dir=shuffled, label="library", extras=False, plots=False)
    results = {"library": {**row(rep, "library"), "BAS_shuffled": row(ctl, "library")["BAS"],
                           **extras_of(rep, "library")},
               GT_LABEL: {**row(rep, GT_LABEL), "BAS_shuffled": row(ctl, GT_LABEL)["BAS"],
                          **extras_of(rep, GT_LABEL)}}
    prev = json.loads(args.previous.read_text())["results"] if args.previous.is_file() else {}
    music = "STAND-IN music" if standin else "the AIST Dance DB music"
    print(f"\nBailando protocol, {len(names)} GT dances (crossmodal test + val), {music}; BAS with the beat tracker; "
          f"library {args.library.name} ({len(lib.sequences)} training sequences); generation {seconds:.0f} s\n")
    print("| set | FID_k | FID_g | Div_k | Div_g | BAS | BAS shuffled | PFC | foot skating | jitter |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label in ["library", *[k for k in prev if k != GT_LABEL], GT_LABEL]:
        r = results.get(label) or prev[label]
        print(f"| {label} | {r['FID_k']:.2f} | {r['FID_g']:.2f} | {r['Div_k']:.2f} | {r['Div_g']:.2f} | "
              f"{r['BAS']:.4f} | {r.get('BAS_shuffled', float('nan')):.4f} | {r['PFC']:.3f} | "
              f"{r.get('foot_skating', float('nan')):.3f} | {r.get('jitter', float('nan')):.3f} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(json.dumps({"standin": standin, "results": results}, indent=1))

    songs = sample_songs(args.samples) if args.samples.is_dir() else []
    if not songs:
        return

    dances, beats = [], {}
    for s in songs:
        y, sr = load_audio(s, sr=None)
        beats[s] = np.asarray(track_beats(y, sr=sr, fps=60.0).beat_frames)
    print(f"\nReal songs ({len(songs)}, whole): BAS against the song's tracked beats and the next song's\n")
    print("| song | seconds | genre | clips | BAS | BAS other song |\n|---|---|---|---|---|---|")
    for k, s in enumerate(songs):
        y, sr = load_audio(s, sr=None)
        grid = song_beats(y, sr, fps=60.0)
        d = library_dance(lib, beat_times=grid.beat_times, downbeat_times=grid.downbeat_times,
                          duration_s=grid.duration, sections=grid.sections,
                          options=LibraryDancerOptions(seed=k, fps=60.0))
        j = d.joints()
        own = beat_align_score(j, beats[s])
        other = beat_align_score(j, beats[songs[(k + 1) % len(songs)]])
        print(f"| {s.name} | {grid.duration:.0f} | {d.genre} | {len(d.clips)} | {own:.4f} | {other:.4f} |")
        dances.append(DanceSequence(j, fps=60.0, name=s.stem))
    rep = evaluate_dance(dances, reference_loaders(root), protocol="bailando",
                         label="library", extras=True)
    r = {**row(rep, "library"), **extras_of(rep, "library")}
    print(f"\n| real songs | FID_k {r['FID_k']:.2f} | FID_g {r['FID_g']:.2f} | Div_k {r['Div_k']:.2f} | "
          f"Div_g {r['Div_g']:.2f} | PFC {r['PFC']:.3f} | skating {r['foot_skating']:.3f} | "
          f"jitter {r['jitter']:.3f} |")


if __name__ == "__main__":
    main()
