"""Guided semi-global matching: GSM applied to a classical census cost volume, then SGM.

The census Hamming cost ``C ∈ [0, 1]`` becomes a score ``S = 1 - C ≥ 0``; GSM peaks the scores
at the hints (the formula of :func:`monobino.stereo.gsm.gsm_modulate`), and ``1 - S'`` is
aggregated by SGM along 8 paths. Only the hinted pixels' costs change, but their advantage spreads
to the neighbours through the smoothness terms: hints at 10% of the pixels steer the whole surface.

Memory is one (H, W, D) int16 volume, the sum of the paths: the matching costs are integers
(``C`` × :data:`COST_SCALE`), computed on the fly row by row in each of two sweeps (down: the three
paths from above and the two along the row; up: the three from below), never stored as a volume.

Images above ``GuidedSGMConfig.coarse_above_px`` (640×480 and larger) are matched coarse to fine,
as tSGM does: the whole range at half size (recursively), then at full size each pixel searches only
:data:`BAND` disparities, from twice the smallest to twice the largest coarse answer around it, and
keeps an answer only where the coarse level had one: half the time and a tenth of the memory of
the full search, with fewer wrong answers (docs/decisions.md).
"""

from __future__ import annotations

import threading
import warnings
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import cv2
import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from monobino.cache import BoundedCache
from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.stereo.gsm import GSMConfig


@dataclass(frozen=True)
class GuidedSGMConfig:
    """Guided SGM parameters. Costs are census Hamming distances as a fraction of the bits."""

    census_radius: int = 3
    """Census window half-size (7×7 by default)."""
    block: int = 5
    """Census costs are averaged over a block×block box before aggregation, pixels, odd (1 = off)."""
    p1: float = 0.4
    """Penalty for a 1-pixel disparity step between neighbours."""
    p2: float = 3.0
    """Penalty for larger steps (divided by 1 + |grey step| / edge_scale at image edges)."""
    edge_scale: float = 0.08
    """Grey-level step at which the large penalty halves."""
    gsm: GSMConfig = field(default_factory=GSMConfig)
    """Guidance (σ in pixels of disparity)."""
    lr_max_diff: float = 1.0
    """Left-right consistency tolerance, pixels (<= 0 turns the check off)."""
    uniqueness: float = 0.02
    """The aggregated cost away from the best's neighbours must exceed the best by this fraction."""
    coarse_above_px: int = 200_000
    """Images with more pixels than this are matched coarse to fine: at half size first (recursively),
    then at full size in a band of 8 disparities per pixel around twice the coarse answer
    (0 = always, negative = never)."""
    coarse_validity: bool = True
    """Coarse to fine: a pixel whose coarse answer failed the checks (left-right, uniqueness) has
    none at full size either. The narrow band makes the fine level's checks easy to pass."""
    band_margin: int = 2
    """The band spans the coarse answers of the 3×3 coarse neighbours, widened by this many pixels."""
    drop_border: bool = True
    """Drop a match whose cost window (census radius plus half the block) reaches past the right
    image's left edge: there the window sees replicated border pixels, and such matches are often
    wrong."""


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _census_padded(pad, r, h, w):
    out = np.empty((h, w), np.uint64)
    for y in nb.prange(h):
        for x in range(w):
            c = pad[y + r, x + r]
            code = np.uint64(0)
            for dy in range(2 * r + 1):
                for dx in range(2 * r + 1):
                    if dy == r and dx == r:
                        continue
                    code = (code << np.uint64(1)) | np.uint64(pad[y + dy, x + dx] < c)
            out[y, x] = code
    return out


def _census(img: np.ndarray, r: int) -> np.ndarray:
    """(H, W) uint64 census codes of a (2r+1)² window (replicated borders): bit set where a
    neighbour is darker than the centre, neighbours in row-major order."""
    pad = cv2.copyMakeBorder(np.ascontiguousarray(img, dtype=np.float32), r, r, r, r, cv2.BORDER_REPLICATE)
    return _census_padded(pad, r, img.shape[0], img.shape[1])


@intrinsic
def _popcount(typingctx, x):
    """Number of set bits of a uint64 (one instruction where the CPU has it)."""
    sig = types.uint64(types.uint64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.ctpop", [ir.IntType(64)])
        return builder.call(fn, args)

    return sig, codegen


# Costs are integers in int16: the census cost as a fraction of the bits, block-averaged, times
# COST_SCALE. Path costs stay within [-(lam - 1) COST_SCALE, COST_SCALE + P2] and their sum over
# 8 paths within int16 (checked by the caller). Integer lanes vectorise twice as wide as float32
# and, measured here, run a path step 9x faster.
COST_SCALE = 300


@nb.njit(inline="always", boundscheck=False)
def _raw_px(cl, cr, y, x, nd, half, out):
    """Census Hamming counts of left pixel (y, x) against right pixels x - d, d < nd."""
    a = cl[y, x]
    top = min(nd, x + 1)
    for d in range(top):
        out[d] = np.int16(_popcount(a ^ cr[y, x - d]))
    for d in range(top, nd):
        out[d] = half


@nb.njit(inline="always", boundscheck=False)
def _cost_px(vsum, y, x, hints, lam, sigma, mult, br, out):
    """Block-averaged cost of pixel (y, x) from the column sums ``vsum`` (W, D) over the block's
    rows (replicated borders), GSM-modulated where (y, x) has a hint; integers in COST_SCALE units
    (``round(block sum * mult / 2^16)``)."""
    w, nd = vsum.shape
    out[:] = 0
    for i in range(-br, br + 1):
        xi = min(max(x + i, 0), w - 1)
        for d in range(nd):
            out[d] += vsum[xi, d]
    for d in range(nd):
        out[d] = np.int16((np.int32(out[d]) * mult + 32768) >> 16)
    g = hints[y, x]
    if np.isfinite(g):
        # GSM on the score S - C: C' = S - lam exp(-(d - g)^2 / 2 sigma^2) (S - C). Beyond 7 sigma
        # the Gaussian times the largest score is below half a unit: C' = S exactly.
        # A hint beyond the search range (a near surface, a scaled training crop) leaves every cost at S.
        lo = min(max(0, int(np.ceil(g - 7 * sigma))), nd)
        hi = min(nd, int(np.floor(g + 7 * sigma)) + 1)
        for d in range(lo, hi):
            f = np.float32(lam * np.exp(-((d - g) ** 2) / (2 * sigma * sigma)))
            out[d] = np.int16(np.floor(np.float32(COST_SCALE) - f * np.float32(COST_SCALE - out[d]) + np.float32(0.5)))
        for d in range(lo):
            out[d] = COST_SCALE
        for d in range(max(hi, 0), nd):
            out[d] = COST_SCALE


@nb.njit(inline="always", boundscheck=False)
def _step(c, prev, out, p1, p2):
    """One SGM path step: out = c + min(prev, prev±1 + p1, min(prev) + p2) - min(prev)."""
    nd = c.shape[0]
    m = prev[0]
    for d in range(1, nd):
        m = min(m, prev[d])
    far = np.int16(m + p2)
    out[0] = np.int16(c[0] + min(min(prev[0], np.int16(prev[1] + p1)), far) - m)
    for d in range(1, nd - 1):
        out[d] = np.int16(c[d] + min(min(prev[d], np.int16(min(prev[d - 1], prev[d + 1]) + p1)), far) - m)
    out[nd - 1] = np.int16(c[nd - 1] + min(min(prev[nd - 1], np.int16(prev[nd - 2] + p1)), far) - m)


@nb.njit(inline="always")
def _p2(grey, y0, x0, y1, x1, p1, p2, edge_scale):
    """The large penalty between two neighbours, lowered across a grey-level edge."""
    return np.int16(max(p1 + 1, np.floor(np.float32(p2) / (1 + abs(grey[y0, x0] - grey[y1, x1]) / edge_scale))))


@nb.njit(inline="always", boundscheck=False)
def _row_sums(cl, cr, y, x, nd, half, br, tmp, vsum_px):
    """Column sum over the block rows of row y at column x (replicated borders)."""
    h = cl.shape[0]
    vsum_px[:] = 0
    for j in range(-br, br + 1):
        _raw_px(cl, cr, min(max(y + j, 0), h - 1), x, nd, half, tmp)
        for d in range(nd):
            vsum_px[d] += tmp[d]


@nb.njit(inline="always", boundscheck=False)
def _advance_px(cl, cr, y, dy, x, nd, half, br, tmp, vsum_px):
    """Column sum at column x of row y + dy from that of row y."""
    h = cl.shape[0]
    yin = min(max(y + dy * (br + 1), 0), h - 1)
    yout = min(max(y - dy * br, 0), h - 1)
    if yin != yout:
        _raw_px(cl, cr, yin, x, nd, half, tmp)
        for d in range(nd):
            vsum_px[d] += tmp[d]
        _raw_px(cl, cr, yout, x, nd, half, tmp)
        for d in range(nd):
            vsum_px[d] -= tmp[d]


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _column_sums(cl, cr, y, dy, first, nd, half, br, tmp, vsum):
    """Block-row column sums of row y, all pixels in parallel: from scratch (``first``) or
    advanced from row y - dy."""
    w = cl.shape[1]
    for x in nb.prange(w):
        if first:
            _row_sums(cl, cr, y, x, nd, half, br, tmp[x], vsum[x])
        else:
            _advance_px(cl, cr, y - dy, dy, x, nd, half, br, tmp[x], vsum[x])


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _vertical_row(vsum, y, dy, first, grey, hints, lam, sigma, mult, br, p1, p2, edge_scale, cost, prev, cur, acc):
    """Row y of the three paths from row y - dy, all pixels in parallel: acc[y] += their sum."""
    w, nd = vsum.shape
    for x in nb.prange(w):
        _cost_px(vsum, y, x, hints, lam, sigma, mult, br, cost[x])
        for k in range(3):
            xs = x - (k - 1)
            if first or xs < 0 or xs >= w:
                cur[k, x] = cost[x]
            else:
                _step(cost[x], prev[k, xs], cur[k, x], p1, _p2(grey, y, x, y - dy, xs, p1, p2, edge_scale))
        for d in range(nd):
            acc[y, x, d] += cur[0, x, d] + cur[1, x, d] + cur[2, x, d]


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _horizontal_row(cost, grey, y, p1, p2, edge_scale, hbuf, acc):
    """Row y of the left-to-right and right-to-left paths, the two directions in parallel:
    acc[y] += their sum."""
    w, nd = cost.shape
    for k in nb.prange(2):
        pp = np.empty((2, nd), np.int16)  # ping-pong by index: parallel loops must not rebind arrays
        x0, step = (0, 1) if k == 0 else (w - 1, -1)
        pp[0] = cost[x0]
        hbuf[k, x0] = cost[x0]
        j = 0
        x = x0 + step
        while 0 <= x < w:
            _step(cost[x], pp[j], pp[1 - j], p1, _p2(grey, y, x, y, x - step, p1, p2, edge_scale))
            hbuf[k, x] = pp[1 - j]
            j = 1 - j
            x += step
    for x in nb.prange(w):
        for d in range(nd):
            acc[y, x, d] += hbuf[0, x, d] + hbuf[1, x, d]


@nb.njit(cache=True)
def _sweep(cl, cr, grey, hints, nd, half, br, mult, lam, sigma, p1, p2, edge_scale, dy, horizontal, acc):
    """Row after row in direction ``dy``: the matching costs of the row (computed on the fly), the
    three paths that come from the previous row (two diagonals and the vertical) and, with
    ``horizontal``, the two along the row: acc += their sum (acc starts at 0)."""
    h, w = grey.shape
    vsum = np.empty((w, nd), np.int16)
    cost = np.empty((w, nd), np.int16)
    tmp = np.empty((w, nd), np.int16)
    bufs = np.empty((2, 3, w, nd), np.int16)
    hbuf = np.empty((2, w, nd), np.int16)
    y0 = 0 if dy == 1 else h - 1
    i = 0
    y = y0
    while 0 <= y < h:
        _column_sums(cl, cr, y, dy, y == y0, nd, half, br, tmp, vsum)
        _vertical_row(vsum, y, dy, y == y0, grey, hints, lam, sigma, mult, br, p1, p2, edge_scale, cost,
                      bufs[i], bufs[1 - i], acc)
        if horizontal:
            _horizontal_row(cost, grey, y, p1, p2, edge_scale, hbuf, acc)
        i = 1 - i
        y += dy


# Coarse to fine: at the fine level each pixel searches its own band lo[y, x] .. lo[y, x] + K - 1 of
# absolute disparities (K = BAND), around twice the coarse level's answer. The costs
# and the path recurrence are those above; a path step compares the disparities that the two
# neighbours' bands share, and a disparity outside the previous pixel's band is reachable only by
# the large step (min + P2). With one band covering the whole range this is the full matcher, exactly.
_OUT_OF_BAND = np.int16(20000)  # + P1 still fits int16
BAND = 8
"""Disparities searched per pixel at the fine level (a constant, so that the compiler unrolls the band)."""


@nb.njit(inline="always", boundscheck=False)
def _band_column(cl, cr, y, xx, l0, br, half, col):
    """col[k] = the census Hamming counts of left pixel column xx, rows y - br .. y + br (replicated
    borders), at disparity l0 + k."""
    h = cl.shape[0]
    col[:] = 0
    top = min(BAND, max(xx - l0 + 1, 0))  # d = l0 + k <= xx has a right pixel
    for j in range(-br, br + 1):
        yy = min(max(y + j, 0), h - 1)
        a = cl[yy, xx]
        for k in range(top):
            col[k] += np.int32(_popcount(a ^ cr[yy, xx - l0 - k]))
    for k in range(top, BAND):
        col[k] = (2 * br + 1) * half


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _band_costs(cl, cr, hints, lo, nd, half, br, mult, lam, sigma, cost):
    """(H, W, K) int16 block-averaged census costs of each pixel's band, GSM-modulated at hints:
    band index k holds disparity lo[y, x] + k, the value of :func:`_cost_px` at that disparity.
    Along a run of pixels with the same band the block sum slides: one column in, one out."""
    h, w, nk = cost.shape
    for y in nb.prange(h):
        s = np.zeros(BAND, np.int32)
        col = np.empty(BAND, np.int32)
        for x in range(w):
            l0 = lo[y, x]
            if x > 0 and l0 == lo[y, x - 1]:
                _band_column(cl, cr, y, min(x + br, w - 1), l0, br, half, col)
                s += col
                _band_column(cl, cr, y, max(x - br - 1, 0), l0, br, half, col)
                s -= col
            else:
                s[:] = 0
                for i in range(-br, br + 1):
                    _band_column(cl, cr, y, min(max(x + i, 0), w - 1), l0, br, half, col)
                    s += col
            out = cost[y, x]
            for k in range(nk):
                out[k] = np.int16((s[k] * mult + 32768) >> 16)
            g = hints[y, x]
            if np.isfinite(g):
                glo = max(0, int(np.ceil(g - 7 * sigma)))
                ghi = min(nd, int(np.floor(g + 7 * sigma)) + 1)
                for k in range(nk):
                    d = l0 + k
                    if glo <= d < ghi:
                        f = np.float32(lam * np.exp(-((d - g) ** 2) / (2 * sigma * sigma)))
                        out[k] = np.int16(np.floor(np.float32(COST_SCALE) - f * np.float32(COST_SCALE - out[k])
                                                   + np.float32(0.5)))
                    else:
                        out[k] = COST_SCALE


_DIRECTIONS = np.array([[0, 1], [1, 0], [1, 1], [1, -1], [0, -1], [-1, 0], [-1, -1], [-1, 1]])
"""The 8 path directions (dy, dx): the previous pixel of (y, x) is (y - dy, x - dx). The first four
run down the image (the first of them along the row, to the right), the last four up (to the left)."""


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _p2_maps(grey, p1, p2, edge_scale):
    """(8, H, W) int16: the large penalty of :func:`_p2` between each pixel and its previous one
    along each of :data:`_DIRECTIONS` (where there is one)."""
    h, w = grey.shape
    out = np.empty((8, h, w), np.int16)
    for y in nb.prange(h):
        for i in range(8):
            dy, dx = _DIRECTIONS[i, 0], _DIRECTIONS[i, 1]
            ys = min(max(y - dy, 0), h - 1)
            for x in range(w):
                out[i, y, x] = _p2(grey, y, x, ys, min(max(x - dx, 0), w - 1), p1, p2, edge_scale)
    return out


@nb.njit(inline="always", boundscheck=False, error_model="numpy")
def _band_step(cost, lo, y, x, ys, xs, p2, p1, buf, p, sp, sc, tot):
    """:func:`_step` between bands, pixel (y, x) from its previous pixel (ys, xs), whose path vector
    is ``buf[p, sp, xs]`` and whose band starts lo[ys, xs]: this pixel's vector goes to
    ``buf[p, sc, x]`` and is added to ``tot``. Path vectors are padded (3K + 3): the band at
    K + 1 .. 2K, :data:`_OUT_OF_BAND` around it (written once), so that any shift of the bands is
    read without branches; K is the constant :data:`BAND`, which lets the compiler unroll the band."""
    nk = BAND
    m = buf[p, sp, xs, nk + 1]
    for k in range(nk + 2, 2 * nk + 1):
        m = min(m, buf[p, sp, xs, k])
    far = np.int16(m + p2)
    o = nk + 1 + min(max(lo[y, x] - lo[ys, xs], -nk - 1), nk + 1)  # buf[.., o + k]: the previous pixel at lo + k
    for k in range(nk):
        v = np.int16(cost[y, x, k] + min(min(buf[p, sp, xs, o + k], np.int16(
            min(buf[p, sp, xs, o + k - 1], buf[p, sp, xs, o + k + 1]) + p1)), far) - m)
        buf[p, sc, x, nk + 1 + k] = v
        tot[k] += v


@nb.njit(inline="always", boundscheck=False)
def _band_start(cost, y, x, buf, p, sc, tot):
    """A path's first pixel: its costs."""
    for k in range(BAND):
        buf[p, sc, x, BAND + 1 + k] = cost[y, x, k]
        tot[k] += cost[y, x, k]


@nb.njit(cache=True, boundscheck=False, error_model="numpy", nogil=True)
def _band_paths(cost, lo, p2maps, dy, p1, acc):
    """acc = the sum of the four paths that run down (``dy`` = 1: from above and from the left) or
    up (-1: from below and from the right), in one pass over the rows. ``p2maps`` (8, H, W) are the
    large penalties of :data:`_DIRECTIONS` (:func:`_p2_maps`)."""
    h, w = cost.shape[:2]
    nk = BAND
    first = 0 if dy == 1 else 4  # _DIRECTIONS[first]: along the row; the next three: from the previous row
    buf = np.full((4, 2, w, 3 * nk + 3), _OUT_OF_BAND, np.int16)
    tot = np.empty(nk, np.int16)
    for i in range(h):
        y = i if dy == 1 else h - 1 - i
        s = y & 1
        for t in range(w):
            x = t if dy == 1 else w - 1 - t
            tot[:] = 0
            xs = x - dy
            if 0 <= xs < w:  # along the row: a pixel's vector is in buf[0, parity of its column]
                _band_step(cost, lo, y, x, y, xs, p2maps[first, y, x], p1, buf, 0, xs & 1, x & 1, tot)
            else:
                _band_start(cost, y, x, buf, 0, x & 1, tot)
            for p in range(1, 4):
                ys, xs = y - dy, x - _DIRECTIONS[first + p, 1]
                if 0 <= ys < h and 0 <= xs < w:
                    _band_step(cost, lo, y, x, ys, xs, p2maps[first + p, y, x], p1, buf, p, 1 - s, s, tot)
                else:
                    _band_start(cost, y, x, buf, p, s, tot)
            for k in range(nk):
                acc[y, x, k] = tot[k]


def _band_sweeps(cost, lo, grey, p1, p2, edge_scale):
    """(H, W, K) int16 sum of the 8 paths at the fine level: the four that run down in one thread,
    the four that run up in another."""
    p2maps = _p2_maps(grey, p1, p2, edge_scale)
    down, up = np.empty_like(cost), np.empty_like(cost)
    with ThreadPoolExecutor(2) as pool:
        for f in [pool.submit(_band_paths, cost, lo, p2maps, dy, p1, out) for dy, out in ((1, down), (-1, up))]:
            f.result()
    down += up
    return down


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _select(acc, lo, nd, uniqueness, lr_max_diff, border):
    """Winner-take-all with a uniqueness test, a left-right check and a parabola subpixel fit, over
    each pixel's band of ``acc`` (lo = 0 and a band of nd: the whole range). A match less than
    ``border`` pixels inside the right image's left edge is dropped. Returns the disparity and each
    answer's cost margin: (second best away from the winner's neighbours − best) / second best.

    The winners are found with vectorised minima of packed int32 keys ``(cost + 2^15) << 10 | k``
    (the smallest cost, then the smallest k), not with branches. A winner at the edge of its band,
    where the band does not end the search range, is no minimum of the band: rejected.
    """
    h, w, nk = acc.shape
    disp = np.full((h, w), np.nan, np.float32)
    margin = np.zeros((h, w), np.float32)
    big = np.int32(0x7FFFFFFF)
    for y in nb.prange(h):
        best_r = np.empty(w, np.int32)
        for q in range(w):
            best_r[q] = big
        for x in range(w):
            l0 = lo[y, x]
            for k in range(min(nk, max(x - l0 + 1, 0))):
                d = l0 + k
                best_r[x - d] = min(best_r[x - d], ((np.int32(acc[y, x, k]) + 32768) << 10) | d)
        for x in range(w):
            a = acc[y, x]
            l0 = lo[y, x]
            kmin = big
            for k in range(nk):
                kmin = min(kmin, ((np.int32(a[k]) + 32768) << 10) | k)
            bk = kmin & 1023
            best = (kmin >> 10) - 32768
            bd = l0 + bk
            if (bk == 0 and l0 > 0) or (bk == nk - 1 and l0 + nk < nd):
                continue
            second = np.int32(1 << 30)
            for k in range(nk):
                v = np.int32(a[k]) if abs(k - bk) > 1 else np.int32(1 << 30)
                second = min(second, v)
            if second - best < uniqueness * abs(second):
                continue
            if bd > x - border:
                continue
            sub = np.float32(bd)
            if 0 < bk < nk - 1:
                den = np.float32(a[bk - 1]) - 2 * np.float32(a[bk]) + np.float32(a[bk + 1])
                if den > 0:
                    sub = bd + 0.5 * (np.float32(a[bk - 1]) - np.float32(a[bk + 1])) / den
            if lr_max_diff > 0 and abs((best_r[x - bd] & 1023) - bd) > lr_max_diff:
                continue
            disp[y, x] = sub
            margin[y, x] = (second - best) / max(abs(second), 1)
    return disp, margin


def _pool_hints(hints: np.ndarray) -> np.ndarray:
    """(H, W) hints → (H // 2, W // 2) at half size: the nearest surface (largest disparity) of each
    2×2 block, halved; a block whose hints spread over more than one coarse pixel has none."""
    h, w = hints.shape[0] // 2 * 2, hints.shape[1] // 2 * 2
    blocks = hints[:h, :w].reshape(h // 2, 2, w // 2, 2).transpose(0, 2, 1, 3).reshape(h // 2, w // 2, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN blocks
        hi, lo = np.nanmax(blocks, -1), np.nanmin(blocks, -1)
    return np.where(hi - lo <= 2.0, hi / 2, np.nan).astype(np.float32)


def _bands(coarse: np.ndarray, shape: tuple[int, int], nk: int, nd: int, margin: int) -> np.ndarray:
    """(H, W) int32 first disparity of each fine pixel's band: from twice the smallest to twice the
    largest coarse answer of the 3×3 coarse neighbours, ± ``margin``; where that is wider than the
    band, the band is centred on the pixel's own coarse answer (holes filled along the row first)."""
    from monobino.stereo.fill import fill_holes

    filled = np.nan_to_num(fill_holes(coarse), nan=0.0)
    k3 = np.ones((3, 3), np.uint8)
    size = (shape[1], shape[0])
    up = [2 * cv2.resize(m, size, interpolation=cv2.INTER_NEAREST)
          for m in (cv2.erode(filled, k3), cv2.dilate(filled, k3), filled)]
    lo = np.floor(up[0]).astype(np.int32) - margin
    hi = np.ceil(up[1]).astype(np.int32) + margin
    wide = hi - lo + 1 > nk
    lo[wide] = np.rint(up[2][wide]).astype(np.int32) - nk // 2
    return np.clip(lo, 0, max(nd - nk, 0)).astype(np.int32)


_BUFFERS: BoundedCache[np.ndarray] = BoundedCache(4)
_BUFFER_LOCK = threading.Lock()


@contextmanager
def _path_sum_buffer(shape: tuple[int, ...]):
    """An int16 path-sum volume, kept for the next frame of the same size (one per level of
    coarse-to-fine matching): frame after frame, the volume is neither allocated nor faulted in
    again. A second thread matching at the same time gets a volume of its own."""
    if not _BUFFER_LOCK.acquire(blocking=False):
        yield np.empty(shape, np.int16)
        return
    try:
        yield _BUFFERS.get(shape, lambda: np.empty(shape, np.int16))
    finally:
        _BUFFER_LOCK.release()


def guided_sgm_disparity(left: np.ndarray, right: np.ndarray, num_disparities: int, hints: np.ndarray | None = None,
                         config: GuidedSGMConfig = GuidedSGMConfig(), return_margin: bool = False):
    """Semi-global matching of a rectified pair, guided by sparse disparity hints.

    Images larger than ``config.coarse_above_px`` are matched coarse to fine (at half size, then in
    a narrow band per pixel at full size).

    Args:
        left: (H, W) float32 in [0, 1], rectified left (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right (IR).
        num_disparities: search range ``0 .. num_disparities - 1``, pixels
            (:func:`monobino.reproject.disparity_range`).
        hints: (H, W) float32 hint disparity ``d'_m``, pixels, NaN = no hint; None = plain SGM.
        config: matching parameters.
        return_margin: also return each answer's cost margin.

    Returns:
        (H, W) float32 disparity, pixels, NaN = none; with ``return_margin``, also (H, W) float32 in
        [0, 1]: (second-best aggregated cost away from the winner's neighbours − the best) / the
        second best, 0 where there is no answer (a confidence measure: the curve's sharpness).
    """
    check_image(left, "H W", name="left")
    check_image(right, "H W", name="right")
    check_same_size(left.shape, right.shape, "left", "right")
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    if nbits > 64:
        raise MonobinoError(f"sgm.census_radius: at most 3 (64-bit codes), got {r}")
    if not 1 <= num_disparities <= 1024:
        raise ValueError(f"num_disparities: must be in 1..1024, got {num_disparities}")
    if config.block < 1 or config.block % 2 == 0:
        raise MonobinoError(f"sgm.block: an odd box side of at least 1 pixel, got {config.block}")
    if not 0 <= config.p1 <= config.p2 or config.gsm.lam < 1 or \
            8 * max(COST_SCALE * (1 + config.p2), (config.gsm.lam - 1) * COST_SCALE) > 32767:
        raise MonobinoError(f"sgm.p1, sgm.p2, sgm.gsm.lam: the 8-path sums must fit int16 (0 <= p1 <= p2 <= 12.6, "
                            f"1 <= lam <= 14.6), got {config.p1}, "
                            f"{config.p2}, {config.gsm.lam}")
    left = np.ascontiguousarray(left, dtype=np.float32)
    right = np.ascontiguousarray(right, dtype=np.float32)
    nd = int(num_disparities)
    if hints is None:
        hints = np.full(left.shape, np.nan, np.float32)
    check_same_size(left.shape, hints.shape, "left", "hints")
    hints = np.ascontiguousarray(hints, dtype=np.float32)
    h, w = left.shape
    lo = None
    if 0 <= config.coarse_above_px < h * w and nd > BAND and min(h, w) >= 32:
        half_size = (w // 2, h // 2)
        coarse, coarse_margin = guided_sgm_disparity(cv2.resize(left, half_size, interpolation=cv2.INTER_AREA),
                                                     cv2.resize(right, half_size, interpolation=cv2.INTER_AREA),
                                                     (nd + 1) // 2, _pool_hints(hints), config, return_margin=True)
        lo = _bands(coarse, left.shape, BAND, nd, config.band_margin)
        fine, margin = _match(left, right, nd, hints, config, lo)
        # The band is narrow: the whole curve's sharpness is the coarse level's.
        margin = np.minimum(margin, cv2.resize(coarse_margin, (w, h), interpolation=cv2.INTER_NEAREST))
        if config.coarse_validity:
            fine[~np.isfinite(cv2.resize(coarse, (w, h), interpolation=cv2.INTER_NEAREST))] = np.nan
    else:
        fine, margin = _match(left, right, nd, hints, config, lo)
    if return_margin:
        margin[~np.isfinite(fine)] = 0.0
        return fine, margin
    return fine


def _match(left, right, nd, hints, config, lo):
    """One level: the full range (``lo`` None) or each pixel's band starting at ``lo``."""
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    cl, cr = _census(left, r), _census(right, r)
    br = config.block // 2
    mult = np.int32(round(COST_SCALE / ((2 * br + 1) ** 2 * nbits) * 65536))
    half = np.int16(nbits // 2)
    lam, sigma = np.float32(config.gsm.lam), np.float32(config.gsm.sigma)
    p1, p2 = np.int16(round(config.p1 * COST_SCALE)), np.int16(round(config.p2 * COST_SCALE))
    edge = np.float32(config.edge_scale)
    uniqueness, lr = np.float32(config.uniqueness), np.float32(config.lr_max_diff)
    border = np.int32(r + br if config.drop_border else 0)
    if lo is not None:
        cost = np.empty((left.shape[0], left.shape[1], BAND), np.int16)
        _band_costs(cl, cr, hints, lo, nd, half, br, mult, lam, sigma, cost)
        return _select(_band_sweeps(cost, lo, left, p1, p2, edge), lo, nd, uniqueness, lr, border)
    # One (H, W, D) int16 volume: the sum of the 8 paths' costs. Matching costs are computed on the
    # fly, row by row, in each of the two sweeps.
    with _path_sum_buffer((left.shape[0], left.shape[1], nd)) as acc:
        acc[:] = 0
        _sweep(cl, cr, left, hints, nd, half, br, mult, lam, sigma, p1, p2, edge, 1, True, acc)
        _sweep(cl, cr, left, hints, nd, half, br, mult, lam, sigma, p1, p2, edge, -1, False, acc)
        return _select(acc, np.zeros(left.shape, np.int32), nd, uniqueness, lr, border)
