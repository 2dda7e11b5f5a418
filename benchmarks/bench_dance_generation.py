"""Generation cost of a whole song: EnchantDance's latent model (``paper``) against the EDGE baseline (issue 10 §7).

Random weights, music features excluded (random feature tensors of the right shape), classifier-free guidance
on (w = 2), a 3-minute song by default:

* ``latent …``: the whole pipeline, :func:`choreocam.pipelines.dance.generate_dance` with its default options
  (overlap in-painting projections, final decode, stitching), run for real at ``--latent-steps`` (50) DDIM
  steps, ``paper`` denoiser (FACT 35-d music, 4 genres, genre given) + ``paper`` VAE. The unconditional rows of
  guidance have no music tokens (``short_unconditional``). Settings: AIST++'s 240 frames @ 60 fps (4-s windows)
  and ChoreoSpectrum3D's 200 @ 20 fps (10-s windows), with a quarter-window overlap (the pipeline's default for
  the latent model) or half.
* ``EDGE``: the ``edge`` preset with FACT 35-d features, 150 frames @ 30 fps (5-s windows), half overlap (EDGE's
  long mode), η = 1, both guidance branches as one batch: the sampling loop alone (its in-painting is a copy),
  timed over ``--edge-steps`` steps and extrapolated to 50: ``total = encode + 50·step``.

Columns: windows and rows per step (conditional + unconditional), seconds of the first step (includes the
condition encode), median seconds per later step, in-painting projections (VAE decode + encode of every window),
total seconds, RTF = total / song seconds (< 1: faster than real time), GFLOP per generated second of song
(PyTorch's counter per row × rows, 2 per multiply-add, attention included; the projections and the decode
counted), and the speed-up over EDGE (total seconds).

Run on a quiet machine: ``python benchmarks/bench_dance_generation.py`` (``--threads`` sets torch's intra-op
threads; the load average is printed with the table; ``--only CS3D`` runs the matching cases).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import time
from dataclasses import dataclass

import torch

from choreocam.convert.long_mode import long_windows
from choreocam.diffusion import ClassifierFreeGuidance, DDIMSampler, NoiseSchedule, sample
from choreocam.models.dance_denoiser import LatentDenoiser, latent_denoiser_flops, latent_denoiser_preset
from choreocam.models.dance_vae import DanceVAE, dance_vae_flops, dance_vae_preset
from choreocam.models.edge_denoiser import (
    EdgeDenoiser,
    EdgeDenoiserAdapter,
    edge_denoiser_flops,
    edge_denoiser_preset,
)
from choreocam.pipelines.dance import DanceGenerationOptions, generate_dance
from choreocam.training.dance_tasks import DanceLatentModel

FULL_STEPS = 50
GUIDANCE = 2.0


@dataclass
class Case:
    name: str
    family: str  # "latent" or "edge"
    frames: int
    fps: float
    overlap: float  # fraction of a window shared with the next one


@dataclass
class Row:
    case: Case
    windows: int
    rows: int
    first_s: float
    step_s: float
    projections: int
    total_s: float
    flops_total: float
    step_flops: float


def _latent(case: Case, song_s: float, steps: int, music_dim: int, options: DanceGenerationOptions) -> Row:
    """The whole pipeline (:func:`generate_dance`): windows, guided sampling with the in-painting projections,
    decode, stitching — run for real at ``steps`` steps (not extrapolated when ``steps`` = 50)."""
    overlap = int(round(case.frames * case.overlap))
    starts = long_windows(max(int(round(song_s * case.fps)), case.frames), length=case.frames,
                          hop=case.frames - overlap)
    b = len(starts)
    den_cfg = latent_denoiser_preset("paper", music_dim=music_dim)
    vae_cfg = dance_vae_preset("paper")
    model = DanceLatentModel(DanceVAE(vae_cfg), LatentDenoiser(den_cfg)).eval()
    g = torch.Generator().manual_seed(0)
    n_frames = int(round(song_s * case.fps))
    music = torch.randn(n_frames, music_dim, generator=g).numpy()
    opts = dataclasses.replace(options, steps=steps, window=case.frames, overlap=overlap, guidance=GUIDANCE)
    stamps: list[float] = []
    t0 = time.perf_counter()
    with torch.no_grad():
        generate_dance(model, None, music, fps=case.fps, genre="pop", options=opts,
                       progress=lambda k, n: stamps.append(time.perf_counter()))
    total_run = time.perf_counter() - t0
    first = math.floor(opts.inpaint_from * steps)
    n_proj = sum(1 for k in range(steps) if k % opts.inpaint_every == 0 and first <= k < opts.inpaint_until * steps)
    f = latent_denoiser_flops(den_cfg, case.frames)
    v = dance_vae_flops(vae_cfg, case.frames)
    step_flops = b * (f["denoise"] + f["denoise_unconditional"])  # conditional rows + short unconditional rows
    flops = b * f["encode"] + steps * step_flops + (n_proj + 1) * b * v.decode + n_proj * b * v.encode
    intervals = [y - x for x, y in zip(stamps, stamps[1:], strict=False)]
    step_s = statistics.median(intervals) if intervals else float("nan")
    return Row(case, b, 2 * b, stamps[0] - t0, step_s, n_proj, total_run, flops, step_flops)


def _edge(case: Case, song_s: float, steps: int) -> Row:
    overlap = int(round(case.frames * case.overlap))
    b = len(long_windows(max(int(round(song_s * case.fps)), case.frames), length=case.frames,
                         hop=case.frames - overlap))
    cfg = edge_denoiser_preset("edge", music_features="fact35", seq_len=case.frames)
    model = EdgeDenoiser(cfg).eval()
    g = torch.Generator().manual_seed(0)
    music = torch.randn(b, case.frames, cfg.music_dim, generator=g)
    guidance = ClassifierFreeGuidance(conditions=("music",), scale=GUIDANCE)
    adapter = EdgeDenoiserAdapter(model)
    stamps: list[float] = []
    with torch.no_grad():
        sampler = DDIMSampler(NoiseSchedule.cosine(1000), eta=1.0, prediction="x0", clip_sample=1.0,
                              spacing="reference")
        sampler.set_timesteps(steps)
        t0 = time.perf_counter()
        sample(adapter, sampler, (b, cfg.seq_len, cfg.motion_dim), generator=g, conditions={"music": music},
               guidance=guidance, callback=lambda info: stamps.append(time.perf_counter()))
    first_s = stamps[0] - t0
    step_s = statistics.median([y - x for x, y in zip(stamps, stamps[1:], strict=False)])
    f = edge_denoiser_flops(cfg)
    step_flops = 2 * b * f["denoise"]
    flops_total = 2 * b * f["encode"] + FULL_STEPS * step_flops
    return Row(case, b, 2 * b, first_s, step_s, 0, first_s + (FULL_STEPS - 1) * step_s, flops_total, step_flops)


CASES = (
    Case("latent CS3D T200@20 quarter", "latent", 200, 20.0, 0.25),
    Case("latent CS3D T200@20 half", "latent", 200, 20.0, 0.5),
    Case("latent AIST++ T240@60 quarter", "latent", 240, 60.0, 0.25),
    Case("EDGE fact35 T150@30 half", "edge", 150, 30.0, 0.5),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--song-seconds", type=float, default=180.0, help="song length (3 minutes)")
    ap.add_argument("--latent-steps", type=int, default=FULL_STEPS, help="DDIM steps the latent pipeline runs")
    ap.add_argument("--edge-steps", type=int, default=3, help="EDGE steps actually run (>= 2; extrapolated to 50)")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    ap.add_argument("--latent-music-dim", type=int, default=35,
                    help="music width of the latent model (35 = the FACT features EDGE gets; 4800 = Jukebox)")
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this text")
    args = ap.parse_args()
    if args.edge_steps < 2 or args.latent_steps < 2:
        ap.error("--edge-steps and --latent-steps must be >= 2")
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    options = DanceGenerationOptions()
    load0 = os.getloadavg()
    rows: list[Row] = []
    for case in CASES:
        if args.only and args.only not in case.name:
            continue
        t0 = time.perf_counter()
        row = (_latent(case, args.song_seconds, args.latent_steps, args.latent_music_dim, options)
               if case.family == "latent" else _edge(case, args.song_seconds, args.edge_steps))
        rows.append(row)
        print(f"# {case.name}: measured in {time.perf_counter() - t0:.1f} s", flush=True)
    load1 = os.getloadavg()
    edge = next((r for r in rows if r.case.family == "edge"), None)
    song = args.song_seconds
    print(f"\n{song:.0f}-s song, latent {args.latent_steps} steps run, EDGE {args.edge_steps} -> {FULL_STEPS}, "
          f"guidance w={GUIDANCE}, latent in-painting at every {options.inpaint_every}. step from "
          f"{options.inpaint_from:.0%} to {options.inpaint_until:.0%} of the steps, torch threads "
          f"{torch.get_num_threads()}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '-')}, load average {load0[0]:.2f} before / "
          f"{load1[0]:.2f} after")
    head = (f"{'model':32s} {'win':>4s} {'rows':>5s} {'1st s':>7s} {'s/step':>8s} {'proj':>5s} {'total s':>9s} "
            f"{'RTF':>6s} {'GFLOP/gen s':>12s} {'GFLOP/s':>8s} {'vs EDGE':>8s}")
    print(head)
    print("-" * len(head))
    for r in rows:
        speed = f"{edge.total_s / r.total_s:7.1f}x" if edge is not None else "       -"
        print(f"{r.case.name:32s} {r.windows:4d} {r.rows:5d} {r.first_s:7.2f} {r.step_s:8.3f} {r.projections:5d} "
              f"{r.total_s:9.1f} {r.total_s / song:6.2f} {r.flops_total / song / 1e9:12.1f} "
              f"{r.step_flops / r.step_s / 1e9:8.1f} {speed}")


if __name__ == "__main__":
    main()
