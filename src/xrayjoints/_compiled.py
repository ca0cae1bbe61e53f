"""The compiled loops of the measurement (numba), at module level so that numba caches them.

numba compiles a function on its first call, in each new process: a few seconds for the axis
tracker. A function defined at a module's top level with ``cache=True`` is compiled once and
then loaded from numba's cache (``__pycache__`` beside this file; numba's user cache directory
when that is not writable; or ``NUMBA_CACHE_DIR``). A function built inside another one (a
closure) is compiled again in every process. Where numba finds no cache directory it can
write to, the loops are compiled in each process, as before. The stages import this module
when they first need it, so that reading a table does not import numba.

- :func:`bilinear`: the loop of :func:`xrayjoints.joints.sample_image`;
- :func:`bone_centre`: :func:`xrayjoints.joints.bone_centre` on its edge pairs (and
  :func:`bone_centre_within`, the tracker's, inside the skin);
- :func:`skin_edge`: :func:`xrayjoints.joints.skin_edges`, one side;
- :func:`sample_f32` and :func:`run_track`: the loop of :func:`xrayjoints.axes.track_axis`;
- :func:`thin`: the loop of :func:`xrayjoints.axes.skeletonize`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "bilinear",
    "bone_centre",
    "bone_centre_within",
    "run_track",
    "sample_f32",
    "skin_edge",
    "thin",
]


def _jit(fn):
    """``numba.njit(cache=True, nogil=True)``, or without the cache where numba has none."""
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError:  # ("cannot cache function ...: no locator available"): read-only
        return numba.njit(nogil=True)(fn)


@_jit
def bilinear(img, rows, cols, out):
    """Bilinear samples of `img` at (`rows`, `cols`) into `out` (see ``sample_image``)."""
    h, w = img.shape
    for i in range(rows.shape[0]):
        r, c = rows[i], cols[i]
        if math.isnan(r) or math.isnan(c):
            out[i] = np.nan
            continue
        r = min(max(r, 0.0), h - 1.0)
        c = min(max(c, 0.0), w - 1.0)
        r0, c0 = int(r), int(c)  # (floor: both are at least 0 here)
        fr, fc = r - r0, c - c0
        r1, c1 = min(r0 + 1, h - 1), min(c0 + 1, w - 1)
        top = (1.0 - fc) * img[r0, c0] + fc * img[r0, c1]
        bottom = (1.0 - fc) * img[r1, c0] + fc * img[r1, c1]
        out[i] = (1.0 - fr) * top + fr * bottom


@_jit
def _peak(g, offs, i):
    """Sub-sample position of the maximum of `g` at `i` (a parabola through three)."""
    if 0 < i < g.shape[0] - 1:
        a, b, c = g[i - 1], g[i], g[i + 1]
        den = a - 2 * b + c
        if den < 0:
            return offs[i] + 0.5 * (a - c) / den * (offs[1] - offs[0])
    return offs[i]


@_jit
def bone_centre(p, offs, il, ir, weight):
    """The bone's middle on profile `p` from its edge pairs; NaN where no bone is seen."""
    return bone_centre_within(p, offs, il, ir, weight, -np.inf, np.inf)


@_jit
def bone_centre_within(p, offs, il, ir, weight, lo, hi):
    """:func:`bone_centre` with the rise beyond offset `lo` and the fall short of `hi`."""
    n = p.shape[0]
    # smoothed (1-2-1) and differentiated in one pass; no edge in the two outermost samples
    g = np.zeros(n)
    for j in range(2, n - 2):
        g[j] = 0.125 * (p[j + 2] - p[j - 2]) + 0.25 * (p[j + 1] - p[j - 1])
    # the strongest pair of a rise and a fall a bone's width apart, wherever it lies in
    # the window (a bone beside the axis too), nearer the axis preferred
    best, k = 0.0, -1
    for q in range(il.shape[0]):
        rise, fall = g[il[q]], g[ir[q]]
        if rise > 0 and fall < 0 and offs[il[q]] > lo and offs[ir[q]] < hi:
            score = (rise - fall) * weight[q]
            if score > best:
                best, k = score, q
    if k < 0:
        return np.nan
    return 0.5 * (_peak(g, offs, il[k]) + _peak(-g, offs, ir[k]))


@_jit
def skin_edge(v, offs, sign, share):
    """One skin edge of :func:`xrayjoints.joints.skin_edges` (`sign` -1: left, +1: right).

    NaN where that side has none.
    """
    return _skin_side(v, offs, sign, share)[0]


@_jit
def _skin_side(v, offs, sign, share):
    """:func:`skin_edge`, and that side's ground (its darkest sample) and brightest sample."""
    mid = v.shape[0] // 2
    d = -1 if sign < 0 else 1
    m = mid + 1 if sign < 0 else v.shape[0] - mid  # (samples from the middle outwards)
    g, low = 0, v[mid]
    for k in range(1, m):
        if v[mid + d * k] < low:
            g, low = k, v[mid + d * k]
    top = v[mid]
    for k in range(1, g + 1):
        top = max(top, v[mid + d * k])
    level = low + share * (top - low)
    last = -1
    for k in range(g + 1):
        if v[mid + d * k] > level:
            last = k
    if g == 0 or last < 0:
        return np.nan, low, top
    a, b = v[mid + d * last], v[mid + d * (last + 1)]
    f = (a - level) / max(a - b, 1e-12)
    return offs[mid] + d * (last + f) * (offs[1] - offs[0]), low, top


@_jit
def _across(img, qr, qc, nr, nc, dr, dc, step, offs, out):
    """Three parallel profiles across the track at (`qr`, `qc`), summed into `out`.

    They lie a step apart along the track, sampled at `offs` along the normal (`nr`, `nc`).
    """
    for j in range(offs.shape[0]):
        ra, ca = qr + offs[j] * nr, qc + offs[j] * nc
        v = sample_f32(img, ra - step * dr, ca - step * dc) + sample_f32(img, ra, ca)
        out[j] = v + sample_f32(img, ra + step * dr, ca + step * dc)


@_jit
def _skin_counts(edge, low, top, ground, reach, r, c, h, w):
    """Whether one side's skin edge bounds the bone's search (see :func:`run_track`).

    It does where the side has one, its darkest (`low`) is the ground (within `reach` of the
    way from `ground` up to `top`) and its profile's end (`r`, `c`) lies inside the h x w image.
    """
    return (
        not math.isnan(edge)
        and low <= ground + reach * (top - ground)
        and 0 <= r <= h - 1
        and 0 <= c <= w - 1
    )


@_jit
def sample_f32(img, r, c):
    """One bilinear sample in float32, the border replicated (the tracker's)."""
    # bilinear, the border replicated, in float32 (as OpenCV 5's remap; the tests compare
    # it with scipy's)
    h, w = img.shape
    r32, c32 = np.float32(r), np.float32(c)
    fr0, fc0 = math.floor(r32), math.floor(c32)
    fr, fc = r32 - np.float32(fr0), c32 - np.float32(fc0)
    ir, ic = int(fr0), int(fc0)
    one = np.float32(1.0)
    r0, r1 = min(max(ir, 0), h - 1), min(max(ir + 1, 0), h - 1)
    c0, c1 = min(max(ic, 0), w - 1), min(max(ic + 1, 0), w - 1)
    top = img[r0, c0] * (one - fc) + img[r0, c1] * fc
    bottom = img[r1, c0] * (one - fc) + img[r1, c1] * fc
    return top * (one - fr) + bottom * fr


@_jit
def run_track(
    img,
    pr,
    pc,
    dr,
    dc,
    width,
    step,
    n_steps,
    guide,
    offs,
    il,
    ir,
    wt,
    lim,
    skin,
    share,
    margin,
    reach,
    out,
    state,
):
    """Track one digit's axis from (`pr`, `pc`) along (`dr`, `dc`) into `out`.

    `skin`: the offsets of a wider profile across the axis on which the skin's edges are
    found at each step (:func:`skin_edge`, at `share`); the bone's edges are looked for
    `margin` inside them. A side counts only where its darkest sample lies within `reach` of
    the way from the darker side's darkest up to its own brightest. Empty: no such limit.
    Returns the number of points; `state` gets the last point and direction, and 1.0 at
    index 4 when the track left the image. See :func:`xrayjoints.axes.track_axis`.
    """
    h, w = img.shape
    n_off = offs.shape[0]
    prof = np.zeros(n_off)
    n_skin = skin.shape[0]
    wide = np.zeros(n_skin)
    ng = guide.shape[0]
    guided = ng > 0
    g_at = 0
    run = 0
    out[0, 0], out[0, 1] = pr, pc
    count = 1
    for _ in range(n_steps):
        qr, qc = pr + step * dr, pc + step * dc
        if not (0 <= qr <= h - 1 and 0 <= qc <= w - 1):
            state[4] = 1.0  # (it left the image)
            break
        nr, nc = -dc, dr
        # how far the track is from the digit's midline, as far as that is known
        off = 0.0
        if guided:
            best, kbest = np.inf, 0
            for k in range(g_at, min(g_at + 24, ng)):
                d2 = (guide[k, 0] - qr) ** 2 + (guide[k, 1] - qc) ** 2
                if d2 < best:
                    best, kbest = d2, k
            g_at = kbest
            if g_at >= ng - 1:
                guided = False
            else:
                off = (qr - guide[g_at, 0]) * nr + (qc - guide[g_at, 1]) * nc
        # three parallel profiles across the axis, a step apart along it, summed
        _across(img, qr, qc, nr, nc, dr, dc, step, offs, prof)
        lo, hi = -np.inf, np.inf
        if n_skin and guided:
            # the skin's edges: where the track runs to one side of the bone, the step from the
            # ground to soft tissue, sharper than a child's cortex, would pass for the bone's
            _across(img, qr, qc, nr, nc, dr, dc, step, skin, wide)
            left, low_l, top_l = _skin_side(wide, skin, -1.0, share)
            right, low_r, top_r = _skin_side(wide, skin, 1.0, share)
            # a skin's edge has the ground beside it: a side whose darkest is far brighter
            # than the other side's has a neighbour's soft tissue there (the web between two
            # digits); and a side whose profile leaves the image has no skin of its own there:
            # its "ground" is the image's edge, replicated
            ground = min(low_l, low_r)
            a, b = skin[0], skin[n_skin - 1]
            if _skin_counts(left, low_l, top_l, ground, reach, qr + a * nr, qc + a * nc, h, w):
                lo = left + margin
            if _skin_counts(right, low_r, top_r, ground, reach, qr + b * nr, qc + b * nc, h, w):
                hi = right - margin
        # the bone's middle (joints.bone_centre), inside the skin
        shift = bone_centre_within(prof, offs, il, ir, wt, lo, hi)
        if math.isnan(shift):
            # no clear bone edges (the pulp, a joint): the centre of brightness
            total, moment = 0.0, 0.0
            rise = (prof[n_off - 1] - prof[0]) / (n_off - 1)
            for j in range(n_off):  # (the base line from end to end, as np.linspace)
                base = j * rise + prof[0] if j < n_off - 1 else prof[n_off - 1]
                if abs(offs[j]) <= 0.35 * width and prof[j] > base:
                    wgt = (prof[j] - base) ** 2
                    total += wgt
                    moment += wgt * offs[j]
            shift = moment / total if total > 1e-12 else 0.0
        # only a small sideways step (slope 0.2): a neighbouring bone must not capture
        # the track; but a bone seen steadily to one side (a curved digit) is followed
        # faster
        if abs(shift) > 0.12 * width and (shift > 0) == (run > 0):
            run += 1 if shift > 0 else -1
        else:
            run = (1 if shift > 0 else -1) if abs(shift) > 0.12 * width else 0
        cap = (0.5 if abs(run) >= 3 else 0.2) * step
        side = min(max(0.5 * shift, -cap), cap)
        qr, qc = qr + side * nr, qc + side * nc
        if guided and abs(off + side) > lim:  # the bones lie in the digit's middle
            pull = off + side - (lim if off + side > 0 else -lim)
            qr, qc = qr - pull * nr, qc - pull * nc
        mr, mc = qr - pr, qc - pc
        nm = math.sqrt(mr * mr + mc * mc)
        if nm > 1e-9:
            dr, dc = 0.85 * dr + 0.15 * mr / nm, 0.85 * dc + 0.15 * mc / nm
            norm = math.sqrt(dr * dr + dc * dc)
            dr, dc = dr / norm, dc / norm
        pr, pc = qr, qc
        out[count, 0], out[count, 1] = pr, pc
        count += 1
    state[0], state[1], state[2], state[3] = pr, pc, dr, dc
    return count


@_jit
def thin(image, lut):
    """Thinning of the boolean `image` by the neighbourhood table `lut` (see ``skeletonize``).

    Zhang and Suen's two sub-iterations, each parallel: every pixel is judged on the state
    the sub-iteration began with, then all that go are removed, until a whole iteration
    removes nothing. Value 1 of the table removes a pixel in the first, 2 in the second, 3
    in both, 0 never (as a pixel whose eight neighbours are all set). So only the pixels
    with a background neighbour are judged (``todo``): the list starts with the border of
    the image's objects, loses the pixels removed and takes in their set neighbours.
    """
    nr, nc = image.shape
    w = nc + 2
    sk = np.zeros((nr + 2) * w, np.uint8)  # (a background frame: no border cases)
    for r in range(nr):
        for c in range(nc):
            if image[r, c]:
                sk[(r + 1) * w + c + 1] = 1
    offs = np.array([-w - 1, -w, -w + 1, 1, w + 1, w, w - 1, -1])  # the table's bit order
    listed = np.zeros(sk.size, np.uint8)
    todo = np.empty(sk.size, np.int64)
    m = 0
    for p in range(w, sk.size - w):
        if sk[p]:
            for k in range(8):
                if sk[p + offs[k]] == 0:
                    listed[p] = 1
                    todo[m] = p
                    m += 1
                    break
    gone = np.empty(sk.size, np.int64)
    removed = True
    while removed:
        removed = False
        for sub in range(2):
            g = 0
            for i in range(m):
                p = todo[i]
                code = 0
                for k in range(8):
                    code += sk[p + offs[k]] << k
                v = lut[code]
                if v == 3 or v == sub + 1:
                    gone[g] = p
                    g += 1
                elif v == 0:  # it stays as long as its neighbourhood does
                    listed[p] = 0
            for i in range(g):
                sk[gone[i]] = 0
            kept = 0
            for i in range(m):
                if sk[todo[i]] and listed[todo[i]]:
                    todo[kept] = todo[i]
                    kept += 1
            m = kept
            removed = removed or g > 0
            for i in range(g):
                for k in range(8):
                    q = gone[i] + offs[k]
                    if sk[q] and not listed[q]:
                        listed[q] = 1
                        todo[m] = q
                        m += 1
    out = np.zeros((nr, nc), np.bool_)
    for r in range(nr):
        for c in range(nc):
            out[r, c] = sk[(r + 1) * w + c + 1] == 1
    return out
