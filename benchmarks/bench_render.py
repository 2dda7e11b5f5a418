"""Preview rendering speed: frames per second at 640×360 on this machine's CPU (Mesa llvmpipe). Prints a table.

    python benchmarks/bench_render.py [--frames 300]

Rows: the built-in mannequin (3.7 k triangles) and, when ``../shared/samples`` is present (or
$CHOREOCAM_SAMPLES), ``miku_v2.pmd`` (23 k triangles), both dancing WAVEFILE (a generated dance on
the mannequin without samples), seen through the WAVEFILE camera (a generated orbit without):

* ``draw``: rendering and reading back frames only;
* ``shot mp4``: the whole preview — draw, H.264 encode (x264 veryfast) and music mux — shot view;
* ``both mp4``: the same with the overview panel beside the shot (1280×360).

Baking the motion is timed separately (it is done once per preview). Targets: ≥ 30 fps for the
mannequin and ≥ 10 fps for miku_v2 (``shot mp4``), so a 3-minute preview renders in a few minutes.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_playback import generated_dance  # noqa: E402 - sibling benchmark: the same synthetic dance

from choreocam.convert.mannequin import build_mannequin  # noqa: E402
from choreocam.convert.mmd_playback import bake_motion  # noqa: E402
from choreocam.formats.model import read_model  # noqa: E402
from choreocam.formats.vmd import (  # noqa: E402
    CAMERA_KEY_DTYPE,
    LINEAR_CURVE,
    VmdMotion,
    encode_camera_curves,
    read_vmd,
    write_vmd,
)
from choreocam.render.assets import MeshAsset  # noqa: E402
from choreocam.render.gl import Renderer  # noqa: E402
from choreocam.render.preview import (  # noqa: E402
    Dancer,
    RenderOptions,
    _shot_view,
    load_camera,
    render_preview,
)
from choreocam.render.video import AudioTrack  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = Path(os.environ.get("CHOREOCAM_SAMPLES", ROOT.parent / "shared" / "samples"))
WAVE = SAMPLES / "mmd" / "wavefile"


def orbit_camera(path: Path, frames: int) -> Path:
    keys = np.zeros(3, CAMERA_KEY_DTYPE)
    keys["frame"] = [0, frames // 2, frames]
    keys["distance"] = [-35, -25, -40]
    keys["target"] = [[0, 10, 0], [0, 12, 0], [0, 9, 0]]
    keys["rotation"] = [[0.1, 0, 0], [0.2, 1.5, 0], [0.05, 3.0, 0]]
    keys["fov"] = [30, 25, 35]
    keys["interpolation"] = encode_camera_curves(np.tile(np.array(LINEAR_CURVE, np.uint8), (3, 6, 1)))
    m = VmdMotion.new_camera()
    m.cameras = keys
    write_vmd(m, path)
    return path


def tone(path: Path, seconds: float) -> Path:
    import soundfile

    t = np.arange(int(seconds * 22050)) / 22050
    soundfile.write(str(path), (0.1 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), 22050)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="frames per timed render (default 300 = 10 s)")
    args = parser.parse_args()
    n = args.frames
    tmp = Path(tempfile.mkdtemp(prefix="bench_render."))
    have = WAVE.is_dir()
    motion = read_vmd(WAVE / "wavefile_v2.vmd") if have else generated_dance(60.0)
    camera = WAVE / "wavefile_camera.vmd" if have else orbit_camera(tmp / "cam.vmd", 1800)
    music = AudioTrack(WAVE / "wavefile_short.mp3", offset=160 / 30) if have else AudioTrack(tone(tmp / "t.wav", 60))
    models = [("mannequin", build_mannequin())]
    if have:
        models.append(("miku_v2.pmd", read_model(SAMPLES / "mmd" / "models" / "default" / "miku_v2.pmd")))
    start = 20.0
    shot = load_camera(camera)
    rows = []
    for name, model in models:
        t0 = time.perf_counter()
        baked = bake_motion(model, motion)
        bake_s = time.perf_counter() - t0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            asset = MeshAsset.from_model(model)
        dancer = Dancer(asset=asset, fps=baked.fps, points=baked.positions, world=baked.world, name=name)
        first = int(start * dancer.fps)
        with Renderer(640, 360, asset) as r:
            r.render(dancer.pose(first), [_shot_view(shot, first, 16 / 9)])
            t0 = time.perf_counter()
            for f in range(first, first + n):
                r.render(dancer.pose(f), [_shot_view(shot, f, 16 / 9)])
            draw = n / (time.perf_counter() - t0)
        fps = {}
        for view in ("shot", "both"):
            res = render_preview(dancer, tmp / f"{view}.mp4", shot=shot, music=music,
                                 options=RenderOptions(view=view, start=start, duration=n / dancer.fps))
            fps[view] = res.render_fps
        rows.append((name, asset.n_triangles, baked.n_frames, bake_s, draw, fps["shot"], fps["both"]))
    cpu = platform.processor() or platform.machine()
    print(f"# preview rendering, {n} frames at 640x360 (both: 1280x360); {cpu}, {os.cpu_count()} CPUs; "
          f"dance: {'WAVEFILE' if have else 'generated'}")
    print(f"{'model':<14}{'triangles':>10}{'bake (frames, s)':>20}{'draw fps':>10}{'shot mp4 fps':>14}"
          f"{'both mp4 fps':>14}{'3-min preview':>15}")
    for name, tris, frames, bake_s, draw, shot_fps, both_fps in rows:
        print(f"{name:<14}{tris:>10}{frames:>11} {bake_s:>7.2f} s{draw:>10.1f}{shot_fps:>14.1f}{both_fps:>14.1f}"
              f"{5400 / shot_fps:>13.0f} s")


if __name__ == "__main__":
    main()
