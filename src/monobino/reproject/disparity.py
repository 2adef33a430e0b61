"""Eq. 2: ``d = B f / Z`` in the rectified pair, and the search range it gives the matchers."""

from __future__ import annotations

import numpy as np

from monobino.rig.rectify import Rectification

MIN_DEPTH_M = 0.5
"""Nearest depth searched by default, metres: the one default of structured light, stereo and
space-time (a Kinect-class device starts at about 0.5 m)."""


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


def disparity_range(max_disparity_px: float) -> int:
    """Number of disparity hypotheses ``0 .. n - 1`` that covers ``max_disparity_px``: the next
    multiple of 16 (OpenCV SGBM's requirement, kept for every matcher so that they search alike).

    Use with eq. 2 for a rig: ``disparity_range(depth_to_disparity(min_depth_m, B, f))``.

    >>> disparity_range(100.4), disparity_range(16.0)
    (112, 16)
    """
    if not np.isfinite(max_disparity_px) or max_disparity_px <= 0:
        raise ValueError(f"max_disparity_px: must be a positive number, got {max_disparity_px}")
    return int(np.ceil(max_disparity_px / 16.0 - 1e-9) * 16)


def rig_disparity_range(rect: Rectification, min_depth_m: float = MIN_DEPTH_M) -> int:
    """The stereo search range of a rig: disparities down to ``min_depth_m`` (eq. 2), a multiple of 16."""
    return disparity_range(float(depth_to_disparity(min_depth_m, rect.baseline_m, rect.focal_px)))
