"""Evaluation plots: PNG files written atomically, bad inputs refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from choreocam.core.errors import ConfigError  # noqa: E402
from choreocam.render.plots import plot_feature_distributions, plot_shot_size_histogram, plot_tradeoff  # noqa: E402

_PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path: Path) -> bool:
    return path.is_file() and path.read_bytes()[:8] == _PNG and path.stat().st_size > 1000


def _no_temp_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_feature_distributions(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    gt, pred = rng.normal(size=(200, 10)), rng.normal(0.5, 1.2, size=(80, 10))
    out = plot_feature_distributions(pred, gt, tmp_path / "k.png", names=[f"f{i}" for i in range(10)], title="t")
    assert out == tmp_path / "k.png" and _is_png(out) and _no_temp_files(tmp_path)
    wide = plot_feature_distributions(rng.normal(size=(30, 72)), rng.normal(size=(40, 72)), tmp_path / "w.png",
                                      max_dims=6)
    assert _is_png(wide)
    const = plot_feature_distributions(np.ones((5, 2)), np.ones((5, 2)), tmp_path / "c.png")  # degenerate bins
    assert _is_png(const)


def test_feature_distributions_bad_inputs(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="pred has 3 dimensions but gt has 2"):
        plot_feature_distributions(np.zeros((4, 3)), np.zeros((4, 2)), tmp_path / "x.png")
    with pytest.raises(ConfigError, match="names: expected 2 names"):
        plot_feature_distributions(np.zeros((4, 2)), np.zeros((4, 2)), tmp_path / "x.png", names=["a"])
    with pytest.raises(ConfigError, match="finite"):
        plot_feature_distributions(np.full((4, 2), np.nan), np.zeros((4, 2)), tmp_path / "x.png")
    with pytest.raises(ConfigError, match="PNG"):
        plot_feature_distributions(np.zeros((4, 2)), np.zeros((4, 2)), tmp_path / "x.jpg")
    assert not (tmp_path / "x.png").exists()


def test_shot_size_histogram(tmp_path: Path) -> None:
    out = plot_shot_size_histogram({"Ground Truth": [0.2, 0.3, 0.3, 0.1, 0.1], "ours": [5, 1, 1, 1, 2]},
                                   tmp_path / "s.png")
    assert _is_png(out) and _no_temp_files(tmp_path)
    with pytest.raises(ConfigError, match="expected 5 non-negative values"):
        plot_shot_size_histogram({"a": [1, 2]}, tmp_path / "bad.png")
    with pytest.raises(ConfigError, match="non-empty mapping"):
        plot_shot_size_histogram({}, tmp_path / "bad.png")


def test_tradeoff(tmp_path: Path) -> None:
    weights = [3.0, 1.0, 2.0]
    runs = [{"FID_k": 3.0 + w, "FID_s": 0.3 * w, "Dist_k": 1.0 + 0.2 * w, "Dist_s": 1.2, "DMR": 0.01 * w}
            for w in weights]
    runs[1]["FID_s"] = None  # a missing value is skipped, not an error
    out = plot_tradeoff(weights, runs, tmp_path / "tradeoff.png", gt={"Dist_k": 3.2, "Dist_s": 1.7})
    assert _is_png(out)
    with pytest.raises(ConfigError, match="one mapping per weight"):
        plot_tradeoff([1.0, 2.0], runs, tmp_path / "t.png")
    with pytest.raises(ConfigError, match="at least one guidance weight"):
        plot_tradeoff([], [], tmp_path / "t.png")
    with pytest.raises(ConfigError, match="same number"):
        plot_tradeoff([1.0], runs[:1], tmp_path / "t.png", quality=("FID_k",), diversity=())
