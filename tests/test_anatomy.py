import pytest

from xrayjoints.anatomy import (
    FINGERS,
    SEGMENTS,
    canonical_finger,
    canonical_landmark,
    total_segments,
)
from xrayjoints.errors import UnknownNameError


@pytest.mark.parametrize(
    ("alias", "name"),
    [
        ("grooming", "index"),
        ("Pointer", "index"),
        ("fore", "index"),
        ("pinky", "little"),
        ("small", "little"),
        ("1", "thumb"),
        (3, "middle"),
        (5.0, "little"),
        (" RING ", "ring"),
    ],
)
def test_aliases(alias, name):
    assert canonical_finger(alias) == name


def test_unknown_finger():
    with pytest.raises(UnknownNameError, match="unknown finger 'toe'"):
        canonical_finger("toe")


def test_landmarks():
    assert canonical_landmark("dip") == "DIP"
    with pytest.raises(UnknownNameError, match="unknown landmark"):
        canonical_landmark("wrist")


def test_segments_match_schema():
    assert total_segments("thumb") == ("J1", "J2")
    for f in FINGERS[1:]:
        ends = {s.name: (s.start, s.end) for s in SEGMENTS[f]}
        assert ends["J1"] == ("MCP", "PIP")
        assert ends["J2"] == ("PIP", "DIP")
        assert ends["J3"] == ("DIP", "TIP")
        assert ends["J3_bone"] == ("DIP", "TUFT")
    thumb = {s.name: (s.start, s.end) for s in SEGMENTS["thumb"]}
    assert thumb == {
        "J1": ("MCP", "IP"),
        "J2": ("IP", "TIP"),
        "J2_bone": ("IP", "TUFT"),
        "MC": ("CMC", "MCP"),
    }
