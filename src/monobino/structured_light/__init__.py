"""Monocular structured light: the IR image matched against the stored reference speckle image."""

from monobino.structured_light.binarize import binarize
from monobino.structured_light.depth import depth_to_msl_disparity, msl_disparity_to_depth
from monobino.structured_light.msl import MSLConfig, MSLResult, msl_depth

__all__ = ["binarize", "depth_to_msl_disparity", "msl_disparity_to_depth", "MSLConfig", "MSLResult", "msl_depth"]
