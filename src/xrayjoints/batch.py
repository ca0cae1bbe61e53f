"""Folder walk, process pool, streaming of results, resume, atomic writes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pandas as pd

__all__ = ["atomic_write_csv", "atomic_write_text"]


def atomic_write_text(text: str, path: Path) -> None:
    """Write `text` to `path` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        Path(tmp).replace(path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_csv(table: pd.DataFrame, path: Path) -> None:
    """Write a table as CSV so that `path` is either the old file or the complete new one."""
    atomic_write_text(table.to_csv(index=False, lineterminator="\n"), path)
