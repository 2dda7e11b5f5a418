"""The browser player in headless Chromium (software WebGL): a ``film`` output of the mannequin, played by
babylon-mmd, read back through the page's test hook and compared with choreocam's own playback.

- the camera's eye, direction and field of view against ``choreocam camera sample`` (1e-3 units, 0.05°),
  at in-between frames and on both sides of every cut;
- bones' world positions against ``choreocam motion bake`` with physics off (1e-3 units);
- a screenshot: the dancer's colours where the camera projects the chest, the background beside it;
- the song after seeks: its time and the motion's agree within a frame, the offset honoured;
- nothing is requested from anywhere but the local server.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest

from choreocam.cli.main import main
from tests.render.browser import browser_page, chromium_path, serving

OFFSET = 20  # the song starts at motion frame 20
W, H = 640, 420


@pytest.fixture(scope="module")
def film_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    chromium_path()
    d = tmp_path_factory.mktemp("player")
    song = d / "song.wav"
    assert main(["music", "generate", "-o", str(song), "--seconds", "8", "--bpm", "120", "--seed", "3"]) == 0
    out = d / "film"
    assert main(["film", str(song), "--no-render", "--quiet", "--dancer", "procedural", "--music-offset",
                 str(OFFSET), "--seed", "5", "-o", str(out)]) == 0
    assert main(["camera", "sample", str(out / "camera.vmd"), "-o", str(d / "camera.npz")]) == 0
    assert main(["motion", "bake", "--motion", str(out / "dance.vmd"), "--model", str(out / "model.pmx"),
                 "-o", str(d / "bake.npz")]) == 0
    return out


@pytest.fixture(scope="module")
def page(film_out: Path):
    # with physics (Bullet's wasm loads; the mannequin has no rigid bodies, and the bone test switches it off)
    with serving(film_out) as url, browser_page(url, width=W, height=H) as (pg, requests):
        pg.requests = requests  # type: ignore[attr-defined]
        pg.base_url = url  # type: ignore[attr-defined]
        yield pg


def _flip(v) -> np.ndarray:  # babylon's left-handed frame → choreocam's right-handed one
    a = np.asarray(v, np.float64)
    return a * np.array([1.0, 1.0, -1.0])


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """The angle between two vectors, accurate near 0 (atan2 of the cross and dot products)."""
    return math.degrees(math.atan2(float(np.linalg.norm(np.cross(a, b))), float(np.dot(a, b))))


def _seek(page, frame: int) -> float:
    return page.evaluate("f => window.choreocamPlayer.seek(f)", frame)


def test_camera_matches_camera_sample_across_cuts(page, film_out: Path) -> None:
    ref = np.load(film_out.parent / "camera.npz")
    cuts = json.loads((film_out / "report.json").read_text())["camera"]["cut_frames"]
    assert len(cuts) >= 2
    frames = sorted({f for c in cuts if 0 < c < len(ref["frame"]) for f in (c - 1, c)} | {3, 47, 101, 175})
    worst = {"position": 0.0, "direction": 0.0, "up": 0.0, "fov": 0.0}
    for f in frames:
        assert _seek(page, f) == f
        cam = page.evaluate("window.choreocamPlayer.camera()")
        worst["position"] = max(worst["position"], float(np.abs(_flip(cam["position"]) - ref["eye"][f]).max()))
        worst["direction"] = max(worst["direction"], _angle_deg(_flip(cam["forward"]), ref["z_axis"][f]))
        worst["up"] = max(worst["up"], _angle_deg(_flip(cam["up"]), ref["y_axis"][f]))
        worst["fov"] = max(worst["fov"], abs(cam["fov"] - float(ref["fov"][f])))
    assert worst["position"] < 1e-3 and worst["direction"] < 0.05 and worst["up"] < 0.05 and worst["fov"] < 0.05, \
        worst


def test_bones_match_motion_bake_with_physics_off(page, film_out: Path) -> None:
    ref = np.load(film_out.parent / "bake.npz")
    names = [str(n) for n in ref["bone_names"]]
    page.evaluate("window.choreocamPlayer.setPhysics(false)")
    bones = ["センター", "上半身2", "頭", "左手首", "右手首", "左足首", "右足首", "左ひじ"]
    worst = 0.0
    for f in (0, 37, 90, 151, 230):
        _seek(page, f)
        for b in bones:
            got = page.evaluate("n => window.choreocamPlayer.bone(n)", b)
            assert got is not None, b
            worst = max(worst, float(np.abs(_flip(got) - ref["positions"][f, names.index(b)]).max()))
    assert worst < 1e-3, worst


def _project(ref: dict, f: int, point: np.ndarray, size: tuple[int, int]) -> tuple[float, float]:
    """Pixel of a right-handed world point through the sampled camera (vertical fov, square pixels)."""
    w, h = size
    d = point - ref["eye"][f]
    x, y, z = (float(np.dot(d, ref["x_axis"][f])), float(np.dot(d, ref["y_axis"][f])),
               float(np.dot(d, ref["z_axis"][f])))
    assert z > 0, "the chest is behind the camera"
    t = math.tan(math.radians(float(ref["fov"][f])) / 2)
    return w / 2 + x / (z * t) * (h / 2), h / 2 - y / (z * t) * (h / 2)


def test_screenshot_shows_the_dancer_where_the_chest_projects(page, film_out: Path, tmp_path: Path) -> None:
    from PIL import Image

    cam = np.load(film_out.parent / "camera.npz")
    bake = np.load(film_out.parent / "bake.npz")
    names = [str(n) for n in bake["bone_names"]]
    ref = {k: cam[k] for k in ("eye", "x_axis", "y_axis", "z_axis", "fov")}
    f = 101
    _seek(page, f)
    page.evaluate("window.choreocamPlayer.setView('camera')")
    page.evaluate("window.choreocamPlayer.settle()")
    shot = tmp_path / "frame.png"
    page.locator("#canvas").screenshot(path=str(shot))
    img = np.asarray(Image.open(shot).convert("RGB"), np.float64) / 255
    size = (img.shape[1], img.shape[0])
    chest = (bake["positions"][f, names.index("上半身")] + bake["positions"][f, names.index("首")]) / 2
    u, v = _project(ref, f, chest, size)
    assert 5 <= u < size[0] - 5 and 5 <= v < size[1] - 5, (u, v, size)
    patch = img[int(v) - 2:int(v) + 3, int(u) - 2:int(u) + 3].reshape(-1, 3).mean(0)
    top = np.array([0.25, 0.45, 0.75])  # the mannequin's top: blue, its diffuse colour
    assert patch[2] > patch[0] + 0.15 and patch[2] > 0.3, patch  # blue, lit
    hue = lambda c: np.arctan2(np.sqrt(3) * (c[1] - c[2]), 2 * c[0] - c[1] - c[2])  # noqa: E731
    assert abs(hue(patch) - hue(top)) < 0.35, (patch, top)
    corner = img[3:10, 3:10].reshape(-1, 3).mean(0)  # the backdrop, away from the dancer
    assert np.abs(corner - patch).max() > 0.2, (corner, patch)


def test_song_follows_the_motion_after_seeks(page) -> None:
    assert page.evaluate("window.choreocamPlayer.musicOffsetSeconds()") == pytest.approx(OFFSET / 30)
    assert page.evaluate("window.choreocamPlayer.hasPhysics")
    clock = "window.choreocamPlayer.clock()"
    page.evaluate("window.choreocamPlayer.play()")
    try:
        for target in (60, 150, 10, 200, 90):
            page.evaluate("f => window.choreocamPlayer.seek(f)", target)
            if target < OFFSET:  # before the song starts it is silent, then it comes in at its first sample
                c = page.evaluate(clock)
                assert c["frame"] >= OFFSET or c["audio"] is None, c
            gaps: list[float] = []
            deadline = time.monotonic() + 6
            while time.monotonic() < deadline and (len(gaps) < 5 or max(gaps[-5:]) >= 1.0):
                time.sleep(0.1)
                c = page.evaluate(clock)
                if c["audio"] is not None:
                    assert c["frame"] >= target
                    gaps.append(abs(c["frame"] - (c["audio"] * 30 + OFFSET)))  # in frames
            assert len(gaps) >= 5 and max(gaps[-5:]) < 1.0, (target, gaps)
    finally:
        page.evaluate("window.choreocamPlayer.pause()")


def test_everything_comes_from_the_local_server(page) -> None:
    base = page.base_url
    outside = [u for u in page.requests if not (u.startswith(base) or u.startswith(("data:", "blob:")))]
    assert outside == []
    loaded = {u[len(base) - 1:].split("?")[0] for u in page.requests if u.startswith(base)}
    assert {"/manifest.json", "/player/player.js", "/player/index_bg.wasm", "/files/model.pmx",
            "/files/dance.vmd", "/files/camera.vmd", "/ext/music/song.wav"} <= loaded, loaded


def test_shot_strip_lists_the_films_shots(page, film_out: Path) -> None:
    shots = json.loads((film_out / "shots.json").read_text())["shots"]
    blocks = page.evaluate("Array.from(document.querySelectorAll('#shots .shot')).map(e => e.textContent)")
    assert blocks == [s.get("size", "") if not s.get("kept") else "kept" for s in shots]
    total = page.evaluate("window.choreocamPlayer.duration()")
    assert page.evaluate("document.getElementById('frame').textContent").endswith(f"/ {math.floor(total)}")


def test_the_controls_play_step_switch_view_and_seek_by_shot(page, film_out: Path) -> None:
    hook = "window.choreocamPlayer"
    _seek(page, 40)
    page.click("#play")
    page.wait_for_function(f"{hook}.playing()", timeout=5000)
    page.keyboard.press("Space")
    page.wait_for_function(f"!{hook}.playing()", timeout=5000)
    _seek(page, 40)
    page.keyboard.press("ArrowRight")
    page.wait_for_function(f"Math.round({hook}.frame()) === 41", timeout=5000)
    page.keyboard.press("Shift+ArrowLeft")
    page.wait_for_function(f"Math.round({hook}.frame()) === 11", timeout=5000)
    page.select_option("#view", "orbit")
    assert page.evaluate(f"{hook}.view()") == "orbit"
    page.keyboard.press("KeyC")
    assert page.evaluate(f"{hook}.view()") == "camera"
    shots = json.loads((film_out / "shots.json").read_text())["shots"]
    start = round(shots[2]["start"] * 30)
    page.locator("#shots .shot").nth(2).click()
    page.wait_for_function(f"Math.round({hook}.frame()) === {start}", timeout=5000)
    page.evaluate(f"{hook}.settle()")
    assert page.evaluate("document.getElementById('frame').textContent").startswith(f"{start} /")


def test_speed_plays_motion_and_song_faster_together(page) -> None:
    hook = "window.choreocamPlayer"
    page.select_option("#speed", "2")
    try:
        _seek(page, 60)
        page.evaluate(f"{hook}.play()")
        time.sleep(1.0)
        a = page.evaluate(f"[{hook}.clock(), performance.now()]")
        time.sleep(1.5)
        b = page.evaluate(f"[{hook}.clock(), performance.now()]")
        rate = (b[0]["frame"] - a[0]["frame"]) / ((b[1] - a[1]) / 1000)
        assert 50 < rate < 70, rate  # 2 × 30 frames per second
        assert b[0]["audio"] is not None and abs(b[0]["frame"] - (b[0]["audio"] * 30 + OFFSET)) < 1.0, b
    finally:
        page.evaluate(f"{hook}.pause()")
        page.select_option("#speed", "1")


@pytest.mark.parametrize(("broken", "named"), [("camera", "/files/missing.vmd: camera did not load (HTTP 404)"),
                                               ("motion", "/files/dance.vmd: dance did not load")])
def test_a_file_that_does_not_load_is_named_on_the_page(page, tmp_path: Path, film_out: Path, broken: str,
                                                        named: str) -> None:
    import shutil

    from choreocam.pipelines.view import bundle_dir
    from choreocam.render.web_server import ViewerServer

    shutil.copy(film_out / "model.pmx", tmp_path / "model.pmx")
    shutil.copy(film_out / "camera.vmd", tmp_path / "camera.vmd")
    (tmp_path / "dance.vmd").write_bytes(b"Vocaloid Motion Data 0002\0" + bytes(30))  # cut short
    manifest = {"title": "broken", "fps": 30, "frames": 10, "model": "/files/model.pmx",
                "motion": "/files/dance.vmd" if broken == "motion" else None,
                "camera": "/files/missing.vmd" if broken == "camera" else "/files/camera.vmd",
                "music": None, "music_offset_frames": 0, "shots": [], "cuts": []}
    with ViewerServer(tmp_path, bundle_dir(), manifest=json.dumps(manifest).encode()) as server:
        other = page.context.browser.new_page()  # a second viewer in the same browser
        try:
            other.goto(server.url)
            other.wait_for_function("document.body.dataset.ready", timeout=60000)
            assert other.evaluate("document.body.dataset.ready") == "error"
            status = other.evaluate("document.getElementById('status').textContent")
            assert status.startswith("could not load: " + named), status
        finally:
            other.close()
