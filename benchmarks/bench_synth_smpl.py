"""Synthetic SMPL datasets: seconds of wall time per minute of generated data, per layout. Prints a table.

    python benchmarks/bench_synth_smpl.py [--minutes 2] [--repeat 1]

Cases: the SMPL dance generator alone (60 fps, 10 genres), and the whole writers — ``synth_aistpp``
(songs, 60-fps dances, pickles, wav files) and ``synth_choreospectrum`` with ``fact35`` and with
``bailando438`` features (songs, 20-fps dances, features, npy files) — at ``--minutes`` of motion,
all ten genres, the "small" preset. librosa's first-call JIT is warmed up before timing.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.audio.features import music_features
from choreocam.pipelines.synth_smpl import synth_aistpp, synth_choreospectrum
from choreocam.synth.smpl_dance import GENRES, generate_smpl_dance


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    music_features(np.random.default_rng(0).normal(size=22050).astype(np.float32), sr=22050, fps=20, kind="fact35")
    rows = []

    beats = np.arange(0.0, 60.0, 0.5)
    grid = {"beat_times": beats, "downbeat_times": beats[::4], "sections": [(0.0, 30.0, 0.3), (30.0, 60.0, 0.8)],
            "duration_s": 60.0}
    t = best(lambda: [generate_smpl_dance(**grid, genre=g, seed=0, fps=60.0) for g in GENRES], args.repeat,
             warmup=True)
    rows.append(("SMPL dance generator alone", "10 × 60 s @ 60 fps", t / 10.0))

    cases = [("aistpp", lambda out: synth_aistpp(out, minutes=args.minutes, preset="small", seed=0)),
             ("choreospectrum fact35", lambda out: synth_choreospectrum(out, minutes=args.minutes, preset="small",
                                                                        seed=0, feature_kind="fact35")),
             ("choreospectrum bailando438", lambda out: synth_choreospectrum(out, minutes=args.minutes, preset="small",
                                                                             seed=0, feature_kind="bailando438"))]
    for name, fn in cases:
        times = []
        for _ in range(args.repeat):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                report = fn(Path(tmp) / "ds")
                times.append(time.perf_counter() - t0)
                size = sum(p.stat().st_size for p in report.root.rglob("*") if p.is_file()) / 2 ** 20
        minutes = report.motion_seconds / 60.0
        rows.append((f"synth {name}", f"{minutes:.2f} min, {len(report.frames)} seqs, {size:.0f} MiB",
                     min(times) / minutes))
    print(f"choreocam synthetic SMPL datasets — {platform.machine()}, {platform.python_version()}, "
          f"numpy {np.__version__}; best of {args.repeat}")
    print(f"{'case':34s} {'size':36s} {'s per minute of data':>22s}")
    print("-" * 94)
    for name, size, t in rows:
        print(f"{name:34s} {size:36s} {t:20.3f} s")


if __name__ == "__main__":
    main()
