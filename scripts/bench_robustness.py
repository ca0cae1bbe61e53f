#!/usr/bin/env python
"""How the real-film figures hold up when the same films are turned, shifted, shrunk or faded.

Usage::

    python scripts/bench_robustness.py                    # every transform, ../shared/data/real
    python scripts/bench_robustness.py --modes none,shift,rot10 --workers 2

Every annotated radiograph of the shared real sets is transformed, and the
manual points with it, then measured again. A method that generalises to
films it has not seen should give about the same figures on a copy shifted by
half a pixel or turned by a few degrees; a large drop points at a step that
depends on chance (a threshold, a candidate's score) rather than on anatomy.
Errors are in % of the finger's manual MCP->TUFT length for both sets (the
millimetres of DHA do not survive a rescale); CMC is left out.

Repeatability: for the transforms that only move the film (``shift``, ``padF...``, ``phaseRC``)
and with ``none`` in the run, a second table gives how far each landmark moved against the film
between that copy and the film as stored (its offset from the manual point, which moves with
the film, compared), in % of the finger's length: the share of landmarks moved more than 1 % and
3 %, and of those found in one reading and not in the other. Measured twice, a landmark should
stay where it was.

Transforms:

- ``none``: as stored.
- ``shift``: half a pixel right and down (bilinear); ``blur``: Gaussian, sigma 1 px.
- ``rotA`` (e.g. ``rot10``, ``rot-30``): turned by A degrees on a canvas filled with the
  film's own border level; ``rotAfilm``: the same on a dark surround, so that the film's
  edges and corners lie inside the image, as on a film scanned askew. (Both fills are flat:
  ``measure`` turns such a film upright before reading it, ``hand.film_tilt``.)
  ``rotArep``: turned with the film's edge pixels replicated outwards (streaks, no flat
  surround): the film's edges lie inside the image, but there is nothing to turn it upright
  by, as for a hand turned on a film. ``rotAcrop``: turned, then cut to the largest upright
  rectangle inside the turned film (fingers with a point cut off are not scored): a hand
  turned on a film that fills the image, but most hands then run off its edges.
- ``padF`` (e.g. ``pad1.6``): the film placed on a background F times its size, at the film's
  own border level (a small hand on a large detector: where the film's ground is at that level,
  no edge shows); ``padFdark`` / ``padFbright``: the same at the film's 1st / 99th percentile
  (black padding, a scanner's bright bed: the film's edges show all round); ``half``:
  downscaled 2x.
- ``lowcontrast``: the grey range compressed to a quarter, with noise; ``gamma``: gamma 2.2;
  ``negative``: inverted (bone dark), as a PNG exported from a MONOCHROME1 image may be.
- ``grain``: Gaussian noise of SD 0.01 (2.5 grey levels of 8 bits) on every pixel, a grainy
  film or a noisy detector; ``jpegQ`` (e.g. ``jpeg50``): saved as an 8-bit JPEG of quality Q
  and read back, as archives and web exports are; ``mirror``: flipped left to right, the
  left hands of the sets read as right hands.
- ``phaseRC`` (e.g. ``phase12``): the film as stored, with R rows and C columns of its own edge
  pixels added at the top and the left: every pixel the same, the hand moved by whole pixels,
  so only the phase of the working image's grid against the film changes (its pixels average
  other blocks of the film's). An ideal method's points move with the film exactly.
- ``workN`` (e.g. ``work460``): the film as stored, read with a working image of N pixels on its
  long side (``MeasureParams.work_long_side``; default 512). The digits' mask, their widths
  and every window measured in widths then come out a little different, as they do on a film
  where the hand fills more or less of the image: a figure that holds at 512 only was luck.
  Not in the default set: ``--modes work400,work460,work580,work680``.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from bench_accuracy import REAL_DEFAULT  # this script's folder is on sys.path
from xrayjoints.errors import XrayJointsError
from xrayjoints.io import Radiograph, load_radiograph
from xrayjoints.measure import MeasureParams, measure

MODES = (
    "none,shift,blur,rot5,rot-10,rot30,rot45,rot60,rot90,rot10film,rot-10rep,rot30rep,pad1.6,"
    "pad1.6dark,pad1.6bright,half,lowcontrast,gamma,negative,grain,jpeg50,mirror,phase11,phase23,"
    "phase32"
).split(",")

#: The transforms that only move the film (by a translation): their landmarks' offsets from the
#: manual points are comparable with the film as stored's (the repeatability table).
MOVES_ONLY = ("shift", "pad", "phase")


def _border_level(px: np.ndarray) -> float:
    return float(np.median(np.r_[px[0], px[-1], px[:, 0], px[:, -1]]))


def _split_suffix(spec: str, suffixes: tuple[str, ...]) -> tuple[str, str]:
    """`spec` without the first of `suffixes` it ends with, and that suffix ("" for none)."""
    for suffix in suffixes:
        if spec.endswith(suffix):
            return spec[: -len(suffix)], suffix
    return spec, ""


def _inscribed(w: float, h: float, angle: float) -> tuple[float, float]:
    """The largest upright rectangle inside a w x h one turned by `angle` (radians), centred.

    Returns its width and height.
    """
    sin_a, cos_a = abs(math.sin(angle)), abs(math.cos(angle))
    long_side, short_side = max(w, h), min(w, h)
    if short_side <= 2 * sin_a * cos_a * long_side or abs(sin_a - cos_a) < 1e-10:
        half = 0.5 * short_side
        return (half / sin_a, half / cos_a) if w >= h else (half / cos_a, half / sin_a)
    cos_2a = cos_a * cos_a - sin_a * sin_a
    return (w * cos_a - h * sin_a) / cos_2a, (h * cos_a - w * sin_a) / cos_2a


def transform(
    px: np.ndarray, x: np.ndarray, y: np.ndarray, mode: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The transformed image and the manual points (x, y) moved with it."""
    h, w = px.shape
    px = px.astype(np.float32)
    if mode == "none" or _work_size(mode):
        pass
    elif mode == "shift":
        m = np.float32([[1, 0, 0.5], [0, 1, 0.5]])
        px = cv2.warpAffine(px, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        x, y = x + 0.5, y + 0.5
    elif mode == "blur":
        px = cv2.GaussianBlur(px, (0, 0), 1.0)
    elif mode.startswith("rot"):
        spec, kind = _split_suffix(mode[3:], ("film", "crop", "rep"))
        film, crop, rep = kind == "film", kind == "crop", kind == "rep"
        ang = float(spec)
        m = cv2.getRotationMatrix2D((w / 2, h / 2), ang, 1.0)
        c, s = abs(m[0, 0]), abs(m[0, 1])
        nw, nh = int(h * s + w * c), int(h * c + w * s)
        m[0, 2] += nw / 2 - w / 2
        m[1, 2] += nh / 2 - h / 2
        fill = float(np.percentile(px, 1)) if film else _border_level(px)
        border = cv2.BORDER_REPLICATE if rep else cv2.BORDER_CONSTANT
        px = cv2.warpAffine(
            px, m, (nw, nh), flags=cv2.INTER_LINEAR, borderMode=border, borderValue=fill
        )
        x, y = m[0, 0] * x + m[0, 1] * y + m[0, 2], m[1, 0] * x + m[1, 1] * y + m[1, 2]
        if crop:
            # the largest upright rectangle inside the turned film, centred: the hand turned on
            # a film that fills the image, no film edge inside it
            cw, ch = _inscribed(w, h, math.radians(ang))
            x0, y0 = math.ceil((nw - cw) / 2), math.ceil((nh - ch) / 2)
            x1, y1 = int((nw + cw) / 2), int((nh + ch) / 2)
            px = px[y0:y1, x0:x1]
            x, y = x - x0, y - y0
            out = (x < 0) | (y < 0) | (x > x1 - x0 - 1) | (y > y1 - y0 - 1)
            x, y = np.where(out, np.nan, x), np.where(out, np.nan, y)
    elif mode.startswith("pad"):
        spec, kind = _split_suffix(mode[3:], ("dark", "bright"))
        at = {"dark": 1.0, "bright": 99.0}.get(kind)
        level = _border_level(px) if at is None else float(np.percentile(px, at))
        f = float(spec)
        big_h, big_w = int(h * f), int(w * f)
        y0, x0 = (big_h - h) // 2, (big_w - w) // 3
        rng = np.random.default_rng(1)
        big = level + rng.normal(0, 0.004, (big_h, big_w)).astype(np.float32)
        big[y0 : y0 + h, x0 : x0 + w] = px
        px, x, y = big, x + x0, y + y0
    elif mode == "half":
        px = cv2.resize(px, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        x, y = (x + 0.5) / 2 - 0.5, (y + 0.5) / 2 - 0.5
    elif mode == "lowcontrast":
        rng = np.random.default_rng(0)
        px = 0.35 + 0.25 * px + rng.normal(0, 0.01, px.shape).astype(np.float32)
    elif mode == "gamma":
        px = np.clip(px, 0, 1) ** 2.2
    elif mode == "negative":
        px = 1.0 - px
    elif mode == "grain":
        px = px + np.random.default_rng(0).normal(0, 0.01, px.shape).astype(np.float32)
    elif mode.startswith("jpeg") and mode[4:].isdigit() and 1 <= int(mode[4:]) <= 100:
        _, buf = cv2.imencode(
            ".jpg",
            np.round(np.clip(px, 0, 1) * 255).astype(np.uint8),
            [cv2.IMWRITE_JPEG_QUALITY, int(mode[4:])],
        )
        px = cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255
    elif mode == "mirror":
        px, x = px[:, ::-1], w - 1 - x
    elif mode.startswith("phase") and len(mode) == 7 and mode[5:].isdigit():
        dy, dx = int(mode[5]), int(mode[6])
        px, x, y = np.pad(px, ((dy, 0), (dx, 0)), mode="edge"), x + dx, y + dy
    else:
        raise ValueError(f"unknown transform {mode!r}")
    return np.ascontiguousarray(px, dtype=np.float32), x, y


def _work_size(mode: str) -> int | None:
    """The working size of a ``workN`` mode (None for the others)."""
    if not mode.startswith("work"):
        return None
    try:
        n = int(mode[4:])
    except ValueError:
        raise ValueError(f"unknown transform {mode!r}") from None
    if n < 128:
        raise ValueError(f"working size of {mode!r} must be at least 128")
    return n


def _one(job: tuple[str, str, str, str]) -> list[dict]:
    """Errors of one transformed image, one row per manual landmark."""
    root, name, key, mode = job
    base = Path(root) / name
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual[(manual.image == key) & (manual.landmark != "CMC")]
    rg = load_radiograph(base / "images" / key)
    px, x, y = transform(
        np.asarray(rg.pixels), manual.x.to_numpy(float), manual.y.to_numpy(float), mode
    )
    manual = manual.assign(x=x, y=y)
    # (a finger with a point cut off the image, by a crop, is not scored)
    cut = manual[manual.x.isna() | manual.y.isna()].finger.unique()
    manual = manual[~manual.finger.isin(cut)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            size = _work_size(mode)
            params = MeasureParams() if size is None else MeasureParams(work_long_side=size)
            det = measure(Radiograph(px, None, None, {}), params).landmarks_table(key)
    except XrayJointsError:
        det = pd.DataFrame(columns=["finger", "landmark", "x", "y"])
    rows = []
    for finger, g in manual.groupby("finger"):
        g = g.set_index("landmark")
        if not {"MCP", "TUFT"} <= set(g.index):
            continue
        length = float(np.hypot(*(g.loc["TUFT", ["x", "y"]] - g.loc["MCP", ["x", "y"]])))
        d = det[det.finger == finger].set_index("landmark")
        for lm, r in g.iterrows():
            off = (np.nan, np.nan)
            if lm in d.index:
                off = (float(d.loc[lm, "x"] - r.x), float(d.loc[lm, "y"] - r.y))
            rows.append(
                {
                    "set": name,
                    "image": key,
                    "mode": mode,
                    "finger": finger,
                    "landmark": lm,
                    "error_pct": 100 * float(np.hypot(*off)) / length,
                    # (the detection's offset from the manual point, % of the length: compared
                    # between copies that only move the film, by repeatability())
                    "dx_pct": 100 * off[0] / length,
                    "dy_pct": 100 * off[1] / length,
                }
            )
    return rows


def repeatability(df: pd.DataFrame) -> pd.DataFrame | None:
    """How far the landmarks of each film-moving copy moved against the film as stored.

    `df` has a row per landmark and mode (:func:`_one`'s). For each mode of
    :data:`MOVES_ONLY`, the landmarks' offsets from the manual points are compared with the
    ``none`` mode's: the share of the landmarks (found in either) that moved more than 1 % and
    3 % of the finger's length, with a landmark found in one reading only counted as moved, and
    the median move. None without ``none`` or such a mode.
    """
    ref = df[df["mode"] == "none"]
    moved = [m for m in df["mode"].unique() if m.startswith(MOVES_ONLY)]
    if ref.empty or not moved:
        return None
    keys = ["set", "image", "finger", "landmark"]
    out = {}
    for mode in moved:
        j = ref.merge(df[df["mode"] == mode], on=keys, suffixes=("_a", "_b"))
        found = j.dx_pct_a.notna() | j.dx_pct_b.notna()
        j = j[found]
        move = np.hypot(j.dx_pct_b - j.dx_pct_a, j.dy_pct_b - j.dy_pct_a)  # (NaN: in one only)
        out[mode] = {
            "landmarks": len(j),
            "moved_1pct": float(((move > 1) | move.isna()).mean()),
            "moved_3pct": float(((move > 3) | move.isna()).mean()),
            "in_one_only": float(move.isna().mean()),
            "median_move_pct": float(move.median()),
        }
    return pd.DataFrame(out).T


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--real", default=REAL_DEFAULT)
    ap.add_argument("--modes", default=",".join(MODES), help="comma-separated transforms")
    ap.add_argument("--workers", type=int, default=None, help="processes (default: every core)")
    ap.add_argument("-o", "--output", help="write every landmark's error to this CSV")
    args = ap.parse_args(argv)
    root = Path(args.real)
    sets = [n for n in ("dha", "rsna") if (root / n / "landmarks.csv").exists()]
    if not sets:
        print(f"no annotated real sets under {root}", file=sys.stderr)
        return 2
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    for m in modes:  # a typo is a usage error before the long run
        try:
            transform(np.zeros((8, 8), np.float32), np.zeros(1), np.zeros(1), m)
        except ValueError as e:
            print(e, file=sys.stderr)
            return 2
    jobs = [
        (str(root), name, key, mode)
        for mode in modes
        for name in sets
        for key in sorted(pd.read_csv(root / name / "landmarks.csv").image.unique())
    ]
    with ProcessPoolExecutor(args.workers) as ex:
        rows = [r for res in ex.map(_one, jobs) for r in res]
    df = pd.DataFrame(rows)
    if args.output:
        df.to_csv(args.output, index=False)
    g = df.groupby(["mode", "set"], sort=False)["error_pct"]
    table = pd.DataFrame(
        {
            "detected": g.apply(lambda e: e.notna().mean()),
            "within_3pct": g.apply(lambda e: (e <= 3).mean()),
            "median_pct": g.median(),
        }
    ).unstack("set")
    print("share of manual landmarks (CMC left out); error in % of the finger's MCP->TUFT length")
    print(table.round(3).to_string())
    rep = repeatability(df)
    if rep is not None:
        print()
        print(
            "repeatability against the film as stored: share of landmarks moved by more than 1 % "
            "and 3 % of the finger's length (found in one reading only: moved)"
        )
        print(rep.round(3).to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
