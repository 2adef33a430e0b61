"""The IR camera–projector geometry of structured light: the pair rectified when the projector is
off the IR camera's x axis, the maps back to the IR image, and the shift range a depth range gives."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monobino.errors import MonobinoError
from monobino.reproject.disparity import MIN_DEPTH_M
from monobino.rig import Rig
from monobino.structured_light.config import MSLConfig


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
