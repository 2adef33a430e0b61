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


@nb.njit(cache=True)
def _splat_cov(img, u, v, amp, c11, c12, c22):
    h, w = img.shape
    for i in range(len(u)):
        det = c11[i] * c22[i] - c12[i] * c12[i]
        i11, i12, i22 = c22[i] / det, -c12[i] / det, c11[i] / det
        rad = int(np.ceil(3 * np.sqrt(max(c11[i], c22[i]))))
        cu, cv_ = u[i], v[i]
        iu, iv = int(np.rint(cu)), int(np.rint(cv_))
        for y in range(max(0, iv - rad), min(h, iv + rad + 1)):
            dy = y - cv_
            for x in range(max(0, iu - rad), min(w, iu + rad + 1)):
                dx = x - cu
                img[y, x] += amp[i] * np.exp(-0.5 * (i11 * dx * dx + 2 * i12 * dx * dy + i22 * dy * dy))


def splat(img: np.ndarray, u: np.ndarray, v: np.ndarray, amp: np.ndarray, sigma: float | np.ndarray) -> None:
    """Add Gaussian dots of amplitude ``amp`` (N,) and radius ``sigma`` (pixels; one for all or (N,))
    at subpixel ``(u, v)`` (N,) to ``img`` (H, W) float64, in place."""
    _splat(img, u, v, amp, np.broadcast_to(np.asarray(sigma, np.float64), np.shape(u)).copy())


def dot_hits(scene: Scene, rig: Rig, pattern: DotPattern) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the projector's dots land: first surface hit from the projector (so projector shadows
    fall out), irradiance ∝ cos(incidence) / distance². Returns points (N, 3) in the RGB frame,
    amplitudes (N,), a hit mask (N,), surface normals (N, 3) and the unit ray directions (N, 3)
    from the projector (RGB frame)."""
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
    return p, amp, hit, normal, dn


def _footprints(rig: Rig, hits, seen: np.ndarray, cam, to_cam: np.ndarray | None, sigma_px: float) -> np.ndarray:
    """(N, 3) image covariances (c11, c12, c22) of the seen dots, pixels²: a dot is a cone of fixed
    angular size from the projector; its image follows from where the neighbouring rays meet the
    dot's tangent plane and where the camera sees those points (the Jacobian of projector angle →
    pixel). On a wall facing the device it is ``sigma_px`` in every direction near the image centre
    and, as any fixed-angle spot, stretched radially towards the borders."""
    p, _, _, normal, dn = (h[seen] for h in hits)
    origin = (rig.T_rgb_from_ir @ rig.T_ir_from_projector)[:3, 3]
    helper = np.where(np.abs(dn[:, :1]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    e1 = np.cross(dn, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(dn, e1)
    delta = 1e-4
    cols = []
    base = np.stack(cam.project_lens(p if to_cam is None else transform_points(to_cam, p))[:2], -1)
    for e in (e1, e2):
        d = dn + delta * e
        t = np.einsum("ij,ij->i", p - origin, normal) / np.einsum("ij,ij->i", d, normal)
        q = origin + t[:, None] * d
        uv = np.stack(cam.project_lens(q if to_cam is None else transform_points(to_cam, q))[:2], -1)
        cols.append((uv - base) / delta)
    J = np.stack(cols, -1)  # (N, 2, 2): pixels per radian
    C = (sigma_px / cam.fx) ** 2 * J @ np.swapaxes(J, 1, 2)
    return np.column_stack([C[:, 0, 0], C[:, 0, 1], C[:, 1, 1]])


def splat_dots(rig: Rig, hits: tuple[np.ndarray, ...], depth_view: np.ndarray,
                view: str = "ir", defocus: tuple[float, float] = (0.0, 0.0), slant: bool = False) -> np.ndarray:
    """The dots as the ``view`` camera ('ir' or 'rgb') sees them, those hidden from it removed
    (``depth_view``: that camera's z-depth, inf = nothing).

    ``defocus`` = (focus distance m, blur px·m): a dot at depth z is blurred by a Gaussian of
    ``blur · |1/z - 1/focus|`` pixels (at 1280 px width; a thin lens's blur circle grows with the
    defocus in dioptres) on top of its own size; (0, 0) = everything in focus. ``slant``: a dot's
    image is the ellipse its footprint on the surface makes (:func:`_footprints`), not a round spot."""
    p, amp, hit = hits[:3]
    cam = rig.ir if view == "ir" else rig.rgb
    u, v, z = cam.project_lens(transform_points(rig.T_ir_from_rgb, p) if view == "ir" else p)
    h, w = depth_view.shape
    iu = np.rint(np.nan_to_num(u, nan=-1, posinf=-1, neginf=-1)).astype(int)
    iv = np.rint(np.nan_to_num(v, nan=-1, posinf=-1, neginf=-1)).astype(int)
    inside = hit & (z > 0) & (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    seen = np.zeros_like(inside)
    zi = depth_view[iv[inside], iu[inside]]
    seen[inside] = z[inside] <= zi * 1.01 + 0.002
    img = np.zeros((h, w), np.float64)
    sigma = rig.projector.dot_sigma_px * resolution_scale(rig)
    amp = amp[seen]
    focus, blur = defocus
    extra = np.zeros(int(seen.sum()))
    if focus > 0 and blur > 0:
        extra = (blur * resolution_scale(rig) * np.abs(1.0 / z[seen] - 1.0 / focus)) ** 2
    if slant:
        c = _footprints(rig, hits, seen, cam, rig.T_ir_from_rgb if view == "ir" else None, sigma)
        c[:, 0] += extra
        c[:, 2] += extra
        amp = amp * sigma**2 / np.sqrt(np.maximum(c[:, 0] * c[:, 2] - c[:, 1] ** 2, 1e-12))  # light spread, not added
        _splat_cov(img, u[seen], v[seen], amp, c[:, 0].copy(), c[:, 1].copy(), c[:, 2].copy())
        return img
    if focus > 0 and blur > 0:
        s = np.sqrt(sigma**2 + extra)
        amp, sigma = amp * (sigma / s) ** 2, s  # the dot's light spread, not added
    splat(img, u[seen], v[seen], amp, sigma)
    return img


def render_dots(scene: Scene, rig: Rig, pattern: DotPattern, depth_view: np.ndarray, view: str = "ir",
                defocus: tuple[float, float] = (0.0, 0.0), slant: bool = False) -> np.ndarray:
    """The projector's dots as the ``view`` camera sees them (:func:`dot_hits`, :func:`splat_dots`)."""
    return splat_dots(rig, dot_hits(scene, rig, pattern), depth_view, view, defocus, slant)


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
