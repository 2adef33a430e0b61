import numpy as np
import pytest

from monobino.evaluation import MetricSums, disparity_metrics


def test_hand_made_case_counts_missing():
    gt = np.array([[10.0, 10.0, 10.0, 10.0, np.inf]])
    pred = np.array([[10.3, 10.8, 13.0, np.nan, 5.0]])
    m = disparity_metrics(pred, gt)
    assert m.n_pixels == 4
    assert m.epe == pytest.approx((0.3 + 0.8 + 3.0 + 10.0) / 4)
    assert m.bad_0_5 == pytest.approx(75.0)
    assert m.bad_1 == pytest.approx(50.0)
    assert m.bad_2 == pytest.approx(50.0)
    assert m.density == pytest.approx(75.0)


def test_skip_mode_scores_reported_pixels_only():
    gt = np.array([[10.0, 10.0, 10.0, 10.0]])
    pred = np.array([[10.3, np.nan, 13.0, np.nan]])
    m = disparity_metrics(pred, gt, missing="skip")
    assert m.epe == pytest.approx(1.65) and m.bad_2 == pytest.approx(50.0) and m.density == pytest.approx(50.0)


def test_mask_and_pooling_over_pixels():
    gt = np.full((2, 2), 5.0)
    a = np.array([[5.0, 5.0], [5.0, 9.0]])
    s = MetricSums()
    s.add(a, gt)
    s.add(np.full((1, 1), 5.0), np.full((1, 1), 5.0))
    assert s.result().bad_2 == pytest.approx(20.0)  # 1 of 5 pixels, not the mean of 25% and 0%
    masked = disparity_metrics(a, gt, mask=np.array([[True, True], [True, False]]))
    assert masked.bad_2 == 0.0 and masked.n_pixels == 3


def test_depth_metrics_of_a_known_scale_error():
    from monobino.evaluation.metrics import depth_metrics

    rng = np.random.default_rng(0)
    gt = rng.uniform(0.5, 4.0, (40, 50))
    gt[0, :10] = np.nan  # unknown
    pred = gt * 1.03
    pred[1, :5] = np.nan  # no prediction
    m = depth_metrics(pred, gt)
    ok = np.isfinite(pred) & np.isfinite(gt)
    assert m.abs_rel == pytest.approx(0.03) and m.delta_1_25 == 100.0
    assert m.off_2pct == 100.0 and m.off_5pct == 0.0 and m.off_10pct == 0.0
    assert m.mae_mm == pytest.approx(30 * gt[ok].mean()) and m.rmse_mm == pytest.approx(30 * np.sqrt((gt[ok] ** 2).mean()))
    assert m.n_pixels == ok.sum() and m.density == pytest.approx(100 * ok.sum() / np.isfinite(gt).sum())
