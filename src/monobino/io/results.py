"""What ``monobino run`` writes for one capture, all aligned with the original RGB image."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monobino.io.atomic import atomic_output_dir
from monobino.io.capture import Capture
from monobino.io.images import write_depth_png, write_image, write_pfm
from monobino.io.pointcloud import write_ply
from monobino.io.preview import colorize, error_map


def cloud_points(depth_m: np.ndarray, capture: Capture) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) float32, metres, RGB frame, and their colours (N, 3) from the RGB image."""
    cam = capture.rig.rgb
    h, w = depth_m.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    if cam.has_distortion:
        pts = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
        xy = cv2.undistortPoints(pts, cam.K, cam.D).reshape(h, w, 2)
        x, y = xy[..., 0], xy[..., 1]
    else:
        x, y = (u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy
    ok = np.isfinite(depth_m) & (depth_m > 0)
    z = depth_m[ok]
    points = np.stack([x[ok] * z, y[ok] * z, z], -1).astype(np.float32)
    return points, capture.rgb[ok]


def write_result(out_dir: Path, capture: Capture, disparity: np.ndarray, depth_m: np.ndarray,
                 msl_depth_m: np.ndarray, method: str) -> None:
    """Write a method's result into ``out_dir`` as one atomic replacement of the folder.

    Files: ``disparity.pfm`` (float32, NaN = none), ``depth.png`` and ``msl_depth.png`` (uint16 mm,
    0 = none), ``disparity_preview.png``, ``depth_preview.png``, ``msl_depth_preview.png``,
    ``cloud.ply`` (RGB-coloured points, metres), and ``error.png`` when the capture has ground truth.
    """
    gt = capture.gt.disparity if capture.gt is not None else None
    finite = disparity[np.isfinite(disparity)]
    lo, hi = (np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0))
    if gt is not None and np.isfinite(gt).any():
        lo, hi = np.nanpercentile(gt, [1, 99])
    with atomic_output_dir(out_dir) as stage:
        write_pfm(stage / "disparity.pfm", disparity)
        write_depth_png(stage / "depth.png", depth_m)
        write_depth_png(stage / "msl_depth.png", msl_depth_m)
        write_image(stage / "disparity_preview.png", colorize(disparity, lo, hi))
        z = depth_m[np.isfinite(depth_m)]
        zlo, zhi = (np.percentile(z, [1, 99]) if z.size else (0.3, 5.0))
        write_image(stage / "depth_preview.png", colorize(depth_m, zlo, zhi))
        write_image(stage / "msl_depth_preview.png", colorize(msl_depth_m, zlo, zhi))
        points, colors = cloud_points(depth_m, capture)
        write_ply(stage / "cloud.ply", points, colors)
        if gt is not None:
            write_image(stage / "error.png", error_map(disparity, gt))
        (stage / "method.txt").write_text(method + "\n")
