"""Dance metrics at the Bailando protocol's scale: kinetic + geometric features of 1 363 sequences. Prints a table.

    python benchmarks/bench_dance_metrics.py [--sequences 1363] [--seconds 20] [--batch 16] [--repeat 1]

The ground-truth set of the Bailando protocol is every AIST++ sequence outside the ignore list (1 363),
so the features of 1 363 dances must be extracted to score anything (spec dance.md §7.1). Synthetic
joints stand in for AIST++: random smooth SMPL poses (low-pass filtered noise) and a wandering root,
through :func:`choreocam.geometry.smpl.smpl_forward_kinematics` at 60 fps (generation is not timed).
Cases: both features per sequence, and on batches of ``--batch`` equal-length sequences; BAS, PFC and
the extras per sequence; FID / Div on the resulting sets; and, for scale, the per-frame / per-joint
Python loops of the reference written out for the kinetic feature, timed on one sequence and
extrapolated. Target (issue 8 §5): kinetic + geometric for the whole set in ≤ 30 s on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy.ndimage
from _timing import best  # noqa: E402 - the sibling helper module

from choreocam.evaluation.beat_align import beat_align_score
from choreocam.evaluation.dance_extras import freezing_score, motion_jitter
from choreocam.evaluation.fid import average_pairwise_distance, frechet_distance
from choreocam.evaluation.foot_contact import foot_skating_ratio, physical_foot_contact
from choreocam.evaluation.motion_features import dance_geometric_features, dance_kinetic_features
from choreocam.geometry.smpl import smpl_forward_kinematics


def synthetic_joints(n: int, frames: int, seed: int) -> np.ndarray:
    """(n, frames, 24, 3) joints of random smooth dances, y-up metres, 60 fps."""
    rng = np.random.default_rng(seed)
    poses = scipy.ndimage.gaussian_filter1d(rng.normal(size=(n, frames, 24, 3)), sigma=8.0, axis=1) * 4.0
    trans = np.cumsum(scipy.ndimage.gaussian_filter1d(rng.normal(size=(n, frames, 3)), 10.0, axis=1), axis=1)
    trans = trans * 0.01 + [0.0, 0.9, 0.0]
    return np.asarray(smpl_forward_kinematics(poses, trans, add_pelvis_rest=True))


def loop_kinetic(p: np.ndarray, dt: float = 1 / 60) -> np.ndarray:
    """The reference's shape of computation: Python loops over joints, frames and window offsets."""
    t = len(p)
    out = []
    for j in range(p.shape[1]):
        h = v = e = 0.0
        for i in range(1, t):
            vel, n = np.zeros(3), 0
            for o in range(-2, 3):
                if 1 <= i + o <= t - 1:
                    vel += p[i + o, j] - p[i + o - 1, j]
                    n += 1
            vel /= n * dt
            h += vel[0] ** 2 + vel[2] ** 2
            v += vel[1] ** 2
            acc, n = np.zeros(3), 0
            for o in range(-2, 3):
                m = i + o
                if m - 1 >= 0 and m + 1 <= t - 1:
                    acc += ((p[m + 1, j] - p[m, j]) / dt - (p[m, j] - p[m - 1, j] / dt)) / dt
                    n += 1
            e += np.linalg.norm(acc / n)
        out += [h / (t - 1), v / (t - 1), e / (t - 1)]
    return np.array(out, dtype=np.float32)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sequences", type=int, default=1363)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    frames = int(round(args.seconds * 60))
    n = args.sequences

    t0 = time.perf_counter()
    chunks = [synthetic_joints(min(64, n - s), frames, seed=s) for s in range(0, n, 64)]
    gen_s = time.perf_counter() - t0
    seqs = [x for c in chunks for x in c]

    rows = []

    def per_sequence() -> tuple[np.ndarray, np.ndarray]:
        kin = np.stack([dance_kinetic_features(x) for x in seqs])
        geo = np.stack([dance_geometric_features(x) for x in seqs])
        return kin, geo

    def batched() -> tuple[np.ndarray, np.ndarray]:
        kin, geo = [], []
        for c in chunks:
            for s in range(0, len(c), args.batch):
                kin.append(dance_kinetic_features(c[s : s + args.batch]))
                geo.append(dance_geometric_features(c[s : s + args.batch]))
        return np.concatenate(kin), np.concatenate(geo)

    t_kin = best(lambda: [dance_kinetic_features(x) for x in seqs], args.repeat)
    t_geo = best(lambda: [dance_geometric_features(x) for x in seqs], args.repeat)
    rows.append(("kinetic 72-d, per sequence", t_kin))
    rows.append(("geometric 32-d, per sequence", t_geo))
    rows.append(("kinetic + geometric, per sequence", t_kin + t_geo))
    t_both = best(batched, args.repeat)
    rows.append((f"kinetic + geometric, batches of {args.batch}", t_both))
    kin, geo = batched()
    k2, g2 = per_sequence()
    assert np.array_equal(kin, k2) and np.array_equal(geo, g2), "batched and per-sequence features differ"

    pred_k, pred_g = kin[:40], geo[:40]
    rows.append(("FID_k + FID_g (40 vs all)", best(lambda: (frechet_distance(pred_k, kin),
                                                            frechet_distance(pred_g, geo)), args.repeat)))
    rows.append(("Div_k + Div_g of all (GT row)", best(lambda: (average_pairwise_distance(kin, reference=kin),
                                                                average_pairwise_distance(geo, reference=geo)),
                                                        args.repeat)))
    beats = np.arange(15, frames - 1, 30)
    rows.append(("BAS Bailando + FACT, per sequence", best(lambda: [
        (beat_align_score(x, beats), beat_align_score(x, beats, direction="dance_to_music")) for x in seqs],
        args.repeat)))
    rows.append(("PFC + foot skating, per sequence", best(lambda: [
        (physical_foot_contact(x, up="y", fps=60), foot_skating_ratio(x)) for x in seqs], args.repeat)))
    rows.append(("freezing + jitter, per sequence", best(lambda: [(freezing_score(x), motion_jitter(x))
                                                                  for x in seqs], args.repeat)))

    first = seqs[0] - seqs[0][:1, :1]  # zero start, as dance_kinetic_features does
    t_loop = best(lambda: loop_kinetic(first), 1)
    assert np.allclose(loop_kinetic(first), kin[0], rtol=1e-5, atol=1e-6), "loop and vectorised forms differ"

    threads = os.environ.get("OMP_NUM_THREADS", "default")
    print(f"choreocam dance metrics — {n} sequences × {args.seconds:g} s at 60 fps ({frames} frames, 24 joints); "
          f"{platform.machine()}, Python {platform.python_version()}, NumPy {np.__version__}, "
          f"{os.cpu_count()} CPUs, OMP threads {threads}; synthetic joints generated in {gen_s:.1f} s (not timed)")
    print()
    print(f"| {'case':<40} | {'total [s]':>10} | {'per sequence [ms]':>17} |")
    print(f"|{'-' * 42}|{'-' * 11}:|{'-' * 18}:|")
    for name, sec in rows:
        per = f"{1e3 * sec / n:.2f}" if "per sequence" in name or "batches" in name else "—"
        print(f"| {name:<40} | {sec:>10.2f} | {per:>17} |")
    print(f"| {'kinetic, reference-style loops (1 seq)':<40} | {t_loop * n:>10.0f} | {1e3 * t_loop:>17.0f} |")
    print()
    target = min(t_kin + t_geo, t_both)
    print(f"kinetic + geometric for {n} sequences: {target:.2f} s (target ≤ 30 s: "
          f"{'met' if target <= 30 else 'MISSED'}); reference-style kinetic loops ≈ {t_loop * n / 60:.0f} min "
          f"(extrapolated from one sequence, {t_loop * n / max(t_kin, 1e-9):.0f}× slower)")


if __name__ == "__main__":
    main()
