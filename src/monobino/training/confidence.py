"""Fitting the confidence's logistic weights (:mod:`monobino.stereo.confidence`) on captures with ground truth."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.atomic import atomic_write_text
from monobino.io.capture import Capture
from monobino.pipeline import DepthStream, PipelineConfig
from monobino.stereo.confidence import FAMILIES, FEATURES, SOURCES, ConfidenceModel

GOOD_PX = 2.0
"""A pixel counts as right when it lies within this many pixels of the truth."""
FIT_METHODS = {"msl+guided-sgm": "msl+guided-sgm+fill", "guided-sgm": "guided-sgm+fill", "sgbm": "sgbm+fill",
               "network": "raft-om-g-cs", "msl": "msl"}
"""The method whose answers fit each family's weights."""


def fit_logistic(x: np.ndarray, y: np.ndarray, ridge: float = 1e-3, iterations: int = 50) -> np.ndarray:
    """Logistic regression by Newton's method (iteratively reweighted least squares) with an L2 penalty.

    Args:
        x: (N, F) float features (a column of ones for the bias).
        y: (N,) bool or {0, 1} labels.
        ridge: L2 weight per sample, so the penalty does not fade with N.
        iterations: Newton steps at most.

    Returns:
        (F,) float64 weights: ``P(y) = 1 / (1 + exp(-x @ w))``.

    >>> rng = np.random.default_rng(0)
    >>> x = np.column_stack([np.ones(20000), rng.normal(size=20000)])
    >>> y = rng.random(20000) < 1 / (1 + np.exp(-(0.5 + 2.0 * x[:, 1])))
    >>> np.round(fit_logistic(x, y, ridge=0), 1).tolist()
    [0.5, 2.0]
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    n, f = x.shape
    w = np.zeros(f)
    if n == 0:
        return w
    reg = ridge * n * np.eye(f)
    reg[0, 0] = 0.0
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-np.clip(x @ w, -30, 30)))
        grad = x.T @ (p - y) + reg @ w
        hess = (x * (p * (1 - p))[:, None]).T @ x + reg + 1e-9 * np.eye(f)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-6:
            break
    return w


def confidence_samples(stream: DepthStream, gt: np.ndarray, stride: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features, source and label (within :data:`GOOD_PX` of ``gt``) of every ``stride``-th pixel with an
    answer and a ground truth, of the frame ``stream`` processed last (with ``record_features``).

    Args:
        stream: the stream.
        gt: (H, W) ground-truth disparity in the original RGB grid, pixels, NaN = unknown.
    """
    feats, source, disparity = stream.last_features
    gt = stream.rect.rectify_rgb_map(gt)
    sel = np.zeros(gt.shape, bool)
    sel[::stride, ::stride] = True
    sel &= np.isfinite(gt) & (source >= 0)
    good = np.abs(disparity[sel] - gt[sel]) <= GOOD_PX
    return feats[sel], source[sel], good


def fit_confidence(captures: Iterable[Capture], out_path: Path, config: PipelineConfig = PipelineConfig(),
                   families: tuple[str, ...] = FAMILIES, progress: bool = True) -> dict:
    """Fit every family's weights on ``captures`` (with ground truth), projector on and off, and write
    them to ``out_path`` (JSON, atomically).

    Returns:
        per family and source: the number of samples and their share within :data:`GOOD_PX`.
    """
    zero = ConfidenceModel({f: np.zeros((len(SOURCES), len(FEATURES))) for f in FAMILIES})
    data: dict = {f: [] for f in families}
    for capture in tqdm(list(captures), desc="fit confidence", unit="capture", disable=not progress):
        for projector, ir in (("on", capture.ir), ("off", capture.ir_off)):
            if ir is None:
                continue
            for fam in families:
                stream = DepthStream(capture.rig, capture.reference, FIT_METHODS[fam], config, zero)
                stream.record_features = True
                stream.process(capture.rgb, ir)
                data[fam].append(confidence_samples(stream, capture.gt.disparity))
    weights, summary = {}, {}
    for fam in FAMILIES:
        w = np.zeros((len(SOURCES), len(FEATURES)))
        if fam in data and data[fam]:
            x = np.concatenate([d[0] for d in data[fam]])
            s = np.concatenate([d[1] for d in data[fam]])
            y = np.concatenate([d[2] for d in data[fam]])
            for k, name in enumerate(SOURCES):
                sel = s == k
                w[k] = fit_logistic(x[sel], y[sel])
                summary[f"{fam}/{name}"] = {"samples": int(sel.sum()), "good": float(y[sel].mean()) if sel.any() else 0.0}
        weights[fam] = w.tolist()
    atomic_write_text(Path(out_path), json.dumps({"features": list(FEATURES), "sources": list(SOURCES),
                                                  "good_px": GOOD_PX, "fit": summary, "weights": weights}, indent=1))
    return summary
