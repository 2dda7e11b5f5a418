"""DanceCamera3D camera generation on the CPU: ours (batched branches, conditions encoded once) vs the naive loop.

    python benchmarks/bench_camera_generation.py [--seconds 90] [--steps 2] [--preset paper] [--features fact35]
        [--tiny]

The ``paper`` denoiser (random weights; speed does not depend on them) generates the camera of a
song of ``--seconds`` seconds: every 150-frame window of the song in one batch, separated guidance
(three branches), DDIM. The naive loop is the straightforward implementation of the same model: the
three guidance branches as separate passes and the condition encoders recomputed at every step.
Both are run for ``--steps`` steps with the same seed (their outputs are compared), and the time per
step is extrapolated to 50 and 20 steps (the per-step cost is constant; the one-off encoding is
included). Targets (issue 9): ours ≥ 1.4× faster than naive; a 3-minute song with ``paper`` on
``fact35`` ≤ 9 min at 50 steps and ≤ 4 min at 20 steps on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch

from choreocam.convert.long_mode import long_windows
from choreocam.data.dcm import DcmNormalizers
from choreocam.data.normalize import MinMaxNormalizer
from choreocam.models.camera_denoiser import CameraDenoiser, camera_denoiser_preset, flops_per_window
from choreocam.pipelines.camera import CameraGenerationOptions, generate_camera


def normalizers(rng: np.random.Generator, joints: np.ndarray) -> DcmNormalizers:
    cam = rng.uniform([-60, -5, 0, -5, -0.5, -3, -0.3, 20], [-20, 5, 15, 5, 0.5, 3, 0.3, 45], (100, 8))
    return DcmNormalizers(pose=MinMaxNormalizer.fit(joints.reshape(len(joints), -1)),
                          distance=MinMaxNormalizer.fit(cam[:, :1]), position=MinMaxNormalizer.fit(cam[:, 1:4]),
                          rotation=MinMaxNormalizer.fit(cam[:, 4:7]), fov=MinMaxNormalizer.fit(cam[:, 7:8]),
                          eye=MinMaxNormalizer.fit(rng.normal(size=(100, 3))))


def timed(fn) -> tuple[float, object]:  # noqa: ANN001
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=90.0)
    parser.add_argument("--steps", type=int, default=2, help="steps actually run (then extrapolated)")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--features", default="fact35")
    parser.add_argument("--tiny", action="store_true", help="also time the tiny preset at 50 steps (real-time factor)")
    args = parser.parse_args()
    torch.manual_seed(0)
    cfg = camera_denoiser_preset(args.preset, music_features=args.features)
    model = CameraDenoiser(cfg)
    n = int(args.seconds * 30)
    rng = np.random.default_rng(0)
    joints = rng.normal(0, 3, (n, 60, 3)) + [0, 10, 0]
    music = rng.normal(size=(n, cfg.music_dim))
    norm = normalizers(rng, joints)
    windows = len(long_windows(max(n, 150)))
    rows = []
    outputs = {}
    for label, naive in (("ours", False), ("naive", True)):
        # untimed warm-up at the real batch (first-touch memory, thread pools), then the timed runs
        generate_camera(model, norm, joints, music, options=CameraGenerationOptions(steps=1, postprocess=False,
                                                                                    naive=naive, seed=1))
        times = []
        for steps in (1, 1 + args.steps):
            opts = CameraGenerationOptions(steps=steps, postprocess=False, naive=naive, seed=1)
            sec, out = timed(lambda opts=opts: generate_camera(model, norm, joints, music, options=opts))
            times.append(sec)
            outputs[(label, steps)] = out.polar
        per_step = (times[1] - times[0]) / args.steps
        fixed = times[0] - per_step
        rows.append((label, fixed, per_step, fixed + 50 * per_step, fixed + 20 * per_step))
    same = np.abs(outputs[("ours", 1 + args.steps)] - outputs[("naive", 1 + args.steps)]).max()
    flops = flops_per_window(cfg)
    print(f"# camera generation, {args.preset} + {args.features}, {args.seconds:g}-s song ({n} frames, {windows} "
          f"windows), separated guidance, DDIM; {platform.machine()}, {os.cpu_count()} CPUs, torch "
          f"{torch.get_num_threads()} threads")
    print(f"{'loop':<8}{'fixed s':>10}{'s / step':>10}{'50 steps':>12}{'20 steps':>12}{'GFLOP/s':>10}")
    for label, fixed, per_step, t50, t20 in rows:
        work = 3 * windows * (flops.denoise if label == "ours" else flops.forward)
        print(f"{label:<8}{fixed:>10.2f}{per_step:>10.2f}{t50:>11.0f}s{t20:>11.0f}s{work / per_step / 1e9:>10.1f}")
    print(f"speed-up at 50 steps: {rows[1][3] / rows[0][3]:.2f}x (target >= 1.4x); max |ours - naive| = {same:.2e}")
    per_sec = 3 * windows * flops.denoise / args.seconds * 50 / 1e9
    print(f"FLOPs per generated second at 50 steps (ours): {per_sec:.0f} GFLOP")
    peak = gemm_peak()
    print(f"this CPU's fp32 GEMM peak (1024² matmul, torch): {peak:.0f} GFLOP/s -> lower bound at 50 steps: "
          f"{3 * windows * flops.denoise * 50 / peak / 1e9:.0f} s")
    if args.tiny:
        tiny = CameraDenoiser(camera_denoiser_preset("tiny", music_features=args.features)).eval()
        sec, _ = timed(lambda: generate_camera(tiny, norm, joints, music,
                                               options=CameraGenerationOptions(steps=50, seed=1)))
        print(f"tiny preset, 50 steps, post-processing included: {sec:.1f} s for {args.seconds:g} s of music "
              f"(real-time factor {sec / args.seconds:.3f})")


def gemm_peak() -> float:
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    for _ in range(3):
        a @ b
    t0 = time.perf_counter()
    for _ in range(10):
        a @ b
    return 2 * 1024**3 * 10 / (time.perf_counter() - t0) / 1e9


if __name__ == "__main__":
    main()
