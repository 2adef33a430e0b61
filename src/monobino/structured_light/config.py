"""Structured light's settings (:class:`MSLConfig`) and its result for one frame (:class:`MSLResult`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monobino.errors import MonobinoError
MAX_WINDOW = 255
"""Largest matching window side the block matcher takes, pixels of the matching level."""


@dataclass(frozen=True)
class MSLConfig:
    """Structured-light matching."""

    dots_per_window: float = 20.0
    """The matching window holds about this many dots: its side follows the dot spacing measured in
    the reference image (a property of the device, not a constant)."""
    window: int = 0
    """Matching window side at the matching level, pixels (odd); 0 = from ``dots_per_window``."""
    max_dot_spacing_px: float = 8.0
    """Matching runs at 1/2^L of the image size, the smallest L at which the reference's dot spacing
    is at most this; the subpixel answer is then upsampled to full size."""
    k_noise: float = 2.0
    """A dot pixel is this many noise sigmas above its surroundings (noise measured per image)."""
    rel_peak: float = 0.5
    """... and at least this fraction of its dot's peak (dots binarise to the same size near and far)."""
    smooth: float = 0.1
    """Gaussian matched filter before detection: its sigma as a fraction of the dot spacing at the
    matching level (0.6 px for dots 6 px apart)."""
    max_depth_m: float = 4.5
    """Farthest depth searched, metres (a lit wall at 4 m is covered, not cut by the range)."""
    max_cost: float = 0.5
    """Largest accepted Hamming cost, as a fraction of the window."""
    uniqueness: float = 0.2
    """Second-best cost (away from the best's neighbours) must exceed the best by this fraction of
    itself (calibrated on simulated training rooms: docs/decisions.md)."""
    weak_uniqueness: float = 0.05
    """Matches whose margin is between this and ``uniqueness`` are not reported, but guide stereo
    (:attr:`MSLResult.guide_depth_m`), which checks them against the image pair. At or above
    ``uniqueness``: no guide."""
    weak_frame_share: float = 0.02
    """The guide is only made where at least this share of the pixels holds reported matches (the
    projector's dots are seen in the frame): a frame without dots (projector off, washed out) still
    has weak matches on its texture, nearly all of them wrong."""
    lr_tolerance: int = 1
    """Left–right check: the reference window's own best live match is within this many pixels (-1 = off)."""
    min_fill: float = 0.01
    """Smallest fraction of dot pixels in a window (no speckles there: dark, far or washed out)."""
    speckle_size: int = 200
    """Connected disparity blobs smaller than this (pixels at 1280×960, scaled with the image area) are removed."""
    speckle_range_px: float = 1.0
    """Disparity step that separates blobs for the speckle filter, pixels."""
    lcn_window: float = 1.0
    """Matching on contrast-normalised IR (:mod:`monobino.structured_light.lcn`) where the binary
    matcher gives no answer, in a frame that shows dots: side of the normalisation's box in dot
    spacings; 0 = binary matching only."""
    lcn_floor: float = 1.0
    """... the normalisation divides by at least this many noise sigmas (flat dark patches stay flat)."""
    lcn_min_score: float = 0.3
    """... an answer's correlation over the matching window is at least this ..."""
    lcn_min_margin: float = 0.15
    """... and beats the best shift away from its neighbours by at least this."""
    lcn_edge_px: int = 4
    """... and is dropped within this many pixels (matching level) of a depth step or a hole (it has
    no left–right check: next to an edge the surface with more dots in the window wins)."""
    edge_window: float = 1.5
    """The edge check (:mod:`monobino.structured_light.edges`): side of its small window, in dot
    spacings of the reference (9 px for dots 6 px apart); 0 = no check."""
    edge_band_px: float = 1.5
    """... it looks where the shifts within one matching window differ by more than this, full-size pixels."""
    edge_min_score: float = 0.3
    """... or a hole at least ``edge_hole_px`` wide (pixels of the matching level) is that near,
    and keeps a pixel where the live image and the reference warped by the shifts reach at least
    this ZNCC in the small window."""
    edge_hole_px: int = 7
    """See ``edge_min_score``; narrower holes are a surface's faint dots, not another surface."""
    edge_relative: float = 0.5
    """... or at least this fraction of the mean ZNCC of the pixels around, when that is
    lower (faint dots score low on the right surface too); 0 = the fixed threshold only."""


@dataclass(eq=False)
class MSLResult:
    """Structured-light output in the IR image (undistorted IR pixels).

    ``disparity``: (H, W) float32 ``d_m`` of eq. 1, pixels (0 at ``Z_ref``), NaN = invalid;
    ``depth_m``: (H, W) float32 z-depth, metres, IR frame, NaN = invalid; ``valid``: (H, W) bool;
    ``confidence``: (H, W) float32 in [0, 1], the match's uniqueness margin (0 where invalid).
    """

    disparity: np.ndarray
    depth_m: np.ndarray
    valid: np.ndarray
    confidence: np.ndarray
    guide_depth_m: np.ndarray | None = None
    """(H, W) float32 z-depth, metres, IR frame, NaN = none: the reported depths and the weak matches
    (:attr:`MSLConfig.weak_uniqueness`), to guide a stereo matcher; None when the frame shows too few
    dots (:attr:`MSLConfig.weak_frame_share`)."""

    @property
    def density(self) -> float:
        """Fraction of pixels with a depth."""
        return float(self.valid.mean())


def _check(config: MSLConfig, min_depth_m: float) -> None:
    if config.window and (config.window < 3 or config.window % 2 == 0):
        raise MonobinoError(f"msl.window: must be 0 (automatic) or an odd number >= 3, got {config.window}")
    if config.dots_per_window <= 0 or config.max_dot_spacing_px <= 0:
        raise MonobinoError("msl.dots_per_window, msl.max_dot_spacing_px: must be > 0")
    if config.edge_window < 0 or config.edge_band_px <= 0:
        raise MonobinoError("msl.edge_window: must be >= 0 (0 = no edge check); msl.edge_band_px: must be > 0")
    if config.lcn_window < 0 or config.lcn_floor <= 0 or config.lcn_edge_px < 0 or config.edge_hole_px < 1:
        raise MonobinoError("msl.lcn_window: must be >= 0 (0 = binary matching only); msl.lcn_floor: > 0; "
                            "msl.lcn_edge_px: >= 0; msl.edge_hole_px: >= 1")
    if not 0 < min_depth_m < config.max_depth_m:
        raise MonobinoError(f"min_depth_m, msl.max_depth_m: need 0 < min < max, got {min_depth_m}, {config.max_depth_m}")
