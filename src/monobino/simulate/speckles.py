"""The projector's dots in a scene: where they land, which camera sees them, and the Gaussian splat
that draws a dot (also used by the paper's "modified" transform)."""

from __future__ import annotations

import numba as nb
import numpy as np

from monobino.rig import Rig
from monobino.rig.rig import transform_points
from monobino.simulate.pattern import DotPattern
from monobino.simulate.scene import Scene
from monobino.simulate.sensor import resolution_scale


@nb.njit(cache=True)
def _splat(img, u, v, amp, sigma):
    h, w = img.shape
    for i in range(len(u)):
        rad = int(np.ceil(3 * sigma[i]))
        inv = 1.0 / (2 * sigma[i] * sigma[i])
        cu, cv_ = u[i], v[i]
        iu, iv = int(np.rint(cu)), int(np.rint(cv_))
        for y in range(max(0, iv - rad), min(h, iv + rad + 1)):
            dy = y - cv_
            for x in range(max(0, iu - rad), min(w, iu + rad + 1)):
                dx = x - cu
                img[y, x] += amp[i] * np.exp(-(dx * dx + dy * dy) * inv)


def splat(img: np.ndarray, u: np.ndarray, v: np.ndarray, amp: np.ndarray, sigma: float | np.ndarray) -> None:
    """Add Gaussian dots of amplitude ``amp`` (N,) and radius ``sigma`` (pixels; one for all or (N,))
    at subpixel ``(u, v)`` (N,) to ``img`` (H, W) float64, in place."""
    _splat(img, u, v, amp, np.broadcast_to(np.asarray(sigma, np.float64), np.shape(u)).copy())


def dot_hits(scene: Scene, rig: Rig, pattern: DotPattern) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the projector's dots land: first surface hit from the projector (so projector shadows
    fall out), irradiance ∝ cos(incidence) / distance². Returns points (N, 3) in the RGB frame,
    amplitudes (N,) and a hit mask (N,)."""
    T_rgb_from_proj = rig.T_rgb_from_ir @ rig.T_ir_from_projector
    d_proj = np.column_stack([pattern.xy, np.ones(len(pattern.xy))])
    dirs = d_proj @ T_rgb_from_proj[:3, :3].T
    origin = T_rgb_from_proj[:3, 3]
    t, normal, _, albedo_ir = scene.intersect(origin, dirs)
    hit = np.isfinite(t)
    dn = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    p = origin + np.where(hit, t, 0)[:, None] * dirs
    dist = np.linalg.norm(p - origin, axis=1)
    cos = np.abs(np.einsum("ij,ij->i", normal, dn))
    amp = rig.projector.power * albedo_ir * cos * (rig.reference_distance_m / np.maximum(dist, 1e-3)) ** 2 * pattern.gain
    return p, amp, hit


def splat_dots(rig: Rig, hits: tuple[np.ndarray, np.ndarray, np.ndarray], depth_view: np.ndarray,
                view: str = "ir", defocus: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The dots as the ``view`` camera ('ir' or 'rgb') sees them, those hidden from it removed
    (``depth_view``: that camera's z-depth, inf = nothing).

    ``defocus`` = (focus distance m, blur px·m): a dot at depth z is blurred by a Gaussian of
    ``blur · |1/z - 1/focus|`` pixels (at 1280 px width; a thin lens's blur circle grows with the
    defocus in dioptres) on top of its own size; (0, 0) = everything in focus."""
    p, amp, hit = hits
    cam = rig.ir if view == "ir" else rig.rgb
    u, v, z = cam.project_lens(transform_points(rig.T_ir_from_rgb, p) if view == "ir" else p)
    h, w = depth_view.shape
    iu, iv = np.rint(np.nan_to_num(u, nan=-1)).astype(int), np.rint(np.nan_to_num(v, nan=-1)).astype(int)
    inside = hit & (z > 0) & (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    seen = np.zeros_like(inside)
    zi = depth_view[iv[inside], iu[inside]]
    seen[inside] = z[inside] <= zi * 1.01 + 0.002
    img = np.zeros((h, w), np.float64)
    sigma = rig.projector.dot_sigma_px * resolution_scale(rig)
    amp = amp[seen]
    focus, blur = defocus
    if focus > 0 and blur > 0:
        s = np.hypot(sigma, blur * resolution_scale(rig) * np.abs(1.0 / z[seen] - 1.0 / focus))
        amp, sigma = amp * (sigma / s) ** 2, s  # the dot's light spread, not added
    splat(img, u[seen], v[seen], amp, sigma)
    return img


def render_dots(scene: Scene, rig: Rig, pattern: DotPattern, depth_view: np.ndarray, view: str = "ir",
                defocus: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The projector's dots as the ``view`` camera sees them (:func:`dot_hits`, :func:`splat_dots`)."""
    return splat_dots(rig, dot_hits(scene, rig, pattern), depth_view, view, defocus)


def msl_coverage(scene: Scene, rig: Rig, depth_ir_m: np.ndarray, margin_px: int = 0) -> np.ndarray:
    """Where structured light can answer: IR pixels on a surface that the projector lights and
    whose dot lies inside the reference image, ``margin_px`` from its borders.

    Args:
        scene: the rendered scene.
        rig: the rig it was rendered with.
        depth_ir_m: (H, W) ground-truth z-depth of the IR camera, metres, NaN = nothing.
        margin_px: distance kept from the image borders, pixels.

    Returns:
        (H, W) bool.
    """
    from monobino.structured_light.depth import depth_to_msl_disparity

    h, w = depth_ir_m.shape
    ok = np.isfinite(depth_ir_m)
    rays = rig.ir.pixel_rays().reshape(-1, 3)
    p_ir = rays * np.nan_to_num(depth_ir_m, nan=0).reshape(-1, 1) / rays[:, 2:3]
    T = rig.T_rgb_from_ir
    p_rgb = transform_points(T, p_ir)
    origin = transform_points(T, rig.projector_centre_in_ir[None])[0]
    # Lit: the projector's first hit along the ray to the point is the point itself.
    t, *_ = scene.intersect(origin, p_rgb - origin)
    lit = (np.abs(t - 1.0) < 2e-3).reshape(h, w)
    d_m = depth_to_msl_disparity(depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    u = np.arange(w)[None, :]
    u_ref = u - rig.msl_shift_sign * d_m
    v = np.arange(h)[:, None]
    inside = (u_ref >= margin_px) & (u_ref < w - margin_px) & (u >= margin_px) & (u < w - margin_px)
    inside &= (v >= margin_px) & (v < h - margin_px)
    return ok & lit & inside
