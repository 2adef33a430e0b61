"""Structured-light depth in the IR frame: binarise, block-match against the reference, validate, eq. 1."""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from monobino.errors import MonobinoError, check_image, check_same_size
from monobino.reproject.disparity import MIN_DEPTH_M
from monobino.rig import Rig
from monobino.structured_light.binarize import binarize
from monobino.structured_light.depth import depth_to_msl_disparity, msl_disparity_to_depth
from monobino.structured_light.match import block_match, pad_reference

_REFERENCE_CACHE: dict = {}


@dataclass(frozen=True)
class MSLConfig:
    """Structured-light matching."""

    window: int = 21
    """Matching window side, pixels (odd; the paper uses 21×21)."""
    binarize_window: int = 11
    """Side of the local-mean box used for binarisation, pixels (odd)."""
    binarize_offset: float = 0.012
    """A pixel is 'on' only this far above its local mean (in [0, 1] units): keeps noise off."""
    max_depth_m: float = 4.0
    """Farthest depth searched, metres."""
    max_cost: float = 0.3
    """Largest accepted Hamming cost, as a fraction of the window."""
    uniqueness: float = 0.15
    """Second-best cost must exceed the best by this fraction of itself."""
    min_fill: float = 0.04
    """Smallest fraction of 'on' pixels in a window (no speckles there: dark, far or washed out)."""
    speckle_size: int = 200
    """Connected disparity blobs smaller than this (pixels at 1280×960, scaled with the image area) are removed."""
    speckle_range_px: float = 1.0
    """Disparity step that separates blobs for the speckle filter, pixels."""


@dataclass(eq=False)
class MSLResult:
    """Structured-light output in the IR image (undistorted IR pixels).

    ``disparity``: (H, W) float32 ``d_m`` of eq. 1, pixels (0 at ``Z_ref``), NaN = invalid;
    ``depth_m``: (H, W) float32 z-depth, metres, IR frame, NaN = invalid; ``valid``: (H, W) bool.
    """

    disparity: np.ndarray
    depth_m: np.ndarray
    valid: np.ndarray

    @property
    def density(self) -> float:
        """Fraction of pixels with a depth."""
        return float(self.valid.mean())


def shift_range(rig: Rig, config: MSLConfig, min_depth_m: float = MIN_DEPTH_M) -> tuple[int, int]:
    """Integer shifts ``t = u_ref - u_live`` that cover ``[min_depth_m, config.max_depth_m]`` → (t_min, n_hyp).

    With the default window and 0.5–4 m at 1280×960, the 121 hypotheses run the faster 16-bit
    matcher (up to 128)."""
    b, f, z_ref = rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m
    d = depth_to_msl_disparity(np.array([min_depth_m, config.max_depth_m]), b, f, z_ref)
    t = -rig.msl_shift_sign * d
    t_min = int(np.floor(t.min())) - 1
    t_max = int(np.ceil(t.max())) + 1
    return t_min, t_max - t_min + 1


def remove_speckles(shift: np.ndarray, t_min: int, n_hyp: int, max_size: int, max_step_px: float) -> np.ndarray:
    """Small isolated blobs of a shift map (OpenCV ``filterSpeckles``): the mask of pixels to drop.

    OpenCV filters int16 maps, so the shifts are offset by ``t_min`` and quantised with the finest
    step that fits ``n_hyp`` hypotheses into int16 (1/16 px up to 2047 hypotheses), never overflowing.

    Args:
        shift: (H, W) float32 shifts in ``[t_min, t_min + n_hyp - 1]``, pixels; NaN = none.
        t_min, n_hyp: the searched range.
        max_size: blobs of at most this many pixels are removed.
        max_step_px: neighbours closer than this belong to one blob, pixels.

    Returns:
        (H, W) bool, True where a valid pixel belongs to a removed blob.
    """
    scale = min(16.0, 65000.0 / (n_hyp + 1))
    valid = np.isfinite(shift)
    fixed = np.full(shift.shape, -32768, np.int16)
    fixed[valid] = np.rint((shift[valid] - t_min) * scale - 32500).astype(np.int16)
    cv2.filterSpeckles(fixed, -32768, max_size, max(1, int(round(max_step_px * scale))))
    return valid & (fixed == -32768)


def _check(config: MSLConfig, min_depth_m: float) -> None:
    for name in ("window", "binarize_window"):
        v = getattr(config, name)
        if v < 3 or v % 2 == 0:
            raise MonobinoError(f"msl.{name}: must be an odd number >= 3, got {v}")
    if not 0 < min_depth_m < config.max_depth_m:
        raise MonobinoError(f"min_depth_m, msl.max_depth_m: need 0 < min < max, got {min_depth_m}, {config.max_depth_m}")


def _prepared_reference(reference: np.ndarray, config: MSLConfig, t_min: int, n_hyp: int) -> np.ndarray:
    # The reference image is a device constant: binarise and lay it out once per content.
    key = (zlib.crc32(np.ascontiguousarray(reference).view(np.uint8)), reference.shape, reference.dtype.str,
           config.binarize_window, config.binarize_offset, config.window, t_min, n_hyp)
    if key not in _REFERENCE_CACHE:
        if len(_REFERENCE_CACHE) >= 4:
            _REFERENCE_CACHE.pop(next(iter(_REFERENCE_CACHE)))
        ref_b = binarize(reference, config.binarize_window, config.binarize_offset)
        _REFERENCE_CACHE[key] = pad_reference(ref_b, t_min, n_hyp, config.window // 2)
    return _REFERENCE_CACHE[key]


def msl_depth(ir: np.ndarray, reference: np.ndarray, rig: Rig, config: MSLConfig = MSLConfig(),
              min_depth_m: float = MIN_DEPTH_M) -> MSLResult:
    """Structured-light depth from the live IR image and the reference image.

    Args:
        ir: (H, W) float32 in [0, 1], IR camera, projector on.
        reference: (H, W) float32 in [0, 1], the IR camera's image of the pattern on the wall at ``Z_ref``.
        rig: the device; the sign of the shift follows from the projector's pose.
        config: matching parameters.
        min_depth_m: nearest depth searched, metres.

    Returns:
        :class:`MSLResult` on the undistorted IR pixel grid (the IR image itself when it has no
        distortion).
    """
    check_image(ir, "H W", name="ir")
    check_image(reference, "H W", name="reference")
    check_same_size(ir.shape, reference.shape, "ir", "reference")
    _check(config, min_depth_m)
    if rig.ir.has_distortion:
        ir = cv2.undistort(ir, rig.ir.K, rig.ir.D)
        reference = cv2.undistort(reference, rig.ir.K, rig.ir.D)
    live_b = binarize(ir, config.binarize_window, config.binarize_offset)
    t_min, n_hyp = shift_range(rig, config, min_depth_m)
    r = config.window // 2
    shift = block_match(live_b, _prepared_reference(reference, config, t_min, n_hyp), t_min, n_hyp, r,
                           config.max_cost, config.uniqueness)
    area = config.window * config.window
    ones = cv2.boxFilter(live_b, cv2.CV_16U, (config.window, config.window), normalize=False, borderType=cv2.BORDER_CONSTANT)
    shift[ones < config.min_fill * area] = np.nan
    h, w = ir.shape
    max_size = int(round(config.speckle_size * (h * w) / (1280 * 960)))
    if max_size > 0:
        shift[remove_speckles(shift, t_min, n_hyp, max_size, config.speckle_range_px)] = np.nan
    d_m = (-rig.msl_shift_sign * shift).astype(np.float32)
    depth = msl_disparity_to_depth(d_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    depth[(depth < min_depth_m) | (depth > config.max_depth_m)] = np.nan
    valid = np.isfinite(depth)
    d_m[~valid] = np.nan
    return MSLResult(d_m, depth, valid)
