"""Eq. 1 of the paper: structured-light disparity ↔ depth, relative to the reference wall."""

from __future__ import annotations

import numpy as np


def msl_disparity_to_depth(d_m: np.ndarray, baseline_m: float, focal_px: float, z_ref_m: float) -> np.ndarray:
    """``Z = Z_ref / (1 - Z_ref d_m / (B_m f_m))`` (eq. 1).

    Convention: ``d_m > 0`` for surfaces beyond the reference wall, ``d_m = 0`` at ``Z_ref``.

    Args:
        d_m: (...) float, pixels; NaN = none.
        baseline_m: ``B_m``, projector–IR baseline, metres.
        focal_px: ``f_m``, IR focal length, pixels.
        z_ref_m: ``Z_ref``, metres.

    Returns:
        (...) float32 depth, metres, IR frame; NaN where none or not in front of the camera.

    >>> float(msl_disparity_to_depth(np.float32(0.0), 0.063, 1066.7, 0.8))
    0.800000011920929
    """
    d = np.asarray(d_m, dtype=np.float32)
    inv = np.float32(1.0 / z_ref_m) - d * np.float32(1.0 / (baseline_m * focal_px))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(inv > 0, np.float32(1.0) / inv, np.float32(np.nan)).astype(np.float32)


def depth_to_msl_disparity(depth_m: np.ndarray, baseline_m: float, focal_px: float, z_ref_m: float) -> np.ndarray:
    """Inverse of :func:`msl_disparity_to_depth`: ``d_m = B_m f_m (1/Z_ref - 1/Z)``, pixels."""
    z = np.asarray(depth_m, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (baseline_m * focal_px * (1.0 / z_ref_m - 1.0 / z)).astype(np.float32)
