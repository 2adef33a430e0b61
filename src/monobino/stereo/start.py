"""A fast classical estimate for a network to start its refinement from (instead of zero).

Projector on: the structured light's ``d'_m`` where it answers; otherwise (projector off, or too
few structured-light pixels) OpenCV SGBM; the holes of either filled along the row
(:func:`monobino.stereo.fill.fill_holes`). The network then learns corrections and filling rather
than the whole search.
"""

from __future__ import annotations

import numpy as np

from monobino.stereo.fill import fill_holes
from monobino.stereo.sgbm import sgbm_disparity

MIN_HINT_DENSITY = 0.2
"""Below this share of pixels with structured light, SGBM gives the start instead."""


def classical_start(left: np.ndarray, right: np.ndarray, num_disparities: int,
                    dense_hints: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The starting disparity of a classical-start network.

    Args:
        left: (H, W) float32 in [0, 1], rectified left image (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right image (IR).
        num_disparities: SGBM's search range, pixels.
        dense_hints: (H, W) float32 dense structured-light disparity ``d'_m`` in the rectified left
            view, pixels, NaN = none (None: projector off).

    Returns:
        start: (H, W) float32 disparity, pixels, 0 only on rows where nothing answered; valid:
        (H, W) bool, where it was measured rather than filled.
    """
    if dense_hints is not None and np.isfinite(dense_hints).mean() >= MIN_HINT_DENSITY:
        base = dense_hints
    else:
        base = sgbm_disparity(left, right, num_disparities)
    return np.nan_to_num(fill_holes(base), nan=0.0), np.isfinite(base)
