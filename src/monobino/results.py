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
from monobino.pipeline import DepthResult, PipelineConfig
from monobino.rig import rig_summary, save_rig
from monobino.threads import available_cpus


def write_result(out_dir: Path, capture: Capture, result: DepthResult, projector: str = "on",
                 min_confidence: float = PipelineConfig.min_confidence, timings: dict[str, float] | None = None,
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

    ``outputs="depth"`` writes only the measurements (``depth.png``, ``confidence.png``,
    ``depth_dense.png``, ``disparity.pfm``, ``msl_depth.png``, ``msl_confidence.png``, ``rig.yaml``):
    what a loop over many frames keeps.

    Files:

    - ``depth.png``: uint16 millimetres, 0 = none, the depth the method stands behind: the pixels whose
      confidence is at least ``min_confidence``;
    - ``confidence.png``: uint8, 255 × each pixel's estimated chance of lying within 2 px of the truth
      (:mod:`monobino.stereo.confidence`), 0 = no answer;
    - ``depth_dense.png``: uint16 mm, every answer of the method (filled holes too), 0 = none;
    - ``disparity.pfm``: float32 disparity of the rectified pair, pixels, NaN = none, the dense answer;
    - ``msl_depth.png`` (uint16 mm) and ``msl_confidence.png`` (uint8, its uniqueness margin × 255):
      the structured light, moved into the RGB camera;
    - ``cloud.ply``: RGB-coloured points in metres, exactly the pixels of ``depth.png``;
    - ``*_preview.png`` pictures, ``error.png`` with ground truth, ``rig.yaml`` (for ``monobino view``),
      ``method.txt`` and ``report.html``: every picture side by side with colour bars, the method,
      the rig, the timings (seconds) and, with ground truth, the metrics in pixels and in depth units.

    No depth file holds a depth outside :attr:`monobino.pipeline.DepthStream.depth_range_m` (the
    result's ``depth_m`` is already cut there) or beyond what a uint16 millimetre holds.
    """
    disparity, msl_depth_m, confidence = result.disparity, result.msl_depth_m, result.confidence
    msl_confidence = result.msl_confidence
    depth_m, trusted_m = result.depth_m, result.trusted_depth_m(min_confidence)
    if outputs not in ("all", "depth"):
        raise ValueError(f"outputs: 'all' or 'depth', got {outputs!r}")
    camera, rgb, method = capture.rig.rgb, capture.rgb, result.method
    gt = capture.gt.disparity if capture.gt is not None else None
    gt_depth = capture.gt.depth_m if capture.gt is not None else None
    # depth.png and cloud.ply hold the same pixels: among the trusted, those a uint16 millimetre holds.
    depth_m, trusted_m = (np.where(np.isfinite(z) & (np.rint(z * 1000) >= 1) & (np.rint(z * 1000) <= 65535), z,
                                   np.nan).astype(np.float32) for z in (depth_m, trusted_m))
    if undistort:
        camera, maps = camera.undistorted()
        if maps is not None:
            def nearest(m):
                return None if m is None else cv2.remap(m.astype(np.float32), *maps, cv2.INTER_NEAREST,
                                                        borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
            disparity, depth_m, trusted_m, confidence, msl_depth_m, msl_confidence, gt, gt_depth = (
                nearest(m) for m in (disparity, depth_m, trusted_m, confidence, msl_depth_m, msl_confidence, gt,
                                     gt_depth))
            confidence = np.nan_to_num(confidence, nan=0.0)
            rgb = cv2.remap(rgb, *maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    finite = disparity[np.isfinite(disparity)]
    lo, hi = (np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0))
    if gt is not None and np.isfinite(gt).any():
        lo, hi = np.nanpercentile(gt, [1, 99])
    # The files are independent: PNG encoding releases the GIL, so they are written by a few threads.
    with atomic_output_dir(out_dir, "run", inputs) as stage, ThreadPoolExecutor(available_cpus()) as pool:
        jobs = [pool.submit(write_pfm, stage / "disparity.pfm", disparity),
                pool.submit(write_depth_png, stage / "depth.png", trusted_m),
                pool.submit(write_depth_png, stage / "depth_dense.png", depth_m),
                pool.submit(write_image, stage / "confidence.png", confidence),
                pool.submit(write_depth_png, stage / "msl_depth.png", msl_depth_m),
                pool.submit(write_image, stage / "msl_confidence.png", msl_confidence)]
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
        previews = {"disparity": colorize(disparity, lo, hi), "depth": colorize(trusted_m, zlo, zhi),
                    "depth_dense": colorize(depth_m, zlo, zhi), "msl_depth": colorize(msl_depth_m, zlo, zhi),
                    "confidence": colorize(np.where(confidence > 0, confidence, np.nan), 0.0, 1.0)}
        jobs += [pool.submit(write_image, stage / f"{name}_preview.png", img) for name, img in previews.items()]
        points, valid = depth_to_points(trusted_m, camera)
        jobs.append(pool.submit(write_ply, stage / "cloud.ply", points, rgb[valid]))
        panels = [("RGB (left, reference view)", rgb, None),
                  (f"IR, projector {'on' if projector == 'on' else 'off'}", capture.ir if projector == "on" else capture.ir_off, None)]
        if capture.ir_off is not None and projector == "on":
            panels.append(("IR, projector off", capture.ir_off, None))
        bar = colour_bar_uri(zlo, zhi, "depth, m")
        panels += [("structured-light depth, moved into the RGB camera", previews["msl_depth"], bar),
                   (f"depth: {method}, confidence ≥ {min_confidence:g} (depth.png; black = none)", previews["depth"], bar),
                   ("confidence: chance of lying within 2 px (confidence.png / 255)", previews["confidence"],
                    colour_bar_uri(0.0, 1.0, "confidence")),
                   ("every answer, filled holes too (depth_dense.png)", previews["depth_dense"], bar),
                   ("disparity", previews["disparity"], colour_bar_uri(lo, hi, "disparity, px"))]
        metrics = depth_scores = None
        if gt is not None:
            err = error_map(disparity, gt)
            jobs.append(pool.submit(write_image, stage / "error.png", err))
            panels.append(("error of every answer: green 0 → red ≥ 4 px, magenta = no prediction", err, None))
            trusted_disp = np.where(np.isfinite(trusted_m), disparity, np.nan)
            metrics = {"every answer (disparity.pfm)": disparity_metrics(disparity, gt).as_dict(),
                       "trusted (depth.png)": disparity_metrics(trusted_disp, gt, missing="skip").as_dict()}
            depth_scores = {"trusted (depth.png)": depth_metrics(trusted_m, gt_depth).as_dict(),
                            "every answer (depth_dense.png)": depth_metrics(depth_m, gt_depth).as_dict()}
        facts = [("method", method), ("projector", projector), ("rig", rig_summary(capture.rig)),
                 ("pixels with trusted depth (depth.png)",
                  f"{100 * np.isfinite(trusted_m).mean():.1f}% (confidence ≥ {min_confidence:g})"),
                 ("pixels with any depth (depth_dense.png)", f"{100 * np.isfinite(depth_m).mean():.1f}%")
                 ] + (extra_facts or [])
        if undistort:
            facts.append(("pixel grid", "undistorted (the RGB camera's K, no distortion)"))
        facts += [(f"time: {k}", f"{v:.3f} s") for k, v in (timings or {}).items()]
        write_run_report(stage / "report.html", f"monobino run: {capture.name or 'capture'}", panels, facts, metrics,
                         depth_scores)
        for job in jobs:
            job.result()  # a failed write raises here, inside the staging folder: nothing is replaced
