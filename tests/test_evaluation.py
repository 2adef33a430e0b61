"""The evaluation driver: per-sample sums cached by their inputs, a bad sample reported and skipped."""

from __future__ import annotations

import json
import shutil

import pytest

from monobino.cli import main
from monobino.datasets import open_dataset
from monobino.errors import MonobinoError
from monobino.evaluation.evaluate import EvaluationConfig, evaluate_capture, evaluate_folder
from monobino.evaluation.stereo_pairs import evaluate_dataset
from monobino.evaluation.tables import pool_sums
from monobino.io.capture import read_capture
from monobino.io.images import read_pfm, write_pfm

CONFIG = EvaluationConfig(methods=("sgbm", "msl"), error_maps=False)


def _results(out) -> dict:
    return json.loads((out / "results.json").read_text())


def _shift_gt(path, px: float) -> None:
    # Another valid GT of the same size: the file's length does not change, only its content and mtime.
    write_pfm(path, read_pfm(path) + px)


def _evaluate(root, out) -> int:
    return main(["evaluate", str(root), "--out", str(out), "--methods", "sgbm", "msl", "--no-error-maps"])


def test_a_changed_input_is_recomputed_not_answered_from_the_cache(tmp_path, tiny_capture_dir, capsys):
    root = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, root / "scene")
    gt = root / "scene" / "gt" / "disparity.pfm"
    out = tmp_path / "ev"
    assert _evaluate(root, out) == 0
    before = _results(out)["metrics"]
    size = gt.stat().st_size
    _shift_gt(gt, 3.0)
    assert gt.stat().st_size == size
    assert _evaluate(root, out) == 0
    after = _results(out)["metrics"]
    assert after["all"]["msl"]["on"]["epe"] > before["all"]["msl"]["on"]["epe"] + 2
    # What a fresh evaluation of the changed capture gives.
    assert _evaluate(root, tmp_path / "fresh") == 0
    assert after == _results(tmp_path / "fresh")["metrics"]
    # A truncated GT: reported and listed as failed, not answered from the cache; the command fails.
    gt.write_bytes(gt.read_bytes()[:size // 2])
    capsys.readouterr()
    assert _evaluate(root, out) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.startswith("monobino: ")]
    assert err[0].startswith("monobino: skipping scene: ") and "truncated PFM data" in err[0]
    assert err[-1].startswith("monobino: error: ") and "no capture could be evaluated" in err[-1]
    result = _results(out)
    assert result["captures"] == [] and result["metrics"] == {}
    assert [f["name"] for f in result["failed"]] == ["scene"] and "truncated PFM data" in result["failed"][0]["error"]


def test_a_bad_capture_is_skipped_and_the_rest_evaluated(tmp_path, tiny_capture_dir, capsys):
    root = tmp_path / "caps"
    for name in ("a_good", "b_bad"):
        shutil.copytree(tiny_capture_dir, root / name)
    ir = root / "b_bad" / "ir.png"
    ir.write_bytes(ir.read_bytes()[:500])
    out = tmp_path / "ev"
    evaluate_folder(root, out, CONFIG, progress=False)
    assert capsys.readouterr().err.splitlines() == [
        f"monobino: skipping b_bad: {ir}: truncated PNG (no end marker)"]
    result = _results(out)
    assert result["captures"] == ["a_good"]
    assert result["failed"] == [{"name": "b_bad", "error": f"{ir}: truncated PNG (no end marker)"}]
    good = evaluate_capture(read_capture(root / "a_good"), CONFIG)
    assert result["metrics"] == json.loads(json.dumps(pool_sums([good])))
    assert "1 of 2 captures failed" in (out / "results.md").read_text()
    # Nothing is cached for the failure: once fixed, it is computed; the good one comes from the cache.
    assert not (out / "per_capture" / "b_bad.json").exists()
    stamp = (out / "per_capture" / "a_good.json").stat().st_mtime_ns
    shutil.copy2(tiny_capture_dir / "ir.png", ir)
    evaluate_folder(root, out, CONFIG, progress=False)
    result = _results(out)
    assert result["captures"] == ["a_good", "b_bad"] and result["failed"] == []
    assert (out / "per_capture" / "a_good.json").stat().st_mtime_ns == stamp
    assert "failed" not in (out / "results.md").read_text()


def test_a_dataset_sample_is_keyed_by_its_files_and_a_broken_one_skipped(tmp_path, tiny_middlebury2014, capsys):
    root = tmp_path / "mb"
    shutil.copytree(tiny_middlebury2014, root)
    config = EvaluationConfig(methods=("sgbm",), error_maps=False)
    out = tmp_path / "ev"
    evaluate_dataset(open_dataset(f"middlebury2014:{root}"), out, config, progress=False)
    before = _results(out)["metrics"]
    _shift_gt(root / "trainingQ" / "Art" / "disp0.pfm", 3.0)
    evaluate_dataset(open_dataset(f"middlebury2014:{root}"), out, config, progress=False)
    assert _results(out)["metrics"]["all"]["sgbm"]["on"]["epe"] != before["all"]["sgbm"]["on"]["epe"]
    (root / "trainingH" / "Art" / "calib.txt").write_text("baseline=100\n")
    capsys.readouterr()
    evaluate_dataset(open_dataset(f"middlebury2014:{root}"), out, config, progress=False)
    assert capsys.readouterr().err.splitlines() == [
        f"monobino: skipping trainingH/Art/im0: {root / 'trainingH/Art/calib.txt'}: missing field 'cam0'"]
    result = _results(out)
    assert result["samples"] == ["trainingQ/Art/im0"] and [f["name"] for f in result["failed"]] == ["trainingH/Art/im0"]
    (root / "trainingQ" / "Art" / "im1.png").write_bytes(b"not a png")
    with pytest.raises(MonobinoError, match="no sample could be evaluated"):
        evaluate_dataset(open_dataset(f"middlebury2014:{root}"), out, config, progress=False)
    assert len(_results(out)["failed"]) == 2


def test_a_checkpoint_is_named_by_its_path_never_as_a_built_in_method(tmp_path, tiny_capture_dir):
    from monobino.stereo.confidence import load_confidence_model
    from monobino.stereo.networks import RAFT_PRESETS, build_model, save_model

    ckpt = tmp_path / "sgbm.pt"  # a network of the user's, named like a built-in method
    save_model(ckpt, build_model(RAFT_PRESETS["tiny"]), {"guided": False})
    model = load_confidence_model()
    assert model.family(str(ckpt)) == "network" and model.family("sgbm+fill") == "sgbm"
    assert model.family("raft-om-g-cs") == "raft-om-g-cs"
    out = tmp_path / "ev"
    assert main(["evaluate", str(tiny_capture_dir.parent), "--out", str(out), "--methods", "sgbm", str(ckpt)]) == 0
    rows = json.loads((out / "results.json").read_text())["metrics"]["all"]
    assert set(rows) == {"sgbm", str(ckpt)} and rows["sgbm"] != rows[str(ckpt)]
    assert sorted(p.name for p in (out / "error_maps").iterdir() if "sgbm.pt" in p.name)  # a flat file name
