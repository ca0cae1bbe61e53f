"""Names of fingers, landmarks and segments (SCHEMA.md), their aliases and anatomical priors.

This module knows nothing of images: it is the vocabulary every other stage
shares. Output always uses the canonical, lower-case finger names and the
upper-case landmark names of the data contract.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import UnknownNameError

__all__ = [
    "FINGERS",
    "FINGER_LANDMARKS",
    "JOINTS",
    "LANDMARKS",
    "SEGMENTS",
    "Segment",
    "canonical_finger",
    "canonical_landmark",
    "segments_of",
    "total_segments",
]

#: Canonical finger names, from the radial side (thumb) to the ulnar side.
FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")

#: Every landmark name the schema knows.
LANDMARKS: tuple[str, ...] = ("CMC", "MCP", "PIP", "DIP", "IP", "TUFT", "TIP")

#: Landmarks per finger, root to tip (CMC is optional and listed first).
FINGER_LANDMARKS: dict[str, tuple[str, ...]] = {
    "thumb": ("CMC", "MCP", "IP", "TUFT", "TIP"),
    **{f: ("CMC", "MCP", "PIP", "DIP", "TUFT", "TIP") for f in FINGERS[1:]},
}

#: The joint landmarks (joint spaces) per finger, root to tip.
JOINTS: dict[str, tuple[str, ...]] = {
    "thumb": ("MCP", "IP"),
    **{f: ("MCP", "PIP", "DIP") for f in FINGERS[1:]},
}


@dataclass(frozen=True)
class Segment:
    """A length between two landmarks of one finger.

    Attributes
    ----------
    name : str
        ``J1``, ``J2``, ``J3``, ``J3_bone`` (thumb ``J2_bone``) or ``MC``.
    start, end : str
        Landmark names of the proximal and distal end.
    in_total : bool
        Whether the segment is part of the finger's total length J.
    """

    name: str
    start: str
    end: str
    in_total: bool


_FINGER_SEGMENTS = (
    Segment("J1", "MCP", "PIP", True),
    Segment("J2", "PIP", "DIP", True),
    Segment("J3", "DIP", "TIP", True),
    Segment("J3_bone", "DIP", "TUFT", False),
    Segment("MC", "CMC", "MCP", False),
)
_THUMB_SEGMENTS = (
    Segment("J1", "MCP", "IP", True),
    Segment("J2", "IP", "TIP", True),
    Segment("J2_bone", "IP", "TUFT", False),
    Segment("MC", "CMC", "MCP", False),
)

#: Segments per finger.
SEGMENTS: dict[str, tuple[Segment, ...]] = {
    "thumb": _THUMB_SEGMENTS,
    **{f: _FINGER_SEGMENTS for f in FINGERS[1:]},
}

_FINGER_ALIASES: dict[str, str] = {
    **{f: f for f in FINGERS},
    "grooming": "index",
    "pointer": "index",
    "fore": "index",
    "forefinger": "index",
    "pinky": "little",
    "pinkie": "little",
    "small": "little",
    "pollex": "thumb",
    "1": "thumb",
    "2": "index",
    "3": "middle",
    "4": "ring",
    "5": "little",
    "d1": "thumb",
    "d2": "index",
    "d3": "middle",
    "d4": "ring",
    "d5": "little",
}

_LANDMARK_ALIASES: dict[str, str] = {
    **{lm.lower(): lm for lm in LANDMARKS},
    "tip": "TIP",
    "fingertip": "TIP",
    "tuft": "TUFT",
    "bone_tip": "TUFT",
    "ip": "IP",
}


def canonical_finger(name: object) -> str:
    """Return the canonical name of a finger.

    Parameters
    ----------
    name : str or int
        A canonical name, an accepted alias (``grooming``, ``pointer``,
        ``fore``, ``pinky``, ``small``) or a digit number 1-5 (1 = thumb).

    Returns
    -------
    str
        One of :data:`FINGERS`.

    Raises
    ------
    UnknownNameError
        If the name is not a finger.

    Examples
    --------
    >>> canonical_finger("Grooming")
    'index'
    >>> canonical_finger(5)
    'little'
    """
    key = str(name).strip().lower()
    if key.endswith(".0"):  # a digit number read as float by pandas
        key = key[:-2]
    try:
        return _FINGER_ALIASES[key]
    except KeyError:
        raise UnknownNameError(
            f"unknown finger {name!r}; expected one of {', '.join(FINGERS)} "
            "(or grooming, pointer, fore, pinky, small, 1-5)"
        ) from None


def canonical_landmark(name: object) -> str:
    """Return the canonical name of a landmark.

    Parameters
    ----------
    name : str
        A landmark name in any case (``pip``, ``Tip``).

    Returns
    -------
    str
        One of :data:`LANDMARKS`.

    Raises
    ------
    UnknownNameError
        If the name is not a landmark of the schema.

    Examples
    --------
    >>> canonical_landmark("pip")
    'PIP'
    """
    key = str(name).strip().lower()
    try:
        return _LANDMARK_ALIASES[key]
    except KeyError:
        raise UnknownNameError(
            f"unknown landmark {name!r}; expected one of {', '.join(LANDMARKS)}"
        ) from None


def segments_of(finger: str) -> tuple[Segment, ...]:
    """All segments of a finger (canonical or alias name)."""
    return SEGMENTS[canonical_finger(finger)]


def total_segments(finger: str) -> tuple[str, ...]:
    """Names of the segments whose sum is the finger's total length J.

    Examples
    --------
    >>> total_segments("thumb")
    ('J1', 'J2')
    >>> total_segments("ring")
    ('J1', 'J2', 'J3')
    """
    return tuple(s.name for s in segments_of(finger) if s.in_total)


# ---------------------------------------------------------------------------
# Anatomical priors.
#
# Adult phalanx and metacarpal lengths in mm (mean, SD) per digit, from
# Buryanov & Kotiuk 2010 (Int J Morphol 28(3):755-760, radiographic, n=66)
# and Hamilton & Dunsmuir (2006) for the metacarpals. The distal values are
# bone lengths (base to tuft); the pulp beyond the tuft adds the soft tissue.
# They set the drawing ranges of the phantoms and the spacing priors of the
# joint detector (as ratios, so that they hold at any scale and age).
BONE_LENGTHS_MM: dict[str, dict[str, tuple[float, float]]] = {
    "thumb": {"MC": (46.2, 3.0), "P1": (31.6, 2.3), "P3": (23.5, 1.9)},
    "index": {"MC": (66.0, 4.0), "P1": (40.0, 2.6), "P2": (22.6, 1.7), "P3": (16.1, 1.3)},
    "middle": {"MC": (63.5, 3.8), "P1": (44.6, 2.8), "P2": (27.9, 1.9), "P3": (17.4, 1.4)},
    "ring": {"MC": (55.8, 3.6), "P1": (41.6, 2.7), "P2": (26.4, 1.8), "P3": (17.1, 1.3)},
    "little": {"MC": (51.5, 3.4), "P1": (32.7, 2.4), "P2": (18.4, 1.6), "P3": (15.4, 1.3)},
}

#: Soft-tissue pulp beyond the tuft, mm (mean, SD).
PULP_MM: tuple[float, float] = (4.5, 0.7)

#: Width of a digit's soft tissue at the proximal phalanx, mm (mean, SD).
DIGIT_WIDTH_MM: dict[str, tuple[float, float]] = {
    "thumb": (21.0, 1.5),
    "index": (18.5, 1.3),
    "middle": (19.0, 1.3),
    "ring": (17.5, 1.2),
    "little": (15.5, 1.1),
}
