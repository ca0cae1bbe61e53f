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


def overlay_text(m: Measurement) -> list[str]:
    """The overlay's header: the side, then a line per finger with its J values.

    A finger with warnings names their codes after its values (``check: ...``), so that
    a doubtful finger shows at a glance; one not measured points to ``issues.csv``.
    """
    lengths = m.lengths_table()
    lines = [f"side: {m.side or '?'}" + ("  (inverted)" if m.inverted else "")]
    for finger in FINGERS:
        g = lengths[lengths.finger == finger].set_index("segment")
        if g.empty:
            lines.append(f"{finger}: not measured (see issues.csv)")
            continue
        unit = "mm" if g["length_mm"].notna().any() else "px"
        col = "length_mm" if unit == "mm" else "length_px"
        vals = ", ".join(f"{s}={g.loc[s, col]:.1f}" for s in total_segments(finger) if s in g.index)
        codes = list(dict.fromkeys(i.code for i in m.issues if i.finger == finger))
        lines.append(f"{finger}: {vals} {unit}" + (f"  check: {', '.join(codes)}" if codes else ""))
    return lines


#: An axis is drawn this many of its digit's widths past its most proximal landmark.
AXIS_BEYOND = 0.3


def drawn_axis(points: np.ndarray, landmarks: list, width: float | None = None) -> np.ndarray:
    """The part of a digit's axis an overlay shows: up to just past its most proximal landmark.

    The axis is tracked on into the palm and the wrist beyond what was measured on it (to
    look for the metacarpal's base); drawn to its end, the axes of a small hand cross in
    the carpus and look like errors. It is cut :data:`AXIS_BEYOND` widths (`width`; default
    a twentieth of the axis' length) past the axis point nearest its most proximal
    landmark. Without landmarks the whole axis is drawn.

    Parameters
    ----------
    points : ndarray, shape (N, 2)
        (row, col) of the axis, distal first.
    landmarks : list of Landmark
        The digit's landmarks (x = column, y = row).

    Examples
    --------
    >>> from xrayjoints.measure import Landmark
    >>> axis = np.column_stack([np.arange(100.0), np.zeros(100)])
    >>> len(drawn_axis(axis, [Landmark("index", "MCP", 0.0, 40.0, 1.0)], width=10))
    44
    """
    pts = np.asarray(points, float)
    if not landmarks or len(pts) < 2:
        return pts
    at = np.array([[lm.y, lm.x] for lm in landmarks], float)
    nearest = np.argmin(((pts[None, :, :] - at[:, None, :]) ** 2).sum(axis=2), axis=1)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    w = width if width is not None else arc[-1] / 20
    stop = int(np.searchsorted(arc, arc[int(nearest.max())] + AXIS_BEYOND * w, side="right"))
    return pts[: max(stop, 2)]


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
    small = (
        cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        if scale < 1
        else img
    )
    canvas = cv2.cvtColor((small * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)
    font, fs, th = cv2.FONT_HERSHEY_SIMPLEX, 0.4, 1
    for axis in m.axes.values():
        mine = [lm for lm in m.landmarks if lm.finger == axis.finger]
        if axis.metacarpal is None:
            parts = [drawn_axis(axis.points, mine, axis.width)]
        else:
            # the metacarpal as it was followed to its base, from the MCP on
            cmc = [lm for lm in mine if lm.name == "CMC"]
            parts = [
                drawn_axis(axis.points, [lm for lm in mine if lm.name != "CMC"], 0.0),
                drawn_axis(axis.metacarpal, cmc, axis.width),
            ]
        for drawn in parts:
            pts = np.round(drawn[:, ::-1] * scale).astype(np.int32)
            cv2.polylines(canvas, [pts], False, _AXIS, 1, cv2.LINE_AA)
    for lm in m.landmarks:
        c = _COLOURS.get(lm.name, (255, 255, 255))
        x, y = round(lm.x * scale), round(lm.y * scale)
        cv2.circle(canvas, (x, y), 3, c, -1, cv2.LINE_AA)
        cv2.putText(canvas, lm.name, (x + 5, y + 3), font, fs, c, th, cv2.LINE_AA)
    y0 = 16
    for text in overlay_text(m):
        # a dark outline from the same thin glyphs shifted by a pixel (a thicker stroke would
        # advance each glyph further and smear the outline to the right)
        for dx, dy in ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, 1), (-1, 1), (1, -1)):
            cv2.putText(canvas, text, (8 + dx, y0 + dy), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        cv2.putText(canvas, text, (8, y0), font, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        y0 += 16
    ok, buf = cv2.imencode(".png", canvas)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 BGR image
        raise RuntimeError("could not encode the overlay")
    return buf.tobytes()


# --------------------------------------------------------------------------- comparison report
def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def bland_altman_png(pairs, segment: str, unit: str, path: Path) -> None:
    """Bland-Altman plot of one segment pooled over fingers.

    Parameters
    ----------
    pairs : pandas.DataFrame
        ``finger, length_detected, length_manual`` rows of that segment.
    """
    plt = _pyplot()
    d = pairs["length_detected"].to_numpy(float)
    r = pairs["length_manual"].to_numpy(float)
    mean, diff = (d + r) / 2, d - r
    bias = float(diff.mean())
    sd = float(diff.std(ddof=1)) if len(diff) > 1 else 0.0
    fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
    for finger in FINGERS:
        sel = pairs["finger"].to_numpy() == finger
        if sel.any():
            ax.scatter(mean[sel], diff[sel], s=16, label=finger, alpha=0.8)
    ax.axhline(bias, color="k", lw=1, label=f"bias {bias:+.2f}")
    for lim in (bias - 1.96 * sd, bias + 1.96 * sd):
        ax.axhline(lim, color="k", lw=0.8, ls="--")
    ax.set_xlabel(f"mean of detected and manual {segment} ({unit})")
    ax.set_ylabel(f"detected - manual ({unit})")
    ax.set_title(f"Bland-Altman, {segment} (n = {len(d)}; limits bias ± 1.96 SD)")
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def error_boxplot_png(errors, unit: str, path: Path) -> None:
    """Box plot of the landmark error by landmark type."""
    plt = _pyplot()
    col = f"error_{unit}"
    order = [
        lm for lm in ("MCP", "PIP", "DIP", "IP", "TUFT", "TIP", "CMC") if lm in set(errors.landmark)
    ]
    data = [errors.loc[errors.landmark == lm, col].dropna().to_numpy() for lm in order]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=110)
    if order:
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(order) + 1), order)
    ax.set_ylabel(f"landmark error ({unit})")
    ax.set_title("Detected vs manual landmarks")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _f(value: float, digits: int = 2) -> str:
    """A number for a Markdown table; a dash where there is none."""
    return "–" if value != value else f"{value:.{digits}f}"


def _pm(mean: float, half: float) -> str:
    """A signed mean and the half width of its interval (none with a single value)."""
    if mean != mean:
        return "–"
    return f"{mean:+.2f}" if half != half else f"{mean:+.2f} ± {half:.2f}"


def summary_markdown(
    summary,
    agreement,
    *,
    n_images: int,
    notes: list[str],
    without_cmc: dict | None = None,
    offsets=None,
) -> str:
    """``summary.md``: the headline figures of a comparison.

    `without_cmc` (the pooled figures of every landmark but CMC, see
    :func:`xrayjoints.compare.error_stats`) adds a line for the landmarks the paper's
    lengths need: CMC is optional and rougher, and pools into the figures above.
    `offsets` (:func:`xrayjoints.compare.offset_summary`) adds a table of the mean
    offsets in the digits' frames, per landmark, pooled over fingers.
    """
    lines = ["# xrayjoints comparison", "", f"Images compared: {n_images}", ""]
    if not summary.empty:
        pooled = summary[(summary.finger == "all") & (summary.landmark == "all")]
        mm = summary["mean_mm"].notna().any()
        u = "mm" if mm else "px"
        if not pooled.empty:
            p = pooled.iloc[0]
            lines += [
                "## Landmarks",
                "",
                f"- matched {int(p.n)}, missing (manual only) {int(p.missing)}, "
                f"extra (detected only) {int(p.extra)}",
                f"- error: mean {p[f'mean_{u}']:.2f} {u}, median {p[f'median_{u}']:.2f} {u}, "
                f"95th percentile {p[f'p95_{u}']:.2f} {u}",
            ]
            if mm:
                lines.append(
                    f"- within 2 / 2.5 / 3 / 4 / 10 mm: {100 * p.sdr_2mm:.1f} / "
                    f"{100 * p.sdr_2_5mm:.1f} / {100 * p.sdr_3mm:.1f} / "
                    f"{100 * p.sdr_4mm:.1f} / {100 * p.sdr_10mm:.1f} %"
                )
            if without_cmc and without_cmc.get("n"):
                w = without_cmc
                line = (
                    f"- without CMC (optional, rougher): {int(w['n'])} matched, error mean "
                    f"{w[f'mean_{u}']:.2f} {u}, median {w[f'median_{u}']:.2f} {u}"
                )
                if mm:
                    line += (
                        f", within 2 / 4 mm {100 * w['sdr_2mm']:.1f} / {100 * w['sdr_4mm']:.1f} %"
                    )
                lines.append(line)
            lines += [
                "",
                f"| landmark | n | missing | mean ({u}) | median ({u}) | p95 ({u}) |"
                + (" ≤2 mm |" if mm else ""),
                "|---|---|---|---|---|---|" + ("---|" if mm else ""),
            ]
            for r in summary[(summary.finger == "all") & (summary.landmark != "all")].itertuples():
                row = (
                    f"| {r.landmark} | {r.n} | {r.missing} | {_f(getattr(r, f'mean_{u}'))} | "
                    f"{_f(getattr(r, f'median_{u}'))} | {_f(getattr(r, f'p95_{u}'))} |"
                )
                if mm:
                    row += f" {_f(100 * r.sdr_2mm, 1)} % |"
                lines.append(row)
            lines.append("")
    if offsets is not None and not offsets.empty:
        pooled = offsets[offsets.finger == "all"]
        u = str(pooled.unit.iloc[0]) if len(pooled) else "px"
        lines += [
            "## Where the detections lie (detected − manual, in each digit's frame)",
            "",
            "Mean offset along the digit (+ distal) and across it (+ radial, towards the "
            "thumb), ± the half width of its 95 % interval. An interval that leaves out 0 is "
            "a systematic offset, not scatter: often a convention (a joint marked on one of "
            "its bone ends instead of in the middle of its space).",
            "",
            f"| landmark | n | along ({u}) | across ({u}) | along (% of length) | systematic |",
            "|---|---|---|---|---|---|",
        ]
        for r in pooled.itertuples():
            along_sys = bool(abs(r.along_mean) > r.along_ci95)
            across_sys = bool(abs(r.across_mean) > r.across_ci95)
            which = [w for w, b in (("along", along_sys), ("across", across_sys)) if b]
            lines.append(
                f"| {r.landmark} | {r.n} | {_pm(r.along_mean, r.along_ci95)} | "
                f"{_pm(r.across_mean, r.across_ci95)} | {_pm(r.along_pct, float('nan'))} | "
                f"{', '.join(which) or 'no'} |"
            )
        lines.append("")
    if agreement is not None and not agreement.empty:
        lines += [
            "## Segment lengths (pooled over fingers)",
            "",
            "| segment | n | bias | 95 % limits | MAE | ICC(2,1) [95 % CI] | r | unit |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in agreement[agreement.finger == "all"].itertuples():
            lines.append(
                f"| {r.segment} | {r.n} | {r.bias:+.2f} | {r.loa_low:+.2f} to {r.loa_high:+.2f} | "
                f"{r.mae:.2f} | {r.icc:.3f} [{r.icc_low:.3f}, {r.icc_high:.3f}] | "
                f"{r.pearson_r:.3f} | {r.unit} |"
            )
        lines.append("")
    if notes:
        lines += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    return "\n".join(lines)
