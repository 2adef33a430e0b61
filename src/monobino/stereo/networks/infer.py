"""Running a trained network on one rectified pair of numpy images."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn


def image_tensor(img: np.ndarray) -> torch.Tensor:
    """(H, W) or (H, W, 3) float32 in [0, 1] → (1, 3, H, W); a grey image is replicated to 3 channels."""
    t = torch.from_numpy(np.ascontiguousarray(img, dtype=np.float32))
    t = t.unsqueeze(-1).expand(*t.shape, 3) if t.dim() == 2 else t
    return t.permute(2, 0, 1).unsqueeze(0).contiguous()


def pad_to(t: torch.Tensor, divisor: int, value: float = 0.0) -> torch.Tensor:
    """Pad (B, C, H, W) with ``value`` at the bottom and right to multiples of ``divisor``."""
    ph, pw = -t.shape[-2] % divisor, -t.shape[-1] % divisor
    return F.pad(t, (0, pw, 0, ph), mode="constant", value=value) if ph or pw else t


def cpu_has_bf16() -> bool:
    """Whether this CPU computes bfloat16 natively (AVX512-BF16 or AMX), where it halves the time."""
    try:
        flags = open("/proc/cpuinfo").read()
    except OSError:
        return False
    return " avx512_bf16" in flags or " amx_bf16" in flags


def use_bf16(precision: str, device: str | torch.device) -> bool:
    """``precision``: ``fp32``, ``bf16``, or ``auto`` (bf16 on a CPU that has it natively)."""
    if precision not in ("auto", "fp32", "bf16"):
        raise ValueError(f"precision: auto, fp32 or bf16, got {precision!r}")
    return precision == "bf16" or (precision == "auto" and torch.device(device).type == "cpu" and cpu_has_bf16())


@torch.no_grad()
def network_disparity(model: nn.Module, left: np.ndarray, right: np.ndarray, hints: np.ndarray | None = None,
                      device: str | torch.device = "cpu", start: np.ndarray | None = None,
                      start_valid: np.ndarray | None = None, bf16: bool = False) -> np.ndarray:
    """Disparity of a rectified pair from a trained network.

    Args:
        model: a :class:`RAFTStereo` or :class:`PSMNet` in eval mode.
        left: (H, W, 3) or (H, W) float32 in [0, 1], rectified left (RGB) image.
        right: (H, W) or (H, W, 3) float32 in [0, 1], rectified right (IR) image.
        hints: (H, W) float32 hint disparity, pixels, NaN = none; None or all-NaN = passive.
        device: where to run.
        start: (H, W) float32 disparity to start from, pixels (classical-start networks only).
        start_valid: (H, W) bool, where ``start`` was measured rather than filled.
        bf16: run the layers in bfloat16 (autocast; the output stays float32).

    Returns:
        (H, W) float32 disparity ``d = x_left - x_right``, pixels, dense.
    """
    h, w = left.shape[:2]
    div = model.config.divisor
    lt = pad_to(image_tensor(left).to(device), div)
    rt = pad_to(image_tensor(right).to(device), div)
    ht = None
    if hints is not None and np.isfinite(hints).any():
        ht = pad_to(torch.from_numpy(hints.astype(np.float32))[None, None].to(device), div, float("nan"))
    kw = {}
    if start is not None:
        kw["start"] = pad_to(torch.from_numpy(start.astype(np.float32))[None, None].to(device), div)
        if start_valid is not None:
            kw["start_valid"] = pad_to(torch.from_numpy(start_valid.astype(np.float32))[None, None].to(device), div)
    with torch.autocast(torch.device(device).type, dtype=torch.bfloat16, enabled=bf16):
        out = model(lt, rt, ht, **kw)[-1].float()
    return out[0, 0, :h, :w].clamp_min(0).cpu().numpy().astype(np.float32)
