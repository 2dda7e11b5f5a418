"""The browser player on the real WAVEFILE dance, camera and song with miku_v2.pmd (skips without
../shared/samples): the camera against ``camera sample``, the bones against ``motion bake`` with physics off,
and Bullet physics moving the hair when on."""

from __future__ import annotations

import time

import numpy as np
import pytest

from choreocam.cli.main import main
from choreocam.formats.vmd import read_vmd
from choreocam.pipelines.view import camera_cut_frames
from tests.conftest import sample_file
from tests.render.browser import browser_page, chromium_path, serving
from tests.render.test_player_browser import _angle_deg

FLIP = np.array([1.0, 1.0, -1.0])  # babylon's left-handed frame → choreocam's right-handed one
#: Where babylon-mmd 1.3.0 and choreocam's playback still differ: PMD IK-tip helper bones (invisible, unweighted),
#: and the legs' IK, within the 0.03 units two correct CCD solvers differ by (tools/mmd-reference/README.md).
KNOWN = ("ＩＫ先", "ひざ", "足首", "つま先")


@pytest.fixture(scope="module")
def wavefile(tmp_path_factory: pytest.TempPathFactory) -> dict:
    chromium_path()
    files = {"model": sample_file("mmd", "models", "default", "miku_v2.pmd"),
             "motion": sample_file("mmd", "wavefile", "wavefile_v2.vmd"),
             "camera": sample_file("mmd", "wavefile", "wavefile_camera.vmd"),
             "music": sample_file("mmd", "wavefile", "wavefile_short.mp3")}
    d = tmp_path_factory.mktemp("wavefile")
    assert main(["camera", "sample", str(files["camera"]), "-o", str(d / "camera.npz")]) == 0
    assert main(["motion", "bake", "--motion", str(files["motion"]), "--model", str(files["model"]),
                 "-o", str(d / "bake.npz")]) == 0
    return {"files": files, "camera": np.load(d / "camera.npz"), "bake": np.load(d / "bake.npz")}


def test_real_camera_and_bones_match_choreocams_playback(wavefile: dict) -> None:
    cam, bake = wavefile["camera"], wavefile["bake"]
    names = [str(n) for n in bake["bone_names"]]
    cuts = camera_cut_frames(read_vmd(wavefile["files"]["camera"]).cameras)
    frames = sorted({f for c in cuts[:6] for f in (c - 1, c)} | {5, 100, 777, 1401, 2000, 2500})
    with serving(None, **wavefile["files"], music_offset=160) as url, \
            browser_page(url, width=320, height=260, query="?physics=0") as (page, _):
        assert page.evaluate("window.choreocamPlayer.boneNames()") == names
        worst_cam = [0.0, 0.0]
        worst = {}
        for f in frames:
            assert page.evaluate("f => window.choreocamPlayer.seek(f)", f) == f
            c = page.evaluate("window.choreocamPlayer.camera()")
            worst_cam[0] = max(worst_cam[0], float(np.abs(np.array(c["position"]) * FLIP - cam["eye"][f]).max()))
            angle = _angle_deg(np.array(c["forward"]) * FLIP, cam["z_axis"][f])
            worst_cam[1] = max(worst_cam[1], angle, abs(c["fov"] - float(cam["fov"][f])))
            got = np.array(page.evaluate("window.choreocamPlayer.bonePositions()")) * FLIP
            err = np.abs(got - bake["positions"][f]).max(axis=1)
            for n, e in zip(names, err, strict=True):
                worst[n] = max(worst.get(n, 0.0), float(e))
    assert worst_cam[0] < 1e-3 and worst_cam[1] < 0.05, worst_cam
    body = {n: e for n, e in worst.items() if not any(k in n for k in KNOWN)}
    assert len(body) >= 120 and max(body.values()) < 1e-3, sorted(body.items(), key=lambda kv: -kv[1])[:5]
    # the page's fix of the PMD eye bones (type 5: follow 両目 fully; babylon-mmd gave them 目先): 0.08 without it
    assert max(worst["左目"], worst["右目"], worst["左目先"], worst["右目先"]) < 1e-3
    # the page's fix of babylon-mmd's PMD knee limits (degrees read as radians): without it, 1.07 units
    legs = [n for n in worst if any(k in n for k in ("ひざ", "足首", "つま先")) and "ＩＫ" not in n]
    assert len(legs) == 6 and max(worst[n] for n in legs) < 0.02, {n: worst[n] for n in legs}


def _hair_after_playing(page, seconds: float) -> tuple[int, np.ndarray]:
    page.evaluate("window.choreocamPlayer.play()")
    time.sleep(seconds)
    page.evaluate("window.choreocamPlayer.pause()")
    f = round(page.evaluate("window.choreocamPlayer.frame()"))
    page.evaluate("f => window.choreocamPlayer.seek(f)", f)  # a whole frame, as the bake has them
    return f, np.array(page.evaluate("window.choreocamPlayer.bonePositions()")) * FLIP


def test_physics_moves_the_hair_stays_bounded_and_switches_off(wavefile: dict) -> None:
    bake = wavefile["bake"]
    names = [str(n) for n in bake["bone_names"]]
    tip, head = names.index("右髪６"), names.index("頭")
    length = float(np.linalg.norm(bake["positions"][0, tip] - bake["positions"][0, head]))
    with serving(None, **wavefile["files"], music_offset=160) as url, \
            browser_page(url, width=320, height=260) as (page, requests):
        assert page.evaluate("window.choreocamPlayer.hasPhysics")
        assert url + "player/index_bg.wasm" in requests  # Bullet, from the bundle
        page.evaluate("f => window.choreocamPlayer.seek(f)", 1400)
        runs = {}
        for state, seconds in (("on", 3.0), ("off", 1.5), ("on again", 3.0)):
            page.evaluate("on => window.choreocamPlayer.setPhysics(on)", state != "off")
            runs[state] = _hair_after_playing(page, seconds)
    for state, (f, got) in runs.items():
        rigid = bake["positions"][f]
        assert np.isfinite(got).all(), state
        assert float(np.abs(got[head] - rigid[head]).max()) < 0.05, state  # the animated bones follow the dance
        moved = float(np.linalg.norm(got[tip] - rigid[tip]))
        reach = float(np.linalg.norm(got[tip] - got[head]))
        if state == "off":  # every body follows its bone: the twin tail is where choreocam's playback puts it
            assert moved < 1e-3, moved
        else:  # the twin tail swings on its own, still attached to the head
            assert moved > 0.2 and 0.5 * length < reach < 1.5 * length, (state, moved, reach, length)


@pytest.mark.parametrize("piece", ["wavefile", "chocolate_disco", "classic_reze", "iris_out", "montagem_hikari"])
def test_every_frame_of_real_cameras_matches_camera_sample(piece: str, tmp_path) -> None:
    """Every frame, key frames and cuts included: the page's camera code with its Bezier solver replaced
    (babylon-mmd's stopped early: 0.22 units off at a cut of classic_reze)."""
    chromium_path()
    camera = (sample_file("mmd", "wavefile", "wavefile_camera.vmd") if piece == "wavefile"
              else sample_file("animators", piece, "camera.vmd"))
    assert main(["camera", "sample", str(camera), "-o", str(tmp_path / "c.npz")]) == 0
    ref = np.load(tmp_path / "c.npz")
    n = len(ref["eye"])
    with serving(None, camera=camera) as url, \
            browser_page(url, width=160, height=120, query="?physics=0") as (page, _):
        poses = page.evaluate("n => window.choreocamPlayer.cameraAt([...Array(n).keys()])", n)
    eye = max(float(np.abs(np.array(p["position"]) * FLIP - ref["eye"][f]).max()) for f, p in enumerate(poses))
    ang = max(_angle_deg(np.array(p["forward"]) * FLIP, ref["z_axis"][f]) for f, p in enumerate(poses))
    up = max(_angle_deg(np.array(p["up"]) * FLIP, ref["y_axis"][f]) for f, p in enumerate(poses))
    fov = max(abs(p["fov"] - float(ref["fov"][f])) for f, p in enumerate(poses))
    assert eye < 1e-3 and ang < 0.05 and up < 0.05 and fov < 0.05, (n, eye, ang, up, fov)


def test_legs_where_a_foot_target_is_out_of_reach_follow_choreocams_ik(tmp_path) -> None:
    """chocolate_disco's left leg on the mannequin: babylon-mmd's wasm IK solver put the knee up to 0.68 units away
    on these frames; its JavaScript runtime (the page's) agrees with choreocam's playback."""
    chromium_path()
    motion = sample_file("animators", "chocolate_disco", "miku.vmd")
    assert main(["motion", "bake", "--motion", str(motion), "-o", str(tmp_path / "b.npz")]) == 0
    bake = np.load(tmp_path / "b.npz")
    names = [str(n) for n in bake["bone_names"]]
    legs = [names.index(n) for n in ("左ひざ", "左足首", "右ひざ", "右足首")]
    worst = 0.0
    with serving(None, motion=motion) as url, \
            browser_page(url, width=160, height=120, query="?physics=0") as (page, _):
        for f in (1460, 1462, 1464, 3714, 3716, 3718):
            page.evaluate("f => window.choreocamPlayer.seek(f)", f)
            got = np.array(page.evaluate("window.choreocamPlayer.bonePositions()")) * FLIP
            worst = max(worst, float(np.abs(got[legs] - bake["positions"][f, legs]).max()))
    assert worst < 0.02, worst
