"""DCM data benchmark: build the processed release from 60 minutes of synthetic raw data, then one epoch of windows.

Prints a table: the build's wall time (target ≤ 120 s, music features excluded) and stages; the
epoch's batch assembly rate (``get_batch`` and a torch DataLoader) against the rate at which a tiny
camera model (2-layer MLP over the 150×(180+35) condition, forward + backward) consumes batches.

    .venv/bin/python benchmarks/bench_dcm.py [--minutes 60] [--dir /tmp/bench_dcm] [--keep]
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from choreocam.data.dcm import DcmWindowDataset, fit_dcm_normalizers
from choreocam.data.dcm_build import build_dcm
from choreocam.pipelines.synth_dcm import synth_dcm


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/bench_dcm"))
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--keep", action="store_true", help="reuse an existing synthetic raw folder")
    args = ap.parse_args()
    torch.set_num_threads(2)
    rows: list[tuple[str, str]] = []
    out = args.dir
    if not (args.keep and (out / "raw").is_dir()):
        shutil.rmtree(out, ignore_errors=True)
        t = time.perf_counter()
        rep = synth_dcm(out, minutes=args.minutes, seed=0, build=False)
        rows.append(("synthesise raw (songs, dances, director)", f"{time.perf_counter() - t:.1f} s, "
                     f"{len(rep.sequences)} sequences, {rep.minutes:.1f} min"))
    release = out / "bench_release"
    shutil.rmtree(release, ignore_errors=True)
    t = time.perf_counter()
    b = build_dcm(out / "raw", model=out / "model.pmx", splits_dir=out / "split", out_dir=release)
    wall = time.perf_counter() - t
    rows.append((f"build_dcm ({b.counts['workers']} workers)", f"{wall:.1f} s for {b.counts['minutes']:.1f} min "
                 f"written (target <= 120 s) {'OK' if wall <= 120 else 'SLOW'}"))
    stages = ", ".join(f"{k} {v:.1f}" for k, v in b.seconds.items() if k != "total")
    rows.append(("  stage seconds (summed over workers)", stages))
    rows.append(("  pieces train/val/test", f"{b.counts['pieces_train']}/{b.counts['pieces_validation']}/"
                 f"{b.counts['pieces_test']}"))

    t = time.perf_counter()
    ds = DcmWindowDataset(release, split="Train", music=None)
    rows.append(("load Train split (JSON parse, no music)", f"{time.perf_counter() - t:.1f} s, {len(ds)} windows"))
    ds.set_normalizers(fit_dcm_normalizers(ds))
    # stand-in music features so that batches have their real width (features themselves are excluded)
    ds._music = [torch.zeros((int(n), 35)) for n in ds.piece_frames]

    g = torch.Generator().manual_seed(0)
    t = time.perf_counter()
    n_b = sum(1 for _ in ds.batches(args.batch, generator=g))
    epoch_gb = time.perf_counter() - t
    loader = torch.utils.data.DataLoader(ds, batch_size=args.batch, shuffle=True, generator=g)
    t = time.perf_counter()
    for _ in loader:
        pass
    epoch_dl = time.perf_counter() - t

    model = torch.nn.Sequential(torch.nn.Linear(215 + 8, 256), torch.nn.GELU(), torch.nn.Linear(256, 8))
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    batch = ds.get_batch(np.arange(args.batch))
    steps = 10
    t = time.perf_counter()
    for _ in range(steps):
        x = torch.cat([batch["pose"], batch["music"], batch["camera_polar"]], dim=-1)
        loss = (model(x) - batch["camera_polar"]).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    step_s = (time.perf_counter() - t) / steps
    rows.append((f"epoch via get_batch (batch {args.batch})", f"{epoch_gb:.2f} s, {n_b} batches, "
                 f"{n_b / epoch_gb:.0f} batches/s"))
    rows.append(("epoch via DataLoader (workers 0)", f"{epoch_dl:.2f} s, {n_b / epoch_dl:.0f} batches/s"))
    rows.append(("tiny model train step (CPU)", f"{step_s * 1e3:.1f} ms, {1 / step_s:.0f} batches/s -> loading is "
                 f"{(1 / step_s) and (n_b / epoch_gb) / (1 / step_s):.1f}x faster (get_batch), "
                 f"{(n_b / epoch_dl) / (1 / step_s):.1f}x (DataLoader)"))
    width = max(len(r[0]) for r in rows)
    print(f"{'what'.ljust(width)} | result")
    print("-" * (width + 60))
    for k, v in rows:
        print(f"{k.ljust(width)} | {v}")


if __name__ == "__main__":
    main()
