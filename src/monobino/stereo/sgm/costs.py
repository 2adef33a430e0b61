"""Guided SGM's matching costs: census codes, their Hamming costs block-averaged in int16,
GSM-modulated at the hints; over the whole range (one (H, W, D) volume) or over each pixel's band
of :data:`BAND` disparities."""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from monobino.stereo.sgm.simd import LANES, WIDE, gsm_lanes, hamming_add, hamming_store, popcount


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _census_padded(pad, r, h, w):
    """Census codes of the padded image, a row at a time: each neighbour's comparison is one pass
    along the row, which vectorises."""
    out = np.empty((h, w), np.uint64)
    for y in nb.prange(h):
        code = out[y]
        code[:] = 0
        centre = pad[y + r, r:r + w]
        for dy in range(2 * r + 1):
            for dx in range(2 * r + 1):
                if dy == r and dx == r:
                    continue
                row = pad[y + dy, dx:dx + w]
                for x in range(w):
                    code[x] = (code[x] << np.uint64(1)) | np.uint64(row[x] < centre[x])
    return out


def _census(img: np.ndarray, r: int) -> np.ndarray:
    """(H, W) uint64 census codes of a (2r+1)² window (replicated borders): bit set where a
    neighbour is darker than the centre, neighbours in row-major order."""
    pad = cv2.copyMakeBorder(np.ascontiguousarray(img, dtype=np.float32), r, r, r, r, cv2.BORDER_REPLICATE)
    return _census_padded(pad, r, img.shape[0], img.shape[1])


# Costs are integers in int16: the census cost as a fraction of the bits, block-averaged, times
# COST_SCALE. Path costs stay within [-(lam - 1) COST_SCALE, COST_SCALE + P2] and their sum over
# 8 paths within int16 (checked by the caller). Integer lanes vectorise twice as wide as float32
# and, measured here, run a path step 9x faster.
COST_SCALE = 300


# Coarse to fine: at the fine level each pixel searches its own band lo[y, x] .. lo[y, x] + K - 1 of
# absolute disparities (K = BAND), around twice the coarse level's answer. The costs are those of
# the whole range (monobino.stereo.sgm.paths has the path recurrence); a path step compares the
# disparities that the two neighbours' bands share, and a disparity outside the previous pixel's
# band is reachable only by the large step (min + P2). With one band covering the whole range this
# is the full matcher, exactly.
_OUT_OF_BAND = np.int16(20000)  # + P1 still fits int16
BAND = LANES
"""Disparities searched per pixel at the fine level: one vector (:mod:`monobino.stereo.sgm.simd`)."""


@nb.njit(inline="always", boundscheck=False)
def _band_rows(cl, cr, ys, xx, l0, half, col, negate):
    """col[k] ±= the census Hamming count of left pixel (ys, xx) at disparity l0 + k, for each row
    ys of ``ys`` (``negate``: subtracted). A disparity without a right pixel (l0 + k > xx) counts
    ``half``."""
    w = cl.shape[1]
    if xx - l0 >= BAND - 1:  # the whole band has right pixels: one vector per row
        for yy in ys:
            hamming_add(cl[yy, xx], cr, yy * w + xx - l0 - (BAND - 1), col, 0, negate)
        return
    sign = -1 if negate else 1
    top = max(xx - l0 + 1, 0)  # d = l0 + k <= xx has a right pixel
    for yy in ys:
        a = cl[yy, xx]
        for k in range(top):
            col[k] += sign * np.int32(popcount(a ^ cr[yy, xx - l0 - k]))
        for k in range(top, BAND):
            col[k] += sign * half


@nb.njit(inline="always", boundscheck=False)
def _band_column(cl, cr, y, xx, l0, br, half, cols, col_l0, col_y):
    """cols[xx] = the census Hamming counts of left pixel column xx summed over rows y - br .. y + br
    (replicated borders), at disparities l0 + k: kept from the pixel before that needed it at the
    same band, slid down one row from row y - 1 (one row in, one out), or summed afresh."""
    h = cl.shape[0]
    col = cols[xx]
    if col_l0[xx] == l0 and col_y[xx] == y:
        return col
    if col_l0[xx] == l0 and col_y[xx] == y - 1:
        _band_rows(cl, cr, (min(y + br, h - 1),), xx, l0, half, col, False)
        _band_rows(cl, cr, (max(y - br - 1, 0),), xx, l0, half, col, True)
    else:
        col[:] = 0
        for j in range(-br, br + 1):
            _band_rows(cl, cr, (min(max(y + j, 0), h - 1),), xx, l0, half, col, False)
    col_l0[xx], col_y[xx] = l0, y
    return col


@nb.njit(inline="always")
def _gsm_reach(lam, sigma):
    """How far from a hint GSM can move a cost, disparity pixels: beyond, lam exp(-t^2 / 2 sigma^2)
    times the largest score S is at most 0.45, so that the rounded C' is S exactly (what the
    formula gives there too, computed or not). At most 7 sigma."""
    if lam * COST_SCALE <= 0.45:
        return 0.0
    return min(7.0 * sigma, sigma * np.sqrt(2.0 * np.log(lam * COST_SCALE / 0.45)))


@nb.njit(inline="always", boundscheck=False)
def _gsm_band(out, n, l0, g, nd, lam, sigma, reach):
    """GSM at a pixel with hint g, on its ``n`` costs ``out[k]`` of disparities l0 + k: the score
    S - C becomes C' = S - lam exp(-(d - g)^2 / 2 sigma^2) (S - C), rounded; computed within
    ``reach`` of g (:func:`_gsm_reach`), C' = S beyond. A hint beyond the search range ``nd`` (a near
    surface, a scaled training crop) leaves every cost at S. Eight disparities at a time by a
    float32 exponential (:func:`monobino.stereo.sgm.simd.gsm_lanes`), exactly (float64 ``exp``)
    where its rounding could differ, so the costs are those of the exact formula."""
    k0 = min(max(max(0, int(np.ceil(g - reach))) - l0, 0), n)
    k1 = min(max(min(nd, int(np.floor(g + reach)) + 1) - l0, k0), n)
    for k in range(k0):
        out[k] = COST_SCALE
    for k in range(k1, n):
        out[k] = COST_SCALE
    for k in range(k0, k1, LANES):
        unsure = gsm_lanes(out, k, l0 + k, g, lam, sigma, min(LANES, k1 - k), COST_SCALE)
        while unsure:
            i = k + _lowest_bit(unsure)
            unsure &= unsure - 1
            d = l0 + i
            f = np.float32(lam * np.exp(-((d - g) ** 2) / (2 * sigma * sigma)))
            out[i] = np.int16(np.floor(np.float32(COST_SCALE) - f * np.float32(COST_SCALE - out[i]) + np.float32(0.5)))


@nb.njit(inline="always")
def _lowest_bit(m):
    """Index of the lowest set bit of m > 0."""
    i = 0
    while not (m >> i) & 1:
        i += 1
    return i


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _band_costs(cl, cr, hints, lo, nd, half, br, mult, lam, sigma, cost, chunks):
    """(H, W, K) int16 block-averaged census costs of each pixel's band, GSM-modulated at hints:
    band index k holds disparity lo[y, x] + k, the value of the whole-range volume
    (:func:`_full_costs`) at that disparity. The image is cut into ``chunks`` bands of rows,
    matched in parallel. Along a run of pixels with the same band the block sum slides along the
    row (one column in, one out); a column's sum over the block's rows slides down from the row
    above where its pixel's band is the same there (:func:`_band_column`)."""
    h, w, nk = cost.shape
    step = (h + chunks - 1) // chunks
    reach = _gsm_reach(lam, sigma)
    for c in nb.prange(chunks):
        y0, y1 = c * step, min(h, (c + 1) * step)
        cols = np.empty((w, BAND), np.int32)
        col_l0 = np.full(w, -1, np.int64)
        col_y = np.full(w, -2, np.int64)
        s = np.zeros(BAND, np.int32)
        for y in range(y0, y1):
            for x in range(w):
                l0 = lo[y, x]
                if x > 0 and l0 == lo[y, x - 1]:
                    s += _band_column(cl, cr, y, min(x + br, w - 1), l0, br, half, cols, col_l0, col_y)
                    s -= _band_column(cl, cr, y, max(x - br - 1, 0), l0, br, half, cols, col_l0, col_y)
                else:
                    s[:] = 0
                    for i in range(-br, br + 1):
                        s += _band_column(cl, cr, y, min(max(x + i, 0), w - 1), l0, br, half, cols, col_l0, col_y)
                out = cost[y, x]
                for k in range(nk):
                    out[k] = np.int16((s[k] * mult + 32768) >> 16)
                g = hints[y, x]
                if np.isfinite(g):
                    _gsm_band(out, nk, l0, g, nd, lam, sigma, reach)


@nb.njit(inline="always", boundscheck=False)
def _raw_row(cl, cr, y, nd, half, out):
    """out (W, nd) int16: the census Hamming counts of each left pixel of row y against right
    pixels x - d (``half`` where x - d < 0), eight disparities per vector where all have a pixel."""
    w = cl.shape[1]
    for x in range(w):
        a = cl[y, x]
        top = min(nd, x + 1)
        d = 0
        while d + LANES <= top:
            hamming_store(a, cr, y * w + x - d - (LANES - 1), out, x * nd + d)
            d += LANES
        for dd in range(d, top):
            out[x, dd] = np.int16(popcount(a ^ cr[y, x - dd]))
        for dd in range(top, nd):
            out[x, dd] = half


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _full_costs(cl, cr, hints, nd, half, br, mult, lam, sigma, chunks):
    """(H, W, D') int16 cost volume of the whole range, padded with :data:`_OUT_OF_BAND` to D', a
    multiple of :data:`monobino.stereo.sgm.simd.WIDE` (:func:`monobino.stereo.sgm.paths._full_paths`):
    the census costs summed over the block (replicated borders), in COST_SCALE units
    (``round(block sum * mult / 2^16)``), GSM-modulated where a pixel has a hint. The image is cut
    into ``chunks`` bands of rows, matched in parallel; within a band each row's Hamming counts are
    computed once (a ring of the block's rows), the block's column sums slide down the rows and its
    box slides along each row."""
    h, w = cl.shape
    cost = np.empty((h, w, (nd + WIDE - 1) // WIDE * WIDE), np.int16)
    cost[:, :, nd:] = _OUT_OF_BAND
    step = (h + chunks - 1) // chunks
    reach = _gsm_reach(lam, sigma)
    ring_rows = 2 * br + 2
    for c in nb.prange(chunks):
        y0, y1 = c * step, min(h, (c + 1) * step)
        if y0 >= y1:
            continue
        ring = np.empty((ring_rows, w, nd), np.int16)  # row r's counts at (r + ring_rows) % ring_rows
        vsum = np.zeros((w, nd), np.int16)
        for r in range(y0 - br, y0 + br + 1):
            raw = ring[(r + ring_rows) % ring_rows]
            _raw_row(cl, cr, min(max(r, 0), h - 1), nd, half, raw)
            for x in range(w):
                for d in range(nd):
                    vsum[x, d] += raw[x, d]
        s = np.empty(nd, np.int32)
        for y in range(y0, y1):
            if y > y0:
                new, old = ring[(y + br + ring_rows) % ring_rows], ring[(y - br - 1 + ring_rows) % ring_rows]
                _raw_row(cl, cr, min(y + br, h - 1), nd, half, new)
                for x in range(w):
                    for d in range(nd):
                        vsum[x, d] += new[x, d] - old[x, d]
            s[:] = 0
            for i in range(-br, br + 1):
                xi = min(max(i, 0), w - 1)
                for d in range(nd):
                    s[d] += vsum[xi, d]
            for x in range(w):
                if x > 0:
                    xin, xout = min(x + br, w - 1), max(x - br - 1, 0)
                    for d in range(nd):
                        s[d] += vsum[xin, d] - vsum[xout, d]
                out = cost[y, x]
                for d in range(nd):
                    out[d] = np.int16((s[d] * mult + 32768) >> 16)
                g = hints[y, x]
                if np.isfinite(g):
                    _gsm_band(out, nd, 0, g, nd, lam, sigma, reach)
    return cost
