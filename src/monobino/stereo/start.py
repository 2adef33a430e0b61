"""A fast classical estimate for a network to start its refinement from (instead of zero).

Projector on: the structured light's ``d'_m`` where it answers; elsewhere a stereo matcher (OpenCV
SGBM, or the project's guided SGM with the hints); the remaining holes filled along the row
(:func:`monobino.stereo.fill.fill_holes`). The network then learns corrections and filling rather
than the whole search.
"""

from __future__ import annotations

import numpy as np

from monobino.stereo.fill import fill_holes
from monobino.stereo.networks.config import PSMNetConfig, RAFTStereoConfig
from monobino.stereo.sgbm import SGBMConfig, sgbm_disparity
from monobino.stereo.sgm import GuidedSGMConfig, guided_sgm_disparity
from monobino.structured_light.detect import repair_dots

MIN_HINT_DENSITY = 0.2
"""``sgbm`` start: below this share of pixels with structured light, SGBM gives the whole start instead."""

MIN_DOTS_SHARE = 0.001
"""The fusion takes the right image to carry the projector's dots where at least this share of the
pixels has structured light: between what it finds in a projector-off frame and in a projector-on
one. (The structured light's own test, for its weak matches, is
:attr:`monobino.structured_light.MSLConfig.weak_frame_share`.)"""

START_MATCHERS = ("sgbm", "guided-sgm")
"""What gives the start where the structured light does not answer."""


def msl_guided_sgm_disparity(left: np.ndarray, right: np.ndarray, num_disparities: int,
                             dense_hints: np.ndarray | None = None, hints: np.ndarray | None = None,
                             sgm: GuidedSGMConfig = GuidedSGMConfig(), guide: np.ndarray | None = None,
                             dot_repair_px: int = 0, return_margin: bool = False):
    """Classical fusion (method ``msl+guided-sgm``): the structured light's ``d'_m`` where it answers,
    guided SGM everywhere else; plain SGM where neither is given (projector off).

    Guided SGM is guided by all of ``d'_m`` and ``hints`` where it has none, not only by the sparse
    sample that ``guided-sgm`` and the networks get (why: docs/decisions.md).

    Args:
        left: (H, W) float32 in [0, 1], rectified left image (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right image (IR).
        num_disparities: guided SGM's search range, pixels.
        dense_hints: (H, W) float32 dense ``d'_m`` in the rectified left view, pixels, NaN = none.
        hints: (H, W) float32 sparse hints for guided SGM, pixels, NaN = none.
        sgm: guided SGM's settings.
        guide: (H, W) float32 disparity, pixels, NaN = none: guides SGM (with ``dense_hints``) where
            given, beyond ``dense_hints``, but is never an answer itself: the structured light's weak
            matches (:attr:`monobino.structured_light.MSLResult.guide_depth_m`).
        dot_repair_px: where the right image carries the projector's dots (at least
            :data:`MIN_DOTS_SHARE` of the pixels have ``dense_hints``), SGM matches it with the dots
            painted over by a grey opening with a disc of this diameter, pixels
            (:func:`monobino.structured_light.detect.repair_dots`): they are bright specks the RGB
            camera does not see. 0: off.
        return_margin: also return guided SGM's cost margin (0 where the structured light answers).

    Returns:
        (H, W) float32 disparity, pixels, NaN = none; with ``return_margin`` also its cost margin
        (:func:`monobino.stereo.sgm.guided_sgm_disparity`).
    """
    sgm_guide = hints
    if dense_hints is not None:
        dense = dense_hints if guide is None else np.where(np.isfinite(dense_hints), dense_hints, guide)
        sgm_guide = dense if hints is None else np.where(np.isfinite(dense), dense, hints)
    if dot_repair_px > 0 and dense_hints is not None and np.isfinite(dense_hints).mean() >= MIN_DOTS_SHARE:
        right = repair_dots(right, dot_repair_px)
    base, margin = guided_sgm_disparity(left, right, num_disparities, sgm_guide, sgm, return_margin=True)
    if dense_hints is not None:
        from_msl = np.isfinite(dense_hints)
        base = np.where(from_msl, dense_hints, base).astype(np.float32)
        margin[from_msl] = 0.0
    return (base, margin) if return_margin else base


def classical_start(left: np.ndarray, right: np.ndarray, num_disparities: int,
                    dense_hints: np.ndarray | None = None, hints: np.ndarray | None = None,
                    matcher: str = "sgbm", sgm: GuidedSGMConfig = GuidedSGMConfig(), guide: np.ndarray | None = None,
                    dot_repair_px: int = 0, sgbm: SGBMConfig = SGBMConfig()) -> tuple[np.ndarray, np.ndarray]:
    """The starting disparity of a classical-start network.

    Args:
        left: (H, W) float32 in [0, 1], rectified left image (RGB as grey).
        right: (H, W) float32 in [0, 1], rectified right image (IR).
        num_disparities: the matcher's search range, pixels.
        dense_hints: (H, W) float32 dense structured-light disparity ``d'_m`` in the rectified left
            view, pixels, NaN = none (None: projector off).
        hints: (H, W) float32 sparse hints for ``guided-sgm``, pixels, NaN = none (None: passive).
        matcher: ``sgbm`` (the start is ``d'_m`` where at least :data:`MIN_HINT_DENSITY` of the
            pixels have it, SGBM otherwise) or ``guided-sgm`` (:func:`msl_guided_sgm_disparity`).
        sgm: guided SGM's settings.
        guide, dot_repair_px: as :func:`msl_guided_sgm_disparity` (``guided-sgm`` only), so that the
            start is the classical fusion as the pipeline runs it.
        sgbm: OpenCV SGBM's settings (``sgbm`` only).

    Returns:
        start: (H, W) float32 disparity, pixels, 0 only on rows where nothing answered; valid:
        (H, W) bool, where it was measured rather than filled.
    """
    if matcher not in START_MATCHERS:
        raise ValueError(f"start matcher: one of {START_MATCHERS}, got {matcher!r}")
    if matcher == "guided-sgm":
        base = msl_guided_sgm_disparity(left, right, num_disparities, dense_hints, hints, sgm, guide=guide,
                                        dot_repair_px=dot_repair_px)
    elif dense_hints is not None and np.isfinite(dense_hints).mean() >= MIN_HINT_DENSITY:
        base = dense_hints
    else:
        base = sgbm_disparity(left, right, num_disparities, sgbm)
    return np.nan_to_num(fill_holes(base), nan=0.0), np.isfinite(base)


def network_start(config: RAFTStereoConfig | PSMNetConfig, left: np.ndarray, right: np.ndarray, num_disparities: int,
                  dense_hints: np.ndarray | None = None, hints: np.ndarray | None = None,
                  sgm: GuidedSGMConfig = GuidedSGMConfig(), guide: np.ndarray | None = None,
                  dot_repair_px: int = 0, sgbm: SGBMConfig = SGBMConfig()) -> tuple[np.ndarray | None, np.ndarray | None]:
    """:func:`classical_start` as a network's config asks for it (``start``, ``start_matcher``), or
    ``(None, None)`` for a network that starts from zero. Arguments as :func:`classical_start`."""
    if config.start != "classical":
        return None, None
    return classical_start(left, right, num_disparities, dense_hints, hints, config.start_matcher, sgm, guide,
                           dot_repair_px, sgbm)
