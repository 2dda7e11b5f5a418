"""Classical director speed: prints a table of director time, keys written and dancer-missing rate.

    python benchmarks/bench_director.py [--repeat 3] [--seconds 30 180]

Also printed: the coefficient of variation of the shot lengths and the share of the most used move.

The dancer is synthetic (the mannequin's rest pose walking a loop, turning, spinning, jumping and
swinging its arms fast, as in the tests) and the music a 120-BPM beat grid that gets louder half-way;
features (beats, energy) are excluded from the timing, as the target says: the whole camera of a
3-minute song (5400 frames) in ≤ 10 s on the 2-core development machine.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from _timing import best  # noqa: E402 - the sibling helper module
from tests.director.dancers import beat_grid, synthetic_dance  # noqa: E402

from choreocam.director import direct_camera, shot_statistics  # noqa: E402

TARGET_S = 10.0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--seconds", type=float, nargs="+", default=[30.0, 180.0])
    args = parser.parse_args(argv)
    print(f"python {platform.python_version()} on {platform.machine()}; best of {args.repeat}")
    print(f"{'song':>8} {'frames':>7} {'director s':>11} {'shots':>6} {'keys':>6} {'frames/key':>11} "
          f"{'missing %':>10} {'length CV':>10} {'top move %':>11} {'target':>8}")
    for seconds in args.seconds:
        n = int(round(seconds * 30))
        joints, beats = synthetic_dance(n), beat_grid(n)
        result = {}

        def run() -> None:
            result["cam"] = direct_camera(joints, beats=beats)  # noqa: B023 - run is called in this iteration

        t = best(run, args.repeat, warmup=True)
        stats = shot_statistics(result["cam"], joints=joints)
        lengths = np.array([s.n_frames for s in result["cam"].shots], dtype=np.float64)
        top_move = max(stats["move_histogram"].values()) / stats["n_shots"]
        ok = "ok" if seconds < 180 or t <= TARGET_S else "SLOW"
        print(f"{seconds:>7.0f}s {n:>7d} {t:>11.3f} {stats['n_shots']:>6d} {stats['n_keys']:>6d} "
              f"{n / stats['n_keys']:>11.1f} {100 * stats['dancer_missing_rate']:>10.2f} "
              f"{lengths.std() / lengths.mean():>10.2f} {100 * top_move:>11.0f} {ok:>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
