"""Dataset readers on tiny files written in each dataset's own layout and encoding; the speckle
"modification"; evaluation on a dataset."""

import shutil
import struct
import subprocess
import sys
import zlib

import cv2
from pathlib import Path

import numpy as np
import pytest

from monobino.datasets import READERS, open_dataset
from monobino.datasets.irs import read_disparity_exr
from monobino.errors import MonobinoError
from monobino.io.images import read_image, read_pfm, write_image, write_pfm
from monobino.reproject import degrade_like_msl
from monobino.simulate.modified_right import modify_right

H, W = 24, 40
RNG = np.random.default_rng(0)
LEFT = RNG.random((H, W, 3)).astype(np.float32)
RIGHT = RNG.random((H, W, 3)).astype(np.float32)
DISP = np.tile(np.linspace(2, 12, W, dtype=np.float32), (H, 1))
DISP[0, :4] = np.nan  # unknown pixels


def _pair(left_path, right_path):
    write_image(left_path, LEFT)
    write_image(right_path, RIGHT)


def _pfm_bottom_to_top(path, d, big_endian=False):
    # Hand-written so the row order of the format is checked, not just our own round trip.
    rows = np.where(np.isfinite(d), d, np.inf)[::-1].astype(">f4" if big_endian else "<f4")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(f"Pf\n{d.shape[1]} {d.shape[0]}\n{1.0 if big_endian else -1.0}\n".encode() + rows.tobytes())


def _palette_png(path, values):
    """An 8-bit palette PNG with a grey palette, written by hand (OpenCV cannot write palettes)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    h, w = values.shape
    raw = b"".join(b"\0" + bytes(row) for row in values.astype(np.uint8))
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0))
           + chunk(b"PLTE", bytes(np.repeat(np.arange(256, dtype=np.uint8), 3))) + chunk(b"IDAT", zlib.compress(raw))
           + chunk(b"IEND", b""))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)


def _check(sample, scale_tol=1e-3):
    np.testing.assert_allclose(sample.left, LEFT, atol=1 / 255)
    assert np.isnan(sample.disparity[0, :4]).all() and not sample.valid[0, :4].any()
    np.testing.assert_allclose(sample.disparity[1:], DISP[1:], atol=scale_tol)


def test_sceneflow_reads_pfm_rows_bottom_to_top(tmp_path):
    root = tmp_path / "FlyingThings3D"
    for split, seq in (("TRAIN", "A/0000"), ("TEST", "B/0001")):
        frames = root / "frames_cleanpass" / split / seq
        _pair(frames / "left" / "0006.png", frames / "right" / "0006.png")
        _pfm_bottom_to_top(root / "disparity" / split / seq / "left" / "0006.pfm", DISP, big_endian=split == "TEST")
    ds = open_dataset(f"sceneflow:{root}")
    assert len(ds) == 2
    for s in ds.samples():
        _check(s)
    assert len(READERS["sceneflow"](root, split="TRAIN")) == 1


def test_irs_reads_exr_and_rejects_a_broken_one(tmp_path):
    scene = tmp_path / "IRS" / "Home" / "ArchVizInterior03Data"
    _pair(scene / "l_1.png", scene / "r_1.png")
    assert cv2.imwrite(str(scene / "d_1.exr"), np.nan_to_num(DISP, nan=0.0))
    (s,) = open_dataset(f"irs:{tmp_path / 'IRS'}").samples()
    _check(s)
    bgr = np.dstack([DISP, DISP, DISP])
    cv2.imwrite(str(tmp_path / "c.exr"), np.nan_to_num(bgr, nan=0.0))
    np.testing.assert_allclose(read_disparity_exr(tmp_path / "c.exr")[1:], DISP[1:], atol=1e-3)  # R channel
    (tmp_path / "z.exr").write_bytes((tmp_path / "c.exr").read_bytes()[:40])
    with pytest.raises(MonobinoError, match=r"z.exr: unreadable OpenEXR file"):
        read_disparity_exr(tmp_path / "z.exr")


@pytest.mark.parametrize("size,factor", [("ThirdSize", 3), ("HalfSize", 2), ("FullSize", 1)])
def test_middlebury_2006_palette_png_and_size_scale(tmp_path, size, factor):
    scene = tmp_path / size / "Art"
    _pair(scene / "view1.png", scene / "view5.png")
    values = np.where(np.isfinite(DISP), np.rint(DISP * factor), 0)
    _palette_png(scene / "disp1.png", values)
    (s,) = open_dataset(f"middlebury2006:{tmp_path / size}").samples()
    _check(s, scale_tol=0.5 / factor + 1e-6)


def test_middlebury_2014_pfm_and_calibration(tmp_path):
    scene = tmp_path / "Adirondack-perfect"
    _pair(scene / "im0.png", scene / "im1.png")
    _pfm_bottom_to_top(scene / "disp0.pfm", DISP)
    (scene / "calib.txt").write_text("cam0=[4161.221 0 1445.577; 0 4161.221 984.686; 0 0 1]\n"
                                     "cam1=[4161.221 0 1654.636; 0 4161.221 984.686; 0 0 1]\n"
                                     "doffs=209.059\nbaseline=176.252\nwidth=2880\nheight=1988\nndisp=290\n")
    (s,) = open_dataset(f"middlebury2014:{tmp_path}").samples()
    _check(s)
    assert s.calibration.focal_px == pytest.approx(4161.221)
    assert s.calibration.baseline_m == pytest.approx(0.176252)
    assert s.calibration.doffs_px == pytest.approx(209.059)
    (scene / "calib.txt").write_text("cam0=[1 0 0; 0 1 0; 0 0 1]\n")
    with pytest.raises(MonobinoError, match="calib.txt: missing field 'baseline'"):
        open_dataset(f"middlebury2014:{tmp_path}").load(0)


@pytest.mark.parametrize("year", ["2012", "2015"])
def test_kitti_16_bit_disparity_over_256_and_calibration(tmp_path, year):
    from monobino.datasets.kitti import LAYOUTS

    left_dir, right_dir, disp_dir, calib_dir, keys = LAYOUTS[year]
    root = tmp_path / "training"
    _pair(root / left_dir / "000000_10.png", root / right_dir / "000000_10.png")
    (root / disp_dir).mkdir(parents=True)
    cv2.imwrite(str(root / disp_dir / "000000_10.png"), np.where(np.isfinite(DISP), np.rint(DISP * 256), 0).astype(np.uint16))
    (root / calib_dir).mkdir()
    f, b = 721.5377, 0.5327
    p2 = [f, 0, 609.5593, 44.857, 0, f, 172.854, 0.2163, 0, 0, 1, 0.0027]
    p3 = list(p2)
    p3[3] = 44.857 - b * f
    (root / calib_dir / "000000.txt").write_text(f"{keys[0]}: {' '.join(map(str, p2))}\n{keys[1]}: {' '.join(map(str, p3))}\n")
    (s,) = open_dataset(f"kitti{year}:{tmp_path}").samples()
    _check(s, scale_tol=1 / 256)
    assert s.calibration.baseline_m == pytest.approx(b) and s.calibration.focal_px == pytest.approx(f)


def test_eth3d_with_separate_gt_folder_and_occlusion_mask(tmp_path):
    from monobino.datasets import ETH3DDataset

    img, gt = tmp_path / "two_view_training" / "delivery_area_1l", tmp_path / "two_view_training_gt" / "delivery_area_1l"
    _pair(img / "im0.png", img / "im1.png")
    (img / "calib.txt").write_text("cam0=[541.764 0 553.869; 0 541.764 232.396; 0 0 1]\ndoffs=0\nbaseline=59.7347\n")
    _pfm_bottom_to_top(gt / "disp0GT.pfm", DISP)
    mask = np.full((H, W), 255, np.uint8)
    mask[5:8, 10:20] = 0
    cv2.imwrite(str(gt / "mask0nocc.png"), mask)
    ds = ETH3DDataset(img.parent, gt_root=gt.parent)
    (s,) = ds.samples()
    _check(s)
    assert s.calibration.baseline_m == pytest.approx(0.0597347)
    (s,) = ETH3DDataset(img.parent, gt_root=gt.parent, non_occluded=True).samples()
    assert np.isnan(s.disparity[5:8, 10:20]).all() and np.isfinite(s.disparity[10]).all()


def test_own_capture_format(tiny_capture_dir, tiny_capture):
    (s,) = open_dataset(f"captures:{tiny_capture_dir.parent}").samples()
    np.testing.assert_array_equal(s.disparity, tiny_capture.gt.disparity)
    assert s.right.shape == tiny_capture.ir.shape
    assert s.calibration.baseline_m == pytest.approx(tiny_capture.rig.stereo_baseline_m)


def test_broken_samples_are_reported_by_path_and_the_rest_processed(tmp_path):
    root = tmp_path / "mb"
    for name in ("A-perfect", "B-perfect", "C-perfect"):
        _pair(root / name / "im0.png", root / name / "im1.png")
        _pfm_bottom_to_top(root / name / "disp0.pfm", DISP)
        (root / name / "calib.txt").write_text("cam0=[100 0 20; 0 100 12; 0 0 1]\ndoffs=0\nbaseline=100\n")
    (root / "B-perfect" / "disp0.pfm").write_bytes(b"P7\n1 1\n-1\n" + b"\0" * 4)  # wrong header
    write_pfm(root / "C-perfect" / "disp0.pfm", np.zeros((H + 1, W), np.float32))  # GT of another size
    reports = []
    ds = open_dataset(f"middlebury2014:{root}")
    names = [s.name for s in ds.samples(reports.append)]
    assert names == ["A-perfect/im0"]
    assert len(reports) == 2
    assert "B-perfect/disp0.pfm: not a PFM file" in reports[0]
    assert "C-perfect/disp0.pfm: GT size 40x25 differs from" in reports[1]
    with pytest.raises(MonobinoError, match="KIND:PATH"):
        open_dataset("nonsense:/x")
    with pytest.raises(MonobinoError, match="does not exist"):
        open_dataset(f"kitti2015:{tmp_path / 'nowhere'}")


def test_modify_adds_distance_dependent_speckles_to_the_right_image_only():
    h, w = 120, 160
    disp = np.full((h, w), 8.0, np.float32)
    disp[:, 80:] = 24.0  # a near surface on the right half (3x nearer)
    right = np.full((h, w), 0.1, np.float32)
    out = modify_right(right, disp, seed=3)
    assert out.shape == right.shape and out.dtype == np.float32
    added = out - right
    far_mean, near_mean = added[:, 10:50].mean(), added[:, 100:130].mean()
    assert near_mean > 3 * far_mean > 0  # brightness falls with distance
    assert np.array_equal(modify_right(right, disp, seed=3), out)  # seeded
    assert not np.array_equal(modify_right(right, disp, seed=4), out)
    # Dots live on surfaces: a dot seen at right x comes from left x + d, so nothing lands where
    # no left pixel maps (the right strip of width d has no partner at the far disparity).
    strip = modify_right(right, np.full((h, w), 30.0, np.float32), seed=1)[:, w - 27:]
    np.testing.assert_allclose(strip, 0.1)


def test_degraded_hints_have_holes_and_small_noise():
    gt = np.tile(np.linspace(10, 60, 200, dtype=np.float32), (150, 1))
    d = degrade_like_msl(gt, seed=1)
    ok = np.isfinite(d)
    assert 0.3 < ok.mean() < 0.7
    err = np.abs(d - gt)[ok]
    assert np.median(err) < 0.3 and (err > 2).mean() < 0.02


def test_modify_command_is_resumable_and_keeps_the_layout(tmp_path):
    root = tmp_path / "src"
    for name in ("A-perfect", "B-perfect"):
        _pair(root / name / "im0.png", root / name / "im1.png")
        _pfm_bottom_to_top(root / name / "disp0.pfm", DISP)
        (root / name / "calib.txt").write_text("cam0=[100 0 20; 0 100 12; 0 0 1]\ndoffs=0\nbaseline=100\n")
    dst = tmp_path / "dst"
    cmd = [sys.executable, "-m", "monobino.cli", "modify", f"middlebury2014:{root}", str(dst),
           "--modify.dots-per-megapixel", "200000"]
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    first = (dst / "A-perfect" / "im1.png").stat().st_mtime_ns
    mod = open_dataset(f"middlebury2014:{dst}")
    for s in mod.samples():
        np.testing.assert_allclose(s.left, LEFT, atol=1 / 255)
        scene = Path(s.name).parent
        assert not np.allclose(s.right, read_image(root / scene / "im1.png"))
        np.testing.assert_array_equal(read_pfm(dst / scene / "disp0.pfm")[1:], DISP[1:])
    shutil.rmtree(dst / "B-perfect")
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert (dst / "A-perfect" / "im1.png").stat().st_mtime_ns == first and (dst / "B-perfect" / "im1.png").exists()


@pytest.mark.slow
def test_evaluate_runs_on_a_dataset_and_keys_samples_by_their_path(tmp_path, tiny_middlebury2014):
    # Two scenes with the same folder name in two sub-folders: two results, not one counted twice.
    out = tmp_path / "ev"
    r = subprocess.run([sys.executable, "-m", "monobino.cli", "evaluate", f"middlebury2014:{tiny_middlebury2014}",
                        "--out", str(out), "--methods", "sgbm", "msl", "guided-sgm"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import json

    result = json.loads((out / "results.json").read_text())
    assert result["samples"] == ["trainingH/Art/im0", "trainingQ/Art/im0"]
    assert len(list((out / "per_sample").rglob("*.json"))) == 2
    m = result["metrics"]["all"]
    # The same speckled right image, with and without hints: the hints make SGM far better.
    assert m["guided-sgm"]["on"]["bad_2"] < 0.6 * m["sgbm"]["on"]["bad_2"]
    # The 'msl' row of a dataset is its GT degraded like structured light: holes, far and edge pixels
    # removed (about half the pixels left), 0.2 px noise and 0.5% outliers.
    assert 30 < m["msl"]["on"]["density"] < 70 and m["msl"]["on"]["epe"] < 0.5


def test_the_search_range_comes_from_the_calibration_or_the_reader(tmp_path):
    for name, calib in (("declared", "ndisp=48\n"), ("eth3d-style", "ndisp=40\nwidth=40\n"), ("none", "")):
        root = tmp_path / name / "scene"
        _pair(root / "im0.png", root / "im1.png")
        _pfm_bottom_to_top(root / "disp0.pfm", DISP * 50)  # GT far beyond any range: it must not matter
        (root / "calib.txt").write_text("cam0=[100 0 20; 0 100 12; 0 0 1]\nbaseline=100\n" + calib)
    assert open_dataset(f"middlebury2014:{tmp_path / 'declared'}").load(0).num_disparities == 48
    assert open_dataset(f"middlebury2014:{tmp_path / 'eth3d-style'}").load(0).num_disparities == 192
    assert open_dataset(f"eth3d:{tmp_path / 'none'}").load(0).num_disparities == 64
