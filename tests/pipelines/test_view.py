"""The browser player's manifest (viewer.json), what a folder or files resolve to, and ``choreocam view``'s server
(no browser: tests/render/test_player_browser.py drives the page)."""

from __future__ import annotations

import json
import shutil
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from choreocam.cli.main import main
from choreocam.core.errors import ConfigError, UsageError
from choreocam.pipelines.view import (
    VIEWER_FILE,
    bundle_dir,
    camera_cut_frames,
    plan_view,
    viewer_manifest,
    write_viewer_manifest,
)
from tests.render.browser import serving

PLAYER_LIMIT = 6_000_000


@pytest.fixture(scope="module")
def film_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("view")
    song = d / "song.wav"
    assert main(["music", "generate", "-o", str(song), "--seconds", "5", "--bpm", "120", "--seed", "1"]) == 0
    out = d / "film"
    assert main(["film", str(song), "--no-render", "--quiet", "--dancer", "procedural", "--music-offset", "12",
                 "-o", str(out)]) == 0
    return out


def test_film_writes_a_viewer_manifest_the_page_can_use(film_out: Path) -> None:
    doc = json.loads((film_out / VIEWER_FILE).read_text())
    song = film_out.parent / "song.wav"
    assert doc == {"format": "choreocam-viewer", "version": 1, "fps": 30, "frames": doc["frames"],
                   "title": "song.wav", "model": "model.pmx", "motion": "dance.vmd", "camera": "camera.vmd",
                   "music": str(song.resolve()), "music_offset_frames": 12, "shots": "shots.json",
                   "report": "report.json"}
    assert doc["frames"] == json.loads((film_out / "report.json").read_text())["dance"]["frames"]
    plan = plan_view(film_out)
    page = plan.page_manifest()
    assert page["model"] == "/files/model.pmx" and page["motion"] == "/files/dance.vmd"
    assert page["camera"] == "/files/camera.vmd" and page["music"] == "/ext/music/song.wav"
    assert plan.mounts == {"music": song.resolve()} and page["music_offset_frames"] == 12
    shots = json.loads((film_out / "shots.json").read_text())["shots"]
    assert [s["start"] for s in page["shots"]] == [round(s["start"] * 30) for s in shots]
    assert [s.get("size") for s in page["shots"]] == [s.get("size") for s in shots]
    assert page["cuts"] == json.loads((film_out / "report.json").read_text())["camera"]["cut_frames"]
    json.dumps(page)


def test_viewer_manifest_stores_paths_inside_relative_and_outside_absolute(tmp_path: Path) -> None:
    (tmp_path / "sub").mkdir()
    doc = viewer_manifest(tmp_path, frames=10, model=tmp_path / "sub" / "m.pmx", music="/elsewhere/s.wav",
                          title="t")
    assert doc["model"] == "sub/m.pmx" and doc["music"] == "/elsewhere/s.wav" and doc["camera"] is None
    path = write_viewer_manifest(tmp_path, frames=10, motion=tmp_path / "d.vmd")
    assert json.loads(path.read_text())["motion"] == "d.vmd" and not list(tmp_path.glob("*.tmp"))


def test_explicit_files_mount_their_folders_and_a_missing_model_is_the_mannequin(film_out: Path,
                                                                                 tmp_path: Path) -> None:
    elsewhere = tmp_path / "mine"
    elsewhere.mkdir()
    shutil.copy(film_out / "model.pmx", elsewhere / "my model.pmx")
    plan = plan_view(model=elsewhere / "my model.pmx", camera=film_out / "camera.vmd")
    assert plan.root is None and plan.urls["model"] == "/ext/model/my%20model.pmx"
    assert plan.mounts == {"model": elsewhere.resolve(), "camera": (film_out / "camera.vmd").resolve()}
    assert plan.cuts == camera_cut_frames(__import__("choreocam.formats.vmd", fromlist=["x"])
                                          .read_vmd(film_out / "camera.vmd").cameras)
    plan = plan_view(motion=film_out / "dance.vmd")
    mannequin = plan.files["model"]
    assert mannequin is not None and mannequin.is_file() and plan.urls["model"].endswith("/mannequin.pmx")
    plan.close()
    assert not mannequin.exists()


def test_a_folder_of_user_files_is_classified_by_content(film_out: Path, tmp_path: Path) -> None:
    for name, new in (("model.pmx", "miku.pmx"), ("dance.vmd", "a.vmd"), ("camera.vmd", "b.vmd")):
        shutil.copy(film_out / name, tmp_path / new)
    shutil.copy(film_out.parent / "song.wav", tmp_path / "track.wav")
    plan = plan_view(tmp_path)
    assert {k: (v.name if v else None) for k, v in plan.files.items()} == {
        "model": "miku.pmx", "motion": "a.vmd", "camera": "b.vmd", "music": "track.wav", "shots": None,
        "report": None}
    assert plan.urls["music"] == "/files/track.wav" and plan.mounts == {}
    shutil.copy(film_out / "dance.vmd", tmp_path / "c.vmd")
    with pytest.raises(UsageError, match=r"2 motion files \(a.vmd, c.vmd\): name one with --motion"):
        plan_view(tmp_path)
    plan = plan_view(tmp_path, motion=tmp_path / "c.vmd", camera=tmp_path / "b.vmd")  # explicit files win
    assert plan.files["motion"].name == "c.vmd"


@pytest.mark.parametrize(("edit", "message"), [
    ({"format": "other"}, "not a choreocam viewer manifest"),
    ({"version": 2}, "'version' 2 is not supported"),
    ({"fps": 60}, "'fps' must be 30"),
    ({"frames": -1}, "'frames' must be an integer >= 0"),
    ({"camera": 3}, "'camera' must be a path"),
    ({"camera": "../camera.vmd"}, "must stay inside the folder"),
    ({"camera": "gone.vmd"}, "'camera' names .*gone.vmd, which does not exist"),
])
def test_a_bad_viewer_manifest_names_the_field(film_out: Path, tmp_path: Path, edit: dict, message: str) -> None:
    folder = tmp_path / "f"
    shutil.copytree(film_out, folder)
    doc = json.loads((folder / VIEWER_FILE).read_text())
    (folder / VIEWER_FILE).write_text(json.dumps({**doc, **edit}))
    with pytest.raises((ConfigError, UsageError), match=message):
        plan_view(folder)


def test_nothing_to_play_and_wrong_files_are_refused(film_out: Path, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="nothing to play"):
        plan_view(tmp_path)
    with pytest.raises(UsageError, match="not a camera VMD"):
        plan_view(camera=film_out / "dance.vmd")
    with pytest.raises(UsageError, match="not a dance VMD"):
        plan_view(motion=film_out / "camera.vmd")
    with pytest.raises(UsageError, match="expected a .pmx or .pmd model"):
        plan_view(motion=film_out / "dance.vmd", model=film_out / "report.json")
    with pytest.raises(UsageError, match="not a folder"):
        plan_view(tmp_path / "missing")


def test_camera_cut_frames_known_answer() -> None:
    keys = np.zeros(6, dtype=[("frame", "<u4")])
    keys["frame"] = [0, 30, 31, 90, 91, 200]
    assert camera_cut_frames(keys) == [31, 91]


def test_the_shipped_bundle_is_complete_small_and_licensed() -> None:
    folder = bundle_dir()
    names = {p.name for p in folder.iterdir()}
    assert {"index.html", "player.js", "player.css", "index_bg.wasm", "NOTICES.txt"} <= names
    assert sum(p.stat().st_size for p in folder.iterdir()) <= PLAYER_LIMIT
    notices = (folder / "NOTICES.txt").read_text()
    assert "babylon-mmd 1.3.0 — MIT" in notices and "@babylonjs/core 9.15.0 — Apache-2.0" in notices
    assert "Permission is hereby granted" in notices and "Apache License" in notices
    assert "Bullet Continuous Collision Detection and Physics Library" in notices  # compiled into the wasm
    html = (folder / "index.html").read_text()
    assert 'src="/player/player.js"' in html and "http" not in html
    lock = json.loads((Path(__file__).resolve().parents[2] / "web/player/package-lock.json").read_text())
    assert lock["packages"]["node_modules/babylon-mmd"]["version"] == "1.3.0"


def _get(url: str, headers: dict | None = None) -> tuple[int, bytes, dict]:
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as r:
            return r.status, r.read(), dict(r.headers)
    except urllib.error.HTTPError as err:
        return err.code, b"", dict(err.headers)


def test_view_serves_the_page_manifest_folder_and_mounts_only(film_out: Path) -> None:
    song = film_out.parent / "song.wav"
    with serving(film_out) as url:
        status, body, _ = _get(url)
        assert status == 200 and b"/player/player.js" in body
        status, body, headers = _get(url + "manifest.json")
        assert status == 200 and headers["Content-Type"] == "application/json"
        assert json.loads(body)["music"] == "/ext/music/song.wav"
        status, body, headers = _get(url + "ext/music/song.wav", {"Range": "bytes=100-199"})
        assert status == 206 and body == song.read_bytes()[100:200]
        assert headers["Content-Range"] == f"bytes 100-199/{song.stat().st_size}"
        for bad in ("ext/music/other.wav", "ext/music/../film/report.json", "ext/nope/song.wav",
                    "ext/music/%2e%2e/song.wav", "files/../song.wav"):
            assert _get(url + bad)[0] == 404, bad
        assert _get(url + "files/viewer.json")[0] == 200
        assert _get(url + "player/index_bg.wasm")[2]["Content-Type"] == "application/wasm"


def test_view_command_refuses_bad_input_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["view", str(tmp_path), "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert "nothing to play" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["view", "--motion", str(tmp_path / "none.vmd"), "--no-browser"]) == 2
    assert "none.vmd" in capsys.readouterr().err


def test_view_flags_open_the_player_on_what_was_written(film_out: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    import choreocam.pipelines.view as view

    calls: list[tuple] = []
    monkeypatch.setattr(view, "serve_viewer", lambda folder=None, **kw: calls.append((folder, kw)))
    song = film_out.parent / "song.wav"
    cam = tmp_path / "cam.vmd"
    assert main(["camera", "generate", "--music", str(song), "--motion", str(film_out / "dance.vmd"),
                 "--music-offset", "12", "-o", str(cam), "--view"]) == 0
    folder, kw = calls.pop()
    assert folder is None and kw["camera"] == cam and kw["motion"] == film_out / "dance.vmd"
    assert kw["music"] == song and kw["music_offset"] == 12 and kw["shots"] == tmp_path / "cam.shots.json"
    assert kw["open_browser"] is True
    dance = tmp_path / "dance.vmd"
    assert main(["dance", "generate", "--music", str(song), "--dancer", "procedural", "-o", str(dance),
                 "--view"]) == 0
    folder, kw = calls.pop()
    assert kw["motion"] == dance and kw["music"] == song and kw.get("camera") is None
    assert main(["dance", "generate", "--music", str(song), "--dancer", "procedural", "-o",
                 str(tmp_path / "d.bvh"), "--view"]) == 2
    assert not (tmp_path / "d.bvh").exists()
    out = tmp_path / "film2"
    assert main(["film", str(song), "--no-render", "--quiet", "--dancer", "procedural", "-o", str(out),
                 "--view"]) == 0
    assert calls.pop()[0] == out and (out / VIEWER_FILE).is_file()
    assert main(["view", str(film_out), "--no-browser", "--port", "8123"]) == 0
    folder, kw = calls.pop()
    assert folder == film_out and kw["open_browser"] is False and kw["port"] == 8123


@pytest.mark.parametrize("port", ["-1", "65536", "abc"])
def test_view_refuses_a_bad_port(film_out: Path, port: str, capsys: pytest.CaptureFixture) -> None:
    assert main(["view", str(film_out), "--no-browser", "--port", port]) == 2
    assert "port" in capsys.readouterr().err.lower()


def test_view_serves_until_ctrl_c_and_exits_cleanly(film_out: Path) -> None:
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "import sys; from choreocam.cli.main import main; "
                             "sys.exit(main())", "view", str(film_out), "--no-browser"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("choreocam player at http://127.0.0.1:"), line
        url = line.split(" at ")[1].split()[0]
        assert _get(url + "manifest.json")[0] == 200
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert out.strip() == "stopped" and err == ""
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url + "manifest.json", timeout=2)  # the port is released
