from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from choreocam.audio.aistpp import AISTPP_GENRES
from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.aistpp import (
    AistppWindowDataset,
    aistpp_music_path,
    aistpp_sequences,
    aistpp_used_sequences,
    aistpp_window_count,
    check_aistpp,
    collate_dance_windows,
    read_aistpp_motion,
    read_name_list,
    write_aistpp_motion,
    write_aistpp_splits,
)
from choreocam.data.representations import EDGE_151, encode_edge151, encode_enchantdance219
from tests.fixtures.audio_builders import sine, write_audio

SR = 8000
#: (name, motion frames at 60 fps, music seconds of its music id); music ids are shared by design.
SEQUENCES = [
    ("gBR_sBM_cAll_d04_mBR0_ch01", 700, 12.0),   # motion 11.67 s, music 12 s
    ("gBR_sFM_cAll_d05_mBR0_ch03", 1000, 12.0),  # music shorter than the motion: windows capped by audio
    ("gHO_sBM_cAll_d20_mHO5_ch02", 301, 6.1),
    ("gPO_sBM_cAll_d10_mPO1_ch02", 250, 8.0),    # too short for any window
]
IGNORED = "gJB_sBM_cAll_d08_mJB5_ch01"  # in train and in the ignore list


def _write(root: Path, rng: np.random.Generator) -> dict[str, tuple[np.ndarray, np.ndarray, float]]:
    (root / "motions").mkdir(parents=True)
    (root / "music").mkdir()
    written = {}
    durations = {}
    for name, frames, seconds in [*SEQUENCES, (IGNORED, 400, 10.0)]:
        poses = rng.normal(size=(frames, 72)) * 0.3
        trans = rng.normal(size=(frames, 3)) * 80.0
        scaling = float(rng.uniform(80, 100))
        write_aistpp_motion(root / "motions" / f"{name}.pkl", smpl_poses=poses, smpl_trans=trans,
                            smpl_scaling=np.array([scaling]))
        written[name] = (poses, trans, scaling)
        durations[name.split("_")[4]] = seconds
    for music_id, seconds in durations.items():
        write_audio(root / "music" / f"{music_id}.wav", sine(440.0, sr=SR, duration=seconds), sr=SR)
    names = [s[0] for s in SEQUENCES]
    write_aistpp_splits(root, train=[*names, IGNORED], val=names[2:3], test=names[:1], ignore=[IGNORED])
    return written


@pytest.fixture
def dataset_root(tmp_path, rng):
    root = tmp_path / "aistpp"
    written = _write(root, rng)
    return root, written


def test_motion_round_trip(tmp_path, rng):
    poses, trans = rng.normal(size=(5, 72)), rng.normal(size=(5, 3))
    path = write_aistpp_motion(tmp_path / "gBR_sBM_cAll_d04_mBR0_ch01.pkl", smpl_poses=poses, smpl_trans=trans,
                               smpl_scaling=2.0)
    m = read_aistpp_motion(path)
    assert m.name == "gBR_sBM_cAll_d04_mBR0_ch01" and m.n_frames == 5 and m.scaling == 2.0
    np.testing.assert_array_equal(m.poses, poses)
    np.testing.assert_array_equal(m.trans, trans)
    np.testing.assert_allclose(m.translation, trans / 2.0)
    with open(path, "rb") as fh:  # the file is a plain pickle of the release's keys
        raw = pickle.load(fh)
    assert set(raw) == {"smpl_poses", "smpl_trans", "smpl_scaling", "smpl_loss"} and raw["smpl_scaling"].shape == (1,)


def test_writer_validates(tmp_path):
    with pytest.raises(ConfigError, match=r"smpl_poses must have shape \(N, 72\)"):
        write_aistpp_motion(tmp_path / "a.pkl", smpl_poses=np.zeros((3, 69)), smpl_trans=np.zeros((3, 3)),
                            smpl_scaling=1.0)
    with pytest.raises(ConfigError, match=r"smpl_trans must have shape \(3, 3\)"):
        write_aistpp_motion(tmp_path / "a.pkl", smpl_poses=np.zeros((3, 72)), smpl_trans=np.zeros((4, 3)),
                            smpl_scaling=1.0)
    with pytest.raises(ConfigError, match="smpl_scaling must be one positive number"):
        write_aistpp_motion(tmp_path / "a.pkl", smpl_poses=np.zeros((3, 72)), smpl_trans=np.zeros((3, 3)),
                            smpl_scaling=0.0)
    assert not list(tmp_path.iterdir())


def _pickle(path: Path, obj) -> Path:
    path.write_bytes(pickle.dumps(obj))
    return path


class _RunsCommand:
    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def test_malformed_motions_raise_format_error_naming_the_file(tmp_path):
    ok = {"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0])}
    marker = tmp_path / "pwned"
    cases = [
        ({**ok, "smpl_loss": _RunsCommand(f"touch {marker}")}, "refused to unpickle the global"),
        ([1, 2], "expected a dict"),
        ({"smpl_poses": ok["smpl_poses"]}, "lacks smpl_trans, smpl_scaling"),
        ({**ok, "smpl_trans": np.zeros((5, 3))}, "smpl_poses has 4 frames but smpl_trans has 5"),
        ({**ok, "smpl_poses": np.zeros((4, 69))}, r"smpl_poses must have shape \(N, 72\)"),
        ({**ok, "smpl_trans": np.full((4, 3), np.nan)}, "smpl_trans contains NaN"),
        ({**ok, "smpl_scaling": np.array([-1.0])}, "smpl_scaling must be one positive number"),
        ({**ok, "smpl_poses": "abc"}, "smpl_poses is not numeric"),
    ]
    for i, (obj, message) in enumerate(cases):
        path = _pickle(tmp_path / f"bad{i}.pkl", obj)
        with pytest.raises(FormatError, match=rf"bad{i}\.pkl: .*{message}"):
            read_aistpp_motion(path)
    assert not marker.exists()
    with pytest.raises(FormatError, match=r"missing\.pkl: motion file does not exist"):
        read_aistpp_motion(tmp_path / "missing.pkl")
    # the loader comment's (N, 24, 3) form is accepted
    path = _pickle(tmp_path / "n243.pkl", {**ok, "smpl_poses": np.zeros((4, 24, 3))})
    assert read_aistpp_motion(path).poses.shape == (4, 72)


def test_splits_and_ignore_list(dataset_root):
    root, _ = dataset_root
    names = [s[0] for s in SEQUENCES]
    assert aistpp_sequences(root, "train") == names
    assert aistpp_sequences(root, "train", apply_ignore=False) == [*names, IGNORED]
    assert aistpp_sequences(root, "test") == names[:1]
    assert read_name_list(root / "ignore_list.txt") == [IGNORED]
    assert aistpp_used_sequences(root) == sorted(names)  # every motion but the ignored one
    assert aistpp_used_sequences(root / "nowhere") == []
    assert aistpp_music_path(names[2], root / "music") == root / "music" / "mHO5.wav"
    with pytest.raises(ConfigError, match="split must be one of train, val, test"):
        aistpp_sequences(root, "validation")
    (root / "splits" / "crossmodal_val.txt").unlink()
    with pytest.raises(FormatError, match=r"crossmodal_val\.txt: name list does not exist"):
        aistpp_sequences(root, "val")


def _edge_formula(n60: int, seconds: float) -> int:
    motion = max(0, (n60 - 300) // 30 + 1)
    audio = max(0, int(np.floor((seconds - 5.0) / 0.5 + 1e-9)) + 1) if seconds >= 5.0 else 0
    return min(motion, audio)


def _enchant_formula(n60: int, seconds: float) -> int:
    motion = max(0, (n60 - 240) // 40 + 1)
    frames = int(np.floor(seconds * 60 + 1e-9))
    return min(motion, max(0, (frames - 240) // 40 + 1))


def test_window_counts_equal_the_formulas(dataset_root):
    root, _ = dataset_root
    edge = AistppWindowDataset(root, split="train", protocol="edge")
    expected = [_edge_formula(n, s) for _, n, s in SEQUENCES]
    assert edge.window_counts.tolist() == expected == [14, 15, 1, 0]
    assert len(edge) == sum(expected)
    assert [aistpp_window_count(n, protocol="edge", audio_seconds=s) for _, n, s in SEQUENCES] == expected
    ed = AistppWindowDataset(root, split="train", protocol="enchantdance")
    expected_ed = [_enchant_formula(n, s) for _, n, s in SEQUENCES]
    assert ed.window_counts.tolist() == expected_ed == [12, 13, 2, 1]
    uncapped = AistppWindowDataset(root, split="train", protocol="edge", cap_by_audio=False)
    assert uncapped.window_counts.tolist() == [(n - 300) // 30 + 1 if n >= 300 else 0 for _, n, _ in SEQUENCES]
    assert aistpp_window_count(1000, protocol="edge") == 24


def test_edge_windows_equal_edge_slicing_then_downsampling(dataset_root):
    root, written = dataset_root
    ds = AistppWindowDataset(root, split="train", protocol="edge")
    for index in (0, 5, len(ds) - 1):
        item = ds[index]
        poses, trans, scaling = written[ds.names[item.sequence]]
        start60 = 2 * item.start  # EDGE: 300 frames every 30 at 60 fps, then every 2nd frame
        sl = slice(start60, start60 + 300, 2)
        expected = encode_edge151(poses[sl], trans[sl] / scaling)
        assert item.motion.shape == (150, 151) and item.motion.dtype == torch.float32
        np.testing.assert_allclose(item.motion.numpy(), expected, atol=1e-5)
        assert (item.motion[-1, EDGE_151.contacts] == 1).all()
        assert item.genre == AISTPP_GENRES.index(ds.names[item.sequence][1:3]) and item.music is None


def test_enchantdance_windows_keep_the_translation(dataset_root):
    root, written = dataset_root
    ds = AistppWindowDataset(root, split="train", protocol="enchantdance")
    item = ds[3]
    poses, trans, scaling = written[ds.names[item.sequence]]
    assert item.start == 3 * 40
    sl = slice(item.start, item.start + 240)
    np.testing.assert_allclose(item.motion.numpy(), encode_enchantdance219(poses[sl], trans[sl] / scaling),
                               atol=1e-5)


def test_music_features_follow_the_windows(dataset_root):
    root, _ = dataset_root
    calls = []

    def feature_fn(path: Path, fps: float) -> np.ndarray:
        calls.append(path.name)
        n = int(np.floor({"mBR0": 12.0, "mHO5": 6.1, "mPO1": 8.0}[path.stem] * fps + 1e-9))
        return np.stack([np.arange(n), np.full(n, fps)], axis=-1)

    ds = AistppWindowDataset(root, split="train", protocol="edge", feature_fn=feature_fn)
    assert sorted(calls) == ["mBR0.wav", "mHO5.wav", "mPO1.wav"]  # once per music id
    assert ds.window_counts.tolist() == [14, 15, 1, 0]
    item = ds[16]
    assert item.music.shape == (150, 2)
    np.testing.assert_array_equal(item.music[:, 0].numpy(), np.arange(item.start, item.start + 150))
    batch = next(iter(DataLoader(ds, batch_size=4, collate_fn=collate_dance_windows)))
    assert batch.motion.shape == (4, 150, 151) and batch.music.shape == (4, 150, 2)
    assert batch.start.tolist() == [0, 15, 30, 45] and batch.sequence.tolist() == [0, 0, 0, 0]


def test_real_music_features(dataset_root):
    root, _ = dataset_root
    ds = AistppWindowDataset(root, split="val", protocol="edge", music_kind="fact35")
    assert len(ds) == 1 and ds[0].music.shape == (150, 35)
    with pytest.raises(ConfigError, match="unknown music feature kind"):
        AistppWindowDataset(root, split="val", music_kind="mel")


def test_missing_files_raise_format_error(dataset_root):
    root, _ = dataset_root
    (root / "music" / "mHO5.wav").unlink()
    with pytest.raises(FormatError, match=r"mHO5\.wav: music file of gHO_sBM_cAll_d20_mHO5_ch02 does not exist"):
        AistppWindowDataset(root, split="val")
    assert len(AistppWindowDataset(root, split="val", cap_by_audio=False)) == 1
    (root / "motions" / "gHO_sBM_cAll_d20_mHO5_ch02.pkl").unlink()
    with pytest.raises(FormatError, match=r"gHO_sBM_cAll_d20_mHO5_ch02\.pkl: motion file does not exist"):
        AistppWindowDataset(root, split="val", cap_by_audio=False)
    with pytest.raises(ConfigError, match="protocol must be one of edge, enchantdance"):
        AistppWindowDataset(root, split="test", protocol="bailando")  # type: ignore[arg-type]


def test_collate_rejects_mixed_items(dataset_root):
    root, _ = dataset_root
    ds = AistppWindowDataset(root, split="test")
    with pytest.raises(ConfigError, match="empty"):
        collate_dance_windows([])
    item = ds[0]
    mixed = [item, type(item)(motion=item.motion, music=torch.zeros(150, 2), genre=0, sequence=0, start=0)]
    with pytest.raises(ConfigError, match="some windows carry music"):
        collate_dance_windows(mixed)


def test_check_reports_a_usable_dataset(dataset_root):
    root, _ = dataset_root
    report = check_aistpp(root)
    assert report.ok, report.summary()
    c = report.counts
    assert c["motions"] == 5 and c["ignored"] == 1 and c["music_files"] == 3
    assert c["split_train"] == 5 and c["usable_train"] == 4 and c["usable_test"] == 1
    assert c["windows_edge_train"] == 30 and c["windows_enchantdance_train"] == 28
    assert c["windows_edge_test"] == 14
    assert any("shorter than motion gBR_sFM" in w for w in report.warnings)


def test_check_names_every_broken_file(dataset_root):
    root, _ = dataset_root
    _pickle(root / "motions" / "gBR_sBM_cAll_d04_mBR0_ch01.pkl", {"smpl_poses": np.zeros((3, 72))})
    (root / "motions" / "gHO_sBM_cAll_d20_mHO5_ch02.pkl").unlink()
    (root / "music" / "mPO1.wav").write_bytes(b"not audio")
    _pickle(root / "motions" / "not_a_name.pkl", {})
    (root / "splits" / "crossmodal_test.txt").unlink()
    report = check_aistpp(root)
    assert not report.ok
    text = "\n".join(report.errors)
    assert "gBR_sBM_cAll_d04_mBR0_ch01.pkl: motion pickle lacks smpl_trans" in text
    assert "gHO_sBM_cAll_d20_mHO5_ch02.pkl: motion of train sequence gHO_sBM_cAll_d20_mHO5_ch02 does not exist" in text
    assert "mPO1.wav" in text
    assert "not_a_name" in text
    assert "crossmodal_test.txt: split file does not exist" in text
    assert "NOT usable" in report.summary()
    assert not check_aistpp(root / "nowhere").ok


def test_a_motion_only_folder_is_usable_for_motion_work(dataset_root):
    import shutil

    root, _ = dataset_root
    shutil.rmtree(root / "music")
    report = check_aistpp(root)
    assert report.ok and report.usable_for == "motion work (no music)", report.summary()
    assert "usable for motion work" in report.summary()
    c = report.counts
    assert c["files"] == 5 and c["ignored"] == 1 and c["used"] == 4 and c["usable_train"] == 4
    assert c["windows_edge_train"] == c["music_files"] == "needs music"
    songs = [w for w in report.warnings if "no music folder" in w]
    assert len(songs) == 1 and "3 AIST Dance DB songs" in songs[0] and not any(".wav" in e for e in report.errors)


def test_wavs_folder_and_the_ignore_list_beside_the_splits(dataset_root):
    root, _ = dataset_root
    (root / "music").rename(root / "wavs")
    (root / "ignore_list.txt").rename(root / "splits" / "ignore_list.txt")  # where EDGE ships it
    report = check_aistpp(root)
    assert report.ok and report.usable_for is None, report.summary()
    assert report.counts["music_files"] == 3 and report.counts["ignored"] == 1 and report.counts["usable_train"] == 4
    assert IGNORED not in aistpp_sequences(root, "train")
    assert AistppWindowDataset(root, split="test").music_dir == root / "wavs"


def test_an_unreadable_motion_on_the_ignore_list_is_ignored_not_an_error(dataset_root):
    root, _ = dataset_root
    write_aistpp_motion(root / "motions" / f"{IGNORED}.pkl", smpl_poses=np.zeros((4, 72)),
                        smpl_trans=np.zeros((4, 3)), smpl_scaling=np.array([1.0]))
    raw = pickle.loads((root / "motions" / f"{IGNORED}.pkl").read_bytes())
    raw["smpl_scaling"] = np.array([-296.7])  # as gBR_sFM_cAll_d04_mBR4_ch07 of the release
    (root / "motions" / f"{IGNORED}.pkl").write_bytes(pickle.dumps(raw))
    report = check_aistpp(root)
    assert report.ok, report.summary()
    assert report.counts["files"] == 5 and report.counts["motions"] == 4 and report.counts["ignored"] == 1
    assert report.counts["used"] == 4
    assert any(w.startswith("ignored (on the ignore list), not read:") and "smpl_scaling" in w
               for w in report.warnings)
    # the same file off the ignore list is an error
    (root / "ignore_list.txt").write_text("")
    assert any("smpl_scaling" in e for e in check_aistpp(root).errors)


@pytest.mark.data
def test_real_aistpp_folder_counts():
    """$CHOREOCAM_AISTPP: the AIST++ annotations (motions/, splits/ as EDGE has them): 1,408 files, 45 ignored,
    1,363 used."""
    folder = os.environ.get("CHOREOCAM_AISTPP")
    if not folder:
        pytest.skip("set CHOREOCAM_AISTPP to the AIST++ annotation folder")
    report = check_aistpp(folder)
    assert report.ok, report.summary()
    c = report.counts
    assert (c["files"], c["ignored"], c["used"]) == (1408, 45, 1363), c
    assert (c["usable_train"], c["usable_test"]) == (952, 20), c
