"""Small image files written by the tests themselves (each in the tool's real structure), and
a counter of the opens of a file."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np


def gradient(rows: int = 40, cols: int = 30, dtype=np.uint8) -> np.ndarray:
    """A deterministic non-constant test image."""
    top = np.iinfo(dtype).max if np.issubdtype(dtype, np.integer) else 1.0
    r = np.linspace(0, 1, rows)[:, None]
    c = np.linspace(0, 1, cols)[None, :]
    img = 0.1 + 0.8 * (0.6 * r + 0.4 * c)
    return np.round(img * top).astype(dtype)


def write_dicom(
    path: Path,
    arr: np.ndarray,
    *,
    photometric: str = "MONOCHROME2",
    bits_stored: int | None = None,
    pixel_spacing: tuple[float, float] | None = (0.1, 0.1),
    imager_spacing: tuple[float, float] | None = None,
    magnification: float | None = None,
    laterality: str | None = None,
    slope: float | None = None,
    intercept: float | None = None,
    window: tuple[float, float] | None = None,
    frames: int = 1,
    pixels: bool = True,
    compress: str | None = None,
) -> Path:
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.1.1"
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "DX"
    if pixel_spacing:
        ds.PixelSpacing = list(pixel_spacing)
    if imager_spacing:
        ds.ImagerPixelSpacing = list(imager_spacing)
    if magnification:
        ds.EstimatedRadiographicMagnificationFactor = magnification
    if laterality:
        ds.ImageLaterality = laterality
    if pixels:
        data = np.stack([arr] * frames) if frames > 1 else arr
        ds.set_pixel_data(
            data,
            photometric_interpretation=photometric,
            bits_stored=bits_stored or arr.dtype.itemsize * 8,
        )
    else:
        ds.Rows, ds.Columns = arr.shape
    if slope is not None:
        ds.RescaleSlope = slope
        ds.RescaleIntercept = intercept or 0
    if window is not None:
        ds.WindowCenter, ds.WindowWidth = window
    if compress == "rle":
        from pydicom.uid import RLELossless

        ds.compress(RLELossless)
    elif compress == "j2k":
        from pydicom.uid import JPEG2000Lossless

        ds.compress(JPEG2000Lossless)
    elif compress == "jpeg-baseline":
        from pydicom.encaps import encapsulate
        from pydicom.uid import JPEGBaseline8Bit

        ok, buf = cv2.imencode(".jpg", arr, [cv2.IMWRITE_JPEG_QUALITY, 95])
        assert ok
        ds.PixelData = encapsulate([buf.tobytes()])
        ds["PixelData"].VR = "OB"
        ds["PixelData"].is_undefined_length = True
        ds.file_meta.TransferSyntaxUID = JPEGBaseline8Bit
        ds.PhotometricInterpretation = "MONOCHROME2"
    ds.save_as(path, enforce_file_format=True)
    return path


def png_claiming(path: Path, width: int, height: int) -> Path:
    """A tiny PNG whose header claims `width` x `height` pixels (a decompression bomb)."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
        )

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 1000)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")
    )
    return path


def count_opens(monkeypatch, path: Path) -> list:
    """Record every ``open`` of `path` from now on (the list grows by one per open)."""
    import builtins

    opened: list = []
    real_open = builtins.open

    def counting(file, *args, **kwargs):
        if str(file) == str(path):
            opened.append(file)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", counting)
    return opened
