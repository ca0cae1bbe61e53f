"""Detected against manual landmarks and lengths: errors, SDR, agreement, ICC.

Everything here takes and returns tables; reading the many annotation
formats lives in :mod:`xrayjoints.annotations`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from .anatomy import FINGERS, LANDMARKS

__all__ = [
    "AGREEMENT_COLUMNS",
    "ERROR_COLUMNS",
    "OFFSET_COLUMNS",
    "OFFSET_SUMMARY_COLUMNS",
    "SDR_RADII_MM",
    "SUMMARY_COLUMNS",
    "error_stats",
    "icc_2_1",
    "landmark_errors",
    "landmark_offsets",
    "landmark_summary",
    "length_agreement",
    "match_keys",
    "offset_summary",
]

ERROR_COLUMNS = [
    "image", "finger", "landmark", "x_detected", "y_detected", "x_manual", "y_manual",
    "error_px", "error_mm",
]  # fmt: skip
SDR_RADII_MM = (2.0, 2.5, 3.0, 4.0, 10.0)
SUMMARY_COLUMNS = [
    "finger", "landmark", "n", "missing", "extra", "mean_px", "sd_px", "median_px", "p95_px",
    "mean_mm", "sd_mm", "median_mm", "p95_mm", "sdr_2mm", "sdr_2_5mm", "sdr_3mm", "sdr_4mm",
    "sdr_10mm",
]  # fmt: skip
OFFSET_COLUMNS = [
    "image", "finger", "landmark", "along_px", "across_px", "along_mm", "across_mm",
    "along_pct", "across_pct",
]  # fmt: skip
OFFSET_SUMMARY_COLUMNS = [
    "finger", "landmark", "n", "along_mean", "along_sd", "along_ci95", "across_mean",
    "across_sd", "across_ci95", "along_pct", "across_pct", "unit",
]  # fmt: skip
AGREEMENT_COLUMNS = [
    "finger", "segment", "n", "mean_detected", "mean_manual", "mae", "bias", "sd_diff",
    "loa_low", "loa_high", "icc", "icc_low", "icc_high", "pearson_r", "unit",
]  # fmt: skip


def _stem(key: str) -> str:
    name = str(key).replace("\\", "/").rsplit("/", 1)[-1]
    return name.rsplit(".", 1)[0] if "." in name else name


def match_keys(detected: Sequence[str], manual: Sequence[str]) -> dict[str, str]:
    """Pair image keys: by the whole key, else by the file-name stem.

    Returns
    -------
    dict
        Manual key -> detected key, for every manual image that has a match.

    Examples
    --------
    >>> match_keys(["a/x.png", "y.dcm"], ["a/x.png", "y.png", "z.png"])
    {'a/x.png': 'a/x.png', 'y.png': 'y.dcm'}
    """
    det = list(dict.fromkeys(map(str, detected)))
    exact = set(det)
    by_stem: dict[str, list[str]] = {}
    for d in det:
        by_stem.setdefault(_stem(d), []).append(d)
    out: dict[str, str] = {}
    for m in dict.fromkeys(map(str, manual)):
        if m in exact:
            out[m] = m
        elif len(by_stem.get(_stem(m), [])) == 1:
            out[m] = by_stem[_stem(m)][0]
    return out


def landmark_errors(
    detected: pd.DataFrame,
    manual: pd.DataFrame,
    spacing_mm: dict[str, float] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Distance between each detected landmark and its manual counterpart.

    Parameters
    ----------
    detected, manual : pandas.DataFrame
        Landmarks tables (``image, finger, landmark, x, y``).
    spacing_mm : dict, optional
        Pixel size per image key (either table's key).

    Returns
    -------
    errors : pandas.DataFrame
        ``landmark_errors.csv`` rows, image keys as in `manual`.
    presence : pandas.DataFrame
        ``image, finger, landmark, in_detected, in_manual`` for every landmark
        of the matched images (for the missing and extra counts).
    """
    spacing_mm = spacing_mm or {}
    keys = match_keys(detected["image"], manual["image"])
    det = detected[detected["image"].astype(str).isin(set(keys.values()))].copy()
    inverse = {v: k for k, v in keys.items()}
    det["image"] = det["image"].astype(str).map(inverse)
    man = manual[manual["image"].astype(str).isin(set(keys))].copy()
    man["image"] = man["image"].astype(str)
    cols = ["image", "finger", "landmark", "x", "y"]
    det = det[cols].drop_duplicates(["image", "finger", "landmark"])
    man = man[cols].drop_duplicates(["image", "finger", "landmark"])
    both = det.merge(
        man,
        on=["image", "finger", "landmark"],
        how="outer",
        suffixes=("_detected", "_manual"),
        indicator=True,
    )
    presence = both[["image", "finger", "landmark"]].assign(
        in_detected=both["_merge"] != "right_only", in_manual=both["_merge"] != "left_only"
    )
    pair = both[both["_merge"] == "both"].copy()
    pair["error_px"] = np.hypot(pair.x_detected - pair.x_manual, pair.y_detected - pair.y_manual)
    sp = pair["image"].map(lambda k: spacing_mm.get(k, spacing_mm.get(keys.get(k, ""), np.nan)))
    pair["error_mm"] = pair["error_px"] * sp.astype(float)
    return pair[ERROR_COLUMNS].reset_index(drop=True), presence.reset_index(drop=True)


def error_stats(err: pd.DataFrame) -> dict[str, float]:
    """Pooled figures of rows of ``landmark_errors.csv``.

    As in ``landmark_summary.csv``: n, mean, sd, median and p95 in px and mm, and the SDRs.
    """
    out: dict[str, float] = {"n": len(err)}
    for unit in ("px", "mm"):
        e = err[f"error_{unit}"].dropna().to_numpy()
        if len(e) == 0:
            for k in ("mean", "sd", "median", "p95"):
                out[f"{k}_{unit}"] = math.nan
            continue
        out[f"mean_{unit}"] = float(e.mean())
        out[f"sd_{unit}"] = float(e.std(ddof=1)) if len(e) > 1 else math.nan
        out[f"median_{unit}"] = float(np.median(e))
        out[f"p95_{unit}"] = float(np.percentile(e, 95))
    e_mm = err["error_mm"].dropna().to_numpy()
    for r in SDR_RADII_MM:
        key = f"sdr_{str(r).rstrip('0').rstrip('.').replace('.', '_')}mm"
        out[key] = float(np.mean(e_mm <= r)) if len(e_mm) else math.nan
    return out


def landmark_summary(errors: pd.DataFrame, presence: pd.DataFrame) -> pd.DataFrame:
    """``landmark_summary.csv``: per finger and landmark, plus the pooled ``all`` rows."""
    rows = []
    fingers = [f for f in FINGERS if f in set(presence["finger"])]
    marks = [m for m in LANDMARKS if m in set(presence["landmark"])]
    groups = [(f, m) for f in fingers for m in marks] + [(f, "all") for f in fingers]
    groups += [("all", m) for m in marks] + [("all", "all")]
    for f, m in groups:
        sel_e = errors
        sel_p = presence
        if f != "all":
            sel_e, sel_p = sel_e[sel_e.finger == f], sel_p[sel_p.finger == f]
        if m != "all":
            sel_e, sel_p = sel_e[sel_e.landmark == m], sel_p[sel_p.landmark == m]
        if sel_p.empty:
            continue
        row = {"finger": f, "landmark": m}
        row.update(error_stats(sel_e))
        row["missing"] = int((sel_p.in_manual & ~sel_p.in_detected).sum())
        row["extra"] = int((~sel_p.in_manual & sel_p.in_detected).sum())
        rows.append(row)
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def _finger_frames(
    manual: pd.DataFrame,
) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray, float]]:
    """Each manual digit's frame: the unit vectors along it and across it, and its length.

    Along points from the MCP to the TUFT (the TIP without one), distal positive. Across
    points to the radial side (towards the thumb): for a finger, the side on which the same
    hand's thumb MCP lies; for the thumb, the side away from the index MCP. Without that
    other digit's MCP, or with a zero length, the digit has no frame.
    """
    pts = {
        (str(r.image), str(r.finger), str(r.landmark)): np.array([r.x, r.y], float)
        for r in manual.itertuples()
    }
    frames = {}
    for image, finger in {(i, f) for i, f, _ in pts}:
        base = pts.get((image, finger, "MCP"))
        end = pts.get((image, finger, "TUFT"), pts.get((image, finger, "TIP")))
        ref = pts.get((image, "index" if finger == "thumb" else "thumb", "MCP"))
        if base is None or end is None or ref is None:
            continue
        length = float(np.hypot(*(end - base)))
        if not length > 0:
            continue
        u = (end - base) / length
        n = np.array([-u[1], u[0]])
        toward = float(np.dot(ref - base, n))
        if toward == 0:
            continue
        n = n * (np.sign(toward) if finger != "thumb" else -np.sign(toward))
        frames[(image, finger)] = (u, n, length)
    return frames


def landmark_offsets(errors: pd.DataFrame, manual: pd.DataFrame) -> pd.DataFrame:
    """Each detected landmark's offset from its manual one, in the digit's own frame.

    The error of :func:`landmark_errors` split into a component along the
    digit (from its manual MCP to its manual TUFT: positive = the detection
    lies distal of the annotation) and one across it (positive = on the
    radial side, towards the thumb; see :func:`_finger_frames`), in pixels,
    in mm where `errors` has them, and in % of the digit's manual MCP->TUFT
    length. A mean offset far from zero is a systematic difference (an
    annotator who marks a joint on one of its bone ends rather than in the
    middle of its space, say), not scatter.

    Parameters
    ----------
    errors : pandas.DataFrame
        ``landmark_errors.csv`` rows (image keys as in `manual`).
    manual : pandas.DataFrame
        The manual landmarks table the errors were measured against.

    Returns
    -------
    pandas.DataFrame
        :data:`OFFSET_COLUMNS`; a digit without a frame (no manual MCP or tip,
        or no thumb / index MCP to tell the radial side) is left out.

    Examples
    --------
    >>> man = pd.DataFrame({"image": "a", "finger": ["index", "index", "thumb"],
    ...                     "landmark": ["MCP", "TUFT", "MCP"],
    ...                     "x": [100.0, 100.0, 40.0], "y": [100.0, 20.0, 140.0]})
    >>> err = pd.DataFrame({"image": ["a"], "finger": ["index"], "landmark": ["MCP"],
    ...                     "x_detected": [98.0], "y_detected": [104.0],
    ...                     "x_manual": [100.0], "y_manual": [100.0],
    ...                     "error_px": [np.hypot(2, 4)], "error_mm": [np.nan]})
    >>> off = landmark_offsets(err, man)  # 4 px proximal, 2 px towards the thumb
    >>> off[["along_px", "across_px", "along_pct"]].round(2).to_dict("records")
    [{'along_px': -4.0, 'across_px': 2.0, 'along_pct': -5.0}]
    """
    frames = _finger_frames(manual[["image", "finger", "landmark", "x", "y"]])
    rows = []
    for r in errors.itertuples():
        frame = frames.get((str(r.image), str(r.finger)))
        if frame is None:
            continue
        u, n, length = frame
        d = np.array([r.x_detected - r.x_manual, r.y_detected - r.y_manual], float)
        along, across = float(d @ u), float(d @ n)
        if r.error_px > 0:
            scale = r.error_mm / r.error_px  # (NaN without a spacing)
        else:
            scale = 0.0 if np.isfinite(r.error_mm) else math.nan
        rows.append(
            {
                "image": r.image,
                "finger": r.finger,
                "landmark": r.landmark,
                "along_px": along,
                "across_px": across,
                "along_mm": along * scale,
                "across_mm": across * scale,
                "along_pct": 100 * along / length,
                "across_pct": 100 * across / length,
            }
        )
    return pd.DataFrame(rows, columns=OFFSET_COLUMNS)


def offset_summary(offsets: pd.DataFrame) -> pd.DataFrame:
    """Mean offsets in the digits' frames, per finger and landmark and pooled over fingers.

    In mm where every row has them, else in px (the ``unit`` column); ``ci95``
    is the half width of the mean's 95 % confidence interval (Student's t), so
    that a mean whose interval excludes zero is a systematic offset.
    ``along_pct`` and ``across_pct`` are the means in % of the digits' lengths.
    """
    unit = "mm" if len(offsets) and offsets["along_mm"].notna().all() else "px"
    rows = []
    marks = [m for m in LANDMARKS if m in set(offsets["landmark"])]
    fingers = [f for f in FINGERS if f in set(offsets["finger"])]
    groups = [(f, m) for f in fingers for m in marks] + [("all", m) for m in marks]
    for f, m in groups:
        g = offsets[offsets.landmark == m]
        if f != "all":
            g = g[g.finger == f]
        if g.empty:
            continue
        row: dict[str, object] = {"finger": f, "landmark": m, "n": len(g), "unit": unit}
        for part in ("along", "across"):
            v = g[f"{part}_{unit}"].to_numpy(float)
            sd = float(v.std(ddof=1)) if len(v) > 1 else math.nan
            half = (
                float(sps.t.ppf(0.975, len(v) - 1) * sd / math.sqrt(len(v)))
                if len(v) > 1
                else math.nan
            )
            row[f"{part}_mean"] = float(v.mean())
            row[f"{part}_sd"] = sd
            row[f"{part}_ci95"] = half
            row[f"{part}_pct"] = float(g[f"{part}_pct"].mean())
        rows.append(row)
    return pd.DataFrame(rows, columns=OFFSET_SUMMARY_COLUMNS)


def icc_2_1(ratings: np.ndarray) -> tuple[float, float, float]:
    """ICC(2,1): two-way random effects, absolute agreement, single rater.

    Parameters
    ----------
    ratings : ndarray, shape (n_targets, k_raters)

    Returns
    -------
    icc, ci_low, ci_high : float
        The coefficient and its 95 % confidence interval (McGraw & Wong 1996,
        the F-based interval that pingouin also reports).

    References
    ----------
    .. [SF79] Shrout, P. E. & Fleiss, J. L. (1979). Intraclass correlations:
       uses in assessing rater reliability. Psychol. Bull. 86(2), 420-428.

    Examples
    --------
    >>> sf = np.array([[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8],
    ...                [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]], float)
    >>> round(icc_2_1(sf)[0], 2)  # Shrout & Fleiss 1979, Table 2: ICC(2,1) = 0.29
    0.29
    """
    x = np.asarray(ratings, dtype=float)
    n, k = x.shape
    if n < 2 or k < 2:
        return math.nan, math.nan, math.nan
    grand = x.mean()
    ss_rows = k * np.sum((x.mean(axis=1) - grand) ** 2)
    ss_cols = n * np.sum((x.mean(axis=0) - grand) ** 2)
    ss_tot = np.sum((x - grand) ** 2)
    ss_err = ss_tot - ss_rows - ss_cols
    msr = ss_rows / (n - 1)
    msc = ss_cols / (k - 1)
    mse = ss_err / ((n - 1) * (k - 1))
    denom = msr + (k - 1) * mse + k * (msc - mse) / n
    if denom <= 0:
        return math.nan, math.nan, math.nan
    icc = (msr - mse) / denom
    # confidence interval (McGraw & Wong 1996, case 2A)
    a = k * icc / (n * (1 - icc)) if icc < 1 else math.inf
    b = 1 + k * icc * (n - 1) / (n * (1 - icc)) if icc < 1 else math.inf
    fj = msc / mse if mse > 0 else math.inf
    if not (math.isfinite(a) and math.isfinite(fj)):
        return float(icc), math.nan, math.nan
    v_num = (a * fj + b) ** 2
    v_den = (a * fj) ** 2 / (k - 1) + b**2 / ((n - 1) * (k - 1))
    v = v_num / v_den if v_den > 0 else math.inf
    with np.errstate(all="ignore"):
        f_fwd = float(sps.f.ppf(0.975, n - 1, v))
        f_rev = float(sps.f.ppf(0.975, v, n - 1))
        den_lo = f_fwd * (k * msc + (k * n - k - n) * mse) + n * msr
        den_hi = k * msc + (k * n - k - n) * mse + n * f_rev * msr
        lo = n * (msr - f_fwd * mse) / den_lo if den_lo != 0 else math.nan
        hi = n * (f_rev * msr - mse) / den_hi if den_hi != 0 else math.nan
    return float(icc), float(lo), float(hi)


def length_agreement(detected: pd.DataFrame, manual: pd.DataFrame, *, unit: str) -> pd.DataFrame:
    """``length_agreement.csv``: per finger and segment (and ``all``).

    Parameters
    ----------
    detected, manual : pandas.DataFrame
        Long lengths with ``image, finger, segment, length`` (same unit), image
        keys already matched.
    unit : str
        ``mm`` or ``px``, written in the ``unit`` column.
    """
    m = detected.merge(manual, on=["image", "finger", "segment"], suffixes=("_detected", "_manual"))
    rows = []
    segs = ["J1", "J2", "J3", "J2_bone", "J3_bone", "MC"]
    groups = [(f, s) for f in FINGERS for s in segs] + [("all", s) for s in segs]
    for f, s in groups:
        g = m[m.segment == s] if f == "all" else m[(m.finger == f) & (m.segment == s)]
        if g.empty:
            continue
        d, r = g["length_detected"].to_numpy(float), g["length_manual"].to_numpy(float)
        diff = d - r
        bias = float(diff.mean())
        sd = float(diff.std(ddof=1)) if len(diff) > 1 else math.nan
        icc, lo, hi = icc_2_1(np.column_stack([d, r])) if len(d) > 1 else (math.nan,) * 3
        pr = (
            float(np.corrcoef(d, r)[0, 1])
            if len(d) > 2 and d.std() > 0 and r.std() > 0
            else math.nan
        )
        rows.append(
            {
                "finger": f,
                "segment": s,
                "n": len(g),
                "mean_detected": float(d.mean()),
                "mean_manual": float(r.mean()),
                "mae": float(np.abs(diff).mean()),
                "bias": bias,
                "sd_diff": sd,
                "loa_low": bias - 1.96 * sd,
                "loa_high": bias + 1.96 * sd,
                "icc": icc,
                "icc_low": lo,
                "icc_high": hi,
                "pearson_r": pr,
                "unit": unit,
            }
        )
    return pd.DataFrame(rows, columns=AGREEMENT_COLUMNS)
