import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from monobino.atomic import MARKER
from monobino.cli import main
from monobino.io.images import read_depth_png, read_pfm
from monobino.evaluation.metrics import disparity_metrics
from monobino.io.pointcloud import read_ply
from monobino.stereo.networks import RAFT_PRESETS, build_model, save_model


def test_rig_command(capsys, tiny_rig_file, tmp_path):
    assert main(["rig", "--template"]) == 0
    template = capsys.readouterr().out
    assert "reference_distance_m: 0.80" in template
    (tmp_path / "rig.yaml").write_text(template)  # the template is a rig file as it stands
    assert main(["rig", "--check", str(tmp_path / "rig.yaml")]) == 0
    assert "ok: " in capsys.readouterr().out
    for args in ([], ["--template", "--preset", "full"]):  # one action, named
        assert main(["rig", *args]) == 2
        assert "give one of --template, --preset or --check" in capsys.readouterr().err
    assert main(["rig", "--check", str(tiny_rig_file)]) == 0
    assert "ok: 320x240" in capsys.readouterr().out
    assert main(["rig", "--preset", "full"]) == 0
    assert "1280" in capsys.readouterr().out


def test_simulate_is_resumable(tmp_path, tiny_rig_file, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--out", str(out), "--scenes", "2", "--seed", "5", "--rig", str(tiny_rig_file)]) == 0
    first = (out / "scene_00005" / "ir.png").stat().st_mtime_ns
    assert main(["simulate", "--out", str(out), "--scenes", "3", "--seed", "5", "--rig", str(tiny_rig_file)]) == 0
    assert (out / "scene_00005" / "ir.png").stat().st_mtime_ns == first
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "scene_00005", "scene_00006", "scene_00007"]


@pytest.mark.parametrize("method", ["sgbm", "msl", "guided-sgm"])
def test_run_writes_aligned_outputs(tmp_path, tiny_capture_dir, tiny_capture, method):
    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", method]) == 0
    disp = read_pfm(out / "disparity.pfm")
    depth = read_depth_png(out / "depth.png")
    assert disp.shape == depth.shape == tiny_capture.rgb.shape[:2]
    ok = np.isfinite(disp) & np.isfinite(depth)
    rig = tiny_capture.rig
    np.testing.assert_allclose(depth[ok], rig.stereo_baseline_m * rig.rgb.fx / disp[ok], rtol=0.01, atol=0.002)
    # Metric depth against the simulator's: what depth.png keeps is within 5% of the true depth.
    gt = tiny_capture.gt.depth_m
    kept = np.isfinite(depth) & np.isfinite(gt)
    assert kept.mean() > 0.5 and np.mean(np.abs(depth[kept] - gt[kept]) <= 0.05 * gt[kept]) > 0.95
    pts, cols = read_ply(out / "cloud.ply")
    assert len(pts) == np.isfinite(depth).sum() and cols is not None
    for name in ("msl_depth.png", "disparity_preview.png", "depth_preview.png", "error.png"):
        assert (out / name).exists()
    # Outputs get the permissions a plain mkdir / open would give them (the umask's, not mkdtemp's 0700).
    mask = os.umask(0)
    os.umask(mask)
    assert (out.stat().st_mode & 0o777) == 0o777 & ~mask and ((out / "depth.png").stat().st_mode & 0o777) == 0o666 & ~mask


@pytest.mark.slow
def test_evaluate_writes_table_and_reuses_its_cache(tmp_path, tiny_capture_dir, capsys):
    root = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, root / tiny_capture_dir.name)
    # ``captures:PATH`` names the same folder as PATH.
    assert main(["evaluate", f"captures:{root}", "--out", str(tmp_path / "ev")]) == 0
    md = (tmp_path / "ev" / "results.md").read_text()
    for m in ("sgbm", "sgbm+fill", "msl", "guided-sgm", "guided-sgm+fill", "msl+guided-sgm+fill", "raft-om-g-cs",
              "raft-om-g", "raft-o"):
        assert f"| {m} |" in md
    assert "Table 1" in md
    result = json.loads((tmp_path / "ev" / "results.json").read_text())
    table1 = result["table1"]
    assert set(table1) == {"raft-om-g-cs", "raft-om-g", "raft-om", "raft-m", "raft-m-scratch", "raft-o", "psmnet-om-g"}
    # The guided network with 5% of the GT as hints is accurate; the passive ones are not, yet.
    assert table1["raft-om-g"]["passive"]["epe"] < 1.5 and table1["raft-om-g"]["passive"]["bad_2"] < 12
    assert table1["psmnet-om-g"]["speckled"]["epe"] < 1.5 and table1["psmnet-om-g"]["speckled"]["bad_2"] < 12
    assert result["metrics"]["all"]["msl"]["on"]["bad_2"] < 2.0
    maps = sorted((tmp_path / "ev" / "error_maps").glob("*.png"))
    assert maps
    # A second run reuses the stored sums: nothing is recomputed (the error maps stay untouched).
    cache = tmp_path / "ev" / "per_capture" / f"{tiny_capture_dir.name}.json"
    stamp = cache.stat().st_mtime_ns, maps[0].stat().st_mtime_ns
    assert main(["evaluate", str(root), "--out", str(tmp_path / "ev")]) == 0
    assert (cache.stat().st_mtime_ns, maps[0].stat().st_mtime_ns) == stamp
    assert json.loads((tmp_path / "ev" / "results.json").read_text())["metrics"] == result["metrics"]


def test_run_defaults_to_the_best_measured_method_and_runs_the_bundled_network(tmp_path, tiny_capture_dir,
                                                                                tiny_capture):
    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out)]) == 0
    assert (out / "method.txt").read_text().strip() == "msl+guided-sgm+fill"
    gt = tiny_capture.gt.disparity
    default = disparity_metrics(read_pfm(out / "disparity.pfm"), gt)
    assert default.density == 100.0
    assert main(["run", str(tiny_capture_dir), "--out", str(tmp_path / "sgbm"), "--method", "sgbm"]) == 0
    sgbm = disparity_metrics(read_pfm(tmp_path / "sgbm" / "disparity.pfm"), gt)
    assert default.bad_2 < 0.5 * sgbm.bad_2, (default, sgbm)
    # The bundled classical-start network, on a quarter-size rig it never saw: dense and ahead of SGBM.
    assert main(["run", str(tiny_capture_dir), "--out", str(tmp_path / "net"), "--method", "raft-om-g-cs",
                 "--pipeline.device", "cpu"]) == 0
    net = disparity_metrics(read_pfm(tmp_path / "net" / "disparity.pfm"), gt)
    assert net.density == 100.0 and net.bad_2 < 0.6 * sgbm.bad_2 and net.epe < 3.0, (net, sgbm)


def test_run_accepts_a_checkpoint_path(tmp_path, tiny_capture_dir):
    ckpt = tmp_path / "mine.pt"
    save_model(ckpt, build_model(RAFT_PRESETS["tiny"]), {"guided": False})
    assert main(["run", str(tiny_capture_dir), "--out", str(tmp_path / "o"), "--method", str(ckpt)]) == 0
    assert np.isfinite(read_pfm(tmp_path / "o" / "disparity.pfm")).all()


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "monobino.cli", *args], capture_output=True, text=True)


@pytest.mark.slow
def test_bad_input_one_line_no_traceback_and_old_result_kept(tmp_path, tiny_capture_dir):
    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl"]) == 0
    before = (out / "disparity.pfm").read_bytes()
    bad = tmp_path / "bad"
    shutil.copytree(tiny_capture_dir, bad)
    (bad / "rig.yaml").write_text((bad / "rig.yaml").read_text().replace("reference_distance_m", "ref_dist"))
    truncated = tmp_path / "truncated"
    shutil.copytree(tiny_capture_dir, truncated)
    (truncated / "ir.png").write_bytes((truncated / "ir.png").read_bytes()[:500])
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"\x00" * 64)
    cases = [
        ([str(tmp_path / "missing")], "capture folder does not exist"),
        ([str(bad)], "reference_distance_m': missing"),
        ([str(truncated)], "ir.png: truncated PNG"),
        ([str(tiny_capture_dir), "--method", "nope"], "--method: unknown 'nope'"),
        ([str(tiny_capture_dir), "--method", str(tmp_path / "gone.pt")], "gone.pt does not exist"),
        ([str(tiny_capture_dir), "--method", str(junk)], "not a readable checkpoint"),
    ]
    for args, msg in cases:
        r = _cli("run", *args, "--out", str(out))
        assert r.returncode == 2, r.stderr
        assert msg in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert (out / "disparity.pfm").read_bytes() == before
    r = _cli("evaluate", str(tmp_path / "nowhere"))
    assert r.returncode == 2 and "does not exist" in r.stderr


@pytest.mark.parametrize("method,max_depth", [("sgbm+fill", 0.0), ("msl+guided-sgm+fill", 2.0)])
def test_depth_outputs_stay_in_the_search_range_and_the_cloud_holds_the_pixels_of_depth_png(
        tmp_path, tiny_capture_dir, method, max_depth):
    from monobino.reproject import rig_disparity_range
    from monobino.rig import load_rig, rectification

    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", method,
                 "--pipeline.max-depth-m", str(max_depth)]) == 0
    rect = rectification(load_rig(out / "rig.yaml"))
    fb = rect.baseline_m * rect.focal_px
    lo, hi = fb / rig_disparity_range(rect), max_depth or fb
    depth = read_depth_png(out / "depth.png")
    dense = read_depth_png(out / "depth_dense.png")
    for z in (depth, dense):
        assert np.nanmin(z) >= lo - 5e-4 and np.nanmax(z) <= hi + 5e-4
    if max_depth:
        assert np.nanmax(dense) > max_depth - 0.1  # the room reaches past it: the cut is what bounds it
    # depth.png: the confident part of depth_dense.png, as confidence.png says.
    from monobino.io.images import read_image

    conf = read_image(out / "confidence.png")
    kept = np.isfinite(depth)
    assert kept.any() and (conf[kept] >= 0.85 - 1e-6).all() and not (np.isfinite(dense) & ~kept & (conf >= 0.86)).any()
    np.testing.assert_array_equal(depth[kept], dense[kept])
    pts, _ = read_ply(out / "cloud.ply")
    assert len(pts) == np.isfinite(depth).sum()
    np.testing.assert_allclose(pts[:, 2], depth[np.isfinite(depth)], atol=5e-4)
    # The dense disparity (what benchmarks score) is not cut.
    assert np.isfinite(read_pfm(out / "disparity.pfm")).mean() >= np.isfinite(depth).mean()
    # The report gives the error in depth units too.
    assert "depth units" in (out / "report.html").read_text() and "AbsRel" in (out / "report.html").read_text()


@pytest.mark.parametrize("command", ["run", "evaluate", "demo", "simulate", "calibrate"])
def test_help_is_prose_with_real_defaults(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert "``" not in text and ":func:" not in text and ":attr:" not in text and ":mod:" not in text
    if command == "run":
        assert "(default: msl+guided-sgm+fill)" in text.replace("\n", " ").replace("│", "").replace("  ", " ")
        from monobino.pipeline import NETWORK_METHODS

        flat = " ".join(text.replace("│", " ").split())
        assert all(n in flat for n in NETWORK_METHODS)
