"""Guided SGM's matching costs: census codes, their Hamming costs block-averaged in int16 (computed
on the fly row by row, never stored as a volume), GSM-modulated at the hints; over the whole range
or over each pixel's band of :data:`BAND` disparities."""

from __future__ import annotations


import cv2
import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic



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


@nb.njit(inline="always")
def _gsm(c, d, g, lam, sigma):
    """GSM on the score S - C at disparity d of a pixel with hint g: C' = S - lam exp(-(d - g)^2 /
    2 sigma^2) (S - C), rounded (the caller leaves C' = S beyond 7 sigma)."""
    f = np.float32(lam * np.exp(-((d - g) ** 2) / (2 * sigma * sigma)))
    return np.int16(np.floor(np.float32(COST_SCALE) - f * np.float32(COST_SCALE - c) + np.float32(0.5)))


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _full_costs(cl, cr, hints, nd, half, br, mult, lam, sigma, chunks):
    """(H, W, nd) int16 cost volume of the whole range: :func:`_cost_px` at every pixel. The image is
    cut into ``chunks`` bands of rows, matched in parallel; within a band the block's column sums
    slide down the rows (one row in, one out) and its box slides along each row."""
    h, w = cl.shape
    cost = np.empty((h, w, nd), np.int16)
    step = (h + chunks - 1) // chunks
    for c in nb.prange(chunks):
        y0, y1 = c * step, min(h, (c + 1) * step)
        if y0 >= y1:
            continue
        vsum = np.empty((w, nd), np.int16)
        tmp = np.empty(nd, np.int16)
        s = np.empty(nd, np.int32)
        for x in range(w):
            _row_sums(cl, cr, y0, x, nd, half, br, tmp, vsum[x])
        for y in range(y0, y1):
            if y > y0:
                for x in range(w):
                    _advance_px(cl, cr, y - 1, 1, x, nd, half, br, tmp, vsum[x])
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
                    # Beyond 7 sigma the Gaussian times the largest score is below half a unit: C' = S
                    # exactly. A hint beyond the search range (a near surface, a scaled training crop)
                    # leaves every cost at S.
                    glo = min(max(0, int(np.ceil(g - 7 * sigma))), nd)
                    ghi = min(nd, int(np.floor(g + 7 * sigma)) + 1)
                    for d in range(nd):
                        out[d] = _gsm(out[d], d, g, lam, sigma) if glo <= d < ghi else COST_SCALE
    return cost
