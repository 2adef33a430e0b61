import numpy as np
import pytest

from monobino.errors import MonobinoError, MonobinoWarning
from monobino.atomic import atomic_output_dir
from monobino.io.capture import read_capture
from monobino.io.images import read_depth_png, read_image, read_pfm, write_depth_png, write_pfm
from monobino.io.pointcloud import read_ply, write_ply


def test_pfm_round_trip_and_row_order(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    a[0, 0] = np.inf
    write_pfm(tmp_path / "a.pfm", a)
    raw = (tmp_path / "a.pfm").read_bytes()
    assert raw.startswith(b"Pf\n4 3\n-1")  # grey, little-endian
    body = np.frombuffer(raw[-48:], "<f4").reshape(3, 4)
    np.testing.assert_array_equal(body[0], a[2])  # stored bottom row first
    np.testing.assert_array_equal(read_pfm(tmp_path / "a.pfm"), a)
    # A big-endian colour PFM written by another tool: the first channel is kept.
    colour = np.stack([a, a + 100, a + 200], -1)[::-1].astype(">f4")
    (tmp_path / "be.pfm").write_bytes(b"PF\n4 3\n1.0\n" + colour.tobytes())
    np.testing.assert_array_equal(read_pfm(tmp_path / "be.pfm"), a)
    (tmp_path / "b.pfm").write_bytes(b"P7\n4 3\n-1\n")
    with pytest.raises(MonobinoError, match="not a PFM file"):
        read_pfm(tmp_path / "b.pfm")
    (tmp_path / "c.pfm").write_bytes(raw[:-8])
    with pytest.raises(MonobinoError, match="truncated"):
        read_pfm(tmp_path / "c.pfm")


def test_depth_png_is_millimetres(tmp_path):
    d = np.array([[0.5, 1.2345, np.nan, -1.0]], np.float32)
    write_depth_png(tmp_path / "d.png", d)
    import cv2

    raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert raw.dtype == np.uint16 and raw.tolist() == [[500, 1234, 0, 0]]
    back = read_depth_png(tmp_path / "d.png")
    assert back[0, 0] == pytest.approx(0.5) and np.isnan(back[0, 2:]).all()


def test_ply_round_trip(tmp_path):
    pts = np.random.default_rng(0).random((10, 3)).astype(np.float32)
    cols = np.random.default_rng(1).random((10, 3))
    write_ply(tmp_path / "c.ply", pts, cols)
    p, c = read_ply(tmp_path / "c.ply")
    np.testing.assert_array_equal(p, pts)
    np.testing.assert_array_equal(c, np.rint(cols * 255).astype(np.uint8))


def test_atomic_dir_keeps_old_result_on_failure(tmp_path):
    out = tmp_path / "out"
    with atomic_output_dir(out, "run") as stage:
        (stage / "a.txt").write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_output_dir(out, "run") as stage:
            (stage / "a.txt").write_text("new")
            raise RuntimeError("interrupted")
    assert (out / "a.txt").read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_truncated_image_and_wrong_size(tmp_path, tiny_capture_dir):
    import shutil

    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    data = (cap / "ir.png").read_bytes()
    (cap / "ir.png").write_bytes(data[: len(data) // 3])
    with pytest.raises(MonobinoError, match="ir.png: (unreadable or )?truncated"):
        read_capture(cap)
    import cv2

    cv2.imwrite(str(cap / "ir.png"), np.zeros((10, 12), np.uint8))
    with pytest.raises(MonobinoError, match="ir.png: size 12x10 differs"):
        read_capture(cap)
    with pytest.raises(MonobinoError, match="file not found"):
        read_image(cap / "missing.png")


def _copy(tiny_capture_dir, tmp_path):
    import shutil

    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    return cap


def test_a_bad_ground_truth_is_a_warning_and_left_out(tmp_path, tiny_capture_dir):
    # run needs no ground truth: a truncated or wrongly sized GT file is named and the capture read without it.
    good = read_capture(tiny_capture_dir)
    cap = _copy(tiny_capture_dir, tmp_path)
    data = (cap / "gt" / "depth.png").read_bytes()
    (cap / "gt" / "depth.png").write_bytes(data[: len(data) // 3])
    with pytest.warns(MonobinoWarning, match=r"cap/gt/depth.png: truncated PNG.*; ground truth ignored$") as caught:
        c = read_capture(cap)
    assert len(caught) == 1
    assert np.isnan(c.gt.depth_m).all() and c.gt.depth_m.shape == good.gt.depth_m.shape
    np.testing.assert_array_equal(c.gt.disparity, good.gt.disparity)
    np.testing.assert_array_equal(c.rgb, good.rgb)

    w, h = good.rig.rgb.size
    write_depth_png(cap / "gt" / "depth.png", np.ones((10, 12), np.float32))
    write_pfm(cap / "gt" / "disparity.pfm", np.ones((10, 12), np.float32))
    with pytest.warns(MonobinoWarning) as caught:
        c = read_capture(cap)
    assert [str(x.message) for x in caught] == [
        f"{cap / 'gt' / name}: size 12x10 differs from the RGB camera's image_size {w}x{h}; ground truth ignored"
        for name in ("disparity.pfm", "depth.png")]
    assert c.gt is None
    assert c.name == "cap" and c.ir.shape == good.ir.shape


def test_a_bad_extra_ground_truth_file_leaves_the_rest(tmp_path, tiny_capture_dir):
    good = read_capture(tiny_capture_dir)
    cap = _copy(tiny_capture_dir, tmp_path)
    w, h = good.rig.ir.size
    (cap / "gt" / "disparity_ir.pfm").write_bytes(f"Pf\n{w} {h}\n-1\n".encode() + bytes(100))
    with pytest.warns(MonobinoWarning, match=r"gt/disparity_ir.pfm: truncated PFM data"):
        c = read_capture(cap)
    assert c.gt.disparity_ir is None
    np.testing.assert_array_equal(c.gt.disparity, good.gt.disparity)
    np.testing.assert_array_equal(c.gt.depth_m, good.gt.depth_m)


def test_required_ground_truth_raises_and_required_files_always_do(tmp_path, tiny_capture_dir):
    cap = _copy(tiny_capture_dir, tmp_path)
    data = (cap / "gt" / "depth.png").read_bytes()
    (cap / "gt" / "depth.png").write_bytes(data[: len(data) // 3])
    with pytest.raises(MonobinoError, match=r"gt/depth.png: truncated PNG"):
        read_capture(cap, gt="required")
    (cap / "gt" / "disparity.pfm").unlink()
    with pytest.raises(MonobinoError, match=r"gt/disparity.pfm: file not found"):
        read_capture(cap, gt="required")
    (cap / "gt" / "depth.png").unlink()
    assert read_capture(cap).gt is None
    (cap / "rgb.png").unlink()
    with pytest.raises(MonobinoError, match=r"rgb.png: file not found"):
        read_capture(cap)
    with pytest.raises(MonobinoError, match=r"gt: one of optional, required, got 'maybe'"):
        read_capture(cap, gt="maybe")
