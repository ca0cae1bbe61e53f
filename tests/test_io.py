"""The radiograph loader: formats, bit depths, DICOM display logic, spacing, errors."""

from __future__ import annotations

import os
import warnings

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image

from xrayjoints.errors import ImageReadError, InputError, XrayJointsWarning
from xrayjoints.io import load_radiograph, read_spacing_table, spacing_for

from ._images import count_opens, gradient, png_claiming, write_dicom


class TestRaster:
    @pytest.mark.parametrize(("dtype", "bits"), [(np.uint8, 8), (np.uint16, 16)])
    def test_png(self, tmp_path, dtype, bits):
        arr = gradient(dtype=dtype)
        cv2.imwrite(str(tmp_path / "a.png"), arr)
        rg = load_radiograph(tmp_path / "a.png")
        assert rg.pixels.dtype == np.float32
        assert rg.meta["bit_depth"] == bits
        np.testing.assert_allclose(rg.pixels, arr / np.iinfo(dtype).max, atol=1e-6)
        assert rg.spacing_mm is None
        assert rg.side is None

    @pytest.mark.parametrize("bits", [8, 10, 12, 14])
    @pytest.mark.parametrize("ext", ["png", "tif"])
    def test_fewer_bits_in_16(self, tmp_path, bits, ext):
        # (a detector's 10, 12 or 14 bits in a 16-bit file: the grey scale is the data's,
        # not a quarter or less of the file's)
        arr = (gradient(dtype=np.uint16) >> (16 - bits)).astype(np.uint16)
        assert 2 ** (bits - 1) <= arr.max() < 2**bits
        if ext == "png":
            cv2.imwrite(str(tmp_path / "a.png"), arr)
        else:
            tifffile.imwrite(tmp_path / "a.tif", arr)
        rg = load_radiograph(tmp_path / f"a.{ext}")
        assert rg.meta["bit_depth"] == bits
        np.testing.assert_allclose(rg.pixels, arr / (2**bits - 1), atol=1e-6)
        assert rg.pixels.max() > 0.5

    def test_16_bit_data_that_fills_the_scale(self, tmp_path):
        arr = (gradient(dtype=np.uint16) >> 2).astype(np.uint16)  # (14 bits' worth ...)
        arr[0, 0] = 2**14  # (... and one value past them: the file's 16 bits are the data's)
        cv2.imwrite(str(tmp_path / "a.png"), arr)
        rg = load_radiograph(tmp_path / "a.png")
        assert rg.meta["bit_depth"] == 16
        np.testing.assert_allclose(rg.pixels, arr / 65535, atol=1e-6)

    def test_jpeg(self, tmp_path):
        arr = gradient()
        cv2.imwrite(str(tmp_path / "a.jpg"), arr, [cv2.IMWRITE_JPEG_QUALITY, 100])
        rg = load_radiograph(tmp_path / "a.jpg")
        np.testing.assert_allclose(rg.pixels, arr / 255, atol=3 / 255)

    def test_tiff16_with_resolution(self, tmp_path):
        arr = gradient(dtype=np.uint16)
        tifffile.imwrite(
            tmp_path / "a.tif", arr, resolution=(100.0, 100.0), resolutionunit="CENTIMETER"
        )
        rg = load_radiograph(tmp_path / "a.tif")
        assert rg.spacing_mm == pytest.approx(0.1)
        np.testing.assert_allclose(rg.pixels, arr / 65535, atol=1e-6)

    def test_bigtiff_16_bit(self, tmp_path):
        arr = gradient(96, 128, dtype=np.uint16)
        tifffile.imwrite(tmp_path / "a.tif", arr, bigtiff=True)
        assert (tmp_path / "a.tif").read_bytes()[:4] == b"II+\x00"
        np.testing.assert_allclose(
            load_radiograph(tmp_path / "a.tif").pixels, arr / 65535, atol=1e-6
        )

    def test_multi_page_planar_tiff_refused(self, tmp_path):
        """Two planar (channels-first) pages: Pillow cannot open it, tifffile counts them."""
        arr = np.stack([gradient(40, 30, dtype=np.uint16)] * 3)
        path = tmp_path / "a.tif"
        with tifffile.TiffWriter(path) as tw:
            for _ in range(2):
                tw.write(arr, photometric="rgb", planarconfig="separate")
        with pytest.raises(ImageReadError, match="multi-page TIFF \\(2 pages\\)") as info:
            load_radiograph(path)
        assert info.value.code == "multi-frame"

    def test_tiff_miniswhite_is_inverted(self, tmp_path):
        arr = gradient()
        tifffile.imwrite(tmp_path / "a.tif", arr, photometric="miniswhite")
        rg = load_radiograph(tmp_path / "a.tif")
        np.testing.assert_allclose(rg.pixels, (arr.max() - arr) / 255, atol=1e-6)

    def test_tiff_without_unit_has_no_spacing(self, tmp_path):
        tifffile.imwrite(tmp_path / "a.tif", gradient(dtype=np.uint16))
        assert load_radiograph(tmp_path / "a.tif").spacing_mm is None

    def test_rgb_grey_warns(self, tmp_path):
        arr = gradient()
        cv2.imwrite(str(tmp_path / "a.png"), np.dstack([arr] * 3))
        with pytest.warns(XrayJointsWarning, match="grey"):
            rg = load_radiograph(tmp_path / "a.png")
        np.testing.assert_allclose(rg.pixels, arr / 255, atol=1e-6)

    def test_rgba_grey_warns(self, tmp_path):
        arr = gradient()
        cv2.imwrite(str(tmp_path / "a.png"), np.dstack([arr] * 3 + [np.full_like(arr, 255)]))
        with pytest.warns(XrayJointsWarning):
            load_radiograph(tmp_path / "a.png")

    def test_palette_grey(self, tmp_path):
        arr = gradient()
        im = Image.fromarray(arr, mode="L").convert("P")
        im.putpalette([v for i in range(256) for v in (i, i, i)])
        im.save(tmp_path / "a.png")
        with pytest.warns(XrayJointsWarning):
            rg = load_radiograph(tmp_path / "a.png")
        assert rg.shape == arr.shape

    def test_colour_refused(self, tmp_path):
        arr = gradient()
        cv2.imwrite(str(tmp_path / "a.png"), np.dstack([arr, arr // 2, 255 - arr]))
        with pytest.raises(ImageReadError, match="colour") as info:
            load_radiograph(tmp_path / "a.png")
        assert info.value.code == "not-greyscale"
        assert "a.png" in str(info.value)

    def test_user_spacing_overrides(self, tmp_path):
        tifffile.imwrite(
            tmp_path / "a.tif",
            gradient(dtype=np.uint16),
            resolution=(100.0, 100.0),
            resolutionunit="CENTIMETER",
        )
        assert load_radiograph(tmp_path / "a.tif", spacing_mm=0.2).spacing_mm == 0.2
        with pytest.raises(InputError):
            load_radiograph(tmp_path / "a.tif", spacing_mm=-1)


class TestDicom:
    def test_mono1_equals_mono2(self, tmp_path):
        arr = gradient(dtype=np.uint16) >> 4
        a = load_radiograph(write_dicom(tmp_path / "a.dcm", arr, bits_stored=12))
        b = load_radiograph(
            write_dicom(tmp_path / "b.dcm", 4095 - arr, photometric="MONOCHROME1", bits_stored=12)
        )
        np.testing.assert_allclose(a.pixels, b.pixels, atol=1e-6)
        assert a.meta["photometric"] == "MONOCHROME2"
        assert b.meta["photometric"] == "MONOCHROME1"
        np.testing.assert_allclose(a.pixels, arr / 4095, atol=1e-6)

    def test_spacing_precedence(self, tmp_path):
        arr = gradient(dtype=np.uint16)
        a = load_radiograph(
            write_dicom(
                tmp_path / "a.dcm", arr, pixel_spacing=(0.1, 0.1), imager_spacing=(0.2, 0.2)
            )
        )
        assert a.spacing_mm == pytest.approx(0.1)
        b = load_radiograph(
            write_dicom(
                tmp_path / "b.dcm",
                arr,
                pixel_spacing=None,
                imager_spacing=(0.2, 0.2),
                magnification=1.25,
            )
        )
        assert b.spacing_mm == pytest.approx(0.16)
        c = load_radiograph(write_dicom(tmp_path / "c.dcm", arr, pixel_spacing=None))
        assert c.spacing_mm is None
        d = load_radiograph(tmp_path / "a.dcm", spacing_mm=0.5)
        assert d.spacing_mm == 0.5

    @pytest.mark.parametrize(("code", "side"), [("L", "left"), ("R", "right")])
    def test_laterality(self, tmp_path, code, side):
        rg = load_radiograph(
            write_dicom(tmp_path / "a.dcm", gradient(dtype=np.uint16), laterality=code)
        )
        assert rg.side == side

    def test_rescale_applied(self, tmp_path):
        arr = gradient(dtype=np.uint16) >> 4
        rg = load_radiograph(
            write_dicom(tmp_path / "a.dcm", arr, bits_stored=12, slope=-1.0, intercept=4095)
        )
        # a negative slope turns the stored values round: the result is the inverted image
        plain = load_radiograph(write_dicom(tmp_path / "b.dcm", arr, bits_stored=12))
        assert np.corrcoef(rg.pixels.ravel(), plain.pixels.ravel())[0, 1] < -0.99

    def test_window_applied(self, tmp_path):
        arr = gradient(dtype=np.uint16) >> 4
        rg = load_radiograph(
            write_dicom(tmp_path / "a.dcm", arr, bits_stored=12, window=(2000, 400))
        )
        # outside the window the pixels clip to the ends of the range
        assert (rg.pixels <= 1e-6).mean() > 0.2
        assert (rg.pixels >= 1 - 1e-6).mean() > 0.2

    @pytest.mark.parametrize(
        ("photometric", "signed", "pad"),
        [("MONOCHROME2", False, 0), ("MONOCHROME2", True, -32768), ("MONOCHROME1", False, 4095)],
    )
    def test_pixel_padding_is_air(self, tmp_path, photometric, signed, pad):
        """Pixel Padding Value (PS3.3 C.7.5.1.1.2) marks the pixels outside the exposed
        field: they are shown as air (the darkest of the picture) and do not stretch the
        grey range, which squeezed the picture into a tenth of it."""
        import pydicom

        arr = (1000 + 2 * gradient(60, 40, dtype=np.uint16) // 64).astype(np.int32)
        arr[:, :8] = pad
        path = write_dicom(
            tmp_path / "a.dcm",
            arr.astype(np.int16 if signed else np.uint16),
            photometric=photometric,
            bits_stored=16 if signed else 12,
            slope=1.0,
            intercept=0.0,
        )
        ds = pydicom.dcmread(path)
        if signed:
            ds.PixelRepresentation = 1
        ds.add_new(0x00280120, "SS" if signed else "US", pad)  # Pixel Padding Value
        ds.save_as(path)
        rg = load_radiograph(path)
        content = rg.pixels[:, 8:]
        assert np.ptp(content) > 0.99  # the picture spans the grey range
        assert (rg.pixels[:, :8] == rg.pixels.min()).all()  # padding is the darkest: air
        if photometric == "MONOCHROME1":  # (bright stored values are dark: the content inverted)
            assert content[0, 0] > content[-1, -1]
        else:
            assert content[0, 0] < content[-1, -1]

    @pytest.mark.parametrize("kind", ["rle", "j2k"])
    def test_compressed_lossless(self, tmp_path, kind):
        arr = gradient(128, 96, dtype=np.uint16)
        rg = load_radiograph(write_dicom(tmp_path / "a.dcm", arr, bits_stored=16, compress=kind))
        np.testing.assert_allclose(rg.pixels, arr / 65535, atol=1e-6)

    def test_jpeg_baseline(self, tmp_path):
        arr = gradient()
        rg = load_radiograph(write_dicom(tmp_path / "a.dcm", arr, compress="jpeg-baseline"))
        np.testing.assert_allclose(rg.pixels, arr / 255, atol=4 / 255)

    def test_multi_frame_refused(self, tmp_path):
        with pytest.raises(ImageReadError, match="multi-frame") as info:
            load_radiograph(write_dicom(tmp_path / "a.dcm", gradient(dtype=np.uint16), frames=3))
        assert info.value.code == "multi-frame"

    def test_no_pixel_data(self, tmp_path):
        with pytest.raises(ImageReadError, match="without pixel data") as info:
            load_radiograph(write_dicom(tmp_path / "a.dcm", gradient(), pixels=False))
        assert info.value.code == "no-pixel-data"


class TestOneRead:
    """A file is read once: the decoders work from memory, and a batch's hash comes from the
    same bytes (on a network share every read of a large DICOM costs)."""

    @pytest.mark.parametrize("kind", ["png", "tiff", "dicom", "jpeg"])
    def test_the_file_is_opened_once(self, tmp_path, monkeypatch, kind):
        import hashlib

        arr = gradient(64, 48, dtype=np.uint16)
        if kind == "png":
            path = tmp_path / "a.png"
            cv2.imwrite(str(path), arr)
        elif kind == "jpeg":
            path = tmp_path / "a.jpg"
            cv2.imwrite(str(path), (arr >> 8).astype(np.uint8))
        elif kind == "tiff":
            path = tmp_path / "a.tif"
            tifffile.imwrite(path, arr)
        else:
            path = write_dicom(tmp_path / "a.dcm", arr, bits_stored=16)
        opened = count_opens(monkeypatch, path)
        rg = load_radiograph(path, sha256=True)
        assert len(opened) == 1
        assert rg.meta["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()

    def test_a_file_too_large_for_any_image_is_not_read(self, tmp_path):
        path = tmp_path / "huge.png"
        with open(path, "wb") as fh:  # (sparse: no disk is used)
            fh.write(b"\x89PNG\r\n\x1a\n")
            fh.truncate(100 << 20)
        with pytest.raises(ImageReadError, match="refused before reading") as info:
            load_radiograph(path, max_pixels=1000)
        assert info.value.code == "too-large"


class TestDicomFromOtherWriters:
    """DICOM files written by other software: pydicom's own test files (shipped with it)."""

    @staticmethod
    def _file(name):
        from pydicom.data import get_testdata_file

        return get_testdata_file(name)

    def test_tiff_header_in_the_preamble(self):
        """A "dual personality" file: its 128-byte preamble is a TIFF header (PS3.10 7.5);
        it was read as a damaged TIFF."""
        import pydicom

        path = self._file("MR_small.dcm")
        with open(path, "rb") as fh:
            assert fh.read(4) == b"II*\x00"
        rg = load_radiograph(path)
        assert rg.meta["format"] == "dicom"
        from pydicom.pixels import apply_modality_lut, apply_voi_lut

        ds = pydicom.dcmread(path)
        ref = apply_voi_lut(apply_modality_lut(ds.pixel_array, ds), ds).astype(float)
        # pydicom's picture (its window applied), up to the loader's linear scaling
        assert np.corrcoef(rg.pixels.ravel(), ref.ravel())[0, 1] > 0.999

    @pytest.mark.parametrize(
        ("name", "syntax"),
        [
            ("MR_small_jpeg_ls_lossless.dcm", "1.2.840.10008.1.2.4.80"),  # JPEG-LS lossless
            ("MR_small_RLE.dcm", "1.2.840.10008.1.2.5"),
            ("MR_small_jp2klossless.dcm", "1.2.840.10008.1.2.4.90"),
            ("MR_small_bigendian.dcm", "1.2.840.10008.1.2.2"),
            ("MR_small_implicit.dcm", "1.2.840.10008.1.2"),
        ],
    )
    def test_transfer_syntaxes_give_the_same_pixels(self, name, syntax):
        ref = load_radiograph(self._file("MR_small.dcm"))
        rg = load_radiograph(self._file(name))
        assert rg.meta["transfer_syntax"] == syntax
        np.testing.assert_array_equal(rg.pixels, ref.pixels)

    @pytest.mark.parametrize("implicit", [True, False])
    def test_bare_data_set(self, tmp_path, implicit):
        """A data set without preamble and file meta (ACR-NEMA style), pixels and all."""
        from pydicom.dataset import Dataset

        arr = gradient(40, 30, dtype=np.uint16)
        ds = Dataset()
        ds.Modality = "CR"
        ds.Rows, ds.Columns = arr.shape
        ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 0
        ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
        ds.PixelData = arr.tobytes()
        path = tmp_path / "bare.dcm"
        ds.save_as(path, implicit_vr=implicit, little_endian=True, enforce_file_format=False)
        assert path.read_bytes()[:2] == b"\x08\x00"
        rg = load_radiograph(path)
        np.testing.assert_allclose(rg.pixels, arr / 65535, atol=1e-6)

    def test_bare_data_set_without_pixels(self):
        with pytest.raises(ImageReadError) as info:
            load_radiograph(self._file("ExplVR_BigEndNoMeta.dcm"))
        assert info.value.code == "no-pixel-data"

    def test_garbage_after_a_group_8_tag(self, tmp_path):
        path = tmp_path / "a.dcm"
        path.write_bytes(b"\x08\x00\x05\x00" + np.random.default_rng(2).bytes(3000))
        with pytest.raises(ImageReadError):
            load_radiograph(path)

    def test_damaged_compressed_pixels(self):
        with pytest.raises(ImageReadError, match="damaged JPEG 2000") as info:
            load_radiograph(self._file("JPEG2000-embedded-sequence-delimiter.dcm"))
        assert info.value.code == "unreadable" and "\n" not in str(info.value)

    def test_a_missing_decoder_says_what_to_install(self, monkeypatch):
        import pydicom.dataset

        def missing(self):
            raise RuntimeError(
                "Unable to decompress 'JPEG-LS Lossless Image Compression' pixel data because "
                "all plugins are missing dependencies:\n    gdcm - requires gdcm>=3.0.10"
            )

        monkeypatch.setattr(pydicom.dataset.Dataset, "pixel_array", property(missing))
        with pytest.raises(ImageReadError, match="install pylibjpeg") as info:
            load_radiograph(self._file("MR_small_jpeg_ls_lossless.dcm"))
        assert info.value.code == "decoder-missing"

    @pytest.mark.parametrize(
        ("name", "syntax", "shape"),
        [
            ("JPEGLSNearLossless_16.dcm", "1.2.840.10008.1.2.4.81", (50, 10)),
            ("JPGExtended.dcm", "1.2.840.10008.1.2.4.51", (1024, 256)),  # 12-bit JPEG
        ],
    )
    def test_lossy_syntaxes(self, name, syntax, shape):
        rg = load_radiograph(self._file(name))
        assert rg.meta["transfer_syntax"] == syntax
        assert rg.pixels.shape == shape and np.ptp(rg.pixels) > 0.05


class TestErrors:
    def test_empty(self, tmp_path):
        (tmp_path / "a.png").write_bytes(b"")
        with pytest.raises(ImageReadError, match="empty") as info:
            load_radiograph(tmp_path / "a.png")
        assert info.value.code == "empty-file"

    @pytest.mark.parametrize("ext", [".png", ".jpg", ".tif"])
    def test_truncated(self, tmp_path, ext):
        arr = gradient(200, 200)
        if ext == ".tif":
            tifffile.imwrite(tmp_path / f"a{ext}", arr)
        else:
            cv2.imwrite(str(tmp_path / f"a{ext}"), arr)
        data = (tmp_path / f"a{ext}").read_bytes()
        (tmp_path / f"a{ext}").write_bytes(data[: len(data) // 3])
        with pytest.raises(ImageReadError) as info:
            load_radiograph(tmp_path / f"a{ext}")
        assert info.value.code == "unreadable"
        assert f"a{ext}" in str(info.value)

    def test_random_bytes(self, tmp_path):
        (tmp_path / "a.png").write_bytes(np.random.default_rng(1).bytes(5000))
        with pytest.raises(ImageReadError, match="not a PNG, JPEG, TIFF or DICOM"):
            load_radiograph(tmp_path / "a.png")

    def test_text_named_dcm(self, tmp_path):
        (tmp_path / "a.dcm").write_text("this is not a DICOM file\n" * 20)
        with pytest.raises(ImageReadError) as info:
            load_radiograph(tmp_path / "a.dcm")
        assert info.value.code == "unreadable"

    def test_a_bare_header_names_no_object(self, tmp_path):
        """A PNG signature and a cut IHDR: the decoder's message names the stream it was given
        (``<_io.BytesIO object at 0x...>``); the error leaves that out, on one line."""
        ihdr = bytes.fromhex("0000000d 49484452 00010000 00010000 0800000000")  # (no CRC)
        head = b"\x89PNG\r\n\x1a\n" + ihdr
        (tmp_path / "a.png").write_bytes(head)
        with pytest.raises(ImageReadError) as info:
            load_radiograph(tmp_path / "a.png")
        text = str(info.value)
        assert info.value.code == "unreadable"
        assert "a.png" in text and "\n" not in text
        assert " object at 0x" not in text and "BytesIO" not in text

    def test_decompression_bomb(self, tmp_path):
        with pytest.raises(ImageReadError, match="refused before decoding") as info:
            load_radiograph(png_claiming(tmp_path / "bomb.png", 100_000, 100_000))
        assert info.value.code == "too-large"

    def test_huge_dicom_header(self, tmp_path):
        p = write_dicom(tmp_path / "a.dcm", gradient(dtype=np.uint16))
        import pydicom

        ds = pydicom.dcmread(p)
        ds.Rows = 60000
        ds.Columns = 60000
        ds.save_as(p)
        with pytest.raises(ImageReadError) as info:
            load_radiograph(p)
        assert info.value.code == "too-large"

    @pytest.mark.parametrize("value", [0, 255])
    def test_constant(self, tmp_path, value):
        cv2.imwrite(str(tmp_path / "a.png"), np.full((20, 20), value, np.uint8))
        with pytest.raises(ImageReadError, match="constant") as info:
            load_radiograph(tmp_path / "a.png")
        assert info.value.code == "constant-image"

    @pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
    def test_permission(self, tmp_path):
        p = tmp_path / "a.png"
        cv2.imwrite(str(p), gradient())
        p.chmod(0)
        with pytest.raises(ImageReadError) as info:
            load_radiograph(p)
        assert info.value.code == "permission-denied"

    def test_folder(self, tmp_path):
        with pytest.raises(ImageReadError, match="folder"):
            load_radiograph(tmp_path)


class TestSpacingTable:
    def test_read_and_lookup(self, tmp_path):
        p = tmp_path / "spacing.csv"
        p.write_text("image,spacing_mm\nsub/a.png,0.1\nb.dcm,0.2\n")
        table = read_spacing_table(p)
        assert spacing_for(table, "sub/a.png") == 0.1
        assert spacing_for(table, "other/a.png") == 0.1  # by file name
        assert spacing_for(table, "b.png") == 0.2  # by stem
        assert spacing_for(table, "c.png") is None

    def test_bad_value(self, tmp_path):
        p = tmp_path / "spacing.csv"
        p.write_text("image,spacing_mm\na.png,zero\n")
        with pytest.raises(InputError, match="line 2"):
            read_spacing_table(p)


def test_no_warning_for_plain_grey(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), gradient())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_radiograph(tmp_path / "a.png")
