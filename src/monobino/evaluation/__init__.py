"""Metrics over valid ground truth, and the paper's Table-2 evaluation of every method."""

from monobino.evaluation.metrics import DisparityMetrics, MetricSums, disparity_metrics

__all__ = ["DisparityMetrics", "MetricSums", "disparity_metrics"]
