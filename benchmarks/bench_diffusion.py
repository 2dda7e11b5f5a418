"""Guided sampling speed: batched branches + cached condition encodings vs the straightforward loop.

    python benchmarks/bench_diffusion.py [--windows 4] [--steps 50] [--width 256] [--repeat 3]

A toy denoiser shaped like DanceCamera3D's: condition encoders (two residual-free 2-block MLPs
with 4× hidden width, one per condition stream over 150 frames, standing in for the two 2-layer
transformer encoders and the fusion: about half of one forward's FLOPs, the reference's share is
30 %) and a per-step part of 8 MLP blocks. Separated guidance (gw1 1.75, gw2 1), DDIM η = 1. Cases:

* ``naive``: three separate forwards per step, the encoders recomputed at every step and branch
  (the reference implementation's ``guided_forward``);
* ``batched``: the three branches as one forward, encoders still per step;
* ``cached``: three separate forwards, encoders once per call;
* ``batched+cached``: what :func:`choreocam.diffusion.loop.sample` does by default.

Every case uses the same seed and must give the same samples (max abs difference printed).
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import torch
from torch import nn

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.diffusion import DDIMSampler, NoiseSchedule, SeparatedGuidance, sample  # noqa: E402


class ToyCameraDenoiser(nn.Module):
    """Expensive condition encoders, cheap denoiser; implements the loop's encode/__call__ protocol."""

    def __init__(self, *, width: int, dance_dim: int = 180, music_dim: int = 35, out_dim: int = 8) -> None:
        super().__init__()

        def encoder(d_in: int) -> nn.Sequential:
            layers: list[nn.Module] = [nn.Linear(d_in, width)]
            for _ in range(2):
                layers += [nn.GELU(), nn.Linear(width, 4 * width), nn.GELU(), nn.Linear(4 * width, width)]
            return nn.Sequential(*layers)

        self.enc_d, self.enc_m = encoder(dance_dim), encoder(music_dim)
        self.fuse = nn.Linear(2 * width, width)
        self.null_d = nn.Parameter(torch.randn(width))
        self.null_m = nn.Parameter(torch.randn(width))
        self.inp = nn.Linear(out_dim, width)
        self.time = nn.Linear(1, width)
        self.mid = nn.ModuleList(
            nn.Sequential(nn.Linear(width, 2 * width), nn.GELU(), nn.Linear(2 * width, width)) for _ in range(8)
        )
        self.out = nn.Linear(width, out_dim)

    def encode(self, conditions, keep):
        n = keep["dance"].shape[0]
        reps = n // conditions["dance"].shape[0]
        d = self.enc_d(conditions["dance"]).repeat(reps, 1, 1)  # encoders on B rows only
        m = self.enc_m(conditions["music"]).repeat(reps, 1, 1)
        d = torch.where(keep["dance"].view(-1, 1, 1), d, self.null_d)
        m = torch.where(keep["music"].view(-1, 1, 1), m, self.null_m)
        return self.fuse(torch.cat([d, m], -1))

    def __call__(self, x_t, t, cache):
        h = self.inp(x_t) + cache + self.time(t.float().view(-1, 1, 1) / 1000)
        for block in self.mid:
            h = h + block(h)
        return self.out(h)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=4)
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    torch.manual_seed(0)  # benchmark script: seeds the toy weights only
    model = ToyCameraDenoiser(width=args.width).eval()
    b = args.windows
    g = torch.Generator().manual_seed(1)
    conditions = {"dance": torch.randn(b, 150, 180, generator=g), "music": torch.randn(b, 150, 35, generator=g)}
    sampler = DDIMSampler(NoiseSchedule.cosine(), eta=1.0)
    sampler.set_timesteps(args.steps)
    guidance = SeparatedGuidance(gw1=1.75, gw2=1.0)
    cases = {
        "naive": {"batch_branches": False, "condition_cache": False},
        "batched": {"batch_branches": True, "condition_cache": False},
        "cached": {"batch_branches": False, "condition_cache": True},
        "batched+cached": {"batch_branches": True, "condition_cache": True},
    }
    results = {}
    with torch.inference_mode():
        for name, kw in cases.items():

            def go(kw=kw):
                return sample(
                    model,
                    sampler,
                    (b, 150, 8),
                    generator=torch.Generator().manual_seed(7),
                    conditions=conditions,
                    guidance=guidance,
                    **kw,
                )

            out = go()
            results[name] = (best(go, args.repeat), out)
    base_t, base_out = results["naive"]
    cpu = platform.processor() or platform.machine()
    print(
        f"# bench_diffusion: {b} windows × 150 frames, {args.steps} DDIM steps (η = 1), separated guidance, "
        f"width {args.width}; torch {torch.__version__}, {torch.get_num_threads()} threads, {cpu}"
    )
    print(f"{'case':<16} {'encoder runs':>12} {'forwards':>9} {'best s':>8} {'speed-up':>9} {'max |Δ| vs naive':>17}")
    for name, (t, out) in results.items():
        kw = cases[name]
        enc = (1 if kw["condition_cache"] else args.steps) * (1 if kw["batch_branches"] else 3)
        fwd = args.steps * (1 if kw["batch_branches"] else 3)
        diff = float((out - base_out).abs().max())
        print(f"{name:<16} {enc:>12} {fwd:>9} {t:>8.3f} {base_t / t:>8.2f}× {diff:>17.2e}")


if __name__ == "__main__":
    main()
