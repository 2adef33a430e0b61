"""Sparse guidance for GSM: a random fraction of the valid hint pixels."""

from __future__ import annotations

import cv2
import numpy as np


def sample_hints(disparity: np.ndarray, fraction: float = 0.1, seed: int = 0, grid: int = 1) -> np.ndarray:
    """Keep a random ``fraction`` of the valid pixels of a dense hint map (the paper keeps 10%).

    Args:
        disparity: (H, W) float32 hint disparity ``d'_m``, pixels, NaN = none.
        fraction: in [0, 1], share of the valid pixels kept.
        seed: sampling seed.
        grid: then keep only the hints on every ``grid``-th row and column (8 = the paper's
            protocol, in which only every 8th pixel of the sampled hints reaches a 1/8 cost volume).

    Returns:
        (H, W) float32, NaN except at the kept pixels.
    """
    if not 0.0 <= fraction <= 1.0:
        raise ValueError(f"fraction: must be in [0, 1], got {fraction}")
    valid = np.flatnonzero(np.isfinite(disparity))
    rng = np.random.default_rng(seed)
    keep = rng.choice(valid, size=int(round(fraction * len(valid))), replace=False) if len(valid) else valid
    out = np.full(disparity.shape, np.nan, np.float32)
    out.flat[keep] = disparity.flat[keep]
    if grid > 1:
        on_grid = np.zeros(disparity.shape, bool)
        on_grid[::grid, ::grid] = True
        out[~on_grid] = np.nan
    return out


def degrade_like_msl(disparity: np.ndarray, seed: int = 0, hole_fraction: float = 0.3, far_fraction: float = 0.15,
                     edge_px: float = 1.0, noise_px: float = 0.2, outlier_fraction: float = 0.005) -> np.ndarray:
    """Make GT disparity look like structured-light output, for datasets without an MSL sensor.

    Structured light leaves blob-shaped holes (dark or slanted surfaces, projector shadows), fails
    far away and at depth edges, and is noisy; so: remove smooth random blobs covering
    ``hole_fraction`` of the pixels, the farthest ``far_fraction`` (smallest disparities), pixels next
    to a disparity jump of more than ``edge_px``, add Gaussian noise and a few gross outliers.

    Args:
        disparity: (H, W) float32 GT, pixels, NaN = unknown.
        seed: seed of the holes and noise.

    Returns:
        (H, W) float32 dense hint disparity, pixels, NaN = none.
    """
    rng = np.random.default_rng(seed)
    h, w = disparity.shape
    out = disparity.astype(np.float32).copy()
    valid = np.isfinite(out)
    if not valid.any():
        return out
    field = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), max(h, w) / 40)
    out[field < np.quantile(field, hole_fraction)] = np.nan
    out[valid & (disparity < np.quantile(disparity[valid], far_fraction))] = np.nan
    filled = np.where(valid, disparity, 0).astype(np.float32)
    grad = np.maximum(cv2.dilate(filled, np.ones((3, 3))) - filled, filled - cv2.erode(filled, np.ones((3, 3))))
    out[(grad > edge_px) | ~cv2.erode(valid.astype(np.uint8), np.ones((3, 3))).astype(bool)] = np.nan
    ok = np.isfinite(out)
    out[ok] += rng.normal(0, noise_px, int(ok.sum())).astype(np.float32)
    bad = ok & (rng.random((h, w)) < outlier_fraction)
    out[bad] = rng.uniform(0, np.nanmax(disparity), int(bad.sum())).astype(np.float32)
    return out
