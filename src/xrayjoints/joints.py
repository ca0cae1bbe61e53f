"""Joint landmarks along a digit's axis: profile, gap minima, anatomical priors.

Along the axis the intensity profile (averaged over a band across it, about
half a bone's width) shows each joint space as a sharp dip between two
bright bone ends, on a baseline that falls towards the tip as the soft tissue
thins. A grey-level black top-hat of the profile (closing minus profile)
turns every narrow dip into a peak whatever the baseline; its local maxima
are the candidate joint spaces.

The joints are chosen among the candidates jointly, by the depth of their
dips and by how well the segment lengths they imply fit the relative lengths
of the source paper (J1 ≈ J2 + J3, the proximal phalanx about as long as the
middle and distal together) and the digit's width. Children's growth plates
(a second dip 2-5 mm distal to a joint) are resolved by taking the proximal
dip of such a pair. Proportions no hand has (more than ``IMPOSSIBLE_Z`` prior
SDs off) mean a joint space was not seen: the digit's joints are then not
reported. ``TUFT`` is the proximal-most rise from soft tissue to bone near
the tip, ``TIP`` the rise from background to soft tissue, both refined to the
half level. In :mod:`~xrayjoints.measure` each joint is then moved onto the
bone's midline and to the middle of its gap (:func:`gap_centre`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from itertools import combinations

import numpy as np
import numpy.typing as npt
from scipy import ndimage as ndi

from .anatomy import JOINTS
from .hand import _median, _percentile

__all__ = ["DigitLandmarks", "Profile", "locate_landmarks", "sample_profile"]


@functools.lru_cache(maxsize=1024)
def grid(lo: float, hi: float, n: int) -> np.ndarray:
    """``np.linspace(lo, hi, n)``, read only, kept for the next call with the same arguments.

    The profiles across a digit are sampled on a few grids per digit (they scale with its
    width), hundreds of times an image; ``np.linspace`` costs more than the sampling.
    """
    out = np.linspace(lo, hi, n)
    out.flags.writeable = False
    return out


@functools.lru_cache(maxsize=1024)
def _gauss_weights(kind: str, sigma: float) -> np.ndarray:
    """``gaussian_filter1d``'s correlation weights (order 0, truncated at 4 sigma), cached."""
    del kind  # (in the key only: a float32 sigma gives other weights than its float64 value)
    radius = int(4.0 * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (sigma * sigma) * x**2)
    out = (phi / phi.sum())[::-1]
    out.flags.writeable = False
    return out


def smooth1d(
    values: npt.ArrayLike, sigma: float, axis: int = -1, mode: str = "reflect"
) -> np.ndarray:
    """``scipy.ndimage.gaussian_filter1d(values, sigma, axis, mode=mode)``, to the bit.

    The same correlation with the same weights, which are kept for the next call with the
    same sigma: the profiles of a digit are smoothed with a few sigmas, a hundred times an
    image, and making the weights cost more than the smoothing.
    """
    return ndi.correlate1d(values, _gauss_weights(type(sigma).__name__, sigma), axis, mode=mode)


# Relative segment lengths J̃k (mean, SD) from the source paper's Table 1; the
# SDs are widened for the search, since five hands do not span a population.
_REL_PRIOR: dict[str, tuple[tuple[float, float], ...]] = {
    "thumb": ((0.531, 0.035),),
    "index": ((0.485, 0.035), (0.273, 0.03)),
    "middle": ((0.468, 0.035), (0.298, 0.03)),
    "ring": ((0.459, 0.035), (0.290, 0.03)),
    "little": ((0.457, 0.035), (0.264, 0.03)),
}
# Total length J over the soft-tissue width that hand.py measures (about 10 % above the
# anatomical ratio: the mask is slightly narrower than the digit); wide SD below
_J_OVER_WIDTH = {"thumb": 3.2, "index": 4.9, "middle": 5.4, "ring": 5.5, "little": 5.1}
_LOG_J_SD = 0.3


@dataclass
class Profile:
    """Intensity along a digit's axis.

    Attributes
    ----------
    s : ndarray, shape (N,)
        Arc length from the axis' distal start, pixels.
    values : ndarray, shape (N,)
        Mean intensity across the band.
    points : ndarray, shape (N, 2)
        (row, col) of each sample on the axis.
    """

    s: np.ndarray
    values: np.ndarray
    points: np.ndarray

    def tangent_at(self, s: float) -> np.ndarray:
        """Unit vector along the axis (distal to proximal) at arc length `s`."""
        i = min(max(int(np.searchsorted(self.s, s)), 1), len(self.s) - 1)
        t = self.points[min(i + 1, len(self.s) - 1)] - self.points[max(i - 2, 0)]
        return t / (np.linalg.norm(t) + 1e-12)

    def point_at(self, s: float) -> np.ndarray:
        """(row, col) on the axis at arc length `s` (linear interpolation)."""
        return np.array(
            [np.interp(s, self.s, self.points[:, 0]), np.interp(s, self.s, self.points[:, 1])]
        )


@dataclass
class DigitLandmarks:
    """Where the landmarks of one digit lie along its axis.

    Attributes
    ----------
    positions : dict of str to float
        Arc length of each found landmark (``TIP``, ``TUFT``, ``DIP``, ...).
    confidence : dict of str to float
        0-1 per landmark.
    warnings : list of (code, message)
        Doubts about this digit.
    skin_levels : (float, float) or None
        The profile's level on the ground just beyond the skin and on the soft tissue just
        inside it, as the TIP was found between them.
    """

    positions: dict[str, float] = field(default_factory=dict)
    confidence: dict[str, float] = field(default_factory=dict)
    warnings: list[tuple[str, str]] = field(default_factory=list)
    skin_levels: tuple[float, float] | None = None


def sample_image(
    img: npt.NDArray[np.floating], rows: npt.ArrayLike, cols: npt.ArrayLike
) -> np.ndarray:
    """Bilinear samples of `img` at (rows, cols), the border replicated beyond the image.

    scipy's ``ndimage.map_coordinates(img, [rows, cols], order=1, mode="nearest")``,
    compiled (numba, on first use): the profiles of a measurement take some
    seventy thousand samples in two hundred calls, and scipy's general spline
    code spends about a tenth of the measurement on them. The sums are taken in
    double precision and returned in the image's dtype, as scipy's are (the
    tests check the two agree to the bit on float32 images). Other dtypes go
    to scipy.

    Parameters
    ----------
    img : ndarray, shape (M, N)
    rows, cols : array_like
        Coordinates (any shapes that broadcast together).

    Returns
    -------
    ndarray
        The samples, shaped as `rows`; NaN at a NaN coordinate.

    Examples
    --------
    >>> img = np.array([[0.0, 1.0], [2.0, 3.0]], np.float32)
    >>> sample_image(img, [0.5, -4.0, 1.0], [0.5, 0.0, 9.0]).tolist()
    [1.5, 0.0, 3.0]
    """
    rows, cols = np.broadcast_arrays(np.asarray(rows, float), np.asarray(cols, float))
    if img.ndim != 2 or img.dtype not in (np.float32, np.float64) or min(img.shape) < 1:
        return ndi.map_coordinates(img, [rows, cols], order=1, mode="nearest")
    from . import _compiled  # (numba is imported with it, when first needed)

    out = np.empty(rows.size, img.dtype)
    _compiled.bilinear(img, rows.ravel(), cols.ravel(), out)
    return out.reshape(rows.shape)


def sample_profile(
    pixels: npt.NDArray[np.floating],
    axis: np.ndarray,
    *,
    band: float,
    step: float,
    lines: int = 7,
) -> Profile:
    """Sample the image along a polyline, averaged over a band across it.

    Parameters
    ----------
    pixels : ndarray, shape (M, N)
        Bone-bright image.
    axis : ndarray, shape (K, 2)
        (row, col) polyline.
    band : float
        Half width of the band, pixels.
    step : float
        Sample spacing along the axis, pixels.
    lines : int, optional
        Number of parallel lines averaged across the band.

    Returns
    -------
    Profile

    Examples
    --------
    >>> img = np.zeros((5, 20)); img[:, 10:] = 1.0
    >>> p = sample_profile(img, np.array([[2.0, 0.0], [2.0, 19.0]]), band=1, step=1)
    >>> p.values[[0, 9, 11, 19]].round(2).tolist()
    [0.0, 0.0, 1.0, 1.0]
    """
    seg = np.hypot(*np.diff(axis, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.arange(0.0, arc[-1] + 1e-9, step)
    pts = np.column_stack([np.interp(s, arc, axis[:, 0]), np.interp(s, arc, axis[:, 1])])
    tangent = np.gradient(pts, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-12
    normal = np.column_stack([-tangent[:, 1], tangent[:, 0]])
    offs = grid(-band, band, lines)
    q = pts[None, :, :] + offs[:, None, None] * normal[None, :, :]
    each = sample_image(pixels, q[..., 0], q[..., 1])
    acc = np.zeros(len(s))
    for line in each:  # (line by line, in order: the same sums as one line at a time)
        acc += line
    return Profile(s, acc / lines, pts)


def profile_noise(values: npt.NDArray[np.floating]) -> float:
    """A profile's noise: 1.5 times the median absolute step between neighbouring samples.

    Examples
    --------
    >>> profile_noise(np.array([0.0, 1.0, 0.0, 1.0]))
    1.5
    """
    return 1.5 * _median(np.abs(np.diff(values))) if len(values) > 1 else 0.0


def _half_crossing(
    values: np.ndarray,
    s: np.ndarray,
    i0: int,
    i1: int,
    lo: float,
    hi: float,
    default: float | None = None,
    share: float = 0.5,
) -> float:
    """Arc length where `values` first crosses lo + `share` * (hi - lo) going from i0 to i1.

    Half-way by default. Without a crossing: `default`, else the arc length at `i0`.
    """
    half = lo + share * (hi - lo)
    rng = range(i0, i1) if i1 > i0 else range(i0, i1, -1)
    nxt = 1 if i1 > i0 else -1
    for i in rng:
        a, b = values[i], values[i + nxt]
        if (a - half) * (b - half) <= 0 and a != b:
            f = (half - a) / (b - a)
            return float(s[i] + f * (s[i + nxt] - s[i]))
    return float(s[i0]) if default is None else default


def _parabola_min(values: np.ndarray, s: np.ndarray, i: int) -> float:
    if 0 < i < len(values) - 1:
        a, b, c = values[i - 1], values[i], values[i + 1]
        den = a - 2 * b + c
        if den > 1e-12:
            off = 0.5 * (a - c) / den
            if abs(off) <= 1:
                return float(s[i] + off * (s[1] - s[0]))
    return float(s[i])


#: Where the profile crosses the ground's level with no rise at least this share as steep as the
#: steepest one before the skeleton's tip (the bone's tuft, or the skin itself), the skin is the
#: first such rise further on.
SKIN_STEP = 0.15
#: The profile's start is on something bright beyond the fingertip when its level stands above
#: the ground's (the 10th percentile up to the skeleton's tip) by this share of the profile's
#: range there. On realistic phantom 45017 a lead marker beyond the ring finger's tip was taken
#: for the ground, the pulp lay below the "ground", and the bone's rise was taken for the skin
#: (TUFT 7.1 mm off, in the middle of the distal phalanx; now 0.1 mm).
BRIGHT_BEYOND = 0.2

#: The TUFT lies at least this far (digit widths) inside the skin: on the profile, and on the
#: distal phalanx's own line (:func:`tuft_on_bone_line`), where the skin's edge is often the
#: steeper fall.
TUFT_FROM_SKIN = 0.08
#: ... and past the skin's rise: where the profile's slope has fallen below this share of its
#: steepest at the skin, ...
SKIN_RISE_END = 0.25
#: ... at most this far (digit widths) inside the skin.
SKIN_RISE_REACH = 0.2


#: The rise onto the bone goes on from the TUFT window's start when the profile's slope stays
#: above this share of the steepest rise further in (no pulp plateau between them).
TUFT_RAMP = 0.15


#: A rise from the ground gentler than :data:`SKIN_STEP` of the steepest is still the skin, a
#: faint pulp's, when the ground before it is flat over this many digit widths (its 90th
#: percentile within 3 times the noise of its level: a ramp of the ground rises up to the
#: crossing), the profile stays above the skin's level from there to the steep step, and that
#: step is the bone's: no clear rise follows it within 0.08-0.5 widths (after a ramp of the
#: ground, the steep step is the skin's, and the tuft's rise follows it: RSNA 1707's thumb,
#: turned 30 and 60 degrees, had its TUFT moved from 5.4 to 10-12 % off without this). On hard
#: phantom 63183 the middle finger's pulp rose 0.05 over 0.3 widths against a bone step of 0.1
#: in 0.03: the TIP was put on the bone's tip and the TUFT inside the phalanx, 4.8 and 7.8 mm
#: off, with no warning (now 2.1 and 0.2 mm; the film's ground is clipped to black there, and
#: the pulp's edge with it).
PULP_GROUND = 0.1


#: The TIP is where the profile has risen this share of the way from the ground to the pulp just
#: inside the skin. A fingertip is rounded: the tissue an X-ray crosses thickens from nothing at
#: the skin like the square root of the depth, so the intensity rises steeply at first and then
#: slowly, and its half-way point lies inside the skin: on phantoms of seeds 63000-63199 the
#: TIPs found half-way lay 0.45 mm inside on average (realistic; hard 0.50 mm), a quarter of the
#: way up 0.19 mm (0.28 mm), their median errors 0.67 -> 0.55 mm (0.68 -> 0.58 mm). A tenth of
#: the way goes into the ground's noise (on seeds 65000-65059 it overshoots by 0.12 mm and its
#: median error on the hard ones rises again); on a blurred step, the quarter lies 0.67 of the
#: blur outside the step.
TIP_LEVEL = 0.25


def _tuft_rise(grad: np.ndarray, i_skin: int, a: int, b: int) -> int:
    """Sample of the tuft's rise onto the bone: the steepest in the window `a`..`b`.

    Unless that is the window's start and the start lies on the skin's falling
    edge (the slope falls all the way from the skin's steepest point to it): a
    soft skin edge can fall there more steeply than a gentle rise onto the bone
    further in, and the rise is then the steepest local one inside the window,
    when the profile goes on rising up to it (its slope never below
    :data:`TUFT_RAMP` of that rise's). A plateau or a fall between them says
    the pulp or the bone was reached already: the window's start stays.
    """
    if b <= a:
        return a
    i = a + int(np.argmax(grad[a : b + 1]))
    tail = grad[i_skin : a + 2]
    top = int(np.argmax(tail))
    if i != a or top >= len(tail) - 2 or np.any(np.diff(tail[top:]) > 0):
        return i
    g = grad[a - 1 : b + 2]
    peaks = np.flatnonzero((g[1:-1] >= g[:-2]) & (g[1:-1] >= g[2:]))
    if not len(peaks):
        return i
    j = a + int(peaks[np.argmax(g[1:-1][peaks])])
    return j if float(grad[a : j + 1].min()) > TUFT_RAMP * float(grad[j]) else i


def locate_landmarks(
    profile: Profile,
    finger: str,
    width: float,
    *,
    tip_index: int = 0,
    mcp_distance: float | None = None,
    cut: bool = False,
) -> DigitLandmarks:
    """Find TIP, TUFT and the joints of one digit on its profile.

    Parameters
    ----------
    profile : Profile
        From the distal start (in the background beyond the skin) proximally.
    finger : str
        Canonical finger name.
    width : float
        The digit's soft-tissue width, pixels.
    tip_index : int, optional
        Profile sample nearest the skeleton's tip (the skin is distal to it).
    mcp_distance : float, optional
        The TUFT-to-MCP distance that the hand's other fingers give for this one (pixels):
        the joints are then chosen with it as a prior too (:data:`HAND_LENGTH_SD`).
    cut : bool, optional
        The digit runs off the image: the "skin" found is the image's edge, and the
        distal segment is longer than it looks (:func:`_open_distal`).

    Returns
    -------
    DigitLandmarks
    """
    out = DigitLandmarks()
    s, raw = profile.s, profile.values
    n = len(s)
    ds = float(s[1] - s[0]) if n > 1 else 1.0
    px = lambda frac: max(1, round(frac * width / ds))  # noqa: E731  (width fraction -> samples)
    if n < px(2.0):
        out.warnings.append(("axis-too-short", f"the {finger}'s axis is too short to measure"))
        return out
    v = smooth1d(raw, max(0.5, 0.008 * width / ds))
    grad = np.gradient(smooth1d(raw, max(0.7, 0.02 * width / ds)), ds)
    noise = profile_noise(raw) + 1e-6

    # --- TIP: the first sustained rise from the background (beyond the skin) to soft tissue
    hi_tip = min(n - 2, tip_index + px(0.35))
    bg = _median(v[: max(2, px(0.15))])
    top = float(v[: hi_tip + 1].max())
    beyond = v[: max(2, tip_index + 1)]
    darkest = _percentile(beyond, 10)
    bright_start = bg - darkest > max(6 * noise, BRIGHT_BEYOND * (top - darkest))
    if bright_start:
        # the axis starts on something bright beyond the fingertip (a lead marker, a bright
        # strip at the film's edge): the ground is the dark stretch between it and the skin
        bg = _median(beyond[beyond <= darkest + 3 * noise])
    level = bg + max(6 * noise, 0.05 * (top - bg))
    # ... and the skin the first sustained rise after that stretch
    first = int(np.flatnonzero(beyond <= level)[-1]) if bright_start else 0
    above = v[: hi_tip + 1] > level
    run = px(0.04)
    i_skin = next(
        (i for i in range(first, len(above) - run) if above[i : i + run].all()),
        int(np.argmax(grad[: hi_tip + 1])),
    )
    i_cross = i_skin
    # the steepest point of that rise
    a0, a1 = max(0, i_skin - px(0.05)), min(n - 2, i_skin + px(0.1))
    i_skin = a0 + int(np.argmax(grad[a0 : a1 + 1]))
    steep = grad[: hi_tip + 1]
    clear = SKIN_STEP * float(steep.max())
    if grad[i_skin] < clear:
        # no step there: a slow ramp of the ground (a film darker towards its edge) crept
        # above the far end's level before the skin did. The skin is the first clear step
        # further on (not a wiggle just before a steeper rise)
        r, k = px(0.03), px(0.08)
        ahead = ndi.maximum_filter1d(steep, size=k + 1, origin=-((k + 1) // 2), mode="nearest")
        peak = (
            (ndi.maximum_filter1d(steep, size=2 * r + 1, mode="nearest") == steep)
            & (steep >= clear)
            & (steep >= 0.5 * ahead)  # (ahead: the steepest of the next 0.08 widths)
        )
        steps = np.flatnonzero(peak[a1:]) + a1
        # ... unless the rise is a faint pulp's: it leaves a flat ground (no ramp before it)
        # and stays above the skin's level up to that step, the bone's (PULP_GROUND)
        flat = v[first : max(first, i_cross - px(PULP_GROUND))]
        pulp = (
            len(steps) > 0
            and len(flat) >= px(PULP_GROUND)
            and _percentile(flat, 90) - bg < 3 * noise
            and float(v[i_cross : steps[0]].min(initial=np.inf)) > level
            # (and that step is the bone's: no rise onto a tuft follows it, as one follows
            # the skin's step after a ramp of the ground)
            and float(grad[steps[0] + px(0.08) : steps[0] + px(0.5)].max(initial=0.0)) < clear
        )
        if len(steps) and not pulp:
            i_skin = int(steps[0])
    # the soft-tissue plateau just inside
    j0, j1 = min(n - 1, i_skin + px(0.05)), min(n - 1, i_skin + px(0.1))
    soft = _median(v[j0 : j1 + 1])
    if soft - bg < 3 * noise:
        out.warnings.append(("low-contrast", f"the {finger}'s skin edge is barely visible"))
    # the skin's edge: where the rise is a quarter of the way up (TIP_LEVEL), from the ground
    # just beyond it (0.1-0.2 widths out: a ground that darkens or brightens towards the film's
    # edge has another level there than at the profile's start), searched from the rise's
    # steepest point outwards, or inwards where that point lies lower still
    near = v[max(first, i_skin - px(0.2)) : max(first, i_skin - px(0.1))]
    ground = _median(near) if len(near) >= 2 else bg
    edge = ground + TIP_LEVEL * (soft - ground)
    end = max(0, i_skin - px(0.15)) if v[i_skin] >= edge else min(n - 2, i_skin + px(0.15))
    s_tip = _half_crossing(v, s, i_skin, end, ground, soft, share=TIP_LEVEL)
    out.positions["TIP"] = s_tip
    out.skin_levels = (ground, soft)
    out.confidence["TIP"] = float(np.clip((soft - bg) / (8 * noise), 0.05, 1.0))

    # --- TUFT: the rise from soft tissue to bone, 0.08-0.6 widths proximal to the skin
    a, b = min(n - 2, i_skin + px(TUFT_FROM_SKIN)), min(n - 2, i_skin + px(0.6))
    # ... and past the skin's own rise, where that is seen to end: a soft edge (a thick pulp,
    # a rounded tip seen through more and more tissue) still rises there more steeply than a
    # faint tuft further in. (A rise that runs on into the bone's leaves the start alone.)
    reach = min(b, i_skin + px(SKIN_RISE_REACH))
    # (or where a steeper rise than the skin's begins: a faint pulp's before the bone's)
    rise = grad[a : reach + 1]
    done = np.flatnonzero((rise < SKIN_RISE_END * grad[i_skin]) | (rise > grad[i_skin]))
    if len(done):
        a += int(done[0])
    i_tuft = _tuft_rise(grad, i_skin, a, b)
    bone = _percentile(v[i_tuft : min(n, i_tuft + px(0.5))], 90) if i_tuft < n - 1 else soft
    # the tuft tapers to a point, so the bone ends early in the rise (40 % of the way)
    # searched from just inside the skin, never distal to it; no crossing: the steepest point
    s_tuft = _half_crossing(
        v,
        s,
        max(i_skin + px(0.04), i_tuft - px(0.15)),
        min(n - 2, i_tuft + px(0.1)),
        soft,
        soft + 0.8 * (bone - soft),
        default=float(s[i_tuft]),
    )
    out.positions["TUFT"] = s_tuft
    contrast = max(bone - soft, 1e-6)
    out.confidence["TUFT"] = float(np.clip(contrast / (8 * noise), 0.05, 1.0))

    # --- joint-space candidates: narrow dips (black top-hat of the profile)
    win = px(0.07)  # narrow: a joint space is 1-2 mm, a broad trough is not a joint
    dips = ndi.grey_closing(v, size=2 * win + 1) - v
    # ... but a child's joint space, or one crossed obliquely by the band, can be wider than
    # that window: a flat-bottomed trough the narrow top-hat barely sees
    apart = px(WIDE_WINDOW)
    wide = ndi.grey_closing(v, size=2 * apart + 1) - v
    # (a floor: the narrow top-hat's deepest dip within the wide window's reach is shallow)
    narrow_near = ndi.maximum_filter1d(dips, size=2 * apart + 1, mode="nearest")
    floor_of = narrow_near < WIDE_SHARE * wide
    lo = int(np.searchsorted(s, s_tuft + 0.25 * width))
    idx = np.arange(max(lo, 1), n - 1)
    scale = max(contrast, 6 * noise)
    joints = JOINTS[finger][::-1]  # distal first: DIP, PIP, MCP (thumb IP, MCP)
    priors = _REL_PRIOR[finger]
    hint = None if mcp_distance is None else (s_tuft, float(mcp_distance))

    def choose(floor: float) -> tuple[list[int], dict[int, float], np.ndarray, list[float]] | str:
        """The joints' dips from the dips deeper than `floor` times the noise, or why not."""
        depth = dips[idx]
        peaks = idx[(depth >= dips[idx - 1]) & (depth > dips[idx + 1]) & (depth > floor * noise)]
        wd = wide[idx]
        flat = idx[
            (wd >= wide[idx - 1]) & (wd > wide[idx + 1]) & (wd > floor * noise) & floor_of[idx]
        ]
        # each candidate's top-hat: a flat trough's depth is the wide one's
        at = dict.fromkeys(peaks.tolist(), dips) | dict.fromkeys(flat.tolist(), wide)
        # keep the strongest within a neighbourhood of 0.07 widths
        chosen: list[int] = []
        for i in sorted(at, key=lambda i: -at[i][i]):
            # (a flat floor has several maxima: one candidate per trough)
            if all(abs(i - j) > (apart if at[i] is wide or at[j] is wide else win) for j in chosen):
                chosen.append(i)
        cand = sorted(chosen[:25])
        strength = {i: float(at[i][i] / scale) for i in cand}
        if len(cand) < len(joints):
            return f"the {finger} shows {len(cand)} joint spaces, not {len(joints)}"
        best = _best_combination(cand, strength, s, s_tip, width, finger, hint, cut=cut)
        if best is None:
            return f"no plausible joint spacing on the {finger}"
        picked = _resolve_growth_plates(
            list(best),
            cand,
            strength,
            _breadth({i: at[i] for i in cand}),
            s,
            width,
            finger,
            PAIR_NOISE * noise / scale,
        )
        seg = np.diff([s_tip, *[s[i] for i in picked]])
        if cut:
            seg = _open_distal(seg[None, :], finger)[0]
        rel = seg[::-1] / seg.sum()
        z = [abs((rel[k] - mu) / sd) for k, (mu, sd) in enumerate(priors)]
        if max(z) > IMPOSSIBLE_Z:
            # no hand has such proportions: a joint space was not seen (an axis beside the
            # bones, a faint joint), and reporting the others would put a wrong J into the stats
            return (
                f"the {finger}'s joint spaces give impossible relative lengths "
                f"({', '.join(f'{r:.2f}' for r in rel)}); its joints are not reported"
            )
        return picked, strength, rel, z

    chosen = choose(DIP_NOISE)
    if isinstance(chosen, str):
        # a faint film's joint space may stand out of the noise less than the others do: look
        # again among fainter dips, and say so when that gives the digit its joints
        again = choose(FAINT_DIP_NOISE)
        if isinstance(again, str):
            out.warnings.append(("joints-not-found", chosen))
            return out
        chosen = again
        out.warnings.append(
            (
                "faint-joints",
                f"the {finger}'s joint spaces barely stand out of the noise (found among dips "
                f"{FAINT_DIP_NOISE:g} times the noise deep); check the overlay",
            )
        )
    picked, strength, rel, z = chosen
    names = list(joints)
    if max(z) > 2.5:
        out.warnings.append(
            (
                "implausible-ratio",
                f"the {finger}'s relative lengths ({', '.join(f'{r:.2f}' for r in rel)}) are far "
                "from the usual; check the overlay",
            )
        )
    fit_conf = math.exp(-0.5 * (max(z) / 2.0) ** 2)
    for name, i in zip(names, picked, strict=True):
        # refine on the raw minimum near the dip, then a parabola through it; a flat floor's
        # minimum is the noise's: there the middle between the trough's walls
        w0, w1 = max(0, i - px(0.04)), min(n - 1, i + px(0.04))
        k = w0 + int(np.argmin(v[w0 : w1 + 1]))
        out.positions[name] = _parabola_min(v, s, k)
        if floor_of[i]:
            a, b = _half_extent(wide, i)
            out.positions[name] = 0.5 * float(s[a] + s[b])
        ev = 1 - math.exp(-strength[i] / 0.15)
        out.confidence[name] = float(np.clip(ev * (0.5 + 0.5 * fit_conf), 0.01, 1.0))
    return out


def _best_combination(
    cand: list[int],
    strength: dict[int, float],
    s: np.ndarray,
    s_tip: float,
    width: float,
    finger: str,
    hint: tuple[float, float] | None = None,
    *,
    cut: bool = False,
) -> tuple[int, ...] | None:
    """The candidate dips (distal first) that best make the digit's joints, or None.

    Every combination of as many dips as the digit has joints, sorted distal to
    proximal, is scored by the evidence of its dips (the log of their
    strength) and the fit of its segment lengths to the priors: the relative
    lengths (all but the last, which the others give) and the digit's length
    over its width. Segments shorter than 0.12 widths are impossible. With
    `hint` (the TUFT's arc length and the TUFT-to-MCP distance that the hand's
    other fingers give), that distance is a prior as well. With `cut` (the digit
    runs off the image at `s_tip`), the distal segment is only known to be at
    least as long as it looks (:func:`_open_distal`). (All combinations at once:
    at 25 candidates and three joints they are 2300, on every digit of every
    reading.)
    """
    priors = _REL_PRIOR[finger]
    idx = _combinations(len(cand), len(JOINTS[finger]))
    if not len(idx):
        return None
    at = np.asarray(cand)
    pos = s[at[idx]]
    seg = np.diff(np.column_stack([np.full(len(idx), s_tip), pos]), axis=1)  # distal first
    ok = (seg >= 0.12 * width).all(axis=1)
    if not ok.any():
        return None
    if cut:
        seg = _open_distal(seg, finger)
    total = np.where(ok, seg.sum(axis=1), width)
    rel = seg[:, ::-1][:, : len(priors)] / total[:, None]  # J1, (J2): the last follows
    mu = np.array([m for m, _ in priors])
    sd = np.array([d for _, d in priors])
    z2 = (((rel - mu) / sd) ** 2).sum(axis=1)
    zj = (np.log(total / width) - math.log(_J_OVER_WIDTH[finger])) / _LOG_J_SD
    evidence = np.log(np.array([strength[i] for i in cand]) + 0.05)[idx].sum(axis=1)
    prior = z2 + zj * zj
    if hint is not None:  # the hand's other fingers: the MCP (the last joint) is about this far
        s_tuft, distance = hint
        reach = np.maximum(pos[:, -1] - s_tuft, 1e-6)
        prior = prior + (np.log(reach / distance) / HAND_LENGTH_SD) ** 2
    score = np.where(ok, 1.5 * evidence - 0.5 * prior, -np.inf)
    return tuple(int(i) for i in at[idx[int(np.argmax(score))]])


def _open_distal(seg: np.ndarray, finger: str) -> np.ndarray:
    """Segment lengths (distal first, one row per choice) of a digit cut by the image's edge.

    Its distal segment ends at the edge, not at the fingertip: it is at least as
    long as it looks, and is taken as long as the proximal segments and the
    relative-length priors make it when that is longer (the priors then judge
    the proximal segments' ratio alone, and the digit's length is the whole
    digit's).

    Examples
    --------
    >>> seg = np.array([[10.0, 60.0]])  # a thumb's IP->edge and MCP->IP (J1 0.53 of J)
    >>> _open_distal(seg, "thumb").round(1).tolist()
    [[53.0, 60.0]]
    """
    mu = sum(m for m, _ in _REL_PRIOR[finger])  # the proximal segments' share of J
    proximal = seg[:, 1:].sum(axis=1)
    out = seg.copy()
    out[:, 0] = np.maximum(seg[:, 0], proximal * (1 - mu) / mu)
    return out


_COMBINATIONS: dict[tuple[int, int], np.ndarray] = {}


def _combinations(n: int, k: int) -> np.ndarray:
    """Every combination of k of range(n), in :func:`itertools.combinations` order (cached)."""
    hit = _COMBINATIONS.get((n, k))
    if hit is None:
        flat = np.fromiter((i for c in combinations(range(n), k) for i in c), dtype=np.intp)
        hit = _COMBINATIONS[(n, k)] = flat.reshape(-1, k)
    return hit


#: SD of the log of a finger's TUFT-to-MCP distance about what the hand's other fingers give
#: for it (on the 23 real films every finger is within 8 % of it).
HAND_LENGTH_SD = 0.05

#: A joint space's dip is a candidate when it is this many times the profile's noise deep ...
DIP_NOISE = 2.5
#: ... or, when the dips that deep give the digit no joints (too few, or impossible proportions),
#: this many times (with a ``faint-joints`` warning).
FAINT_DIP_NOISE = 1.5
#: Half the window (digit widths) of the wide top-hat that sees a flat-bottomed joint space: a
#: child's cartilage, or a curved joint line crossed by the band, 0.2-0.3 widths wide, where the
#: narrow top-hat (0.07) sees only the wiggles on its floor (hard phantoms, RSNA 1675's MCPs) ...
WIDE_WINDOW = 0.13
#: ... taken as a candidate only where the narrow top-hat's deepest dip within that window is
#: less than this share of the wide one's depth: a trough with no narrow dip of its own.
WIDE_SHARE = 0.3
#: A relative length this many prior SDs from the paper's mean is impossible, not doubtful:
#: the digit's joints are then not reported.
IMPOSSIBLE_Z = 6.0

#: A dip counts as the partner of a chosen joint when at least this strong relative to it.
PAIR_RATIO = 0.4
#: ... or, proximal to a chosen dip and broader than it, at least this strong: a joint space is
#: broad and can be shallower than the thin dark line of the physis distal to it.
PAIR_RATIO_BROAD = 0.25
#: ... and never weaker than this many times the profile's noise: a dip that barely stands out
#: of the noise is no evidence of a physis (a texture dip of a faint film, the noise itself).
PAIR_NOISE = 4.0

#: How far (digit widths) a joint's partner may lie: a physis is 2-5 mm from its joint, and
#: this is 6-8 mm on a finger 15.5-19 mm wide ...
PAIR_REACH = 0.4
#: ... and about 7 mm on the thumb's wider 21 mm (RSNA 1886: its MCP was moved from the joint
#: space to a dip 0.38 widths proximal, in the metacarpal head, which has no physis).
PAIR_REACH_THUMB = 0.35
#: A finger's MCP chosen on the physis of its metacarpal head lies at most this many widths
#: proximal to the joint (hard phantoms: 0.4-0.5) ...
MC_PHYSIS_REACH = 0.55
#: ... and the joint is recognised by the physis of the phalanx base distal to it, at least this
#: many widths on (0.1-0.3: 2-5 mm; a second minimum on one trough's floor is nearer).
PHYSIS_APART = 0.15


def _half_extent(dips: np.ndarray, i: int) -> tuple[int, int]:
    """First and last sample of the run about `i` where `dips` is deeper than half its depth."""
    deep = dips > 0.5 * dips[i]
    a = i
    while a > 0 and deep[a - 1]:
        a -= 1
    b = i
    while b < len(dips) - 1 and deep[b + 1]:
        b += 1
    return a, b


def _breadth(tophats: dict[int, np.ndarray]) -> dict[int, float]:
    """Width (in samples) of each candidate dip where it is deeper than half its depth.

    `tophats` maps each candidate (a sample index) to the top-hat it was found on.
    """
    out = {}
    for i, dips in tophats.items():
        a, b = _half_extent(dips, i)
        out[i] = float(b - a + 1)
    return out


def _resolve_growth_plates(
    picked: list[int],
    cand: list[int],
    strength: dict[int, float],
    breadth: dict[int, float],
    s: np.ndarray,
    width: float,
    finger: str,
    least: float = 0.0,
) -> list[int]:
    """Move a joint chosen on a growth plate to the joint next to it.

    A physis lies 2-5 mm (0.1-0.3 of a digit's width) *distal* to each PIP,
    DIP and thumb IP and MCP on the phalanx base, so at those joints the
    joint is the proximal dip of a pair (partners within :data:`PAIR_REACH`
    widths, :data:`PAIR_REACH_THUMB` on the wider thumb). Around the MCP of fingers 2-5 there
    may be three dips (physis of the metacarpal head, joint, physis of the
    proximal phalanx): the joint is the middle one. A finger's MCP chosen on the proximal
    one, with no partner proximal to it, moves to the strongest broader dip (a partner by
    strength) up to :data:`MC_PHYSIS_REACH` widths distal to it that has a partner of its own
    :data:`PHYSIS_APART` widths or more distal to it. A partner is at least
    :data:`PAIR_RATIO` as strong as the chosen dip, or, proximal to it and
    broader (`breadth`, from :func:`_breadth`), :data:`PAIR_RATIO_BROAD`; a
    joint moves only to a dip at least `least` strong (in `strength`'s units:
    :data:`PAIR_NOISE` times the profile's noise).
    """
    out = list(picked)
    near_lo = 0.08 * width
    near_hi = (PAIR_REACH_THUMB if finger == "thumb" else PAIR_REACH) * width
    for k, i in enumerate(out):
        prox = [
            c
            for c in cand
            if near_lo <= s[c] - s[i] <= near_hi
            and strength[c] >= least
            and (
                strength[c] >= PAIR_RATIO * strength[i]
                or (strength[c] >= PAIR_RATIO_BROAD * strength[i] and breadth[c] > breadth[i])
            )
        ]
        dist = [
            c
            for c in cand
            if strength[c] >= PAIR_RATIO * strength[i] and near_lo <= s[i] - s[c] <= near_hi
        ]
        nxt = out[k + 1] if k + 1 < len(out) else None
        prox = [c for c in prox if nxt is None or s[c] < s[nxt] - 0.12 * width]
        if prox and not dist:
            # the chosen dip is the distal one of a pair: a physis on the phalanx base;
            # the joint is the strongest dip just proximal to it
            out[k] = max(prox, key=lambda c: strength[c])
        elif finger != "thumb" and k == len(out) - 1 and not prox:
            # a finger's MCP with no partner proximal to it may be the proximal dip of three:
            # the physis of the metacarpal head. The joint is then a broader dip distal to it
            # that has a physis of its own (the phalanx base's) distal to it in turn
            # (both proximal to the PIP by more than 0.12 widths, as a moved joint must be)
            beyond = s[out[k - 1]] + 0.12 * width if k > 0 else -math.inf
            joint = [
                c
                for c in cand
                if near_lo <= s[i] - s[c] <= MC_PHYSIS_REACH * width
                and s[c] > beyond
                and breadth[c] > breadth[i]
                and strength[c] >= max(least, PAIR_RATIO * strength[i])
            ]
            for j in sorted(joint, key=lambda c: -strength[c]):
                if any(
                    PHYSIS_APART * width <= s[j] - s[c] <= near_hi
                    and s[c] > beyond
                    and strength[c] >= max(least, PAIR_RATIO * strength[j])
                    for c in cand
                ):
                    out[k] = j
                    break
    return out


#: Half width, in digit widths, of the profile across the axis searched for the bone's edges.
BONE_SEARCH = 0.4


def bone_centre(prof: np.ndarray, offs: np.ndarray, width: float) -> float | None:
    """Offset of the bone's middle on a profile across a digit, or None.

    The bone's two cortical edges are a rise and, 0.2-0.85 widths to its
    right, a fall: the pair with the largest summed slope (pairs nearer the
    axis weigh more, but a bone wholly beside the axis is found too). The
    middle lies halfway between them. `offs` must be increasing. (Compiled: the
    axis tracker runs it at each of its steps: :func:`xrayjoints._compiled.bone_centre`.)

    Examples
    --------
    >>> offs = np.linspace(-8, 8, 33)
    >>> prof = np.where(np.abs(offs - 2) <= 3, 1.0, 0.2)  # a bone centred at +2
    >>> round(bone_centre(prof, offs, 20.0), 2)
    2.0
    """
    o = np.ascontiguousarray(offs, dtype=float)
    if not o.flags.writeable:  # (a cached grid: one signature of the compiled loop, not two)
        o = o.copy()
    il, ir, weight = _edge_pairs(o, width)
    from . import _compiled

    x = _compiled.bone_centre(np.ascontiguousarray(prof, dtype=float), o, il, ir, weight)
    return None if math.isnan(x) else float(x)


_PAIRS: dict[tuple[int, float, float, float], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _edge_pairs(offs: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Index pairs (rise, fall) 0.2-0.85 widths apart and their nearness weights (cached)."""
    key = (len(offs), float(offs[0]), float(offs[-1]), float(width))
    hit = _PAIRS.get(key)
    if hit is None:
        span = offs[None, :] - offs[:, None]
        il, ir = np.nonzero((span >= 0.2 * width) & (span <= 0.85 * width))
        reach = float(np.abs(offs).max()) + 1e-12
        weight = 1 - 0.5 * np.abs(0.5 * (offs[il] + offs[ir])) / reach
        if len(_PAIRS) > 256:
            _PAIRS.clear()
        hit = _PAIRS[key] = (il.astype(np.int64), ir.astype(np.int64), weight)
    return hit


#: The skin's edge is where a profile across the digit falls to this share of the way from the
#: ground beside it up to the digit's brightest (its bone).
SKIN_LEVEL = 0.25
#: A bone's edges lie at least this share of the digit's width inside its skin.
SKIN_MARGIN = 0.05
#: Half the window in which a bone's edges are looked for inside the skin, in digit widths: a
#: condyle 0.6 widths wide, with the axis 0.15 widths to one side of it, is in.
SKIN_BONE_SEARCH = 0.5


#: A profile across a digit on which its skin's edges are found reaches this many digit widths
#: each way (:func:`skin_grid`; the axis tracker's too).
SKIN_REACH = 1.25


def skin_grid(width: float) -> tuple[np.ndarray, float]:
    """Offsets of a profile across a digit for :func:`skin_edges`, and its smoothing.

    1.25 widths each way, about a sample a pixel; the smoothing (Gaussian sigma, in samples)
    is 0.02 widths.
    """
    offs = grid(-SKIN_REACH * width, SKIN_REACH * width, max(41, int(2 * SKIN_REACH * width) | 1))
    return offs, max(0.5, 0.02 * width / float(offs[1] - offs[0]))


def skin_edges(v: np.ndarray, offs: np.ndarray) -> tuple[float | None, float | None]:
    """Offsets of the skin's two edges on a (smoothed) profile across a digit.

    From the profile's middle sample outwards on each side, the ground is the
    darkest sample; the skin's edge is the outermost crossing, between the
    middle and that ground, of :data:`SKIN_LEVEL` of the way from the ground
    up to the brightest sample in between (interpolated). A side whose darkest
    sample is the middle itself (it only rises outwards: no ground beside the
    digit), or that never rises above its ground, has no edge (None).

    Examples
    --------
    >>> offs = np.linspace(-20, 20, 41)
    >>> v = np.where(np.abs(offs - 3) <= 10, 0.4, 0.0)  # soft tissue from -7 to 13
    >>> v[np.abs(offs - 3) <= 4] = 1.0  # and its bone
    >>> [round(e, 1) for e in skin_edges(v, offs)]
    [-7.4, 13.4]
    """
    from . import _compiled  # (compiled: the axis tracker finds the skin at each of its steps)

    v = np.ascontiguousarray(v, dtype=float)
    o = np.ascontiguousarray(offs, dtype=float)
    if not o.flags.writeable:  # (a cached grid: one signature of the compiled loop, not two)
        o = o.copy()
    left, right = (_compiled.skin_edge(v, o, sign, SKIN_LEVEL) for sign in (-1.0, 1.0))
    return (None if math.isnan(left) else left), (None if math.isnan(right) else right)


def _centres_across(
    pixels: npt.NDArray[np.floating],
    points: np.ndarray,
    normal: np.ndarray,
    width: float,
    inside_skin: bool = False,
) -> list[float | None]:
    """Offset along `normal` of the bone's middle on a profile across each of `points`.

    None where a profile shows no bone. With `inside_skin`, only edges
    :data:`SKIN_MARGIN` inside the skin's edges (:func:`skin_edges` on a
    profile 2.5 widths long) count: where the axis runs to one side of the
    bone, the skin's edge enters the search window, and the step from the
    ground to soft tissue, sharper than a child's cortex, would otherwise pass
    for the bone's edge. The window is then :data:`SKIN_BONE_SEARCH` rather
    than :data:`BONE_SEARCH` widths each way. (The profiles of all the points
    are sampled in one call each: the centring runs at every landmark.)
    """
    points = np.asarray(points, float).reshape(-1, 2)
    k = len(points)
    if not inside_skin:
        windows = [grid(-BONE_SEARCH * width, BONE_SEARCH * width, 61)] * k
    else:  # (a wider window: the skin's edges bound it)
        search = grid(-SKIN_BONE_SEARCH * width, SKIN_BONE_SEARCH * width, 75)
        wide, sigma = skin_grid(width)
        rows = points[:, :1] + wide[None, :] * normal[0]
        cols = points[:, 1:] + wide[None, :] * normal[1]
        smooth = smooth1d(sample_image(pixels, rows, cols), sigma, axis=1)
        windows = []
        for row in smooth:
            left, right = skin_edges(row, wide)
            lo = -math.inf if left is None else left + SKIN_MARGIN * width
            hi = math.inf if right is None else right - SKIN_MARGIN * width
            windows.append(search[(search > lo) & (search < hi)])
    offs = np.concatenate(windows)
    at = np.repeat(np.arange(k), [len(w) for w in windows])
    prof = sample_image(pixels, points[at, 0] + offs * normal[0], points[at, 1] + offs * normal[1])
    out: list[float | None] = []
    start = 0
    for w in windows:
        stop = start + len(w)
        out.append(bone_centre(prof[start:stop], w, width) if len(w) >= 9 else None)
        start = stop
    return out


#: Where a finger's PIP or DIP is centred across (:func:`centre_on_bone`), in digit widths from
#: the joint: on the ends of the two shafts beside it. At the joint itself the head's condyles and
#: the flared base give uneven edges, which put the middle up to a pixel or two to one side.
JOINT_STATIONS = (-0.25, -0.15, 0.15, 0.25)
#: ... and the default: two profiles just beside the point (a TUFT, a CMC, the thumb's IP).
NEAR_STATIONS = (-0.08, 0.08)


def centre_on_bone(
    pixels: npt.NDArray[np.floating],
    profile: Profile,
    s_at: float,
    width: float,
    *,
    inside_skin: bool = False,
    stations: tuple[float, ...] = NEAR_STATIONS,
) -> np.ndarray:
    """Move a point of the axis across it to the middle of the bone.

    The axis follows the bones only approximately; at a joint the landmark
    belongs midway between the bone's two cortical edges. Profiles across
    the axis at `stations` (in digit widths along it, distal negative) give
    each edge as the strongest rise and fall; the median of their midpoints
    is the bone's centre.

    With `inside_skin`, edges outside the skin's (:func:`skin_edges`) do not
    count: for a joint of a free finger, whose skin lies close beside the
    bone. (Not for a point in the palm, where the "ground" beside a bone is the
    soft tissue between two metacarpals.)

    Parameters
    ----------
    stations : tuple of float, optional
        Where the profiles lie, in digit widths from `s_at`. Default
        :data:`NEAR_STATIONS`; a finger's joint uses :data:`JOINT_STATIONS`.

    Returns
    -------
    ndarray, shape (2,)
        (row, col); the axis point itself when the edges are not clear.
    """
    p = profile.point_at(s_at)
    i = min(max(int(np.searchsorted(profile.s, s_at)), 1), len(profile.s) - 1)
    t = profile.points[min(i + 1, len(profile.s) - 1)] - profile.points[max(i - 1, 0)]
    t = t / (np.linalg.norm(t) + 1e-12)
    normal = np.array([-t[1], t[0]])
    at = p[None, :] + np.asarray(stations, float)[:, None] * width * t[None, :]
    centres = [c for c in _centres_across(pixels, at, normal, width, inside_skin) if c is not None]
    if not centres:
        return p
    off = min(max(_median(np.asarray(centres)), -0.25 * width), 0.25 * width)
    return p + off * normal


#: The distal phalanx's own line replaces the axis for TUFT when they differ by this much (deg).
TUFT_REAIM_DEG = 6.0
#: ... and when the bone's middle lies on a line to within this share of a width (RMS).
TUFT_LINE_SCATTER = 0.015


def _bone_line(
    pixels: npt.NDArray[np.floating],
    origin: np.ndarray,
    t: np.ndarray,
    length: float,
    width: float,
) -> tuple[np.ndarray, np.ndarray, float] | None:
    """A bone's midline from its middle on profiles across `t`, 0.3-0.75 of `length` on.

    Returns its direction (a unit vector near `t`), its point halfway along
    `length`, and the RMS scatter of the middles about it; None when fewer
    than five profiles show the bone's edges.
    """
    normal = np.array([-t[1], t[0]])
    fs = np.linspace(0.3, 0.75, 7)
    found = _centres_across(pixels, [origin + f * length * t for f in fs], normal, width)
    at = [f * length for f, c in zip(fs, found, strict=True) if c is not None]
    centre = [c for c in found if c is not None]
    if len(at) < 5:
        return None
    x, y = np.asarray(at), np.asarray(centre)
    slope, icpt = np.polyfit(x, y, 1)
    scatter = float(np.sqrt(np.mean((y - (icpt + slope * x)) ** 2)))
    u = t + slope * normal
    u = u / float(np.hypot(*u))
    mid = origin + 0.5 * length * t + (icpt + slope * 0.5 * length) * normal
    return u, mid, scatter


def tuft_on_bone_line(
    pixels: npt.NDArray[np.floating],
    joint: np.ndarray,
    tuft: np.ndarray,
    width: float,
    skin: np.ndarray | None = None,
) -> np.ndarray | None:
    """The distal phalanx's tip on the bone's own line, when the axis runs off its side.

    On an oblique digit (a thumb turned about its length) the soft tissue is
    lopsided, and an axis that follows it leaves the distal phalanx through
    its side: the tuft found on the axis is then the side of the bone. The
    phalanx's midline, from the bone's middle on profiles across the stretch
    from the distal joint (`joint`) to the tuft found on the axis (`tuft`),
    tells. When it turns from the joint-to-tuft line by more than
    :data:`TUFT_REAIM_DEG` and is a clear line (:data:`TUFT_LINE_SCATTER`), the
    tuft is looked for again along it: the steepest fall of brightness near
    the old tuft's station. (``measure`` does this for fingers too, whose
    distal phalanx may be bent or their pulp touch a neighbour's: RSNA's TUFTs
    within 3 % went from 75.6 to 76.7 %, and over its robustness copies the mean
    share within 3 % rose by 0.3 points, DHA's unchanged.) With the
    fingertip's point on the skin (`skin`, the ``TIP``), the search stops
    :data:`TUFT_FROM_SKIN` widths short of it: the skin's own edge, often the
    steeper fall, is not the bone's end.

    Returns
    -------
    ndarray, shape (2,) or None
        (row, col) of the re-aimed tuft; None when the axis already runs along
        the bone, or the bone's line or end is not clear.
    """
    joint = np.asarray(joint, float)
    tuft = np.asarray(tuft, float)
    span = tuft - joint
    length = float(np.hypot(*span))
    if length < 0.8 * width:
        return None
    t = span / length
    first = _bone_line(pixels, joint, t, length, width)
    if first is None:
        return None
    # once more across the line found (a steep bone leaves the first profiles' window)
    u = first[0]
    second = _bone_line(pixels, first[1] - 0.5 * length * u, u, length, width)
    if second is None:
        return None
    u, mid, scatter = second
    turn = math.degrees(math.acos(float(np.clip(np.dot(u, t), -1.0, 1.0))))
    if turn < TUFT_REAIM_DEG or scatter > TUFT_LINE_SCATTER * width:
        return None  # along the bone already, or its middle is not a clear line (a faint bone)
    # along the bone's line from its middle to 0.6 widths beyond the old tuft's station
    step = max(0.5, 0.01 * width)
    s = np.arange(0.0, 0.5 * length + 0.6 * width, step)
    line = mid[None, :] + s[:, None] * u[None, :]
    vals = smooth1d(
        sample_image(pixels, line[:, 0], line[:, 1]),
        max(0.7, 0.02 * width / step),
    )
    grad = np.gradient(vals)
    # the steepest fall near the old tuft's station (the bone's end; the skin's edge or a
    # neighbour's, further out, is not it)
    a = int(np.searchsorted(s, 0.5 * length - 0.3 * width))
    far = 0.5 * length + 0.3 * width
    if skin is not None:
        far = min(far, float(np.dot(np.asarray(skin, float) - mid, u)) - TUFT_FROM_SKIN * width)
    b = int(np.searchsorted(s, far))
    if b <= a:
        return None  # (the skin comes first: no bone's end on that line inside it)
    i_end = a + int(np.argmin(grad[a:b]))
    # the bone's end: that fall, when it is a clear one (the bone stands above what lies
    # just beyond it)
    tail = vals[i_end : i_end + max(3, round(0.25 * width / step))]
    if i_end < 3 or len(tail) < 3:
        return None
    bone = _percentile(vals[:i_end], 90)
    if bone - float(tail.min()) < 0.02:
        return None
    return mid + s[i_end] * u


def refine_along(
    pixels: npt.NDArray[np.floating],
    point: np.ndarray,
    tangent: np.ndarray,
    width: float,
    *,
    reach: float = 0.12,
) -> np.ndarray:
    """Slide a joint point along the axis to the middle of the gap on a narrow central profile.

    The band-averaged profile places a curved joint line (the metacarpal head's
    dome) proximal to its centre on the axis; a profile only a few pixels wide
    through the bone's middle finds the gap where the axis crosses it. The
    joint is midway between the two bone ends (:func:`gap_centre`), which an
    asymmetric gap (a sharp cortex on one side, a soft epiphysis on the other)
    moves away from the darkest sample.

    Parameters
    ----------
    point : ndarray, shape (2,)
        (row, col) of the joint, centred on the bone.
    tangent : ndarray, shape (2,)
        Unit vector along the axis.
    width : float
        Digit width, pixels.
    reach : float
        Search half-length, in digit widths.

    Returns
    -------
    ndarray, shape (2,)
        The refined (row, col).
    """
    t = np.asarray(tangent, float) / (np.linalg.norm(tangent) + 1e-12)
    normal = np.array([-t[1], t[0]])
    n = max(9, int(2 * reach * width) + 1)
    offs = grid(-reach * width, reach * width, n)
    across = grid(-0.03 * width, 0.03 * width, 3)
    q = point[None, None, :] + offs[None, :, None] * t + across[:, None, None] * normal
    acc = np.zeros(n)
    for line in sample_image(pixels, q[..., 0], q[..., 1]):  # (in order, as one by one)
        acc += line
    v = smooth1d(acc / 3, max(0.5, 0.01 * width / (offs[1] - offs[0])))
    at = gap_centre(v, offs)
    return np.asarray(point, float) if at is None else np.asarray(point, float) + at * t


def gap_centre(v: np.ndarray, offs: np.ndarray, level: float = 0.5) -> float | None:
    """Middle of a dark gap on a profile: halfway between its two bone ends.

    From the darkest sample the profile is followed each way up to the bone's
    brightness (the first local maximum, past small wiggles); each bone end is
    where the profile crosses `level` of the way from the gap to that bone.
    Without both ends the parabola-refined minimum is returned; None when the
    minimum lies on the window's edge.

    Examples
    --------
    >>> offs = np.arange(-10.0, 11.0)
    >>> v = np.where(offs < -2, 1.0, np.where(offs > 4, 0.6, 0.0))  # gap from -2 to 4
    >>> round(gap_centre(v, offs), 6)
    1.0
    """
    n = len(v)
    i = int(np.argmin(v))
    if i == 0 or i == n - 1:
        return None
    lo = float(v[i])

    def bone_end(step: int) -> float | None:
        top, j_top, j = lo, i, i + step
        while 0 <= j < n:  # climb to the bone's level; stop once clearly past its peak
            if v[j] >= top:
                top, j_top = float(v[j]), j
            elif v[j] < top - 0.3 * (top - lo):
                break
            j += step
        if top <= lo:
            return None
        half = lo + level * (top - lo)
        prev, j = i, i + step
        while j != j_top + step:
            if v[j] >= half:
                f = (half - v[prev]) / (v[j] - v[prev] + 1e-12)
                return float(offs[prev] + f * (offs[j] - offs[prev]))
            prev, j = j, j + step
        return None

    a, b = bone_end(-1), bone_end(1)
    if a is None or b is None:
        return _parabola_min(v, offs, i)
    return 0.5 * (a + b)


#: Spread of the CMC's length prior (share of the expected metacarpal length) short of it ...
CMC_SPREAD = 0.15
#: ... and beyond it, narrower: there the carpal bones' own edges begin (the index's trapezoid
#: ends about 1.15 expected lengths on, in a fall stronger than its base's joint space).
CMC_SPREAD_BEYOND = 0.08


def _mc_ratio(finger: str) -> float:
    """Metacarpal over proximal-phalanx length (adult means of anatomy.BONE_LENGTHS_MM)."""
    from .anatomy import BONE_LENGTHS_MM

    table = BONE_LENGTHS_MM[finger]
    return table["MC"][0] / table["P1"][0]


def locate_cmc(
    profile: Profile, finger: str, width: float, j1: float
) -> tuple[float, float] | None:
    """The base of the metacarpal (CMC) on a profile that starts at the MCP.

    The metacarpal is about ``MC/P1`` (anatomy) times as long as the
    proximal phalanx. Its base either meets a carpal bone in a joint space
    (a dip, often blurred by the overlapping carpus) or ends in soft tissue
    (a fall). Among both kinds of candidate the strongest near that expected
    length is taken, weighed by a prior about it that is narrower beyond it
    (:data:`CMC_SPREAD_BEYOND`) than short of it (:data:`CMC_SPREAD`): only
    the metacarpal's shaft lies short of its base, but beyond it lie the
    carpal bones, whose far edges fall as steeply as a joint space dips.
    This landmark is rougher than the others (see the README's figures): its
    confidence is capped at 0.5.

    Parameters
    ----------
    profile : Profile
        Along the metacarpal, from the MCP (arc length 0) proximally.
    finger : str
    width : float
        Digit width, pixels.
    j1 : float
        MCP to PIP (thumb: MCP to IP) distance, pixels.

    Returns
    -------
    (s, confidence) or None
        Arc length of the CMC on `profile` and a confidence, or None when
        nothing is seen near the expected place.
    """
    s, raw = profile.s, profile.values
    n = len(s)
    if n < 10 or j1 <= 0:
        return None
    ds = float(s[1] - s[0])
    expected = _mc_ratio(finger) * j1
    v = smooth1d(raw, max(0.5, 0.01 * width / ds))
    win = max(1, round(0.1 * width / ds))
    dips = ndi.grey_closing(v, size=2 * win + 1) - v
    falls = -np.gradient(smooth1d(raw, max(0.7, 0.03 * width / ds))) * win
    noise = profile_noise(raw) + 1e-6
    contrast = _percentile(v, 90) - _percentile(v, 10) + 1e-6
    contrast = max(contrast, 10 * noise)
    best, best_score, best_is_dip = None, 0.0, False
    # candidates: local peaks of either signal near the expected length, above the noise
    inner = np.arange(1, n - 1)
    near = (0.6 * expected <= s[inner]) & (s[inner] <= 1.4 * expected)
    spread = np.where(s[inner] > expected, CMC_SPREAD_BEYOND, CMC_SPREAD) * expected
    prior = np.exp(-0.5 * ((s[inner] - expected) / spread) ** 2)
    # falls: the local slope times the dip window, a drop on the dips' scale
    for signal, is_dip in ((dips, True), (falls, False)):
        mid = signal[1:-1]
        peak = near & (mid >= signal[:-2]) & (mid > signal[2:]) & (mid > 2.5 * noise)
        score = np.where(peak, mid / contrast * prior, 0.0)
        k = int(score.argmax()) if len(score) else 0
        if len(score) and score[k] > best_score:  # (the first of equals; a dip before a fall)
            best, best_score, best_is_dip = int(inner[k]), float(score[k]), is_dip
    if best is None:
        return None
    confidence = float(np.clip(0.5 * (1 - math.exp(-best_score / 0.1)), 0.01, 0.5))
    at = _parabola_min(v, s, best) if best_is_dip else float(s[best])
    return at, confidence
