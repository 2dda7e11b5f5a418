"""Real AIST++ motion retargeted onto MMD models: per-bone direction error, feet and floor (issue 20 §3).

    CHOREOCAM_AISTPP=../data/aistpp python benchmarks/bench_retarget_aistpp.py [--n 20] [--model PATH ...]

Takes ``--n`` sequences of the AIST++ annotations (the ignore list left out), spread over the ten genres with
basic (``sBM``) and advanced (``sFM``: floor work, spins, fast arms) dances alternating, retargets each with
:func:`choreocam.convert.smpl_retarget.smpl_to_vmd` (legs by FK, by FK with the ankles planted on the SMPL
ankles, by IK, and by IK seeded with the FK pose) onto the built-in mannequin and the
given models (default: ``miku_v2.pmd`` of ``../shared/samples`` when present), plays the VMD back with
:func:`choreocam.convert.mmd_playback.bake_motion` and reports, over all frames of all sequences:

* per bone, the 95th percentile and the maximum of the angle between the played MMD bone and its SMPL bone
  (:func:`choreocam.convert.smpl_retarget.retarget_report`), worst bones first;
* the root and ankle position errors (cm, through the retargeting scale);
* feet: during the frames in which the SMPL ankle is planted (below 5 cm above its lowest point, slower than
  0.2 m/s), the played ankle's mean horizontal speed (cm/s, beside the SMPL ankle's own: the difference is the
  skating the retargeting added) and the fraction of planted frames in which it slides faster than 0.2 m/s;
* floor: the fraction of frames with an ankle more than 1 cm below its rest height (penetration) and the
  deepest (cm).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from choreocam.audio.aistpp import AISTPP_GENRES, parse_aistpp_name  # noqa: E402
from choreocam.convert.mannequin import build_mannequin  # noqa: E402
from choreocam.convert.mmd_playback import bake_motion  # noqa: E402
from choreocam.convert.smpl_retarget import retarget_report, smpl_to_vmd  # noqa: E402
from choreocam.data.aistpp import aistpp_used_sequences, read_aistpp_motion  # noqa: E402
from choreocam.formats.model import read_model  # noqa: E402
from choreocam.geometry.smpl import smpl_forward_kinematics  # noqa: E402

PLANT_HEIGHT_M = 0.05
PLANT_SPEED_MS = 0.2
PENETRATION_CM = 1.0


def pick_sequences(root: Path, n: int) -> list[str]:
    """``n`` sequences spread over the genres, basic and advanced dances alternating (deterministic)."""
    names = aistpp_used_sequences(root)
    by_kind: dict[tuple[str, str], list[str]] = {}
    for name in names:
        info = parse_aistpp_name(name)
        by_kind.setdefault((info.genre, name.split("_")[1]), []).append(name)
    picked: list[str] = []
    rounds = 0
    while len(picked) < n and rounds < 50:
        for genre in AISTPP_GENRES:
            for kind in (("sBM", "sFM") if rounds % 2 == 0 else ("sFM", "sBM")):
                pool = by_kind.get((genre, kind), [])
                if len(pool) > rounds // 2 and len(picked) < n:
                    picked.append(pool[(rounds // 2) * 7 % len(pool)])
                    break
        rounds += 1
    return picked


def feet(model, vmd, poses: np.ndarray, trans: np.ndarray, scale: float) -> dict[str, float]:  # noqa: ANN001
    """Skating and floor statistics of the played ankles against the SMPL ankles (both at 30 fps)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        baked = bake_motion(model, vmd, fps=30.0)
    names = baked.bone_names
    sm = np.asarray(smpl_forward_kinematics(poses[::2], trans[::2], add_pelvis_rest=True))  # 30 fps, metres, y-up
    n = min(len(sm), baked.n_frames)
    rest = bake_motion(model, type(vmd).new(), fps=30.0, n_frames=1).positions[0]
    out: dict[str, list[float]] = {"planted_speed_cm_s": [], "smpl_planted_speed_cm_s": [], "slide_fraction": [],
                                   "penetration_fraction": [], "deepest_cm": []}
    for side, smpl_joint in (("左", 7), ("右", 8)):
        b = names.index(side + "足首")
        mmd = baked.positions[:n, b].astype(np.float64) / scale * 100.0  # cm
        src = sm[:n, smpl_joint] * 100.0
        h = src[:, 1] - src[:, 1].min()
        v_src = np.linalg.norm(np.diff(src[:, [0, 2]], axis=0), axis=1) * 30.0 / 100.0  # m/s
        planted = (h[1:] < PLANT_HEIGHT_M * 100) & (h[:-1] < PLANT_HEIGHT_M * 100) & (v_src < PLANT_SPEED_MS)
        v_mmd = np.linalg.norm(np.diff(mmd[:, [0, 2]], axis=0), axis=1) * 30.0  # cm/s
        if planted.any():
            out["planted_speed_cm_s"].append(float(v_mmd[planted].mean()))
            out["smpl_planted_speed_cm_s"].append(float(v_src[planted].mean()) * 100.0)
            out["slide_fraction"].append(float((v_mmd[planted] > PLANT_SPEED_MS * 100).mean()))
        below = rest[b, 1] / scale * 100.0 - mmd[:, 1]
        out["penetration_fraction"].append(float((below > PENETRATION_CM).mean()))
        out["deepest_cm"].append(float(max(0.0, below.max())))
    return {k: (float(np.mean(v)) if k != "deepest_cm" else float(np.max(v))) for k, v in out.items() if v}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--aistpp", default=os.environ.get("CHOREOCAM_AISTPP"), help="AIST++ annotation folder")
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--model", action="append", default=None, help="PMX/PMD models (repeat)")
    ap.add_argument("--worst", type=int, default=8, help="bones shown per model and leg mode")
    ap.add_argument("--legs", nargs="+", default=["fk", "planted", "ik", "ik+seed"],
                    help="leg modes (fk, planted, ik; ik+seed: ik seeded with the FK pose)")
    args = ap.parse_args()
    if not args.aistpp:
        sys.exit("give --aistpp or set CHOREOCAM_AISTPP")
    root = Path(args.aistpp)
    paths = args.model
    if paths is None:
        miku = ROOT.parent / "shared" / "samples" / "mmd" / "models" / "default" / "miku_v2.pmd"
        paths = [str(miku)] if miku.is_file() else []
    models = [("mannequin", build_mannequin())] + [(Path(p).name, read_model(p)) for p in paths]
    names = pick_sequences(root, args.n)
    motions = {n: read_aistpp_motion(root / "motions" / f"{n}.pkl") for n in names}
    minutes = sum(m.n_frames for m in motions.values()) / 60.0 / 60.0
    print(f"{len(names)} AIST++ sequences ({minutes:.1f} min, "
          f"{sum('_sFM_' in n for n in names)} advanced): {', '.join(names)}\n")
    print("| model | legs | bones | p95 angle (°) | worst max angle (°) | root err (cm) | ankle err p95 (cm) | "
          "planted ankle speed (cm/s; SMPL's) | slides | below floor | deepest (cm) | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    worst_tables = []
    for label, model in models:
        for mode in args.legs:
            legs, seed_ik = mode.split("+")[0], mode.endswith("+seed")
            t0 = time.perf_counter()
            cos, bones, root_err, ankle_err, foot = [], None, [], [], []
            for name in names:
                m = motions[name]
                frames = (m.poses, m.translation)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    rep = retarget_report(frames, fps=60.0, model=model, legs=legs, seed_ik=seed_ik)
                    vmd = smpl_to_vmd(frames, fps=60.0, model=model, legs=legs, seed_ik=seed_ik)
                bones = rep.bones
                cos.append(rep.cosine)
                root_err.append(rep.root_error / rep.scale * 100.0)
                ankle_err.append(rep.ankle_error / rep.scale * 100.0)
                foot.append(feet(model, vmd, m.poses, m.translation, rep.scale))
            c = np.concatenate(cos, axis=0)
            ang = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
            p95 = np.percentile(ang, 95, axis=0)
            mx = ang.max(axis=0)
            f = {k: float(np.mean([d[k] for d in foot if k in d])) for k in foot[0]}
            deepest = max(d["deepest_cm"] for d in foot)
            print(f"| {label} | {mode} | {len(bones)} | {np.median(p95):.1f} (median bone) | {mx.max():.1f} "
                  f"({bones[int(mx.argmax())]}) | {np.percentile(np.concatenate(root_err), 95):.2f} | "
                  f"{np.nanpercentile(np.concatenate(ankle_err), 95):.2f} | {f['planted_speed_cm_s']:.1f} "
                  f"({f['smpl_planted_speed_cm_s']:.1f}) | "
                  f"{100 * f['slide_fraction']:.1f} % | {100 * f['penetration_fraction']:.1f} % | {deepest:.1f} | "
                  f"{time.perf_counter() - t0:.0f} |")
            order = np.argsort(-p95)[: args.worst]
            worst_tables.append((label, mode, [(bones[k], p95[k], mx[k]) for k in order]))
    for label, legs, rows in worst_tables:
        print(f"\n{label}, legs {legs}: worst bones (p95 / max angle, °): "
              + ", ".join(f"{b} {a:.1f}/{m:.1f}" for b, a, m in rows))


if __name__ == "__main__":
    main()
