"""Comparison statistics, annotation formats and the LabelMe correction loop."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xrayjoints.annotations import parse_label, read_annotations, rescale_to_images
from xrayjoints.cli import main
from xrayjoints.compare import (
    OFFSET_COLUMNS,
    icc_2_1,
    landmark_errors,
    landmark_offsets,
    landmark_summary,
    length_agreement,
    match_keys,
    offset_summary,
)
from xrayjoints.errors import InputError


def _manual(n_images=3):
    rng = np.random.default_rng(5)
    rows = []
    for i in range(n_images):
        for finger in ("index", "ring"):
            for k, lm in enumerate(("MCP", "PIP", "DIP", "TUFT")):
                rows.append(
                    {
                        "image": f"im{i}.png",
                        "finger": finger,
                        "landmark": lm,
                        "x": 100 + 10 * i + rng.normal(),
                        "y": 500 - 100 * k + rng.normal(),
                    }
                )
    return pd.DataFrame(rows)


class TestLandmarkErrors:
    def test_known_shift(self):
        manual = _manual()
        detected = manual.assign(x=manual.x + 3, y=manual.y + 4)
        err, presence = landmark_errors(detected, manual, {f"im{i}.png": 0.1 for i in range(3)})
        np.testing.assert_allclose(err.error_px, 5.0)
        np.testing.assert_allclose(err.error_mm, 0.5)
        s = landmark_summary(err, presence).set_index(["finger", "landmark"])
        assert s.loc[("all", "all"), "n"] == len(manual)
        assert s.loc[("all", "all"), "sdr_2mm"] == 1.0
        assert s.loc[("all", "all"), "median_mm"] == pytest.approx(0.5)

    def test_missing_and_extra(self):
        manual = _manual()
        detected = manual.iloc[2:].copy()  # two manual points not detected
        extra = detected.iloc[[0]].assign(landmark="TIP")
        detected = pd.concat([detected, extra])
        err, presence = landmark_errors(detected, manual)
        s = landmark_summary(err, presence).set_index(["finger", "landmark"])
        assert s.loc[("all", "all"), "missing"] == 2
        assert s.loc[("all", "all"), "extra"] == 1
        assert math.isnan(s.loc[("all", "all"), "mean_mm"])  # no spacing: mm empty

    def test_sdr_radii(self):
        manual = _manual(1)
        shifts = np.linspace(0, 12, len(manual))  # 0 .. 1.2 mm at 0.1 mm/px
        detected = manual.assign(x=manual.x + shifts * 10)
        err, presence = landmark_errors(detected, manual, {"im0.png": 0.1})
        s = landmark_summary(err, presence).set_index(["finger", "landmark"]).loc[("all", "all")]
        e = err.error_mm.to_numpy()
        assert s.sdr_2mm == pytest.approx(np.mean(e <= 2))
        assert s.sdr_10mm == pytest.approx(np.mean(e <= 10))
        assert s.p95_mm == pytest.approx(np.percentile(e, 95))

    def test_keys_by_stem(self):
        assert match_keys(["sub/a.dcm", "b.png"], ["a.png", "c.png"]) == {"a.png": "sub/a.dcm"}


def _schematic_hand(image: str = "h.png") -> tuple[pd.DataFrame, dict[str, tuple]]:
    """A hand's manual landmarks (fingers upright, the thumb to the right, as in a left PA
    view), and each digit's distal and radial unit vectors, worked out by hand."""
    rows, frames = [], {}
    for k, finger in enumerate(("index", "middle", "ring", "little")):
        x = 300.0 - 60 * k
        for lm, y in (("MCP", 500.0), ("PIP", 400.0), ("DIP", 340.0), ("TUFT", 300.0)):
            rows.append((image, finger, lm, x, y))
        frames[finger] = (np.array([0.0, -1.0]), np.array([1.0, 0.0]))  # radial: the thumb's way
    mcp, tuft = np.array([380.0, 620.0]), np.array([460.0, 500.0])
    u = (tuft - mcp) / np.linalg.norm(tuft - mcp)
    for lm, p in (("MCP", mcp), ("IP", mcp + 0.6 * (tuft - mcp)), ("TUFT", tuft)):
        rows.append((image, "thumb", lm, *p))
    frames["thumb"] = (u, np.array([-u[1], u[0]]))  # (-u1, u0) = (0.83, 0.55): away from the index
    return pd.DataFrame(rows, columns=["image", "finger", "landmark", "x", "y"]), frames


class TestOffsets:
    @settings(max_examples=40, deadline=None)
    @given(
        along=st.floats(-15, 15),
        across=st.floats(-15, 15),
        turn=st.floats(0, 2 * math.pi),
        mirror=st.booleans(),
    )
    def test_offsets_in_the_digits_frame_whatever_the_pose(self, along, across, turn, mirror):
        """A detection moved `along` distally and `across` radially is reported so, for every
        digit, on a hand turned by any angle and on its mirror image (a right hand)."""
        manual, frames = _schematic_hand()
        shift = np.array([along * frames[f][0] + across * frames[f][1] for f in manual.finger])
        detected = manual.assign(x=manual.x + shift[:, 0], y=manual.y + shift[:, 1])
        c, s_ = math.cos(turn), math.sin(turn)
        sign = -1.0 if mirror else 1.0

        def pose(t):
            x, y = sign * t.x.to_numpy(), t.y.to_numpy()
            return t.assign(x=c * x - s_ * y, y=s_ * x + c * y)

        err, _ = landmark_errors(pose(detected), pose(manual), {"h.png": 0.2})
        off = landmark_offsets(err, pose(manual))
        assert list(off.columns) == OFFSET_COLUMNS
        assert len(off) == len(manual)
        np.testing.assert_allclose(off.along_px, along, atol=1e-6)
        np.testing.assert_allclose(off.across_px, across, atol=1e-6)
        np.testing.assert_allclose(off.along_mm, 0.2 * along, atol=1e-6)
        np.testing.assert_allclose(np.hypot(off.along_px, off.across_px), err.error_px, atol=1e-6)
        index = off[off.finger == "index"].set_index("landmark")
        np.testing.assert_allclose(index.along_pct, 100 * along / 200, atol=1e-6)

    def test_a_digit_without_a_frame_is_left_out(self):
        manual, _ = _schematic_hand()
        manual = manual[~((manual.finger == "ring") & (manual.landmark == "MCP"))]
        err, _ = landmark_errors(manual.assign(x=manual.x + 1), manual)
        off = landmark_offsets(err, manual)
        assert "ring" not in set(off.finger) and {"index", "thumb"} <= set(off.finger)
        assert off.along_mm.isna().all()  # no spacing: no mm
        no_thumb = manual[manual.finger != "thumb"]
        err, _ = landmark_errors(no_thumb.assign(x=no_thumb.x + 1), no_thumb)
        assert landmark_offsets(err, no_thumb).empty  # no thumb: no radial side

    def test_a_systematic_offset_is_told_from_scatter(self):
        """An annotator who marks every MCP 2 px distal of the detector's, with 1 px of
        scatter, gives a mean along offset of -2 px whose 95 % interval leaves out zero; the
        scattered PIPs' interval takes it in."""
        rng = np.random.default_rng(3)
        parts = []
        for i in range(10):
            manual, frames = _schematic_hand(f"h{i}.png")
            parts.append(manual)
        manual = pd.concat(parts, ignore_index=True)
        u = np.array([frames[f][0] for f in manual.finger])
        along = rng.normal(0.0, 1.0, len(manual)) - 2.0 * (manual.landmark == "MCP").to_numpy()
        detected = manual.assign(x=manual.x + along * u[:, 0], y=manual.y + along * u[:, 1])
        err, _ = landmark_errors(detected, manual)
        summary = offset_summary(landmark_offsets(err, manual)).set_index(["finger", "landmark"])
        mcp, pip = summary.loc[("all", "MCP")], summary.loc[("all", "PIP")]
        assert mcp.n == 50 and mcp.unit == "px"
        assert abs(mcp.along_mean + 2.0) < mcp.along_ci95 < 1.0
        assert abs(mcp.along_mean) > mcp.along_ci95  # systematic
        assert abs(pip.along_mean) < pip.along_ci95  # scatter
        assert summary.loc[("index", "MCP"), "n"] == 10


class TestAgreement:
    def test_constant_bias(self):
        manual = pd.DataFrame(
            {
                "image": list("abcdef"),
                "finger": "index",
                "segment": "J1",
                "length": [40.0, 42, 44, 39, 41, 43],
            }
        )
        det = manual.assign(length=manual.length + 1.5)
        a = length_agreement(det, manual, unit="mm").set_index(["finger", "segment"])
        row = a.loc[("index", "J1")]
        assert row.bias == pytest.approx(1.5)
        assert row.sd_diff == pytest.approx(0.0, abs=1e-12)
        assert row.loa_low == pytest.approx(1.5)
        assert row.mae == pytest.approx(1.5)
        assert row.pearson_r == pytest.approx(1.0)
        assert row.unit == "mm"
        assert row.icc < 1.0  # absolute agreement penalises the bias

    def test_icc_shrout_fleiss_table2(self):
        """Shrout & Fleiss (1979) Table 2: ICC(2,1) = 0.29."""
        sf = np.array(
            [[9, 2, 5, 8], [6, 1, 3, 2], [8, 4, 6, 8], [7, 1, 2, 6], [10, 5, 6, 9], [6, 2, 4, 7]],
            float,
        )
        icc, lo, hi = icc_2_1(sf)
        assert icc == pytest.approx(0.29, abs=0.005)
        assert lo < icc < hi

    @pytest.mark.parametrize("seed", [1, 2, 3])
    def test_icc_against_pingouin(self, seed):
        pg = pytest.importorskip("pingouin")
        rng = np.random.default_rng(seed)
        truth = rng.normal(40, 5, 25)
        ratings = np.column_stack(
            [truth + rng.normal(0, 1, 25), truth + 0.8 + rng.normal(0, 1.5, 25)]
        )
        long = pd.DataFrame(
            {
                "target": np.repeat(np.arange(25), 2),
                "rater": np.tile(["a", "b"], 25),
                "score": ratings.ravel(),
            }
        )
        ref = pg.intraclass_corr(long, targets="target", raters="rater", ratings="score").set_index(
            "Type"
        )
        icc, lo, hi = icc_2_1(ratings)
        row = "ICC2" if "ICC2" in ref.index else "ICC(A,1)"  # the name changed in pingouin 0.6
        assert icc == pytest.approx(ref.loc[row, "ICC"], abs=1e-9)
        ci = ref.loc[row, "CI95"] if "CI95" in ref.columns else ref.loc[row, "CI95%"]
        assert lo == pytest.approx(ci[0], abs=0.01)
        assert hi == pytest.approx(ci[1], abs=0.01)


class TestFormats:
    def test_label_names(self):
        assert parse_label("Index PIP") == ("index", "PIP")
        assert parse_label("index-pip") == ("index", "PIP")
        assert parse_label("thumb_IP") == ("thumb", "IP")
        assert parse_label("pinky4") == ("little", "TIP")
        assert parse_label("thumb2") == ("thumb", "MCP")
        assert parse_label("middle_TUFT") == ("middle", "TUFT")
        assert parse_label("thumb_PIP") is None  # the thumb has no PIP
        assert parse_label("wrist") is None

    def test_labelme_folder(self, tmp_path):
        doc = {
            "version": "5.4.1",
            "flags": {},
            "imagePath": "../img/a.png",
            "imageData": None,
            "imageHeight": 100,
            "imageWidth": 80,
            "shapes": [
                {
                    "label": "index_PIP",
                    "points": [[10.5, 20.5]],
                    "shape_type": "point",
                    "group_id": None,
                    "flags": {},
                },
                {"label": "wrist", "points": [[1, 1]], "shape_type": "point", "flags": {}},
                {
                    "label": "box",
                    "points": [[1, 1], [5, 5]],
                    "shape_type": "rectangle",
                    "flags": {},
                },
            ],
        }
        (tmp_path / "a.json").write_text(json.dumps(doc))
        ann = read_annotations(tmp_path)
        assert ann.landmarks[["image", "finger", "landmark", "x", "y"]].values.tolist() == [
            ["a.png", "index", "PIP", 10.0, 20.0]
        ]
        assert "wrist" in ann.warning()
        assert ann.sizes == {"a.png": (80, 100)}

    def _coco(self, width=200, height=100):
        return {
            "images": [{"id": 1, "file_name": "folder/a.png", "width": width, "height": height}],
            "categories": [
                {
                    "id": 1,
                    "name": "hand",
                    "keypoints": ["wrist", "thumb1", "thumb2", "forefinger2"],
                    "skeleton": [],
                }
            ],
            "annotations": [
                {
                    "id": 7,
                    "image_id": 1,
                    "category_id": 1,
                    "num_keypoints": 3,
                    "keypoints": [5, 5, 2, 10.5, 20.5, 2, 0, 0, 0, 30.5, 40.5, 1],
                }
            ],
        }

    def test_coco(self, tmp_path):
        (tmp_path / "c.json").write_text(json.dumps(self._coco()))
        ann = read_annotations(tmp_path / "c.json")
        t = ann.landmarks.set_index(["finger", "landmark"])
        assert list(t.index) == [("thumb", "CMC"), ("index", "PIP")]  # v = 0 skipped
        assert t.loc[("index", "PIP"), "x"] == 30.0
        assert ann.unknown["wrist"] == 1

    def test_coco_rescaled_to_the_image_on_disk(self, tmp_path):
        (tmp_path / "c.json").write_text(json.dumps(self._coco(width=100, height=50)))
        ann = read_annotations(tmp_path / "c.json")
        done = rescale_to_images(ann, {"a.png": (200, 100)})
        assert done == ["a.png"]
        t = ann.landmarks.set_index(["finger", "landmark"])
        assert t.loc[("index", "PIP"), "x"] == pytest.approx(61 - 0.5)

    def test_cvat(self, tmp_path):
        xml = """<?xml version="1.0" encoding="utf-8"?>
<annotations><version>1.1</version>
  <image id="0" name="b.png" width="64" height="64">
    <points label="ring_DIP" occluded="0" source="manual" points="12.50,8.50" z_order="0"></points>
    <points label="tail" occluded="0" source="manual" points="1.00,1.00"></points>
  </image>
</annotations>"""
        (tmp_path / "a.xml").write_text(xml)
        ann = read_annotations(tmp_path / "a.xml")
        assert ann.landmarks[["image", "finger", "landmark", "x", "y"]].values.tolist() == [
            ["b.png", "ring", "DIP", 12.0, 8.0]
        ]
        assert ann.unknown["tail"] == 1

    def test_csv_unknown_landmark_is_one_warning(self, tmp_path):
        p = tmp_path / "m.csv"
        p.write_text(
            "image,finger,landmark,x,y\na.png,index,PIP,1,2\na.png,index,WRIST,3,4\na.png,index,WRIST2,3,4\n"
        )
        ann = read_annotations(p)
        assert len(ann.landmarks) == 1
        assert ann.warning().startswith("2 points with 2 label names")

    def test_not_a_source(self, tmp_path):
        (tmp_path / "x.json").write_text("[1, 2]")
        with pytest.raises(InputError, match="neither COCO"):
            read_annotations(tmp_path / "x.json")


def test_labelme_round_trip(tmp_path, capsys):
    """Export, move a point as LabelMe would save it, read back: the length changes by the move."""
    images = tmp_path / "images"
    images.mkdir()
    cv2.imwrite(str(images / "h.png"), np.full((300, 200), 90, np.uint8))
    lm = pd.DataFrame(
        {
            "image": "h.png",
            "side": "left",
            "finger": "index",
            "landmark": ["MCP", "PIP", "DIP", "TIP"],
            "x": 100.0,
            "y": [250.0, 150.0, 90.0, 40.0],
            "confidence": 0.9,
        }
    )
    lm.to_csv(tmp_path / "landmarks.csv", index=False)
    out = tmp_path / "labelme"
    assert (
        main(["export-labelme", str(tmp_path / "landmarks.csv"), str(images), "-o", str(out)]) == 0
    )
    doc = json.loads((out / "h.json").read_text())
    assert (out / doc["imagePath"]).resolve() == (images / "h.png").resolve()
    assert {s["label"] for s in doc["shapes"]} == {
        "index_MCP",
        "index_PIP",
        "index_DIP",
        "index_TIP",
    }
    for shape in doc["shapes"]:
        if shape["label"] == "index_PIP":
            shape["points"][0][1] -= 7.0  # the PIP dragged 7 px towards the tip
    (out / "h.json").write_text(json.dumps(doc, indent=2))
    assert main(["lengths", str(out), "-o", str(tmp_path / "lengths.csv")]) == 0
    t = pd.read_csv(tmp_path / "lengths.csv").set_index("segment")
    assert t.loc["J1", "length_px"] == pytest.approx(100 + 7)
    assert t.loc["J2", "length_px"] == pytest.approx(60 - 7)
    assert t.loc["J3", "length_px"] == pytest.approx(50)


class TestCompareCLI:
    def _tables(self, tmp_path):
        manual = _manual()
        manual.to_csv(tmp_path / "manual.csv", index=False)
        rng = np.random.default_rng(1)
        det = manual.assign(
            x=manual.x + rng.normal(0, 3, len(manual)),
            y=manual.y + rng.normal(0, 3, len(manual)),
            confidence=0.9,
            side="left",
        )
        run = tmp_path / "run"
        run.mkdir()
        det.to_csv(run / "landmarks.csv", index=False)
        return run

    def test_outputs(self, tmp_path, capsys):
        run = self._tables(tmp_path)
        sp = tmp_path / "spacing.csv"
        sp.write_text("image,spacing_mm\n" + "".join(f"im{i}.png,0.1\n" for i in range(3)))
        out = tmp_path / "cmp"
        assert (
            main(
                [
                    "compare",
                    str(run),
                    str(tmp_path / "manual.csv"),
                    "-o",
                    str(out),
                    "--spacing-file",
                    str(sp),
                ]
            )
            == 0
        )
        for name in (
            "landmark_errors.csv",
            "landmark_summary.csv",
            "length_agreement.csv",
            "summary.md",
            "error_by_landmark.png",
            "bland_altman_J2.png",
        ):
            assert (out / name).is_file(), name
        err = pd.read_csv(out / "landmark_errors.csv")
        assert list(err.columns) == [
            "image",
            "finger",
            "landmark",
            "x_detected",
            "y_detected",
            "x_manual",
            "y_manual",
            "error_px",
            "error_mm",
        ]
        agr = pd.read_csv(out / "length_agreement.csv")
        assert set(agr.unit) == {"mm"}
        assert "Images compared: 3" in capsys.readouterr().out

    def test_offsets_along_and_across_the_digits(self, tmp_path, capsys):
        """Detections 3 px proximal of every annotation (1 px of scatter; across, 1 px to
        either side, half the hands each way): the offset tables and summary.md's section
        say so, in mm with a spacing."""
        rng = np.random.default_rng(8)
        manual = pd.concat([_schematic_hand(f"h{i}.png")[0] for i in range(6)], ignore_index=True)
        manual.to_csv(tmp_path / "manual.csv", index=False)
        frames = _schematic_hand()[1]
        u = np.array([frames[f][0] for f in manual.finger])
        n = np.array([frames[f][1] for f in manual.finger])
        along = -3.0 + rng.normal(0, 1, len(manual))
        # (across: 1 px to one side on half of the hands, to the other on the rest)
        across = np.where(manual.image.isin(["h0.png", "h2.png", "h4.png"]), 1.0, -1.0)
        move = along[:, None] * u + across[:, None] * n
        det = manual.assign(x=manual.x + move[:, 0], y=manual.y + move[:, 1], confidence=0.9)
        run = tmp_path / "run"
        run.mkdir()
        det.to_csv(run / "landmarks.csv", index=False)
        sp = tmp_path / "spacing.csv"
        sp.write_text("image,spacing_mm\n" + "".join(f"h{i}.png,0.5\n" for i in range(6)))
        out = tmp_path / "cmp"
        args = ["compare", str(run), str(tmp_path / "manual.csv"), "-o", str(out)]
        assert main([*args, "--spacing-file", str(sp)]) == 0
        each = pd.read_csv(out / "landmark_offsets.csv")
        assert list(each.columns) == OFFSET_COLUMNS and len(each) == len(manual)
        summary = pd.read_csv(out / "offset_summary.csv").set_index(["finger", "landmark"])
        mcp = summary.loc[("all", "MCP")]
        assert mcp.unit == "mm" and mcp.along_mean == pytest.approx(-1.5, abs=0.4)
        text = (out / "summary.md").read_text()
        assert "## Where the detections lie" in text
        section = text.split("## Where the detections lie")[1].split("## ")[0]
        row = next(line for line in section.splitlines() if line.startswith("| MCP |"))
        assert row.endswith("| along |")  # systematic along, not across
        assert "## Where the detections lie" in capsys.readouterr().out

    def test_summary_gives_the_figures_without_cmc_too(self, tmp_path, capsys):
        """DHA: the pooled figures take in the CMCs (optional, rougher: 40 % within 2 mm)
        and read 80 % within 2 mm, where the landmarks of the lengths give 90.5 %."""
        manual = _manual()
        cmc = manual[manual.landmark == "MCP"].assign(landmark="CMC", y=lambda t: t.y + 300)
        manual = pd.concat([manual, cmc], ignore_index=True)
        manual.to_csv(tmp_path / "manual.csv", index=False)
        # every point 5 px off, the CMCs 50 px
        shift = np.where(manual.landmark == "CMC", 50.0, 5.0)
        det = manual.assign(x=manual.x + shift, confidence=0.9, side="left")
        run = tmp_path / "run"
        run.mkdir()
        det.to_csv(run / "landmarks.csv", index=False)
        out = tmp_path / "cmp"
        assert main(["compare", str(run), str(tmp_path / "manual.csv"), "-o", str(out)]) == 0
        text = (out / "summary.md").read_text()
        line = next(ln for ln in text.splitlines() if "without CMC" in ln)
        assert "24 matched" in line and "mean 5.00 px, median 5.00 px" in line
        pooled = next(ln for ln in text.splitlines() if ln.startswith("- error:"))
        assert "mean 14.00 px" in pooled  # (24 points 5 px off, 6 CMCs 50 px)

    def test_manual_lengths_only(self, tmp_path, capsys):
        run = self._tables(tmp_path)
        wide = pd.DataFrame(
            {
                "image": ["im0.png", "im1.png"],
                "finger": "index",
                "J1": [100.0, 101.0],
                "J2": [60.0, 61.0],
                "J3": [50.0, 50.0],
            }
        )
        wide.to_csv(tmp_path / "wide.csv", index=False)
        out = tmp_path / "cmp"
        assert main(["compare", str(run), str(tmp_path / "wide.csv"), "-o", str(out)]) == 0
        assert not (out / "landmark_errors.csv").exists()
        agr = pd.read_csv(out / "length_agreement.csv")
        assert set(agr.unit) == {"px"}
        assert "lengths, not points" in (out / "summary.md").read_text()

    def test_no_common_image(self, tmp_path, capsys):
        run = self._tables(tmp_path)
        other = _manual().assign(image="zzz.png")
        other.to_csv(tmp_path / "other.csv", index=False)
        assert (
            main(["compare", str(run), str(tmp_path / "other.csv"), "-o", str(tmp_path / "c")]) == 2
        )
        assert "no image is in both" in capsys.readouterr().err


def test_compare_on_real_data(real_data, tmp_path, capsys):
    """Measure the DHA set and compare with its annotations through the command line."""
    base = real_data / "dha"
    out = tmp_path / "m"
    assert (
        main(
            [
                "measure",
                str(base / "images"),
                "-o",
                str(out),
                "--spacing-file",
                str(base / "spacing.csv"),
                "-q",
                "--no-overlays",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    cmp = tmp_path / "c"
    assert main(["compare", str(out), str(base / "landmarks.csv"), "-o", str(cmp)]) == 0
    s = pd.read_csv(cmp / "landmark_summary.csv").set_index(["finger", "landmark"])
    assert s.loc[("all", "DIP"), "median_mm"] < 1.5
    # CMC is the roughest landmark: found on most digits, within a few mm
    assert s.loc[("all", "CMC"), "missing"] <= 5
    assert s.loc[("all", "CMC"), "median_mm"] < 5.0
