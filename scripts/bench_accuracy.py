#!/usr/bin/env python
"""Landmark accuracy on phantoms and on the shared real radiographs.

Usage::

    python scripts/bench_accuracy.py                       # everything
    python scripts/bench_accuracy.py --real ../shared/data/real --phantoms 0
    python scripts/bench_accuracy.py --phantoms 40 --seed 7000 --no-real

Phantoms (realistic and hard) are drawn with seeds that the development did
not use (``--seed``, default 7000). Real sets: DHA in the benchmark's mm (its
``spacing.csv``), RSNA in pixels and in % of the finger's manual MCP->TUFT
length. The annotations' fingertip points are bone tips, so they are scored
against ``TUFT``. CMC (optional in SCHEMA) has its own row and is left out of ``all``;
``all+CMC`` includes it. ``along_mean`` is the mean offset along the digits (+ distal of the
annotation or truth; see ``xrayjoints.compare.landmark_offsets``): a systematic difference
in where a landmark is put, not scatter.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from xrayjoints.compare import landmark_errors, landmark_offsets
from xrayjoints.errors import XrayJointsError
from xrayjoints.io import load_radiograph, read_spacing_table
from xrayjoints.measure import measure
from xrayjoints.synth import make_phantom

SCORED = ("MCP", "PIP", "DIP", "IP", "TUFT", "TIP")
#: A finger is measured grossly wrong when a landmark (CMC aside) is off by more than this
#: (phantoms, mm) ...
GROSS_MM = 6.0
#: ... or this share of its MCP->TUFT length (real films).
GROSS_PCT = 15.0
OPTIONAL = ("CMC",)  # reported on its own row and in "all+CMC"
#: The shared real radiographs, beside the project's checkout.
REAL_DEFAULT = str(Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real")


def measure_table(images: dict[str, object]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Landmarks of every image, and the warnings that name a finger (image, finger, code).

    A failed image is reported on stderr and left out.
    """
    parts, flags = [], []
    for key, rg in images.items():
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = measure(rg)
        except XrayJointsError as exc:
            print(f"  {key}: {exc}", file=sys.stderr)
            continue
        parts.append(m.landmarks_table(key))
        for issue in m.issues:
            if issue.level == "warning" and issue.finger:
                flags.append({"image": key, "finger": issue.finger, "code": issue.code})
    table = (
        pd.concat(parts, ignore_index=True)
        if parts
        else pd.DataFrame(columns=["image", "finger", "landmark", "x", "y"])
    )
    return table, pd.DataFrame(flags, columns=["image", "finger", "code"])


def _warned(
    name: str, err: pd.DataFrame, presence: pd.DataFrame, flags: pd.DataFrame, gross
) -> None:
    """Print how the fingers' warnings match the fingers measured grossly wrong.

    A finger is grossly wrong when one of its landmarks (CMC aside) is missing or off by more
    than `gross` (a function of the error rows giving True where they are). Per warning code:
    how many fingers carry it and how many of those are grossly wrong; and how many grossly
    wrong fingers carry no warning at all, and which (image and finger).
    """
    p = presence[presence.in_manual & (presence.landmark != "CMC")]
    e = err[err.landmark != "CMC"]
    fingers = p[["image", "finger"]].drop_duplicates()
    n_found = e.groupby(["image", "finger"]).size()
    n_manual = p.groupby(["image", "finger"]).size()
    off = e[gross(e)].groupby(["image", "finger"]).size()
    bad = {k for k in n_manual.index if n_found.get(k, 0) < n_manual[k] or off.get(k, 0) > 0}
    rows = []
    for code, g in flags.groupby("code"):
        keys = set(zip(g.image, g.finger, strict=True))
        rows.append({"warning": code, "fingers": len(keys), "grossly_wrong": len(keys & bad)})
    warned = set(zip(flags.image, flags.finger, strict=True))
    print(
        f"  {name}: {len(bad)} of {len(fingers)} fingers grossly wrong, "
        f"{len(bad - warned)} of them without a warning"
    )
    silent = sorted(bad - warned)
    if silent:  # (to look at their overlays)
        more = f" and {len(silent) - 12} more" if len(silent) > 12 else ""
        print("    without a warning: " + ", ".join(f"{i} {f}" for i, f in silent[:12]) + more)
    if rows:
        print(pd.DataFrame(rows).to_string(index=False))


def _report(
    name: str,
    err: pd.DataFrame,
    presence: pd.DataFrame,
    *,
    mm: bool,
    rel: pd.Series | None,
    manual: pd.DataFrame,
) -> pd.DataFrame:
    """Figures per landmark type.

    With the mean offset along the digits, ``along_mean`` (+ distal: detections beyond their
    annotations; in mm, or in % of the length for a set without spacing).
    """
    rows = []
    offsets = landmark_offsets(err, manual)
    marks = [m for m in SCORED if m in set(presence.landmark)]
    extra = [m for m in OPTIONAL if m in set(presence.landmark)]
    groups = {m: [m] for m in [*marks, *extra]}
    groups["all"] = marks
    if extra:
        groups["all+CMC"] = marks + extra
    for lm, sel in groups.items():
        p = presence[presence.in_manual & presence.landmark.isin(sel)]
        e = err[err.landmark.isin(sel)]
        row = {"set": name, "landmark": lm, "n_manual": len(p), "detected": len(e) / max(len(p), 1)}
        col = "error_mm" if mm else "error_px"
        v = e[col].to_numpy(float)
        if len(v):
            row.update(median=np.median(v), mean=v.mean(), p95=np.percentile(v, 95))
            if mm:
                # within-radius shares over the *manual* landmarks (a missed one counts as a miss)
                row["within_2mm"] = float((v <= 2).sum() / max(len(p), 1))
                row["within_4mm"] = float((v <= 4).sum() / max(len(p), 1))
        if rel is not None and len(e):
            pct = (
                100
                * e["error_px"].to_numpy(float)
                / e.set_index(["image", "finger"]).index.map(rel).to_numpy(float)
            )
            row["median_pct"] = float(np.nanmedian(pct))
            row["within_3pct"] = float((pct <= 3).sum() / max(len(p), 1))
        o = offsets[offsets.landmark.isin(sel)]
        if len(o):
            row["along_mean"] = float(o["along_mm" if mm else "along_pct"].mean())
        rows.append(row)
    return pd.DataFrame(rows)


def finger_length(manual: pd.DataFrame) -> pd.Series:
    """MCP->TUFT distance of each manual finger (px)."""
    piv = manual.pivot_table(index=["image", "finger"], columns="landmark", values=["x", "y"])
    d = np.hypot(piv["x"]["MCP"] - piv["x"]["TUFT"], piv["y"]["MCP"] - piv["y"]["TUFT"])
    return d


def bench_real(root: Path) -> list[pd.DataFrame]:
    out = []
    for name in ("dha", "rsna"):
        base = root / name
        if not (base / "landmarks.csv").is_file():
            print(f"{name}: not found under {root}", file=sys.stderr)
            continue
        manual = pd.read_csv(base / "landmarks.csv")
        spacing = (
            read_spacing_table(base / "spacing.csv") if (base / "spacing.csv").is_file() else {}
        )
        images = {k: load_radiograph(base / "images" / k) for k in sorted(manual.image.unique())}
        t0 = time.perf_counter()
        det, flags = measure_table(images)
        dt = time.perf_counter() - t0
        err, presence = landmark_errors(det, manual, spacing)
        rel = finger_length(manual)
        rep = _report(name, err, presence, mm=bool(spacing), rel=rel, manual=manual)
        print(f"\n== {name}: {len(images)} images, {dt / len(images):.2f} s/image ==")
        print(rep.to_string(index=False, float_format=lambda v: f"{v:.3f}"))

        def gross(e: pd.DataFrame, rel: pd.Series = rel) -> np.ndarray:
            length = e.set_index(["image", "finger"]).index.map(rel).to_numpy(float)
            return (100 * e.error_px.to_numpy(float) / length) > GROSS_PCT

        _warned(f"{name}, beyond {GROSS_PCT:g} % of the length", err, presence, flags, gross)
        out.append(rep)
    return out


def bench_phantoms(n: int, seed: int) -> list[pd.DataFrame]:
    out = []
    for preset in ("realistic", "hard"):
        images, truth, spacing = {}, [], {}
        for i in range(n):
            ph = make_phantom(seed + i, preset=preset)
            key = f"{preset}_{seed + i}"
            from xrayjoints.io import Radiograph

            images[key] = Radiograph(ph.pixels, ph.spacing_mm, None, {})
            truth.append(ph.landmarks.assign(image=key))
            spacing[key] = ph.spacing_mm
        manual = pd.concat(truth, ignore_index=True)
        det, flags = measure_table(images)
        err, presence = landmark_errors(det, manual, spacing)
        rep = _report(f"phantom-{preset}", err, presence, mm=True, rel=None, manual=manual)
        print(f"\n== phantoms, {preset}: {n} images (seeds {seed}..{seed + n - 1}) ==")
        print(rep.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        _warned(
            f"phantom-{preset}, beyond {GROSS_MM:g} mm",
            err,
            presence,
            flags,
            lambda e: e.error_mm > GROSS_MM,
        )
        out.append(rep)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--real", default=REAL_DEFAULT)
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--phantoms", type=int, default=40, help="phantoms per preset (0: none)")
    ap.add_argument("--seed", type=int, default=7000)
    ap.add_argument("-o", "--output", help="write all figures to this CSV")
    args = ap.parse_args(argv)
    reports = []
    if not args.no_real:
        reports += bench_real(Path(args.real))
    if args.phantoms:
        reports += bench_phantoms(args.phantoms, args.seed)
    if args.output and reports:
        pd.concat(reports, ignore_index=True).to_csv(args.output, index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
