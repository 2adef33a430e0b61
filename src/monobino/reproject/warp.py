"""Forward warping of depth with a z-buffer: the nearer surface wins, holes stay holes."""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from monobino.rig import Rig
from monobino.rig.camera import PinholeCamera
from monobino.rig.rig import transform_points


@nb.njit(cache=True)
def _zbuffer(u, v, z, h, w):
    out = np.full((h, w), np.inf, np.float32)
    for i in range(len(z)):
        x = int(np.floor(u[i] + 0.5))
        y = int(np.floor(v[i] + 0.5))
        if 0 <= x < w and 0 <= y < h and z[i] > 0 and z[i] < out[y, x]:
            out[y, x] = z[i]
    return out


@nb.njit(cache=True)
def _fill_cracks(depth, rel_tol):
    # A target pixel that no source pixel hit, or that only the far side of a depth edge reached
    # through a one-pixel gap, takes the nearer value when both its horizontal or both its vertical
    # neighbours agree on a surface: a crack, not a hole.
    h, w = depth.shape
    out = depth.copy()
    for y in range(1, h - 1):
        for x in range(1, w - 1):
            c = depth[y, x]
            for a, b in ((depth[y, x - 1], depth[y, x + 1]), (depth[y - 1, x], depth[y + 1, x])):
                if np.isfinite(a) and np.isfinite(b) and abs(a - b) <= rel_tol * min(a, b):
                    m = 0.5 * (a + b)
                    if not np.isfinite(c) or c > m * (1 + 4 * rel_tol):
                        out[y, x] = m
                        break
    return out


def forward_warp_depth(points: np.ndarray, camera: PinholeCamera, K: np.ndarray | None = None,
                       R: np.ndarray | None = None, fill_cracks: bool = True, rel_tol: float = 0.02,
                       size: tuple[int, int] | None = None) -> np.ndarray:
    """Splat 3-D points into a camera's image with a z-buffer.

    Each point lands on its nearest pixel; where several land on one pixel the nearest (smallest
    z) wins. One-pixel cracks inside a surface are closed; nothing is interpolated across a depth
    edge, and pixels no point reaches stay holes.

    Args:
        points: (N, 3) float, metres, in ``camera``'s frame.
        camera: target camera (its distortion is applied unless ``K`` is given).
        K: (3, 3) intrinsics of a rectified target instead of ``camera``'s own (no distortion).
        R: (3, 3) rotation from ``camera``'s frame into the rectified frame, with ``K``.
        fill_cracks: close one-pixel cracks.
        rel_tol: relative depth agreement for crack filling.
        size: (width, height) of the rectified target with ``K`` (default: ``camera``'s).

    Returns:
        (H, W) float32 z-depth in the target frame, metres, NaN = hole.
    """
    pts = np.asarray(points, np.float64)
    if R is not None:
        pts = pts @ R.T
    z = pts[:, 2]
    front = z > 1e-6
    pts, z = pts[front], z[front]
    if K is not None:
        u = K[0, 0] * pts[:, 0] / z + K[0, 2]
        v = K[1, 1] * pts[:, 1] / z + K[1, 2]
    elif camera.has_distortion:
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), camera.K, camera.D)
        u, v = uv[:, 0, 0], uv[:, 0, 1]
    else:
        u, v, _ = camera.project(pts)
    w, h = camera.size if size is None else size
    out = _zbuffer(u.astype(np.float64), v.astype(np.float64), z.astype(np.float32), h, w)
    out[~np.isfinite(out)] = np.nan
    if fill_cracks:
        out = _fill_cracks(out, np.float32(rel_tol))
    return out


def ir_depth_to_rgb(depth_ir_m: np.ndarray, rig: Rig, K_rect: np.ndarray | None = None,
                    R_rect_from_rgb: np.ndarray | None = None, size: tuple[int, int] | None = None) -> np.ndarray:
    """Move an IR-frame depth map into the RGB camera (``Z_m`` → ``Z'_m``).

    Args:
        depth_ir_m: (H_ir, W_ir) float32 z-depth, metres, on the undistorted IR pixel grid; NaN = none.
        rig: the device.
        K_rect, R_rect_from_rgb: splat into the rectified left view instead of the original RGB image.
        size: (width, height) of that rectified view (default: the RGB image's).

    Returns:
        (H, W) float32 z-depth, metres, RGB frame (or rectified left frame), NaN = none.
    """
    ir_cam = PinholeCamera(rig.ir.width, rig.ir.height, rig.ir.fx, rig.ir.fy, rig.ir.cx, rig.ir.cy)
    rays = ir_cam.pixel_rays().reshape(-1, 3)
    z = depth_ir_m.reshape(-1)
    ok = np.isfinite(z) & (z > 0)
    pts_rgb = transform_points(rig.T_rgb_from_ir, rays[ok] * z[ok, None])
    return forward_warp_depth(pts_rgb, rig.rgb, K=K_rect, R=R_rect_from_rgb, size=size)


def sample_ir_at_rgb(values_ir: np.ndarray, depth_rgb_m: np.ndarray, rig: Rig) -> np.ndarray:
    """Look up an IR-frame map (e.g. the structured light's confidence) where each RGB pixel's
    3-D point lands in the IR image: the companion of :func:`ir_depth_to_rgb` for other values.

    Args:
        values_ir: (H_ir, W_ir) float32 on the undistorted IR pixel grid.
        depth_rgb_m: (H, W) float32 z-depth in the original RGB frame, metres, NaN = none.
        rig: the device.

    Returns:
        (H, W) float32 in the RGB frame, the nearest IR pixel's value; NaN where there is no depth
        or the point falls outside the IR image.
    """
    h, w = depth_rgb_m.shape
    out = np.full((h, w), np.nan, np.float32)
    z = depth_rgb_m.reshape(-1)
    ok = np.isfinite(z) & (z > 0)
    if not ok.any():
        return out
    if rig.rgb.has_distortion:
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        und = cv2.undistortPoints(np.stack([u.ravel(), v.ravel()], -1)[ok, None], rig.rgb.K, rig.rgb.D).reshape(-1, 2)
        rays = np.column_stack([und, np.ones(len(und))])
    else:
        rays = rig.rgb.pixel_rays().reshape(-1, 3)[ok]
    pts = transform_points(rig.T_ir_from_rgb, rays * z[ok, None])
    ir = rig.ir
    with np.errstate(divide="ignore", invalid="ignore"):
        iu = np.rint(ir.fx * pts[:, 0] / pts[:, 2] + ir.cx)
        iv = np.rint(ir.fy * pts[:, 1] / pts[:, 2] + ir.cy)
    inside = (pts[:, 2] > 0) & (iu >= 0) & (iu < ir.width) & (iv >= 0) & (iv < ir.height)
    vals = np.full(len(pts), np.nan, np.float32)
    vals[inside] = values_ir[iv[inside].astype(int), iu[inside].astype(int)]
    out.reshape(-1)[np.flatnonzero(ok)] = vals
    return out
