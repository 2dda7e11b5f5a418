"""The browser player's playback against choreocam's own, on real files: a table of the worst differences.

For each (camera VMD, dance VMD, model) it serves the files as ``choreocam view`` does, loads the page in headless
Chromium with physics off, seeks to every STEP-th frame and to both sides of every cut, and compares the
camera's eye, direction and field of view with ``choreocam camera sample`` and every bone's world position with
``choreocam motion bake``. Default: WAVEFILE on miku_v2.pmd and the four animator pairs of ../shared/samples
on the mannequin (internal testing only; nothing is copied).

    python benchmarks/compare_player_playback.py [--step 10] [--camera C --motion D [--model M]]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

from tests.render.browser import browser_page, serving  # noqa: E402

from choreocam.cli.main import main as cli  # noqa: E402
from choreocam.formats.vmd import read_vmd  # noqa: E402
from choreocam.pipelines.view import camera_cut_frames  # noqa: E402

SAMPLES = ROOT.parent / "shared" / "samples"
FLIP = np.array([1.0, 1.0, -1.0])
#: bones where babylon-mmd and choreocam's playback differ for known reasons (see the sample test)
KNOWN = ("ＩＫ先",)
#: bones that IK solves (legs; hair and necktie chains, which MMD drives by physics): two CCD solvers differ here
IK_CHAINS = ("ひざ", "足首", "つま先", "髪", "ﾈｸﾀｲ")


def compare(camera: Path, motion: Path, model: Path | None, step: int, tmp: Path) -> dict:
    cam_npz, bake_npz = tmp / "camera.npz", tmp / "bake.npz"
    assert cli(["camera", "sample", str(camera), "-o", str(cam_npz), "--force"]) == 0
    bake_args = ["motion", "bake", "--motion", str(motion), "-o", str(bake_npz), "--force"]
    assert cli(bake_args + (["--model", str(model)] if model else [])) == 0
    cam, bake = np.load(cam_npz), np.load(bake_npz)
    names = [str(n) for n in bake["bone_names"]]
    n = min(len(cam["eye"]), len(bake["positions"]))
    cuts = [c for c in camera_cut_frames(read_vmd(camera).cameras) if c < n]
    frames = sorted(set(range(0, n, step)) | {f for c in cuts for f in (c - 1, c)})
    eye = ang = fov = 0.0
    body = legs = 0.0
    files = {"camera": camera, "motion": motion, **({"model": model} if model else {})}
    with serving(None, **files) as url, browser_page(url, width=320, height=240, query="?physics=0") as (page, _):
        page_names = page.evaluate("window.choreocamPlayer.boneNames()")
        index = [page_names.index(b) for b in names]
        for f in frames:
            page.evaluate("f => window.choreocamPlayer.seek(f)", f)
            c = page.evaluate("window.choreocamPlayer.camera()")
            eye = max(eye, float(np.abs(np.array(c["position"]) * FLIP - cam["eye"][f]).max()))
            fwd = np.array(c["forward"]) * FLIP
            ang = max(ang, math.degrees(math.atan2(float(np.linalg.norm(np.cross(fwd, cam["z_axis"][f]))),
                                                   float(np.dot(fwd, cam["z_axis"][f])))))
            fov = max(fov, abs(c["fov"] - float(cam["fov"][f])))
            got = np.array(page.evaluate("window.choreocamPlayer.bonePositions()"))[index] * FLIP
            err = np.abs(got - bake["positions"][f]).max(axis=1)
            for name, e in zip(names, err, strict=True):
                if any(k in name for k in KNOWN):
                    continue
                if any(k in name for k in IK_CHAINS):
                    legs = max(legs, float(e))
                else:
                    body = max(body, float(e))
    return {"frames": len(frames), "cuts": len(cuts), "eye": eye, "dir": ang, "fov": fov, "body": body,
            "legs": legs, "bones": len(names)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--step", type=int, default=10)
    ap.add_argument("--camera", type=Path)
    ap.add_argument("--motion", type=Path)
    ap.add_argument("--model", type=Path)
    args = ap.parse_args()
    if args.camera:
        cases = [(args.camera.parent.name, args.camera, args.motion, args.model)]
    else:
        a = SAMPLES / "animators"
        cases = [("WAVEFILE, miku_v2.pmd", SAMPLES / "mmd/wavefile/wavefile_camera.vmd",
                  SAMPLES / "mmd/wavefile/wavefile_v2.vmd", SAMPLES / "mmd/models/default/miku_v2.pmd")]
        cases += [(f"{d.name}, mannequin", d / "camera.vmd", d / ("miku.vmd" if d.name == "chocolate_disco"
                                                                   else "dance.vmd"), None)
                  for d in sorted(a.iterdir()) if (d / "camera.vmd").is_file()]
    print("| files | frames compared | cuts | camera eye (units) | direction (°) | fov (°) | bones | body bones "
          "(units) | IK chains: legs, hair, tie (units) |")
    print("|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for label, camera, motion, model in cases:
            r = compare(camera, motion, model, args.step, Path(tmp))
            print(f"| {label} | {r['frames']} | {r['cuts']} | {r['eye']:.1e} | {r['dir']:.1e} | {r['fov']:.1e} | "
                  f"{r['bones']} | {r['body']:.1e} | {r['legs']:.3f} |")


if __name__ == "__main__":
    main()
