"""Training augmentation for rectified pairs: scale, crop, vertical jitter (imperfect
rectification) and photometric asymmetry between the two views."""

from __future__ import annotations

import cv2
import numpy as np

from monobino.training.config import AugmentConfig


def _scale_sparse(hints: np.ndarray, s: float, shape: tuple[int, int]) -> np.ndarray:
    out = np.full(shape, np.nan, np.float32)
    ys, xs = np.nonzero(np.isfinite(hints))
    yn = np.clip(np.round((ys + 0.5) * s - 0.5).astype(int), 0, shape[0] - 1)
    xn = np.clip(np.round((xs + 0.5) * s - 0.5).astype(int), 0, shape[1] - 1)
    out[yn, xn] = hints[ys, xs] * s
    return out


def _photometric(img: np.ndarray, cfg: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    gain = rng.uniform(*cfg.gain_range)
    gamma = rng.uniform(*cfg.gamma_range)
    out = np.clip(img * gain, 0, 1) ** gamma
    if img.ndim == 3:
        out = out * rng.uniform(1 - cfg.colour_jitter, 1 + cfg.colour_jitter, size=3).astype(np.float32)
    out = out + rng.normal(0, rng.uniform(0, cfg.noise_max), size=out.shape)
    return np.clip(out, 0, 1).astype(np.float32)


def augment_pair(left: np.ndarray, right: np.ndarray, disparity: np.ndarray, hints: np.ndarray,
                 cfg: AugmentConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Augment one rectified pair and crop it to ``cfg.crop``.

    Args:
        left: (H, W, 3) float32 in [0, 1].
        right: (H, W) float32 in [0, 1].
        disparity: (H, W) float32 GT disparity, pixels, NaN = unknown.
        hints: (H, W) float32 hint disparity, pixels, NaN = none: sparse hints or the dense
            structured light ``d'_m`` (each valid pixel moves to its nearest scaled pixel, so an
            upscaled dense map keeps small holes, which the sampling and the classical start absorb).
        cfg: what to do.
        rng: the random stream.

    Returns:
        the four maps, cropped to ``cfg.crop``; disparities rescaled with the images.

    Raises:
        ValueError: the pair (after scaling) is smaller than the crop.
    """
    h, w = disparity.shape
    if rng.random() < cfg.scale_probability:
        lo = max(cfg.scale_range[0], cfg.crop[0] / h, cfg.crop[1] / w)
        s = float(rng.uniform(lo, max(lo, cfg.scale_range[1])))
        size = (int(round(w * s)), int(round(h * s)))
        s = size[0] / w
        left = cv2.resize(left, size, interpolation=cv2.INTER_LINEAR)
        right = cv2.resize(right, size, interpolation=cv2.INTER_LINEAR)
        disparity = cv2.resize(disparity, size, interpolation=cv2.INTER_NEAREST) * s
        hints = _scale_sparse(hints, s, (size[1], size[0]))
        h, w = disparity.shape
    ch, cw = cfg.crop
    if h < ch or w < cw:
        raise ValueError(f"training pair {w}x{h} is smaller than the crop {cw}x{ch}")
    y0, x0 = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
    dy = float(rng.uniform(-cfg.vertical_jitter_px, cfg.vertical_jitter_px))
    # The right image is shifted before cropping so the shift brings in real pixels at the border.
    m = np.float32([[1, 0, 0], [0, 1, dy]])
    right = cv2.warpAffine(right, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    sl = (slice(y0, y0 + ch), slice(x0, x0 + cw))
    return (_photometric(left[sl], cfg, rng), _photometric(right[sl], cfg, rng),
            np.ascontiguousarray(disparity[sl]), np.ascontiguousarray(hints[sl]))
