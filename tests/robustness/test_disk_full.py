"""A full disk (issue 19 §1.6, §2), reproduced with RLIMIT_FSIZE: every command that writes fails with one line
naming its output and leaves nothing behind (no output, no temporary file)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.robustness.conftest import one_line_error, run_cli


def _commands(i, out: Path) -> dict[str, list[str]]:  # noqa: ANN001
    o, song, dance, camera = str(out), str(i.song), str(i.dance), str(i.camera)
    return {
        "vmd dump": ["vmd", "dump", dance, "-o", o + ".json"],
        "vmd build": ["vmd", "build", str(i.json), "-o", o + ".vmd"],
        "camera sample": ["camera", "sample", camera, "-o", o + ".npz"],
        "motion bake": ["motion", "bake", "--motion", dance, "-o", o + ".npz"],
        "model mannequin": ["model", "mannequin", "-o", o + ".pmx"],
        "music features": ["music", "features", song, "-o", o + ".npy"],
        "music generate": ["music", "generate", "-o", o + ".wav", "--seconds", "3"],
        "film": ["film", song, "--dance", dance, "-o", o, "--no-render", "--quiet"],
        "demo": ["demo", "-o", o, "--no-render", "--quiet", "--seconds", "3"],
        "render": ["render", "--motion", dance, "-o", o + ".mp4", "--quiet", "--size", "320x180"],
        "storyboard": ["storyboard", "--motion", dance, "-o", o + ".png"],
    }


FAST = ["vmd build", "music generate", "film"]


def _check(inputs, tmp_path: Path, command: str) -> None:  # noqa: ANN001
    if command in ("render", "storyboard"):
        from choreocam.render.gl import gl_available

        if not gl_available()[0]:
            pytest.skip("no OpenGL")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    args = _commands(inputs, out_dir / "x")[command]
    r = run_cli(args, fsize=4096)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    line = one_line_error(r.stderr)
    assert str(out_dir) in line, line
    assert any(w in line for w in ("file too large", "no space", "ffmpeg failed", "cannot write")), line
    assert list(out_dir.iterdir()) == [], sorted(p.name for p in out_dir.iterdir())


@pytest.mark.parametrize("command", FAST)
def test_full_disk_fast(inputs, tmp_path, command):
    _check(inputs, tmp_path, command)


@pytest.mark.slow
@pytest.mark.parametrize("command", ["vmd dump", "camera sample", "motion bake", "model mannequin", "music features",
                                     "demo", "render", "storyboard"])
def test_full_disk_every_command(inputs, tmp_path, command):
    _check(inputs, tmp_path, command)
