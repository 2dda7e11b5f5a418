"""Your own dances and cameras as a DCM raw release: (dance VMD(s), camera VMD, optional song) → ``raw/`` + splits.

DanceCamera3D trains on DCM (spec dancecamera3d.md §4.1): ``raw/amc{i}/a{i}.wav, c{i}.vmd, m{i}.vmd``
plus a split folder. :func:`assemble_dcm_raw` writes that layout from pieces that a user owns, so that
``choreocam data dcm build`` and ``choreocam train camera`` run on them unchanged:

* one **sequence** per (piece, dancer): a piece with several dancers (one camera filming a group) gives one
  sequence per dancer, each with the same camera and song; the camera and dance VMDs are copied byte for byte;
* the **song** is re-timed so that audio sample 0 plays at motion frame 0 (the layout has no offset field):
  ``music_offset`` = the motion frame at which the song's t = 0 plays (30 fps; fractional allowed). A
  positive offset prepends that much silence (nothing plays during the lead-in), a negative one drops the
  song's first −offset/30 s. Written as mono 16-bit PCM WAV at the song's native rate;
* a piece **without a song** gets a silent placeholder ``a{i}.wav`` covering its dance and camera (the
  build's alignment needs an audio length) and is listed in the split folder's ``no_music.json``: the
  build, the window dataset, the camera training task and the evaluation then drop its music condition
  (training: always, as condition dropout does at p = 0.25 for the others; sampling: the dance-only
  guidance branch). Silence is never fed as if it were music;
* **splits**: ``splits/`` puts every sequence in Train (train on all you own); ``folds/{group}/`` is the
  leave-one-out split of each group (a piece's ``group``, default its name; the dancers of one piece always
  share it): that group's sequences in Test, the rest in Train, Validation empty. Sequences are not cut
  (``long2short`` lists are empty: every piece is windowed whole);
* ``pieces.json``: the manifest (sequence id → piece, dancer, sources, offset, music or not, group, frames).

A piece is given as a JSON file (:func:`read_piece_spec`; paths relative to the file) or a folder
(:func:`piece_from_folder`: its one VMD with camera keys, the VMDs with bone keys as dancers, its one audio
file; an optional ``piece.json`` inside gives the rest).
"""

from __future__ import annotations

import json
import math
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from choreocam.core.errors import ConfigError, FormatError, UsageError
from choreocam.core.paths import PathLike, atomic_write, atomic_write_text

__all__ = [
    "AUDIO_EXTENSIONS",
    "AssembleReport",
    "PieceSpec",
    "assemble_dcm_raw",
    "assemble_files",
    "piece_from_folder",
    "read_piece_spec",
    "retime_audio",
]

FPS = 30.0
#: Audio files a piece folder may hold (what :func:`choreocam.audio.io.load_audio` decodes).
AUDIO_EXTENSIONS = (".wav", ".flac", ".ogg", ".mp3", ".m4a", ".aac")
#: Sample rate of the silent placeholder of a piece without a song.
SILENT_SR = 16000
#: A dance must key at least this many MMD standard bones (センター, 上半身, 左腕, ...) to be filmed.
MIN_STANDARD_BONES = 3
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_SPEC_KEYS = {"name", "camera", "dance", "dances", "music", "music_offset", "category", "group"}


@dataclass(frozen=True)
class PieceSpec:
    """One piece: a camera filming one or more dancers, with or without its song.

    Attributes:
        name: a file-name-safe label (letters, digits, ``_ . -``).
        camera: the camera VMD.
        dances: the dance VMDs (one per dancer; each becomes a sequence with this camera).
        music: the song, or None (the piece trains and is scored with the music condition dropped).
        music_offset: motion frame (30 fps) at which the song's t = 0 plays; negative: the song starts
            before the motion.
        category: DCM music category (``Japanese``, ``Chinese``, ``Korean``, ``English`` or any word; its first
            letter starts the piece names).
        group: leave-one-out group (default: ``name``).
    """

    name: str
    camera: Path
    dances: tuple[Path, ...]
    music: Path | None = None
    music_offset: float = 0.0
    category: str = "Unknown"
    group: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ConfigError(f"piece name {self.name!r}: use letters, digits, '_', '.' or '-' (it names folds)")
        if not self.dances:
            raise ConfigError(f"piece {self.name}: no dance VMD")
        off = self.music_offset
        if isinstance(off, bool) or not isinstance(off, int | float) or not math.isfinite(off):
            raise ConfigError(f"piece {self.name}: music_offset must be a finite number of frames, got {off!r}")
        if not isinstance(self.category, str) or not self.category[:1].isalpha():
            raise ConfigError(f"piece {self.name}: category must be a word starting with a letter, "
                              f"got {self.category!r}")
        if self.group is not None and (not isinstance(self.group, str) or not _NAME.match(self.group)):
            raise ConfigError(f"piece {self.name}: group {self.group!r}: use letters, digits, '_', '.' or '-'")

    @property
    def fold(self) -> str:
        return self.group or self.name


def read_piece_spec(path: PathLike) -> list[PieceSpec]:
    """The pieces of a JSON file: one object, or a list of them.

    Each object: ``{"name", "camera", "dance" or "dances", "music" (optional), "music_offset" (frames,
    default 0), "category" (default "Unknown"), "group" (optional)}``; paths relative to the file's folder.

    Raises:
        FormatError: not JSON, not objects of those keys, or a missing or unknown field (names the file).
    """
    p = Path(path)
    if not p.is_file():
        raise UsageError(f"{p}: piece file does not exist")
    try:
        doc = json.loads(p.read_bytes())
    except (ValueError, UnicodeDecodeError) as exc:
        raise FormatError(f"{p}: not valid JSON ({exc})") from None
    items = doc if isinstance(doc, list) else [doc]
    out = []
    for k, item in enumerate(items):
        where = f"{p}" + (f" (piece {k})" if isinstance(doc, list) else "")
        out.append(_spec_from_dict(item, p.parent, where=where))
    if not out:
        raise FormatError(f"{p}: no piece in the file")
    return out


def _spec_from_dict(item: Any, base: Path, *, where: str, defaults: dict[str, Any] | None = None) -> PieceSpec:
    if not isinstance(item, dict):
        raise FormatError(f"{where}: expected a JSON object with name, camera, dance(s), music, music_offset")
    unknown = sorted(set(item) - _SPEC_KEYS)
    if unknown:
        raise FormatError(f"{where}: unknown fields {unknown}; expected {sorted(_SPEC_KEYS)}")
    d = {**(defaults or {}), **item}
    for key in ("name", "camera"):
        if not isinstance(d.get(key), str):
            raise FormatError(f"{where}: {key!r} must be a string")
    dances = d.get("dances", d.get("dance"))
    if isinstance(dances, str):
        dances = [dances]
    if not isinstance(dances, list) or not dances or not all(isinstance(x, str) for x in dances):
        raise FormatError(f"{where}: 'dance' (a path) or 'dances' (a list of paths) is required")
    music = d.get("music")
    if music is not None and not isinstance(music, str):
        raise FormatError(f"{where}: 'music' must be a path or null")
    off = d.get("music_offset", 0)
    if isinstance(off, bool) or not isinstance(off, int | float):
        raise FormatError(f"{where}: 'music_offset' must be a number of motion frames, got {off!r}")

    def path(s: str) -> Path:
        q = Path(s).expanduser()
        return q if q.is_absolute() else base / q

    try:
        return PieceSpec(name=d["name"], camera=path(d["camera"]), dances=tuple(path(x) for x in dances),
                         music=None if music is None else path(music), music_offset=float(off),
                         category=d.get("category", "Unknown"), group=d.get("group"))
    except ConfigError as exc:
        raise FormatError(f"{where}: {exc}") from None


def piece_from_folder(folder: PathLike) -> PieceSpec:
    """A piece folder: its one camera VMD (camera keys), its dance VMDs (bone keys), at most one audio file.

    A ``piece.json`` in the folder (same fields as :func:`read_piece_spec`, all optional here) overrides
    what is found; the name defaults to the folder's name, the offset to 0. VMDs with neither camera nor
    bone keys (morphs only) are skipped.

    Raises:
        FormatError: no or several camera VMDs, no dance, several audio files, or an unreadable VMD.
    """
    from choreocam.formats.vmd import read_vmd

    d = Path(folder)
    if not d.is_dir():
        raise UsageError(f"{d}: piece folder does not exist")
    cams, dances = [], []
    for p in sorted(d.glob("*.vmd")):
        v = read_vmd(p)
        if len(v.cameras):
            cams.append(p)
        elif len(v.bones):
            dances.append(p)
    audio = sorted(p for p in d.iterdir() if p.is_file() and p.suffix.lower() in AUDIO_EXTENSIONS)
    extra: dict[str, Any] = {}
    if (d / "piece.json").is_file():
        doc = json.loads((d / "piece.json").read_bytes())
        if not isinstance(doc, dict):
            raise FormatError(f"{d / 'piece.json'}: expected one JSON object")
        extra = doc
    if "camera" not in extra and len(cams) != 1:
        raise FormatError(f"{d}: expected exactly one camera VMD (a .vmd with camera keys), found "
                          f"{len(cams)}{': ' + ', '.join(p.name for p in cams) if cams else ''}")
    if "dance" not in extra and "dances" not in extra and not dances:
        raise FormatError(f"{d}: no dance VMD (a .vmd with bone keys)")
    if "music" not in extra and len(audio) > 1:
        raise FormatError(f"{d}: several audio files ({', '.join(p.name for p in audio)}); name the song in "
                          "piece.json")
    found = {"name": d.name, "camera": cams[0].name if cams else None,
             "dances": [p.name for p in dances], "music": audio[0].name if audio else None}
    if "dance" in extra:
        found.pop("dances")
    return _spec_from_dict({k: v for k, v in {**found, **extra}.items() if v is not None or k == "music"}, d,
                           where=str(d / "piece.json") if extra else str(d))


def retime_audio(y: np.ndarray, sr: float, music_offset: float) -> np.ndarray:
    """Re-time a song so that sample 0 plays at motion frame 0: the song's t = 0 plays at frame ``music_offset``.

    Positive offsets prepend ``round(offset / 30 · sr)`` zero samples; negative ones drop that many from the start.

    Raises:
        ConfigError: a negative offset that drops the whole song.
    """
    y = np.asarray(y, np.float32)
    shift = int(round(float(music_offset) / FPS * float(sr)))
    if shift >= 0:
        return np.concatenate([np.zeros(shift, np.float32), y])
    if -shift >= len(y):
        raise ConfigError(f"music offset {music_offset} frames drops the whole song ({len(y) / sr:.2f} s)")
    return np.ascontiguousarray(y[-shift:])


@dataclass
class AssembleReport:
    """What :func:`assemble_dcm_raw` wrote.

    Attributes:
        out_dir: the output folder; raw_dir, splits_dir: ``raw/`` and ``splits/``; folds: group → its split folder.
        sequences: the manifest rows (also in ``pieces.json``).
        warnings: recoverable problems (a song shorter than its dance, …).
    """

    out_dir: Path
    raw_dir: Path
    splits_dir: Path
    folds: dict[str, Path] = field(default_factory=dict)
    sequences: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def minutes(self) -> float:
        return sum(s["frames"] for s in self.sequences) / FPS / 60.0


@dataclass(frozen=True)
class _Checked:
    spec: PieceSpec
    dance_frames: tuple[int, ...]
    camera_last: int
    audio: np.ndarray | None
    sr: float


def _check_piece(spec: PieceSpec) -> tuple[_Checked, list[str]]:
    """Read and validate a piece's files (typed one-line errors naming the file and what was expected)."""
    from choreocam.audio.io import load_audio
    from choreocam.data.dcm_build import standard_bone_names
    from choreocam.formats.vmd import read_vmd

    notes: list[str] = []
    for p in (spec.camera, *spec.dances, *([spec.music] if spec.music else [])):
        if not Path(p).is_file():
            raise UsageError(f"{p}: file of piece {spec.name} does not exist")
    cam = read_vmd(spec.camera)
    if len(cam.cameras) == 0:
        raise FormatError(f"{spec.camera}: expected a camera VMD (camera keys), found "
                          f"{len(cam.bones)} bone keys and no camera key")
    frames = []
    standard = standard_bone_names()
    for p in spec.dances:
        v = read_vmd(p)
        if len(v.bones) == 0:
            what = f"{len(v.cameras)} camera keys" if len(v.cameras) else f"{len(v.morphs)} morph keys only"
            raise FormatError(f"{p}: expected a dance VMD (bone keys), found {what}")
        names = set(v.bone_names()) & standard
        if len(names) < MIN_STANDARD_BONES:
            raise FormatError(f"{p}: keys {len(names)} MMD standard bones (センター, 上半身, 左腕, ...); expected "
                              f"a dance for an MMD model (at least {MIN_STANDARD_BONES})")
        frames.append(int(v.bones["frame"].max()) + 1)
    last = int(cam.cameras["frame"].max())
    y, sr = None, float(SILENT_SR)
    if spec.music is not None:
        y, sr = load_audio(spec.music, sr=None, mono=True, min_duration=1.0 / FPS)
        try:
            y = retime_audio(y, sr, spec.music_offset)
        except ConfigError as exc:
            raise FormatError(f"{spec.music}: {exc}") from None
        covers = len(y) / sr * FPS
        want = min(max(frames), last + 1)
        if covers < want:
            notes.append(f"{spec.name}: the song (offset {spec.music_offset:g}) ends at frame {covers:.0f}, before "
                         f"the dance and camera ({want} frames); the build cuts the piece there")
    return _Checked(spec, tuple(frames), last, y, sr), notes


def _write_wav(path: Path, y: np.ndarray, sr: float) -> None:
    import soundfile

    atomic_write(path, lambda fh: soundfile.write(fh, np.clip(y, -1.0, 1.0), int(round(sr)), subtype="PCM_16",
                                                  format="WAV"))


def assemble_dcm_raw(pieces: Sequence[PieceSpec], out_dir: PathLike, *, force: bool = False) -> AssembleReport:
    """Write the DCM raw layout, the all-train split and the leave-one-out folds of ``pieces`` (module docstring).

    Args:
        pieces: the pieces (names unique).
        out_dir: the folder to create: ``raw/``, ``splits/``, ``folds/{group}/``, ``pieces.json``.
        force: write into a non-empty folder (its ``raw/``, ``splits/`` and ``folds/`` are replaced).

    Returns:
        An :class:`AssembleReport`.

    Raises:
        UsageError: no piece, duplicate names, a missing file, or a non-empty output folder without ``force``.
        FormatError: a file that is not what its role needs (a camera VMD without camera keys, a dance
            without MMD bones, undecodable audio, an offset that drops the whole song); the message names it.
    """
    from choreocam.data.dcm_build import DcmSplits, write_dcm_splits

    pieces = list(pieces)
    if not pieces:
        raise UsageError("no piece to assemble")
    if not all(isinstance(p, PieceSpec) for p in pieces):
        raise ConfigError("assemble_dcm_raw needs PieceSpec pieces")
    names = [p.name for p in pieces]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise UsageError(f"piece names must be unique; repeated: {', '.join(dup)}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: not a folder")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UsageError(f"{out}: exists and is not empty; choose another folder or pass force")
    checked, notes = [], []
    for spec in pieces:  # every input is read before anything is written
        c, n = _check_piece(spec)
        checked.append(c)
        notes.extend(n)
    for sub in ("raw", "splits", "folds"):
        if (out / sub).exists():
            shutil.rmtree(out / sub)
    raw = out / "raw"
    report = AssembleReport(out_dir=out, raw_dir=raw, splits_dir=out / "splits", warnings=notes)
    cats: dict[str, list[int]] = {}
    seq_group: dict[int, str] = {}
    no_music: list[int] = []
    i = 0
    for c in checked:
        spec = c.spec
        for k, (dance, frames) in enumerate(zip(spec.dances, c.dance_frames, strict=True)):
            folder = raw / f"amc{i}"
            folder.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(dance, folder / f"m{i}.vmd")
            shutil.copyfile(spec.camera, folder / f"c{i}.vmd")
            if c.audio is None:
                n = int(math.ceil((max(frames, c.camera_last + 1) + 1) / FPS * SILENT_SR))
                _write_wav(folder / f"a{i}.wav", np.zeros(n, np.float32), SILENT_SR)
                no_music.append(i)
            else:
                _write_wav(folder / f"a{i}.wav", c.audio, c.sr)
            cats.setdefault(spec.category, []).append(i)
            seq_group[i] = spec.fold
            report.sequences.append({
                "seq": i, "piece": spec.name, "dancer": k, "group": spec.fold, "category": spec.category,
                "dance": str(dance), "camera": str(spec.camera),
                "music": None if spec.music is None else str(spec.music),
                "music_offset": spec.music_offset, "has_music": c.audio is not None,
                "frames": int(min(frames, c.camera_last + 1)), "dance_frames": int(frames),
                "camera_last_key": c.camera_last})
            i += 1
    from choreocam.data.dcm_build import CATEGORY_LETTERS, PieceName

    letter = {s: CATEGORY_LETTERS.get(cat, cat[:1].upper()) for cat, ids in cats.items() for s in ids}
    piece_name = {s: str(PieceName(letter[s], s, None)) for s in seq_group}
    for row in report.sequences:
        row["piece_name"] = piece_name[row["seq"]]
    l2s: dict[int, list[tuple[int, int]]] = {s: [] for s in seq_group}
    all_train = DcmSplits(music_categories=cats, long2short=l2s,
                          lists={"Train": [piece_name[s] for s in seq_group], "Validation": [], "Test": []},
                          no_music=no_music)
    write_dcm_splits(all_train, report.splits_dir)
    groups = list(dict.fromkeys(seq_group.values()))
    if len(groups) > 1:
        for g in groups:
            fold = DcmSplits(music_categories=cats, long2short=l2s, no_music=no_music, lists={
                "Train": [piece_name[s] for s, gg in seq_group.items() if gg != g], "Validation": [],
                "Test": [piece_name[s] for s, gg in seq_group.items() if gg == g]})
            write_dcm_splits(fold, out / "folds" / g)
            report.folds[g] = out / "folds" / g
    atomic_write_text(out / "pieces.json", json.dumps({"fps": FPS, "sequences": report.sequences,
                                                       "folds": {g: str(p) for g, p in report.folds.items()},
                                                       "warnings": notes}, indent=1, ensure_ascii=False) + "\n")
    return report


def assemble_files(sources: Sequence[PathLike], out_dir: PathLike, *, force: bool = False) -> str:
    """``choreocam data dcm assemble``: piece JSON files and/or piece folders → :func:`assemble_dcm_raw`; the
    text to print."""
    specs: list[PieceSpec] = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            specs.append(piece_from_folder(p))
        elif p.is_file():
            specs.extend(read_piece_spec(p))
        else:
            raise UsageError(f"{p}: neither a piece JSON file nor a piece folder")
    rep = assemble_dcm_raw(specs, out_dir, force=force)
    silent = sum(not s["has_music"] for s in rep.sequences)
    lines = [f"wrote {len(rep.sequences)} sequences ({rep.minutes:.1f} minutes, {silent} without music) from "
             f"{len(specs)} pieces: raw layout {rep.raw_dir}, all-train split {rep.splits_dir}"
             + (f", leave-one-out folds in {rep.out_dir / 'folds'} ({', '.join(rep.folds)})" if rep.folds else "")]
    lines += [f"  warning: {w}" for w in rep.warnings]
    lines.append(f"next: choreocam data dcm build --raw {rep.raw_dir} --splits {rep.splits_dir} --model MODEL.pmx "
                 "-o RELEASE")
    return "\n".join(lines)
