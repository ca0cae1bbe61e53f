"""Phantom radiographs: determinism, truth that matches the pixels, lossless round trips."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy import ndimage as ndi

from xrayjoints.anatomy import BONE_LENGTHS_MM, JOINTS
from xrayjoints.cli import main
from xrayjoints.io import load_radiograph
from xrayjoints.synth import make_phantom, write_image, write_phantoms


def test_deterministic():
    a, b = make_phantom(11, preset="hard"), make_phantom(11, preset="hard")
    np.testing.assert_array_equal(a.pixels, b.pixels)
    pd.testing.assert_frame_equal(a.landmarks, b.landmarks)
    c = make_phantom(12, preset="hard")
    assert a.pixels.shape != c.pixels.shape or not np.array_equal(a.pixels, c.pixels)


def _profile(img, p0, p1, n):
    t = np.linspace(0, 1, n)
    xs = p0[0] + t * (p1[0] - p0[0])
    ys = p0[1] + t * (p1[1] - p0[1])
    return ndi.map_coordinates(img, [ys, xs], order=1)


@pytest.mark.parametrize(
    ("seed", "preset"), [(1, "easy"), (2, "realistic"), (3, "realistic"), (4, "hard")]
)
def test_every_truth_joint_is_a_dark_gap_between_bone_ends(seed, preset):
    ph = make_phantom(seed, preset=preset)
    img = ndi.gaussian_filter(ph.pixels.astype(float), 0.5)
    lm = ph.landmarks.set_index(["finger", "landmark"])
    mm = 1 / ph.spacing_mm
    checked = 0
    for finger, joints in JOINTS.items():
        chain = ["CMC", *joints, "TUFT"]
        for i, joint in enumerate(joints, start=1):
            prev, nxt = chain[i - 1], chain[i + 1]
            if any((finger, k) not in lm.index for k in (prev, joint, nxt)):
                continue
            p = lm.loc[(finger, joint)][["x", "y"]].to_numpy(float)
            d = lm.loc[(finger, nxt)][["x", "y"]].to_numpy(float) - lm.loc[(finger, prev)][
                ["x", "y"]
            ].to_numpy(float)
            d /= np.linalg.norm(d)
            prof = _profile(img, p - 2.5 * mm * d, p + 2.5 * mm * d, 51)
            centre = prof[22:29].min()
            assert centre < prof[:12].max() - 0.01, (finger, joint)
            assert centre < prof[-12:].max() - 0.01, (finger, joint)
            checked += 1
    assert checked >= 12


@pytest.mark.parametrize("fmt", ["png16", "tiff16", "dicom", "dicom-mono1"])
def test_lossless_round_trip(tmp_path, fmt):
    ph = make_phantom(5, preset="realistic")
    path = write_image(tmp_path / "x", ph.pixels, fmt, ph.spacing_mm, ph.side)
    rg = load_radiograph(path)
    levels = 4095 if fmt.startswith("dicom") else 65535
    np.testing.assert_allclose(rg.pixels, np.round(ph.pixels * levels) / levels, atol=1e-6)
    if fmt != "png16":
        assert rg.spacing_mm == pytest.approx(ph.spacing_mm, rel=1e-5)
    if fmt.startswith("dicom"):
        assert rg.side == ph.side


def test_truth_lengths_follow_anatomy(tmp_path):
    write_phantoms(tmp_path, 12, seed=3, preset="realistic")
    lengths = pd.read_csv(tmp_path / "lengths.csv")
    for finger in ("index", "middle", "ring", "little"):
        g = lengths[(lengths.finger == finger) & (lengths.segment == "J2")]["length_mm"]
        mean, sd = BONE_LENGTHS_MM[finger]["P2"]
        # the joint-to-joint J2 is the middle phalanx plus half of each joint space
        assert abs(g.mean() - (mean + 1.6)) < 3 * sd
        assert g.std() < 4 * sd
    rel = lengths.dropna(subset=["relative"])
    sums = rel[rel.segment.isin(["J1", "J2", "J3"])].groupby(["image", "finger"])["relative"].sum()
    np.testing.assert_allclose(sums, 1.0)


def test_cli_writes_everything(tmp_path):
    out = tmp_path / "ph"
    assert (
        main(["synth", str(out), "-n", "3", "--seed", "9", "--preset", "hard", "--format", "mixed"])
        == 0
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 9
    assert manifest["preset"] == "hard"
    lm = pd.read_csv(out / "landmarks.csv")
    assert list(lm.columns) == ["image", "side", "finger", "landmark", "x", "y"]
    assert set(lm.landmark) <= {"CMC", "MCP", "PIP", "DIP", "IP", "TUFT", "TIP"}
    spacing = pd.read_csv(out / "spacing.csv")
    assert len(spacing) == 3
    for image in spacing.image:
        assert (out / image).is_file()
    lengths = pd.read_csv(out / "lengths.csv")
    assert list(lengths.columns) == [
        "image",
        "side",
        "finger",
        "segment",
        "length_px",
        "length_mm",
        "relative",
    ]


def test_growth_plates_in_hard_children():
    from xrayjoints.synth import _preset

    seeds = [s for s in range(20) if _preset("hard", np.random.default_rng(s))["child"]]
    assert seeds, "the hard preset draws children"
    assert make_phantom(seeds[0], preset="hard").meta["child"]


def test_hard_films_are_mottled(monkeypatch):
    """Film mottle: blotches a few mm across, from their own stream (the rest of a seed stays)."""
    import cv2

    import xrayjoints.synth as S

    seed = next(s for s in range(50) if make_phantom(s, preset="hard").meta["mottle"] > 0.01)
    ph = make_phantom(seed, preset="hard")
    assert ph.meta["mottle"] <= S._MOTTLE["hard"] * ph.meta["contrast"]
    assert "mottle" not in make_phantom(seed, preset="easy").meta
    monkeypatch.setitem(S._MOTTLE, "hard", 0.0)
    clean = make_phantom(seed, preset="hard")
    assert "mottle" not in clean.meta
    # the same phantom but for the blotches: low-pass differences of about the amplitude
    diff = cv2.GaussianBlur((ph.pixels - clean.pixels).astype(np.float32), (0, 0), 4)
    inside = diff[50:-50, 50:-50]
    assert 0.5 * ph.meta["mottle"] < float(inside.std()) < 1.5 * ph.meta["mottle"]
    np.testing.assert_array_equal(ph.landmarks.to_numpy(), clean.landmarks.to_numpy())


def test_write_image_takes_a_string_path(tmp_path):
    """A path given as a string is written too, with the format's suffix."""
    from xrayjoints.io import load_radiograph

    img = np.linspace(0, 1, 64 * 48, dtype=np.float32).reshape(64, 48)
    out = write_image(str(tmp_path / "a"), img, "png16", 0.1, "left")
    assert out == tmp_path / "a.png"
    assert load_radiograph(out).pixels.shape == (64, 48)
