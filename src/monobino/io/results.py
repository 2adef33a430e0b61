"""What ``monobino run`` writes for one capture, all aligned with the original RGB image."""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

from monobino.atomic import atomic_output_dir
from monobino.evaluation.metrics import depth_metrics, disparity_metrics
from monobino.io.camera_info import write_camera_files
from monobino.io.capture import Capture
from monobino.io.images import write_depth_png, write_image, write_pfm
from monobino.io.pointcloud import depth_to_points, write_ply
from monobino.io.preview import colorize, error_map
from monobino.io.report import colour_bar_uri, write_run_report
from monobino.rig import rig_summary, save_rig
from monobino.threads import available_cpus


def write_result(out_dir: Path, capture: Capture, disparity: np.ndarray, depth_m: np.ndarray,
                 msl_depth_m: np.ndarray, method: str, projector: str = "on",
                 timings: dict[str, float] | None = None, msl_confidence: np.ndarray | None = None,
                 outputs: str = "all", inputs: Iterable[Path] = (), undistort: bool = False,
                 extra_facts: list[tuple[str, str]] | None = None) -> None:
    """Write a method's result into ``out_dir`` as one atomic replacement of the folder.

    ``out_dir`` is refused (:func:`monobino.atomic.check_output`) when it is a file, one of
    ``inputs`` (the capture folder, a model file) or a folder that holds one, or a folder of other files.

    Beside the maps: ``intrinsics.json`` (Open3D) and ``camera_info.yaml`` (ROS) of the grid the maps
    are on. ``undistort``: the maps, the RGB image in the report and the cloud are resampled onto the
    RGB camera's undistorted pinhole grid (same K, nearest for maps, so no depth is blended), and
    those files describe it with zero distortion, so K alone back-projects ``depth.png`` exactly.
    ``extra_facts``: more (name, value) rows for the report.

    ``outputs="depth"`` writes only the measurements (``disparity.pfm``, ``depth.png``,
    ``msl_depth.png``, ``msl_confidence.png``, ``rig.yaml``): what a loop over many frames keeps.

    Files: ``disparity.pfm`` (float32, NaN = none), ``depth.png`` and ``msl_depth.png`` (uint16 mm,
    0 = none), ``msl_confidence.png`` when given (8-bit, the structured light's uniqueness margin
    × 255 where ``msl_depth.png`` has a depth, 0 elsewhere), ``disparity_preview.png``,
    ``depth_preview.png``, ``msl_depth_preview.png``, ``cloud.ply`` (RGB-coloured points, metres), ``rig.yaml`` (the device, for ``monobino view``),
    ``error.png`` when the capture has ground truth, and ``report.html``: every picture side by side
    with colour bars in metres, the method, the rig, the timings (seconds) and, with ground truth,
    the metrics.
    """
    if outputs not in ("all", "depth"):
        raise ValueError(f"outputs: 'all' or 'depth', got {outputs!r}")
    camera, rgb = capture.rig.rgb, capture.rgb
    gt = capture.gt.disparity if capture.gt is not None else None
    gt_depth = capture.gt.depth_m if capture.gt is not None else None
    # depth.png and cloud.ply hold the same pixels: those a uint16 millimetre can hold (1 mm to 65.535 m).
    depth_m = np.where(np.isfinite(depth_m) & (np.rint(depth_m * 1000) >= 1) & (np.rint(depth_m * 1000) <= 65535),
                       depth_m, np.nan).astype(np.float32)
    if undistort:
        camera, maps = camera.undistorted()
        if maps is not None:
            def nearest(m):
                return None if m is None else cv2.remap(m.astype(np.float32), *maps, cv2.INTER_NEAREST,
                                                        borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
            disparity, depth_m, msl_depth_m, msl_confidence, gt, gt_depth = (nearest(m) for m in (
                disparity, depth_m, msl_depth_m, msl_confidence, gt, gt_depth))
            rgb = cv2.remap(rgb, *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    finite = disparity[np.isfinite(disparity)]
    lo, hi = (np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0))
    if gt is not None and np.isfinite(gt).any():
        lo, hi = np.nanpercentile(gt, [1, 99])
    # The files are independent: PNG encoding releases the GIL, so they are written by a few threads.
    with atomic_output_dir(out_dir, "run", inputs) as stage, ThreadPoolExecutor(available_cpus()) as pool:
        jobs = [pool.submit(write_pfm, stage / "disparity.pfm", disparity),
                pool.submit(write_depth_png, stage / "depth.png", depth_m),
                pool.submit(write_depth_png, stage / "msl_depth.png", msl_depth_m)]
        if msl_confidence is not None:
            jobs.append(pool.submit(write_image, stage / "msl_confidence.png", msl_confidence))
        save_rig(capture.rig, stage / "rig.yaml")
        write_camera_files(stage, camera)
        (stage / "method.txt").write_text(method + "\n")
        if outputs == "depth":
            for job in jobs:
                job.result()
            return
        # Depth colours span the disparity preview's range through eq. 2, so outliers do not squash them.
        bf = capture.rig.stereo_baseline_m * capture.rig.rgb.fx
        zlo, zhi = (bf / hi, bf / lo) if 0 < lo < hi else (0.3, 5.0)
        previews = {"disparity": colorize(disparity, lo, hi), "depth": colorize(depth_m, zlo, zhi),
                    "msl_depth": colorize(msl_depth_m, zlo, zhi)}
        jobs += [pool.submit(write_image, stage / f"{name}_preview.png", img) for name, img in previews.items()]
        points, valid = depth_to_points(depth_m, camera)
        jobs.append(pool.submit(write_ply, stage / "cloud.ply", points, rgb[valid]))
        panels = [("RGB (left, reference view)", rgb, None),
                  (f"IR, projector {'on' if projector == 'on' else 'off'}", capture.ir if projector == "on" else capture.ir_off, None)]
        if capture.ir_off is not None and projector == "on":
            panels.append(("IR, projector off", capture.ir_off, None))
        bar = colour_bar_uri(zlo, zhi, "depth, m")
        panels += [("structured-light depth, moved into the RGB camera", previews["msl_depth"], bar),
                   (f"depth: {method}", previews["depth"], bar),
                   ("disparity", previews["disparity"], colour_bar_uri(lo, hi, "disparity, px"))]
        metrics = depth_scores = None
        if gt is not None:
            err = error_map(disparity, gt)
            jobs.append(pool.submit(write_image, stage / "error.png", err))
            panels.append(("error: green 0 → red ≥ 4 px, magenta = no prediction", err, None))
            metrics = disparity_metrics(disparity, gt).as_dict()
            depth_scores = depth_metrics(depth_m, gt_depth).as_dict()
        facts = [("method", method), ("projector", projector), ("rig", rig_summary(capture.rig)),
                 ("pixels with depth", f"{100 * np.isfinite(depth_m).mean():.1f}%")] + (extra_facts or [])
        if undistort:
            facts.append(("pixel grid", "undistorted (the RGB camera's K, no distortion)"))
        facts += [(f"time: {k}", f"{v:.3f} s") for k, v in (timings or {}).items()]
        write_run_report(stage / "report.html", f"monobino run: {capture.name or 'capture'}", panels, facts, metrics,
                         depth_scores)
        for job in jobs:
            job.result()  # a failed write raises here, inside the staging folder: nothing is replaced
