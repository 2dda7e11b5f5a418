"""Camera post-processing speed: prints a table of best-of-N wall times for a generated 3-minute camera.

    python benchmarks/bench_camera_filter.py [--frames 5400] [--shots 40] [--repeat 5]

The camera has ``shots`` shots at random cut frames; in each the eye drifts and sways, the
orientation turns slowly (Euler angles through the MMD camera formulas), the view angle varies,
and every channel carries frame-to-frame jitter like a diffusion sample's. Cases: the exact TV
solve of one eye channel (λ = 10·√(N/2)), keyframe detection (three TV solves + clustering),
Savitzky–Golay smoothing of the 13 channels between the keyframes, the whole
:func:`postprocess_camera`, and the long-mode schedule (windows, cross-fade, in-painting gather,
blend of 8-channel windows). Target: the whole post-processing well under 1 s.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.convert.camera_filter import (  # noqa: E402
    detect_keyframes,
    postprocess_camera,
    smooth_between_keyframes,
    tv_denoise_1d,
    tv_lambda,
)
from choreocam.convert.long_mode import blend_windows, crossfade_weights, inpaint_sources, long_windows  # noqa: E402
from choreocam.geometry.camera import mmd_camera_pose  # noqa: E402

TARGET_S = 1.0


def generated_camera(rng: np.random.Generator, n: int, shots: int):
    """(eye, x, y, z, fov, true cuts) of a noisy multi-shot camera."""
    cuts = np.sort(rng.choice(np.arange(60, n - 60), shots - 1, replace=False))
    shot = np.searchsorted(cuts, np.arange(n), side="right")
    t = np.arange(n)[:, None] / 30.0
    base = rng.normal(0, 15, (shots, 3))[shot]
    drift = rng.normal(0, 0.5, (shots, 3))[shot]
    eye = base + drift * t + 0.4 * np.sin(2.1 * t + rng.uniform(0, 6, 3)) + rng.normal(0, 0.05, (n, 3))
    rotation = rng.uniform(-0.4, 0.4, (shots, 3))[shot] + 0.05 * np.sin(0.7 * t) + rng.normal(0, 0.01, (n, 3))
    pose = mmd_camera_pose(np.zeros(n), eye * np.array([1.0, 1.0, -1.0]), rotation)
    fov = rng.uniform(20, 45, shots)[shot] + rng.normal(0, 0.3, n)
    return pose.eye, pose.x_axis, pose.y_axis, pose.z_axis, fov, cuts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5400, help="frames at 30 fps (5400 = 3 minutes)")
    parser.add_argument("--shots", type=int, default=40, help="shots (cuts + 1)")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per case (best is shown)")
    args = parser.parse_args()

    rng = np.random.default_rng(0)
    eye, x, y, z, fov, cuts = generated_camera(rng, args.frames, args.shots)
    n = args.frames
    lam = tv_lambda(n)
    keys = detect_keyframes(eye)
    track = np.concatenate([eye, fov[:, None], x, y, z], axis=1)
    starts = long_windows(n)
    windows = rng.normal(size=(len(starts), 150, 8))
    win, frame = inpaint_sources(starts)

    cases = [
        ("tv_denoise_1d, one eye channel", lambda: tv_denoise_1d(eye[:, 0], lam)),
        ("detect_keyframes (3 TV + clustering)", lambda: detect_keyframes(eye)),
        ("smooth_between_keyframes, 13 channels", lambda: smooth_between_keyframes(track, keys)),
        ("postprocess_camera (all of §7.2)", lambda: postprocess_camera(eye, x, y, z, fov)),
        ("long_windows + crossfade_weights", lambda: crossfade_weights(long_windows(n), n)),
        ("in-painting gather (W×150×8)", lambda: windows[win, frame]),
        ("blend_windows (W×150×8)", lambda: blend_windows(windows, starts, n)),
    ]

    def hits(found: np.ndarray) -> int:
        return sum(bool(np.any(np.abs(found - c) <= 1)) for c in cuts)

    jump_keys = detect_keyframes(eye, anchor="jump")
    print(f"# camera post-processing, {n} frames ({n / 30:.0f} s at 30 fps), {args.shots} shots, λ = {lam:.1f}")
    print(
        f"# {platform.processor() or platform.machine()}, Python {platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"# keyframes: midpoint rule {len(keys) - 1} ({hits(keys[1:])} of the {len(cuts)} true cuts within 1 frame), "
        f"jump anchor {len(jump_keys) - 1} ({hits(jump_keys[1:])}); {len(starts)} long-mode windows"
    )
    print(f"| case | best of {args.repeat} (ms) |")
    print("|---|---:|")
    total = None
    for name, fn in cases:
        t = best(fn, args.repeat, warmup=True)
        if name.startswith("postprocess_camera"):
            total = t
        print(f"| {name} | {t * 1e3:.1f} |")
    assert total is not None
    verdict = "meets" if total <= TARGET_S else "MISSES"
    print(f"\npostprocess_camera: {total * 1e3:.0f} ms for {n} frames — {verdict} the {TARGET_S:.0f} s target")


if __name__ == "__main__":
    main()
