"""Phantom hand radiographs with known ground truth.

A phantom is drawn in millimetres in a hand frame (u to the thumb side of a
left hand, v from the wrist towards the fingertips), posed, projected onto a
pixel grid and "exposed": the attenuation of soft tissue and bone is
integrated along the beam as chord lengths through tubes of elliptic cross
section (Beer-Lambert), then scatter, quantum noise, exposure, gamma, a
background gradient, film mottle (blotches a few mm across, strongest in the
``hard`` preset), collimation borders and lead side markers are added.

Bone lengths are drawn per person from the adult means and SDs of
:data:`xrayjoints.anatomy.BONE_LENGTHS_MM`, correlated through a common size
factor; the ``hard`` preset draws children (smaller hands with growth plates,
the thin dark physis lines a gap detector must not take for joints).

Everything here is pure (arrays and dataclasses); :func:`write_phantoms`
writes the files.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import pandas as pd

from . import __version__
from .anatomy import BONE_LENGTHS_MM, DIGIT_WIDTH_MM, FINGERS, PULP_MM

__all__ = ["FORMATS", "PRESETS", "Phantom", "make_phantom", "truth_lengths", "write_phantoms"]

PRESETS = ("easy", "realistic", "hard")
FORMATS = ("png16", "png8", "tiff16", "jpg", "dicom", "dicom-mono1")

#: Largest amplitude (SD, in grey levels 0..1) of the film mottle of each preset.
_MOTTLE = {"easy": 0.0, "realistic": 0.015, "hard": 0.03}

# attenuation coefficients per mm of path (relative units)
_MU_SOFT = 0.032
_MU_CORTEX = 0.11
_MU_MEDULLA = 0.035


@dataclass
class Phantom:
    """One phantom radiograph and its truth.

    Attributes
    ----------
    pixels : ndarray of float32, shape (M, N)
        Bone-bright intensities in 0..1.
    spacing_mm : float
        Pixel size in mm.
    side : str
        ``left`` or ``right``.
    landmarks : pandas.DataFrame
        ``finger, landmark, x, y`` (pixels) of every landmark inside the image.
    meta : dict
        Drawing parameters (age group, rotation, growth plates, ...).
    """

    pixels: npt.NDArray[np.float32]
    spacing_mm: float
    side: str
    landmarks: pd.DataFrame
    meta: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Bone:
    p0: np.ndarray  # proximal end, mm (hand frame)
    p1: np.ndarray  # distal end
    r_shaft: float
    r_base: float
    r_head: float
    distal: bool = False
    physis: tuple[float, ...] = ()  # distances from p0 (mm) of growth-plate lines


def _rot(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


def _unit(angle_deg: float) -> np.ndarray:
    """Direction at `angle_deg` from +v (towards the fingers), positive towards +u."""
    a = math.radians(angle_deg)
    return np.array([math.sin(a), math.cos(a)])


def _preset(preset: str, rng: np.random.Generator) -> dict[str, Any]:
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {preset!r}")
    child = preset == "hard" and rng.random() < 0.7
    return {
        "child": child,
        "scale": float(rng.uniform(0.62, 0.85) if child else rng.normal(1.0, 0.06)),
        "rotation": float(
            {"easy": 0.0, "realistic": rng.uniform(-15, 15), "hard": rng.uniform(-28, 28)}[preset]
        ),
        "spread": float(
            {"easy": 1.0, "realistic": rng.uniform(0.6, 1.5), "hard": rng.uniform(0.6, 1.7)}[preset]
        ),
        "flex": {"easy": 1.0, "realistic": 2.5, "hard": 4.0}[preset],
        "noise": float(
            {
                "easy": 0.004,
                "realistic": rng.uniform(0.006, 0.015),
                "hard": rng.uniform(0.012, 0.03),
            }[preset]
        ),
        "contrast": float(
            {"easy": 1.0, "realistic": rng.uniform(0.7, 1.1), "hard": rng.uniform(0.35, 0.8)}[
                preset
            ]
        ),
        "gamma": float(rng.uniform(0.8, 1.25) if preset != "easy" else 1.0),
        "scatter": float(
            {"easy": 0.05, "realistic": rng.uniform(0.1, 0.25), "hard": rng.uniform(0.2, 0.45)}[
                preset
            ]
        ),
        "gradient": float(
            {"easy": 0.0, "realistic": rng.uniform(0, 0.1), "hard": rng.uniform(0.05, 0.2)}[preset]
        ),
        "border": preset != "easy" and rng.random() < (0.5 if preset == "realistic" else 0.8),
        "marker": preset != "easy" and rng.random() < (0.7 if preset == "realistic" else 0.9),
        "cut_finger": preset == "hard" and rng.random() < 0.25,
        "spacing": float(rng.uniform(0.08, 0.2)) if preset != "easy" else 0.14,
    }


def _draw_anatomy(
    rng: np.random.Generator, p: dict[str, Any]
) -> tuple[dict[str, list[_Bone]], dict[str, dict[str, np.ndarray]], dict[str, float]]:
    """Bones and truth landmarks of a left hand, in mm, hand frame."""
    k = p["scale"]
    z_person = rng.normal(0, 1)  # common size factor: lengths correlate within a person
    bones: dict[str, list[_Bone]] = {}
    marks: dict[str, dict[str, np.ndarray]] = {}
    widths: dict[str, float] = {}
    # base of each metacarpal (CMC) and the ray's direction (degrees from +v, + towards thumb)
    cmc = {
        "thumb": (np.array([21.0, 14.0]), 38.0),
        "index": (np.array([12.0, 33.0]), 7.0),
        "middle": (np.array([2.0, 33.0]), 0.0),
        "ring": (np.array([-8.0, 30.0]), -6.0),
        "little": (np.array([-17.0, 26.0]), -13.0),
    }
    spread_at_mcp = {"thumb": 6.0, "index": 5.0, "middle": 0.0, "ring": -5.0, "little": -10.0}
    for finger in FINGERS:
        table = BONE_LENGTHS_MM[finger]
        names = ["MC", "P1", "P3"] if finger == "thumb" else ["MC", "P1", "P2", "P3"]
        lengths = {
            n: k * (table[n][0] + table[n][1] * (0.7 * z_person + 0.7 * rng.normal(0, 1)))
            for n in names
        }
        width = k * rng.normal(*DIGIT_WIDTH_MM[finger])
        widths[finger] = width
        base, angle = cmc[finger]
        base = base * k
        angle = angle * (0.8 + 0.2 * p["spread"])
        joints = ["CMC", "MCP", "IP"] if finger == "thumb" else ["CMC", "MCP", "PIP", "DIP"]
        gaps = {j: k * rng.uniform(1.2, 1.9) for j in joints}
        gaps["MCP"] = k * rng.uniform(1.4, 2.0)
        pos = base.copy()
        marks[finger] = {"CMC": pos.copy()}
        fb: list[_Bone] = []
        direction = _unit(angle)
        bone_r = 0.22 * width
        for i, n in enumerate(names):
            if i > 0:  # a joint: gap and a change of direction
                joint = joints[i]
                extra = spread_at_mcp[finger] * (p["spread"] - 0.6) if joint == "MCP" else 0.0
                angle = angle + extra + rng.normal(0, p["flex"])
                mid = pos + direction * gaps[joint] / 2
                marks[finger][joint] = mid
                direction = _unit(angle)
                pos = mid + direction * gaps[joint] / 2
            start = pos.copy()
            end = start + direction * lengths[n]
            child = p["child"]
            physis: tuple[float, ...] = ()
            if n == "MC":
                r = bone_r * 0.95
                bone = _Bone(start, end, r, r * 1.35, r * 1.45)
                if child and finger != "thumb":
                    physis = (lengths[n] - k * rng.uniform(2.5, 4.5),)
                elif child:
                    physis = (k * rng.uniform(2.0, 3.5),)
            elif n == "P3":
                r = bone_r * 0.8
                bone = _Bone(start, end, r, r * 1.35, r * 0.75, distal=True)
                if child:
                    physis = (k * rng.uniform(1.8, 3.0),)
            else:
                r = bone_r * (0.95 if n == "P1" else 0.85)
                bone = _Bone(start, end, r, r * 1.35, r * 1.2)
                if child:
                    physis = (k * rng.uniform(2.0, 4.0),)
            bone.physis = physis
            fb.append(bone)
            pos = end
        marks[finger]["TUFT"] = pos.copy()
        pulp = k * max(rng.normal(*PULP_MM), 2.5)
        marks[finger]["TIP"] = pos + direction * pulp
        bones[finger] = fb
    return bones, marks, widths


# --------------------------------------------------------------------------- rendering
def _segment_frame(
    shape: tuple[int, int], a: np.ndarray, b: np.ndarray, pad: float
) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray, float] | None:
    """Per-pixel coordinates along (t) and across (d) the segment a->b, in pixels."""
    lo = np.floor(np.minimum(a, b) - pad).astype(int)
    hi = np.ceil(np.maximum(a, b) + pad).astype(int) + 1
    c0, r0 = max(lo[0], 0), max(lo[1], 0)
    c1, r1 = min(hi[0], shape[1]), min(hi[1], shape[0])
    if c0 >= c1 or r0 >= r1:
        return None
    yy, xx = np.mgrid[r0:r1, c0:c1].astype(np.float32)
    axis = b - a
    length = float(np.hypot(*axis))
    u = axis / max(length, 1e-9)
    dx, dy = xx - a[0], yy - a[1]
    t = dx * u[0] + dy * u[1]
    d = np.abs(-dx * u[1] + dy * u[0])
    return (slice(r0, r1), slice(c0, c1)), t, d, length


def _chord(r: np.ndarray, d: np.ndarray) -> np.ndarray:
    return 2.0 * np.sqrt(np.clip(r * r - d * d, 0.0, None))


def _render_bone(att: np.ndarray, bone: _Bone, to_px: Any, s: float) -> None:
    a, b = to_px(bone.p0), to_px(bone.p1)
    pad = bone.r_base / s * 1.5 + 2
    frame = _segment_frame(att.shape, a, b, pad)
    if frame is None:
        return
    sl, t, d, length = frame
    t_mm, d_mm, length_mm = t * s, d * s, length * s
    tn = np.clip(t_mm / max(length_mm, 1e-6), 0, 1)
    if bone.distal:
        r = bone.r_shaft * (1 - 0.45 * tn) + (bone.r_base - bone.r_shaft) * np.exp(
            -t_mm / (0.18 * length_mm)
        )
        r = r + 0.35 * bone.r_shaft * np.exp(-(((length_mm - t_mm) / (0.12 * length_mm)) ** 2))
    else:
        r = (
            bone.r_shaft
            + (bone.r_base - bone.r_shaft) * np.exp(-t_mm / (0.14 * length_mm))
            + (bone.r_head - bone.r_shaft) * np.exp(-(length_mm - t_mm) / (0.12 * length_mm))
        )
    # rounded ends: the radius falls to zero over the last `e` mm at each end
    e = min(1.2, 0.2 * length_mm)
    over = np.maximum(np.maximum(e - t_mm, t_mm - (length_mm - e)), 0) / e
    r = r * np.sqrt(np.clip(1 - over**2, 0, 1))
    inside = (t_mm >= 0) & (t_mm <= length_mm)
    r = np.where(inside, r, 0)
    ri = 0.55 * r
    bone_att = _MU_CORTEX * (_chord(r, d_mm) - _chord(ri, d_mm)) + _MU_MEDULLA * _chord(ri, d_mm)
    for tp in bone.physis:  # growth plate: a thin radiolucent line across the bone
        bone_att = bone_att * (1 - 0.75 * np.exp(-(((t_mm - tp) / 0.35) ** 2)))
    att[sl] += bone_att.astype(np.float32)


def _render_tube(
    soft: np.ndarray, a_mm: np.ndarray, b_mm: np.ndarray, ra: float, rb: float, to_px: Any, s: float
) -> None:
    """A soft-tissue capsule with radius ra at a and rb at b (rounded ends)."""
    a, b = to_px(a_mm), to_px(b_mm)
    frame = _segment_frame(soft.shape, a, b, max(ra, rb) / s + 2)
    if frame is None:
        return
    sl, t, d, length = frame
    tc = np.clip(t, 0, length)
    dist = np.hypot(t - tc, d) * s
    r = ra + (rb - ra) * (tc / max(length, 1e-6))
    thick = 0.8 * _chord(r, dist)
    np.maximum(soft[sl], thick.astype(np.float32), out=soft[sl])


def make_phantom(
    seed: int,
    *,
    preset: str = "realistic",
    side: str | None = None,
    spacing_mm: float | None = None,
) -> Phantom:
    """Draw one phantom radiograph.

    Parameters
    ----------
    seed : int
        Seed of the random generator; the same seed gives the same phantom.
    preset : {"easy", "realistic", "hard"}
        How hard the image is (pose, noise, borders, markers, children).
    side : {"left", "right"}, optional
        Drawn at random when None.
    spacing_mm : float, optional
        Pixel size; drawn from 0.08-0.2 mm when None (easy: 0.14 mm).

    Returns
    -------
    Phantom
    """
    rng = np.random.default_rng(seed)
    p = _preset(preset, rng)
    if side is None:
        side = "left" if rng.random() < 0.5 else "right"
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    s = float(spacing_mm if spacing_mm is not None else p["spacing"])
    bones, marks, widths = _draw_anatomy(rng, p)
    k = p["scale"]

    # pose: rotate the hand frame, mirror for a right hand, map mm -> pixels
    mirror = -1.0 if side == "right" else 1.0
    rot = _rot(p["rotation"])
    pts = np.array([v for f in marks.values() for v in f.values()])
    pts = pts * [mirror, 1]
    pts_r = pts @ rot.T
    margin = 18 * k
    umin, umax = pts_r[:, 0].min() - margin - 10 * k, pts_r[:, 0].max() + margin + 10 * k
    vmax = pts_r[:, 1].max() + margin
    vmin = -45.0 * k  # the forearm leaves through the bottom edge
    if p["cut_finger"]:
        vmax -= rng.uniform(8, 20) * k
    cols = math.ceil((umax - umin) / s)
    rows = math.ceil((vmax - vmin) / s)

    def to_px(q: np.ndarray) -> np.ndarray:
        q = (np.asarray(q, dtype=float) * [mirror, 1]) @ rot.T
        return np.array([(q[0] - umin) / s, (vmax - q[1]) / s])

    shape = (rows, cols)
    soft = np.zeros(shape, np.float32)
    att = np.zeros(shape, np.float32)
    # soft tissue of the digits: capsules along the bones to the fingertip
    for finger, m in marks.items():
        w = widths[finger] / 2
        chain = ["MCP", "IP", "TIP"] if finger == "thumb" else ["MCP", "PIP", "DIP", "TIP"]
        radii = [w * 1.05, w * 0.95, w * 0.85, w * 0.8]
        tip_r = radii[len(chain) - 1]
        for i in range(len(chain) - 1):
            a, b = m[chain[i]], m[chain[i + 1]]
            if chain[i + 1] == "TIP":  # the cap's far point is the skin on the axis
                b = b - (b - a) / np.linalg.norm(b - a) * tip_r
            _render_tube(soft, a, b, radii[i], radii[i + 1], to_px, s)
        if finger == "thumb":
            _render_tube(soft, m["CMC"], m["MCP"], w * 1.4, w * 1.1, to_px, s)
    # palm and forearm: a polygon whose thickness rises smoothly from its edge
    palm = [
        marks["index"]["MCP"] + [4 * k, 6 * k],
        marks["middle"]["MCP"] + [0, 8 * k],
        marks["ring"]["MCP"] + [0, 7 * k],
        marks["little"]["MCP"] + [-5 * k, 5 * k],
        marks["little"]["CMC"] + [-14 * k, -5 * k],
        np.array([-33 * k, -60 * k]),
        np.array([30 * k, -60 * k]),
        marks["thumb"]["CMC"] + [8 * k, -6 * k],
        marks["thumb"]["MCP"] + [-3 * k, -4 * k],
    ]
    mask = np.zeros(shape, np.uint8)
    cv2.fillPoly(mask, [np.round(np.array([to_px(q) for q in palm])).astype(np.int32)], 1)
    dist = cv2.distanceTransform(mask, cv2.DIST_L2, 5) * s
    big_r = 11 * k
    palm_t = 2 * np.sqrt(np.clip(2 * big_r * dist - dist**2, 0, None))
    palm_t = np.where(dist > big_r, 2 * big_r, palm_t).astype(np.float32)
    np.maximum(soft, palm_t, out=soft)
    # bones of the digits
    for fb in bones.values():
        for bone in fb:
            _render_bone(att, bone, to_px, s)
    # carpals, radius and ulna
    for u, v, ru, rv in [
        (-14, 14, 6, 5),
        (-4, 12, 6, 5.5),
        (7, 11, 6.5, 5),
        (16, 8, 6, 5),
        (-12, 2, 6, 5),
        (0, 1, 7, 5),
        (12, -2, 7, 5),
        (22, 4, 5, 5),
    ]:
        c = np.array([u, v]) * k
        _render_bone(
            att, _Bone(c - [0, rv * k], c + [0, rv * k], ru * k * 0.8, ru * k, ru * k), to_px, s
        )
    _render_bone(
        att,
        _Bone(np.array([12, -70.0]) * k, np.array([12, -9.0]) * k, 9 * k, 10 * k, 13 * k),
        to_px,
        s,
    )
    _render_bone(
        att,
        _Bone(np.array([-15, -70.0]) * k, np.array([-15, -10.0]) * k, 6 * k, 7 * k, 8 * k),
        to_px,
        s,
    )
    total = soft
    total *= np.float32(_MU_SOFT)
    total += att

    # exposure: Beer-Lambert, scatter, detector response, noise (float32, in place)
    intensity = cv2.exp(-total)
    small = cv2.resize(intensity, None, fx=0.125, fy=0.125, interpolation=cv2.INTER_AREA)
    small = cv2.GaussianBlur(small, (0, 0), 8.0 / (8 * s))
    scatter = cv2.resize(small, (cols, rows), interpolation=cv2.INTER_LINEAR)
    sc = np.float32(p["scatter"])
    img = cv2.addWeighted(intensity, float(-1 / (1 + sc)), scatter, float(-sc / (1 + sc)), 1.0)
    img *= np.float32(1.0 / (1.0 - math.exp(-2.2)))
    np.clip(img, 0, 1, out=img)
    if p["gamma"] != 1.0:
        img = cv2.pow(img, p["gamma"])
    img *= np.float32(p["contrast"])
    g_angle = rng.uniform(0, 2 * math.pi)
    gx = (np.arange(cols, dtype=np.float32) / cols - 0.5) * math.cos(g_angle)
    gy = (np.arange(rows, dtype=np.float32) / rows - 0.5) * math.sin(g_angle)
    img += np.float32(p["gradient"]) * (gy[:, None] + gx[None, :])
    img += np.float32(0.04 * (1 - p["contrast"]) + rng.uniform(0.0, 0.06))
    # film mottle: a blotchy texture a few mm across (the film's grain, uneven development,
    # a scanner's shading); drawn from its own stream, so that a seed's other draws stay
    mottle = _MOTTLE.get(preset, 0.0)
    if mottle > 0:
        m_rng = np.random.default_rng([seed, 1])
        amp = float(m_rng.uniform(0.0, mottle)) * p["contrast"]  # in film density
        small_shape = (max(2, rows // 8), max(2, cols // 8))
        blot = cv2.GaussianBlur(
            m_rng.standard_normal(small_shape, dtype=np.float32), (0, 0), max(0.5, 2.5 / s / 8)
        )
        blot = cv2.resize(blot, (cols, rows), interpolation=cv2.INTER_CUBIC)
        img += np.float32(amp / (float(blot.std()) + 1e-6)) * blot
        p["mottle"] = amp
    noise = rng.standard_normal(shape, dtype=np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 0.6)
    noise *= np.float32(1.6 * p["noise"])
    img += noise * (0.6 + 0.8 * img)
    if p["border"]:  # collimation: an unexposed (bright) frame around a tilted field
        bw = rng.uniform(0.02, 0.07, size=4)
        frame = np.zeros(shape, np.uint8)
        cx, cy = cols / 2, rows / 2
        w_half, h_half = cols * (0.5 - max(bw[0], bw[1])), rows * (0.5 - max(bw[2], bw[3]))
        box = cv2.boxPoints(
            ((cx, cy), (2 * w_half + cols * 0.12, 2 * h_half + rows * 0.1), rng.uniform(-3, 3))
        )
        cv2.fillPoly(frame, [np.round(box).astype(np.int32)], 1)
        level = np.float32(rng.uniform(0.55, 0.85))
        outside = frame == 0
        img[outside] = level + noise[outside]
    if p["marker"]:
        letter = "L" if side == "left" else "R"
        size = max(1.0, 9.0 / s / 22)
        corner = rng.integers(0, 2)
        org = (int(cols * (0.06 if corner == 0 else 0.8)), int(rows * 0.12))
        mark = np.zeros(shape, np.uint8)
        cv2.rectangle(
            mark,
            (org[0] - 6, org[1] - int(30 * size)),
            (org[0] + int(26 * size), org[1] + 8),
            1,
            -1,
        )
        cv2.putText(mark, letter, org, cv2.FONT_HERSHEY_SIMPLEX, size, 2, max(2, int(3 * size)))
        img[mark == 1] = 0.35
        img[mark == 2] = 0.97
    img = np.clip(img, 0, 1, out=img)

    rows_out = []
    for finger, m in marks.items():
        for name, q in m.items():
            x, y = to_px(q)
            if 0 <= x <= cols - 1 and 0 <= y <= rows - 1:
                rows_out.append({"finger": finger, "landmark": name, "x": float(x), "y": float(y)})
    landmarks = pd.DataFrame(rows_out, columns=["finger", "landmark", "x", "y"])
    meta = {k2: v for k2, v in p.items() if k2 != "spacing"}
    meta.update(seed=seed, preset=preset)
    return Phantom(img, s, side, landmarks, meta)


def truth_lengths(landmarks: pd.DataFrame, spacing_mm: float | None) -> pd.DataFrame:
    """SCHEMA ``lengths.csv`` rows from a landmarks table (one image).

    Parameters
    ----------
    landmarks : pandas.DataFrame
        ``image, side, finger, landmark, x, y``.
    spacing_mm : float or None
        Pixel size; None leaves ``length_mm`` empty.

    Returns
    -------
    pandas.DataFrame
        ``image, side, finger, segment, length_px, length_mm, relative``.
    """
    from .stats import lengths_from_landmarks

    return lengths_from_landmarks(landmarks, spacing_mm)


# --------------------------------------------------------------------------- writing
def _quantise(img: np.ndarray, bits: int) -> np.ndarray:
    top = 2**bits - 1
    dtype = np.uint8 if bits <= 8 else np.uint16
    return np.round(img * top).astype(dtype)


def write_image(
    path: str | Path, img: np.ndarray, fmt: str, spacing_mm: float, side: str, uid_seed: int = 0
) -> Path:
    """Write a float 0..1 bone-bright image in `fmt`; return the path with its suffix."""
    path = Path(path)
    if fmt == "png16":
        path = path.with_suffix(".png")
        cv2.imwrite(str(path), _quantise(img, 16))
    elif fmt == "png8":
        path = path.with_suffix(".png")
        cv2.imwrite(str(path), _quantise(img, 8))
    elif fmt == "jpg":
        path = path.with_suffix(".jpg")
        cv2.imwrite(str(path), _quantise(img, 8), [cv2.IMWRITE_JPEG_QUALITY, 92])
    elif fmt == "tiff16":
        import tifffile

        path = path.with_suffix(".tif")
        dpcm = 10.0 / spacing_mm
        tifffile.imwrite(
            path, _quantise(img, 16), resolution=(dpcm, dpcm), resolutionunit="CENTIMETER"
        )
    elif fmt in ("dicom", "dicom-mono1"):
        path = path.with_suffix(".dcm")
        _write_dicom(
            path,
            _quantise(img, 12),
            spacing_mm,
            side,
            mono1=fmt == "dicom-mono1",
            uid_seed=uid_seed,
        )
    else:
        raise ValueError(f"format must be one of {', '.join(FORMATS)} or mixed, got {fmt!r}")
    return path


def _write_dicom(
    path: Path, arr: np.ndarray, spacing_mm: float, side: str, *, mono1: bool, uid_seed: int
) -> None:
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = "1.2.840.10008.5.1.4.1.1.1.1"  # Digital X-Ray, for presentation
    meta.MediaStorageSOPInstanceUID = generate_uid(entropy_srcs=[str(uid_seed), path.name])
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = meta.MediaStorageSOPClassUID
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.Modality = "DX"
    ds.PatientName = "Phantom^Hand"
    ds.PatientID = f"PHANTOM{uid_seed}"
    ds.ImageLaterality = "L" if side == "left" else "R"
    ds.BodyPartExamined = "HAND"
    ds.PixelSpacing = [f"{spacing_mm:.6f}", f"{spacing_mm:.6f}"]
    stored = (4095 - arr) if mono1 else arr
    ds.set_pixel_data(
        stored.astype(np.uint16),
        photometric_interpretation="MONOCHROME1" if mono1 else "MONOCHROME2",
        bits_stored=12,
    )
    ds.save_as(path, enforce_file_format=True)


def write_phantoms(
    outdir: str | Path,
    n: int = 10,
    *,
    seed: int = 0,
    preset: str = "realistic",
    fmt: str = "png16",
) -> pd.DataFrame:
    """Write `n` phantoms with their truth tables into `outdir`.

    Writes ``images/``, ``landmarks.csv``, ``lengths.csv``, ``spacing.csv``
    and ``manifest.json``. Returns the truth landmarks table.
    """
    from .batch import atomic_write_csv, atomic_write_text

    out = Path(outdir)
    (out / "images").mkdir(parents=True, exist_ok=True)
    formats = FORMATS if fmt == "mixed" else (fmt,)
    for f in formats:
        if f not in FORMATS:
            raise ValueError(f"format must be one of {', '.join(FORMATS)} or mixed, got {fmt!r}")
    all_marks, all_lengths, spacings = [], [], []
    for i in range(n):
        ph = make_phantom(seed * 100_003 + i, preset=preset)
        path = write_image(
            out / "images" / f"phantom_{i:04d}",
            ph.pixels,
            formats[i % len(formats)],
            ph.spacing_mm,
            ph.side,
            uid_seed=seed * 100_003 + i,
        )
        key = f"images/{path.name}"
        lm = ph.landmarks.assign(image=key, side=ph.side)[
            ["image", "side", "finger", "landmark", "x", "y"]
        ]
        all_marks.append(lm)
        all_lengths.append(truth_lengths(lm, ph.spacing_mm))
        spacings.append({"image": key, "spacing_mm": ph.spacing_mm})
    landmarks = pd.concat(all_marks, ignore_index=True)
    atomic_write_csv(landmarks, out / "landmarks.csv")
    atomic_write_csv(pd.concat(all_lengths, ignore_index=True), out / "lengths.csv")
    atomic_write_csv(pd.DataFrame(spacings), out / "spacing.csv")
    manifest = {
        "generator": "xrayjoints.synth",
        "version": __version__,
        "seed": seed,
        "preset": preset,
        "format": fmt,
        "n": n,
    }
    atomic_write_text(json.dumps(manifest, indent=2) + "\n", out / "manifest.json")
    return landmarks
