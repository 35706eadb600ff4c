"""Writing a study's CSV and PNG, atomically, and describing them for the report."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from matplotlib.figure import Figure

from vdscsm_drake.atomic import atomic_path, write_text_atomic


@dataclass(frozen=True)
class StudyOutput:
    """What one study wrote, and the line that the report shows for it."""

    key: str  # short name, e.g. "fig04b"
    title: str
    csv_path: Path
    png_path: Path
    summary: str


def write_csv(path: Path, *, header: Sequence[str], rows: Iterable[Sequence[object]]) -> Path:
    """Writes a CSV with a header row; numbers are written with full precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return write_text_atomic(path, buffer.getvalue())


def save_png(figure: Figure, path: Path) -> Path:
    """Saves a matplotlib figure as PNG, atomically."""
    with atomic_path(path) as temporary:
        figure.savefig(temporary, format="png", dpi=120, bbox_inches="tight")
    return path
