"""Guided SGM's aggregation: the 8 path recurrences, over the whole range in two sweeps (down and
up), or over each pixel's band at the fine level of coarse-to-fine matching."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

from monobino.stereo.sgm.costs import BAND, _OUT_OF_BAND, _column_sums, _cost_px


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
