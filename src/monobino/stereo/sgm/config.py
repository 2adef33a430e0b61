"""Guided SGM's settings (:class:`GuidedSGMConfig`)."""

from __future__ import annotations

from dataclasses import dataclass, field


from monobino.stereo.gsm import GSMConfig


@dataclass(frozen=True)
class GuidedSGMConfig:
    """Guided SGM parameters. Costs are census Hamming distances as a fraction of the bits."""

    census_radius: int = 3
    """Census window half-size (7×7 by default)."""
    block: int = 5
    """Census costs are averaged over a block×block box before aggregation, pixels, odd (1 = off)."""
    p1: float = 0.4
    """Penalty for a 1-pixel disparity step between neighbours."""
    p2: float = 3.0
    """Penalty for larger steps (divided by 1 + |grey step| / edge_scale at image edges)."""
    edge_scale: float = 0.08
    """Grey-level step at which the large penalty halves."""
    gsm: GSMConfig = field(default_factory=GSMConfig)
    """Guidance (σ in pixels of disparity)."""
    lr_max_diff: float = 1.0
    """Left-right consistency tolerance, pixels (<= 0 turns the check off)."""
    uniqueness: float = 0.02
    """The aggregated cost away from the best's neighbours must exceed the best by this fraction."""
    coarse_above_px: int = 200_000
    """Images with more pixels than this are matched coarse to fine: at half size first (recursively),
    then at full size in a band of 8 disparities per pixel around twice the coarse answer
    (0 = always, negative = never)."""
    coarse_validity: bool = True
    """Coarse to fine: a pixel whose coarse answer failed the checks (left-right, uniqueness) has
    none at full size either. The narrow band makes the fine level's checks easy to pass."""
    band_margin: int = 2
    """The band spans the coarse answers of the 3×3 coarse neighbours, widened by this many pixels."""
    drop_border: bool = True
    """Drop a match whose cost window (census radius plus half the block) reaches past the right
    image's left edge: there the window sees replicated border pixels, and such matches are often
    wrong."""
