"""Generated argument fuzzing of every command (issue 19 §2): types, ranges, NaN, huge values, under a memory cap.

Every case must end as the command line promises: exit code 0, or 2 with exactly one ``choreocam: error:`` line and
no traceback, within its time. The default run draws a seeded sample of the cases; ``-m slow`` runs them all.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest

VALUES = ["nan", "inf", "-inf", "-1", "0", "1e9", "1e308", "-1e308", "abc", "", "0.5", "3", "2147483648"]
SIZES = ["0x0", "1x1", "17x9", "100000x100000", "axb", "64x36", "-64x36", "nanxnan"]
WORDS = ["", "zzz", "../x", "mmd", "none", "\u00e9\u00e8"]


def _specs(i, tmp: Path) -> list[tuple[str, list[str], dict[str, list[str]]]]:  # noqa: ANN001
    """(command, valid arguments, {option: values to try})."""
    song, dance, camera = str(i.song), str(i.dance), str(i.camera)
    return [
        ("camera sample", ["camera", "sample", camera, "-o", "{out}.npz"],
         {"--fps": VALUES, "--interpolation": WORDS, "--convention": WORDS}),
        ("motion bake", ["motion", "bake", "--motion", dance, "-o", "{out}.npz"], {"--fps": VALUES}),
        ("music features", ["music", "features", song, "-o", "{out}.npy"],
         {"--fps": VALUES, "--start-bpm": VALUES, "--kind": WORDS}),
        ("music beats", ["music", "beats", song, "-o", "{out}.json"], {"--fps": VALUES, "--start-bpm": VALUES}),
        ("music generate", ["music", "generate", "-o", "{out}.wav", "--seconds", "2"],
         {"--seconds": VALUES, "--bpm": VALUES, "--seed": VALUES, "--style": WORDS}),
        ("camera generate", ["camera", "generate", "--music", song, "--motion", dance, "-o", "{out}.vmd"],
         {"--music-offset": VALUES, "--seed": VALUES, "--shots-per-minute": VALUES, "--intensity": VALUES,
          "--shot-mix": ["full=nan", "full=-1", "long=1e308", "x=1", "full", ""], "--steps": VALUES,
          "--director": WORDS}),
        ("film", ["film", song, "--dance", dance, "-o", "{out}", "--no-render", "--quiet"],
         {"--music-offset": VALUES, "--seed": VALUES, "--shots-per-minute": VALUES, "--intensity": VALUES,
          "--size": SIZES, "--camera": WORDS}),
        ("demo", ["demo", "-o", "{out}", "--no-render", "--quiet", "--seconds", "3"],
         {"--seconds": VALUES, "--bpm": VALUES, "--style": WORDS, "--seed": VALUES}),
        ("render", ["render", "--motion", dance, "--camera", camera, "--music", song, "-o", "{out}.mp4", "--quiet",
                    "--size", "64x36", "--duration", "1"],
         {"--music-offset": VALUES, "--size": SIZES, "--start": VALUES, "--duration": VALUES, "--msaa": VALUES,
          "--view": WORDS, "--style": WORDS}),
        ("storyboard", ["storyboard", "--motion", dance, "--camera", camera, "-o", "{out}.png", "--size", "64x36"],
         {"--size": SIZES, "--start": VALUES, "--duration": VALUES, "--columns": VALUES}),
        ("dance generate", ["dance", "generate", "--music", song, "--checkpoint", str(tmp / "no-run"), "-o",
                            "{out}.vmd"], {"--seconds": VALUES, "--steps": VALUES, "--guidance": VALUES}),
        ("genre predict", ["genre", "predict", song, "--checkpoint", str(tmp / "no-run")], {}),
        ("data synth", ["data", "synth", "--layout", "aistpp", "--preset", "tiny", "-o", "{out}", "--quiet"],
         {"--minutes": VALUES, "--layout": WORDS, "--preset": WORDS}),
        ("eval dance", ["eval", "dance", "--gt", str(tmp / "no-gt"), "--pred", str(tmp), "-o", "{out}"],
         {"--protocol": WORDS, "--beats": WORDS}),
        ("vmd dump", ["vmd", "dump", dance, "-o", "{out}.json"], {}),
        ("inspect", ["inspect", dance], {}),
    ]


def _cases(i, tmp: Path) -> list[tuple[str, list[str]]]:  # noqa: ANN001
    cases = []
    for name, base, options in _specs(i, tmp):
        for opt, values in options.items():
            for value in values:
                cases.append((f"{name} {opt} {value!r}", base, opt, value))
        cases.append((f"{name} (valid)", base, None, None))
    out = []
    for n, (label, base, opt, value) in enumerate(cases):
        args = [a.replace("{out}", str(tmp / f"case{n}")) for a in base]
        if opt is not None:
            if opt in args:  # replace the given value
                args[args.index(opt) + 1] = value
            else:
                args += [opt, value]
        out.append((label, args))
    return out


def _run(cases: list[tuple[str, list[str]]], tmp: Path, timeout: int = 120) -> list[dict]:
    job = json.dumps({"memory": 6 << 30, "timeout": timeout, "cases": cases})
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-m", "tests.robustness.fuzz_child"], input=job, capture_output=True,
                       text=True, cwd=Path(__file__).resolve().parents[2], env=env, check=False,
                       timeout=timeout * len(cases) + 60)
    results = [json.loads(line) for line in r.stdout.splitlines() if line.startswith("{")]
    assert len(results) == len(cases), f"the fuzz child died (exit {r.returncode}): {r.stderr[-3000:]}"
    return results


def _check(results: list[dict]) -> None:
    bad = []
    for res in results:
        code, err = res["code"], res["stderr"]
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("choreocam: warning:")]
        if code not in (0, 2) or "Traceback" in err:
            bad.append(f"{res['name']}: exit {code}: {err[-300:]}")
        elif code == 2 and not (len(lines) == 1 and lines[0].startswith("choreocam: error: ")):
            bad.append(f"{res['name']}: not one error line: {lines[-3:]}")
    counts = {c: sum(1 for r in results if r["code"] == c) for c in {r["code"] for r in results}}
    print(f"\n{len(results)} fuzz cases: {counts}; slowest "
          f"{max(results, key=lambda r: r['seconds'])['name']} ({max(r['seconds'] for r in results):.1f} s)")
    assert not bad, "\n".join(bad)


def test_fuzz_sample(inputs, tmp_path):
    if not _gl_ok():
        pytest.skip("no OpenGL: the render cases need it")
    cases = _cases(inputs, tmp_path)
    sample = random.Random(19).sample(cases, 45)
    _check(_run(sample, tmp_path))


@pytest.mark.slow
def test_fuzz_every_case(inputs, tmp_path):
    if not _gl_ok():
        pytest.skip("no OpenGL: the render cases need it")
    _check(_run(_cases(inputs, tmp_path), tmp_path))


def _gl_ok() -> bool:
    from choreocam.render.gl import gl_available

    ok, _ = gl_available()
    return ok or bool(os.environ.get("CI"))
