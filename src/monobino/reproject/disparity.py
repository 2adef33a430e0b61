"""Eq. 2: ``d = B f / Z`` in the rectified pair."""

from __future__ import annotations

import numpy as np


def depth_to_disparity(depth_m: np.ndarray, baseline_m: float, focal_px: float) -> np.ndarray:
    """Stereo disparity from z-depth: ``d = B f / Z`` (eq. 2).

    Args:
        depth_m: (...) float, metres, rectified left frame; NaN or <= 0 = none.
        baseline_m: ``B``, metres. focal_px: ``f``, pixels.

    Returns:
        (...) float32 disparity, pixels, ``d = x_left - x_right >= 0``; NaN = none.

    >>> round(float(depth_to_disparity(np.float32(1.0), 0.09414, 1066.7)), 2)
    100.42
    """
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(z > 0, baseline_m * focal_px / z, np.nan)
    return d.astype(np.float32)


def disparity_to_depth(disparity: np.ndarray, baseline_m: float, focal_px: float) -> np.ndarray:
    """z-depth from stereo disparity: ``Z = B f / d``; NaN where ``d <= 0`` or NaN. Metres, float32."""
    d = np.asarray(disparity, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(d > 0, baseline_m * focal_px / d, np.nan)
    return z.astype(np.float32)
