"""Guided Stereo Matching (Poggi et al. 2019): sparse hints peak the scores of a cost volume."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GSMConfig:
    """Guided Stereo Matching's modulation of a cost volume (one setting for every guided matcher)."""

    lam: float = 10.0
    """Peak gain λ (>= 1)."""
    sigma: float = 1.0
    """Gaussian width σ, pixels of disparity on the volume's own grid (full resolution for guided
    SGM, the feature grid for the networks)."""


def gsm_modulate(scores: np.ndarray, hints: np.ndarray, lam: float = 10.0, sigma: float = 1.0,
                 disparities: np.ndarray | None = None) -> np.ndarray:
    """``C'(x, y, d) = (1 - v + v λ exp(-(d - g)^2 / (2 σ^2))) C(x, y, d)``.

    Convention: ``scores`` are "higher is better" and non-negative (e.g. correlations normalised
    to [0, 1]), so the Gaussian can only raise the hinted hypothesis relative to the others,
    never flip the sign of a score. Pixels without a hint (``v = 0``) are unchanged.

    Args:
        scores: (..., D) float, one score per disparity hypothesis (e.g. (H, W, D), or (N, D) for
            only the N hinted pixels).
        hints: (...) float, hint disparity ``g`` in pixels, NaN = no hint (``v = 0``).
        lam: ``λ >= 1``, the peak gain.
        sigma: Gaussian width, pixels of disparity.
        disparities: (D,) the disparity of each hypothesis; default ``0 .. D-1``.

    Returns:
        (..., D) float32 modulated scores.

    >>> s = np.full((1, 1, 5), 0.5, np.float32); g = np.array([[2.0]])
    >>> [round(float(x), 3) for x in gsm_modulate(s, g, lam=4.0)[0, 0]]
    [0.271, 1.213, 2.0, 1.213, 0.271]
    """
    if lam < 1:
        raise ValueError(f"lam: must be >= 1, got {lam}")
    d = np.arange(scores.shape[-1], dtype=np.float32) if disparities is None else np.asarray(disparities, np.float32)
    v = np.isfinite(hints)
    g = np.where(v, hints, 0).astype(np.float32)
    gauss = lam * np.exp(-((d - g[..., None]) ** 2) / (2 * sigma * sigma))
    factor = np.where(v[..., None], gauss, 1.0).astype(np.float32)
    return (factor * scores).astype(np.float32)
