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
    if pred_m.shape != gt_m.shape:
        raise ValueError(f"pred {pred_m.shape} and gt {gt_m.shape} differ in shape")
    has_gt = np.isfinite(gt_m) & (gt_m > 0)
    ok = has_gt & np.isfinite(pred_m) & (pred_m > 0)
    p, g = pred_m[ok].astype(np.float64), gt_m[ok].astype(np.float64)
    n = int(ok.sum())
    if n == 0:
        nan = float("nan")
        return DepthMetrics(nan, nan, nan, nan, nan, nan, nan, 0.0, 0)
    rel = np.abs(p - g) / g
    ratio = np.maximum(p / g, g / p)
    return DepthMetrics(
        abs_rel=float(rel.mean()), mae_mm=float(1000 * np.abs(p - g).mean()),
        rmse_mm=float(1000 * np.sqrt(((p - g) ** 2).mean())), delta_1_25=float(100 * (ratio < 1.25).mean()),
        off_2pct=float(100 * (rel > 0.02).mean()), off_5pct=float(100 * (rel > 0.05).mean()),
        off_10pct=float(100 * (rel > 0.10).mean()), density=float(100 * n / max(int(has_gt.sum()), 1)), n_pixels=n)
