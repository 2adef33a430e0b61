"""Guided SGM's aggregation: the 8 path recurrences, over the whole range in two sweeps (down and
up), or over each pixel's band at the fine level of coarse-to-fine matching."""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numba as nb
import numpy as np

from monobino.stereo.sgm.costs import _OUT_OF_BAND
from monobino.stereo.sgm.simd import (LANES, WIDE, band_min, band_start, band_step, band_sum4, wide_min, wide_start,
                                      wide_step, wide_sum4)


@nb.njit(inline="always")
def _p2(grey, y0, x0, y1, x1, p1, p2, edge_scale):
    """The large penalty between two neighbours, lowered across a grey-level edge."""
    return np.int16(max(p1 + 1, np.floor(np.float32(p2) / (1 + abs(grey[y0, x0] - grey[y1, x1]) / edge_scale))))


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


@nb.njit(inline="always")
def _previous(p, y, x, dy, first):
    """Path ``p`` (0: along the row, 1-3: from the previous row) of pixel (y, x) in the pass ``dy``:
    its previous pixel (ys, xs), and the parities that index the path buffers, this pixel's and
    the previous one's (a path along the row by column, the others by row)."""
    if p == 0:
        return y, x - dy, x & 1, (x - dy) & 1
    return y - dy, x - _DIRECTIONS[first + p, 1], y & 1, 1 - (y & 1)


@nb.njit(inline="always")
def _destinations(x, y, w, pad, lane0):
    """Where pixel (y, x)'s four path vectors of a pass go in the path buffer (4, 2, W, pad), flat,
    at lane ``lane0``: along the row by the column's parity, the others by the row's."""
    return (((0 * 2 + (x & 1)) * w + x) * pad + lane0, ((1 * 2 + (y & 1)) * w + x) * pad + lane0,
            ((2 * 2 + (y & 1)) * w + x) * pad + lane0, ((3 * 2 + (y & 1)) * w + x) * pad + lane0)


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _band_paths(cost, lo, p2maps, dy, p1, acc):
    """acc = the sum of the four paths that run down (``dy`` = 1: from above and from the left) or
    up (-1: from below and from the right), in one pass over the rows. ``p2maps`` (8, H, W) are the
    large penalties of :data:`_DIRECTIONS` (:func:`_p2_maps`).

    A path step compares the disparities that the two neighbours' bands share; one outside the
    previous pixel's band is reachable only by the large step. Path vectors are padded (3K + 4): the
    band at K + 2 .. 2K + 1, :data:`_OUT_OF_BAND` around it (written once), so that any shift of the
    bands is read as one vector, without branches (:mod:`monobino.stereo.sgm.simd`)."""
    h, w, nk = cost.shape
    first = 0 if dy == 1 else 4  # _DIRECTIONS[first]: along the row; the next three: from the previous row
    pad = 3 * nk + 4
    # One padded vector per path and pixel: along the row by the column's parity, the three from
    # the previous row by the row's parity.
    buf = np.full((4, 2, w, pad), _OUT_OF_BAND, np.int16)
    for i in range(h):
        y = i if dy == 1 else h - 1 - i
        for t in range(w):
            x = t if dy == 1 else w - 1 - t
            at = (y * w + x) * nk  # this pixel's band in cost and acc
            for p in range(4):
                ys, xs, par, prev_par = _previous(p, y, x, dy, first)
                dst = ((p * 2 + par) * w + x) * pad + nk + 2
                if 0 <= ys < h and 0 <= xs < w:
                    src = ((p * 2 + prev_par) * w + xs) * pad
                    o = nk + 2 + min(max(lo[y, x] - lo[ys, xs], -nk - 1), nk + 1)  # buf[src + o + k]: lo[y, x] + k
                    m = band_min(buf, src + nk + 2, _OUT_OF_BAND)
                    band_step(buf, src + o, dst, cost, at, m, p1, np.int16(m + p2maps[first + p, y, x]))
                else:
                    band_start(cost, at, buf, dst)
            band_sum4(buf, *_destinations(x, y, w, pad, nk + 2), acc, at, True)


_POOL: dict[int, ThreadPoolExecutor] = {}
"""The two threads that run the downward and the upward paths (numba kernels that release the GIL),
by process: started once, as starting a thread costs ~1.7 ms on a small VM, 4 per frame; a forked
process (a data-loading worker) starts its own, as it inherits the pool but not its threads."""


def _both_ways(kernel, down_args, up_args):
    """``kernel(*down_args)`` and ``kernel(*up_args)`` at once, in :data:`_POOL`'s two threads; one
    after the other where numba may use one thread (``MONOBINO_THREADS=1``, a data-loading worker)."""
    if nb.get_num_threads() < 2:
        kernel(*down_args)
        kernel(*up_args)
        return
    pool = _POOL.get(os.getpid())
    if pool is None:
        _POOL.clear()
        pool = _POOL[os.getpid()] = ThreadPoolExecutor(2, thread_name_prefix="sgm-paths")
    for f in [pool.submit(kernel, *args) for args in (down_args, up_args)]:
        f.result()


def stop_path_threads() -> None:
    """Join :data:`_POOL`'s threads (a process that is about to end, e.g. a training rank); the next
    guided SGM call starts them again."""
    for pool in _POOL.values():
        pool.shutdown(wait=True)
    _POOL.clear()


def _band_sweeps(cost, lo, grey, p1, p2, edge_scale):
    """(H, W, K) int16 sum of the 8 paths at the fine level: the four that run down in one thread,
    the four that run up in another."""
    if cost.shape[2] != LANES:
        raise ValueError(f"band paths: a band of {LANES} disparities (one vector), got {cost.shape[2]}")
    p2maps = _p2_maps(grey, p1, p2, edge_scale)
    down, up = np.empty_like(cost), np.empty_like(cost)
    _both_ways(_band_paths, (cost, lo, p2maps, 1, p1, down), (cost, lo, p2maps, -1, p1, up))
    down += up
    return down


@nb.njit(cache=True, boundscheck=False, nogil=True)
def _full_paths(cost, p2maps, dy, p1, acc, add):
    """The whole range's four paths that run down (``dy`` = 1: from above and from the left) or up
    (-1: from below and from the right), in one pass over the rows: acc = their sum (``add``: acc +=).

    ``cost`` (H, W, D') holds the range padded to D', a multiple of :data:`WIDE`, with
    :data:`_OUT_OF_BAND`: padded lanes stay at least that large along every path, so they are
    never a path's minimum nor a real lane's better neighbour, and each step is D' / WIDE whole
    vectors (:mod:`monobino.stereo.sgm.simd`). Path vectors are padded by one more lane at each end."""
    h, w, ndp = cost.shape
    first = 0 if dy == 1 else 4  # _DIRECTIONS[first]: along the row; the next three: from the previous row
    pad = ndp + 2
    # One padded vector per path and pixel: along the row by the column's parity, the three from
    # the previous row by the row's parity.
    buf = np.full((4, 2, w, pad), _OUT_OF_BAND, np.int16)
    for i in range(h):
        y = i if dy == 1 else h - 1 - i
        for t in range(w):
            x = t if dy == 1 else w - 1 - t
            at = (y * w + x) * ndp
            for p in range(4):
                ys, xs, par, prev_par = _previous(p, y, x, dy, first)
                dst = ((p * 2 + par) * w + x) * pad + 1
                if 0 <= ys < h and 0 <= xs < w:
                    src = ((p * 2 + prev_par) * w + xs) * pad + 1
                    m = _OUT_OF_BAND
                    for j in range(0, ndp, WIDE):
                        m = wide_min(buf, src + j, m)
                    far = np.int16(m + p2maps[first + p, y, x])
                    for j in range(0, ndp, WIDE):
                        wide_step(buf, src + j, dst + j, cost, at + j, m, p1, far)
                else:
                    for j in range(0, ndp, WIDE):
                        wide_start(cost, at + j, buf, dst + j)
            d0, d1, d2, d3 = _destinations(x, y, w, pad, 1)
            for j in range(0, ndp, WIDE):
                wide_sum4(buf, d0 + j, d1 + j, d2 + j, d3 + j, acc, at + j, not add)


_SWEEPS_IN_PARALLEL_BYTES = 64 << 20
"""A cost volume up to this size gets its two sweeps in two threads (each into a volume of its own);
a larger one (the whole range of a large image, coarse to fine turned off) gets them one after the
other into one volume."""


def _full_sweeps(cost, grey, p1, p2, edge_scale):
    """(H, W, D') int16 sum of the 8 paths over the whole range, padded to D' as ``cost``
    (:func:`_full_paths`; the padded lanes hold no sum): the four that run down and the four that
    run up, in two threads (:data:`_SWEEPS_IN_PARALLEL_BYTES`)."""
    p2maps = _p2_maps(grey, p1, p2, edge_scale)
    acc = np.empty_like(cost)
    if cost.nbytes > _SWEEPS_IN_PARALLEL_BYTES:
        _full_paths(cost, p2maps, 1, p1, acc, False)
        _full_paths(cost, p2maps, -1, p1, acc, True)
        return acc
    up = np.empty_like(cost)
    _both_ways(_full_paths, (cost, p2maps, 1, p1, acc, False), (cost, p2maps, -1, p1, up, False))
    acc += up
    return acc
