"""The benchmark scripts' own geometry: what they score must be where the points really are."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

from bench_robustness import MODES, transform


@pytest.mark.parametrize("mode", [m for m in MODES if m != "none"] + ["rot-30film", "pad2"])
def test_points_move_with_the_image(mode):
    """A bright dot stays under its point through every transform of bench_robustness."""
    img = np.full((120, 90), 0.2, np.float32)
    x, y = np.array([30.0, 61.0]), np.array([40.0, 85.0])
    for xi, yi in zip(x, y, strict=True):
        img[int(yi) - 1 : int(yi) + 2, int(xi) - 1 : int(xi) + 2] = 1.0
    out, tx, ty = transform(img, x, y, mode)
    if mode == "negative":  # the dot turns dark
        out = 1.0 - out
    for xi, yi in zip(tx, ty, strict=True):
        r, c = round(yi), round(xi)
        patch = out[r - 1 : r + 2, c - 1 : c + 2]
        ground = float(np.median(out[r - 8 : r + 9, c - 8 : c + 9]))  # (the film round it)
        assert patch.max() - ground > 0.5 * (out.max() - ground), (mode, xi, yi)


@pytest.mark.parametrize("suffix", ["", "dark", "bright"])
def test_a_pad_lies_round_the_film_at_its_level(suffix):
    """``padF`` at the film's border level, ``padFdark`` / ``padFbright`` at its 1st / 99th
    percentile; the film itself is left as it was."""
    img = np.full((100, 90), 0.1, np.float32)
    img[10:90, 10:80] = np.linspace(0.3, 0.9, 70, dtype=np.float32)
    level = {"": 0.1, "dark": np.percentile(img, 1), "bright": np.percentile(img, 99)}[suffix]
    out, tx, ty = transform(img, np.array([0.0]), np.array([0.0]), "pad1.5" + suffix)
    y0, x0 = round(ty[0]), round(tx[0])
    assert out.shape == (150, 135)
    np.testing.assert_array_equal(out[y0 : y0 + 100, x0 : x0 + 90], img)
    pad = np.r_[out[:y0].ravel(), out[y0 + 100 :].ravel()]
    assert abs(float(np.median(pad)) - level) < 0.002


def test_a_cropped_turn_leaves_no_fill_in_the_image():
    """``rotAcrop`` cuts the turned film to the largest upright rectangle inside it: no fill
    (nor film edge) is left, and points cut off are NaN."""
    import math

    from bench_robustness import _inscribed

    assert np.allclose(_inscribed(100, 60, 0.0), (100, 60))
    assert np.allclose(_inscribed(100, 100, math.radians(45)), (50 * math.sqrt(2),) * 2)
    img = np.full((200, 150), 0.6, np.float32)
    img[[0, -1]] = img[:, [0, -1]] = 0.1  # (the fill is the border's level)
    x, y = np.array([75.0, 1.0]), np.array([100.0, 1.0])
    out, tx, ty = transform(img, x, y, "rot20crop")
    assert (out < 0.5).mean() < 0.005
    assert np.isfinite([tx[0], ty[0]]).all() and np.isnan([tx[1], ty[1]]).all()
    assert abs(tx[0] - (out.shape[1] - 1) / 2) < 1.5 and abs(ty[0] - (out.shape[0] - 1) / 2) < 1.5


def test_a_phase_copy_holds_the_same_pixels_moved():
    """``phaseRC`` adds R rows and C columns of edge pixels at the top and left: the film's
    pixels are the same, moved by whole pixels, and so are its points."""
    img = np.random.default_rng(3).random((20, 16)).astype(np.float32)
    out, tx, ty = transform(img, np.array([5.0]), np.array([7.0]), "phase23")
    assert out.shape == (22, 19)
    np.testing.assert_array_equal(out[2:, 3:], img)
    np.testing.assert_array_equal(out[0, 3:], img[0])
    assert (tx.tolist(), ty.tolist()) == ([8.0], [9.0])


def test_repeatability_counts_moves_against_the_film():
    """A landmark moved by 2 % of its finger's length counts as moved over 1 % (not 3 %); one
    found in a single reading counts as moved; modes that do not only move the film, and runs
    without ``none``, give no table."""
    import pandas as pd

    from bench_robustness import repeatability

    def rows(mode, offsets):
        return [
            {
                "set": "s",
                "image": "a",
                "finger": "index",
                "landmark": lm,
                "mode": mode,
                "dx_pct": dx,
                "dy_pct": 0.0 if dx == dx else np.nan,
            }
            for lm, dx in zip(("MCP", "PIP", "DIP", "TUFT"), offsets, strict=True)
        ]

    df = pd.DataFrame(
        rows("none", [0.5, 1.0, -0.2, np.nan])
        + rows("phase11", [0.5, 3.0, 4.0, np.nan])  # PIP 2 %, DIP 4.2 %, TUFT in neither
        + rows("rot5", [9.0, 9.0, 9.0, 9.0])
    )
    rep = repeatability(df)
    assert list(rep.index) == ["phase11"]
    r = rep.loc["phase11"]
    assert r.landmarks == 3 and r.in_one_only == 0
    assert abs(r.moved_1pct - 2 / 3) < 1e-9 and abs(r.moved_3pct - 1 / 3) < 1e-9
    df.loc[(df["mode"] == "phase11") & (df.landmark == "MCP"), ["dx_pct", "dy_pct"]] = np.nan
    r = repeatability(df).loc["phase11"]
    assert abs(r.in_one_only - 1 / 3) < 1e-9 and abs(r.moved_3pct - 2 / 3) < 1e-9
    assert repeatability(df[df["mode"] != "none"]) is None
    assert repeatability(df[df["mode"] != "phase11"]) is None


def test_unknown_transform_is_refused():
    with pytest.raises(ValueError, match="unknown transform"):
        transform(np.zeros((8, 8), np.float32), np.zeros(1), np.zeros(1), "swirl")


def test_a_working_size_mode_leaves_the_film_as_stored():
    """``workN`` reads the film as stored with another working size; a bad N is refused."""
    from bench_robustness import _work_size

    img = np.random.default_rng(0).random((40, 30)).astype(np.float32)
    out, tx, ty = transform(img, np.array([3.0]), np.array([4.0]), "work460")
    np.testing.assert_array_equal(out, img)
    assert (tx.tolist(), ty.tolist(), _work_size("work460"), _work_size("rot5")) == (
        [3.0],
        [4.0],
        460,
        None,
    )
    for bad in ("workx", "work64"):
        with pytest.raises(ValueError, match="work"):
            transform(img, np.zeros(1), np.zeros(1), bad)


def test_warnings_are_matched_with_the_fingers_measured_wrong(capsys):
    """bench_accuracy counts a finger as grossly wrong when a landmark (CMC aside) is far off
    or missing, and tells which of them carried a warning."""
    import pandas as pd

    from bench_accuracy import _warned
    from xrayjoints.compare import landmark_errors

    rows = []
    for finger in ("index", "middle", "ring", "little"):
        for lm, y in (("MCP", 100.0), ("PIP", 60.0), ("TUFT", 20.0), ("CMC", 150.0)):
            rows.append({"image": "a", "finger": finger, "landmark": lm, "x": 10.0, "y": y})
    manual = pd.DataFrame(rows)
    det = manual.copy()
    det.loc[(det.finger == "index") & (det.landmark == "PIP"), "x"] += 50  # far off
    det.loc[(det.finger == "middle") & (det.landmark == "CMC"), "x"] += 50  # CMC: not counted
    det = det[~((det.finger == "ring") & (det.landmark == "TUFT"))]  # missing
    err, presence = landmark_errors(det, manual, {"a": 0.2})
    flags = pd.DataFrame(
        [
            {"image": "a", "finger": "index", "code": "tip-in-tissue"},
            {"image": "a", "finger": "little", "code": "tip-in-tissue"},
        ]
    )
    _warned("test", err, presence, flags, lambda e: e.error_mm > 6.0)
    out = capsys.readouterr().out
    assert "2 of 4 fingers grossly wrong, 1 of them without a warning" in out
    assert "without a warning: a ring" in out  # (the ring lost its TUFT, and said nothing)
    assert out.splitlines()[-1].split() == ["tip-in-tissue", "2", "1"]


def test_error_split_on_an_annotated_phantom(tmp_path, capsys):
    """error_split measures an annotated set and splits each error along and across the digit.

    A phantom written as a set (its truth as the manual landmarks, TUFT for fingertips, as the
    real sets have them): the offsets are near zero, and a constant shift of the manual points
    along +y shows as that many pixels per point.
    """
    import pandas as pd

    import error_split
    from xrayjoints.synth import make_phantom, write_image

    ph = make_phantom(7, preset="realistic", spacing_mm=0.2)
    images = tmp_path / "dha" / "images"
    images.mkdir(parents=True)
    write_image(images / "p", ph.pixels, "png8", ph.spacing_mm, ph.side)
    manual = ph.landmarks[ph.landmarks.landmark.isin(["MCP", "PIP", "DIP", "IP", "TUFT", "CMC"])]
    manual = manual.assign(image="p.png", side=ph.side)
    manual.to_csv(tmp_path / "dha" / "landmarks.csv", index=False)
    out = tmp_path / "split.csv"
    assert error_split.main(["--real", str(tmp_path), "-o", str(out)]) == 0
    df = pd.read_csv(out)
    assert set(df.landmark) == {"MCP", "PIP", "DIP", "IP", "TUFT"}  # (CMC left out)
    assert len(df) == len(manual[manual.landmark != "CMC"])
    assert df.error_pct.median() < 1.5
    assert np.allclose(np.hypot(df.along, df.across), df.error_pct)
    assert "== dha:" in capsys.readouterr().out
    shifted = manual.assign(y=manual.y - 4.0)  # the manual points 4 px up: detections 4 px below
    shifted.to_csv(tmp_path / "dha" / "landmarks.csv", index=False)
    df2 = error_split.split(tmp_path, "dha")
    assert abs(float((df2.dy - df.dy).median()) - 4.0) < 1e-6
