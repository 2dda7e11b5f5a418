"""The evaluation suite: protocols, rows, aggregation and tables on synthetic sequences with known answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from choreocam.core.errors import ConfigError
from choreocam.evaluation.suite import (
    CAMERA_COLUMNS,
    DANCE_COLUMNS,
    DANCE_PROTOCOLS,
    GT_LABEL,
    CameraPiece,
    DanceSequence,
    MetricReport,
    aggregate_runs,
    clip_windows,
    evaluate_camera,
    evaluate_dance,
    markdown_table,
    resample_joints,
)
from choreocam.geometry.smpl import SMPL_REST_POSITIONS, y_up_to_z_up


def _dance(n: int, seed: int, *, amp: float = 1.0) -> np.ndarray:
    """(n, 24, 3) y-up joints: the rest pose, per-joint sinusoids and a slow walk."""
    r = np.random.default_rng(seed)
    t = np.arange(n)[:, None, None]
    period = r.uniform(20, 60, (1, 24, 3))
    wave = 0.1 * amp * np.sin(2 * np.pi * t / period + r.uniform(0, 6, (1, 24, 3)))
    return SMPL_REST_POSITIONS[None] + wave + np.array([0.002, 0.0, 0.0]) * t


def _camera(n: int, seed: int, *, away: bool = False) -> CameraPiece:
    """An orbiting camera looking at (or away from) a dancer of 60 joints near (0, 10, 0)."""
    r = np.random.default_rng(seed)
    t = np.arange(n)
    joints = np.array([0.0, 10.0, 0.0]) + r.normal(0, 2.0, (1, 60, 3)) + 0.3 * np.sin(t / 9.0)[:, None, None]
    ang = t / 40.0 + seed
    eye = np.stack([30 * np.sin(ang), 10 + 2 * np.sin(t / 17.0), 30 * np.cos(ang)], axis=1)
    target = np.array([0.0, 10.0, 0.0])
    facing = target - eye if not away else eye - target
    facing /= np.linalg.norm(facing, axis=1, keepdims=True)
    right = np.cross(facing, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    up = np.cross(right, facing)
    fov = 30 + 5 * np.sin(t / 23.0)
    return CameraPiece(eye, right, up, facing, fov, joints, name=f"{seed}_0")


# -- helpers ---------------------------------------------------------------------------------------------------
def test_resample_joints_known_answers() -> None:
    j = _dance(240, 0)
    np.testing.assert_array_equal(resample_joints(j, fps=60, target_fps=30), j[::2])
    up = resample_joints(j[::2], fps=30, target_fps=60)
    assert up.shape == (240, 24, 3)
    np.testing.assert_allclose(up[::2], j[::2])
    np.testing.assert_allclose(up[1:-1:2], 0.5 * (j[0:-2:2] + j[2::2]))
    with pytest.raises(ConfigError, match="shape"):
        resample_joints(np.zeros((5, 3)), fps=60, target_fps=30)
    with pytest.raises(ConfigError, match="target_fps must be a positive number"):
        resample_joints(j, fps=60, target_fps=0)


def test_clip_windows() -> None:
    assert clip_windows(700, length=300, stride=150) == [(0, 300), (150, 450), (300, 600)]
    assert clip_windows(200, length=300, stride=150) == [(0, 200)]
    assert clip_windows(50, length=None, stride=None) == [(0, 50)]
    with pytest.raises(ConfigError, match="positive"):
        clip_windows(10, length=5, stride=0)


# -- dance -----------------------------------------------------------------------------------------------------
def test_dance_identical_sets_give_zero_fid_and_gt_diversity() -> None:
    gt = [_dance(400, i) for i in range(6)]
    rep = evaluate_dance(gt, gt, protocol="bailando", gt_test=gt, extras=False)
    assert rep.kind == "dance" and rep.protocol == "bailando" and rep.columns == DANCE_COLUMNS
    assert rep.labels == [GT_LABEL, "Prediction"]
    p, g = rep.rows["Prediction"], rep.rows[GT_LABEL]
    assert abs(p["FID_k"]) < 1e-3 and abs(p["FID_g"]) < 1e-3 and abs(g["FID_k"]) < 1e-3
    assert p["Div_k"] == pytest.approx(g["Div_k"]) and p["Div_g"] == pytest.approx(g["Div_g"])
    assert p["BAS"] is None  # no beats given
    assert rep.features["Prediction"]["kinetic"].shape == (6, 72)
    assert rep.features["Prediction"]["geometric"].shape == (6, 32)


def test_dance_differs_from_gt() -> None:
    gt = [_dance(400, i) for i in range(6)]
    pred = [_dance(400, 50 + i, amp=0.2) for i in range(5)]
    rep = evaluate_dance(pred, gt, extras=False)
    assert rep.rows["Prediction"]["FID_k"] > 1.0
    assert rep.rows[GT_LABEL]["FID_k"] is None  # no test dances: the GT row has no FID


def test_bailando_truncates_predictions_to_1200_frames() -> None:
    from choreocam.evaluation.motion_features import dance_kinetic_features

    gt = [_dance(300, i) for i in range(4)]
    long = [_dance(1500, 10 + i) for i in range(3)]
    rep = evaluate_dance(long, gt, extras=False)
    first = long[0][:1200] - long[0][:1, :1]
    np.testing.assert_allclose(rep.features["Prediction"]["kinetic"][0], dance_kinetic_features(first), rtol=1e-6)
    assert rep.counts["pred_samples"] == 3


def test_z_up_input_matches_y_up_input() -> None:
    gt = [_dance(300, i) for i in range(4)]
    pred = [_dance(300, 20 + i) for i in range(3)]
    a = evaluate_dance(pred, gt, extras=False)
    b = evaluate_dance([DanceSequence(np.asarray(y_up_to_z_up(p)), fps=60, up="z") for p in pred], gt, extras=False)
    for k in ("FID_k", "FID_g", "Div_k", "Div_g", "PFC"):
        assert a.rows["Prediction"][k] == pytest.approx(b.rows["Prediction"][k], rel=1e-9)


def test_edge_protocol_clips_and_30fps_input() -> None:
    gt = [_dance(700, i) for i in range(3)]
    pred = [DanceSequence(_dance(700, 30 + i)[::2], fps=30, up="y") for i in range(2)]
    rep = evaluate_dance(pred, gt, protocol="edge")
    assert rep.counts["gt_samples"] == 9  # 3 clips of 300 frames every 150 per sequence
    assert rep.counts["pred_samples"] == 6  # 350 frames at 30 fps → 700 at 60 fps → 3 clips
    assert set(rep.extras["Prediction"]) == {"foot_skating", "freezing", "jitter"}


def test_bas_is_one_when_music_beats_are_the_motion_beats() -> None:
    from choreocam.evaluation.beat_align import motion_beats

    gt = [_dance(400, i) for i in range(4)]
    pred = [_dance(400, 40 + i) for i in range(3)]
    seqs = [DanceSequence(p, beats=motion_beats(p - p[:1, :1])) for p in pred]
    rep = evaluate_dance(seqs, gt, extras=False)
    assert rep.rows["Prediction"]["BAS"] == pytest.approx(1.0)
    shifted = [DanceSequence(p, beats=motion_beats(p) + 9) for p in pred]
    assert evaluate_dance(shifted, gt, extras=False).rows["Prediction"]["BAS"] < 0.5


def test_pfc_of_a_still_body_is_zero() -> None:
    still = [np.repeat(SMPL_REST_POSITIONS[None], 300, axis=0) for _ in range(3)]
    gt = [_dance(300, i) for i in range(4)]
    rep = evaluate_dance(still, gt, extras=False)
    assert rep.rows["Prediction"]["PFC"] == 0.0
    assert rep.rows[GT_LABEL]["PFC"] > 0.0


def test_dance_bad_inputs() -> None:
    gt = [_dance(300, i) for i in range(3)]
    with pytest.raises(ConfigError, match="dance protocol must be one of"):
        evaluate_dance(gt, gt, protocol="fact")
    with pytest.raises(ConfigError, match=r"pred\[0\]: joints must have shape"):
        evaluate_dance([np.zeros((10, 22, 3))], gt)
    with pytest.raises(ConfigError, match="at least one sequence"):
        evaluate_dance([], gt)
    with pytest.raises(ConfigError, match="at least 2"):
        evaluate_dance(gt[:1], gt)
    with pytest.raises(ConfigError, match="label"):
        evaluate_dance(gt, gt, label=GT_LABEL)


def test_protocols_state_their_rules() -> None:
    assert DANCE_PROTOCOLS["bailando"].pred_frames == 1200 and DANCE_PROTOCOLS["bailando"].bas_full_length
    assert DANCE_PROTOCOLS["edge"].clip_frames == 300 and DANCE_PROTOCOLS["edge"].clip_stride == 150
    assert DANCE_PROTOCOLS["enchantdance"].pfc_up == "y"


# -- camera ----------------------------------------------------------------------------------------------------
def test_camera_identical_sets() -> None:
    gt = [_camera(300, i) for i in range(3)]
    rep = evaluate_camera(gt, gt)
    p, g = rep.rows["Prediction"], rep.rows[GT_LABEL]
    assert rep.columns == CAMERA_COLUMNS and rep.protocol == "dancecamera3d"
    assert abs(p["FID_k"]) < 1e-3 and abs(p["FID_s"]) < 1e-3 and p["LCD"] == 0.0
    assert p["Dist_k"] == pytest.approx(g["Dist_k"]) and p["DMR"] == g["DMR"] < 0.05
    assert g["FID_k"] is None and g["LCD"] is None
    assert rep.counts["gt_chunks"] == 12
    assert rep.features[GT_LABEL]["shot"].shape == (3 * 299, 2)
    assert {"cuts_per_min", "shot_size_tv", "face_on_screen", "hands_on_screen"} <= set(rep.extras["Prediction"])
    assert rep.extras["Prediction"]["shot_size_tv"] == 0.0


def test_camera_aimed_away_misses_the_dancer() -> None:
    gt = [_camera(300, i) for i in range(3)]
    away = [_camera(300, i, away=True) for i in range(3)]
    rep = evaluate_camera(away, gt)
    assert rep.rows["Prediction"]["DMR"] == 1.0
    assert rep.rows["Prediction"]["LCD"] > 0.5


def test_camera_pairs_by_name() -> None:
    gt = [_camera(300, i) for i in range(3)]
    pred = [gt[2], gt[0]]  # a subset, reordered: LCD still compares each with its own piece
    assert evaluate_camera(pred, gt, extras=False).rows["Prediction"]["LCD"] == 0.0
    stray = _camera(300, 7)
    with pytest.raises(ConfigError, match="no ground-truth piece named 7_0"):
        evaluate_camera([stray, gt[0]], gt)
    with pytest.raises(ConfigError, match="expected a CameraPiece"):
        evaluate_camera([np.zeros((3, 3))], gt)


# -- reports ---------------------------------------------------------------------------------------------------
def _report(fid: float, extra: float) -> MetricReport:
    return MetricReport(kind="camera", protocol="dancecamera3d", description="test", columns=("FID_k", "DMR"),
                        rows={GT_LABEL: {"FID_k": None, "DMR": 0.0}, "ours": {"FID_k": fid, "DMR": 0.5}},
                        extras={GT_LABEL: {"cuts_per_min": 10.0}, "ours": {"cuts_per_min": extra}},
                        features={GT_LABEL: {"kinetic": np.zeros((2, 10))}, "ours": {"kinetic": np.ones((3, 10))}},
                        meta={"seed": int(fid)})


def test_aggregate_runs_mean_and_std() -> None:
    agg = aggregate_runs([_report(1.0, 4.0), _report(3.0, 6.0)])
    assert agg.n_runs == 2
    assert agg.rows["ours"]["FID_k"] == 2.0 and agg.std["ours"]["FID_k"] == pytest.approx(np.sqrt(2.0))
    assert agg.rows[GT_LABEL]["FID_k"] is None
    assert agg.extras["ours"]["cuts_per_min"] == 5.0
    assert agg.features["ours"]["kinetic"].shape == (6, 10) and agg.features[GT_LABEL]["kinetic"].shape == (2, 10)
    text = markdown_table(agg)
    assert "2.000 ± 1.414" in text and "mean ± std over 2 runs" in text
    single = aggregate_runs([_report(1.0, 4.0)])
    assert single.std == {} and single.n_runs == 1
    other = _report(1.0, 1.0)
    other.protocol = "bailando"
    with pytest.raises(ConfigError, match="cannot be averaged"):
        aggregate_runs([_report(1.0, 1.0), other])
    with pytest.raises(ConfigError, match="at least one report"):
        aggregate_runs([])


def test_markdown_table_gt_first_and_protocol_under() -> None:
    text = markdown_table(_report(1.5, 2.0))
    lines = text.splitlines()
    assert lines[0].startswith("| Method | FID_k↓ | DMR↓")
    assert lines[2].startswith(f"| {GT_LABEL} | – | 0.0000")
    assert lines[3].startswith("| ours | 1.500")
    assert any(line.startswith("Protocol: dancecamera3d — test") for line in lines)
    assert "cuts_per_min" in text
    with pytest.raises(ConfigError, match="MetricReport"):
        markdown_table({"rows": {}})  # type: ignore[arg-type]


def test_to_dict_is_json_and_has_reference_keys() -> None:
    gt = [_camera(300, i) for i in range(2)]
    d = evaluate_camera(gt, gt, label="ours").to_dict()
    json.dumps(d)
    assert d["rows"][GT_LABEL]["FID_k"] is None
    assert set(d["dancecamera3d"]["result"]) == {"fid_k_res", "div_k_res", "fid_s_res", "div_s_res", "res_dmr", "lcd"}
    assert d["dancecamera3d"]["test"]["div_k_test"] == d["rows"][GT_LABEL]["Dist_k"]
    assert "features" not in d
    assert set(d["meta"]["shot_size_histogram"]["ours"]) == {"close_up", "medium", "long", "extreme_long", "absent"}
