"""What ``monobino run`` writes for one capture, all aligned with the original RGB image."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.atomic import atomic_output_dir
from monobino.io.capture import Capture
from monobino.io.images import write_depth_png, write_image, write_pfm
from monobino.io.pointcloud import depth_to_points, write_ply
from monobino.io.preview import colorize, error_map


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
        points, valid = depth_to_points(depth_m, capture.rig.rgb)
        write_ply(stage / "cloud.ply", points, capture.rgb[valid])
        if gt is not None:
            write_image(stage / "error.png", error_map(disparity, gt))
        (stage / "method.txt").write_text(method + "\n")
