"""``choreocam camera sample`` and ``choreocam motion bake``: play VMDs and write ``.npz`` arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from choreocam.core.errors import UsageError
from choreocam.core.paths import atomic_write, check_output

_MODES = ("mmd", "dcm")


def _npz_output(path: Path) -> None:
    if path.suffix.lower() != ".npz":
        raise UsageError(f"{path}: the output must be a .npz file")


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    _npz_output(path)
    atomic_write(path, lambda fh: np.savez(fh, **arrays))


def write_camera_samples(
    file: Path, output: Path, *, fps: float, interpolation: str, convention: str | None, force: bool = False
) -> str:
    from choreocam.convert.mmd_playback import sample_camera_track
    from choreocam.formats.vmd import read_vmd

    for name, value in (("--interpolation", interpolation), ("--convention", convention or interpolation)):
        if value not in _MODES:
            raise UsageError(f"{name} must be mmd or dcm, got {value!r}")
    _npz_output(output)
    check_output(output, force=force, inputs=[file])
    track = sample_camera_track(read_vmd(file), fps=fps, mode=interpolation, convention=convention)
    s, pose = track.samples, track.pose
    _save_npz(output, {
        "frame": s.times, "distance": s.distance, "target": s.target, "rotation": s.rotation, "fov": s.fov,
        "perspective": s.perspective, "eye": pose.eye, "x_axis": pose.x_axis, "y_axis": pose.y_axis,
        "z_axis": pose.z_axis, "fps": np.float64(s.fps),
    })
    return f"wrote {output}: {len(s.times)} frames at {s.fps:g} fps ({interpolation} interpolation)"


def write_baked_motion(motion: Path, output: Path, *, model: Path | None, fps: float, force: bool = False) -> str:
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd
    from choreocam.geometry.skeletons import DCM_JOINTS

    _npz_output(output)
    check_output(output, force=force, inputs=[motion, model])
    vmd = read_vmd(motion)
    if len(vmd.bones) == 0:
        hint = " (it is a camera VMD: use `choreocam camera sample`)" if len(vmd.cameras) else ""
        raise UsageError(f"{motion}: not a dance motion: it has no bone keys{hint}")
    mmd_model = read_model(model) if model is not None else build_mannequin()
    baked = bake_motion(mmd_model, vmd, fps=fps)
    dcm = dcm_joint_positions(baked)
    _save_npz(output, {
        "dcm_positions": dcm, "dcm_names": np.array(DCM_JOINTS), "positions": baked.positions,
        "bone_names": np.array(baked.bone_names), "fps": np.float64(baked.fps), "units": np.array("mmd"),
    })
    note = ""
    if baked.unmatched_bones:
        shown = ", ".join(baked.unmatched_bones[:8]) + (", …" if len(baked.unmatched_bones) > 8 else "")
        note = f"; {len(baked.unmatched_bones)} keyed bones are not in the model ({shown})"
    who = model.name if model is not None else "the built-in mannequin"
    return f"wrote {output}: {baked.n_frames} frames × {len(baked.bone_names)} bones on {who} at {fps:g} fps{note}"
