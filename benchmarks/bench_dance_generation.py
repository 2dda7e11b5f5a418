"""Generation cost of a whole song: EnchantDance's latent model (``paper``) against the EDGE baseline (issue 10 §7).

Random weights, music features excluded (random feature tensors of the right shape), classifier-free guidance
on (w = 2: every step runs the conditional and the unconditional rows as one batch). The song is covered by
windows with a half-window overlap (hop = window/2; the latent model also with a quarter-window overlap,
hop = 3/4 window), all windows of the song in ONE batch, as a whole-song pipeline runs them:

* ``latent AIST++``: ``paper`` denoiser + ``paper`` VAE, T = 240 frames @ 60 fps (4-s windows), genre given;
* ``latent CS3D``: the same at the ChoreoSpectrum3D setting, T = 200 @ 20 fps (10-s windows);
* ``EDGE``: the ``edge`` preset with FACT 35-d features, T = 150 @ 30 fps (5-s windows), η = 1.

Measured on the real batch: the one-off condition encode (music encoder / music projection, timed alone), the
seconds per denoising step (median of the step intervals of :func:`choreocam.diffusion.sample` after its first
step, over ``--steps`` steps), the VAE decode of every window (latent) — extrapolated to 50 DDIM steps:
``total = encode + 50·step + decode``. ``RTF`` = total / song seconds (< 1: faster than real time).
FLOPs (PyTorch's counter, 2 per multiply-add, attention included; per-row counts × rows) per generated second of
song; ``GFLOP/s`` = the step's FLOPs / the measured step time.

``inpaint`` (a model, not a measurement, and not in ``total``): latent in-painting of the window overlaps needs
a VAE decode + encode of every window at each in-painted step; the column is
``--inpaint-fraction`` · 50 · (decode + encode of all windows), with the decode/encode times measured here.

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_dance_generation.py --steps 3`` (``--threads`` sets torch's
intra-op threads; the machine load is printed with the table).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import dataclass

import torch

from choreocam.diffusion import ClassifierFreeGuidance, DDIMSampler, NoiseSchedule, sample
from choreocam.models.dance_denoiser import (
    LatentDenoiser,
    LatentDenoiserAdapter,
    latent_denoiser_flops,
    latent_denoiser_preset,
)
from choreocam.models.dance_vae import DanceVAE, dance_vae_flops, dance_vae_preset
from choreocam.models.edge_denoiser import (
    EdgeDenoiser,
    EdgeDenoiserAdapter,
    edge_denoiser_flops,
    edge_denoiser_preset,
)
from choreocam.training.dance_tasks import latent_dance_sampler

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
    encode_s: float
    step_s: float
    decode_s: float
    vae_encode_s: float
    total_s: float
    flops_total: float
    step_flops: float
    inpaint_s: float


def n_windows(song_s: float, window_s: float, hop_s: float) -> int:
    """Windows of ``window_s`` every ``hop_s`` that cover ``song_s`` (the last one may run past the end)."""
    if song_s <= window_s:
        return 1
    return int(math.ceil((song_s - window_s) / hop_s - 1e-9)) + 1


def _step_times(run) -> tuple[float, list[float]]:
    """Run ``run(callback)``; the callback intervals after the first step (which includes the encode)."""
    stamps: list[float] = []
    t0 = time.perf_counter()
    run(lambda info: stamps.append(time.perf_counter()))
    return stamps[0] - t0, [b - a for a, b in zip(stamps, stamps[1:], strict=False)]


def _latent(case: Case, song_s: float, steps: int, music_dim: int, inpaint_fraction: float) -> Row:
    window_s = case.frames / case.fps
    b = n_windows(song_s, window_s, window_s * (1.0 - case.overlap))
    den_cfg = latent_denoiser_preset("paper", music_dim=music_dim)
    vae_cfg = dance_vae_preset("paper")
    den, vae = LatentDenoiser(den_cfg).eval(), DanceVAE(vae_cfg).eval()
    g = torch.Generator().manual_seed(0)
    music = torch.randn(b, case.frames, music_dim, generator=g)
    genre = torch.randint(0, den_cfg.n_genres, (b,), generator=g)
    guidance = ClassifierFreeGuidance(conditions=("music", "genre"), scale=GUIDANCE)
    adapter = LatentDenoiserAdapter(den)
    keep = torch.cat([torch.ones(b, dtype=torch.bool), torch.zeros(b, dtype=torch.bool)])
    with torch.no_grad():
        t0 = time.perf_counter()
        adapter.encode({"music": music, "genre": genre}, {"music": keep, "genre": keep})
        encode_s = time.perf_counter() - t0
        sampler = latent_dance_sampler(steps, backend="native")
        _, intervals = _step_times(lambda cb: sample(
            adapter, sampler, (b, *den_cfg.latent_shape), generator=g, conditions={"music": music, "genre": genre},
            guidance=guidance, callback=cb))
        z = torch.randn(b, *vae_cfg.latent_shape, generator=g)
        t0 = time.perf_counter()
        x = vae.decode(z, case.frames)
        decode_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        vae.encode(x)
        vae_encode_s = time.perf_counter() - t0
    step_s = statistics.median(intervals)
    f = latent_denoiser_flops(den_cfg, case.frames)
    v = dance_vae_flops(vae_cfg, case.frames)
    step_flops = 2 * b * f["denoise"]
    # the music path runs for the B conditional rows and once for the identical unconditional rows
    flops_total = (b + 1) * f["encode"] + FULL_STEPS * step_flops + b * v.decode
    total = encode_s + FULL_STEPS * step_s + decode_s
    inpaint = inpaint_fraction * FULL_STEPS * (decode_s + vae_encode_s)
    return Row(case, b, 2 * b, encode_s, step_s, decode_s, vae_encode_s, total, flops_total, step_flops, inpaint)


def _edge(case: Case, song_s: float, steps: int) -> Row:
    window_s = case.frames / case.fps
    b = n_windows(song_s, window_s, window_s * (1.0 - case.overlap))
    cfg = edge_denoiser_preset("edge", music_features="fact35", seq_len=case.frames)
    model = EdgeDenoiser(cfg).eval()
    g = torch.Generator().manual_seed(0)
    music = torch.randn(b, case.frames, cfg.music_dim, generator=g)
    guidance = ClassifierFreeGuidance(conditions=("music",), scale=GUIDANCE)
    adapter = EdgeDenoiserAdapter(model)
    keep = torch.cat([torch.ones(b, dtype=torch.bool), torch.zeros(b, dtype=torch.bool)])
    with torch.no_grad():
        t0 = time.perf_counter()
        adapter.encode({"music": music}, {"music": keep})
        encode_s = time.perf_counter() - t0
        sampler = DDIMSampler(NoiseSchedule.cosine(1000), eta=1.0, prediction="x0", clip_sample=1.0,
                              spacing="reference")
        sampler.set_timesteps(steps)
        _, intervals = _step_times(lambda cb: sample(
            adapter, sampler, (b, cfg.seq_len, cfg.motion_dim), generator=g, conditions={"music": music},
            guidance=guidance, callback=cb))
    step_s = statistics.median(intervals)
    f = edge_denoiser_flops(cfg)
    step_flops = 2 * b * f["denoise"]
    flops_total = 2 * b * f["encode"] + FULL_STEPS * step_flops
    total = encode_s + FULL_STEPS * step_s
    return Row(case, b, 2 * b, encode_s, step_s, 0.0, 0.0, total, flops_total, step_flops, 0.0)


CASES = (
    Case("latent AIST++ T240@60 half", "latent", 240, 60.0, 0.5),
    Case("latent AIST++ T240@60 quarter", "latent", 240, 60.0, 0.25),
    Case("latent CS3D T200@20 half", "latent", 200, 20.0, 0.5),
    Case("latent CS3D T200@20 quarter", "latent", 200, 20.0, 0.25),
    Case("EDGE fact35 T150@30 half", "edge", 150, 30.0, 0.5),
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--song-seconds", type=float, default=180.0, help="song length (3 minutes)")
    ap.add_argument("--steps", type=int, default=3, help="DDIM steps actually run (>= 2; extrapolated to 50)")
    ap.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    ap.add_argument("--latent-music-dim", type=int, default=35,
                    help="music width of the latent model (35 = the FACT features EDGE gets; 4800 = Jukebox)")
    ap.add_argument("--inpaint-fraction", type=float, default=0.5,
                    help="fraction of the 50 steps that in-paint the latent windows (modelled column)")
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this text")
    args = ap.parse_args()
    if args.steps < 2:
        ap.error("--steps must be >= 2 (the first step also encodes the conditions)")
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    load0 = os.getloadavg()
    rows: list[Row] = []
    for case in CASES:
        if args.only and args.only not in case.name:
            continue
        t0 = time.perf_counter()
        row = (_latent(case, args.song_seconds, args.steps, args.latent_music_dim, args.inpaint_fraction)
               if case.family == "latent" else _edge(case, args.song_seconds, args.steps))
        rows.append(row)
        print(f"# {case.name}: measured in {time.perf_counter() - t0:.1f} s", flush=True)
    load1 = os.getloadavg()
    edge = next((r for r in rows if r.case.family == "edge"), None)
    song = args.song_seconds
    print(f"\n{song:.0f}-s song, {args.steps} steps run -> {FULL_STEPS}, guidance w={GUIDANCE}, torch threads "
          f"{torch.get_num_threads()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '-')}, load average "
          f"{load0[0]:.2f} before / {load1[0]:.2f} after")
    head = (f"{'model':31s} {'win':>4s} {'rows':>5s} {'encode s':>9s} {'s/step':>8s} {'decode s':>9s} "
            f"{'total s':>9s} {'RTF':>6s} {'GFLOP/gen s':>12s} {'GFLOP/s':>8s} {'vs EDGE':>8s} {'inpaint s':>10s}")
    print(head)
    print("-" * len(head))
    for r in rows:
        speed = f"{edge.total_s / r.total_s:7.1f}x" if edge is not None else "       -"
        print(f"{r.case.name:31s} {r.windows:4d} {r.rows:5d} {r.encode_s:9.2f} {r.step_s:8.3f} {r.decode_s:9.2f} "
              f"{r.total_s:9.1f} {r.total_s / song:6.2f} {r.flops_total / song / 1e9:12.1f} "
              f"{r.step_flops / r.step_s / 1e9:8.1f} {speed} {r.inpaint_s:10.1f}")
    print(f"\ninpaint: modelled, not in total: {args.inpaint_fraction} x {FULL_STEPS} steps x (VAE decode + encode of "
          f"every window); latent music width {args.latent_music_dim}")


if __name__ == "__main__":
    main()
