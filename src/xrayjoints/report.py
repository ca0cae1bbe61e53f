"""Overlays, plots and the comparison report (the only drawing code)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from .anatomy import FINGERS, total_segments
from .measure import Measurement

__all__ = ["draw_overlay", "overlay_path"]

# BGR colours per landmark
_COLOURS = {
    "CMC": (160, 160, 160),
    "MCP": (60, 60, 255),
    "PIP": (60, 220, 60),
    "IP": (60, 220, 60),
    "DIP": (255, 160, 40),
    "TUFT": (0, 230, 255),
    "TIP": (255, 80, 255),
}
_AXIS = (255, 255, 0)


def overlay_path(overlay_dir: Path, key: str) -> Path:
    """``overlays/<image>.png`` for an image key (sub-folders kept)."""
    return Path(overlay_dir) / (key + ".png")


def draw_overlay(
    pixels: npt.NDArray[np.floating], m: Measurement, *, max_side: int = 1200
) -> bytes:
    """PNG bytes: the axes, the landmarks with their names and each finger's J values.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Bone-bright image in 0..1.
    m : Measurement
    max_side : int
        The overlay is downscaled so that its long side is at most this.
    """
    scale = min(1.0, max_side / max(pixels.shape))
    img = np.clip(np.asarray(pixels, dtype=np.float32), 0, 1)
    if m.inverted:
        img = 1.0 - img
    small = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) if scale < 1 else img
    canvas = cv2.cvtColor((small * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    font, fs, th = cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1
    for axis in m.axes.values():
        pts = np.round(axis.points[:, ::-1] * scale).astype(np.int32)
        cv2.polylines(canvas, [pts], False, _AXIS, 1, cv2.LINE_AA)
    for lm in m.landmarks:
        c = _COLOURS.get(lm.name, (255, 255, 255))
        x, y = round(lm.x * scale), round(lm.y * scale)
        cv2.circle(canvas, (x, y), 3, c, -1, cv2.LINE_AA)
        cv2.putText(canvas, lm.name, (x + 5, y + 3), font, fs, c, th, cv2.LINE_AA)
    lengths = m.lengths_table()
    lines = [f"side: {m.side or '?'}" + ("  (inverted)" if m.inverted else "")]
    for finger in FINGERS:
        g = lengths[lengths.finger == finger].set_index("segment")
        segs = total_segments(finger)
        if g.empty:
            lines.append(f"{finger}: -")
            continue
        unit = "mm" if g["length_mm"].notna().any() else "px"
        col = "length_mm" if unit == "mm" else "length_px"
        vals = ", ".join(f"{s}={g.loc[s, col]:.1f}" for s in segs if s in g.index)
        lines.append(f"{finger}: {vals} {unit}")
    y0 = 16
    for text in lines:
        cv2.putText(canvas, text, (8, y0), font, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(canvas, text, (8, y0), font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        y0 += 16
    ok, buf = cv2.imencode(".png", canvas)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 BGR image
        raise RuntimeError("could not encode the overlay")
    return buf.tobytes()
