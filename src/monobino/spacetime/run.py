"""``monobino spacetime``: GT for one capture from its ``sequence/`` frames."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from monobino.evaluation.metrics import disparity_metrics
from monobino.atomic import atomic_output_dir, atomic_write_text
from monobino.io.images import write_depth_png, write_image, write_pfm
from monobino.io.preview import colorize, error_map
from monobino.reproject import rig_disparity_range
from monobino.reproject import disparity_to_depth
from monobino.rig import rectification
from monobino.simulate.sequence import read_sequence
from monobino.spacetime.stereo import SpacetimeConfig, spacetime_disparity

def run_spacetime(capture_dir: Path, out: Path, frames: int | None = None, cfg: SpacetimeConfig = SpacetimeConfig(),
                  write_gt: bool = False) -> str:
    """Match a capture's sequence, write the results to ``out`` (and optionally into the capture's
    ``gt/``); when the capture already has an exact GT (simulated), score against it.

    Returns:
        a one-line summary.
    """
    seq = read_sequence(capture_dir, frames)
    rig = seq.capture.rig
    rect = rectification(rig)
    if cfg.num_disparities == 0:
        cfg = replace(cfg, num_disparities=rig_disparity_range(rect))
    left = np.stack([rect.rectify_rgb(f) for f in seq.left])
    right = np.stack([rect.rectify_ir(f) for f in seq.right])
    res = spacetime_disparity(left, right, cfg, progress=True)
    disp = rect.to_original_rgb(res.disparity)
    depth = rect.depth_to_original_rgb(disparity_to_depth(res.disparity, rect.baseline_m, rect.focal_px))
    summary = {"frames": int(len(seq.left)), "density": float(np.isfinite(disp).mean())}
    gt = seq.capture.gt.disparity if seq.capture.gt is not None else None
    with atomic_output_dir(out, "spacetime", (capture_dir,)) as tmp:
        write_pfm(tmp / "disparity.pfm", disp)
        write_depth_png(tmp / "depth.png", depth)
        write_image(tmp / "disparity_preview.png", colorize(disp))
        # How well each pixel's best match correlates: the ZNCC × 255, negative ones as 0.
        write_image(tmp / "score.png", np.clip(np.nan_to_num(rect.to_original_rgb(res.score), nan=0.0), 0, 1))
        if gt is not None:
            m = disparity_metrics(disp, gt, missing="skip")
            summary |= {"bad_0_5": m.bad_0_5, "bad_1": m.bad_1, "epe": m.epe,
                        "density_of_gt": m.density}
            write_image(tmp / "error.png", error_map(disp, gt))
        atomic_write_text(tmp / "metrics.json", json.dumps(summary, indent=2))
    if write_gt:
        write_pfm(capture_dir / "gt" / "disparity.pfm", disp)
        write_depth_png(capture_dir / "gt" / "depth.png", depth)
    line = f"space-time GT from {summary['frames']} frames: density {100 * summary['density']:.1f}%"
    if gt is not None:
        line += (f"; against the exact GT: Bad0.5 {summary['bad_0_5']:.2f}%, Bad1 {summary['bad_1']:.2f}%, "
                 f"EPE {summary['epe']:.3f} px on {summary['density_of_gt']:.1f}% of its pixels")
    return line + f"; wrote {out}"
