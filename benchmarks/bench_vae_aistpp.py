"""Dance VAEs trained on real AIST++ motion, scored on held-out dances (issue 20 §2). Prints a table.

    CHOREOCAM_AISTPP=../data/aistpp python benchmarks/bench_vae_aistpp.py RUN [RUN ...]

Each RUN is a ``choreocam train dance-vae`` run directory (``RUN/vae``). The held-out set is the crossmodal test
split plus its val split (``crossmodal_val.txt``, or FACT's rule when the folder lacks it: the ``_ch01`` take of
each ``_ch02`` test dance), cut into the EnchantDance protocol's 240-frame windows (every 40 frames, 60 fps).
Every window is encoded to its posterior mean and decoded; the table gives, against the ground truth (SMPL forward
kinematics of both):

* MPJPE (cm): mean joint position error over all joints, frames and windows, and root-relative (each frame's
  joints taken relative to its root: the pose alone);
* root drift (cm): mean root position error, and at the window's last frame;
* FID_k / FID_g of the reconstructed windows under the EnchantDance protocol (reference: the windows of every
  used AIST++ sequence), beside the ground-truth windows' own row.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from choreocam.data.aistpp import (  # noqa: E402
    AistppWindowDataset,
    aistpp_sequences,
    aistpp_used_sequences,
    collate_dance_windows,
    read_aistpp_motion,
)
from choreocam.data.representations import decode_enchantdance219  # noqa: E402
from choreocam.evaluation.suite import GT_LABEL, DanceSequence, evaluate_dance  # noqa: E402
from choreocam.geometry.smpl import smpl_forward_kinematics  # noqa: E402
from choreocam.pipelines.evaluate import derived_val_names  # noqa: E402
from choreocam.training.dance_tasks import load_dance_vae  # noqa: E402

WINDOW = 240


def held_out(root: Path, tmp: Path) -> tuple[AistppWindowDataset, list[str]]:
    """The test + val windows (a folder of links, so that a derived val split needs no file in ``root``)."""
    names = aistpp_sequences(root, "test")
    val_file = root / "splits" / "crossmodal_val.txt"
    names += aistpp_sequences(root, "val") if val_file.is_file() else derived_val_names(names)
    (tmp / "splits").mkdir()
    (tmp / "motions").symlink_to((root / "motions").resolve())
    (tmp / "splits" / "crossmodal_test.txt").write_text("".join(n + "\n" for n in names))
    return AistppWindowDataset(tmp, split="test", protocol="enchantdance", cap_by_audio=False), names


def joints(vectors: torch.Tensor) -> np.ndarray:
    frames = decode_enchantdance219(vectors.detach().numpy().astype(np.float64))
    return np.asarray(smpl_forward_kinematics(frames.rotations, frames.translation, rotation_format="matrix"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--aistpp", default=os.environ.get("CHOREOCAM_AISTPP"))
    args = ap.parse_args()
    if not args.aistpp:
        sys.exit("give --aistpp or set CHOREOCAM_AISTPP")
    root = Path(args.aistpp)
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as t:
        test, names = held_out(root, Path(t))
        batch = collate_dance_windows([test[i] for i in range(len(test))])
    x = batch.motion
    j_gt = joints(x)
    used = aistpp_used_sequences(root)

    def loader(name: str):  # noqa: ANN202
        def load() -> DanceSequence:
            m = read_aistpp_motion(root / "motions" / f"{name}.pkl")
            j = np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True))
            return DanceSequence(j, fps=60.0, up="y", name=name)
        return load

    reference = [loader(n) for n in used]
    print(f"held-out: {len(names)} dances (test + val), {len(test)} windows of {WINDOW} frames at 60 fps; "
          f"FID reference: the windows of {len(used)} sequences\n")
    print("| run | latent | step | MPJPE (cm) | root-relative MPJPE (cm) | root (cm) | root at last frame (cm) | "
          "FID_k | FID_g | GT windows FID_k / FID_g | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for run in args.runs:
        t0 = time.perf_counter()
        vae, norm, meta = load_dance_vae(run / "vae" if (run / "vae").is_dir() else run)
        rec = []
        with torch.no_grad():
            for a in range(0, len(x), 64):
                xb = x[a:a + 64]
                xn = norm.transform(xb) if norm is not None else xb
                mu, _ = vae.encode(xn)
                out = vae.decode(mu, WINDOW)
                rec.append(norm.inverse(out) if norm is not None else out)
        j_rec = joints(torch.cat(rec))
        err = np.linalg.norm(j_rec - j_gt, axis=-1) * 100.0
        root_err = np.linalg.norm(j_rec[:, :, 0] - j_gt[:, :, 0], axis=-1) * 100.0
        rel = np.linalg.norm((j_rec - j_rec[:, :, :1]) - (j_gt - j_gt[:, :, :1]), axis=-1) * 100.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rep = evaluate_dance([DanceSequence(j, fps=60.0, up="y") for j in j_rec], reference,
                                 protocol="enchantdance", gt_test=[DanceSequence(j, fps=60.0) for j in j_gt],
                                 extras=False)
        cfg = vae.config
        r, g = rep.rows[rep.labels[1]], rep.rows[GT_LABEL]
        print(f"| {run.name} | {cfg.n_latent_tokens} {cfg.latent_layout} × d {cfg.d_model} | {meta['step']} | "
              f"{err.mean():.2f} | {rel.mean():.2f} | {root_err.mean():.2f} | {root_err[:, -1].mean():.2f} | "
              f"{r['FID_k']:.2f} | "
              f"{r['FID_g']:.2f} | {g['FID_k']:.2f} / {g['FID_g']:.2f} | {time.perf_counter() - t0:.0f} |")


if __name__ == "__main__":
    main()
