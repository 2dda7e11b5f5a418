"""Read back what the video tests wrote: frame count, frames, and the decoded audio (through imageio-ffmpeg)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np


def video_info(path: Path) -> tuple[int, float, dict]:
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    gen.close()
    return frames, seconds, meta


def read_frames(path: Path) -> np.ndarray:
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])


def decoded_audio(path: Path, *, sr: int = 8000) -> np.ndarray:
    """The first audio stream as mono float at ``sr`` (empty when there is none)."""
    out = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", str(path), "-vn", "-f", "s16le",
                          "-ac", "1", "-ar", str(sr), "-"], capture_output=True, check=False).stdout
    return np.frombuffer(out, np.int16).astype(np.float32) / 32768.0


def loudest_time(y: np.ndarray, *, sr: int = 8000) -> float:
    """Time (s) of the loudest 10-ms block."""
    block = sr // 100
    n = len(y) // block
    energy = (y[: n * block].reshape(n, block) ** 2).sum(axis=1)
    return float(np.argmax(energy) * block / sr)
