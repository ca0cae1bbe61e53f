"""The benchmark scripts' own geometry: what they score must be where the points really are."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from bench_robustness import MODES, transform


@pytest.mark.parametrize("mode", [m for m in MODES if m != "none"] + ["rot-30film", "pad2"])
def test_points_move_with_the_image(mode):
    """A bright dot stays under its point through every transform of bench_robustness."""
    img = np.full((120, 90), 0.2, np.float32)
    x, y = np.array([30.0, 61.0]), np.array([40.0, 85.0])
    for xi, yi in zip(x, y, strict=True):
        img[int(yi) - 1 : int(yi) + 2, int(xi) - 1 : int(xi) + 2] = 1.0
    out, tx, ty = transform(img, x, y, mode)
    if mode == "negative":  # the dot turns dark
        out = 1.0 - out
    for xi, yi in zip(tx, ty, strict=True):
        r, c = round(yi), round(xi)
        patch = out[r - 1 : r + 2, c - 1 : c + 2]
        ground = float(np.median(out))
        assert patch.max() - ground > 0.5 * (out.max() - ground), (mode, xi, yi)


def test_unknown_transform_is_refused():
    with pytest.raises(ValueError, match="unknown transform"):
        transform(np.zeros((8, 8), np.float32), np.zeros(1), np.zeros(1), "mirror")
