"""The reference image prepared once per device (:func:`prepare_reference`): rectified, its dot
spacing measured, the matching level and window chosen from it, binarised and padded for matching."""

from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from monobino.cache import BoundedCache
from monobino.errors import MonobinoWarning
from monobino.reproject.disparity import MIN_DEPTH_M
from monobino.rig import Rig
from monobino.structured_light.detect import detect_dots, dot_density, smoothed_response, threshold_dots
from monobino.structured_light.lcn import local_contrast, pad_reference_lcn
from monobino.structured_light.match import pad_reference
from monobino.structured_light.config import MAX_WINDOW, MSLConfig
from monobino.structured_light.geometry import _back_maps, _geometry, _shift_range

_REFERENCE_CACHE: BoundedCache[PreparedReference] = BoundedCache(4)
MIN_REFERENCE_DOTS = 100
"""Fewest projector dots the reference image must show for structured light to run (a projector
casts thousands); with fewer, structured light is off and the stereo matchers run alone."""


@dataclass(frozen=True, eq=False)
class PreparedReference:
    """What the matcher needs of a device's reference image, computed once per device.

    ``level``: matching at 1/2^level of the image size; ``radius``: window half-size there;
    ``t_min``, ``n_hyp``: the shifts searched there (``t = u_ref - u_live``, rectified pixels of
    that level); ``padded``: the binarised reference at that level (:func:`pad_reference`);
    ``dot_spacing_px``: measured in the reference at full size; ``homography``: (3, 3) IR pixels →
    rectified pixels, None when the projector is on the IR camera's x axis; ``back_map``: (H, W, 2)
    float32 rectified position of each IR pixel, ``z_factor``: (H, W) float32 IR z-depth per
    rectified z-depth there (both None when not rectified); ``inv_z_ref``: (3,) ``1 / Z`` of the
    reference wall at rectified pixel (u, v) is ``a u + b v + c``; ``f_b``: focal length × signed x
    offset of the projector in the rectified frame, px·m.
    """

    level: int
    radius: int
    t_min: int
    n_hyp: int
    padded: np.ndarray
    dot_spacing_px: float
    homography: np.ndarray | None
    back_map: np.ndarray | None
    z_factor: np.ndarray | None
    inv_z_ref: np.ndarray
    f_b: float
    has_dots: bool = True
    """False when the reference shows too few dots (:data:`MIN_REFERENCE_DOTS`): structured light is off."""
    rect_size: tuple[int, int] | None = None
    """(width, height) of the rectified grid (it holds the whole IR image); None when not rectified."""
    frame: tuple[int, int, int, int] | None = None
    """(x0, y0, width, height) of the IR image's own extent in the rectified grid, full size, where
    the noise is measured; None when not rectified."""
    edge_side: int = 0
    """Side of the edge check's small window, pixels of the matching level (0 = no check)."""
    image: np.ndarray | None = None
    """(H, W) float32 the reference at the matching level (rectified), for the edge check."""
    inside: np.ndarray | None = None
    """(H, W) bool at the matching level: the rectified grid's pixels that the IR image covers
    (None when not rectified: all of them)."""
    lcn: tuple[np.ndarray, np.ndarray] | None = None
    """:func:`monobino.structured_light.lcn.pad_reference_lcn` of the contrast-normalised reference
    at the matching level (None: no matching on it)."""
    lcn_side: int = 0
    """Side of the contrast normalisation's box, pixels of the matching level."""



def _downsample(img: np.ndarray, level: int) -> np.ndarray:
    """1/2^level of the image by 2×2 means; a last odd row or column is left out, so that coarse
    pixel i covers exactly full pixels 2^level i … 2^level (i + 1) - 1."""
    s = 2**level
    h, w = img.shape
    img = img[: h - h % s, : w - w % s]
    for _ in range(level):
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    return img


def _window(frame: tuple[int, int, int, int] | None, level: int = 0) -> tuple[slice, slice] | None:
    """(rows, columns) at ``level`` of a full-size (x0, y0, width, height) window; None for None."""
    if frame is None:
        return None
    x0, y0, w, h = (v // 2**level for v in frame)
    return slice(y0, y0 + h), slice(x0, x0 + w)


def _dots(img: np.ndarray, config: MSLConfig, dot_spacing_px: float, level: int,
          frame: tuple[int, int, int, int] | None = None, lcn_side: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
    """An image at the matching level prepared the same way for the reference and the live image
    (``frame``: where a rectified grid's noise is measured, :attr:`PreparedReference.frame`): its
    binarised dots, and, for ``lcn_side`` > 0, its dots' top-hat normalised by its local contrast
    over ``lcn_side`` pixels with the noise as the floor (for
    :func:`~monobino.structured_light.lcn.lcn_match`; the room light's shading and coarser texture
    go), else None."""
    spacing = dot_spacing_px / 2**level
    # The top-hat's square: 3 px where dots are a few pixels apart, 5 px where they are far apart.
    dot_px = 3 if spacing < 10 else 5
    th, sigma = smoothed_response(img, dot_px, config.smooth * spacing, _window(frame, level))
    binary = threshold_dots(th, sigma, dot_px, config.k_noise, config.rel_peak)
    return binary, local_contrast(th, lcn_side, config.lcn_floor * sigma) if lcn_side else None


def _odd(length_px: float, least: int) -> int:
    """The odd window side nearest ``length_px``, at least ``least``."""
    return max(least, 2 * int(round((length_px - 1) / 2)) + 1)


def prepare_reference(reference: np.ndarray, rig: Rig, config: MSLConfig = MSLConfig(),
                      min_depth_m: float = MIN_DEPTH_M) -> PreparedReference:
    """Rectify, measure and binarise the reference image once per device (cached by content).

    Args:
        reference: (H, W) float32 in [0, 1], the IR camera's image of the pattern on the wall at ``Z_ref``.
        rig: the device.
        config: matching parameters.
        min_depth_m: nearest depth searched, metres.
    """
    key = (zlib.crc32(np.ascontiguousarray(reference).view(np.uint8)), reference.shape, reference.dtype.str,
           rig.ir.K.tobytes(), rig.ir.D.tobytes(), rig.T_projector_from_ir.tobytes(), rig.reference_distance_m,
           np.asarray(rig.reference_normal, float).tobytes(), config, min_depth_m)
    return _REFERENCE_CACHE.get(key, lambda: _prepare_reference(reference, rig, config, min_depth_m))


def _prepare_reference(reference: np.ndarray, rig: Rig, config: MSLConfig, min_depth_m: float) -> PreparedReference:
    ref = np.ascontiguousarray(reference, dtype=np.float32)
    if rig.ir.has_distortion:
        ref = cv2.undistort(ref, rig.ir.K, rig.ir.D)
    geo = _geometry(rig)
    inv, f_b = geo.inv_z_ref, geo.f_b
    H = back = z_factor = frame = None
    if geo.R is not None:
        H, back, z_factor = _back_maps(rig, geo)
        ref = cv2.warpPerspective(ref, H, geo.size, flags=cv2.INTER_LINEAR, borderValue=0.0)
        frame = (*geo.frame, *rig.ir.size)
    # The dot spacing, measured where it is cheap and certain: blobs of the full-size reference (in
    # a rectified grid, within the IR image's own extent).
    window = _window(frame) or (slice(None), slice(None))
    density = dot_density(np.ascontiguousarray(detect_dots(ref, 3, 4.0, 0.5)[window]))
    spacing = 1.0 / np.sqrt(max(density, 1e-6))
    level = 0
    while spacing / 2**level > config.max_dot_spacing_px and level < 3:
        level += 1
    win = max(5, config.window or _odd(np.sqrt(config.dots_per_window) * spacing / 2**level, 5))
    ct_min, cn = _shift_range(geo, config, min_depth_m, level)
    n_dots = int(round(density * reference.size))
    if n_dots < MIN_REFERENCE_DOTS or win > MAX_WINDOW:
        warnings.warn(MonobinoWarning(
            f"reference image: {n_dots} projector dots found (at least {MIN_REFERENCE_DOTS} needed, spread over the "
            "image): structured light is off, stereo runs alone"), stacklevel=2)
        prep = PreparedReference(level, win // 2, ct_min, cn, np.zeros((1, 1), np.uint8), float(spacing), H, back,
                                 z_factor, inv, f_b, False, geo.size if H is not None else None, frame)
    else:
        ref_l = _downsample(ref, level)
        lcn_side = _odd(config.lcn_window * spacing / 2**level, 3) if config.lcn_window > 0 else 0
        ref_b, ref_n = _dots(ref_l, config, spacing, level, frame, lcn_side)
        padded = pad_reference(ref_b, ct_min, cn, win // 2)
        side = _odd(config.edge_window * spacing / 2**level, 5) if config.edge_window > 0 else 0
        inside = None
        if H is not None:
            ones = cv2.warpPerspective(np.ones(rig.ir.size[::-1], np.float32), H, geo.size, flags=cv2.INTER_NEAREST)
            inside = _downsample(ones, level) > 0.999
        lcn = None if ref_n is None else pad_reference_lcn(ref_n, ct_min, cn, win // 2)
        prep = PreparedReference(level, win // 2, ct_min, cn, padded, float(spacing), H, back, z_factor, inv, f_b,
                                 True, geo.size if H is not None else None, frame, side, ref_l if side else None,
                                 inside, lcn, lcn_side)
    return prep
