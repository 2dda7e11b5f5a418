"""The browser player's load time and frame rate in headless Chromium on this machine (software WebGL).

Default: the real WAVEFILE dance and camera on miku_v2.pmd with the song, from ../shared/samples (internal
testing only; nothing is copied). Prints a table (physics on and off) and writes screenshots to
benchmarks/out/player/.

    python benchmarks/bench_player.py [--seconds 10] [--size 1280x720] [--model M --motion D --camera C --music S
                                      --music-offset 160]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT))

from tests.render.browser import browser_page, serving  # noqa: E402

SAMPLES = ROOT.parent / "shared" / "samples" / "mmd"


def measure(files: dict, *, physics: bool, seconds: float, size: tuple[int, int], shots: Path | None) -> dict:
    t = time.perf_counter()
    with serving(None, **files) as url, \
            browser_page(url, width=size[0], height=size[1] + 76, query="" if physics else "?physics=0",
                         timeout_s=300) as (page, _):
        load_s = time.perf_counter() - t
        hook = "window.choreocamPlayer"
        page_ms = page.evaluate(f"{hook}.loadMs")
        start = 1400  # WAVEFILE: well into the dance
        page.evaluate(f"f => {hook}.seek(f)", start)
        if shots is not None:
            page.screenshot(path=str(shots / f"frame{start}_{'physics' if physics else 'rigid'}.png"))
        page.evaluate(f"{hook}.play()")
        time.sleep(1.0)  # physics settles after the seek
        r0, f0, w0 = page.evaluate(f"[{hook}.renders(), {hook}.frame(), performance.now()]")
        time.sleep(seconds)
        r1, f1, w1 = page.evaluate(f"[{hook}.renders(), {hook}.frame(), performance.now()]")
        if shots is not None:
            page.screenshot(path=str(shots / f"playing_{'physics' if physics else 'rigid'}.png"))
            page.evaluate(f"{hook}.pause()")
            page.evaluate(f"{hook}.setView('orbit')")
            page.evaluate(f"{hook}.settle()")
            page.screenshot(path=str(shots / f"orbit_{'physics' if physics else 'rigid'}.png"))
        dt = (w1 - w0) / 1000
        return {"load_s": load_s, "page_load_s": page_ms / 1000, "fps": (r1 - r0) / dt,
                "motion_rate": (f1 - f0) / 30 / dt}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=SAMPLES / "models" / "default" / "miku_v2.pmd")
    ap.add_argument("--motion", type=Path, default=SAMPLES / "wavefile" / "wavefile_v2.vmd")
    ap.add_argument("--camera", type=Path, default=SAMPLES / "wavefile" / "wavefile_camera.vmd")
    ap.add_argument("--music", type=Path, default=SAMPLES / "wavefile" / "wavefile_short.mp3")
    ap.add_argument("--music-offset", type=int, default=160)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--size", default="1280x720")
    args = ap.parse_args()
    for p in (args.model, args.motion, args.camera, args.music):
        if not p.is_file():
            sys.exit(f"{p}: missing (the default files are ../shared/samples; give --model/--motion/...)")
    size = tuple(int(v) for v in args.size.split("x"))
    shots = ROOT / "benchmarks" / "out" / "player"
    shots.mkdir(parents=True, exist_ok=True)
    files = {"model": args.model, "motion": args.motion, "camera": args.camera, "music": args.music,
             "music_offset": args.music_offset}
    print(f"{args.model.name} + {args.motion.name} + {args.camera.name} + {args.music.name}, canvas "
          f"{size[0]}x{size[1]}, headless Chromium, SwiftShader WebGL 2, {args.seconds:g} s of playing")
    print("| physics | load (s, page open → ready) | page's own load (s) | frames per second | motion speed |")
    print("|---|---|---|---|---|")
    for physics in (True, False):
        r = measure(files, physics=physics, seconds=args.seconds, size=size, shots=shots)
        print(f"| {'on' if physics else 'off'} | {r['load_s']:.2f} | {r['page_load_s']:.2f} | {r['fps']:.1f} | "
              f"{r['motion_rate']:.2f}× |")
    print(f"screenshots: {shots}")


if __name__ == "__main__":
    main()
