"""Rendering a scene through a rig: RGB, IR with and without speckles, the reference image, ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monobino.io.capture import Capture, GroundTruth
from monobino.rig import Rig, rectification
from monobino.rig.rig import transform_points
from monobino.simulate.config import SimConfig
from monobino.simulate.pattern import DotPattern, make_pattern
from monobino.simulate.sensor import camera_noise
from monobino.simulate.speckles import render_dots
from monobino.simulate.scene import Material, Rect, Scene, random_scene


def _shade(scene: Scene, p: np.ndarray, normal: np.ndarray) -> np.ndarray:
    to_light = scene.light_position - p
    dist = np.linalg.norm(to_light, axis=1)
    cos = np.clip(np.einsum("ij,ij->i", normal, to_light) / np.maximum(dist, 1e-9), 0, 1)
    return scene.ambient + (1 - scene.ambient) * cos * np.clip((1.6 / np.maximum(dist, 1e-3)) ** 2, 0, 1.3)


def _cast(scene: Scene, rig: Rig, view: str):
    """Cast one ray per pixel of ``view`` ('rgb' or 'ir'). Returns z-depth in that camera, hit points
    (RGB frame), normals and albedos, each (H*W, ...)."""
    cam = rig.rgb if view == "rgb" else rig.ir
    rays = cam.lens_rays().reshape(-1, 3)
    if view == "rgb":
        origin, dirs = np.zeros(3), rays
    else:
        T = rig.T_rgb_from_ir
        origin, dirs = T[:3, 3], rays @ T[:3, :3].T
    t, normal, rgb, ir = scene.intersect(origin, dirs)
    p = origin + np.where(np.isfinite(t), t, 0)[:, None] * dirs
    return t, p, normal, rgb, ir


def render_reference(rig: Rig, cfg: SimConfig = SimConfig(), pattern: DotPattern | None = None) -> np.ndarray:
    """The reference image: the pattern on a white wall through ``(0, 0, Z_ref)`` of the IR frame
    with the rig's ``reference_normal`` (perpendicular to the IR axis by default).

    Returns:
        (H, W) float32 in [0, 1], IR camera.
    """
    pattern = make_pattern(rig, cfg.pattern_seed) if pattern is None else pattern
    T = rig.T_rgb_from_ir
    n = np.asarray(rig.reference_normal, float) / np.linalg.norm(rig.reference_normal)
    a1 = np.cross([0.0, 1.0, 0.0], n)
    a1 /= np.linalg.norm(a1)
    a2 = np.cross(n, a1)
    wall = Rect(transform_points(T, np.array([0, 0, rig.reference_distance_m])), T[:3, :3] @ a1, T[:3, :3] @ a2,
                100.0, 100.0, Material("plain", np.ones(3), 1.0, phases=np.zeros(1)))
    scene = Scene([wall], ambient=1.0)
    t_ir, *_ = _cast(scene, rig, "ir")
    depth_ir = t_ir.reshape(rig.ir.height, rig.ir.width)
    img = cfg.reference_ambient + render_dots(scene, rig, pattern, depth_ir, defocus=(cfg.focus_distance_m, cfg.defocus_px_m),
                                                  slant=cfg.dot_slant)
    # A reference image is averaged over many frames when a device is calibrated: less noise.
    return camera_noise(img, cfg, np.random.default_rng(cfg.pattern_seed), noise_scale=0.25)


def _disparity(z: np.ndarray, points_cam: np.ndarray, R_rect: np.ndarray, f: float, b: float) -> np.ndarray:
    z_rect = points_cam @ R_rect[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = f * b / z_rect
    return np.where(np.isfinite(z) & (z_rect > 0), d, np.nan).astype(np.float32)


def _occluded(points_rgb: np.ndarray, rig: Rig, target: str, depth_target: np.ndarray) -> np.ndarray:
    """Points (RGB frame) that the ``target`` camera does not see (hidden or outside its image)."""
    if target == "ir":
        pts, cam = transform_points(rig.T_ir_from_rgb, points_rgb), rig.ir
    else:
        pts, cam = points_rgb, rig.rgb
    u, v, z = cam.project_lens(pts)
    h, w = depth_target.shape
    iu = np.rint(np.nan_to_num(u, nan=-1, posinf=-1, neginf=-1)).astype(int)
    iv = np.rint(np.nan_to_num(v, nan=-1, posinf=-1, neginf=-1)).astype(int)
    inside = (z > 0) & (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
    occ = np.ones(len(pts), bool)
    zt = depth_target[iv[inside], iu[inside]]
    occ[inside] = z[inside] > zt * 1.01 + 0.003
    return occ


@dataclass(eq=False)
class SceneViews:
    """What both cameras see of a scene before the projector and the sensor: per-pixel ray
    parameters ``t_*`` and hit points ``p_*`` (RGB frame), each (H*W, ...); z-depths (H, W) in
    metres (NaN = nothing hit); linear RGB (H, W, 3) and the IR ambient image (H, W)."""

    t_rgb: np.ndarray
    p_rgb: np.ndarray
    t_ir: np.ndarray
    p_ir: np.ndarray
    depth_rgb: np.ndarray
    depth_ir: np.ndarray
    rgb_linear: np.ndarray
    ambient_ir: np.ndarray


def scene_views(scene: Scene, rig: Rig, cfg: SimConfig = SimConfig()) -> SceneViews:
    """Cast both cameras' rays into ``scene`` and shade the hits (no dots, no noise)."""
    h, w = rig.rgb.height, rig.rgb.width
    hi, wi = rig.ir.height, rig.ir.width
    t_rgb, p_rgb, n_rgb, alb_rgb, _ = _cast(scene, rig, "rgb")
    t_ir, p_ir, n_ir, _, alb_ir = _cast(scene, rig, "ir")
    return SceneViews(
        t_rgb, p_rgb, t_ir, p_ir,
        depth_rgb=np.where(np.isfinite(t_rgb), t_rgb, np.nan).reshape(h, w),
        depth_ir=np.where(np.isfinite(t_ir), t_ir, np.nan).reshape(hi, wi),
        rgb_linear=(alb_rgb * _shade(scene, p_rgb, n_rgb)[:, None]).reshape(h, w, 3),
        ambient_ir=(alb_ir * _shade(scene, p_ir, n_ir) * cfg.ir_ambient).reshape(hi, wi),
    )


def simulate_capture(rig: Rig, seed: int, cfg: SimConfig = SimConfig(), scene: Scene | None = None,
                     reference: np.ndarray | None = None, views: SceneViews | None = None,
                     described_as: Rig | None = None) -> Capture:
    """Render one capture (RGB, IR on/off, reference, ground truth) of a random room or of ``scene``.

    Args:
        rig: the device (its lens distortion is rendered: images and ground truth on the real,
            distorted pixel grids).
        seed: scene and noise seed.
        scene: render this scene instead of a random one.
        reference: a reference image already rendered for this rig (saves time over many scenes).
        views: :func:`scene_views` of ``scene`` already cast for this rig (saves the ray casting).
        described_as: the rig the capture says it was taken with, when it is not ``rig`` (a device
            with calibration errors: it renders as ``rig``, the pipeline is told ``described_as``).
            The ground truth is then the true scene (z-depths, RGB-frame points) expressed through
            ``described_as``: disparity = its f·B over the true depth in its rectified frame, so that
            a disparity error is the depth error a user of that rig file gets.
    """
    rng = np.random.default_rng(seed + 1_000_003)
    scene = random_scene(seed, cfg.scene) if scene is None else scene
    pattern = make_pattern(rig, cfg.pattern_seed)
    v = scene_views(scene, rig, cfg) if views is None else views
    rgb = np.stack([camera_noise(np.ascontiguousarray(v.rgb_linear[..., c]), cfg, rng) for c in range(3)], -1)
    dots = render_dots(scene, rig, pattern, np.nan_to_num(v.depth_ir, nan=np.inf),
                       defocus=(cfg.focus_distance_m, cfg.defocus_px_m), slant=cfg.dot_slant)
    ir_on = camera_noise(np.clip(v.ambient_ir + cfg.dot_gain * dots, 0, None) ** cfg.ir_gamma, cfg, rng)
    ir_off = camera_noise(v.ambient_ir ** cfg.ir_gamma, cfg, rng)
    if reference is None:
        reference = render_reference(rig, cfg, pattern)
    told = rig if described_as is None else described_as
    return Capture(rgb, ir_on, reference, told, ir_off, _ground_truth(v, told), name=f"scene_{seed:05d}")


def _ground_truth(v: SceneViews, rig: Rig) -> GroundTruth:
    h, w = rig.rgb.height, rig.rgb.width
    hi, wi = rig.ir.height, rig.ir.width
    rect = rectification(rig)
    pts_ir_cam = transform_points(rig.T_ir_from_rgb, v.p_ir)
    return GroundTruth(
        disparity=_disparity(v.t_rgb, v.p_rgb, rect.R_rect_from_rgb, rect.focal_px, rect.baseline_m).reshape(h, w),
        depth_m=v.depth_rgb.astype(np.float32),
        disparity_ir=_disparity(v.t_ir, pts_ir_cam, rect.R_rect_from_ir, rect.focal_px, rect.baseline_m).reshape(hi, wi),
        depth_ir_m=v.depth_ir.astype(np.float32),
        occluded=_occluded(v.p_rgb, rig, "ir", np.nan_to_num(v.depth_ir, nan=np.inf)).reshape(h, w),
        occluded_ir=_occluded(v.p_ir, rig, "rgb", np.nan_to_num(v.depth_rgb, nan=np.inf)).reshape(hi, wi),
    )
