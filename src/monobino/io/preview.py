"""Pictures people look at: colourised disparity and depth, error maps."""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np


@lru_cache(maxsize=8)
def _colour_table(colormap: int) -> np.ndarray:
    """(256, 3) float32 RGB in [0, 1] of an OpenCV colour map (building it per call costs more than
    applying it)."""
    bgr = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], colormap)[:, 0]
    return (bgr[:, ::-1].astype(np.float32) / 255.0).copy()


def colorize(values: np.ndarray, vmin: float | None = None, vmax: float | None = None,
             colormap: int = cv2.COLORMAP_TURBO) -> np.ndarray:
    """Colourise a float map; NaN / inf pixels are black.

    Args:
        values: (H, W) float.
        vmin, vmax: colour range; default the 1st and 99th percentiles of the finite values.

    Returns:
        (H, W, 3) float32 RGB in [0, 1].
    """
    finite = np.isfinite(values)
    if vmin is None or vmax is None:
        if finite.any():
            lo, hi = np.percentile(values[finite], [1, 99])
        else:
            lo, hi = 0.0, 1.0
        vmin = lo if vmin is None else vmin
        vmax = hi if vmax is None else vmax
    t = np.clip((np.where(finite, values, vmin) - vmin) / max(vmax - vmin, 1e-9), 0, 1)
    rgb = _colour_table(colormap)[(t * 255).astype(np.uint8)]
    rgb[~finite] = 0.0
    return rgb


def error_map(pred: np.ndarray, gt: np.ndarray, max_error_px: float = 4.0) -> np.ndarray:
    """Disparity error picture: green→red with |error| up to ``max_error_px``; missing prediction
    where GT exists is magenta; no GT is black.

    Args:
        pred, gt: (H, W) float disparity, pixels, NaN = none.

    Returns:
        (H, W, 3) float32 RGB in [0, 1].
    """
    has_gt = np.isfinite(gt)
    has_pred = np.isfinite(pred)
    err = np.abs(np.nan_to_num(pred) - np.nan_to_num(gt))
    t = np.clip(err / max_error_px, 0, 1)
    out = np.zeros(gt.shape + (3,), np.float32)
    both = has_gt & has_pred
    out[both, 0] = t[both]
    out[both, 1] = 1 - t[both]
    miss = has_gt & ~has_pred
    out[miss] = (1.0, 0.0, 1.0)
    return out
