"""The paper's "modified" stereo data: speckles added to the right image of any rectified pair
with GT disparity, so public datasets look like a filterless IR camera under a projector."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.reproject import degrade_like_msl
from monobino.simulate.speckles import splat


@dataclass(frozen=True)
class ModifyConfig:
    """Speckles of the modified right image."""

    dots_per_megapixel: float = 130000.0
    """Dot density (40,000 dots at 640×480; the paper adds tens of thousands)."""
    dot_sigma_px: float = 0.8
    """Gaussian radius of a dot, pixels."""
    brightness: float = 0.6
    """Added intensity of a dot at the reference disparity (image units, [0, 1] images)."""
    reference_percentile: float = 50.0
    """The reference disparity is this percentile of the valid GT: brighter nearer, darker farther."""
    max_gain: float = 2.5
    """Cap on the near-surface brightening."""


def modify_right(right: np.ndarray, disparity: np.ndarray, seed: int, config: ModifyConfig = ModifyConfig()) -> np.ndarray:
    """Add projected speckles to the right image of a rectified pair.

    Dots are scattered uniformly over the left view, moved into the right view by the GT disparity
    (``x_right = x_left - d``), dropped where another surface hides them from the right camera, and
    splatted with brightness ∝ ``(d / d_ref)²``: irradiance falls with the square of the distance,
    and ``d ∝ 1 / Z``. The left image is left alone: the RGB camera has an IR-cut filter.

    Args:
        right: (H, W) or (H, W, 3) float32 in [0, 1].
        disparity: (H, W) float32 GT of the left view, pixels, NaN = unknown (no dot lands there).
        seed: the dot positions' seed.
        config: dot density, size and brightness.

    Returns:
        the modified right image, same shape and dtype, in [0, 1].

    >>> r = np.zeros((48, 64), np.float32); d = np.full((48, 64), 8.0, np.float32)
    >>> m = modify_right(r, d, seed=0)
    >>> bool(m.max() > 0.3 and (m[:, 59:] == 0).all())  # dots end at x = W - 1 - d (plus their radius)
    True
    """
    check_image(right, "H W *", "right")
    if disparity.ndim != 2:
        raise MonobinoError(f"disparity: expected shape (H, W), got {disparity.shape}")
    check_same_size(right.shape, disparity.shape, "right", "disparity")
    h, w = disparity.shape
    rng = np.random.default_rng(seed)
    n = int(round(config.dots_per_megapixel * h * w / 1e6))
    x, y = rng.uniform(-0.5, w - 0.5, n), rng.uniform(-0.5, h - 0.5, n)
    ix, iy = np.clip(np.rint(x).astype(int), 0, w - 1), np.clip(np.rint(y).astype(int), 0, h - 1)
    d = disparity[iy, ix]
    ok = np.isfinite(d) & (d > 0)
    xr = x - np.where(ok, d, 0)
    ir = np.rint(xr).astype(int)
    ok &= (ir >= 0) & (ir < w)
    # z-test in the right view: the surface with the largest disparity at a right pixel hides the rest.
    front = np.full((h, w), -np.inf)
    valid = np.isfinite(disparity) & (disparity > 0)
    yy, xx = np.nonzero(valid)
    xt = np.rint(xx - disparity[yy, xx]).astype(int)
    keep = (xt >= 0) & (xt < w)
    np.maximum.at(front, (yy[keep], xt[keep]), disparity[yy[keep], xx[keep]])
    ok &= d >= front[iy, np.clip(ir, 0, w - 1)] - 1.0
    d_ref = np.percentile(disparity[valid], config.reference_percentile) if valid.any() else 1.0
    amp = config.brightness * np.clip((d[ok] / d_ref) ** 2, 0, config.max_gain)
    speckles = np.zeros((h, w), np.float64)
    splat(speckles, xr[ok], y[ok], amp, config.dot_sigma_px)
    out = right + (speckles[..., None] if right.ndim == 3 else speckles)
    return np.clip(out, 0, 1).astype(right.dtype)


def modified_pair(passive: np.ndarray, disparity: np.ndarray, seed: int, config: ModifyConfig = ModifyConfig(),
                  hint_seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The paper's "modified" pair, as training and evaluation both build it: the speckled right image
    and the dense hints a structured-light sensor would have given (the GT degraded like its output).

    Args:
        passive: (H, W) float32 in [0, 1], the right image as it is (grey, as the IR camera sees it).
        disparity: (H, W) float32 GT of the left view, pixels, NaN = unknown.
        seed: the dots' seed (:func:`modify_right`).
        config: the dots.
        hint_seed: the hints' seed (:func:`monobino.reproject.degrade_like_msl`); None: ``seed``.

    Returns:
        ``speckled`` (H, W) float32 in [0, 1] and ``hints`` (H, W) float32 disparity, pixels, NaN = none.
    """
    return (modify_right(passive, disparity, seed, config),
            degrade_like_msl(disparity, seed if hint_seed is None else hint_seed))
