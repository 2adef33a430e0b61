"""The sequence loss of RAFT-Stereo (also used, with its few outputs, for PSMNet's hourglasses)."""

from __future__ import annotations

import torch


def sequence_loss(predictions: list[torch.Tensor], disparity: torch.Tensor, valid: torch.Tensor,
                  gamma: float = 0.9, max_disparity: float | None = None) -> tuple[torch.Tensor, dict[str, float]]:
    """``Σ_i γ^(n-1-i) mean_valid |d_i - d_gt|``, plus metrics of the last prediction.

    Args:
        predictions: n tensors (B, 1, H, W), pixels.
        disparity: (B, 1, H, W) GT, pixels.
        valid: (B, 1, H, W) bool, where the GT counts.
        gamma: weight decay towards earlier predictions.
        max_disparity: GT beyond this (pixels) does not count: a network whose output range ends
            there (PSMNet's soft-argmin) cannot reach it, and would only learn to saturate.

    Returns:
        the scalar loss and ``{"epe", "bad_2"}`` of the last prediction on valid pixels (bad in %).
    """
    n = len(predictions)
    if max_disparity is not None:
        valid = valid & (disparity <= max_disparity)
    v = valid.float()
    denom = v.sum().clamp_min(1.0)
    loss = sum(gamma ** (n - 1 - i) * ((p - disparity).abs() * v).sum() / denom for i, p in enumerate(predictions))
    with torch.no_grad():
        err = (predictions[-1] - disparity).abs()[valid]
        metrics = {"epe": float(err.mean()) if err.numel() else float("nan"),
                   "bad_2": float((err > 2).float().mean() * 100) if err.numel() else float("nan")}
    return loss, metrics
