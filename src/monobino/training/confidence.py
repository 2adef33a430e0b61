"""Fitting the confidence's logistic weights (:mod:`monobino.stereo.confidence`) on captures with ground truth."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.atomic import atomic_write_text
from monobino.io.capture import Capture
from monobino.pipeline import NETWORK_METHODS, DepthStream, PipelineConfig, is_network
from monobino.stereo.confidence import FAMILIES, FEATURES, SOURCES, ConfidenceModel, family_name

GOOD_PX = 2.0
"""A pixel counts as right when it lies within this many pixels of the truth."""
CLASSICAL_FITS = ("msl+guided-sgm+fill", "guided-sgm+fill", "sgbm+fill", "msl")
"""The methods whose answers fit the classical families' weights (a family's weights serve the
method with and without ``+fill``); every bundled network is fitted on its own answers, and the
``network`` weights (for checkpoints of yours) on all of theirs together."""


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
    return feats[:, sel].T, source[sel], good


def fit_confidence(captures: Iterable[Capture], out_path: Path, config: PipelineConfig = PipelineConfig(),
                   methods: tuple[str, ...] = CLASSICAL_FITS + NETWORK_METHODS, progress: bool = True) -> dict:
    """Fit the weights of every method in ``methods`` on ``captures`` (with ground truth), projector on
    and off, and write them to ``out_path`` (JSON, atomically). Families without a method get zero
    weights (a confidence of 0.5).

    Returns:
        per family and source: the number of samples and their share within :data:`GOOD_PX`.
    """
    zero = ConfidenceModel({f: np.zeros((len(SOURCES), len(FEATURES))) for f in FAMILIES})
    data: dict = {}
    for capture in tqdm(list(captures), desc="fit confidence", unit="capture", disable=not progress):
        for ir in (capture.ir, capture.ir_off):
            if ir is None:
                continue
            for method in methods:
                stream = DepthStream(capture.rig, capture.reference, method, config, zero)
                stream.record_features = True
                stream.process(capture.rgb, ir)
                sample = confidence_samples(stream, capture.gt.disparity)
                data.setdefault(family_name(method), []).append(sample)
                if is_network(method):
                    data.setdefault("network", []).append(sample)
    weights, summary = {}, {}
    for fam in dict.fromkeys(FAMILIES + tuple(data)):
        w = np.zeros((len(SOURCES), len(FEATURES)))
        if data.get(fam):
            x = np.concatenate([d[0] for d in data[fam]])
            s = np.concatenate([d[1] for d in data[fam]])
            y = np.concatenate([d[2] for d in data[fam]])
            for k, name in enumerate(SOURCES):
                sel = s == k
                if sel.any():
                    w[k] = fit_logistic(x[sel], y[sel])
                    summary[f"{fam}/{name}"] = {"samples": int(sel.sum()), "good": float(y[sel].mean())}
        weights[fam] = w.tolist()
    atomic_write_text(Path(out_path), json.dumps({"features": list(FEATURES), "sources": list(SOURCES),
                                                  "good_px": GOOD_PX, "fit": summary, "weights": weights}, indent=1))
    return summary
