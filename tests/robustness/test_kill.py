"""Kill during write (issue 19 §1.5, §2): SIGINT, SIGTERM or SIGKILL at any point leaves every output absent, the
old one, or the complete new one; film's set is moved into place whole; two runs into one folder do not interleave;
ffmpeg dies with its parent."""

from __future__ import annotations

import fcntl
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from choreocam.cli.main import main
from choreocam.core.paths import STAGING_PREFIX
from tests.robustness.conftest import one_line_error


def _start(args: list[str]) -> subprocess.Popen:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-m", "choreocam.cli.main", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def _film_args(inputs, out: Path, *extra: str) -> list[str]:
    return ["film", str(inputs.song), "--dance", str(inputs.dance), "-o", str(out), "--no-render", "--quiet",
            *extra]


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()} if folder.is_dir() else {}


def _complete(folder: Path) -> bool:
    report = folder / "report.json"
    if not report.is_file():
        return False
    names = json.loads(report.read_text())["files"]
    return all((folder / n).is_file() for n in names)


def _staging(out: Path) -> set[Path]:
    return set(out.glob(f"{STAGING_PREFIX}*")) if out.is_dir() else set()


def _wait_until_writing(proc: subprocess.Popen, out: Path, before: set[Path], timeout: float = 120.0) -> None:
    """Wait until ``film`` holds a new staging folder (past the interpreter's start, which a cold install makes
    slow), or has ended."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if _staging(out) - before:
            return
        time.sleep(0.02)


def _kill_and_check(inputs, out: Path, sig: int, delay: float, old: dict[str, bytes]) -> str:  # noqa: ANN001
    before = _staging(out)  # a SIGKILL's leftovers, which the next run sweeps
    proc = _start(_film_args(inputs, out, "--force"))
    _wait_until_writing(proc, out, before)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    now = _snapshot(out)
    assert "Traceback" not in err, err
    # choreocam's own exit codes with their one line; -SIG when the signal came after choreocam had returned
    if proc.returncode in (130, 143):
        assert sig == (signal.SIGINT if proc.returncode == 130 else signal.SIGTERM), (proc.returncode, err)
        assert ("interrupted" if proc.returncode == 130 else "terminated") in err, err
    else:
        assert proc.returncode in (0, -sig), (proc.returncode, err)
    if now == old:
        outcome = "old"
    else:
        assert _complete(out), sorted(now)
        outcome = "complete"
    if sig != signal.SIGKILL:
        assert not (_staging(out) - before), _staging(out)
        if not old:
            assert not out.exists() or _complete(out), "an empty or partial folder was left"
    return outcome


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
def test_a_killed_film_leaves_the_old_set_or_the_new_one(inputs, tmp_path, sig):
    out = tmp_path / "set"
    assert _kill_and_check(inputs, out, sig, 0.5, {}) in ("old", "complete")
    assert main(_film_args(inputs, out)) == 0 or _complete(out)  # a rerun works (cleans a SIGKILL's leftovers)
    assert _complete(out) and not list(out.glob(f"{STAGING_PREFIX}*"))
    old = _snapshot(out)
    assert _kill_and_check(inputs, out, sig, 0.5, old) in ("old", "complete")


@pytest.mark.slow
def test_kills_at_random_points(inputs, tmp_path):
    rng = random.Random(19)
    outcomes: dict[str, int] = {}
    out = tmp_path / "set"
    assert main(_film_args(inputs, out)) == 0
    for _ in range(18):
        sig = rng.choice([signal.SIGINT, signal.SIGTERM, signal.SIGKILL])
        got = _kill_and_check(inputs, out, sig, rng.uniform(0.0, 1.5), _snapshot(out))
        outcomes[got] = outcomes.get(got, 0) + 1
    print(f"\nkill outcomes: {outcomes}")
    assert sum(outcomes.values()) == 18


def test_two_runs_into_one_folder_do_not_interleave(inputs, tmp_path, capsys):
    out = tmp_path / "set"
    out.mkdir()
    fd = os.open(out, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running film holds it
        assert main(_film_args(inputs, out)) == 2
        assert "another choreocam run is writing into this folder" in one_line_error(capsys.readouterr().err)
    finally:
        os.close(fd)
    assert list(out.iterdir()) == []


def test_a_failed_film_leaves_no_new_folder(inputs, tmp_path, capsys):
    out = tmp_path / "set"
    bad = tmp_path / "bad.vmd"
    bad.write_bytes(b"Vocaloid Motion Data 0002\0\0\0\0\0" + b"x" * 30)
    assert main(["film", str(inputs.song), "--dance", str(bad), "-o", str(out), "--no-render", "--quiet"]) == 2
    one_line_error(capsys.readouterr().err)
    assert not out.exists()


def test_a_failing_step_keeps_the_old_set(inputs, tmp_path, monkeypatch):
    out = tmp_path / "set"
    assert main(_film_args(inputs, out)) == 0
    old = _snapshot(out)
    import choreocam.formats.bvh as bvh

    def broken(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise OSError(28, "No space left on device", str(out / "dance.bvh"))

    monkeypatch.setattr(bvh, "write_bvh", broken)
    assert main(_film_args(inputs, out, "--force")) == 2
    assert _snapshot(out) == old and not list(out.glob(f"{STAGING_PREFIX}*"))


@pytest.mark.usefixtures("gl")
def test_ffmpeg_dies_with_a_killed_render(inputs, tmp_path):
    out = tmp_path / "v.mp4"
    proc = _start(["render", "--motion", str(inputs.dance), "-o", str(out), "--quiet", "--size", "320x180"])
    deadline = time.time() + 60
    while time.time() < deadline and not _ffmpeg_writing(tmp_path):
        time.sleep(0.05)
    assert _ffmpeg_writing(tmp_path), "ffmpeg never started"
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.time() + 10
    while time.time() < deadline and _ffmpeg_writing(tmp_path):
        time.sleep(0.05)
    assert not _ffmpeg_writing(tmp_path), "ffmpeg outlived its parent"
    assert not out.exists()


def _ffmpeg_writing(folder: Path) -> bool:
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if cmd and b"ffmpeg" in Path(cmd[0].decode(errors="replace")).name.encode() and any(
                str(folder).encode() in part for part in cmd):
            try:
                state = Path(f"/proc/{pid}/stat").read_text().split()[2]
            except OSError:
                continue
            if state != "Z":
                return True
    return False


def _readable(path: Path) -> bool:
    """Whether ``path`` is a complete file of its kind."""
    import numpy as np

    suffix = path.suffix.lower()
    try:
        if suffix == ".vmd":
            from choreocam.formats.vmd import read_vmd

            read_vmd(path)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                [z[k] for k in z.files]
        elif suffix == ".npy":
            np.load(path, allow_pickle=False)
        elif suffix == ".json":
            json.loads(path.read_text())
        elif suffix == ".pmx":
            from choreocam.formats.model import read_model

            read_model(path)
        elif suffix == ".wav":
            import soundfile

            soundfile.read(path)
        else:
            return path.stat().st_size > 0
    except Exception:  # noqa: BLE001 - anything unreadable is incomplete
        return False
    return True


def _single_output_commands(i, out: Path) -> dict[str, list[str]]:  # noqa: ANN001
    o = str(out)
    return {
        "vmd build": ["vmd", "build", str(i.json), "-o", o + ".vmd"],
        "camera sample": ["camera", "sample", str(i.camera), "-o", o + ".npz", "--fps", "240"],
        "motion bake": ["motion", "bake", "--motion", str(i.dance), "-o", o + ".npz", "--fps", "120"],
        "model mannequin": ["model", "mannequin", "-o", o + ".pmx"],
        "music features": ["music", "features", str(i.song), "-o", o + ".npy"],
        "music beats": ["music", "beats", str(i.song), "-o", o + ".json"],
        "music generate": ["music", "generate", "-o", o + ".wav", "--seconds", "20"],
        "camera generate": ["camera", "generate", "--music", str(i.song), "--motion", str(i.dance), "-o", o + ".vmd"],
    }


def _kill_single(inputs, tmp_path: Path, command: str, sig: int, delay: float, old: bytes | None) -> str:  # noqa: ANN001
    args = _single_output_commands(inputs, tmp_path / "x")[command]
    out = Path(args[args.index("-o") + 1])
    if old is not None:
        out.write_bytes(old)
        args = [*args, "--force"]
    proc = _start(args)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if "Traceback" in err:  # only a Ctrl-C while the interpreter was still importing (before choreocam's handlers)
        assert sig == signal.SIGINT and err.rstrip().endswith("KeyboardInterrupt"), err
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    if sig != signal.SIGKILL:
        assert not leftovers, leftovers
    if not out.exists():
        assert old is None
        return "absent"
    if old is not None and out.read_bytes() == old:
        return "old"
    assert _readable(out), f"{command}: {out} is neither absent, the old file nor complete"
    return "complete"


@pytest.mark.parametrize("command", ["motion bake", "music generate"])
def test_a_killed_command_leaves_no_half_file(inputs, tmp_path, command):
    assert _kill_single(inputs, tmp_path, command, signal.SIGKILL, 1.2, b"old") in ("old", "complete")


@pytest.mark.slow
def test_every_writing_command_killed_at_random_points(inputs, tmp_path):
    rng = random.Random(7)
    outcomes: dict[str, int] = {}
    for command in _single_output_commands(inputs, tmp_path):
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            folder = tmp_path / f"{command.replace(' ', '_')}-{int(sig)}"
            folder.mkdir()
            old = b"old" if rng.random() < 0.5 else None
            got = _kill_single(inputs, folder, command, sig, rng.uniform(0.3, 3.0), old)
            outcomes[got] = outcomes.get(got, 0) + 1
    print(f"\nkill outcomes over {sum(outcomes.values())} runs: {outcomes}")
