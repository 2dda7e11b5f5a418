"""DanceCamera3D camera metrics speed: prints a table of best-of-N wall times for a synthetic test set.

    python benchmarks/bench_camera_metrics.py [--pieces 43] [--seconds 30] [--repeat 3] [--dist-s]

The set mimics the DCM test split (spec dancecamera3d.md §8): ``pieces`` pieces of ``seconds`` s at
30 fps, each a random camera orbiting and cutting around a 60-joint dancer, for ground truth and
result. Cases: visibility masks, kinetic features (§8.1), shot features (§8.2) — together "camera
features", target ≤ 5 s for 43 pieces of 30 s — then the set metrics FID_k, FID_s, Dist_k, DMR, LCD
and choreocam's extras (cuts, shot sizes, on-screen time, jitter). Dist_s is quadratic in the
≈ 39 k frames (≈ 7.5·10⁸ pairs) and timed once only with ``--dist-s``.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.evaluation.camera_extras import (  # noqa: E402
    camera_jitter,
    cuts_per_minute,
    detect_camera_cuts,
    on_screen_time,
    shot_size_distance,
)
from choreocam.evaluation.camera_features import (  # noqa: E402
    camera_kinetic_features,
    camera_shot_features,
    camera_visibility,
    dancer_missing_rate,
    dist_k,
    dist_s,
    fid_k,
    fid_s,
    limbs_capture_difference,
)

TARGET_S = 5.0
FPS = 30


def synthetic_piece(rng: np.random.Generator, n: int) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """A camera (eye, x, y, z, fov) of shots orbiting a dancer, cut every 2–6 s, and (n, 60, 3) joints."""
    root = np.array([0.0, 10.0, 0.0]) + np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0)
    joints = root[:, None, :] + rng.normal(scale=[3.0, 6.0, 3.0], size=(n, 60, 3))
    shot = np.cumsum(rng.random(n) < 1 / (4 * FPS))  # shot index per frame
    phase, radius, height = (rng.uniform(0, 2 * np.pi, shot[-1] + 1), rng.uniform(15, 60, shot[-1] + 1),
                             rng.uniform(2, 25, shot[-1] + 1))
    ang = phase[shot] + 0.01 * np.arange(n)
    eye = np.stack([radius[shot] * np.sin(ang), height[shot], radius[shot] * np.cos(ang)], axis=1)
    target = root + rng.normal(scale=0.2, size=(n, 3))
    z = target - eye
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(x, z)
    fov = rng.uniform(15, 45, shot[-1] + 1)[shot]
    return (eye, x, y, z, fov), joints


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pieces", type=int, default=43, help="test pieces per set")
    parser.add_argument("--seconds", type=float, default=30.0, help="length of each piece at 30 fps")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per case (best is shown)")
    parser.add_argument("--dist-s", action="store_true", help="also time Dist_s once (quadratic, slow)")
    args = parser.parse_args()

    n = int(round(args.seconds * FPS))
    rng = np.random.default_rng(0)
    gt = [synthetic_piece(rng, n) for _ in range(args.pieces)]
    pred = [(synthetic_piece(rng, n)[0], joints) for _, joints in gt]  # results are filmed on the GT joints
    frames = args.pieces * n

    def masks(pieces):
        return [camera_visibility(*cam, joints) for cam, joints in pieces]

    def kinetic(pieces):
        return [camera_kinetic_features(*cam) for cam, _ in pieces]

    def shots(pieces, ms):
        return [camera_shot_features(*cam, joints, m) for (cam, joints), m in zip(pieces, ms, strict=True)]

    def features(pieces):
        ms = masks(pieces)
        return ms, kinetic(pieces), shots(pieces, ms)

    gt_m, gt_k, gt_s = features(gt)
    pr_m, pr_k, pr_s = features(pred)

    def extras():
        cuts = [detect_camera_cuts(*cam) for cam, _ in pred]
        return (cuts_per_minute(cuts, [n] * len(cuts)), shot_size_distance(pr_s, gt_s), on_screen_time(pr_m),
                [camera_jitter(*cam[:4], cut_frames=c) for (cam, _), c in zip(pred, cuts, strict=True)])

    cases: list[tuple[str, int, Callable[[], object]]] = [
        ("visibility masks", frames, lambda: masks(pred)),
        ("kinetic features", frames, lambda: kinetic(pred)),
        ("shot features", frames, lambda: shots(pred, pr_m)),
        ("camera features (all three)", frames, lambda: features(pred)),
        ("FID_k", sum(len(k) for k in pr_k), lambda: fid_k(pr_k, gt_k)),
        ("FID_s", sum(len(s) for s in pr_s), lambda: fid_s(pr_s, gt_s)),
        ("Dist_k (result + GT)", sum(len(k) for k in pr_k), lambda: (dist_k(pr_k, reference=gt_k),
                                                                     dist_k(gt_k, reference=gt_k))),
        ("DMR + LCD", frames, lambda: (dancer_missing_rate(pr_m), limbs_capture_difference(pr_m, gt_m))),
        ("extras (cuts, sizes, screen, jitter)", frames, extras),
    ]
    print(f"camera metrics: {args.pieces} pieces × {n} frames ({frames} frames per set); best of {args.repeat}; "
          f"numpy {np.__version__}, python {platform.python_version()}, {platform.processor() or platform.machine()}")
    header = f"{'case':<38}{'items':>8}{'best':>12}{'per item':>12}"
    print(header)
    print("-" * len(header))
    results = {}
    for name, count, fn in cases:
        s = best(fn, args.repeat, warmup=True)
        results[name] = s
        print(f"{name:<38}{count:8d}{1e3 * s:9.1f} ms{1e6 * s / max(count, 1):9.2f} µs")
    if args.dist_s:
        t0 = time.perf_counter()
        dist_s(pr_s, reference=gt_s)
        s = time.perf_counter() - t0
        count = sum(len(x) for x in pr_s)
        print(f"{'Dist_s (result, once)':<38}{count:8d}{1e3 * s:9.1f} ms{1e6 * s / count:9.2f} µs")
    total = results["camera features (all three)"]
    verdict = "OK" if total <= TARGET_S else "OVER"
    print(f"target: camera features for {args.pieces} pieces ≤ {TARGET_S:.0f} s → {total:.3f} s ({verdict})")
    print(f"values: FID_k {fid_k(pr_k, gt_k):.3f}  FID_s {fid_s(pr_s, gt_s):.3f}  "
          f"Dist_k GT {dist_k(gt_k, reference=gt_k):.3f}  DMR {dancer_missing_rate(pr_m):.4f}  "
          f"LCD {limbs_capture_difference(pr_m, gt_m):.3f}  chunks {sum(len(k) for k in pr_k)}")


if __name__ == "__main__":
    main()
