"""Row block matching of binary images by Hamming distance (SAD of 0/1 pixels), one pass, subpixel.

The cost of a window is kept as running column sums (one row in, one row out) and running window
sums along the row (one column in, one column out), the structure of OpenCV's StereoBM. Each cost is packed with its hypothesis index into one small
integer, ``(cost << bits) | k``, so a single vectorised minimum finds both the best cost and its
hypothesis; the same pass keeps, for every reference column, the live pixel that matches it best,
which is the left–right (reference → live) check.

Only live pixels inside the image count: a window at the border is a partial window.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# Padding values: live pixels outside the image never count; reference pixels outside the
# reference never match a live pixel.
_LIVE_OUT = 3
_REF_OUT = 2


@nb.njit(inline="always", fastmath=True, boundscheck=False)
def _match_impl(a, b, r, ndisp, bits, kt, rbits, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf):
    H, W = disp.shape
    Wp = W + 2 * r
    rows_per = (H + nstrips - 1) // nstrips
    low = (1 << bits) - 1
    rlow = (1 << rbits) - 1
    big = kt(-1)  # all ones: larger than any key
    # Reverse keys (cost << rbits) | (x mod 2^rbits), from (cost << bits) | k with bits - rbits in {0, 1}.
    # Every operation in the hypothesis loops stays in the key type, so that they vectorise.
    hi = kt(~low)
    rshift = kt(bits - rbits)
    for s in nb.prange(nstrips):
        y0 = s * rows_per
        y1 = min(H, y0 + rows_per)
        if y0 >= y1:
            continue
        cs = np.zeros((Wp, ndisp), np.int16)
        keys = np.empty(ndisp, kt)
        mask = np.zeros(ndisp, kt)
        rbest = np.empty(W + ndisp, kt)
        kbest = np.empty(W, np.int32)
        ones = np.zeros(Wp, np.int32)  # dot pixels per column of the window
        for yy in range(y0, y0 + 2 * r + 1):
            for xp in range(Wp):
                av = a[yy, xp]
                if av == _LIVE_OUT:
                    continue
                ones[xp] += av
                for k in range(ndisp):
                    cs[xp, k] += av != b[yy, xp + k]
        for y in range(y0, y1):
            if y > y0:
                yn = y + 2 * r
                yo = y - 1
                for xp in range(Wp):
                    an = a[yn, xp]
                    ao = a[yo, xp]
                    ones[xp] += (an == 1) - (ao == 1)
                    if an != _LIVE_OUT and ao != _LIVE_OUT:
                        for k in range(ndisp):
                            cs[xp, k] += np.int16(an != b[yn, xp + k]) - np.int16(ao != b[yo, xp + k])
                    elif an != _LIVE_OUT:
                        for k in range(ndisp):
                            cs[xp, k] += np.int16(an != b[yn, xp + k])
                    elif ao != _LIVE_OUT:
                        for k in range(ndisp):
                            cs[xp, k] -= np.int16(ao != b[yo, xp + k])
            rows_in = min(y + r, H - 1) - max(y - r, 0) + 1
            for k in range(ndisp):
                keys[k] = kt(k)
            for xp in range(2 * r + 1):
                for k in range(ndisp):
                    keys[k] += kt(cs[xp, k] << bits)
            for c in range(W + ndisp):
                rbest[c] = big
            n_ones = 0
            for xp in range(2 * r + 1):
                n_ones += ones[xp]
            for x in range(W):
                if x > 0:
                    xn = x + 2 * r
                    xo = x - 1
                    n_ones += ones[xn] - ones[xo]
                    for k in range(ndisp):
                        keys[k] += kt((cs[xn, k] - cs[xo, k]) << bits)
                kbest[x] = -1
                if n_ones < min_ones:
                    # Too few dots in the window (dark, far, washed out): no match, and no claim
                    # on a reference column.
                    disp[y, x] = np.nan
                    continue
                # Reverse search: the best live pixel of each reference column, as (cost, x mod 2^rbits).
                xl = kt(x & rlow)
                for k in range(ndisp):
                    v = kt(kt(kt(keys[k] & hi) >> rshift) | xl)
                    rb = rbest[x + k]
                    rbest[x + k] = v if v < rb else rb
                m = keys[0]
                for k in range(1, ndisp):
                    m = min(m, keys[k])
                kb = int(m & low)
                c0 = int(m >> bits)
                n_in = rows_in * (min(x + r, W - 1) - max(x - r, 0) + 1)
                if kb == 0 or kb == ndisp - 1 or c0 > max_cost * n_in:
                    disp[y, x] = np.nan
                    continue
                # Best cost away from the minimum's immediate neighbours (uniqueness test).
                mask[kb - 1] = big
                mask[kb] = big
                mask[kb + 1] = big
                m2 = big
                for k in range(ndisp):
                    v = kt(keys[k] | mask[k])
                    m2 = v if v < m2 else m2
                mask[kb - 1] = 0
                mask[kb] = 0
                mask[kb + 1] = 0
                c2 = int(m2 >> bits)
                if (c2 - c0) < uniqueness * c2 or c2 == 0:
                    disp[y, x] = np.nan
                    continue
                cm = float(keys[kb - 1] >> bits)
                cp = float(keys[kb + 1] >> bits)
                # Equiangular (V-shaped) fit: the right model for a sum of absolute differences.
                den = max(cm, cp) - c0
                delta = 0.0 if den <= 0 else 0.5 * (cm - cp) / den
                disp[y, x] = kb + delta
                conf[y, x] = (c2 - c0) / c2
                kbest[x] = kb
            if lr_tol >= 0:
                half = (rlow + 1) // 2
                for x in range(W):
                    kb = kbest[x]
                    if kb < 0:
                        continue
                    dx = ((x & rlow) - int(rbest[x + kb] & rlow) + half) & rlow
                    if abs(dx - half) > lr_tol:
                        disp[y, x] = np.nan
                        conf[y, x] = 0.0


# The packing shifts are compile-time constants in each variant: 6 or 7 bits of hypothesis index
# in 16-bit keys (the fast path), 16 bits in 32-bit keys beyond.
@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match16_6(a, b, r, ndisp, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf):
    _match_impl(a, b, r, ndisp, 6, np.uint16, 6, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf)


@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match16_7(a, b, r, ndisp, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf):
    _match_impl(a, b, r, ndisp, 7, np.uint16, 6, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf)


@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _match32(a, b, r, ndisp, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf):
    _match_impl(a, b, r, ndisp, 16, np.uint32, 16, nstrips, max_cost, uniqueness, lr_tol, min_ones, disp, conf)


def pad_reference(ref: np.ndarray, t_min: int, n_hyp: int, radius: int) -> np.ndarray:
    """The binarised reference laid out for :func:`block_match` (a device constant: compute once).

    Returns:
        (H + 2 radius, W + 2 radius + n_hyp - 1) uint8; element ``[yy, xp + k]`` holds reference
        column ``xp - radius + t_min + k`` of row ``yy - radius``; rows outside the reference are
        0 (no dot, as outside the live image), columns outside it never match.
    """
    return lay_out_reference(ref.astype(np.uint8, copy=False), t_min, n_hyp, radius, _REF_OUT)


def lay_out_reference(ref: np.ndarray, t_min: int, n_hyp: int, radius: int, outside) -> np.ndarray:
    """A reference image laid out for a row matcher: (H + 2 radius, W + 2 radius + n_hyp - 1) of
    ``ref``'s dtype; element ``[yy, xp + k]`` holds reference column ``xp - radius + t_min + k`` of
    row ``yy - radius``; rows outside the reference are 0, columns outside it ``outside``."""
    H, W = ref.shape
    r = radius
    b = np.full((H + 2 * r, W + 2 * r + n_hyp - 1), outside, ref.dtype)
    b[:r] = 0
    b[r + H:] = 0
    c0 = max(0, t_min - r)
    c1 = min(W, W + r + t_min + n_hyp - 1)
    b[r:r + H, c0 - t_min + r:c1 - t_min + r] = ref[:, c0:c1]
    return b


def _pad_live(live: np.ndarray, r: int) -> np.ndarray:
    H, W = live.shape
    a = np.full((H + 2 * r, W + 2 * r), _LIVE_OUT, np.uint8)
    a[r:r + H, r:r + W] = live
    return a


def block_match(live: np.ndarray, ref_padded: np.ndarray, t_min: int, n_hyp: int, radius: int,
                max_cost: float, uniqueness: float, lr_tolerance: int = 1, min_fill: float = 0.0,
                wide_keys: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Match each live pixel's window against reference windows shifted along the row.

    Args:
        live: (H, W) uint8 in {0, 1}, the binarised live image.
        ref_padded: the binarised reference image from :func:`pad_reference` with the same
            ``t_min``, ``n_hyp`` and ``radius``.
        t_min: first shift, pixels; hypothesis k compares live column x with reference column
            ``x + t_min + k``.
        n_hyp: number of hypotheses (integer shifts).
        radius: window half-size (window side ``2 radius + 1``).
        max_cost: largest accepted cost, as a fraction of the window's pixels inside the image.
        uniqueness: the second-best cost (away from the best's neighbours) must exceed the best
            by this fraction of itself.
        lr_tolerance: the reference column's own best live pixel must be within this many pixels
            (the left–right check); -1 = no check.
        min_fill: windows with fewer dot pixels than this fraction of the window are not matched.
        wide_keys: always use the 32-bit keys (a 16-bit path is taken when it fits: up to 64
            hypotheses with a window of up to 1023 pixels, or 128 with up to 511); all give the
            same shifts, except that the 16-bit left–right check tells live pixels apart by their
            column modulo 64 (and breaks equal costs by it): rare (a few pixels in 10^5).

    Returns:
        shift: (H, W) float32 subpixel shift ``t`` (reference column minus live column), NaN =
        rejected; confidence: (H, W) float32 in [0, 1], the uniqueness margin ``(c2 - c0) / c2``
        of the accepted pixels (0 elsewhere).
    """
    H, W = live.shape
    r = radius
    a = _pad_live(live, r)
    b = ref_padded
    if b.shape != (H + 2 * r, W + 2 * r + n_hyp - 1):
        raise ValueError(f"block_match: ref_padded has shape {b.shape}; build it with pad_reference")
    area = (2 * r + 1) ** 2
    if n_hyp > 65536 or area > 65535:
        raise ValueError(f"block_match: at most 65536 hypotheses and a 255x255 window (got {n_hyp}, {2 * r + 1})")
    n_strips = nb.get_num_threads() * 2
    disp = np.empty((H, W), np.float32)
    conf = np.zeros((H, W), np.float32)
    if not wide_keys and n_hyp <= 64 and area <= 1023:
        kernel = _match16_6
    elif not wide_keys and n_hyp <= 128 and area <= 511:
        kernel = _match16_7
    else:
        kernel = _match32
    min_ones = int(np.ceil(min_fill * area))
    kernel(a, b, r, n_hyp, n_strips, float(max_cost), float(uniqueness), int(lr_tolerance), min_ones, disp, conf)
    disp += np.float32(t_min)
    return disp, conf
