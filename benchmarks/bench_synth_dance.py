"""Procedural dance speed: generating a 3-minute beat-locked dance and baking it on the mannequin. Prints a table.

    python benchmarks/bench_synth_dance.py [--repeat 3] [--seconds 180]

Cases: a steady 120-bpm and a 170-bpm beat grid (downbeats every 4 beats, intro / verse / chorus /
outro sections of rising and falling energy). Target: generation well under 5 s for 3 minutes.
"""

from __future__ import annotations

import argparse
import platform
import warnings

import numpy as np
from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.convert.mannequin import build_mannequin
from choreocam.convert.mmd_playback import bake_motion
from choreocam.formats.vmd import vmd_to_bytes
from choreocam.synth.dance import generate_dance


def song(seconds: float, bpm: float) -> dict[str, object]:
    beats = np.arange(0.2, seconds - 0.05, 60.0 / bpm)
    cuts = np.array([0.0, 0.15, 0.45, 0.7, 0.9, 1.0]) * seconds
    energy = [0.15, 0.45, 0.9, 0.6, 0.25]
    sections = [(float(a), float(b), e) for a, b, e in zip(cuts[:-1], cuts[1:], energy, strict=True)]
    return {"beat_times": beats, "downbeat_times": beats[::4], "sections": sections, "duration_s": seconds}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=180.0)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    model = build_mannequin()
    rows = []
    for bpm in (120.0, 170.0):
        kw = song(args.seconds, bpm)
        t_gen = best(lambda kw=kw: generate_dance(**kw, seed=0), args.repeat, warmup=True)
        dance = generate_dance(**kw, seed=0)
        n_keys = len(dance.motion.bones)
        t_bytes = best(lambda d=dance: vmd_to_bytes(d.motion), args.repeat)
        t_bake = best(lambda d=dance: bake_motion(model, d.motion), args.repeat)
        size = f"{dance.n_frames} frames, {len(dance.moves)} moves, {n_keys} keys"
        rows.append((f"generate {args.seconds:.0f}-s dance @ {bpm:.0f} bpm", size, t_gen))
        rows.append(("  encode VMD bytes", "", t_bytes))
        rows.append(("  bake on the mannequin (IK, FK)", "", t_bake))
    print(f"choreocam procedural dance benchmarks — {platform.machine()}, {platform.python_version()}, "
          f"numpy {np.__version__}; best of {args.repeat}")
    print(f"{'case':42s} {'size':40s} {'time':>8s}")
    print("-" * 92)
    for name, size, t in rows:
        print(f"{name:42s} {size:40s} {t:7.3f} s")


if __name__ == "__main__":
    main()
