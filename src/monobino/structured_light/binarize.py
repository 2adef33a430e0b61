"""Local-mean binarisation (Wang et al. 2013): brightness differences between live and reference vanish."""

from __future__ import annotations

import cv2
import numpy as np


def binarize(img: np.ndarray, window: int = 9, offset: float = 0.0) -> np.ndarray:
    """1 where a pixel is brighter than the mean of its ``window``×``window`` neighbourhood.

    Args:
        img: (H, W) float32 in [0, 1], or uint8.
        window: odd side of the local-mean box, pixels.
        offset: margin above the local mean, same units as ``img``.

    Returns:
        (H, W) uint8 in {0, 1}.
    """
    f = img.astype(np.float32, copy=False)
    mean = cv2.blur(f, (window, window), borderType=cv2.BORDER_REFLECT)
    return (f > mean + offset).view(np.uint8)
