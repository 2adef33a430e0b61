"""Rectification of the RGB–IR pair, and mapping results back to the original RGB pixels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monobino.cache import BoundedCache
from monobino.rig.rig import Rig


@dataclass(frozen=True, eq=False)
class Rectification:
    """How the RGB (left) and IR (right) images map to a rectified pair.

    ``focal_px`` and ``baseline_m`` (> 0) are the ``f`` and ``B`` of eq. 2 in the rectified pair.
    ``R_rect_from_rgb`` / ``R_rect_from_ir`` rotate camera-frame points into the rectified left /
    right frames. When ``identity`` is true the rig is already rectified and no image is resampled.

    The rectified grid (``size``, both views) keeps the RGB camera's focal length and is large
    enough to hold every pixel of the original RGB image, so that no RGB pixel is cropped;
    ``ir_valid`` marks where the rectified right view holds IR pixels (the rest is outside the IR
    image: no match can be made there).

    Convention: the RGB camera is always the left, reference view and disparity ``d = x_left -
    x_right >= 0``. When the IR camera sits to the *left* of the RGB camera (``mirrored``), both
    rectified images are flipped left–right, which puts the IR camera on the right again; every map
    of the rectified grid (hints, GT, results) lives in that flipped grid, :attr:`K` describes it, and
    :meth:`to_original_rgb` flips back. So one matcher, searching ``d >= 0``, serves both layouts.
    """

    identity: bool
    mirrored: bool
    size: tuple[int, int]
    focal_px: float
    cx: float
    cy: float
    baseline_m: float
    R_rect_from_rgb: np.ndarray
    R_rect_from_ir: np.ndarray
    rgb_maps: tuple[np.ndarray, np.ndarray] | None
    ir_maps: tuple[np.ndarray, np.ndarray] | None
    back_maps: tuple[np.ndarray, np.ndarray] | None
    ir_valid: np.ndarray | None = None
    """(H_r, W_r) bool: rectified right-view pixels inside the IR image; None = all of them."""

    def drop_unseen(self, disparity: np.ndarray) -> np.ndarray:
        """``disparity`` (H_r, W_r) float32, rectified left view, pixels, with NaN wherever its match
        ``u - d`` falls outside the IR image: no match there, whatever a matcher or a fill made."""
        if self.ir_valid is None:
            return disparity
        h, w = disparity.shape
        ok = np.isfinite(disparity)
        v, u = np.nonzero(ok)
        ur = np.rint(u - disparity[ok]).astype(np.int64)
        seen = (ur >= 0) & (ur < w)
        seen[seen] = self.ir_valid[v[seen], ur[seen]]
        out = disparity.copy()
        out[v[~seen], u[~seen]] = np.nan
        return out

    def ir_coverage(self, num_disparities: int) -> np.ndarray:
        """(H, W) bool on the original RGB grid: pixels the IR camera can see at some disparity in
        ``[0, num_disparities)`` (every pixel where the IR image covers the whole search)."""
        w, h = self.rgb_size
        if self.ir_valid is None:
            return np.ones((h, w), bool)
        # A left pixel u is seen when any right pixel in [u - n + 1, u] is an IR pixel.
        c = np.concatenate([np.zeros((self.ir_valid.shape[0], 1), np.int32),
                            np.cumsum(self.ir_valid, axis=1, dtype=np.int32)], axis=1)
        u = np.arange(self.ir_valid.shape[1])
        lo = np.clip(u - num_disparities + 1, 0, None)
        seen = (c[:, u + 1] - c[:, lo]) > 0
        bu = np.rint(self.back_maps[0]).astype(np.int64)
        bv = np.rint(self.back_maps[1]).astype(np.int64)
        inside = (bu >= 0) & (bu < seen.shape[1]) & (bv >= 0) & (bv < seen.shape[0])
        out = np.zeros((h, w), bool)
        out[inside] = seen[bv[inside], bu[inside]]
        return out

    @property
    def rgb_size(self) -> tuple[int, int]:
        """(width, height) of the original RGB image."""
        if self.back_maps is None:
            return self.size
        return self.back_maps[0].shape[1], self.back_maps[0].shape[0]

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsics of the rectified grid (both views): ``u = K[0, 0] x / z + K[0, 2]``; the
        x focal length is negative when the grid is mirrored."""
        fx = -self.focal_px if self.mirrored else self.focal_px
        return np.array([[fx, 0, self.cx], [0, self.focal_px, self.cy], [0, 0, 1.0]])

    def rectify_rgb(self, img: np.ndarray) -> np.ndarray:
        """RGB image, original pixels → rectified left image (bilinear)."""
        if self.identity:
            return img
        return cv2.remap(img, *self.rgb_maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def rectify_ir(self, img: np.ndarray) -> np.ndarray:
        """IR image, original pixels → rectified right image (bilinear)."""
        if self.identity:
            return img
        return cv2.remap(img, *self.ir_maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def rectify_rgb_map(self, rgb_map: np.ndarray) -> np.ndarray:
        """A map in the original RGB grid (e.g. ground-truth disparity) → the rectified left grid
        (nearest, so no value is blended across an edge; NaN outside)."""
        if self.identity:
            return rgb_map
        return cv2.remap(rgb_map.astype(np.float32), *self.rgb_maps, cv2.INTER_NEAREST,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"))

    def to_original_rgb(self, rect_map: np.ndarray) -> np.ndarray:
        """A map in the rectified left grid → the original RGB pixel grid (nearest, NaN outside).

        Args:
            rect_map: (H, W) float32 in the rectified left view (e.g. disparity, pixels).

        Returns:
            (H, W) float32 in the original RGB image.
        """
        if self.identity:
            return rect_map
        return cv2.remap(
            rect_map.astype(np.float32), *self.back_maps, cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan"),
        )

    def depth_to_original_rgb(self, depth_rect_m: np.ndarray) -> np.ndarray:
        """z-depth in the rectified left frame → z-depth in the original RGB frame and pixel grid.

        Args:
            depth_rect_m: (H, W) float32, metres, rectified left view; NaN = none.

        Returns:
            (H, W) float32, metres, original RGB camera; NaN = none.
        """
        if self.identity:
            return depth_rect_m
        z_rect = self.to_original_rgb(depth_rect_m)
        K = self.K
        ur, vr = self.back_maps
        ray = np.stack([(ur - K[0, 2]) / K[0, 0], (vr - K[1, 2]) / K[1, 1], np.ones_like(ur)], -1)
        # The rectified and original left cameras share their centre: only the z axis turns.
        return (z_rect * (ray @ self.R_rect_from_rgb[:, 2])).astype(np.float32)


_CACHE: BoundedCache[Rectification] = BoundedCache(8)


def _fingerprint(rig: Rig) -> bytes:
    parts = [np.asarray(rig.rgb.size + rig.ir.size, np.float64), rig.rgb.K, rig.rgb.D, rig.ir.K, rig.ir.D,
             rig.T_ir_from_rgb]
    return b"".join(np.ascontiguousarray(p, np.float64).tobytes() for p in parts)


def _mirror(maps: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(maps[0][:, ::-1]), np.ascontiguousarray(maps[1][:, ::-1])


MAX_CANVAS_SCALE = 2.0
"""The rectified grid is at most this many times the RGB image's width and height (a wild lens model
cannot make it huge)."""


def _full_canvas(rig: Rig, R1: np.ndarray) -> tuple[float, float, float, int, int]:
    """Focal length, principal point and size of a rectified grid that keeps the RGB camera's focal
    length and holds every pixel of the RGB image rotated by ``R1`` (its border's bounding box)."""
    w, h = rig.rgb.size
    f = float(rig.rgb.fx)
    P = np.array([[f, 0, 0], [0, f, 0], [0, 0, 1.0]])
    xy = cv2.undistortPoints(rig.rgb.border_pixels()[:, None, :], rig.rgb.K, rig.rgb.D, R=R1, P=P).reshape(-1, 2)
    lo, hi = np.floor(xy.min(0)), np.ceil(xy.max(0))
    size = np.minimum(hi - lo + 1, MAX_CANVAS_SCALE * np.array([w, h]))
    # An over-wide canvas (a wild lens) is trimmed symmetrically about the RGB image's centre.
    centre = (lo + hi) / 2
    lo = np.floor(centre - (size - 1) / 2)
    return f, float(-lo[0]), float(-lo[1]), int(size[0]), int(size[1])


def rectification(rig: Rig) -> Rectification:
    """Rectification of ``rig``'s RGB–IR pair (OpenCV ``stereoRectify``'s rotations, zero-disparity
    principal points, a grid that keeps the whole RGB image at its own focal length).

    For a rig that is already rectified (:attr:`Rig.is_rectified`) the result keeps the rig's own
    focal length and baseline exactly, and is the identity when the IR camera is on the right. A
    rig with the IR camera on the left gets a mirrored grid (see :class:`Rectification`). The
    result is a device constant: it is computed once per rig geometry and reused.
    """
    return _CACHE.get(_fingerprint(rig), lambda: _rectification(rig))


def _rectification(rig: Rig) -> Rectification:
    w, h = rig.rgb.size
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    ir_valid = None
    if rig.is_rectified:
        mirrored = bool(rig.T_ir_from_rgb[0, 3] > 0)
        f, cx, cy, baseline = rig.rgb.fx, rig.rgb.cx, rig.rgb.cy, rig.stereo_baseline_m
        R1 = R2 = np.eye(3)
        if not mirrored:
            return Rectification(True, False, (w, h), f, cx, cy, baseline, R1, R2, None, None, None)
        rgb_maps = ir_maps = back = (u, v)
        size = (w, h)
    else:
        T = rig.T_ir_from_rgb
        R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
            rig.rgb.K, rig.rgb.D, rig.ir.K, rig.ir.D, (w, h), T[:3, :3], T[:3, 3],
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=0,
        )
        mirrored = bool(P2[0, 3] > 0)
        baseline = float(abs(P2[0, 3] / P2[0, 0]))
        f, cx, cy, wr, hr = _full_canvas(rig, R1)
        size = (wr, hr)
        K_rect = np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])
        rgb_maps = cv2.initUndistortRectifyMap(rig.rgb.K, rig.rgb.D, R1, K_rect, size, cv2.CV_32FC1)
        ir_maps = cv2.initUndistortRectifyMap(rig.ir.K, rig.ir.D, R2, K_rect, size, cv2.CV_32FC1)
        wi, hi = rig.ir.size
        ir_valid = (ir_maps[0] >= -0.5) & (ir_maps[0] <= wi - 0.5) & (ir_maps[1] >= -0.5) & (ir_maps[1] <= hi - 0.5)
        pts = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64)[:, None, :]
        rect = cv2.undistortPoints(pts, rig.rgb.K, rig.rgb.D, R=R1, P=K_rect).reshape(h, w, 2)
        back = (rect[..., 0].astype(np.float32), rect[..., 1].astype(np.float32))
    if mirrored:
        rgb_maps, ir_maps = _mirror(rgb_maps), _mirror(ir_maps)
        ir_valid = None if ir_valid is None else np.ascontiguousarray(ir_valid[:, ::-1])
        back = (np.float32(size[0] - 1) - back[0], back[1])
        cx = size[0] - 1 - cx
    return Rectification(False, mirrored, size, f, cx, cy, baseline, R1, R2, rgb_maps, ir_maps, back, ir_valid)
