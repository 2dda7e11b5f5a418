from __future__ import annotations

import numpy as np
import pytest
from torch.utils.data import DataLoader

from choreocam.core.errors import ConfigError, FormatError
from choreocam.data.aistpp import collate_dance_windows
from choreocam.data.choreospectrum import (
    CHOREOSPECTRUM_ITEM,
    ChoreoSpectrumDataset,
    check_choreospectrum,
    choreospectrum_sequences,
    read_choreospectrum_sequence,
    write_choreospectrum_sequence,
    write_choreospectrum_split,
)
from choreocam.data.representations import ENCHANTDANCE_219, decode_enchantdance219, encode_enchantdance219
from choreocam.data.windows import WindowSpec

D = 8
ITEMS = {"pop_000": 200, "ballet_001": 450, "house_002": 150, "latin_003": 200}


def _motion(rng, frames):
    poses = rng.normal(size=(frames, 24, 3)) * 0.3
    trans = rng.normal(size=(frames, 3))
    return encode_enchantdance219(poses, trans).astype(np.float32)


@pytest.fixture
def root(tmp_path, rng):
    root = tmp_path / "cs3d"
    for name, frames in ITEMS.items():
        write_choreospectrum_sequence(root, name, motion_219=_motion(rng, frames),
                                      features=rng.normal(size=(frames, D)).astype(np.float32))
    write_choreospectrum_split(root, "train", ["pop_000", "ballet_001", "house_002"])
    write_choreospectrum_split(root, "test", ["latin_003"])
    return root


def test_sequence_round_trip(tmp_path, rng):
    motion = _motion(rng, 30)
    feats = rng.normal(size=(30, 4800)).astype(np.float32)
    m_path, f_path = write_choreospectrum_sequence(tmp_path, "x", motion_219=motion, features=feats)
    assert m_path == tmp_path / "smpl" / "x.npy" and f_path == tmp_path / "feature" / "x.npy"
    assert np.load(m_path).shape == (30, 219)  # the reference's file: (T, 219)
    m, f = read_choreospectrum_sequence(tmp_path, "x")
    np.testing.assert_array_equal(m, motion)
    np.testing.assert_array_equal(f, feats)
    write_choreospectrum_split(tmp_path, "train", ["x"])
    assert choreospectrum_sequences(tmp_path, "train") == ["x"]


def test_writer_validates(tmp_path):
    with pytest.raises(ConfigError, match=r"motion_219 must have shape \(T, 219\)"):
        write_choreospectrum_sequence(tmp_path, "a", motion_219=np.zeros((5, 216)), features=np.zeros((5, 3)))
    with pytest.raises(ConfigError, match=r"features must have shape \(5, D\)"):
        write_choreospectrum_sequence(tmp_path, "a", motion_219=np.zeros((5, 219)), features=np.zeros((4, 3)))
    with pytest.raises(ConfigError, match="plain file stem"):
        write_choreospectrum_sequence(tmp_path, "../a", motion_219=np.zeros((5, 219)), features=np.zeros((5, 3)))
    with pytest.raises(ConfigError, match="finite"):
        write_choreospectrum_sequence(tmp_path, "a", motion_219=np.full((5, 219), np.nan), features=np.zeros((5, 3)))


def test_windows_keep_the_root_translation(root):
    ds = ChoreoSpectrumDataset(root, split="train")
    expected = [max(0, (n - 200) // 200 + 1) for n in (200, 450, 150)]
    assert ds.window_counts.tolist() == expected == [1, 2, 0] and len(ds) == 3
    motion, feats = read_choreospectrum_sequence(root, "ballet_001")
    item = ds[2]
    assert (item.sequence, item.start, item.genre) == (1, 200, -1)
    assert item.motion.shape == (200, 219) and item.music.shape == (200, D)
    np.testing.assert_array_equal(item.motion.numpy(), motion[200:400])
    np.testing.assert_array_equal(item.motion[:, ENCHANTDANCE_219.root].numpy(), motion[200:400, :3])
    np.testing.assert_array_equal(item.music.numpy(), feats[200:400])
    frames = decode_enchantdance219(item.motion.numpy())
    assert frames.translation.shape == (200, 3)
    batch = next(iter(DataLoader(ds, batch_size=3, collate_fn=collate_dance_windows)))
    assert batch.motion.shape == (3, 200, 219) and batch.music.shape == (3, 200, D)
    overlapping = ChoreoSpectrumDataset(root, split="train", window=WindowSpec(100, 50, fps=20.0),
                                        genre_of=lambda n: len(n))
    assert overlapping.window_counts.tolist() == [3, 8, 2] and overlapping[0].genre == len("pop_000")
    assert CHOREOSPECTRUM_ITEM.fps == 20.0


def test_malformed_items_raise_format_error_naming_the_file(root, rng):
    np.save(root / "feature" / "pop_000.npy", np.zeros((199, D), np.float32))
    with pytest.raises(FormatError, match=r"feature/pop_000\.npy: 199 feature frames but pop_000\.npy has 200"):
        ChoreoSpectrumDataset(root, split="train")
    (root / "feature" / "pop_000.npy").write_bytes(b"garbage")
    with pytest.raises(FormatError, match=r"pop_000\.npy: not a readable \.npy array"):
        read_choreospectrum_sequence(root, "pop_000")
    (root / "feature" / "pop_000.npy").unlink()
    with pytest.raises(FormatError, match=r"feature/pop_000\.npy: feature file does not exist"):
        read_choreospectrum_sequence(root, "pop_000")
    np.save(root / "smpl" / "latin_003.npy", np.zeros((200, 216), np.float32))
    with pytest.raises(FormatError, match=r"smpl/latin_003\.npy: motion must have shape \(T, 219\)"):
        ChoreoSpectrumDataset(root, split="test")
    np.save(root / "smpl" / "latin_003.npy", np.full((200, 219), np.nan, np.float32))
    with pytest.raises(FormatError, match="latin_003.npy: motion contains NaN"):
        read_choreospectrum_sequence(root, "latin_003")
    np.save(root / "smpl" / "latin_003.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(FormatError, match=r"latin_003\.npy: not a readable \.npy array"):
        read_choreospectrum_sequence(root, "latin_003")
    with pytest.raises(FormatError, match=r"val\.txt: name list does not exist"):
        ChoreoSpectrumDataset(root, split="val")


def test_feature_widths_must_agree(root, rng):
    write_choreospectrum_sequence(root, "house_002", motion_219=_motion(rng, 150), features=np.zeros((150, D + 1)))
    with pytest.raises(FormatError, match=r"house_002\.npy: 9 feature columns, but earlier items have 8"):
        ChoreoSpectrumDataset(root, split="train")


def test_check_a_usable_dataset(root):
    report = check_choreospectrum(root)
    assert report.ok, report.summary()
    c = report.counts
    assert c["items"] == 4 and c["feature_dim"] == D and c["windows_train"] == 3 and c["windows_test"] == 1
    assert c["split_train"] == 3 and c["minutes"] == round(1000 / 20 / 60, 3)
    assert any("450 frames, not the 200" in w for w in report.warnings)


def test_check_names_every_broken_file(root, rng):
    np.save(root / "feature" / "pop_000.npy", np.zeros((10, D), np.float32))
    (root / "feature" / "latin_003.npy").unlink()
    write_choreospectrum_sequence(root, "extra", motion_219=_motion(rng, 200), features=np.zeros((200, 3)))
    (root / "smpl" / "orphan.npy").write_bytes(b"x")
    report = check_choreospectrum(root, splits=("train", "test", "val"))
    assert not report.ok
    text = "\n".join(report.errors)
    assert "feature/pop_000.npy: 10 feature frames but pop_000.npy has 200" in text
    assert "feature/latin_003.npy: file of test item latin_003 does not exist" in text
    assert "feature widths differ" in text and "extra.npy" in text
    assert "val.txt: split file does not exist" in text
    assert any("orphan.npy: no matching feature/orphan.npy" in w for w in report.warnings)
    assert any("in no split" in w for w in report.warnings)
    assert not check_choreospectrum(root / "nowhere").ok
