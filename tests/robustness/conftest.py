"""Shared inputs of the robustness suite (issue 19): a short generated song, its procedural dance and camera, and a
runner for the command line in a child process under a memory cap (so a regression fails instead of taking the
machine)."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from choreocam.cli.main import main

#: Address-space cap of a child process: far above what any of these cases needs, far below the machine.
MEMORY_CAP = 6 << 30


@dataclass(frozen=True)
class Inputs:
    folder: Path
    song: Path
    dance: Path
    camera: Path
    json: Path


@pytest.fixture(scope="session")
def inputs(tmp_path_factory) -> Inputs:
    root = tmp_path_factory.mktemp("robust-inputs")
    song = root / "song.wav"
    assert main(["music", "generate", "-o", str(song), "--seconds", "6", "--seed", "1"]) == 0
    out = root / "film"
    assert main(["film", str(song), "-o", str(out), "--no-render", "--quiet"]) == 0
    js = root / "dance.json"
    assert main(["vmd", "dump", str(out / "dance.vmd"), "-o", str(js)]) == 0
    return Inputs(folder=root, song=song, dance=out / "dance.vmd", camera=out / "camera.vmd", json=js)


def _limits(memory: int, fsize: int | None):  # noqa: ANN202
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    return apply


def run_cli(args: list[str], *, cwd: Path | None = None, memory: int = MEMORY_CAP, fsize: int | None = None,
            timeout: float = 120.0, env: dict | None = None) -> subprocess.CompletedProcess:
    """``choreocam ARGS`` in a child process with an address-space cap (and optionally a file size cap)."""
    full_env = {**os.environ, "OMP_NUM_THREADS": "1", **(env or {})}
    return subprocess.run([sys.executable, "-m", "choreocam.cli.main", *args], cwd=cwd, capture_output=True,
                          text=True, timeout=timeout, preexec_fn=_limits(memory, fsize), env=full_env, check=False)


def one_line_error(stderr: str) -> str:
    """The stderr of a refused command: exactly one ``choreocam: error:`` line and no traceback."""
    lines = [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith("choreocam: warning:")]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("choreocam: error: "), stderr
    return lines[0]
