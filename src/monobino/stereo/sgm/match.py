"""Guided SGM end to end: the whole range at once, or coarse to fine (half size first, then each
pixel's band at full size)."""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.stereo.sgm.config import GuidedSGMConfig
from monobino.stereo.sgm.costs import BAND, COST_SCALE, _band_costs, _census, _full_costs
from monobino.stereo.sgm.paths import _band_sweeps, _full_sweeps
from monobino.stereo.sgm.selection import _select


def _pool_hints(hints: np.ndarray) -> np.ndarray:
    """(H, W) hints → (H // 2, W // 2) at half size: the nearest surface (largest disparity) of each
    2×2 block, halved; a block whose hints spread over more than one coarse pixel has none."""
    out = np.empty((hints.shape[0] // 2, hints.shape[1] // 2), np.float32)
    _pool_blocks(np.ascontiguousarray(hints, dtype=np.float32), out)
    return out


@nb.njit(parallel=True, cache=True)
def _pool_blocks(hints, out):
    """:func:`_pool_hints` of each 2×2 block into ``out``, NaN-aware."""
    h, w = out.shape
    for y in nb.prange(h):
        for x in range(w):
            hi, lo = -np.inf, np.inf
            for dy in range(2):
                for dx in range(2):
                    v = hints[2 * y + dy, 2 * x + dx]
                    if not np.isnan(v):
                        hi, lo = max(hi, v), min(lo, v)
            out[y, x] = np.float32(hi / 2) if hi >= lo and hi - lo <= 2.0 else np.nan


def _bands(coarse: np.ndarray, shape: tuple[int, int], nk: int, nd: int, margin: int) -> np.ndarray:
    """(H, W) int32 first disparity of each fine pixel's band: from twice the smallest to twice the
    largest coarse answer of the 3×3 coarse neighbours, ± ``margin``; where that is wider than the
    band, the band is centred on the pixel's own coarse answer (holes filled along the row first)."""
    from monobino.stereo.fill import fill_holes

    filled = np.nan_to_num(fill_holes(coarse), nan=0.0)
    k3 = np.ones((3, 3), np.uint8)
    size = (shape[1], shape[0])
    up = [2 * cv2.resize(m, size, interpolation=cv2.INTER_NEAREST)
          for m in (cv2.erode(filled, k3), cv2.dilate(filled, k3), filled)]
    lo = np.floor(up[0]).astype(np.int32) - margin
    hi = np.ceil(up[1]).astype(np.int32) + margin
    wide = hi - lo + 1 > nk
    lo[wide] = np.rint(up[2][wide]).astype(np.int32) - nk // 2
    return np.clip(lo, 0, max(nd - nk, 0)).astype(np.int32)


def guided_sgm_disparity(left: np.ndarray, right: np.ndarray, num_disparities: int, hints: np.ndarray | None = None,
                         config: GuidedSGMConfig = GuidedSGMConfig(), return_margin: bool = False):
    """Semi-global matching of a rectified pair, guided by sparse disparity hints.

    Images larger than ``config.coarse_above_px`` are matched coarse to fine (at half size, then in
    a narrow band per pixel at full size).

    Args:
        left: (H, W) float32 in [0, 1], rectified left (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right (IR).
        num_disparities: search range ``0 .. num_disparities - 1``, pixels
            (:func:`monobino.reproject.disparity_range`).
        hints: (H, W) float32 hint disparity ``d'_m``, pixels, NaN = no hint; None = plain SGM.
        config: matching parameters.
        return_margin: also return each answer's cost margin.

    Returns:
        (H, W) float32 disparity, pixels, NaN = none; with ``return_margin``, also (H, W) float32 in
        [0, 1]: (second-best aggregated cost away from the winner's neighbours − the best) / the
        second best, 0 where there is no answer (a confidence measure: the curve's sharpness).
    """
    check_image(left, "H W", name="left")
    check_image(right, "H W", name="right")
    check_same_size(left.shape, right.shape, "left", "right")
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    if nbits > 64:
        raise MonobinoError(f"sgm.census_radius: at most 3 (64-bit codes), got {r}")
    if not 1 <= num_disparities <= 1024:
        raise ValueError(f"num_disparities: must be in 1..1024, got {num_disparities}")
    if config.block < 1 or config.block % 2 == 0:
        raise MonobinoError(f"sgm.block: an odd box side of at least 1 pixel, got {config.block}")
    if not 0 <= config.p1 <= config.p2 or config.gsm.lam < 1 or \
            8 * max(COST_SCALE * (1 + config.p2), (config.gsm.lam - 1) * COST_SCALE) > 32767:
        raise MonobinoError(f"sgm.p1, sgm.p2, sgm.gsm.lam: the 8-path sums must fit int16 (0 <= p1 <= p2 <= 12.6, "
                            f"1 <= lam <= 14.6), got {config.p1}, "
                            f"{config.p2}, {config.gsm.lam}")
    left = np.ascontiguousarray(left, dtype=np.float32)
    right = np.ascontiguousarray(right, dtype=np.float32)
    nd = int(num_disparities)
    if hints is None:
        hints = np.full(left.shape, np.nan, np.float32)
    check_same_size(left.shape, hints.shape, "left", "hints")
    hints = np.ascontiguousarray(hints, dtype=np.float32)
    h, w = left.shape
    lo = None
    if 0 <= config.coarse_above_px < h * w and nd > BAND and min(h, w) >= 32:
        half_size = (w // 2, h // 2)
        coarse, coarse_margin = guided_sgm_disparity(cv2.resize(left, half_size, interpolation=cv2.INTER_AREA),
                                                     cv2.resize(right, half_size, interpolation=cv2.INTER_AREA),
                                                     (nd + 1) // 2, _pool_hints(hints), config, return_margin=True)
        lo = _bands(coarse, left.shape, BAND, nd, config.band_margin)
        fine, margin = _match(left, right, nd, hints, config, lo)
        # The band is narrow: the whole curve's sharpness is the coarse level's.
        margin = np.minimum(margin, cv2.resize(coarse_margin, (w, h), interpolation=cv2.INTER_NEAREST))
        if config.coarse_validity:
            fine[~np.isfinite(cv2.resize(coarse, (w, h), interpolation=cv2.INTER_NEAREST))] = np.nan
    else:
        fine, margin = _match(left, right, nd, hints, config, lo)
    if return_margin:
        margin[~np.isfinite(fine)] = 0.0
        return fine, margin
    return fine


def _match(left, right, nd, hints, config, lo):
    """One level: the full range (``lo`` None) or each pixel's band starting at ``lo``."""
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    cl, cr = _census(left, r), _census(right, r)
    br = config.block // 2
    mult = np.int32(round(COST_SCALE / ((2 * br + 1) ** 2 * nbits) * 65536))
    half = np.int16(nbits // 2)
    lam, sigma = np.float32(config.gsm.lam), np.float32(config.gsm.sigma)
    p1, p2 = np.int16(round(config.p1 * COST_SCALE)), np.int16(round(config.p2 * COST_SCALE))
    edge = np.float32(config.edge_scale)
    uniqueness, lr = np.float32(config.uniqueness), np.float32(config.lr_max_diff)
    border = np.int32(r + br if config.drop_border else 0)
    if lo is not None:
        cost = np.empty((left.shape[0], left.shape[1], BAND), np.int16)
        _band_costs(cl, cr, hints, lo, nd, half, br, mult, lam, sigma, cost, 4 * nb.get_num_threads())
        return _select(_band_sweeps(cost, lo, left, p1, p2, edge), lo, nd, uniqueness, lr, border)
    cost = _full_costs(cl, cr, hints, nd, half, br, mult, lam, sigma, 4 * nb.get_num_threads())
    return _select(_full_sweeps(cost, left, p1, p2, edge), np.zeros(left.shape, np.int32), nd, uniqueness, lr, border,
                   True)
