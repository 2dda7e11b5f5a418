"""H.264 MP4 from RGB frames, with the music muxed in as AAC, through ffmpeg (imageio-ffmpeg's bundled binary).

Frames are piped to one ffmpeg process (``subprocess.Popen`` with a list argv), which encodes while
the renderer draws the next frames. The output is written to a temporary file beside the target and
renamed over it only when ffmpeg succeeded, so an interrupted render never leaves a broken file.

Audio alignment: video time ``t`` shows motion time ``start + t``; the music's first sample plays at
motion time ``offset`` (the WAVEFILE sample's music starts 160 frames = 5.33 s after the motion's frame
0). So video time ``t`` plays music time ``start + t − offset``: a positive ``start − offset`` skips
into the song, a negative one delays it with silence. The audio is cut at the video's duration.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreocam.audio.io import find_ffmpeg
from choreocam.core.errors import ChoreocamError, ConfigError
from choreocam.core.paths import PathLike, commit_temp, ensure_distinct, require_file, temp_beside

__all__ = ["AudioTrack", "VideoWriter", "audio_alignment"]


@dataclass(frozen=True)
class AudioTrack:
    """Music to mux: ``path`` (any format ffmpeg decodes) whose first sample plays at motion time ``offset`` s."""

    path: Path
    offset: float = 0.0


def audio_alignment(start: float, offset: float) -> tuple[float, float]:
    """(seconds to skip into the song, seconds of silence before it) for a video starting at motion time ``start``."""
    lag = float(start) - float(offset)
    return (lag, 0.0) if lag >= 0 else (0.0, -lag)


def _die_with_parent():  # noqa: ANN202 - a preexec_fn or None
    """Linux: a ``preexec_fn`` that has the kernel kill ffmpeg when choreocam dies (even by SIGKILL), so no
    orphaned encoder goes on writing; ``None`` elsewhere."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    pr_set_pdeathsig = 1

    def preexec() -> None:
        prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)

    return preexec


class VideoWriter:
    """Write RGB frames to an H.264 MP4 (yuv420p, ``+faststart``), optionally with AAC music.

    Use as a context manager; frames are (height, width, 3) uint8. On leaving the block without an
    error the file is finished and moved into place; on an error the partial file is removed.

    Args:
        path: the .mp4 to write (never one of the inputs).
        width, height: frame size in pixels (even numbers: H.264 4:2:0 needs them).
        fps: frame rate.
        audio: optional music and its offset.
        start: motion time (s) of the first frame, for the audio alignment.
        crf, preset: x264 quality (lower crf = better) and speed preset.

    Raises:
        ConfigError: bad size, fps or output suffix.
        MissingDependencyError: no ffmpeg (install imageio-ffmpeg).
        ChoreocamError: ffmpeg failed (its last error line is quoted).
    """

    def __init__(self, path: PathLike, *, width: int, height: int, fps: float, audio: AudioTrack | None = None,
                 start: float = 0.0, crf: int = 20, preset: str = "veryfast") -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mp4":
            raise ConfigError(f"{self.path}: the video must be an .mp4 file")
        if width % 2 or height % 2 or width < 16 or height < 16:
            raise ConfigError(f"video size {width}x{height}: width and height must be even and at least 16")
        if not (math.isfinite(fps) and fps > 0):
            raise ConfigError(f"video fps must be positive, got {fps!r}")
        if audio is not None:
            require_file(audio.path, what="music file")
            ensure_distinct(self.path, audio.path)
        self.width, self.height, self.fps = int(width), int(height), float(fps)
        self.audio, self.start, self.crf, self.preset = audio, float(start), int(crf), str(preset)
        self.frames_written = 0
        self._proc: subprocess.Popen | None = None
        self._tmp: Path | None = None
        self._log = None

    def _command(self, exe: str, tmp: Path, n_frames: int | None) -> list[str]:
        cmd = [exe, "-nostdin", "-hide_banner", "-loglevel", "error", "-y",
               "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.width}x{self.height}",
               "-framerate", repr(self.fps), "-i", "pipe:0"]
        if self.audio is not None:
            skip, delay = audio_alignment(self.start, self.audio.offset)
            if skip > 0:
                cmd += ["-ss", f"{skip:.6f}"]
            cmd += ["-i", str(self.audio.path)]
        cmd += ["-map", "0:v:0"]
        if self.audio is not None:
            cmd += ["-map", "1:a:0", "-c:a", "aac", "-b:a", "160k"]
            _, delay = audio_alignment(self.start, self.audio.offset)
            if delay > 0:
                cmd += ["-af", f"adelay=delays={int(round(delay * 1000))}:all=1"]
        cmd += ["-c:v", "libx264", "-preset", self.preset, "-crf", str(self.crf), "-pix_fmt", "yuv420p",
                "-r", repr(self.fps), "-movflags", "+faststart"]
        if self.audio is not None:
            cmd += ["-shortest"] if n_frames is None else ["-t", f"{n_frames / self.fps:.6f}"]
        cmd += ["-f", "mp4", str(tmp)]
        return cmd

    def open(self, n_frames: int | None = None) -> VideoWriter:
        """Start ffmpeg; ``n_frames`` (when known) cuts the music at the video's length exactly."""
        exe = find_ffmpeg(purpose="writing MP4 video")
        self._tmp = temp_beside(self.path, suffix=".mp4.part")
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(self._command(exe, self._tmp, n_frames), stdin=subprocess.PIPE,
                                      stdout=subprocess.DEVNULL, stderr=self._log, preexec_fn=_die_with_parent())
        return self

    def write(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if self._proc is None:
            self.open()
        f = np.asarray(frame)
        if f.shape != (self.height, self.width, 3) or f.dtype != np.uint8:
            raise ConfigError(f"video frame must be ({self.height}, {self.width}, 3) uint8, got {f.shape} {f.dtype}")
        try:
            self._proc.stdin.write(np.ascontiguousarray(f).data)
        except BrokenPipeError:
            self._fail()
        self.frames_written += 1

    def _error_text(self) -> str:
        if self._log is None:
            return ""
        self._log.seek(0)
        lines = [ln.strip() for ln in self._log.read().decode("utf-8", "replace").splitlines() if ln.strip()]
        return lines[-1] if lines else ""

    def _fail(self) -> None:
        code = self._proc.wait() if self._proc is not None else None
        why = self._error_text() or f"exit code {code}"
        self._cleanup()
        raise ChoreocamError(f"{self.path}: ffmpeg failed to write the video: {why}")

    def _cleanup(self) -> None:
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()
            self._proc.wait()
        if self._tmp is not None and self._tmp.exists():
            self._tmp.unlink()
        if self._log is not None:
            self._log.close()
        self._proc = self._tmp = self._log = None

    def close(self) -> Path:
        """Finish the file and move it into place; returns the path."""
        if self._proc is None:
            raise ConfigError(f"{self.path}: no frames were written")
        if self.frames_written == 0:
            self._cleanup()
            raise ConfigError(f"{self.path}: no frames were written")
        try:
            self._proc.stdin.close()
        except BrokenPipeError:
            pass
        if self._proc.wait() != 0 or self._tmp is None or self._tmp.stat().st_size == 0:
            self._fail()
        tmp, self._tmp = self._tmp, None
        commit_temp(tmp, self.path)
        self._cleanup()
        return self.path

    def abort(self) -> None:
        """Stop ffmpeg and remove the partial file."""
        self._cleanup()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
