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
    """The weights a method's answers fit and use: ``sgbm+fill`` → ``sgbm``; a bundled network → its
    name; a checkpoint of yours → its file name with ``.pt`` (``runs/a/sgbm.pt`` → ``sgbm.pt``), never
    a built-in method's name."""
    if method.endswith(".pt"):
        return Path(method).name
    return method.removesuffix("+fill")


@nb.njit(parallel=True, cache=True)
def _agreement(d, finite, out):
    """Per pixel: how many of the 8 answers two pixels away (rows and columns -2, 0, +2) lie within
    1 px of its disparity ``d`` (0 where it has none)."""
    h, w = d.shape
    for y in nb.prange(h):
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


@nb.njit(parallel=True, cache=True)
def _gaps(measured, disparity, gap, step):
    """Per pixel of a row hole: the distance to the nearer answer on its row and the disparity step
    between the answers either side (the one answer's value at a border: step 0)."""
    h, w = measured.shape
    for y in nb.prange(h):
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


@nb.njit(inline="always")
def _pixel(y, x, d, finite, measured, msl_d, msl_margin, agree, gap, step, support, texture, cost_margin, median,
           f, all_pixels):
    """The features of pixel (y, x) into ``f`` (in :data:`FEATURES`' order); returns its source (an
    index into :data:`SOURCES`, -1 = no answer, whose features are made only with ``all_pixels``).
    ``msl_d``, ``msl_margin``, ``cost_margin``: (0, 0) arrays when there are none."""
    src = -1
    if finite[y, x]:
        src = 1 if measured[y, x] else 2
    if src < 0 and not all_pixels:
        return src
    dd = d[y, x]
    margin = np.float32(0.0)
    if src == 1 and msl_d.shape[0] > 0 and np.isfinite(msl_d[y, x]) and abs(dd - msl_d[y, x]) < 0.5:
        src = 0
        margin = np.float32(1.0)
        if msl_margin.shape[0] > 0:
            margin = np.float32(0.0) if np.isnan(msl_margin[y, x]) else msl_margin[y, x]
    cost = np.float32(0.0)
    if measured[y, x] and cost_margin.shape[0] > 0:
        c = cost_margin[y, x]
        cost = min(max((np.float32(0.0) if np.isnan(c) else c) * np.float32(4), np.float32(0)), np.float32(1))
    rel = min(max(np.log((dd + np.float32(1)) / (median + np.float32(1))), np.float32(-2)), np.float32(2))
    f[0] = 1.0
    f[1] = margin
    f[2] = cost
    f[3] = agree[y, x] / np.float32(8)
    f[4] = np.log1p(gap[y, x]) if gap[y, x] != 0 else np.float32(0.0)  # 0 at every answer
    f[5] = min(step[y, x], np.float32(16)) / np.float32(16)
    f[6] = support[y, x]
    f[7] = min(texture[y, x] * np.float32(10), np.float32(1))
    f[8] = np.log1p(dd)
    f[9] = max(-rel, np.float32(0))
    f[10] = max(rel, np.float32(0))
    return src


@nb.njit(parallel=True, cache=True)
def _planes(d, finite, measured, msl_d, msl_margin, agree, gap, step, support, texture, cost_margin, median,
            feats, source):
    """Every pixel's features into ``feats`` (len(FEATURES), H, W) and its source into ``source``."""
    h, w = d.shape
    for y in nb.prange(h):
        f = np.empty(feats.shape[0], np.float32)
        for x in range(w):
            source[y, x] = _pixel(y, x, d, finite, measured, msl_d, msl_margin, agree, gap, step, support, texture,
                                  cost_margin, median, f, True)
            for k in range(f.shape[0]):
                feats[k, y, x] = f[k]


@nb.njit(parallel=True, cache=True)
def _logistic(d, finite, measured, msl_d, msl_margin, agree, gap, step, support, texture, cost_margin, median,
              weights, out):
    """Every pixel's probability into ``out``: the logistic model ``weights`` (len(SOURCES),
    len(FEATURES)) of its source on its features; 0 without an answer."""
    h, w = d.shape
    for y in nb.prange(h):
        f = np.empty(weights.shape[1], np.float32)
        for x in range(w):
            src = _pixel(y, x, d, finite, measured, msl_d, msl_margin, agree, gap, step, support, texture,
                         cost_margin, median, f, False)
            if src < 0:
                out[y, x] = 0.0
                continue
            z = np.float32(0.0)
            for k in range(f.shape[0]):
                z += weights[src, k] * f[k]
            z = min(max(z, np.float32(-30)), np.float32(30))
            out[y, x] = np.float32(1) / (np.float32(1) + np.exp(-z))


def _inputs(disparity: np.ndarray, measured: np.ndarray, msl_disparity: np.ndarray | None,
            msl_margin: np.ndarray | None, grey: np.ndarray, cost_margin: np.ndarray | None) -> tuple:
    """What the per-pixel features are made of (:func:`_pixel`'s arguments after ``y, x``, less ``f``)."""
    finite = np.isfinite(disparity)
    measured = measured & finite
    d = np.where(finite, disparity, 0).astype(np.float32)
    agree = np.zeros(d.shape, np.float32)
    _agreement(d, finite, agree)
    gap = np.zeros(d.shape, np.float32)
    step = np.zeros(d.shape, np.float32)
    _gaps(np.ascontiguousarray(measured), d, gap, step)
    support = cv2.blur(measured.astype(np.float32), (9, 9), borderType=cv2.BORDER_REFLECT)
    g = grey.astype(np.float32)
    mean = cv2.blur(g, (7, 7))
    texture = np.sqrt(np.maximum(cv2.blur(g * g, (7, 7)) - mean * mean, 0))
    median = np.float32(np.median(d[measured])) if measured.any() else np.float32(0.0)
    none = np.zeros((0, 0), np.float32)

    def given(a):
        return none if a is None else np.ascontiguousarray(a, dtype=np.float32)

    return (d, finite, measured, given(msl_disparity), given(msl_margin), agree, gap, step, support, texture,
            given(cost_margin), median)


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
    feats = np.empty((len(FEATURES),) + disparity.shape, np.float32)  # one contiguous plane per feature
    source = np.empty(disparity.shape, np.int8)
    _planes(*_inputs(disparity, measured, msl_disparity, msl_margin, grey, cost_margin), feats, source)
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

    def predict(self, method: str, disparity: np.ndarray, measured: np.ndarray, msl_disparity: np.ndarray | None,
                msl_margin: np.ndarray | None, grey: np.ndarray, cost_margin: np.ndarray | None = None) -> np.ndarray:
        """(H, W) float32 in [0, 1]: each pixel's chance of lying within 2 px of the truth, 0 without an
        answer: the logistic model of :func:`confidence_features` (same arguments), computed pixel by
        pixel without the feature planes."""
        w = np.ascontiguousarray(self.weights[self.family(method)], np.float32)
        out = np.empty(disparity.shape, np.float32)
        _logistic(*_inputs(disparity, measured, msl_disparity, msl_margin, grey, cost_margin), w, out)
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
    return (model or load_confidence_model()).predict(method, disparity, measured, msl_disparity, msl_margin, grey,
                                                      cost_margin)
