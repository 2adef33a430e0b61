"""Rectification of the RGB–IR pair, and mapping results back to the original RGB pixels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from monobino.rig.rig import Rig


@dataclass(frozen=True, eq=False)
class Rectification:
    """How the RGB (left) and IR (right) images map to a rectified pair.

    ``focal_px`` and ``baseline_m`` (> 0) are the ``f`` and ``B`` of eq. 2 in the rectified pair.
    ``R_rect_from_rgb`` / ``R_rect_from_ir`` rotate camera-frame points into the rectified left /
    right frames. When ``identity`` is true the rig is already rectified and no image is resampled.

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
        return cv2.remap(img, *self.rgb_maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def rectify_ir(self, img: np.ndarray) -> np.ndarray:
        """IR image, original pixels → rectified right image (bilinear)."""
        if self.identity:
            return img
        return cv2.remap(img, *self.ir_maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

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


_CACHE: dict[bytes, Rectification] = {}


def _fingerprint(rig: Rig) -> bytes:
    parts = [np.asarray(rig.image_size, np.float64), rig.rgb.K, rig.rgb.D, rig.ir.K, rig.ir.D, rig.T_ir_from_rgb]
    return b"".join(np.ascontiguousarray(p, np.float64).tobytes() for p in parts)


def _mirror(maps: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return np.ascontiguousarray(maps[0][:, ::-1]), np.ascontiguousarray(maps[1][:, ::-1])


def rectification(rig: Rig) -> Rectification:
    """Rectification of ``rig``'s RGB–IR pair (OpenCV ``stereoRectify``, zero-disparity principal points).

    For a rig that is already rectified (:attr:`Rig.is_rectified`) the result keeps the rig's own
    focal length and baseline exactly, and is the identity when the IR camera is on the right. A
    rig with the IR camera on the left gets a mirrored grid (see :class:`Rectification`). The
    result is a device constant: it is computed once per rig geometry and reused.
    """
    key = _fingerprint(rig)
    if key not in _CACHE:
        if len(_CACHE) >= 8:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = _rectification(rig)
    return _CACHE[key]


def _rectification(rig: Rig) -> Rectification:
    w, h = rig.image_size
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    if rig.is_rectified:
        mirrored = bool(rig.T_ir_from_rgb[0, 3] > 0)
        f, cx, cy, baseline = rig.rgb.fx, rig.rgb.cx, rig.rgb.cy, rig.stereo_baseline_m
        R1 = R2 = np.eye(3)
        if not mirrored:
            return Rectification(True, False, (w, h), f, cx, cy, baseline, R1, R2, None, None, None)
        rgb_maps = ir_maps = back = (u, v)
    else:
        T = rig.T_ir_from_rgb
        R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
            rig.rgb.K, rig.rgb.D, rig.ir.K, rig.ir.D, (w, h), T[:3, :3], T[:3, 3],
            flags=cv2.CALIB_ZERO_DISPARITY, alpha=0,
        )
        mirrored = bool(P2[0, 3] > 0)
        f, cx, cy, baseline = float(P1[0, 0]), float(P1[0, 2]), float(P1[1, 2]), float(abs(P2[0, 3] / P2[0, 0]))
        rgb_maps = cv2.initUndistortRectifyMap(rig.rgb.K, rig.rgb.D, R1, P1, (w, h), cv2.CV_32FC1)
        ir_maps = cv2.initUndistortRectifyMap(rig.ir.K, rig.ir.D, R2, P2, (w, h), cv2.CV_32FC1)
        pts = np.stack([u.ravel(), v.ravel()], axis=-1).astype(np.float64)[:, None, :]
        rect = cv2.undistortPoints(pts, rig.rgb.K, rig.rgb.D, R=R1, P=P1).reshape(h, w, 2)
        back = (rect[..., 0].astype(np.float32), rect[..., 1].astype(np.float32))
    if mirrored:
        rgb_maps, ir_maps = _mirror(rgb_maps), _mirror(ir_maps)
        back = (np.float32(w - 1) - back[0], back[1])
        cx = w - 1 - cx
    return Rectification(False, mirrored, (w, h), f, cx, cy, baseline, R1, R2, rgb_maps, ir_maps, back)
