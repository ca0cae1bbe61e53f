"""The pipeline of one image: ``measure(radiograph) -> Measurement``; and lengths from landmarks."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .anatomy import FINGERS, SEGMENTS, total_segments

__all__ = ["LENGTH_COLUMNS", "lengths_from_landmarks"]

#: Columns of ``lengths.csv`` (SCHEMA.md).
LENGTH_COLUMNS = ["image", "side", "finger", "segment", "length_px", "length_mm", "relative"]


def lengths_from_landmarks(
    landmarks: pd.DataFrame, spacing_mm: float | dict[str, float] | None = None
) -> pd.DataFrame:
    """Segment lengths (SCHEMA ``lengths.csv``) from a landmarks table.

    Parameters
    ----------
    landmarks : pandas.DataFrame
        ``image, finger, landmark, x, y`` and optionally ``side``.
    spacing_mm : float or dict of str to float, optional
        Pixel size for all images, or per image key; None leaves ``length_mm`` empty.

    Returns
    -------
    pandas.DataFrame
        One row per image, finger and segment whose two landmarks are both
        present; ``relative`` is filled only where every segment of J is.

    Examples
    --------
    >>> lm = pd.DataFrame({"image": "a", "finger": "thumb",
    ...                    "landmark": ["MCP", "IP", "TIP"], "x": 0.0, "y": [0.0, 30.0, 50.0]})
    >>> lengths_from_landmarks(lm, 0.1)[["segment", "length_px", "length_mm"]].values.tolist()
    [['J1', 30.0, 3.0], ['J2', 20.0, 2.0]]
    """
    rows = []
    if "side" not in landmarks.columns:
        landmarks = landmarks.assign(side="")
    for (image, finger), g in landmarks.groupby(["image", "finger"], sort=False):
        pts = {r.landmark: (float(r.x), float(r.y)) for r in g.itertuples()}
        side = g["side"].iloc[0]
        side = "" if pd.isna(side) else side
        if isinstance(spacing_mm, dict):
            sp = spacing_mm.get(str(image))
        else:
            sp = spacing_mm
        seg_rows = []
        for seg in SEGMENTS[finger]:
            if seg.start in pts and seg.end in pts:
                (x0, y0), (x1, y1) = pts[seg.start], pts[seg.end]
                length = math.hypot(x1 - x0, y1 - y0)
                seg_rows.append(
                    {
                        "image": image,
                        "side": side,
                        "finger": finger,
                        "segment": seg.name,
                        "length_px": length,
                        "length_mm": length * sp if sp else np.nan,
                        "relative": np.nan,
                    }
                )
        need = total_segments(finger)
        have = {r["segment"]: r["length_px"] for r in seg_rows}
        if all(s in have for s in need):
            total = sum(have[s] for s in need)
            for r in seg_rows:
                if r["segment"] != "MC" and total > 0:
                    r["relative"] = r["length_px"] / total
        rows.extend(seg_rows)
    out = pd.DataFrame(rows, columns=LENGTH_COLUMNS)
    if not out.empty:
        order = {f: i for i, f in enumerate(FINGERS)}
        out = out.sort_values(
            ["image", "finger", "segment"],
            key=lambda c: c.map(order) if c.name == "finger" else c,
            kind="stable",
        ).reset_index(drop=True)
    return out
