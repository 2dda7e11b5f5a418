"""Scoring folders of results: read predictions and ground truth, run the suite, write tables and plots.

Camera (:func:`evaluate_camera_dirs`): ``gt_dir`` is the DCM test layout (spec dancecamera3d.md §4.1,
§8) — a split folder with ``CameraCentric/c{id}[_{piece}].json`` and
``Simplified_MotionGlobalTransform/m{id}[_{piece}]_gt.json`` (``Audio/`` gives the pieces their
category names when present; ``BoneMask/`` is not read: GT masks are recomputed with the DCM rule),
or a release root (``Test/`` is used). ``pred_dir`` is either

* a DanceCamera3D result folder (``long-<label>/``, spec §7.1): ``c{id}_{piece}_{k}.json`` (uncut
  pieces ``c{id}_{k}.json``) with ``camera_eye``, ``camera_x``, ``camera_y``, ``camera_z``, ``Fov``
  and the result masks ``bm{id}_{piece}_{k}.json`` (recomputed from the camera and the GT joints when
  absent); ``CameraCentric/`` and ``BoneMask/`` sub-folders (as ``scripts/evaluate.py`` copies them)
  and GT-style names (``c{id}_{piece}.json``) are accepted too; or
* choreocam's own outputs: ``<piece>/camera.vmd`` or ``<piece>.vmd`` (piece ``C_66_6``, ``c66_6`` or
  ``66_6``), sampled at 30 fps with :func:`choreocam.convert.mmd_playback.sample_camera_track` (by
  default in the DCM interpolation mode and the DCM camera convention, the way the dataset's own
  cameras were converted) and cut to the GT piece's length; the dance is the GT piece's.

Predictions are paired with GT pieces by ``id_piece`` as the reference does; a prediction without a
GT piece, or a GT piece without any prediction, is a :class:`~choreocam.core.errors.FormatError`
naming the file.

Dance (:func:`evaluate_dance_dirs`): ``gt_dir`` is the AIST++ annotation layout
(:mod:`choreocam.data.aistpp`); GT joints are SMPL forward kinematics (male rest skeleton, pelvis rest
added) of every motion, y-up, 60 fps. The FID reference set and the GT row's test dances follow the
protocol (:data:`choreocam.evaluation.suite.DANCE_PROTOCOLS`). ``pred_dir`` holds EDGE pickles
(``*.pkl`` with ``full_pose`` (T, 24, 3), z-up, 30 fps; read with the restricted unpickler of
:mod:`choreocam.formats.safe_pickle`, never plain pickle), Bailando outputs (``*.npy`` holding a dict
with ``pred_position`` (T, 72), y-up, 60 fps — the dict is unpickled with the same restricted
unpickler — or a plain numeric array), or ``*.npz`` with ``joints`` (T, 24, 3) and optional ``fps``
and ``up``. Each prediction's music comes from its file name (an AIST++ sequence name such as
``gBR_sBM_cAll_d04_mBR0_ch02`` or a music id such as ``mBR0``); the music beats for BAS come from
``<music_dir>/<music_id>.wav`` (Bailando's beat one-hot, column 53 of the 438-d features, or
choreocam's beat tracker).

With ``out_dir`` both write ``metrics.json`` (:meth:`MetricReport.to_dict`), ``metrics.md``
(:func:`markdown_table`) and PNG plots, atomically. Several prediction folders (seeds) give mean ±
std (:func:`~choreocam.evaluation.suite.aggregate_runs`); :func:`evaluate_camera_runs` scores one run
per guidance weight and draws the trade-off curves.
"""

from __future__ import annotations

import io
import json
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ChoreocamError, ConfigError, FormatError, MissingDependencyError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text
from choreocam.evaluation.suite import (
    GT_LABEL,
    CameraPiece,
    DanceProtocol,
    DanceSequence,
    MetricReport,
    aggregate_runs,
    evaluate_camera,
    evaluate_dance,
    markdown_table,
)

__all__ = [
    "BEAT_SOURCES",
    "derived_val_names",
    "evaluate_camera_dirs",
    "evaluate_camera_runs",
    "evaluate_dance_dirs",
    "read_camera_predictions",
    "read_dance_predictions",
    "read_dcm_test_pieces",
    "write_report",
]

#: Where BAS's music beats come from: Bailando's 438-d beat column, or choreocam's tracker.
BEAT_SOURCES = ("bailando438", "tracker")
_CAMERA_FPS = 30.0
_GT_CAM = re.compile(r"^c(\d+)(?:_(\d+))?\.json$")
_PRED_CAM = re.compile(r"^c(\d+)(?:_(\d+))?(?:_(\d+))?\.json$")
_VMD_NAME = re.compile(r"^(?:[A-Za-z]_)?c?(\d+)(?:_(\d+))?$")
_SEQ_NAME = re.compile(r"g[A-Z]{2}_s[A-Z]{2}_c[A-Za-z0-9]+_d\d+_m[A-Z]{2}\d+_ch\d+")
_MUSIC_ID = re.compile(r"(?<![A-Za-z0-9])m[A-Z]{2}\d(?![0-9])")
_RESULT_KEYS = ("camera_eye", "camera_x", "camera_y", "camera_z", "Fov")

Key = tuple[int, int | None]


def _key_name(key: Key) -> str:
    return f"{key[0]}" + ("" if key[1] is None else f"_{key[1]}")


def _dir(path: PathLike, what: str) -> Path:
    p = Path(path)
    if not p.is_dir():
        raise UsageError(f"{p}: {what} is not a folder")
    return p


# -- writing ---------------------------------------------------------------------------------------------------
def write_report(report: MetricReport, out_dir: PathLike, *, plots: bool = True) -> list[Path]:
    """Write ``metrics.json``, ``metrics.md`` and the plots of ``report`` into ``out_dir`` (created), atomically.

    Plots: ``kinetic_features.png`` and ``geometric_features.png`` (dance) or ``kinetic_features.png``,
    ``shot_features.png`` and ``shot_sizes.png`` (camera). Without matplotlib the plots are skipped
    with a warning.

    Returns:
        The files written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: output folder is a file")
    out.mkdir(parents=True, exist_ok=True)
    written = [atomic_write_text(out / "metrics.json", json.dumps(report.to_dict(), indent=2, ensure_ascii=False)
                                 + "\n"),
               atomic_write_text(out / "metrics.md", markdown_table(report))]
    if plots:
        try:
            written += _plots(report, out)
        except MissingDependencyError as exc:
            warnings.warn(f"plots skipped: {exc}", stacklevel=2)
    return written


def _feature_names(report: MetricReport, kind: str, d: int) -> list[str] | None:
    if report.kind == "camera" and kind == "kinetic":
        from choreocam.evaluation.camera_features import KINETIC_FEATURE_NAMES  # noqa: PLC0415

        return list(KINETIC_FEATURE_NAMES)
    if report.kind == "camera" and kind == "shot":
        from choreocam.evaluation.camera_features import SHOT_FEATURE_NAMES  # noqa: PLC0415

        return list(SHOT_FEATURE_NAMES)
    if report.kind == "dance" and kind == "kinetic" and d == 72:
        from choreocam.geometry.skeletons import SMPL_JOINTS  # noqa: PLC0415

        return [f"{j} {c}" for j in SMPL_JOINTS for c in ("h", "v", "e")]
    return [f"{kind} {k}" for k in range(d)]


def _plots(report: MetricReport, out: Path) -> list[Path]:
    from choreocam.render.plots import plot_feature_distributions, plot_shot_size_histogram  # noqa: PLC0415

    label = report.prediction_label
    gt, pred = report.features.get(GT_LABEL, {}), report.features.get(label, {})
    kinds = ("kinetic", "geometric") if report.kind == "dance" else ("kinetic", "shot")
    written = []
    for kind in kinds:
        if kind in gt and kind in pred and len(gt[kind]) and len(pred[kind]):
            d = gt[kind].shape[1]
            written.append(plot_feature_distributions(
                pred[kind], gt[kind], out / f"{kind}_features.png", names=_feature_names(report, kind, d),
                title=f"{report.kind} {kind} features ({report.protocol})", labels=(GT_LABEL, label)))
    if report.kind == "camera" and "shot_sizes" in gt and "shot_sizes" in pred:
        from choreocam.evaluation.camera_extras import SHOT_SIZES  # noqa: PLC0415

        hists = {GT_LABEL: gt["shot_sizes"].mean(0), label: pred["shot_sizes"].mean(0)}
        written.append(plot_shot_size_histogram(hists, out / "shot_sizes.png", classes=SHOT_SIZES))
    return written


# -- camera ----------------------------------------------------------------------------------------------------
def _gt_folder(gt_dir: PathLike) -> Path:
    from choreocam.data.dcm import release_root  # noqa: PLC0415

    g = _dir(gt_dir, "ground-truth folder")
    if (g / "CameraCentric").is_dir():
        return g
    test = release_root(g) / "Test"
    if (test / "CameraCentric").is_dir():
        return test
    raise FormatError(f"{g}: not a DCM test folder (expected CameraCentric/ and Simplified_MotionGlobalTransform/, "
                      "or a release with Test/)")


def read_dcm_test_pieces(gt_dir: PathLike) -> dict[Key, CameraPiece]:
    """The GT pieces of a DCM split folder (or of a release's ``Test/``), keyed by ``(id, piece)``.

    Joints are the translations of the global transforms; masks are recomputed with the DCM rule.
    With ``Audio/`` the pieces are read with :func:`choreocam.data.dcm.read_dcm_piece` and named like
    ``C_66_6``; without it, from the camera and motion files directly (named ``66_6``).

    Raises:
        FormatError: a missing folder, a camera file without its motion file, unreadable files, or no piece.
    """
    from choreocam.data.dcm import (  # noqa: PLC0415
        DCM_SPLITS,
        list_dcm_pieces,
        read_camera_centric,
        read_dcm_piece,
        read_global_transforms,
        visibility_mask,
    )

    folder = _gt_folder(gt_dir)
    motion_dir = folder / "Simplified_MotionGlobalTransform"
    if not motion_dir.is_dir():
        raise FormatError(f"{motion_dir}: folder is missing")
    out: dict[Key, CameraPiece] = {}
    if folder.name in DCM_SPLITS and (folder / "Audio").is_dir():
        for pn in list_dcm_pieces(folder.parent, folder.name):
            piece = read_dcm_piece(folder.parent, folder.name, pn)
            cam = piece.camera
            out[(pn.seq, pn.piece)] = CameraPiece(cam.eye, cam.x_axis, cam.y_axis, cam.z_axis, cam.fov,
                                                  piece.joints, mask=piece.mask, name=_key_name((pn.seq, pn.piece)))
    else:
        for path in sorted((folder / "CameraCentric").iterdir()):
            m = _GT_CAM.match(path.name)
            if not m:
                continue
            key: Key = (int(m.group(1)), None if m.group(2) is None else int(m.group(2)))
            motion = motion_dir / f"m{_key_name(key)}_gt.json"
            if not motion.is_file():
                raise FormatError(f"{path}: no motion file {motion} for this camera")
            cam = read_camera_centric(path)
            joints = np.ascontiguousarray(read_global_transforms(motion)[:, :, :3, 3])
            if len(joints) < cam.n_frames:
                raise FormatError(f"{motion}: {len(joints)} motion frames but the camera {path.name} has "
                                  f"{cam.n_frames}")
            out[key] = CameraPiece(cam.eye, cam.x_axis, cam.y_axis, cam.z_axis, cam.fov, joints,
                                   mask=visibility_mask(cam, joints), name=_key_name(key))
    if not out:
        raise FormatError(f"{folder / 'CameraCentric'}: no camera file c{{id}}[_{{piece}}].json")
    return out


def _load_json(path: Path) -> Any:
    try:
        return json.loads(path.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{path}: not valid JSON ({exc})") from None


def _result_array(path: Path, doc: Mapping[str, Any], key: str, width: int | None) -> np.ndarray:
    if key not in doc:
        raise FormatError(f"{path}: key {key!r} is missing (a DanceCamera3D result has {', '.join(_RESULT_KEYS)})")
    try:
        a = np.asarray(doc[key], dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: {key!r} must be a list of numbers") from None
    if width is None:
        if a.ndim == 2 and a.shape[1] == 1:
            a = a[:, 0]
        if a.ndim != 1:
            raise FormatError(f"{path}: {key!r} has shape {a.shape}, expected (frames,) or (frames, 1)")
    elif a.ndim != 2 or a.shape[1] != width:
        raise FormatError(f"{path}: {key!r} has shape {a.shape}, expected (frames, {width})")
    if not np.isfinite(a).all():
        raise FormatError(f"{path}: {key!r} contains NaN or infinite values")
    return a


def _read_result_camera(path: Path) -> dict[str, np.ndarray]:
    doc = _load_json(path)
    if not isinstance(doc, dict):
        raise FormatError(f"{path}: expected a JSON object with the keys {', '.join(_RESULT_KEYS)}")
    arrays = {k: _result_array(path, doc, k, None if k == "Fov" else 3) for k in _RESULT_KEYS}
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise FormatError(f"{path}: per-frame lists have different lengths: "
                          + ", ".join(f"{k} {n}" for k, n in lengths.items()))
    return arrays


def _read_result_mask(path: Path, n: int) -> np.ndarray:
    doc = _load_json(path)
    if not isinstance(doc, dict) or "bone_mask" not in doc:
        raise FormatError(f"{path}: expected a JSON object with the key 'bone_mask'")
    try:
        m = np.asarray(doc["bone_mask"], dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: 'bone_mask' must be a [frames][60] list of 0/1") from None
    if m.shape != (n, 60) or not np.isin(m, (0.0, 1.0)).all():
        raise FormatError(f"{path}: 'bone_mask' must be {n} × 60 values of 0 or 1, got shape {m.shape}")
    return m.astype(bool)


def _result_key(path: Path, gt: Mapping[Key, CameraPiece]) -> Key:
    m = _PRED_CAM.match(path.name)
    if not m:
        raise FormatError(f"{path}: not a result camera name c{{id}}_{{piece}}_{{k}}.json or c{{id}}_{{k}}.json")
    a, b, c = (None if g is None else int(g) for g in m.groups())
    assert a is not None
    if c is not None:
        key: Key = (a, b)
    elif b is None:
        key = (a, None)
    elif (a, None) in gt:  # c{id}_{k}.json: an uncut piece's result
        key = (a, None)
    else:  # c{id}_{piece}.json: GT-style names
        key = (a, b)
    if key not in gt:
        raise FormatError(f"{path}: no ground-truth piece {_key_name(key)} (c{_key_name(key)}.json) to pair with")
    return key


def read_camera_predictions(
    pred_dir: PathLike,
    gt: Mapping[Key, CameraPiece],
    *,
    vmd_mode: str = "dcm",
    vmd_convention: str = "dcm",
) -> list[CameraPiece]:
    """The predicted cameras of a folder (module docstring), each with the GT joints of its piece.

    Args:
        pred_dir: a DanceCamera3D result folder or a folder of choreocam ``camera.vmd`` outputs.
        gt: the GT pieces (:func:`read_dcm_test_pieces`).
        vmd_mode: interpolation mode of VMD outputs (``"dcm"`` as the dataset, or ``"mmd"`` playback).
        vmd_convention: camera convention of VMD outputs (``"dcm"`` as the dataset, or ``"mmd"``).

    Raises:
        FormatError: no prediction file, a file that does not parse or names no GT piece, a result
            longer than its GT piece, or a GT piece without any prediction (the message names the file).
    """
    root = _dir(pred_dir, "prediction folder")
    cam_dir = root / "CameraCentric" if (root / "CameraCentric").is_dir() else root
    mask_dir = root / "BoneMask" if (root / "BoneMask").is_dir() else cam_dir
    jsons = sorted(p for p in cam_dir.iterdir() if p.is_file() and _PRED_CAM.match(p.name))
    out: list[tuple[Key, CameraPiece]] = []
    if jsons:
        for path in jsons:
            key = _result_key(path, gt)
            g = gt[key]
            arr = _read_result_camera(path)
            n = len(arr["Fov"])
            if n > g.n_frames:
                raise FormatError(f"{path}: {n} frames, more than the {g.n_frames} of its ground-truth piece "
                                  f"{_key_name(key)}")
            if n < 2:
                raise FormatError(f"{path}: a result needs at least 2 frames, got {n}")
            mpath = mask_dir / ("bm" + path.name[1:])
            mask = _read_result_mask(mpath, n) if mpath.is_file() else None
            out.append((key, CameraPiece(arr["camera_eye"], arr["camera_x"], arr["camera_y"], arr["camera_z"],
                                         arr["Fov"], g.joints, mask=mask, name=g.name)))
    else:
        vmds = sorted([*root.glob("*.vmd"), *root.glob("*/*.vmd")])
        if not vmds:
            raise FormatError(f"{root}: no prediction files (DanceCamera3D result c*.json or choreocam camera.vmd)")
        for path in vmds:
            key, piece = _vmd_prediction(path, gt, mode=vmd_mode, convention=vmd_convention)
            out.append((key, piece))
    have = {k for k, _ in out}
    for key in gt:
        if key not in have:
            raise FormatError(f"c{_key_name(key)}.json: ground-truth piece {gt[key].name} has no prediction in {root}")
    return [p for _, p in out]


def _vmd_prediction(path: Path, gt: Mapping[Key, CameraPiece], *, mode: str, convention: str
                    ) -> tuple[Key, CameraPiece]:
    from choreocam.convert.mmd_playback import sample_camera_track  # noqa: PLC0415
    from choreocam.formats.vmd import read_vmd  # noqa: PLC0415

    stem = path.parent.name if path.stem.lower() == "camera" else path.stem
    m = _VMD_NAME.match(stem)
    if not m:
        raise FormatError(f"{path}: cannot tell the piece from {stem!r}; name it like C_66_6, c66_6 or 66_6")
    key: Key = (int(m.group(1)), None if m.group(2) is None else int(m.group(2)))
    if key not in gt:
        raise FormatError(f"{path}: no ground-truth piece {_key_name(key)} to pair with")
    g = gt[key]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            track = sample_camera_track(read_vmd(path), fps=_CAMERA_FPS, mode=mode, convention=convention)
    except ConfigError as exc:
        raise FormatError(f"{path}: {exc}") from None
    except FormatError as exc:
        if str(path) in str(exc):
            raise
        raise FormatError(f"{path}: {exc}") from None
    pose, fov = track.pose, np.asarray(track.samples.fov, np.float64)
    n = min(len(fov), g.n_frames)
    if n < 2:
        raise FormatError(f"{path}: the camera covers {len(fov)} frame(s); at least 2 are needed")

    def unit(v: Any) -> np.ndarray:
        a = np.asarray(v, np.float64)[:n]
        return a / np.linalg.norm(a, axis=-1, keepdims=True)

    piece = CameraPiece(np.asarray(pose.eye, np.float64)[:n], unit(pose.x_axis), unit(pose.y_axis), unit(pose.z_axis),
                        fov[:n], g.joints, mask=None, name=g.name)
    return key, piece


def _pred_dirs(pred_dir: PathLike | Sequence[PathLike]) -> list[Path]:
    if isinstance(pred_dir, str | Path) or hasattr(pred_dir, "__fspath__"):
        return [Path(pred_dir)]  # type: ignore[arg-type]
    dirs = [Path(p) for p in pred_dir]
    if not dirs:
        raise UsageError("no prediction folder given")
    return dirs


def evaluate_camera_dirs(
    pred_dir: PathLike | Sequence[PathLike],
    gt_dir: PathLike,
    *,
    out_dir: PathLike | None = None,
    label: str | None = None,
    vmd_mode: str = "dcm",
    vmd_convention: str = "dcm",
    extras: bool = True,
    plots: bool = True,
) -> MetricReport:
    """Score camera predictions against the DCM test set (module docstring) and optionally write the results.

    Args:
        pred_dir: a prediction folder, or several (seeds: the report gives mean ± std).
        gt_dir: the DCM test folder (or a release root).
        out_dir: where to write ``metrics.json``, ``metrics.md`` and the plots (created), or None.
        label: the prediction row's label (default: the folder's name).
        vmd_mode, vmd_convention: how choreocam ``.vmd`` outputs are sampled (:func:`read_camera_predictions`).
        extras: add choreocam's extra camera metrics.
        plots: write the plots (with ``out_dir``).

    Returns:
        The :class:`~choreocam.evaluation.suite.MetricReport`.

    Raises:
        FormatError: unreadable, mismatched or missing files (named in the message).
        UsageError: a folder that does not exist.
    """
    dirs = _pred_dirs(pred_dir)
    gt = read_dcm_test_pieces(gt_dir)
    gt_list = list(gt.values())
    name = label or dirs[0].name or "Prediction"
    reports = []
    for d in dirs:
        pred = read_camera_predictions(d, gt, vmd_mode=vmd_mode, vmd_convention=vmd_convention)
        rep = evaluate_camera(pred, gt_list, label=name, extras=extras)
        rep.meta.update(pred_dir=str(d), gt_dir=str(gt_dir))
        reports.append(rep)
    report = reports[0] if len(reports) == 1 else aggregate_runs(reports)
    if out_dir is not None:
        write_report(report, out_dir, plots=plots)
    return report


def evaluate_camera_runs(
    runs: Mapping[float, PathLike | Sequence[PathLike]],
    gt_dir: PathLike,
    *,
    out_dir: PathLike | None = None,
    vmd_mode: str = "dcm",
    vmd_convention: str = "dcm",
    plots: bool = True,
) -> dict[float, MetricReport]:
    """One report per guidance weight, and DanceCamera3D Figure 7's trade-off curves.

    Args:
        runs: guidance weight → its prediction folder (or folders: seeds, averaged).
        gt_dir: the DCM test folder.
        out_dir: with it, ``tradeoff.json`` (weight → report dict), ``tradeoff.md`` (one row per
            weight) and ``tradeoff.png`` are written (created folder).
        vmd_mode, vmd_convention: as :func:`evaluate_camera_dirs`.
        plots: draw ``tradeoff.png``.

    Returns:
        weight → :class:`~choreocam.evaluation.suite.MetricReport`, in increasing weight order.

    Raises:
        UsageError: no run; FormatError / UsageError as :func:`evaluate_camera_dirs`.
    """
    if not isinstance(runs, Mapping) or not runs:
        raise UsageError("evaluate_camera_runs needs at least one guidance weight → prediction folder")
    weights = []
    for w in runs:
        try:
            weights.append(float(w))
        except (TypeError, ValueError):
            raise ConfigError(f"guidance weights must be numbers, got {w!r}") from None
    out: dict[float, MetricReport] = {}
    for w, key in sorted(zip(weights, runs, strict=True)):
        rep = evaluate_camera_dirs(runs[key], gt_dir, label=f"w={w:g}", vmd_mode=vmd_mode,
                                   vmd_convention=vmd_convention, plots=False)
        rep.meta["guidance"] = w
        out[w] = rep
    if out_dir is not None:
        o = Path(out_dir)
        o.mkdir(parents=True, exist_ok=True)
        atomic_write_text(o / "tradeoff.json", json.dumps({f"{w:g}": r.to_dict() for w, r in out.items()}, indent=2,
                                                          ensure_ascii=False) + "\n")
        atomic_write_text(o / "tradeoff.md", _tradeoff_table(out))
        if plots:
            try:
                from choreocam.render.plots import plot_tradeoff  # noqa: PLC0415

                first = next(iter(out.values()))
                plot_tradeoff(list(out), [r.rows[r.prediction_label] for r in out.values()], o / "tradeoff.png",
                              gt=first.rows[GT_LABEL])
            except MissingDependencyError as exc:
                warnings.warn(f"trade-off plot skipped: {exc}", stacklevel=2)
    return out


def _tradeoff_table(reports: Mapping[float, MetricReport]) -> str:
    first = next(iter(reports.values()))
    cols = first.columns
    buf = io.StringIO()
    buf.write("| Guidance | " + " | ".join(cols) + " |\n|" + "---|" * (len(cols) + 1) + "\n")
    gt = first.rows[GT_LABEL]
    buf.write(f"| {GT_LABEL} | " + " | ".join("–" if gt.get(c) is None else f"{gt[c]:.4g}" for c in cols) + " |\n")
    for w, r in reports.items():
        row = r.rows[r.prediction_label]
        std = r.std.get(r.prediction_label, {})
        cells = []
        for c in cols:
            v = row.get(c)
            s = std.get(c) if r.n_runs > 1 else None
            cells.append("–" if v is None else f"{v:.4g}" + (f" ± {s:.2g}" if s is not None else ""))
        buf.write(f"| w = {w:g} | " + " | ".join(cells) + " |\n")
    buf.write(f"\nProtocol: {first.protocol} — {first.description}.\n")
    return buf.getvalue()


# -- dance -----------------------------------------------------------------------------------------------------
def _read_npy(path: Path) -> Any:
    """A ``.npy`` file: numeric arrays with ``allow_pickle=False``; object arrays through the restricted unpickler."""
    from numpy.lib import format as npformat  # noqa: PLC0415

    from choreocam.formats.safe_pickle import safe_pickle_loads  # noqa: PLC0415

    try:
        with path.open("rb") as fh:
            version = npformat.read_magic(fh)
            if version == (1, 0):
                _, _, dtype = npformat.read_array_header_1_0(fh)
            elif version == (2, 0):
                _, _, dtype = npformat.read_array_header_2_0(fh)
            else:
                raise FormatError(f"{path}: unsupported .npy format version {version}")
            if dtype.hasobject:
                obj = safe_pickle_loads(fh.read(), source=str(path))
                return obj.item() if isinstance(obj, np.ndarray) and obj.shape == () else obj
        return np.load(path, allow_pickle=False)
    except FormatError:
        raise
    except (ValueError, OSError, EOFError) as exc:
        raise FormatError(f"{path}: not a readable .npy file ({exc})") from None


def _joints_from(path: Path, data: Any, keys: Sequence[str]) -> np.ndarray:
    if isinstance(data, Mapping):
        for k in keys:
            if k in data:
                data = data[k]
                break
        else:
            raise FormatError(f"{path}: no joint array; expected one of the keys {', '.join(keys)} "
                              f"(has {', '.join(map(str, data))})")
    try:
        j = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise FormatError(f"{path}: the joints are not numeric") from None
    if j.ndim == 2 and j.shape[1] == 72:
        j = j.reshape(len(j), 24, 3)
    if j.ndim == 3 and j.shape[0] == 1 and j.shape[1] > 24:  # a batch of one (1, T, 72)
        j = j[0].reshape(j.shape[1], 24, 3) if j.shape[2] == 72 else j
    if j.ndim != 3 or j.shape[1:] != (24, 3):
        raise FormatError(f"{path}: joints must have shape (T, 24, 3) or (T, 72), got {j.shape}")
    if len(j) < 3:
        raise FormatError(f"{path}: {len(j)} frames; at least 3 are needed")
    if not np.isfinite(j).all():
        raise FormatError(f"{path}: joints contain NaN or infinite values")
    return j


def read_dance_predictions(pred_dir: PathLike, *, fps: float | None = None, up: str | None = None
                           ) -> list[DanceSequence]:
    """The predicted dances of a folder: EDGE ``*.pkl`` (``full_pose``), Bailando ``*.npy``, ``*.npz`` joints.

    Args:
        pred_dir: the folder (searched one level deep).
        fps, up: override the frame rate / up axis of every file (defaults: EDGE 30 fps z-up, Bailando
            60 fps y-up, npz its ``fps``/``up`` entries or 60 fps y-up).

    Returns:
        One :class:`~choreocam.evaluation.suite.DanceSequence` per file (named by the file stem), sorted by name.

    Raises:
        FormatError: no prediction file, or a file that does not parse or holds no (T, 24, 3) joints.
    """
    from choreocam.formats.safe_pickle import safe_pickle_load  # noqa: PLC0415

    root = _dir(pred_dir, "prediction folder")
    files = sorted({*root.glob("*.pkl"), *root.glob("*.npy"), *root.glob("*.npz"), *root.glob("*/*.pkl"),
                    *root.glob("*/*.npy"), *root.glob("*/*.npz")})
    if not files:
        raise FormatError(f"{root}: no prediction files (EDGE *.pkl, Bailando *.npy or *.npz joints)")
    out = []
    for path in files:
        if path.suffix == ".pkl":
            joints = _joints_from(path, safe_pickle_load(path), ("full_pose",))
            f, u = 30.0, "z"
        elif path.suffix == ".npy":
            joints = _joints_from(path, _read_npy(path), ("pred_position", "full_pose", "joints"))
            f, u = 60.0, "y"
        else:
            try:
                with np.load(path, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
            except (ValueError, OSError) as exc:
                raise FormatError(f"{path}: not a readable .npz file without pickled objects ({exc})") from None
            joints = _joints_from(path, data, ("joints", "full_pose", "pred_position"))
            f = float(data["fps"]) if "fps" in data else 60.0
            u = str(data["up"]) if "up" in data else "y"
            if u not in ("y", "z") or not f > 0:
                raise FormatError(f"{path}: 'up' must be 'y' or 'z' and 'fps' positive, got {u!r} and {f}")
        name = path.name.split(".")[0]
        out.append(DanceSequence(joints=joints, fps=fps or f, up=up or u, name=name))
    return out


def _aistpp_joints(path: Path) -> np.ndarray:
    from choreocam.data.aistpp import read_aistpp_motion  # noqa: PLC0415
    from choreocam.geometry.smpl import smpl_forward_kinematics  # noqa: PLC0415

    m = read_aistpp_motion(path)
    return np.asarray(smpl_forward_kinematics(m.poses, m.translation, add_pelvis_rest=True))


class _Beats:
    """Music beats of a sequence (its own wav, else its song's) or of a music id, cached per wav, at 60 fps."""

    def __init__(self, music_dir: Path | None, source: str) -> None:
        self.music_dir, self.source = music_dir, source
        self.cache: dict[Path, np.ndarray] = {}

    def __call__(self, key: str) -> np.ndarray | None:
        """``key``: an AIST++ sequence name or a music id."""
        if self.music_dir is None:
            return None
        if _SEQ_NAME.fullmatch(key):
            from choreocam.data.aistpp import aistpp_music_path  # noqa: PLC0415

            wav, music_id = aistpp_music_path(key, self.music_dir), key.split("_")[4]
        else:
            wav, music_id = self.music_dir / f"{key}.wav", key
        if wav not in self.cache:
            self.cache[wav] = self._compute(wav, music_id)
        return self.cache[wav]

    def _compute(self, wav: Path, music_id: str) -> np.ndarray:
        from choreocam.audio.io import load_audio  # noqa: PLC0415

        if not wav.is_file():
            raise FormatError(f"{wav}: music file is missing (needed for the beat alignment score)")
        y, sr = load_audio(wav, sr=None)
        try:
            if self.source == "bailando438":
                from choreocam.audio.features import BAILANDO438_LAYOUT, music_features  # noqa: PLC0415

                col = music_features(y, sr=sr, fps=60.0, kind="bailando438")[:, BAILANDO438_LAYOUT["beat"]][:, 0]
                return np.flatnonzero(col > 0.5).astype(np.float64)
            from choreocam.audio.aistpp import aistpp_music_bpm  # noqa: PLC0415
            from choreocam.audio.beats import beats  # noqa: PLC0415

            try:
                bpm: float | None = aistpp_music_bpm(music_id)
            except ChoreocamError:
                bpm = None
            return np.asarray(beats(y, sr=sr, fps=60.0, start_bpm=bpm).beat_frames, np.float64)
        except ConfigError as exc:
            raise FormatError(f"{wav}: {exc}") from None


def _music_id(name: str) -> str | None:
    m = _SEQ_NAME.search(name)
    if m:
        return m.group(0).split("_")[4]
    m2 = _MUSIC_ID.search(name)
    return m2.group(0) if m2 else None


def derived_val_names(test_names: Sequence[str]) -> list[str]:
    """The AIST++ crossmodal val split by FACT's rule, for folders without ``crossmodal_val.txt``: the ``_ch01``
    take of every ``_ch02`` test dance (same dancer, music and choreography; Bailando's 40-dance GT row is the 20
    test dances and these 20)."""
    return [n[: -len("_ch02")] + "_ch01" for n in test_names if n.endswith("_ch02")]


def evaluate_dance_dirs(
    pred_dir: PathLike | Sequence[PathLike],
    gt_dir: PathLike,
    *,
    protocol: str | DanceProtocol = "bailando",
    out_dir: PathLike | None = None,
    music_dir: PathLike | None = None,
    beat_source: str = "bailando438",
    pred_fps: float | None = None,
    pred_up: str | None = None,
    label: str | None = None,
    extras: bool = True,
    plots: bool = True,
) -> MetricReport:
    """Score dance predictions against AIST++ under a named protocol (module docstring).

    Args:
        pred_dir: a prediction folder, or several (seeds: the report gives mean ± std).
        gt_dir: the AIST++ annotation folder (``motions/``, ``splits/``, ``ignore_list.txt``).
        protocol: ``"bailando"``, ``"edge"``, ``"enchantdance"`` or a
            :class:`~choreocam.evaluation.suite.DanceProtocol`.
        out_dir: where to write ``metrics.json``, ``metrics.md`` and the plots (created), or None.
        music_dir: the AIST++ music folder (default ``<gt_dir>/music``); without one, BAS is left empty.
        beat_source: ``"bailando438"`` (Bailando's beat one-hot, as the reference) or ``"tracker"``
            (:func:`choreocam.audio.beats.beats` with the AIST++ tempo prior).
        pred_fps, pred_up: override the prediction files' frame rate / up axis.
        label: the prediction row's label (default: the folder's name).
        extras: add choreocam's extra dance metrics.
        plots: write the plots (with ``out_dir``).

    Returns:
        The :class:`~choreocam.evaluation.suite.MetricReport`.

    Raises:
        FormatError: unreadable files, a prediction naming a sequence that the GT folder lacks or no
            music, a missing music file (all named in the message).
        ConfigError: an unknown protocol or beat source.
        UsageError: a folder that does not exist.
    """
    from choreocam.data.aistpp import (  # noqa: PLC0415
        aistpp_ignore_file,
        aistpp_music_dir,
        aistpp_sequences,
        read_name_list,
    )
    from choreocam.evaluation.suite import DANCE_PROTOCOLS  # noqa: PLC0415

    proto = protocol if isinstance(protocol, DanceProtocol) else DANCE_PROTOCOLS.get(str(protocol))
    if proto is None:
        raise ConfigError(f"dance protocol must be one of {', '.join(DANCE_PROTOCOLS)}, got {protocol!r}")
    if beat_source not in BEAT_SOURCES:
        raise ConfigError(f"beat_source must be one of {', '.join(BEAT_SOURCES)}, got {beat_source!r}")
    dirs = _pred_dirs(pred_dir)
    root = _dir(gt_dir, "AIST++ folder")
    motions = root / "motions"
    if not motions.is_dir():
        raise FormatError(f"{motions}: folder is missing (expected the AIST++ annotation layout)")
    mdir = Path(music_dir) if music_dir is not None else aistpp_music_dir(root)
    if music_dir is not None and not mdir.is_dir():
        raise UsageError(f"{mdir}: music folder does not exist")
    if not mdir.is_dir():
        warnings.warn(f"{mdir}: no music folder; BAS is left empty", stacklevel=2)
    beats = _Beats(mdir if mdir.is_dir() else None, beat_source)

    available = {p.stem: p for p in motions.glob("*.pkl")}
    ignore_file = aistpp_ignore_file(root)
    ignored = set(read_name_list(ignore_file)) if ignore_file is not None else set()
    if proto.gt_split is None:
        ref_names = sorted(n for n in available if n not in ignored)
    else:
        ref_names = aistpp_sequences(root, proto.gt_split)
    test_names: list[str] = []
    split_notes: list[str] = []
    for split in proto.gt_test_splits:
        if (root / "splits" / f"crossmodal_{split}.txt").is_file():
            test_names += [n for n in aistpp_sequences(root, split) if n not in test_names]
        elif split == "val" and "test" in proto.gt_test_splits:
            derived = [n for n in derived_val_names(aistpp_sequences(root, "test"))
                       if n in available and n not in ignored and n not in test_names]
            test_names += derived
            val_file = root / "splits" / "crossmodal_val.txt"
            note = (f"{val_file} is missing: the val split is derived from the test list by FACT's rule (each _ch02 "
                    f"dance's _ch01 take; {len(derived)} dances)" if derived else
                    f"{val_file} is missing and the test dances have no _ch01 takes: the GT row is the test split "
                    "only")
            warnings.warn(f"{note}; add the file to score your own val split", stacklevel=2)
            split_notes.append(note)
        else:
            note = f"{root / 'splits' / f'crossmodal_{split}.txt'} is missing: the GT row leaves out the {split} split"
            warnings.warn(note, stacklevel=2)
            split_notes.append(note)
    for n in [*ref_names, *test_names]:
        if n not in available:
            raise FormatError(f"{motions / (n + '.pkl')}: listed in the splits but missing")
    def gt_joints(name: str) -> np.ndarray:
        return _aistpp_joints(available[name])

    def gt_loader(name: str) -> Callable[[], DanceSequence]:
        return lambda: DanceSequence(gt_joints(name), fps=60.0, up="y", name=name)

    def with_beats(seq: DanceSequence, path_hint: str) -> DanceSequence:
        mid = _music_id(seq.name or "")
        if mid is None:
            raise FormatError(f"{path_hint}: cannot tell the music from the name {seq.name!r}; name it after the "
                              "AIST++ sequence (gBR_sBM_cAll_d04_mBR0_ch02) or its music id (mBR0)")
        full = _SEQ_NAME.search(seq.name or "")
        b = beats(full.group(0) if full else mid)
        seq.beats = None if b is None else b * seq.fps / 60.0
        return seq

    gt_ref = [gt_loader(n) for n in ref_names]  # streamed by evaluate_dance: one sequence in memory at a time
    gt_test = [with_beats(DanceSequence(gt_joints(n), fps=60.0, up="y", name=n), str(motions / f"{n}.pkl"))
               for n in test_names] or None
    name = label or dirs[0].name or "Prediction"
    reports = []
    for d in dirs:
        preds = read_dance_predictions(d, fps=pred_fps, up=pred_up)
        for seq in preds:
            m = _SEQ_NAME.search(seq.name or "")
            if m and m.group(0) not in available:
                raise FormatError(f"{d / seq.name}: names the AIST++ sequence {m.group(0)}, which {motions} lacks")
            with_beats(seq, str(d / (seq.name or "")))
        rep = evaluate_dance(preds, gt_ref, protocol=proto, gt_test=gt_test, label=name, extras=extras)
        rep.meta.update(pred_dir=str(d), gt_dir=str(root), beat_source=beat_source)
        if split_notes:
            rep.description = f"{rep.description}; {'; '.join(split_notes)}"
            rep.meta["splits"] = split_notes
        reports.append(rep)
    report = reports[0] if len(reports) == 1 else aggregate_runs(reports)
    if out_dir is not None:
        write_report(report, out_dir, plots=plots)
    return report
