"""What ``choreocam data check`` reports about a dataset folder: counts, durations and every problem found.

Each layout's checker (:mod:`choreocam.data.dcm`, :mod:`choreocam.data.aistpp`, …) fills a
:class:`CheckReport`; a dataset is usable when no problem is an error (warnings are listed but do not
fail the check).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["CheckReport"]


@dataclass
class CheckReport:
    """The result of checking one dataset folder.

    Attributes:
        layout: the layout checked (``"dcm"``, ``"dcm-raw"``, ``"aistpp"``, ``"choreospectrum"``).
        root: the folder.
        counts: named counts and totals (files, sequences, minutes, windows, …), JSON-able values.
        errors: problems that make the dataset unusable, each naming the file and what is wrong.
        warnings: problems that do not (e.g. files on the ignore list, extra files).
        usable_for: when set, the folder is usable only for this (e.g. ``"motion work (no music)"``).
    """

    layout: str
    root: Path
    counts: dict[str, Any] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    usable_for: str | None = None

    @property
    def ok(self) -> bool:
        return not self.errors

    def error(self, message: str) -> None:
        self.errors.append(message)

    def warn(self, message: str) -> None:
        self.warnings.append(message)

    def summary(self, *, limit: int = 20) -> str:
        """Human-readable lines: the verdict, the counts, then up to ``limit`` errors and warnings each."""
        if not self.ok:
            verdict = f"NOT usable: {len(self.errors)} error(s)"
        else:
            verdict = "usable" if self.usable_for is None else f"usable for {self.usable_for}"
        lines = [f"{self.root} ({self.layout}): {verdict}"]
        lines += [f"  {k}: {v}" for k, v in self.counts.items()]
        for title, items in (("error", self.errors), ("warning", self.warnings)):
            for msg in items[:limit]:
                lines.append(f"  {title}: {msg}")
            if len(items) > limit:
                lines.append(f"  … and {len(items) - limit} more {title}s")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {"layout": self.layout, "root": str(self.root), "ok": self.ok, "usable_for": self.usable_for,
                "counts": self.counts,
                "errors": list(self.errors), "warnings": list(self.warnings)}
