"""End to end through the command line: measure, demo, exit codes, resume, lock."""

from __future__ import annotations

import json
import os
import shutil

import pandas as pd
import pytest

from xrayjoints.cli import main
from xrayjoints.synth import write_phantoms


@pytest.fixture(scope="module")
def phantoms(tmp_path_factory):
    out = tmp_path_factory.mktemp("ph")
    write_phantoms(out, 3, seed=11, preset="realistic", fmt="mixed")
    return out


def _measure(args, capsys):
    code = main(["measure", *map(str, args), "-q"])
    return code, capsys.readouterr()


class TestMeasure:
    def test_folder_end_to_end(self, phantoms, tmp_path, capsys):
        out = tmp_path / "out"
        code, cap = _measure(
            [
                phantoms / "images",
                "-o",
                out,
                "--workers",
                "2",
                "--spacing-file",
                phantoms / "spacing.csv",
            ],
            capsys,
        )
        assert code == 0, cap.err
        lm = pd.read_csv(out / "landmarks.csv")
        assert list(lm.columns) == ["image", "side", "finger", "landmark", "x", "y", "confidence"]
        assert set(lm.image) == {"phantom_0000.png", "phantom_0001.png", "phantom_0002.tif"}
        assert lm.confidence.between(0, 1).all()
        lengths = pd.read_csv(out / "lengths.csv")
        assert lengths.length_mm.notna().all()  # every image got its spacing from the table
        issues = pd.read_csv(out / "issues.csv")
        assert list(issues.columns) == ["image", "level", "code", "message"]
        assert not (issues.level == "error").any()
        run = json.loads((out / "run.json").read_text())
        assert run["counts"]["n_measured"] == 3
        assert all(len(i["sha256"]) == 64 for i in run["inputs"])
        for image in lm.image.unique():
            assert (out / "overlays" / f"{image}.png").is_file()
        # deterministic order: sorted by image
        assert list(lm.image) == sorted(lm.image)

    def test_bad_file_is_an_issue_not_a_crash(self, phantoms, tmp_path, capsys):
        src = tmp_path / "in"
        src.mkdir()
        shutil.copy(phantoms / "images" / "phantom_0000.png", src / "good.png")
        (src / "empty.png").write_bytes(b"")
        (src / "notes.txt").write_text("not an image")
        out = tmp_path / "out"
        code, cap = _measure([src, "-o", out, "--workers", "1", "--no-overlays"], capsys)
        assert code == 1
        assert "Traceback" not in cap.err
        assert "empty.png" in cap.err
        issues = pd.read_csv(out / "issues.csv")
        err = issues[issues.level == "error"]
        assert list(err.image) == ["empty.png"]
        assert err.code.iloc[0] == "empty-file"
        lm = pd.read_csv(out / "landmarks.csv")
        assert set(lm.image) == {"good.png"}
        assert not (out / "overlays").exists()
        warn = issues[(issues.image == "good.png")]
        assert "no-spacing" in set(warn.code)

    def test_resume_gives_the_same_tables(self, phantoms, tmp_path, capsys):
        a, b = tmp_path / "a", tmp_path / "b"
        args = [phantoms / "images", "--workers", "1", "--no-overlays"]
        assert _measure([*args, "-o", a], capsys)[0] == 0
        assert (
            _measure(
                [
                    phantoms / "images" / "phantom_0000.png",
                    "--workers",
                    "1",
                    "--no-overlays",
                    "-o",
                    b,
                ],
                capsys,
            )[0]
            == 0
        )
        code, cap = _measure([*args, "-o", b, "--resume"], capsys)
        assert code == 0
        assert "1 already done" in cap.err
        for name in ("landmarks.csv", "lengths.csv", "issues.csv"):
            pd.testing.assert_frame_equal(pd.read_csv(a / name), pd.read_csv(b / name))

    def test_second_run_refuses_while_locked(self, phantoms, tmp_path, capsys):
        out = tmp_path / "out"
        out.mkdir()
        (out / ".xrayjoints.lock").write_text(f"{os.getpid()}\n")
        code, cap = _measure([phantoms / "images", "-o", out], capsys)
        assert code == 2
        assert "another xrayjoints run" in cap.err

    def test_stale_lock_is_taken_over(self, phantoms, tmp_path, capsys):
        out = tmp_path / "out"
        out.mkdir()
        (out / ".xrayjoints.lock").write_text("999999999\n")
        code, _ = _measure(
            [phantoms / "images" / "phantom_0001.png", "-o", out, "--no-overlays"], capsys
        )
        assert code == 0
        assert not (out / ".xrayjoints.lock").exists()

    @pytest.mark.parametrize(
        "args",
        [
            ["nope_missing_dir", "-o", "x"],
            ["--spacing", "-1", ".", "-o", "x"],
            ["--spacing", "0.1", "--spacing-file", "s.csv", ".", "-o", "x"],
        ],
    )
    def test_usage_errors_exit_2(self, args, tmp_path, capsys, monkeypatch):
        monkeypatch.chdir(tmp_path)
        code, cap = _measure(args, capsys)
        assert code == 2
        assert "Traceback" not in cap.err


def test_demo(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", str(out), "-n", "2", "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "phantoms measured" in text
    assert "within 2 mm" in text
    summary = pd.read_csv(out / "scores" / "landmark_summary.csv")
    pooled = summary[(summary.finger == "all") & (summary.landmark == "all")].iloc[0]
    assert pooled.median_mm < 1.5
    assert (out / "stats.csv").is_file()


def test_dask_scheduler_gives_the_same_tables(phantoms, tmp_path, capsys):
    pytest.importorskip("dask.bag")
    a, b = tmp_path / "a", tmp_path / "b"
    base = [str(phantoms / "images"), "-q", "--no-overlays", "--workers", "2"]
    assert main(["measure", *base, "-o", str(a)]) == 0
    assert main(["measure", *base, "-o", str(b), "--scheduler", "dask"]) == 0
    for name in ("landmarks.csv", "lengths.csv", "issues.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(a / name), pd.read_csv(b / name))
