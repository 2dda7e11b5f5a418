"""AIST++ / ChoreoSpectrum3D loading vs a tiny model's consumption, and SMPL FK speed: prints a table.

    python benchmarks/bench_aistpp.py [--minutes 10] [--batch 64] [--fk-frames 100000]

1. Writes a synthetic AIST++ folder (``--minutes`` of 60-fps motion in 1-minute sequences, random
   poses; music excluded) and a ChoreoSpectrum3D folder of the same duration at 20 fps (200-frame
   items, 4800-d random "Jukebox" features), with the public writers.
2. Builds :class:`AistppWindowDataset` (EDGE and EnchantDance protocols) and
   :class:`ChoreoSpectrumDataset`: time to read + encode everything.
3. One epoch of shuffled batches through a ``DataLoader`` (``num_workers=0``), vs one epoch of a tiny
   model (2-layer MLP over frames, width 256, Adam step) on the same batches, on CPU.
4. :func:`smpl_forward_kinematics` over ``--fk-frames`` frames: NumPy float64, torch float32 CPU and,
   when available, CUDA (synchronised).
"""

from __future__ import annotations

import argparse
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from _timing import best  # noqa: E402

from choreocam.data.aistpp import AistppWindowDataset, collate_dance_windows, write_aistpp_motion, write_aistpp_splits  # noqa: E402,E501
from choreocam.data.choreospectrum import (  # noqa: E402
    ChoreoSpectrumDataset,
    write_choreospectrum_sequence,
    write_choreospectrum_split,
)
from choreocam.data.representations import encode_enchantdance219  # noqa: E402
from choreocam.geometry.smpl import smpl_forward_kinematics  # noqa: E402

GENRES = ("BR", "PO", "LO", "MH", "LH", "HO", "WA", "KR", "JS", "JB")


def write_aistpp(root: Path, minutes: int, rng: np.random.Generator) -> None:
    (root / "motions").mkdir(parents=True)
    names = []
    for i in range(minutes):
        g = GENRES[i % 10]
        name = f"g{g}_sFM_cAll_d{i % 30:02d}_m{g}{i % 6}_ch{i % 100:02d}"
        n = 3600
        write_aistpp_motion(root / "motions" / f"{name}.pkl", smpl_poses=rng.normal(size=(n, 72)) * 0.3,
                            smpl_trans=rng.normal(size=(n, 3)) * 90, smpl_scaling=np.array([90.0]))
        names.append(name)
    write_aistpp_splits(root, train=names, test=names[:1])


def write_cs3d(root: Path, minutes: int, rng: np.random.Generator) -> None:
    names = []
    for i in range(minutes * 6):  # 6 items of 10 s per minute
        motion = encode_enchantdance219(rng.normal(size=(200, 24, 3)) * 0.3, rng.normal(size=(200, 3)))
        write_choreospectrum_sequence(root, f"item{i:04d}", motion_219=motion.astype(np.float32),
                                      features=rng.normal(size=(200, 4800)).astype(np.float32))
        names.append(f"item{i:04d}")
    write_choreospectrum_split(root, "train", names)


def epoch(ds, batch: int, model: torch.nn.Module | None, opt: torch.optim.Optimizer | None) -> tuple[float, int]:
    loader = DataLoader(ds, batch_size=batch, shuffle=True, collate_fn=collate_dance_windows,
                        generator=torch.Generator().manual_seed(0))
    t0 = time.perf_counter()
    n = 0
    for b in loader:
        n += 1
        if model is not None:
            out = model(b.motion)
            loss = (out - b.motion).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    return time.perf_counter() - t0, n


def tiny_model(dim: int) -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    model = torch.nn.Sequential(torch.nn.Linear(dim, 256), torch.nn.GELU(), torch.nn.Linear(256, dim))
    return model, torch.optim.Adam(model.parameters(), lr=1e-3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=int, default=10)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--fk-frames", type=int, default=100_000)
    args = parser.parse_args()
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    print(f"# {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} threads; {args.minutes} min of motion, batch {args.batch}")
    with tempfile.TemporaryDirectory() as tmp:
        aist, cs3d = Path(tmp) / "aistpp", Path(tmp) / "cs3d"
        t0 = time.perf_counter()
        write_aistpp(aist, args.minutes, rng)
        write_cs3d(cs3d, args.minutes, rng)
        print(f"write synthetic folders: {time.perf_counter() - t0:.2f} s")
        print("| dataset | build s | windows | loader epoch s (batches/s) | tiny model epoch s (batches/s) | "
              "loader share |")
        print("|---|---|---|---|---|---|")
        cases = [
            ("AIST++ EDGE 151-d", lambda: AistppWindowDataset(aist, protocol="edge", cap_by_audio=False)),
            ("AIST++ EnchantDance 219-d", lambda: AistppWindowDataset(aist, protocol="enchantdance",
                                                                     cap_by_audio=False)),
            ("ChoreoSpectrum3D 219-d + 4800-d music", lambda: ChoreoSpectrumDataset(cs3d)),
        ]
        for label, build in cases:
            t0 = time.perf_counter()
            ds = build()
            t_build = time.perf_counter() - t0
            t_load, nb = epoch(ds, args.batch, None, None)
            model, opt = tiny_model(ds[0].motion.shape[-1])
            t_train, _ = epoch(ds, args.batch, model, opt)
            t_model = t_train - t_load
            print(f"| {label} | {t_build:.2f} | {len(ds)} | {t_load:.3f} ({nb / t_load:.0f}) | "
                  f"{t_model:.3f} ({nb / t_model:.0f}) | {t_load / t_train:.0%} |")

    n = args.fk_frames
    aa = rng.normal(size=(n, 24, 3))
    tr = rng.normal(size=(n, 3))
    print(f"\n| FK of {n} frames | best s | Mframes/s |\n|---|---|---|")
    t = best(lambda: smpl_forward_kinematics(aa, tr), 3, warmup=True)
    print(f"| numpy float64 | {t:.3f} | {n / t / 1e6:.2f} |")
    aat, trt = torch.tensor(aa, dtype=torch.float32), torch.tensor(tr, dtype=torch.float32)
    t = best(lambda: smpl_forward_kinematics(aat, trt), 3, warmup=True)
    print(f"| torch float32 CPU | {t:.3f} | {n / t / 1e6:.2f} |")
    if torch.cuda.is_available():
        aac, trc = aat.cuda(), trt.cuda()

        def on_gpu() -> None:
            smpl_forward_kinematics(aac, trc)
            torch.cuda.synchronize()

        t = best(on_gpu, 5, warmup=True)
        print(f"| torch float32 CUDA ({torch.cuda.get_device_name()}) | {t:.4f} | {n / t / 1e6:.1f} |")


if __name__ == "__main__":
    main()
