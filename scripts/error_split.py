#!/usr/bin/env python
"""Split landmark errors on the shared real radiographs along and across each digit.

Usage::

    python scripts/error_split.py                 # ../shared/data/real
    python scripts/error_split.py --real DIR -o split.csv

For every manual landmark the detected one is compared in the digit's own
frame (``xrayjoints.compare.landmark_offsets``, which ``xrayjoints compare``
reports too): *along* the manual MCP->TUFT line (positive = distal) and
*across* it (positive = radial, towards the thumb), both in % of that length.
A systematic offset along the axis for every landmark type (TUFT included)
points at an annotation convention or a coordinate offset rather than at the
method; so does a constant (dx, dy) that explains much of the error. The
script reports the median offsets per set and landmark, the bins of the total
error (<= 3 %, 3-6 %, > 6 %), and the share within 3 % of the finger's length
before and after taking one constant shift (the median dx, dy over all
matched points) off the detections. The shift is a diagnosis only;
xrayjoints never applies it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from bench_accuracy import (  # this script's folder is on sys.path
    REAL_DEFAULT,
    finger_length,
    measure_table,
)
from xrayjoints.compare import landmark_errors, landmark_offsets
from xrayjoints.io import load_radiograph


def split(root: Path, name: str) -> pd.DataFrame:
    """One row per manual landmark of set `name` (CMC left out) with its error components.

    The components are :func:`xrayjoints.compare.landmark_offsets`' (across: + radial),
    in % of the digit's manual MCP->TUFT length; a landmark not detected has none.
    """
    base = root / name
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual[manual.landmark != "CMC"]
    keys = sorted(manual.image.unique())
    detected, _flags = measure_table({k: load_radiograph(base / "images" / k) for k in keys})
    err, presence = landmark_errors(detected, manual)
    off = landmark_offsets(err, manual)
    idx = ["image", "finger", "landmark"]
    out = presence[presence.in_manual][idx].merge(err, on=idx, how="left")
    out = out.merge(off[[*idx, "along_pct", "across_pct"]], on=idx, how="left")
    out = out.assign(
        set=name,
        length=out.set_index(["image", "finger"]).index.map(finger_length(manual)).to_numpy(),
        dx=out.x_detected - out.x_manual,
        dy=out.y_detected - out.y_manual,
        along=out.along_pct,
        across=out.across_pct,
    )
    out = out[["set", *idx, "length", "dx", "dy", "along", "across"]]
    return out.assign(error_pct=np.hypot(out["along"], out["across"]))


def report(df: pd.DataFrame) -> None:
    """Print the medians, the error bins and the share within 3 % with and without a shift."""
    med = df.groupby(["set", "landmark"])[["along", "across"]].median().round(2)
    print("median offset, % of the finger's MCP->TUFT length (along: + distal)")
    print(med.to_string())
    for name, g in df.groupby("set"):
        e = g["error_pct"]
        bins = pd.cut(e, [0, 3, 6, np.inf], labels=["<=3 %", "3-6 %", ">6 %"]).value_counts()
        matched = g.dropna(subset=["dx"])
        sx, sy = matched["dx"].median(), matched["dy"].median()
        shifted = 100 * np.hypot(matched["dx"] - sx, matched["dy"] - sy) / matched["length"]
        print(f"\n== {name}: {len(g)} manual points, {len(matched)} matched ==")
        print("error bins: " + ", ".join(f"{k} {v}" for k, v in bins.items()))
        print(f"not detected: {len(g) - len(matched)}")
        print(
            f"within 3 % (of the matched): {float((matched['error_pct'] <= 3).mean()):.3f}; "
            f"after one constant shift of ({sx:+.2f}, {sy:+.2f}) px: "
            f"{float((shifted <= 3).mean()):.3f}"
        )
        per_image = matched.groupby("image")["dy"].mean()
        print(
            f"mean dy per image > 0 in {int((per_image > 0).sum())} of {len(per_image)} images "
            f"(median {per_image.median():+.2f} px)"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--real", default=REAL_DEFAULT)
    ap.add_argument("-o", "--output", help="write every point's components to this CSV")
    args = ap.parse_args(argv)
    root = Path(args.real)
    parts = [split(root, s) for s in ("dha", "rsna") if (root / s / "landmarks.csv").is_file()]
    if not parts:
        print(f"no annotated sets under {root}", file=sys.stderr)
        return 2
    df = pd.concat(parts, ignore_index=True)
    report(df)
    if args.output:
        df.to_csv(args.output, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
