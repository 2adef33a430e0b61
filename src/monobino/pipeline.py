"""The whole chain on one capture: rectify, structured light, reprojection, hints, stereo.

``rgb, ir, reference → MSL (IR frame) → Z'_m in the RGB camera → d'_m hints → stereo → disparity
and depth aligned with the original RGB image``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from monobino.errors import MonobinoError
from monobino.io.capture import Capture
from monobino.io.images import rgb_to_grey
from monobino.reproject import depth_to_disparity, disparity_to_depth, ir_depth_to_rgb, sample_hints
from monobino.rig import Rectification, rectification
from monobino.stereo import GuidedSGMConfig, SGBMConfig, guided_sgm_disparity, sgbm_disparity
from monobino.structured_light import MSLConfig, MSLResult, msl_depth

METHODS = ("guided-sgm", "sgbm", "msl")
"""Methods in order of preference: the first is the default."""


@dataclass(frozen=True)
class PipelineConfig:
    """Every stage's settings."""

    msl: MSLConfig = field(default_factory=MSLConfig)
    """Structured light."""
    sgbm: SGBMConfig = field(default_factory=SGBMConfig)
    """Passive OpenCV SGBM."""
    sgm: GuidedSGMConfig = field(default_factory=GuidedSGMConfig)
    """Guided semi-global matching."""
    hint_fraction: float = 0.1
    """Share of the valid structured-light pixels used as hints (the paper: 10%)."""
    hint_seed: int = 0
    """Seed of the hint sampling."""
    min_depth_m: float = 0.4
    """Nearest depth the stereo matchers search; sets their disparity range."""


@dataclass(eq=False)
class DepthResult:
    """One method's output for one capture, aligned with the original RGB image.

    ``disparity``: (H, W) float32, pixels of the rectified pair, NaN = none; ``depth_m``: (H, W)
    float32 z-depth in the RGB frame, metres, NaN = none; ``msl_depth_m``: structured-light depth
    moved into the RGB frame (``Z'_m``); ``hints``: the sparse hint disparity the guided method used
    (rectified grid); ``msl``: the raw structured-light result in the IR frame.
    """

    method: str
    disparity: np.ndarray
    depth_m: np.ndarray
    msl_depth_m: np.ndarray
    hints: np.ndarray
    msl: MSLResult
    rectification: Rectification


def _num_disparities(rect: Rectification, min_depth_m: float) -> int:
    return int(np.ceil(rect.baseline_m * rect.focal_px / min_depth_m / 16.0) * 16)


def run_pipeline(capture: Capture, method: str = METHODS[0], config: PipelineConfig = PipelineConfig(),
                 projector: str = "on", msl: MSLResult | None = None) -> DepthResult:
    """Run ``method`` on ``capture``.

    Args:
        capture: the frame.
        method: one of :data:`METHODS`.
        config: settings.
        projector: ``"on"`` uses ``ir.png``; ``"off"`` uses ``ir_off.png`` (passive pair; the
            structured light then finds little or nothing and the guided method falls back to
            plain stereo).
        msl: a structured-light result already computed for this capture and projector state.
    """
    if method not in METHODS:
        raise MonobinoError(f"--method: unknown '{method}' (choose from {', '.join(METHODS)})")
    if projector not in ("on", "off"):
        raise ValueError(f"projector: 'on' or 'off', got {projector!r}")
    ir = capture.ir
    if projector == "off":
        if capture.ir_off is None:
            raise MonobinoError(f"{capture.name or 'capture'}: no ir_off.png (projector off) in this capture")
        ir = capture.ir_off
    rig = capture.rig
    rect = rectification(rig)
    if msl is None:
        msl = msl_depth(ir, capture.reference, rig, config.msl)
    z_rect = ir_depth_to_rgb(msl.depth_m, rig, K_rect=rect.K, R_rect_from_rgb=rect.R_rect_from_rgb)
    hint_dense = depth_to_disparity(z_rect, rect.baseline_m, rect.focal_px)
    hints = sample_hints(hint_dense, config.hint_fraction, config.hint_seed)
    nd = _num_disparities(rect, config.min_depth_m)
    left = rect.rectify_rgb(rgb_to_grey(capture.rgb))
    right = rect.rectify_ir(ir)
    if method == "sgbm":
        disp_rect = sgbm_disparity(left, right, replace(config.sgbm, num_disparities=nd))
    elif method == "guided-sgm":
        disp_rect = guided_sgm_disparity(left, right, hints, replace(config.sgm, num_disparities=nd))
    else:
        disp_rect = hint_dense
    depth_rect = disparity_to_depth(disp_rect, rect.baseline_m, rect.focal_px)
    return DepthResult(
        method=method,
        disparity=rect.to_original_rgb(disp_rect),
        depth_m=rect.depth_to_original_rgb(depth_rect),
        msl_depth_m=rect.depth_to_original_rgb(z_rect),
        hints=hints,
        msl=msl,
        rectification=rect,
    )
