"""Distilled dance students (latent model and EDGE) vs their 50-step teachers on the CPU (issue 23): speed of a
whole song, and quality on AIST++.

    python benchmarks/bench_dance_distill.py speed [--seconds 180] [--teacher-steps 2]
    python benchmarks/bench_dance_distill.py quality --aistpp ../data/aistpp_standin \\
        --teacher RUN --student RUN [--teacher RUN --student RUN ...] [--out ../data/eval_distill] \\
        [--plot quality_steps.png]

``speed``: the ``paper`` presets with 35-d music and random weights (speed does not depend on them): EnchantDance's
latent model (240-frame windows at 60 fps, its VAE and 4 genres) and EDGE (150 frames at 30 fps). The teacher
(classifier-free guidance: two branches per step, batched) runs ``1`` and ``1 + --teacher-steps`` DDIM steps and
its time is extrapolated to 50 steps (the per-step cost is constant); the student (one branch, LCMScheduler) runs
8, 4 and 2 steps in full. Every time is the whole generation of the song: music features of a generated song,
long-mode windows, sampling with the overlap in-painting, decoding, stitching and the joints. Target: ≤ 60 s for
a 3-minute song at the distilled step count.

``quality``: per teacher/student pair, the 40 GT dances of the Bailando protocol (crossmodal test + val) generated
from their songs by the teacher at 50 DDIM steps, the student at 8, 4 and 2 steps and the teacher at 8, 4 and 2
DDIM steps, scored like ``bench_dance_aistpp.py`` (FID_k / FID_g against every used AIST++ sequence, BAS with the
beat tracker, PFC); the change against the 50-step teacher per metric, and the curve as a plot with ``--plot``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from choreocam.pipelines.dance import DanceGenerationOptions, generate_dance  # noqa: E402
from choreocam.training.dance_distill import dance_student_of  # noqa: E402

METRICS = ("FID_k", "FID_g", "BAS", "PFC")


def _song_features(seconds: float, fps: float) -> tuple[np.ndarray, float]:
    from choreocam.audio.features import music_features
    from choreocam.synth.music import generate_song

    song = generate_song(duration_s=seconds, seed=0, style="pop", bpm=120, sr=22050)
    music_features(np.asarray(song.mono, np.float32)[: song.sr], sr=song.sr, fps=fps, kind="fact35")  # warm-up
    t0 = time.perf_counter()
    feats = music_features(np.asarray(song.mono, np.float32), sr=song.sr, fps=fps, kind="fact35")
    return feats, time.perf_counter() - t0


def _paper_models() -> dict[str, tuple[object, float]]:
    from choreocam.models.dance_denoiser import LatentDenoiser, latent_denoiser_preset
    from choreocam.models.dance_vae import DanceVAE, dance_vae_preset
    from choreocam.models.edge_denoiser import EdgeDenoiser, edge_denoiser_preset
    from choreocam.training.dance_tasks import DanceLatentModel

    torch.manual_seed(0)
    vae = DanceVAE(dance_vae_preset("paper"))
    den = LatentDenoiser(latent_denoiser_preset("paper", music_dim=35, d_model=vae.config.d_model,
                                                n_latent_tokens=vae.config.n_latent_tokens))
    return {"latent (EnchantDance)": (DanceLatentModel(vae, den).eval(), 60.0),
            "EDGE": (EdgeDenoiser(edge_denoiser_preset("edge", music_features="fact35")).eval(), 30.0)}


def speed(args: argparse.Namespace) -> None:
    print(f"# dance generation of a {args.seconds:g}-s song, paper presets + fact35, whole pipeline (features "
          f"included); {platform.machine()}, {os.cpu_count()} CPUs, torch {torch.get_num_threads()} threads")
    print("| model | sampler | steps | network evaluations per window and step | seconds | speed-up |")
    print("|---|---|---|---|---|---|")
    for name, (teacher, fps) in _paper_models().items():
        student = dance_student_of(teacher).eval()
        feats, t_feat = _song_features(args.seconds, fps)
        window = None if name == "EDGE" else 240

        def run(model: object, steps: int, feats: np.ndarray = feats, t_feat: float = t_feat,
                window: int | None = window, fps: float = fps) -> float:
            t0 = time.perf_counter()
            dance = generate_dance(model, None, feats, fps=fps,
                                   options=DanceGenerationOptions(steps=steps, seed=1, window=window))
            dance.joints()
            return time.perf_counter() - t0 + t_feat

        run(student, 1)  # warm-up (thread pools, first-touch memory)
        t1 = run(teacher, 1)
        tk = run(teacher, 1 + args.teacher_steps)
        base = t1 + 49 * (tk - t1) / args.teacher_steps
        print(f"| {name} | DDIM, guided (extrapolated) | 50 | 2 | {base:.1f} | 1.0× |")
        for steps in (8, 4, 2):
            sec = run(student, steps)
            print(f"| {name} | LCM student | {steps} | 1 | {sec:.1f} | {base / sec:.1f}× |")


def quality(args: argparse.Namespace) -> None:
    import tempfile

    from bench_dance_aistpp import generate_set, gt_names, row, shuffled_music

    from choreocam.data.aistpp import aistpp_music_dir, read_standin_marker
    from choreocam.pipelines.evaluate import evaluate_dance_dirs
    from choreocam.training.dance_run import load_dance_model

    if len(args.teacher) != len(args.student):
        raise SystemExit("give one --student per --teacher")
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")
    root = args.aistpp
    music_dir = aistpp_music_dir(root)
    names = gt_names(root)
    standin = read_standin_marker(music_dir) is not None
    table = []
    with tempfile.TemporaryDirectory() as tmp:
        shuffled = shuffled_music(names, music_dir, Path(tmp))
        for t_run, s_run in zip(args.teacher, args.student, strict=True):
            teacher, student = load_dance_model(t_run), load_dance_model(s_run)
            family = "EDGE" if teacher.kind == "dance_edge" else "latent"
            sets = [("teacher", teacher, 50)] + [("student", student, s) for s in (8, 4, 2)] \
                + [("teacher, fewer DDIM steps", teacher, s) for s in (8, 4, 2)]
            for label, loaded, steps in sets:
                tag = f"{family}-{label.split(',')[0]}-{'ddim' if 'DDIM' in label else 'x'}{steps}"
                sec = generate_set(tag, loaded, names, music_dir, args.out, steps)
                rep = evaluate_dance_dirs(args.out / tag, root, protocol="bailando", beat_source="tracker",
                                          label=tag, extras=False, plots=False)
                ctl = evaluate_dance_dirs(args.out / tag, root, protocol="bailando", beat_source="tracker",
                                          music_dir=shuffled, label=tag, extras=False, plots=False)
                table.append((family, label, steps, {**row(rep, tag), "BAS_shuffled": row(ctl, tag)["BAS"]}, sec))
    music = "STAND-IN music" if standin else "the AIST Dance DB music"
    print(f"# Bailando protocol, {len(names)} GT dances (crossmodal test + val) of {root}, {music}; BAS with the "
          f"beat tracker; change against the family's 50-step teacher")
    cols = (*METRICS, "BAS_shuffled")
    print("| model | sampler | steps | generation s | " + " | ".join(cols) + " |")
    print("|---|---|---|---|" + "---|" * len(cols))
    base = {}
    for family, label, steps, vals, sec in table:
        if label == "teacher":
            base[family] = vals
        cells = []
        for k in cols:
            v, b = vals[k], base[family][k]
            rel = "" if label == "teacher" or not np.isfinite(b) or b == 0 else f" ({100 * (v - b) / abs(b):+.0f} %)"
            cells.append(f"{v:.3f}{rel}")
        sampler = "LCM" if label == "student" else "DDIM"
        print(f"| {family} {label.split(',')[0]} | {sampler} | {steps} | {sec:.0f} | " + " | ".join(cells) + " |")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        families = list(base)
        fig, axes = plt.subplots(len(families), len(METRICS), figsize=(3 * len(METRICS), 2.5 * len(families)),
                                 squeeze=False)
        for i, family in enumerate(families):
            rows = [r for r in table if r[0] == family]
            for ax, k in zip(axes[i], METRICS, strict=True):
                ax.plot([8, 4, 2], [r[3][k] for r in rows[1:4]], "o-", label="student (LCM)")
                ax.plot([8, 4, 2], [r[3][k] for r in rows[4:7]], "s:", label="teacher, DDIM")
                ax.axhline(base[family][k], color="k", ls="--", label="teacher, 50 steps")
                ax.set_title(f"{family}: {k}")
                ax.set_xlabel("steps")
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="what", required=True)
    s = sub.add_parser("speed")
    s.add_argument("--seconds", type=float, default=180.0)
    s.add_argument("--teacher-steps", type=int, default=2)
    q = sub.add_parser("quality")
    q.add_argument("--aistpp", type=Path, default=os.environ.get("CHOREOCAM_AISTPP"))
    q.add_argument("--teacher", type=Path, action="append", required=True)
    q.add_argument("--student", type=Path, action="append", required=True)
    q.add_argument("--out", type=Path, default=ROOT.parent / "data" / "eval_distill")
    q.add_argument("--plot", type=Path)
    args = ap.parse_args()
    (speed if args.what == "speed" else quality)(args)


if __name__ == "__main__":
    main()
