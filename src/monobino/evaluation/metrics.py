"""Disparity metrics: EPE, Bad0.5 / 1 / 2, density, pooled over pixels.

Convention for missing predictions (NaN where the ground truth is known): in ``"count"`` mode
(dense methods) a missing pixel counts as a prediction of 0 px, "no depth": it is bad at every
threshold and adds its full ground-truth disparity to the EPE. In ``"skip"`` mode (a sparse
sensor such as structured light, judged on the pixels it reports) missing pixels are left out and
``density`` says how many were reported.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

THRESHOLDS = (0.5, 1.0, 2.0)


@dataclass(frozen=True)
class DisparityMetrics:
    """Metrics pooled over pixels. ``bad_*`` and ``density`` are percentages; ``epe`` in pixels."""

    epe: float
    bad_0_5: float
    bad_1: float
    bad_2: float
    density: float
    n_pixels: int

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class MetricSums:
    """Running sums, so metrics pool over pixels of many images (not a mean of per-image means)."""

    abs_err: float = 0.0
    n_bad: tuple[int, int, int] = (0, 0, 0)
    n_scored: int = 0
    n_gt: int = 0
    n_pred: int = 0

    def add(self, pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None, missing: str = "count") -> None:
        """Accumulate one image.

        Args:
            pred: (H, W) float disparity, pixels, NaN = none.
            gt: (H, W) float disparity, pixels, NaN or inf = unknown.
            mask: (H, W) bool, restrict to these pixels.
            missing: ``"count"`` or ``"skip"`` (module docstring).
        """
        if missing not in ("count", "skip"):
            raise ValueError(f"missing: 'count' or 'skip', got {missing!r}")
        if pred.shape != gt.shape:
            raise ValueError(f"pred {pred.shape} and gt {gt.shape} differ in shape")
        has_gt = np.isfinite(gt)
        if mask is not None:
            has_gt &= mask
        g = gt[has_gt]
        p = pred[has_gt]
        has_p = np.isfinite(p)
        if missing == "skip":
            err = np.abs(p[has_p] - g[has_p])
            scored = int(has_p.sum())
        else:
            err = np.abs(np.where(has_p, p, 0.0) - g)
            scored = len(g)
        self.abs_err += float(err.sum())
        self.n_bad = tuple(b + int((err > t).sum()) for b, t in zip(self.n_bad, THRESHOLDS))
        self.n_scored += scored
        self.n_gt += len(g)
        self.n_pred += int(has_p.sum())

    def to_dict(self) -> dict:
        """Plain JSON-ready sums."""
        return {"abs_err": self.abs_err, "n_bad": list(self.n_bad), "n_scored": self.n_scored,
                "n_gt": self.n_gt, "n_pred": self.n_pred}

    def merge(self, sums: dict) -> None:
        """Add sums written by :meth:`to_dict` (e.g. of another capture)."""
        self.abs_err += sums["abs_err"]
        self.n_bad = tuple(a + b for a, b in zip(self.n_bad, sums["n_bad"]))
        self.n_scored += sums["n_scored"]
        self.n_gt += sums["n_gt"]
        self.n_pred += sums["n_pred"]

    def result(self) -> DisparityMetrics:
        n = max(self.n_scored, 1)
        return DisparityMetrics(
            epe=self.abs_err / n if self.n_scored else float("nan"),
            bad_0_5=100.0 * self.n_bad[0] / n if self.n_scored else float("nan"),
            bad_1=100.0 * self.n_bad[1] / n if self.n_scored else float("nan"),
            bad_2=100.0 * self.n_bad[2] / n if self.n_scored else float("nan"),
            density=100.0 * self.n_pred / max(self.n_gt, 1),
            n_pixels=self.n_scored,
        )


def disparity_metrics(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray | None = None,
                      missing: str = "count") -> DisparityMetrics:
    """Metrics of one disparity map against ground truth (see the module docstring for ``missing``).

    >>> gt = np.array([[10.0, 10.0, 10.0, np.nan]])
    >>> m = disparity_metrics(np.array([[10.2, 11.5, np.nan, 3.0]]), gt)
    >>> round(m.epe, 3), round(m.bad_1, 1), round(m.density, 1)
    (3.9, 66.7, 66.7)
    """
    s = MetricSums()
    s.add(pred, gt, mask, missing)
    return s.result()


@dataclass(frozen=True)
class DepthMetrics:
    """Depth-unit metrics over pixels where both the prediction and the ground truth have a depth.

    ``abs_rel``: mean |Z - Z_gt| / Z_gt; ``mae_mm``, ``rmse_mm``: millimetres; ``delta_1_25``: % of
    pixels with max(Z / Z_gt, Z_gt / Z) < 1.25; ``off_2pct`` / ``off_5pct`` / ``off_10pct``: % off by
    more than 2 / 5 / 10 % of the true depth; ``density``: % of the ground-truth pixels that have a depth.
    """

    abs_rel: float
    mae_mm: float
    rmse_mm: float
    delta_1_25: float
    off_2pct: float
    off_5pct: float
    off_10pct: float
    density: float
    n_pixels: int

    def as_dict(self) -> dict:
        return asdict(self)


def depth_metrics(pred_m: np.ndarray, gt_m: np.ndarray) -> DepthMetrics:
    """Depth-unit metrics of a z-depth map against ground truth (pixels without a prediction are left
    out and counted by ``density``).

    Args:
        pred_m: (H, W) float, metres, NaN or <= 0 = none.
        gt_m: (H, W) float, metres, NaN, inf or <= 0 = unknown.

    >>> m = depth_metrics(np.array([[1.0, 2.2, np.nan]]), np.array([[1.0, 2.0, 3.0]]))
    >>> round(m.abs_rel, 3), round(m.mae_mm, 1), round(m.off_5pct, 1), round(m.density, 1)
    (0.05, 100.0, 50.0, 66.7)
    """
    s = DepthSums()
    s.add(pred_m, gt_m)
    return s.result()


@dataclass
class DepthSums:
    """Running sums of :class:`DepthMetrics`, so they pool over pixels of many images."""

    abs_rel: float = 0.0
    abs_err_m: float = 0.0
    sq_err_m2: float = 0.0
    n_delta: int = 0
    n_off: tuple[int, int, int] = (0, 0, 0)
    n: int = 0
    n_gt: int = 0

    def add(self, pred_m: np.ndarray, gt_m: np.ndarray, mask: np.ndarray | None = None) -> None:
        """Accumulate one image (arguments as :func:`depth_metrics`; ``mask``: only these pixels)."""
        if pred_m.shape != gt_m.shape:
            raise ValueError(f"pred {pred_m.shape} and gt {gt_m.shape} differ in shape")
        has_gt = np.isfinite(gt_m) & (gt_m > 0)
        if mask is not None:
            has_gt &= mask
        ok = has_gt & np.isfinite(pred_m) & (pred_m > 0)
        p, g = pred_m[ok].astype(np.float64), gt_m[ok].astype(np.float64)
        rel = np.abs(p - g) / g
        self.abs_rel += float(rel.sum())
        self.abs_err_m += float(np.abs(p - g).sum())
        self.sq_err_m2 += float(((p - g) ** 2).sum())
        self.n_delta += int((np.maximum(p / g, g / p) < 1.25).sum()) if len(p) else 0
        self.n_off = tuple(a + int((rel > t).sum()) for a, t in zip(self.n_off, (0.02, 0.05, 0.10)))
        self.n += int(ok.sum())
        self.n_gt += int(has_gt.sum())

    def to_dict(self) -> dict:
        """Plain JSON-ready sums."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def merge(self, sums: dict) -> None:
        """Add sums written by :meth:`to_dict`."""
        for k, v in sums.items():
            cur = getattr(self, k)
            setattr(self, k, tuple(a + b for a, b in zip(cur, v)) if isinstance(cur, tuple) else cur + v)

    def result(self) -> DepthMetrics:
        if self.n == 0:
            nan = float("nan")
            return DepthMetrics(nan, nan, nan, nan, nan, nan, nan, 0.0, 0)
        n = self.n
        return DepthMetrics(
            abs_rel=self.abs_rel / n, mae_mm=1000 * self.abs_err_m / n, rmse_mm=1000 * float(np.sqrt(self.sq_err_m2 / n)),
            delta_1_25=100 * self.n_delta / n, off_2pct=100 * self.n_off[0] / n, off_5pct=100 * self.n_off[1] / n,
            off_10pct=100 * self.n_off[2] / n, density=100 * n / max(self.n_gt, 1), n_pixels=n)

CONFIDENCE_LEVELS = 256
"""Confidences are pooled in 256 levels, those of ``confidence.png`` (level = round(255 × confidence))."""
SPARSIFICATION_STEPS = tuple(k / 100 for k in range(10, 101, 5))
"""The shares of the most confident pixels a sparsification curve is measured at (10 … 100%)."""


def confidence_histogram(pred: np.ndarray, gt: np.ndarray, confidence: np.ndarray,
                         threshold: float = 2.0) -> np.ndarray:
    """Good and bad pixels per confidence level: what sparsification curves and trusted-pixel scores
    pool over images.

    Args:
        pred: (H, W) float disparity, pixels, NaN = none (a bad pixel at confidence 0).
        gt: (H, W) float disparity, pixels, NaN or inf = unknown (left out).
        confidence: (H, W) float in [0, 1].
        threshold: a pixel off by more than this, pixels, is bad.

    Returns:
        (CONFIDENCE_LEVELS, 2) int64: per level, the good and the bad ground-truth pixels.
    """
    g = np.isfinite(gt)
    err = np.abs(pred[g] - gt[g])
    bad = ~(err <= threshold)
    conf = np.where(np.isfinite(pred[g]), np.nan_to_num(confidence[g], nan=0.0), 0.0)
    level = np.clip(np.rint(conf * (CONFIDENCE_LEVELS - 1)), 0, CONFIDENCE_LEVELS - 1).astype(np.int64)
    hist = np.zeros((CONFIDENCE_LEVELS, 2), np.int64)
    np.add.at(hist, (level, bad.astype(np.int64)), 1)
    return hist


@dataclass(frozen=True)
class Sparsification:
    """A sparsification curve: ``bad[i]`` is the % of bad pixels among the ``steps[i]`` most confident
    ones (pixels of one confidence level taken pro rata), ``oracle[i]`` the same with the pixels
    ranked by their true error; ``ause``: the mean gap between the two, percentage points (0 = the
    confidence ranks pixels as well as their errors)."""

    steps: tuple[float, ...]
    bad: tuple[float, ...]
    oracle: tuple[float, ...]
    ause: float

    def as_dict(self) -> dict:
        return asdict(self)


def sparsification(hist: np.ndarray, steps: tuple[float, ...] = SPARSIFICATION_STEPS) -> Sparsification:
    """The sparsification curve of a :func:`confidence_histogram`.

    >>> hist = np.zeros((256, 2), int); hist[255] = (90, 0); hist[0] = (0, 10)   # the 10 bad pixels least confident
    >>> s = sparsification(hist, (0.5, 1.0)); s.bad, s.oracle, s.ause
    ((0.0, 10.0), (0.0, 10.0), 0.0)
    """
    hist = np.asarray(hist, np.float64)[::-1]  # most confident first
    n = hist.sum()
    if n == 0:
        nan = float("nan")
        return Sparsification(tuple(steps), (nan,) * len(steps), (nan,) * len(steps), nan)
    count = hist.sum(1)
    cum_n = np.concatenate([[0.0], np.cumsum(count)])
    cum_bad = np.concatenate([[0.0], np.cumsum(hist[:, 1])])
    n_good = hist[:, 0].sum()
    bad, oracle = [], []
    for k in steps:
        m = k * n
        i = int(np.searchsorted(cum_n, m, side="left")) - 1  # the level where the first m pixels end
        i = min(max(i, 0), len(count) - 1)
        part = (m - cum_n[i]) / count[i] if count[i] else 0.0
        bad.append(100 * (cum_bad[i] + part * hist[i, 1]) / m)
        oracle.append(100 * max(m - n_good, 0.0) / m)
    ause = float(np.mean(np.subtract(bad, oracle)))
    return Sparsification(tuple(steps), tuple(float(b) for b in bad), tuple(float(o) for o in oracle), ause)


def trusted_scores(hist: np.ndarray, min_confidence: float) -> tuple[float, float]:
    """(density %, bad %) of the pixels with a confidence level of at least ``min_confidence``
    (as ``depth.png`` keeps them), from a :func:`confidence_histogram`."""
    hist = np.asarray(hist, np.float64)
    first = int(np.ceil(min_confidence * (CONFIDENCE_LEVELS - 1) - 1e-9))
    kept = hist[first:]
    n = hist.sum()
    k = kept.sum()
    return (100 * k / n if n else float("nan"), 100 * kept[:, 1].sum() / k if k else float("nan"))
