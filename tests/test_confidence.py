"""The confidence of the final depth: it ranks pixels by their error, depth.png keeps the trusted ones,
and its weights are data that are checked, not code."""

import json

import numpy as np
import pytest

from monobino.errors import MonobinoError
from monobino.evaluation.metrics import confidence_histogram, sparsification, trusted_scores
from monobino.pipeline import PipelineConfig, run_pipeline
from monobino.stereo.confidence import FEATURES, MODEL_PATH, SOURCES, confidence_features, load_confidence_model


@pytest.mark.parametrize("method", ["msl+guided-sgm+fill", "sgbm+fill", "raft-om-g-cs"])
def test_the_confidence_ranks_pixels_better_than_measured_or_filled(tiny_capture, method):
    gt = tiny_capture.gt.disparity
    for projector in ("on", "off"):
        res = run_pipeline(tiny_capture, method, projector=projector)
        assert res.confidence.dtype == np.float32 and 0 <= res.confidence.min() and res.confidence.max() <= 1
        assert not res.confidence[~np.isfinite(res.depth_m)].any()  # no answer, no confidence
        curve = sparsification(confidence_histogram(res.disparity, gt, res.confidence))
        base = sparsification(confidence_histogram(res.disparity, gt, res.measured.astype(np.float32)))
        # Dropping the least confident pixels removes errors: the most confident tenth is far better
        # than all of them, and the ranking beats "measured = 1, filled = 0".
        assert curve.bad[0] < 0.5 * curve.bad[-1], (projector, curve.bad)
        assert curve.ause < base.ause, (projector, curve.ause, base.ause)


def test_trusted_depth_is_the_confident_part_of_the_dense_depth(tiny_capture):
    res = run_pipeline(tiny_capture)
    t = PipelineConfig().min_confidence
    trusted = res.trusted_depth_m(t)
    kept = np.isfinite(trusted)
    assert kept.any() and (res.confidence[kept] >= t).all()
    np.testing.assert_array_equal(trusted[kept], res.depth_m[kept])
    # On the trusted pixels the error is a fraction of the dense answer's.
    hist = confidence_histogram(res.disparity, tiny_capture.gt.disparity, res.confidence)
    density, bad = trusted_scores(hist, t)
    assert density > 30 and bad < 0.5 * trusted_scores(hist, 0)[1]
    assert trusted_scores(hist, 0)[0] == pytest.approx(100.0)


def test_features_follow_the_fill():
    d = np.array([[np.nan, 5, np.nan, np.nan, 9, 9, 9]], np.float32)
    measured = np.isfinite(d)
    filled = np.array([[5, 5, 5, 5, 9, 9, 9]], np.float32)
    feats, source = confidence_features(filled, measured, None, None, np.zeros((1, 7), np.float32))
    assert source.tolist() == [[2, 1, 2, 2, 1, 1, 1]]
    gap, step = feats[FEATURES.index("log_gap")], feats[FEATURES.index("gap_step")]
    np.testing.assert_allclose(np.expm1(gap), [[1, 0, 1, 1, 0, 0, 0]], atol=1e-6)
    np.testing.assert_allclose(step * 16, [[0, 0, 4, 4, 0, 0, 0]], atol=1e-6)  # 9 - 5 across the hole


def _model(tmp_path, **change):
    data = json.loads(MODEL_PATH.read_text())
    data.update(change)
    path = tmp_path / "conf.json"
    path.write_text(json.dumps(data))
    return path


def test_a_broken_confidence_model_is_refused(tmp_path):
    zeros = [[0.0] * len(FEATURES)] * len(SOURCES)
    good = _model(tmp_path)
    assert load_confidence_model(good).weights.keys() == load_confidence_model().weights.keys()
    bundled = json.loads(MODEL_PATH.read_text())["weights"]
    for change in ({"features": ["bias"]}, {"weights": {"msl": zeros}}, {"weights": {**bundled, "../x": zeros}},
                   {"weights": {f: [[float("nan")] * len(FEATURES)] * len(SOURCES) for f in load_confidence_model().weights}}):
        bad = _model(tmp_path, **change)
        load_confidence_model.cache_clear()
        with pytest.raises(MonobinoError, match="not a confidence model"):
            load_confidence_model(bad)
    (tmp_path / "junk.json").write_bytes(b"\x80not json")
    with pytest.raises(MonobinoError, match="junk.json"):
        load_confidence_model(tmp_path / "junk.json")


def test_fitting_recovers_a_useful_confidence(tmp_path, tiny_rig, tiny_capture):
    from monobino.simulate import SceneConfig, SimConfig, simulate_capture
    from monobino.stereo.confidence import FAMILIES
    from monobino.training.confidence import fit_confidence

    # Fitted on two other rooms, scored on tiny_capture (seed 3): out of sample.
    rooms = [simulate_capture(tiny_rig, seed, SimConfig(scene=SceneConfig(textured_fraction=0.5))) for seed in (11, 12)]
    out = tmp_path / "fit.json"
    summary = fit_confidence(rooms, out, methods=("sgbm+fill",), progress=False)
    assert summary["sgbm/matched"]["samples"] > 100
    model = load_confidence_model(out)
    assert set(model.weights) == set(FAMILIES) and model.family("sgbm") == "sgbm"
    assert not np.any(model.weights["network"])  # no network fitted: zero weights, a confidence of 0.5
    from monobino.pipeline import DepthStream

    stream = DepthStream(tiny_capture.rig, tiny_capture.reference, "sgbm+fill", confidence_model=model)
    res = stream.process(tiny_capture.rgb, tiny_capture.ir)
    curve = sparsification(confidence_histogram(res.disparity, tiny_capture.gt.disparity, res.confidence))
    base = sparsification(confidence_histogram(res.disparity, tiny_capture.gt.disparity, res.measured.astype(np.float32)))
    assert curve.bad[0] < 0.5 * curve.bad[-1] and curve.ause < base.ause, (curve.bad, curve.ause, base.ause)


def test_evaluate_reports_the_trusted_depth_and_auses_and_demo_summarises_them(tmp_path, tiny_capture_dir):
    import html
    import shutil

    from monobino.cli import main
    from monobino.demo import demo_summary
    from monobino.io.report import fmt

    root = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, root / tiny_capture_dir.name)
    methods = ("msl+guided-sgm+fill", "sgbm+fill", "msl")
    assert main(["evaluate", str(root), "--out", str(tmp_path / "ev"), "--methods", *methods]) == 0
    results = json.loads((tmp_path / "ev" / "results.json").read_text())
    trust = results["trust"]
    assert results["min_confidence"] == PipelineConfig().min_confidence
    for m in methods:
        for c in ("on", "off"):
            r = trust[m][c]
            assert set(r) >= {"trusted_density", "trusted_bad_2", "ause", "ause_baseline", "curve", "depth", "depth_dense"}
            assert len(r["curve"]["bad"]) == len(r["curve"]["steps"]) == 19
            assert r["depth_dense"]["density"] >= r["depth"]["density"] - 1e-9
    page = html.unescape((tmp_path / "ev" / "report.html").read_text())
    r = trust["msl+guided-sgm+fill"]["on"]
    assert "Trusted depth and confidence" in page and f">{fmt(r['ause'], True)}<" in page
    assert f">{fmt(r['trusted_density'], True)}<" in page and "error against range" in page
    md = (tmp_path / "ev" / "results.md").read_text()
    assert "AUSE" in md and "In depth units" in md
    text = demo_summary(results, methods)
    lines = text.splitlines()
    assert lines[0].split()[:3] == ["method", "Bad2", "on"]
    assert any(line.startswith("msl+guided-sgm+fill (default)") for line in lines)
    assert f"trusted depth on {fmt(r['trusted_density'], True)}%" in text and "legend:" in text
    best = min(("msl+guided-sgm+fill", "sgbm+fill"), key=lambda m: results["metrics"]["all"][m]["on"]["bad_2"])
    assert f"best on this scene (Bad2 of every answer, projector on): {best}" in text


@pytest.mark.parametrize("realism", ["ideal", "typical", "poor"])
def test_no_output_holds_a_depth_outside_the_search_range(tmp_path, tiny_rig_file, realism):
    from monobino.cli import main
    from monobino.io.images import read_depth_png
    from monobino.io.pointcloud import read_ply
    from monobino.reproject import rig_disparity_range
    from monobino.rig import load_rig, rectification

    sim = tmp_path / "sim"
    assert main(["simulate", "--out", str(sim), "--scenes", "1", "--seed", "11", "--rig", str(tiny_rig_file),
                 "--realism", realism]) == 0
    for projector in ("on", "off"):
        out = tmp_path / f"out_{projector}"
        assert main(["run", str(sim / "scene_00011"), "--out", str(out), "--projector", projector,
                     "--pipeline.min-confidence", "0"]) == 0  # every answer: the widest depth.png
        rect = rectification(load_rig(out / "rig.yaml"))
        fb = rect.baseline_m * rect.focal_px
        lo, hi = fb / rig_disparity_range(rect), fb
        for name in ("depth.png", "depth_dense.png"):
            z = read_depth_png(out / name)
            assert np.isfinite(z).mean() > 0.5, name
            assert np.nanmin(z) >= lo - 5e-4 and np.nanmax(z) <= hi + 5e-4, (name, np.nanmin(z), np.nanmax(z))
        pts, _ = read_ply(out / "cloud.ply")
        assert len(pts) == np.isfinite(read_depth_png(out / "depth.png")).sum()
        assert pts[:, 2].min() >= lo - 5e-4 and pts[:, 2].max() <= hi + 5e-4
