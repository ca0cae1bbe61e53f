"""Shared fixtures: paths to the real data set and to committed fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"


def _find_real() -> Path | None:
    for base in (
        ROOT.parent / "shared" / "data" / "real",
        ROOT / ".." / "shared" / "data" / "real",
    ):
        if (base / "dha" / "landmarks.csv").is_file():
            return base.resolve()
    return None


REAL = _find_real()


@pytest.fixture
def real_data() -> Path:
    """The shared real radiographs, or a skip saying why they are absent."""
    if REAL is None:
        pytest.skip("real radiographs not found at ../shared/data/real (they are not shipped)")
    return REAL
