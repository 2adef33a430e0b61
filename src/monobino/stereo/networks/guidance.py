"""Guided Stereo Matching inside a network's cost volume: hints at the volume's resolution, the
Gaussian modulation, and the normalised correlation it needs (scores in [0, 1], so that the
Gaussian can only peak a score, never invert one)."""

from __future__ import annotations

import torch
import torch.nn.functional as F


def downsample_hints(hints: torch.Tensor, factor: int, max_spread: float = 1.0) -> torch.Tensor:
    """Bring sparse hints to a ``factor``-times coarser grid without mixing surfaces.

    Each coarse pixel takes the nearest surface among the valid hints of its ``factor × factor``
    block (the largest disparity: at a depth edge the foreground covers the block's centre as often
    as not, and a mean would lie on neither surface), divided by ``factor`` (a resize by ``s`` along
    u multiplies disparity by ``s``). A block whose hints disagree by more than ``max_spread``
    coarse pixels straddles an edge and gives no hint; a block without hints stays a hole.

    Args:
        hints: (B, 1, H, W) float, disparity in pixels of the input grid; NaN = no hint.
        factor: integer downsampling factor; ``H`` and ``W`` must be multiples of it.
        max_spread: largest disagreement kept, pixels of the coarse grid.

    Returns:
        (B, 1, H / factor, W / factor) float, disparity in pixels of the coarse grid; NaN = no hint.

    >>> h = torch.full((1, 1, 4, 4), float("nan")); h[0, 0, 0, 0] = 8.0; h[0, 0, 1, 1] = 9.0
    >>> h[0, 0, 2, 2] = 8.0; h[0, 0, 3, 3] = 40.0
    >>> downsample_hints(h, 2)[0, 0].tolist()
    [[4.5, nan], [nan, nan]]
    """
    if factor == 1:
        return hints
    valid = torch.isfinite(hints)
    big = torch.finfo(hints.dtype).max
    near = F.max_pool2d(torch.where(valid, hints, torch.full_like(hints, -big)), factor)
    far = -F.max_pool2d(torch.where(valid, -hints, torch.full_like(hints, -big)), factor)
    ok = F.max_pool2d(valid.to(hints.dtype), factor) > 0.5
    ok &= (near - far) <= max_spread * factor
    return torch.where(ok, near / factor, torch.full_like(near, float("nan")))


def gsm_factor(hints: torch.Tensor, disparities: torch.Tensor, lam: float, sigma: float) -> torch.Tensor:
    """The GSM gain ``1 - v + v λ exp(-(d - g)^2 / (2 σ^2))`` for each pixel and hypothesis.

    Args:
        hints: (B, 1, H, W) hint disparity ``g``, pixels of the volume's grid; NaN = none (``v = 0``).
        disparities: (D,) or broadcastable to (B, D, H, W): the disparity of each hypothesis, same pixels.
        lam: ``λ >= 1``.
        sigma: Gaussian width, pixels of the volume's grid.

    Returns:
        (B, D, H, W) gain, 1 where there is no hint, in ``(0, λ]`` elsewhere.
    """
    if lam < 1:
        raise ValueError(f"gsm lambda: must be >= 1, got {lam}")
    v = torch.isfinite(hints)
    g = torch.where(v, hints, torch.zeros_like(hints))
    d = disparities.view(1, -1, 1, 1) if disparities.dim() == 1 else disparities
    gauss = lam * torch.exp(-((d - g) ** 2) / (2.0 * sigma * sigma))
    return torch.where(v, gauss, torch.ones_like(gauss))


def normalised_correlation(f_left: torch.Tensor, f_right: torch.Tensor, eps: float = 1e-3) -> torch.Tensor:
    """All-pairs correlation along rows, normalised to [0, 1]:
    ``C = <Fl, Fr> / (2 (|Fl| + ε)(|Fr| + ε)) + 0.5``.

    Args:
        f_left: (B, C, H, W) left features.
        f_right: (B, C, H, W) right features.

    Returns:
        (B, H, W, W) ``C[b, y, x, x']`` for left pixel ``x`` and right pixel ``x'`` of row ``y``.
    """
    nl = f_left.norm(dim=1, keepdim=True) + eps
    nr = f_right.norm(dim=1, keepdim=True) + eps
    fl = (f_left / nl).permute(0, 2, 3, 1)
    fr = (f_right / nr).permute(0, 2, 1, 3)
    return torch.matmul(fl, fr) * 0.5 + 0.5


def gsm_allpairs(corr: torch.Tensor, hints: torch.Tensor, lam: float, sigma: float) -> torch.Tensor:
    """GSM on an all-pairs row volume: hypothesis ``x'`` of left pixel ``x`` has disparity ``x - x'``.

    Args:
        corr: (B, H, W, W2) scores in [0, 1] (:func:`normalised_correlation`).
        hints: (B, 1, H, W) hint disparity on the volume's grid; NaN = none.
        lam: ``λ >= 1``.
        sigma: pixels of the volume's grid.

    Returns:
        (B, H, W, W2) modulated scores, unchanged where there is no hint.
    """
    w, w2 = corr.shape[2], corr.shape[3]
    x = torch.arange(w, device=corr.device, dtype=corr.dtype).view(1, 1, 1, w)
    xr = torch.arange(w2, device=corr.device, dtype=corr.dtype).view(1, w2, 1, 1)
    gain = gsm_factor(hints, x - xr, lam, sigma)  # (B, W2, H, W)
    return corr * gain.permute(0, 2, 3, 1)
