"""The RealSense capture path, fed recorded frames made here (no device, no pyrealsense2 needed)."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

from monobino.atomic import MARKER
from monobino.errors import MonobinoError
from monobino.io.capture import read_capture
from monobino.io.images import write_image
from monobino.io.realsense import capture
from monobino.pipeline import run_pipeline
from monobino.rig import save_rig


class Recorded:
    """A D4xx as librealsense describes it, replaying a simulated capture's frames."""

    def __init__(self, cap, model="Brown Conrady"):
        self.cap, self.calls, self.closed = cap, [], False
        rig = cap.rig

        def intr(c):
            return SimpleNamespace(width=c.width, height=c.height, fx=c.fx, fy=c.fy, ppx=c.cx, ppy=c.cy, model=model,
                                   coeffs=list(c.dist))

        R, t = rig.T_ir_from_rgb[:3, :3], rig.T_ir_from_rgb[:3, 3]
        self._intr = (intr(rig.rgb), intr(rig.ir),
                      SimpleNamespace(rotation=list(R.T.ravel()), translation=list(t)))  # column-major, as librealsense

    def intrinsics(self):
        return self._intr

    def grab(self, emitter):
        self.calls.append(emitter)
        u8 = lambda a: np.rint(255 * a).astype(np.uint8)  # noqa: E731
        return u8(self.cap.rgb), u8(self.cap.ir if emitter else self.cap.ir_off)

    def close(self):
        self.closed = True


def _rotated(tiny_capture):
    """The tiny capture's rig with a slightly rotated IR camera (tests the column-major rotation)."""
    from dataclasses import replace

    T = tiny_capture.rig.T_ir_from_rgb.copy()
    T[:3, :3] = cv2.Rodrigues(np.array([0.0, 0.004, 0.002]))[0]
    return replace(tiny_capture, rig=replace(tiny_capture.rig, T_ir_from_rgb=T))


def test_capture_writes_capture_folders_that_run(tmp_path, tiny_capture):
    cap = _rotated(tiny_capture)
    cal = tmp_path / "cal"  # what monobino calibrate would have written for this device
    cal.mkdir()
    save_rig(cap.rig, cal / "rig.yaml")
    write_image(cal / "reference.png", cap.reference)
    source = Recorded(cap)
    folders = capture(source, tmp_path / "out", frames=2, calibration=cal, settle_frames=2)
    assert [f.name for f in folders] == ["frame_0000", "frame_0001"] and source.closed
    assert source.calls == [True] * 3 + [False] * 3 + [True] * 3 + [False] * 3  # settle, then keep, per state
    got = read_capture(folders[1])
    np.testing.assert_allclose(got.rig.T_ir_from_rgb, cap.rig.T_ir_from_rgb, atol=1e-12)
    assert got.rig.ir.fx == cap.rig.ir.fx and got.rig.msl_baseline_m == cap.rig.msl_baseline_m
    np.testing.assert_allclose(got.ir_off, cap.ir_off, atol=0.5 / 255)
    res = run_pipeline(got, "msl")
    ok = res.msl.valid
    assert res.msl.density > 0.3
    assert np.median(np.abs(res.msl.depth_m[ok] / cap.gt.depth_ir_m[ok] - 1)) < 0.01


def test_capture_without_calibration_writes_frames_and_the_cameras(tmp_path, tiny_capture):
    (folder,) = capture(Recorded(tiny_capture), tmp_path / "out", settle_frames=0)
    assert sorted(p.name for p in folder.iterdir()) == [MARKER, "device.yaml", "ir.png", "ir_off.png", "rgb.png"]
    cams = yaml.safe_load((folder / "device.yaml").read_text())
    assert cams["rgb"]["image_size"] == list(tiny_capture.rig.rgb.size) and cams["ir"]["fx"] == tiny_capture.rig.ir.fx


def test_capture_refuses_what_it_cannot_describe(tmp_path, tiny_capture):
    from dataclasses import replace

    distorted = replace(tiny_capture, rig=replace(tiny_capture.rig, rgb=replace(tiny_capture.rig.rgb, dist=(0.1, 0, 0, 0, 0))))
    with pytest.raises(MonobinoError, match="distortion model"):
        capture(Recorded(distorted, model="Inverse Brown Conrady"), tmp_path / "a")
    cal = tmp_path / "cal"
    cal.mkdir()
    save_rig(tiny_capture.rig.scaled(2.0), cal / "rig.yaml")
    write_image(cal / "reference.png", np.zeros((10, 10), np.float32))
    with pytest.raises(MonobinoError, match="its IR camera is 640x480, the IR stream 320x240"):
        capture(Recorded(tiny_capture), tmp_path / "b", calibration=cal)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_capture_keeps_each_stream_at_its_native_size(tmp_path):
    from monobino.rig import preset
    from monobino.simulate import SimConfig, simulate_capture

    cap = simulate_capture(preset("d415-quarter"), 5, SimConfig())
    cal = tmp_path / "cal"
    cal.mkdir()
    save_rig(cap.rig, cal / "rig.yaml")
    write_image(cal / "reference.png", cap.reference)
    folder = capture(Recorded(cap), tmp_path / "out", frames=1, calibration=cal, settle_frames=0)[0]
    got = read_capture(folder)
    assert got.rgb.shape == (270, 480, 3) and got.ir.shape == got.ir_off.shape == (180, 320)
    assert got.rig.rgb.size == (480, 270) and got.rig.ir.size == (320, 180)
    assert np.isfinite(run_pipeline(got).depth_m).mean() > 0.9
