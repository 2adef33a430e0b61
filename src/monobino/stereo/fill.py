"""The simplest dense completion of a classical matcher: holes filled along the row."""

from __future__ import annotations

import numba as nb
import numpy as np

FILL_SUFFIX = "+fill"
"""A method name ending in this (``sgbm+fill``) is the method with its holes filled by :func:`fill_holes`."""


@nb.njit(cache=True)
def _fill_rows(d):
    h, w = d.shape
    out = d.copy()
    for y in range(h):
        last = np.nan
        left = np.empty(w, np.float32)
        for x in range(w):
            if np.isfinite(d[y, x]):
                last = d[y, x]
            left[x] = last
        last = np.nan
        for x in range(w - 1, -1, -1):
            if np.isfinite(d[y, x]):
                last = d[y, x]
            elif np.isfinite(left[x]) and np.isfinite(last):
                out[y, x] = min(left[x], last)
            elif np.isfinite(left[x]):
                out[y, x] = left[x]
            elif np.isfinite(last):
                out[y, x] = last
    return out


def fill_holes(disparity: np.ndarray) -> np.ndarray:
    """Each hole takes the farther (smaller disparity) of its nearest valid neighbours along the row,
    or the one it has at the image border: holes are mostly occlusions and mismatches next to a
    depth edge, where the background is the better guess.

    Args:
        disparity: (H, W) float32 disparity, pixels, NaN = hole.

    Returns:
        (H, W) float32, NaN only on rows without any valid pixel.

    >>> fill_holes(np.array([[np.nan, 5, np.nan, np.nan, 9, np.nan]], np.float32)).tolist()
    [[5.0, 5.0, 5.0, 5.0, 9.0, 9.0]]
    """
    return _fill_rows(np.ascontiguousarray(disparity, dtype=np.float32))
