"""Shared fixtures: paths to the real data set and to committed fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

# no per-example deadline anywhere: these tests check results, not time (speed is measured by
# the benchmark scripts), and a loaded 2-core CI machine made examples of the two tests that
# had no settings of their own exceed hypothesis' default 200 ms ("DeadlineExceeded")
settings.register_profile("xrayjoints", deadline=None)
settings.load_profile("xrayjoints")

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
