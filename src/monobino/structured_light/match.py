"""Row block matching of binary images by Hamming distance (SAD of 0/1 pixels), one pass, subpixel.

The cost of a window is kept as running column sums (one row in, one row out) and running
window sums along the row (one column in, one column out), the structure of OpenCV's StereoBM.
Each cost is packed with its hypothesis index into one small integer, ``(cost << bits) | k``, so
a single vectorised minimum finds both the best cost and its hypothesis.
"""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match(a, b, r, ndisp, bits, keys_scratch, mask_scratch, max_cost, uniqueness, disp, cost):
    H, W = disp.shape
    Wp = W + 2 * r
    nstrips = keys_scratch.shape[0]
    rows_per = (H + nstrips - 1) // nstrips
    low = (1 << bits) - 1
    big = keys_scratch.dtype.type(-1)  # all ones: larger than any key
    for s in nb.prange(nstrips):
        y0 = s * rows_per
        y1 = min(H, y0 + rows_per)
        if y0 >= y1:
            continue
        cs = np.zeros((Wp, ndisp), np.int16)
        keys = keys_scratch[s]
        mask = mask_scratch[s]
        kt = keys.dtype.type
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
                    cost[y, x] = c0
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
                cost[y, x] = c0
                if (c2 - c0) < uniqueness * c2:
                    disp[y, x] = np.nan
                    continue
                cm = float(keys[kb - 1] >> bits)
                cp = float(keys[kb + 1] >> bits)
                # Equiangular (V-shaped) fit: the right model for a sum of absolute differences.
                den = max(cm, cp) - c0
                delta = 0.0 if den <= 0 else 0.5 * (cm - cp) / den
                disp[y, x] = kb + delta


def block_match(live: np.ndarray, ref: np.ndarray, t_min: int, n_hyp: int, radius: int,
                max_cost: float, uniqueness: float, threads: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Match each live pixel's window against reference windows shifted along the row.

    Args:
        live, ref: (H, W) uint8 in {0, 1}, the binarised live and reference images.
        t_min: first shift, pixels; hypothesis k compares live column x with reference column
            ``x + t_min + k``.
        n_hyp: number of hypotheses (integer shifts).
        radius: window half-size (window side ``2 radius + 1``).
        max_cost: largest accepted cost, as a fraction of the window's pixels.
        uniqueness: the second-best cost (away from the best's neighbours) must exceed the best
            by this fraction of itself.
        threads: row strips to run in parallel (0 = numba's thread count).

    Returns:
        shift: (H, W) float32, subpixel ``t`` (reference column minus live column), NaN = rejected;
        cost: (H, W) int32, best Hamming cost of the window.
    """
    H, W = live.shape
    r = radius
    a = np.full((H + 2 * r, W + 2 * r), 3, np.uint8)
    a[r:r + H, r:r + W] = live
    # b[yy, xp + k] holds reference column (xp - r + t_min + k); outside the image: never matches.
    b = np.full((H + 2 * r, W + 2 * r + n_hyp - 1), 2, np.uint8)
    c0 = max(0, t_min - r)
    c1 = min(W, W + r + t_min + n_hyp - 1)
    b[r:r + H, c0 - t_min + r:c1 - t_min + r] = ref[:, c0:c1]
    bits = max(1, int(np.ceil(np.log2(n_hyp))))
    area = (2 * r + 1) ** 2
    dtype = np.uint16 if (area << bits) + (1 << bits) < 65535 else np.uint32
    n_strips = max(1, threads or nb.get_num_threads()) * 2
    keys = np.zeros((n_strips, n_hyp), dtype)
    mask = np.zeros((n_strips, n_hyp), dtype)
    disp = np.empty((H, W), np.float32)
    cost = np.empty((H, W), np.int32)
    _match(a, b, r, n_hyp, bits, keys, mask, int(max_cost * area), float(uniqueness), disp, cost)
    disp += np.float32(t_min)
    return disp, cost
