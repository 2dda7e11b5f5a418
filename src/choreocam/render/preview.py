"""Preview videos and storyboards of a dance and a camera, from files (``choreocam render`` and ``storyboard``).

A *dancer* is a motion VMD played on a model (PMD/PMX, or the built-in mannequin) and drawn as its
skinned mesh, or joint-only motion from an ``.npz`` drawn as capsules. Joint ``.npz`` layout (any of
these keys; everything else is ignored):

* ``positions`` or ``joints``: (F, J, 3) float joint positions, right-handed, y-up (what
  ``choreocam motion bake`` writes, and SMPL/AIST++ joints);
* ``parents``: (J,) int parent index per joint (−1 for roots). Without it, 24 joints are taken as
  SMPL's tree and a ``dcm_positions`` array (``motion bake``) as the 60 DCM joints;
* ``fps``: frame rate (default 30); ``names`` or ``bone_names``: joint names (colour the sides);
* ``units``: ``"mmd"`` (MMD units, about 8 cm), ``"m"`` or ``"cm"``. Without it, a skeleton under
  3 units tall is taken as metres and one over 60 as centimetres (with a warning).

Views: ``shot`` looks through the camera VMD (its vertical view angle, orthographic when the key
says so); ``overview`` is a fixed camera that frames the dancer and the camera path over the whole
excerpt and draws the shot camera's frustum; ``both`` puts them side by side (each panel at the
given size, so the video is twice as wide).
"""

from __future__ import annotations

import math
import time
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from choreocam.core.errors import ConfigError, FormatError
from choreocam.core.limits import check_seconds
from choreocam.core.paths import PathLike, ensure_distinct, require_file
from choreocam.geometry.camera import CameraPose
from choreocam.geometry.interpolation import MMD_FPS
from choreocam.geometry.skeletons import DCM_JOINTS, DCM_PARENTS, SMPL_JOINTS, SMPL_PARENTS
from choreocam.render.assets import MeshAsset, SkeletonAsset, skin_matrices
from choreocam.render.storyboard import Tile, compose_storyboard, format_time, shot_spans
from choreocam.render.video import AudioTrack, VideoWriter
from choreocam.render.views import (
    ViewSpec,
    camera_path_lines,
    frustum_lines,
    orthographic,
    overview_pose,
    perspective,
    view_matrix,
)

__all__ = [
    "Dancer",
    "PreviewResult",
    "RenderOptions",
    "Shot",
    "StoryboardResult",
    "load_camera",
    "load_dancer",
    "load_joints_npz",
    "parse_size",
    "render_preview",
    "render_storyboard",
]

VIEWS = ("shot", "overview", "both")
STYLES = ("mesh", "skeleton")
#: MMD units per metre (1 unit = 8 cm).
UNITS_PER_METRE = 12.5
Progress = Callable[[int, int], None]


def parse_size(text: str) -> tuple[int, int]:
    """``"640x360"`` → (640, 360); both even, 16..4096.

    Raises:
        ConfigError: not ``WIDTHxHEIGHT`` with even sizes in range.
    """
    parts = str(text).lower().replace("×", "x").split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise ConfigError(f"size {text!r}: expected WIDTHxHEIGHT, e.g. 640x360") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096) or w % 2 or h % 2:
        raise ConfigError(f"size {text!r}: width and height must be even numbers of pixels in 16..4096")
    return w, h


@dataclass(frozen=True)
class RenderOptions:
    """How to render.

    Attributes:
        width, height: one view panel in pixels (default 640×360, 16:9).
        view: ``"shot"``, ``"overview"`` or ``"both"``; ``None`` = shot with a camera, overview without.
        start: first motion time shown, seconds.
        duration: seconds to show (``None``: to the end).
        style: ``"mesh"`` (the model's skinned mesh) or ``"skeleton"`` (capsules on the joints).
        samples: MSAA samples (0 = off).
        crf: x264 constant rate factor (quality; lower is better).
    """

    width: int = 640
    height: int = 360
    view: str | None = None
    start: float = 0.0
    duration: float | None = None
    style: str = "mesh"
    samples: int = 4
    crf: int = 20

    def __post_init__(self) -> None:
        parse_size(f"{self.width}x{self.height}")
        if self.view is not None and self.view not in VIEWS:
            raise ConfigError(f"view must be one of {', '.join(VIEWS)}, got {self.view!r}")
        if self.style not in STYLES:
            raise ConfigError(f"style must be one of {', '.join(STYLES)}, got {self.style!r}")
        check_seconds(self.start, name="start", allow_zero=True)
        if self.duration is not None:
            check_seconds(self.duration, name="duration")

    @property
    def aspect(self) -> float:
        return self.width / self.height


# -- dancers ---------------------------------------------------------------------------------------
@dataclass
class Dancer:
    """Something to draw over time, possibly only a window of a longer motion.

    Frame numbers (:meth:`pose`, :meth:`points_at`, :attr:`n_frames`) always count from the start of
    the whole motion; the arrays hold its frames ``first_frame`` .. ``first_frame + len(points) − 1``.

    Attributes:
        asset: a :class:`MeshAsset` (with ``world`` bone matrices) or a :class:`SkeletonAsset`.
        fps: frame rate.
        points: (F, J, 3) joint/bone positions of the frames held (framing and tests).
        world: (F, B, 4, 4) bone world matrices for a mesh, else ``None``.
        name: for messages.
        first_frame: the motion frame of ``points[0]`` (0 for a whole motion).
        total_frames: frames of the whole motion (``None``: ``first_frame + len(points)``).
    """

    asset: MeshAsset | SkeletonAsset
    fps: float
    points: np.ndarray
    world: np.ndarray | None = None
    name: str = ""
    first_frame: int = 0
    total_frames: int | None = None

    def __post_init__(self) -> None:
        held = int(self.points.shape[0])
        total = self.first_frame + held if self.total_frames is None else self.total_frames
        if held < 1 or self.first_frame < 0 or self.first_frame + held > total:
            raise ConfigError(f"dancer {self.name!r}: frames {self.first_frame}..{self.first_frame + held - 1} "
                              f"must be a non-empty part of the motion's {total} frames")
        self.total_frames = int(total)

    @property
    def n_frames(self) -> int:
        """Frames of the whole motion (not only those held)."""
        return int(self.total_frames)  # type: ignore[arg-type]

    def _rows(self, frames: np.ndarray | int) -> np.ndarray:
        """Rows of the held arrays for motion frames (clamped to the motion); refuses frames outside the window."""
        f = np.clip(np.asarray(frames, dtype=np.int64), 0, self.n_frames - 1)
        rows = f - self.first_frame
        held = int(self.points.shape[0])
        outside = (rows < 0) | (rows >= held)
        if outside.any():
            raise ConfigError(f"dancer {self.name!r} holds motion frames {self.first_frame}.."
                              f"{self.first_frame + held - 1} only, not frame {int(f[outside].flat[0])}; "
                              "load it with the start and duration that are rendered")
        return rows

    def points_at(self, frames: np.ndarray) -> np.ndarray:
        """(..., J, 3) positions at motion frames ``frames`` (clamped to the motion)."""
        return self.points[self._rows(frames)]

    def pose(self, frame: int) -> np.ndarray:
        """What :meth:`choreocam.render.gl.Renderer.render` takes for ``frame`` (clamped to the motion)."""
        f = int(self._rows(int(frame)))
        if isinstance(self.asset, MeshAsset):
            return skin_matrices(self.world[f], self.asset.rest)
        return self.asset.joints[f]


def load_joints_npz(path: PathLike) -> SkeletonAsset:
    """Read joint-only motion from an ``.npz`` (layout in the module docstring); never unpickles.

    Raises:
        FormatError: not an npz, no joint array, wrong shapes, or bad values — naming the file and key.
    """
    p = require_file(path, what="joint motion file")
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise FormatError(f"{p}: not a readable .npz of plain arrays ({exc})") from exc
    key = next((k for k in ("positions", "joints") if k in arrays), None)
    names: tuple[str, ...] = ()
    if "parents" not in arrays and "dcm_positions" in arrays:
        key, parents, names = "dcm_positions", np.asarray(DCM_PARENTS), DCM_JOINTS
    if key is None:
        raise FormatError(f"{p}: expected a 'positions' or 'joints' array of shape (frames, joints, 3); "
                          f"the file has {sorted(arrays) or 'no arrays'}")
    joints = np.asarray(arrays[key])
    if joints.ndim != 3 or joints.shape[-1] != 3 or joints.shape[0] < 1 or joints.shape[1] < 1:
        raise FormatError(f"{p}: '{key}' must have shape (frames, joints, 3), got {joints.shape}")
    if not np.issubdtype(joints.dtype, np.number) or not np.all(np.isfinite(joints)):
        raise FormatError(f"{p}: '{key}' must hold finite numbers")
    n_joints = joints.shape[1]
    if key != "dcm_positions":
        if "parents" in arrays:
            parents = np.asarray(arrays["parents"])
            if parents.shape != (n_joints,) or not np.issubdtype(parents.dtype, np.integer):
                raise FormatError(f"{p}: 'parents' must be {n_joints} integers, got {parents.shape} {parents.dtype}")
            if np.any((parents < -1) | (parents >= n_joints)):
                raise FormatError(f"{p}: 'parents' must be -1 or joint indices below {n_joints}")
        elif n_joints == len(SMPL_PARENTS):
            parents, names = np.asarray(SMPL_PARENTS), SMPL_JOINTS
        elif n_joints == len(DCM_PARENTS):
            parents, names = np.asarray(DCM_PARENTS), DCM_JOINTS
        else:
            raise FormatError(f"{p}: no 'parents' array, and {n_joints} joints is neither SMPL (24) nor DCM (60)")
        for nk in ("names", "bone_names"):
            if nk in arrays and np.asarray(arrays[nk]).shape == (n_joints,):
                names = tuple(str(n) for n in arrays[nk])
    fps = float(arrays["fps"]) if "fps" in arrays else MMD_FPS
    if not (math.isfinite(fps) and fps > 0):
        raise FormatError(f"{p}: 'fps' must be positive, got {fps!r}")
    joints = joints.astype(np.float64) * _unit_scale(p, arrays, joints)
    return SkeletonAsset(joints=joints.astype(np.float32), parents=parents.astype(np.int64), fps=fps,
                         radius=0.45, names=tuple(names))


def _unit_scale(p: Path, arrays: dict[str, np.ndarray], joints: np.ndarray) -> float:
    if "units" in arrays:
        unit = str(arrays["units"])
        scales = {"mmd": 1.0, "m": UNITS_PER_METRE, "cm": UNITS_PER_METRE / 100.0}
        if unit not in scales:
            raise FormatError(f"{p}: 'units' must be one of mmd, m, cm, got {unit!r}")
        return scales[unit]
    height = float(np.ptp(joints[0, :, 1]))
    if height < 3.0:
        warnings.warn(f"{p}: no 'units' array; the skeleton is {height:.2f} tall, taken as metres", stacklevel=3)
        return UNITS_PER_METRE
    if height > 60.0:
        warnings.warn(f"{p}: no 'units' array; the skeleton is {height:.0f} tall, taken as centimetres",
                      stacklevel=3)
        return UNITS_PER_METRE / 100.0
    return 1.0


def load_dancer(motion: PathLike, *, model: PathLike | None = None, style: str = "mesh", start: float = 0.0,
                duration: float | None = None) -> Dancer:
    """A dancer from a motion VMD (on ``model``, default the mannequin) or a joint ``.npz``.

    A VMD is played only over the excerpt that :class:`RenderOptions` with the same ``start`` and
    ``duration`` (seconds) shows, so memory and time follow the excerpt, not the motion's length;
    frame numbers still count from the motion's start (:class:`Dancer`). The defaults play it all.

    Raises:
        FormatError: unreadable files.
        ConfigError: a bad style, start or duration, or a model given with a joint file.
    """
    from choreocam.convert.mannequin import build_mannequin
    from choreocam.convert.mmd_playback import bake_motion, dcm_joint_positions, played_frames, warn_unmatched_bones
    from choreocam.formats.model import read_model
    from choreocam.formats.vmd import read_vmd

    if style not in STYLES:
        raise ConfigError(f"style must be one of {', '.join(STYLES)}, got {style!r}")
    check_seconds(start, name="start", allow_zero=True)
    if duration is not None:
        check_seconds(duration, name="duration")
    path = require_file(motion, what="motion file")
    if path.suffix.lower() == ".npz":
        if model is not None:
            raise ConfigError(f"{path}: a joint .npz is drawn as a skeleton; --model applies to VMD motions only")
        sk = load_joints_npz(path)
        return Dancer(asset=sk, fps=sk.fps, points=sk.joints, name=path.name)
    if path.suffix.lower() != ".vmd":
        raise FormatError(f"{path}: expected a motion .vmd or a joint .npz")
    vmd = read_vmd(path)
    if vmd.is_camera_file():
        raise FormatError(f"{path}: this is a camera motion (no bone keys); pass it as the camera, not the dance")
    mmd_model = read_model(model) if model is not None else build_mannequin()
    total = played_frames(mmd_model, vmd, fps=MMD_FPS)
    # the frames the excerpt can show, clamped to the motion as Dancer.pose clamps them (a camera may run longer)
    first, stop = _excerpt(start, duration, MMD_FPS)
    lo = min(first, total - 1)
    hi = total if stop is None else max(lo + 1, min(stop, total))
    baked = bake_motion(mmd_model, vmd, fps=MMD_FPS, first_frame=lo, n_frames=hi - lo)
    warn_unmatched_bones(baked, path)
    window = {"name": path.name, "first_frame": lo, "total_frames": total}
    if style == "skeleton":
        joints = dcm_joint_positions(baked, warn=False)
        sk = SkeletonAsset(joints=joints, parents=np.asarray(DCM_PARENTS), fps=baked.fps, names=DCM_JOINTS)
        return Dancer(asset=sk, fps=baked.fps, points=joints, **window)
    asset = MeshAsset.from_model(mmd_model, texture_dir=Path(model).parent if model is not None else None)
    return Dancer(asset=asset, fps=baked.fps, points=baked.positions, world=baked.world, **window)


# -- cameras ---------------------------------------------------------------------------------------
@dataclass
class Shot:
    """Per-frame shot camera: pose arrays (F, 3), vertical view angle (F,), orthographic flags, cut frames."""

    pose: CameraPose
    fov: np.ndarray
    orthographic: np.ndarray
    distance: np.ndarray
    cuts: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    @property
    def n_frames(self) -> int:
        return int(self.fov.shape[0])

    def at(self, frame: int) -> tuple[CameraPose, float, bool, float]:
        f = min(max(int(frame), 0), self.n_frames - 1)
        p = self.pose
        return (CameraPose(eye=p.eye[f], x_axis=p.x_axis[f], y_axis=p.y_axis[f], z_axis=p.z_axis[f]),
                float(self.fov[f]), bool(self.orthographic[f]), float(self.distance[f]))


def load_camera(camera: PathLike, *, fps: float = MMD_FPS) -> Shot:
    """Sample a camera VMD per output frame (MMD in-betweening and pose convention), with its cuts.

    Raises:
        FormatError: not a camera VMD.
    """
    from choreocam.convert.mmd_playback import sample_camera_track
    from choreocam.formats.vmd import camera_cuts, read_vmd

    path = require_file(camera, what="camera file")
    vmd = read_vmd(path)
    if len(vmd.cameras) == 0:
        raise FormatError(f"{path}: the file has no camera keys (is it a dance motion? pass it as --motion)")
    track = sample_camera_track(vmd, fps=fps)
    s = track.samples
    cuts_vmd = camera_cuts(vmd.cameras)
    # a cut between VMD frames f and f+1 starts the new shot at output frame ceil((f + 1) · fps / 30) .
    starts = np.ceil((cuts_vmd + 1) * fps / MMD_FPS - 1e-9).astype(np.int64)
    return Shot(pose=track.pose, fov=np.asarray(s.fov, np.float64), orthographic=np.asarray(s.perspective) != 0,
                distance=np.asarray(s.distance, np.float64), cuts=starts - 1)


def _shot_view(shot: Shot, frame: int, aspect: float) -> ViewSpec:
    pose, fov, ortho, distance = shot.at(frame)
    proj = (orthographic(abs(distance) * math.tan(math.radians(fov) / 2.0), aspect) if ortho
            else perspective(fov, aspect))
    return ViewSpec(view=view_matrix(pose), projection=proj)


_FRUSTUM_COLOUR = (1.0, 0.85, 0.25)
_PATH_COLOUR = (0.95, 0.55, 0.20)


class _Overview:
    """The fixed overview camera over frames [first, end) and its overlays."""

    def __init__(self, dancer: Dancer, shot: Shot | None, first: int, end: int, aspect: float, *,
                 fov: float = 40.0) -> None:
        step = max(1, (end - first) // 300)
        pts = [dancer.points_at(np.arange(first, end, step)).reshape(-1, 3)]
        self.path = np.zeros((0, 2, 3), np.float32)
        if shot is not None:
            cam_idx = np.arange(first, end).clip(0, shot.n_frames - 1)
            eyes = np.asarray(shot.pose.eye)[cam_idx]
            segs = camera_path_lines(eyes)
            keep = ~np.isin(cam_idx[:-1], shot.cuts)  # no line across a cut
            self.path = segs[keep]
            pts.append(eyes[::step])
        every = np.concatenate(pts)
        self.pose = overview_pose(every, fov=fov, aspect=aspect)
        lo, hi = every.min(axis=0), every.max(axis=0)
        self.frustum_depth = max(3.0, 0.12 * float(np.linalg.norm(hi - lo)))
        self.fov, self.aspect = fov, aspect
        self.view = view_matrix(self.pose)
        self.projection = perspective(fov, aspect)

    def spec(self, shot: Shot | None, frame: int) -> ViewSpec:
        if shot is None:
            return ViewSpec(view=self.view, projection=self.projection)
        pose, fov, _, _ = shot.at(frame)
        fr = frustum_lines(pose, fov, self.aspect, depth=self.frustum_depth)
        lines = np.concatenate([self.path, fr]) if self.path.size else fr
        colours = np.concatenate([np.tile(np.asarray(_PATH_COLOUR, np.float32) * 0.8, (len(self.path), 1)),
                                  np.tile(np.asarray(_FRUSTUM_COLOUR, np.float32), (len(fr), 1))])
        return ViewSpec(view=self.view, projection=self.projection, lines=lines, line_colours=colours)


def _excerpt(start: float, duration: float | None, fps: float) -> tuple[int, int | None]:
    """First frame and end frame (``None``: to the end) of an excerpt, before clamping to the motion."""
    first = int(round(start * fps))
    return first, (None if duration is None else first + max(1, int(round(duration * fps))))


def _frame_range(options: RenderOptions, total: int, fps: float) -> tuple[int, int]:
    first, stop = _excerpt(options.start, options.duration, fps)
    if first >= total:
        raise ConfigError(f"start {options.start:g} s is past the end of the motion ({total / fps:.2f} s)")
    end = total if stop is None else min(total, stop)
    return first, end


# -- the two products ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PreviewResult:
    """What :func:`render_preview` wrote: path, frame count, fps, size, wall seconds and frames per second."""

    path: Path
    n_frames: int
    fps: float
    width: int
    height: int
    seconds: float

    @property
    def render_fps(self) -> float:
        return self.n_frames / self.seconds if self.seconds > 0 else float("inf")


def _setup(dancer: Dancer, shot: Shot | None, options: RenderOptions) -> tuple[str, int, int]:
    view = options.view or ("shot" if shot is not None else "overview")
    if view != "overview" and shot is None:
        raise ConfigError(f"view {view!r} needs a camera (--camera CAMERA.vmd)")
    total = max(dancer.n_frames, shot.n_frames if shot is not None else 0)
    first, end = _frame_range(options, total, dancer.fps)
    dancer.points_at(np.array([first, end - 1]))  # a dancer loaded for another excerpt is refused before any work
    return view, first, end


def render_preview(
    dancer: Dancer,
    output: PathLike,
    *,
    shot: Shot | None = None,
    music: AudioTrack | None = None,
    options: RenderOptions = RenderOptions(),
    progress: Progress | None = None,
    inputs: tuple[PathLike, ...] = (),
) -> PreviewResult:
    """Render ``dancer`` (through ``shot``, if any) to an H.264 MP4 at the dancer's fps, with ``music`` as AAC.

    Args:
        dancer: from :func:`load_dancer`.
        output: the .mp4 to write (atomically).
        shot: the camera (:func:`load_camera`); needed for the shot view.
        music: the song and the motion time at which it starts.
        options: size, view, excerpt, style, quality.
        progress: called with (frames done, frames total) after each frame.
        inputs: input files the output must not overwrite.

    Raises:
        ConfigError: bad options (a shot view without a camera, a start past the end).
        MissingDependencyError: no OpenGL or ffmpeg.
    """
    from choreocam.render.gl import Renderer

    ensure_distinct(output, *inputs, *([music.path] if music is not None else []))
    view, first, end = _setup(dancer, shot, options)
    overview = _Overview(dancer, shot, first, end, options.aspect) if view != "shot" else None
    n_views = 2 if view == "both" else 1
    t0 = time.perf_counter()
    with Renderer(options.width, options.height, dancer.asset, views=n_views, samples=options.samples) as r:
        writer = VideoWriter(output, width=options.width * n_views, height=options.height, fps=dancer.fps,
                             audio=music, start=first / dancer.fps, crf=options.crf)
        with writer.open(end - first):
            for k, f in enumerate(range(first, end)):
                specs = []
                if view in ("shot", "both"):
                    specs.append(_shot_view(shot, f, options.aspect))
                if overview is not None:
                    specs.append(overview.spec(shot, f))
                writer.write(r.render(dancer.pose(f), specs))
                if progress is not None:
                    progress(k + 1, end - first)
    return PreviewResult(path=Path(output), n_frames=end - first, fps=dancer.fps,
                         width=options.width * n_views, height=options.height, seconds=time.perf_counter() - t0)


@dataclass(frozen=True)
class StoryboardResult:
    """What :func:`render_storyboard` wrote: the path, the shots shown ([start, stop) frames) and all shots found."""

    path: Path
    shots: tuple[tuple[int, int], ...]
    n_shots: int


def render_storyboard(
    dancer: Dancer,
    output: PathLike,
    *,
    shot: Shot | None = None,
    options: RenderOptions = RenderOptions(width=320, height=180),
    columns: int = 4,
    max_tiles: int = 60,
    every: float = 5.0,
    title: str = "",
    inputs: tuple[PathLike, ...] = (),
) -> StoryboardResult:
    """Write a PNG contact sheet: the middle frame of every shot (between cuts), timestamped.

    Without a camera the tiles are overview frames every ``every`` seconds. With more shots than
    ``max_tiles``, the first ``max_tiles`` are shown and the title says so.

    Raises:
        ConfigError: bad options.
        MissingDependencyError: no OpenGL or Pillow.
    """
    from choreocam.render.gl import Renderer

    if not (math.isfinite(every) and every > 0):
        raise ConfigError(f"storyboard interval must be > 0 s, got {every!r}")
    ensure_distinct(output, *inputs)
    view, first, end = _setup(dancer, shot, options)
    fps = dancer.fps
    if shot is not None:
        spans = shot_spans(shot.cuts, first, end)
    else:
        step = max(1, int(round(every * fps)))
        starts = list(range(first, end, step))
        spans = [(s, min(s + step, end)) for s in starts]
    shown = spans[:max_tiles]
    overview = _Overview(dancer, shot, first, end, options.aspect) if view != "shot" else None
    tiles = []
    with Renderer(options.width, options.height, dancer.asset, views=2 if view == "both" else 1,
                  samples=options.samples) as r:
        for i, (a, b) in enumerate(shown):
            f = (a + b - 1) // 2
            specs = []
            if view in ("shot", "both"):
                specs.append(_shot_view(shot, f, options.aspect))
            if overview is not None:
                specs.append(overview.spec(shot, f))
            img = r.render(dancer.pose(f), specs).copy()
            extra = ""
            if shot is not None:
                _, fov, _, distance = shot.at(f)
                extra = f"  {fov:.0f}°  d {abs(distance):.0f}"
            tiles.append(Tile(image=img, caption=f"#{i + 1}  {format_time(a / fps)} - {format_time(b / fps)}",
                              detail=f"frames {a}-{b - 1}, {(b - a) / fps:.1f} s{extra}"))
    head = title or dancer.name
    what = "shots" if shot is not None else f"frames every {every:g} s"
    more = f" (first {len(shown)} of {len(spans)})" if len(spans) > len(shown) else ""
    compose_storyboard(tiles, output, title=f"{head}: {len(spans)} {what}{more}", columns=columns)
    return StoryboardResult(path=Path(output), shots=tuple(shown), n_shots=len(spans))
