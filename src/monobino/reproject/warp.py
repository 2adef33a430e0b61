"""Forward warping of depth with a z-buffer: the nearer surface wins, holes stay holes."""

from __future__ import annotations

import hashlib

import cv2
import numba as nb
import numpy as np

from monobino.cache import BoundedCache
from monobino.rig import Rig
from monobino.rig.camera import PinholeCamera

CRACK_TOL = 0.02
"""Relative depth agreement of a crack's two sides (and twice this: an occluder's margin)."""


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


def _hole_occluders(z: np.ndarray, max_len: int) -> np.ndarray:
    """Depth of what may fill each hole of a depth map: a run of at most ``max_len`` NaN pixels
    along a row or a column between two depths takes the nearer of the two (the smaller of the
    row's and the column's); NaN elsewhere."""
    out = np.full(z.shape, np.inf, np.float32)
    _fill_runs(z, max_len, out)
    _fill_runs(z.T, max_len, out.T)
    out[~np.isfinite(out)] = np.nan
    return out


@nb.njit(cache=True)
def _fill_runs(z, max_len, out):
    """Along each row: a run of at most ``max_len`` NaN between two depths lowers ``out`` there to
    the nearer of the two."""
    h, w = z.shape
    for y in range(h):
        x = 0
        while x < w:
            if np.isfinite(z[y, x]):
                x += 1
                continue
            x1 = x
            while x1 < w and not np.isfinite(z[y, x1]):
                x1 += 1
            if x > 0 and x1 < w and x1 - x <= max_len:
                v = min(z[y, x - 1], z[y, x1])
                for i in range(x, x1):
                    out[y, i] = min(out[y, i], v)
            x = x1


def forward_warp_depth(points: np.ndarray, camera: PinholeCamera, K: np.ndarray | None = None,
                       R: np.ndarray | None = None, fill_cracks: bool = True, rel_tol: float = CRACK_TOL,
                       size: tuple[int, int] | None = None, occluders: np.ndarray | None = None) -> np.ndarray:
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
        occluders: (M, 3) float, metres, in ``camera``'s frame: points that may stand in front
            (the source's holes, filled with their nearer side): a target pixel whose depth is
            farther than an occluder's there by more than ``2 rel_tol`` becomes a hole.

    Returns:
        (H, W) float32 z-depth in the target frame, metres, NaN = hole.
    """
    out = _splat_points(points, camera, K, R, size)
    if fill_cracks:
        out = _fill_cracks(out, np.float32(rel_tol))
    if occluders is not None and len(occluders):
        occ = _splat_points(occluders, camera, K, R, size)
        out[occ * (1 + 2 * rel_tol) < out] = np.nan
    return out


def _splat_points(points: np.ndarray, camera: PinholeCamera, K: np.ndarray | None, R: np.ndarray | None,
                  size: tuple[int, int] | None) -> np.ndarray:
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
    return out


_WARPS: BoundedCache[tuple] = BoundedCache(8)
"""Per-rig rays for the splat and the look-up, by the numbers that make them (:func:`_key`)."""


def _key(*arrays) -> bytes:
    """A cache key made of numbers: the exact bytes of each array (or None)."""
    h = hashlib.sha1()
    for a in arrays:
        h.update(b"-" if a is None else np.ascontiguousarray(a, np.float64).tobytes() + b"|")
    return h.digest()


def _ir_rays_in_target(rig: Rig, R: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Each undistorted IR pixel's ray (z = 1 in the IR frame) turned into the target frame (the RGB
    camera's, or the rectified one rotated by ``R``), and the IR centre there: a point at IR depth z
    lies at ``z * ray + centre``. Made once per rig and target (a cache of device constants)."""
    T = rig.T_rgb_from_ir
    Rt = T[:3, :3] if R is None else R @ T[:3, :3]
    t = T[:3, 3] if R is None else R @ T[:3, 3]

    def make():
        ir_cam = PinholeCamera(rig.ir.width, rig.ir.height, rig.ir.fx, rig.ir.fy, rig.ir.cx, rig.ir.cy)
        return np.ascontiguousarray(ir_cam.pixel_rays() @ Rt.T), np.ascontiguousarray(t, np.float64)

    return _WARPS.get(("ir rays", _key(T, R, rig.ir.K, np.array(rig.ir.size))), make)


@nb.njit(inline="always", boundscheck=False)
def _point(z, rays, y, x, centre):
    """The point at depth ``z`` along pixel (y, x)'s ray: ``z * rays[y, x] + centre`` (X, Y, Z)."""
    return (z * rays[y, x, 0] + centre[0], z * rays[y, x, 1] + centre[1], z * rays[y, x, 2] + centre[2])


@nb.njit(cache=True, boundscheck=False)
def _splat_rays(z_ir, rays, centre, fx, fy, cx, cy, h, w):
    """Z-buffer of the points ``z * ray + centre`` of an IR depth map in a pinhole target (no
    distortion): each lands on its nearest pixel, the nearest point wins; NaN = none."""
    out = np.full((h, w), np.inf, np.float32)
    hi, wi = z_ir.shape
    for yi in range(hi):
        for xi in range(wi):
            z = z_ir[yi, xi]
            if not (z > 0) or not np.isfinite(z):
                continue
            X, Y, Z = _point(z, rays, yi, xi, centre)
            if not Z > 1e-6:
                continue
            x = int(np.floor(fx * X / Z + cx + 0.5))
            y = int(np.floor(fy * Y / Z + cy + 0.5))
            zf = np.float32(Z)
            if 0 <= x < w and 0 <= y < h and zf > 0 and zf < out[y, x]:
                out[y, x] = zf
    for y in range(h):
        for x in range(w):
            if out[y, x] == np.inf:
                out[y, x] = np.nan
    return out


def ir_depth_to_rgb(depth_ir_m: np.ndarray, rig: Rig, K_rect: np.ndarray | None = None,
                    R_rect_from_rgb: np.ndarray | None = None, size: tuple[int, int] | None = None,
                    hole_len_px: int | None = None) -> np.ndarray:
    """Move an IR-frame depth map into the RGB camera (``Z_m`` → ``Z'_m``).

    A surface the IR map leaves out (a hole next to a depth edge) would let the background behind
    it through into the RGB view, where the RGB camera sees that surface: holes of up to
    ``hole_len_px`` along a row or column are splatted as occluders at their nearer side's depth
    (:func:`forward_warp_depth`'s ``occluders``), so that what they may hide stays a hole.

    Args:
        depth_ir_m: (H_ir, W_ir) float32 z-depth, metres, on the undistorted IR pixel grid; NaN = none.
        rig: the device.
        K_rect, R_rect_from_rgb: splat into the rectified left view instead of the original RGB image.
        size: (width, height) of that rectified view (default: the RGB image's).
        hole_len_px: longest hole that may hide a surface, IR pixels (default: 1/16 of the IR
            image's width; 0 = none).

    Returns:
        (H, W) float32 z-depth, metres, RGB frame (or rectified left frame), NaN = none.
    """
    max_len = rig.ir.width // 16 if hole_len_px is None else hole_len_px
    depth = np.where(np.isfinite(depth_ir_m) & (depth_ir_m > 0), depth_ir_m, np.nan).astype(np.float32)
    occluders = _hole_occluders(depth, max_len) if max_len > 0 else None
    if K_rect is None and rig.rgb.has_distortion:  # OpenCV's lens model projects into the distorted image
        rays, centre = _ir_rays_in_target(rig, None)

        def points(z):
            ok = np.isfinite(z)
            return rays[ok] * z[ok, None].astype(np.float64) + centre

        return forward_warp_depth(points(depth), rig.rgb,
                                  occluders=None if occluders is None else points(occluders))
    rays, centre = _ir_rays_in_target(rig, R_rect_from_rgb if K_rect is not None else None)
    K = rig.rgb.K if K_rect is None else K_rect
    w, h = rig.rgb.size if size is None else size
    args = (rays, centre, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), h, w)
    out = _fill_cracks(_splat_rays(depth, *args), np.float32(CRACK_TOL))
    if occluders is not None:
        occ = _splat_rays(occluders, *args)
        out[occ * (1 + 2 * CRACK_TOL) < out] = np.nan
    return out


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
    T = rig.T_ir_from_rgb

    def make():
        if rig.rgb.has_distortion:
            h, w = rig.rgb.height, rig.rgb.width
            u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            und = cv2.undistortPoints(np.stack([u.ravel(), v.ravel()], -1)[:, None], rig.rgb.K, rig.rgb.D)
            rays = np.concatenate([und.reshape(h, w, 2), np.ones((h, w, 1))], -1)
        else:
            rays = rig.rgb.pixel_rays()
        return np.ascontiguousarray(rays @ T[:3, :3].T), np.ascontiguousarray(T[:3, 3], np.float64)

    rays, centre = _WARPS.get(("rgb rays", _key(T, rig.rgb.K, rig.rgb.D, np.array(rig.rgb.size))), make)
    ir = rig.ir
    return _look_up(np.ascontiguousarray(values_ir, np.float32), np.ascontiguousarray(depth_rgb_m, np.float32), rays,
                    centre, float(ir.fx), float(ir.fy), float(ir.cx), float(ir.cy))


@nb.njit(cache=True, boundscheck=False)
def _look_up(values, z_rgb, rays, centre, fx, fy, cx, cy):
    """values at the nearest IR pixel of each RGB pixel's point ``z * ray + centre`` (IR frame)."""
    h, w = z_rgb.shape
    hi, wi = values.shape
    out = np.full((h, w), np.nan, np.float32)
    for y in range(h):
        for x in range(w):
            z = z_rgb[y, x]
            if not (z > 0) or not np.isfinite(z):
                continue
            X, Y, Z = _point(z, rays, y, x, centre)
            if not Z > 0:
                continue
            iu, iv = np.rint(fx * X / Z + cx), np.rint(fy * Y / Z + cy)
            if 0 <= iu < wi and 0 <= iv < hi:
                out[y, x] = values[int(iv), int(iu)]
    return out
