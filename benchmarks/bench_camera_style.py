"""Camera style of the animators' cameras and of the classical director, measured with camera profiles (issue 22 §1).

    python benchmarks/bench_camera_style.py [--samples ../shared/samples] [--model M.pmd]

For every real piece with a camera (WAVEFILE and the animator pieces; the three-dancer set is profiled on its
first dancer), the animator's camera and the classical director's camera for the same dance (and song, when the
piece has one) are profiled (:func:`choreocam.director.profile.camera_profile`). Prints each profile's headline
numbers, then the leave-one-out table: each animator camera's distance to the pool of the other animators',
and the classical director's and the styled director's (``--style`` = the pool of the other animators, so the piece's
own camera is never seen) distances to that same pool (the goal of issue 22 §2: no larger than the animators'
median). ``--write-style`` writes the pool of every animator camera (the shipped ``animator`` style).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from choreocam.director.profile import pool_profiles, profile_distance  # noqa: E402
from choreocam.pipelines.camera_profile import profile_files  # noqa: E402

#: (name, camera, dance, song or None, music offset in frames), relative to the samples folder.
PIECES = (
    ("wavefile", "mmd/wavefile/wavefile_camera.vmd", "mmd/wavefile/wavefile_v2.vmd", "mmd/wavefile/wavefile_short.mp3",
     160),
    ("chocolate_disco", "animators/chocolate_disco/camera.vmd", "animators/chocolate_disco/miku.vmd",
     "animators/chocolate_disco/disco.ogg", 60),
    ("iris_out", "animators/iris_out/camera.vmd", "animators/iris_out/dance.vmd", "animators/iris_out/song.wav", 0),
    ("classic_reze", "animators/classic_reze/camera.vmd", "animators/classic_reze/dance.vmd", None, 0),
    ("montagem_hikari", "animators/montagem_hikari/camera.vmd", "animators/montagem_hikari/dance.vmd", None, 0),
)


def director_camera(dance: Path, song: Path | None, offset: int, model: Path, out: Path, style: str = "classic"
                    ) -> Path:
    """The director's camera for a dance (with its song; without one, a click track at 120 BPM) in ``style``
    (``classic`` or a profile JSON)."""
    from choreocam.cli.film import camera_generate

    if song is None:
        import soundfile

        from choreocam.formats.vmd import read_vmd

        seconds = (int(read_vmd(dance).bones["frame"].max()) + 1) / 30.0
        sr = 22050
        y = np.zeros(int(seconds * sr), np.float32)
        for t in np.arange(0.25, seconds, 0.5):
            i = int(t * sr)
            y[i:i + 400] += np.hanning(400).astype(np.float32) * 0.8
        song = out.with_suffix(".wav")
        soundfile.write(song, y, sr)
    camera_generate(song, dance, out, model=model, director="classic", music_offset=offset, seed=0, force=True,
                    style=style)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=Path, default=ROOT.parent / "shared" / "samples")
    ap.add_argument("--model", type=Path, default=None, help="default: miku_v2.pmd of the samples")
    ap.add_argument("--write-style", type=Path, help="write the pool of every animator camera here (JSON)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    model = args.model or args.samples / "mmd" / "models" / "default" / "miku_v2.pmd"
    animator, director, styled = {}, {}, {}
    pieces = [p for p in PIECES if (args.samples / p[1]).is_file()]
    with tempfile.TemporaryDirectory() as t:
        for name, cam, dance, song, offset in pieces:
            music = args.samples / song if song else None
            animator[name] = profile_files(args.samples / cam, args.samples / dance, model=model, music=music,
                                           music_offset=offset)[0]
            ours = director_camera(args.samples / dance, music, offset, model, Path(t) / f"{name}.vmd")
            director[name] = profile_files(ours, args.samples / dance, model=model, music=music,
                                           music_offset=offset)[0]
        for name, _, dance, song, offset in pieces:  # the style of the OTHER animators, filming this dance
            music = args.samples / song if song else None
            style = Path(t) / f"style_without_{name}.json"
            style.write_text(json.dumps(pool_profiles([p for k, p in animator.items() if k != name]).to_json()))
            ours = director_camera(args.samples / dance, music, offset, model, Path(t) / f"{name}_styled.vmd",
                                   style=str(style))
            styled[name] = profile_files(ours, args.samples / dance, model=model, music=music,
                                         music_offset=offset)[0]
    if args.write_style is not None:
        pooled = pool_profiles(list(animator.values()))
        pooled.sources = [f"{k} (animator camera)" for k in animator]
        args.write_style.write_text(json.dumps(pooled.to_json(), indent=1, ensure_ascii=False) + "\n")
        print(f"wrote {args.write_style}")
    print("| piece | camera | shots/min | zooms/min | Dutch (roll >= 10°) | low / high angle | back view | "
          "cuts on beat or half beat | dancer missing |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in animator:
        for who, p in (("animator", animator[name]), ("classic", director[name]), ("styled", styled[name])):
            roll, vert, face = p.distribution("roll"), p.distribution("vertical"), p.distribution("facing")
            cut = p.distribution("cut_on")
            on = "-" if cut is None else f"{100 * (1 - cut['off']):.0f} %"
            print(f"| {name} | {who} | {p.shots_per_minute:.1f} | {p.scalar('zooms_per_minute'):.1f} | "
                  f"{100 * (roll['dutch'] + roll['strong']):.0f} % | {100 * vert['low']:.0f} / "
                  f"{100 * vert['high']:.0f} % | {100 * face['back']:.0f} % | {on} | "
                  f"{100 * p.scalar('dancer_missing'):.1f} % |")
    print("\nLeave one out: distance (0..1) to the pool of the OTHER animators' cameras\n")
    print("| piece | animator's camera | classical director | director in the others' style | its dancer missing |")
    print("|---|---|---|---|---|")
    own, ours, sty = [], [], []
    for name in animator:
        rest = pool_profiles([p for k, p in animator.items() if k != name])
        a = profile_distance(animator[name], rest)["total"]
        d = profile_distance(director[name], rest)["total"]
        e = profile_distance(styled[name], rest)["total"]
        own.append(a)
        ours.append(d)
        sty.append(e)
        print(f"| {name} | {a:.3f} | {d:.3f} | {e:.3f} | {100 * styled[name].scalar('dancer_missing'):.2f} % |")
    print(f"| **median** | {np.median(own):.3f} | {np.median(ours):.3f} | {np.median(sty):.3f} | |")
    print("\nPer statistic: median over the pieces of the leave-one-out distance (0..1) to the others' pool\n")
    parts: dict[str, dict[str, list[float]]] = {}
    for name in animator:
        rest = pool_profiles([p for k, p in animator.items() if k != name])
        for who, p in (("animator", animator[name]), ("classic", director[name]), ("styled", styled[name])):
            for stat, v in profile_distance(p, rest).items():
                if stat != "total":
                    parts.setdefault(stat, {}).setdefault(who, []).append(v)
    print("| statistic | animator's camera | classical director | director in the others' style |")
    print("|---|---|---|---|")
    for stat, by in parts.items():
        print(f"| {stat} | " + " | ".join(f"{np.median(by[w]):.3f}" for w in ("animator", "classic", "styled"))
              + " |")


if __name__ == "__main__":
    main()
