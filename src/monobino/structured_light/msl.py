"""Structured-light depth in the IR frame: detect the dots, block-match against the reference, match
what is left on contrast-normalised images (:mod:`~monobino.structured_light.lcn`), validate, check
depth edges (:mod:`~monobino.structured_light.edges`), eq. 1.

The reference image is a device constant, prepared once (:func:`monobino.structured_light.reference.prepare_reference`): the IR–projector
pair is rectified when the projector is not exactly on the IR camera's x axis, the dot spacing is
measured in the reference, and it sets the matching level and the window: where the dots are far
apart (the paper's 1280×960 prototype: about 12 px), the images are matched at 1/2^L of their size,
where a window of the paper's 21–27 px holds enough dots, and the subpixel answer is upsampled, as
Kinect-class devices compute depth below the sensor's resolution.
"""

from __future__ import annotations


import cv2
import numba as nb
import numpy as np

from monobino.errors import check_image, check_same_size
from monobino.reproject.disparity import MIN_DEPTH_M
from monobino.rig import Rig
from monobino.structured_light.depth import depth_to_msl_disparity
from monobino.structured_light.edges import edge_check
from monobino.structured_light.lcn import lcn_match
from monobino.structured_light.match import block_match
from monobino.structured_light.config import MSLConfig, MSLResult, _check
from monobino.structured_light.reference import PreparedReference, _dots, _downsample, prepare_reference


def remove_speckles(shift: np.ndarray, t_min: int, n_hyp: int, max_size: int, max_step_px: float) -> np.ndarray:
    """Small isolated blobs of a shift map (OpenCV ``filterSpeckles``): the mask of pixels to drop.

    OpenCV filters int16 maps, so the shifts are offset by ``t_min`` and quantised with the finest
    step that fits ``n_hyp`` hypotheses into int16 (1/16 px up to 4061 hypotheses), never overflowing.

    Args:
        shift: (H, W) float32 shifts in ``[t_min, t_min + n_hyp - 1]``, pixels; NaN = none.
        t_min, n_hyp: the searched range.
        max_size: blobs of at most this many pixels are removed.
        max_step_px: neighbours closer than this belong to one blob, pixels.

    Returns:
        (H, W) bool, True where a valid pixel belongs to a removed blob.
    """
    scale = min(16.0, 65000.0 / (n_hyp + 1))
    fixed = np.empty(shift.shape, np.int16)
    _quantise(shift, float(t_min), scale, fixed)
    valid = fixed != -32768
    cv2.filterSpeckles(fixed, -32768, max_size, max(1, int(round(max_step_px * scale))))
    return valid & (fixed == -32768)


@nb.njit(cache=True)
def _quantise(shift, t_min, scale, out):
    H, W = shift.shape
    for y in range(H):
        for x in range(W):
            t = shift[y, x]
            out[y, x] = -32768 if not np.isfinite(t) else np.int16(np.rint((t - t_min) * scale - 32500))


def _upsample(coarse: np.ndarray, s: int, shape: tuple[int, int], interpolation: int, fill: float) -> np.ndarray:
    """The inverse of :func:`_downsample`'s grid: ×s, the left-out last rows and columns ``fill``."""
    hc, wc = coarse.shape
    if (hc * s, wc * s) == shape:
        return cv2.resize(coarse, (wc * s, hc * s), interpolation=interpolation)
    out = np.full(shape, fill, np.float32)
    out[: hc * s, : wc * s] = cv2.resize(coarse, (wc * s, hc * s), interpolation=interpolation)
    return out


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _full_shift(near, lin, s, out):
    """The matching level's shift upsampled to full size: ``near``, ``lin`` are its nearest and
    bilinear upsampling, in pixels of that level; the bilinear value is taken within a surface
    (within half a pixel of the nearest one), the nearest at a surface's edges and holes; ×``s``
    gives full-size pixels."""
    H, W = near.shape
    for y in nb.prange(H):
        for x in range(W):
            t0 = near[y, x]
            tl = lin[y, x]
            out[y, x] = (tl if abs(tl - t0) <= 0.5 else t0) * s


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _eq1(shift, inv_a, inv_b, inv_c, f_b, z_min, z_max, bf_m, inv_z_ref, depth, d_m, valid, conf):
    """Full-size shift (pixels, NaN = none) → depth (eq. 1 with the reference wall's inverse-depth
    plane ``1/Z_w = a u + b v + c`` at the reference pixel) and ``d_m`` of eq. 1. Writes ``valid``
    and zeroes ``conf`` where there is no depth.
    """
    H, W = shift.shape
    inv_lo, inv_hi = 1.0 / z_max, 1.0 / z_min
    for y in nb.prange(H):
        for x in range(W):
            t = shift[y, x]
            inv = inv_a * (x + t) + inv_b * y + inv_c - t / f_b
            ok = inv >= inv_lo and inv <= inv_hi  # False for NaN
            depth[y, x] = 1.0 / inv if ok else np.nan
            d_m[y, x] = bf_m * (inv_z_ref - inv) if ok else np.nan
            valid[y, x] = ok
            if not ok:
                conf[y, x] = 0.0


def msl_depth(ir: np.ndarray, reference: np.ndarray, rig: Rig, config: MSLConfig = MSLConfig(),
              min_depth_m: float = MIN_DEPTH_M, prepared: PreparedReference | None = None,
              with_guide: bool = True) -> MSLResult:
    """Structured-light depth from the live IR image and the reference image.

    Args:
        ir: (H, W) float32 in [0, 1], IR camera, projector on.
        reference: (H, W) float32 in [0, 1], the IR camera's image of the pattern on the wall at ``Z_ref``.
        rig: the device; the sign of the shift follows from the projector's pose.
        config: matching parameters.
        min_depth_m: nearest depth searched, metres.
        prepared: :func:`prepare_reference` of ``reference`` with the same rig, config and
            ``min_depth_m``, held by a caller that processes many frames (else looked up in a cache
            by the reference's content).
        with_guide: also make :attr:`MSLResult.guide_depth_m` (the weak matches, for the classical
            fusion); False: leave it None, for a caller that does not use it.

    Returns:
        :class:`MSLResult` on the undistorted IR pixel grid (the IR image itself when it has no
        distortion).
    """
    check_image(ir, "H W", name="ir")
    check_image(reference, "H W", name="reference")
    check_same_size(ir.shape, reference.shape, "ir", "reference")
    _check(config, min_depth_m)
    prep = prepare_reference(reference, rig, config, min_depth_m) if prepared is None else prepared
    if not prep.has_dots:
        nothing = np.full(ir.shape, np.nan, np.float32)
        return MSLResult(nothing, nothing.copy(), np.zeros(ir.shape, bool), np.zeros(ir.shape, np.float32))
    live = np.ascontiguousarray(ir, dtype=np.float32)
    if rig.ir.has_distortion:
        live = cv2.undistort(live, rig.ir.K, rig.ir.D)
    if prep.homography is not None:
        live = cv2.warpPerspective(live, prep.homography, prep.rect_size, flags=cv2.INTER_LINEAR, borderValue=0.0)
    h, w = live.shape
    live_l = _downsample(live, prep.level)
    live_b, live_n = _dots(live_l, config, prep.dot_spacing_px, prep.level, prep.frame, prep.lcn_side)
    r = prep.radius
    weak = min(config.weak_uniqueness, config.uniqueness)
    shift, conf = block_match(live_b, prep.padded, prep.t_min, prep.n_hyp, r, config.max_cost, weak,
                              config.lr_tolerance, config.min_fill)
    hl, wl = live_l.shape if prep.frame is None else (prep.frame[3] // 2**prep.level, prep.frame[2] // 2**prep.level)
    max_size = int(round(config.speckle_size * (hl * wl) / (1280 * 960)))
    lcn = np.zeros(shift.shape, bool)
    reported = np.isfinite(shift) & (conf >= config.uniqueness)
    if prep.lcn is not None:
        # Faint dots: the pixels without a reported binary match, matched on the contrast-normalised
        # images (kept in a frame that shows dots: together at least weak_frame_share of the pixels).
        t2, m2 = lcn_match(live_n, *prep.lcn, prep.t_min, prep.n_hyp, r,
                           config.lcn_min_score, config.lcn_min_margin, ~reported)
        lcn = np.isfinite(t2)
        if np.mean(reported | lcn) < config.weak_frame_share:
            lcn[:] = False
        shift[lcn] = t2[lcn]
        conf[lcn] = m2[lcn]
    guide = None
    if weak < config.uniqueness:
        if with_guide and np.mean(reported | lcn) >= config.weak_frame_share:
            guide = shift.copy()
            if max_size > 0:
                guide[remove_speckles(guide, prep.t_min, prep.n_hyp, max_size, config.speckle_range_px)] = np.nan
        shift[(conf < config.uniqueness) & ~lcn] = np.nan
    if max_size > 0:
        shift[remove_speckles(shift, prep.t_min, prep.n_hyp, max_size, config.speckle_range_px)] = np.nan
    guide_depth = None
    if guide is not None:
        guide_depth = _shift_to_depth(_full_size(guide, prep, (h, w)), _full_conf(conf, prep, (h, w)), prep, rig,
                                      config, min_depth_m)[1]
    if prep.edge_side:
        shift = edge_check(shift, live_l, prep.image, prep.edge_side, r, config.edge_band_px / 2**prep.level,
                           config.edge_min_score, config.edge_hole_px, config.edge_relative, prep.inside,
                           lcn, config.lcn_edge_px)
    conf[~np.isfinite(shift)] = 0.0
    d_m, depth, valid, conf = _shift_to_depth(_full_size(shift, prep, (h, w)), _full_conf(conf, prep, (h, w)), prep,
                                              rig, config, min_depth_m)
    return MSLResult(d_m, depth, valid, conf, guide_depth)


def _full_size(shift: np.ndarray, prep: PreparedReference, shape: tuple[int, int]) -> np.ndarray:
    """The matching level's shifts → full-size shifts (pixels, NaN = none) on the matching grid."""
    s = 2**prep.level
    if s == 1:
        return shift
    near = _upsample(shift, s, shape, cv2.INTER_NEAREST, np.nan)
    lin = _upsample(shift, s, shape, cv2.INTER_LINEAR, np.nan)
    out = np.empty(shape, np.float32)
    _full_shift(near, lin, float(s), out)
    return out


def _full_conf(conf: np.ndarray, prep: PreparedReference, shape: tuple[int, int]) -> np.ndarray:
    s = 2**prep.level
    return _upsample(conf, s, shape, cv2.INTER_NEAREST, 0.0) if s > 1 else conf.copy()


def _shift_to_depth(shift: np.ndarray, conf: np.ndarray, prep: PreparedReference, rig: Rig, config: MSLConfig,
                    min_depth_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Full-size shifts on the matching grid → ``d_m``, depth, validity and confidence on the IR grid."""
    h, w = shift.shape
    depth = np.empty((h, w), np.float32)
    d_m = np.empty((h, w), np.float32)
    valid = np.empty((h, w), np.bool_)
    a, b, c = (float(v) for v in prep.inv_z_ref)
    _eq1(shift, a, b, c, float(prep.f_b), float(min_depth_m), float(config.max_depth_m),
         rig.msl_baseline_m * rig.ir.fx, 1.0 / rig.reference_distance_m, depth, d_m, valid, conf)
    if prep.homography is not None:
        # Back to the IR grid: the rectified depth at each IR pixel's rectified position, as IR z.
        mx, my = prep.back_map[..., 0], prep.back_map[..., 1]
        depth = cv2.remap(depth, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
        depth *= prep.z_factor
        conf = cv2.remap(conf, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        d_m = depth_to_msl_disparity(depth, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
        valid = np.isfinite(depth)
        conf[~valid] = 0
    return d_m, depth, valid, conf
