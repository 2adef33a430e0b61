"""Stereo matchers on the rectified RGB (left) – IR (right) pair: passive SGBM and guided SGM.

All return disparity ``d = x_left - x_right >= 0`` in pixels, (H, W) float32, NaN = none.
"""

from monobino.stereo.gsm import gsm_modulate
from monobino.stereo.sgbm import SGBMConfig, sgbm_disparity
from monobino.stereo.sgm import GuidedSGMConfig, guided_sgm_disparity

__all__ = ["gsm_modulate", "SGBMConfig", "sgbm_disparity", "GuidedSGMConfig", "guided_sgm_disparity"]
