"""End to end on the tiny synthetic DCM: synth → build → reader, windows, normalisers, checks."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

from choreocam.core.errors import FormatError
from choreocam.data.dcm import (
    CENTRIC,
    POLAR,
    DcmNormalizers,
    DcmWindowDataset,
    check_dcm,
    check_dcm_raw,
    fit_dcm_normalizers,
    list_dcm_pieces,
    read_camera_centric,
    read_dcm_piece,
    read_global_transforms,
)
from choreocam.data.dcm_build import CAMERA_CENTRIC_KEYS, GT_KEYS, read_dcm_splits
from choreocam.data.windows import DCM_TEST
from choreocam.pipelines.synth_dcm import synth_dcm


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("dcm") / "synth"
    report = synth_dcm(out, preset="tiny", seed=0)
    return out, report


def _release(tiny):
    return tiny[1].release_dir


def test_release_layout_and_names(tiny):
    root = _release(tiny)
    splits = read_dcm_splits(tiny[1].splits_dir)
    for split, names in splits.lists.items():
        assert sorted(str(p) for p in list_dcm_pieces(root, split)) == sorted(names)
        for name in names:
            stem = name.split("_", 1)[1]
            cat = name[0]
            assert (root / split / "Audio" / f"a{stem}_{cat}.wav").is_file()
            assert (root / split / "CameraCentric" / f"c{stem}.json").is_file()
            assert (root / split / "Simplified_MotionGlobalTransform" / f"m{stem}_gt.json").is_file()
            assert (root / split / "BoneMask" / f"bm{stem}.json").is_file()
    assert any(n.count("_") == 2 for v in splits.lists.values() for n in v)  # a cut piece C_0_k
    assert any(n.count("_") == 1 for v in splits.lists.values() for n in v)  # an uncut piece


def test_json_fields_exactly_as_the_reference(tiny):
    root = _release(tiny)
    cam_file = next((root / "Train" / "CameraCentric").glob("*.json"))
    doc = json.loads(cam_file.read_text())
    assert tuple(doc) == CAMERA_CENTRIC_KEYS
    t = doc["FrameTime"]
    assert len(doc["camera_eye"]) == t and len(doc["camera_eye"][0]) == 3 and len(doc["Fov"]) == t
    assert isinstance(doc["Distance"][0], float) and isinstance(doc["Fov"][0], float)
    gt_file = root / "Train" / "Simplified_MotionGlobalTransform" / cam_file.name.replace("c", "m", 1).replace(
        ".json", "_gt.json")
    gt = json.loads(gt_file.read_text())
    assert tuple(gt) == GT_KEYS and gt["BoneKeyFrameNumber"] == len(gt["BoneKeyFrameTransformRecord"])
    rec = gt["BoneKeyFrameTransformRecord"][0]
    assert tuple(rec) == ("FrameTime", "Transform") and len(rec["Transform"]) == 960
    assert rec["Transform"][15] == 1.0 and rec["Transform"][3] == 0.0  # column-major: row 3 = (0, 0, 0, 1)
    assert gt["BoneKeyFrameNumber"] >= t
    tr = read_global_transforms(gt_file)
    assert np.allclose(tr[0, :, :3, 3].ravel(), np.asarray(rec["Transform"]).reshape(60, 16)[:, 12:15].ravel())
    mask = json.loads((root / "Train" / "BoneMask" / cam_file.name.replace("c", "bm", 1)).read_text())
    assert tuple(mask) == ("bone_mask",) and len(mask["bone_mask"]) == t and set(np.ravel(mask["bone_mask"])) <= {0, 1}


def test_camera_axes_orthonormal_and_eye_from_polar(tiny):
    root = _release(tiny)
    cam = read_camera_centric(next((root / "Train" / "CameraCentric").glob("*.json")))
    for a in (cam.x_axis, cam.y_axis, cam.z_axis):
        assert np.allclose(np.linalg.norm(a, axis=1), 1, atol=1e-5)
    assert np.allclose(np.cross(cam.x_axis, cam.y_axis), -cam.z_axis, atol=1e-5)
    # eye = interest (z flipped) − |d| · facing
    interest = cam.position * [1, 1, -1]
    assert np.allclose(cam.eye, interest - np.abs(cam.distance)[:, None] * cam.z_axis, atol=1e-4)


def test_piece_masks_match_the_written_bone_masks(tiny):
    root = _release(tiny)
    for split in ("Train", "Test"):
        for pn in list_dcm_pieces(root, split):
            piece = read_dcm_piece(root, split, str(pn))
            written = np.asarray(json.loads((root / split / "BoneMask" / pn.mask_file).read_text())["bone_mask"])
            assert np.array_equal(piece.mask.astype(int), written)
            assert 0.3 < piece.mask.mean() <= 1.0  # the director keeps the dancer in the picture


def test_windows_count_and_tensors(tiny, tmp_path):
    root = _release(tiny)
    ds = DcmWindowDataset(root, split="Train", music="fact35", cache_dir=tmp_path / "cache")
    want = sum(max(0, (int(t) - 150) // 15 + 1) for t in ds.piece_frames)
    assert len(ds) == want > 0
    item = ds[len(ds) - 1]
    assert item["camera"].shape == (150, 11) and item["camera_polar"].shape == (150, 8)
    assert item["camera_centric"].shape == (150, 7) and item["pose"].shape == (150, 180)
    assert item["mask"].shape == (150, 60) and item["music"].shape == (150, 35)
    assert torch.equal(item["camera_polar"], item["camera"][:, POLAR])
    assert torch.equal(item["camera_centric"], item["camera"][:, CENTRIC])
    batch = ds.get_batch([0, 3, len(ds) - 1])
    assert torch.equal(batch["pose"][2], item["pose"]) and torch.equal(batch["music"][2], item["music"])
    loader = torch.utils.data.DataLoader(ds, batch_size=4)
    assert next(iter(loader))["camera"].shape == (4, 150, 11)
    test = DcmWindowDataset(root, split="Test", windows=DCM_TEST, music=None)
    assert len(test) == sum(max(0, (int(t) - 150) // 75 + 1) for t in test.piece_frames)
    assert "music" not in test[0]
    # cache hit gives the same arrays
    again = DcmWindowDataset(root, split="Train", music="fact35", cache_dir=tmp_path / "cache")
    assert torch.equal(again[5]["music"], ds[5]["music"]) and torch.equal(again[5]["camera"], ds[5]["camera"])


def test_normalizers_fit_apply_save_restore(tiny, tmp_path):
    root = _release(tiny)
    train = DcmWindowDataset(root, split="Train", music=None)
    norms = fit_dcm_normalizers(train)
    train.set_normalizers(norms)
    b = train.get_batch(np.arange(len(train)))
    for key in ("camera", "pose"):
        assert b[key].min() >= -1 and b[key].max() <= 1
        assert np.isclose(float(b[key].min()), -1, atol=1e-5) and np.isclose(float(b[key].max()), 1, atol=1e-5)
    raw = train.raw_arrays()["camera"][train.covered_frames()]
    assert np.allclose(norms.camera(norms.camera(raw), inverse=True), raw, atol=1e-3)
    for ext in (".safetensors", ".json"):
        back = DcmNormalizers.load(norms.save(tmp_path / f"dcm{ext}"))
        assert back.as_dict() == norms.as_dict()
    test = DcmWindowDataset(root, split="Test", windows=DCM_TEST, music=None, normalizers=norms)
    t = test.get_batch(np.arange(len(test)))
    assert t["camera"].abs().max() <= 1  # test data clipped to the training range


def test_check_good_release_and_raw(tiny):
    rep = check_dcm(tiny[0])
    assert rep.ok, rep.summary()
    assert rep.counts["Train_pieces"] == len(tiny[1].pieces["Train"])
    raw = check_dcm_raw(tiny[1].raw_dir)
    assert raw.ok, raw.summary()
    assert raw.counts["sequences"] == 4


@pytest.fixture
def broken(tiny, tmp_path):
    root = tmp_path / "rel"
    shutil.copytree(_release(tiny), root)
    return root


def test_malformed_json_names_the_file(broken):
    cam = next((broken / "Train" / "CameraCentric").glob("*.json"))
    cam.write_text('{"FrameTime": 3, "camera_eye": [')
    with pytest.raises(FormatError, match=cam.name):
        DcmWindowDataset(broken, split="Train", music=None)
    rep = check_dcm(broken)
    assert not rep.ok and any(cam.name in e for e in rep.errors)


def test_mismatched_lengths_and_missing_files(broken):
    motion = next((broken / "Train" / "Simplified_MotionGlobalTransform").glob("*.json"))
    doc = json.loads(motion.read_text())
    doc["BoneKeyFrameTransformRecord"] = doc["BoneKeyFrameTransformRecord"][:100]
    doc["BoneKeyFrameNumber"] = 100
    motion.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=f"{motion.name}.*motion frames"):
        DcmWindowDataset(broken, split="Train", music=None)
    cam = next((broken / "Test" / "CameraCentric").glob("*.json"))
    d = json.loads(cam.read_text())
    d["Fov"] = d["Fov"][:-5]
    cam.write_text(json.dumps(d))
    with pytest.raises(FormatError, match=f"{cam.name}.*different lengths"):
        read_camera_centric(cam)
    audio = next((broken / "Validation" / "Audio").glob("*.wav"))
    audio.unlink()
    rep = check_dcm(broken)
    assert not rep.ok
    assert any(motion.name in e for e in rep.errors) and any(cam.name in e for e in rep.errors)
    assert any("unpaired" in e and "audio" in e for e in rep.errors)


def test_check_raw_finds_missing_and_bad_files(tiny, tmp_path):
    shutil.copytree(tiny[0], tmp_path / "d")
    raw = tmp_path / "d" / "raw"
    (raw / "amc1" / "m1.vmd").unlink()
    (raw / "amc2" / "c2.vmd").write_bytes(b"not a vmd")
    with open(raw / "amc3" / "a3.wav", "ab") as fh:
        fh.write(b"\0" * 64)  # size differs from file_size.json
    rep = check_dcm_raw(raw)
    assert not rep.ok
    text = "\n".join(rep.errors)
    assert "m1.vmd" in text and "c2.vmd" in text and "a3.wav" in text
