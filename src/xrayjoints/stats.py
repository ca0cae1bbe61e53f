"""Relative segment lengths, their statistics, and joint placement for a model.

The source paper (``shared/paper``) divides each segment length Jk of a finger
by the finger's total J = J1 + J2 + J3 (thumb: J1 + J2) and reports, per
finger, the mean (its Eq. 5), the maximum and minimum (Eq. 7) and the range
(Eq. 9) of these relative values J̃k. This module does that for any lengths
table, grouped by any columns, adds the sample standard deviation and a 95 %
confidence interval of the mean, and places joints on a finger model of any
total length (the paper's worked example, generalised).

Everything here takes and returns :class:`pandas.DataFrame` objects; reading
files lives in :func:`read_lengths` only.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as _sps

from .anatomy import FINGERS, JOINTS, SEGMENTS, canonical_finger, segments_of, total_segments
from .errors import InputError, UnknownNameError

__all__ = [
    "LENGTH_COLUMNS",
    "STATS_COLUMNS",
    "Placement",
    "lengths_from_landmarks",
    "paper_table",
    "place",
    "read_lengths",
    "relative_lengths",
    "summarize",
    "tidy_lengths",
]

#: Columns of ``lengths.csv`` (SCHEMA.md).
LENGTH_COLUMNS = ["image", "side", "finger", "segment", "length_px", "length_mm", "relative"]

#: Columns of ``stats.csv`` after the group columns (SCHEMA.md).
STATS_COLUMNS = [
    "finger",
    "segment",
    "n",
    "mean",
    "std",
    "min",
    "max",
    "range",
    "ci_low",
    "ci_high",
]

_WIDE_SEGMENTS = ("J1", "J2", "J3")


def paper_table() -> pd.DataFrame:
    """The source paper's Table 1 (five right hands, lengths in image units).

    Returns
    -------
    pandas.DataFrame
        Wide form: ``image, finger, J1, J2, J3`` (thumb ``J3`` empty).
    """
    with resources.files("xrayjoints").joinpath("data/paper_table1.csv").open() as fh:
        return pd.read_csv(fh)


def read_lengths(path: str | Path) -> pd.DataFrame:
    """Read a lengths table, long (SCHEMA ``lengths.csv``) or wide (paper Table 1).

    Parameters
    ----------
    path : str or path-like
        CSV file.

    Returns
    -------
    pandas.DataFrame
        Long form with columns ``image, finger, segment, length`` plus every
        other column of the file (``side``, group columns such as ``sex``).

    Raises
    ------
    InputError
        If the file is missing, is not a table, lacks columns, or has
        non-numeric, zero or negative lengths or unknown finger names; the
        message names the file, the line and the column.
    """
    from .io import read_csv_table

    path = Path(path)
    df = read_csv_table(path)
    try:
        return tidy_lengths(df)
    except InputError as exc:
        raise exc.with_path(str(path)) from None


def tidy_lengths(df: pd.DataFrame) -> pd.DataFrame:
    """Validate a long or wide lengths table and return it in the long form.

    Line numbers in error messages count the header as line 1, as a
    spreadsheet does.

    Parameters
    ----------
    df : pandas.DataFrame
        Long form (``image, finger, segment, length_mm|length_px|length``) or
        wide form (``image, finger, J1, J2[, J3]``).

    Returns
    -------
    pandas.DataFrame
        Long form, columns ``image, finger, segment, length`` and the other
        columns of `df` (without the unit columns).
    """
    df = df.copy()
    df.columns = [str(c).strip() for c in df.columns]
    for col in ("image", "finger"):
        if col not in df.columns:
            raise InputError(
                f"missing column {col!r}; a lengths table needs image, finger and either "
                "segment + length_mm/length_px (long form) or J1, J2, J3 (wide form)"
            )
    if "segment" in df.columns:
        long = _long_from_long(df)
    elif "J1" in df.columns:
        long = _long_from_wide(df)
    else:
        raise InputError(
            "neither a 'segment' column (long form) nor J1, J2, J3 columns (wide form)"
        )
    return long


def _line(index: object) -> int:
    return int(index) + 2  # type: ignore[call-overload]


def _canonical_fingers(df: pd.DataFrame) -> pd.Series:
    out = []
    for idx, name in df["finger"].items():
        try:
            out.append(canonical_finger(name))
        except UnknownNameError as exc:
            raise UnknownNameError(f"line {_line(idx)}, column 'finger': {exc.message}") from None
    return pd.Series(out, index=df.index, dtype=object)


def _numeric(df: pd.DataFrame, col: str, *, allow_empty: bool) -> pd.Series:
    values = pd.to_numeric(df[col], errors="coerce")
    bad = values.isna() & df[col].notna() & (df[col].astype(str).str.strip() != "")
    if bad.any():
        idx = bad[bad].index[0]
        raise InputError(f"line {_line(idx)}, column {col!r}: not a number: {df[col][idx]!r}")
    if not allow_empty and values.isna().any():
        idx = values[values.isna()].index[0]
        raise InputError(f"line {_line(idx)}, column {col!r}: empty length")
    nonpos = values.notna() & ((values <= 0) | ~np.isfinite(values))
    if nonpos.any():
        idx = nonpos[nonpos].index[0]
        raise InputError(
            f"line {_line(idx)}, column {col!r}: length must be positive and finite, "
            f"got {values[idx]}"
        )
    return values


def _long_from_wide(df: pd.DataFrame) -> pd.DataFrame:
    df["finger"] = _canonical_fingers(df)
    seg_cols = [c for c in _WIDE_SEGMENTS if c in df.columns]
    for c in seg_cols:
        df[c] = _numeric(df, c, allow_empty=True)
    for idx, row in df.iterrows():
        for seg in total_segments(row["finger"]):
            if seg not in df.columns or pd.isna(row[seg]):
                raise InputError(
                    f"line {_line(idx)}: finger {row['finger']!r} of image {row['image']!r} "
                    f"has no {seg} (the {row['finger']} needs "
                    f"{', '.join(total_segments(row['finger']))})"
                )
    drop = {"J", *seg_cols}
    keep = [c for c in df.columns if c not in drop]
    long = df.melt(id_vars=keep, value_vars=seg_cols, var_name="segment", value_name="length")
    long = long.dropna(subset=["length"])
    # a thumb's J3 column is empty in the paper's table; anything else was checked above
    long = long[
        [s in total_segments(f) for f, s in zip(long["finger"], long["segment"], strict=True)]
    ]
    return _order(long.reset_index(drop=True))


def _long_from_long(df: pd.DataFrame) -> pd.DataFrame:
    df["finger"] = _canonical_fingers(df)
    known = {f: {s.name for s in segments_of(f)} for f in FINGERS}
    for idx, (f, s) in enumerate(zip(df["finger"], df["segment"], strict=True)):
        if str(s) not in known[f]:
            raise InputError(
                f"line {_line(df.index[idx])}, column 'segment': unknown segment {s!r} for the "
                f"{f}; expected one of {', '.join(sorted(known[f]))}"
            )
    length_col = None
    for col in ("length_mm", "length_px", "length"):
        if col in df.columns:
            vals = pd.to_numeric(df[col], errors="coerce")
            if vals.notna().all():
                length_col = col
                break
    if length_col is None:
        present = [c for c in ("length_mm", "length_px", "length") if c in df.columns]
        if not present:
            raise InputError("missing column 'length_mm' or 'length_px'")
        length_col = present[-1]
    df["length"] = _numeric(df, length_col, allow_empty=False)
    drop = {"length_mm", "length_px", "relative"} - {"length"}
    long = df[[c for c in df.columns if c not in drop]]
    dup = long.duplicated(subset=["image", "finger", "segment"], keep="first")
    if dup.any():
        idx = dup[dup].index[0]
        raise InputError(
            f"line {_line(idx)}: segment {long['segment'][idx]} of the {long['finger'][idx]} "
            f"of image {long['image'][idx]!r} is given twice"
        )
    return _order(long.reset_index(drop=True))


def _order(long: pd.DataFrame) -> pd.DataFrame:
    cols = ["image", "finger", "segment", "length"]
    return long[cols + [c for c in long.columns if c not in cols]]


def relative_lengths(long: pd.DataFrame, *, skip_incomplete: bool = False) -> pd.DataFrame:
    """Relative value J̃k = Jk / J of every segment of every measured finger.

    Parameters
    ----------
    long : pandas.DataFrame
        Long lengths table as :func:`tidy_lengths` returns it.
    skip_incomplete : bool, optional
        Drop fingers that lack one of the segments of J instead of raising.

    Returns
    -------
    pandas.DataFrame
        The rows of `long` (the metacarpal's ``MC`` left out) with two more
        columns, ``total`` (J) and ``relative`` (J̃k).

    Raises
    ------
    InputError
        If a finger lacks a segment of its total and `skip_incomplete` is false.

    Examples
    --------
    >>> t = pd.DataFrame({"image": "a", "finger": "thumb", "segment": ["J1", "J2"],
    ...                   "length": [3.0, 1.0]})
    >>> relative_lengths(t)["relative"].tolist()
    [0.75, 0.25]
    """
    parts = []
    for (_image, finger), g in long.groupby(["image", "finger"], sort=False):
        need = total_segments(finger)
        have = g.set_index("segment")["length"]
        missing = [s for s in need if s not in have.index]
        if missing:
            if skip_incomplete:
                continue
            raise InputError(
                f"finger {finger!r} of image {_image!r} has no {', '.join(missing)}; "
                "give every segment of the finger, or pass --skip-incomplete"
            )
        total = float(sum(have[s] for s in need))
        # the metacarpal (CMC->MCP) is not part of the finger: no relative value, as in lengths.csv
        g = g[g["segment"] != "MC"].copy()
        g["total"] = total
        g["relative"] = g["length"] / total
        parts.append(g)
    if not parts:
        return long.iloc[0:0].assign(total=pd.Series(dtype=float), relative=pd.Series(dtype=float))
    return pd.concat(parts, ignore_index=True)


def _describe(values: np.ndarray) -> dict[str, float]:
    n = len(values)
    mean = float(np.mean(values))
    std = float(np.std(values, ddof=1)) if n > 1 else math.nan
    if n > 1:
        half = float(_sps.t.ppf(0.975, n - 1)) * std / math.sqrt(n)
        lo, hi = mean - half, mean + half
    else:
        lo = hi = math.nan
    vmin, vmax = float(np.min(values)), float(np.max(values))
    return {
        "n": n,
        "mean": mean,
        "std": std,
        "min": vmin,
        "max": vmax,
        "range": vmax - vmin,
        "ci_low": lo,
        "ci_high": hi,
    }


def summarize(relative: pd.DataFrame, *, by: Sequence[str] = ()) -> pd.DataFrame:
    """Statistics of the relative values per finger and segment (``stats.csv``).

    Parameters
    ----------
    relative : pandas.DataFrame
        Output of :func:`relative_lengths`.
    by : sequence of str, optional
        Group columns (``sex``, ``age_band``, ...), written first.

    Returns
    -------
    pandas.DataFrame
        Columns ``*by, finger, segment, n, mean, std, min, max, range,
        ci_low, ci_high``; rows ordered by group, finger (thumb to little)
        and segment.

    Raises
    ------
    InputError
        If a `by` column is not in the table.
    """
    by = list(by)
    for col in by:
        if col not in relative.columns:
            raise InputError(
                f"no column {col!r} to group by; the table has "
                f"{', '.join(map(str, relative.columns))}"
            )
    rows = []
    keys = [*by, "finger", "segment"]
    for key, g in relative.groupby(keys, sort=False, dropna=False):
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(keys, key, strict=True)), **_describe(g["relative"].to_numpy())})
    out = pd.DataFrame(rows, columns=[*by, *STATS_COLUMNS])
    if out.empty:
        return out
    out["_f"] = out["finger"].map(FINGERS.index)
    out["_s"] = out["segment"].map(_segment_rank)
    out = out.sort_values([*by, "_f", "_s"], kind="stable").drop(columns=["_f", "_s"])
    out["n"] = out["n"].astype(int)
    return out.reset_index(drop=True)


def _segment_rank(name: str) -> int:
    order = ["J1", "J2", "J3", "J2_bone", "J3_bone", "MC"]
    return order.index(name) if name in order else len(order)


@dataclass(frozen=True)
class Placement:
    """Segments and joint positions for a finger model of a given total length.

    Attributes
    ----------
    finger : str
        Canonical finger name.
    length : float
        The model's total length J (any unit).
    n : int
        Number of measured fingers the figures come from.
    segments : dict
        ``{"J1": {"mean", "min", "max", "range"}, ...}`` in the model's unit.
    joints : dict
        ``{"PIP": {"mean", "min", "max"}, ...}``: distance of each joint from
        the MCP along the finger, in the model's unit.
    """

    finger: str
    length: float
    n: int
    segments: dict[str, dict[str, float]] = field(default_factory=dict)
    joints: dict[str, dict[str, float]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, object]:
        """The JSON form a rigging script reads."""
        return {
            "finger": self.finger,
            "length": self.length,
            "n": self.n,
            "segments": self.segments,
            "joints": self.joints,
        }


def place(relative: pd.DataFrame, finger: str, length: float) -> Placement:
    """Place the joints of a finger model of total length `length`.

    Each segment's mean, min, max and range are J̃k × `length`. Each joint's
    position is measured from the MCP; its min and max are taken over the
    images' cumulative relative positions (J̃1, J̃1 + J̃2), not summed from the
    per-segment extremes.

    Parameters
    ----------
    relative : pandas.DataFrame
        Output of :func:`relative_lengths`.
    finger : str
        Finger name or alias.
    length : float
        Total length of the model's finger, > 0.

    Returns
    -------
    Placement

    Raises
    ------
    InputError
        If `length` is not positive or the table has no such finger.

    Examples
    --------
    >>> rel = relative_lengths(tidy_lengths(paper_table()))
    >>> p = place(rel, "grooming", 1000)
    >>> round(p.segments["J1"]["max"], 1), round(p.joints["DIP"]["mean"], 1)
    (504.7, 757.2)
    """
    finger = canonical_finger(finger)
    if not (isinstance(length, int | float) and math.isfinite(length) and length > 0):
        raise InputError(f"the model's length must be a positive number, got {length!r}")
    rows = relative[relative["finger"] == finger]
    if rows.empty:
        raise InputError(f"no measured {finger} in the lengths table")
    need = total_segments(finger)
    wide = rows.pivot_table(index="image", columns="segment", values="relative", aggfunc="first")
    wide = wide[[s for s in need if s in wide.columns]].dropna()
    segments = {}
    for seg in need:
        v = wide[seg].to_numpy() * length
        segments[seg] = {
            "mean": float(v.mean()),
            "min": float(v.min()),
            "max": float(v.max()),
            "range": float(v.max() - v.min()),
        }
    joints = {}
    cumulative = np.zeros(len(wide))
    for seg, joint in zip(need[:-1], JOINTS[finger][1:], strict=True):
        cumulative = cumulative + wide[seg].to_numpy()
        pos = cumulative * length
        joints[joint] = {
            "mean": float(pos.mean()),
            "min": float(pos.min()),
            "max": float(pos.max()),
        }
    return Placement(finger, float(length), len(wide), segments, joints)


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
        sp = spacing_mm.get(str(image)) if isinstance(spacing_mm, dict) else spacing_mm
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
