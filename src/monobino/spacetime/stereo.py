"""Space-time stereo: ground-truth disparity from N frames of a static scene under moving speckles.

Zero-mean normalised cross-correlation over a spatial window and all frames (Zhang et al. 2003,
Davis et al. 2005), winner-take-all, parabolic subpixel refinement, a left-right check, and NaN
where the match is weak or ambiguous.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from tqdm import tqdm

from monobino.errors import MonobinoError


@dataclass(frozen=True)
class SpacetimeConfig:
    """Space-time matching."""

    window: int = 5
    """Side of the spatial window, pixels (odd)."""
    min_disparity: int = 0
    """Smallest disparity searched, pixels."""
    num_disparities: int = 0
    """Disparities searched: ``min_disparity .. min_disparity + num_disparities - 1``; 0 = from the
    rig, down to :data:`monobino.reproject.MIN_DEPTH_M` (``monobino spacetime``)."""
    min_score: float = 0.6
    """Smallest accepted ZNCC."""
    uniqueness: float = 0.02
    """The best ZNCC must beat the best one more than 1 px away by this much."""
    lr_tolerance_px: float = 1.0
    """Largest left-right disagreement kept, pixels."""
    min_texture: float = 1e-3
    """Smallest standard deviation of a window over time (image units) for a pixel to be matched."""
    max_jump_px: float = 1.0
    """Depth edges: where neighbouring disparities jump by more than this, every pixel whose window
    reaches the jump is left out, since a fixed window fattens the foreground there (0 = keep them)."""
    rim_px: int = 1
    """Also leave out this many pixels around every unmatched region: where the far side of an edge
    could not be matched, the jump test cannot see the fattened foreground (0 = keep them)."""
    presmooth_sigma_px: float = 0.7
    """Gaussian blur of every frame before matching: speckles a pixel wide alias at half-pixel
    shifts, and the blur keeps their correlation up between integer disparities."""


@dataclass(eq=False)
class SpacetimeResult:
    """``disparity`` (H, W) float32 pixels of the left view, NaN = unsure; ``score`` (H, W) the best ZNCC."""

    disparity: np.ndarray
    score: np.ndarray

    @property
    def density(self) -> float:
        """Share of pixels with a disparity."""
        return float(np.isfinite(self.disparity).mean())


def _box(x: np.ndarray, k: int) -> np.ndarray:
    return cv2.boxFilter(x, -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)


def zncc_volume(left: np.ndarray, right: np.ndarray, cfg: SpacetimeConfig, progress: bool = False) -> np.ndarray:
    """ZNCC of every left pixel with every right pixel ``x - d`` of its row, over window × frames.

    Args:
        left: (N, H, W) float32 frames of the left view in [0, 1].
        right: (N, H, W) float32 frames of the right view.

    Returns:
        (D, H, W) float32 scores in [-1, 1]; -inf where ``x - d`` leaves the image or a window is flat.
    """
    n, h, w = left.shape
    k = cfg.window
    count = float(n * k * k)
    left, right = left.astype(np.float32), right.astype(np.float32)
    if cfg.presmooth_sigma_px > 0:
        left = np.stack([cv2.GaussianBlur(f, (0, 0), cfg.presmooth_sigma_px) for f in left])
        right = np.stack([cv2.GaussianBlur(f, (0, 0), cfg.presmooth_sigma_px) for f in right])
    sl, sll = _box(left.sum(0), k), _box((left * left).sum(0), k)
    sr_full, srr_full = right.sum(0), (right * right).sum(0)
    var_l = sll - sl * sl / count
    vol = np.full((cfg.num_disparities, h, w), -np.inf, np.float32)
    min_var = (cfg.min_texture**2) * count
    for i in tqdm(range(cfg.num_disparities), desc="space-time", unit="disparity", disable=not progress):
        d = cfg.min_disparity + i
        if d >= w:
            break
        # Right pixel x - d, aligned with left pixel x; the first d columns have no partner.
        lr = np.zeros((h, w), np.float32)
        lr[:, d:] = np.einsum("nhw,nhw->hw", left[:, :, d:], right[:, :, : w - d])
        sr = np.zeros((h, w), np.float32)
        srr = np.zeros((h, w), np.float32)
        sr[:, d:], srr[:, d:] = sr_full[:, : w - d], srr_full[:, : w - d]
        slr, sr, srr = _box(lr, k), _box(sr, k), _box(srr, k)
        var_r = srr - sr * sr / count
        ok = (var_l > min_var) & (var_r > min_var)
        ok[:, : d + k // 2] = False
        with np.errstate(invalid="ignore", divide="ignore"):
            z = (slr - sl * sr / count) / np.sqrt(var_l * var_r)
        vol[i] = np.where(ok, z, -np.inf)
    return vol


def _subpixel(vol: np.ndarray, best: np.ndarray) -> np.ndarray:
    d_count = vol.shape[0]
    i0 = np.clip(best, 1, d_count - 2)
    yy, xx = np.indices(best.shape)
    c0, c1, c2 = vol[i0 - 1, yy, xx], vol[i0, yy, xx], vol[i0 + 1, yy, xx]
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = c0 - 2 * c1 + c2
        off = np.where(np.isfinite(denom) & (denom < 0), 0.5 * (c0 - c2) / denom, 0.0)
    edge = (best == 0) | (best == d_count - 1)
    return best + np.where(edge, 0.0, np.clip(off, -0.5, 0.5))


def spacetime_disparity(left: np.ndarray, right: np.ndarray, cfg: SpacetimeConfig = SpacetimeConfig(),
                        progress: bool = False) -> SpacetimeResult:
    """Disparity of the left view from N rectified frame pairs.

    Args:
        left: (N, H, W) float32 in [0, 1], rectified left frames.
        right: (N, H, W) float32 in [0, 1], rectified right frames, same exposure order.
        cfg: matching settings.

    Returns:
        the disparity (``d = x_left - x_right``, pixels, NaN = unsure) and the best score.
    """
    if left.ndim != 3 or left.shape != right.shape:
        raise MonobinoError(f"space-time: left {left.shape} and right {right.shape} must both be (N, H, W)")
    if cfg.num_disparities < 1:
        raise MonobinoError(f"--num-disparities: must be >= 1, got {cfg.num_disparities}")
    if cfg.window % 2 != 1 or cfg.window < 1:
        raise MonobinoError(f"--window: must be odd and >= 1, got {cfg.window}")
    vol = zncc_volume(left, right, cfg, progress)
    best = np.argmax(vol, axis=0)
    score = np.take_along_axis(vol, best[None], 0)[0]
    # Uniqueness: the best score more than 1 px away must be clearly lower.
    idx = np.arange(vol.shape[0])[:, None, None]
    far = np.where(np.abs(idx - best[None]) > 1, vol, -np.inf).max(axis=0)
    disp = (_subpixel(vol, best) + cfg.min_disparity).astype(np.float32)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(score) & (score >= cfg.min_score) & (score - far >= cfg.uniqueness)
    # Left-right check: the right pixel's own best match must lead back.
    h, w = best.shape
    xs = np.arange(w)
    right_best = np.full((h, w), -1, np.int64)
    right_score = np.full((h, w), -np.inf, np.float32)
    for i in range(vol.shape[0]):
        d = cfg.min_disparity + i
        if d >= w:
            break
        s = vol[i, :, d:]  # left pixel x = xr + d, right pixel xr
        better = s > right_score[:, : w - d]
        right_score[:, : w - d] = np.where(better, s, right_score[:, : w - d])
        right_best[:, : w - d] = np.where(better, d, right_best[:, : w - d])
    xr = np.clip(np.rint(xs[None, :] - disp).astype(int), 0, w - 1)
    back = right_best[np.arange(h)[:, None], xr]
    ok &= (back >= 0) & (np.abs(back - disp) <= cfg.lr_tolerance_px + 0.5)
    if cfg.max_jump_px > 0:
        step = np.ones((3, 3), np.uint8)
        hi = cv2.dilate(np.where(ok, disp, -1e6).astype(np.float32), step)
        lo = cv2.erode(np.where(ok, disp, 1e6).astype(np.float32), step)
        edge = (ok & (hi - disp > cfg.max_jump_px)) | (ok & (disp - lo > cfg.max_jump_px))
        near_edge = cv2.dilate(edge.astype(np.uint8), np.ones((cfg.window, cfg.window), np.uint8)).astype(bool)
        ok &= ~near_edge
    if cfg.rim_px > 0:
        ok &= cv2.erode(ok.astype(np.uint8), np.ones((2 * cfg.rim_px + 1,) * 2, np.uint8)).astype(bool)
    return SpacetimeResult(np.where(ok, disp, np.nan).astype(np.float32), np.where(np.isfinite(score), score, np.nan).astype(np.float32))
