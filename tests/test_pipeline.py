"""The measurement stages on synthetic arrays and phantoms, and the whole pipeline."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from xrayjoints.anatomy import FINGERS
from xrayjoints.axes import find_tips, identify_fingers, track_axis
from xrayjoints.compare import landmark_errors
from xrayjoints.errors import NoHandFoundError
from xrayjoints.hand import digit_mask, film_inside, to_work
from xrayjoints.io import Radiograph
from xrayjoints.joints import (
    JOINT_STATIONS,
    Profile,
    _mc_ratio,
    bone_centre,
    centre_on_bone,
    gap_centre,
    locate_cmc,
    locate_landmarks,
    sample_profile,
    skin_edges,
)
from xrayjoints.measure import Issue, MeasureParams, measure
from xrayjoints.stats import lengths_from_landmarks
from xrayjoints.synth import make_phantom

# phantoms at a coarse spacing keep the suite fast
SPACING = 0.2


@pytest.fixture(scope="module")
def phantom():
    return make_phantom(101, preset="realistic", side="left", spacing_mm=SPACING)


@pytest.fixture(scope="module")
def measured(phantom):
    return measure(Radiograph(phantom.pixels, phantom.spacing_mm, None, {}))


def _finger_errors(seed: int, preset: str):
    """A phantom measured, and each finger's median error (mm) over its landmarks but CMC."""
    ph = make_phantom(seed, preset=preset)
    m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
    err, _ = _errors_mm(m, ph)
    return m, err[err.landmark != "CMC"].groupby("finger").error_mm.median()


def _errors_mm(m, ph):
    det = m.landmarks_table("a")
    truth = ph.landmarks.assign(image="a")
    err, presence = landmark_errors(det, truth, {"a": ph.spacing_mm})
    return err, presence


class TestHand:
    def test_to_work_scales_long_side(self):
        img, scale = to_work(np.zeros((1000, 400), np.float32), 500)
        assert img.shape == (500, 200)
        assert scale == pytest.approx(0.5)

    @given(st.integers(600, 2600), st.integers(300, 2600), st.integers(0, 1000))
    @settings(max_examples=25, deadline=None)
    def test_to_work_is_opencvs_area_resize_to_within_half_a_working_pixel(self, rows, cols, seed):
        """The two-step resize (a whole factor first) gives the shape of one
        ``cv2.resize(INTER_AREA)`` by the scale, its values on a smooth image, and on a
        ramp each working pixel's place to within half a working pixel (1.8 input pixels seen at a
        scale of 0.2)."""
        long_side = 512
        scale = min(1.0, long_side / max(rows, cols))
        yy, xx = np.mgrid[0:rows, 0:cols].astype(np.float32)
        rng = np.random.default_rng(seed)
        smooth = np.sin(xx / rng.uniform(40, 90)) * np.cos(yy / rng.uniform(40, 90))
        for img, tol in ((xx, 0.5 / scale), (yy, 0.5 / scale), (smooth, 0.03)):
            got, s = to_work(img, long_side)
            want = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            assert s == scale and got.shape == want.shape and got.dtype == np.float32
            inner = (slice(2, -2), slice(2, -2))  # (a whole factor may leave out the last rows)
            assert np.abs(got[inner] - want[inner]).max() <= tol

    @given(st.integers(0, 10_000), st.sampled_from([4, 8]), st.booleans())
    @settings(max_examples=60, deadline=None)
    def test_components_are_opencvs_with_stats(self, seed, connectivity, boxes):
        """Labels, areas and boxes as ``cv2.connectedComponentsWithStats`` gives them."""
        from xrayjoints.hand import components

        rng = np.random.default_rng(seed)
        mask = rng.random((int(rng.integers(1, 90)), int(rng.integers(1, 90)))) < rng.uniform(
            0.05, 0.7
        )
        n, labels, stats = components(mask, connectivity, boxes=boxes)
        n_cv, labels_cv, stats_cv, _ = cv2.connectedComponentsWithStats(
            mask.astype(np.uint8), connectivity=connectivity
        )
        assert n == n_cv
        np.testing.assert_array_equal(labels, labels_cv)
        np.testing.assert_array_equal(stats[:, cv2.CC_STAT_AREA], stats_cv[:, cv2.CC_STAT_AREA])
        if boxes:
            np.testing.assert_array_equal(stats[1:, :4], stats_cv[1:, :4])
        else:
            assert (stats[:, :4] == -1).all()

    def test_mask_covers_fingertips_not_background(self, phantom):
        hm = digit_mask(phantom.pixels)
        tips = phantom.landmarks[phantom.landmarks.landmark == "TUFT"]
        for r in tips.itertuples():
            assert hm.mask[round(r.y * hm.scale), round(r.x * hm.scale)]
        assert hm.mask.mean() < 0.5

    @pytest.mark.parametrize("log_scale", [False, True])
    def test_a_mask_at_another_level_reuses_the_top_hat(self, phantom, log_scale):
        """digit_mask(like=...) at a given level is the mask computed afresh at that level."""
        first = digit_mask(phantom.pixels, log_scale=log_scale)
        for level in (0.5 * first.threshold, 2.0 * first.threshold):
            fresh = digit_mask(phantom.pixels, log_scale=log_scale, threshold=level)
            again = digit_mask(phantom.pixels, log_scale=log_scale, threshold=level, like=first)
            assert again.given and again.threshold == level and again.scale == fresh.scale
            np.testing.assert_array_equal(again.mask, fresh.mask)
            np.testing.assert_array_equal(again.tophat, fresh.tophat)
            assert again.mask.sum() != first.mask.sum()  # (another level: another mask)

    def test_blank_image_has_no_tips(self):
        rng = np.random.default_rng(3)
        hm = digit_mask(rng.normal(0.3, 0.01, (400, 300)).astype(np.float32))
        fingers, _, _ = identify_fingers(find_tips(hm))
        assert len(fingers) < 2

    def test_a_film_edge_along_a_side_is_cut_off_the_digits(self):
        from xrayjoints.hand import STRIP_DEPTH, border_band, border_strips

        n = 300
        mask = np.zeros((n, n), bool)
        band = border_band(mask.shape)
        cols = np.arange(n)
        # a film edge tilted by about 5 degrees, in from the top band, 180 columns long
        edge = np.where((cols >= 20) & (cols < 200), 3 + 0.08 * (cols - 20), 0).round().astype(int)
        for c in np.flatnonzero(edge):
            mask[band : band + edge[c], c] = True
        assert edge.max() < STRIP_DEPTH * n
        mask[band + 5 : 200, 100:120] = True  # a digit whose tip touches the edge
        mask[60:250, band + 3 : band + 18] = True  # a digit along the left side, not touching it
        mask[150 : n - band, 220:240] = True  # a digit cut by the bottom border
        strips = border_strips(mask, band)
        assert not (strips & ~mask).any()
        rest = mask & ~strips
        assert not rest[band:, 25:100].any() and not rest[band:40, 120:200].any()
        assert rest[60:250, band + 3 : band + 18].all()
        assert rest[150 : n - band, 220:240].all()
        # the touching digit keeps its length below the edge, apart from it
        assert rest[band + 20 : 200, 100:120].all() and not rest[band : band + 11, 100:120].any()

    def test_a_digit_at_a_strips_end_keeps_its_tip(self):
        """A film edge along the top ends in a thumb that crosses the border (DHA 3231 turned
        a quarter): the thumb's rounded outline beside the strip is no part of the strip."""
        from xrayjoints.hand import border_band, border_strips

        n = 358
        band = border_band((n, 512))
        # the thumb, slanted, its end beyond the top border; its side meets the edge's end
        thumb = np.zeros((n, 512), np.uint8)
        cv2.ellipse(thumb, (262, 40), (24, 90), -30, 0, 360, 1, thickness=-1)
        thumb[:band] = 0
        thumb = thumb.astype(bool)
        mask = thumb.copy()
        mask[band : band + 2, 20:240] = True  # the film's edge, 2 px deep, 220 columns long
        strips = border_strips(mask, band)
        assert not (strips & ~mask).any()
        assert strips[band : band + 2, 20:220].all()  # the edge goes
        # the thumb loses a few rows along the border, not its tip (before: the 36 rows the
        # strip's search reaches in, a third of what is left of it)
        assert not strips[band + 6 :].any()
        assert thumb[band + 6 :].sum() > 0.9 * thumb.sum()

    def test_a_short_edge_is_no_strip(self):
        from xrayjoints.hand import STRIP_LENGTH, border_band, border_strips

        mask = np.zeros((300, 300), bool)
        band = border_band(mask.shape)
        mask[band : band + 6, 50 : 50 + int(0.8 * STRIP_LENGTH * 300)] = True
        assert not border_strips(mask, band).any()

    def test_a_film_edge_across_the_image_is_cut_off_the_digit_beside_it(self):
        """A film turned 30 degrees: its edge is a straight bright line across the image
        (DHA 3231), and a thumb's tip lies along it."""
        from xrayjoints.hand import LINE_LENGTH, border_band, line_strips

        n = 400
        band = border_band((n, n))
        line = np.zeros((n, n), np.uint8)
        cv2.line(line, (60, 20), (300, 380), 1, thickness=5)  # 433 px long, 5 px wide
        finger = np.zeros((n, n), np.uint8)
        # a digit beside the line, at a slant, touching it
        cv2.ellipse(finger, (236, 250), (14, 60), -24, 0, 360, 1, thickness=-1)
        mask = (line | finger).astype(bool)
        on_line, in_finger = line.astype(bool) & ~finger.astype(bool), finger.astype(bool)
        assert np.hypot(240, 360) > LINE_LENGTH * n and (line & finger).any()
        strips = line_strips(mask, band)
        rest = mask & ~strips
        assert not (strips & ~mask).any()
        assert strips[on_line].mean() > 0.95
        assert rest[in_finger].mean() > 0.93  # the digit keeps its side along the line
        _, lab = cv2.connectedComponents(rest.astype(np.uint8))
        assert (lab == lab[250, 236]).sum() < 1.02 * finger.sum()  # apart from the line

    @given(
        st.floats(0, 180),
        st.integers(2, 7),
        st.lists(
            st.tuples(st.floats(-140, 140), st.floats(-1, 30), st.floats(-60, 60)),
            min_size=1,
            max_size=4,
        ),
    )
    @settings(max_examples=40, deadline=None)
    def test_line_strips_take_the_line_and_leave_the_digits(self, angle, thick, digits):
        """A thin straight line across the image at any angle goes; digits (ellipses) on one
        side of it, at up to 60 degrees from its normal, apart, touching or reaching onto
        it, keep at least 85 % of themselves."""
        from xrayjoints.hand import border_band, line_strips

        n = 400
        band = border_band((n, n))
        t = np.deg2rad(angle)
        along, normal = np.array([np.cos(t), np.sin(t)]), np.array([-np.sin(t), np.cos(t)])
        mid = np.array([n / 2, n / 2])
        line = np.zeros((n, n), np.uint8)
        a, b = (mid + sgn * 0.45 * n * along for sgn in (-1, 1))
        cv2.line(line, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, thickness=thick)
        fingers = []
        for u, gap, tilt in digits:
            # the ellipse's reach along the line's normal (its support), then its centre
            th = np.deg2rad(tilt)
            reach = math.hypot(45 * math.cos(th), 12 * math.sin(th))
            x, y = mid + u * along + (thick / 2 + gap + reach) * normal
            f = np.zeros((n, n), np.uint8)
            cv2.ellipse(f, (round(x), round(y)), (12, 45), angle + tilt, 0, 360, 1, thickness=-1)
            fingers.append(f.astype(bool))
        mask = line.astype(bool) | np.any(fingers, axis=0)
        strips = line_strips(mask, band)
        assert not (strips & ~mask).any()
        rest = mask & ~strips
        for f in fingers:
            assert rest[f].mean() >= 0.85  # (the line's band across a digit's end goes)
        near = np.any([cv2.dilate(f.astype(np.uint8), None) for f in fingers], axis=0)
        assert rest[line.astype(bool) & ~near].mean() <= 0.2  # (a stub may stay)

    @pytest.mark.parametrize("angle", [0.0, 30.0, 45.0, 135.0])
    def test_a_line_just_long_enough_is_found_at_any_angle(self, angle):
        """RSNA 1643 turned 45 degrees: its film's edge, 0.45 of the image long, was kept.

        An outline's length is its arc length: a diagonal outline has fewer points
        (one per pixel step, each up to 1.4 pixels long)."""
        from xrayjoints.hand import LINE_LENGTH, border_band, line_strips, straight_edges

        n = 400
        band = border_band((n, n))
        t = np.deg2rad(angle)
        half = 0.5 * (LINE_LENGTH + 0.05) * n * np.array([np.cos(t), np.sin(t)])
        a, b = n / 2 - half, n / 2 + half
        mask = np.zeros((n, n), np.uint8)
        cv2.line(mask, tuple(int(v) for v in a), tuple(int(v) for v in b), 1, thickness=3)
        mask = mask.astype(bool)
        assert len(straight_edges(mask, band)) == 2  # (its two sides)
        assert line_strips(mask, band)[mask].mean() > 0.95

    def test_a_straight_digit_is_no_line(self):
        """A phantom's finger can be a straight tube: it is wider than a film edge's line,
        and stays; a line shorter than LINE_LENGTH stays too."""
        from xrayjoints.hand import LINE_DEPTH, LINE_LENGTH, border_band, line_strips

        n = 400
        band = border_band((n, n))
        mask = np.zeros((n, n), np.uint8)
        w = int(LINE_DEPTH * n) + 6
        cv2.line(mask, (100, 40), (120, 40 + int(0.45 * n)), 1, thickness=w)
        cv2.line(mask, (250, 40), (260, 30 + int(0.9 * LINE_LENGTH * n)), 1, thickness=4)
        assert not line_strips(mask.astype(bool), band).any()

    def test_straight_edges_leave_the_border_band_alone(self):
        """A forearm cut by the border band ends in a straight edge along the band: no film."""
        from xrayjoints.hand import border_band, straight_edges

        n = 400
        band = border_band((n, n))
        mask = np.zeros((n, n), bool)
        mask[150 : n - band, band : n - band] = True  # cut by three sides of the band
        assert straight_edges(mask, band) == [] or all(
            abs(a[1] - 150) < 2 and abs(b[1] - 150) < 2 for a, b in straight_edges(mask, band)
        )
        mask[:] = False
        mask[100:300, 100:300] = True  # a square inside: four straight edges, 200 px each
        assert len(straight_edges(mask, band)) == 4

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_fingertip_touching_a_tilted_film_edge(self, monkeypatch, phantom, rule):
        """DHA 3177 turned by 10 degrees: the film's top edge runs into the image, and the
        middle fingertip touches it; its skeleton ran on along the edge and the middle was
        not found."""
        import xrayjoints.hand as H

        px = np.array(phantom.pixels, np.float32)
        lm = phantom.landmarks.set_index(["finger", "landmark"])
        tx, ty = lm.loc[("middle", "TIP"), ["x", "y"]]
        yy, xx = np.mgrid[: px.shape[0], : px.shape[1]]
        px[yy < ty - 2 + np.tan(np.deg2rad(8)) * (xx - tx)] = 0.5  # its edge on the tip
        if not rule:
            monkeypatch.setattr(H, "STRIP_LENGTH", np.inf)
        m = measure(Radiograph(px, SPACING, None, {}))
        assert ("middle" in m.axes) == rule
        if rule:
            err, _ = _errors_mm(m, phantom)
            joints = err[(err.finger == "middle") & err.landmark.isin(["MCP", "PIP", "DIP"])]
            assert len(joints) == 3 and (joints.error_mm < 1).all()

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_fingertip_under_a_frame_is_a_cut_digit(self, monkeypatch, phantom, rule):
        """Hard phantom 13001: a collimation frame along the top border covers the middle's
        tip. Its mask stopped short of the border and, with the bright frame beyond its end,
        it was no fingertip; a point in the palm was named in its place, without a warning.
        (The frame's level runs from 0.7 to 0.9 along it, as scatter makes it: a flat frame is
        a margin, cut off before the digits are looked for; see TestFilmInside.)"""
        import xrayjoints.axes as A

        px = np.array(phantom.pixels, np.float32)
        lm = phantom.landmarks.set_index(["finger", "landmark"])
        frame = np.linspace(0.7, 0.9, px.shape[1], dtype=np.float32)
        px[: round(lm.loc[("middle", "TUFT"), "y"]) + 3] = frame  # over its TIP and TUFT
        assert film_inside(px) is None
        if not rule:
            monkeypatch.setattr(A, "FRAME_REACH", 0.0)
        m = measure(Radiograph(px, SPACING, None, {}))
        assert ("middle" in m.axes) == rule
        if rule:
            assert any(i.code == "finger-cut" and "middle" in i.message for i in m.issues)
            table = m.landmarks_table("a")
            assert set(table[table.finger == "middle"].landmark) == {"CMC", "MCP", "PIP", "DIP"}
            err, _ = _errors_mm(m, phantom)
            joints = err[(err.finger == "middle") & err.landmark.isin(["MCP", "PIP", "DIP"])]
            assert len(joints) == 3 and (joints.error_mm < 1).all()

    @given(
        st.lists(st.floats(0, 1, width=32), min_size=1, max_size=300),
        st.sampled_from([np.float32, np.float64]),
    )
    @settings(max_examples=80, deadline=None)
    def test_median_is_numpys(self, values, dtype):
        """The top-hat statistics' fast median is np.median, ties and even counts included."""
        from xrayjoints.hand import _median

        v = np.round(np.asarray(values, dtype) * 7) / 7  # (many ties)
        assert _median(v) == float(np.median(v))

    @given(
        st.lists(st.floats(0, 1, width=32), min_size=1, max_size=300),
        st.sampled_from([np.float32, np.float64]),
        st.one_of(st.sampled_from([0, 5, 10, 50, 90, 95, 99, 100]), st.floats(0, 100)),
        st.booleans(),
    )
    @settings(max_examples=150, deadline=None)
    def test_percentile_is_numpys(self, values, dtype, q, ties):
        """The fast percentile is np.percentile (linear), to the bit, ties and ends included."""
        from xrayjoints.hand import _percentile

        v = np.asarray(values, dtype)
        if ties:
            v = np.round(v * 7) / 7
        assert _percentile(v, q) == float(np.percentile(v, q))

    @given(
        st.integers(1, 300), st.integers(1, 300), st.floats(0.001, 1.0), st.integers(0, 2**32 - 1)
    )
    @settings(max_examples=60, deadline=None)
    def test_centroid_is_scipys(self, rows, cols, share, seed):
        """The tip finder's centre of the mask is ndimage.center_of_mass, to the bit."""
        from scipy import ndimage as ndi

        from xrayjoints.axes import centroid

        mask = np.random.default_rng(seed).random((rows, cols)) < share
        mask.flat[seed % mask.size] = True
        assert np.array_equal(centroid(mask), np.array(ndi.center_of_mass(mask)))

    @given(
        st.integers(1, 120),
        st.floats(0.3, 12.0),
        st.sampled_from([float, np.float64, np.float32]),
        st.sampled_from(["reflect", "nearest", "wrap"]),
        st.sampled_from([np.float32, np.float64]),
        st.integers(0, 2**32 - 1),
    )
    @settings(max_examples=80, deadline=None)
    def test_smooth1d_is_scipys_gaussian(self, n, sigma, kind, mode, dtype, seed):
        """The profiles' smoothing with cached weights is gaussian_filter1d, to the bit."""
        from scipy import ndimage as ndi

        from xrayjoints.joints import smooth1d

        x = np.random.default_rng(seed).random((3, n)).astype(dtype)
        s = kind(sigma)
        for axis in (0, 1, -1):
            want = ndi.gaussian_filter1d(x, s, axis=axis, mode=mode)
            assert np.array_equal(smooth1d(x, s, axis=axis, mode=mode), want)
            assert np.array_equal(smooth1d(x, s, axis=axis, mode=mode), want)  # (cached)

    @given(st.floats(-500, 500), st.floats(0, 500), st.integers(1, 200))
    @settings(max_examples=60, deadline=None)
    def test_grid_is_numpys_linspace_and_read_only(self, lo, span, n):
        """The cached profile grids are np.linspace's, and no caller can change one."""
        from xrayjoints.joints import grid

        g = grid(lo, lo + span, n)
        assert np.array_equal(g, np.linspace(lo, lo + span, n))
        assert grid(lo, lo + span, n) is g
        with pytest.raises(ValueError, match="read-only"):
            g[0] = 1.0


class TestFilmInside:
    """A film smaller than the image: its uniform margins are cut off before the digits."""

    @staticmethod
    def _film(seed: int, shape: tuple[int, int]) -> np.ndarray:
        """A textured film: every line of it steps away from any margin's level."""
        return np.random.default_rng(seed).uniform(0.25, 0.95, shape).astype(np.float32)

    @given(
        st.integers(0, 10_000),
        st.tuples(*[st.one_of(st.just(0.0), st.floats(0.0, 0.3))] * 4),
        st.sampled_from([0.0, 1.0, 0.6, 0.1]),
        st.sampled_from([0.0, 0.004]),
        st.integers(60, 400),
    )
    @settings(max_examples=60, deadline=None)
    def test_the_film_to_the_pixel_on_any_margin(self, seed, shares, level, noise, size):
        """Pads of any widths (none on some sides; from 2 lines to 0.3 of the film's side),
        any level (black, white, or within the film's own grey range), flat or with a
        scanner's noise: the film's box, exactly."""
        h, w = size, int(size * 0.8)
        top, bottom, left, right = pads = [
            0 if f == 0 else max(2, round(f * side))
            for f, side in zip(shares, (h, h, w, w), strict=True)
        ]
        big = level + np.random.default_rng(seed + 1).normal(
            0, noise, (h + top + bottom, w + left + right)
        )
        big = big.astype(np.float32)
        big[top : top + h, left : left + w] = self._film(seed, (h, w))
        expected = (top, top + h, left, left + w)
        found = film_inside(big)
        if not any(pads):
            assert found is None
        else:
            assert found == expected

    def test_a_flat_background_running_into_the_hand_is_no_margin(self):
        """The film's own flat ground above the fingertips ends where a finger begins, not with
        a step all along a line: it stays (cutting it would put the fingertips on the edge)."""
        px = np.full((300, 240), 0.1, np.float32)
        px[120:, 60:90] = 0.7  # a finger from row 120 down
        px[160:, 110:140] = 0.7
        px[250:, :] = self._film(0, (50, 240))  # the palm and the film's texture below
        assert film_inside(px) is None

    def test_a_film_filling_the_image_has_no_margin(self, phantom):
        assert film_inside(phantom.pixels) is None

    @pytest.mark.parametrize("level", [0.5, 1.0])
    def test_a_padded_phantom_is_measured_as_unpadded(self, phantom, measured, level):
        """A grey or a bright surround (a scanner's bed): the same landmarks, moved by the
        pad. (The phantom's own ground is black: on black padding its edge is no step, and the
        hand is read as a smaller one on a larger film.)"""
        h, w = phantom.pixels.shape
        big = np.full((h + 700, w + 300), level, np.float32)
        big[400 : 400 + h, 100 : 100 + w] = phantom.pixels
        m = measure(Radiograph(big, phantom.spacing_mm, None, {}))
        assert m.meta["film_box"] == [400, 400 + h, 100, 100 + w]
        got = m.landmarks_table("a")
        want = measured.landmarks_table("a")
        assert got[["finger", "landmark"]].equals(want[["finger", "landmark"]])
        np.testing.assert_allclose(got.x, want.x + 100)
        np.testing.assert_allclose(got.y, want.y + 400)
        for finger, axis in m.axes.items():
            np.testing.assert_allclose(axis.points, measured.axes[finger].points + [400, 100])
            if axis.metacarpal is not None:  # (the metacarpal's track is moved with them)
                np.testing.assert_allclose(
                    axis.metacarpal, measured.axes[finger].metacarpal + [400, 100]
                )


class TestFilmTilt:
    """A film turned inside the image on a flat surround is turned upright before it is read."""

    @staticmethod
    def _turned(film: np.ndarray, angle: float, fill: float) -> tuple[np.ndarray, np.ndarray]:
        return _turn(film, angle, fill, margin=40)

    @given(st.integers(0, 10_000), st.integers(1, 6))
    @settings(max_examples=60, deadline=None)
    def test_outline_points_bound_the_mask_as_all_its_pixels_do(self, seed, parts):
        """OpenCV's smallest rectangle and convex hull of a mask's outlines are those of all
        of its pixels (random blobs, with holes and several parts)."""
        from xrayjoints.hand import _outline_points

        rng = np.random.default_rng(seed)
        mask = np.zeros((120, 150), np.uint8)
        for _ in range(parts):
            c = (int(rng.integers(10, 140)), int(rng.integers(10, 110)))
            axes = (int(rng.integers(3, 40)), int(rng.integers(3, 40)))
            cv2.ellipse(mask, c, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        mask[rng.random(mask.shape) < 0.05] = 0  # pinholes
        every = cv2.findNonZero(mask)
        outline = _outline_points(mask.astype(bool))
        assert len(outline) <= len(every)
        # (the same rectangle, to float32 rounding: its corners, in any order)
        corners = [np.sort(cv2.boxPoints(cv2.minAreaRect(p)), axis=0) for p in (outline, every)]
        assert np.allclose(corners[0], corners[1], atol=1e-3)
        hull = cv2.contourArea(cv2.convexHull(outline))
        assert hull == pytest.approx(cv2.contourArea(cv2.convexHull(every)))

    @given(
        st.integers(0, 1000),
        st.one_of(st.floats(-40, -3.5), st.floats(3.5, 40)),
        st.sampled_from([0.0, 1.0, 0.5]),
    )
    @settings(max_examples=30, deadline=None)
    def test_the_turn_and_size_of_a_turned_film(self, seed, angle, fill):
        """Any turn from 3.5 to 40 degrees either way, on black, white or mid-grey: the angle
        that turns it back to within 0.3 degrees, its size to within 2 %."""
        from xrayjoints.hand import film_tilt

        film = np.random.default_rng(seed).uniform(0.2, 0.95, (300, 220)).astype(np.float32)
        img, _ = self._turned(film, angle, fill)
        found = film_tilt(img)
        assert found is not None
        _centre, (w, h), back = found
        assert abs(back + angle) < 0.3
        assert abs(w / 220 - 1) < 0.02 and abs(h / 300 - 1) < 0.02

    def test_upright_or_no_film_is_left_alone(self, phantom):
        from xrayjoints.hand import film_tilt

        film = np.random.default_rng(0).uniform(0.2, 0.95, (300, 220)).astype(np.float32)
        assert film_tilt(self._turned(film, 2.0, 0.0)[0]) is None  # (under TILT_MIN)
        assert film_tilt(phantom.pixels) is None  # (a hand on a dark ground is no rectangle)

    def test_a_turned_phantom_is_measured_as_upright(self, phantom, measured):
        """A phantom film turned 20 degrees on black: the landmarks of the upright reading,
        turned with it, to within a pixel and a half."""
        px = np.asarray(phantom.pixels, np.float32)
        img, turn = self._turned(np.clip(px + 0.1, 0, 1), 20.0, 0.0)
        m = measure(Radiograph(img, phantom.spacing_mm, None, {}))
        assert abs(m.meta["film_tilt"] + 20) < 0.3
        got = m.landmarks_table("a").set_index(["finger", "landmark"])
        want = measured.landmarks_table("a").set_index(["finger", "landmark"])
        xy = want[["x", "y"]].to_numpy() @ turn[:, :2].T + turn[:, 2]
        both = got.index.intersection(want.index)
        assert len(both) >= 0.95 * len(want)
        err = np.hypot(*(got.loc[both, ["x", "y"]].to_numpy() - xy[want.index.get_indexer(both)]).T)
        assert np.median(err) < 1.5


class TestAxes:
    @pytest.mark.parametrize("side", ["left", "right"])
    def test_five_fingers_named_and_side(self, side):
        ph = make_phantom(7, preset="easy", side=side, spacing_mm=SPACING)
        hm = digit_mask(ph.pixels)
        fingers, found_side, _conf = identify_fingers(find_tips(hm))
        assert set(fingers) == {"thumb", "index", "middle", "ring", "little"}
        assert found_side == side
        truth = ph.landmarks.set_index(["finger", "landmark"])
        for name, cand in fingers.items():
            tip = truth.loc[(name, "TIP")]
            dist = np.hypot(cand.tip[0] / hm.scale - tip.y, cand.tip[1] / hm.scale - tip.x)
            assert dist < 25 / SPACING * 0.2 + 40  # within about a finger width of the skin tip

    @staticmethod
    def _silhouette(touching: bool) -> np.ndarray:
        """A left hand's silhouette; with `touching`, ring and middle merged side by side."""
        import cv2

        img = np.full((1000, 800), 0.1, np.float32)
        cv2.rectangle(img, (200, 500), (560, 900), 0.5, -1)
        cv2.rectangle(img, (300, 900), (480, 999), 0.5, -1)  # forearm
        xs = {"little": 230, "ring": 355 if touching else 330, "middle": 415, "index": 520}
        tops = {"little": 330, "ring": 170, "middle": 130, "index": 180}
        for f, x in xs.items():
            cv2.line(img, (x, tops[f]), (x, 600), 0.5, 60)
            cv2.circle(img, (x, tops[f]), 30, 0.5, -1)
        for a, b in [((600, 420), (540, 700)), ((700, 300), (600, 420))]:  # the thumb
            cv2.line(img, a, b, 0.5, 66)
        cv2.circle(img, (700, 300), 33, 0.5, -1)
        return img

    @pytest.mark.parametrize("touching", [False, True])
    def test_digits_merged_in_the_mask_are_told_apart(self, touching):
        """Two digits touching along their length: the second tip comes from the outline."""
        hm = digit_mask(self._silhouette(touching), long_side=512)
        fingers, side, _conf = identify_fingers(find_tips(hm))
        assert set(fingers) == {"thumb", "index", "middle", "ring", "little"}
        assert side == "left"
        ring = fingers["ring"].tip / hm.scale
        centre = 355 if touching else 330
        assert abs(ring[1] - centre) < 8  # on the ring's own midline, not the pair's
        assert 150 < ring[0] < 230

    @pytest.mark.parametrize("rule", [True, False])
    def test_two_fingertips_that_touch_are_both_found(self, monkeypatch, rule):
        """Hard phantom 9109: the middle's and index's tips touch, and one skeleton branch runs
        up one digit, across and down the other: neither tip is a free end."""
        import cv2

        from xrayjoints import axes

        img = self._silhouette(False)
        cv2.line(img, (330, 170), (415, 130), 0.5, 40)  # ring's and middle's tips joined
        if not rule:  # without the split, the ring is lost: the test can fail
            monkeypatch.setattr(axes, "_apex_legs", lambda path, dist: [])
        hm = digit_mask(img, long_side=512)
        fingers, side, _ = identify_fingers(find_tips(hm))
        assert side == "left"
        assert ("ring" in fingers) == rule
        if rule:
            assert set(fingers) == {"thumb", "index", "middle", "ring", "little"}
            for name, top in (("ring", (170, 330)), ("middle", (130, 415))):
                tip = fingers[name].tip / hm.scale
                assert np.hypot(*(tip - top)) < 35  # at its own tip, not out on the bridge
                assert fingers[name].direction[0] > 0.9  # and pointing down its own digit

    def test_two_touching_fingertips_a_width_apart_are_both_found(self):
        """Hard phantom 13039: the middle's and ring's tips touch, 0.9 widths apart.

        The ring's skeleton end is the pair's only free end; the middle's tip is a bend of the
        outline closer to that end than a width, yet no bend of the ring's own tip (those lie
        about half a width from it).
        """
        from xrayjoints.measure import MeasureParams, _find_fingers

        ph = make_phantom(13039, preset="hard")
        hm, fingers, _side, _conf, _ = _find_fingers(ph.pixels, MeasureParams())
        tips = ph.landmarks[ph.landmarks.landmark == "TIP"].set_index("finger")
        for name in ("middle", "ring"):
            across = abs(fingers[name].tip[1] / hm.scale - tips.loc[name, "x"])
            assert across < 0.5 * fingers[name].width / hm.scale, name

    def test_a_tip_beside_a_merged_pair_is_a_digit_of_its_own(self):
        """Two tips a digit's width apart are two digits even when one is a merged pair's
        (twice as wide); two ends that close, of the usual widths, are one digit's."""
        from xrayjoints.axes import MERGED_TIP, SAME_TIP, _same_tip_gap

        widths = np.array([30.0, 30.0, 26.0, 32.0, 28.0, 60.0])  # the last: a merged pair
        scores = np.array([6.0, 5.9, 5.8, 5.7, 5.6, 6.1])
        limit = _same_tip_gap(widths, scores)
        assert limit[0, 1] == pytest.approx(SAME_TIP * 60.0)  # the usual: summed widths
        assert limit[5, 0] == limit[0, 5] == pytest.approx(2 * SAME_TIP * 30.0)
        assert 0.85 * 30.0 > limit[5, 0] and 0.85 * 30.0 < SAME_TIP * 90.0
        thumbish = widths.copy()
        thumbish[5] = 0.95 * MERGED_TIP * 30.0  # wide, but no pair: the usual rule
        assert _same_tip_gap(thumbish, scores)[5, 0] == pytest.approx(
            SAME_TIP * (30.0 + thumbish[5])
        )

    def test_an_outline_tip_may_lie_near_the_line_of_the_digit_that_lent_it(self):
        """A fingertip found on the outline beside a merged pair borrows the pair's direction,
        and the pair's midline runs between its two digits: the second tip lies close to that
        line, proximal of the pair's tip. That is no piece of the pair's own digit cut off in
        the mask (the rule for skeleton ends); without a lender the rule holds."""
        from xrayjoints.axes import TipCandidate, _best_set_of

        def cand(row, col, width, score, lender=None):
            tip = np.array([row, col], float)
            down = np.array([1.0, 0.0])
            path = tip + np.arange(0.0, 200.0)[:, None] * down
            return TipCandidate(
                tip, down, width, 200.0, path, score, tip_width=width, lender=lender
            )

        pair = cand(80, 74, 60.0, 6.4)  # ring and little merged: one wide tip
        others = [cand(50, 130, 34.0, 6.5), cand(55, 180, 36.0, 6.5), cand(220, 300, 40.0, 6.0)]
        beside = cand(150, 62, 38.0, 5.0, lender=pair)  # the little: 12 px off the pair's line
        chosen, _ = _best_set_of([pair, *others, beside], 5)
        assert any(c is beside for c in chosen)
        alone = cand(150, 62, 38.0, 5.0)
        chosen, _ = _best_set_of([pair, *others, alone], 5)
        assert not any(c is alone for c in chosen)

    def test_a_finger_merged_with_its_neighbour_beside_a_longer_one_is_found(self):
        """Realistic phantom 31025: ring and little touch along their length; the little's
        tip, a bend of the outline beside the merged pair's tip, lies close to the pair's
        midline and was taken for a piece of that digit behind its tip. The names then
        shifted by one (the middle reported missing, ring and little 30 mm off)."""
        ph = make_phantom(31025, preset="realistic")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        assert not any(i.code == "finger-missing" for i in m.issues)
        err, _ = _errors_mm(m, ph)
        for finger, joints in (
            ("little", ["MCP", "PIP", "DIP", "TUFT"]),
            ("ring", ["PIP", "DIP", "TUFT"]),
            ("middle", ["MCP", "PIP", "DIP", "TUFT"]),
        ):
            mine = err[(err.finger == finger) & err.landmark.isin(joints)]
            assert len(mine) == len(joints) and (mine.error_mm < 1.5).all(), finger

    def test_two_hands_side_by_side_are_split(self):
        from xrayjoints.axes import split_hands

        one = self._silhouette(False)  # a left hand
        hm = digit_mask(np.hstack([one, one[:, ::-1]]), long_side=512)
        cands = find_tips(hm)
        groups = split_hands(cands)
        assert len(groups) == 2
        for group, side in zip(groups, ["left", "right"], strict=True):
            fingers, found_side, _ = identify_fingers(group)
            assert set(fingers) == {"thumb", "index", "middle", "ring", "little"}
            assert found_side == side
        single = find_tips(digit_mask(one, long_side=512))
        assert split_hands(single) == [single]

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_marker_in_the_ground_is_no_digit(self, monkeypatch, rule):
        """A lead marker's box, on its own in the ground beside the fingers, is no fingertip.

        Hard phantoms 63007 and 63027: the box of an "R" marker was named index or little
        finger, and every name round the hand moved by one.
        """
        import cv2

        from xrayjoints import axes

        img = self._silhouette(False)
        cv2.rectangle(img, (50, 90), (100, 210), 0.5, -1)  # a marker's box, finger-wide
        if not rule:  # without the rule, the box is a candidate: the test can fail
            monkeypatch.setattr(axes, "_an_island", lambda *a: False)
        hm = digit_mask(img, long_side=512)
        box = np.array([150.0, 75.0]) * hm.scale  # (row, col)
        near = [c for c in find_tips(hm) if np.hypot(*(c.tip - box)) < 60 * hm.scale]
        assert bool(near) == (not rule)
        fingers, side, _ = identify_fingers(find_tips(hm))
        if rule:
            assert set(fingers) == {"thumb", "index", "middle", "ring", "little"}
            assert side == "left"

    @pytest.mark.parametrize(
        "around", ["ground", "tissue", "large", "cut", "noisy", "noisy-tissue"]
    )
    def test_an_island_has_the_ground_all_round_it(self, around):
        """A small piece of the mask is an island only with the ground all round it.

        "noisy": the ground round the piece lies well above the image's darkest (a log
        scale lifts the noise of a dark film: hard phantom 64027's marker box, whose rim's
        90th percentile lay 0.48 of the way up from the image's darkest to its inside).
        """
        import cv2

        from xrayjoints.axes import _an_island, _TipContext

        noisy = around.startswith("noisy")
        rng = np.random.default_rng(5)
        work = np.full((200, 200), 0.1, np.float32)
        if noisy:  # the ground at 0.15 +- 0.02; the image's darkest (ctx.ground) is 0.0
            work = (0.15 + 0.02 * rng.standard_normal((200, 200))).astype(np.float32)
        mask = np.zeros((200, 200), np.uint8)
        side = 60 if around == "large" else 20  # a large part: 9 squared widths
        cv2.rectangle(mask, (90, 60), (90 + side - 1, 60 + side - 1), 1, -1)
        work[mask > 0] = 0.4 if noisy else 0.6
        if around.endswith("tissue"):  # the rest of a digit beyond the mask, as bright as tissue
            work[60 + side : 60 + side + 30, 90 : 90 + side] = 0.3 if noisy else 0.45
        _n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
        ctx = _TipContext(
            mask.astype(bool),
            np.zeros_like(work),
            work,
            3,
            0.0 if noisy else 0.1,
            np.array([100.0, 100.0]),
            labels,
            stats,
        )
        path = np.column_stack([np.arange(61.0, 60 + side - 1), np.full(side - 2, 100.0)])
        found = _an_island(ctx, path, 20.0, around == "cut")
        assert found == (around in ("ground", "noisy"))

    def test_a_marker_is_not_named_on_a_hard_phantom(self, monkeypatch):
        """Hard phantom 63027: its "R" marker's box was the little finger, the little left out."""
        from xrayjoints import axes

        ph = make_phantom(63027, preset="hard")
        rg = Radiograph(ph.pixels, ph.spacing_mm, None, {})
        err, _ = _errors_mm(measure(rg), ph)
        per = err[err.landmark != "CMC"].groupby("finger").error_mm.median()
        assert set(per.index) == {"thumb", "index", "middle", "ring", "little"}
        assert (per < 1.0).all(), per.to_dict()
        monkeypatch.setattr(axes, "_an_island", lambda *a: False)  # the rule can be told
        err, _ = _errors_mm(measure(rg), ph)
        assert err[err.finger == "little"].error_mm.median() > 10.0

    def test_a_marker_in_a_noisy_ground_is_not_named(self):
        """Hard phantom 64027: on the log scale its "R" box, in a lifted noisy ground, was the
        index finger (its axis drawn through the ground), and every name moved by one."""
        ph = make_phantom(64027, preset="hard")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        per = err[err.landmark != "CMC"].groupby("finger").error_mm.median()
        # (its little finger lies along the ring, touching it: it is not found)
        assert {"thumb", "index", "middle", "ring"} <= set(per.index)
        assert (per < 1.5).all(), per.to_dict()

    def test_a_low_scoring_end_does_not_fill_a_missing_finger(self):
        """A carpal bone's or forearm's end (low score) is not taken for the missing little."""
        from dataclasses import replace

        from xrayjoints.axes import MIN_DIGIT_SCORE

        hm = digit_mask(self._silhouette(False), long_side=512)
        cands = find_tips(hm)
        fingers, _, _ = identify_fingers(cands)
        little = fingers["little"]
        rest = [c for c in cands if c is not little]
        score = 2.5  # a weak end, below MIN_DIGIT_SCORE, where a little finger could be
        assert score < MIN_DIGIT_SCORE
        fake = replace(little, tip=little.tip + np.array([60.0, 0.0]), score=score)
        found, side, _ = identify_fingers([*rest, fake])
        assert side == "left"
        assert all(c is not fake for c in found.values())
        assert set(found) == {"thumb", "index", "middle", "ring"}

    @pytest.mark.parametrize("narrowest", [None, 0.0])
    def test_a_narrow_band_is_not_a_digit(self, monkeypatch, narrowest):
        """A scanner's bright band beside the hand (a third of a finger wide) is no little."""
        from dataclasses import replace

        from xrayjoints import axes

        if narrowest is not None:  # without the rule, the band is taken: the test can fail
            monkeypatch.setattr(axes, "NARROWEST", narrowest)
        hm = digit_mask(self._silhouette(False), long_side=512)
        cands = find_tips(hm)
        fingers, _, _ = identify_fingers(cands)
        little = fingers["little"]
        rest = [c for c in cands if c is not little]
        band = replace(
            little,
            tip=little.tip + np.array([-40.0, -20.0]),
            width=0.35 * little.width,
            tip_width=0.35 * (little.tip_width or little.width),
            score=max(c.score for c in fingers.values()) + 0.5,  # a long, bright end
        )
        found, _, _ = identify_fingers([*rest, band])
        taken = any(c is band for c in found.values())
        assert taken == (narrowest is not None)

    @pytest.mark.parametrize("rule", [True, False])
    @pytest.mark.parametrize("how", ["on-the-line", "past-the-branch"])
    def test_a_piece_of_a_digit_behind_its_tip_is_no_digit(self, monkeypatch, rule, how):
        """The metacarpal of a digit whose mask broke at its MCP ends in a 'tip' of its own.

        Hard phantom 12034: that piece, on the middle finger's line in the palm,
        was named little finger, the real little finger's faint tip left out. The
        piece and the tip it lies behind are not both digits (the set choice then
        keeps the better one: here the tip).
        """
        from dataclasses import replace

        from xrayjoints import axes

        hm = digit_mask(self._silhouette(False), long_side=512)
        cands = find_tips(hm)
        fingers, _, _ = identify_fingers(cands)
        middle, little = fingers["middle"], fingers["little"]
        rest = [c for c in cands if c is not little]
        if how == "on-the-line":  # far down the middle finger's line
            tip = middle.tip + 6.0 * middle.width * middle.direction
            ends = None
        else:  # just past the end of its branch, a little off its tip's line
            normal = np.array([-middle.direction[1], middle.direction[0]])
            tip = middle.path[-1] + 0.5 * middle.width * (middle.direction + 1.3 * normal)
            ends = middle.path[-1]
        piece = replace(
            middle,
            tip=tip,
            path=middle.path + (tip - middle.tip),
            score=min(little.score + 1.0, middle.score - 0.1),  # above the little, not the tip
        )
        if how == "past-the-branch":  # (the rule needs the branch's end, not the tip's line)
            rel = tip - middle.tip
            lateral = abs(rel[0] * middle.direction[1] - rel[1] * middle.direction[0])
            assert lateral > axes.IN_LINE * middle.width
            assert np.hypot(*(tip - ends)) < middle.width
        if not rule:  # without the rule, the piece is taken: the test can fail
            never = lambda t, *a: np.zeros((len(t), len(t)), bool)  # noqa: E731
            monkeypatch.setattr(axes, "_in_line_behind", never)
        found, _, _ = identify_fingers([*rest, piece, little])
        taken = any(c is piece for c in found.values())
        assert taken == (not rule)
        if rule:
            assert found["little"] is little and found["middle"] is middle

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_second_end_beside_a_tip_is_no_digit(self, monkeypatch, rule):
        """Hard phantom 12039: a second end 13 px beside the thumb's tip was named index."""
        from dataclasses import replace

        from xrayjoints import axes

        hm = digit_mask(self._silhouette(False), long_side=512)
        cands = find_tips(hm)
        fingers, _, _ = identify_fingers(cands)
        little = fingers["little"]
        med = float(np.median([c.tip_width for c in fingers.values()]))
        # a broad thumb (as in 12039: 28 px against the others' 17) and a finger-wide twin
        # beside its tip, further than 0.7 of the median width (the set's own spacing rule)
        # but nearer than SAME_TIP of the two widths summed
        thumb = replace(fingers["thumb"], width=1.5 * med, tip_width=1.5 * med)
        gap = 0.78 * med
        assert 0.7 * med < gap < axes.SAME_TIP * 2.5 * med
        normal = np.array([-thumb.direction[1], thumb.direction[0]])
        twin = replace(
            thumb,
            tip=thumb.tip + gap * normal,
            path=thumb.path + gap * normal,
            width=med,
            tip_width=med,
            score=min(little.score + 1.0, thumb.score - 0.1),
        )
        rest = [c for c in cands if c is not little and c is not fingers["thumb"]]
        if not rule:
            monkeypatch.setattr(axes, "SAME_TIP", 0.0)
        found, _, _ = identify_fingers([*rest, thumb, twin, little])
        assert any(c is twin for c in found.values()) == (not rule)
        if rule:
            assert found["thumb"] is thumb and found["little"] is little

    def test_in_line_behind_is_symmetric_and_needs_both_conditions(self):
        from xrayjoints.axes import _in_line_behind

        tips = np.array([[0.0, 0.0], [100.0, 5.0], [-50.0, 30.0], [0.0, 40.0]])
        dirs = np.tile([1.0, 0.0], (4, 1))
        b = _in_line_behind(tips, dirs, np.full(4, 20.0))
        assert (b == b.T).all() and not b.diagonal().any()
        assert b[0, 1]  # 100 px behind, 5 px off the line
        assert not b[0, 3]  # beside it, not behind
        assert not b[2, 3]  # 50 px proximal, but 10 px off the line (IN_LINE: 10 px)
        # tip 2's branch ends at (-5, 30): tip 3 lies 11 px past that end, on its far side
        ends = np.array([[60.0, 0.0], [160.0, 5.0], [-5.0, 30.0], [60.0, 40.0]])
        near = _in_line_behind(tips, dirs, np.full(4, 20.0), ends)
        assert near[2, 3] and near[3, 2]
        ends[2] = [5.0, 30.0]  # tip 3 now lies before that end: beside the digit, not past it
        assert not _in_line_behind(tips, dirs, np.full(4, 20.0), ends)[2, 3]

    @given(st.integers(0, 2**32 - 1))
    @settings(max_examples=25, deadline=None)
    def test_bilinear_agrees_with_scipy(self, seed):
        """The tracker's OpenCV sampling matches scipy's, inside and beyond the image."""
        from scipy import ndimage as ndi

        from xrayjoints.axes import _bilinear

        rng = np.random.default_rng(seed)
        img = rng.random((40, 30)).astype(np.float32)
        rows, cols = rng.uniform(-5, 45, 123), rng.uniform(-5, 35, 123)
        ref = ndi.map_coordinates(img.astype(float), [rows, cols], order=1, mode="nearest")
        # OpenCV 4's remap resolves coordinates to 1/32 pixel (about 0.016 of a unit step
        # between pixels); OpenCV 5's interpolates float32 coordinates
        np.testing.assert_allclose(_bilinear(img, rows, cols), ref, atol=0.02)

    @given(st.integers(0, 2**32 - 1), st.sampled_from([np.float32, np.float64]))
    @settings(max_examples=30, deadline=None)
    def test_profile_sampler_is_scipys(self, seed, dtype):
        """sample_image is map_coordinates(order=1, mode="nearest"): to the bit on float32.

        Inside and beyond the image, on whole pixels and between them, any shape of
        coordinates; NaN where a coordinate is NaN.
        """
        from scipy import ndimage as ndi

        from xrayjoints.joints import sample_image

        rng = np.random.default_rng(seed)
        img = rng.random((int(rng.integers(1, 40)), int(rng.integers(1, 30)))).astype(dtype)
        h, w = img.shape
        rows, cols = rng.uniform(-5, h + 5, (7, 50)), rng.uniform(-5, w + 5, (7, 50))
        rows[0], cols[1] = np.round(rows[0]), np.round(cols[1])  # whole pixels
        rows[2, :3], cols[2, 3:6] = [0, h - 1, -1], [0, w - 1, w]  # the edges
        got = sample_image(img, rows, cols)
        ref = ndi.map_coordinates(img, [rows, cols], order=1, mode="nearest")
        assert got.shape == ref.shape and got.dtype == ref.dtype
        if dtype is np.float32:
            np.testing.assert_array_equal(got, ref)
        else:  # (the same sums, in another order)
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)
        rows[3, 5] = np.nan
        assert np.isnan(sample_image(img, rows, cols)[3, 5])

    def test_profile_sampler_leaves_other_dtypes_to_scipy(self):
        from xrayjoints.joints import sample_image

        img = np.arange(12, dtype=np.uint8).reshape(3, 4)
        np.testing.assert_array_equal(sample_image(img, [0.0, 2.0], [1.0, 3.0]), [1, 11])

    def test_compiled_loops_load_from_numbas_cache(self, tmp_path):
        """A second process loads the tracker's and the sampler's loops instead of compiling
        them; where numba has no cache directory, they are compiled in each process."""
        import os
        import subprocess
        import sys

        script = (
            "import numpy as np\n"
            "from xrayjoints import _compiled\n"
            "from xrayjoints.axes import track_axis\n"
            "from xrayjoints.joints import sample_image\n"
            "img = np.zeros((40, 40), np.float32)\n"
            "img[:, 15:25] = 1\n"
            "track_axis(img, np.array([5.0, 20.0]), np.array([1.0, 0.0]), 10.0, length=20.0)\n"
            "assert sample_image(img, [1.5], [14.5])[0] == 0.5\n"
            "print(sum(sum(getattr(_compiled, f).stats.cache_hits.values())"
            " for f in ('run_track', 'bilinear')))\n"
        )

        def run(**env):
            return subprocess.run(
                [sys.executable, "-c", script],
                env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path), **env},
                capture_output=True,
                text=True,
                check=True,
            ).stdout.split()[-1]

        # (the tracker calls bone_centre inside its own code: two functions are loaded)
        assert [run(), run()] == ["0", "2"]
        # (a locator that never applies: as on a read-only install without a home directory)
        assert run(NUMBA_CACHE_LOCATOR_CLASSES="ZipCacheLocator") == "0"

    @given(st.integers(0, 2**32 - 1))
    @settings(max_examples=10, deadline=None)
    def test_compiled_sampler_is_bilinear(self, seed):
        """The tracker's own sampler is scipy's bilinear interpolation, the border replicated.

        (To float32 coordinates and arithmetic, as OpenCV 5's remap, which the tracker used
        before it was compiled; OpenCV 4 resolves coordinates to 1/32 pixel.)
        """
        from scipy import ndimage as ndi

        from xrayjoints._compiled import sample_f32 as sample

        rng = np.random.default_rng(seed)
        img = rng.random((40, 30)).astype(np.float32)
        rows, cols = rng.uniform(-5, 45, 300), rng.uniform(-5, 35, 300)
        got = np.array([sample(img, r, c) for r, c in zip(rows, cols, strict=True)])
        ref = ndi.map_coordinates(img.astype(float), [rows, cols], order=1, mode="nearest")
        np.testing.assert_allclose(got, ref, rtol=0, atol=2e-5)

    @given(st.floats(-40, 40), st.integers(5, 60), st.booleans())
    @settings(max_examples=30, deadline=None)
    def test_straight_on_is_the_stepwise_walk(self, degrees, n, short):
        """Past the tracked stretch the axis goes straight, step by step, until it leaves."""
        from xrayjoints.axes import _line_direction, _straight_on

        a = math.radians(degrees)
        d = np.array([math.cos(a), math.sin(a)])
        track = np.array([[20.0, 50.0]]) + np.arange(4 if short else 30)[:, None] * 2.0 * d
        track[:, 1] += 0.3 * np.sin(np.arange(len(track)))  # (a line fitted to a wobble)
        state = np.r_[track[-1], d]
        got = _straight_on(track, state, 20.0, 2.0, n, (120, 100))
        # the plain walk
        p, e, pts = track[-1].copy(), d.copy(), list(track)
        for i in range(n):
            q = p + 2.0 * e
            if not (0 <= q[0] <= 119 and 0 <= q[1] <= 99):
                break
            if i == 0 and len(track) > 10:
                e = _line_direction(np.array(pts[-10:]), e)
                q = p + 2.0 * e
            p = q
            pts.append(q)
        np.testing.assert_array_equal(got, np.array(pts))

    @pytest.mark.parametrize("degrees", [-20, 0, 20])
    def test_tracker_follows_a_bone_that_leaves_the_start_direction(self, degrees):
        import cv2

        img = np.full((420, 300), 0.5, np.float32)  # soft tissue
        ang = np.radians(degrees)
        cv2.line(img, (150, 20), (int(150 + 380 * np.tan(ang)), 400), 1.0, 14)  # the bone
        pts, _ = track_axis(
            img, np.array([20.0, 150.0]), np.array([1.0, 0.0]), 60.0, length=350, distal_margin=0
        )
        for row in (150, 250, 330):
            i = int(np.argmin(np.abs(pts[:, 0] - row)))
            on_bone = 150 + (pts[i, 0] - 20) * np.tan(ang)
            assert abs(pts[i, 1] - on_bone) < 2.0

    @given(st.floats(-15, 15), st.floats(0.3, 0.36), st.sampled_from([-1, 1]))
    @settings(max_examples=15, deadline=None)
    def test_tracker_stays_near_the_midline_guide(self, degrees, offset, sign):
        """Where the digit's midline is known, the track keeps within GUIDE_REACH widths of it."""
        import cv2

        from xrayjoints.axes import GUIDE_REACH

        width = 60.0
        img = np.full((420, 300), 0.5, np.float32)
        ang = np.radians(degrees)
        end = (int(150 + 380 * np.tan(ang)), 400)
        cv2.line(img, (150, 20), end, 1.0, 14)  # the bone, followed without a guide
        # a midline beside the bone (by `offset` widths), straight down, 250 px long
        offset *= sign
        guide = np.column_stack([np.arange(20.0, 270.0), np.full(250, 150 + offset * width)])
        tip = np.array([20.0, 150 + offset * width])
        pts, _ = track_axis(
            img, tip, np.array([1.0, 0.0]), width, length=350, distal_margin=0, guide=guide
        )
        along = pts[(pts[:, 0] > 40) & (pts[:, 0] < 230)]
        assert np.abs(along[:, 1] - guide[0, 1]).max() <= GUIDE_REACH * width + 1.0
        # without the guide the same track goes to the bone, further from that line
        free, _ = track_axis(img, tip, np.array([1.0, 0.0]), width, length=350, distal_margin=0)
        i = int(np.argmin(np.abs(free[:, 0] - 220)))
        assert abs(free[i, 1] - (150 + (free[i, 0] - 20) * np.tan(ang))) < 3.0

    def test_tracking_digits_together_is_tracking_each_alone(self):
        """track_axes carries nothing from one digit to the next (its buffers, the compiled
        loop's state): each comes out as track_axis gives it alone, in the order given."""
        import cv2

        from xrayjoints.axes import TrackStart, track_axes

        img = np.full((500, 420), 0.5, np.float32)
        starts = []
        for k, (col, deg, width) in enumerate([(60, -12, 50.0), (170, 0, 64.0), (300, 15, 58.0)]):
            ang = np.radians(deg)
            cv2.line(img, (col, 20), (int(col + 460 * np.tan(ang)), 480), 1.0, 10 + 2 * k)
            guide = None
            if k == 1:  # one with a midline guide, one stopping early, one running off
                guide = np.column_stack([np.arange(20.0, 200.0), np.full(180, col + 8.0)])
            length = (150.0, 430.0, 900.0)[k]
            starts.append(
                TrackStart(np.array([20.0, col]), np.array([1.0, 0.0]), width, length, 260.0, guide)
            )
        together = track_axes(img, starts)
        for s, (pts, tip) in zip(starts, together, strict=True):
            alone, tip_alone = track_axis(
                img, s.tip, s.direction, s.width, length=s.length, tracked=s.tracked, guide=s.guide
            )
            assert tip == tip_alone
            np.testing.assert_array_equal(pts, alone)
        assert track_axes(img, []) == []

    def test_base_gaps_across_the_hand(self):
        """Bases one and two finger widths apart; a merged pair's branch gives no base."""
        from xrayjoints.axes import TipCandidate, _base_gaps

        def finger(col, width=20.0, tip_width=20.0):
            path = np.column_stack([np.arange(100.0), np.full(100, col)])
            return TipCandidate(
                path[0], np.array([1.0, 0.0]), width, 100.0, path, 5.0, False, tip_width, free=80
            )

        across = np.array([0.0, 1.0])
        gaps = _base_gaps([finger(0.0), finger(50.0), finger(75.0)], across)
        np.testing.assert_allclose(gaps, [50.0, 25.0])
        merged = finger(50.0, width=40.0)
        assert _base_gaps([finger(0.0), merged, finger(75.0)], across) is None

    def test_a_weak_fingertip_behind_many_stray_ends_completes_the_hand(self):
        """The fifth finger is chosen though nine carpal and forearm ends score higher."""
        from xrayjoints.axes import TipCandidate

        def cand(row, col, width, score, up=True):
            d = np.array([1.0, 0.0]) if up else np.array([-1.0, 0.0])
            path = np.array([row, col]) + np.arange(60.0)[:, None] * d
            return TipCandidate(path[0], d, width, 60.0, path, score, False, width, free=50)

        fingers = [
            cand(300, 0, 30, 5.9),  # thumb: far out and lower
            cand(60, 90, 25, 6.0),
            cand(30, 140, 26, 6.1),
            cand(50, 190, 24, 4.4),  # the ring, found on the outline only: a low score
            cand(100, 235, 21, 5.8),
        ]
        strays = [cand(500 + 7 * k, 40 + 23 * k, 13, 5.0 - 0.05 * k, up=False) for k in range(9)]
        cands = sorted(fingers + strays, key=lambda c: -c.score)
        assert [c is fingers[3] for c in cands].index(True) >= 10  # (the ring comes 14th)
        named, _side, _conf = identify_fingers(cands)
        names = ("thumb", "index", "middle", "ring", "little")
        assert all(named.get(f) is c for f, c in zip(names, fingers, strict=True)), named.keys()

    def test_free_length_stops_where_the_mask_widens(self):
        from xrayjoints.axes import _free_length

        half = np.r_[np.linspace(5, 10, 20), np.full(40, 10.0), np.full(30, 25.0)]
        # the mask doubles at index 60; the last half width (10 points) is dropped
        assert _free_length(half, 20.0) == 50
        assert _free_length(np.full(30, 10.0), 20.0) == 20

    @staticmethod
    def _strokes(seed: int, size: int = 140) -> np.ndarray:
        """A random skeleton: strokes of any width (tips, junctions), sometimes a loop."""
        import cv2
        from skimage.morphology import skeletonize

        rng = np.random.default_rng(seed)
        img = np.zeros((size, size), np.uint8)
        for _ in range(rng.integers(1, 8)):
            a, b = rng.integers(5, size - 5, 2), rng.integers(5, size - 5, 2)
            width = int(rng.integers(2, 12))
            cv2.line(img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 1, width)
        if rng.random() < 0.4:
            cv2.circle(img, (size // 2, size // 2), int(rng.integers(10, 60)), 1, 4)
        return skeletonize(img.astype(bool))

    @staticmethod
    def _same_graph(ours, skans) -> None:
        """A PathGraph of ours equals a skan Skeleton: graph, paths, degrees, lengths, points."""
        assert ours.n_paths == skans.n_paths
        for a, b in ((ours.adj, skans.graph), (ours.paths, skans.paths)):
            np.testing.assert_array_equal(a.indptr, b.indptr)
            np.testing.assert_array_equal(a.indices, b.indices)
            np.testing.assert_array_equal(a.data, b.data)
        np.testing.assert_array_equal(ours.degrees, skans.degrees)
        np.testing.assert_array_equal(ours.node_coordinates, skans.coordinates)
        np.testing.assert_array_equal(ours.distances, skans.path_lengths())

    @given(st.integers(0, 2**32 - 1))
    @settings(max_examples=40, deadline=None)
    def test_skeleton_graph_is_skans(self, seed):
        """skeleton_graph is skan's Skeleton, pruned or not (pruned_image is prune_paths').

        And the tip finder's branch kinds are skan's summarize's branch_type column.
        """
        import warnings

        from skan import Skeleton, summarize

        from xrayjoints.axes import branch_types, pruned_image, skeleton_graph

        skel = self._strokes(seed)
        if skel.sum() < 3:
            return
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # skan's own pandas and numba deprecations
            skans, ours = Skeleton(skel), skeleton_graph(skel)
            self._same_graph(ours, skans)
            table = summarize(skans, separator="_")
            np.testing.assert_array_equal(branch_types(ours), table.branch_type.to_numpy())
            spurs = np.flatnonzero(branch_types(skans) == 1)[:3]
            if 0 < len(spurs) < skans.n_paths:
                self._same_graph(
                    skeleton_graph(pruned_image(ours, skel, spurs)), skans.prune_paths(spurs)
                )

    def test_skeleton_graph_of_a_hand_is_skans(self):
        """The same on a phantom hand's skeleton, its spurs pruned as find_tips prunes them."""
        import warnings

        from skan import Skeleton
        from skimage.morphology import skeletonize

        from xrayjoints.axes import branch_types, pruned_image, skeleton_graph

        skel = skeletonize(
            digit_mask(make_phantom(7, preset="hard", spacing_mm=SPACING).pixels).mask
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            skans, ours = Skeleton(skel), skeleton_graph(skel)
            self._same_graph(ours, skans)
            spurs = np.flatnonzero((branch_types(ours) == 1) & (ours.distances < 12))
            assert 0 < len(spurs) < ours.n_paths
            self._same_graph(
                skeleton_graph(pruned_image(ours, skel, spurs)), skans.prune_paths(spurs)
            )

    def test_skeletonize_is_scikit_images_on_every_4x4_image(self):
        """axes.skeletonize gives skimage.morphology.skeletonize's skeleton on all 65536."""
        from skimage.morphology import skeletonize as skimages

        from xrayjoints.axes import skeletonize

        codes = np.arange(2**16)
        images = ((codes[:, None] >> np.arange(16)) & 1).astype(bool).reshape(-1, 4, 4)
        differ = [
            c
            for c, a in zip(codes, images, strict=True)
            if not np.array_equal(skeletonize(a), skimages(a))
        ]
        assert differ == []

    @given(st.integers(0, 2**32 - 1))
    @settings(max_examples=60, deadline=None)
    def test_skeletonize_is_scikit_images(self, seed):
        """The same on random shapes: speckle, blobs, thick strokes and rings, any size."""
        from skimage.morphology import skeletonize as skimages

        from xrayjoints.axes import skeletonize

        rng = np.random.default_rng(seed)
        h, w = (int(v) for v in rng.integers(1, 90, 2))
        image = rng.random((h, w)) < rng.uniform(0.1, 0.95)
        kind = seed % 3
        if kind == 1:  # blobs
            blurred = cv2.GaussianBlur(image.astype(np.float32), (0, 0), rng.uniform(0.7, 4.0))
            image = blurred > 0.5
        elif kind == 2 and min(h, w) > 12:  # strokes and rings, as digits are
            img = np.zeros((h, w), np.uint8)
            for _ in range(rng.integers(1, 6)):
                a, b = rng.integers(0, (w, h), 2), rng.integers(0, (w, h), 2)
                cv2.line(
                    img, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 1, int(rng.integers(1, 15))
                )
            image = img.astype(bool)
        np.testing.assert_array_equal(skeletonize(image), skimages(image))

    def test_skeletonize_takes_any_mask_like_scikit_image(self):
        """A 0/255 uint8 mask, a transposed (non-contiguous) view, an empty and a full one."""
        from skimage.morphology import skeletonize as skimages

        from xrayjoints.axes import skeletonize

        img = np.zeros((40, 60), np.uint8)
        cv2.line(img, (5, 5), (55, 30), 255, 7)
        cv2.circle(img, (20, 28), 8, 255, -1)
        for mask in (img, img.T, img[::2, 1::3], np.zeros((5, 9), bool), np.ones((6, 6), bool)):
            np.testing.assert_array_equal(skeletonize(mask), skimages(mask.astype(bool)))
        assert skeletonize(img).dtype == bool and skeletonize(img).sum() > 20

    @pytest.mark.parametrize(
        ("seed", "preset", "log"), [(7, "hard", False), (11, "realistic", True)]
    )
    def test_skeletonize_of_a_hand_is_scikit_images(self, seed, preset, log):
        """And on the digits' masks of phantom hands (a palm takes dozens of iterations)."""
        from skimage.morphology import skeletonize as skimages

        from xrayjoints.axes import skeletonize

        mask = digit_mask(make_phantom(seed, preset=preset).pixels, log_scale=log).mask
        ours = skeletonize(mask)
        np.testing.assert_array_equal(ours, skimages(mask))
        assert 500 < ours.sum() < 0.1 * mask.sum()

    def test_skeleton_of_the_masks_box_is_the_whole_images(self):
        """find_tips skeletonises the mask's bounding box: the same skeleton as the image's."""
        from xrayjoints.axes import skeletonize

        hm = digit_mask(make_phantom(7, preset="realistic", spacing_mm=SPACING).pixels)
        rows, cols = np.flatnonzero(hm.mask.any(axis=1)), np.flatnonzero(hm.mask.any(axis=0))
        box = (slice(rows[0] - 2, rows[-1] + 3), slice(cols[0] - 2, cols[-1] + 3))
        whole = skeletonize(hm.mask)
        np.testing.assert_array_equal(skeletonize(hm.mask[box]), whole[box])
        assert whole.sum() == whole[box].sum() > 100


class TestJoints:
    def _profile(self, dips, *, n=900, width=100.0, pairs=()):
        """A digit profile: background, a soft-tissue step, bone, dips at `dips`."""
        s = np.arange(n, dtype=float)
        v = np.full(n, 0.1)
        v[60:] = 0.35  # skin at 60
        v[85:] = 0.6  # tuft at 85
        v += np.where(s > 85, 0.0003 * (s - 85), 0)  # baseline rising into the palm
        for d in [*dips, *pairs]:
            v -= 0.25 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        pts = np.column_stack([s, np.zeros(n)])
        return Profile(s, v, pts), width

    def test_finds_tip_tuft_and_joints(self):
        # TIP 60; DIP 60+24, PIP +27, MCP +47 (relative 0.48, 0.27, 0.25)
        prof, _w = self._profile([180, 450, 730])
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        # (the TIP is where the rise is a quarter of the way up from the ground beside it: on
        # a step blurred by 1.7 px in all, 0.67 of that outside the step)
        assert found.positions["TIP"] == pytest.approx(60 - 0.67 * 1.7, abs=2)
        assert found.positions["TUFT"] == pytest.approx(85, abs=3)
        for name, at in zip(["DIP", "PIP", "MCP"], [180, 450, 730], strict=True):
            assert found.positions[name] == pytest.approx(at, abs=1.5)

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_marker_beyond_the_tip_is_not_the_ground(self, monkeypatch, rule):
        """The axis starts on a lead marker beyond the fingertip (realistic phantom 45017's
        ring): taken for the ground, it put the pulp below the ground's level, and the bone's
        rise was taken for the skin. The ground is the dark stretch between the marker and the
        skin (:data:`xrayjoints.joints.BRIGHT_BEYOND`): TIP and TUFT where they are."""
        from scipy import ndimage as ndi

        import xrayjoints.joints as J

        if not rule:
            monkeypatch.setattr(J, "BRIGHT_BEYOND", np.inf)
        n = 900
        s = np.arange(n, dtype=float)
        v = np.full(n, 0.05)
        v[:25] = 0.32  # the marker
        v[60:] = 0.25  # skin at 60
        v[85:] = 0.5  # tuft at 85
        v += np.where(s > 85, 0.0003 * (s - 85), 0)
        for d in (180, 450, 730):
            v -= 0.2 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        v = ndi.gaussian_filter1d(v, 1.0) + np.random.default_rng(0).normal(0, 0.002, n)
        found = locate_landmarks(
            Profile(s, v, np.column_stack([s, np.zeros(n)])), "middle", 100.0, tip_index=70
        )
        if rule:
            assert found.positions["TIP"] == pytest.approx(60, abs=2)
            assert found.positions["TUFT"] == pytest.approx(85, abs=3)
        else:
            assert found.positions["TIP"] > 80

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_faint_joint_is_looked_for_among_fainter_dips(self, monkeypatch, rule):
        """A middle finger in the usual proportions whose MCP joint space is a dip of about
        twice the profile's noise (a faded film): among dips 2.5 times the noise deep there
        are only two joints, and the digit got none. They are then looked for among dips
        1.5 times the noise deep (:data:`xrayjoints.joints.FAINT_DIP_NOISE`), with a
        ``faint-joints`` warning: 7 of 8 noisy copies find the MCP within 2 px (the eighth a
        noise dip 150 px on, with an ``implausible-ratio`` warning too; one copy's dip is
        deep enough for the usual floor)."""
        import xrayjoints.joints as J

        if not rule:
            monkeypatch.setattr(J, "FAINT_DIP_NOISE", J.DIP_NOISE)
        (r1, _), (r2, _) = J._REL_PRIOR["middle"]
        total = J._J_OVER_WIDTH["middle"] * 100.0
        dip = 60 + (1 - r1 - r2) * total
        joints = [dip, dip + r2 * total, dip + (r2 + r1) * total]  # DIP, PIP, MCP
        n = int(joints[-1]) + 200
        found, faint = [], 0
        for seed in range(8):
            s = np.arange(n, dtype=float)
            v = np.full(n, 0.1)
            v[60:] = 0.35
            v[85:] = 0.6
            v += np.where(s > 85, 0.0003 * (s - 85), 0)
            for at, depth in zip(joints, (0.25, 0.25, 0.03), strict=True):
                v -= depth * np.exp(-0.5 * ((s - at) / 2.0) ** 2)
            v += np.random.default_rng(seed).normal(0, 0.01, n)
            assert 0.03 < 2.5 * J.profile_noise(v)  # (the MCP's dip: below the usual floor)
            prof = Profile(s, v, np.column_stack([s, np.zeros(n)]))
            got = locate_landmarks(prof, "middle", 100.0, tip_index=70)
            codes = [code for code, _ in got.warnings]
            if "MCP" in got.positions:
                found.append(abs(got.positions["MCP"] - joints[2]) < 2)
                faint += "faint-joints" in codes
            else:
                assert "joints-not-found" in codes
        # (one copy's dip is deep enough for the usual floor)
        assert (len(found) == 8 and sum(found) >= 7 and faint == 7) == rule
        assert rule or len(found) == 1

    @pytest.mark.parametrize("ramp", [0.0, 0.06])
    def test_a_ramp_of_the_ground_is_not_the_skin(self, ramp):
        """RSNA 1707's thumb: the ground darkens towards the film's edge beyond the tip.

        The ground rises slowly towards the skin; it crosses the far end's level early,
        but the skin is the clear step further on.
        """
        from scipy import ndimage as ndi

        n = 900
        s = np.arange(n, dtype=float)
        v = 0.1 + ramp * np.clip(s / 60.0, 0, 1)  # (the ramp: 0.06 over 60 px)
        v[60:] = 0.2 + ramp  # skin at 60 (a faint soft-tissue step: 0.1)
        v[85:] = 0.6  # tuft at 85
        v += np.where(s > 85, 0.0003 * (s - 85), 0)
        for d in (180, 450, 730):
            v -= 0.25 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        prof = Profile(s, ndi.gaussian_filter1d(v, 1.5), np.column_stack([s, np.zeros(n)]))
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        # (the TIP is where the rise is a quarter of the way up from the ground beside it: on
        # a step blurred by 1.7 px in all, 0.67 of that outside the step)
        assert found.positions["TIP"] == pytest.approx(60 - 0.67 * 1.7, abs=2)
        assert found.positions["TUFT"] == pytest.approx(85, abs=3)

    @pytest.mark.parametrize("ground", ["flat", "bump"])
    def test_a_faint_pulp_is_the_skin_not_the_bone(self, ground):
        """Hard phantom 63183's middle: a pulp rising 0.03 over 0.3 widths from a flat ground,
        then the bone's step, far steeper. The gentle rise is the skin's (PULP_GROUND), and the
        TUFT is at the bone's step; the TIP and TUFT had been put on the bone's tip and inside
        the phalanx. A bump of the ground that falls back to it before the skin (RSNA 1437's
        thumb, shifted by half a pixel, took one for the pulp when this was tried without that
        condition) is no pulp."""
        from scipy import ndimage as ndi

        n = 900
        s = np.arange(n, dtype=float)
        if ground == "flat":  # the skin at 40, the pulp rising like the square root of depth
            depth = np.clip(s - 40, 0, None)
            v = 0.0006 * np.sqrt(np.clip(120 * depth - depth**2, 0, None))
            skin = 40
        else:  # a bump at 20-36, after a flat ground, that falls back; the skin a step at 50
            v = 0.02 * np.exp(-0.5 * ((s - 28) / 4.0) ** 2) + np.where(s >= 50, 0.12, 0.0)
            skin = 50
        v = np.where(s >= 72, v + 0.12 + 0.0002 * (s - 72), v)  # the bone's tip at 72
        for d in (200, 470, 750):
            v -= 0.05 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        noise = np.random.default_rng(0).normal(0, 0.0005, n)
        prof = Profile(s, ndi.gaussian_filter1d(v, 1.0) + noise, np.column_stack([s, np.zeros(n)]))
        found = locate_landmarks(prof, "middle", 110.0, tip_index=80)
        assert found.positions["TIP"] == pytest.approx(skin, abs=2)
        if ground == "flat":
            assert found.positions["TUFT"] == pytest.approx(72, abs=2)

    @pytest.mark.parametrize("level", [0.25, 0.5])
    def test_a_rounded_fingertip_is_found_at_its_skin(self, monkeypatch, level):
        """A fingertip is rounded: the tissue crossed thickens like the square root of the depth
        from the skin, and the profile's half-way point lies inside it (:data:`TIP_LEVEL`)."""
        from scipy import ndimage as ndi

        from xrayjoints import joints

        n = 900
        s = np.arange(n, dtype=float)
        depth = np.clip(s - 60, 0, None)  # the skin at 60, a pulp 50 px in radius
        v = 0.1 + 0.008 * np.sqrt(np.clip(100 * depth - depth**2, 0, None))
        v = np.where(s >= 95, v + 0.3, v)  # the tuft at 95
        for d in (180, 450, 730):
            v -= 0.25 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        prof = Profile(s, ndi.gaussian_filter1d(v, 1.0), np.column_stack([s, np.zeros(n)]))
        monkeypatch.setattr(joints, "TIP_LEVEL", level)
        tip = locate_landmarks(prof, "middle", 100.0, tip_index=70).positions["TIP"]
        if level == 0.25:  # (the default)
            assert tip == pytest.approx(60, abs=1)
        else:  # half-way up: 2.5 px inside the skin
            assert tip > 62

    @pytest.mark.parametrize("between", ["ramp", "plateau"])
    def test_the_skin_edges_tail_is_not_the_tuft(self, between):
        """DHA 3229's thumb read at other working sizes: the skin's edge, soft, still fell
        more steeply where the TUFT's window starts (0.08 widths inside) than the rise onto
        the bone further in, and the TUFT was put at the window's start, 11 px from the skin
        (the bone's tip 45 px in). When the profile goes on rising from there up to that
        rise, the rise is the tuft's. After a plateau (the pulp) it is too: the window starts
        where the skin's rise has ended (:data:`xrayjoints.joints.SKIN_RISE_END`; RSNA 1886's
        thumb, its pulp thick and its edge soft, had its TUFT 0.07 widths inside the skin at
        two phases of the working grid of four, 9 % of the finger's length off)."""
        from scipy.special import erf

        from xrayjoints.joints import TUFT_RAMP, smooth1d

        n = 900
        s = np.arange(n, dtype=float)
        tuft, spread = (95.0, 12.0) if between == "ramp" else (115.0, 8.0)
        v = 0.1 + 0.25 * (1 + erf((s - 50) / (8 * 2**0.5))) / 2  # skin at 50, soft (8 px)
        v += 0.15 * (1 + erf((s - tuft) / (spread * 2**0.5))) / 2  # the rise onto the bone
        v += np.where(s > tuft, 0.0003 * (s - tuft), 0)
        for d in (220, 490, 770):
            v -= 0.25 * np.exp(-0.5 * ((s - d) / 2.0) ** 2)
        # (the premise: the steepest point of the window, 58-110, is its start; between it
        # and the rise the slope stays above TUFT_RAMP of the rise's on the ramp only)
        grad = np.gradient(smooth1d(v, 2.0))
        assert np.argmax(grad[58:111]) == 0
        j = 70 + int(np.argmax(grad[70:111]))  # (the rise's steepest point)
        assert (grad[58:j].min() > TUFT_RAMP * grad[j]) == (between == "ramp")
        found = locate_landmarks(
            Profile(s, v, np.column_stack([s, np.zeros(n)])), "middle", 100.0, tip_index=70
        )
        # (a quarter of the way up the skin's soft edge: 0.67 of its 8 px outside its middle)
        assert found.positions["TIP"] == pytest.approx(50 - 0.67 * 8, abs=3)
        # (40 % of the way up the rise: a little distal to its steepest)
        assert tuft - 12 < found.positions["TUFT"] <= tuft

    def test_the_hands_length_prior_picks_the_mcp_it_gives(self):
        """With the TUFT-to-MCP distance the other fingers give, that MCP wins over a decoy."""
        n = 1000
        s = np.arange(n, dtype=float)
        v = np.full(n, 0.1)
        v[60:], v[85:] = 0.35, 0.6
        v += np.where(s > 85, 0.0003 * (s - 85), 0)
        # the MCP at 730 a little shallower than a dip 130 px proximal to it
        for at, depth in ((180, 0.25), (450, 0.25), (730, 0.2), (860, 0.25)):
            v -= depth * np.exp(-0.5 * ((s - at) / 2.0) ** 2)
        prof = Profile(s, v, np.column_stack([s, np.zeros(n)]))
        alone = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        hinted = locate_landmarks(prof, "middle", 100.0, tip_index=70, mcp_distance=730 - 84.3)
        assert alone.positions["MCP"] == pytest.approx(860, abs=1.5)
        assert hinted.positions["MCP"] == pytest.approx(730, abs=1.5)
        assert hinted.positions["PIP"] == pytest.approx(450, abs=1.5)

    def test_growth_plate_pair_takes_the_proximal_dip(self):
        # a physis 20 px (0.2 widths) distal to the PIP
        prof, _w = self._profile([180, 450, 730], pairs=[430])
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        assert found.positions["PIP"] == pytest.approx(450, abs=1.5)

    @staticmethod
    def _shaped(dips):
        """The same digit with dips of given (position, sigma, depth)."""
        n = 900
        s = np.arange(n, dtype=float)
        v = np.full(n, 0.1)
        v[60:] = 0.35
        v[85:] = 0.6
        v += np.where(s > 85, 0.0003 * (s - 85), 0)
        for d, sig, depth in dips:
            v -= depth * np.exp(-0.5 * ((s - d) / sig) ** 2)
        return Profile(s, v, np.column_stack([s, np.zeros(n)]))

    def test_broad_shallow_joint_behind_a_thin_deep_physis(self):
        # DHA 3167's ring PIP: the physis line is three times deeper than the joint space
        # 0.22 widths proximal to it, but the joint space is broader
        prof = self._shaped([(180, 2, 0.25), (428, 1.2, 0.3), (450, 3.5, 0.1), (730, 2, 0.25)])
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        assert found.positions["PIP"] == pytest.approx(450, abs=1.5)

    @pytest.mark.parametrize("physis", [True, False])
    def test_a_wide_flat_joint_space_is_a_candidate(self, monkeypatch, physis):
        """A child's MCP (RSNA 1675's little; the hard phantoms'): the joint space is a
        flat-bottomed trough 0.24 widths wide, a thin physis 0.24 widths distal to it. The
        narrow top-hat sees only the noise on the trough's floor; the wide one
        (:data:`xrayjoints.joints.WIDE_WINDOW`) sees the trough, and the MCP is its middle.
        Without the wide candidates the physis is taken for the MCP, or nothing is found."""
        from scipy import ndimage as ndi

        import xrayjoints.joints as J

        def profile(seed: int) -> Profile:
            dips = [(180, 2, 0.25), (450, 2, 0.25)] + ([(706, 1.2, 0.25)] if physis else [])
            prof = self._shaped(dips)
            s = prof.s
            box = ndi.gaussian_filter1d(((s > 718) & (s < 742)).astype(float), 1.5)
            noise = np.random.default_rng(seed).normal(0, 0.004, len(s))
            return Profile(s, prof.values - 0.2 * box + noise, prof.points)

        def mcps() -> list[float]:
            found = [locate_landmarks(profile(k), "middle", 100.0, tip_index=70) for k in range(6)]
            return [f.positions.get("MCP", np.nan) for f in found]

        assert mcps() == pytest.approx([730.0] * 6, abs=1.5)
        monkeypatch.setattr(J, "WIDE_SHARE", 0.0)  # (no trough is a floor: narrow dips only)
        blind = np.array(mcps())
        assert not (np.abs(blind - 730.0) < 10).any()
        assert (np.abs(blind[np.isfinite(blind)] - 706.0) < 1.5).all() == physis

    @pytest.mark.parametrize("seed", [0, 1, 2])
    def test_a_partner_within_the_noise_does_not_move_a_joint(self, seed, monkeypatch):
        """A broad dip 0.24 widths proximal to the PIP, a quarter as strong but under four
        times the profile's noise (DHA 3229's index PIP: a texture dip): no physis pair. The
        same dip a little deeper, clear of the noise, is the joint behind a physis."""
        import xrayjoints.joints as J

        def noisy(depth):
            prof = self._shaped([(180, 2, 0.25), (450, 2, 0.05), (474, 4, depth), (730, 2, 0.25)])
            rng = np.random.default_rng(seed)
            return Profile(prof.s, prof.values + rng.normal(0, 0.003, len(prof.s)), prof.points)

        faint, clear = noisy(0.02), noisy(0.028)
        assert locate_landmarks(faint, "middle", 100.0, tip_index=70).positions[
            "PIP"
        ] == pytest.approx(450, abs=1.5)
        assert locate_landmarks(clear, "middle", 100.0, tip_index=70).positions["PIP"] > 468
        monkeypatch.setattr(J, "PAIR_NOISE", 0.0)  # (without the rule the faint one moves it)
        assert locate_landmarks(faint, "middle", 100.0, tip_index=70).positions["PIP"] > 468

    def test_thin_shallow_dip_behind_a_broad_joint_is_not_taken(self):
        # the same strength ratio, but the proximal dip is the thinner one: texture, not a joint
        prof = self._shaped([(180, 2, 0.25), (450, 3.5, 0.25), (478, 1.0, 0.08), (730, 2, 0.25)])
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        assert found.positions["PIP"] == pytest.approx(450, abs=1.5)

    @pytest.mark.parametrize("angle", [0.0, 8.0, 20.0])
    def test_tuft_on_the_distal_phalanx_own_line(self, angle):
        """An axis running straight on past a turned distal phalanx: its tip is found again."""
        import math

        import cv2

        from xrayjoints.joints import tuft_on_bone_line

        width, length = 80.0, 100.0
        img = np.full((400, 400), 0.1, np.float32)
        joint = np.array([300.0, 200.0])
        u = np.array([-math.cos(math.radians(angle)), math.sin(math.radians(angle))])
        end = joint + length * u
        cv2.ellipse(img, (200, 250), (56, 190), 0, 0, 360, 0.3, -1)  # the soft tissue
        e = (round(end[1]), round(end[0]))
        cv2.line(img, (200, 300), e, 0.7, round(0.4 * width))  # the phalanx, round-ended
        cv2.circle(img, e, round(0.2 * width), 0.7, -1)
        img = cv2.GaussianBlur(img, (0, 0), 1.5)
        tip = end + 0.2 * width * u
        # the tuft as found on a straight axis, 90 px up from the joint (off the bone's side)
        got = tuft_on_bone_line(img, joint, joint + np.array([-90.0, 0.0]), width)
        if angle < 6.0:  # along the bone already: nothing to re-aim
            assert got is None
        else:
            assert got is not None
            assert np.hypot(*(got - tip)) < 3.0

    def test_tuft_on_the_bone_line_stops_short_of_the_skin(self):
        """The skin's edge just beyond a faint bone end is the steeper fall: not the tuft."""
        import math

        import cv2

        from xrayjoints.joints import TUFT_FROM_SKIN, tuft_on_bone_line

        width = 80.0
        joint = np.array([300.0, 200.0])
        u = np.array([-math.cos(math.radians(20.0)), math.sin(math.radians(20.0))])

        def at(d: float) -> tuple[int, int]:
            p = joint + d * u
            return round(p[1]), round(p[0])

        img = np.full((400, 400), 0.05, np.float32)
        cv2.line(img, at(-60.0), at(66.0), 0.35, 64)  # the pulp: its round end at 98 px
        cv2.line(img, at(-60.0), at(70.0), 0.5, 32)  # the phalanx, faint on it
        cv2.circle(img, at(70.0), 12, 0.5, -1)  # its tip at 82 px
        img = cv2.GaussianBlur(img, (0, 0), 1.5)
        tuft, skin = joint + 82.0 * u, joint + 98.0 * u  # (on the drawn line)
        found = joint + np.array([-85.0, 0.0])  # on a straight axis, off the bone's side
        blind = tuft_on_bone_line(img, joint, found, width)
        assert blind is not None and np.dot(blind - joint, u) > 92.0  # (the skin's round end)
        aimed = tuft_on_bone_line(img, joint, found, width, skin=skin)
        assert aimed is not None and np.hypot(*(aimed - tuft)) < 0.12 * width
        assert np.dot(aimed - joint, u) == pytest.approx(82.0, abs=3.0)  # the bone's end
        assert np.dot(skin - aimed, u) > TUFT_FROM_SKIN * width

    @pytest.mark.parametrize(("apart", "moves_thumb"), [(0.3, True), (0.38, False)])
    def test_growth_plate_partner_reach_is_narrower_on_the_thumb(self, apart, moves_thumb):
        """A weaker, broader dip proximal to the chosen joint takes its place (the chosen one a
        physis on the phalanx base) within 0.4 widths of a finger, 0.35 of the wider thumb."""
        from xrayjoints.joints import PAIR_REACH, PAIR_REACH_THUMB, _resolve_growth_plates

        width = 100.0
        s = np.arange(0.0, 1000.0)
        joint, partner = 400, 400 + round(apart * width)
        strength = {joint: 1.0, partner: 0.28}  # (above PAIR_RATIO_BROAD, below PAIR_RATIO)
        breadth = {joint: 6.0, partner: 7.0}
        for finger, moves in (("index", True), ("thumb", moves_thumb)):
            out = _resolve_growth_plates(
                [joint], [joint, partner], strength, breadth, s, width, finger
            )
            assert out == ([partner] if moves else [joint]), finger
        assert apart < PAIR_REACH and (apart < PAIR_REACH_THUMB) == moves_thumb

    @pytest.mark.parametrize(
        ("case", "moves"),
        [
            ("three dips", True),
            ("no physis distal to the joint", False),
            ("the physis a second minimum of the joint's trough", False),
            ("the joint narrower than the chosen dip", False),
            ("the joint too weak", False),
            ("a thumb", False),
            ("a PIP, not the MCP", False),
        ],
    )
    def test_an_mcp_on_the_metacarpal_heads_physis_moves_to_the_joint(self, case, moves):
        """Around a child's MCP: the physis of the metacarpal head (chosen, strong), the joint
        0.45 widths distal (broad, weaker) and the physis of the phalanx base 0.25 widths
        distal to it. The joint is the middle one; one dip short of that pattern, the choice
        stays."""
        from xrayjoints.joints import _resolve_growth_plates

        width = 100.0
        s = np.arange(0.0, 1000.0)
        pip, phalanx, joint, head = 300, 555, 580, 625  # (distal first: s grows proximally)
        if case == "the physis a second minimum of the joint's trough":
            phalanx = 570
        strength = {pip: 1.0, phalanx: 0.35, joint: 0.21, head: 0.46}
        breadth = {pip: 8.0, phalanx: 5.0, joint: 13.0, head: 7.0}
        if case == "the joint narrower than the chosen dip":
            breadth[joint] = 6.0
        if case == "the joint too weak":
            strength[joint] = 0.15  # (under PAIR_RATIO of the chosen dip's)
        cand = [pip, phalanx, joint, head]
        if case == "no physis distal to the joint":
            cand.remove(phalanx)
        finger = "thumb" if case == "a thumb" else "ring"
        picked = [pip, head] if case != "a PIP, not the MCP" else [head, 900]
        if case == "a PIP, not the MCP":
            strength[900], breadth[900], cand = 0.5, 8.0, [*cand, 900]
        out = _resolve_growth_plates(picked, cand, strength, breadth, s, width, finger)
        assert (out != picked) == moves, out
        if moves:
            assert out == [pip, joint]

    def test_impossible_proportions_are_not_reported(self):
        # the MCP's dip unseen: a dip 0.2 widths proximal to the PIP would give J1/J = 0.05
        prof, _w = self._profile([180, 450, 470])
        found = locate_landmarks(prof, "middle", 100.0, tip_index=70)
        assert not {"DIP", "PIP", "MCP"} & set(found.positions)
        assert "TUFT" in found.positions
        assert any(code == "joints-not-found" for code, _ in found.warnings)

    def test_too_few_dips(self):
        prof, _w = self._profile([180])
        found = locate_landmarks(prof, "ring", 100.0, tip_index=70)
        assert "DIP" not in found.positions
        assert any(code == "joints-not-found" for code, _ in found.warnings)

    @pytest.mark.parametrize("kind", ["dip", "fall"])
    def test_cmc_at_the_metacarpal_base(self, kind):
        """The base meets a carpal (a dip) or ends in soft tissue (a fall)."""
        j1, width = 200.0, 100.0
        base = _mc_ratio("index") * j1
        s = np.arange(0, 1.6 * base, 1.0)
        v = np.full(len(s), 0.6)
        if kind == "dip":
            v -= 0.25 * np.exp(-0.5 * ((s - base) / 2.0) ** 2)
        else:
            v = np.where(s > base, 0.3, 0.6)
        prof = Profile(s, v, np.column_stack([s, np.zeros(len(s))]))
        at, conf = locate_cmc(prof, "index", width, j1)
        # within 5 % of a digit's width (a narrow dip's distal flank is a fall too)
        assert at == pytest.approx(base, abs=0.05 * width)
        assert 0 < conf <= 0.5

    @given(st.integers(0, 2**32 - 1), st.floats(20.0, 150.0), st.floats(100.0, 400.0))
    @settings(max_examples=40, deadline=None)
    def test_cmc_choice_is_the_plain_scan_of_candidates(self, seed, width, j1):
        """The vectorised choice is the first strongest candidate of a plain scan, dips first."""
        import math

        from scipy import ndimage as ndi

        from xrayjoints.joints import _mc_ratio, _parabola_min, profile_noise

        rng = np.random.default_rng(seed)
        s = np.arange(0.0, 2.0 * j1 * _mc_ratio("ring"), 0.5)
        v = np.cumsum(rng.normal(0, 0.02, len(s))) + np.round(rng.random(len(s)) * 4) / 20
        prof = Profile(s, v, np.column_stack([s, np.zeros(len(s))]))
        got = locate_cmc(prof, "ring", width, j1)
        # the plain scan, as the function was first written
        ds, expected = 0.5, _mc_ratio("ring") * j1
        sm = ndi.gaussian_filter1d(v, max(0.5, 0.01 * width / ds))
        win = max(1, round(0.1 * width / ds))
        dips = ndi.grey_closing(sm, size=2 * win + 1) - sm
        falls = -np.gradient(ndi.gaussian_filter1d(v, max(0.7, 0.03 * width / ds))) * win
        noise = profile_noise(v) + 1e-6
        contrast = max(float(np.percentile(sm, 90) - np.percentile(sm, 10)) + 1e-6, 10 * noise)
        best, best_score, best_is_dip = None, 0.0, False
        for signal, is_dip in ((dips, True), (falls, False)):
            for i in range(1, len(s) - 1):
                if not (0.6 * expected <= s[i] <= 1.4 * expected):
                    continue
                if signal[i] >= signal[i - 1] and signal[i] > signal[i + 1]:
                    if signal[i] > 2.5 * noise:
                        spread = (0.08 if s[i] > expected else 0.15) * expected
                        prior = math.exp(-0.5 * ((s[i] - expected) / spread) ** 2)
                        score = float(signal[i] / contrast) * prior
                        if score > best_score:
                            best, best_score, best_is_dip = i, score, is_dip
        if best is None:
            assert got is None
        else:
            at = _parabola_min(sm, s, best) if best_is_dip else float(s[best])
            assert got is not None and got[0] == pytest.approx(at, abs=1e-9)

    def test_cmc_is_not_a_carpal_bones_far_edge(self):
        """The index's base meets the trapezoid in a joint space (a dip) at the expected length;
        the trapezoid ends 0.15 of that further on, in a fall 2.5 times as strong (DHA 3167, 3177,
        3229: the CMC was put there, 12-18 % of the metacarpal's length too far)."""
        j1, width = 400.0, 160.0
        base = _mc_ratio("index") * j1
        s = np.arange(0, 1.5 * base, 1.0)
        v = 0.6 - 0.12 * np.exp(-0.5 * ((s - base) / 6.0) ** 2)
        v = np.where(s > 1.15 * base, v - 0.3, v)
        prof = Profile(s, v, np.column_stack([s, np.zeros(len(s))]))
        at, _conf = locate_cmc(prof, "index", width, j1)
        assert at == pytest.approx(base, abs=0.05 * width)

    def test_no_cmc_on_a_flat_profile(self):
        s = np.arange(0, 600, 1.0)
        prof = Profile(s, np.full(len(s), 0.5), np.column_stack([s, np.zeros(len(s))]))
        assert locate_cmc(prof, "ring", 100.0, 200.0) is None

    def test_sample_profile_band_average(self):
        img = np.zeros((21, 50))
        img[10, :] = 1.0  # a thin line: averaged over 5 lines across it
        p = sample_profile(img, np.array([[10.0, 0.0], [10.0, 49.0]]), band=2, step=1, lines=5)
        np.testing.assert_allclose(p.values, 0.2)

    def test_gap_centre_is_midway_between_bone_ends_not_the_darkest_sample(self):
        # a gap from 2 to 10 whose floor slopes down towards a bright cortex at 10
        offs = np.arange(0.0, 21.0)
        v = np.where(offs < 2, 0.9, np.where(offs > 10, 1.0, 0.3 - 0.02 * offs))
        assert int(np.argmin(v)) == 10
        assert gap_centre(v, offs) == pytest.approx(6.0, abs=0.15)

    def test_gap_centre_none_when_the_minimum_is_on_the_edge(self):
        offs = np.arange(0.0, 11.0)
        assert gap_centre(offs.copy(), offs) is None

    @given(
        centre=st.floats(-5, 5),
        half=st.floats(1.0, 4.0),
        left=st.floats(0.3, 1.0),
        right=st.floats(0.3, 1.0),
    )
    def test_gap_centre_finds_a_box_gap_whatever_the_bone_levels(self, centre, half, left, right):
        offs = np.linspace(-10, 10, 401)
        v = np.where(offs < centre - half, left, np.where(offs > centre + half, right, 0.0))
        assert gap_centre(v, offs) == pytest.approx(centre, abs=0.06)

    def test_bone_centre_finds_a_bone_beside_the_axis(self):
        """A bone wholly to one side (the axis ran beside it) is still found, not lost."""
        offs = np.linspace(-8, 8, 33)
        prof = np.where(np.abs(offs - 4.5) <= 2.5, 1.0, 0.3)  # from +2 to +7
        assert bone_centre(prof, offs, 20.0) == pytest.approx(4.5, abs=0.3)

    def test_bone_centre_none_without_edges(self):
        offs = np.linspace(-10, 10, 41)
        assert bone_centre(np.ones(41), offs, 20.0) is None

    @given(
        st.lists(st.floats(10.0, 200.0), min_size=1, max_size=6),
        st.integers(0, 2**32 - 1),
        st.sampled_from(["noise", "bone", "steps"]),
    )
    @settings(max_examples=60, deadline=None)
    def test_bone_centre_is_the_plain_search_of_every_pair(self, widths, seed, kind):
        """The compiled scoring picks what a plain loop over all pairs of samples picks."""
        rng = np.random.default_rng(seed)
        offs = np.stack([np.linspace(-0.4 * w, 0.4 * w, 41) for w in widths])
        if kind == "noise":
            profs = rng.random(offs.shape)
        elif kind == "bone":
            mid = rng.uniform(-0.3, 0.3, (len(widths), 1)) * np.array(widths)[:, None]
            half = rng.uniform(0.1, 0.4, (len(widths), 1)) * np.array(widths)[:, None]
            profs = np.where(np.abs(offs - mid) < half, 1.0, 0.3) + 0.05 * rng.random(offs.shape)
        else:  # grey levels in a few steps: ties
            profs = np.round(3 * rng.random(offs.shape)) / 3
        for p, o, w in zip(profs, offs, widths, strict=True):
            x = bone_centre(p, o, w)
            g = np.zeros(41)
            for i in range(2, 39):
                g[i] = 0.125 * (p[i + 2] - p[i - 2]) + 0.25 * (p[i + 1] - p[i - 1])
            reach = float(np.abs(o).max()) + 1e-12
            best, pick = 0.0, None
            for i in range(41):
                for j in range(41):
                    if 0.2 * w <= o[j] - o[i] <= 0.85 * w and g[i] > 0 and g[j] < 0:
                        score = (g[i] - g[j]) * (1 - 0.5 * abs(0.5 * (o[i] + o[j])) / reach)
                        if score > best:
                            best, pick = score, (i, j)
            if pick is None:
                assert x is None
                continue

            def vertex(v, k, o=o):
                den = v[k - 1] - 2 * v[k] + v[k + 1]
                return o[k] + 0.5 * (v[k - 1] - v[k + 1]) / den * (o[1] - o[0]) if den < 0 else o[k]

            assert x == pytest.approx(0.5 * (vertex(g, pick[0]) + vertex(-g, pick[1])), abs=1e-9)

    @given(
        st.sampled_from(["thumb", "index", "little"]),
        st.lists(st.floats(5.0, 400.0), min_size=3, max_size=14, unique=True),
        st.lists(st.floats(0.01, 2.0), min_size=14, max_size=14),
    )
    @settings(max_examples=40, deadline=None)
    def test_best_combination_is_the_loop_over_every_combination(self, finger, at, st_):
        """The joints' choice, scored for all combinations at once, is the plain loop's
        (for a whole digit and for one cut by the image's edge)."""
        import math
        from itertools import combinations

        from xrayjoints.anatomy import JOINTS
        from xrayjoints.joints import _J_OVER_WIDTH, _LOG_J_SD, _REL_PRIOR, _best_combination

        s = np.sort(np.asarray(at))
        cand = list(range(len(s)))
        strength = dict(zip(cand, st_, strict=False))
        width, s_tip = 30.0, 0.0
        share = sum(mu for mu, _ in _REL_PRIOR[finger])  # (the proximal segments' of J)
        for cut in (False, True):
            best, best_score = None, -math.inf
            for combo in combinations(cand, len(JOINTS[finger])):
                seg = np.diff([s_tip, *[s[i] for i in combo]])
                if np.any(seg < 0.12 * width):
                    continue
                if cut:  # the distal segment at least as long as the others make it
                    seg[0] = max(seg[0], seg[1:].sum() * (1 - share) / share)
                total = float(seg.sum())
                rel = seg[::-1] / total
                z2 = sum(((rel[k] - mu) / sd) ** 2 for k, (mu, sd) in enumerate(_REL_PRIOR[finger]))
                zj = (math.log(total / width) - math.log(_J_OVER_WIDTH[finger])) / _LOG_J_SD
                score = 1.5 * sum(math.log(strength[i] + 0.05) for i in combo) - 0.5 * (z2 + zj**2)
                if score > best_score + 1e-9:
                    best, best_score = combo, score
            assert _best_combination(cand, strength, s, s_tip, width, finger, cut=cut) == best

    def test_a_cut_thumb_keeps_its_joints_near_the_image_edge(self):
        """A thumb that runs off the image just beyond its IP: with the edge taken for its
        tip, the IP (0.3 widths from the edge) makes a distal segment far too short for the
        priors, and the MCP and the base of the metacarpal were taken instead. Cut, the distal
        segment is only known to be at least that long."""
        from xrayjoints.joints import _best_combination

        width = 100.0
        s = np.array([30.0, 70.0, 200.0, 330.0])  # IP, its physis, MCP, the metacarpal's base
        strength = {0: 1.0, 1: 0.3, 2: 1.0, 3: 0.8}
        cand = [0, 1, 2, 3]
        assert _best_combination(cand, strength, s, 0.0, width, "thumb") == (2, 3)
        assert _best_combination(cand, strength, s, 0.0, width, "thumb", cut=True) == (0, 2)

    @staticmethod
    def _finger(width: float, bone: float, blur: float) -> tuple[np.ndarray, float]:
        """A straight finger down the image: sharp skin, a bone with soft (blurred) edges."""
        from scipy import ndimage as ndi

        img = np.full((300, 400), 0.05, np.float32)
        x, c = np.arange(400), 200.0
        img[:, np.abs(x - c) <= width / 2] = 0.3
        b = np.zeros_like(img)
        b[:, np.abs(x - c) <= bone * width / 2] = 0.3
        return img + ndi.gaussian_filter1d(b, blur, axis=1), c

    @given(
        st.floats(60, 150),  # the finger's width, px
        st.floats(0.3, 0.6),  # the bone's width, in finger widths (0.6: a condyle)
        st.floats(0.01, 0.08),  # its edges' blur, in finger widths
        st.floats(-0.15, 0.15),  # the axis off the bone's middle, in finger widths
    )
    @settings(max_examples=40, deadline=None)
    def test_centre_on_bone_inside_the_skin(self, width, bone, blur, off):
        """An axis off to one side brings the skin's edge into the search window: it must not
        pass for the bone's edge (the skin's step is the sharper)."""
        img, c = self._finger(width, bone, blur * width)
        pts = np.column_stack([np.arange(20.0, 280.0), np.full(260, c + off * width)])
        prof = sample_profile(img, pts, band=0.1 * width, step=1.0)
        _, col = centre_on_bone(img, prof, 130.0, width, inside_skin=True)
        assert col == pytest.approx(c, abs=1.0)

    def test_centre_on_bone_takes_the_skin_for_a_bone_edge_unless_told(self):
        """What the test above guards against: without `inside_skin`, the skin's rise and the
        bone's far edge are taken for the bone (this is right for a point in the palm)."""
        width = 100.0
        img, c = self._finger(width, 0.35, 3.0)
        pts = np.column_stack([np.arange(20.0, 280.0), np.full(260, c - 0.15 * width)])
        prof = sample_profile(img, pts, band=0.1 * width, step=1.0)
        assert abs(centre_on_bone(img, prof, 130.0, width)[1] - c) > 0.1 * width
        assert centre_on_bone(img, prof, 130.0, width, inside_skin=True)[1] == pytest.approx(
            c, abs=1.0
        )

    @given(
        st.lists(st.tuples(st.floats(20, 280), st.floats(0, 399)), min_size=1, max_size=6),
        st.booleans(),
    )
    @settings(max_examples=30, deadline=None)
    def test_centres_across_in_one_call_as_one_by_one(self, points, inside_skin):
        """The profiles of several points are sampled together; each point's offset is what
        it gets alone (None beside the finger, where no bone is seen)."""
        from xrayjoints.joints import _centres_across

        img, _ = self._finger(80.0, 0.4, 2.0)
        normal = np.array([0.0, 1.0])
        together = _centres_across(img, np.array(points), normal, 80.0, inside_skin)
        alone = [_centres_across(img, np.array([q]), normal, 80.0, inside_skin)[0] for q in points]
        assert together == alone

    def _lopsided(self, width: float, overhang: float, off: float):
        """A finger whose joint's head and base flare out to one side only (by `overhang`
        bone widths), its axis `off` widths beside the bone's middle."""
        img, c = self._finger(width, 0.4, 2.0)
        bone = 0.4 * width
        x, y = np.arange(img.shape[1]), np.arange(img.shape[0])[:, None]
        near = np.abs(y - 150.0) <= 0.12 * width  # the head and the base beside the gap
        side = (x > c + bone / 2) & (x <= c + bone / 2 + overhang * bone)
        img = np.where(near & side, img.max(), img).astype(np.float32)
        img[np.abs(y[:, 0] - 150.0) <= 0.02 * width] = 0.1  # the joint space
        pts = np.column_stack([np.arange(20.0, 280.0), np.full(260, c + off * width)])
        return img, c, sample_profile(img, pts, band=0.1 * width, step=1.0)

    @given(
        st.floats(60, 120),  # the finger's width, px
        st.floats(0.2, 0.5),  # the condyle's overhang to one side, in bone widths
        st.floats(-0.1, 0.1),  # the axis off the bone's middle, in finger widths
    )
    @settings(max_examples=25, deadline=None)
    def test_joint_centred_on_the_shafts_not_a_lopsided_condyle(self, width, overhang, off):
        """A joint whose head flares out to one side only (a condyle, an osteophyte): the
        profiles of :data:`JOINT_STATIONS`, on the shafts' ends, give the shafts' middle."""
        img, c, prof = self._lopsided(width, overhang, off)
        # (arc length 130: row 150, the joint)
        _, col = centre_on_bone(img, prof, 130.0, width, inside_skin=True, stations=JOINT_STATIONS)
        assert col == pytest.approx(c, abs=1.0)

    def test_profiles_beside_a_lopsided_condyle_see_its_flare(self):
        """Why: the two profiles right beside the gap (the default, for a TUFT) put the middle
        a quarter of the flare off to its side."""
        img, c, prof = self._lopsided(80.0, 0.4, 0.0)
        _, near_col = centre_on_bone(img, prof, 130.0, 80.0, inside_skin=True)
        assert near_col - c > 0.25 * 0.4 * 0.4 * 80.0

    @given(
        st.floats(-6, 6),  # the digit's middle off the profile's
        st.floats(6, 12),  # its half width
        st.floats(0.35, 0.8),  # the soft tissue's level over the bone's (above SKIN_LEVEL)
    )
    def test_skin_edges_of_a_box_digit(self, centre, half, soft):
        offs = np.linspace(-20, 20, 161)
        v = np.where(np.abs(offs - centre) <= half, soft, 0.0)
        v[np.abs(offs - centre) <= 0.4 * half] = 1.0
        left, right = skin_edges(v, offs)
        assert left == pytest.approx(centre - half, abs=0.3)
        assert right == pytest.approx(centre + half, abs=0.3)

    def test_skin_edges_none_on_a_side_that_only_rises(self):
        offs = np.linspace(-20, 20, 41)
        left, right = skin_edges(np.linspace(0.0, 1.0, 41), offs)  # darker to the left only
        assert right is None
        assert left == pytest.approx(-15.0, abs=0.6)

    @given(
        st.integers(0, 2**32 - 1),
        st.integers(5, 90),
        st.sampled_from(["noise", "digit", "steps"]),
    )
    @settings(max_examples=80, deadline=None)
    def test_skin_edges_are_the_plain_search_of_each_side(self, seed, n, kind):
        """The compiled edges (the tracker's too) are those of a plain numpy reading of the
        rule: from the middle outwards, the ground is the darkest sample, the edge the
        outermost crossing of SKIN_LEVEL of the way up from it to the brightest in between."""
        from xrayjoints.joints import SKIN_LEVEL

        rng = np.random.default_rng(seed)
        offs = np.linspace(-30.0, 30.0, n)
        if kind == "noise":
            v = rng.random(n)
        elif kind == "digit":
            mid, half = rng.uniform(-10, 10), rng.uniform(3, 25)
            v = np.where(np.abs(offs - mid) <= half, rng.uniform(0.2, 0.8), 0.05)
            v = v + np.where(np.abs(offs - mid) <= 0.4 * half, 0.3, 0.0) + 0.02 * rng.random(n)
        else:  # grey levels in a few steps: ties
            v = np.round(3 * rng.random(n)) / 3
        mid, step, want = n // 2, offs[1] - offs[0], []
        for sign, side in ((-1.0, v[mid::-1]), (1.0, v[mid:])):
            g = int(np.argmin(side))
            top = float(side[: g + 1].max())
            level = float(side[g]) + SKIN_LEVEL * (top - float(side[g]))
            above = np.flatnonzero(side[: g + 1] > level)
            if g == 0 or not len(above):
                want.append(None)
                continue
            k = int(above[-1])
            f = (side[k] - level) / max(float(side[k] - side[k + 1]), 1e-12)
            want.append(float(offs[mid] + sign * (k + f) * step))
        got = skin_edges(v, offs)
        for a, b in zip(got, want, strict=True):
            assert (a is None) == (b is None)
            if a is not None:
                assert a == pytest.approx(b, abs=1e-9)

    def test_the_trackers_bone_lies_inside_the_skin(self):
        """With the skin's edges given, a rise outside them is no cortex: the bone's edges
        are looked for between them (the tracker's search, :func:`bone_centre_within`)."""
        from xrayjoints import _compiled
        from xrayjoints.joints import _edge_pairs

        offs = np.linspace(-20.0, 20.0, 41)
        prof = np.where(offs > -14, 0.4, 0.05)  # the skin's step at -14
        prof[(offs > 2) & (offs < 12)] = 0.9  # the bone, from 2 to 12
        prof[offs > 15] = 0.6  # and a neighbour's soft tissue beyond it
        il, ir, wt = _edge_pairs(offs, 40.0)
        anywhere = _compiled.bone_centre(prof, offs, il, ir, wt)
        inside = _compiled.bone_centre_within(prof, offs, il, ir, wt, -12.0, np.inf)
        assert abs(anywhere - 7.0) > 3.0  # (the skin's step and the bone's far edge)
        assert inside == pytest.approx(7.0, abs=0.6)


class TestMeasure:
    #: issues about the whole image, which may name a digit in passing
    IMAGE_CODES = frozenset(
        {
            "inverted",
            "faint-soft-tissue",
            "two-hands",
            "side-mismatch",
            "names-from-lengths",
            "pair-split",
        }
    )

    @staticmethod
    def _hand_of_lengths(named: dict[str, str]) -> list:
        """MCP and TUFT of a thumb and fingers of the usual lengths, each under the name given."""
        from xrayjoints.anatomy import BONE_LENGTHS_MM
        from xrayjoints.measure import Landmark

        out = []
        for k, (true, name) in enumerate(named.items()):
            bones = ("P1", "P3") if true == "thumb" else ("P1", "P2", "P3")
            length = 4.0 * sum(BONE_LENGTHS_MM[true][b][0] for b in bones)
            x = 100.0 * k
            out += [
                Landmark(name, "MCP", x, 1000.0, 1.0),
                Landmark(name, "TUFT", x, 1000 - length, 1.0),
            ]
        return out

    @pytest.mark.parametrize(
        ("true", "named"),
        [
            (("index", "middle", "ring"), ("middle", "ring", "little")),  # little missing
            (("middle", "ring", "little"), ("index", "middle", "ring")),  # index missing
            (("index", "middle", "ring"), ("index", "middle", "ring")),  # named right
            (("index", "middle", "ring", "little"),) * 2,  # all five
        ],
    )
    def test_names_by_length_move_the_gap(self, true, named):
        """A thumb and three fingers named with the gap in the wrong place are named again."""
        from xrayjoints.measure import _names_by_length

        cands = {"thumb": object(), **{n: object() for n in named}}
        lms = self._hand_of_lengths({"thumb": "thumb", **dict(zip(true, named, strict=True))})
        got = _names_by_length(cands, lms)
        if true == named:
            assert got is None
        else:
            # the same digits in the same order round the hand, under their true names
            assert list(got) == ["thumb", *true]
            assert [got[n] for n in true] == [cands[n] for n in named]

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_gap_in_the_wrong_place_is_mended_on_a_hard_phantom(self, monkeypatch, rule):
        """Hard phantom 63091: its little finger hidden, the ring was taken as missing.

        The ring was named little (26 mm off); the fingers' lengths put the gap after the
        ring, and every digit is then within a millimetre.
        """
        from xrayjoints import measure as M

        if not rule:  # without the rule, the names stay one off: the test can fail
            monkeypatch.setattr(M, "_names_by_length", lambda *a: None)
        m, per = _finger_errors(63091, "hard")
        renamed = [i for i in m.issues if i.code == "names-from-lengths"]
        if rule:
            assert set(per.index) == {"thumb", "index", "middle", "ring"}
            assert (per < 1.0).all(), per.to_dict()
            assert len(renamed) == 1 and renamed[0].finger is None
        else:
            assert not renamed
            assert per.max() > 10.0

    @pytest.mark.parametrize("rule", [True, False])
    def test_names_that_leave_the_lengths_odd_are_not_kept(self, monkeypatch, rule):
        """Hard phantom 64081: other names made its lengths less wrong, not right.

        Kept, that reading put a 50 mm error on the middle finger and displaced the
        log-scale reading, in which every digit found is right.
        """
        from xrayjoints import measure as M

        if not rule:  # kept whenever the lengths agree better: the test can fail
            better = lambda a, b: M._length_spread(b) < M._length_spread(a) - M.RENAME_GAIN  # noqa: E731
            monkeypatch.setattr(M, "_renamed_agree", better)
        m, per = _finger_errors(64081, "hard")
        renamed = any(i.code == "names-from-lengths" for i in m.issues)
        assert renamed == (not rule)
        assert (per.max() < 1.0) == rule, per.to_dict()

    @pytest.mark.parametrize(
        "codes",
        [
            ("tip-in-tissue", "implausible-length"),
            ("tip-in-tissue", "length-from-hand"),
            ("tip-in-tissue",),
            ("implausible-length",),
        ],
    )
    def test_a_finger_in_tissue_and_of_odd_length_is_rejected(self, codes):
        """Both doubts together drop the finger's landmarks and axis; either alone does not."""
        from xrayjoints.measure import Issue, Landmark, Measurement, _reject_misplaced

        m = Measurement(
            landmarks=[Landmark(f, "MCP", 1.0, 2.0, 1.0) for f in ("ring", "little")],
            issues=[Issue("warning", c, f"the little's {c}") for c in codes],
            axes={"ring": None, "little": None},
        )
        _reject_misplaced(m)
        rejected = len(codes) == 2
        assert [lm.finger for lm in m.landmarks] == (["ring"] if rejected else ["ring", "little"])
        assert ("little" in m.axes) == (not rejected)
        mine = [i for i in m.issues if i.code == "finger-rejected"]
        assert len(mine) == int(rejected)
        if rejected:
            assert mine[0].finger == "little"

    @staticmethod
    def _touching_pair() -> tuple[np.ndarray, object]:
        """A mask of two fingers 12 px wide side by side (columns 40-52 and 52-64), pointing
        down, with rounded tips at rows 20 and 45, and the pair's skeleton end."""
        from xrayjoints.axes import TipCandidate

        mask = np.zeros((220, 110), np.uint8)
        for left, top in ((40, 20), (52, 45)):
            cv2.rectangle(mask, (left, top + 6), (left + 11, 210), 1, -1)
            cv2.circle(mask, (left + 6, top + 6), 6, 1, -1)
        path = np.column_stack([np.arange(30.0, 200.0), np.full(170, 52.0)])
        cand = TipCandidate(
            np.array([30.0, 52.0]), np.array([1.0, 0.0]), 24.0, 170.0, path, 5.0, free=0
        )
        return mask.astype(bool), cand

    def test_a_touching_pair_splits_into_its_two_fingers(self):
        """Each half on its own finger's midline, its tip a quarter of the pair's width
        inside that finger's own end, pointing along the pair."""
        from xrayjoints.axes import split_pair

        mask, cand = self._touching_pair()
        halves = split_pair(cand, mask)
        assert halves is not None and len(halves) == 2
        for half, (col, top) in zip(halves, ((46.0, 20), (58.0, 45)), strict=True):
            assert half.width == pytest.approx(12.0, abs=1.0)
            assert half.tip[1] == pytest.approx(col, abs=1.0)
            assert half.tip[0] == pytest.approx(top + 6.0, abs=1.5)
            assert abs(half.direction[1]) < 0.03
            assert np.abs(half.path[:, 1] - col).max() < 1.5 and half.free == len(half.path)

    def test_a_digit_wider_than_its_window_does_not_split(self):
        from xrayjoints.axes import split_pair

        mask, cand = self._touching_pair()
        assert split_pair(cand, np.ones_like(mask)) is None  # (no edges across it)
        assert split_pair(cand, np.zeros_like(mask)) is None  # (no digit at all)

    def test_a_pair_is_looked_for_only_in_a_hand_missing_a_finger(self, measured):
        """Four fingers of the usual widths (or five) give no pair to split."""
        from xrayjoints.axes import TipCandidate
        from xrayjoints.hand import HandMask
        from xrayjoints.measure import _wide_pair

        mask, pair = self._touching_pair()
        hm = HandMask(1.0, mask.astype(np.float32), mask.astype(np.float32), mask, 0.5, True)

        def digit(width):
            return TipCandidate(pair.tip, pair.direction, width, 100.0, pair.path, 5.0)

        five = {f: digit(12.0) for f in ("thumb", "index", "middle", "ring", "little")}
        assert _wide_pair(five, hm) is None
        four = {f: digit(12.0) for f in ("thumb", "index", "ring", "little")}
        assert _wide_pair(four, hm) is None
        four["index"] = digit(11.0)  # (narrower, and still one finger)
        assert _wide_pair(four, hm) is None

    @pytest.mark.parametrize("rule", [True, False])
    def test_two_fingers_touching_along_their_length_are_measured_apart(self, monkeypatch, rule):
        """Hard phantom 64020: index and middle touch along their length, one wide digit in the
        mask, whose axis ran between their bones (the middle was missing, the index 9 mm off).
        Split, every joint of the five digits lies within 1 mm."""
        from xrayjoints import measure as M

        if not rule:
            monkeypatch.setattr(M, "PAIR_WIDE", math.inf)
        ph = make_phantom(64020, preset="hard")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        joints = err[err.landmark.isin(["MCP", "PIP", "DIP", "IP"])]
        split = [i for i in m.issues if i.code == "pair-split"]
        if rule:
            assert set(joints.finger) == {"thumb", "index", "middle", "ring", "little"}
            assert joints.error_mm.max() < 1.0, joints.to_dict("records")
            assert len(split) == 1 and "the index and the middle" in split[0].message
        else:
            assert not split
            assert len(set(joints.finger)) == 4

    @pytest.mark.parametrize("wide", [1.45, 1.6])
    def test_a_pair_one_and_a_half_times_as_wide_is_split(self, monkeypatch, wide):
        """Realistic phantom 65040: middle and ring touch along their length, one digit 1.59
        times as wide as the others give (named the ring; the middle missing, the ring 18 mm
        off). At the former :data:`PAIR_WIDE` of 1.6 it was not split; at 1.45 every joint of
        the five lies within 0.6 mm."""
        from xrayjoints import measure as M

        monkeypatch.setattr(M, "PAIR_WIDE", wide)
        ph = make_phantom(65040, preset="realistic")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        joints = err[err.landmark.isin(["MCP", "PIP", "DIP", "IP"])]
        split = [i for i in m.issues if i.code == "pair-split"]
        if wide == 1.45:  # (the default)
            assert set(joints.finger) == {"thumb", "index", "middle", "ring", "little"}
            assert joints.error_mm.max() < 1.0, joints.to_dict("records")
            assert len(split) == 1 and "the middle and the ring" in split[0].message
        else:
            assert not split and "middle" not in set(joints.finger)

    @pytest.mark.parametrize("rule", [True, False])
    def test_an_mcp_on_a_physis_moves_to_its_joint_on_a_hard_phantom(self, monkeypatch, rule):
        """Hard phantom 64044 (a child): the little finger's MCP was taken on the physis of its
        metacarpal head, 4.1 mm proximal to the joint; with the three-dip rule it is on it."""
        from xrayjoints import joints as J

        if not rule:
            monkeypatch.setattr(J, "MC_PHYSIS_REACH", 0.0)
        ph = make_phantom(64044, preset="hard")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        mcp = err[(err.finger == "little") & (err.landmark == "MCP")].error_mm.iloc[0]
        assert (mcp < 1.0) if rule else (mcp > 3.0), mcp

    def test_names_are_judged_by_the_lengths_first_measured(self):
        """Hard phantom 64022 (fingertips cut by the image's top): its little finger hidden,
        the names were one off past the gap, the ring and middle 20-45 mm off. Judged by the
        lengths as first measured (not by joints chosen again to fit a wrong name's length),
        the names move, and the four digits lie within 1 mm. (Hard 63091, above, needs it too
        since the MCP's three-dip rule.)"""
        m, per = _finger_errors(64022, "hard")
        assert any(i.code == "names-from-lengths" for i in m.issues)
        assert len(per) == 4 and (per < 1.0).all(), per.to_dict()

    def test_a_second_reading_of_odd_lengths_does_not_displace_one_that_agrees(self):
        """A reading whose digits' lengths disagree (one 1.3 times too long) does not replace
        one whose lengths agree, unless it measures more digits."""
        from dataclasses import replace

        from xrayjoints.measure import Measurement, _lengths_worse

        five = self._hand_of_lengths({f: f for f in FINGERS})
        odd = [
            replace(lm, y=1000 - 1.3 * (1000 - lm.y)) if lm.finger == "ring" else lm for lm in five
        ]
        agree, disagree = Measurement(landmarks=five), Measurement(landmarks=odd)
        assert _lengths_worse(agree, disagree)
        assert not _lengths_worse(disagree, agree) and not _lengths_worse(agree, agree)
        four = Measurement(landmarks=[lm for lm in five if lm.finger != "little"])
        assert not _lengths_worse(four, disagree)  # (it finds a fifth digit)

    def test_the_halves_of_one_finger_are_no_pair(self):
        """A split is kept when its five digits' lengths agree and its two halves lie apart;
        not when the halves followed the same bones."""
        from dataclasses import replace

        from xrayjoints.anatomy import BONE_LENGTHS_MM, FINGERS, JOINTS
        from xrayjoints.axes import DigitAxis
        from xrayjoints.measure import Landmark, Measurement, _split_agrees

        lms, axes = [], {}
        for k, f in enumerate(FINGERS):
            bones = ("P1", "P3") if f == "thumb" else ("P1", "P2", "P3")
            length = 4.0 * sum(BONE_LENGTHS_MM[f][b][0] for b in bones)
            names = (*JOINTS[f], "TUFT")
            for i, name in enumerate(names):  # (MCP at y = 1000, TUFT one length on)
                lms.append(Landmark(f, name, 100.0 * k, 1000 - length * i / (len(names) - 1), 1))
            axes[f] = DigitAxis(f, np.zeros((2, 2)), 40.0)
        m = Measurement(landmarks=lms, axes=axes)
        assert _split_agrees(m, ("index", "middle"))
        onto = [replace(lm, x=lm.x - 95.0) if lm.finger == "middle" else lm for lm in lms]
        assert not _split_agrees(replace(m, landmarks=onto), ("index", "middle"))
        short = [lm for lm in lms if (lm.finger, lm.name) != ("ring", "DIP")]
        assert not _split_agrees(replace(m, landmarks=short), ("index", "middle"))

    def test_a_touching_pairs_fork_is_not_reported_as_a_finger(self):
        """Hard phantom 63059: ring and little touch along their length; the little's own tip
        is not found, and the pair's fork, in tissue, was measured as the little (63 mm off)."""
        m, per = _finger_errors(63059, "hard")
        assert set(per.index) == {"thumb", "index", "middle", "ring"}
        assert (per < 1.0).all(), per.to_dict()
        assert [i.finger for i in m.issues if i.code == "finger-rejected"] == ["little"]

    @pytest.mark.parametrize(
        ("message", "finger"),
        [
            ("the ring's tip does not end in the open (its axis starts inside the hand)", "ring"),
            ("the index (MCP to TUFT) is 1.16 times as long as the other fingers give", "index"),
            ("the thumb (MCP to TUFT) is 1.27 times as long as the fingers give", "thumb"),
            ("the middle was not found", "middle"),
            ("no plausible joint spacing on the little", "little"),
            (
                "the file says left but the thumb's position says right; the file's side is used",
                None,
            ),
            ("which finger is which is uncertain", None),
            ("the image holds two hands; only one (left) was measured", None),
        ],
    )
    def test_an_issue_names_its_digit(self, message, finger):
        from xrayjoints.measure import Issue

        assert Issue("warning", "any", message).finger == finger

    @pytest.mark.parametrize(("seed", "negative"), [(17002, False), (17012, True)])
    def test_every_digits_warning_names_its_digit(self, seed, negative):
        """On hard phantoms with many warnings (of the digits and, as a negative, of the
        image), each warning about a digit is found to be about one, and none about the
        image is."""
        ph = make_phantom(seed, preset="hard")
        pixels = 1.0 - ph.pixels if negative else ph.pixels
        m = measure(Radiograph(pixels, ph.spacing_mm, None, {}))
        assert len(m.issues) >= 4
        assert negative == any(i.code == "inverted" for i in m.issues)
        for issue in m.issues:
            assert (issue.finger is None) == (issue.code in self.IMAGE_CODES), issue

    def test_the_overlay_names_a_digits_warnings(self, measured):
        from copy import deepcopy

        from xrayjoints.measure import Issue
        from xrayjoints.report import overlay_text

        m = deepcopy(measured)
        plain = overlay_text(m)
        assert not any("check:" in line for line in plain)
        m.issues += [
            Issue("warning", "implausible-length", "the ring (MCP to TUFT) is 1.2 times as long"),
            Issue("warning", "tip-in-tissue", "the ring's tip does not end in the open"),
            Issue("warning", "side-mismatch", "the file says right but the thumb's position says"),
        ]
        lines = overlay_text(m)
        ring = next(line for line in lines if line.startswith("ring:"))
        assert ring.endswith("mm  check: implausible-length, tip-in-tissue")
        assert [line for line in lines if not line.startswith("ring:")] == [
            line for line in plain if not line.startswith("ring:")
        ]

    def test_the_overlay_draws_the_axes_up_to_their_last_landmark(self, measured):
        """An axis tracked on into the wrist is drawn to just past its digit's most proximal
        landmark (CMC where found): a start of the axis that reaches every landmark's nearest
        point and ends at most 0.3 of its width beyond the last one. A digit without landmarks
        keeps its whole axis."""
        from xrayjoints.report import AXIS_BEYOND, drawn_axis

        cut = 0
        for finger, axis in measured.axes.items():
            pts = axis.points
            mine = [lm for lm in measured.landmarks if lm.finger == finger]
            drawn = drawn_axis(pts, mine, axis.width)
            assert np.array_equal(drawn, pts[: len(drawn)]), finger
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
            near = [int(np.argmin(np.hypot(*(pts - [lm.y, lm.x]).T))) for lm in mine]
            assert max(near) < len(drawn), finger
            step = float(np.max(np.diff(arc)))
            assert arc[len(drawn) - 1] - arc[max(near)] <= AXIS_BEYOND * axis.width + step
            cut += len(drawn) < len(pts)
            assert len(drawn_axis(pts, [], axis.width)) == len(pts)
            # a digit with a CMC keeps the track its metacarpal was followed on, from the MCP
            cmc = [lm for lm in mine if lm.name == "CMC"]
            assert (axis.metacarpal is not None) == bool(cmc), finger
            if cmc:
                mcp = next(lm for lm in mine if lm.name == "MCP")
                start = axis.metacarpal[0]
                assert np.hypot(start[0] - mcp.y, start[1] - mcp.x) < 0.3 * axis.width
                ends = np.hypot(*(axis.metacarpal - [cmc[0].y, cmc[0].x]).T).min()
                assert ends < 0.3 * axis.width, finger  # (the CMC is centred across from it)
        assert cut >= 1  # (two of this phantom's axes run on past their CMCs)

    def test_accuracy_on_a_phantom(self, measured, phantom):
        err, presence = _errors_mm(measured, phantom)
        assert presence.in_detected[presence.in_manual].mean() >= 0.95
        assert err.error_mm.median() < 1.0
        assert (err.error_mm <= 2.0).mean() >= 0.85
        assert measured.side == "left"

    def test_joints_on_the_bones_middle_on_a_phantom(self, measured, phantom):
        """The joints' precision on a clean phantom: a tenth of a millimetre. (0.29 mm when the
        MCP was moved across onto the middle that profiles in the palm gave, and the PIP and
        DIP onto that of profiles on their condyles.)"""
        err, _ = _errors_mm(measured, phantom)
        joints = err[err.landmark.isin(["MCP", "PIP", "DIP", "IP"])]
        assert joints.error_mm.median() < 0.15  # (0.08)
        mcp = {(lm.finger): lm for lm in measured.landmarks if lm.name == "MCP"}
        for finger, axis in measured.axes.items():  # the MCP stays on the tracked axis
            if finger in mcp:
                a, b = axis.points[:-1], axis.points[1:]
                q = np.array([mcp[finger].y, mcp[finger].x])
                f = np.clip(np.einsum("ij,ij->i", q - a, b - a) / ((b - a) ** 2).sum(1), 0, 1)
                assert np.hypot(*(a + f[:, None] * (b - a) - q).T).min() < 0.5

    def test_cmc_found_on_a_phantom(self, measured, phantom):
        err, _ = _errors_mm(measured, phantom)
        cmc = err[err.landmark == "CMC"]
        assert len(cmc) >= 4
        assert cmc.error_mm.median() < 2.0
        assert all(lm.confidence <= 0.5 for lm in measured.landmarks if lm.name == "CMC")

    def test_lengths_table(self, measured):
        lengths = measured.lengths_table("a")
        assert list(lengths.columns) == [
            "image",
            "side",
            "finger",
            "segment",
            "length_px",
            "length_mm",
            "relative",
        ]
        np.testing.assert_allclose(lengths.length_mm, lengths.length_px * SPACING)
        rel = lengths.dropna(subset=["relative"])
        main = rel[rel.segment.isin(["J1", "J2", "J3"])]
        np.testing.assert_allclose(main.groupby("finger").relative.sum(), 1.0)

    def test_mirrored_image_gives_mirrored_landmarks(self, measured, phantom):
        flipped = np.ascontiguousarray(phantom.pixels[:, ::-1])
        m2 = measure(Radiograph(flipped, SPACING, None, {}))
        assert m2.side == "right"
        a = measured.landmarks_table("a").set_index(["finger", "landmark"])
        b = m2.landmarks_table("a").set_index(["finger", "landmark"])
        common = a.index.intersection(b.index)
        assert len(common) >= 0.9 * len(a)
        w = phantom.pixels.shape[1]
        dx = (w - 1 - b.loc[common, "x"]) - a.loc[common, "x"]
        dy = b.loc[common, "y"] - a.loc[common, "y"]
        assert np.median(np.hypot(dx, dy)) * SPACING < 0.5

    def test_rotation_by_90_keeps_lengths(self, measured, phantom):
        rot = np.ascontiguousarray(np.rot90(phantom.pixels))
        m2 = measure(Radiograph(rot, SPACING, None, {}))
        a = measured.lengths_table("a").set_index(["finger", "segment"]).length_mm
        b = m2.lengths_table("a").set_index(["finger", "segment"]).length_mm
        common = a.index.intersection(b.index)
        assert len(common) >= 0.9 * len(a)
        assert np.median(np.abs(a[common] - b[common])) < 0.5

    def test_file_side_wins_and_mismatch_warns(self, phantom):
        m = measure(Radiograph(phantom.pixels, SPACING, "right", {}))
        assert m.side == "right"
        assert any(i.code == "side-mismatch" for i in m.issues)

    def test_no_hand(self):
        rng = np.random.default_rng(0)
        with pytest.raises(NoHandFoundError, match="no hand"):
            measure(Radiograph(rng.random((300, 300)).astype(np.float32), None, None, {}))

    def test_two_hands_measure_one_and_say_so(self, phantom):
        """A film with two hands: one whole hand is measured (not a mix), with a warning."""
        px = phantom.pixels
        both = np.hstack([px, px[:, ::-1]])
        m = measure(Radiograph(both, phantom.spacing_mm, None, {}))
        assert any(i.code == "two-hands" for i in m.issues)
        err, _ = _errors_mm(m, phantom)
        if (err.error_mm > 20).mean() > 0.5:  # the mirrored copy was measured: mirror the truth
            mirrored = phantom.landmarks.assign(x=both.shape[1] - 1 - phantom.landmarks.x)
            err, _ = landmark_errors(
                m.landmarks_table("a"), mirrored.assign(image="a"), {"a": phantom.spacing_mm}
            )
        assert err.error_mm.median() < 1.0
        assert len(err) >= 20

    def test_a_cut_finger_makes_a_reading_doubtful(self):
        """A digit running off the image (perhaps a film's band, not a finger) is a doubt."""
        from xrayjoints.measure import Issue, Measurement, _doubts

        m = Measurement(spacing_mm=None)
        assert _doubts(m) == 0
        m.issues.append(Issue("warning", "finger-cut", "the little runs off the image"))
        m.issues.append(Issue("warning", "side-mismatch", "not a doubt about the digits"))
        assert _doubts(m) == 1.0

    @given(st.floats(0.05, 20.0), st.floats(-0.03, 0.03), st.sampled_from(["middle", "little"]))
    @settings(max_examples=30, deadline=None)
    def test_a_finger_much_shorter_than_the_others_is_flagged(self, scale, jitter, odd):
        """Hard phantom 13034: the middle's MCP was taken at its PIP, with no warning; its
        MCP->TUFT length was 0.79 times what the other fingers gave. (The other fingers agree
        within 9 % here, as the real films' do within 8 %: with one finger far off, a finger
        15 % from the rest's median is flagged too, at ODD_WARN.)"""
        from xrayjoints.anatomy import BONE_LENGTHS_MM
        from xrayjoints.measure import (
            ODD_LENGTH,
            Issue,
            Landmark,
            Measurement,
            _doubts,
            _odd_lengths,
        )

        def hand(factor):
            out = []
            for k, f in enumerate(["index", "middle", "ring", "little"]):
                length = scale * sum(BONE_LENGTHS_MM[f][b][0] for b in ("P1", "P2", "P3"))
                length *= (1 + jitter * (k - 1.5)) * (factor if f == odd else 1.0)
                out += [Landmark(f, "MCP", 10.0 * k, 0.0, 1.0)]
                out += [Landmark(f, "TUFT", 10.0 * k + 0.3 * length, length, 1.0)]
            return out

        assert _odd_lengths(hand(1.0)) == []  # any scale, a few % apart
        short = _odd_lengths(hand(0.75))
        assert [i.code for i in short] == ["implausible-length"] and odd in short[0].message
        assert _odd_lengths(hand(1.2 * ODD_LENGTH))[0].message.split()[1] == odd
        m = Measurement(issues=short)
        assert _doubts(m) == 0.0 and isinstance(short[0], Issue)

    @given(st.floats(0.05, 20.0), st.floats(0.4, 2.5), st.integers(3, 4))
    @settings(max_examples=40, deadline=None)
    def test_a_thumb_much_longer_or_shorter_than_the_fingers_give_is_flagged(
        self, scale, factor, n_fingers
    ):
        """DHA 3167 on a turned film: the index was taken for the thumb (its MCP at the index's
        PIP), 0.68 times the thumb the fingers give, and no warning said so; RSNA 1405 on a
        large background: an axis across the palm, 1.9 times."""
        from xrayjoints.anatomy import BONE_LENGTHS_MM
        from xrayjoints.measure import ODD_WARN, Landmark, _odd_fingers, _odd_lengths

        lms = []
        for k, f in enumerate(["index", "middle", "ring", "little"][:n_fingers]):
            length = scale * sum(BONE_LENGTHS_MM[f][b][0] for b in ("P1", "P2", "P3"))
            lms += [Landmark(f, "MCP", 10.0 * k, 0.0, 1.0)]
            lms += [Landmark(f, "TUFT", 10.0 * k, length, 1.0)]
        length = scale * sum(BONE_LENGTHS_MM["thumb"][b][0] for b in ("P1", "P3")) * factor
        lms += [Landmark("thumb", "MCP", -20.0, 0.0, 1.0)]
        lms += [Landmark("thumb", "TUFT", -20.0 - 0.6 * length, 0.8 * length, 1.0)]
        assume(abs(abs(math.log(factor)) - math.log(ODD_WARN)) > 1e-6)  # (not on the edge)
        issues = _odd_lengths(lms)
        odd = abs(math.log(factor)) > math.log(ODD_WARN)
        assert [i.message.split()[1] for i in issues] == (["thumb"] if odd else [])
        if issues:
            assert issues[0].code == "implausible-length"
            said = issues[0].message.split(" is ")[1]
            assert (
                said.split()[1:] == "times as long as the fingers give; check the overlay".split()
            )
            assert float(said.split()[0]) == pytest.approx(factor, abs=0.0051)
        assert _odd_fingers(lms) == {}  # the fingers agree: none is re-chosen for the thumb
        assert _odd_lengths(lms[:4] + lms[-2:]) == []  # two fingers: no verdict

    @given(
        st.floats(0.05, 20.0),
        st.floats(1.5, 2.5),
        st.sampled_from([("middle", "little"), ("index", "ring"), ("index", "middle")]),
        st.sampled_from([None, "short", "long"]),
    )
    @settings(max_examples=40, deadline=None)
    def test_two_against_two_the_thumb_decides(self, scale, factor, long_pair, thumb):
        """RSNA 1555 turned 60 degrees: the DIP was missed in the middle and the little, whose
        joints then ran one further (about 2 times as long). The median of the other three
        is either pair's: the index and ring were 're-chosen' long too."""
        from xrayjoints.anatomy import BONE_LENGTHS_MM
        from xrayjoints.measure import Landmark, _odd_fingers

        def bones(f, names):
            return scale * sum(BONE_LENGTHS_MM[f][b][0] for b in names)

        lms = []
        for k, f in enumerate(["index", "middle", "ring", "little"]):
            length = bones(f, ("P1", "P2", "P3")) * (factor if f in long_pair else 1.0)
            lms += [
                Landmark(f, "MCP", 10.0 * k, 0.0, 1.0),
                Landmark(f, "TUFT", 10.0 * k, length, 1.0),
            ]
        if thumb:
            length = bones("thumb", ("P1", "P3")) * (factor if thumb == "long" else 1.0)
            lms += [Landmark("thumb", "MCP", -20.0, 0.0, 1.0)]
            lms += [Landmark("thumb", "TUFT", -20.0, length, 1.0)]
        odd = _odd_fingers(lms)
        short_pair = {"index", "middle", "ring", "little"} - set(long_pair)
        if thumb is None:
            assert set(odd) == {"index", "middle", "ring", "little"}  # undecided: all four
        else:
            wrong = set(long_pair) if thumb == "short" else short_pair
            assert set(odd) == wrong
            for f in wrong:  # the length they should have, from the other pair
                ratio, _distance = odd[f]
                assert ratio == pytest.approx(factor ** (1 if f in long_pair else -1), rel=1e-6)

    @given(
        st.lists(st.floats(-1, 1), min_size=5, max_size=60),
        st.floats(0.01, 100),
        st.floats(-10, 10),
    )
    @settings(max_examples=40, deadline=None)
    def test_profile_noise_share_ignores_the_grey_scale(self, values, gain, offset):
        from hypothesis import assume

        from xrayjoints.measure import _noise_share

        v = np.asarray(values)
        # (a range below the float resolution at the offset is lost in the addition itself)
        assume(np.ptp(v) > 1e-6)
        assert _noise_share(gain * v + offset) == pytest.approx(_noise_share(v), rel=1e-6, abs=1e-9)

    def test_faded_films_are_profiled_over_a_wider_band(self, monkeypatch):
        """Hard phantoms faded to a quarter of their grey range, with noise: joints drowned in
        the noise of the narrow band (86.2 % within 2 mm on seeds 111-118; 89.5 % over the
        wider band. On 111, 112 and 115 alone, 82 and 86 % until the TIP was put a quarter of
        the way up the skin's rise, 84 and 86 % since; before the wide top-hat's candidates
        found their flat joint spaces, 67 and 81 %)."""
        import xrayjoints.measure as M

        def share(seed, rule):
            ph = make_phantom(seed, preset="hard", spacing_mm=SPACING)
            rng = np.random.default_rng(0)
            px = (0.35 + 0.25 * ph.pixels + rng.normal(0, 0.015, ph.pixels.shape)).astype(
                np.float32
            )
            monkeypatch.setattr(M, "NOISY_PROFILE", 0.02 if rule else np.inf)
            m = measure(Radiograph(px, SPACING, None, {}))
            err, _ = _errors_mm(m, ph)
            kinds = ["MCP", "PIP", "DIP", "IP", "TUFT"]
            good = err[err.landmark.isin(kinds) & (err.error_mm <= 2)]
            return len(good) / ph.landmarks.landmark.isin(kinds).sum()

        seeds = range(111, 119)
        wide = np.mean([share(s, True) for s in seeds])
        narrow = np.mean([share(s, False) for s in seeds])
        assert wide >= narrow + 0.025

    @pytest.mark.parametrize("gamma", [2.2, 2.6])
    def test_faint_soft_tissue_is_found_on_a_log_scale(self, gamma):
        """A steep grey scale hides the soft tissue from the linear mask; the log one finds it.

        The linear mask keeps bones and doubts (or nothing finger-like: then the log
        scale is the last try), and the log reading, with no more doubts, is kept.
        """
        from xrayjoints.errors import NoHandFoundError
        from xrayjoints.measure import _doubts, _measure_once

        ph = make_phantom(111, preset="hard")
        px = (np.clip(ph.pixels, 0, 1) ** gamma).astype(np.float32)
        rg = Radiograph(px, ph.spacing_mm, None, {})
        truth = ph.landmarks.assign(image="a")

        def share(reading):
            err, pres = landmark_errors(reading.landmarks_table("a"), truth, {"a": ph.spacing_mm})
            return (err.error_mm <= 2).sum() / pres.in_manual.sum()

        m = measure(rg)
        assert any(i.code == "faint-soft-tissue" for i in m.issues)
        assert share(m) > 0.45
        try:
            linear = _measure_once(rg, px, MeasureParams(), log_scale=False)
        except NoHandFoundError:
            return
        assert _doubts(m) <= _doubts(linear)
        assert share(linear) < share(m) - 0.1  # (about 0.3 against 0.45 or more)

    def test_soft_tissue_just_outside_the_mask_lowers_its_threshold(self, monkeypatch):
        """A mottled film: the threshold cuts the soft tissue off, which then rims the mask."""
        import xrayjoints.measure as M
        from xrayjoints.axes import find_tips

        ph = make_phantom(12032, preset="hard")
        assert ph.meta["mottle"] > 0.01
        hm = digit_mask(ph.pixels)
        named = identify_fingers(find_tips(hm))[0]
        assert M._beside_the_tips(hm, named) > M.SOFT_RIM * hm.threshold
        truth = ph.landmarks.assign(image="a")

        def share(m):
            err, pres = landmark_errors(m.landmarks_table("a"), truth, {"a": ph.spacing_mm})
            return (err.error_mm <= 2).sum() / pres.in_manual.sum()

        rg = Radiograph(ph.pixels, ph.spacing_mm, None, {})
        fixed = share(measure(rg))
        monkeypatch.setattr(M, "SOFT_RIM", np.inf)  # the pulps' level test only
        without = share(measure(rg))
        # (the digits' widths across their skin make up for a part of the soft tissue lost)
        assert fixed > 0.8 > without
        monkeypatch.setattr(M, "SKIN_WIDER", np.inf)  # and the mask's widths only
        none = share(measure(rg))
        # (28, 22 and 15 of 29 points; with both rules off 14 before the fingers' TUFTs were
        # re-aimed on their bones' lines too)
        assert without > 0.5 and without - none > 0.2

    def test_mottled_film_takes_its_threshold_from_the_soft_tissue(self, monkeypatch):
        """Film mottle lifts the image-wide threshold over the soft tissue; the pulp fixes it."""
        import cv2

        import xrayjoints.measure as M
        from xrayjoints.axes import find_tips

        ph = make_phantom(0, preset="realistic")
        rng = np.random.default_rng(0)
        mottle = cv2.GaussianBlur(rng.normal(0, 1, ph.pixels.shape).astype(np.float32), (0, 0), 6)
        px = np.clip(ph.pixels + 0.05 * mottle / mottle.std(), 0, 1).astype(np.float32)
        hm = digit_mask(px)
        level = M._soft_tissue_level(hm, identify_fingers(find_tips(hm))[0])
        assert hm.threshold > M.SOFT_CEILING * level  # the statistics' threshold is too high
        truth = ph.landmarks.assign(image="a")

        def share(m):
            err, pres = landmark_errors(m.landmarks_table("a"), truth, {"a": ph.spacing_mm})
            return (err.error_mm <= 2).sum() / pres.in_manual.sum()

        rg = Radiograph(px, ph.spacing_mm, None, {})
        fixed = measure(rg)
        monkeypatch.setattr(M, "SOFT_RIM", np.inf)  # the pulps' test alone is enough here
        # (0.86 with the mask's widths; the little's width across its skin, 1.3 times its
        # mask's, moves its MCP by 8 mm)
        assert share(measure(rg)) > 0.8
        monkeypatch.setattr(M, "SOFT_CEILING", np.inf)  # the image-wide threshold only
        worse = share(measure(rg))
        assert share(fixed) > 0.8 > worse  # (the widths across the skin save some digits)
        monkeypatch.setattr(M, "SKIN_WIDER", np.inf)  # and the mask's widths only
        assert worse > 0.3 > share(measure(rg))

    def test_fingertip_just_short_of_a_film_edge_is_found(self, phantom, monkeypatch):
        """A bright film edge 3 mm beyond a fingertip must not hide the finger."""
        import xrayjoints.axes as A

        lm = phantom.landmarks
        tip = lm[(lm.finger == "middle") & (lm.landmark == "TIP")].iloc[0]
        px = phantom.pixels.copy()
        edge = int(tip.y) - round(3.0 / phantom.spacing_mm)  # 3 mm beyond the skin
        px[max(0, edge - 30) : edge] = 0.9
        rg = Radiograph(px, phantom.spacing_mm, None, {})
        assert set(measure(rg).axes) == {"thumb", "index", "middle", "ring", "little"}
        monkeypatch.setattr(A, "BEYOND_TIP", (0.9,))  # the background looked for further out
        assert "middle" not in measure(rg).axes

    def test_film_inside_a_dark_surround_keeps_its_texture_out(self, phantom, monkeypatch):
        """A mottled film on a wider black ground: its texture must not pass the threshold."""
        import cv2

        import xrayjoints.hand as H

        rng = np.random.default_rng(0)
        mottle = cv2.GaussianBlur(
            rng.normal(0, 1, phantom.pixels.shape).astype(np.float32), (0, 0), 6
        )
        film = np.clip(0.12 + phantom.pixels + 0.04 * mottle / mottle.std(), 0, 1)
        h, w = film.shape
        big = np.zeros((int(1.7 * h), int(1.7 * w)), np.float32)
        y0, x0 = (big.shape[0] - h) // 2, (big.shape[1] - w) // 2
        big[y0 : y0 + h, x0 : x0 + w] = film
        found = H.film_region(H.to_work(big)[0])
        assert found is not None and abs(found.mean() - 1 / 1.7**2) < 0.05
        truth = phantom.landmarks.assign(x=phantom.landmarks.x + x0, y=phantom.landmarks.y + y0)

        def share():
            m = measure(Radiograph(big, phantom.spacing_mm, None, {}))
            err, pres = landmark_errors(
                m.landmarks_table("a"), truth.assign(image="a"), {"a": phantom.spacing_mm}
            )
            return (err.error_mm <= 2).sum() / pres.in_manual.sum()

        # the flat black ground is a margin: the film is cut out of it (film_inside) and read
        # as if it filled the image, whatever the threshold's rule
        assert H.film_inside(big) == (y0, y0 + h, x0, x0 + w)
        assert share() > 0.5
        # on a surround that is not flat (a film askew, a grainy ground) the film stays in the
        # image, and the threshold keeps half the film's texture level
        import xrayjoints.measure as M

        monkeypatch.setattr(M, "film_inside", lambda pixels: None)
        assert share() > 0.5
        monkeypatch.setattr(H, "FILM_SHARE", 0.0)  # the whole image's statistics only
        assert share() < 0.1

    def test_no_film_is_seen_round_a_hand_on_a_dark_ground(self, phantom):
        from xrayjoints.hand import film_region, to_work

        assert film_region(to_work(phantom.pixels)[0]) is None

    @staticmethod
    def _turned_film(pixels: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray]:
        """The image as a film with a bright frame, wider at its corners, turned by `angle` on
        a black ground 1.5 times its size; and the affine map of its points."""
        import cv2

        film = np.asarray(pixels, np.float32).copy()
        h, w = film.shape
        b, k = round(0.005 * h), round(0.0375 * h)  # the frame's width, a corner's size
        for edge in (np.s_[:b, :], np.s_[-b:, :], np.s_[:, :b], np.s_[:, -b:]):
            film[edge] = 0.85
        yy, xx = np.mgrid[:k, :k]
        for r0, c0 in ((0, 0), (0, w - k), (h - k, 0), (h - k, w - k)):
            rr, cc = (yy if r0 == 0 else k - 1 - yy), (xx if c0 == 0 else k - 1 - xx)
            film[r0 : r0 + k, c0 : c0 + k][rr + cc < 0.6 * k] = 0.85  # a triangle in the corner
        big = np.zeros((int(1.5 * h), int(1.5 * w)), np.float32)
        y0, x0 = (big.shape[0] - h) // 2, (big.shape[1] - w) // 2
        big[y0 : y0 + h, x0 : x0 + w] = film
        turn = cv2.getRotationMatrix2D((big.shape[1] / 2, big.shape[0] / 2), angle, 1.0)
        turned = cv2.warpAffine(big, turn, big.shape[::-1], flags=cv2.INTER_LINEAR)
        m = turn.copy()  # (from the image's own points: shifted onto the ground, then turned)
        m[:, 2] += turn[:, :2] @ [x0, y0]
        return turned, m

    def test_a_turned_films_corners_give_no_fingertips(self, phantom, monkeypatch):
        """The bright triangles where a turned film's frame turns its corners are left out of
        the digits' mask: no tip candidate lies at a corner, and the hand is measured."""
        import xrayjoints.hand as H
        from xrayjoints.axes import find_tips

        img, m = self._turned_film(phantom.pixels, 30.0)
        lm = phantom.landmarks
        truth = lm.assign(
            x=m[0, 0] * lm.x + m[0, 1] * lm.y + m[0, 2],
            y=m[1, 0] * lm.x + m[1, 1] * lm.y + m[1, 2],
            image="a",
        )

        def nearest_tip_to_a_corner() -> float:
            hm = H.digit_mask(img)
            assert hm.corners is not None and len(hm.corners) == 4
            tips = np.array([c.tip for c in find_tips(hm)])
            return float(np.min(np.hypot(*(tips[:, None] - hm.corners[None]).transpose(2, 0, 1))))

        assert nearest_tip_to_a_corner() > 0.05 * 512
        got = measure(Radiograph(img, phantom.spacing_mm, None, {}))
        err, pres = landmark_errors(got.landmarks_table("a"), truth, {"a": phantom.spacing_mm})
        assert (err.error_mm <= 2).sum() / pres.in_manual.sum() > 0.9
        monkeypatch.setattr(H, "CORNER_BLOB", 0.0)  # (nothing is small enough to go)
        assert nearest_tip_to_a_corner() < 0.03 * 512

    def test_film_corners_of_a_turned_rectangle_and_none_of_a_disk(self):
        import cv2

        from xrayjoints.hand import film_corners

        box = cv2.boxPoints(((200.0, 150.0), (220.0, 150.0), 25.0))  # (x, y) corners
        film = np.zeros((300, 400), np.uint8)
        cv2.fillPoly(film, [np.round(box).astype(np.int32)], 1)
        found = film_corners(film.astype(bool))
        assert found is not None and found.shape == (4, 2)
        # each true corner (row, col) has a found one within two pixels
        d = np.hypot(*(box[:, None, ::-1] - found[None]).transpose(2, 0, 1))
        assert d.min(axis=1).max() <= 2.0
        disk = np.zeros((300, 400), np.uint8)
        cv2.circle(disk, (200, 150), 100, 1, -1)
        assert film_corners(disk.astype(bool)) is None

    def test_corner_blobs_are_the_small_parts_near_a_corner(self):
        from xrayjoints.hand import corner_blobs

        mask = np.zeros((400, 400), bool)
        mask[150:350, 100:300] = True  # the hand
        mask[20:150, 180:200] = True  # its finger, reaching for the corner at (0, 200)
        mask[370:395, 5:30] = True  # a blob in the corner at (399, 0)
        mask[200:220, 360:380] = True  # a marker far from every corner
        # (row, col); the finger's tip lies at the first
        corners = np.array([[10.0, 190.0], [0.0, 399.0], [399.0, 399.0], [399.0, 0.0]])
        gone = corner_blobs(mask, corners)
        expected = np.zeros_like(mask)
        expected[370:395, 5:30] = True
        np.testing.assert_array_equal(gone, expected)

    def test_fingertips_in_the_open(self, measured, phantom):
        """Axes that start beyond the skin read as in the open; started in the palm, they do not."""
        from copy import deepcopy

        from xrayjoints.measure import _tips_in_the_open

        px = np.asarray(phantom.pixels, np.float32)
        assert _tips_in_the_open(measured, px) < 0.2
        palm = deepcopy(measured)
        for finger, axis in palm.axes.items():  # start each axis at its own MCP instead
            mcp = next(lm for lm in palm.landmarks if lm.finger == finger and lm.name == "MCP")
            axis.points[0] = (mcp.y, mcp.x)
        assert _tips_in_the_open(palm, px) > 0.5
        # a negative is judged as it was read
        flipped = deepcopy(measured)
        flipped.inverted = True
        assert _tips_in_the_open(flipped, 1.0 - px) == pytest.approx(
            _tips_in_the_open(measured, px)
        )

    @pytest.mark.parametrize("finger", ["thumb", "index", "ring"])
    def test_a_finger_whose_axis_starts_in_the_palm_is_flagged(self, measured, phantom, finger):
        """A finger whose axis starts inside the hand gets a ``tip-in-tissue`` warning; the
        others, and a thumb (whose tip lies over soft tissue in many views), do not."""
        from copy import deepcopy

        from xrayjoints.measure import _tips_in_tissue

        px = np.asarray(phantom.pixels, np.float32)
        assert not any(i.code == "tip-in-tissue" for i in measured.issues)
        assert _tips_in_tissue(measured, px) == []
        moved = deepcopy(measured)
        mcp = next(lm for lm in moved.landmarks if lm.finger == finger and lm.name == "MCP")
        moved.axes[finger].points[0] = (mcp.y, mcp.x)
        flagged = [
            i.message.split("'s ")[0].removeprefix("the ") for i in _tips_in_tissue(moved, px)
        ]
        assert flagged == ([] if finger == "thumb" else [finger])

    @pytest.mark.parametrize("turn", [0.0, 20.0, 40.0])
    def test_a_distal_segment_off_the_digits_line_is_flagged(self, turn):
        """A TUFT that turns the distal segment more than OFF_LINE_DEG off the middle
        phalanx's line (a lead marker at the fingertip taken for it) gets a ``tip-off-line``
        warning; a finger's usual small bend does not. The thumb's line is MCP->IP."""
        from xrayjoints.measure import OFF_LINE_DEG, Landmark, _off_line

        a = math.radians(turn)
        marks = []
        for f, x0 in (("index", 0.0), ("thumb", 200.0)):
            names = ("MCP", "IP") if f == "thumb" else ("MCP", "PIP", "DIP")
            for k, name in enumerate(names):
                marks.append(Landmark(f, name, x0, 300.0 - 100.0 * k, 1.0))
            y = 300.0 - 100.0 * (len(names) - 1)
            marks.append(Landmark(f, "TUFT", x0 + 60 * math.sin(a), y - 60 * math.cos(a), 1.0))
        flagged = {i.finger for i in _off_line(marks) if i.code == "tip-off-line"}
        assert flagged == ({"index", "thumb"} if turn > OFF_LINE_DEG else set())

    def test_a_marker_at_a_fingertip_taken_for_it_is_flagged(self):
        """Realistic phantom 13037: a lead marker lies at the ring finger's tip, and its TIP
        and TUFT were put on the marker, 15.8 mm off, its joints right: no warning said so.
        The distal segment turns 35 degrees off the middle phalanx's line."""
        from xrayjoints.synth import make_phantom

        p = make_phantom(13037, preset="realistic")
        m = measure(Radiograph(p.pixels, None, None, {}))
        truth = p.landmarks.set_index(["finger", "landmark"])
        got = m.landmarks_table("p").set_index(["finger", "landmark"])
        off = np.hypot(
            *(got.loc[("ring", "TUFT"), ["x", "y"]] - truth.loc[("ring", "TUFT"), ["x", "y"]])
        )
        assert off * p.spacing_mm > 6.0  # (the premise: that TUFT is grossly wrong)
        flagged = {i.finger for i in m.issues if i.code == "tip-off-line"}
        assert flagged == {"ring"}

    @pytest.mark.parametrize("lost", [2, 3])
    def test_digits_measured_where_most_were_lost_are_flagged(self, measured, lost):
        """Where three of the five digits are missing or without joints, each digit still
        measured gets a ``partial-reading`` warning (nothing checks its identity or length);
        with two lost, the others vouch for the rest."""
        from copy import deepcopy

        from xrayjoints.measure import _partial_reading

        assert _partial_reading(measured) == []
        m = deepcopy(measured)
        gone = ["ring", "little", "thumb"][:lost]
        m.landmarks = [lm for lm in m.landmarks if lm.finger not in gone[1:]]
        m.issues = [
            Issue("warning", "joints-not-found", f"no plausible joint spacing on the {gone[0]}")
        ]
        m.issues += [Issue("warning", "finger-missing", f"the {f} was not found") for f in gone[1:]]
        flagged = [i.finger for i in _partial_reading(m)]
        assert flagged == ([] if lost < 3 else ["index", "middle"])
        # a digit measured only among faint dips counts as lost, and is flagged too
        m.issues.append(
            Issue("warning", "faint-joints", "the index's joint spaces barely stand out")
        )
        flagged = [i.finger for i in _partial_reading(m)]
        assert flagged == ["thumb", "index", "middle"][lost - 2 :]

    @pytest.mark.parametrize("doubted", [2, 3])
    def test_digits_without_doubts_in_a_doubtful_hand_are_flagged(self, measured, doubted):
        """Where three of the five digits have doubts of their own (here: chosen again with the
        hand's length, implausibly long, a tip inside the hand), each other digit measured gets
        a ``doubtful-hand`` warning; with two, none does. A digit already flagged as part of a
        partial reading, or with a doubt of its own, gets none."""
        from copy import deepcopy

        from xrayjoints.measure import _doubtful_hand

        assert _doubtful_hand(measured) == []
        m = deepcopy(measured)
        codes = ["length-from-hand", "implausible-length", "tip-in-tissue"][:doubted]
        m.issues = [
            Issue("warning", code, f"the {f}'s joints are doubtful")
            for code, f in zip(codes, ["thumb", "ring", "little"], strict=False)
        ]
        m.issues.append(Issue("warning", "finger-cut", "the middle runs off the image"))
        flagged = [i.finger for i in _doubtful_hand(m)]
        assert flagged == ([] if doubted < 3 else ["index", "middle"])
        m.issues.append(Issue("warning", "partial-reading", "the index was measured where"))
        assert [i.finger for i in _doubtful_hand(m)] == ([] if doubted < 3 else ["middle"])

    def test_a_hand_named_one_over_is_named_by_its_lengths(self):
        """Hard phantom 16011: three digits had doubts of their own (the index and middle
        chosen again with the hand's length, the little implausibly short with its tip inside
        the hand), and the ring, 22 mm off at its TUFT, only the ``doubtful-hand`` warning
        of its neighbours' doubts. Its little finger is hidden; since the MCP's three-dip rule
        its lengths put the gap after the ring (``names-from-lengths``), and every digit lies
        within 1 mm."""
        m, per = _finger_errors(16011, "hard")
        assert set(per.index) == {"thumb", "index", "middle", "ring"}
        assert (per < 1.0).all(), per.to_dict()
        codes = {i.code for i in m.issues}
        assert "names-from-lengths" in codes and "doubtful-hand" not in codes

    def test_a_marker_beyond_a_fingertip_leaves_its_tuft_on_the_bone(self):
        """Realistic phantom 45017: a lead marker beyond the ring finger's tip, where its axis
        starts. The ring's TUFT was put in the middle of its distal phalanx (7.1 mm off)."""
        ph = make_phantom(45017, preset="realistic")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        ring = err[(err.finger == "ring") & err.landmark.isin(["DIP", "TUFT", "TIP"])]
        assert len(ring) == 3 and ring.error_mm.max() < 2.0

    @pytest.mark.parametrize(("seed", "finger"), [(13015, "ring"), (45016, "index")])
    def test_a_tip_bent_towards_a_touching_neighbour_is_found_on_the_line(
        self, monkeypatch, seed, finger
    ):
        """Realistic phantoms whose fingertips touch a neighbour's: the axis bends towards it
        in its last millimetres, and the TIP lay on the side of the pulp, 6.2 and 5.0 mm off
        (62 and 49 degrees off the distal phalanx' line). It is looked for again on that line
        (:data:`xrayjoints.measure.TIP_TURN_DEG`): within 2 mm."""
        import xrayjoints.measure as M

        ph = make_phantom(seed, preset="realistic")

        def tip_error() -> float:
            m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
            err, _ = _errors_mm(m, ph)
            return float(err[(err.finger == finger) & (err.landmark == "TIP")].error_mm.iloc[0])

        assert tip_error() < 2.0
        monkeypatch.setattr(M, "TIP_TURN_DEG", 180.0)
        assert tip_error() > 4.5

    def test_two_fingers_that_touch_along_their_length_are_both_measured(self):
        """Realistic phantom 31038: index and middle touch along their whole length, one wide
        digit in the mask whose skeleton ends at the middle's tip. The index's tip is a bend of
        the outline beside it; it was rejected (its neighbour, the merged pair, was too wide to
        lend a direction, and the two tips too close for two digits of that width), and an end
        in the palm was taken for the index, 97 mm off (with a tip-in-tissue warning)."""
        ph = make_phantom(31038, preset="realistic")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        for finger in ("index", "middle"):
            mine = err[(err.finger == finger) & ~err.landmark.isin(["TIP", "CMC"])]
            assert len(mine) == 4 and (mine.error_mm < 1.0).all(), finger
        assert not any(i.code == "tip-in-tissue" for i in m.issues)

    def test_tips_in_the_open_skip_axes_that_start_beyond_the_image(self, measured, phantom):
        """Hard phantom 7022 as a negative: two axes started above the image, where the
        clipped sample fell on a bright film border, and the right reading looked wrong."""
        from copy import deepcopy

        from xrayjoints.measure import _tips_in_the_open

        px = np.asarray(phantom.pixels, np.float32)
        outside = deepcopy(measured)
        outside.axes["middle"].points[0] = (-6.0, outside.axes["middle"].points[0][1])
        px_bright_top = px.copy()
        px_bright_top[0] = 1.0  # a bright border along the top row
        without = deepcopy(measured)
        del without.axes["middle"]
        assert _tips_in_the_open(outside, px_bright_top) == pytest.approx(
            _tips_in_the_open(without, px_bright_top)
        )

    @pytest.mark.parametrize("limit", [None, np.inf])
    def test_a_positive_is_not_inverted_for_finding_too_little(self, monkeypatch, phantom, limit):
        """A bright-skewed image whose own reading finds only three digits: its inverted
        reading may find more "digits" (the gaps between the fingers), and is not taken."""
        import xrayjoints.measure as M

        px = np.asarray(phantom.pixels, np.float32)
        assert M._skewness(px) > M.POSITIVE_SKEW
        real = M._find_fingers

        def find(pixels, params, log_scale=False):
            hm, fingers, side, conf, hands = real(px, params, log_scale)
            if float(np.mean(pixels)) > 0.5:  # the inverted image: as if five digits were seen
                return hm, fingers, side, conf, hands
            return hm, dict(list(fingers.items())[:3]), side, conf, hands

        monkeypatch.setattr(M, "_find_fingers", find)
        if limit is not None:  # without the cue the inverted reading is taken
            monkeypatch.setattr(M, "POSITIVE_SKEW", limit)
        m = M._measure_once(Radiograph(px, SPACING, None, {}), px, MeasureParams(), log_scale=False)
        assert m.inverted == (limit is not None)

    def test_soft_tissue_level_is_the_pulps_top_hat(self, phantom):
        from xrayjoints.axes import find_tips
        from xrayjoints.measure import _soft_tissue_level

        hm = digit_mask(phantom.pixels)
        fingers = identify_fingers(find_tips(hm))[0]
        level = _soft_tissue_level(hm, fingers)
        # above the mask's own threshold, below the bones' top-hat
        assert hm.threshold < level < float(np.percentile(hm.tophat[hm.mask], 95))
        assert _soft_tissue_level(hm, dict(list(fingers.items())[:2])) is None
        # the mask holds the soft tissue: just outside it lies the background
        from xrayjoints.measure import SOFT_RIM, _beside_the_tips

        assert _beside_the_tips(hm, fingers) < SOFT_RIM * hm.threshold

    @pytest.mark.parametrize("wide", [False, True])
    def test_a_finger_the_hand_finds_too_short_is_measured_again(self, monkeypatch, wide):
        """Unseen hard phantom 13034: among narrow dips only, the middle's MCP was taken in its
        proximal phalanx (17.6 mm off); the hand's other fingers had it measured again. With
        its flat joint spaces among the candidates (:data:`xrayjoints.joints.WIDE_SHARE`) it
        is right the first time."""
        import xrayjoints.joints as J

        if not wide:
            monkeypatch.setattr(J, "WIDE_SHARE", 0.0)
        ph = make_phantom(13034, preset="hard")
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _ = _errors_mm(m, ph)
        middle = err[(err.finger == "middle") & err.landmark.isin(["MCP", "PIP", "DIP"])]
        assert len(middle) == 3 and middle.error_mm.max() < 2.0  # (was 17.6 mm at the MCP)
        codes = {(i.code, i.message.split("'")[0]) for i in m.issues}
        assert (("length-from-hand", "the middle") in codes) != wide
        assert not any(i.code == "implausible-length" for i in m.issues)

    def test_negative_is_inverted(self, phantom):
        m = measure(Radiograph(1 - phantom.pixels, SPACING, None, {}))
        assert m.inverted
        assert any(i.code == "inverted" for i in m.issues)
        assert len(m.landmarks) >= 20

    @pytest.mark.parametrize("seed", [2, 7, 13])
    def test_negative_whose_gaps_pass_for_digits(self, seed):
        """A negative whose bright gaps between the fingers make a doubtful set of "digits"."""
        from xrayjoints.measure import _doubts, _measure_once

        ph = make_phantom(seed, preset="realistic")
        px = (1 - ph.pixels).astype(np.float32)
        rg = Radiograph(px, ph.spacing_mm, None, {})
        as_read = _measure_once(rg, px, MeasureParams(), log_scale=False)
        # the gaps passed for digits, with doubts; or the first reading's own inverted try
        # already found the hand (seed 13, since the set is chosen among 14 candidates)
        assert as_read.inverted or _doubts(as_read) > 0
        assert seed == 13 or not as_read.inverted  # (the doubtful path stays covered)
        m = measure(rg)
        assert m.inverted
        err, pres = _errors_mm(m, ph)
        assert (err.error_mm <= 2).sum() / pres.in_manual.sum() > 0.85  # CMC included

    @pytest.mark.parametrize("skew_limit", [None, np.inf])
    def test_a_negative_skewed_to_the_dark(self, monkeypatch, skew_limit):
        """Hard phantom 7002 as a negative: its grey levels' skewness gives it away, and so
        do its doubts alone now that the negative is read with second readings (without
        them, only the skewness did)."""
        import xrayjoints.measure as M

        ph = make_phantom(7002, preset="hard")
        px = (1 - ph.pixels).astype(np.float32)
        assert M._skewness(px) == pytest.approx(-M._skewness(ph.pixels))
        assert M._skewness(ph.pixels) > M.NEGATIVE_SKEW > 0 > M._skewness(px) + M.NEGATIVE_SKEW
        if skew_limit is not None:  # without the skewness cue
            monkeypatch.setattr(M, "NEGATIVE_SKEW", skew_limit)
        m = measure(Radiograph(px, ph.spacing_mm, None, {}))
        assert m.inverted

    def test_a_negative_is_read_as_its_positive_is(self):
        """DHA 5245 as a negative: its positive is read on a log scale (faint soft tissue),
        but the negative was read inverted on a linear scale only, and got 14 of 19 points
        within 3 % instead of 17. Hard phantom 7002 shows the same (an implausible thumb as a
        negative). The negative's reading now has the positive's second readings."""
        ph = make_phantom(7002, preset="hard")
        pos = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        neg = measure(Radiograph((1 - ph.pixels).astype(np.float32), ph.spacing_mm, None, {}))
        assert neg.inverted and not pos.inverted
        # (1 - (1 - x) is x only to a float32 rounding, and a CMC, on a blurred carpus, can
        # flip between two near-equal candidates on that: the CMCs are left out)
        a, b = (
            m.landmarks_table("a").query("landmark != 'CMC'").set_index(["finger", "landmark"])
            for m in (pos, neg)
        )
        assert a.index.equals(b.index)
        np.testing.assert_allclose(a[["x", "y"]], b[["x", "y"]], atol=1e-3)
        assert sorted(i.code for i in neg.issues) == sorted(
            ["inverted", *(i.code for i in pos.issues)]
        )

    @pytest.mark.parametrize("rule", [True, False])
    def test_digits_measured_across_their_skin_where_the_mask_kept_the_bones(
        self, monkeypatch, rule
    ):
        """Hard phantom 9123: the mask of the ring and little holds their bones only (0.6 of
        their width), and with those widths the joint spacing prior pulls their joints
        together."""
        import xrayjoints.joints as J
        import xrayjoints.measure as M

        ph = make_phantom(9123, preset="hard")
        # (narrow dips only, as when this was found: with the flat troughs among the joints'
        # candidates too, the mask's narrower widths cost one point in 24, not eight)
        monkeypatch.setattr(J, "WIDE_SHARE", 0.0)
        if not rule:
            monkeypatch.setattr(M, "SKIN_WIDER", np.inf)
        m = measure(Radiograph(ph.pixels, ph.spacing_mm, None, {}))
        err, _pres = _errors_mm(m, ph)
        err = err[err.landmark != "CMC"]
        share = (err.error_mm <= 2).mean()
        assert (share > 0.9) if rule else (share < 0.7)
        assert (m.axes["ring"].width > 95) == rule  # (mask: 76 px; across the skin: 102)

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_skin_width_wider_than_the_hand_allows_is_capped(self, monkeypatch, phantom, rule):
        """RSNA 1848: the little's skin profile took in the ring's soft tissue (1.2 times its
        mask width, as wide as the ring), and with that width the joint-spacing prior chose
        dips too far apart (MCP off by 65 % of the finger's length)."""
        import xrayjoints.measure as M
        from xrayjoints.anatomy import DIGIT_WIDTH_MM

        own = M._digit_widths

        def too_wide(pixels, fingers, scale):
            out = own(pixels, fingers, scale)
            out["little"] *= 1.4  # (wider than the mask: read across the skin)
            return out

        monkeypatch.setattr(M, "_digit_widths", too_wide)
        if not rule:
            monkeypatch.setattr(M, "SKIN_ABOVE_TYPICAL", 1.3)
        m = measure(Radiograph(phantom.pixels, SPACING, None, {}))
        ratio = {f: DIGIT_WIDTH_MM[f][0] / DIGIT_WIDTH_MM["index"][0] for f in m.axes}
        others = [m.axes[f].width / ratio[f] for f in m.axes if f != "little"]
        typical = float(np.median(others)) * ratio["little"]
        assert (m.axes["little"].width <= 1.1 * typical + 1e-6) == rule

    @given(
        st.floats(40, 90),  # soft tissue width, px
        st.floats(0.5, 0.8),  # bone over soft tissue width (the window: 2.5 mask widths)
        st.floats(0.35, 0.7),  # soft tissue's level over the bone's (above SKIN_LEVEL)
        st.floats(-0.3, 0.3),  # midline off the digit's centre, in bone widths
    )
    @settings(max_examples=30, deadline=None)
    def test_skin_width_between_the_skin_edges(self, soft, bone, level, off):
        from xrayjoints.axes import skin_width

        img = np.full((260, 260), 0.05, np.float32)
        c = 130.0
        x = np.arange(260)
        img[:, np.abs(x - c) <= soft / 2] = 0.05 + level * 0.9
        img[:, np.abs(x - c) <= bone * soft / 2] = 0.95
        line = np.column_stack([np.arange(10.0, 250.0), np.full(240, c + off * bone * soft / 2)])
        found = skin_width(img, line, bone * soft)  # the mask kept the bone only
        assert found == pytest.approx(soft, abs=3.0)  # (a pixel each side, and the grid)

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_log_reading_that_inverted_a_positive_is_not_kept(self, monkeypatch, measured, rule):
        """Hard phantom 9109: the log reading found "digits" only in the image inverted, with
        fewer doubts than the positive reading, and its "tufts" darker than the ground."""
        from copy import deepcopy

        import xrayjoints.measure as M
        from xrayjoints.errors import NoHandFoundError

        def once(radiograph, pixels, params, *, log_scale, negative=False, skew=None):
            if negative:
                raise NoHandFoundError("(not this test's subject)")
            m = deepcopy(measured)
            if log_scale:  # a reading of the positive as if it were a negative, without doubts
                m.inverted, m.issues = True, [M._INVERTED]
            else:
                m.issues = [M.Issue("warning", "finger-missing", "the ring was not found")]
            return m

        monkeypatch.setattr(M, "_measure_once", once)
        # 9109's log reading: its "tufts" as dark as the ground, the points beyond them darker
        monkeypatch.setattr(M, "_tips_in_the_open", lambda m, px: -89.9 if m.inverted else 0.35)
        if not rule:  # without the rule the log reading (fewer doubts) is kept
            monkeypatch.setattr(M, "NONSENSE_OPEN", -np.inf)
        m = measure(Radiograph(np.zeros((64, 64), np.float32), SPACING, None, {}))
        assert m.inverted == (not rule)

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_nonsense_negative_reading_is_not_kept(self, monkeypatch, measured, rule):
        """DHA 5245 on a large bright canvas: a very doubtful positive reading, and a negative
        one without doubts whose "tufts" are darker than the ground."""
        from copy import deepcopy

        import xrayjoints.measure as M

        def once(radiograph, pixels, params, *, log_scale, negative=False, skew=None):
            m = deepcopy(measured)
            if negative:
                m.inverted, m.issues = True, [M._INVERTED]
            else:
                m.issues = [M.Issue("warning", "joints-not-found", "x")] * 3
            return m

        monkeypatch.setattr(M, "_measure_once", once)
        monkeypatch.setattr(M, "_tips_in_the_open", lambda m, px: -77.5 if m.inverted else 0.5)
        if not rule:
            monkeypatch.setattr(M, "NONSENSE_OPEN", -np.inf)
        m = measure(Radiograph(np.zeros((64, 64), np.float32), SPACING, None, {}))
        assert m.inverted == (not rule)

    @pytest.mark.parametrize("limit", [None, np.inf])
    def test_a_bright_skewed_image_is_never_read_as_a_negative(
        self, monkeypatch, measured, phantom, limit
    ):
        """RSNA 1876 faded: its inverted reading had no doubts and tips as much in the open
        as the positive reading's, which had three doubts."""
        from copy import deepcopy

        import xrayjoints.measure as M

        def once(radiograph, pixels, params, *, log_scale, negative=False, skew=None):
            m = deepcopy(measured)
            if negative:
                m.inverted, m.issues = True, [M._INVERTED]
            else:
                m.issues = [M.Issue("warning", "joints-not-found", "x"), M._FAINT]
            return m

        monkeypatch.setattr(M, "_measure_once", once)
        monkeypatch.setattr(M, "_tips_in_the_open", lambda m, px: 0.24 if m.inverted else 0.67)
        px = np.asarray(phantom.pixels, np.float32)
        assert M._skewness(px) > M.POSITIVE_SKEW
        if limit is not None:
            monkeypatch.setattr(M, "POSITIVE_SKEW", limit)
        m = measure(Radiograph(px, SPACING, None, {}))
        assert m.inverted == (limit is not None)

    @pytest.mark.parametrize("rule", [True, False])
    def test_a_dark_skewed_image_read_both_ways_without_doubts(
        self, monkeypatch, measured, phantom, rule
    ):
        """RSNA 1947 as a negative (skewness -0.23): its reading as a positive (the gaps
        between the fingers taken for digits) had no doubts, as had its inverted reading, and
        its "tips" were as much in the open (0.41 against 0.65). The inverted reading's
        landmarks were surer (mean confidence 0.86 against 0.49)."""
        from copy import deepcopy
        from dataclasses import replace

        import xrayjoints.measure as M

        def once(radiograph, pixels, params, *, log_scale, negative=False, skew=None):
            m = deepcopy(measured)
            m.issues = [M._INVERTED] if negative else []
            m.inverted = negative
            sure = 0.86 if negative else 0.49
            m.landmarks = [replace(lm, confidence=sure) for lm in m.landmarks]
            return m

        monkeypatch.setattr(M, "_measure_once", once)
        monkeypatch.setattr(M, "_tips_in_the_open", lambda m, px: 0.65 if m.inverted else 0.41)
        if not rule:
            monkeypatch.setattr(M, "_sureness", lambda m: 0.5)
        px = (1 - np.asarray(phantom.pixels, np.float32)).astype(np.float32)
        assert M._skewness(px) < -M.NEGATIVE_SKEW
        m = measure(Radiograph(px, SPACING, None, {}))
        assert m.inverted == rule

    def test_params_validated(self):
        with pytest.raises(ValueError, match="band"):
            MeasureParams(band=0.7)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(0, 500), min_size=6, max_size=6),
    st.floats(min_value=0.01, max_value=1.0),
)
def test_lengths_scale_linearly_with_spacing(ys, spacing):
    lm = pd.DataFrame(
        {
            "image": "a",
            "finger": "index",
            "landmark": ["MCP", "PIP", "DIP", "TUFT", "TIP", "CMC"],
            "x": ys[::-1],
            "y": ys,
        }
    )
    a = lengths_from_landmarks(lm, spacing)
    b = lengths_from_landmarks(lm, 2 * spacing)
    # (atol: a length of a subnormal float's size doubles with a rounding of its own)
    np.testing.assert_allclose(b.length_mm, 2 * a.length_mm, atol=1e-12)
    np.testing.assert_allclose(a.length_mm, a.length_px * spacing, atol=1e-12)


def test_real_images_reach_the_recorded_level(real_data):
    """The level reached on ../shared/data/real (see README); guards against regressions."""
    from xrayjoints.io import load_radiograph, read_spacing_table

    base = real_data / "dha"
    manual = pd.read_csv(base / "landmarks.csv")
    spacing = read_spacing_table(base / "spacing.csv")
    keys = sorted(manual.image.unique())
    parts = [measure(load_radiograph(base / "images" / k)).landmarks_table(k) for k in keys]
    err, presence = landmark_errors(pd.concat(parts), manual[manual.landmark != "CMC"], spacing)
    n_manual = presence.in_manual.sum()
    assert len(err) / n_manual >= 0.95
    assert (err.error_mm <= 2).sum() / n_manual >= 0.91  # (87 of 95 points; 89 before the
    # tracker looked for the bone inside the skin, which put 3231's thumb and index MCPs just
    # beyond 2 mm, 2.43 and 2.08 mm, while RSNA went from 254 to 256 of 342 within 3 %; 86
    # before the joints were centred on the shafts' ends and the MCP kept on
    # the axis, 87 before a physis' partner had to stand out of the noise)
    assert err.error_mm.median() <= 0.9  # (0.86, in a gap 0.81-0.89; 0.96 before)
    # the CMC, rougher (the carpus overlaps the metacarpal's base): 18 of 25 within 4 mm
    cmc, _ = landmark_errors(pd.concat(parts), manual[manual.landmark == "CMC"], spacing)
    assert (cmc.error_mm <= 4).sum() / (manual.landmark == "CMC").sum() >= 0.7


def test_real_dha_level_at_another_working_size(real_data):
    """DHA read with a working image of 460 px (the hand a tenth smaller in the mask, as on a
    film where it fills less of the image): the level reached there too. 84 of 95 points within
    2 mm and 94 within 4 mm (80 and 90 before a cut digit's distal segment was left open and
    the TUFT taken beyond a soft skin edge; at 512 px, 89 and 95)."""
    from xrayjoints.io import load_radiograph, read_spacing_table

    base = real_data / "dha"
    manual = pd.read_csv(base / "landmarks.csv")
    spacing = read_spacing_table(base / "spacing.csv")
    params = MeasureParams(work_long_side=460)
    keys = sorted(manual.image.unique())
    parts = [measure(load_radiograph(base / "images" / k), params).landmarks_table(k) for k in keys]
    err, presence = landmark_errors(pd.concat(parts), manual[manual.landmark != "CMC"], spacing)
    n_manual = presence.in_manual.sum()
    assert (err.error_mm <= 2).sum() / n_manual >= 0.88
    assert (err.error_mm <= 4).sum() / n_manual >= 0.98


def test_real_rsna_reaches_the_recorded_level(real_data):
    """RSNA films (borders, markers, rotation): share within 3 % of the finger's length."""
    from xrayjoints.io import load_radiograph

    base = real_data / "rsna"
    manual = pd.read_csv(base / "landmarks.csv")
    keys = sorted(manual.image.unique())
    parts = [measure(load_radiograph(base / "images" / k)).landmarks_table(k) for k in keys]
    err, presence = landmark_errors(pd.concat(parts), manual[manual.landmark != "CMC"])
    piv = manual.pivot_table(index=["image", "finger"], columns="landmark", values=["x", "y"])
    length = np.hypot(piv["x"]["MCP"] - piv["x"]["TUFT"], piv["y"]["MCP"] - piv["y"]["TUFT"])
    pct = 100 * err.error_px / err.set_index(["image", "finger"]).index.map(length).to_numpy()
    n_manual = presence.in_manual.sum()
    assert len(err) / n_manual >= 0.98
    assert (pct <= 3).sum() / n_manual >= 0.754  # (258 of 342; 257 before the fingers' TUFTs
    # were re-aimed on their bones' lines, 256 before flat-bottomed troughs were joint
    # candidates, 254 before the tracker looked for the bone inside the skin, 250 before the
    # joints were centred on the shafts' ends)
    assert pct.mean() <= 2.8  # (2.5: few gross errors; 3.3 with skin widths as wide as a neighbour)


def _turn(
    px: np.ndarray, angle: float, fill: float | None, margin: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """`px` turned by `angle` degrees (bilinear) on a canvas filled with `fill` (None: the
    film's edge pixels replicated outwards), and the affine map of its points (x, y). The
    canvas just holds the turned image, `margin` pixels wider and taller."""
    h, w = px.shape
    rot = cv2.getRotationMatrix2D((w / 2, h / 2), angle, 1.0)
    c, s = abs(rot[0, 0]), abs(rot[0, 1])
    size = (int(h * s + w * c) + margin, int(h * c + w * s) + margin)
    rot[:, 2] += (size[0] / 2 - w / 2, size[1] / 2 - h / 2)
    if fill is None:
        turned = cv2.warpAffine(
            px, rot, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
    else:
        turned = cv2.warpAffine(px, rot, size, flags=cv2.INTER_LINEAR, borderValue=fill)
    return turned, rot


def _turned(real_data, name, key, angle, *, replicate=False):
    """A real film turned by `angle` degrees on a canvas of its border's level (`replicate`:
    its edge pixels replicated outwards), and its manual points (CMC left out) turned with it,
    as scripts/bench_robustness.py does (``rotA``, ``rotArep``)."""
    from xrayjoints.io import load_radiograph

    base = real_data / name
    px = np.asarray(load_radiograph(base / "images" / key).pixels, np.float32)
    fill = float(np.median(np.r_[px[0], px[-1], px[:, 0], px[:, -1]]))
    px, rot = _turn(px, angle, None if replicate else fill)
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual[(manual.image == key) & (manual.landmark != "CMC")]
    xy = manual[["x", "y"]].to_numpy(float) @ rot[:, :2].T + rot[:, 2]
    return px, manual.assign(x=xy[:, 0], y=xy[:, 1])


def test_real_film_turned_30_degrees_read_in_part_is_flagged(real_data, monkeypatch):
    """DHA 5245 turned 30 degrees, not turned upright (as on a surround that is not flat): the
    film's bright top, brought inside the image, hides the fingertips; three digits are lost and
    the others taken along the film's edge or for each other, grossly wrong (once the middle,
    155 % off, with no warning of its own; since the tracker looks for the bone inside the
    skin, the index and the little, 97 and 133 % off at the MCP). Each digit measured is
    flagged as part of a partial reading. (Since fainter dips are looked at when the usual
    ones give a digit no joints, the thumb has joints, 295 % off, with a ``faint-joints``
    warning: a digit read only faintly counts as lost here. Since flat-bottomed troughs are
    candidates too, only the ring is lost, and the index, the little and the thumb are read
    faintly.)"""
    import xrayjoints.measure as M

    monkeypatch.setattr(M, "film_tilt", lambda pixels: None)
    px, manual = _turned(real_data, "dha", "5245.png", 30)
    m = measure(Radiograph(px, None, None, {}))
    lost = {i.finger for i in m.issues if i.code in ("finger-missing", "joints-not-found")}
    faint = {i.finger for i in m.issues if i.code == "faint-joints"}
    assert len(lost | faint) >= 3 and lost
    flagged = {i.finger for i in m.issues if i.code == "partial-reading"}
    measured = {lm.finger for lm in m.landmarks} - lost
    assert flagged == measured and flagged
    # (the premise: what is measured is grossly wrong)
    table = m.landmarks_table("a")
    for finger in flagged:
        man = manual[manual.finger == finger].set_index("landmark")
        got = table[table.finger == finger].set_index("landmark")
        length = np.hypot(*(man.loc["TUFT", ["x", "y"]] - man.loc["MCP", ["x", "y"]]))
        off = np.hypot(*(got.loc["MCP", ["x", "y"]] - man.loc["MCP", ["x", "y"]]))
        assert off > 0.15 * length, finger


def test_real_film_scanned_askew_is_read_upright(real_data, monkeypatch):
    """DHA 3167 turned 10 degrees on a dark surround (a film scanned askew): its scanner band,
    along the film's edge, joined the thumb's tip, the thumb was lost and the index taken for
    it (148 % off). Turned upright first, the film reads as stored."""
    import xrayjoints.measure as M

    px, manual = _turned(real_data, "dha", "3167.png", 10)
    px = np.where(px == np.median(px[0]), np.percentile(px, 1), px).astype(np.float32)
    m = measure(Radiograph(px, None, None, {}))
    assert abs(m.meta["film_tilt"] + 10) < 0.5
    assert _share_within_3pct(m, manual, "3167.png") >= 0.9
    monkeypatch.setattr(M, "film_tilt", lambda pixels: None)
    assert _share_within_3pct(measure(Radiograph(px, None, None, {})), manual, "3167.png") < 0.9


def _share_within_3pct(m, manual, key):
    err, presence = landmark_errors(m.landmarks_table(key), manual)
    piv = manual.pivot_table(index="finger", columns="landmark", values=["x", "y"])
    length = np.hypot(piv["x"]["MCP"] - piv["x"]["TUFT"], piv["y"]["MCP"] - piv["y"]["TUFT"])
    pct = 100 * err.error_px.to_numpy() / err.finger.map(length).to_numpy()
    return (pct <= 3).sum() / presence.in_manual.sum()


@pytest.mark.parametrize("rule", [True, False])
def test_real_film_turned_30_degrees_keeps_its_fingers(real_data, monkeypatch, rule):
    """DHA 3231 turned by 30 degrees: the film's edge is a thin bright line across the image,
    the thumb's tip beside it. The line was taken for a digit, the thumb was lost and every
    finger was named after its neighbour (4 of 19 points within 3 %). (Read turned, as on a
    surround that is not flat: 3231's black film edge is no flat surround anyway.)"""
    import xrayjoints.hand as H
    import xrayjoints.measure as M

    monkeypatch.setattr(M, "film_tilt", lambda pixels: None)
    px, manual = _turned(real_data, "dha", "3231.png", 30)
    if not rule:
        monkeypatch.setattr(H, "LINE_LENGTH", np.inf)
    m = measure(Radiograph(px, None, None, {}))
    assert (_share_within_3pct(m, manual, "3231.png") >= 0.85) == rule  # (17 of 19)


@pytest.mark.parametrize("rule", [True, False])
def test_real_film_turned_60_degrees_two_against_two(real_data, monkeypatch, rule):
    """RSNA 1555 turned by 60 degrees: the middle's and little's DIPs were missed, and the
    index's and ring's joints chosen again to their wrong length (3 of 19 within 3 %). With the
    rule 11 of 19 are (12 before the joints were centred on the shafts' ends: the little's PIP,
    2.5 % off, went to 4.9 %). Read turned, as on a surround that is not flat (on this flat
    fill the film is turned upright first, and reads right either way)."""
    import xrayjoints.axes as A
    import xrayjoints.measure as M

    monkeypatch.setattr(M, "film_tilt", lambda pixels: None)
    # (the tracker that looks for the bone inside the skin reads this copy right with or
    # without the rule, 12 of 19 within 3 %: the rule is checked where it was needed)
    monkeypatch.setattr(A, "TRACK_IN_SKIN", False)
    px, manual = _turned(real_data, "rsna", "1555.png", 60)
    if not rule:
        monkeypatch.setattr(M, "_THUMB_BONES", np.inf)  # (no thumb to decide ...
        monkeypatch.setattr(M, "ODD_THUMB", np.inf)  # ... nor to choose again)
    m = measure(Radiograph(px, None, None, {}))
    assert (_share_within_3pct(m, manual, "1555.png") >= 0.55) == rule  # (11 of 19)


@pytest.mark.parametrize("rule", [True, False])
def test_real_film_turned_with_streaks_is_read_on_the_clearer_scale(real_data, rule):
    """RSNA 1947 turned by -10 degrees with its edge pixels replicated outwards (as
    scripts/bench_robustness.py's ``rot-10rep``). The linear reading took the streaks for
    digits: the little was lost and the ring was 142-182 % off, four doubts, and a mean
    landmark confidence of 0.40. The log reading had no doubt and 0.82, but its tips ended a
    little less in the open, so it was not kept. A second reading this much surer
    (:data:`xrayjoints.measure.SURER`) is now kept with fewer doubts (every finger within 8 %)."""
    import xrayjoints.measure as M

    px, manual = _turned(real_data, "rsna", "1947.png", -10, replicate=True)
    with pytest.MonkeyPatch.context() as mp:
        if not rule:
            mp.setattr(M, "SURER", np.inf)
        m = measure(Radiograph(px, None, None, {}))
    err, _ = landmark_errors(m.landmarks_table("1947.png"), manual)
    piv = manual.pivot_table(index="finger", columns="landmark", values=["x", "y"])
    length = np.hypot(piv["x"]["MCP"] - piv["x"]["TUFT"], piv["y"]["MCP"] - piv["y"]["TUFT"])
    worst = (100 * err.error_px / err.finger.map(length)).groupby(err.finger).max()
    found = set(err.finger[err.error_px.notna()])
    assert ({"ring", "little"} <= found and worst[["ring", "little"]].max() < 8) == rule


@pytest.mark.parametrize("rule", [True, False])
def test_real_thumb_tuft_shifted_half_a_pixel_stays_on_the_bone(real_data, monkeypatch, rule):
    """RSNA 1932 shifted by half a pixel (as scripts/bench_robustness.py's ``shift``): the
    thumb's tuft re-aimed on its distal phalanx's line took the skin's edge (level with the TIP,
    9 px beside it), 19 px distal of where the film as stored has it (thumb 5.0 % -> 12.3 %
    off). The search now stops 0.08 widths inside the skin. (Since the thumb's TUFT is moved
    across onto the axis tracked from its IP, the re-aim finds the bone's end with or without
    the limit: the rule is checked where it was needed, without that move.)"""
    import xrayjoints.measure as M
    from xrayjoints.io import load_radiograph

    monkeypatch.setattr(M, "THUMB_TUFT_FROM_IP", False)
    base = real_data / "rsna"
    px = np.asarray(load_radiograph(base / "images" / "1932.png").pixels, np.float32)
    shift = np.float32([[1, 0, 0.5], [0, 1, 0.5]])
    px = cv2.warpAffine(
        px, shift, px.shape[::-1], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    if not rule:  # (the re-aim without the skin's limit; the profile's own TUFT keeps it)
        aim = M.tuft_on_bone_line
        monkeypatch.setattr(M, "tuft_on_bone_line", lambda *a, skin=None: aim(*a))
    table = measure(Radiograph(px, None, None, {})).landmarks_table("1932.png")
    thumb = table[table.finger == "thumb"].set_index("landmark")
    manual = pd.read_csv(base / "landmarks.csv").query("image == '1932.png' and finger == 'thumb'")
    manual = manual.set_index("landmark")
    off = np.hypot(*(thumb.loc["TUFT", ["x", "y"]] - manual.loc["TUFT", ["x", "y"]] - 0.5))
    skin = np.hypot(*(thumb.loc["TUFT", ["x", "y"]] - thumb.loc["TIP", ["x", "y"]]))
    assert (off < 10.0 and skin > 10.0) == rule  # (8 px off, 17 px from the TIP; 24 and 9)


@pytest.mark.parametrize("rule", [True, False])
def test_real_thumb_tuft_past_a_thick_pulps_soft_edge(real_data, monkeypatch, rule):
    """RSNA 1886's thumb, its pulp thick and its skin's edge soft, moved by whole pixels (as
    scripts/bench_robustness.py's ``phase11`` and ``phase23``: the same pixels, another phase
    of the working grid): the skin's rise still went on where the TUFT's window starts, 0.08
    widths inside the skin, more steeply than the faint rise onto the bone, and the TUFT was
    put there (9.3 and 9.5 % of the finger's length off; 3.3 % as stored). The window now
    starts where the skin's rise has ended (:data:`xrayjoints.joints.SKIN_RISE_END`)."""
    import xrayjoints.joints as J
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(J, "SKIN_RISE_REACH", 0.0)
    base = real_data / "rsna"
    px = np.asarray(load_radiograph(base / "images" / "1886.png").pixels, np.float32)
    manual = pd.read_csv(base / "landmarks.csv").query("image == '1886.png' and finger == 'thumb'")
    manual = manual.set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    offs = []
    for dy, dx in ((1, 1), (2, 3)):
        moved = np.pad(px, ((dy, 0), (dx, 0)), mode="edge")
        table = measure(Radiograph(moved, None, None, {})).landmarks_table("1886.png")
        tuft = table.query("finger == 'thumb' and landmark == 'TUFT'")[["x", "y"]].to_numpy()[0]
        offs.append(100 * np.hypot(*(tuft - (dx, dy) - manual.loc["TUFT", ["x", "y"]])) / length)
    assert (max(offs) < 5.0) == rule, offs  # (2.8 and 3.1 %; 9.3 and 9.5 % without)


@pytest.mark.parametrize("rule", [True, False])
def test_real_thumb_mcp_stays_in_its_joint_space(real_data, monkeypatch, rule):
    """RSNA 1886: the thumb's MCP joint space was taken for a physis on the phalanx base and the
    MCP moved to a weaker, one sample broader dip 0.38 widths proximal, in the metacarpal head
    (40 px off, the one grossly wrong finger of the films as stored, without a warning). The
    thumb's partners now lie within 0.35 of its width (11 px off: the annotation sits on the
    phalanx base's epiphysis, just distal of the gap)."""
    import xrayjoints.joints as J
    from xrayjoints.io import load_radiograph

    base = real_data / "rsna"
    if not rule:
        monkeypatch.setattr(J, "PAIR_REACH_THUMB", J.PAIR_REACH)
    table = measure(load_radiograph(base / "images" / "1886.png")).landmarks_table("1886.png")
    mcp = table.query("finger == 'thumb' and landmark == 'MCP'")[["x", "y"]].to_numpy()[0]
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual.query("image == '1886.png' and finger == 'thumb' and landmark == 'MCP'")
    off = float(np.hypot(*(mcp - manual[["x", "y"]].to_numpy()[0])))
    assert (off < 20.0) == rule  # (10.6 px; 40 px without)


@pytest.mark.parametrize("rule", [True, False])
def test_real_thumb_tufts_lie_on_the_distal_phalanx(real_data, monkeypatch, rule):
    """The thumb's axis is tracked from beyond its tip, from the lopsided pulp's middle, and at
    the TUFT it still ran along the distal phalanx's side: on the five DHA films the thumbs'
    TUFTs lay 2.6 % of the length to one side of the annotated ones, on average, every one
    the same way. Moved across onto the axis tracked from the IP, on the bone: 1.75 %, with
    no bias left to speak of (-0.4 %)."""
    import xrayjoints.measure as M
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(M, "THUMB_TUFT_FROM_IP", False)
    base = real_data / "dha"
    manual = pd.read_csv(base / "landmarks.csv").query("finger == 'thumb'")
    across = []
    for key, man in manual.groupby("image"):
        man = man.set_index("landmark")[["x", "y"]].astype(float)
        got = measure(load_radiograph(base / "images" / key)).landmarks_table(key)
        got = got.query("finger == 'thumb'").set_index("landmark")
        axis = man.loc["TUFT"].to_numpy() - man.loc["MCP"].to_numpy()
        length = float(np.hypot(*axis))
        normal = np.array([-axis[1], axis[0]]) / length
        off = got.loc["TUFT", ["x", "y"]].to_numpy(float) - man.loc["TUFT"].to_numpy()
        across.append(100 * float(off @ normal) / length)
    signed, spread = float(np.mean(across)), float(np.mean(np.abs(across)))
    assert (spread < 2.0 and abs(signed) < 1.0) == rule
    assert rule or signed < -2.0  # (2.6 % to one side without)


@pytest.mark.parametrize("rule", [True, False])
def test_real_faded_film_keeps_its_faint_joints(real_data, monkeypatch, rule):
    """DHA 3231 with its grey range compressed to a quarter and noise added (as
    scripts/bench_robustness.py's ``lowcontrast``): the little finger's MCP joint space no
    longer stood 2.5 times the profile's noise out of it, the dips left gave impossible
    proportions, and the little went unmeasured (in both readings). Fainter dips are now
    looked at when the usual ones give a digit no joints: every point of the little within
    3 % of its length, with a ``faint-joints`` warning."""
    import xrayjoints.joints as J
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(J, "FAINT_DIP_NOISE", J.DIP_NOISE)
    px = np.asarray(load_radiograph(real_data / "dha" / "images" / "3231.png").pixels)
    noise = np.random.default_rng(0).normal(0, 0.01, px.shape).astype(np.float32)
    m = measure(Radiograph(0.35 + 0.25 * px + noise, None, None, {}))
    got = m.landmarks_table("3231.png").query("finger == 'little'").set_index("landmark")
    manual = pd.read_csv(real_data / "dha" / "landmarks.csv")
    manual = manual.query("image == '3231.png' and finger == 'little' and landmark != 'CMC'")
    manual = manual.set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    if not rule:
        assert "MCP" not in got.index
        return
    off = np.hypot(got.x.reindex(manual.index) - manual.x, got.y.reindex(manual.index) - manual.y)
    assert (off / length).max() < 0.03
    assert any(i.code == "faint-joints" and "little" in i.message for i in m.issues)


@pytest.mark.parametrize("work", [420, 460, 500])
def test_real_cut_thumb_at_another_working_size(real_data, work):
    """DHA 3231's thumb runs off the image's side beyond its IP, where a film's edge runs along
    that side. Read at a working size of 460 px (the hand a tenth smaller in the mask, as on a
    film where it fills less of the image), the edge was taken for its tip: the IP was put on
    the MCP and the MCP on the carpus (57 and 100 % of the length off). A cut digit's distal
    segment became one only known to be at least as long as it looks (``joints._open_distal``:
    IP 1.4 %, MCP 2.3 % off), and the edge's strip no longer takes the thumb's rounded side
    with it (``hand.border_strips``; at 460 px the thumb is then right with or without that
    rule: 3.5 % off, its MCP on the physis)."""
    from xrayjoints.io import load_radiograph

    base = real_data / "dha"
    m = measure(load_radiograph(base / "images" / "3231.png"), MeasureParams(work_long_side=work))
    table = m.landmarks_table("3231.png").query("finger == 'thumb'").set_index("landmark")
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual.query("image == '3231.png' and finger == 'thumb'").set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    worst = max(
        np.hypot(*(table.loc[lm, ["x", "y"]] - manual.loc[lm, ["x", "y"]])) / length
        for lm in ("MCP", "IP")
    )
    assert worst < 0.05  # (1.7-3.6 %)


@pytest.mark.parametrize("quarter", [1, 2, 3])
def test_real_thumb_beside_a_film_edge_turned(real_data, quarter):
    """DHA 3231 turned by quarter turns: its thumb, cut by the image's side where a film's edge
    runs along it, was lost from the linear reading at two of them (the edge's strip took the
    thumb's rounded side, and the thumb's end with it, as deep as a strip is looked for; the
    log-scale reading was kept) and at the third its MCP was put 16 % of the length off. Now
    every turn finds the thumb, its joints as near the annotated ones as upright."""
    from xrayjoints.io import Radiograph, load_radiograph

    base = real_data / "dha"
    rg = load_radiograph(base / "images" / "3231.png")
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual.query("image == '3231.png' and finger == 'thumb'").set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    h, w = rg.pixels.shape
    m = measure(Radiograph(np.rot90(rg.pixels, quarter).copy(), None, None, {}))
    assert not any(i.code == "finger-missing" for i in m.issues)
    got = m.landmarks_table("t").query("finger == 'thumb'").set_index("landmark")
    for lm in ("MCP", "IP"):
        x, y = manual.loc[lm, ["x", "y"]]
        hh, ww = h, w
        for _ in range(quarter):  # (np.rot90: a quarter turn anticlockwise)
            x, y = y, (ww - 1) - x
            hh, ww = ww, hh
        # (upright: 3.6 and 1.5 % of the length off; turned: 0.6-3.4 and 0.7-0.8 %)
        assert np.hypot(got.loc[lm, "x"] - x, got.loc[lm, "y"] - y) < 0.05 * length


@pytest.mark.parametrize("rules", ["both", "ramp", "rise", "neither"])
def test_real_thumb_tuft_beyond_a_soft_skin_edge(real_data, monkeypatch, rules):
    """DHA 3229's thumb at a working size of 460 px: its skin's edge, soft, fell more steeply
    where the TUFT's window starts than the rise onto the bone further in, and the TUFT was put
    11 px inside the skin (6.6 % of the length off; at 512 px, 2.0 %). The rise onto the bone
    goes on from the window's start (:data:`xrayjoints.joints.TUFT_RAMP`), and the TUFT is now
    where it is at 512 px. The window's start past the skin's own rise
    (:data:`xrayjoints.joints.SKIN_RISE_END`, added since) mends it as well, alone."""
    import xrayjoints.joints as J
    from xrayjoints.io import load_radiograph

    base = real_data / "dha"
    rule = rules != "neither"
    if rules in ("rise", "neither"):
        monkeypatch.setattr(J, "TUFT_RAMP", np.inf)
    if rules in ("ramp", "neither"):
        monkeypatch.setattr(J, "SKIN_RISE_REACH", 0.0)
    m = measure(load_radiograph(base / "images" / "3229.png"), MeasureParams(work_long_side=460))
    table = m.landmarks_table("3229.png").query("finger == 'thumb'").set_index("landmark")
    manual = pd.read_csv(base / "landmarks.csv")
    manual = manual.query("image == '3229.png' and finger == 'thumb'").set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    off = np.hypot(*(table.loc["TUFT", ["x", "y"]] - manual.loc["TUFT", ["x", "y"]])) / length
    assert (off < 0.04) == rule  # (2.0 %; 6.6 % without)


def test_real_film_turned_45_degrees_loses_its_edge(real_data, monkeypatch):
    """RSNA 1643 turned by 45 degrees: its film's edge, a diagonal line 0.45 of the image long,
    was kept (its outline has fewer points than pixels of length) and taken for the thumb; the
    thumb was lost and no point was within 3 %. Read turned, as on a surround that is not
    flat (on this flat fill the film is turned upright first)."""
    import xrayjoints.measure as M

    monkeypatch.setattr(M, "film_tilt", lambda pixels: None)
    px, manual = _turned(real_data, "rsna", "1643.png", 45)
    m = measure(Radiograph(px, None, None, {}))
    thumb = m.landmarks_table("1643.png").query("finger == 'thumb' and landmark == 'IP'")
    ip = manual.query("finger == 'thumb' and landmark == 'IP'")
    assert (
        len(thumb) == 1
        and np.hypot(*(thumb[["x", "y"]].to_numpy() - ip[["x", "y"]].to_numpy())[0]) < 15
    )
    assert _share_within_3pct(m, manual, "1643.png") >= 0.4  # (9 of 19)


@pytest.mark.parametrize("rule", [True, False])
def test_real_thumb_much_too_long_is_measured_again(real_data, monkeypatch, rule):
    """RSNA 1555 on a background 1.6 times the film's size (a small hand on a large film, as
    scripts/bench_robustness.py's ``pad1.6``): the thumb's IP joint space was missed, the IP
    put on its MCP and the MCP in the carpus, a thumb 1.58 times as long as the fingers give
    (MCP 66 % of its length off, with only an ``implausible-length`` warning). Its joints are
    now chosen again with that length as a prior, as an odd finger's are (MCP 6 % off). (DHA
    5245 turned 5 degrees and RSNA 1876 on this background were such thumbs too, 2.07 and 1.77
    times; since the tracker looks for the bone inside the skin, and a reading with digits
    chosen again counts as doubtful, they read right without it.)"""
    import xrayjoints.measure as M
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(M, "ODD_THUMB", np.inf)
    base = real_data / "rsna"
    px = np.asarray(load_radiograph(base / "images" / "1555.png").pixels, np.float32)
    h, w = px.shape
    level = float(np.median(np.r_[px[0], px[-1], px[:, 0], px[:, -1]]))
    big = level + np.random.default_rng(1).normal(0, 0.004, (int(1.6 * h), int(1.6 * w)))
    y0, x0 = (big.shape[0] - h) // 2, (big.shape[1] - w) // 3
    big[y0 : y0 + h, x0 : x0 + w] = px
    m = measure(Radiograph(big.astype(np.float32), None, None, {}))
    manual = pd.read_csv(base / "landmarks.csv").query("image == '1555.png' and finger == 'thumb'")
    man = manual.set_index("landmark")[["x", "y"]] + [x0, y0]
    got = m.landmarks_table("a").query("finger == 'thumb'").set_index("landmark")
    length = np.hypot(*(man.loc["TUFT"] - man.loc["MCP"]))
    off = np.hypot(*(got.loc["MCP", ["x", "y"]] - man.loc["MCP"])) / length
    assert (off < 0.1) == rule and (rule or off > 0.5)  # (6 %; 66 % without)
    codes = {(i.code, i.finger) for i in m.issues}
    assert (("length-from-hand", "thumb") in codes) == rule
    assert (("implausible-length", "thumb") in codes) != rule


@pytest.mark.parametrize("rule", [True, False])
def test_real_bent_little_finger_is_tracked_on_its_bones(real_data, monkeypatch, rule):
    """RSNA 1848: the little finger bends at its PIP and its proximal phalanx lies to one side
    of its soft tissue. The tracker took the skin's sharp step from the ground for the bone's
    cortex and ran along the skin, 0.4 widths beside the bone, to an MCP 14.5 % of the finger's
    length off across. Looking for the bone inside the skin's edges, it stays on the bone (the
    MCP 0.5 % off)."""
    import xrayjoints.axes as A
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(A, "TRACK_IN_SKIN", False)
    base = real_data / "rsna"
    table = measure(load_radiograph(base / "images" / "1848.png")).landmarks_table("1848.png")
    got = table.query("finger == 'little'").set_index("landmark")
    manual = pd.read_csv(base / "landmarks.csv").query("image == '1848.png' and finger == 'little'")
    manual = manual.set_index("landmark")
    length = np.hypot(*(manual.loc["TUFT", ["x", "y"]] - manual.loc["MCP", ["x", "y"]]))
    off = np.hypot(*(got.loc["MCP", ["x", "y"]] - manual.loc["MCP", ["x", "y"]])) / length
    assert (off < 0.03) == rule and (rule or off > 0.1)  # (0.5 %; 14.5 % without)


@pytest.mark.parametrize("rule", [True, False])
def test_real_child_wide_mcp_joint_spaces(real_data, monkeypatch, rule):
    """RSNA 1675, a child: the MCP joint spaces of the middle and ring fingers are wide
    cartilage gaps, flat-bottomed troughs on the axis's profile that the narrow top-hat barely
    sees, and the MCPs were put on the proximal phalanges' physes, 4.0 and 5.4 % of the length
    distal. With the wide top-hat's candidates (:data:`xrayjoints.joints.WIDE_WINDOW`) both are
    within 2.5 %."""
    import xrayjoints.joints as J
    from xrayjoints.io import load_radiograph

    if not rule:
        monkeypatch.setattr(J, "WIDE_SHARE", 0.0)
    m = measure(load_radiograph(real_data / "rsna" / "images" / "1675.png"))
    got = m.landmarks_table("1675.png").set_index(["finger", "landmark"])
    manual = pd.read_csv(real_data / "rsna" / "landmarks.csv").query("image == '1675.png'")
    manual = manual.set_index(["finger", "landmark"])
    for finger in ("middle", "ring"):
        a, b = (manual.loc[(finger, k), ["x", "y"]].to_numpy(float) for k in ("MCP", "TUFT"))
        mcp = got.loc[(finger, "MCP"), ["x", "y"]].to_numpy(float)
        off = np.hypot(*(mcp - a)) / np.hypot(*(b - a))
        assert (off < 0.025) == rule, (finger, off)


def test_real_fingers_tips_stay_on_their_axes(real_data, monkeypatch):
    """On the 23 real films the fingers' TIPs lie at most 36 degrees off their distal phalanges'
    lines: none is looked for again on that line (:data:`xrayjoints.measure.TIP_TURN_DEG`)."""
    import xrayjoints.measure as M
    from xrayjoints.io import load_radiograph

    files = sorted((real_data / "dha" / "images").glob("*.png"))
    files += sorted((real_data / "rsna" / "images").glob("*.png"))
    rgs = [load_radiograph(f) for f in files]
    tips = [measure(rg).landmarks_table("a").query("landmark == 'TIP'") for rg in rgs]
    monkeypatch.setattr(M, "TIP_TURN_DEG", 180.0)
    for rg, got in zip(rgs, tips, strict=True):
        alone = measure(rg).landmarks_table("a").query("landmark == 'TIP'")
        assert np.allclose(got[["x", "y"]].to_numpy(), alone[["x", "y"]].to_numpy())


@pytest.mark.parametrize("reaim", [True, False])
def test_real_finger_tuft_on_its_bone_line(real_data, monkeypatch, reaim):
    """RSNA 1947's middle finger: its axis leaves the distal phalanx through the side, and
    its TUFT was found on the bone's edge, 4.8 % of the length off. Re-aimed along the
    phalanx's own line (:func:`xrayjoints.joints.tuft_on_bone_line`, once done for thumbs
    only) it is within 1.5 %."""
    import xrayjoints.measure as M
    from xrayjoints.io import load_radiograph

    if not reaim:
        monkeypatch.setattr(M, "tuft_on_bone_line", lambda *a, **k: None)
    m = measure(load_radiograph(real_data / "rsna" / "images" / "1947.png"))
    got = m.landmarks_table("1947.png").set_index(["finger", "landmark"])
    manual = pd.read_csv(real_data / "rsna" / "landmarks.csv").query("image == '1947.png'")
    manual = manual.set_index(["finger", "landmark"])
    a, b = (manual.loc[("middle", k), ["x", "y"]].to_numpy(float) for k in ("MCP", "TUFT"))
    tuft = got.loc[("middle", "TUFT"), ["x", "y"]].to_numpy(float)
    off = np.hypot(*(tuft - b)) / np.hypot(*(b - a))
    assert (off < 0.015) if reaim else (off > 0.04)
