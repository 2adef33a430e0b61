"""Guided SGM's answer from the path sums: winner-take-all, uniqueness, left–right check, subpixel
and the cost margin."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _select(acc, lo, nd, uniqueness, lr_max_diff, border, whole_range=False):
    """Winner-take-all with a uniqueness test, a left-right check and a parabola subpixel fit, over
    each pixel's band of ``acc`` (lo = 0 and a band of nd: the whole range). A match less than
    ``border`` pixels inside the right image's left edge is dropped. Returns the disparity and each
    answer's cost margin: (second best away from the winner's neighbours − best) / second best.

    The winners are found with vectorised minima of packed int32 keys ``(cost + 2^15) << 10 | k``
    (the smallest cost, then the smallest k), not with branches. A winner at the edge of its band,
    where the band does not end the search range, is no minimum of the band: rejected.

    ``whole_range``: ``lo`` is 0 everywhere, and each right column's best left pixel (the left–right
    check) is a minimum along the volume's diagonal, gathered in registers, instead of a scatter of
    every left pixel's keys into that column (a chain of loads and stores through memory).
    """
    h, w = acc.shape[:2]
    nk = min(acc.shape[2], nd)  # a whole-range volume may be padded beyond nd
    disp = np.full((h, w), np.nan, np.float32)
    margin = np.zeros((h, w), np.float32)
    big = np.int32(0x7FFFFFFF)
    for y in nb.prange(h):
        best_r = np.empty(w, np.int32)
        for q in range(w):
            best_r[q] = big
        if whole_range:
            for q in range(w):
                m = big
                for d in range(min(nk, w - q)):
                    m = min(m, ((np.int32(acc[y, q + d, d]) + 32768) << 10) | d)
                best_r[q] = m
        else:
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
