"""Scoring folders: DCM test layouts with DanceCamera3D results or choreocam VMDs, AIST++ with EDGE/Bailando files."""

from __future__ import annotations

import json
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest

from choreocam.core.errors import FormatError
from choreocam.data.aistpp import write_aistpp_motion, write_aistpp_splits
from choreocam.data.dcm_build import camera_centric_arrays
from choreocam.evaluation.suite import GT_LABEL, markdown_table
from choreocam.formats.vmd import CAMERA_KEY_DTYPE, VmdMotion, encode_camera_curves, write_vmd
from choreocam.geometry.interpolation import sample_camera
from choreocam.pipelines.evaluate import (
    derived_val_names,
    evaluate_camera_dirs,
    evaluate_camera_runs,
    evaluate_dance_dirs,
    read_dance_predictions,
)

# -- a tiny DCM test folder --------------------------------------------------------------------------------------
_PIECES = {"66_6": 320, "28": 260}  # stem → camera frames


def _camera_vmd(n: int, seed: int, *, jitter: float = 0.0) -> VmdMotion:
    r = np.random.default_rng(seed)
    frames = np.arange(0, n + 1, 40)
    frames[-1] = n  # dcm mode: frames 0 … last key − 1
    k = len(frames)
    keys = np.zeros(k, CAMERA_KEY_DTYPE)
    keys["frame"] = frames
    keys["target"] = np.array([0.0, 10.0, 0.0]) + r.normal(0, 1.0 + jitter, (k, 3))
    keys["rotation"] = np.stack([r.normal(0, 0.1, k), np.cumsum(r.normal(0, 0.4, k)), np.zeros(k)], axis=1)
    keys["distance"] = -30 + r.normal(0, 3, k)
    keys["fov"] = 30
    keys["interpolation"] = encode_camera_curves(np.tile(np.array([20, 20, 107, 107]), (k, 6, 1)))
    motion = VmdMotion.new_camera()
    motion.cameras = keys
    return motion


def _write_json(path: Path, doc: object) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))


def _camera_doc(vmd: VmdMotion) -> dict:
    from choreocam.convert.mmd_playback import camera_keys

    s = sample_camera(camera_keys(vmd), fps=30, mode="dcm")
    arrays = camera_centric_arrays(s.distance, s.target, s.rotation, s.fov)
    return {"FrameTime": len(s.fov), **{k: v.tolist() for k, v in arrays.items()}}


def _dcm_test(tmp: Path) -> Path:
    test = tmp / "Test"
    for i, (stem, n) in enumerate(_PIECES.items()):
        _write_json(test / "CameraCentric" / f"c{stem}.json", _camera_doc(_camera_vmd(n, i)))
        t = np.arange(n + 1)
        joints = np.array([0.0, 10.0, 0.0]) + np.random.default_rng(i).normal(0, 2, (1, 60, 3))
        joints = joints + 0.5 * np.sin(t / 11.0)[:, None, None]
        eye4 = np.tile(np.eye(4), (n + 1, 60, 1, 1))
        eye4[:, :, :3, 3] = joints
        records = [{"FrameTime": f, "Transform": np.swapaxes(eye4[f], -1, -2).reshape(-1).tolist()}
                   for f in range(n + 1)]
        _write_json(test / "Simplified_MotionGlobalTransform" / f"m{stem}_gt.json",
                    {"BoneKeyFrameNumber": n + 1, "BoneKeyFrameTransformRecord": records})
    return test


def _result_dir(tmp: Path, test: Path, name: str, *, noise: float = 0.0, seed: int = 0) -> Path:
    """DanceCamera3D-style results (c{id}_{piece}_0.json; uncut c{id}_0.json) from the GT cameras."""
    out = tmp / name
    out.mkdir()
    rng = np.random.default_rng(seed)
    for stem in _PIECES:
        doc = json.loads((test / "CameraCentric" / f"c{stem}.json").read_text())
        n = 150 + 75 * ((len(doc["Fov"]) - 150) // 75)
        res = {k: (np.asarray(doc[k])[:n] + (rng.normal(0, noise, (n, 3)) if k == "camera_eye" else 0)).tolist()
               for k in ("camera_eye", "camera_z", "camera_y", "camera_x")}
        res["camera_rot"] = np.asarray(doc["Rotation"])[:n].tolist()
        res["Fov"] = [[f] for f in doc["Fov"][:n]]
        _write_json(out / f"c{stem}_0.json", res)
    return out


@pytest.fixture(scope="module")
def dcm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _dcm_test(tmp_path_factory.mktemp("dcm"))


def test_results_equal_to_gt(dcm: Path, tmp_path: Path) -> None:
    pred = _result_dir(tmp_path, dcm, "long-gt")
    out = tmp_path / "out"
    rep = evaluate_camera_dirs(pred, dcm, out_dir=out)
    p = rep.rows["long-gt"]
    assert abs(p["FID_k"]) < 1e-3 and abs(p["FID_s"]) < 0.05 and p["LCD"] == 0.0  # results stop at 150 + 75k
    assert rep.counts["pred_pieces"] == 2 and rep.counts["pred_frames"] == 300 + 225
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["rows"]["long-gt"]["LCD"] == 0.0 and doc["dancecamera3d"]["result"]["lcd"] == 0.0
    md = (out / "metrics.md").read_text()
    assert md.splitlines()[2].startswith(f"| {GT_LABEL} |") and "Protocol: dancecamera3d" in md
    for png in ("kinetic_features.png", "shot_features.png", "shot_sizes.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"


def test_result_masks_are_read(dcm: Path, tmp_path: Path) -> None:
    pred = _result_dir(tmp_path, dcm, "long-masks")
    for stem in _PIECES:
        n = len(json.loads((pred / f"c{stem}_0.json").read_text())["Fov"])
        _write_json(pred / f"bm{stem}_0.json", {"bone_mask": np.zeros((n, 60), int).tolist()})
    rep = evaluate_camera_dirs(pred, dcm, plots=False)
    assert rep.rows["long-masks"]["DMR"] == 1.0  # the stored (all-invisible) masks are used
    _write_json(pred / "bm28_0.json", {"bone_mask": [[0] * 60]})
    with pytest.raises(FormatError, match=r"bm28_0\.json: 'bone_mask' must be"):
        evaluate_camera_dirs(pred, dcm, plots=False)


def test_choreocam_vmd_outputs(dcm: Path, tmp_path: Path) -> None:
    pred = tmp_path / "vmds"
    for i, stem in enumerate(_PIECES):
        (pred / f"C_{stem}").mkdir(parents=True)
        write_vmd(_camera_vmd(_PIECES[stem], i), pred / f"C_{stem}" / "camera.vmd")
    rep = evaluate_camera_dirs(pred, dcm, plots=False)
    assert abs(rep.rows["vmds"]["FID_s"]) < 1e-3 and rep.rows["vmds"]["LCD"] == 0.0  # replayed like the dataset
    assert rep.counts["pred_frames"] == sum(_PIECES.values())


def test_missing_and_stray_pairs(dcm: Path, tmp_path: Path) -> None:
    pred = _result_dir(tmp_path, dcm, "long-x")
    (pred / "c28_0.json").unlink()
    with pytest.raises(FormatError, match=r"c28\.json: ground-truth piece 28 has no prediction"):
        evaluate_camera_dirs(pred, dcm)
    (pred / "c99_1_0.json").write_text((pred / "c66_6_0.json").read_text())
    with pytest.raises(FormatError, match=r"c99_1_0\.json: no ground-truth piece 99_1"):
        evaluate_camera_dirs(pred, dcm)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(FormatError, match="no prediction files"):
        evaluate_camera_dirs(empty, dcm)
    with pytest.raises(FormatError, match="not a DCM test folder"):
        evaluate_camera_dirs(pred, empty)


def test_seeds_and_tradeoff(dcm: Path, tmp_path: Path) -> None:
    a = _result_dir(tmp_path, dcm, "s0", noise=0.5, seed=0)
    b = _result_dir(tmp_path, dcm, "s1", noise=0.5, seed=1)
    rep = evaluate_camera_dirs([a, b], dcm, label="ours", plots=False)
    assert rep.n_runs == 2 and rep.std["ours"]["FID_k"] >= 0.0
    c = _result_dir(tmp_path, dcm, "w3", noise=2.0, seed=2)
    runs = evaluate_camera_runs({1.0: [a, b], 3.0: c}, dcm, out_dir=tmp_path / "trade")
    assert list(runs) == [1.0, 3.0] and runs[3.0].meta["guidance"] == 3.0
    assert (tmp_path / "trade" / "tradeoff.png").read_bytes()[:4] == b"\x89PNG"
    assert "| w = 3 |" in (tmp_path / "trade" / "tradeoff.md").read_text()


# -- a tiny AIST++ layout ----------------------------------------------------------------------------------------
_TEST = ["gBR_sBM_cAll_d04_mBR0_ch02", "gPO_sBM_cAll_d10_mPO1_ch02"]
_TRAIN = ["gBR_sBM_cAll_d04_mBR1_ch01", "gPO_sBM_cAll_d10_mPO2_ch01", "gLO_sBM_cAll_d13_mLO3_ch01"]


def _aistpp(tmp: Path) -> Path:
    root = tmp / "aist"
    (root / "motions").mkdir(parents=True)
    for i, name in enumerate(_TEST + _TRAIN):
        r = np.random.default_rng(i)
        n = 400
        t = np.arange(n)[:, None]
        poses = 0.3 * np.sin(2 * np.pi * t / r.uniform(20, 60, (1, 72)) + r.uniform(0, 6, (1, 72)))
        trans = np.concatenate([0.002 * t, 0.9 + 0.02 * np.sin(t / 7), 0 * t], axis=1) * 2.0
        write_aistpp_motion(root / "motions" / f"{name}.pkl", smpl_poses=poses, smpl_trans=trans, smpl_scaling=2.0)
    write_aistpp_splits(root, train=_TRAIN, test=_TEST)
    return root


@pytest.fixture(scope="module")
def aist(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _aistpp(tmp_path_factory.mktemp("aist"))


def _gt_joints(root: Path, name: str) -> np.ndarray:
    from choreocam.data.aistpp import read_aistpp_motion
    from choreocam.geometry.smpl import smpl_forward_kinematics

    m = read_aistpp_motion(root / "motions" / f"{name}.pkl")
    return np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True))


def test_dance_gt_as_prediction_npz(aist: Path, tmp_path: Path) -> None:
    pred = tmp_path / "npz"
    pred.mkdir()
    for name in _TEST:
        np.savez(pred / f"{name}.npz", joints=_gt_joints(aist, name), fps=60.0, up="y")
    out = tmp_path / "out"
    rep = evaluate_dance_dirs(pred, aist, protocol="bailando", out_dir=out)
    for k in ("FID_k", "FID_g", "PFC"):
        assert rep.rows["npz"][k] == pytest.approx(rep.rows[GT_LABEL][k], rel=1e-9, abs=1e-9)
    assert rep.rows["npz"]["BAS"] is None  # no music folder
    assert rep.counts["gt_sequences"] == 5 and rep.counts["gt_test_sequences"] == 2
    assert json.loads((out / "metrics.json").read_text())["protocol"] == "bailando"
    assert (out / "kinetic_features.png").is_file() and (out / "geometric_features.png").is_file()


def test_edge_pkl_and_bailando_npy(aist: Path, tmp_path: Path) -> None:
    from choreocam.geometry.smpl import y_up_to_z_up

    edge = tmp_path / "edge"
    edge.mkdir()
    bail = tmp_path / "bail"
    bail.mkdir()
    for name in _TEST:
        j = _gt_joints(aist, name)
        with (edge / f"test_{name}.pkl").open("wb") as fh:  # EDGE writes plain pickles; read back safely
            pickle.dump({"full_pose": np.asarray(y_up_to_z_up(j[::2])), "smpl_trans": j[::2, 0]}, fh)
        np.save(bail / f"{name}.json.pkl.npy", {"pred_position": j.reshape(len(j), 72)})
    seqs = read_dance_predictions(edge)
    assert [s.fps for s in seqs] == [30.0, 30.0] and seqs[0].up == "z" and seqs[0].joints.shape == (200, 24, 3)
    b = evaluate_dance_dirs(bail, aist, protocol="bailando", plots=False)
    assert b.rows["bail"]["FID_k"] == pytest.approx(b.rows[GT_LABEL]["FID_k"], rel=1e-9, abs=1e-9)
    e = evaluate_dance_dirs(edge, aist, protocol="edge", plots=False)
    assert e.counts["pred_samples"] == 2 and e.rows["edge"]["PFC"] is not None


def test_dance_files_refused(aist: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()

    class Evil:
        def __reduce__(self) -> tuple:
            return (print, ("executed",))

    with (bad / f"{_TEST[0]}.pkl").open("wb") as fh:
        pickle.dump({"full_pose": Evil()}, fh)
    with pytest.raises(FormatError, match="refused|not allowed|builtins"):
        evaluate_dance_dirs(bad, aist)
    stray = tmp_path / "stray"
    stray.mkdir()
    np.savez(stray / "gBR_sBM_cAll_d99_mBR0_ch09.npz", joints=_gt_joints(aist, _TEST[0]))
    with pytest.raises(FormatError, match="gBR_sBM_cAll_d99_mBR0_ch09"):
        evaluate_dance_dirs(stray, aist)
    anon = tmp_path / "anon"
    anon.mkdir()
    np.savez(anon / "dance1.npz", joints=_gt_joints(aist, _TEST[0]))
    np.savez(anon / "dance2.npz", joints=_gt_joints(aist, _TEST[1]))
    with pytest.raises(FormatError, match=r"dance1: cannot tell the music"):
        evaluate_dance_dirs(anon, aist)


def test_bas_with_music(aist: Path, tmp_path: Path) -> None:
    import soundfile

    music = tmp_path / "music"
    music.mkdir()
    sr = 22050
    y = np.zeros(int(sr * 7.0), np.float32)
    for t0 in np.arange(0.25, 7.0, 0.5):  # a click every half second
        y[int(t0 * sr): int(t0 * sr) + 200] = 0.8
    for mid in ("mBR0", "mPO1"):
        soundfile.write(music / f"{mid}.wav", y, sr)
    pred = tmp_path / "p"
    pred.mkdir()
    for name in _TEST:
        np.savez(pred / f"{name}.npz", joints=_gt_joints(aist, name))
    rep = evaluate_dance_dirs(pred, aist, music_dir=music, beat_source="tracker", extras=False, plots=False)
    assert 0.0 < rep.rows["p"]["BAS"] <= 1.0 and rep.rows["p"]["BAS"] == pytest.approx(rep.rows[GT_LABEL]["BAS"])
    (music / "mPO1.wav").unlink()
    with pytest.raises(FormatError, match=r"mPO1\.wav: music file is missing"):
        evaluate_dance_dirs(pred, aist, music_dir=music, beat_source="tracker", plots=False)


def test_bas_takes_a_sequences_own_wav_first(aist: Path, tmp_path: Path) -> None:
    """EDGE's per-sequence wavs (and the stand-in songs): ``<sequence>.wav`` is used before ``<music_id>.wav``."""
    import soundfile

    sr = 22050

    def clicks(first: float) -> np.ndarray:
        y = np.zeros(int(sr * 7.0), np.float32)
        for t0 in np.arange(first, 7.0, 0.5):
            y[int(t0 * sr): int(t0 * sr) + 200] = 0.8
        return y

    music = tmp_path / "music"
    music.mkdir()
    for mid in ("mBR0", "mPO1"):
        soundfile.write(music / f"{mid}.wav", clicks(0.25), sr)
    pred = tmp_path / "p"
    pred.mkdir()
    for name in _TEST:
        np.savez(pred / f"{name}.npz", joints=_gt_joints(aist, name))
    by_song = evaluate_dance_dirs(pred, aist, music_dir=music, beat_source="tracker", extras=False, plots=False)
    for name in _TEST:  # each sequence's own song: the clicks a quarter beat later
        soundfile.write(music / f"{name}.wav", clicks(0.375), sr)
    own = evaluate_dance_dirs(pred, aist, music_dir=music, beat_source="tracker", extras=False, plots=False)
    assert own.rows["p"]["BAS"] != pytest.approx(by_song.rows["p"]["BAS"])
    assert own.rows["p"]["BAS"] == pytest.approx(own.rows[GT_LABEL]["BAS"])
    (music / "mBR0.wav").unlink()  # the per-sequence files alone are enough
    (music / "mPO1.wav").unlink()
    again = evaluate_dance_dirs(pred, aist, music_dir=music, beat_source="tracker", extras=False, plots=False)
    assert again.rows["p"]["BAS"] == pytest.approx(own.rows["p"]["BAS"])


def test_bailando_gt_row_without_a_val_file_derives_it_and_says_so(aist: Path, tmp_path: Path) -> None:
    import shutil

    root = tmp_path / "aist"
    shutil.copytree(aist, root)
    for name in _TEST:  # the _ch01 takes of the test dances: FACT's val split
        take = name.replace("_ch02", "_ch01")
        shutil.copyfile(root / "motions" / f"{name}.pkl", root / "motions" / f"{take}.pkl")
    pred = tmp_path / "npz"
    pred.mkdir()
    for name in _TEST:
        np.savez(pred / f"{name}.npz", joints=_gt_joints(root, name), fps=60.0, up="y")
    with pytest.warns(UserWarning, match=r"crossmodal_val.txt is missing: the val split is derived .* 2 dances"):
        rep = evaluate_dance_dirs(pred, root, protocol="bailando", plots=False)
    assert rep.counts["gt_test_sequences"] == 4  # test + derived val, as Bailando's 40-dance GT row
    assert "derived from the test list by FACT's rule" in rep.description
    assert "derived from the test list" in markdown_table(rep)
    g = rep.rows[GT_LABEL]
    assert g["Div_k"] is not None and rep.extras[GT_LABEL]["Div_k_reference"] is not None
    (root / "splits" / "crossmodal_val.txt").write_text(_TEST[0].replace("_ch02", "_ch01") + "\n")
    rep = evaluate_dance_dirs(pred, root, protocol="bailando", plots=False)
    assert rep.counts["gt_test_sequences"] == 3 and "derived" not in rep.description
    assert derived_val_names(["a_ch02", "b_ch01"]) == ["a_ch01"]


@pytest.mark.data
def test_real_aistpp_ground_truth_row_reproduces_bailando(tmp_path: Path) -> None:
    """$CHOREOCAM_AISTPP (the AIST++ annotations as EDGE has them, no val file, no music): the Bailando protocol's
    GT row, with the 20 test dances as the prediction set, is the published one within 2 % (Bailando, Table 1:
    FID_k 17.10, FID_g 10.60, Div_k 8.19, Div_g 7.45)."""
    import os

    from choreocam.data.aistpp import aistpp_sequences

    folder = os.environ.get("CHOREOCAM_AISTPP")
    if not folder:
        pytest.skip("set CHOREOCAM_AISTPP to the AIST++ annotation folder")
    root = Path(folder)
    pred = tmp_path / "gt_test"
    pred.mkdir()
    for name in aistpp_sequences(root, "test"):
        np.savez(pred / f"{name}.npz", joints=_gt_joints(root, name).astype(np.float32), fps=60.0, up="y")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # no music folder, and the val split derived by FACT's rule
        rep = evaluate_dance_dirs(pred, root, protocol="bailando", plots=False)
    g = rep.rows[GT_LABEL]
    published = {"FID_k": 17.10, "FID_g": 10.60, "Div_k": 8.19, "Div_g": 7.45}
    print("\n" + markdown_table(rep))
    for k, v in published.items():
        assert g[k] == pytest.approx(v, rel=0.02), (k, g[k], v)
    assert rep.counts["gt_sequences"] == 1363 and rep.counts["gt_test_sequences"] == 40
