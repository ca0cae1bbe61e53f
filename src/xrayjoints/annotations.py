"""Landmark tables in and out: SCHEMA CSV, LabelMe JSON, COCO keypoints, CVAT XML.

Every reader returns a SCHEMA landmarks table (``image, side, finger,
landmark, x, y``) in SCHEMA coordinates: pixels, origin at the *centre* of
the top-left pixel. LabelMe, COCO and CVAT put the origin at the top-left
*corner* of the image, so their coordinates are shifted by half a pixel on
the way in (and back on the way out).

Label names are mapped to (finger, landmark) by :func:`parse_label`, which
knows the common spellings (``index_PIP``, ``Index PIP``, ``pip-index``,
``forefinger2``, ``thumb3``, ...); a user mapping (``--map NAMES.json``)
comes first. Names that map to nothing are counted and reported in one
warning, never dropped silently.
"""

from __future__ import annotations

import json
import os
import re
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from .anatomy import FINGER_LANDMARKS, FINGERS, LANDMARKS, canonical_finger, canonical_landmark
from .errors import InputError, UnknownNameError

__all__ = [
    "Annotations",
    "export_labelme",
    "parse_label",
    "read_annotations",
    "read_mapping",
]

LANDMARK_TABLE_COLUMNS = ["image", "side", "finger", "landmark", "x", "y"]

# numbered keypoints of hand-pose conventions (OpenPose / COCO-WholeBody / Label Studio
# hand templates): 1 = the joint at the digit's base ... 4 = the tip
_NUMBERED = {
    "thumb": {1: "CMC", 2: "MCP", 3: "IP", 4: "TIP"},
    "finger": {1: "MCP", 2: "PIP", 3: "DIP", 4: "TIP"},
}
_FINGER_WORDS = {
    "thumb": "thumb",
    "pollex": "thumb",
    "index": "index",
    "forefinger": "index",
    "fore": "index",
    "pointer": "index",
    "grooming": "index",
    "middle": "middle",
    "ring": "ring",
    "little": "little",
    "pinky": "little",
    "pinkie": "little",
    "small": "little",
}
_LANDMARK_WORDS = {
    "cmc": "CMC",
    "mcp": "MCP",
    "pip": "PIP",
    "dip": "DIP",
    "ip": "IP",
    "tip": "TIP",
    "fingertip": "TIP",
    "tuft": "TUFT",
    "bonetip": "TUFT",
    "bone_tip": "TUFT",
}


@dataclass
class Annotations:
    """What a reader found.

    Attributes
    ----------
    landmarks : pandas.DataFrame
        SCHEMA landmarks table.
    unknown : collections.Counter
        Label names that map to no landmark, with their counts.
    sizes : dict
        Image size (width, height) recorded by the file, per image key.
    """

    landmarks: pd.DataFrame
    unknown: Counter = field(default_factory=Counter)
    sizes: dict[str, tuple[int, int]] = field(default_factory=dict)

    def warning(self) -> str | None:
        """The one warning about unknown names, or None."""
        if not self.unknown:
            return None
        names = ", ".join(f"{k!r} ({v})" for k, v in self.unknown.most_common(8))
        more = "" if len(self.unknown) <= 8 else f" and {len(self.unknown) - 8} more"
        return (
            f"{sum(self.unknown.values())} points with {len(self.unknown)} label names that are "
            f"not finger landmarks were left out: {names}{more}; map them with --map"
        )


def read_mapping(path: str | os.PathLike[str]) -> dict[str, tuple[str, str]]:
    """Read ``NAMES.json``: ``{"label": "finger_LANDMARK" or ["finger", "LANDMARK"]}``."""
    p = Path(path)
    try:
        raw = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise InputError(f"cannot read the name mapping ({exc})", path=str(p)) from None
    if not isinstance(raw, dict):
        raise InputError("the name mapping must be a JSON object", path=str(p))
    out = {}
    for label, target in raw.items():
        if isinstance(target, str):
            parsed = parse_label(target)
        elif isinstance(target, list | tuple) and len(target) == 2:
            parsed = _checked(*target)
        else:
            parsed = None
        if parsed is None:
            raise InputError(
                f"mapping of {label!r}: {target!r} is not a finger landmark", path=str(p)
            )
        out[str(label)] = parsed
    return out


def _checked(finger: object, landmark: object) -> tuple[str, str] | None:
    try:
        f, lm = canonical_finger(finger), canonical_landmark(landmark)
    except UnknownNameError:
        return None
    if lm not in FINGER_LANDMARKS[f]:
        return None
    return f, lm


def parse_label(
    label: str, mapping: dict[str, tuple[str, str]] | None = None
) -> tuple[str, str] | None:
    """(finger, landmark) of an annotation label, or None.

    Examples
    --------
    >>> parse_label("index_PIP"), parse_label("Ring DIP"), parse_label("thumb3")
    (('index', 'PIP'), ('ring', 'DIP'), ('thumb', 'IP'))
    >>> parse_label("forefinger4"), parse_label("pip_little"), parse_label("wrist")
    (('index', 'TIP'), ('little', 'PIP'), None)
    """
    if mapping and label in mapping:
        return mapping[label]
    text = str(label).strip().lower()
    m = re.fullmatch(r"([a-z]+)[ _\-]?([1-4])", text)
    if m and m.group(1) in _FINGER_WORDS:
        finger = _FINGER_WORDS[m.group(1)]
        table = _NUMBERED["thumb" if finger == "thumb" else "finger"]
        return finger, table[int(m.group(2))]
    parts = [p for p in re.split(r"[ _\-./]+", text) if p]
    finger = next((_FINGER_WORDS[p] for p in parts if p in _FINGER_WORDS), None)
    if finger is None:
        finger = next((canonical_finger(p) for p in parts if p in {"1", "2", "3", "4", "5"}), None)
    landmark = next((_LANDMARK_WORDS[p] for p in parts if p in _LANDMARK_WORDS), None)
    if finger is None or landmark is None:
        return None
    return _checked(finger, landmark)


def _key_from(image_name: str) -> str:
    return str(image_name).replace("\\", "/").rsplit("/", 1)[-1]


def _table(rows: list[dict[str, object]]) -> pd.DataFrame:
    df = pd.DataFrame(rows, columns=LANDMARK_TABLE_COLUMNS)
    df = df.drop_duplicates(["image", "finger", "landmark"], keep="last")
    return df.reset_index(drop=True)


def read_annotations(
    source: str | os.PathLike[str],
    *,
    mapping: dict[str, tuple[str, str]] | None = None,
    tips_are_tuft: bool = False,
) -> Annotations:
    """Read landmarks from a table, a LabelMe folder, a COCO file or a CVAT XML.

    Parameters
    ----------
    source : path-like
        ``*.csv`` (SCHEMA), a folder of LabelMe ``*.json`` (or a measure
        output folder holding ``landmarks.csv``), ``*.json`` (COCO keypoints,
        or one LabelMe file), ``*.xml`` (CVAT for images).
    mapping : dict, optional
        Label name -> (finger, landmark), tried before the built-in names.
    tips_are_tuft : bool
        The annotators' fingertip points are bone tips: read TIP as TUFT.

    Returns
    -------
    Annotations

    Raises
    ------
    InputError
        If the source is missing or not in one of these formats.
    """
    p = Path(source)
    if not p.exists():
        raise InputError("no such file or folder", code="missing-file", path=str(p))
    try:
        if p.is_dir():
            if (p / "landmarks.csv").is_file():
                ann = _read_csv(p / "landmarks.csv", mapping)
            else:
                ann = _read_labelme_folder(p, mapping)
        elif p.suffix.lower() == ".csv":
            ann = _read_csv(p, mapping)
        elif p.suffix.lower() == ".json":
            data = json.loads(p.read_text(encoding="utf-8"))
            if isinstance(data, dict) and "shapes" in data:
                ann = _read_labelme_files([p], mapping)
            elif isinstance(data, dict) and "annotations" in data and "categories" in data:
                ann = _read_coco(data, mapping)
            else:
                raise InputError("a JSON file that is neither COCO keypoints nor LabelMe")
        elif p.suffix.lower() == ".xml":
            ann = _read_cvat(p, mapping)
        else:
            raise InputError(
                "not a landmarks source (CSV, LabelMe folder or JSON, COCO JSON, CVAT XML)"
            )
    except InputError as exc:
        raise exc.with_path(str(p)) if not exc.path else exc from None
    except (ValueError, KeyError, TypeError, ET.ParseError, UnicodeDecodeError) as exc:
        raise InputError(
            f"cannot read annotations ({type(exc).__name__}: {exc})", path=str(p)
        ) from None
    if tips_are_tuft:
        lm = ann.landmarks
        ann.landmarks = lm.assign(landmark=lm.landmark.replace({"TIP": "TUFT"}))
    return ann


def _corner_point(key: str, parsed: tuple[str, str], x: float, y: float) -> dict[str, object]:
    """A landmarks row from a point of a tool whose origin is the image's top-left corner."""
    return {
        "image": key,
        "side": "",
        "finger": parsed[0],
        "landmark": parsed[1],
        "x": float(x) - 0.5,
        "y": float(y) - 0.5,
    }


def _read_csv(path: Path, mapping: dict[str, tuple[str, str]] | None) -> Annotations:
    from .io import read_csv_table

    df = read_csv_table(path)
    missing = [c for c in ("image", "finger", "landmark", "x", "y") if c not in df.columns]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)} for a landmarks table")
    unknown: Counter = Counter()
    rows = []
    for idx, r in df.iterrows():
        parsed = None
        if mapping:
            parsed = mapping.get(f"{r['finger']}_{r['landmark']}") or mapping.get(
                str(r["landmark"])
            )
        if parsed is None:
            parsed = _checked(r["finger"], r["landmark"])
        if parsed is None:
            unknown[f"{r['finger']}/{r['landmark']}"] += 1
            continue
        x, y = pd.to_numeric(r["x"], errors="coerce"), pd.to_numeric(r["y"], errors="coerce")
        if not (np.isfinite(x) and np.isfinite(y)):
            raise InputError(
                f"line {int(idx) + 2}: x, y must be numbers, got {r['x']!r}, {r['y']!r}"
            )
        side = r.get("side", "")
        rows.append(
            {
                "image": str(r["image"]),
                "side": "" if pd.isna(side) else side,
                "finger": parsed[0],
                "landmark": parsed[1],
                "x": float(x),
                "y": float(y),
            }
        )
    return Annotations(_table(rows), unknown)


def _read_labelme_folder(folder: Path, mapping: dict[str, tuple[str, str]] | None) -> Annotations:
    files = sorted(folder.rglob("*.json"))
    if not files:
        raise InputError("a folder without landmarks.csv or LabelMe *.json files")
    return _read_labelme_files(files, mapping, root=folder)


def _read_labelme_files(
    files: list[Path], mapping: dict[str, tuple[str, str]] | None, root: Path | None = None
) -> Annotations:
    rows, unknown, sizes = [], Counter(), {}
    for f in files:
        data = json.loads(f.read_text(encoding="utf-8"))
        if "shapes" not in data:
            continue
        image_path = data.get("imagePath") or f.with_suffix(".png").name
        if root is not None:
            rel = f.parent.relative_to(root).as_posix()
            key = _key_from(image_path) if rel == "." else f"{rel}/{_key_from(image_path)}"
        else:
            key = _key_from(image_path)
        if data.get("imageWidth") and data.get("imageHeight"):
            sizes[key] = (int(data["imageWidth"]), int(data["imageHeight"]))
        for shape in data["shapes"]:
            if shape.get("shape_type", "point") != "point" or not shape.get("points"):
                continue
            parsed = parse_label(shape.get("label", ""), mapping)
            if parsed is None:
                unknown[str(shape.get("label", ""))] += 1
                continue
            x, y = shape["points"][0]
            rows.append(_corner_point(key, parsed, x, y))
    return Annotations(_table(rows), unknown, sizes)


def _read_coco(data: dict, mapping: dict[str, tuple[str, str]] | None) -> Annotations:
    images = {im["id"]: im for im in data.get("images", [])}
    cats = {c["id"]: c for c in data["categories"]}
    rows, unknown, sizes = [], Counter(), {}
    for im in images.values():
        if im.get("width") and im.get("height"):
            sizes[_key_from(im["file_name"])] = (int(im["width"]), int(im["height"]))
    for ann in data["annotations"]:
        im = images.get(ann.get("image_id"))
        if im is None:
            raise InputError(f"annotation {ann.get('id')} refers to an unknown image")
        names = cats[ann["category_id"]].get("keypoints", [])
        kp = ann.get("keypoints") or []
        if len(kp) != 3 * len(names):
            raise InputError(
                f"annotation {ann.get('id')}: {len(kp)} keypoint values for {len(names)} names"
            )
        key = _key_from(im["file_name"])
        for name, (x, y, v) in zip(names, np.reshape(kp, (-1, 3)), strict=True):
            if v == 0:
                continue  # not labelled
            parsed = parse_label(name, mapping)
            if parsed is None:
                unknown[name] += 1
                continue
            rows.append(_corner_point(key, parsed, x, y))
    return Annotations(_table(rows), unknown, sizes)


def _read_cvat(path: Path, mapping: dict[str, tuple[str, str]] | None) -> Annotations:
    root = ET.parse(path).getroot()
    rows, unknown, sizes = [], Counter(), {}
    for im in root.iter("image"):
        key = _key_from(im.get("name", ""))
        if im.get("width") and im.get("height"):
            sizes[key] = (int(float(im.get("width"))), int(float(im.get("height"))))
        for pts in im.iter("points"):
            label = pts.get("label", "")
            parsed = parse_label(label, mapping)
            if parsed is None:
                unknown[label] += 1
                continue
            first = pts.get("points", "").split(";")[0]
            x, y = (float(v) for v in first.split(","))
            rows.append(_corner_point(key, parsed, x, y))
    return Annotations(_table(rows), unknown, sizes)


def rescale_to_images(ann: Annotations, actual: dict[str, tuple[int, int]]) -> list[str]:
    """Rescale coordinates where the annotation's recorded size differs from the image's.

    Parameters
    ----------
    ann : Annotations
        Changed in place.
    actual : dict
        (width, height) of the images on disk, per key.

    Returns
    -------
    list of str
        The keys that were rescaled.
    """
    done = []
    lm = ann.landmarks
    for key, (w0, h0) in ann.sizes.items():
        if key not in actual:
            continue
        w1, h1 = actual[key]
        if (w0, h0) == (w1, h1) or w0 <= 0 or h0 <= 0:
            continue
        sel = lm.image == key
        # corner-origin coordinates scale; convert, scale, convert back
        lm.loc[sel, "x"] = (lm.loc[sel, "x"] + 0.5) * (w1 / w0) - 0.5
        lm.loc[sel, "y"] = (lm.loc[sel, "y"] + 0.5) * (h1 / h0) - 0.5
        done.append(key)
    return done


def export_labelme(
    landmarks: pd.DataFrame,
    images: dict[str, Path],
    outdir: str | os.PathLike[str],
) -> list[Path]:
    """Write one LabelMe JSON per image, a point shape per landmark.

    Parameters
    ----------
    landmarks : pandas.DataFrame
        SCHEMA landmarks table.
    images : dict of str to Path
        Image key -> file on disk (for the relative ``imagePath`` and size).
    outdir : path-like
        Where the JSON files go (sub-folders of the keys kept).

    Returns
    -------
    list of Path
        The files written.
    """
    from PIL import Image

    from .batch import atomic_write_text

    out = Path(outdir)
    written = []
    order = {f: i for i, f in enumerate(FINGERS)}
    for key, g in landmarks.groupby("image", sort=True):
        key = str(key)
        if key not in images:
            raise InputError(f"no image file for {key!r} in the images folder")
        img_path = Path(images[key])
        with Image.open(img_path) as im:
            width, height = im.size
        target = out / (key.rsplit(".", 1)[0] + ".json")
        target.parent.mkdir(parents=True, exist_ok=True)
        g = g.assign(_f=g.finger.map(order), _l=g.landmark.map(LANDMARKS.index))
        shapes = [
            {
                "label": f"{r.finger}_{r.landmark}",
                "points": [[float(r.x) + 0.5, float(r.y) + 0.5]],
                "group_id": None,
                "description": "",
                "shape_type": "point",
                "flags": {},
            }
            for r in g.sort_values(["_f", "_l"]).itertuples()
        ]
        doc = {
            "version": "5.4.1",
            "flags": {},
            "shapes": shapes,
            "imagePath": os.path.relpath(img_path.resolve(), target.parent.resolve()),
            "imageData": None,
            "imageHeight": height,
            "imageWidth": width,
        }
        atomic_write_text(json.dumps(doc, indent=2) + "\n", target)
        written.append(target)
    return written
