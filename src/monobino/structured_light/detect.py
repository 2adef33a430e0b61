"""Speckle detection: which pixels belong to a projector dot, whatever the surface's brightness,
texture and distance.

The image is first smoothed at about the dot's size (a matched filter: the noise falls faster than
a dot's peak). A white top-hat at the dot scale (the image minus its morphological opening) keeps what is smaller
than a dot and brighter than its surroundings: the dots, but neither slow shading nor albedo edges.
A pixel is 'on' when its top-hat is above the camera's noise (``k`` noise sigmas, the noise measured
in the image itself) and at least ``rel`` of the strongest top-hat around it. The second test sizes a
dot by its own peak (like a full width at half maximum), so a bright dot of the reference wall and
the same dot, dim, on a far wall binarise to blobs of the same size: that is what lets a binary
window cost compare the two.
"""

from __future__ import annotations

import cv2
import numpy as np


def noise_sigma(img: np.ndarray) -> float:
    """Robust standard deviation of the image's pixel noise, image units.

    The median absolute deviation of a 3×3 high-pass: dots and edges are a small minority of
    pixels, so the median sees the noise. Computed on every other row, the median on every other
    pixel of those, to keep it cheap.

    Args:
        img: (H, W) float32.

    Returns:
        sigma, same units as ``img``.
    """
    sub = np.ascontiguousarray(img[::2])
    hp = (sub - cv2.blur(sub, (3, 3), borderType=cv2.BORDER_REFLECT))[::2, ::2].ravel()
    dev = np.abs(hp - _median(hp))
    # A 3×3 box high-pass keeps sqrt(8/9) of white noise's standard deviation.
    return float(1.4826 * _median(dev) / np.sqrt(8.0 / 9.0))


def _median(x: np.ndarray) -> float:
    return float(np.partition(x, x.size // 2)[x.size // 2])


def dot_response(img: np.ndarray, dot_px: int) -> np.ndarray:
    """White top-hat: the image minus its opening by a ``dot_px``×``dot_px`` square.

    Args:
        img: (H, W) float32 in [0, 1].
        dot_px: odd side of the structuring element, a little more than a dot's diameter, pixels.

    Returns:
        (H, W) float32 >= 0, image units.
    """
    se = cv2.getStructuringElement(cv2.MORPH_RECT, (dot_px, dot_px))
    return img - cv2.morphologyEx(img, cv2.MORPH_OPEN, se, borderType=cv2.BORDER_REPLICATE)


def detect_dots(img: np.ndarray, dot_px: int = 3, k_noise: float = 2.0, rel_peak: float = 0.5,
                smooth_px: float = 0.6, noise_window: tuple[slice, slice] | None = None) -> np.ndarray:
    """1 where a pixel belongs to a projector dot.

    Invariant to an affine change of brightness (gain and offset), since the top-hat ignores the
    offset and the noise is measured in the same image.

    Args:
        img: (H, W) float32 in [0, 1].
        dot_px: odd side of the top-hat's structuring element and of the peak neighbourhood, pixels.
        k_noise: a dot pixel's top-hat exceeds this many noise sigmas.
        rel_peak: ... and this fraction of the largest top-hat within ``dot_px`` of it.
        smooth_px: Gaussian sigma of the matched filter, pixels (0 = none).
        noise_window: (rows, columns) where the noise is measured; None = the whole image.

    Returns:
        (H, W) uint8 in {0, 1}.
    """
    th, sigma = smoothed_response(img, dot_px, smooth_px, noise_window)
    return threshold_dots(th, sigma, dot_px, k_noise, rel_peak)


def smoothed_response(img: np.ndarray, dot_px: int, smooth_px: float,
                      noise_window: tuple[slice, slice] | None = None) -> tuple[np.ndarray, float]:
    """The matched filter and the white top-hat of :func:`detect_dots`, and the noise it measures.

    Returns:
        (H, W) float32 top-hat of the smoothed image, image units; the smoothed image's noise
        sigma (:func:`noise_sigma`, within ``noise_window``).
    """
    f = np.ascontiguousarray(img, dtype=np.float32)
    if smooth_px > 0:
        f = cv2.GaussianBlur(f, (0, 0), smooth_px)
    return dot_response(f, dot_px), noise_sigma(f if noise_window is None else f[noise_window])


def threshold_dots(th: np.ndarray, sigma: float, dot_px: int, k_noise: float, rel_peak: float) -> np.ndarray:
    """:func:`detect_dots`'s test on a top-hat ``th`` with noise ``sigma``: (H, W) uint8 in {0, 1}."""
    peak = cv2.dilate(th, cv2.getStructuringElement(cv2.MORPH_RECT, (dot_px, dot_px)), borderType=cv2.BORDER_REPLICATE)
    return ((th > k_noise * max(sigma, 1e-6)) & (th >= rel_peak * peak)).view(np.uint8)


def repair_dots(img: np.ndarray, open_px: int = 5, k_noise: float = 4.0, grow_px: int = 1) -> np.ndarray:
    """The image with the projector's dots painted over, for a matcher that compares it with an image
    without them (the RGB camera has an IR-cut filter).

    The pixels :func:`detect_dots` finds (at ``k_noise`` noise sigmas), grown by ``grow_px``, take the
    value of the image's grey opening by a disc of ``open_px`` (what lies under and around a dot);
    every other pixel is left as it is, so the texture between the dots survives.

    Args:
        img: (H, W) float32 in [0, 1].
        open_px: diameter of the opening's disc, pixels (a little more than a dot).
        k_noise: detection threshold in noise sigmas (stricter than the structured light's 2: a
            passive image's own bright specks are mostly left alone).
        grow_px: the detected dots are dilated by this many pixels (their faint rims).

    Returns:
        (H, W) float32 in [0, 1].

    >>> img = np.full((32, 32), 0.3, np.float32); img[10, 12] = img[20, 5] = 0.9
    >>> out = repair_dots(img)
    >>> bool(np.abs(out - 0.3).max() < 1e-6)
    True
    """
    f = np.ascontiguousarray(img, dtype=np.float32)
    dots = detect_dots(f, k_noise=k_noise)
    if grow_px > 0:
        dots = cv2.dilate(dots, np.ones((2 * grow_px + 1, 2 * grow_px + 1), np.uint8))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (open_px, open_px))
    return np.where(dots > 0, cv2.morphologyEx(f, cv2.MORPH_OPEN, disc, borderType=cv2.BORDER_REPLICATE), f)


def dot_density(binary: np.ndarray) -> float:
    """Dots per pixel of a binarised reference image: connected blobs over the image's area."""
    n, _ = cv2.connectedComponents(binary, connectivity=8)
    return (n - 1) / binary.size
