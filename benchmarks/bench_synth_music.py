"""Procedural song generation: prints a table of best-of-N wall times per duration and style.

    python benchmarks/bench_synth_music.py [--repeat 2] [--durations 30 180] [--styles pop edm ...]
                                           [--sr 44100] [--check-beats]

Times :func:`choreocam.synth.music.generate_song` (44.1 kHz stereo by default). Target: a 3-minute
song in a few seconds on 2 cores. ``--check-beats`` also runs the project's beat tracker
(``choreocam.audio.beats.beats`` at 30 fps) on each song and reports the tempo error and the share of
true beats it finds within ±1 frame (untimed).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from _timing import best  # noqa: E402

from choreocam.synth.music import STYLES, generate_song  # noqa: E402

TARGET_S_PER_3_MIN = 5.0  # seconds of generation for 3 minutes of 44.1 kHz audio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--durations", type=float, nargs="+", default=[30.0, 180.0])
    ap.add_argument("--styles", nargs="+", default=sorted(STYLES))
    ap.add_argument("--sr", type=int, default=44100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--check-beats", action="store_true")
    args = ap.parse_args()

    generate_song(duration_s=4.0, seed=0, style="pop", sr=8000)  # warm-up (imports, FFT plans)
    rows = []
    for duration in args.durations:
        for style in args.styles:
            t = best(lambda d=duration, s=style: generate_song(duration_s=d, seed=args.seed, style=s, sr=args.sr),
                     args.repeat)
            song = generate_song(duration_s=duration, seed=args.seed, style=style, sr=args.sr)
            target = max(1.0, TARGET_S_PER_3_MIN * duration / 180.0) * args.sr / 44100.0  # fixed costs: >= 1 s
            note = f"{song.bpm:g} BPM, {song.key}, {len(song.sections)} sections; " \
                   f"target {target:.1f} s: {'ok' if t <= target else 'SLOW'}"
            if args.check_beats:
                from choreocam.audio.beats import beats  # noqa: PLC0415

                info = beats(song.mono, sr=song.sr, fps=30)
                truth = np.round(song.beat_times * 30).astype(np.int64)
                found = float(np.mean(np.abs(truth[:, None] - info.beat_frames[None, :]).min(axis=1) <= 1))
                note += f"; tracker {info.tempo:.2f} BPM ({100 * (info.tempo / song.bpm - 1):+.2f} %), " \
                        f"beats ±1 frame {100 * found:.0f} %"
            rows.append((duration, style, t, note))

    print(f"choreocam synth.music benchmark (best of {args.repeat}, sr {args.sr} Hz, stereo) — "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"{'duration':>9s}  {'style':8s} {'generate':>9s}  notes")
    print("-" * 110)
    for duration, style, t, note in rows:
        print(f"{duration:7.0f} s  {style:8s} {t:7.2f} s  {note}")


if __name__ == "__main__":
    main()
