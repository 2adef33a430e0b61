"""A real device as it comes: a rotated, offset RGB–IR pair with lens distortion, RGB and IR at their own
sizes (the D415-like preset and other layouts), and outputs that Open3D and ROS read right."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from monobino.cli import main
from monobino.io.capture import read_capture, write_capture
from monobino.io.images import read_depth_png
from monobino.io.pointcloud import depth_to_points, read_ply
from monobino.pipeline import run_pipeline
from monobino.reproject import rig_disparity_range
from monobino.rig import PinholeCamera, Rig, load_rig, preset, rectification, rig_from_dict, rig_to_dict
from monobino.rig.rig import transform_points
from monobino.simulate import SimConfig, simulate_capture


def _layout(name: str) -> Rig:
    """The D415-like rig at half its size (RGB 960x540, IR 640x360), and other layouts real devices
    come in."""
    rig = preset("d415").scaled(0.5)
    if name == "d415":
        return rig
    T = rig.T_ir_from_rgb.copy()
    if name == "ir-left":
        T[0, 3] = -T[0, 3]
        return Rig(rig.rgb, rig.ir, T, rig.T_projector_from_ir, rig.reference_distance_m)
    if name == "vertical-offset":
        T[1, 3] = -0.006  # 6 mm up or down beside an 18 mm baseline (19 degrees)
        return Rig(rig.rgb, rig.ir, T, rig.T_projector_from_ir, rig.reference_distance_m)
    if name == "rgb-quarter-of-ir":  # RGB with a quarter of the IR's pixels, a longer lens
        rgb = PinholeCamera(320, 180, 380.0, 380.0, 160.4, 89.2, (-0.03, 0.0, 0.0, 0.0, 0.0))
        return Rig(rgb, rig.ir, T, rig.T_projector_from_ir, rig.reference_distance_m)
    raise ValueError(name)


def _seen_by_ir(capture) -> np.ndarray:
    """(H, W) bool, RGB grid: pixels whose true surface point lands inside the IR image."""
    rig = capture.rig
    h, w = capture.gt.depth_m.shape
    pts, valid = depth_to_points(capture.gt.depth_m, rig.rgb)
    u, v, z = rig.ir.project_lens(transform_points(rig.T_ir_from_rgb, pts.astype(np.float64)))
    inside = (z > 0) & (u >= 0) & (u <= rig.ir.width - 1) & (v >= 0) & (v <= rig.ir.height - 1)
    out = np.zeros((h, w), bool)
    out[valid] = inside
    return out


@pytest.fixture(scope="module")
def d415_capture():
    return simulate_capture(_layout("d415"), 101, SimConfig())


def test_the_d415_preset_is_the_issues_device():
    rig = preset("d415")
    assert rig.rgb.size == (1920, 1080) and rig.ir.size == (1280, 720)
    c = rig.T_rgb_from_ir[:3, 3] * 1000
    np.testing.assert_allclose(c, [17.39, 2.22, -0.64], atol=0.01)
    angle = np.degrees(np.arccos((np.trace(rig.T_ir_from_rgb[:3, :3]) - 1) / 2))
    assert 0.5 < angle < 0.7 and rig.projector_centre_in_ir[0] == pytest.approx(0.027)
    # Round trip through the rig file: each camera keeps its own size.
    d = rig_to_dict(rig)
    assert "image_size" not in d and d["rgb"]["image_size"] == [1920, 1080] and d["ir"]["image_size"] == [1280, 720]
    back = rig_from_dict(d)
    assert back.rgb == rig.rgb and back.ir == rig.ir


def test_one_image_size_key_still_serves_both_cameras(tiny_rig_file):
    d = yaml.safe_load(tiny_rig_file.read_text())
    assert d["image_size"] == [320, 240]
    rig = rig_from_dict(d)
    assert rig.rgb.size == rig.ir.size == (320, 240)
    d["ir"]["image_size"] = [160, 120]
    assert rig_from_dict(d).ir.size == (160, 120) and rig_from_dict(d).rgb.size == (320, 240)


def test_rectification_keeps_every_rgb_pixel_at_the_rgb_focal_length():
    rig = preset("d415")
    rect = rectification(rig)
    assert rect.focal_px == rig.rgb.fx and rect.rgb_size == rig.rgb.size
    # alpha=0 kept 50.7% of the D415's RGB pixels; the full grid keeps all of them.
    bu, bv = rect.back_maps
    w, h = rect.size
    assert bu.min() >= 0 and bu.max() <= w - 1 and bv.min() >= 0 and bv.max() <= h - 1
    # Of the IR view, the part outside the IR image is marked: no match is made there.
    assert 0.5 < rect.ir_valid.mean() < 0.95
    seen = rect.ir_coverage(rig_disparity_range(rect))
    assert 0.95 < seen.mean() < 1.0


@pytest.mark.parametrize("layout", ["d415", "ir-left", "vertical-offset", "rgb-quarter-of-ir"])
def test_every_rgb_pixel_the_ir_camera_sees_gets_an_answer(layout, d415_capture):
    capture = d415_capture if layout == "d415" else simulate_capture(_layout(layout), 101, SimConfig())
    assert capture.rgb.shape[:2] == capture.rig.rgb.size[::-1] and capture.ir.shape == capture.rig.ir.size[::-1]
    res = run_pipeline(capture)
    seen = _seen_by_ir(capture) & np.isfinite(capture.gt.disparity)
    answered = np.isfinite(res.depth_m)
    assert answered[seen].mean() > 0.99, answered[seen].mean()
    # And what is answered is as right as on the rectified presets: the half preset's AbsRel on this
    # room is 0.132 (measured 0.04-0.12 on these layouts).
    gt = capture.gt.depth_m
    ok = answered & seen
    absrel = np.mean(np.abs(res.depth_m[ok] - gt[ok]) / gt[ok])
    assert absrel < 0.132, absrel
    # Pixels outside the IR image are "no match": no answer points its match outside it.
    assert not (answered & ~res.rectification.ir_coverage(rig_disparity_range(res.rectification))).any()


def test_native_sizes_through_the_cli_with_camera_files_and_an_undistorted_grid(tmp_path, d415_capture):
    cap = tmp_path / "cap"
    write_capture(d415_capture, cap)
    assert read_capture(cap).ir.shape == (360, 640) and read_capture(cap).rgb.shape == (540, 960, 3)
    out = tmp_path / "out"
    assert main(["run", str(cap), "--out", str(out), "--undistort"]) == 0
    rig = load_rig(cap / "rig.yaml")
    intr = json.loads((out / "intrinsics.json").read_text())
    K = np.array(intr["intrinsic_matrix"]).reshape(3, 3).T  # Open3D stores K column-major
    np.testing.assert_allclose(K, rig.rgb.K)
    assert (intr["width"], intr["height"]) == rig.rgb.size
    info = yaml.safe_load((out / "camera_info.yaml").read_text())
    assert info["distortion_model"] == "plumb_bob" and info["distortion_coefficients"]["data"] == [0.0] * 5
    np.testing.assert_allclose(np.reshape(info["projection_matrix"]["data"], (3, 4))[:, :3], rig.rgb.K)
    # Open3D's back-projection (K alone, depth_scale 1000) of the undistorted depth.png is the cloud.
    depth = read_depth_png(out / "depth.png")
    v, u = np.nonzero(np.isfinite(depth))
    z = depth[v, u].astype(np.float64)
    pts = np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], -1)
    cloud, _ = read_ply(out / "cloud.ply")
    assert len(cloud) == len(pts)
    assert np.abs(cloud - pts).max() < 0.001  # metres
    # Without --undistort, the same files name the lens's distortion.
    assert main(["run", str(cap), "--out", str(tmp_path / "raw"), "--outputs", "depth"]) == 0
    info = yaml.safe_load((tmp_path / "raw" / "camera_info.yaml").read_text())
    np.testing.assert_allclose(info["distortion_coefficients"]["data"], rig.rgb.D)


def test_view_builds_the_cloud_from_depth_when_there_is_none(tmp_path, tiny_capture_dir):
    from monobino.io.pointcloud import depth_to_points
    from monobino.io.viewer import result_cloud

    out = tmp_path / "depth_only"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl", "--outputs", "depth"]) == 0
    assert not (out / "cloud.ply").exists()
    points, colors = result_cloud(out)
    expected, _ = depth_to_points(read_depth_png(out / "depth.png"), load_rig(out / "rig.yaml").rgb)
    np.testing.assert_allclose(points, expected, atol=1e-6)
    assert colors.shape == points.shape and colors.dtype == np.uint8 and len(np.unique(colors[:, 0])) > 10
