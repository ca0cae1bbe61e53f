"""The pipeline of one image: ``measure(radiograph) -> Measurement``; and lengths from landmarks.

Pure: a :class:`~xrayjoints.io.Radiograph` in, a :class:`Measurement` out.
The stages are :mod:`~xrayjoints.hand` (digit mask), :mod:`~xrayjoints.axes`
(tips, identity, side, axis tracking) and :mod:`~xrayjoints.joints`
(profile and landmarks); lengths follow from the landmarks.
"""

from __future__ import annotations

import math
import re
from collections.abc import Collection
from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any

import cv2
import numpy as np
import pandas as pd

from .anatomy import BONE_LENGTHS_MM, DIGIT_WIDTH_MM, FINGERS, JOINTS
from .axes import (
    DigitAxis,
    TipCandidate,
    TrackStart,
    _angle_between,
    find_tips,
    identify_fingers,
    skin_width,
    split_hands,
    split_pair,
    track_axes,
)
from .errors import NoHandFoundError
from .hand import HandMask, _percentile, digit_mask, film_inside, film_tilt
from .io import Radiograph
from .joints import (
    JOINT_STATIONS,
    NEAR_STATIONS,
    TIP_LEVEL,
    Profile,
    _mc_ratio,
    centre_on_bone,
    locate_cmc,
    locate_landmarks,
    profile_noise,
    refine_along,
    sample_profile,
    tuft_on_bone_line,
)
from .stats import LENGTH_COLUMNS, lengths_from_landmarks

__all__ = [
    "LANDMARK_COLUMNS",
    "LENGTH_COLUMNS",
    "Issue",
    "Landmark",
    "MeasureParams",
    "Measurement",
    "lengths_from_landmarks",
    "measure",
]

#: Columns of ``landmarks.csv`` (SCHEMA.md).
LANDMARK_COLUMNS = ["image", "side", "finger", "landmark", "x", "y", "confidence"]


@dataclass(frozen=True)
class MeasureParams:
    """Options of the measurement.

    Attributes
    ----------
    work_long_side : int
        Long side of the working image used to find the hand, pixels.
    band : float
        Half width of the profile band, as a fraction of the digit's width.
    min_confidence : float
        Landmarks below this confidence are dropped (and reported).
    """

    work_long_side: int = 512
    band: float = 0.1
    min_confidence: float = 0.0

    def __post_init__(self) -> None:
        if self.work_long_side < 128:
            raise ValueError(f"work_long_side must be at least 128, got {self.work_long_side}")
        if not 0 < self.band < 0.5:
            raise ValueError(f"band must be between 0 and 0.5, got {self.band}")
        if not 0 <= self.min_confidence <= 1:
            raise ValueError(f"min_confidence must be in 0..1, got {self.min_confidence}")


@dataclass(frozen=True)
class Landmark:
    """One landmark in image coordinates (x = column, y = row)."""

    finger: str
    name: str
    x: float
    y: float
    confidence: float


@dataclass(frozen=True)
class Issue:
    """A problem worth a row in ``issues.csv``."""

    level: str  # "error" or "warning"
    code: str
    message: str

    @property
    def finger(self) -> str | None:
        """The digit the issue is about, None for the whole image.

        A digit's warning names it first ("the ring's tip ...", "the index (MCP to
        TUFT) ...") or last ("... on the little"); a warning about the image may name
        a digit in passing ("the file says left but the thumb's position says right").

        Examples
        --------
        >>> Issue("warning", "tip-in-tissue", "the ring's tip does not end in the open").finger
        'ring'
        >>> print(Issue("warning", "side-mismatch", "the file says left but the thumb's "
        ...             "position says right; the file's side is used").finger)
        None
        """
        hit = _DIGIT_NAMED.search(self.message)
        return None if hit is None else hit.group(1) or hit.group(2)


#: How a digit's issue names it: at the start of its message, or at its end.
_DIGIT_NAMED = re.compile(rf"^the ({'|'.join(FINGERS)})\b|\bon the ({'|'.join(FINGERS)})$")


@dataclass
class Measurement:
    """What was found on one radiograph.

    Attributes
    ----------
    landmarks : list of Landmark
    side : str or None
    spacing_mm : float or None
    issues : list of Issue
    axes : dict of str to DigitAxis
        The tracked axes (for overlays).
    inverted : bool
        Whether the image was read as a negative and inverted.
    meta : dict
        Details of the reading; ``soft_threshold``: the digits' mask took its
        threshold from their soft tissue (the image-wide one was too high);
        ``film_box``: (top, bottom, left, right), the film cut out of the
        image's uniform margins and read (:func:`xrayjoints.hand.film_inside`),
        when there were any; ``film_tilt``: the angle (degrees) a film turned
        inside the image was turned upright by (:func:`xrayjoints.hand.film_tilt`).
    """

    landmarks: list[Landmark] = field(default_factory=list)
    side: str | None = None
    spacing_mm: float | None = None
    issues: list[Issue] = field(default_factory=list)
    axes: dict[str, DigitAxis] = field(default_factory=dict)
    inverted: bool = False
    meta: dict[str, Any] = field(default_factory=dict)

    def landmarks_table(self, image: str = "") -> pd.DataFrame:
        """``landmarks.csv`` rows."""
        rows = [
            {
                "image": image,
                "side": self.side or "",
                "finger": lm.finger,
                "landmark": lm.name,
                "x": lm.x,
                "y": lm.y,
                "confidence": lm.confidence,
            }
            for lm in self.landmarks
        ]
        return pd.DataFrame(rows, columns=LANDMARK_COLUMNS)

    def lengths_table(self, image: str = "") -> pd.DataFrame:
        """``lengths.csv`` rows."""
        return lengths_from_landmarks(self.landmarks_table(image), self.spacing_mm)


#: The mask's threshold may reach this share of the digits' soft-tissue level ...
SOFT_CEILING = 0.65
#: ... above it, it is set to this share.
SOFT_SHARE = 0.35


def _soft_tissue_level(hm: HandMask, fingers: dict[str, TipCandidate]) -> float | None:
    """The top-hat of the digits' soft tissue: at their pulps, the median over the digits.

    The first third of a width of each skeleton branch lies in the fingertip's
    pulp, soft tissue without bone. None with fewer than three digits.
    """
    if len(fingers) < 3:
        return None
    levels = []
    for c in fingers.values():
        pts = c.path[: max(2, int(0.3 * c.width))]
        r = np.clip(np.round(pts[:, 0]).astype(int), 0, hm.tophat.shape[0] - 1)
        col = np.clip(np.round(pts[:, 1]).astype(int), 0, hm.tophat.shape[1] - 1)
        levels.append(float(np.median(hm.tophat[r, col])))
    level = float(np.median(levels))
    return level if level > 1e-4 else None


#: Soft tissue lies just outside the mask when the top-hat there is above this share of the
#: mask's threshold: the threshold cut the digits' soft tissue away.
SOFT_RIM = 0.5


def _beside_the_tips(hm: HandMask, fingers: dict[str, TipCandidate]) -> float:
    """The top-hat just outside the mask round the fingertips (median; 0 without any).

    A band 2-5 working pixels wide outside the mask, within a digit's width of
    each named tip. Where the mask holds the soft tissue, this is background,
    near zero; where the threshold has cut the soft tissue away and left the
    bones, it is the soft tissue's edge.
    """
    if not fingers:
        return 0.0
    m = hm.mask.astype(np.uint8)
    inner = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5)))
    outer = cv2.dilate(m, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (11, 11)))
    near = np.zeros_like(m)
    for c in fingers.values():
        cv2.circle(near, (int(c.tip[1]), int(c.tip[0])), max(1, int(c.width)), 1, -1)
    sel = (outer > 0) & (inner == 0) & (near > 0)
    return float(np.median(hm.tophat[sel])) if sel.any() else 0.0


def _find_fingers(
    pixels: np.ndarray, params: MeasureParams, log_scale: bool = False
) -> tuple[HandMask, dict, str | None, float, int]:
    """Mask, named fingertips, side, identity confidence and the number of hands seen."""
    hm = digit_mask(pixels, long_side=params.work_long_side, log_scale=log_scale)
    cands = find_tips(hm)
    named = identify_fingers(cands)
    # (on a log scale the soft tissue stands out already: no second mask)
    level = None if log_scale else _soft_tissue_level(hm, named[0])
    if level is not None and (
        hm.threshold > SOFT_CEILING * level
        or _beside_the_tips(hm, named[0]) > SOFT_RIM * hm.threshold
    ):
        # the image's statistics (a hand that fills the film, a mottled film) lift the
        # threshold up to the digits' own soft tissue, and the mask keeps little more than
        # the bones: take the mask again at a fixed share of the soft tissue's level
        hm = digit_mask(
            pixels, long_side=params.work_long_side, threshold=SOFT_SHARE * level, like=hm
        )
        cands = find_tips(hm)
        named = identify_fingers(cands)
    groups = split_hands(cands)
    if len(groups) == 2:
        # two hands on the film: the one with the better finger set is measured
        sets = [identify_fingers(g) for g in groups]
        if all(len(fingers) >= 4 for fingers, _, _ in sets):
            fingers, side, conf = max(sets, key=lambda s: sum(c.score for c in s[0].values()))
            return hm, fingers, side, conf, 2
    fingers, side, conf = named
    return hm, fingers, side, conf, 1


#: An image (or the film cut out of it) narrower than this, pixels, holds no hand.
MIN_SIDE = 32


def measure(radiograph: Radiograph, params: MeasureParams | None = None) -> Measurement:
    """Measure the finger joints on one radiograph.

    A film turned inside the image on a flat surround is first turned upright
    (:func:`xrayjoints.hand.film_tilt`), and a film smaller than the image (padded,
    or scanned on a larger bed) cut out of its uniform margins
    (:func:`xrayjoints.hand.film_inside`); the film is read as if it filled the
    image, and the landmarks mapped back. The image is read
    once with the digits' mask on a linear grey scale. A
    reading with doubts (missing fingers or joints, implausible proportions,
    uncertain identity) or one whose mask needed the soft tissue's own
    threshold is read again on a log grey scale, and the second reading is
    kept (with a ``faint-soft-tissue`` warning) when it is the clearer one.
    A reading still doubtful, or one of an image whose grey levels are skewed
    to the dark end, is compared with the image read as a negative, inverted and
    read as a positive is, second readings and all (kept with an ``inverted``
    warning when that is the better reading); an image skewed to the bright
    end, as radiographs are, never is. A finger whose axis starts inside the
    hand gets a ``tip-in-tissue`` warning (:func:`_tips_in_tissue`), and each digit
    measured where three of the five were lost a ``partial-reading`` one
    (:func:`_partial_reading`); where three digits have doubts of their own, the
    others get a ``doubtful-hand`` one (:func:`_doubtful_hand`). A thumb and three fingers
    of which one is :data:`PAIR_WIDE` times as wide as it should be are measured again with it split
    into two touching fingers (:func:`_wide_pair`; kept, with a ``pair-split`` warning, when
    the five then agree: :func:`_split_agrees`), or else named again by their lengths
    (:func:`_names_by_length`).

    Parameters
    ----------
    radiograph : Radiograph
        Bone-bright pixels (see :func:`xrayjoints.io.load_radiograph`).
    params : MeasureParams, optional

    Returns
    -------
    Measurement

    Raises
    ------
    NoHandFoundError
        If no digit could be found.
    """
    params = params or MeasureParams()
    pixels = np.asarray(radiograph.pixels, dtype=np.float32)
    if pixels.ndim != 2 or min(pixels.shape) < MIN_SIDE:
        raise NoHandFoundError(f"the image is too small to hold a hand ({pixels.shape})")
    pixels, to_image, meta = _the_film(pixels)
    skew = _skewness(pixels)  # (once: every reading below asks for it)
    result = _measure_readings(radiograph, pixels, params, skew)
    result.issues += _tips_in_tissue(result, pixels)
    _reject_misplaced(result)
    result.issues += _partial_reading(result)
    result.issues += _doubtful_hand(result)
    if meta:
        result = _mapped(result, to_image)
        result.meta.update(meta)
    return result


#: A turned film is read this many pixels inside its edges (its last pixels blend with the fill).
TILT_INSET = 2


def _the_film(pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """The film to read in `pixels`, the affine back to them, and what was done.

    The affine is 2 x 3, on (x, y), from the film read to `pixels`; what was done is
    ``film_tilt`` and ``film_box`` (:class:`Measurement`'s ``meta``), empty when the image
    is read as it is.

    A film turned inside the image on a flat surround (scanned askew, turned onto a constant
    fill; :func:`xrayjoints.hand.film_tilt`) is turned upright, :data:`TILT_INSET` pixels
    inside its edges; else a film smaller than the image (padded, scanned on a larger bed;
    :func:`xrayjoints.hand.film_inside`) is cut out of its margins, unless what is left is
    under :data:`MIN_SIDE` pixels (a speck on a blank image: read whole, and found to hold
    no hand). The film is then read as if it filled the image: the digits' mask is found by
    sizes and statistics relative to the image, and its border band clears the film's edges.
    """
    meta: dict[str, Any] = {}
    tilt = film_tilt(pixels)
    if tilt is not None:
        (cx, cy), (fw, fh), angle = tilt
        size = (
            max(MIN_SIDE, int(fw) - 2 * TILT_INSET),
            max(MIN_SIDE, int(fh) - 2 * TILT_INSET),
        )
        turn = cv2.getRotationMatrix2D((cx, cy), angle, 1.0)
        turn[:, 2] += (size[0] / 2 - cx, size[1] / 2 - cy)
        upright = cv2.warpAffine(
            pixels, turn, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        meta["film_tilt"] = angle
        # (upright, the film is already cut to its rectangle)
        return upright, cv2.invertAffineTransform(turn), meta
    box = film_inside(pixels)
    if box is None or min(box[1] - box[0], box[3] - box[2]) < MIN_SIDE:
        return pixels, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), meta
    top, bottom, left, right = box
    meta["film_box"] = list(box)
    shift = np.array([[1.0, 0.0, left], [0.0, 1.0, top]])
    return np.ascontiguousarray(pixels[top:bottom, left:right]), shift, meta


#: A reading that measured a digit where at least this many of the hand's digits were missing
#: or without joints (``finger-missing``, ``joints-not-found``) is a partial one.
PARTIAL_FAILED = 3


def _partial_reading(m: Measurement) -> list[Issue]:
    """A ``partial-reading`` warning for each digit measured in a reading that lost most others.

    Where :data:`PARTIAL_FAILED` of the five digits were not found, gave no
    joints, or gave them only among dips that barely stand out of the noise
    (``faint-joints``), the image was mostly not read as a hand (a band of film taken for
    the digits, a hand turned far, a faded film), and nothing checks the
    remaining ones: neither their identity (they are named by their place
    among the digits found) nor their lengths against the hand's. On 17
    robustness copies of the real films, before turned films were turned upright,
    this flagged 6 fingers, 4 of them more than 15 % off, 3 of those with no other
    warning (DHA 5245 turned 30 and 60 degrees); those copies now read right.
    """
    failed = _digits_with(m, {"finger-missing", "joints-not-found", "finger-rejected"})
    weak = failed | _digits_with(m, {"faint-joints"})
    if len(weak) < PARTIAL_FAILED:
        return []
    measured = [f for f in _measured_digits(m) if f not in failed]
    return [
        Issue(
            "warning",
            "partial-reading",
            f"the {f} was measured where {len(weak)} of the hand's five digits were "
            "not, or only faintly: which digit it is, and its lengths, are unconfirmed",
        )
        for f in measured
    ]


#: A hand where this many of its five digits carry a doubt of their own (:data:`_OWN_DOUBTS`) ...
DOUBTFUL_DIGITS = 3
#: ... the doubts a digit's own warnings raise about its joints, its length or its identity.
_OWN_DOUBTS = frozenset(
    {
        "finger-missing",
        "joints-not-found",
        "faint-joints",
        "landmark-missing",
        "implausible-ratio",
        "implausible-length",
        "length-from-hand",
        "tip-in-tissue",
        "tip-off-line",
    }
)


def _doubtful_hand(m: Measurement) -> list[Issue]:
    """A ``doubtful-hand`` warning for each digit with no doubt of its own in a doubtful hand.

    Where :data:`DOUBTFUL_DIGITS` of the five digits have doubts of their own
    (lost, faint, implausible, chosen again, a tip inside the hand or off the
    digit's line), the hand as a whole was likely misread, and the digits named
    by their place among the others may carry the wrong names: hard phantoms
    16011, 16012, 13017 and 45037 had a finger named one over, 12-25 mm off,
    with no warning of its own (so had RSNA 1405 turned 30 degrees with its edges
    replicated). Digits already flagged by :func:`_partial_reading` are left alone.
    """
    doubted = _digits_with(m, _OWN_DOUBTS)
    if len(doubted) < DOUBTFUL_DIGITS:
        return []
    partial = _digits_with(m, {"partial-reading"})
    return [
        Issue(
            "warning",
            "doubtful-hand",
            f"the {f} has no doubt of its own, but {len(doubted)} of the hand's five digits "
            "do: which digit it is, and its lengths, are unconfirmed",
        )
        for f in _measured_digits(m)
        if f not in doubted and f not in partial
    ]


def _digits_with(m: Measurement, codes: Collection[str]) -> set[str]:
    """The digits that issues of `m` with one of `codes` are about."""
    return {i.finger for i in m.issues if i.code in codes and i.finger}


def _measured_digits(m: Measurement) -> list[str]:
    """The digits with a landmark in `m`, thumb first."""
    return [f for f in FINGERS if any(lm.finger == f for lm in m.landmarks)]


def _mapped(m: Measurement, affine: np.ndarray) -> Measurement:
    """`m` with its landmarks and axes mapped by `affine` (2 x 3, on (x, y))."""
    a, t = affine[:, :2], affine[:, 2]
    moved = []
    for lm in m.landmarks:
        x, y = a @ [lm.x, lm.y] + t
        moved.append(Landmark(lm.finger, lm.name, float(x), float(y), lm.confidence))
    m.landmarks = moved

    def rows_cols(points: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray((points[:, ::-1] @ a.T + t)[:, ::-1])

    for axis in m.axes.values():
        axis.points = rows_cols(axis.points)
        if axis.metacarpal is not None:
            axis.metacarpal = rows_cols(axis.metacarpal)
    return m


def _measure_readings(
    radiograph: Radiograph,
    pixels: np.ndarray,
    params: MeasureParams,
    skew: float,
    *,
    negative: bool = False,
) -> Measurement:
    """The readings of `pixels` (grey levels' skewness `skew`), or of their negative.

    A linear reading, and the log-scale one when it has doubts or its soft tissue was
    faint. The image as it is (`negative` False) is then compared with its negative
    (:func:`_or_its_negative`), which this function reads too, second readings and all.
    """
    try:
        result = _measure_once(
            radiograph, pixels, params, log_scale=False, negative=negative, skew=skew
        )
    except NoHandFoundError:
        # the linear mask may have kept nothing finger-like of a faint film: the log one
        # is the last try
        again = _measure_once(
            radiograph, pixels, params, log_scale=True, negative=negative, skew=skew
        )
        again.issues.insert(0, _FAINT)
        return again
    faint = bool(result.meta.get("soft_threshold"))
    if _doubts(result) > 0 or faint:
        # faint soft tissue (a faded film, a steep grey scale) may have been lost from the
        # digits' mask, leaving bones and markers: find the digits again on a log scale,
        # where the soft tissue stands out. That reading is kept when it has fewer doubts,
        # or as few when the soft tissue was faint and its fingertips end more clearly in
        # the background; never when its "fingertips" lie in the palm.
        try:
            again = _measure_once(
                radiograph, pixels, params, log_scale=True, negative=negative, skew=skew
            )
        except NoHandFoundError:
            again = None
        if again is not None:
            open_1, open_2 = _tips_in_the_open(result, pixels), _tips_in_the_open(again, pixels)
            sure_1, sure_2 = _sureness(result), _sureness(again)
            # (a reading whose joints are much clearer may end its tips less in the open: the
            # first one's "digits" may then be a film's edge, or a finger's side)
            surer = sure_2 > sure_1 + SURER
            fewer = _doubts(again) < _doubts(result) and (open_2 <= open_1 + 0.1 or surer)
            clearer = faint and _doubts(again) == _doubts(result) and open_2 < open_1 - 0.05
            # (nor when its "tufts" are darker than the ground: a positive read inverted; nor
            # when its joints are much less clear: a marker or a finger's two sides taken for
            # digits can leave no doubt)
            if (
                not (fewer or clearer)
                or open_2 < NONSENSE_OPEN
                or sure_2 < sure_1 - SURER
                or _lengths_worse(result, again)
            ):
                again = None
        if again is not None:
            again.issues.insert(0, _FAINT)
            result = again
    if not negative and not result.inverted:
        result = _or_its_negative(radiograph, pixels, params, result, skew)
    return result


def _or_its_negative(
    radiograph: Radiograph,
    pixels: np.ndarray,
    params: MeasureParams,
    result: Measurement,
    skew: float,
) -> Measurement:
    """The reading of the image as a negative, when that is the better one; else `result`.

    A negative's bright gaps between the fingers can pass for digits (with cut
    tips and impossible joints). A doubtful or nonsensical reading, or any
    reading of an image whose grey levels are skewed to the dark end, is
    compared with the image read inverted; never the reading of an image
    skewed to the bright end by more than :data:`POSITIVE_SKEW`, as every
    radiograph is (a faded film's inverted reading can look the clearer).
    `skew` is the image's :func:`_skewness`.
    """
    open_pos = _tips_in_the_open(result, pixels)
    nonsense = open_pos < NONSENSE_OPEN  # "tufts" darker than the ground
    # a radiograph's grey levels are skewed towards the bright end (a large dark field of air
    # and a tail of bone); a negative's towards the dark end
    if skew > POSITIVE_SKEW:  # clearly a positive, however doubtful its reading
        return result
    dark_tail = skew < -NEGATIVE_SKEW
    if _doubts(result) > 0 or nonsense or dark_tail:
        # the negative read as a positive is, second readings and all (a negative of a
        # faded film needs the log scale as much as the film does)
        try:
            neg = _measure_readings(radiograph, pixels, params, skew, negative=True)
        except NoHandFoundError:
            neg = None
        if neg is not None:
            # (a reading whose "tufts" are darker than the ground is nonsense: its measure
            # of openness is negative, and as bad as a positive one of that size)
            open_pos = abs(open_pos)
            open_neg = _tips_in_the_open(neg, pixels)
            if open_neg < NONSENSE_OPEN:
                return result
            d_pos, d_neg = _doubts(result), _doubts(neg)
            if (
                (dark_tail and d_neg < d_pos)
                or (dark_tail and d_neg == d_pos and _sureness(neg) > _sureness(result))
                or (nonsense and d_neg <= d_pos)
                or d_neg + 2 * NEGATIVE_MARGIN <= d_pos
                or (d_neg == 0 and d_pos >= NEGATIVE_MARGIN and abs(open_neg) <= open_pos + 0.1)
            ):
                return neg
    return result


#: A reading whose tips are this much darker than the ground (relative to their tufts) is
#: nonsense: its "tufts" are darker than the ground (see :func:`_tips_in_the_open`).
NONSENSE_OPEN = -0.2
#: A second reading whose landmarks' mean confidence (:func:`_sureness`) is this much lower
#: than the first's is not kept, however few its doubts; one this much higher is kept with
#: fewer doubts even when its tips end less in the open. Readings of the 23 real films (22
#: copies each) and 160 phantoms: 0.08-0.12 give the same choices.
SURER = 0.1
#: A negative reading replaces a positive one with at least this many fewer doubts.
NEGATIVE_MARGIN = 2.0
#: An image whose grey levels' skewness is below minus this looks like a negative (every one
#: of 23 real films and 160 phantoms is skewed positively, by 0.25 or more).
NEGATIVE_SKEW = 0.15
#: ... and an image skewed positively by more than this is never read as a negative.
POSITIVE_SKEW = 0.25


def _skewness(pixels: np.ndarray) -> float:
    """Skewness of the grey levels (every 16th pixel each way: it runs on every image)."""
    from scipy.stats import skew  # (here: scipy.stats is slow to import, and rarely needed)

    step = max(1, min(16, min(pixels.shape) // 64))
    return float(skew(np.asarray(pixels[::step, ::step], np.float64).ravel()))


def _lengths_worse(first: Measurement, second: Measurement) -> bool:
    """Whether a second reading's digits disagree in length where the first's agree.

    The first reading's MCP->TUFT lengths agree (:func:`_length_spread` within ``log``
    :data:`ODD_WARN`), the second's do not, and it measures no more digits: its fewer
    doubts come from digits that are not the hand's (RSNA 1643 turned 45 degrees and read
    turned: on the log scale, film edges taken for fingers, all 70-680 px off, with
    ``implausible-length`` warnings, which count as no doubt, against a cut little finger).
    """
    return (
        _lengths_agree(first.landmarks)
        and not _lengths_agree(second.landmarks)
        and len(_measured_digits(second)) <= len(_measured_digits(first))
    )


_INVERTED = Issue("warning", "inverted", "the image looks like a negative; it was inverted")
_FAINT = Issue(
    "warning",
    "faint-soft-tissue",
    "the digits were found on a logarithmic grey scale (faint soft tissue)",
)

#: issues.csv codes that make a reading of an image doubtful, and how much (others: none)
_DOUBT = {
    "finger-missing": 2.0,
    "joints-not-found": 2.0,
    "faint-joints": 1.0,
    "landmark-missing": 1.0,
    "implausible-ratio": 1.0,
    "uncertain-identity": 1.0,
    "finger-cut": 1.0,
    "length-from-hand": 0.5,
}


def _doubts(m: Measurement) -> float:
    """How doubtful a reading is: its warnings, weighted by what they cost the digits."""
    return sum(_DOUBT.get(i.code, 0.0) for i in m.issues)


def _sureness(m: Measurement) -> float:
    """The mean confidence of a reading's landmarks (0 without any)."""
    return float(np.mean([lm.confidence for lm in m.landmarks])) if m.landmarks else 0.0


def _open_ratios(m: Measurement, pixels: np.ndarray, *, half: int = 0) -> dict[str, float]:
    """How bright it is just beyond each fingertip, relative to its tuft (0: background).

    Per digit whose TIP and axis start are in the picture: (beyond - ground) /
    (tuft - ground), "beyond" where its axis starts (about half a width beyond
    the skin), with the image's 5th percentile as ground (of the image as read:
    inverted for a negative). Each of the two is one pixel's value or, with
    `half`, the mean of the square of ``2 * half + 1`` pixels around it.
    """
    if m.inverted:
        pixels = 1.0 - pixels
    ground = _percentile(pixels[::8, ::8], 5)  # (a sparse sample: this runs always)
    ratios = {}
    for finger, axis in m.axes.items():
        tuft = next((lm for lm in m.landmarks if lm.finger == finger and lm.name == "TUFT"), None)
        # (nothing to see where the axis starts beyond the image, or for a digit cut by its
        # border, which has no TIP)
        cut = not any(lm.finger == finger and lm.name == "TIP" for lm in m.landmarks)
        if tuft is None or cut or not len(axis.points):
            continue
        r, c = np.round(axis.points[0]).astype(int)
        if not (0 <= r < pixels.shape[0] and 0 <= c < pixels.shape[1]):
            continue
        ty = int(np.clip(round(tuft.y), 0, pixels.shape[0] - 1))
        tx = int(np.clip(round(tuft.x), 0, pixels.shape[1] - 1))
        inside = _box_mean(pixels, ty, tx, half) - ground
        ratios[finger] = (_box_mean(pixels, r, c, half) - ground) / max(inside, 1e-3)
    return ratios


def _box_mean(a: np.ndarray, r: int, c: int, half: int) -> float:
    """The mean of `a` over the square of ``2 * half + 1`` pixels round (r, c) (in the image)."""
    return float(a[max(0, r - half) : r + half + 1, max(0, c - half) : c + half + 1].mean())


def _tips_in_the_open(m: Measurement, pixels: np.ndarray) -> float:
    """How bright it is just beyond the fingertips, relative to their tufts (0: background).

    A fingertip ends in the open: the axis starts in the background, about
    half a width beyond the skin. A reading whose "fingertips" lie in the palm
    (the ends of metacarpals taken for digits) starts its axes in soft tissue.
    The mean of :func:`_open_ratios` over the digits (1.0 without any).
    """
    ratios = list(_open_ratios(m, pixels).values())
    return float(np.mean(ratios)) if ratios else 1.0


#: A finger's tip is in tissue when beyond it is brighter, by this share of its tuft over the
#: ground, than beyond the hand's other digits (:func:`_open_ratios`). On the 23 real films as
#: stored, no finger is more than 0.2 above its hand's; ends in the palm taken for a finger on
#: the phantoms are 0.3-0.8 above.
TIP_IN_TISSUE = 0.3
#: ... both brightnesses the mean of a square this many pixels each way from the point (one pixel
#: of a noisy film is not enough: on a faded copy of the real films it flagged 12 fingers measured
#: within 9 % of their length).
TIP_WINDOW = 3


def _tips_in_tissue(m: Measurement, pixels: np.ndarray) -> list[Issue]:
    """A ``tip-in-tissue`` warning for each finger whose tip does not end in the open.

    That is, :func:`_open_ratios` (over :data:`TIP_WINDOW`) is more than
    :data:`TIP_IN_TISSUE` above the median of the hand's other digits'.

    Its axis then starts inside the hand (the palm between two digits, a neighbour's side):
    the "finger" may be something else (two fingers that touch along their length leave one
    of them without a tip of its own). The thumb is left out: its tip lies over the soft
    tissue of the hand in many views. The warning marks the finger for a look at the
    overlay; it does not count as a doubt of the reading (:func:`_doubts`).
    """
    ratios = _open_ratios(m, pixels, half=TIP_WINDOW)
    out = []
    for finger, ratio in ratios.items():
        others = [v for f, v in ratios.items() if f != finger]
        if finger == "thumb" or not others:
            continue
        if ratio - float(np.median(others)) > TIP_IN_TISSUE:
            out.append(
                Issue(
                    "warning",
                    "tip-in-tissue",
                    f"the {finger}'s tip does not end in the open (its axis starts inside the "
                    "hand); check the overlay",
                )
            )
    return out


def _reject_misplaced(m: Measurement) -> None:
    """Drop the landmarks of each finger whose tip lies in tissue and whose length is odd.

    Either doubt alone is common on a correct finger: a ``tip-in-tissue`` finger
    may end beside a neighbour's tip or under a marker, an odd length
    (``implausible-length``, or ``length-from-hand`` where the joints were chosen again
    to fit the hand) may be a joint missed. Both together are another thing taken for
    the finger: the stem or fork of two fingers that touch along their length, whose
    second tip was never found. On hard phantoms of seeds 63000-63199, 13000, 31000
    and 32000, all 9 such fingers lie 13-81 mm off (median), against 16 of 16 correct
    fingers with ``tip-in-tissue`` alone; on the robustness copies of the 23 real films
    no finger carries both. The finger is reported with a ``finger-rejected`` warning
    instead (its axis left out of the overlay too), so that no wrong J enters the
    statistics.
    """
    odd = _digits_with(m, {"implausible-length", "length-from-hand"})
    for finger in sorted(_digits_with(m, {"tip-in-tissue"}) & odd, key=FINGERS.index):
        m.landmarks = [lm for lm in m.landmarks if lm.finger != finger]
        m.axes.pop(finger, None)
        m.issues.append(
            Issue(
                "warning",
                "finger-rejected",
                f"the {finger}'s tip lies inside the hand and its length disagrees with the "
                "hand's (two fingers touching along their length, or something else taken "
                "for it): it is not reported",
            )
        )


def _unmeasured(m: Measurement) -> Measurement:
    """A copy of a reading as it stood before its digits were measured (its own lists)."""
    return replace(m, issues=list(m.issues), meta=dict(m.meta), axes={})


def _measure_once(
    radiograph: Radiograph,
    pixels: np.ndarray,
    params: MeasureParams,
    *,
    log_scale: bool,
    negative: bool = False,
    skew: float | None = None,
) -> Measurement:
    """One reading of the image, with the digits' mask on a linear or a log grey scale.

    With `negative`, the image is read inverted (as a negative) outright;
    otherwise it is inverted only when its own reading finds too little and the
    inverted one clearly more, and its grey levels (`skew`, their :func:`_skewness`,
    computed here when not given) are not skewed to the bright end.
    """
    result = Measurement(spacing_mm=radiograph.spacing_mm)
    if negative:
        pixels = 1.0 - pixels
        result.inverted = True
        result.issues.append(_INVERTED)
    hm, fingers, side, conf, hands = _find_fingers(pixels, params, log_scale)
    quality = sum(c.score for c in fingers.values())
    # (never for an image whose grey levels are skewed to the bright end, as a radiograph's are:
    # the inverted reading of a positive finds "digits" in the gaps between the fingers)
    if (
        not negative
        and (len(fingers) < 5 or quality < 5 * 5.0)
        and (_skewness(pixels) if skew is None else skew) < POSITIVE_SKEW
    ):
        # perhaps a negative (inverted) radiograph: the hand dark on a bright ground
        hm_i, fingers_i, side_i, conf_i, hands_i = _find_fingers(1.0 - pixels, params, log_scale)
        quality_i = sum(c.score for c in fingers_i.values())
        if quality_i > 1.5 * quality and len(fingers_i) >= 4 and quality_i >= 4 * 5.0:
            pixels = 1.0 - pixels
            hm, fingers, side, conf, hands = hm_i, fingers_i, side_i, conf_i, hands_i
            result.inverted = True
            result.issues.append(_INVERTED)
    if len(fingers) < 2:
        raise NoHandFoundError(
            "no hand found: fewer than two finger-like shapes (is this a PA hand radiograph?)"
        )
    if hands == 2:
        result.issues.append(
            Issue(
                "warning",
                "two-hands",
                f"the image holds two hands; only one ({side or 'side unknown'}) was measured",
            )
        )
    # whether the mask's threshold came from the soft tissue (a faint reading)
    result.meta["soft_threshold"] = bool(hm.given)
    file_side = radiograph.side
    result.side = file_side or side
    if file_side and side and file_side != side and conf > 0.6:
        result.issues.append(
            Issue(
                "warning",
                "side-mismatch",
                f"the file says {file_side} but the thumb's position says {side}; "
                "the file's side is used",
            )
        )
    if conf < 0.3:
        result.issues.append(
            Issue("warning", "uncertain-identity", "which finger is which is uncertain")
        )
    fresh = _unmeasured(result)
    named, named_first = _measure_named(result, pixels, hm, fingers, conf, params)
    pair = _wide_pair(fingers, hm)
    if pair is not None:
        # two fingers touching along their length, one wide digit in the mask: measured again
        # as two, and kept when all five digits are then measured and their lengths agree
        wide, split, halves = pair
        again, _first = _measure_named(_unmeasured(fresh), pixels, hm, split, conf, params)
        if _split_agrees(again, halves):
            again.issues.append(
                Issue(
                    "warning",
                    "pair-split",
                    f"two fingers touching along their length made one digit (taken for the "
                    f"{wide}): measured as the {' and the '.join(halves)}; check the overlay",
                )
            )
            return again
    # (the names are judged by the lengths as first measured: a finger's joints chosen again
    # with the length its name asks for, `length-from-hand`, would fit that name)
    renamed = _names_by_length(fingers, named_first)
    if renamed is not None:
        # a thumb and three fingers whose lengths say the gap lies elsewhere: measured again
        # with those names, and kept when its lengths then agree (none as odd as an
        # implausible-length's), and clearly better than before
        again, again_first = _measure_named(fresh, pixels, hm, renamed, conf, params)
        if _renamed_agree(named_first, again_first):
            missing = next(f for f in FINGERS if f not in renamed)
            again.issues.append(
                Issue(
                    "warning",
                    "names-from-lengths",
                    f"the fingers were named by their lengths: the {missing} is taken as the "
                    f"missing one (their tips alone said the "
                    f"{next(f for f in FINGERS if f not in fingers)}); check the overlay",
                )
            )
            return again
    return named


#: Each digit's usual width over the index's (the ratios the hand's digits are compared by).
_WIDTH_SHARE = {f: DIGIT_WIDTH_MM[f][0] / DIGIT_WIDTH_MM["index"][0] for f in FINGERS}


def _as_others_give(values: dict[str, float]) -> dict[str, float]:
    """Each digit's value as the hand's other digits give it: the median of theirs.

    (A digit alone gives its own.) For widths divided by the usual width ratios
    (:data:`_WIDTH_SHARE`), the width each digit should have, in those units.
    """
    return {
        f: float(np.median([u for g, u in values.items() if g != f] or [values[f]])) for f in values
    }


#: A finger whose mask is this many times as wide as the hand's other fingers give for it (with
#: the usual width ratios), in a hand with one finger missing, is two fingers touching along
#: their length (:func:`xrayjoints.axes.split_pair`). Two touching fingers overlap a little in
#: the projection: realistic phantom 65040's pair was 1.59 times as wide, and at 1.6 it was not
#: split. At 1.45 no phantom of the hard and realistic sets measured loses a point (the split is
#: kept only when the five digits then agree: :func:`_split_agrees`).
PAIR_WIDE = 1.45


def _wide_pair(
    fingers: dict[str, TipCandidate], hm: HandMask
) -> tuple[str, dict[str, TipCandidate], list[str]] | None:
    """A thumb and three fingers of which one is two: its name, the five named, the two's names.

    The two halves of the wide finger (:data:`PAIR_WIDE`) and the other four digits are
    named again round the hand (:func:`xrayjoints.axes.identify_fingers`); None when no
    finger is that wide, the pair does not split, or the five are not named as five.
    """
    named = [f for f in FINGERS[1:] if f in fingers]
    if "thumb" not in fingers or len(named) != 3:
        return None
    unit = {f: fingers[f].width / _WIDTH_SHARE[f] for f in named}
    given = _as_others_give(unit)
    ratio = {f: unit[f] / given[f] for f in named}
    wide = max(ratio, key=ratio.get)
    if ratio[wide] < PAIR_WIDE or fingers[wide].cut:
        return None
    halves = split_pair(fingers[wide], hm.mask)
    if halves is None:
        return None
    cands = [c for f, c in fingers.items() if f != wide] + halves
    split, _side, _conf = identify_fingers(cands)
    names = [f for f, c in split.items() if any(c is h for h in halves)]
    if len(split) != 5 or len(names) != 2:
        return None
    return wide, split, names


#: The two fingers of a split pair have their joints at least this many of their widths apart
#: (touching fingers about one; the halves of one finger would follow the same bones).
PAIR_APART = 0.5


def _split_agrees(m: Measurement, halves: Collection[str]) -> bool:
    """Whether a hand measured with a pair split is kept.

    All five digits are measured, each with its joints and TUFT; their lengths agree
    (:func:`_lengths_agree`); and the two `halves`
    followed two fingers: each of their joints (MCP, PIP, DIP) lies
    :data:`PAIR_APART` of their widths or more from the other's.
    """
    at = {(lm.finger, lm.name): np.array([lm.x, lm.y]) for lm in m.landmarks}
    if not all((f, j) in at for f in FINGERS for j in (*JOINTS[f], "TUFT")):
        return False
    if not _lengths_agree(m.landmarks):
        return False
    a, b = halves  # (the two halves' names)
    apart = PAIR_APART * 0.5 * (m.axes[a].width + m.axes[b].width)
    return all(float(np.hypot(*(at[a, j] - at[b, j]))) >= apart for j in ("MCP", "PIP", "DIP"))


def _measure_named(
    result: Measurement,
    pixels: np.ndarray,
    hm: HandMask,
    fingers: dict[str, TipCandidate],
    conf: float,
    params: MeasureParams,
) -> tuple[Measurement, list[Landmark]]:
    """Measure the named digits into `result` (its issues so far kept): axes, joints, CMC.

    Returns `result` and the landmarks as first chosen, before any digit of odd length had
    its joints chosen again with the length the hand gives it (``length-from-hand``), and
    without the CMCs.
    """
    # a digit's mask can be partly lost (touching neighbours, faint soft tissue): check each
    # width against the hand's other digits and the usual width ratios between digits
    seen = _digit_widths(pixels, fingers, hm.scale)
    unit = {f: seen[f] / _WIDTH_SHARE[f] for f in fingers}
    given = _as_others_give(unit)
    widths = {}
    for finger in (f for f in FINGERS if f in fingers):
        typical = given[finger] * _WIDTH_SHARE[finger]
        # (a width across the skin, wider than the mask's, may take in a neighbour's soft
        # tissue: it may not make the digit much wider than the others say it is)
        skin = seen[finger] > fingers[finger].width / hm.scale + 1e-6
        high = SKIN_ABOVE_TYPICAL if skin else 1.3
        widths[finger] = float(np.clip(seen[finger], 0.8 * typical, high * typical))
    # every digit's axis
    starts = [_track_start(finger, fingers[finger], hm.scale, w) for finger, w in widths.items()]
    tracks = dict(zip(widths, track_axes(pixels, starts), strict=True))
    marks: dict[str, list[Landmark]] = {}
    # each finger's issues: whether it is missing or cut, then what measuring it found
    status: dict[str, list[Issue]] = {f: [] for f in FINGERS}
    doubts: dict[str, list[Issue]] = {}
    along: dict[str, tuple[Profile, dict[str, float]]] = {}
    for finger in FINGERS:
        if finger not in fingers:
            status[finger].append(Issue("warning", "finger-missing", f"the {finger} was not found"))
            continue
        cand = fingers[finger]
        if cand.cut:
            status[finger].append(
                Issue(
                    "warning",
                    "finger-cut",
                    f"the {finger} runs off the image: its TIP is not in the picture and its "
                    "joints are measured with doubt",
                )
            )
        axis, marks[finger], issues, profile, positions = _measure_digit(
            pixels, finger, cand, widths[finger], conf, params, tracks[finger]
        )
        result.axes[finger] = axis
        doubts[finger] = issues
        along[finger] = (profile, positions)
    # a digit much longer or shorter than the hand's fingers say: its joints chosen again,
    # with the length they give as a prior, and kept (with a warning) when every joint is
    # found and that length then fits
    first = [lm for f in marks for lm in marks[f]]
    odd = _odd_fingers(first)
    if "thumb" in marks and (thumb := _odd_thumb(first, ODD_THUMB)) is not None:
        odd = {"thumb": thumb, **odd}
    for finger, (ratio, distance) in odd.items():
        cand = fingers[finger]
        again = _measure_digit(
            pixels, finger, cand, widths[finger], conf, params, tracks[finger], distance
        )
        trial = [lm for f in marks for lm in (again[1] if f == finger else marks[f])]
        still = (
            _odd_thumb(trial, ODD_THUMB) is not None
            if finger == "thumb"
            else finger in _odd_fingers(trial)
        )
        if still or not {*JOINTS[finger], "TUFT"} <= {lm.name for lm in again[1]}:
            continue
        result.axes[finger], marks[finger], doubts[finger] = again[0], again[1], again[2]
        doubts[finger].append(
            Issue(
                "warning",
                "length-from-hand",
                f"the {finger}'s joints were chosen again with the length the "
                f"{'fingers' if finger == 'thumb' else 'other fingers'} give (the first choice "
                f"made it {ratio:.2f} times as long); check the overlay",
            )
        )
        along[finger] = (again[3], again[4])
    for finger in FINGERS:
        result.issues += status[finger] + doubts.get(finger, [])
    cmc_jobs = {}
    for finger, (profile, positions) in along.items():
        job = _cmc_start(pixels, profile, positions, marks[finger], finger, widths[finger])
        if job is not None:
            cmc_jobs[finger] = job
    # the metacarpals followed from the MCPs for their bases (CMC)
    metacarpals = track_axes(
        pixels, [job[0] for job in cmc_jobs.values()], distal_margin=0.0, step_widths=0.12
    )
    for (finger, (start, j1)), (pts, _) in zip(cmc_jobs.items(), metacarpals, strict=True):
        cmc = _cmc_on(pixels, pts, marks[finger], finger, start.width, j1)
        if cmc is not None:
            marks[finger].append(cmc)
            if finger in result.axes:
                result.axes[finger].metacarpal = pts
    result.landmarks = [lm for finger in marks for lm in marks[finger]]
    result.issues += _odd_lengths(result.landmarks) + _off_line(result.landmarks)
    return result, first


def _lengths_agree(landmarks: list[Landmark]) -> bool:
    """Whether the digits' MCP->TUFT lengths agree.

    :func:`_length_spread` within ``log`` :data:`ODD_WARN`: no digit as odd as an
    ``implausible-length`` one. False for fewer than three digits.
    """
    spread = _length_spread(landmarks)
    return spread is not None and spread <= math.log(ODD_WARN)


def _length_spread(landmarks: list[Landmark]) -> float | None:
    """How far the digits' lengths disagree: the largest |log| of one's over their median.

    Each digit's MCP->TUFT length over its usual share of the index's
    (:func:`_index_lengths`, the thumb included); None with fewer than three.
    """
    v, thumb = _index_lengths(landmarks)
    u = [*v.values(), *([thumb] if thumb else [])]
    if len(u) < 3:
        return None
    mid = float(np.median(u))
    return max(abs(math.log(x / mid)) for x in u)


def _names_by_length(
    fingers: dict[str, TipCandidate], landmarks: list[Landmark]
) -> dict[str, TipCandidate] | None:
    """Other names for a thumb and three fingers, when their measured lengths ask for them.

    With one finger missing, which one it is comes from the tips' spacing round
    the hand (:func:`xrayjoints.axes.identify_fingers`), and a hand turned or
    spread unevenly can put that gap in the wrong place: every name past it is
    then one off. The fingers' lengths tell too: a little finger is about 0.8 of
    the ring's, a middle finger the longest. When the lengths as named disagree
    (:func:`_length_spread` above ``log`` :data:`ODD_WARN`) and the same three
    digits, in the same order round the hand, named with another gap agree better
    by :data:`RENAME_GAIN`, those names are returned (None otherwise).
    """
    named = [f for f in FINGERS[1:] if f in fingers]
    if "thumb" not in fingers or len(named) != 3:
        return None
    now = _length_spread(landmarks)
    if now is None or now <= math.log(ODD_WARN):
        return None
    best, best_spread = None, now - RENAME_GAIN
    for names in combinations(FINGERS[1:], 3):
        if list(names) == named:
            continue
        to = dict(zip(named, names, strict=True))
        moved = [replace(lm, finger=to.get(lm.finger, lm.finger)) for lm in landmarks]
        spread = _length_spread(moved)
        if spread is not None and spread < best_spread:
            best, best_spread = names, spread
    if best is None:
        return None
    return {"thumb": fingers["thumb"], **{n: fingers[f] for f, n in zip(named, best, strict=True)}}


def _renamed_agree(before: list[Landmark], after: list[Landmark]) -> bool:
    """Whether a hand measured under other names (`after`) is kept over its first reading.

    Its lengths must then agree (:func:`_length_spread` within ``log`` :data:`ODD_WARN`:
    no digit as odd as an ``implausible-length`` one), and by :data:`RENAME_GAIN` better
    than `before`'s. (Hard phantom 64081: names that only made the lengths less wrong put
    a 50 mm error on its middle finger, and that reading, with fewer doubts, displaced
    the log-scale one, which was right.)
    """
    was, now = _length_spread(before), _length_spread(after)
    if was is None or now is None:
        return False
    return _lengths_agree(after) and now < was - RENAME_GAIN


#: Other names for a thumb and three fingers must make their lengths agree this much better
#: (in |log| of the worst digit's length over the median: 0.05, about 5 %).
RENAME_GAIN = 0.05


#: A finger whose MCP->TUFT length is this many times longer or shorter than the hand's other
#: fingers give for it (with the usual ratios between fingers) is measured wrong somewhere: on the
#: 23 real films no finger is off by more than 1.08 times. Its joints are then chosen again.
ODD_LENGTH = 1.2
#: A thumb this many times longer or shorter than the fingers give for it has its joints chosen
#: again, as an odd finger's are (the correct thumbs of the real films and their robustness copies
#: give 0.89-1.12; a thumb whose IP was missed and whose MCP went into the carpus, about 2).
ODD_THUMB = 1.2
#: A digit this many times longer or shorter gets an ``implausible-length`` warning (its joints
#: are not chosen again): on the robustness copies of the real films the fingers measured right
#: give 0.87-1.13 and the thumbs 0.89-1.12, and all six phantom fingers between 1.15 and 1.2 are
#: 6-42 mm off.
ODD_WARN = 1.15


#: The fingers' phalanges (P1 + P2 + P3), adult mean lengths in mm (thumb left out).
_FINGER_BONES = {f: sum(BONE_LENGTHS_MM[f][b][0] for b in ("P1", "P2", "P3")) for f in FINGERS[1:]}


#: The thumb's bones (P1 + P3), adult mean lengths in mm.
_THUMB_BONES = sum(BONE_LENGTHS_MM["thumb"][b][0] for b in ("P1", "P3"))


def _index_lengths(landmarks: list[Landmark]) -> tuple[dict[str, float], float | None]:
    """Each finger's MCP->TUFT distance over its usual share of the index's, and the thumb's.

    The usual shares are those of the adult bone lengths
    (:data:`~xrayjoints.anatomy.BONE_LENGTHS_MM`: P1 + P2 + P3 of a finger, P1 + P3 of the
    thumb), so each value is the index length that the digit gives. A digit without both
    points is left out (the thumb's is then None).
    """
    at = {(lm.finger, lm.name): (lm.x, lm.y) for lm in landmarks}

    def share(f: str, bones: float) -> float | None:
        if (f, "MCP") not in at or (f, "TUFT") not in at:
            return None
        return math.dist(at[(f, "MCP")], at[(f, "TUFT")]) / (bones / _FINGER_BONES["index"])

    v = {f: u for f, bones in _FINGER_BONES.items() if (u := share(f, bones)) is not None}
    return v, share("thumb", _THUMB_BONES)


def _odd_thumb(landmarks: list[Landmark], limit: float = ODD_WARN) -> tuple[float, float] | None:
    """The thumb's MCP->TUFT length over what the fingers give for it, when it is odd.

    As for a finger (:func:`_odd_fingers`): with three fingers or more, a thumb more
    than `limit` times longer or shorter than the median of the fingers say
    (in the thumb's usual share of the index's length) is a thumb whose axis ran into the
    palm, another digit taken for it, or a thumb whose joints were taken one apart (its
    IP missed, the MCP put in the carpus). On the 23 real films and their robustness copies
    the correct thumbs give 0.89-1.12 times; the realistic and hard phantoms 0.89-1.52
    (that one with three fingers far off).

    Returns
    -------
    tuple of (ratio, distance) or None
        Its length over what the fingers give, and that MCP->TUFT distance (pixels); None
        when the thumb is not odd or not measured.
    """
    v, thumb = _index_lengths(landmarks)
    if len(v) < 3 or thumb is None:
        return None
    typical = float(np.median(list(v.values())))
    ratio = thumb / typical
    if 1 / limit <= ratio <= limit:
        return None
    return ratio, typical * _THUMB_BONES / _FINGER_BONES["index"]


def _odd_fingers(
    landmarks: list[Landmark], limit: float = ODD_LENGTH
) -> dict[str, tuple[float, float]]:
    """The fingers much longer or shorter than the hand's other fingers say.

    The fingers' MCP->TUFT lengths over their usual share of the index's
    (adult bone lengths, :data:`~xrayjoints.anatomy.BONE_LENGTHS_MM`) agree
    within a few percent in a hand; a finger whose joints were taken one
    apart, or whose axis ran off into the palm, stands out by more than `limit`
    (:data:`ODD_LENGTH` for choosing its joints again) from the median of the others (with
    three fingers or more).

    When the four fingers split two against two (a joint missed in two of them,
    on a film turned 60 degrees), the median of the others is either pair's at
    random: the thumb, when it agrees with one pair, then decides which pair gives
    every finger's length.

    Returns
    -------
    dict of str to (ratio, distance)
        Its length over what the others give, and that MCP->TUFT distance (pixels).
    """
    v, thumb = _index_lengths(landmarks)
    if len(v) < 3:
        return {}
    typical = {f: float(np.median([u for g, u in v.items() if g != f])) for f in v}

    def agree(a: float, b: float) -> bool:
        return 1 / limit <= a / b <= limit

    pairs = {frozenset(g for g in v if agree(v[g], v[f])) for f in v}
    if len(v) == 4 and len(pairs) == 2 and all(len(p) == 2 for p in pairs) and thumb:
        level = {p: float(np.median([v[g] for g in p])) for p in pairs}
        by_thumb = [p for p in pairs if agree(thumb, level[p])]
        if len(by_thumb) == 1:
            typical = {f: level[by_thumb[0]] for f in v}
    out = {}
    for f, u in v.items():
        ratio = u / max(typical[f], 1e-9)
        if not agree(ratio, 1.0):
            out[f] = (ratio, typical[f] * _FINGER_BONES[f] / _FINGER_BONES["index"])
    return out


def _odd_lengths(landmarks: list[Landmark]) -> list[Issue]:
    """An ``implausible-length`` warning for each odd finger, and for an odd thumb.

    See :func:`_odd_fingers` and :func:`_odd_thumb`, at :data:`ODD_WARN`. The warning marks
    the digit for a look at the overlay; it does not count as a doubt of the reading
    (:func:`_doubts`).
    """
    odd = {f: ratio for f, (ratio, _) in _odd_fingers(landmarks, ODD_WARN).items()}
    if (thumb := _odd_thumb(landmarks)) is not None:
        odd["thumb"] = thumb[0]
    return [
        Issue(
            "warning",
            "implausible-length",
            f"the {f} (MCP to TUFT) is {ratio:.2f} times as long as the "
            f"{'fingers' if f == 'thumb' else 'other fingers'} give; check the overlay",
        )
        for f, ratio in odd.items()
    ]


#: A distal segment (DIP->TUFT; the thumb's IP->TUFT) that turns this many degrees off the line of
#: the bone before it (PIP->DIP; MCP->IP) gets a ``tip-off-line`` warning. Measured right, the 23
#: real films' digits turn by 21 degrees at most (a child's little finger, whose short middle
#: phalanx gives a rough line), 1276 phantom digits by 21 at most; a lead marker at a fingertip
#: taken for its tip, 27-35.
OFF_LINE_DEG = 30.0


def _off_line(landmarks: list[Landmark]) -> list[Issue]:
    """A ``tip-off-line`` warning for each digit whose distal segment turns off its line.

    The angle between the segment before the last joint (PIP->DIP, the thumb's MCP->IP)
    and the last one (to TUFT) is over :data:`OFF_LINE_DEG`: the TUFT is likely not on the
    digit (a lead marker or a neighbour at the fingertip, taken for it). The warning marks
    the digit for a look at the overlay; it does not count as a doubt of the reading
    (:func:`_doubts`).
    """
    at = {(lm.finger, lm.name): np.array([lm.x, lm.y]) for lm in landmarks}
    out = []
    for finger in FINGERS:
        a, b = ("MCP", "IP") if finger == "thumb" else ("PIP", "DIP")
        if not all((finger, n) in at for n in (a, b, "TUFT")):
            continue
        u, v = at[finger, b] - at[finger, a], at[finger, "TUFT"] - at[finger, b]
        if float(np.hypot(*u) * np.hypot(*v)) < 1e-9:
            continue
        turn = _angle_between(u, v)
        if turn > OFF_LINE_DEG:
            out.append(
                Issue(
                    "warning",
                    "tip-off-line",
                    f"the {finger}'s distal segment turns {turn:.0f} degrees off its line "
                    f"({b} to TUFT against {a} to {b}); check the overlay",
                )
            )
    return out


#: A profile whose sample-to-sample noise is more than this share of its range is noisy (as
#: stored, the 23 real films give 0.008-0.016; faded copies 0.024-0.09) ...
NOISY_PROFILE = 0.02
#: ... and is sampled again over a band this many times as wide, with this many lines.
NOISY_BAND = 2.0
NOISY_LINES = 15


def _noise_share(values: np.ndarray) -> float:
    """A profile's noise over its 5-95 % range (see :func:`~xrayjoints.joints.profile_noise`)."""
    if len(values) < 3:
        return 0.0
    lo, hi = _percentile(values, 5), _percentile(values, 95)
    return profile_noise(values) / max(hi - lo, 1e-9)


#: The skin's width replaces the mask's when it is this much wider ...
SKIN_WIDER = 1.2
#: ... up to this share of the digit's width that the hand's other digits give.
SKIN_ABOVE_TYPICAL = 1.1


def _digit_widths(
    pixels: np.ndarray, fingers: dict[str, TipCandidate], scale: float
) -> dict[str, float]:
    """The digits' widths, full resolution: their mask's, or between their skin edges.

    Where a digit's mask kept little more than its bones (faint soft tissue),
    the skin's edges seen across it (:func:`xrayjoints.axes.skin_width`) give
    its width, when that is :data:`SKIN_WIDER` times the mask's or more. (A
    smaller difference is left alone: where the soft tissue is faint beside a
    bright bone, or a neighbour lies close, the profile's edges are less sure
    than the mask's.)
    """
    out = {}
    for f, c in fingers.items():
        out[f] = c.width / scale
        if c.free > 2:  # (else no midline of its own: two digits merged in the mask)
            sw = skin_width(pixels, c.path[: c.free] / scale, out[f])
            if sw is not None and sw > SKIN_WIDER * out[f]:
                out[f] = sw
    return out


def _track_start(finger: str, cand: TipCandidate, scale: float, width: float) -> TrackStart:
    """Where a digit's axis is tracked from, and how far (full resolution)."""
    return TrackStart(
        cand.tip / scale,
        cand.direction,
        width,
        length=(6.5 if finger == "thumb" else 9.0) * width,
        tracked=(3.5 if finger == "thumb" else 5.3) * width,
        guide=cand.path[: cand.free] / scale if cand.free > 2 else None,
    )


def _measure_digit(
    pixels: np.ndarray,
    finger: str,
    cand: TipCandidate,
    width: float,
    conf: float,
    params: MeasureParams,
    track: tuple[np.ndarray, int],
    mcp_distance: float | None = None,
) -> tuple[DigitAxis, list[Landmark], list[Issue], Profile, dict[str, float]]:
    """Landmarks and doubts of one digit on its tracked axis, at full resolution.

    Returns the axis, the landmarks (no CMC), the issues, the profile along the axis and the
    landmarks' positions on it. `mcp_distance`: the TUFT-to-MCP distance the hand's other
    fingers give (see :func:`xrayjoints.joints.locate_landmarks`).
    """
    issues: list[Issue] = []
    landmarks: list[Landmark] = []
    pts, tip_index = track
    step = max(0.5, 0.01 * width)
    profile = sample_profile(pixels, pts, band=params.band * width, step=step)
    if _noise_share(profile.values) > NOISY_PROFILE:
        # a faded or noisy film: the joint spaces drown in the noise of a narrow band; average
        # over a band twice as wide (at the cost of blurring a slanted joint line a little)
        profile = sample_profile(
            pixels, pts, band=NOISY_BAND * params.band * width, step=step, lines=NOISY_LINES
        )
    # the skeleton's tip, as arc length and in profile samples
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    s_tip = float(arc[min(tip_index, len(arc) - 1)])
    found = locate_landmarks(
        profile,
        finger,
        width,
        tip_index=round(s_tip / step),
        mcp_distance=mcp_distance,
        cut=cand.cut,
    )
    issues += [Issue("warning", code, message) for code, message in found.warnings]
    if cand.cut:  # the "skin" found is the image border: no TIP, and a TUFT only clear of it
        found.positions.pop("TIP", None)
        if cand.framed:  # (the frame over the tip may hide the bone's tip as well)
            found.positions.pop("TUFT", None)
        if "TUFT" in found.positions:
            r, c = profile.point_at(found.positions["TUFT"])
            inside = min(r, c, pixels.shape[0] - 1 - r, pixels.shape[1] - 1 - c)
            if inside < 0.15 * width:
                found.positions.pop("TUFT")
    for name in (*JOINTS[finger], "TUFT", "TIP"):
        if name not in found.positions:
            continue
        c = found.confidence.get(name, 0.5) * (0.5 + 0.5 * min(conf, 1.0))
        if c < params.min_confidence:
            issues.append(
                Issue("warning", "low-confidence", f"the {finger}'s {name} was dropped ({c:.2f})")
            )
            continue
        at = found.positions[name]
        if name == "MCP":
            # in the palm a profile across the joint meets the next metacarpal heads and the
            # sesamoids; the tracked axis is centred on the bone already (at every step of
            # the tracker), so the MCP stays on it and only moves along it to its gap
            r, col = refine_along(pixels, profile.point_at(at), profile.tangent_at(at), width)
        elif name in JOINTS[finger]:
            # (the thumb, seen obliquely, keeps the profiles beside its IP: further out its
            # phalanges' outlines are lopsided; the skin lies close beside a finger's bones)
            stations = NEAR_STATIONS if finger == "thumb" else JOINT_STATIONS
            centred = centre_on_bone(
                pixels, profile, at, width, inside_skin=True, stations=stations
            )
            r, col = refine_along(pixels, centred, profile.tangent_at(at), width)
        elif name == "TUFT":  # the bone's tip, on the bone's own midline
            r, col = centre_on_bone(pixels, profile, at, width)
            # (a thumb is seen obliquely in a PA view, its pulp lopsided; a finger's distal
            # phalanx may be bent, or its pulp touch a neighbour's: the axis can leave the
            # distal phalanx through the side)
            distal = next((lm for lm in landmarks if lm.name == JOINTS[finger][-1]), None)
            tip = found.positions.get("TIP")  # (the skin's point on the axis)
            if finger == "thumb" and distal is not None and THUMB_TUFT_FROM_IP:
                r, col = _across_from_the_joint(
                    pixels, np.array([distal.y, distal.x]), np.array([r, col]), width
                )
            if distal is not None:
                aimed = tuft_on_bone_line(
                    pixels,
                    np.array([distal.y, distal.x]),
                    np.array([r, col]),
                    width,
                    skin=None if tip is None else np.asarray(profile.point_at(tip)),
                )
                if aimed is not None:
                    r, col = aimed
        else:  # the TIP, where the axis leaves the skin; a finger's on its distal phalanx' line
            r, col = profile.point_at(at)
            if finger != "thumb" and found.skin_levels is not None:
                on_line = _tip_on_the_line(
                    pixels, profile.point_at(at), found.skin_levels, landmarks, width
                )
                if on_line is not None:
                    r, col = on_line
        landmarks.append(Landmark(finger, name, float(col), float(r), float(c)))
    missing = [j for j in JOINTS[finger] if j not in found.positions]
    if missing and not any(code == "joints-not-found" for code, _ in found.warnings):
        issues.append(
            Issue("warning", "landmark-missing", f"the {finger}'s {', '.join(missing)} not found")
        )
    return (
        DigitAxis(finger, pts, width, tip_index, conf),
        landmarks,
        issues,
        profile,
        found.positions,
    )


#: A finger's TIP more than this many degrees off its distal phalanx' line (DIP->TUFT, on from
#: the TUFT) is looked for again on that line (:func:`_tip_on_the_line`). On the 23 real films
#: the fingers' TIPs lie at most 36 degrees off it (a child's little finger), on 160 phantoms the
#: ones within 2 mm of the truth at most 31; the thumbs' lopsided pulps (up to 50 degrees on the
#: films) are left alone.
TIP_TURN_DEG = 40.0


def _tip_on_the_line(
    pixels: np.ndarray,
    tip: np.ndarray,
    levels: tuple[float, float],
    landmarks: list[Landmark],
    width: float,
) -> np.ndarray | None:
    """Where a finger's distal phalanx' line, on from the TUFT, leaves the skin, or None.

    Two fingers whose pulps touch make one outline at their tips, and the axis tracked from
    there can bend towards the neighbour in its last millimetres: its TIP then lies on the
    side of the pulp (realistic phantoms 13015's ring and 45016's index, 6.2 and 5.0 mm off,
    62 and 49 degrees off the distal phalanx' line). Past :data:`TIP_TURN_DEG`, the TIP is
    where that line, from the TUFT, first falls to the skin's level, :data:`TIP_LEVEL` of the
    way from the ground's to the pulp's (`levels`, as the axis' profile gave them at its TIP,
    `tip`). None when the TIP lies within that angle, or no such fall is found within 0.8
    widths.
    """
    at = {lm.name: np.array([lm.y, lm.x]) for lm in landmarks}
    if "DIP" not in at or "TUFT" not in at:
        return None
    dip, tuft = at["DIP"], at["TUFT"]
    if _angle_between(tuft - dip, np.asarray(tip, float) - tuft) <= TIP_TURN_DEG:
        return None
    u = (tuft - dip) / (float(np.hypot(*(tuft - dip))) + 1e-12)
    half = levels[0] + TIP_LEVEL * (levels[1] - levels[0])
    step = max(0.5, 0.01 * width)
    ray = sample_profile(
        pixels, np.array([tuft, tuft + 0.8 * width * u]), band=0.05 * width, step=step, lines=3
    )
    out = np.flatnonzero((ray.values < half) & (ray.s > 0.03 * width))
    if not len(out):
        return None
    return np.asarray(ray.point_at(float(ray.s[out[0]])), float)


#: A thumb's TUFT is moved across onto the axis tracked from its IP
#: (:func:`_across_from_the_joint`).
THUMB_TUFT_FROM_IP = True


def _across_from_the_joint(
    pixels: np.ndarray, joint: np.ndarray, tuft: np.ndarray, width: float
) -> np.ndarray:
    """`tuft` (row, col) moved across onto the bone's axis tracked from `joint` towards it.

    The digit's axis is tracked from beyond the fingertip, where it starts in the pulp's
    middle, and it takes a while to reach the bone's: on a thumb, seen obliquely, the pulp is
    lopsided, and at the TUFT the axis still runs along the distal phalanx's side (on the 23
    real films the thumbs' TUFTs lay 2.6 % (DHA) and 1.3 % (RSNA) of the finger's length to
    one side of the annotated ones, on average). Tracked from the distal joint, on the bone,
    towards the TUFT, the axis follows the phalanx's middle to its end; the TUFT keeps its
    place along the joint-to-TUFT line and takes that axis' place across it. Unchanged when
    the TUFT lies within half a width of the joint or the track turns back.
    """
    span = tuft - joint
    reach = float(np.hypot(*span))
    if reach <= 0.5 * width:
        return tuft
    t = span / reach
    ((pts, _),) = track_axes(
        pixels,
        [TrackStart(joint, t, width, length=1.3 * reach)],
        distal_margin=0.0,
        step_widths=0.04,
    )
    along = (pts - joint) @ t
    if along.max() < reach or np.any(np.diff(along) <= 0):
        return tuft
    normal = np.array([-t[1], t[0]])
    off = float(np.interp(reach, along, (pts - joint) @ normal))
    return tuft + off * normal


def _cmc_start(
    pixels: np.ndarray,
    profile: Profile,
    positions: dict[str, float],
    landmarks: list[Landmark],
    finger: str,
    width: float,
) -> tuple[TrackStart, float] | None:
    """Where the metacarpal is followed from for its base, and the digit's J1.

    The track starts at the MCP's gap, moved across onto the middle of the bone there (the
    tracker's first steps need to be on the bone; the MCP landmark itself stays on the axis).
    """
    nxt = "IP" if finger == "thumb" else "PIP"
    if not any(lm.name == "MCP" for lm in landmarks) or nxt not in positions:
        return None
    at = positions["MCP"]
    j1 = at - positions[nxt]
    if j1 <= 0:
        return None
    direction = profile.tangent_at(at)
    start = refine_along(pixels, centre_on_bone(pixels, profile, at, width), direction, width)
    return TrackStart(start, direction, width, length=1.6 * _mc_ratio(finger) * j1), j1


def _cmc_on(
    pixels: np.ndarray,
    pts: np.ndarray,
    landmarks: list[Landmark],
    finger: str,
    width: float,
    j1: float,
) -> Landmark | None:
    """The metacarpal's base (the optional landmark CMC) on the track `pts` from the MCP."""
    mcp = next(lm for lm in landmarks if lm.name == "MCP")
    if len(pts) < 10:
        return None
    along = sample_profile(pixels, pts, band=0.1 * width, step=max(0.5, 0.01 * width))
    found = locate_cmc(along, finger, width, j1)
    if found is None:
        return None
    at, confidence = found
    r, col = centre_on_bone(pixels, along, at, width)
    return Landmark(finger, "CMC", float(col), float(r), confidence * mcp.confidence)
