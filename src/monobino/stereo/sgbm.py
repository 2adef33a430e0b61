"""The passive baseline: OpenCV semi-global block matching on RGB grey vs IR."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monobino.errors import check_image, check_same_size


@dataclass(frozen=True)
class SGBMConfig:
    """OpenCV StereoSGBM parameters (penalties are scaled by the block area as OpenCV suggests)."""

    block_size: int = 5
    """Matching block side, pixels (odd)."""
    uniqueness_ratio: int = 10
    """OpenCV uniquenessRatio, percent."""
    speckle_window_size: int = 100
    """Largest speckle blob removed, pixels."""
    speckle_range: int = 2
    """Disparity step that separates speckle blobs, pixels."""
    disp12_max_diff: int = 1
    """Left-right consistency tolerance, pixels."""


def to_uint8(img: np.ndarray) -> np.ndarray:
    """(H, W) float in [0, 1] → uint8."""
    return np.clip(np.rint(img * 255), 0, 255).astype(np.uint8)


def sgbm_fixed_to_disparity(raw: np.ndarray, min_disparity: int = 0) -> np.ndarray:
    """OpenCV's int16 ×16 fixed-point disparity → float32 pixels, NaN where invalid.

    >>> sgbm_fixed_to_disparity(np.array([[16, 40, -16]], np.int16)).tolist()
    [[1.0, 2.5, nan]]
    """
    d = raw.astype(np.float32) / 16.0
    d[raw < min_disparity * 16] = np.nan
    return d


def sgbm_disparity(left: np.ndarray, right: np.ndarray, num_disparities: int,
                   config: SGBMConfig = SGBMConfig()) -> np.ndarray:
    """Passive stereo with OpenCV StereoSGBM (3-way, 8 directions approximated).

    Args:
        left: (H, W) float32 in [0, 1], rectified left (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right (IR).
        num_disparities: search range ``0 .. num_disparities - 1``, pixels (rounded up to a multiple
            of 16; :func:`monobino.reproject.disparity_range`).

    Returns:
        (H, W) float32 disparity, pixels, NaN = none.
    """
    check_image(left, "H W", name="left")
    check_image(right, "H W", name="right")
    check_same_size(left.shape, right.shape, "left", "right")
    bs = config.block_size
    nd = int(np.ceil(num_disparities / 16) * 16)
    matcher = cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=nd, blockSize=bs, P1=8 * bs * bs, P2=32 * bs * bs,
        disp12MaxDiff=config.disp12_max_diff, uniquenessRatio=config.uniqueness_ratio,
        speckleWindowSize=config.speckle_window_size, speckleRange=config.speckle_range,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    return sgbm_fixed_to_disparity(matcher.compute(to_uint8(left), to_uint8(right)))
