"""The no-music flag through the build and the window dataset (pieces assembled without their song)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from choreocam.core.errors import FormatError
from choreocam.data.dcm import DcmWindowDataset, no_music_pieces, piece_music, read_dcm_piece
from choreocam.data.dcm_build import DcmSplits, read_dcm_splits, write_dcm_splits
from tests.fixtures.dcm_builders import own_release


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    return own_release(tmp_path_factory.mktemp("own"))


def test_build_lists_the_pieces_without_music(release):
    assert json.loads((release / "Train" / "no_music.json").read_text()) == ["U_2"]
    assert not (release / "Test" / "no_music.json").exists()
    assert no_music_pieces(release, "Train") == {"U_2"} and no_music_pieces(release, "Test") == set()
    assert read_dcm_piece(release, "Train", "U_2").has_music is False
    assert read_dcm_piece(release, "Train", "J_0").has_music is True


def test_windows_carry_music_available(release):
    ds = DcmWindowDataset(release, split="Train", music="fact35")
    assert [str(p) for p in ds.pieces] == ["J_0", "J_1", "U_2"] and ds.piece_has_music.tolist() == [True, True, False]
    batch = ds.get_batch(np.arange(len(ds)))
    want = torch.from_numpy(ds.piece_has_music[ds.window_piece])
    assert batch["music_available"].dtype == torch.bool and torch.equal(batch["music_available"], want)
    silent = ~batch["music_available"]
    assert silent.any() and batch["music"][silent].abs().max() == 0  # never analysed as music: zeros
    assert batch["music"][~silent].abs().max() > 0
    assert ds[int(np.flatnonzero(ds.window_piece == 2)[0])]["music_available"].item() is False
    assert piece_music(read_dcm_piece(release, "Train", "U_2"), "fact35").any() == 0


def test_no_music_file_errors(release, tmp_path):
    splits = DcmSplits(music_categories={"Japanese": [0]}, long2short={0: []},
                       lists={"Train": ["J_0"], "Validation": [], "Test": []}, no_music=[0])
    write_dcm_splits(splits, tmp_path / "s")
    assert read_dcm_splits(tmp_path / "s").no_music == [0]
    (tmp_path / "s" / "no_music.json").write_text(json.dumps([7]))
    with pytest.raises(FormatError, match=r"no_music.json: sequences \[7\] are not in music_categories.json"):
        read_dcm_splits(tmp_path / "s")
    (tmp_path / "s" / "no_music.json").write_text(json.dumps({"0": True}))
    with pytest.raises(FormatError, match="no_music.json: expected a list of sequence ids"):
        read_dcm_splits(tmp_path / "s")
    bad = release / "Test" / "no_music.json"
    try:
        bad.write_text(json.dumps(["J_9"]))
        with pytest.raises(FormatError, match="no_music.json: names pieces that are not in the split: J_9"):
            DcmWindowDataset(release, split="Test", music=None)
    finally:
        bad.unlink()
