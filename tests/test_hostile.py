"""A batch never crashes and never loses a result: a hostile corpus, kills, resume, fuzzing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import tifffile
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from xrayjoints.batch import ImageItem, ImageRecord, find_images, process_image, run_batch
from xrayjoints.cli import main
from xrayjoints.errors import XrayJointsError
from xrayjoints.io import Radiograph, load_radiograph
from xrayjoints.measure import measure
from xrayjoints.synth import make_phantom, write_image

from ._images import count_opens, png_claiming, write_dicom

SPACING = 0.2


@pytest.fixture(scope="module")
def hand_png(tmp_path_factory):
    d = tmp_path_factory.mktemp("hand")
    ph = make_phantom(21, preset="realistic", side="left", spacing_mm=SPACING)
    return write_image(d / "hand", ph.pixels, "png16", SPACING, "left"), ph


def _corpus(root: Path, hand: Path, ph) -> dict[str, str]:
    """Write the hostile corpus; return file name -> expected error code ('' = measured)."""
    expect: dict[str, str] = {}
    good = hand.read_bytes()

    def put(name: str, data: bytes, code: str) -> None:
        (root / name).write_bytes(data)
        expect[name] = code

    put("good hand é.png", good, "")
    put("copy of hand.png", good, "")  # the same image under two names
    put("zero.png", b"", "empty-file")
    put("truncated.png", good[: len(good) // 3], "unreadable")
    _ok, jpg = cv2.imencode(".jpg", (ph.pixels * 255).astype(np.uint8))
    put("truncated.jpg", jpg.tobytes()[: len(jpg) // 2], "unreadable")
    tifffile.imwrite(root / "t.tif", (ph.pixels * 65535).astype(np.uint16))
    data = (root / "t.tif").read_bytes()
    (root / "t.tif").unlink()
    put("truncated.tif", data[: len(data) // 2], "unreadable")
    put("random.png", np.random.default_rng(0).bytes(4000), "unreadable")
    put("random.jpg", b"\xff\xd8\xff" + np.random.default_rng(1).bytes(4000), "unreadable")
    put("text.dcm", b"hello, I am not DICOM\n" * 50, "unreadable")
    write_dicom(root / "nopixels.dcm", np.zeros((8, 8), np.uint16), pixels=False)
    expect["nopixels.dcm"] = "no-pixel-data"
    write_dicom(root / "multiframe.dcm", np.arange(64, dtype=np.uint16).reshape(8, 8), frames=2)
    expect["multiframe.dcm"] = "multi-frame"
    small = cv2.resize((ph.pixels * 4095).astype(np.uint16), None, fx=0.5, fy=0.5)
    write_dicom(root / "rle.dcm", small, bits_stored=16, compress="rle", pixel_spacing=(0.4, 0.4))
    expect["rle.dcm"] = ""
    put("bomb.png", png_claiming(root / "bomb-src.png", 100_000, 100_000).read_bytes(), "too-large")
    (root / "bomb-src.png").unlink()
    cv2.imwrite(str(root / "one.png"), np.zeros((1, 1), np.uint8))
    expect["one.png"] = "constant-image"
    cv2.imwrite(str(root / "black.png"), np.zeros((64, 64), np.uint8))
    expect["black.png"] = "constant-image"
    cv2.imwrite(str(root / "white.png"), np.full((64, 64), 255, np.uint8))
    expect["white.png"] = "constant-image"
    cv2.imwrite(str(root / "const16.png"), np.full((64, 64), 1234, np.uint16))
    expect["const16.png"] = "constant-image"
    rng = np.random.default_rng(2)
    photo = cv2.GaussianBlur(rng.random((300, 400, 3)).astype(np.float32), (0, 0), 8)
    cv2.imwrite(str(root / "photo.jpg"), (photo / photo.max() * 255).astype(np.uint8))
    expect["photo.jpg"] = "not-greyscale"
    grey = cv2.GaussianBlur(rng.random((300, 400)).astype(np.float32), (0, 0), 10)
    cv2.imwrite(str(root / "clouds.png"), (grey / grey.max() * 255).astype(np.uint8))
    expect["clouds.png"] = "no-hand"
    g8 = (ph.pixels * 255).astype(np.uint8)
    cv2.imwrite(str(root / "rgb grey.png"), np.dstack([g8] * 3))
    expect["rgb grey.png"] = ""
    cv2.imwrite(str(root / "rgba.png"), np.dstack([g8] * 3 + [np.full_like(g8, 255)]))
    expect["rgba.png"] = ""
    pal = Image.fromarray(g8, mode="L").convert("P")
    pal.putpalette([v for i in range(256) for v in (i, i, i)])
    pal.save(root / "palette.png")
    expect["palette.png"] = ""
    write_image(root / "negative", 1 - ph.pixels, "png16", SPACING, "left")
    expect["negative.png"] = ""
    # a DICOM whose preamble is a TIFF header (a "dual personality" file, PS3.10 7.5)
    write_dicom(root / "dual.dcm", small, bits_stored=16, pixel_spacing=(0.4, 0.4))
    data = bytearray((root / "dual.dcm").read_bytes())
    data[:8] = b"II*\x00\x08\x00\x00\x00"
    put("dual.dcm", bytes(data), "")
    from pydicom.data import get_testdata_file

    # JPEG 2000 pixel data that every decoder refuses (one of pydicom's test files)
    put(
        "damaged j2k.dcm",
        Path(get_testdata_file("JPEG2000-embedded-sequence-delimiter.dcm")).read_bytes(),
        "unreadable",
    )
    (root / "loop").mkdir()
    (root / "loop" / "back").symlink_to("..")  # a symlink loop: the walk must not follow it
    return expect


def test_hostile_corpus(tmp_path, hand_png, capsys):
    hand, ph = hand_png
    root = tmp_path / "in"
    root.mkdir()
    expect = _corpus(root, hand, ph)
    out = tmp_path / "out"
    code = main(["measure", str(root), "-o", str(out), "-q", "--workers", "2", "--no-overlays"])
    err = capsys.readouterr().err
    assert code == 1
    assert "Traceback" not in err
    issues = pd.read_csv(out / "issues.csv")
    errors = issues[issues.level == "error"]
    for name, code_ in expect.items():
        rows = errors[errors.image == name]
        if code_:
            assert list(rows.code) == [code_], (name, rows.to_dict("records"))
            assert rows.message.str.len().min() > 10
        else:
            assert rows.empty, (name, rows.to_dict("records"))
    lm = pd.read_csv(out / "landmarks.csv")
    measured = {k for k, v in expect.items() if not v}
    assert measured <= set(lm.image), measured - set(lm.image)
    # every row is complete
    assert not lm[["image", "finger", "landmark", "x", "y"]].isna().any().any()
    warn = issues[issues.level == "warning"]
    dup = warn[warn.code == "duplicate"]
    assert set(dup.image) == {"good hand é.png", "copy of hand.png"}
    assert "copy of hand.png" in dup[dup.image == "good hand é.png"].message.iloc[0]
    assert "inverted" in set(warn[warn.image == "negative.png"].code)
    assert "odd-input" in set(warn[warn.image == "rgb grey.png"].code)


def test_a_damaged_dicom_is_one_line_without_traceback(tmp_path):
    """pydicom logs each decoder's failure with its traceback; the command line shows only
    its own line naming the file (run as a user would, so that logging is the CLI's own)."""
    from pydicom.data import get_testdata_file

    src = tmp_path / "in"
    src.mkdir()
    name = "JPEG2000-embedded-sequence-delimiter.dcm"
    (src / name).write_bytes(Path(get_testdata_file(name)).read_bytes())
    cmd = [sys.executable, "-m", "xrayjoints", "measure", str(src), "-o", str(tmp_path / "o")]
    res = subprocess.run([*cmd, "--workers", "1", "--no-overlays", "-q"], capture_output=True)
    err = res.stderr.decode()
    assert res.returncode == 1
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if name in ln]
    assert len(lines) == 1 and "damaged JPEG 2000" in lines[0], err


def test_a_batch_reads_each_image_once(hand_png, monkeypatch):
    """The record's SHA-256 comes from the read that decodes the image (it was read twice)."""
    import hashlib

    hand, _ph = hand_png
    opened = count_opens(monkeypatch, hand)
    rec = process_image(ImageItem(str(hand), "hand.png"), spacing_mm=SPACING)
    assert rec.ok and len(opened) == 1
    assert rec.sha256 == hashlib.sha256(hand.read_bytes()).hexdigest()


def test_find_images_does_not_follow_link_loops(tmp_path):
    (tmp_path / "a").mkdir()
    cv2.imwrite(str(tmp_path / "a" / "x.png"), np.zeros((4, 4), np.uint8))
    (tmp_path / "a" / "up").symlink_to("..")
    items, problems = find_images([tmp_path])
    assert [i.key for i in items] == ["a/x.png"]
    assert problems == []


def test_dicom_without_suffix_is_found(tmp_path):
    write_dicom(tmp_path / "IM0001", np.arange(64, dtype=np.uint16).reshape(8, 8))
    (tmp_path / "README").write_text("notes")
    items, _ = find_images([tmp_path])
    assert [i.key for i in items] == ["IM0001"]


# --------------------------------------------------------------------------- crashes and hangs
def _crashing(item: ImageItem, **kw) -> ImageRecord:
    if "crash" in item.key:
        os._exit(3)
    if "hang" in item.key:
        time.sleep(60)
    return process_image(item, **kw)


def test_crash_and_hang_cost_only_their_image(tmp_path, hand_png):
    hand, _ = hand_png
    items = [ImageItem(str(hand), k) for k in ("a_crash.png", "b_hang.png", "c_good.png")]
    summary = run_batch(
        items,
        tmp_path / "out",
        workers=2,
        timeout=3,
        overlays=False,
        progress=False,
        worker=_crashing,
    )
    assert summary.n_measured == 1
    issues = pd.read_csv(tmp_path / "out" / "issues.csv")
    codes = dict(
        zip(
            issues[issues.level == "error"].image, issues[issues.level == "error"].code, strict=True
        )
    )
    assert codes == {"a_crash.png": "worker-crashed", "b_hang.png": "timeout"}


def test_internal_error_is_reported(tmp_path, hand_png, monkeypatch):
    import xrayjoints.measure as M

    def boom(*a, **k):
        raise ZeroDivisionError("synthetic bug")

    monkeypatch.setattr(M, "measure", boom)
    hand, _ = hand_png
    rec = process_image(ImageItem(str(hand), "x.png"))
    assert not rec.ok
    assert rec.issues[0]["code"] == "internal-error"
    assert "ZeroDivisionError" in rec.issues[0]["message"]


# --------------------------------------------------------------------------- kill -9 and resume
def test_kill_then_resume_equals_clean_run(tmp_path):
    src = tmp_path / "in"
    src.mkdir()
    for i in range(6):
        ph = make_phantom(300 + i, preset="realistic", spacing_mm=SPACING)
        write_image(src / f"p{i}", ph.pixels, "png16", SPACING, ph.side)
    cmd = [
        sys.executable,
        "-m",
        "xrayjoints",
        "measure",
        str(src),
        "--workers",
        "1",
        "-q",
        "--no-overlays",
    ]
    clean = tmp_path / "clean"
    subprocess.run([*cmd, "-o", str(clean)], check=True, capture_output=True)
    killed = tmp_path / "killed"
    proc = subprocess.Popen(
        [*cmd, "-o", str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    parts = killed / ".parts"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(parts.glob("*.json"))) < 2:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    n_done = len(list(parts.glob("*.json")))
    assert 1 <= n_done < 6, "the kill came too late to test anything"
    for name in ("landmarks.csv", "lengths.csv", "issues.csv"):
        if (killed / name).exists():
            pd.read_csv(killed / name)  # complete, parseable rows only
    res = subprocess.run([*cmd, "-o", str(killed), "--resume"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert "already done" in res.stderr
    for name in ("landmarks.csv", "lengths.csv", "issues.csv"):
        pd.testing.assert_frame_equal(pd.read_csv(clean / name), pd.read_csv(killed / name))


# --------------------------------------------------------------------------- fuzzing
@pytest.fixture(scope="module")
def seeds(tmp_path_factory, hand_png):
    d = tmp_path_factory.mktemp("seeds")
    _, ph = hand_png
    small = cv2.resize(ph.pixels, None, fx=0.25, fy=0.25)
    files = [
        write_image(d / "a", small, fmt, 0.8, "left")
        for fmt in ("png16", "png8", "tiff16", "jpg", "dicom")
    ]
    # the DICOM again as a bare data set (no preamble, no file meta), as old archives hold it
    import pydicom

    ds = pydicom.dcmread(files[-1])
    del ds.file_meta
    ds.preamble = None
    bare = d / "bare.dcm"
    ds.save_as(bare, implicit_vr=True, little_endian=True, enforce_file_format=False)
    assert bare.read_bytes()[:2] == b"\x08\x00" and load_radiograph(bare).pixels.size
    files.append(bare)
    return [f.read_bytes() for f in files], [f.suffix for f in files]


@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_fuzz_loader_raises_only_its_own_errors(tmp_path, seeds, data):
    blobs, suffixes = seeds
    i = data.draw(st.integers(0, len(blobs) - 1))
    blob = bytearray(blobs[i])
    for _ in range(data.draw(st.integers(1, 8))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        pos = data.draw(st.integers(0, max(0, len(blob) - 1)))
        if kind == "flip" and blob:
            blob[pos] = data.draw(st.integers(0, 255))
        elif kind == "cut":
            del blob[pos : pos + data.draw(st.integers(1, 64))]
        else:
            blob[pos:pos] = data.draw(st.binary(min_size=1, max_size=16))
    p = tmp_path / f"f{suffixes[i]}"
    p.write_bytes(bytes(blob))
    try:
        rg = load_radiograph(p)
    except XrayJointsError:
        return
    assert rg.pixels.dtype == np.float32
    assert np.isfinite(rg.pixels).all()


@settings(max_examples=40, deadline=None)
@given(
    rows=st.integers(1, 300),
    cols=st.integers(1, 300),
    kind=st.sampled_from(["uniform", "blobs", "stripes"]),
    seed=st.integers(0, 2**16),
)
def test_fuzz_measure_raises_only_its_own_errors(rows, cols, kind, seed):
    rng = np.random.default_rng(seed)
    img = rng.random((rows, cols)).astype(np.float32)
    if kind == "blobs" and min(rows, cols) > 4:
        img = cv2.GaussianBlur(img, (0, 0), 3)
    elif kind == "stripes":
        img = (np.sin(np.arange(cols) / 3.0)[None, :] * np.ones((rows, 1))).astype(
            np.float32
        ) * 0.5 + 0.5
    try:
        m = measure(Radiograph(img, None, None, {}))
    except XrayJointsError:
        return
    for lm in m.landmarks:
        assert 0 <= lm.confidence <= 1
        assert np.isfinite(lm.x) and np.isfinite(lm.y)
