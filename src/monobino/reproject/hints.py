"""Sparse guidance for GSM: a random fraction of the valid hint pixels."""

from __future__ import annotations

import numpy as np


def sample_hints(disparity: np.ndarray, fraction: float = 0.1, seed: int = 0) -> np.ndarray:
    """Keep a random ``fraction`` of the valid pixels of a dense hint map (the paper keeps 10%).

    Args:
        disparity: (H, W) float32 hint disparity ``d'_m``, pixels, NaN = none.
        fraction: in [0, 1], share of the valid pixels kept.
        seed: sampling seed.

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
    return out
