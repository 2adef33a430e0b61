"""The virtual camera's sensor: optical blur, shot and read noise, 8-bit quantisation."""

from __future__ import annotations

import cv2
import numpy as np

from monobino.rig import Rig
from monobino.simulate.config import SimConfig


def resolution_scale(rig: Rig) -> float:
    """Image width relative to the paper's 1280 px: blur and dot sizes are given at 1280 px and scale with it."""
    return rig.ir.width / 1280.0


def camera_noise(img: np.ndarray, cfg: SimConfig, rng: np.random.Generator, noise_scale: float = 1.0) -> np.ndarray:
    """Optical blur, shot and read noise, 8-bit quantisation → float32 in [0, 1] (the blur scales with
    this image's own width: the RGB and IR cameras may differ)."""
    s = cfg.blur_sigma_px * img.shape[1] / 1280.0
    if s > 0.05:
        img = cv2.GaussianBlur(img, (0, 0), s)
    var = cfg.shot_noise * np.clip(img, 0, None) + cfg.read_noise**2
    img = img + rng.standard_normal(img.shape) * np.sqrt(var) * noise_scale
    return (np.clip(np.rint(img * 255), 0, 255) / 255).astype(np.float32)
