"""Digit axes: skeleton of the digits' mask (skan), finger identity, side, bone tracking.

1. The mask of :mod:`xrayjoints.hand` is skeletonised (scikit-image's
   thinning, by a faster loop that gives the same skeleton) and its graph built
   with skan. Every branch that ends in a free end point is a
   fingertip candidate; its local width comes from the distance transform.
   Two digits that touch along their length merge in the mask and give the
   skeleton one tip; the other is found as a sharp convex bend of the
   outline (k-curvature).
2. Five candidates that look like fingers (wide, long, pointing away from
   the hand) are chosen and ordered round the hand; the thumb is the end of
   the arc whose direction departs most from the others. With four, the
   gaps between the tips and the middle finger's reach tell which one is
   missing. The side follows from the thumb's position in a
   posteroanterior view.
3. At full resolution each digit's axis is tracked from beyond the fingertip
   into the palm along the bright bone ridge: at every step a profile across
   the axis gives the bone's centre, so the axis follows the bones (through
   the MCP into the metacarpal), not the soft-tissue silhouette.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt
from scipy import ndimage as ndi

from .anatomy import FINGERS
from .hand import HandMask, _median, _percentile, border_band, components
from .joints import (
    BONE_SEARCH,
    SKIN_LEVEL,
    SKIN_MARGIN,
    SKIN_REACH,
    _edge_pairs,
    grid,
    sample_image,
    skin_edges,
    skin_grid,
    smooth1d,
)

if TYPE_CHECKING:
    from skan import Skeleton
    from skan.csr import PathGraph

__all__ = [
    "DigitAxis",
    "TipCandidate",
    "TrackStart",
    "find_tips",
    "identify_fingers",
    "skeletonize",
    "skin_width",
    "track_axes",
    "track_axis",
]


@dataclass
class TipCandidate:
    """A free end of the digits' skeleton, in working-image coordinates (row, col).

    Attributes
    ----------
    tip : ndarray, shape (2,)
        End point of the skeleton (about half a finger's width inside the skin).
    direction : ndarray, shape (2,)
        Unit vector from the tip towards the palm.
    width : float
        Finger width (twice the median distance to the background), working px.
    length : float
        Length of the skeleton branch, working px.
    path : ndarray, shape (K, 2)
        The branch, from the tip inwards.
    score : float
        How finger-like the candidate is.
    cut : bool
        The digit runs off the image: its tip is not in the picture.
    framed : bool
        It is cut by a frame along the border (a collimation edge or film border
        over its tip): its mask stops short of the border, and its bone's tip
        may lie under the frame too.
    tip_width : float
        Width near the tip (where touching digits are still apart), working px.
    free : int
        Number of points of `path`, from the tip, along which the digit stands
        alone in the mask (no wider than a digit): there the branch is the
        digit's midline. 0 when the path is not a skeleton branch.
    lender : TipCandidate or None
        For a tip found on the outline (beside a neighbour it touches), the
        neighbour whose direction and length it borrows; None for a skeleton end.
    """

    tip: np.ndarray
    direction: np.ndarray
    width: float
    length: float
    path: np.ndarray
    score: float = 0.0
    cut: bool = False
    tip_width: float = 0.0
    free: int = 0
    framed: bool = False
    lender: TipCandidate | None = field(default=None, repr=False)


@dataclass
class DigitAxis:
    """One digit's axis at full resolution.

    Attributes
    ----------
    finger : str
        Canonical finger name.
    points : ndarray, shape (N, 2)
        (row, col) polyline from beyond the fingertip into the palm.
    width : float
        Finger width, full-resolution pixels.
    tip_index : int
        Index in `points` of the skeleton's tip (the skin lies a little distal).
    confidence : float
        Of the finger's identity (0-1).
    metacarpal : ndarray, shape (K, 2), optional
        (row, col) of the track followed from the MCP along the metacarpal, where its base
        (CMC) was found on it; the axis itself runs on straight past the MCP.
    """

    finger: str
    points: np.ndarray
    width: float
    tip_index: int = 0
    confidence: float = 1.0
    metacarpal: np.ndarray | None = field(default=None, repr=False)


def find_tips(hm: HandMask) -> list[TipCandidate]:
    """Fingertip candidates: free ends of the digits' skeleton.

    Parameters
    ----------
    hm : HandMask

    Returns
    -------
    list of TipCandidate
        Sorted by decreasing score.
    """
    mask = hm.mask
    if mask.sum() < 50:
        return []
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 5)
    # the skeleton of the mask's bounding box (and a margin of background): the same
    # skeleton, the same graph, in less time; its coordinates are shifted back below
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    r0, c0 = max(0, int(rows[0]) - 2), max(0, int(cols[0]) - 2)
    box = (slice(r0, int(rows[-1]) + 3), slice(c0, int(cols[-1]) + 3))
    skel = skeletonize(mask[box])
    if skel.sum() < 10:
        return []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # skan/numba deprecation chatter
        sk = skeleton_graph(skel)
        kinds = branch_types(sk)
        # prune short spurs (bumps of the outline) once, then rebuild
        spur = (kinds == 1) & (sk.distances < 2.0 * np.median(dist[box][skel]) + 2)
        if spur.any() and (~spur).any():
            sk = skeleton_graph(pruned_image(sk, skel, np.flatnonzero(spur)))
            kinds = branch_types(sk)
    degrees = sk.degrees
    work = cv2.GaussianBlur(hm.work, (0, 0), 2.0)
    _n, labels, parts = components(mask, boxes=True)
    ctx = _TipContext(
        mask,
        dist,
        work,
        border_band(mask.shape),
        _percentile(work, 5),
        centroid(mask),
        labels,
        parts,
    )
    cands: list[TipCandidate] = []
    for i, kind in enumerate(kinds):
        nodes = _path(sk, i)
        path = sk.node_coordinates[nodes].astype(float) + (r0, c0)
        options = _apex_legs(path, dist)
        if kind in (0, 1):
            if degrees[nodes[0]] == 1:
                options.append(path)
            if degrees[nodes[-1]] == 1:
                options.append(path[::-1])
        for p in options:
            tip = p[0]
            length = float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0
            vals = dist[np.round(p[:, 0]).astype(int), np.round(p[:, 1]).astype(int)]
            k = max(2, len(p))
            core = vals[int(0.15 * k) : max(int(0.7 * k), int(0.15 * k) + 1)]
            width = 2.0 * _median(core) if len(core) else 0.0
            # near the tip two touching digits are still apart: that width tells fingers
            # from pairs of fingers merged in the mask
            distal = vals[int(0.1 * k) : max(int(0.4 * k), int(0.1 * k) + 1)]
            tip_width = 2.0 * _median(distal) if len(distal) else width
            if width < 3 or length < 0.8 * width:
                continue
            span = p[min(len(p) - 1, max(2, int(1.5 * width)))] - tip
            norm = float(np.hypot(*span))
            if norm < 1e-6:
                continue
            cand = _scored(ctx, tip, span / norm, width, tip_width, length, p)
            if cand is not None and not _an_island(ctx, p, width, cand.cut):
                cand.free = _free_length(vals, tip_width)
                cands.append(cand)
    extra = _contour_tips(ctx, cands)
    cands = _drop_fork_stems(cands, extra) + extra
    cands.sort(key=lambda c: -c.score)
    return cands


def centroid(mask: npt.NDArray[np.bool_]) -> np.ndarray:
    """(row, col) of a non-empty mask's centre of mass: ``ndimage.center_of_mass``, to the bit.

    Its sums are of whole numbers (below 2**53), so they are exact in any order: here they
    are taken from the mask's row and column counts, in half the time.
    """
    n = np.count_nonzero(mask)
    rows = np.count_nonzero(mask, axis=1) @ np.arange(mask.shape[0])
    cols = np.count_nonzero(mask, axis=0) @ np.arange(mask.shape[1])
    return np.array([float(rows) / n, float(cols) / n])


#: scikit-image's table for the thinning of ``skimage.morphology.skeletonize`` (Zhang and
#: Suen's method): entry k is for the eight neighbours whose bits are set in k (bit 0 the
#: upper left, then clockwise: up, upper right, right, lower right, down, lower left,
#: left), 1 removes the pixel in the first sub-iteration, 2 in the second, 3 in both, 0
#: never. scikit-image keeps it inside its compiled loop; this one was found from its output:
#: starting from Zhang and Suen's rules, each entry was set to the value that gives
#: scikit-image's skeleton on every 4 x 4 binary image and on 3000 random 7 x 7 ones (one
#: entry, 10, is 1 here and 3 in scikit-image's loop: either value gives the same skeleton of
#: each of the 2**25 binary 5 x 5 images, and of 1.8 million random ones from 6 x 6 to
#: 20 x 20). The tests compare :func:`skeletonize` with scikit-image's on every 4 x 4 image,
#: on random shapes and on hand masks, to the pixel.
THINNING_TABLE = (
    "0001001300111013000000002020303300000000300000000000000020003022"
    "0000000000000000000000000000000020000000200020003000000030003020"
    "0031001300000001000000000000000131000000000000002000000000000000"
    "2313001300000001000000000000000023010001000000003301000022002000"
)
_TABLE = np.frombuffer(THINNING_TABLE.encode(), np.uint8) - ord("0")


def skeletonize(mask: npt.NDArray[np.bool_]) -> npt.NDArray[np.bool_]:
    """The skeleton of a 2-D mask: ``skimage.morphology.skeletonize``'s, 3-4 times as fast.

    scikit-image's loop looks at every pixel of the image in each sub-iteration, and a
    hand's palm takes dozens of them to thin; this one (:func:`xrayjoints._compiled.thin`)
    looks only at the pixels with a background neighbour, by the same table
    (:data:`THINNING_TABLE`) and the same parallel rule, so the skeleton is the same.

    Parameters
    ----------
    mask : ndarray of bool, shape (M, N)

    Returns
    -------
    ndarray of bool, shape (M, N)
    """
    from . import _compiled

    return _compiled.thin(np.ascontiguousarray(mask, dtype=bool), _TABLE)


def skeleton_graph(skel: npt.NDArray[np.bool_]) -> PathGraph:
    """The path graph (skan) of a skeleton image, built without its slow step.

    The same graph as ``skan.Skeleton(skel)``'s: skan's pixel graph (8-connected,
    edges weighted by the distance between the pixels), in which each cluster of
    junction pixels (degree 3 or more) keeps only its minimum spanning tree, as
    skan's ``_mst_junctions`` does. That step loops over every non-junction
    pixel in Python in skan 0.13 (two thirds of the graph's cost, twice per
    image); here it is one vectorised mask. It is returned as skan's
    :class:`~skan.csr.PathGraph` (a ``Skeleton`` of it would build a dummy
    skeleton first, at half the cost again). The tests check graph, paths,
    degrees, lengths and coordinates against ``skan.Skeleton``.

    Parameters
    ----------
    skel : ndarray of bool, shape (M, N)
        A skeleton (one pixel wide lines).

    Returns
    -------
    skan.csr.PathGraph
    """
    from scipy import sparse
    from scipy.sparse import csgraph
    from skan.csr import PathGraph, pixel_graph

    skel = np.asarray(skel, dtype=bool)
    graph, nodes = pixel_graph(skel, mask=skel, connectivity=skel.ndim, spacing=np.ones(skel.ndim))
    degrees = np.diff(graph.indptr)
    rows = np.repeat(np.arange(len(degrees)), degrees)
    junction = degrees >= 3
    # the edges between two junction pixels; of those, the ones not in the clusters'
    # minimum spanning tree are dropped from the graph (either direction of a tree edge stays)
    both_ends = junction[rows] & junction[graph.indices]
    both = sparse.csr_matrix(
        (graph.data * both_ends, graph.indices, graph.indptr),
        shape=graph.shape,
        copy=True,  # (eliminate_zeros works in place: the graph's own arrays must stay)
    )
    both.eliminate_zeros()
    tree = csgraph.minimum_spanning_tree(both).tocoo()
    n = graph.shape[0]
    in_tree = np.concatenate([tree.row * n + tree.col, tree.col * n + tree.row])
    keep = ~both_ends
    keep[both_ends] = np.isin(rows[both_ends] * n + graph.indices[both_ends], in_tree)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[keep], minlength=n))])
    graph = sparse.csr_matrix((graph.data[keep], graph.indices[keep], indptr), shape=graph.shape)
    coords = np.transpose(np.unravel_index(nodes, skel.shape))
    return PathGraph.from_graph(adj=graph, node_coordinates=coords)


def _path(sk: PathGraph | Skeleton, i: int) -> np.ndarray:
    """The node ids of path `i` (``Skeleton.path``, which a PathGraph lacks)."""
    return sk.paths.indices[sk.paths.indptr[i] : sk.paths.indptr[i + 1]]


def pruned_image(
    sk: PathGraph, skel: npt.NDArray[np.bool_], paths: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """The skeleton image `skel` of `sk` without the given paths, thinned again.

    What ``skan.Skeleton.prune_paths`` does to its image before it builds the
    pruned graph: each path's pixels are wiped, its junction pixels kept, and
    the rest is skeletonised again (a junction left with two branches may keep
    a corner pixel too many). Build the graph with :func:`skeleton_graph`.
    """
    image = np.array(skel, dtype=bool)
    for i in np.asarray(paths, dtype=int):
        ids = _path(sk, i)
        ids = ids[sk.degrees[ids] <= 2]
        rc = np.round(sk.node_coordinates[ids]).astype(int)
        image[rc[:, 0], rc[:, 1]] = False
    return skeletonize(image) & image


def branch_types(sk: PathGraph | Skeleton) -> np.ndarray:
    """The ``branch_type`` column of :func:`skan.summarize`, without the rest of its table.

    0 tip to tip, 1 tip to junction, 2 junction to junction, 3 a cycle (skan's codes; the
    tests check it against ``summarize``, whose other columns the tip finder does not need).
    """
    src = sk.paths.indices[sk.paths.indptr[:-1]]
    dst = sk.paths.indices[sk.paths.indptr[1:] - 1]
    deg_src, deg_dst = sk.degrees[src], sk.degrees[dst]
    kind = np.full(deg_src.shape, 2)
    kind[(deg_src == 1) | (deg_dst == 1)] = 1
    kind[(deg_src == 1) & (deg_dst == 1)] = 0
    kind[src == dst] = 3
    return kind


#: A skeleton branch that turns back by more than this (degrees) within a few digit widths runs
#: over two fingertips that touch: it is split there, into two digits.
APEX_TURN = 120.0


def _apex_legs(path: np.ndarray, dist: np.ndarray) -> list[np.ndarray]:
    """The two legs of a skeleton branch that turns back on itself, each from its own tip.

    Two fingertips that touch in the mask join their digits' skeletons over
    the top: one branch runs up one digit, across, and down the other, and
    neither tip is a free end. Where the branch turns back by more than
    :data:`APEX_TURN` degrees (between its directions over three digit widths
    before and after a point), it is cut; each leg starts at its own most
    distal point near the cut and near the leg's own line (the tip of its
    digit, not the bridge between the two) and runs down it.

    Parameters
    ----------
    path : ndarray, shape (K, 2)
        The branch's (row, col) points.
    dist : ndarray
        Distance to the background of the mask.

    Returns
    -------
    list of ndarray
        Paths from a tip inwards (none when the branch does not turn back).

    Examples
    --------
    >>> up = np.column_stack([np.arange(60.0, 0.0, -1.0), np.full(60, 10.0)])
    >>> across = np.column_stack([np.full(10, 0.0), np.arange(11.0, 21.0)])
    >>> down = np.column_stack([np.arange(1.0, 61.0), np.full(60, 20.0)])
    >>> legs = _apex_legs(np.vstack([up, across, down]), np.full((80, 40), 4.0))
    >>> [leg[0].tolist() for leg in legs], [leg[-1].tolist() for leg in legs]
    ([[0.0, 12.0], [0.0, 18.0]], [[60.0, 10.0], [60.0, 20.0]])
    """
    n = len(path)
    if n < 12:  # (three times the shortest turn's reach: no room for two legs)
        return []
    r = np.clip(np.round(path[:, 0]).astype(int), 0, dist.shape[0] - 1)
    c = np.clip(np.round(path[:, 1]).astype(int), 0, dist.shape[1] - 1)
    width = 2.0 * _median(dist[r, c])
    k = max(4, round(3.0 * width))  # (the bridge between the tips is about a width long)
    if n < 3 * k:  # each leg at least three widths long past the turn
        return []
    back, ahead = path[k:-k] - path[: -2 * k], path[2 * k :] - path[k:-k]
    cos = np.sum(back * ahead, axis=1) / (
        np.linalg.norm(back, axis=1) * np.linalg.norm(ahead, axis=1) + 1e-9
    )
    turn = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    if turn.max() <= APEX_TURN:
        return []
    apex = k + int(np.argmax(turn))
    legs = []
    for leg in (path[: apex + 1][::-1], path[apex:]):
        # the leg's line, three to four and a half widths past the cut; its tip is its most
        # distal point within three widths of the cut and near that line (not on the bridge)
        a = leg[min(len(leg) - 1, k)]
        d = leg[min(len(leg) - 1, k + k // 2)] - a
        d /= np.hypot(*d) + 1e-9
        near = leg[: k + 1]
        off = np.abs((near[:, 0] - a[0]) * d[1] - (near[:, 1] - a[1]) * d[0])
        on_line = np.flatnonzero(off < 0.3 * width)
        j = int(on_line[np.argmin(near[on_line] @ d)]) if len(on_line) else 0
        legs.append(leg[j:])
    return legs


def _free_length(half_widths: np.ndarray, tip_width: float) -> int:
    """Points of a skeleton branch, from its tip, before the mask widens past one digit.

    Where the digit meets the palm, a neighbour it touches, or the branch
    point of the skeleton, the distance to the background grows; the branch
    is the digit's midline only before that (less its last half width, where
    the branch bends towards the junction).
    """
    wide = np.flatnonzero(2.0 * half_widths > 1.35 * max(tip_width, 1.0))
    end = int(wide[0]) if len(wide) else len(half_widths)
    return max(0, end - int(0.5 * tip_width))


@dataclass
class _TipContext:
    """What scoring a fingertip candidate needs of the mask (working resolution)."""

    mask: np.ndarray
    dist: np.ndarray  # distance to the background
    work: np.ndarray  # smoothed working image
    band: int  # border band, pixels
    ground: float  # background level
    centre: np.ndarray  # the mask's centre of mass
    labels: np.ndarray  # the mask's connected parts (8-connected)
    parts: np.ndarray  # ... and their boxes and areas (OpenCV's stats)


def _scored(
    ctx: _TipContext,
    tip: np.ndarray,
    direction: np.ndarray,
    width: float,
    tip_width: float,
    length: float,
    path: np.ndarray,
) -> TipCandidate | None:
    """A fingertip candidate with its score, or None when it does not end like a digit."""
    h, w = ctx.mask.shape
    # a digit that leaves through the image border (a cut finger) is kept as a
    # placeholder, so that its neighbours are named right; the forearm is too wide
    # and points the other way, and the finger set rejects it
    to_border = min(tip[0], tip[1], h - 1 - tip[0], w - 1 - tip[1])
    # a digit cut by the border: its mask goes on, past the skeleton's end, into
    # the band along the border (a fingertip's mask stops at the skin first)
    cut = to_border < 1.2 * width and _runs_off(ctx.mask, tip, -direction, ctx.band)
    framed = False
    outward = tip - ctx.centre
    pointing = float(np.dot(-direction, outward) / (np.hypot(*outward) + 1e-9))
    # a fingertip ends in the dark background; a digit's mask that merely stops
    # (where the palm begins) ends in something as bright as the digit itself
    # (sampled at the distal width: the width of two digits merged in the mask would
    # reach past the background into a film edge)
    reach = min(width, tip_width) if tip_width >= 3 else width
    # (beyond: the darkest of three points just beyond the skin: a bright film edge a little
    # further out must not hide a fingertip)
    at = np.array(
        [tip + 0.5 * reach * direction] + [tip - f * reach * direction for f in BEYOND_TIP]
    )
    seen = sample_image(ctx.work, at[:, 0], at[:, 1])
    inside, beyond = float(seen[0]), float(seen[1:].min())
    tipness = (inside - beyond) / max(inside - ctx.ground, 1e-3)
    if not cut and tipness < 0.15 and to_border < FRAME_REACH * width:
        # a digit whose tip lies under a frame along the border (a collimation edge, a film
        # border): its mask stops short of the band, and what lies beyond it, up to the
        # border, is as bright as the digit (a fingertip ends in the dark ground)
        framed = cut = _under_a_frame(ctx, tip, -direction, reach, inside)
    if cut:
        tipness = 0.5  # nothing to see beyond the border
    elif tipness < 0.15:
        return None
    score = min(length / width, 2.5) + 2.0 * pointing + 2.0 * min(tipness, 1.0)
    return TipCandidate(
        tip, direction, width, length, path, score, cut=cut, tip_width=tip_width, framed=framed
    )


def _an_island(ctx: _TipContext, path: np.ndarray, width: float, cut: bool) -> bool:
    """Whether a candidate is a small piece of the mask with the ground all round it.

    A digit runs on into the hand: round its piece of the mask lies its palm,
    its metacarpal, or the rest of a digit whose mask broke at a joint space,
    as bright as its tissue. A lead marker, a letter or a label on the film, in
    the mask as a blob of its own, has the ground all round it. An island is a
    part of the mask of at most :data:`ISLAND_AREA` squared widths (a finger's
    own part is longer) whose rim, half a width wide, is dark: its 90th
    percentile lies less than :data:`ISLAND_LEVEL` of the way from the ground to
    the candidate's inside (half a width in from its tip, along its path). A
    digit cut by the image border is never an island.
    """
    if cut or len(path) < 2:
        return False
    h, w = ctx.labels.shape
    r, c = np.round(path[0]).astype(int)
    part = ctx.labels[min(max(r, 0), h - 1), min(max(c, 0), w - 1)]
    if part == 0 or ctx.parts[part, cv2.CC_STAT_AREA] > ISLAND_AREA * width * width:
        return False
    left, top, across, down = ctx.parts[part, :4]
    pad = math.ceil(0.5 * width) + 1
    r0, r1 = max(0, top - pad), min(h, top + down + pad)
    c0, c1 = max(0, left - pad), min(w, left + across + pad)
    own = (ctx.labels[r0:r1, c0:c1] == part).astype(np.uint8)
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pad - 1, 2 * pad - 1))
    rim = (cv2.dilate(own, disk) > 0) & (own == 0)
    if not rim.any():
        return False
    head = path[min(len(path) - 1, max(1, int(0.5 * width)))]
    inside = float(sample_image(ctx.work, head[:1], head[1:])[0])
    values = ctx.work[r0:r1, c0:c1][rim]
    # the ground here: the image's darkest, or the rim's own lower quartile where its noise
    # (lifted on a log scale) lies above that
    ground = max(ctx.ground, _percentile(values, 25))
    span = inside - ground
    around = _percentile(values, 90)
    return span > 0 and around - ground < ISLAND_LEVEL * span


#: A candidate whose mask piece has, round it, nothing brighter than this share of the way from
#: the ground to its own inside is an island, no digit (:func:`_an_island`).
ISLAND_LEVEL = 0.4
#: ... when its part of the mask is no larger than this many squared widths (a marker's box is
#: about 1.5; a finger's part, tip to web, 4 or more).
ISLAND_AREA = 3.0


#: Where, in digit widths beyond the skeleton's tip, a fingertip's background is looked for.
BEYOND_TIP = (0.7, 0.8, 0.9)
#: A digit whose tip is this many widths from the border or less may be cut by a frame.
FRAME_REACH = 3.0
#: ... when nothing beyond its tip is darker than this share of the way from the ground to its
#: inside.
FRAME_LEVEL = 0.25


def _under_a_frame(
    ctx: _TipContext, tip: np.ndarray, outward: np.ndarray, reach: float, inside: float
) -> bool:
    """Whether all that lies beyond a digit's tip, up to the border band, is bright: a frame.

    Walks from half a width beyond the skeleton's tip (past the digit's own
    skin) to the band along the border; no point may be as dark as the ground
    (:data:`FRAME_LEVEL` of the way from it to the digit's inside, or less).
    """
    h, w = ctx.mask.shape
    u = outward / (np.linalg.norm(outward) + 1e-12)
    level = ctx.ground + FRAME_LEVEL * (inside - ctx.ground)
    b = ctx.band
    # one pixel apart, from half a width beyond the tip to the band (all in one call)
    p = tip + 0.5 * reach * u + np.arange(2 * max(h, w))[:, None] * u[None, :]
    out = ~((b <= p[:, 0]) & (p[:, 0] < h - b) & (b <= p[:, 1]) & (p[:, 1] < w - b))
    if not out.any():
        return False
    p = p[: int(np.argmax(out))]
    if not len(p):
        return True
    return bool(sample_image(ctx.work, p[:, 0], p[:, 1]).min() >= level)


def _contour_tips(ctx: _TipContext, found: list[TipCandidate]) -> list[TipCandidate]:
    """Fingertips that the skeleton misses: two digits merged in the mask along their length.

    The skeleton of such a pair runs to one tip only; the other still shows on
    the outline as a sharply convex bend (k-curvature: the outline turns by
    more than 55 degrees over a finger's width, and the chord across the bend
    lies inside the mask). Each such bend away from every known tip becomes a
    candidate that borrows its direction from the nearest of the five likely
    digits (neighbouring digits run nearly parallel; the nearest is often the
    merged pair itself), when the bend points inward within 60 degrees of it
    (:data:`BEND_ALONG`); the set choice of :func:`identify_fingers` decides
    whether it is a finger.
    """
    from scipy.signal import find_peaks

    best = sorted(found, key=lambda c: -c.score)[:5]  # the likely digits set the scale
    good = [c for c in best if not c.cut and c.length >= 2.0 * c.width]
    if not good:
        return []
    ref_w = float(np.median([c.tip_width or c.width for c in good]))
    # (the neighbour that lends its direction may be the merged pair itself: twice as wide)
    near = [c for c in best if not c.cut]
    h, w = ctx.mask.shape
    contours, _ = cv2.findContours(
        ctx.mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    out: list[TipCandidate] = []
    k = max(2, int(0.6 * ref_w))
    for cnt in contours:
        pts = cnt[:, 0, ::-1].astype(float)  # (row, col), a closed outline
        n = len(pts)
        if n < 8 * ref_w:
            continue
        before, after = np.roll(pts, k, axis=0), np.roll(pts, -k, axis=0)
        v1, v2 = pts - before, after - pts
        turn = np.degrees(
            np.abs(np.arctan2(v1[:, 0] * v2[:, 1] - v1[:, 1] * v2[:, 0], (v1 * v2).sum(axis=1)))
        )
        mid = 0.5 * (before + after)
        mr = np.clip(np.round(mid[:, 0]).astype(int), 0, h - 1)
        mc = np.clip(np.round(mid[:, 1]).astype(int), 0, w - 1)
        turn = np.where(ctx.mask[mr, mc], turn, 0.0)
        turn = smooth1d(turn, 0.1 * ref_w, mode="wrap")
        peaks, _ = find_peaks(np.concatenate([turn, turn]), height=55.0, distance=int(ref_w))
        for i in sorted({int(j) % n for j in peaks}):
            edge = pts[i]
            known = [c.tip for c in found] + [c.tip for c in out]
            # (a known tip's own bend lies about half a width distal to it; two touching
            # fingertips can be less than a width apart)
            if any(np.hypot(*(edge - q)) < OWN_BEND * ref_w for q in known):
                continue
            inward = mid[i] - edge
            inward /= np.hypot(*inward) + 1e-9
            nb = min(near, key=lambda c: float(np.hypot(*(c.tip - edge))))
            if (
                float(np.dot(nb.direction, inward)) < BEND_ALONG
                or np.hypot(*(nb.tip - edge)) > 3 * ref_w
            ):
                continue  # not a digit's end alongside its neighbour
            tip = edge + 0.5 * ref_w * nb.direction
            r, c = round(tip[0]), round(tip[1])
            if not (0 <= r < h and 0 <= c < w and ctx.mask[r, c]):
                continue
            # the bend may be a corner of the cap: centre the tip half a width in from the
            # digit's free side (the side away from its neighbour)
            normal = np.array([-nb.direction[1], nb.direction[0]])
            away = -1.0 if float(np.dot(nb.tip - tip, normal)) > 0 else 1.0
            for step in np.arange(1.0, 1.5 * ref_w):
                q = tip + away * step * normal
                qr, qc = round(q[0]), round(q[1])
                if not (0 <= qr < h and 0 <= qc < w and ctx.mask[qr, qc]):
                    tip = q - away * 0.5 * ref_w * normal
                    break
            path = tip + np.arange(0.0, nb.length, 1.0)[:, None] * nb.direction[None, :]
            cand = _scored(ctx, tip, nb.direction, ref_w, ref_w, nb.length, path)
            if cand is not None and not cand.cut:
                # its direction and length are borrowed: it loses a tie with a skeleton end
                cand.score -= CONTOUR_PENALTY
                cand.lender = nb
                out.append(cand)
    return out


#: An outline bend is a digit's end when its inward direction is within 60 degrees of the
#: neighbour's (their dot product at least this).
BEND_ALONG = 0.5
#: Score an outline tip gives up against a skeleton end (it borrows direction and length).
CONTOUR_PENALTY = 1.0
#: A bend of the outline nearer than this many widths to a known tip is that tip's own.
OWN_BEND = 0.75


def _drop_fork_stems(cands: list[TipCandidate], extra: list[TipCandidate]) -> list[TipCandidate]:
    """Drop a skeleton end that stands between two outline tips: the stem of a merged pair.

    When both arms of the skeleton's fork in a merged pair are short they are
    pruned as spurs, and the skeleton ends at the fork between the two tips,
    twice a digit wide; the two tips themselves come from the outline.
    """
    if not extra:
        return cands
    ref_w = float(np.median([c.tip_width or c.width for c in extra]))
    keep = []
    for c in cands:
        if (c.tip_width or c.width) > 1.4 * ref_w:
            normal = np.array([-c.direction[1], c.direction[0]])
            offs = [
                float(np.dot(e.tip - c.tip, normal))
                for e in extra
                if np.hypot(*(e.tip - c.tip)) < 1.6 * ref_w
            ]
            if any(o > 0.25 * ref_w for o in offs) and any(o < -0.25 * ref_w for o in offs):
                continue
        keep.append(c)
    return keep


def _runs_off(mask: np.ndarray, start: np.ndarray, step: np.ndarray, band: int) -> bool:
    """Whether walking from `start` along `step` stays in `mask` up to the border band."""
    h, w = mask.shape
    p = np.asarray(start, float)
    u = np.asarray(step, float) / (np.linalg.norm(step) + 1e-12)
    for _ in range(2 * max(h, w)):
        r, c = round(p[0]), round(p[1])
        if r < band + 1 or c < band + 1 or r > h - band - 2 or c > w - band - 2:
            return True
        if not mask[r, c]:
            return False
        p = p + u
    return False


def _line_direction(points: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Unit direction of the line fitted to `points` (first principal axis), along `previous`."""
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    d = vt[0]
    return d if float(np.dot(d, previous)) >= 0 else -d


def _angle_between(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-12), -1, 1))
    return math.degrees(math.acos(c))


def identify_fingers(
    cands: list[TipCandidate],
) -> tuple[dict[str, TipCandidate], str | None, float]:
    """Choose five fingertips and name them.

    Parameters
    ----------
    cands : list of TipCandidate

    Returns
    -------
    fingers : dict of str to TipCandidate
        Up to five, by canonical name.
    side : str or None
        ``left`` or ``right`` (posteroanterior view), None when unsure.
    confidence : float
        Of the identification (0-1).
    """
    if not cands:
        return {}, None, 0.0
    # a candidate that scores below MIN_DIGIT_SCORE does not end like a digit (a carpal
    # bone, a corner of the forearm): it may not fill a gap in the set
    good = _best_set([c for c in cands if c.score >= MIN_DIGIT_SCORE][:SET_CANDIDATES])
    if len(good) < 2:
        return {}, None, 0.0
    ref_w = float(np.median([c.width for c in good]))
    # order round the hand: by angle of the tips seen from a point proximal to them
    dirs = np.array([c.direction for c in good])
    mean_dir = dirs.mean(axis=0)
    mean_dir /= np.linalg.norm(mean_dir) + 1e-12
    tips = np.array([c.tip for c in good])
    pivot = tips.mean(axis=0) + mean_dir * 4.0 * ref_w
    # angle of each tip seen from the pivot, measured from the fingers' mean direction
    rel = tips - pivot
    up = -mean_dir
    perp = np.array([up[1], -up[0]])
    ang = np.arctan2(rel @ perp, rel @ up)
    order = [good[i] for i in np.argsort(ang)]
    # the thumb is the end of the arc that departs most in direction, stands
    # furthest from its neighbour and is wider than the others
    ref = np.median(np.array([c.direction for c in order]), axis=0)

    def thumbness(end: int, nb: int) -> float:
        others = np.median([c.width for c in order[1:-1]]) if len(order) > 2 else ref_w
        return (
            _angle_between(order[end].direction, ref)
            + 8.0 * float(np.linalg.norm(order[end].tip - order[nb].tip)) / ref_w
            + 60.0 * math.log(order[end].width / others)
        )

    t_first, t_last = thumbness(0, 1), thumbness(-1, -2)
    if len(order) == 5 or max(t_first, t_last) > 35.0:
        ang = ang[np.argsort(ang)]
        if t_last > t_first:
            order, ang = order[::-1], ang[::-1]
        if len(order) == 4:
            reach = np.array([-float(np.dot(c.tip, mean_dir)) for c in order]) / ref_w
            names = _names_with_a_gap(ang, reach, _base_gaps(order[1:], perp))
        else:
            names = FINGERS[: len(order)]
        confidence = min(1.0, abs(t_last - t_first) / 20.0)
    else:  # no thumb among them (cut off, or hidden): index is the wider end
        if order[-1].width > order[0].width:
            order = order[::-1]
        names = FINGERS[1 : 1 + len(order)]
        confidence = min(1.0, abs(order[0].width / order[-1].width - 1) * 4)
    fingers = dict(zip(names, order, strict=False))
    # side: with the fingers pointing "up", `perp` points to the image's right
    # (up = (-1, 0) gives (0, 1)); the thumb on the right => left hand (PA)
    right = perp
    if "thumb" in fingers:
        lateral = fingers["thumb"].tip - tips.mean(axis=0)
    else:  # the index lies on the thumb's side
        lateral = order[0].tip - order[-1].tip
    side = "left" if float(np.dot(lateral, right)) > 0 else "right"
    if len(order) < 5:
        confidence *= 0.7
    return fingers, side, confidence


#: Lowest candidate score of a digit (a real one, even cut or faint, scores about 4.5-6.5).
MIN_DIGIT_SCORE = 3.0
#: The finger set is chosen among this many of the best-scoring candidates. The ends of the
#: carpals, the forearm and the metacarpals' gaps score 4.5-5.5 too: a finger whose tip is
#: found on the outline only (it touches its neighbour) may come 11th or later.
SET_CANDIDATES = 14


#: Where two fingers touching along their length make one digit in the mask, their two halves
#: are found across it at these stations, in the pair's widths from its tip ...
PAIR_STATIONS = (0.5, 3.0)
#: ... among those where the pair is at least this share of its widest (there both fingers lie
#: side by side; nearer its tip the longer finger may reach on alone).
PAIR_FULL = 0.75


def split_pair(cand: TipCandidate, mask: npt.NDArray[np.bool_]) -> list[TipCandidate] | None:
    """The two fingers of a digit that is two touching fingers merged in the mask.

    Two fingers that touch along their whole length make one digit twice as
    wide, whose skeleton runs to one tip only, and whose outline shows no bend
    where the other finger ends (:func:`_contour_tips` finds none). Across
    the pair, at :data:`PAIR_STATIONS`, the mask's edges give its width; where
    it is nearly its widest (:data:`PAIR_FULL`) the two fingers lie side by side,
    each a half of it. A line fitted to each half's middle (at a quarter and
    three quarters of the way across) is a finger's midline; its tip is where
    that line, followed from beyond the pair's tip, enters the mask, plus a
    quarter of the pair's width (a skeleton's tip lies half a finger's width
    inside the skin).

    Parameters
    ----------
    cand : TipCandidate
        The wide digit, in working-image coordinates.
    mask : ndarray of bool
        The digits' mask it was found in.

    Returns
    -------
    list of two TipCandidate or None
        In the order across the pair (along its normal, ``(-d_col, d_row)`` of its
        direction); None when fewer than five stations show the pair's two edges.
    """
    h, w = mask.shape
    d = np.asarray(cand.direction, float)
    d = d / (float(np.hypot(*d)) + 1e-12)
    nrm = np.array([-d[1], d[0]])
    width = float(cand.width)
    offs = np.arange(-1.5 * width, 1.5 * width + 0.25, 0.5)
    mid = int(np.argmin(np.abs(offs)))

    def inside(pts: np.ndarray) -> np.ndarray:
        r, c = np.round(pts[..., 0]).astype(int), np.round(pts[..., 1]).astype(int)
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        out = np.zeros(r.shape, bool)
        out[ok] = mask[r[ok], c[ok]]
        return out

    stations = grid(PAIR_STATIONS[0] * width, PAIR_STATIONS[1] * width, 11)
    rows = inside(
        cand.tip[None, None, :]
        + stations[:, None, None] * d
        + offs[None, :, None] * nrm[None, None, :]
    )
    found = []
    for s, row in zip(stations, rows, strict=True):
        if not row[mid]:
            continue
        lo = mid - int(np.argmin(row[mid::-1])) if not row[: mid + 1].all() else None
        hi = mid + int(np.argmin(row[mid:])) if not row[mid:].all() else None
        if lo is None or hi is None:  # (the pair runs wider than the window: not two fingers)
            continue
        found.append((s, offs[lo] + 0.25, offs[hi] - 0.25))  # (the edges, between samples)
    if len(found) < 5:
        return None
    st, left, right = (np.array(v) for v in zip(*found, strict=True))
    full = (right - left) >= PAIR_FULL * float((right - left).max())
    if full.sum() < 5:
        return None
    st, left, right = st[full], left[full], right[full]
    pair_w = float(np.median(right - left))
    out = []
    for q in (0.25, 0.75):
        slope, icpt = np.polyfit(st, left + q * (right - left), 1)
        u = d + slope * nrm
        u = u / float(np.hypot(*u))
        start = cand.tip + icpt * nrm  # (the half's line at s = 0, followed along u)
        walk = np.arange(-1.5 * width, st.max() + 0.25, 0.5)
        line = start[None, :] + walk[:, None] * u[None, :]
        on = np.flatnonzero(inside(line))
        if not len(on):
            return None
        tip = line[on[0]] + 0.25 * pair_w * u
        path = tip[None, :] + np.arange(0.0, st.max() - walk[on[0]], 1.0)[:, None] * u[None, :]
        out.append(
            replace(
                cand,
                tip=tip,
                direction=u,
                width=0.5 * pair_w,
                tip_width=0.5 * pair_w,
                path=path,
                free=len(path),
                length=max(float(cand.length) - walk[on[0]], float(len(path))),
                lender=None,
            )
        )
    return out


def split_hands(cands: list[TipCandidate]) -> list[list[TipCandidate]]:
    """The candidates of each hand when the film holds two hands side by side.

    Two hands show at least eight strong finger ends (score 4.5 or more, not
    cut, pointing within 35 degrees of the fingers' median direction) in two
    groups across that direction, at least four in each, more than 2.5 digit
    widths apart. Otherwise there is one group: all of `cands`. (The caller
    keeps the split only when each group makes a hand of four digits or more.)

    Returns
    -------
    list of list of TipCandidate
        One or two groups, each in the order of `cands`.
    """
    strong = [c for c in cands if c.score >= 4.5 and not c.cut]
    if len(strong) < 8:
        return [cands]
    # the fingers of both hands point about the same way (thumbs and stray ends do not)
    mean_dir = np.median([c.direction for c in strong], axis=0)
    mean_dir /= np.linalg.norm(mean_dir) + 1e-12
    strong = [c for c in strong if _angle_between(c.direction, mean_dir) < 35.0]
    if len(strong) < 8:
        return [cands]
    across = np.array([-mean_dir[1], mean_dir[0]])
    lateral = np.sort([float(np.dot(c.tip, across)) for c in strong])
    gaps = np.diff(lateral)
    k = 3 + int(np.argmax(gaps[3 : len(gaps) - 3]))  # at least four ends on either side
    ref_w = float(np.median([c.tip_width or c.width for c in strong]))
    if gaps[k] <= 2.5 * ref_w:
        return [cands]
    cut = 0.5 * (lateral[k] + lateral[k + 1])
    first = [c for c in cands if float(np.dot(c.tip, across)) < cut]
    second = [c for c in cands if float(np.dot(c.tip, across)) >= cut]
    return [first, second]


def _base_gaps(fingers: list[TipCandidate], across: np.ndarray) -> np.ndarray | None:
    """Spacing of three fingers' bases across the hand, or None when a base is unknown.

    A finger's base is the proximal half of the part of its skeleton branch
    that is the digit's own midline (up to the web, where the mask widens):
    the bases of neighbouring fingers lie about one finger width apart however
    the fingers splay, so a missing finger leaves a gap twice as wide there.
    """
    # (not for a pair of digits merged in the mask: its branch stops where the pair merges)
    if any(c.free < 2 * c.tip_width or c.width > 1.25 * c.tip_width for c in fingers):
        return None
    # across the hand, the median over the proximal half of the free branch (its very end
    # may already bend towards the junction)
    at = [
        float(np.median(c.path[c.free // 2 : max(c.free // 2 + 1, (9 * c.free) // 10)] @ across))
        for c in fingers
    ]
    return np.abs(np.diff(at))


def _names_with_a_gap(
    ang: np.ndarray, reach: np.ndarray | None = None, base_gaps: np.ndarray | None = None
) -> tuple[str, ...]:
    """Names of a thumb and three fingers, from their tips round the hand (thumb first).

    The fingers' tips lie at about even angles round the hand; where one of
    the gaps between the three is about twice the other, the middle or ring
    finger is missing there (hidden, merged with a neighbour or amputated).
    The fingers' bases (`base_gaps`, from :func:`_base_gaps`) tell this
    better than their tips, which splay, and are used when they are known.
    Otherwise the middle finger, the longest, tells: when the tips' `reach`
    (how far each one lies along the fingers' direction, in finger widths)
    falls steadily away from the thumb, the first finger is the middle one
    and the index is missing; else the little finger is.

    Examples
    --------
    >>> _names_with_a_gap(np.array([-60.0, -20.0, 0.0, 20.0]))
    ('thumb', 'index', 'middle', 'ring')
    >>> _names_with_a_gap(np.array([-60.0, -20.0, 20.0, 40.0]))
    ('thumb', 'index', 'ring', 'little')
    >>> _names_with_a_gap(np.array([-60.0, -20.0, 0.0, 20.0]), np.array([0.0, 3.0, 2.4, 1.0]))
    ('thumb', 'middle', 'ring', 'little')
    >>> _names_with_a_gap(np.array([-60.0, -20.0, 8.0, 30.0]), None, np.array([60.0, 30.0]))
    ('thumb', 'index', 'ring', 'little')
    """
    g1, g2 = abs(float(ang[2] - ang[1])), abs(float(ang[3] - ang[2]))
    if base_gaps is not None:
        g1, g2 = float(base_gaps[0]), float(base_gaps[1])
    if g1 > 1.6 * g2:
        return ("thumb", "index", "ring", "little")
    if g2 > 1.6 * g1:
        return ("thumb", "index", "middle", "little")
    if reach is not None and reach[1] > reach[2] + 0.3 and reach[2] > reach[3]:
        return ("thumb", "middle", "ring", "little")
    return FINGERS[:4]


def _best_set(cands: list[TipCandidate]) -> list[TipCandidate]:
    """Five fingertips, or four when a fifth would add less than a real finger does."""
    five, s5 = _best_set_of(cands, 5)
    four, s4 = _best_set_of(cands, 4)
    if len(five) == 5 and s5 - s4 >= 4.0:
        return five
    return four if four else five


def _same_tip_gap(widths: np.ndarray, scores: np.ndarray) -> np.ndarray:
    """How close two tips may be before they count as two ends of one digit (pairwise).

    :data:`SAME_TIP` times their summed widths: two fingertips' midlines are at least their
    half widths apart. A merged pair's tip (two digits touching along their length, its width
    :data:`MERGED_TIP` times the five best candidates' median or more) has the second
    digit's tip beside it about one digit's width away: for it, the narrower tip's width
    counts twice instead.
    """
    both = SAME_TIP * (widths[:, None] + widths[None, :])
    narrow = 2.0 * SAME_TIP * np.minimum(widths[:, None], widths[None, :])
    merged = widths >= MERGED_TIP * np.median(widths[np.argsort(-scores)[:5]])
    return np.where(merged[:, None] | merged[None, :], narrow, both)


def _best_set_of(cands: list[TipCandidate], size: int) -> tuple[list[TipCandidate], float]:
    """The best set of `size` candidates and its score (all combinations, vectorised)."""
    from itertools import combinations

    if not cands:
        return [], -math.inf
    k = min(size, len(cands))
    combos = np.array(list(combinations(range(len(cands)), k)), dtype=int)
    widths = np.array([c.tip_width or c.width for c in cands])
    scores = np.array([c.score for c in cands])
    tips = np.array([c.tip for c in cands])
    dirs = np.array([c.direction for c in cands])
    gap = np.hypot(*(tips[:, None, :] - tips[None, :, :]).transpose(2, 0, 1))
    gap[np.arange(len(cands)), np.arange(len(cands))] = np.inf
    ends = np.array([c.path[-1] for c in cands])
    # two ends of one digit: one behind the other, or side by side closer than the two
    # digits' half widths (two fingertips' midlines are at least that far apart)
    behind = _in_line_behind(tips, dirs, widths, ends)
    # a fingertip found on the outline beside the digit that lent it its direction (a merged
    # pair, whose midline runs between its two digits) may lie close to that digit's line: it
    # is the pair's second digit, no piece of the pair's own bones cut off behind its tip
    lent = np.array([[c.lender is d for d in cands] for c in cands])
    beside = lent | lent.T
    one_digit = (behind & ~beside) | (gap < _same_tip_gap(widths, scores))
    w = widths[combos]  # (C, k)
    ii, jj = np.triu_indices(k, 1)
    if k > 1:
        min_gap = gap[combos[:, ii], combos[:, jj]].min(axis=1)
        in_line = one_digit[combos[:, ii], combos[:, jj]].any(axis=1)
    else:
        min_gap = np.full(len(combos), np.inf)
        in_line = np.zeros(len(combos), bool)
    # the tips stand apart, side by side (not one on the line behind another: a piece of
    # a digit's own bones, cut off from its tip in the mask, is no second digit), and none
    # is much narrower than the others' median (a little finger's tip is at least 0.6 of
    # it; a film's edge or a scanner's band can be far less)
    ok = (
        (min_gap >= 0.7 * np.median(w, axis=1))
        & ~in_line
        & (w.min(axis=1) >= NARROWEST * np.median(w, axis=1))
    )
    d = dirs[combos]  # (C, k, 2)
    med = np.median(d, axis=1, keepdims=True)
    norms = np.linalg.norm(d, axis=2) * np.linalg.norm(med, axis=2) + 1e-12
    cos = np.sum(d * med, axis=2) / norms
    devs = np.degrees(np.arccos(np.clip(cos, -1, 1)))
    total = (
        scores[combos].sum(axis=1)
        + 3.0 * (w / widths.max()).sum(axis=1)
        - 8.0 * np.log(w).std(axis=1)
        - 0.08 * np.clip(devs - 40.0, 0, None).sum(axis=1)
    )
    total = np.where(ok, total, -np.inf)
    best = int(np.argmax(total))
    if not np.isfinite(total[best]):
        return [], -math.inf
    return [cands[i] for i in combos[best]], float(total[best])


#: No digit's tip is narrower than this share of the median tip width of its set.
NARROWEST = 0.45
#: Two tips closer than this share of their summed widths are two ends of one digit ...
SAME_TIP = 0.35
#: ... unless one is this many times as wide as the likely digits: a merged pair's tip.
MERGED_TIP = 1.6
#: A tip this close (in the narrower tip's widths) to the line running from another tip towards
#: the palm lies behind that tip, on its own digit: the two cannot both be fingertips.
IN_LINE = 0.5


def _in_line_behind(
    tips: np.ndarray, dirs: np.ndarray, widths: np.ndarray, ends: np.ndarray | None = None
) -> np.ndarray:
    """Pairs of tips of which one lies on the other's digit, behind its tip (symmetric).

    Tip j lies behind tip i when it is proximal to it (along i's direction)
    and within :data:`IN_LINE` widths (the narrower of the two tips' `widths`)
    of the line through i along that direction; or when it lies just beyond
    the proximal end of i's skeleton branch (`ends`), within i's width of it
    and past it: the rest of i's digit, cut off from it in the mask at a joint
    space.

    Examples
    --------
    >>> tips = np.array([[10.0, 10.0], [60.0, 12.0], [12.0, 40.0]])
    >>> dirs = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    >>> _in_line_behind(tips, dirs, np.full(3, 20.0)).astype(int).tolist()
    [[0, 1, 0], [1, 0, 0], [0, 0, 0]]
    """
    rel = tips[None, :, :] - tips[:, None, :]  # [i, j]: from tip i to tip j
    along = np.einsum("ijk,ik->ij", rel, dirs)
    lateral = np.abs(rel[..., 0] * dirs[:, None, 1] - rel[..., 1] * dirs[:, None, 0])
    # (the narrower of the two widths: the tip of two digits merged in the mask is twice as
    # wide, and the second digit's tip, beside it, is no piece of it)
    narrower = np.minimum(widths[:, None], widths[None, :])
    behind = (along > 0) & (lateral < IN_LINE * narrower)
    if ends is not None:
        past = tips[None, :, :] - ends[:, None, :]  # from the end of i's branch to tip j
        ahead = np.einsum("ijk,ik->ij", past, dirs)
        behind |= (np.hypot(past[..., 0], past[..., 1]) < widths[:, None]) & (ahead > 0)
    np.fill_diagonal(behind, False)
    return behind | behind.T


def _bilinear(img: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Bilinear samples at (rows, cols), the border replicated beyond the image.

    OpenCV's remap for float32 images (OpenCV 4 resolves the coordinates to 1/32
    pixel), a few times faster than scipy's map_coordinates on short profiles;
    scipy otherwise. The tests check the two agree.
    """
    if img.dtype == np.float32 and 0 < np.size(rows) < 30000:  # remap's maps are < 32767 wide
        mx = np.asarray(cols, np.float32).reshape(1, -1)
        my = np.asarray(rows, np.float32).reshape(1, -1)
        return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
    return ndi.map_coordinates(img, [rows, cols], order=1, mode="nearest")


#: How far (in digit widths) the bone track may stray from the digit's midline (its skeleton).
GUIDE_REACH = 0.2
#: The bone tracker looks for the bone's edges inside the digit's skin (found at each step on a
#: profile 2.5 widths across, as :func:`xrayjoints.joints.skin_edges` finds it): where the track
#: runs to one side of the bone, as along a bent little finger, the skin's step from the ground
#: would otherwise pass for a cortex and hold the track beside the bone.
TRACK_IN_SKIN = True
#: ... on a side that has the ground beside it: its darkest within this share of the way from the
#: darker side's darkest up to its own brightest (a side whose "ground" is the soft tissue between
#: two digits, in the web, is no skin).
SKIN_GROUND = 0.25


def track_axis(
    pixels: npt.NDArray[np.floating],
    tip: np.ndarray,
    direction: np.ndarray,
    width: float,
    *,
    length: float,
    tracked: float | None = None,
    distal_margin: float = 0.9,
    step_widths: float = 0.06,
    guide: np.ndarray | None = None,
) -> tuple[np.ndarray, int]:
    """Follow a digit's bones from the fingertip towards the palm.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Full-resolution, bone-bright image.
    tip : ndarray, shape (2,)
        Start (row, col), full resolution.
    direction : ndarray, shape (2,)
        Unit vector towards the palm.
    width : float
        Finger width, full-resolution pixels.
    length : float
        Length of the axis proximal to `tip`, pixels.
    tracked : float, optional
        Follow the bone for this many pixels, then go straight on (the
        proximal phalanx points at the MCP; in the palm a tracker would be
        drawn to the neighbouring metacarpals). Default: all of `length`.
    distal_margin : float, optional
        The axis starts this many finger widths distal to `tip`.
    step_widths : float, optional
        Tracking step, in finger widths.
    guide : ndarray, shape (K, 2), optional
        The digit's midline from `tip` inwards, full resolution: the part of
        its skeleton branch where it stands alone in the mask. As far as it
        reaches, the track stays within :data:`GUIDE_REACH` widths of it. The
        bones lie in the middle of the digit, so a track that drifts further
        (a curved digit outrunning the track's direction, a neighbour's bone)
        is pulled back. Over the same stretch the bone's edges are looked for
        inside the skin's (:data:`TRACK_IN_SKIN`).

    Returns
    -------
    points : ndarray, shape (N, 2)
        Smoothed (row, col) polyline, from distal to proximal, about one
        sample per 0.05 finger widths.
    tip_index : int
        Index of `tip` in `points`.

    See Also
    --------
    track_axes : several digits at once, with the same result for each.
    """
    return track_axes(
        pixels,
        [TrackStart(tip, direction, width, length, tracked, guide)],
        distal_margin=distal_margin,
        step_widths=step_widths,
    )[0]


@dataclass
class TrackStart:
    """Where and how far :func:`track_axes` follows one digit (see :func:`track_axis`)."""

    tip: np.ndarray
    direction: np.ndarray
    width: float
    length: float
    tracked: float | None = None
    guide: np.ndarray | None = None


def track_axes(
    pixels: npt.NDArray[np.floating],
    starts: Sequence[TrackStart],
    *,
    distal_margin: float = 0.9,
    step_widths: float = 0.06,
) -> list[tuple[np.ndarray, int]]:
    """:func:`track_axis` for several digits (each followed on its own, as by that function).

    The tracking loop is compiled (numba): it is the hot path of a measurement, a
    few hundred steps per digit, each sampling three profiles across the axis
    and scoring every pair of bone edges on them.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Full-resolution, bone-bright image.
    starts : sequence of TrackStart
        Each digit's tip, direction, width, length, tracked stretch and guide.
    distal_margin, step_widths : float, optional
        As for :func:`track_axis`, the same for every digit.

    Returns
    -------
    list of (points, tip_index)
        In the order of `starts`.
    """
    from . import _compiled  # (numba compiles the loop on first use, or loads it from its cache)

    img = np.ascontiguousarray(pixels, dtype=np.float32)
    kernel = _compiled.run_track
    out = []
    for s in starts:
        width = float(s.width)
        step = max(1.0, step_widths * width)
        d0 = np.asarray(s.direction, float)
        d0 = d0 / (float(np.hypot(*d0)) + 1e-12)
        length = float(s.length)
        n_steps = max(0, int(length / step))
        n_tracked = int((length if s.tracked is None else s.tracked) / step)
        g = s.guide
        guide = (
            np.ascontiguousarray(g, dtype=float)
            if g is not None and len(g) > 2
            else np.zeros((0, 2))
        )
        offsets = grid(-BONE_SEARCH * width, BONE_SEARCH * width, 41)
        il, ir, weight = _edge_pairs(offsets, width)
        reach = SKIN_REACH * width
        skin = grid(-reach, reach, 51) if TRACK_IN_SKIN else np.zeros(0)
        pts = np.empty((n_steps + 1, 2))
        state = np.zeros(5)
        count = kernel(
            img,
            float(s.tip[0]),
            float(s.tip[1]),
            float(d0[0]),
            float(d0[1]),
            width,
            step,
            max(0, min(n_steps, n_tracked)),
            guide,
            offsets,
            il,
            ir,
            weight,
            GUIDE_REACH * width,
            skin,
            SKIN_LEVEL,
            SKIN_MARGIN * width,
            SKIN_GROUND,
            pts,
            state,
        )
        track = pts[:count]
        if n_steps > n_tracked and not state[4]:
            track = _straight_on(track, state, width, step, n_steps - n_tracked, img.shape)
        out.append(_finish_track(track, s.direction, width, step, distal_margin))
    return out


def _straight_on(
    track: np.ndarray,
    state: np.ndarray,
    width: float,
    step: float,
    n: int,
    shape: tuple[int, ...],
) -> np.ndarray:
    """The track continued straight for up to `n` steps, along its last stretch, in the image.

    `state` holds the tracker's last point and direction (row, col, d_row, d_col). The
    proximal phalanx points at the MCP: past the tracked stretch the axis goes on along the
    line of its last finger width (in the palm a tracker would be drawn to the neighbouring
    metacarpals).
    """
    h, w = shape[:2]
    at, d = state[:2], state[2:4].copy()
    q = at + step * d
    if not (0 <= q[0] <= h - 1 and 0 <= q[1] <= w - 1):
        return track
    if len(track) > 10:
        d = _line_direction(track[-max(3, int(width / step)) :], d)
    rows = np.cumsum(np.r_[at[0] + step * d[0], np.full(n - 1, step * d[0])])
    cols = np.cumsum(np.r_[at[1] + step * d[1], np.full(n - 1, step * d[1])])
    inside = (rows >= 0) & (rows <= h - 1) & (cols >= 0) & (cols <= w - 1)
    inside[0] = True  # (the first point is taken as it comes)
    stop = int(np.argmin(inside)) if not inside.all() else n
    return np.vstack([track, np.column_stack([rows[:stop], cols[:stop]])])


def _finish_track(
    track: np.ndarray, direction: np.ndarray, width: float, step: float, distal_margin: float
) -> tuple[np.ndarray, int]:
    """The tracked points extended straight beyond the tip and smoothed; the tip's index."""
    # distal extension beyond the skeleton's tip, straight
    d0 = track[min(len(track) - 1, 8)] - track[0]
    d0 = (
        d0 / (np.linalg.norm(d0) + 1e-12)
        if np.linalg.norm(d0) > 0
        else np.asarray(direction, float)
    )
    n_ext = int(distal_margin * width / step)
    ext = track[0] - (np.arange(n_ext, 0, -1)[:, None] * step) * d0[None, :]
    full = np.vstack([ext, track]) if len(ext) else track
    # smooth along the arc (keeps the ends fixed in place)
    sigma = max(1.0, 0.25 * width / step)
    sm = np.column_stack([smooth1d(full[:, k], sigma, mode="nearest") for k in (0, 1)])
    return sm, len(ext)


#: Where the digit's width is measured across its skin: these distances from the skeleton's tip
#: along its midline, in (mask) widths (over the distal and middle phalanges).
SKIN_STATIONS = (1.2, 1.6, 2.0, 2.4)


def skin_width(pixels: npt.NDArray[np.floating], midline: np.ndarray, width: float) -> float | None:
    """The digit's width between its skin edges, measured on profiles across it.

    A mask taken at a threshold of the soft tissue's contrast can keep little
    more than the bones where that contrast is faint (a mottled or faded
    film), and its width is then the bone's. Across the digit, the skin's
    edges are those of :func:`xrayjoints.joints.skin_edges` (the ground on
    each side is the darkest within 1.25 widths); the width is the median
    over :data:`SKIN_STATIONS`.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Full-resolution, bone-bright image.
    midline : ndarray, shape (K, 2)
        The digit's midline from its skeleton's tip inwards (where it stands
        alone in the mask), full resolution.
    width : float
        The digit's width in the mask, full-resolution pixels.

    Returns
    -------
    float or None
        None when the midline is too short for two stations, or no edge is seen.

    Examples
    --------
    >>> img = np.zeros((200, 200), np.float32)
    >>> img[:, 70:130] = 0.4  # soft tissue 60 px wide
    >>> img[:, 85:115] = 1.0  # bone, 30 px wide: all the mask kept
    >>> line = np.column_stack([np.arange(20.0, 180.0), np.full(160, 100.0)])
    >>> abs(skin_width(img, line, 30.0) - 60) < 1.5
    True
    """
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(midline, axis=0).T))])
    offs, sigma = skin_grid(width)
    n = len(offs)
    # the sample points of every station's three parallel profiles, read in one call
    pts = []
    for station in SKIN_STATIONS:
        s = station * width
        if s + 0.2 * width > arc[-1]:
            break
        i = int(np.searchsorted(arc, s))
        j0, j1 = max(0, i - 3), min(len(midline) - 1, i + 3)
        t = midline[j1] - midline[j0]
        t = t / (np.hypot(*t) + 1e-12)
        normal = np.array([-t[1], t[0]])
        for a in (-0.05 * width, 0.0, 0.05 * width):
            pts.append(midline[i] + a * t + offs[:, None] * normal[None, :])
    if len(pts) < 6:
        return None
    q = np.concatenate(pts)
    img = np.asarray(pixels, np.float32)
    profiles = _bilinear(img, q[:, 0], q[:, 1]).reshape(-1, 3, n).mean(axis=1)
    found = []
    for v in smooth1d(profiles, sigma, axis=1):
        left, right = skin_edges(v, offs)
        if left is not None and right is not None:
            found.append(right - left)
    return _median(np.asarray(found)) if len(found) >= 2 else None
