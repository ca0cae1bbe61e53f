"""Statistics of relative lengths; the source paper's numbers are the anchor."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from xrayjoints.cli import main
from xrayjoints.errors import InputError
from xrayjoints.stats import paper_table, place, relative_lengths, summarize, tidy_lengths


@pytest.fixture
def rel() -> pd.DataFrame:
    return relative_lengths(tidy_lengths(paper_table()))


def _index(rel: pd.DataFrame) -> pd.DataFrame:
    g = rel[rel.finger == "index"]
    return g.pivot_table(index="image", columns="segment", values="relative")


class TestPaperIndexFinger:
    """Every number the paper prints for the grooming (index) finger."""

    def test_totals_1b_to_1e(self, rel):
        totals = rel[rel.finger == "index"].groupby("image")["total"].first()
        assert totals["1b"] == pytest.approx(724.41, abs=0.005)
        assert totals["1c"] == pytest.approx(739.78, abs=0.005)
        assert totals["1d"] == pytest.approx(826.53, abs=0.005)
        assert totals["1e"] == pytest.approx(793.68, abs=0.005)

    def test_total_1a_disagreement(self, rel):
        """The paper's text quotes J3 = 169.97 for Figure 1a and so J = 698.76; its
        Table 1 says 169.67, which gives J = 698.46. We use the table."""
        totals = rel[rel.finger == "index"].groupby("image")["total"].first()
        assert totals["1a"] == pytest.approx(698.46, abs=0.005)
        assert totals["1a"] != pytest.approx(698.76, abs=0.01)

    def test_relative_1a_disagreement(self, rel):
        """Eq. 4 prints J̃1 = 0.4865, J̃2 = 0.2702, computed with the mistyped total
        698.76; from Table 1 they are 0.4867 and 0.2704."""
        r = _index(rel).loc["1a"]
        assert r["J1"] == pytest.approx(0.4867, abs=5e-5)
        assert r["J2"] == pytest.approx(0.2704, abs=5e-5)
        assert 339.96 / 698.76 == pytest.approx(0.4865, abs=5e-5)  # how the paper got its value

    @pytest.mark.parametrize(
        ("image", "j1", "j2"),
        [
            ("1b", 0.4728, 0.2695),
            ("1c", 0.4862, 0.2792),
            ("1d", 0.5047, 0.2731),
            ("1e", 0.4728, 0.2708),
        ],
    )
    def test_relative_values(self, rel, image, j1, j2):
        r = _index(rel).loc[image]
        assert r["J1"] == pytest.approx(j1, abs=5e-5)
        assert r["J2"] == pytest.approx(j2, abs=5e-5)

    def test_max_min_range(self, rel):
        s = summarize(rel).set_index(["finger", "segment"]).loc[("index", "J1")]
        assert s["max"] == pytest.approx(0.5047, abs=5e-5)
        assert s["min"] == pytest.approx(0.4728, abs=5e-5)
        # Eq. 10: 0.5047 - 0.4728 = 0.0319 from the rounded values; unrounded it is 0.03196
        assert s["range"] == pytest.approx(0.03196, abs=5e-5)

    def test_mean_disagreement(self, rel):
        """Eq. 6 and the worked example print the mean J̃1 as 0.4946 (494.6 for J = 1000);
        the five values of Figure 1a-1e average to 0.4846: a transposed digit."""
        s = summarize(rel).set_index(["finger", "segment"]).loc[("index", "J1")]
        assert s["mean"] == pytest.approx(0.4846, abs=5e-5)
        assert np.mean([0.4867, 0.4728, 0.4862, 0.5047, 0.4728]) == pytest.approx(0.4846, abs=1e-4)

    def test_worked_example_1000(self, rel):
        """The paper: mean 494.6 (see above: 484.6), max 504.7, min 427.8 (a typo for
        472.8, as its own 0.4728 x 1000 shows), range 31.9 (31.96 unrounded)."""
        p = place(rel, "grooming", 1000)
        j1 = p.segments["J1"]
        assert j1["mean"] == pytest.approx(484.6, abs=0.05)
        assert j1["max"] == pytest.approx(504.7, abs=0.05)
        assert j1["min"] == pytest.approx(472.8, abs=0.05)
        assert j1["range"] == pytest.approx(31.96, abs=0.05)

    def test_model_example_eq4(self, rel):
        """The paper's 486.5 and 270.2 for a 1000-long model use Figure 1a's J̃ values."""
        r = _index(rel).loc["1a"]
        assert r["J1"] * 1000 == pytest.approx(486.7, abs=0.05)
        assert r["J2"] * 1000 == pytest.approx(270.4, abs=0.05)


class TestSummarize:
    def test_columns(self, rel):
        s = summarize(rel)
        assert list(s.columns) == [
            "finger",
            "segment",
            "n",
            "mean",
            "std",
            "min",
            "max",
            "range",
            "ci_low",
            "ci_high",
        ]
        assert list(s.finger.unique()) == ["thumb", "index", "middle", "ring", "little"]
        assert len(s) == 2 + 4 * 3

    def test_ci_contains_mean(self, rel):
        s = summarize(rel)
        assert (s.ci_low < s["mean"]).all()
        assert (s["mean"] < s.ci_high).all()

    def test_ci_value(self):
        from scipy import stats as sps

        vals = np.array([0.4, 0.5, 0.45])
        df = pd.DataFrame(
            {"image": list("abc"), "finger": "thumb", "segment": "J1", "relative": vals}
        )
        s = summarize(df).iloc[0]
        lo, hi = sps.t.interval(0.95, 2, loc=vals.mean(), scale=sps.sem(vals))
        assert s.ci_low == pytest.approx(lo)
        assert s.ci_high == pytest.approx(hi)
        assert s["std"] == pytest.approx(vals.std(ddof=1))

    def test_group_by(self, rel):
        rel = rel.assign(sex=np.where(rel.image.isin(["1a", "1b"]), "f", "m"))
        s = summarize(rel, by=["sex"])
        assert list(s.columns[:3]) == ["sex", "finger", "segment"]
        assert set(s[s.sex == "f"].n) == {2}
        assert set(s[s.sex == "m"].n) == {3}

    def test_group_by_missing_column(self, rel):
        with pytest.raises(InputError, match="no column 'sex'"):
            summarize(rel, by=["sex"])


class TestPlace:
    def test_joint_extremes_are_cumulative(self, rel):
        p = place(rel, "index", 1000)
        wide = _index(rel)
        cum = (wide["J1"] + wide["J2"]) * 1000
        assert p.joints["DIP"]["min"] == pytest.approx(cum.min())
        assert p.joints["DIP"]["max"] == pytest.approx(cum.max())
        # not the sum of the per-segment extremes
        assert p.joints["DIP"]["max"] < p.segments["J1"]["max"] + p.segments["J2"]["max"]

    def test_thumb(self, rel):
        p = place(rel, 1, 100)
        assert set(p.joints) == {"IP"}
        assert set(p.segments) == {"J1", "J2"}

    @pytest.mark.parametrize("bad", [0, -3.0, float("nan")])
    def test_bad_length(self, rel, bad):
        with pytest.raises(InputError, match="positive"):
            place(rel, "index", bad)


# --------------------------------------------------------------------------- properties
lengths = st.floats(min_value=1.0, max_value=1000.0, allow_nan=False)


def _table(values: list[tuple[float, float, float]]) -> pd.DataFrame:
    rows = []
    for i, (a, b, c) in enumerate(values):
        rows.append({"image": f"im{i}", "finger": "ring", "J1": a, "J2": b, "J3": c})
        rows.append({"image": f"im{i}", "finger": "thumb", "J1": a, "J2": b, "J3": None})
    return pd.DataFrame(rows)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(lengths, lengths, lengths), min_size=1, max_size=6))
def test_relative_values_sum_to_one(values):
    rel = relative_lengths(tidy_lengths(_table(values)))
    sums = rel.groupby(["image", "finger"])["relative"].sum()
    np.testing.assert_allclose(sums, 1.0, rtol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(lengths, lengths, lengths), min_size=2, max_size=6),
    st.lists(st.floats(min_value=0.01, max_value=100.0), min_size=6, max_size=6),
)
def test_stats_invariant_to_scaling_an_image(values, scales):
    base = summarize(relative_lengths(tidy_lengths(_table(values))))
    scaled = [(a * s, b * s, c * s) for (a, b, c), s in zip(values, scales, strict=False)]
    other = summarize(relative_lengths(tidy_lengths(_table(scaled))))
    num = ["mean", "min", "max", "range"]
    np.testing.assert_allclose(base[num], other[num], rtol=1e-9, atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(lengths, lengths, lengths), min_size=1, max_size=6))
def test_grouping_by_constant_equals_no_grouping(values):
    rel = relative_lengths(tidy_lengths(_table(values))).assign(site="A")
    a = summarize(rel)
    b = summarize(rel, by=["site"]).drop(columns="site")
    pd.testing.assert_frame_equal(a, b)


# --------------------------------------------------------------------------- bad input & CLI
class TestBadInput:
    def _run(self, tmp_path, text, capsys, *extra):
        p = tmp_path / "lengths.csv"
        p.write_text(text)
        out = tmp_path / "stats.csv"
        code = main(["stats", str(p), "-o", str(out), *extra])
        err = capsys.readouterr().err
        assert code == 2
        assert not out.exists()
        assert "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
        return err

    def test_missing_file(self, tmp_path, capsys):
        assert main(["stats", str(tmp_path / "nope.csv")]) == 2
        assert "no such file" in capsys.readouterr().err

    def test_missing_column(self, tmp_path, capsys):
        err = self._run(tmp_path, "image,J1,J2,J3\na,1,2,3\n", capsys)
        assert "missing column 'finger'" in err

    def test_non_numeric(self, tmp_path, capsys):
        err = self._run(tmp_path, "image,finger,J1,J2,J3\na,index,1,2,3\nb,index,1,x,3\n", capsys)
        assert "lengths.csv: line 3, column 'J2': not a number: 'x'" in err

    @pytest.mark.parametrize("value", ["0", "-2"])
    def test_non_positive(self, tmp_path, capsys, value):
        err = self._run(tmp_path, f"image,finger,J1,J2,J3\na,index,1,{value},3\n", capsys)
        assert "line 2, column 'J2': length must be positive" in err

    def test_unknown_finger(self, tmp_path, capsys):
        err = self._run(tmp_path, "image,finger,J1,J2,J3\na,toe,1,2,3\n", capsys)
        assert "line 2, column 'finger': unknown finger 'toe'" in err

    def test_missing_segment_wide(self, tmp_path, capsys):
        err = self._run(tmp_path, "image,finger,J1,J2,J3\na,ring,1,2,\n", capsys)
        assert "line 2: finger 'ring' of image 'a' has no J3" in err

    def test_missing_segment_long(self, tmp_path, capsys):
        text = "image,finger,segment,length_px\na,ring,J1,3\na,ring,J2,2\n"
        err = self._run(tmp_path, text, capsys)
        assert "has no J3" in err and "--skip-incomplete" in err

    def test_unknown_by(self, tmp_path, capsys):
        err = self._run(tmp_path, "image,finger,J1,J2,J3\na,ring,1,2,3\n", capsys, "--by", "sex")
        assert "no column 'sex'" in err


class TestCLI:
    def test_stats_table1(self, tmp_path, capsys):
        from xrayjoints import stats

        src = tmp_path / "table1.csv"
        stats.paper_table().to_csv(src, index=False)
        out = tmp_path / "stats.csv"
        assert main(["stats", str(src), "-o", str(out)]) == 0
        table = pd.read_csv(out)
        row = table[(table.finger == "index") & (table.segment == "J1")].iloc[0]
        assert row["max"] == pytest.approx(0.5047, abs=5e-5)
        assert "index" in capsys.readouterr().out

    def test_stats_long_form_skip_incomplete(self, tmp_path, capsys):
        p = tmp_path / "lengths.csv"
        p.write_text(
            "image,side,finger,segment,length_px,length_mm,relative\n"
            "a,left,thumb,J1,30,,\na,left,thumb,J2,20,,\na,left,ring,J1,10,,\n"
        )
        out = tmp_path / "s.csv"
        assert main(["stats", str(p), "--skip-incomplete", "-o", str(out)]) == 0
        t = pd.read_csv(out)
        assert set(t.finger) == {"thumb"}
        assert t[t.segment == "J1"]["mean"].iloc[0] == pytest.approx(0.6)

    def test_place_json(self, capsys):
        assert main(["place", "index", "1000", "--json"]) == 0
        data = json.loads(capsys.readouterr().out)
        assert data["finger"] == "index"
        assert set(data["segments"]) == {"J1", "J2", "J3"}
        assert set(data["joints"]) == {"PIP", "DIP"}
        assert data["segments"]["J1"]["max"] == pytest.approx(504.71, abs=0.01)
        assert set(data["joints"]["PIP"]) == {"mean", "min", "max"}

    def test_place_table(self, capsys):
        assert main(["place", "pinky", "80"]) == 0
        assert "little finger model" in capsys.readouterr().out

    def test_place_bad_length(self, capsys):
        assert main(["place", "index", "-5"]) == 2

    def test_place_unknown_finger(self, capsys):
        assert main(["place", "toe", "5"]) == 2
        assert "unknown finger 'toe'" in capsys.readouterr().err

    def test_no_command(self, capsys):
        assert main([]) == 2
