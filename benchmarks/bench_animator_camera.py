"""The learned camera on real cameras (issue 22 §4): leave-one-out over the shared animator pieces.

    python benchmarks/bench_animator_camera.py [--samples ../shared/samples] [--work DIR] [--train-minutes 7.5]
                                               [--steps 50]

1. The real pieces (WAVEFILE, the three-dancer Chocolate Disco, IRIS OUT, Classic, Montagem Hikari; two without a
   song) are assembled into DCM's raw layout with :func:`choreocam.pipelines.dcm_assemble.assemble_dcm_raw`
   (leave-one-out folds; the three dancers of Chocolate Disco are one group) and each fold is built with
   :func:`choreocam.data.dcm_build.build_dcm` on choreocam's mannequin (the full MMD standard bone set).
2. Each fold trains the ``tiny`` camera denoiser (``choreocam train camera --preset tiny``) for ``--train-minutes``
   unless ``WORK/runs/{piece}`` already holds a run (``--retrain`` replaces it).
3. On the held-out piece: the learned camera (long mode, ``--steps`` DDIM steps, seed 0; the music condition off
   for pieces without a song) and the classical director (``camera generate``, default ``animator`` style, which
   pools all five animator cameras — the held-out one included — and the same director in the style pooled from
   the *other* animators only; pieces without a song get a 120-BPM click track as their beat grid) are scored with
   DanceCamera3D's Table-2 metrics against the animator's camera (unfiltered learned output, as the reference
   scores; the director's VMD as written), and by the camera-profile distance to the animator camera's profile.

Prints a markdown table. Paths: ``--samples`` (or $CHOREOCAM_SAMPLES), ``--work`` (or $CHOREOCAM_ANIMATOR_DCM,
default /tmp/choreocam_animator_dcm); derived data is written only under ``--work``. Exits 0 with a note when
the samples are absent. A few minutes of real data (about 15, 4 of them the same camera on three dancers), not
DCM's 3 hours: read the numbers as a smoke test of training on one's own cameras, not as a benchmark of the method.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

#: (name, camera, dances, song or None, music offset in frames, category), relative to the samples folder.
PIECES = (
    ("wavefile", "mmd/wavefile/wavefile_camera.vmd", ("mmd/wavefile/wavefile_v2.vmd",),
     "mmd/wavefile/wavefile_short.mp3", 160, "Japanese"),
    ("chocolate_disco", "animators/chocolate_disco/camera.vmd",
     tuple(f"animators/chocolate_disco/{n}.vmd" for n in ("miku", "haku", "neru")),
     "animators/chocolate_disco/disco.ogg", 60, "Japanese"),
    ("iris_out", "animators/iris_out/camera.vmd", ("animators/iris_out/dance.vmd",), "animators/iris_out/song.wav", 0,
     "Japanese"),
    ("classic_reze", "animators/classic_reze/camera.vmd", ("animators/classic_reze/dance.vmd",), None, 0, "Unknown"),
    ("montagem_hikari", "animators/montagem_hikari/camera.vmd", ("animators/montagem_hikari/dance.vmd",), None, 0,
     "Unknown"),
)
METRICS = ("FID_k", "FID_s", "Dist_k", "Dist_s", "DMR", "LCD")


def _click_track(frames: int, out: Path) -> Path:
    import soundfile

    sr, seconds = 22050, frames / 30.0 + 1.0
    y = np.zeros(int(seconds * sr), np.float32)
    for t in np.arange(0.25, seconds, 0.5):
        i = int(t * sr)
        y[i:i + 400] += np.hanning(400).astype(np.float32)[: len(y[i:i + 400])] * 0.8
    soundfile.write(out, y, sr)
    return out


def prepare(samples: Path, work: Path) -> tuple[dict, Path]:
    """Assemble (once) and build every fold (once); the manifest rows and the mannequin path."""
    from choreocam.convert.mannequin import write_mannequin
    from choreocam.data.dcm_build import build_dcm
    from choreocam.pipelines.dcm_assemble import PieceSpec, assemble_dcm_raw

    model = work / "mannequin.pmx"
    if not model.is_file():
        work.mkdir(parents=True, exist_ok=True)
        write_mannequin(model)
    if not (work / "set" / "pieces.json").is_file():
        specs = [PieceSpec(name, samples / cam, tuple(samples / d for d in dances),
                           music=None if song is None else samples / song, music_offset=off, category=cat)
                 for name, cam, dances, song, off, cat in PIECES if (samples / cam).is_file()]
        assemble_dcm_raw(specs, work / "set", force=True)
    manifest = json.loads((work / "set" / "pieces.json").read_text())
    for fold, splits in manifest["folds"].items():
        if not (work / "folds" / fold / "Test" / "CameraCentric").is_dir():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                build_dcm(work / "set" / "raw", model=model, splits_dir=splits, out_dir=work / "folds" / fold,
                          force=True, workers=2)
    return manifest, model


def train(fold: str, work: Path, minutes: float, retrain: bool) -> Path:
    run = work / "runs" / fold
    if (run / "checkpoints").is_dir() and not retrain:
        return run
    if run.exists():
        import shutil

        shutil.rmtree(run)
    code = "import sys; from choreocam.cli.main import main; sys.exit(main(sys.argv[1:]))"
    cmd = ["nice", "-n", "10", sys.executable, "-c", code, "train", "camera", "--data", str(work / "folds" / fold),
           "--preset", "tiny", "-o", str(run), "--max-minutes", str(minutes), "--batch-size", "64", "--no-preview",
           "--seed", "0"]
    run.parent.mkdir(parents=True, exist_ok=True)
    with open(run.parent / f"{fold}.log", "w") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT,
                       env={**os.environ, "PYTHONPATH": str(ROOT / "src")})
    return run


def _run_facts(run: Path) -> tuple[int, float]:
    """(steps, training minutes) of a run: its checkpoint step and the log's wall time (summed over sessions)."""
    from choreocam.training.engine import read_checkpoint

    step = read_checkpoint(run).step
    seconds = []
    log = run.parent / f"{run.name}.log"
    text = log.read_text() if log.is_file() else ""
    for line in text.splitlines():  # one line per session (a resumed run has several)
        if line.startswith("trained ") and " in " in line:
            seconds.append(float(line.split(" in ")[1].split(" s")[0]))
    return step, sum(seconds) / 60.0 if seconds else float("nan")


def evaluate_fold(fold: str, manifest: dict, model: Path, run: Path, work: Path, steps: int) -> dict:
    from choreocam.director.profile import pool_profiles, profile_distance
    from choreocam.evaluation.suite import evaluate_camera
    from choreocam.formats.vmd import write_vmd
    from choreocam.pipelines.camera import CameraGenerationOptions, camera_to_vmd
    from choreocam.pipelines.camera_eval import camera_generator, load_eval_pieces, predicted_piece
    from choreocam.pipelines.camera_profile import profile_files
    from choreocam.pipelines.evaluate import read_camera_predictions, read_dcm_test_pieces
    from choreocam.training.camera_task import load_camera_denoiser

    release = work / "folds" / fold
    rows = {r["piece_name"]: r for r in manifest["sequences"]}
    out = work / "eval" / fold
    for sub in ("learned", "director", "director_loo"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    pieces = load_eval_pieces(release, split="Test", music="fact35")
    net, norms, _ = load_camera_denoiser(run)
    opts = CameraGenerationOptions(steps=steps, seed=0)
    t0 = time.perf_counter()
    gen = camera_generator(net, norms, options=opts)  # unfiltered, as the reference scores (spec §7.2)
    preds = {"learned": [predicted_piece(gen(p.joints, p.music, **({} if p.has_music else
                                                                    {"music_available": False})), p)
                         for p in pieces]}
    seconds_learned = time.perf_counter() - t0
    vmd_gen = camera_generator(net, norms, options=opts, postprocess=True)  # the editable camera a user gets

    def song_of(r: dict) -> tuple[Path | None, int]:
        return (None, 0) if not r["has_music"] else (Path(r["music"]), int(round(r["music_offset"])))

    # the style of the OTHER animators (their cameras filming their own dances), for the fair director
    others = [r for r in manifest["sequences"] if r["group"] != fold and r["dancer"] == 0]
    style = out / "style_without.json"
    if not style.is_file():
        profs = []
        for r in others:
            song, off = song_of(r)
            profs.append(profile_files(r["camera"], r["dance"], model=model, music=song, music_offset=off)[0])
        style.write_text(json.dumps(pool_profiles(profs).to_json()))
    from choreocam.cli.film import camera_generate

    dist: dict[str, list[float]] = {"learned": [], "director": [], "director_loo": []}
    for p in pieces:
        r = rows[p.gt.name]
        song, off = song_of(r)
        beat = song if song is not None else _click_track(r["dance_frames"], out / f"{p.gt.name}_click.wav")
        ref = profile_files(r["camera"], r["dance"], model=model, music=song, music_offset=off)[0]
        cam = vmd_gen(p.joints, p.music, **({} if p.has_music else {"music_available": False}))
        write_vmd(camera_to_vmd(cam), out / "learned" / f"{p.gt.name}.vmd")
        for sub, sty in (("director", "animator"), ("director_loo", str(style))):
            dst = out / sub / f"{p.gt.name}.vmd"
            if not dst.is_file():
                camera_generate(beat, Path(r["dance"]), dst, model=model, director="classic", music_offset=off,
                                seed=0, force=True, style=sty)
        for sub in dist:
            prof = profile_files(out / sub / f"{p.gt.name}.vmd", r["dance"], model=model, music=song,
                                 music_offset=off)[0]
            dist[sub].append(profile_distance(prof, ref)["total"])
    gt_pieces = read_dcm_test_pieces(release / "Test")
    by_seq = {r["seq"]: name for name, r in rows.items()}
    for sub in ("director", "director_loo"):  # the VMDs replayed as the dataset is (dcm mode), named like the GT
        seq_of = {g.name: key[0] for key, g in gt_pieces.items()}
        preds[sub] = [dataclasses.replace(p, name=by_seq[seq_of[p.name]])
                      for p in read_camera_predictions(out / sub, gt_pieces)]
    gts = [p.gt for p in pieces]
    reports = {k: evaluate_camera(v, gts, label=k) for k, v in preds.items()}
    return {"reports": reports, "preds": preds, "gts": gts, "profile": {k: float(np.mean(v)) for k, v in dist.items()},
            "profile_all": dist,
            "frames": int(sum(p.gt.n_frames for p in pieces)), "pieces": len(pieces), "has_music": pieces[0].has_music,
            "generate_seconds": seconds_learned}


def _cell(v: float | None) -> str:
    if v is None or not np.isfinite(v):
        return "-"
    return "deg." if abs(v) > 1e4 else f"{v:.3f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=Path, default=Path(os.environ.get("CHOREOCAM_SAMPLES",
                                                                         ROOT.parent / "shared" / "samples")))
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("CHOREOCAM_ANIMATOR_DCM",
                                                                      "/tmp/choreocam_animator_dcm")))
    ap.add_argument("--train-minutes", type=float, default=7.5, help="per fold, when a fold has no run yet")
    ap.add_argument("--retrain", action="store_true")
    ap.add_argument("--steps", type=int, default=50, help="DDIM steps of the learned camera")
    ap.add_argument("--folds", nargs="*", help="only these held-out pieces")
    args = ap.parse_args()
    if not all((args.samples / p[1]).is_file() for p in PIECES):
        print(f"skipped: the animator samples are not under {args.samples}")
        return 0
    warnings.simplefilter("ignore")
    manifest, model = prepare(args.samples, args.work)
    folds = args.folds or list(manifest["folds"])
    results = {}
    for fold in folds:
        run = train(fold, args.work, args.train_minutes, args.retrain)
        res = evaluate_fold(fold, manifest, model, run, args.work, args.steps)
        res["steps"], res["minutes"] = _run_facts(run)
        results[fold] = res
    print("| held-out piece | music | frames | camera | training | " + " | ".join(METRICS) + " | profile distance |")
    print("|---|---|---|---|---|" + "---|" * len(METRICS) + "---|")
    labels = {"learned": "learned (tiny)", "director": "director (animator style, incl. this camera)",
              "director_loo": "director (others' style)"}
    if len(results) > 1:  # every piece scored by the model that did not see it, as one set (GT σ over all pieces)
        from choreocam.evaluation.suite import evaluate_camera

        gts = [g for r in results.values() for g in r["gts"]]
        pooled = {k: evaluate_camera([p for r in results.values() for p in r["preds"][k]], gts, label=k)
                  for k in ("learned", "director", "director_loo")}
        steps = sum(r["steps"] for r in results.values())
        minutes = sum(r["minutes"] for r in results.values())
        results = {**results, "all (pooled)": {
            "reports": pooled, "has_music": True, "frames": sum(r["frames"] for r in results.values()),
            "steps": steps, "minutes": minutes,
            "profile": {k: float(np.mean([d for r in results.values() for d in r["profile_all"][k]]))
                        for k in ("learned", "director", "director_loo")}}}
    for fold, res in results.items():
        gt = res["reports"]["learned"].rows["Ground Truth"]
        music = "mixed" if fold == "all (pooled)" else ("song" if res["has_music"] else "none")
        print(f"| {fold} | {music} | {res['frames']} | animator (GT) | | "
              + " | ".join(_cell(gt.get(m)) for m in METRICS) + " | 0 |")
        for key, label in labels.items():
            rep = res["reports"][key]
            row = rep.rows[rep.prediction_label]
            train_cell = f"{res['steps']} steps, {res['minutes']:.1f} min" if key == "learned" else ""
            print(f"| {fold} | | | {label} | {train_cell} | " + " | ".join(_cell(row.get(m)) for m in METRICS)
                  + f" | {res['profile'][key]:.3f} |")
    print("\nTable-2 metrics against the held-out animator camera (FID over one piece's 2.5-s chunks and frames: "
          "few samples, noisy; 'deg.': degenerate, a kinetic feature of the GT chunks has zero variance, e.g. a "
          "view angle that never changes, and the GT standardisation (spec §8.3) divides by 1e-10); 'all (pooled)': "
          "every piece generated by the fold model that did not see it, scored as one set; profile distance "
          "(0..1) to the animator camera's profile, mean over pieces and dancers.")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
