"""Storyboards: one PNG contact sheet with a frame from every shot, timestamped.

Shots are the spans between camera cuts (:func:`choreocam.formats.vmd.camera_cuts`: keys one frame
apart); each is shown by its middle frame. This module only lays out tiles (Pillow, imported lazily);
:func:`choreocam.render.preview.render_storyboard` draws them.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from choreocam.core.errors import ConfigError, MissingDependencyError
from choreocam.core.paths import PathLike, atomic_write_bytes

__all__ = ["Tile", "compose_storyboard", "format_time", "shot_spans"]


@dataclass(frozen=True)
class Tile:
    """One storyboard tile: an (H, W, 3) uint8 image and its caption lines."""

    image: np.ndarray
    caption: str
    detail: str = ""


def format_time(seconds: float) -> str:
    """``m:ss.cc`` (or ``h:mm:ss.cc``) for a non-negative time in seconds."""
    s = max(0.0, float(seconds))
    h, rem = divmod(s, 3600.0)
    m, sec = divmod(rem, 60.0)
    return f"{int(h)}:{int(m):02d}:{sec:05.2f}" if h >= 1 else f"{int(m)}:{sec:05.2f}"


def shot_spans(cut_frames: np.ndarray, first: int, end: int) -> list[tuple[int, int]]:
    """The shots ``[start, stop)`` (output frames) inside ``[first, end)`` given cut frames.

    A cut at frame ``f`` (keys at ``f`` and ``f + 1``) makes ``f + 1`` the first frame of a new shot.
    """
    if end <= first:
        raise ConfigError(f"storyboard span {first}..{end} is empty")
    starts = np.asarray(cut_frames, np.int64) + 1
    starts = starts[(starts > first) & (starts < end)]
    bounds = [first, *np.unique(starts).tolist(), end]
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def _font(size: int):  # noqa: ANN202 - a Pillow font
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        return ImageFont.load_default()


def compose_storyboard(
    tiles: list[Tile], output: PathLike, *, title: str = "", columns: int = 4, background: tuple = (24, 25, 30)
) -> Path:
    """Lay ``tiles`` out in a grid with their captions under each image and write a PNG atomically.

    Raises:
        ConfigError: no tiles, tiles of different sizes, or a bad ``columns``.
        MissingDependencyError: Pillow is not installed.
    """
    if not tiles:
        raise ConfigError("a storyboard needs at least one tile")
    if isinstance(columns, bool) or int(columns) != columns or columns < 1:
        raise ConfigError(f"storyboard columns must be a positive integer, got {columns!r}")
    shapes = {t.image.shape for t in tiles}
    if len(shapes) != 1:
        raise ConfigError(f"storyboard tiles must all have the same size, got {sorted(shapes)}")
    try:
        from PIL import Image, ImageDraw
    except ImportError as exc:  # pragma: no cover - Pillow is a dependency
        raise MissingDependencyError("writing a storyboard needs Pillow: pip install pillow") from exc
    h, w = tiles[0].image.shape[:2]
    cols = min(int(columns), len(tiles))
    rows = -(-len(tiles) // cols)
    pad, cap = 8, 34
    head = 30 if title else 0
    sheet = Image.new("RGB", (cols * (w + pad) + pad, head + rows * (h + cap + pad) + pad), background)
    draw = ImageDraw.Draw(sheet)
    big, small = _font(15), _font(12)
    if title:
        draw.text((pad, 8), title, fill=(235, 235, 240), font=big)
    for i, t in enumerate(tiles):
        r, c = divmod(i, cols)
        x, y = pad + c * (w + pad), head + pad + r * (h + cap + pad)
        sheet.paste(Image.fromarray(np.ascontiguousarray(t.image)), (x, y))
        draw.text((x + 2, y + h + 3), t.caption, fill=(235, 235, 240), font=big)
        if t.detail:
            draw.text((x + 2, y + h + 19), t.detail, fill=(160, 162, 170), font=small)
    buf = io.BytesIO()
    sheet.save(buf, format="PNG", optimize=False)
    return atomic_write_bytes(output, buf.getvalue())
