"""Monocular structured light: the IR image matched against the stored reference speckle image."""

from monobino.structured_light.depth import depth_to_msl_disparity, msl_disparity_to_depth
from monobino.structured_light.detect import detect_dots
from monobino.structured_light.config import MSLConfig, MSLResult
from monobino.structured_light.msl import msl_depth
from monobino.structured_light.reference import prepare_reference

__all__ = ["depth_to_msl_disparity", "detect_dots", "msl_disparity_to_depth", "MSLConfig", "MSLResult", "msl_depth",
           "prepare_reference"]
