"""Guided semi-global matching: GSM applied to a classical census cost volume, then SGM.

The census Hamming cost ``C ∈ [0, 1]`` becomes a score ``S = 1 - C ≥ 0``; GSM peaks the scores
at the hints (the formula of :func:`monobino.stereo.gsm.gsm_modulate`), and ``1 - S'`` is
aggregated by SGM along 8 paths. Only the hinted pixels' costs change, but their advantage spreads
to the neighbours through the smoothness terms: hints at 10% of the pixels steer the whole surface.

Memory is one (H, W, D) int16 volume, the sum of the paths (0.5 GB at 1280×960 with 208
disparities): the matching costs are integers (``C`` × :data:`COST_SCALE`), computed on the fly row
by row in each of two sweeps (down: the three paths from above and the two along the row; up: the
three from below), never stored as a volume.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass, field

import cv2
import numba as nb
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.stereo.gsm import GSMConfig


@dataclass(frozen=True)
class GuidedSGMConfig:
    """Guided SGM parameters. Costs are census Hamming distances as a fraction of the bits."""

    census_radius: int = 3
    """Census window half-size (7×7 by default)."""
    block: int = 5
    """Census costs are averaged over a block×block box before aggregation (1 = off)."""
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
        lo = max(0, int(np.ceil(g - 7 * sigma)))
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


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _select(acc, uniqueness, lr_max_diff):
    """Winner-take-all with a uniqueness test, a left-right check and a parabola subpixel fit.

    The winners are found with vectorised minima of packed int32 keys ``(cost + 2^15) << 10 | d``
    (the smallest cost, then the smallest d), not with branches.
    """
    h, w, nd = acc.shape
    disp = np.full((h, w), np.nan, np.float32)
    big = np.int32(0x7FFFFFFF)
    for y in nb.prange(h):
        # Right-view winners from the same volume: pixel q of the right image sees (q + d, d).
        best_r = np.empty(w, np.int32)
        for q in range(w):
            best_r[q] = big
        for d in range(nd):
            for x in range(d, w):
                k = ((np.int32(acc[y, x, d]) + 32768) << 10) | d
                best_r[x - d] = min(best_r[x - d], k)
        for x in range(w):
            a = acc[y, x]
            kmin = big
            for d in range(nd):
                kmin = min(kmin, ((np.int32(a[d]) + 32768) << 10) | d)
            bd = kmin & 1023
            best = (kmin >> 10) - 32768
            second = np.int32(1 << 30)
            for d in range(nd):
                v = np.int32(a[d]) if abs(d - bd) > 1 else np.int32(1 << 30)
                second = min(second, v)
            if second - best < uniqueness * abs(second):
                continue
            if bd > x:
                continue
            sub = np.float32(bd)
            if 0 < bd < nd - 1:
                den = np.float32(a[bd - 1]) - 2 * np.float32(a[bd]) + np.float32(a[bd + 1])
                if den > 0:
                    sub = bd + 0.5 * (np.float32(a[bd - 1]) - np.float32(a[bd + 1])) / den
            if lr_max_diff > 0 and abs((best_r[x - bd] & 1023) - bd) > lr_max_diff:
                continue
            disp[y, x] = sub
    return disp


_BUFFER: list = []
_BUFFER_LOCK = threading.Lock()


@contextmanager
def _path_sum_buffer(shape: tuple[int, int, int]):
    """The (H, W, D) int16 path-sum volume, kept for the next frame of the same size: frame after
    frame, the half gigabyte at 1280×960 is neither allocated nor faulted in again. A second thread
    matching at the same time gets a volume of its own."""
    if not _BUFFER_LOCK.acquire(blocking=False):
        yield np.empty(shape, np.int16)
        return
    try:
        if not _BUFFER or _BUFFER[0].shape != shape:
            _BUFFER.clear()
            _BUFFER.append(np.empty(shape, np.int16))
        yield _BUFFER[0]
    finally:
        _BUFFER_LOCK.release()


def guided_sgm_disparity(left: np.ndarray, right: np.ndarray, num_disparities: int, hints: np.ndarray | None = None,
                         config: GuidedSGMConfig = GuidedSGMConfig()) -> np.ndarray:
    """Semi-global matching of a rectified pair, guided by sparse disparity hints.

    Args:
        left: (H, W) float32 in [0, 1], rectified left (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right (IR).
        num_disparities: search range ``0 .. num_disparities - 1``, pixels
            (:func:`monobino.reproject.disparity_range`).
        hints: (H, W) float32 hint disparity ``d'_m``, pixels, NaN = no hint; None = plain SGM.
        config: matching parameters.

    Returns:
        (H, W) float32 disparity, pixels, NaN = none.
    """
    check_image(left, "H W", name="left")
    check_image(right, "H W", name="right")
    check_same_size(left.shape, right.shape, "left", "right")
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    if nbits > 64:
        raise MonobinoError(f"sgm.census_radius: at most 3 (64-bit codes), got {r}")
    left = np.ascontiguousarray(left, dtype=np.float32)
    if not 1 <= num_disparities <= 1024:
        raise ValueError(f"num_disparities: must be in 1..1024, got {num_disparities}")
    nd = int(num_disparities)
    if hints is None:
        hints = np.full(left.shape, np.nan, np.float32)
    check_same_size(left.shape, hints.shape, "left", "hints")
    hints = np.ascontiguousarray(hints, dtype=np.float32)
    cl, cr = _census(left, r), _census(np.ascontiguousarray(right, dtype=np.float32), r)
    br = max(config.block, 1) // 2
    mult = np.int32(round(COST_SCALE / ((2 * br + 1) ** 2 * nbits) * 65536))
    half = np.int16(nbits // 2)
    lam, sigma = np.float32(config.gsm.lam), np.float32(config.gsm.sigma)
    if not 0 <= config.p1 <= config.p2 or config.gsm.lam < 1 or \
            8 * max(COST_SCALE * (1 + config.p2), (config.gsm.lam - 1) * COST_SCALE) > 32767:
        raise MonobinoError(f"sgm.p1, sgm.p2, sgm.gsm.lam: the 8-path sums must fit int16 (0 <= p1 <= p2 <= 12.6, "
                            f"1 <= lam <= 14.6), got {config.p1}, "
                            f"{config.p2}, {config.gsm.lam}")
    p1, p2 = np.int16(round(config.p1 * COST_SCALE)), np.int16(round(config.p2 * COST_SCALE))
    edge = np.float32(config.edge_scale)
    # One (H, W, D) int16 volume: the sum of the 8 paths' costs. Matching costs are computed on the
    # fly, row by row, in each of the two sweeps.
    with _path_sum_buffer((left.shape[0], left.shape[1], nd)) as acc:
        acc[:] = 0
        _sweep(cl, cr, left, hints, nd, half, br, mult, lam, sigma, p1, p2, edge, 1, True, acc)
        _sweep(cl, cr, left, hints, nd, half, br, mult, lam, sigma, p1, p2, edge, -1, False, acc)
        return _select(acc, np.float32(config.uniqueness), np.float32(config.lr_max_diff))
