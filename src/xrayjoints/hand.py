"""Finding the hand: a working copy at reduced resolution and the digits' foreground mask.

A global threshold fails on scanned films (film borders, collimation, light
leaks and lead markers are as bright as the hand or brighter). The digits
are instead found by their shape: a white top-hat with a disk about twice a
finger's width removes everything wider than a finger (the film, its
borders, the background gradient, the palm) and keeps the fingers, whose
soft tissue then stands clearly above a flat, near-zero background. An
opening removes what is thinner than a finger (film edges, letter strokes).

The result is a mask of the digits and the narrow bones, at a working
resolution whose long side is about 512 pixels.

The disk and the threshold's statistics are the image's, so a film that does
not fill the image is found first: one turned inside the image on a flat
surround (:func:`film_tilt`), to be turned upright, and one inside flat margins
(:func:`film_inside`), to be cut out; ``measure`` reads that film as if it filled
the image.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage as ndi
from skimage.filters import threshold_otsu

__all__ = [
    "HandMask",
    "border_band",
    "border_strips",
    "corner_blobs",
    "digit_mask",
    "film_corners",
    "film_inside",
    "film_region",
    "film_tilt",
    "line_strips",
    "straight_edges",
    "to_work",
]

#: Long side of the working image, pixels.
WORK_LONG_SIDE = 512
#: Offset of the log scale of :func:`digit_mask` (pixel values are 0..1).
LOG_OFFSET = 0.02


@dataclass
class HandMask:
    """The digits' mask at working resolution.

    Attributes
    ----------
    scale : float
        Working pixels per full-resolution pixel.
    work : ndarray of float32, shape (m, n)
        Working copy of the image (bone bright).
    tophat : ndarray of float32, shape (m, n)
        White top-hat of `work`: structures narrower than a finger.
    mask : ndarray of bool, shape (m, n)
        Digits (soft tissue and narrow bones).
    threshold : float
        Top-hat level that separates soft tissue from background.
    given : bool
        Whether that level was given by the caller (not from the image's statistics).
    corners : ndarray of float, shape (4, 2), or None
        (row, col) of the corners of a film that lies inside the image on a darker
        surround (:func:`film_corners`); None when no such film was seen.
    """

    scale: float
    work: npt.NDArray[np.float32]
    tophat: npt.NDArray[np.float32]
    mask: npt.NDArray[np.bool_]
    threshold: float
    given: bool = False
    corners: npt.NDArray[np.float64] | None = None


def to_work(
    pixels: npt.NDArray[np.floating], long_side: int = WORK_LONG_SIDE
) -> tuple[npt.NDArray[np.float32], float]:
    """Downscale an image (area averaging) so that its long side is `long_side` pixels.

    Returns
    -------
    work : ndarray of float32
    scale : float
        Working pixels per input pixel (<= 1).
    """
    scale = min(1.0, long_side / max(pixels.shape))
    img = np.asarray(pixels, dtype=np.float32)
    if scale >= 1.0:
        return img, scale
    h, w = img.shape[:2]
    size = (round(w * scale), round(h * scale))  # (what one resize by `scale` gives)
    # OpenCV's area averaging by a whole factor is many times faster than by a fraction:
    # shrink the image by the largest whole factor that leaves it at least twice the working
    # size first, then by the rest. The working pixels keep their places to within a third of
    # a working pixel (up to 1.8 input pixels on ramps of random sizes, against 0.1 for one
    # resize).
    k = int(1.0 / (2.0 * scale))
    if k >= 2:
        img = cv2.resize(
            img[: h // k * k, : w // k * k], (w // k, h // k), interpolation=cv2.INTER_AREA
        )
    rest = scale * max(k, 1)
    img = cv2.resize(img, None, fx=rest, fy=rest, interpolation=cv2.INTER_AREA)
    img = img[: size[1], : size[0]]
    if img.shape[:2] != size[::-1]:  # (a whole factor left out the last rows or columns)
        dh, dw = size[1] - img.shape[0], size[0] - img.shape[1]
        img = cv2.copyMakeBorder(img, 0, dh, 0, dw, cv2.BORDER_REPLICATE)
    return img, scale


def border_band(shape: tuple[int, ...]) -> int:
    """Width of the band along the image border that the digits' mask leaves empty."""
    return max(2, round(0.015 * max(shape)))


def components(
    mask: npt.NDArray[np.bool_] | npt.NDArray[np.uint8],
    connectivity: int = 8,
    *,
    boxes: bool = False,
) -> tuple[int, npt.NDArray[np.int32], npt.NDArray[np.int32]]:
    """The connected parts of a mask, with their areas (and boxes), in OpenCV's layout.

    What ``cv2.connectedComponentsWithStats`` returns, without the centroids, in
    about half its time: its statistics cost more than the labelling itself.

    Parameters
    ----------
    mask : ndarray of bool or uint8, shape (M, N)
    connectivity : {4, 8}, optional
    boxes : bool, optional
        Fill in the parts' bounding boxes too.

    Returns
    -------
    n : int
        Number of labels, the background (label 0) included.
    labels : ndarray of int32, shape (M, N)
        OpenCV's labels (``cv2.connectedComponents``).
    stats : ndarray of int32, shape (n, 5)
        Rows indexed by label, columns ``cv2.CC_STAT_LEFT``, ``TOP``, ``WIDTH``,
        ``HEIGHT`` and ``AREA``. The box columns are -1 without `boxes`, and for
        the background always.
    """
    n, labels = cv2.connectedComponents(mask.astype(np.uint8), connectivity=connectivity)
    stats = np.full((n, 5), -1, np.int32)
    stats[:, cv2.CC_STAT_AREA] = np.bincount(labels.ravel(), minlength=n)
    if boxes:
        for i, box in enumerate(ndi.find_objects(labels), start=1):
            if box is not None:
                rows, cols = box
                stats[i, :4] = (
                    cols.start,
                    rows.start,
                    cols.stop - cols.start,
                    rows.stop - rows.start,
                )
    return n, labels, stats


def _border(a: np.ndarray) -> np.ndarray:
    """The values along an image's four edges (corners twice)."""
    return np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])


def _inside_surround(
    ground: npt.NDArray[np.bool_], least: float
) -> tuple[npt.NDArray[np.bool_], int] | None:
    """What a surround leaves: the largest part of the image not in it, and its area.

    The surround is the part of `ground` (pixels at the surround's level) connected to the
    image's border; None when it covers less than `least` of the image, or leaves nothing.
    """
    _n, lab = cv2.connectedComponents(ground.astype(np.uint8), connectivity=4)
    touching = np.unique(_border(lab))
    surround = np.isin(lab, touching[touching > 0])
    if surround.mean() < least:
        return None
    n_lab, lab, stats = components(~surround, connectivity=4)
    if n_lab < 2:
        return None
    big = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return lab == big, int(stats[big, cv2.CC_STAT_AREA])


def film_region(work: npt.NDArray[np.floating]) -> npt.NDArray[np.bool_] | None:
    """The film, when it lies inside the image on a darker surround (a scanned film).

    The surround is what is connected to the image's border and about as dark
    as the border itself. When what is left is one nearly convex shape (a
    film's rectangle, not the outline of a hand on a dark ground), that
    shape's convex hull is the film.

    Returns
    -------
    ndarray of bool or None
        The film (True inside), or None when no surround is seen.
    """
    v = cv2.GaussianBlur(np.asarray(work, np.float32), (0, 0), max(0.5, 0.004 * max(work.shape)))
    ground = float(np.median(_border(v)))
    top = _percentile(v, 99)
    if top - ground < 1e-3:
        return None
    found = _inside_surround(v < ground + 0.12 * (top - ground), 0.03)
    if found is None:
        return None
    part, area = found
    hull = cv2.convexHull(_outline_points(part))
    film = np.zeros(work.shape, np.uint8)
    cv2.fillPoly(film, [hull], 1)
    if float(area) / max(float(film.sum()), 1.0) < FILM_SOLIDITY:
        return None  # a hand's outline on the ground, not a film's edge
    return film.astype(bool)


#: Samples on the long side of the grid :func:`film_inside` reads the image's margins on.
MARGIN_SAMPLES = 512
#: A margin's line is uniform when all but this share of its samples (or one) lie within the
#: margin's tolerance of its level (a speck of dust, a scratch) ...
MARGIN_OUTLIERS = 0.02
#: ... a tolerance of this many times the 98th percentile of the outermost two lines' deviation
#: from their median (the margin's noise, quantisation steps and all) ...
MARGIN_NOISE = 1.5
#: ... or this many noise sigmas (from the deviations' median), whichever is more ...
MARGIN_SIGMAS = 4.0
#: ... at least this (two 8-bit steps: a constant pad) and at most :data:`MARGIN_FLAT` (a side
#: whose outermost lines vary more has no margin: it is the film itself).
MARGIN_FLOOR = 2.0 / 255.0
MARGIN_FLAT = 0.03
#: The film begins with a step: on one of the three lines just inside the margin, the median
#: sample lies this many tolerances or more from the margin's level.
MARGIN_STEP = 2.0
#: A margin is at most this share of the image's side.
MARGIN_REACH = 0.35


def _grid(pixels: npt.NDArray[np.floating]) -> tuple[int, npt.NDArray[np.float32]]:
    """The grid the margins and a turned film's surround are sought on: stride and samples.

    Every stride-th pixel each way, about :data:`MARGIN_SAMPLES` on the long side.
    """
    s = max(1, max(pixels.shape) // MARGIN_SAMPLES)
    return s, np.ascontiguousarray(pixels[::s, ::s], np.float32)


def _sides(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`a`'s lines from each side in.

    Rows from the top, from the bottom; columns from the left, from the right.
    """
    return a, a[::-1], a.T, a.T[::-1]


def _noise_tolerance(dev: npt.NDArray[np.floating]) -> float:
    """A flat surround's tolerance: :data:`MARGIN_SIGMAS` noise sigmas, at least the floor.

    The sigma is that of the deviations from the surround's level (their median, as a MAD);
    the floor is :data:`MARGIN_FLOOR`.
    """
    return max(MARGIN_SIGMAS * 1.4826 * float(np.median(dev)), MARGIN_FLOOR)


def _uniform(line: npt.NDArray[np.floating], level: float, tol: float) -> bool:
    """Whether a line lies at a margin's `level`, to within `tol` (:data:`MARGIN_OUTLIERS`)."""
    out = np.count_nonzero(np.abs(np.asarray(line, np.float32) - level) > tol)
    return out <= max(1, MARGIN_OUTLIERS * line.size)


def _margin_lines(
    a: npt.NDArray[np.floating],
) -> tuple[list[int], list[float], list[float]]:
    """Each side's uniform margin: its line count, level and tolerance (top, bottom, left, right).

    The lines from the side in that are at the level of the outermost two and as
    flat (:data:`MARGIN_OUTLIERS`, :data:`MARGIN_NOISE`); a side whose outermost
    lines are not flat (:data:`MARGIN_FLAT`) has none (a count of 0).
    """
    cuts = [0, 0, 0, 0]
    levels = [0.0] * 4
    tols = [0.0] * 4
    for side, lines in enumerate(_sides(a)):
        level = float(np.median(lines[:2]))
        dev = np.abs(lines[:2] - level)
        tol = max(MARGIN_NOISE * float(np.percentile(dev, 98)), _noise_tolerance(dev))
        if tol > MARGIN_FLAT:
            continue
        k, reach = 0, int(MARGIN_REACH * lines.shape[0])
        while k < reach and _uniform(lines[k], level, tol):
            k += 1
        if 0 < k < reach:
            cuts[side], levels[side], tols[side] = k, level, tol
    return cuts, levels, tols


def film_inside(pixels: npt.NDArray[np.floating]) -> tuple[int, int, int, int] | None:
    """The film inside uniform margins: a film smaller than the image, padded or scanned.

    From each side of the image, the lines (rows or columns) at the level of the
    outermost ones and as flat are a margin when the lines just inside it step
    clearly away from that level (:data:`MARGIN_STEP`): the film's edge. A margin
    on any level is found (black padding, a scanner's bright bed, a surround at
    the film's own grey), and the film within it is then measured as if it
    filled the image; the film's own flat background, which runs on into the
    hand without a step, is not a margin. What is left is searched again (a pad
    round a scanned film's surround), up to three times.

    The lines are read on a grid of about :data:`MARGIN_SAMPLES` samples on the
    long side, and each edge is then found to the pixel at full resolution.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)

    Returns
    -------
    (top, bottom, left, right) or None
        The film's rows ``top:bottom`` and columns ``left:right``, in pixels;
        None when no side has a margin.

    Examples
    --------
    >>> film = np.random.default_rng(0).uniform(0.3, 0.9, (60, 40))
    >>> padded = np.zeros((100, 90))
    >>> padded[10:70, 30:70] = film
    >>> film_inside(padded)
    (10, 70, 30, 70)
    """
    h, w = pixels.shape
    s, sub = _grid(pixels)
    n_r, n_c = sub.shape
    box = [0, n_r, 0, n_c]  # (top, bottom, left, right), grid lines
    level = [0.0] * 4  # (of the margin each side's edge was found on)
    tol = [0.0] * 4
    for _round in range(3):
        t, b, lf, rt = box
        a = sub[t:b, lf:rt]
        if min(a.shape) < 8:
            break  # (what is left is no film; the caller judges the box)
        cuts, levels, tols = _margin_lines(a)
        # the step, on the span between the other sides' margins
        keep = [0, 0, 0, 0]
        for side, lines in enumerate(_sides(a)):
            k = cuts[side]
            if not k:
                continue
            lo, hi = (
                (cuts[2], a.shape[1] - cuts[3]) if side < 2 else (cuts[0], a.shape[0] - cuts[1])
            )
            inside = lines[k : k + 3, lo:hi]
            step = np.median(np.abs(inside - levels[side]), axis=1)
            if inside.size and float(step.max()) >= MARGIN_STEP * tols[side]:
                keep[side] = k
                level[side], tol[side] = levels[side], tols[side]
        if not any(keep):
            break
        box = [t + keep[0], b - keep[1], lf + keep[2], rt - keep[3]]
    t, b, lf, rt = box
    if (t, b, lf, rt) == (0, n_r, 0, n_c):
        return None
    # each edge to the pixel: between the margin's last grid line and the film's first
    rows = slice(t * s, (b - 1) * s + 1)
    cols = slice(lf * s, (rt - 1) * s + 1)

    def edge(g: int, far: bool, side: int, line: Callable[[int], np.ndarray]) -> int:
        # the film's first pixel line after the margin's `g` grid lines (from the far side:
        # the line after the film's last)
        span = range(g * s - 1, (g - 1) * s, -1) if far else range((g - 1) * s + 1, g * s)
        at = next(
            (i for i in span if not _uniform(line(i), level[side], tol[side])),
            (g - 1) * s if far else g * s,
        )
        return at + 1 if far else at

    top = edge(t, False, 0, lambda i: pixels[i, cols]) if t else 0
    bottom = edge(b, True, 1, lambda i: pixels[i, cols]) if b < n_r else h
    left = edge(lf, False, 2, lambda i: pixels[rows, i]) if lf else 0
    right = edge(rt, True, 3, lambda i: pixels[rows, i]) if rt < n_c else w
    return top, bottom, left, right


#: A film turned by less than this (degrees) is left as it is (a scan a little askew, the
#: digits' mask is not thrown by it).
TILT_MIN = 3.0
#: A turned film is a rectangle: its region's convex hull fills at least this share of its least
#: enclosing rectangle (the film's own dark ground may join the surround in places).
TILT_FILL = 0.9


def _outline_points(mask: npt.NDArray[np.bool_]) -> np.ndarray:
    """The pixels on the outer outlines of a mask's parts, as ``cv2.findNonZero`` gives points.

    Their convex hull, and so their smallest enclosing rectangle (to float32 rounding), is
    that of all the mask's pixels (every other pixel lies inside an outline), from a few
    thousand points instead of a film's hundreds of thousands.

    Examples
    --------
    >>> m = np.zeros((40, 50), bool)
    >>> m[5:30, 10:45] = True
    >>> m[12:20, 20:30] = False  # a hole: inside the outline all the same
    >>> cv2.minAreaRect(_outline_points(m)) == cv2.minAreaRect(cv2.findNonZero(m.astype(np.uint8)))
    True
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    return np.concatenate(contours) if contours else np.zeros((0, 1, 2), np.int32)


def film_tilt(
    pixels: npt.NDArray[np.floating],
) -> tuple[tuple[float, float], tuple[float, float], float] | None:
    """A film turned inside the image on a flat surround: its rectangle, to be turned upright.

    A film scanned askew on a flat bed, or an image turned by software onto a
    constant fill, shows its own edges inside the image, at an angle: a band
    along them, or the film's bright corner, is then narrower than the
    top-hat's disk and passes for a digit. The surround is what is connected to
    the image's border at the border's level, to within its noise (as for
    :func:`film_inside`'s margins); the film is the largest part left, when its
    convex hull fills :data:`TILT_FILL` of its least enclosing rectangle
    (``cv2.minAreaRect``) and that rectangle is turned by :data:`TILT_MIN`
    degrees or more. Read on a grid of about :data:`MARGIN_SAMPLES` samples on
    the long side.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)

    Returns
    -------
    ((cx, cy), (width, height), angle) or None
        The film's centre and size in pixels (x = column), and the angle in
        degrees (-45 to 45) by which ``cv2.getRotationMatrix2D`` turns it upright;
        None when no turned film is seen.

    Examples
    --------
    >>> import cv2
    >>> film = np.random.default_rng(0).uniform(0.3, 0.9, (300, 200)).astype(np.float32)
    >>> turn = cv2.getRotationMatrix2D((100, 150), 12, 1.0)
    >>> turn[:, 2] += (100, 100)
    >>> img = cv2.warpAffine(film, turn, (400, 500), borderValue=0.0)
    >>> (cx, cy), (w, h), angle = film_tilt(img)
    >>> round(angle), round(w / 10), round(h / 10)
    (-12, 20, 30)
    """
    s, sub = _grid(pixels)
    edge = _border(sub)
    level = float(np.median(edge))
    dev = np.abs(edge - level)
    tol = _noise_tolerance(dev)
    if tol > MARGIN_FLAT or np.mean(dev <= tol) < 0.6:
        return None  # (no flat surround along most of the border)
    found = _inside_surround(np.abs(sub - level) <= tol, 0.02)
    if found is None:
        return None
    pts = _outline_points(found[0])
    (cx, cy), (rw, rh), angle = cv2.minAreaRect(pts)
    if cv2.contourArea(cv2.convexHull(pts)) < TILT_FILL * rw * rh:
        return None  # (not a rectangle: a hand's outline, a film cut by the image's edge)
    # (OpenCV's angle convention varies with the version: bring it to -45..45)
    while angle > 45:
        angle, rw, rh = angle - 90, rh, rw
    while angle <= -45:
        angle, rw, rh = angle + 90, rh, rw
    if abs(angle) < TILT_MIN:
        return None
    return (cx * s, cy * s), (rw * s, rh * s), float(angle)


def film_corners(film: npt.NDArray[np.bool_]) -> npt.NDArray[np.float64] | None:
    """The four corners, (row, col), of a film's outline (:func:`film_region`).

    The outline simplified to within 2 % of its length (``cv2.approxPolyDP``);
    None unless that leaves a quadrilateral (a film cut off by the image's edge
    mostly leaves more corners, a shape that is no rectangle other numbers).
    """
    contours, _ = cv2.findContours(
        film.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE
    )
    if not contours:
        return None
    outline = max(contours, key=cv2.contourArea)
    poly = cv2.approxPolyDP(outline, 0.02 * cv2.arcLength(outline, True), True)
    if len(poly) != 4:
        return None
    return poly[:, 0, ::-1].astype(float)


#: A film's corner blobs: mask components within this share of the working image's long side of
#: a film's corner ...
CORNER_REACH = 0.08
#: ... and smaller than this share of the mask's largest component.
CORNER_BLOB = 0.1


def corner_blobs(
    mask: npt.NDArray[np.bool_], corners: npt.NDArray[np.floating]
) -> npt.NDArray[np.bool_]:
    """The small parts of a mask at a film's corners.

    Where a film's frame turns a corner inside the image (a film scanned askew,
    or small on a large detector), its two edges leave a bright triangle as
    narrow as a finger: a "fingertip" for the tip finder, though no straight
    edge (:func:`line_strips`) is left of it. What comes within
    :data:`CORNER_REACH` of a corner and is smaller than :data:`CORNER_BLOB` of
    the mask's largest part goes; a finger that reaches the corner stays with
    its hand.
    """
    out = np.zeros(mask.shape, bool)
    n_lab, lab, stats = components(mask)
    if n_lab < 3:
        return out
    near = np.zeros(mask.shape, np.uint8)
    reach = max(1, round(CORNER_REACH * max(mask.shape)))
    for r, c in np.round(np.asarray(corners)).astype(int):
        cv2.circle(near, (int(c), int(r)), reach, 1, -1)
    areas = stats[:, cv2.CC_STAT_AREA]
    touched = np.unique(lab[(near > 0) & mask])
    small = touched[(touched > 0) & (areas[touched] < CORNER_BLOB * areas[1:].max())]
    if len(small):
        out = np.isin(lab, small)
    return out


#: A strip along one side of the image (a film or collimation edge, a little tilted) is at most
#: this share of the long side deep, from the border band in ...
STRIP_DEPTH = 0.07
#: ... and runs along the side for at least this share of the long side (digits crossing it
#: included): far longer than any digit is wide.
STRIP_LENGTH = 0.2


def border_strips(mask: npt.NDArray[np.bool_], band: int) -> npt.NDArray[np.bool_]:
    """The parts of a mask that run along an image side from its border band: film edges.

    Along each side, every column (row, for the left and right sides) of the
    mask is followed in from the border band. It is *thin* where the mask
    there stops within :data:`STRIP_DEPTH` of the long side, *thick* where it
    goes on (a digit that crosses the border or touches the strip) and
    *empty* where the band's edge is background. A stretch of columns that are
    not empty, with thin columns :data:`STRIP_LENGTH` of the long side long or
    more, is a strip: its thin columns go, and in its thick ones the strip's
    depth interpolated from the thin columns beside them, so that a digit
    touching a film edge comes apart from it. A digit beside the border, with
    background between, is never part of a strip.

    Parameters
    ----------
    mask : ndarray of bool, shape (m, n)
    band : int
        Width of the border band (:func:`border_band`), which the mask leaves empty.

    Returns
    -------
    ndarray of bool, shape (m, n)
        The strips' pixels.
    """
    n = max(mask.shape)
    depth = max(2, round(STRIP_DEPTH * n))
    length = STRIP_LENGTH * n
    out = np.zeros(mask.shape, bool)
    for view, hit in (
        (mask, out),
        (mask[::-1], out[::-1]),
        (mask.T, out.T),
        (mask.T[::-1], out.T[::-1]),
    ):
        reach = _strip_reach(view[band : band + depth + 1], length)
        rows = np.arange(depth + 1)[:, None]
        hit[band : band + depth + 1] |= rows < np.ceil(reach)[None, :]
    return out


def _strip_reach(
    zone: npt.NDArray[np.bool_], length: float, line_depth: float | None = None
) -> npt.NDArray[np.float64]:
    """How deep a strip reaches in from an edge, along the edge (0: no strip there).

    Parameters
    ----------
    zone : ndarray of bool, shape (depth + 1, k)
        The mask in from the edge: row 0 on the edge, one column per position along it.
    length : float
        The least number of thin columns in a stretch that makes it a strip, those of a digit
        beside it not counted: a thin column more than 2 pixels (and a tenth) deeper than the
        line fitted to the thin columns' depths is a digit's.
    line_depth : float, optional
        The strip is a straight line (a film's edge, a ruler) whose depth is at most
        this, in the median (a wider straight strip is a digit). A column that far off
        the line on either side is then a digit beside the strip, where the strip
        reaches as deep as the line.

    Returns
    -------
    ndarray of float, shape (k,)
        Rows ``v < ceil(reach)`` of each column belong to a strip.
    """
    depth = zone.shape[0] - 1
    # how far each column's mask runs in from the edge (depth + 1: further)
    run = np.where(zone.all(axis=0), depth + 1, np.argmin(zone, axis=0))
    filled = run > 0
    thin = filled & (run <= depth)
    reach = np.zeros(zone.shape[1])
    edges = np.flatnonzero(np.diff(np.r_[0, filled.astype(np.int8), 0]))
    for lo, hi in zip(edges[::2], edges[1::2], strict=True):
        cols = np.arange(lo, hi)
        k = cols[thin[lo:hi]]
        if len(k) < length:
            continue
        # the strip's inner side is about a line (a film's edge, a little tilted): thin columns
        # far off the line fitted to the thin ones are a digit's (the fit is refined once
        # without them). Where a digit's rounded tip touches the strip, its outline makes thin
        # columns too, their runs rising steeply to the full depth: taken for the strip, they
        # and the digit beyond them would be cut to that depth (DHA 3231 turned a quarter
        # lost its thumb's tip so)
        for _ in range(2):
            fit = np.polyval(np.polyfit(k, run[k], 1), cols)
            off = run[lo:hi] - fit
            if line_depth is None:  # (along the border only a digit deeper than the strip is)
                off = np.maximum(off, 0.0)
            k = cols[thin[lo:hi] & (np.abs(off) <= 2.0 + 0.1 * fit)]
            if len(k) < length:
                break
        if len(k) < length:
            continue
        if line_depth is not None:
            # a straight strip: a digit beside it is cut along the line
            if np.median(run[k]) > line_depth:
                continue
            reach[lo:hi] = np.where(np.isin(cols, k), run[lo:hi], np.maximum(fit, 0) + 1)
            continue
        reach[lo:hi] = np.where(np.isin(cols, k), run[lo:hi], np.interp(cols, k, run[k]) + 1)
    return reach


#: A straight stretch of the mask's outline this share of the long side long or longer, off the
#: border band, is the edge of a film (scanned askew, or small on a larger detector) or of a
#: ruler: no digit's outline runs that straight that far.
LINE_LENGTH = 0.4
#: Such an edge's strip is a line at most this share of the long side deep (in the median);
#: a digit is wider.
LINE_DEPTH = 0.025
#: The outline is simplified to within this many pixels (or this many 500ths of the long side)
#: in the search for straight edges: a slightly tilted line's outline steps by a pixel.
LINE_TOLERANCE = 1.0
#: The strip is followed this share of the long side on beyond the straight stretch's ends.
LINE_REACH = 0.4


def straight_edges(
    mask: npt.NDArray[np.bool_], band: int
) -> list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """The long straight stretches of a mask's outline, away from the image's border band.

    The outline of each component is simplified (Douglas-Peucker, OpenCV's
    ``approxPolyDP``, to within :data:`LINE_TOLERANCE` pixels); a side of the
    simplified outline :data:`LINE_LENGTH` of the long side long or longer is a
    straight edge, unless it runs along the inner edge of the border band (a
    component that the band cuts). The edge's ends lie on the line fitted (least squares)
    to the outline's points between them.

    Parameters
    ----------
    mask : ndarray of bool, shape (m, n)
    band : int
        Width of the border band (:func:`border_band`).

    Returns
    -------
    list of (ndarray, ndarray)
        Each edge's two ends, (x, y) in pixels.
    """
    h, w = mask.shape
    n = max(h, w)
    need = LINE_LENGTH * n
    eps = max(LINE_TOLERANCE, 0.002 * LINE_TOLERANCE * n)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    out = []
    for c in contours:
        if cv2.arcLength(c, True) < 2 * need:  # (not its point count: a diagonal has fewer)
            continue
        pts = c[:, 0, :].astype(float)
        poly = cv2.approxPolyDP(c, eps, closed=True)[:, 0, :].astype(float)
        for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
            size = float(np.hypot(*(b - a)))
            if size < need:
                continue
            on_band = False
            for i, lines in ((0, (band, w - band - 1)), (1, (band, h - band - 1))):
                on_band |= any(abs(a[i] - e) <= 1.5 and abs(b[i] - e) <= 1.5 for e in lines)
            if on_band:
                continue
            # the edge's line fitted to the outline's points along it (least squares): its
            # direction holds to a fraction of a pixel along the edge and beyond it
            t = (b - a) / size
            along = (pts - a) @ t
            off = np.abs((pts - a) @ np.array([-t[1], t[0]]))
            run = pts[(along >= 0) & (along <= size) & (off <= eps + 0.5)]
            vx, vy, x0, y0 = cv2.fitLine(run.astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01)[:, 0]
            d, p0 = np.array([vx, vy], float), np.array([x0, y0], float)
            out.append((p0 + np.dot(a - p0, d) * d, p0 + np.dot(b - p0, d) * d))
    return out


def line_strips(mask: npt.NDArray[np.bool_], band: int) -> npt.NDArray[np.bool_]:
    """The parts of a mask that run along a long straight edge of its own: film edges, rulers.

    :func:`border_strips` for the straight edges (:func:`straight_edges`) that
    do not lie along the image's border: a film scanned askew, or lying small on
    a larger detector, whose edge joins the digits that touch it. Along each
    edge, and on for :data:`LINE_REACH` of the long side beyond its ends, the
    mask is followed in from the edge, across it. A stretch with
    :data:`STRIP_LENGTH` of the long side of columns where it stops within
    :data:`STRIP_DEPTH` is a strip when it is a line: at most :data:`LINE_DEPTH`
    deep in the median, its inner side straight (a line fitted to those
    columns). Where a digit touches the line from the inside, the line's
    fitted depth is cut off it; a digit across the line's course beyond the
    edge is left whole.

    Parameters
    ----------
    mask : ndarray of bool, shape (m, n)
    band : int
        Width of the border band (:func:`border_band`).

    Returns
    -------
    ndarray of bool, shape (m, n)
        The strips' pixels.
    """
    h, w = mask.shape
    n = max(h, w)
    depth = max(2, round(STRIP_DEPTH * n))
    lead = 2  # the outline lies within a pixel or two of the simplified edge
    out = np.zeros(mask.shape, bool)
    ext = round(LINE_REACH * n)
    for a0, b in straight_edges(mask, band):
        t = (b - a0) / float(np.hypot(*(b - a0)))
        # (on beyond both ends too: the outline's straight stretch stops where a digit
        # touches the line, the line itself need not)
        a = a0 - ext * t
        size = float(np.hypot(*(b - a0))) + 2 * ext
        u = np.arange(int(size) + 1, dtype=float)
        for nrm in (np.array([-t[1], t[0]]), np.array([t[1], -t[0]])):
            v = np.arange(-lead, depth + lead + 1, dtype=float)
            x = np.rint(a[0] + u[None, :] * t[0] + v[:, None] * nrm[0]).astype(int)
            y = np.rint(a[1] + u[None, :] * t[1] + v[:, None] * nrm[1]).astype(int)
            inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
            zone = np.zeros(x.shape, bool)
            zone[inside] = mask[y[inside], x[inside]]
            # each column starts where the mask begins, near the edge (on this side of it:
            # from the other side, the mask ends there)
            near = zone[: 2 * lead + 1]
            begins = near[1:] & ~near[:-1]
            start = np.where(begins.any(axis=0), 1 + np.argmax(begins, axis=0), 2 * lead + 1)
            rows = np.minimum(start[None, :] + np.arange(depth + 1)[:, None], len(v) - 1)
            shifted = np.take_along_axis(zone, rows, axis=0) & (start < 2 * lead + 1)[None, :]
            # a column in the mask already before the edge is a digit across the line's
            # course (beyond the straight stretch's end): thick, the strip goes on beyond it,
            # and the digit is left whole (the line's pixels on it stay)
            across = near[0] & ~begins.any(axis=0)
            shifted[:, across] = True
            reach = _strip_reach(shifted, STRIP_LENGTH * n, line_depth=LINE_DEPTH * n)
            reach[across] = 0.0
            if not reach.any():
                continue
            # back to the image: every pixel near the edge, in the edge's frame
            end = a + size * t
            corners = np.array([a, end, a + (depth + lead) * nrm, end + (depth + lead) * nrm])
            x0, y0 = np.maximum(np.floor(corners.min(axis=0)).astype(int) - 1, 0)
            x1, y1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + 2, (w, h))
            py, px = np.mgrid[y0:y1, x0:x1]
            pu = (px - a[0]) * t[0] + (py - a[1]) * t[1]
            pv = (px - a[0]) * nrm[0] + (py - a[1]) * nrm[1]
            col = np.rint(pu).astype(int)
            ok = (col >= 0) & (col < len(u))
            col = np.clip(col, 0, len(u) - 1)
            first = start[col] - lead - 0.5
            hit = ok & (reach[col] > 0) & (pv >= first) & (pv < first + np.ceil(reach[col]))
            out[y0:y1, x0:x1] |= hit & mask[y0:y1, x0:x1]
    return out


#: What the dark surround leaves is a film when it fills this share of its convex hull.
FILM_SOLIDITY = 0.93
#: The mask's threshold is at least this share of the film's texture level.
FILM_SHARE = 0.5


def _median(values: npt.NDArray[np.floating]) -> float:
    """``np.median`` of finite values, without its copy and NaN checks (the tests compare)."""
    v = np.asarray(values).ravel()
    n = v.size
    part = np.partition(v, n // 2)
    if n % 2:
        return float(part[n // 2])
    # (the other middle value is the largest of the lower half; their mean in the array's
    # precision, as np.mean takes it)
    return float((part[: n // 2].max() + part[n // 2]) / 2)


def _percentile(values: npt.NDArray[np.floating], q: float) -> float:
    """``np.percentile(values, q)`` of finite values (its linear method), in less time.

    numpy partitions at four places (the ends too, for its NaN check), which on a
    large array costs several times one partition; the two order statistics
    around the percentile are one partition and the smallest value above it.
    They are interpolated as numpy does, in the array's precision (the tests
    compare, to the bit).
    """
    v = np.asarray(values).ravel()
    n = v.size
    at = (n - 1) * (q / 100.0)
    lo = min(max(math.floor(at), 0), n - 1)
    part = np.partition(v, lo)
    a = part[lo]
    b = part[lo + 1 :].min() if lo + 1 < n else a  # (at the top: a itself, whatever t is)
    t = at - lo
    diff = b - a
    return float(b - diff * (1 - t) if t >= 0.5 else a + diff * t)


def _median_mad(values: npt.NDArray[np.floating]) -> tuple[float, float]:
    """Median and median absolute deviation (plus a small floor) of the values."""
    med = _median(values)
    return med, _median(np.abs(values - med)) + 1e-4


def digit_mask(
    pixels: npt.NDArray[np.floating],
    *,
    long_side: int = WORK_LONG_SIDE,
    log_scale: bool = False,
    threshold: float | None = None,
    like: HandMask | None = None,
) -> HandMask:
    """Mask of the digits, found by their width, at working resolution.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Bone-bright image in 0..1.
    long_side : int, optional
        Long side of the working image.
    log_scale : bool, optional
        Take the top-hat of the log of the image (plus :data:`LOG_OFFSET`):
        faint soft tissue on a dark ground then stands out as much as it does
        on a well-exposed film, and a power-law grey scale becomes a linear one.
        The working copy in the result stays linear.
    threshold : float, optional
        The top-hat level that separates the digits from the ground. Default:
        from the top-hat's statistics over the whole image (median + 6 MAD,
        at least a fifth of Otsu's level), and, for a film inside a dark
        surround (:func:`film_region`), at least half its texture's level; the
        small blobs at that film's corners are then left out too (:func:`corner_blobs`).
    like : HandMask, optional
        With a `threshold`: a mask of the same `pixels` (the same `long_side`
        and `log_scale`) whose top-hat is taken at that level instead (the
        working copy and the top-hat are not computed again). Ignored without
        a `threshold`.

    Returns
    -------
    HandMask
    """
    if like is not None and threshold is not None:
        return _masked(like.scale, like.work, like.tophat, threshold, True, like.corners)
    work, scale = to_work(pixels, long_side)
    smooth = cv2.GaussianBlur(work, (0, 0), 1.0)
    if log_scale:
        smooth = np.log(np.clip(smooth, 0.0, None) + LOG_OFFSET).astype(np.float32)
    # the opening (what is wider than a finger) is smooth: compute it at a quarter of the
    # working resolution, where the disk is small, and bring it back up
    quarter = cv2.resize(smooth, None, fx=0.25, fy=0.25, interpolation=cv2.INTER_AREA)
    d = int(0.16 * max(quarter.shape)) | 1
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d))
    opened = cv2.morphologyEx(quarter, cv2.MORPH_OPEN, disk)
    opened = cv2.resize(opened, (work.shape[1], work.shape[0]), interpolation=cv2.INTER_LINEAR)
    tophat = np.clip(smooth - opened, 0, None)
    given = threshold is not None
    corners = None
    if threshold is None:
        # background of the top-hat: near zero, its spread is the noise
        med, mad = _median_mad(tophat)
        try:
            otsu = float(threshold_otsu(tophat))
        except ValueError:
            otsu = med + 1e-3
        threshold = max(med + 6.0 * mad, 0.2 * otsu)
        # a film scanned askew or small on a large detector: the dark surround pulls the
        # statistics towards zero, and the film's own texture would pass; the threshold
        # keeps at least half of that texture's level (median + 2 MAD inside the film)
        film = film_region(quarter)  # (a quarter of the working size is plenty, and fast)
        if film is not None:
            film = cv2.resize(
                film.astype(np.uint8),
                (work.shape[1], work.shape[0]),
                interpolation=cv2.INTER_NEAREST,
            ).astype(bool)
        if film is not None and film.mean() > 0.15:
            med_f, mad_f = _median_mad(tophat[film])
            threshold = max(threshold, FILM_SHARE * (med_f + 2.0 * mad_f))
            corners = film_corners(film)
    return _masked(scale, work, tophat, threshold, given, corners)


def _masked(
    scale: float,
    work: npt.NDArray[np.float32],
    tophat: npt.NDArray[np.float32],
    threshold: float,
    given: bool,
    corners: npt.NDArray[np.float64] | None = None,
) -> HandMask:
    """The digits' mask: the top-hat above `threshold`, cleaned (see :func:`digit_mask`).

    With a film's `corners`, the blobs at them go too (:func:`corner_blobs`).
    """
    n = max(work.shape)
    mask = (tophat > threshold).astype(np.uint8)
    # drop what is thinner than a finger: film edges, letter strokes, noise
    r = max(2, round(0.006 * n))
    thin = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, thin)
    mask = cv2.morphologyEx(
        mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3))
    )
    # a film or collimation edge that runs along the image border would join every digit
    # that touches the border into one frame: clear a thin band along the border, and the
    # strips that run along a side, a little tilted, just inside it (a film scanned askew,
    # a tilted collimation field)
    band = border_band(mask.shape)
    mask[border_strips(mask, band)] = 0
    mask[:band] = 0
    mask[-band:] = 0
    mask[:, :band] = 0
    mask[:, -band:] = 0
    # and the same along a film's own straight edges, when they lie inside the image
    mask[line_strips(mask.astype(bool), band)] = 0
    # fill holes (the dark joint spaces inside a digit's outline): small background
    # components that do not reach the image border (a bright film frame round the
    # whole image must not turn the background into a "hole")
    inv = (1 - mask).astype(np.uint8)
    _n_lab, lab, stats = components(inv, connectivity=4)
    border = np.unique(_border(lab))
    small = np.flatnonzero(stats[:, cv2.CC_STAT_AREA] < 0.02 * mask.size)
    holes = np.setdiff1d(small, border)
    if len(holes):
        mask[np.isin(lab, holes)] = 1
    mask = mask.astype(bool)
    if corners is not None:
        mask[corner_blobs(mask, corners)] = False
    return HandMask(scale, work, tophat, mask, threshold, given, corners)
