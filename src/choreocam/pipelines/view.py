"""The browser player: what a folder holds for it (``viewer.json``), and serving it (``choreocam view``).

``viewer.json`` (written by ``film``) names the files the page plays, so that it needs no guessing::

    {"format": "choreocam-viewer", "version": 1, "fps": 30, "frames": 1234, "title": "song.wav",
     "model": "model.pmx", "motion": "dance.vmd", "camera": "camera.vmd",
     "music": "/home/me/songs/song.wav", "music_offset_frames": 0,
     "shots": "shots.json", "report": "report.json"}

Paths are relative to the folder (``/``-separated) or absolute (a song or a user's model kept elsewhere).
``model``, ``motion``, ``camera``, ``music``, ``shots`` and ``report`` may be null; ``frames`` is the timeline's
length in 30-fps frames; the song starts at motion frame ``music_offset_frames``.

Serving (:func:`serve_viewer`) puts the page on 127.0.0.1: the folder under ``/files/``, a file outside it under
``/ext/<name>/`` (a model's whole folder, for its textures; any other file alone), the player's bundle under
``/player/`` and the page's manifest (the files as URLs, the shots in frames) as ``/manifest.json``. Without a
model the built-in mannequin is written to a temporary folder for the page.
"""

from __future__ import annotations

import json
import tempfile
import threading
import webbrowser
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path, PurePosixPath
from typing import Any

from choreocam.core.errors import ConfigError, UsageError
from choreocam.core.paths import PathLike, atomic_write_text, require_file

__all__ = ["VIEWER_FILE", "VIEWER_FORMAT", "VIEWER_VERSION", "ViewerPlan", "bundle_dir", "camera_cut_frames",
           "plan_view", "serve_viewer", "viewer_manifest", "write_viewer_manifest"]

VIEWER_FILE = "viewer.json"
VIEWER_FORMAT = "choreocam-viewer"
VIEWER_VERSION = 1
FPS = 30
_FILE_FIELDS = ("model", "motion", "camera", "music", "shots", "report")
_MODEL_SUFFIXES = (".pmx", ".pmd")
_MUSIC_SUFFIXES = (".wav", ".mp3", ".ogg", ".flac", ".m4a", ".aac", ".opus")


def bundle_dir() -> Path:
    """The built player (``index.html``, ``player.js``, its wasm) shipped in the package."""
    folder = Path(str(resources.files("choreocam.render") / "player"))
    if not (folder / "index.html").is_file() or not (folder / "player.js").is_file():
        raise UsageError(f"{folder}: the browser player's bundle is missing from this install "
                         "(rebuild it with `node web/player/build.mjs`)")
    return folder


def _entry(folder: Path, path: PathLike | None) -> str | None:
    """``path`` as viewer.json stores it: relative to ``folder`` when under it, else absolute."""
    if path is None:
        return None
    p = Path(path).resolve()
    base = folder.resolve()
    return p.relative_to(base).as_posix() if p.is_relative_to(base) else str(p)


def viewer_manifest(folder: PathLike, *, frames: int, model: PathLike | None = None,
                    motion: PathLike | None = None, camera: PathLike | None = None,
                    music: PathLike | None = None, music_offset_frames: int = 0, shots: PathLike | None = None,
                    report: PathLike | None = None, title: str = "") -> dict[str, Any]:
    """The content of ``folder/viewer.json`` (module docstring) for these files."""
    base = Path(folder)
    return {"format": VIEWER_FORMAT, "version": VIEWER_VERSION, "fps": FPS, "frames": int(frames),
            "title": str(title), "model": _entry(base, model), "motion": _entry(base, motion),
            "camera": _entry(base, camera), "music": _entry(base, music),
            "music_offset_frames": int(music_offset_frames), "shots": _entry(base, shots),
            "report": _entry(base, report)}


def write_viewer_manifest(folder: PathLike, **fields: Any) -> Path:
    """Write ``folder/viewer.json`` atomically (arguments of :func:`viewer_manifest`)."""
    doc = viewer_manifest(folder, **fields)
    return atomic_write_text(Path(folder) / VIEWER_FILE, json.dumps(doc, indent=2, ensure_ascii=False) + "\n")


@dataclass
class ViewerPlan:
    """What one page plays: the files, the server's folder and mounts, and the page's manifest."""

    root: Path | None
    files: dict[str, Path | None]
    music_offset_frames: int
    frames: int
    title: str
    shots: list[dict[str, Any]] = field(default_factory=list)
    cuts: list[int] = field(default_factory=list)
    mounts: dict[str, Path] = field(default_factory=dict)
    urls: dict[str, str | None] = field(default_factory=dict)
    temp: tempfile.TemporaryDirectory | None = None

    def page_manifest(self) -> dict[str, Any]:
        """``/manifest.json``: the files as the page fetches them."""
        return {"title": self.title, "fps": FPS, "frames": self.frames, **self.urls,
                "music_offset_frames": self.music_offset_frames, "shots": self.shots, "cuts": self.cuts}

    def close(self) -> None:
        if self.temp is not None:
            self.temp.cleanup()
            self.temp = None


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f"{path}: not readable as JSON ({err})") from None


def _read_manifest(path: Path) -> dict[str, Any]:
    doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != VIEWER_FORMAT:
        raise ConfigError(f"{path}: not a choreocam viewer manifest (expected \"format\": \"{VIEWER_FORMAT}\")")
    if doc.get("version") != VIEWER_VERSION:
        raise ConfigError(f"{path}: 'version' {doc.get('version')!r} is not supported (expected {VIEWER_VERSION})")
    if doc.get("fps", FPS) != FPS:
        raise ConfigError(f"{path}: 'fps' must be {FPS} (MMD's frame rate), got {doc.get('fps')!r}")
    for name in _FILE_FIELDS:
        if doc.get(name) is not None and not isinstance(doc[name], str):
            raise ConfigError(f"{path}: {name!r} must be a path (string) or null, got {doc[name]!r}")
    for name in ("frames", "music_offset_frames"):
        v = doc.get(name, 0)
        if isinstance(v, bool) or not isinstance(v, int) or (name == "frames" and v < 0):
            raise ConfigError(f"{path}: {name!r} must be an integer{' >= 0' if name == 'frames' else ''}, "
                              f"got {v!r}")
    return doc


def _resolve(folder: Path, entry: str, manifest: Path, name: str) -> Path:
    p = Path(entry)
    if not p.is_absolute():
        rel = PurePosixPath(entry)
        if any(part == ".." for part in rel.parts):
            raise ConfigError(f"{manifest}: {name!r} must stay inside the folder (no '..'), got {entry!r}")
        p = folder / rel
    if not p.is_file():
        raise UsageError(f"{manifest}: {name!r} names {p}, which does not exist")
    return p


def _classify_folder(folder: Path) -> dict[str, Path | None]:
    """A folder of user files without viewer.json: one model, one dance VMD, one camera VMD, one song."""
    from choreocam.formats.vmd import read_vmd

    found: dict[str, list[Path]] = {"model": [], "motion": [], "camera": [], "music": []}
    for p in sorted(folder.iterdir()):
        suffix = p.suffix.lower()
        if not p.is_file():
            continue
        if suffix in _MODEL_SUFFIXES:
            found["model"].append(p)
        elif suffix in _MUSIC_SUFFIXES:
            found["music"].append(p)
        elif suffix == ".vmd":
            vmd = read_vmd(p)
            found["camera" if len(vmd.cameras) > 0 and len(vmd.bones) == 0 else "motion"].append(p)
    for name, paths in found.items():
        if len(paths) > 1:
            raise UsageError(f"{folder}: no {VIEWER_FILE}, and {len(paths)} {name} files "
                             f"({', '.join(p.name for p in paths)}): name one with --{name}")
    return {k: (v[0] if v else None) for k, v in found.items()}


def _shots_in_frames(path: Path, fps_default: float = FPS) -> list[dict[str, Any]]:
    doc = _read_json(path)
    shots = doc.get("shots") if isinstance(doc, dict) else None
    if not isinstance(shots, list):
        raise ConfigError(f"{path}: expected a shots file with a 'shots' list")
    fps = doc.get("fps", fps_default)
    rows = []
    for i, s in enumerate(shots):
        if not isinstance(s, dict) or not all(isinstance(s.get(k), int | float) for k in ("start", "end")):
            raise ConfigError(f"{path}: shot {i}: expected numbers 'start' and 'end' (seconds)")
        row = {"start": int(round(s["start"] * fps)), "end": int(round(s["end"] * fps))}
        for k in ("size", "move"):
            if isinstance(s.get(k), str):
                row[k] = s[k]
        if s.get("kept"):
            row["kept"] = True
        rows.append(row)
    return rows


def _report_cuts(path: Path) -> list[int]:
    doc = _read_json(path)
    cuts = (doc.get("camera") or {}).get("cut_frames") if isinstance(doc, dict) else None
    return [int(c) for c in cuts if isinstance(c, int | float)] if isinstance(cuts, list) else []


def _vmd_keys(path: Path, what: str) -> Any:
    """The bone (``motion``) or camera keys of a VMD, refused when it has none."""
    from choreocam.formats.vmd import read_vmd

    vmd = read_vmd(path)
    keys = vmd.cameras if what == "camera" else vmd.bones
    if len(keys) == 0:
        raise UsageError(f"{path}: not a {'camera' if what == 'camera' else 'dance'} VMD (it has no "
                         f"{'camera' if what == 'camera' else 'bone'} keys)")
    return keys


def camera_cut_frames(keys: Any) -> list[int]:
    """Frames where a camera cuts: a key one frame after the previous key (MMD's convention)."""
    import numpy as np

    frames = np.unique(np.asarray(keys["frame"], np.int64))
    return [int(f) for f in frames[1:][np.diff(frames) == 1]]


def plan_view(folder: PathLike | None = None, *, model: PathLike | None = None, motion: PathLike | None = None,
              camera: PathLike | None = None, music: PathLike | None = None, music_offset: int | None = None,
              shots: PathLike | None = None) -> ViewerPlan:
    """What to play: ``folder``'s ``viewer.json`` (or its files, one of each kind), with the given files instead.

    Raises:
        UsageError: nothing to play, a missing file, a VMD of the wrong kind, an ambiguous folder.
        ConfigError: a malformed viewer.json or shots file (naming the file and the field).
    """
    root = None if folder is None else Path(folder)
    if root is not None and not root.is_dir():
        raise UsageError(f"{root}: not a folder (give an output folder of `choreocam film`, or the files "
                         "with --model/--motion/--camera/--music)")
    files: dict[str, Path | None] = dict.fromkeys(_FILE_FIELDS)
    offset, frames, title = 0, 0, ""
    if root is not None and (root / VIEWER_FILE).is_file():
        manifest = root / VIEWER_FILE
        doc = _read_manifest(manifest)
        for name in _FILE_FIELDS:
            if doc.get(name) is not None:
                files[name] = _resolve(root, doc[name], manifest, name)
        offset, frames, title = int(doc.get("music_offset_frames", 0)), int(doc.get("frames", 0)), doc.get("title", "")
    elif root is not None and all(v is None for v in (model, motion, camera, music)):
        files.update(_classify_folder(root))
    for name, given in (("model", model), ("motion", motion), ("camera", camera), ("music", music),
                        ("shots", shots)):
        if given is not None:
            files[name] = require_file(given, what={"motion": "dance VMD", "camera": "camera VMD",
                                                    "shots": "shots file"}.get(name, name))
    if files["model"] is not None and files["model"].suffix.lower() not in _MODEL_SUFFIXES:
        raise UsageError(f"{files['model']}: expected a .pmx or .pmd model")
    if all(files[k] is None for k in ("motion", "camera")):
        raise UsageError(f"{root if root is not None else 'choreocam view'}: nothing to play: no {VIEWER_FILE}, "
                         "dance VMD or camera VMD (give --motion and/or --camera)")
    if music_offset is not None:
        offset = int(music_offset)
    camera_keys = None
    for name in ("motion", "camera"):
        if files[name] is not None:
            keys = _vmd_keys(files[name], name)
            frames = max(frames, int(keys["frame"].max()) + 1)
            camera_keys = keys if name == "camera" else camera_keys
    if not title:
        title = (files["music"] or files["motion"] or files["camera"]).name  # type: ignore[union-attr]
    plan = ViewerPlan(root=root, files=files, music_offset_frames=offset, frames=frames, title=str(title))
    if files["shots"] is not None:
        plan.shots = _shots_in_frames(files["shots"])
    if files["report"] is not None:
        plan.cuts = _report_cuts(files["report"])
    if not plan.shots and not plan.cuts and camera_keys is not None:
        plan.cuts = camera_cut_frames(camera_keys)
    if files["model"] is None:
        from choreocam.convert.mannequin import build_mannequin
        from choreocam.formats.pmx import write_pmx

        plan.temp = tempfile.TemporaryDirectory(prefix="choreocam-view-")
        files["model"] = Path(plan.temp.name) / "mannequin.pmx"
        write_pmx(build_mannequin(), files["model"])
    _assign_urls(plan)
    return plan


def _url(path: PurePosixPath | str) -> str:
    from urllib.parse import quote

    return quote(str(path), safe="/")


def _assign_urls(plan: ViewerPlan) -> None:
    base = None if plan.root is None else plan.root.resolve()
    for name in ("model", "motion", "camera", "music"):
        p = plan.files[name]
        if p is None:
            plan.urls[name] = None
            continue
        real = p.resolve()
        if base is not None and real.is_relative_to(base):
            plan.urls[name] = "/files/" + _url(real.relative_to(base).as_posix())
        elif name == "model":  # its whole folder: the textures beside it
            plan.mounts["model"] = real.parent
            plan.urls[name] = "/ext/model/" + _url(real.name)
        else:
            plan.mounts[name] = real
            plan.urls[name] = f"/ext/{name}/" + _url(real.name)


def serve_viewer(folder: PathLike | None = None, *, model: PathLike | None = None, motion: PathLike | None = None,
                 camera: PathLike | None = None, music: PathLike | None = None, music_offset: int | None = None,
                 shots: PathLike | None = None, port: int = 0, open_browser: bool = True,
                 announce: Callable[[str], None] = print, stop: threading.Event | None = None) -> None:
    """Serve the player for a folder or files (:func:`plan_view`) until Ctrl-C (or ``stop`` is set).

    ``announce`` is called once with the page's URL, when the server is listening.

    Raises:
        UsageError / ConfigError: as :func:`plan_view`; a port that cannot be bound.
    """
    from choreocam.render.web_server import ViewerServer

    plan = plan_view(folder, model=model, motion=motion, camera=camera, music=music, music_offset=music_offset,
                     shots=shots)
    try:
        server = ViewerServer(plan.root, bundle_dir(), port=port, mounts=plan.mounts,
                              manifest=json.dumps(plan.page_manifest(), ensure_ascii=False).encode())
        try:
            server.start()
            announce(server.url)
            if open_browser and not _open(server.url):
                announce("no browser could be started here: open the address above in one")
            waiter = stop if stop is not None else threading.Event()
            try:
                while not waiter.wait(0.25):
                    pass
            except KeyboardInterrupt:  # Ctrl-C: the way to stop it, not an error
                announce("stopped")
        finally:
            server.close()
    finally:
        plan.close()


def _open(url: str) -> bool:
    try:
        return bool(webbrowser.open(url))
    except (webbrowser.Error, OSError):  # no browser here: the URL is printed
        return False
