"""How far to trust each pixel of a disparity map: the chance that it lies within 2 px of the truth.

Every method's answer is made of up to three kinds of pixels: the structured light's own depths,
the matcher's answers (SGM, SGBM or a network) and pixels filled along the row. What the method knows
about each becomes a few features (:func:`confidence_features`):

- its source (structured light, matched, filled), the structured light's uniqueness margin and SGM's
  cost margin (how sharp the aggregated cost curve's minimum is; left–right consistency and
  uniqueness already decide which pixels are matched);
- how well it agrees with its neighbours (the share of 8 neighbours two pixels away within 1 px);
- for a filled pixel, how far the row's nearest answers are and how far apart their disparities;
- how many answers surround it, the image texture there, the disparity itself and how far it lies
  from the frame's median disparity (a lone far surface in a room is more often a mismatch).

A logistic model per method and source turns them into a probability (:func:`disparity_confidence`).
Its weights are fitted on simulated training rooms (seeds from 1000, never the test seeds) by
``scripts/fit_confidence.py`` and ship as ``models/confidence.json``; the fit and its held-out
check are in ``models/MODEL_CARD.md``.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numba as nb
import numpy as np

from monobino.errors import MonobinoError

MODEL_PATH = Path(__file__).resolve().parents[1] / "models" / "confidence.json"
"""The fitted weights (:func:`load_confidence_model`)."""
SOURCES = ("msl", "matched", "filled")
"""Where a pixel's disparity comes from."""
FEATURES = ("bias", "msl_margin", "cost_margin", "agreement", "log_gap", "gap_step", "support", "texture",
            "log_disparity", "below_median", "above_median")
"""The features of one pixel (:func:`confidence_features`), each multiplied by its source's indicator."""
FAMILIES = ("msl+guided-sgm", "guided-sgm", "sgbm", "msl", "network")
"""The weights every model holds: the classical matchers by name (with or without ``+fill``), and
``network`` for a network that has none of its own (a checkpoint of yours). A model may hold more: a
bundled network's own weights under its name."""


def family_name(method: str) -> str:
    """The weights a method's answers fit and use: ``sgbm+fill`` → ``sgbm``; a network → its name (a
    checkpoint's file name)."""
    base = method.removesuffix("+fill")
    return base if base in FAMILIES else Path(base).stem


@nb.njit(cache=True)
def _agreement(d, finite, out):
    """Per pixel: how many of the 8 answers two pixels away (rows and columns -2, 0, +2) lie within
    1 px of its disparity ``d`` (0 where it has none)."""
    h, w = d.shape
    for y in range(h):
        for x in range(w):
            n = 0
            for dy in (-2, 0, 2):
                yy = y + dy
                if yy < 0 or yy >= h:
                    continue
                for dx in (-2, 0, 2):
                    xx = x + dx
                    if (dy or dx) and 0 <= xx < w and finite[yy, xx] and abs(d[yy, xx] - d[y, x]) <= 1.0:
                        n += 1
            out[y, x] = n


@nb.njit(cache=True)
def _gaps(measured, disparity, gap, step):
    """Per pixel of a row hole: the distance to the nearer answer on its row and the disparity step
    between the answers either side (the one answer's value at a border: step 0)."""
    h, w = measured.shape
    for y in range(h):
        left_x = np.full(w, -1, np.int64)
        last = -1
        for x in range(w):
            if measured[y, x]:
                last = x
            left_x[x] = last
        last = -1
        for x in range(w - 1, -1, -1):
            if measured[y, x]:
                last = x
                continue
            a, b = left_x[x], last
            if a < 0 and b < 0:
                gap[y, x] = w
                continue
            da = x - a if a >= 0 else w
            db = b - x if b >= 0 else w
            gap[y, x] = min(da, db)
            if a >= 0 and b >= 0:
                step[y, x] = abs(disparity[y, a] - disparity[y, b])


def confidence_features(disparity: np.ndarray, measured: np.ndarray, msl_disparity: np.ndarray | None,
                        msl_margin: np.ndarray | None, grey: np.ndarray,
                        cost_margin: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The features of every pixel, and its source.

    Args:
        disparity: (H, W) float32 the method's answer, pixels, NaN = none.
        measured: (H, W) bool, where the method answered before any filling.
        msl_disparity: (H, W) float32 the structured light's disparity ``d'_m``, pixels, NaN = none;
            None: projector off.
        msl_margin: (H, W) float32 in [0, 1], the structured light's uniqueness margin there; None: 1.
        grey: (H, W) float32 in [0, 1], the left image.
        cost_margin: (H, W) float32 in [0, 1], SGM's cost margin
            (:func:`monobino.stereo.sgm.guided_sgm_disparity`); None: the matcher has none (0).

    All maps on one pixel grid (the original RGB image's or the rectified one's); holes are
    followed along its rows.

    Returns:
        features (len(FEATURES), H, W) float32, and source (H, W) int8: an index into
        :data:`SOURCES`, -1 where ``disparity`` has no answer.
    """
    h, w = disparity.shape
    finite = np.isfinite(disparity)
    measured = measured & finite
    d = np.where(finite, disparity, 0).astype(np.float32)
    source = np.full((h, w), -1, np.int8)
    source[finite] = 2
    source[measured] = 1
    margin = np.zeros((h, w), np.float32)
    if msl_disparity is not None:
        is_msl = measured & np.isfinite(msl_disparity) & (np.abs(d - np.nan_to_num(msl_disparity)) < 0.5)
        source[is_msl] = 0
        margin[is_msl] = 1.0 if msl_margin is None else np.nan_to_num(msl_margin[is_msl], nan=0.0)
    agree = np.zeros((h, w), np.float32)
    _agreement(d, finite, agree)
    gap = np.zeros((h, w), np.float32)
    step = np.zeros((h, w), np.float32)
    _gaps(np.ascontiguousarray(measured), d, gap, step)
    support = cv2.blur(measured.astype(np.float32), (9, 9), borderType=cv2.BORDER_REFLECT)
    g = grey.astype(np.float32)
    mean = cv2.blur(g, (7, 7))
    texture = np.sqrt(np.maximum(cv2.blur(g * g, (7, 7)) - mean * mean, 0))
    cost = np.zeros((h, w), np.float32) if cost_margin is None else np.clip(np.nan_to_num(cost_margin) * 4, 0, 1)
    cost[~measured] = 0.0
    median = float(np.median(d[measured])) if measured.any() else 0.0
    rel = np.clip(np.log((d + 1) / (median + 1)), -2, 2)
    feats = np.empty((len(FEATURES), h, w), np.float32)  # one contiguous plane per feature
    for i, plane in enumerate((1.0, margin, cost, agree / 8, np.log1p(gap), np.minimum(step, 16) / 16, support,
                               np.minimum(texture * 10, 1), np.log1p(d), np.maximum(-rel, 0), np.maximum(rel, 0))):
        feats[i] = plane
    return feats, source


@dataclass(frozen=True)
class ConfidenceModel:
    """Logistic weights per family: ``weights[family]`` is (len(SOURCES), len(FEATURES)) float64."""

    weights: dict

    def family(self, method: str) -> str:
        """The weights ``method`` uses: its :func:`family_name` where the model has them (a bundled
        network's own), else ``network``."""
        name = family_name(method)
        return name if name in self.weights else "network"

    def probability(self, method: str, features: np.ndarray, source: np.ndarray) -> np.ndarray:
        """(H, W) float32 in [0, 1]: the chance each pixel is within 2 px of the truth; 0 without an
        answer. ``method``: what made the disparity (:meth:`family` picks its weights)."""
        w = np.asarray(self.weights[self.family(method)], np.float32)
        flat = source.ravel()
        z = w @ features.reshape(len(FEATURES), -1)  # (sources, H * W)
        z = np.clip(z[np.maximum(flat, 0), np.arange(flat.size)], -30, 30)
        out = (1.0 / (1.0 + np.exp(-z))).reshape(source.shape).astype(np.float32)
        out[source < 0] = 0.0
        return out


@lru_cache(maxsize=2)
def load_confidence_model(path: Path = MODEL_PATH) -> ConfidenceModel:
    """Read the fitted weights (plain JSON: families × sources × features)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
        if data.get("features") != list(FEATURES) or data.get("sources") != list(SOURCES):
            raise ValueError("features or sources differ from this version's")
        missing = [f for f in FAMILIES if f not in data["weights"]]
        if missing:
            raise ValueError(f"no weights for {', '.join(missing)}")
        weights = {}
        for fam, values in data["weights"].items():
            if not isinstance(fam, str) or not re.fullmatch(r"[\w.+-]{1,64}", fam):
                raise ValueError(f"a family named {str(fam)[:40]!r}")
            w = np.asarray(values, np.float64)
            if w.shape != (len(SOURCES), len(FEATURES)) or not np.isfinite(w).all():
                raise ValueError(f"weights of {fam}: shape {w.shape} or non-finite values")
            weights[fam] = w
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise MonobinoError(f"{path}: not a confidence model ({exc})") from None
    return ConfidenceModel(weights)


def disparity_confidence(method: str, disparity: np.ndarray, measured: np.ndarray, msl_disparity: np.ndarray | None,
                         msl_margin: np.ndarray | None, grey: np.ndarray, cost_margin: np.ndarray | None = None,
                         model: ConfidenceModel | None = None) -> np.ndarray:
    """Each pixel's chance of lying within 2 px of the truth, from what ``method`` knows.

    Args:
        method: the method that made ``disparity`` (it picks the weights, :meth:`ConfidenceModel.family`).
        disparity, measured, msl_disparity, msl_margin, grey, cost_margin: as :func:`confidence_features`.
        model: the weights; None: the bundled ones.

    Returns:
        (H, W) float32 in [0, 1]; 0 where ``disparity`` has no answer.
    """
    feats, source = confidence_features(disparity, measured, msl_disparity, msl_margin, grey, cost_margin)
    return (model or load_confidence_model()).probability(method, feats, source)
