"""The synthetic DCM: deterministic per seed, the raw layout and split files like DCM's, builds and checks."""

from __future__ import annotations

import json

import pytest

from choreocam.core.errors import ConfigError, UsageError
from choreocam.data.dcm import check_dcm, check_dcm_raw
from choreocam.data.dcm_build import MAX_PIECE_FRAMES, MIN_PIECE_FRAMES, read_dcm_splits
from choreocam.pipelines.synth_dcm import synth_dcm


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    base = tmp_path_factory.mktemp("synth")
    a = synth_dcm(base / "a", preset="tiny", seed=3)
    b = synth_dcm(base / "b", preset="tiny", seed=3, build=False)
    return a, b


def _files(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_deterministic_per_seed(pair):
    a, b = pair
    assert _files(a.raw_dir) == _files(b.raw_dir)
    assert _files(a.splits_dir) == _files(b.splits_dir)
    assert (a.out_dir / "model.pmx").read_bytes() == (b.out_dir / "model.pmx").read_bytes()


def test_layout_split_files_and_build(pair):
    a, _ = pair
    for seq in a.sequences:
        i = seq["seq"]
        for f in (f"a{i}.wav", f"c{i}.vmd", f"m{i}.vmd"):
            assert (a.raw_dir / f"amc{i}" / f).is_file()
    splits = read_dcm_splits(a.splits_dir)
    assert set(splits.music_categories) == {"Chinese", "Japanese", "Korean", "English"}
    assert all(splits.lists[s] for s in ("Train", "Validation", "Test"))
    cut = [v for v in splits.long2short.values() if v]
    assert cut, "the 40-s song is cut"
    for pieces in cut:
        for k, (s, e) in enumerate(pieces):
            assert e - s <= MAX_PIECE_FRAMES and (e - s >= MIN_PIECE_FRAMES or k == len(pieces) - 1)
    sizes = json.loads((a.splits_dir / "file_size.json").read_text())
    assert sizes["audio_file_size"]["a0.wav"] == (a.raw_dir / "amc0" / "a0.wav").stat().st_size
    assert a.build.counts["pieces_written"] == sum(len(v) for v in splits.lists.values())
    assert check_dcm(a.release_dir).ok and check_dcm_raw(a.raw_dir).ok


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match="unknown synthetic DCM preset 'huge'"):
        synth_dcm(tmp_path / "x", preset="huge")
    with pytest.raises(ConfigError, match="minutes"):
        synth_dcm(tmp_path / "x", minutes=-1)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "f").write_text("x")
    with pytest.raises(UsageError, match="not empty"):
        synth_dcm(tmp_path / "full")
