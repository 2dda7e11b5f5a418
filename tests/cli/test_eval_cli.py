from __future__ import annotations

import json

import numpy as np

from choreocam.cli.main import main
from tests.pipelines.test_evaluate import _TEST, _aistpp, _dcm_test, _gt_joints, _result_dir


def test_eval_camera_command(tmp_path, capsys):
    gt = _dcm_test(tmp_path)
    pred = _result_dir(tmp_path, gt, "res", noise=0.5)
    out = tmp_path / "out"
    assert main(["eval", "camera", "--gt", str(gt), "--pred", str(pred), "--no-plots", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "FID_k" in text and "DMR" in text and text.index("Ground Truth") < text.index("| res")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["kind"] == "camera"
    assert main(["eval", "camera", "--gt", str(gt), "--run", "oops", "-o", str(out)]) == 2
    assert "--run must be WEIGHT=FOLDER" in capsys.readouterr().err
    assert main(["eval", "camera", "--gt", str(gt)]) == 2
    assert "give one of --pred FOLDER" in capsys.readouterr().err


def test_eval_dance_command(tmp_path, capsys):
    aist = _aistpp(tmp_path)
    pred = tmp_path / "pred"
    pred.mkdir()
    for name in _TEST:
        np.savez(pred / f"{name}.npz", joints=_gt_joints(aist, name), fps=60.0, up="y")
    assert main(["eval", "dance", "--gt", str(aist), "--pred", str(pred), "--protocol", "bailando",
                 "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "FID_k" in text and "bailando" in text.lower()
    assert main(["eval", "dance", "--gt", str(aist), "--pred", str(pred), "--protocol", "nope"]) == 2
    assert "nope" in capsys.readouterr().err
