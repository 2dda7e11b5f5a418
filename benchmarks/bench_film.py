"""``choreocam film`` per stage for a generated 3-minute song and its procedural dance. Prints a table.

    python benchmarks/bench_film.py [--seconds 180] [--no-render]

Stages: music (load, beats, phrases, energy), dance (procedural), playback (bake + DCM joints),
director, export (camera/dance VMD, BVH, model PMX), preview (1280×360 shot + overview MP4) and
storyboard. Target on this machine: the camera of a 3-minute song in ≤ 10 s, rendering excluded
(music + dance + playback + director + export).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from choreocam.pipelines.film import FilmOptions, film
from choreocam.synth.music import generate_song, write_song


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=180.0, help="song length (default 180)")
    parser.add_argument("--style", default="pop")
    parser.add_argument("--no-render", action="store_true", help="skip preview.mp4 and storyboard.png")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_film."))
    t0 = time.perf_counter()
    song = generate_song(duration_s=args.seconds, seed=0, style=args.style)
    write_song(song, tmp / "song.wav")
    made = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = film(tmp / "song.wav", tmp / "out", options=FilmOptions(render=not args.no_render))
    total = time.perf_counter() - t0
    stages = result.report["timings_seconds"]
    camera = sum(stages.get(k, 0.0) for k in ("model", "music", "dance", "playback", "director", "export"))
    print(f"# choreocam film: a {args.seconds:.0f}-s {args.style} song at {song.bpm:g} BPM, procedural dance on the "
          f"mannequin; {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs")
    print(f"{'stage':<28}{'seconds':>10}")
    print(f"{'(song generation)':<28}{made:>10.2f}")
    for name, sec in stages.items():
        print(f"{name:<28}{sec:>10.2f}")
    print(f"{'camera, render excluded':<28}{camera:>10.2f}   target <= 10 s")
    print(f"{'total':<28}{total:>10.2f}")
    cam = result.report["camera"]
    missing = 100 * cam["dancer_missing_rate"]
    print(f"\n{cam['n_shots']} shots, {cam['n_keys']} camera keys, dancer missing {missing:.2f} %")


if __name__ == "__main__":
    main()
