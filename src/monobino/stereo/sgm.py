"""Guided semi-global matching: GSM applied to a classical census cost volume, then SGM.

The census Hamming cost ``C ∈ [0, 1]`` becomes a score ``S = 1 - C ≥ 0``; GSM peaks the scores
at the hints (:func:`monobino.stereo.gsm.gsm_modulate`), and ``1 - S'`` is aggregated by SGM along
8 paths. Only the hinted pixels' costs change, but their advantage spreads to the neighbours
through the smoothness terms: hints at 10% of the pixels steer the whole surface.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numba as nb
import numpy as np

from monobino.errors import check_image, check_same_size
from monobino.stereo.gsm import GSMConfig, gsm_modulate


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


@nb.njit(parallel=True, cache=True)
def _census(img, r):
    h, w = img.shape
    out = np.zeros((h, w), np.uint64)
    for y in nb.prange(h):
        for x in range(w):
            c = img[y, x]
            code = np.uint64(0)
            for dy in range(-r, r + 1):
                yy = min(max(y + dy, 0), h - 1)
                for dx in range(-r, r + 1):
                    if dy == 0 and dx == 0:
                        continue
                    xx = min(max(x + dx, 0), w - 1)
                    code = (code << np.uint64(1)) | np.uint64(img[yy, xx] < c)
            out[y, x] = code
    return out


@nb.njit(parallel=True, cache=True)
def _census_cost(cl, cr, nd, nbits):
    h, w = cl.shape
    cost = np.empty((h, w, nd), np.float32)
    inv = np.float32(1.0 / nbits)
    for y in nb.prange(h):
        for x in range(w):
            a = cl[y, x]
            for d in range(nd):
                if x - d >= 0:
                    v = a ^ cr[y, x - d]
                    cnt = 0
                    while v:
                        v &= v - np.uint64(1)
                        cnt += 1
                    cost[y, x, d] = cnt * inv
                else:
                    cost[y, x, d] = np.float32(0.5)
    return cost


@nb.njit(cache=True, inline="always")
def _step(cost_px, prev, out_px, acc_px, p1, p2):
    nd = cost_px.shape[0]
    mprev = prev[0]
    for d in range(1, nd):
        mprev = min(mprev, prev[d])
    for d in range(nd):
        best = prev[d]
        if d > 0:
            best = min(best, prev[d - 1] + p1)
        if d < nd - 1:
            best = min(best, prev[d + 1] + p1)
        best = min(best, mprev + p2)
        v = cost_px[d] + best - mprev
        out_px[d] = v
        acc_px[d] += v


@nb.njit(parallel=True, cache=True)
def _aggregate(cost, grey, p1, p2, edge_scale):
    h, w, nd = cost.shape
    acc = np.zeros((h, w, nd), np.float32)
    # Horizontal paths: rows are independent.
    for y in nb.prange(h):
        for dx in (1, -1):
            prev = np.empty(nd, np.float32)
            cur = np.empty(nd, np.float32)
            x0 = 0 if dx == 1 else w - 1
            prev[:] = cost[y, x0]
            acc[y, x0] += prev
            x = x0 + dx
            while 0 <= x < w:
                pp2 = max(p1 * 1.01, p2 / (1 + abs(grey[y, x] - grey[y, x - dx]) / edge_scale))
                _step(cost[y, x], prev, cur, acc[y, x], p1, pp2)
                prev, cur = cur, prev
                x += dx
    # Vertical and diagonal paths: row after row, pixels of a row in parallel.
    for dy in (1, -1):
        for dx in (-1, 0, 1):
            prev_row = np.empty((w, nd), np.float32)
            cur_row = np.empty((w, nd), np.float32)
            y0 = 0 if dy == 1 else h - 1
            for x in range(w):
                prev_row[x] = cost[y0, x]
                acc[y0, x] += cost[y0, x]
            y = y0 + dy
            while 0 <= y < h:
                for x in nb.prange(w):
                    xs = x - dx
                    if xs < 0 or xs >= w:
                        cur_row[x] = cost[y, x]
                        acc[y, x] += cost[y, x]
                    else:
                        pp2 = max(p1 * 1.01, p2 / (1 + abs(grey[y, x] - grey[y - dy, xs]) / edge_scale))
                        _step(cost[y, x], prev_row[xs], cur_row[x], acc[y, x], p1, pp2)
                prev_row, cur_row = cur_row, prev_row
                y += dy
    return acc


@nb.njit(parallel=True, cache=True)
def _select(acc, uniqueness, lr_max_diff):
    h, w, nd = acc.shape
    disp = np.full((h, w), np.nan, np.float32)
    best_r = np.zeros((h, w), np.int32)
    for y in nb.prange(h):
        # Right-view winners from the same volume: pixel q of the right image sees (q + d, d).
        for q in range(w):
            bd = 0
            bv = np.inf
            for d in range(nd):
                x = q + d
                if x >= w:
                    break
                if acc[y, x, d] < bv:
                    bv = acc[y, x, d]
                    bd = d
            best_r[y, q] = bd
        for x in range(w):
            a = acc[y, x]
            bd = 0
            for d in range(1, nd):
                if a[d] < a[bd]:
                    bd = d
            second = np.inf
            for d in range(nd):
                if abs(d - bd) > 1 and a[d] < second:
                    second = a[d]
            if second - a[bd] < uniqueness * abs(second):
                continue
            if bd > x:
                continue
            sub = np.float32(bd)
            if 0 < bd < nd - 1:
                den = a[bd - 1] - 2 * a[bd] + a[bd + 1]
                if den > 0:
                    sub = bd + 0.5 * (a[bd - 1] - a[bd + 1]) / den
            if lr_max_diff > 0 and abs(best_r[y, x - bd] - bd) > lr_max_diff:
                continue
            disp[y, x] = sub
    return disp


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
        raise ValueError(f"census_radius: at most 3 (64-bit codes), got {r}")
    left = left.astype(np.float32)
    if num_disparities < 1:
        raise ValueError(f"num_disparities: must be >= 1, got {num_disparities}")
    cost = _census_cost(_census(left, r), _census(right.astype(np.float32), r), int(num_disparities), nbits)
    if config.block > 1:
        cost = cv2.blur(cost, (config.block, config.block), borderType=cv2.BORDER_REPLICATE).reshape(cost.shape)
    if hints is not None and np.isfinite(hints).any():
        check_same_size(left.shape, hints.shape, "left", "hints")
        # Only the hinted pixels change: modulate those rows of the volume, not a full (H, W, D) copy.
        ys, xs = np.nonzero(np.isfinite(hints))
        cost[ys, xs] = 1.0 - gsm_modulate(1.0 - cost[ys, xs], hints[ys, xs], config.gsm.lam, config.gsm.sigma)
    acc = _aggregate(cost, left, np.float32(config.p1), np.float32(config.p2), np.float32(config.edge_scale))
    return _select(acc, np.float32(config.uniqueness), np.float32(config.lr_max_diff))
