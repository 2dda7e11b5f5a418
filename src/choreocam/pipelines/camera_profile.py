"""``choreocam camera profile | pool | distance``: camera style from files (:mod:`choreocam.director.profile`).

A camera VMD is measured against its dance VMD played on a model (default: the mannequin; the DCM joints of the
playback), on the camera's timeline (frame 0 to its last key; the dance holds its last pose after its end), and,
with ``--music``, against the song's beats, downbeats and phrases (the song starting at ``--music-offset``).
"""

from __future__ import annotations

import json
from pathlib import Path

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text, check_output, require_file
from choreocam.director.profile import (
    CameraProfile,
    camera_profile,
    pool_profiles,
    profile_distance,
    profile_from_json,
    profile_table,
)

__all__ = ["distance_files", "pool_files", "profile_files", "read_profile"]


def _write(profile: CameraProfile, out: Path | None) -> str:
    if out is None:
        return ""
    atomic_write_text(out, json.dumps(profile.to_json(), indent=1, ensure_ascii=False) + "\n")
    return f"\nwrote {out}"


def profile_files(camera: PathLike, motion: PathLike, *, model: PathLike | None = None,
                  music: PathLike | None = None, music_offset: int = 0, out: PathLike | None = None,
                  plot: PathLike | None = None, force: bool = False) -> tuple[CameraProfile, str]:
    """Profile a camera VMD filming a dance VMD: ``(profile, text to print)``; writes ``out`` (JSON) and ``plot``
    (PNG: the shot timeline and the size, angle, roll and view-angle distributions) when given.

    Raises:
        UsageError: missing files, an output that exists (without ``force``) or is an input.
        ConfigError: not a camera VMD, not a dance VMD, bad offset.
    """
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions, sample_camera_track
    from choreocam.core.limits import check_frame_offset
    from choreocam.director.analysis import cut_starts
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd

    cam_path, dance_path = require_file(camera, what="camera"), require_file(motion, what="dance")
    inputs = [cam_path, dance_path] + [require_file(p, what=w) for p, w in ((model, "model"), (music, "song"))
                                       if p is not None]
    offset = check_frame_offset(music_offset, name="--music-offset")
    dst = Path(out) if out is not None else None
    if dst is not None:
        if dst.suffix.lower() != ".json":
            raise UsageError(f"{dst}: -o must end in .json")
        check_output(dst, force=force, inputs=inputs)
    png = Path(plot) if plot is not None else None
    if png is not None:
        if png.suffix.lower() != ".png":
            raise UsageError(f"{png}: --plot must end in .png")
        check_output(png, force=force, inputs=inputs)
    cam = read_vmd(cam_path)
    if len(cam.cameras) == 0:
        raise ConfigError(f"{cam_path}: not a camera motion (it has no camera keys)")
    vmd = read_vmd(dance_path)
    if len(vmd.bones) == 0:
        raise ConfigError(f"{dance_path}: not a dance motion (it has no bone keys)")
    track = sample_camera_track(cam, fps=30.0)
    n = len(track.samples.fov)
    mmd_model = read_model(model) if model is not None else build_mannequin()
    joints = dcm_joint_positions(bake_motion(mmd_model, vmd, fps=30.0, n_frames=n), warn=False)
    beats = phrases = None
    if music is not None:
        from choreocam.pipelines.film import analyse_song

        song = analyse_song(music, offset=offset, n_frames=n)
        beats, phrases = song.beats, song.phrase_frames
    prof = camera_profile(track, joints, cut_starts(cam), fps=30.0, beats=beats, phrase_frames=phrases,
                          source=cam_path.name)
    text = profile_table(prof) + _write(prof, dst)
    if png is not None:
        from choreocam.director.profile import HISTOGRAMS
        from choreocam.render.plots import plot_camera_profile

        dists = {cam_path.name: {k: prof.distribution(k) for k in HISTOGRAMS if prof.distribution(k)}}
        plot_camera_profile(dists, png, shots=[(s["start_s"], s["end_s"], s["size"]) for s in prof.shots],
                            title=f"{cam_path.name}: {prof.n_shots} shots, {prof.shots_per_minute:.1f} per minute")
        text += f"\nwrote {png}"
    return prof, text


def read_profile(path: PathLike) -> CameraProfile:
    """Read a profile JSON (``camera profile -o``).

    Raises:
        UsageError: no such file. FormatError: not JSON. ConfigError: not a camera profile of this version.
    """
    p = require_file(path, what="camera profile")
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{p}: not a JSON camera profile ({exc})") from None
    return profile_from_json(doc, source=str(p))


def pool_files(paths: list[PathLike], out: PathLike, *, force: bool = False) -> str:
    """``camera pool P1.json P2.json … -o style.json``: one profile (a style) from several."""
    if not paths:
        raise UsageError("give at least one profile to pool")
    dst = Path(out)
    if dst.suffix.lower() != ".json":
        raise UsageError(f"{dst}: -o must end in .json")
    check_output(dst, force=force, inputs=paths)
    pooled = pool_profiles([read_profile(p) for p in paths])
    return profile_table(pooled) + _write(pooled, dst)


def distance_files(a: PathLike, b: PathLike) -> str:
    """``camera distance A.json B.json``: per-statistic distances and the total (a Markdown table)."""
    d = profile_distance(read_profile(a), read_profile(b))
    return "| statistic | distance |\n|---|---|\n" + "\n".join(f"| {k} | {v:.3f} |" for k, v in d.items())
