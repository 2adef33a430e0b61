"""Structured-light depth in the IR frame: detect the dots, block-match against the reference,
validate, eq. 1.

The reference image is a device constant, prepared once (:func:`prepare_reference`): the IR–projector
pair is rectified when the projector is not exactly on the IR camera's x axis, the dot spacing is
measured in the reference, and it sets the matching level and the window: where the dots are far
apart (the paper's 1280×960 prototype: about 12 px), the images are matched at 1/2^L of their size,
where a window of the paper's 21–27 px holds enough dots, and the subpixel answer is upsampled, as
Kinect-class devices compute depth below the sensor's resolution.
"""

from __future__ import annotations

import warnings
import zlib
from dataclasses import dataclass

import cv2
import numba as nb
import numpy as np

from monobino.cache import BoundedCache
from monobino.errors import MonobinoError, MonobinoWarning, check_image, check_same_size
from monobino.reproject.disparity import MIN_DEPTH_M
from monobino.rig import Rig
from monobino.structured_light.depth import depth_to_msl_disparity
from monobino.structured_light.detect import detect_dots, dot_density
from monobino.structured_light.match import block_match, pad_reference

_REFERENCE_CACHE: BoundedCache[PreparedReference] = BoundedCache(4)
MIN_REFERENCE_DOTS = 100
"""Fewest projector dots the reference image must show for structured light to run (a projector
casts thousands); with fewer, structured light is off and the stereo matchers run alone."""
MAX_WINDOW = 255
"""Largest matching window side the block matcher takes, pixels of the matching level."""


@dataclass(frozen=True)
class MSLConfig:
    """Structured-light matching."""

    dots_per_window: float = 20.0
    """The matching window holds about this many dots: its side follows the dot spacing measured in
    the reference image (a property of the device, not a constant)."""
    window: int = 0
    """Matching window side at the matching level, pixels (odd); 0 = from ``dots_per_window``."""
    max_dot_spacing_px: float = 8.0
    """Matching runs at 1/2^L of the image size, the smallest L at which the reference's dot spacing
    is at most this; the subpixel answer is then upsampled to full size."""
    k_noise: float = 2.0
    """A dot pixel is this many noise sigmas above its surroundings (noise measured per image)."""
    rel_peak: float = 0.5
    """... and at least this fraction of its dot's peak (dots binarise to the same size near and far)."""
    smooth: float = 0.1
    """Gaussian matched filter before detection: its sigma as a fraction of the dot spacing at the
    matching level (0.6 px for dots 6 px apart)."""
    max_depth_m: float = 4.5
    """Farthest depth searched, metres (a lit wall at 4 m is covered, not cut by the range)."""
    max_cost: float = 0.5
    """Largest accepted Hamming cost, as a fraction of the window."""
    uniqueness: float = 0.2
    """Second-best cost (away from the best's neighbours) must exceed the best by this fraction of
    itself (calibrated on simulated training rooms: docs/decisions.md)."""
    weak_uniqueness: float = 0.05
    """Matches whose margin is between this and ``uniqueness`` are not reported, but guide stereo
    (:attr:`MSLResult.guide_depth_m`), which checks them against the image pair. At or above
    ``uniqueness``: no guide."""
    weak_frame_share: float = 0.02
    """The guide is only made where at least this share of the pixels holds reported matches (the
    projector's dots are seen in the frame): a frame without dots (projector off, washed out) still
    has weak matches on its texture, nearly all of them wrong."""
    lr_tolerance: int = 1
    """Left–right check: the reference window's own best live match is within this many pixels (-1 = off)."""
    min_fill: float = 0.01
    """Smallest fraction of dot pixels in a window (no speckles there: dark, far or washed out)."""
    speckle_size: int = 200
    """Connected disparity blobs smaller than this (pixels at 1280×960, scaled with the image area) are removed."""
    speckle_range_px: float = 1.0
    """Disparity step that separates blobs for the speckle filter, pixels."""


@dataclass(eq=False)
class MSLResult:
    """Structured-light output in the IR image (undistorted IR pixels).

    ``disparity``: (H, W) float32 ``d_m`` of eq. 1, pixels (0 at ``Z_ref``), NaN = invalid;
    ``depth_m``: (H, W) float32 z-depth, metres, IR frame, NaN = invalid; ``valid``: (H, W) bool;
    ``confidence``: (H, W) float32 in [0, 1], the match's uniqueness margin (0 where invalid).
    """

    disparity: np.ndarray
    depth_m: np.ndarray
    valid: np.ndarray
    confidence: np.ndarray
    guide_depth_m: np.ndarray | None = None
    """(H, W) float32 z-depth, metres, IR frame, NaN = none: the reported depths and the weak matches
    (:attr:`MSLConfig.weak_uniqueness`), to guide a stereo matcher; None when the frame shows too few
    dots (:attr:`MSLConfig.weak_frame_share`)."""

    @property
    def density(self) -> float:
        """Fraction of pixels with a depth."""
        return float(self.valid.mean())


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


def _rotation_to_x(c: np.ndarray) -> np.ndarray:
    """The smallest rotation R with ``R c`` along ±x (the sign of c's x component kept)."""
    target = np.array([np.sign(c[0]) or 1.0, 0.0, 0.0])
    u = c / np.linalg.norm(c)
    v = np.cross(u, target)
    s, cth = np.linalg.norm(v), float(u @ target)
    if s < 1e-15:
        return np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - cth) / s**2)


@dataclass(frozen=True, eq=False)
class _Geometry:
    """The IR–projector pair's rectification: rotation ``R`` (None when none is needed), the
    rectified camera ``K`` and grid ``size`` (width, height) that holds the whole IR image turned
    by ``R``, the reference wall's inverse-depth plane in rectified pixels, f·b (px·m), and
    ``frame``: (x0, y0) of the IR image's own extent within that grid, where the image statistics
    (dot spacing, noise) are measured as for an unrectified image."""

    R: np.ndarray | None
    K: np.ndarray
    size: tuple[int, int]
    inv_z_ref: np.ndarray
    f_b: float
    frame: tuple[int, int] = (0, 0)


def _geometry(rig: Rig) -> _Geometry:
    c = rig.projector_centre_in_ir
    f = rig.ir.fx
    if abs(c[0]) < 1e-6:
        raise MonobinoError("rig: the projector must be offset from the IR camera along its x axis (T_projector_from_ir)")
    K = rig.ir.K
    R = _rotation_to_x(c)
    # Rotation angle times the focal length: how far pixels move. Below 0.05 px nothing is resampled.
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    if angle * f < 0.05:
        return _Geometry(None, K, rig.ir.size, rig.reference_inverse_depth(K), f * float(c[0]))
    if np.hypot(c[1], c[2]) > 0.5 * abs(c[0]):
        raise MonobinoError("rig: the projector's offset from the IR camera is mostly along y or z "
                            f"({c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f} m); structured light needs it along x")
    # The grid: the bounding box of the IR image's border turned by R, at the IR camera's own focal
    # lengths, so that no IR pixel is cropped.
    w, h = rig.ir.size
    edge = rig.ir.border_pixels()
    p = np.column_stack([edge, np.ones(len(edge))]) @ (K @ R @ np.linalg.inv(K)).T
    uv = p[:, :2] / p[:, 2:3]
    lo = np.minimum(np.floor(uv.min(0)), 0)
    size = np.minimum(np.maximum(np.ceil(uv.max(0)) + 1, [w, h]) - lo, 2 * np.array([w, h]))
    K_rect = K.copy()
    K_rect[:2, 2] -= lo
    # The reference wall n . X = d of the IR frame, seen from the rotated camera: (R n) . X' = d; for the
    # ray K^-1 (u, v, 1) its inverse depth is (R n) . K^-1 (u, v, 1) / d, affine in (u, v).
    return _Geometry(R, K_rect, (int(size[0]), int(size[1])), rig.reference_inverse_depth(K_rect, R),
                     f * float((R @ c)[0]), (int(-lo[0]), int(-lo[1])))


def _back_maps(rig: Rig, geo: _Geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IR pixels → the rectified grid: the homography, each IR pixel's rectified position and the IR
    z per rectified z there."""
    H = geo.K @ geo.R @ np.linalg.inv(rig.ir.K)
    w, h = rig.ir.size
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    p = np.stack([u, v, np.ones_like(u)], -1) @ H.T
    back = (p[..., :2] / p[..., 2:3]).astype(np.float32)
    # IR z of the point at rectified depth z' along the rectified ray of p': (R^T K^-1 p')_z / (K^-1 p')_z.
    ray = np.concatenate([back, np.ones((h, w, 1), np.float32)], -1) @ np.linalg.inv(geo.K).T
    z_factor = (ray @ geo.R)[..., 2] / ray[..., 2]
    return H, back, z_factor.astype(np.float32)


def shift_range(rig: Rig, config: MSLConfig, min_depth_m: float = MIN_DEPTH_M, level: int = 0) -> tuple[int, int]:
    """Integer shifts ``t = u_ref - u_live`` (rectified pixels at 1/2^level of full size) that cover
    ``[min_depth_m, config.max_depth_m]`` everywhere in the image, with one more at each end for
    the subpixel fit → (t_min, n_hyp)."""
    return _shift_range(_geometry(rig), config, min_depth_m, level)


def _shift_range(geo: _Geometry, config: MSLConfig, min_depth_m: float, level: int) -> tuple[int, int]:
    inv, f_b = geo.inv_z_ref, geo.f_b
    w, h = geo.size
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float)
    inv_w = corners @ inv
    t = np.array([f_b * (iw - 1.0 / z) for iw in inv_w for z in (min_depth_m, config.max_depth_m)]) / 2**level
    t_min = int(np.floor(t.min())) - 1
    t_max = int(np.ceil(t.max())) + 1
    return t_min, t_max - t_min + 1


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


def _check(config: MSLConfig, min_depth_m: float) -> None:
    if config.window and (config.window < 3 or config.window % 2 == 0):
        raise MonobinoError(f"msl.window: must be 0 (automatic) or an odd number >= 3, got {config.window}")
    if config.dots_per_window <= 0 or config.max_dot_spacing_px <= 0:
        raise MonobinoError("msl.dots_per_window, msl.max_dot_spacing_px: must be > 0")
    if not 0 < min_depth_m < config.max_depth_m:
        raise MonobinoError(f"min_depth_m, msl.max_depth_m: need 0 < min < max, got {min_depth_m}, {config.max_depth_m}")


def _downsample(img: np.ndarray, level: int) -> np.ndarray:
    """1/2^level of the image by 2×2 means; a last odd row or column is left out, so that coarse
    pixel i covers exactly full pixels 2^level i … 2^level (i + 1) - 1."""
    s = 2**level
    h, w = img.shape
    img = img[: h - h % s, : w - w % s]
    for _ in range(level):
        img = cv2.resize(img, (img.shape[1] // 2, img.shape[0] // 2), interpolation=cv2.INTER_AREA)
    return img


def _upsample(coarse: np.ndarray, s: int, shape: tuple[int, int], interpolation: int, fill: float) -> np.ndarray:
    """The inverse of :func:`_downsample`'s grid: ×s, the left-out last rows and columns ``fill``."""
    hc, wc = coarse.shape
    if (hc * s, wc * s) == shape:
        return cv2.resize(coarse, (wc * s, hc * s), interpolation=interpolation)
    out = np.full(shape, fill, np.float32)
    out[: hc * s, : wc * s] = cv2.resize(coarse, (wc * s, hc * s), interpolation=interpolation)
    return out


def _window(frame: tuple[int, int, int, int] | None, level: int = 0) -> tuple[slice, slice] | None:
    """(rows, columns) at ``level`` of a full-size (x0, y0, width, height) window; None for None."""
    if frame is None:
        return None
    x0, y0, w, h = (v // 2**level for v in frame)
    return slice(y0, y0 + h), slice(x0, x0 + w)


def _detect(img: np.ndarray, config: MSLConfig, dot_spacing_px: float, level: int,
            frame: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """Dots of an image at the matching level, the same way for the reference and the live image
    (``frame``: where a rectified grid's noise is measured, :attr:`PreparedReference.frame`)."""
    spacing = dot_spacing_px / 2**level
    # The top-hat's square: 3 px where dots are a few pixels apart, 5 px where they are far apart.
    return detect_dots(img, 3 if spacing < 10 else 5, config.k_noise, config.rel_peak, config.smooth * spacing,
                       _window(frame, level))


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
    win = config.window or 2 * int(round((np.sqrt(config.dots_per_window) * spacing / 2**level - 1) / 2)) + 1
    win = max(win, 5)
    ct_min, cn = _shift_range(geo, config, min_depth_m, level)
    n_dots = int(round(density * reference.size))
    if n_dots < MIN_REFERENCE_DOTS or win > MAX_WINDOW:
        warnings.warn(MonobinoWarning(
            f"reference image: {n_dots} projector dots found (at least {MIN_REFERENCE_DOTS} needed, spread over the "
            "image): structured light is off, stereo runs alone"), stacklevel=2)
        prep = PreparedReference(level, win // 2, ct_min, cn, np.zeros((1, 1), np.uint8), float(spacing), H, back,
                                 z_factor, inv, f_b, False, geo.size if H is not None else None, frame)
    else:
        ref_b = _detect(_downsample(ref, level), config, spacing, level, frame)
        padded = pad_reference(ref_b, ct_min, cn, win // 2)
        prep = PreparedReference(level, win // 2, ct_min, cn, padded, float(spacing), H, back, z_factor, inv, f_b,
                                 True, geo.size if H is not None else None, frame)
    return prep


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _eq1(near, lin, s, inv_a, inv_b, inv_c, f_b, z_min, z_max, bf_m, inv_z_ref, depth, d_m, valid, conf):
    """Full-size shift → depth (eq. 1 with the reference wall's inverse-depth plane
    ``1/Z_w = a u + b v + c`` at the reference pixel) and ``d_m`` of eq. 1.

    ``near``, ``lin``: the matching level's shift upsampled to full size, nearest and bilinear, in
    pixels of that level (×``s`` is full size); the bilinear value is taken within a surface (within
    half a pixel of the nearest one), the nearest at a surface's edges and holes. Writes ``valid``
    and zeroes ``conf`` where there is no depth.
    """
    H, W = near.shape
    inv_lo, inv_hi = 1.0 / z_max, 1.0 / z_min
    for y in nb.prange(H):
        for x in range(W):
            t0 = near[y, x]
            tl = lin[y, x]
            t = (tl if abs(tl - t0) <= 0.5 else t0) * s
            inv = inv_a * (x + t) + inv_b * y + inv_c - t / f_b
            ok = inv >= inv_lo and inv <= inv_hi  # False for NaN
            depth[y, x] = 1.0 / inv if ok else np.nan
            d_m[y, x] = bf_m * (inv_z_ref - inv) if ok else np.nan
            valid[y, x] = ok
            if not ok:
                conf[y, x] = 0.0


def msl_depth(ir: np.ndarray, reference: np.ndarray, rig: Rig, config: MSLConfig = MSLConfig(),
              min_depth_m: float = MIN_DEPTH_M, prepared: PreparedReference | None = None) -> MSLResult:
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
    live_b = _detect(live_l, config, prep.dot_spacing_px, prep.level, prep.frame)
    r = prep.radius
    weak = min(config.weak_uniqueness, config.uniqueness)
    shift, conf = block_match(live_b, prep.padded, prep.t_min, prep.n_hyp, r, config.max_cost, weak,
                              config.lr_tolerance, config.min_fill)
    hl, wl = live_l.shape if prep.frame is None else (prep.frame[3] // 2**prep.level, prep.frame[2] // 2**prep.level)
    max_size = int(round(config.speckle_size * (hl * wl) / (1280 * 960)))
    guide = None
    if weak < config.uniqueness:
        if np.mean(np.isfinite(shift) & (conf >= config.uniqueness)) >= config.weak_frame_share:
            guide = shift.copy()
            if max_size > 0:
                guide[remove_speckles(guide, prep.t_min, prep.n_hyp, max_size, config.speckle_range_px)] = np.nan
        shift[conf < config.uniqueness] = np.nan
    if max_size > 0:
        shift[remove_speckles(shift, prep.t_min, prep.n_hyp, max_size, config.speckle_range_px)] = np.nan
    guide_depth = None if guide is None else _shift_to_depth(guide, conf.copy(), prep, rig, config, min_depth_m, (h, w))[1]
    conf[~np.isfinite(shift)] = 0.0
    d_m, depth, valid, conf = _shift_to_depth(shift, conf, prep, rig, config, min_depth_m, (h, w))
    return MSLResult(d_m, depth, valid, conf, guide_depth)


def _shift_to_depth(shift: np.ndarray, conf: np.ndarray, prep: PreparedReference, rig: Rig, config: MSLConfig,
                    min_depth_m: float, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The matching level's shifts → ``d_m``, depth, validity and confidence on the IR grid (full size)."""
    h, w = shape
    s = 2**prep.level
    if s > 1:
        near = _upsample(shift, s, (h, w), cv2.INTER_NEAREST, np.nan)
        lin = _upsample(shift, s, (h, w), cv2.INTER_LINEAR, np.nan)
        conf = _upsample(conf, s, (h, w), cv2.INTER_NEAREST, 0.0)
    else:
        near = lin = shift
    depth = np.empty((h, w), np.float32)
    d_m = np.empty((h, w), np.float32)
    valid = np.empty((h, w), np.bool_)
    a, b, c = (float(v) for v in prep.inv_z_ref)
    _eq1(near, lin, float(s), a, b, c, float(prep.f_b), float(min_depth_m), float(config.max_depth_m),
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
