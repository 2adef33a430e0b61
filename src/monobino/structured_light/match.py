"""Row block matching of binary images by Hamming distance (SAD of 0/1 pixels), one pass, subpixel.

The cost of a window is kept as running column sums (one row in, one row out) and running
window sums along the row (one column in, one column out), the structure of OpenCV's StereoBM.
Each cost is packed with its hypothesis index into one small integer, ``(cost << bits) | k``, so
a single vectorised minimum finds both the best cost and its hypothesis.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(inline="always", fastmath=True, boundscheck=False)
def _match_impl(a, b, r, ndisp, bits, kt, nstrips, max_cost, uniqueness, disp):
    H, W = disp.shape
    Wp = W + 2 * r
    rows_per = (H + nstrips - 1) // nstrips
    low = (1 << bits) - 1
    big = kt(-1)  # all ones: larger than any key
    for s in nb.prange(nstrips):
        y0 = s * rows_per
        y1 = min(H, y0 + rows_per)
        if y0 >= y1:
            continue
        cs = np.zeros((Wp, ndisp), np.int16)
        keys = np.empty(ndisp, kt)
        mask = np.zeros(ndisp, kt)
        for yy in range(y0, y0 + 2 * r + 1):
            for xp in range(Wp):
                av = a[yy, xp]
                for k in range(ndisp):
                    cs[xp, k] += av != b[yy, xp + k]
        for y in range(y0, y1):
            if y > y0:
                yn = y + 2 * r
                yo = y - 1
                for xp in range(Wp):
                    an = a[yn, xp]
                    ao = a[yo, xp]
                    for k in range(ndisp):
                        cs[xp, k] += np.int16(an != b[yn, xp + k]) - np.int16(ao != b[yo, xp + k])
            for k in range(ndisp):
                keys[k] = kt(k)
            for xp in range(2 * r + 1):
                for k in range(ndisp):
                    keys[k] += kt(cs[xp, k] << bits)
            for x in range(W):
                if x > 0:
                    xn = x + 2 * r
                    xo = x - 1
                    for k in range(ndisp):
                        keys[k] += kt((cs[xn, k] - cs[xo, k]) << bits)
                m = keys[0]
                for k in range(1, ndisp):
                    m = min(m, keys[k])
                kb = int(m & low)
                c0 = int(m >> bits)
                if kb == 0 or kb == ndisp - 1 or c0 > max_cost:
                    disp[y, x] = np.nan
                    continue
                # Best cost away from the minimum's immediate neighbours (uniqueness test).
                mask[kb - 1] = big
                mask[kb] = big
                mask[kb + 1] = big
                m2 = big
                for k in range(ndisp):
                    m2 = min(m2, keys[k] | mask[k])
                mask[kb - 1] = 0
                mask[kb] = 0
                mask[kb + 1] = 0
                c2 = int(m2 >> bits)
                if (c2 - c0) < uniqueness * c2:
                    disp[y, x] = np.nan
                    continue
                cm = float(keys[kb - 1] >> bits)
                cp = float(keys[kb + 1] >> bits)
                # Equiangular (V-shaped) fit: the right model for a sum of absolute differences.
                den = max(cm, cp) - c0
                delta = 0.0 if den <= 0 else 0.5 * (cm - cp) / den
                disp[y, x] = kb + delta


# The packing shift is a compile-time constant in each variant: 7 bits of hypothesis index in
# 16-bit keys (up to 128 hypotheses, the fast path), 16 bits in 32-bit keys beyond.
@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match16(a, b, r, ndisp, nstrips, max_cost, uniqueness, disp):
    _match_impl(a, b, r, ndisp, 7, np.uint16, nstrips, max_cost, uniqueness, disp)


@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match32(a, b, r, ndisp, nstrips, max_cost, uniqueness, disp):
    _match_impl(a, b, r, ndisp, 16, np.uint32, nstrips, max_cost, uniqueness, disp)


def pad_reference(ref: np.ndarray, t_min: int, n_hyp: int, radius: int) -> np.ndarray:
    """The binarised reference laid out for :func:`block_match` (a device constant: compute once).

    Returns:
        (H + 2 radius, W + 2 radius + n_hyp - 1) uint8; element ``[yy, xp + k]`` holds reference
        column ``xp - radius + t_min + k`` of row ``yy - radius``, and 2 (never matches) outside.
    """
    H, W = ref.shape
    r = radius
    b = np.full((H + 2 * r, W + 2 * r + n_hyp - 1), 2, np.uint8)
    c0 = max(0, t_min - r)
    c1 = min(W, W + r + t_min + n_hyp - 1)
    b[r:r + H, c0 - t_min + r:c1 - t_min + r] = ref[:, c0:c1]
    return b


def block_match(live: np.ndarray, ref_padded: np.ndarray, t_min: int, n_hyp: int, radius: int,
                max_cost: float, uniqueness: float, wide_keys: bool = False) -> np.ndarray:
    """Match each live pixel's window against reference windows shifted along the row.

    Args:
        live: (H, W) uint8 in {0, 1}, the binarised live image.
        ref_padded: the binarised reference image from :func:`pad_reference` with the same
            ``t_min``, ``n_hyp`` and ``radius``.
        t_min: first shift, pixels; hypothesis k compares live column x with reference column
            ``x + t_min + k``.
        n_hyp: number of hypotheses (integer shifts).
        radius: window half-size (window side ``2 radius + 1``).
        max_cost: largest accepted cost, as a fraction of the window's pixels.
        uniqueness: the second-best cost (away from the best's neighbours) must exceed the best
            by this fraction of itself.
        wide_keys: always use the 32-bit keys (the 16-bit path is taken when it fits: at most 128
            hypotheses and a window of at most 511 pixels); both give the same result.

    Returns:
        (H, W) float32 subpixel shift ``t`` (reference column minus live column), NaN = rejected.
    """
    H, W = live.shape
    r = radius
    a = np.full((H + 2 * r, W + 2 * r), 3, np.uint8)
    a[r:r + H, r:r + W] = live
    b = ref_padded
    if b.shape != (H + 2 * r, W + 2 * r + n_hyp - 1):
        raise ValueError(f"block_match: ref_padded has shape {b.shape}; build it with pad_reference")
    area = (2 * r + 1) ** 2
    if n_hyp > 65536 or area > 65535:
        raise ValueError(f"block_match: at most 65536 hypotheses and a 255x255 window (got {n_hyp}, {2 * r + 1})")
    n_strips = nb.get_num_threads() * 2
    disp = np.empty((H, W), np.float32)
    fast = not wide_keys and n_hyp <= 128 and (area << 7) + 128 < 65536
    kernel = _match16 if fast else _match32
    kernel(a, b, r, n_hyp, n_strips, int(max_cost * area), float(uniqueness), disp)
    disp += np.float32(t_min)
    return disp
