"""Score a camera model on a DCM split: generate every piece's camera from its dance and music, run Table 2.

:func:`evaluate_camera_model` is the reference's test protocol (spec dancecamera3d.md §7.1, §8) on
choreocam's own models: for each piece of the split (sorted by name), the camera is generated for the
whole piece (long mode, every frame covered) from the piece's GT dance and its music features, the
result is **not** post-processed (the reference computes its metrics on the unfiltered results,
§7.2), its visibility mask is recomputed against the GT dance, and the set is scored with
:func:`choreocam.evaluation.suite.evaluate_camera` beside the ground-truth row.

The generator is a function ``generate(joints, music) -> GeneratedCamera`` so that the diffusion
model (:func:`diffusion_camera_generator`), the baselines and untrained models are scored the same way.
A piece without its song (``DcmEvalPiece.has_music`` False, from the split's ``no_music.json``) is
generated with ``generate(joints, music, music_available=False)``: the diffusion model then samples
with the music guidance weight gw2 = 0, i.e. u + gw1·(p − u), the dance-only branch (its music rows are
zeros and are never used); the baselines, which have no condition dropout, receive the zero rows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError
from choreocam.core.paths import PathLike
from choreocam.evaluation.suite import CameraPiece, MetricReport, evaluate_camera
from choreocam.pipelines.camera import camera_generator

__all__ = ["DcmEvalPiece", "camera_generator", "diffusion_camera_generator", "evaluate_camera_model",
           "load_eval_pieces", "predicted_piece", "write_camera_preview"]

Generator = Callable[[np.ndarray, np.ndarray], Any]


@dataclass(frozen=True, eq=False)
class DcmEvalPiece:
    """One test piece: its GT camera (as a :class:`CameraPiece`), the dance joints and the music features
    (zeros when ``has_music`` is False: a piece without its song)."""

    gt: CameraPiece
    joints: np.ndarray
    music: np.ndarray
    has_music: bool = True


def load_eval_pieces(release_dir: PathLike, *, split: str = "Test", music: str = "fact35",
                     cache: Any = None, limit: int | None = None) -> list[DcmEvalPiece]:
    """The pieces of a DCM split (sorted by name; the first ``limit`` of them) with their music features
    (every camera frame).

    Raises:
        ConfigError: an unknown split or feature kind.
        FormatError: no piece, or unreadable files (named).
    """
    from choreocam.data.dcm import list_dcm_pieces, piece_music, read_dcm_piece, release_root

    root = release_root(Path(release_dir))
    names = list_dcm_pieces(root, split)
    if not names:
        from choreocam.core.errors import FormatError

        raise FormatError(f"{root / split}: the split holds no piece")
    out = []
    for pn in sorted(names, key=str)[:limit]:
        piece = read_dcm_piece(root, split, pn)
        cam, t = piece.camera, piece.camera.n_frames
        joints = np.asarray(piece.joints[:t], np.float64)
        gt = CameraPiece(cam.eye, cam.x_axis, cam.y_axis, cam.z_axis, cam.fov, joints, mask=piece.mask,
                         name=str(pn))
        out.append(DcmEvalPiece(gt=gt, joints=joints, music=piece_music(piece, music, cache=cache),
                                has_music=piece.has_music))
    return out


def predicted_piece(camera: Any, piece: DcmEvalPiece) -> CameraPiece:
    """A generated camera (``GeneratedCamera``) as a :class:`CameraPiece` of ``piece``, its mask recomputed."""
    from choreocam.geometry.camera import joint_visibility

    pose, fov = camera.pose, np.asarray(camera.fov, np.float64)
    t = piece.gt.n_frames
    if len(fov) != t:
        raise ConfigError(f"{piece.gt.name}: the generated camera has {len(fov)} frames, the piece {t}")
    mask = np.asarray(joint_visibility(piece.joints, pose, fov, rule="dcm"))
    return CameraPiece(np.asarray(pose.eye), np.asarray(pose.x_axis), np.asarray(pose.y_axis),
                       np.asarray(pose.z_axis), fov, piece.joints, mask=mask, name=piece.gt.name)


def diffusion_camera_generator(model: Any, normalizers: Any, *, options: Any = None) -> Generator:
    """``generate(joints, music)`` of a camera denoiser, without post-processing (:func:`camera_generator`)."""
    return camera_generator(model, normalizers, options=options)


def evaluate_camera_model(
    generate: Generator,
    pieces: Sequence[DcmEvalPiece],
    *,
    label: str = "Prediction",
    extras: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> MetricReport:
    """Generate the camera of every piece and score the set (module docstring).

    Args:
        generate: ``generate(joints (F, 60, 3), music (F, D)) -> GeneratedCamera``; for a piece without music
            it is called with ``music_available=False`` as well (module docstring).
        pieces: :func:`load_eval_pieces`.
        label: the prediction row's label.
        extras: add choreocam's extra camera metrics.
        progress: called as ``progress(done, total)`` after each piece.

    Returns:
        The :class:`MetricReport` with the ``"Ground Truth"`` row and ``label``.

    Raises:
        ConfigError: no piece, or a generated camera of the wrong length.
    """
    if not pieces:
        raise ConfigError("evaluate_camera_model: no piece to evaluate")
    preds = []
    for i, piece in enumerate(pieces):
        kw = {} if piece.has_music else {"music_available": False}
        preds.append(predicted_piece(generate(piece.joints, piece.music, **kw), piece))
        if progress is not None:
            progress(i + 1, len(pieces))
    return evaluate_camera(preds, [p.gt for p in pieces], label=label, extras=extras)


def write_camera_preview(camera: Any, joints: np.ndarray, out_dir: PathLike, *, title: str = "",
                         size: tuple[int, int] = (320, 180), render: bool = True) -> list[Path]:
    """A training preview of a generated camera: ``camera.vmd`` (editable MMD camera) and ``storyboard.png``.

    The storyboard shows the middle frame of every shot of the camera filming the DCM joints (drawn as a
    skeleton). Without OpenGL only the VMD is written (``render=False`` skips the storyboard on purpose).

    Args:
        camera: a ``GeneratedCamera`` (post-processed, so that its cuts give the shots).
        joints: (F, 60, 3) the DCM joints it films, right-handed MMD units, 30 fps.
        out_dir: the folder (created).
        title: the storyboard's title.
        size: tile width and height in pixels.
        render: also draw the storyboard.

    Returns:
        The files written.

    Raises:
        ConfigError: joints of another shape or length than the camera.
        MissingDependencyError: ``render`` without OpenGL (the VMD is written first).
    """
    from choreocam.formats.vmd import write_vmd
    from choreocam.geometry.skeletons import DCM_JOINTS, DCM_PARENTS
    from choreocam.pipelines.camera import camera_to_vmd

    joints = np.asarray(joints, np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (60, 3) or len(joints) != camera.n_frames:
        raise ConfigError(f"write_camera_preview: joints must be ({camera.n_frames}, 60, 3), got {joints.shape}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    vmd = out / "camera.vmd"
    motion = camera_to_vmd(camera)
    write_vmd(motion, vmd)
    written = [vmd]
    if render:
        from choreocam.render.assets import SkeletonAsset
        from choreocam.render.preview import Dancer, RenderOptions, Shot, render_storyboard

        sk = SkeletonAsset(joints=joints.astype(np.float32), parents=np.asarray(DCM_PARENTS), fps=30.0,
                           names=DCM_JOINTS)
        dancer = Dancer(asset=sk, fps=30.0, points=sk.joints, name="preview")
        n = camera.n_frames
        shot = Shot(pose=camera.pose, fov=np.asarray(camera.fov, np.float64), orthographic=np.zeros(n, bool),
                    distance=np.abs(np.asarray(camera.polar[:, 0], np.float64)), cuts=np.asarray(camera.cuts))
        board = out / "storyboard.png"
        render_storyboard(dancer, board, shot=shot, options=RenderOptions(width=size[0], height=size[1]),
                          title=title)
        written.append(board)
    return written
