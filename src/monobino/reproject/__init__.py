"""IR-frame depth into the RGB camera (z-buffer), depth ↔ stereo disparity (eq. 2), hint sampling."""

from monobino.reproject.disparity import (MIN_DEPTH_M, depth_to_disparity, disparity_range, disparity_to_depth,
                                          rig_disparity_range)
from monobino.reproject.hints import degrade_like_msl, sample_hints
from monobino.reproject.warp import forward_warp_depth, ir_depth_to_rgb, sample_ir_at_rgb

__all__ = ["MIN_DEPTH_M", "depth_to_disparity", "disparity_range", "disparity_to_depth", "rig_disparity_range",
           "sample_hints", "degrade_like_msl", "forward_warp_depth", "ir_depth_to_rgb", "sample_ir_at_rgb"]
