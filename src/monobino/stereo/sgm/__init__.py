"""Guided semi-global matching: GSM applied to a classical census cost volume, then SGM.

The census Hamming cost ``C ∈ [0, 1]`` becomes a score ``S = 1 - C ≥ 0``; GSM peaks the scores
at the hints (the formula of :func:`monobino.stereo.gsm.gsm_modulate`), and ``1 - S'`` is
aggregated by SGM along 8 paths. Only the hinted pixels' costs change, but their advantage spreads
to the neighbours through the smoothness terms: hints at 10% of the pixels steer the whole surface.

Memory is one (H, W, D) int16 volume, the sum of the paths: the matching costs are integers
(``C`` × :data:`COST_SCALE`), computed on the fly row by row in each of two sweeps (down: the three
paths from above and the two along the row; up: the three from below), never stored as a volume.

Images above ``GuidedSGMConfig.coarse_above_px`` (640×480 and larger) are matched coarse to fine,
as tSGM does: the whole range at half size (recursively), then at full size each pixel searches only
:data:`BAND` disparities, from twice the smallest to twice the largest coarse answer around it, and
keeps an answer only where the coarse level had one: half the time and a tenth of the memory of
the full search, with fewer wrong answers (docs/decisions.md).
"""


from monobino.stereo.sgm.config import GuidedSGMConfig
from monobino.stereo.sgm.costs import BAND, COST_SCALE
from monobino.stereo.sgm.match import guided_sgm_disparity

__all__ = ["BAND", "COST_SCALE", "GuidedSGMConfig", "guided_sgm_disparity"]
