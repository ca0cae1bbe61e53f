"""Reading radiographs: PNG, JPEG, TIFF (8/12/16 bit) and DICOM, all to one form.

Every image that enters xrayjoints goes through :func:`load_radiograph`, which
returns a :class:`Radiograph`: float32 pixels in 0..1 with bone bright, the
pixel spacing in mm when the file (or the user) says it, never guessed, and
the side when the file says it. Sizes are checked from the header before any
pixel is decoded, so a decompression bomb costs nothing.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import math
import os
import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pandas as pd

from .errors import ImageReadError, InputError, XrayJointsWarning

__all__ = [
    "IMAGE_SUFFIXES",
    "MAX_PIXELS",
    "Radiograph",
    "load_radiograph",
    "read_csv_table",
    "read_spacing_table",
    "sniff_format",
]

log = logging.getLogger(__name__)

#: Refuse images that claim more pixels than this (before decoding them).
MAX_PIXELS = 100_000_000
#: A file larger than this many bytes per pixel of the largest image (plus
#: :data:`FILE_SLACK`) is refused before it is read: no image format stores more
#: (DICOM float pixels are 8 bytes, a 64-bit RGBA TIFF 8).
FILE_BYTES_PER_PIXEL = 8
FILE_SLACK = 64 << 20

#: File name endings that a folder walk picks up.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".dcm", ".dicom", ".dic")


@dataclass
class Radiograph:
    """A radiograph in xrayjoints' working form.

    Attributes
    ----------
    pixels : ndarray of float32, shape (M, N)
        Intensities in 0..1, bone bright.
    spacing_mm : float or None
        Pixel size in mm (square pixels), None when unknown.
    side : str or None
        ``"left"`` or ``"right"`` when the file says it.
    meta : dict
        ``format``, ``bit_depth``, ``photometric``, ``original_shape``,
        ``source`` (path) and format-specific entries.
    """

    pixels: npt.NDArray[np.float32]
    spacing_mm: float | None = None
    side: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.pixels.ndim != 2:
            raise ValueError(f"pixels must be 2-D, got shape {self.pixels.shape}")
        if self.spacing_mm is not None and not (
            math.isfinite(self.spacing_mm) and self.spacing_mm > 0
        ):
            raise ValueError(f"spacing_mm must be positive, got {self.spacing_mm}")

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return self.pixels.shape  # type: ignore[return-value]


# --------------------------------------------------------------------------- sniffing
def sniff_format(head: bytes, suffix: str = "") -> str:
    r"""Name the file format from its first bytes (and, for bare DICOM, its suffix).

    Returns
    -------
    str
        ``png``, ``jpeg``, ``tiff``, ``dicom`` or ``unknown``.

    Examples
    --------
    >>> sniff_format(b"\x89PNG\r\n\x1a\n")
    'png'
    """
    # (first: a DICOM file's 128-byte preamble may hold a TIFF header, PS3.10 7.5)
    if len(head) >= 132 and head[128:132] == b"DICM":
        return "dicom"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "tiff"
    if suffix.lower() in (".dcm", ".dicom", ".dic"):
        return "dicom"  # DICOM without the 128-byte preamble; pydicom decides
    return "unknown"


def load_radiograph(
    path: str | os.PathLike[str],
    *,
    spacing_mm: float | None = None,
    max_pixels: int = MAX_PIXELS,
    sha256: bool = False,
) -> Radiograph:
    """Read an image file as a bone-bright float radiograph.

    The file is read once, and decoded from memory.

    Parameters
    ----------
    path : str or path-like
        PNG, JPEG, TIFF or DICOM file (the format is read from the bytes).
    spacing_mm : float, optional
        Pixel size in mm; overrides what the file says.
    max_pixels : int, optional
        Refuse images larger than this, before decoding (and files larger than
        any image of that size could be, before reading them).
    sha256 : bool, optional
        Put the SHA-256 of the file's bytes in ``meta["sha256"]`` (a batch's
        record of its inputs), from the same read.

    Returns
    -------
    Radiograph

    Raises
    ------
    ImageReadError
        With ``code`` ``unreadable``, ``empty-file``, ``permission-denied``,
        ``no-pixel-data``, ``not-greyscale``, ``too-large``, ``multi-frame``,
        ``decoder-missing`` or ``constant-image``; the message names the file.
    """
    p = Path(path)
    name = str(p)
    try:
        with open(p, "rb") as fh:
            if os.fstat(fh.fileno()).st_size > FILE_BYTES_PER_PIXEL * max_pixels + FILE_SLACK:
                raise ImageReadError(
                    f"the file is larger than an image of {max_pixels:,} pixels could be; "
                    "refused before reading",
                    code="too-large",
                    path=name,
                )
            data = fh.read()
    except PermissionError:
        raise ImageReadError(
            "permission denied: cannot read the file", code="permission-denied", path=name
        ) from None
    except IsADirectoryError:
        raise ImageReadError("is a folder, not an image", path=name) from None
    except FileNotFoundError:
        raise ImageReadError("no such file", code="missing-file", path=name) from None
    except OSError as exc:
        raise ImageReadError(f"cannot open: {exc.strerror or exc}", path=name) from None
    if not data:
        raise ImageReadError("the file is empty (0 bytes)", code="empty-file", path=name)
    fmt = sniff_format(data[:132], p.suffix)
    try:
        if fmt == "dicom":
            rg = _load_dicom(data, max_pixels)
        elif fmt in ("png", "jpeg", "tiff"):
            rg = _load_raster(data, fmt, max_pixels)
        else:
            raise ImageReadError(
                "not a PNG, JPEG, TIFF or DICOM file (unrecognised content)", code="unreadable"
            )
    except ImageReadError as exc:
        raise exc.with_path(name) from None
    except MemoryError:
        raise ImageReadError("not enough memory to decode", code="too-large", path=name) from None
    except Exception as exc:  # a decoder's own error on a damaged file
        raise ImageReadError(
            f"damaged or unsupported {fmt} file ({type(exc).__name__}: {_short(exc)})",
            code="unreadable",
            path=name,
        ) from None
    if spacing_mm is not None:
        if not (math.isfinite(spacing_mm) and spacing_mm > 0):
            raise InputError(f"spacing must be a positive number of mm, got {spacing_mm}")
        rg.meta["spacing_source"] = "user"
        rg.spacing_mm = float(spacing_mm)
    rg.meta["source"] = name
    if sha256:
        rg.meta["sha256"] = hashlib.sha256(data).hexdigest()
    px = rg.pixels
    if not np.isfinite(px).all():
        raise ImageReadError("pixels are not finite numbers", code="unreadable", path=name)
    lo, hi = float(px.min()), float(px.max())
    if hi - lo < 1e-6:
        raise ImageReadError(
            f"the image is constant (every pixel {lo:.3g}): nothing to measure",
            code="constant-image",
            path=name,
        )
    return rg


def _short(exc: BaseException | str) -> str:
    """An exception's message (or a text) on one line, at most 160 characters.

    An object's repr in it (a decoder names the stream it was given, ``<_io.BytesIO object
    at 0x7f...>``) is left out: it tells the user nothing, and differs from run to run.
    """
    text = " ".join(_OBJECT_REPR.sub("", str(exc)).split())
    return text[:160] if text else "no details"


_OBJECT_REPR = re.compile(r"\s*<[\w.]+ object at 0x[0-9a-fA-F]+>")


def _check_size(rows: int, cols: int, max_pixels: int) -> None:
    if rows <= 0 or cols <= 0:
        raise ImageReadError(f"the image has no pixels ({cols}x{rows})", code="no-pixel-data")
    if rows * cols > max_pixels:
        raise ImageReadError(
            f"the image claims {cols}x{rows} pixels, more than the limit of {max_pixels:,}; "
            "refused before decoding",
            code="too-large",
        )


#: The data's bit depths a 16-bit PNG or TIFF (which has no field for it) may hold: the
#: smallest that holds the image's largest value is taken (detectors write 10, 12 or 14
#: bits into a 16-bit file, and 8-bit data is sometimes saved as 16).
DATA_BITS = (8, 10, 12, 14)


def _to_float(arr: np.ndarray, bits: int | None = None) -> tuple[np.ndarray, int]:
    """Scale an integer or float image to float32 0..1; return it and its bit depth.

    Integers are divided by the largest value of their bit depth: `bits`, or the dtype's;
    for 16-bit data the smallest of :data:`DATA_BITS` that holds the largest value (else
    16). 14-bit data read as 16-bit would fill a quarter of the grey scale.
    """
    if arr.dtype == np.bool_:
        return arr.astype(np.float32), 1
    if np.issubdtype(arr.dtype, np.integer):
        if bits is None:
            bits = arr.dtype.itemsize * 8
            if arr.dtype == np.uint16:
                top = int(arr.max()) if arr.size else 0
                bits = next((b for b in DATA_BITS if top < 2**b), 16)
        return (arr.astype(np.float32) / float(2**bits - 1)).clip(0, 1), bits
    arr = arr.astype(np.float32)
    lo, hi = float(np.nanmin(arr)), float(np.nanmax(arr))
    if lo < 0 or hi > 1:
        arr = (arr - lo) / max(hi - lo, 1e-12)
    return arr, 32


def _greyscale(arr: np.ndarray) -> np.ndarray:
    if arr.ndim == 2:
        return arr
    if arr.ndim == 3 and arr.shape[2] == 1:
        return arr[:, :, 0]
    if arr.ndim != 3 or arr.shape[2] not in (2, 3, 4):
        raise ImageReadError(f"unexpected pixel layout {arr.shape}", code="unsupported")
    if arr.shape[2] in (2, 4):
        warnings.warn(
            "the image has an alpha channel; it was dropped", XrayJointsWarning, stacklevel=3
        )
        arr = arr[:, :, : arr.shape[2] - 1]
    if arr.shape[2] == 1:
        return arr[:, :, 0]
    c = arr.astype(np.int64)
    spread = np.abs(c[:, :, 0] - c[:, :, 1]).max(initial=0)
    spread = max(spread, np.abs(c[:, :, 1] - c[:, :, 2]).max(initial=0))
    tol = 2 if arr.dtype == np.uint8 else 2 * 257
    if spread > tol:
        raise ImageReadError(
            "a colour image, not a greyscale radiograph (the colour channels differ)",
            code="not-greyscale",
        )
    warnings.warn(
        "the image is stored as colour but is grey; converted to greyscale",
        XrayJointsWarning,
        stacklevel=3,
    )
    return arr[:, :, 1]


def _header_size(data: bytes, fmt: str) -> tuple[int, int, str]:
    """(rows, cols, mode) from the header alone, without decoding pixels.

    TIFF headers are read by tifffile (BigTIFF and planar layouts included, which
    Pillow does not open); PNG and JPEG headers by Pillow.
    """
    if fmt == "tiff":
        import tifffile

        with tifffile.TiffFile(io.BytesIO(data)) as tf:
            n_pages = len(tf.pages)
            page = tf.pages[0]
            h, w = int(page.imagelength), int(page.imagewidth)
            mode = getattr(page.photometric, "name", str(page.photometric))
        if n_pages > 1:
            raise ImageReadError(
                f"a multi-page TIFF ({n_pages} pages); save each radiograph as its own file",
                code="multi-frame",
            )
        return h, w, mode
    from PIL import Image

    Image.MAX_IMAGE_PIXELS = None  # we check the size ourselves
    with Image.open(io.BytesIO(data)) as im:
        w, h = im.size
        mode = im.mode
    return h, w, mode


def _load_raster(data: bytes, fmt: str, max_pixels: int) -> Radiograph:
    rows, cols, mode = _header_size(data, fmt)
    _check_size(rows, cols, max_pixels)
    meta: dict[str, Any] = {"format": fmt, "original_shape": (rows, cols), "mode": mode}
    spacing = None
    if fmt == "tiff":
        import tifffile

        with tifffile.TiffFile(io.BytesIO(data)) as tf:
            page = tf.pages[0]
            arr = page.asarray()
            spacing = _tiff_spacing(page)
            photometric = getattr(page.photometric, "name", str(page.photometric))
            bits = int(page.bitspersample)
        if photometric == "MINISWHITE":
            arr = arr.max() - arr if np.issubdtype(arr.dtype, np.integer) else 1 - arr
        meta["photometric"] = photometric
        if arr.ndim == 3 and arr.shape[0] in (3, 4) and arr.shape[-1] not in (3, 4):
            arr = np.moveaxis(arr, 0, -1)
        arr = _greyscale(arr)
        pixels, depth = _to_float(arr, bits if bits in (8, 12) else None)
    else:
        with _quiet_stderr():  # libpng/libjpeg print their own complaints about damaged files
            arr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        if arr is None:
            raise ImageReadError(f"damaged {fmt.upper()} file: the decoder returned nothing")
        if arr.shape[:2] != (rows, cols):
            raise ImageReadError(f"damaged {fmt.upper()} file: truncated pixel data")
        arr = _greyscale(arr)
        meta["photometric"] = "MONOCHROME2"
        pixels, depth = _to_float(arr)
    meta["bit_depth"] = depth
    return Radiograph(pixels.astype(np.float32, copy=False), spacing, None, meta)


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Silence the C libraries' own messages on file descriptor 2 for a moment.

    The decoders of damaged PNG and JPEG files print lines such as "libpng error:
    bad adaptive filter value" straight to stderr; xrayjoints reports the file
    in one line of its own instead.
    """
    try:
        saved = os.dup(2)
    except OSError:  # no stderr at all
        yield
        return
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _tiff_spacing(page: Any) -> float | None:
    """Pixel size in mm from TIFF resolution tags when they state a physical unit."""
    tags = page.tags
    unit = tags.get("ResolutionUnit")
    xres = tags.get("XResolution")
    if unit is None or xres is None:
        return None
    unit_value = int(getattr(unit.value, "value", unit.value))
    num, den = xres.value
    if not num or not den:
        return None
    per_unit = num / den  # pixels per unit
    if unit_value == 2:  # inch
        return 25.4 / per_unit
    if unit_value == 3:  # centimetre
        return 10.0 / per_unit
    return None


# --------------------------------------------------------------------------- DICOM
#: The groups a bare DICOM data set (no preamble, no file meta: ACR-NEMA style) begins with.
_BARE_GROUPS = (0x0002, 0x0008)


def _bare_dataset(data: bytes) -> Any:
    """A DICOM data set stored without the preamble and file meta, or None.

    Read (with pydicom's ``force``) only when the file begins with the tag of
    group 0002 or 0008, in either byte order: anything else named ``.dcm``
    stays unreadable rather than being parsed as garbage.
    """
    import pydicom

    head = data[:2]
    if len(head) < 2 or not {
        int.from_bytes(head, "little"),
        int.from_bytes(head, "big"),
    } & set(_BARE_GROUPS):
        return None
    try:
        with warnings.catch_warnings():
            # (forced parsing of a damaged file warns of every odd value it meets)
            warnings.simplefilter("ignore")
            ds = pydicom.dcmread(io.BytesIO(data), force=True)
    except Exception:  # (pydicom's errors on a damaged file are of many kinds)
        return None
    return ds if len(ds) else None


def _load_dicom(data: bytes, max_pixels: int) -> Radiograph:
    import pydicom
    from pydicom.errors import InvalidDicomError
    from pydicom.pixels import apply_modality_lut, apply_voi_lut

    try:
        ds = pydicom.dcmread(io.BytesIO(data))
    except InvalidDicomError:
        ds = _bare_dataset(data)
        if ds is None:
            raise ImageReadError(
                "not a DICOM file (no DICM preamble and no readable data set)", code="unreadable"
            ) from None
    if "PixelData" not in ds and "FloatPixelData" not in ds and "DoubleFloatPixelData" not in ds:
        raise ImageReadError(
            "a DICOM file without pixel data (a report or structured document?)",
            code="no-pixel-data",
        )
    rows, cols = int(ds.get("Rows", 0) or 0), int(ds.get("Columns", 0) or 0)
    _check_size(rows, cols, max_pixels)
    frames = int(ds.get("NumberOfFrames", 1) or 1)
    if frames > 1:
        raise ImageReadError(
            f"a multi-frame DICOM ({frames} frames); export each radiograph as its own image",
            code="multi-frame",
        )
    photometric = str(ds.get("PhotometricInterpretation", "MONOCHROME2")).strip()
    if photometric not in ("MONOCHROME1", "MONOCHROME2"):
        if int(ds.get("SamplesPerPixel", 1) or 1) > 1:
            raise ImageReadError(
                f"a colour DICOM ({photometric}), not a greyscale radiograph",
                code="not-greyscale",
            )
    file_meta = getattr(ds, "file_meta", None)
    tsuid = file_meta.get("TransferSyntaxUID") if file_meta is not None else None
    if tsuid is None and ds.original_encoding[0] is not None:
        # a bare data set (no file meta): its pixels are stored as the data set was encoded
        from pydicom.uid import ExplicitVRBigEndian, ExplicitVRLittleEndian, ImplicitVRLittleEndian

        implicit, little = ds.original_encoding
        tsuid = (
            ImplicitVRLittleEndian
            if implicit
            else ExplicitVRLittleEndian
            if little
            else ExplicitVRBigEndian
        )
        ds.file_meta.TransferSyntaxUID = tsuid
    try:
        arr = ds.pixel_array
    except (NotImplementedError, RuntimeError) as exc:
        text = _short(exc)
        if "exceptions were raised by all available plugins" in text:
            # the decoders are there, and each failed on the data: the first one's reason
            reasons = [r.strip() for r in str(exc).splitlines()[1:] if r.strip()]
            raise ImageReadError(
                f"damaged {getattr(tsuid, 'name', tsuid)} pixel data: "
                f"{_short(reasons[0] if reasons else text)}",
                code="unreadable",
            ) from None
        if "plugin" in text.lower() or "decod" in text.lower() or "handler" in text.lower():
            raise ImageReadError(
                f"cannot decode transfer syntax {getattr(tsuid, 'name', tsuid)}: {text} "
                "(install pylibjpeg, pylibjpeg-libjpeg, pylibjpeg-openjpeg, pylibjpeg-rle)",
                code="decoder-missing",
            ) from None
        raise
    if arr.ndim != 2:
        raise ImageReadError(f"unexpected DICOM pixel layout {arr.shape}", code="unsupported")
    bits_stored = int(ds.get("BitsStored", arr.dtype.itemsize * 8) or 8)
    padded = _padding(ds, arr)
    out = apply_modality_lut(arr, ds)
    has_voi = ("WindowCenter" in ds and "WindowWidth" in ds) or "VOILUTSequence" in ds
    if has_voi:
        out = apply_voi_lut(out, ds, prefer_lut=True)
    out = np.asarray(out, dtype=np.float64)
    if padded is not None:
        # padding (outside the exposed field) is shown as the darkest of the picture, air,
        # and does not stretch the grey range
        rest = out[~padded]
        out[padded] = rest.max() if photometric == "MONOCHROME1" else rest.min()
    lo, hi = float(out.min()), float(out.max())
    if has_voi:
        # apply_voi_lut maps into the stored range; normalise that range, not the content
        rng = 2**bits_stored - 1
        lo_r, hi_r = (0.0, float(rng))
        if ds.get("PixelRepresentation", 0) == 1:
            lo_r, hi_r = -(2 ** (bits_stored - 1)), float(2 ** (bits_stored - 1) - 1)
        lo, hi = min(lo, lo_r), max(hi, hi_r)
    elif "RescaleSlope" not in ds and "ModalityLUTSequence" not in ds:
        rng = 2**bits_stored - 1
        if ds.get("PixelRepresentation", 0) == 0 and hi <= rng:
            lo, hi = 0.0, float(rng)
    pixels = ((out - lo) / max(hi - lo, 1e-12)).astype(np.float32)
    if photometric == "MONOCHROME1":
        pixels = 1.0 - pixels
    spacing, spacing_source = _dicom_spacing(ds)
    side = None
    for key in ("ImageLaterality", "Laterality"):
        value = str(ds.get(key, "") or "").strip().upper()
        if value in ("L", "R"):
            side = "left" if value == "L" else "right"
            break
    meta = {
        "format": "dicom",
        "bit_depth": bits_stored,
        "photometric": photometric,
        "original_shape": (rows, cols),
        "transfer_syntax": str(tsuid) if tsuid else None,
        "spacing_source": spacing_source,
        "modality": str(ds.get("Modality", "")),
    }
    return Radiograph(pixels, spacing, side, meta)


def _padding(ds: Any, arr: np.ndarray) -> np.ndarray | None:
    """The pixels that Pixel Padding Value (and Range Limit) mark as padding, or None.

    PS3.3 C.7.5.1.1.2: stored values from the padding value to the range limit
    (or equal to the value alone) lie outside the image's exposed field. None
    when the data set declares no padding, or when it would cover every pixel
    or none.
    """
    value = ds.get("PixelPaddingValue")
    if value is None or isinstance(value, (list, tuple)):
        return None
    limit = ds.get("PixelPaddingRangeLimit", value)
    try:
        ends = [int(value), int(limit)]
    except (TypeError, ValueError):
        return None
    if ds.get("PixelRepresentation", 0) == 1:
        # (an "US or SS" value read as unsigned: the signed value it stands for)
        bits = int(ds.get("BitsAllocated", arr.dtype.itemsize * 8) or 16)
        ends = [e - 2**bits if e >= 2 ** (bits - 1) else e for e in ends]
    lo, hi = sorted(ends)
    padded = (arr >= lo) & (arr <= hi)
    return padded if padded.any() and not padded.all() else None


def _dicom_spacing(ds: Any) -> tuple[float | None, str | None]:
    """PixelSpacing, else ImagerPixelSpacing / magnification; mm, or None."""

    def pair(key: str) -> tuple[float, float] | None:
        value = ds.get(key)
        if value is None:
            return None
        try:
            r, c = float(value[0]), float(value[1])
        except (TypeError, ValueError, IndexError):
            return None
        if not (r > 0 and c > 0 and math.isfinite(r) and math.isfinite(c)):
            return None
        return r, c

    ps = pair("PixelSpacing")
    if ps is not None:
        _warn_anisotropic(ps)
        return (ps[0] + ps[1]) / 2, "PixelSpacing"
    ips = pair("ImagerPixelSpacing")
    if ips is not None:
        _warn_anisotropic(ips)
        mag = ds.get("EstimatedRadiographicMagnificationFactor")
        try:
            mag_f = float(mag) if mag is not None else 1.0
        except (TypeError, ValueError):
            mag_f = 1.0
        if not (mag_f > 0 and math.isfinite(mag_f)):
            mag_f = 1.0
        source = "ImagerPixelSpacing" + ("/magnification" if mag_f != 1.0 else "")
        return (ips[0] + ips[1]) / 2 / mag_f, source
    return None, None


def _warn_anisotropic(pair: tuple[float, float]) -> None:
    if abs(pair[0] - pair[1]) > 1e-3 * max(pair):
        warnings.warn(
            f"pixels are not square ({pair[0]} x {pair[1]} mm); their mean is used",
            XrayJointsWarning,
            stacklevel=4,
        )


# --------------------------------------------------------------------------- spacing table
def read_csv_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a user's CSV table (image keys as text), or raise one clear :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError("no such file", code="missing-file", path=str(p))
    try:
        return pd.read_csv(p, dtype={"image": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"not a readable CSV table ({_short(exc)})", path=str(p)) from None


def read_spacing_table(path: str | os.PathLike[str]) -> dict[str, float]:
    """Read ``spacing.csv`` (``image, spacing_mm``) into a dict keyed by image.

    Keys are kept as written and also by file name, so a lookup by either
    matches (see :func:`spacing_for`).

    Raises
    ------
    InputError
        If the file is missing, lacks the columns, or a spacing is not positive.
    """
    p = Path(path)
    df = read_csv_table(p)
    for col in ("image", "spacing_mm"):
        if col not in df.columns:
            raise InputError(f"missing column {col!r} (need image, spacing_mm)", path=str(p))
    values = pd.to_numeric(df["spacing_mm"], errors="coerce")
    bad = ~(values > 0) | ~np.isfinite(values)
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise InputError(
            f"line {i + 2}, column 'spacing_mm': must be a positive number, "
            f"got {df['spacing_mm'].iloc[i]!r}",
            path=str(p),
        )
    return {str(k).replace("\\", "/"): float(v) for k, v in zip(df["image"], values, strict=True)}


def spacing_for(table: dict[str, float], key: str) -> float | None:
    """Spacing of image `key` from a spacing table: by key, then by file name."""
    if key in table:
        return table[key]
    name = key.rsplit("/", 1)[-1]
    if name in table:
        return table[name]
    stem = name.rsplit(".", 1)[0]
    for k, v in table.items():
        if k.rsplit("/", 1)[-1].rsplit(".", 1)[0] == stem:
            return v
    return None
