"""Capture folders from an Intel RealSense D4xx: its RGB camera, one IR camera, its projector on and off.

A D4xx has this design's parts: an RGB camera, IR cameras without an IR-cut filter and a speckle
projector (the emitter). ``monobino capture realsense`` takes the RGB and one IR stream, each at
its own size (a D415: colour 1920×1080, IR 1280×720), grabs each frame twice (emitter on → ``ir.png``, off → ``ir_off.png``) and writes the
cameras' intrinsics and their extrinsics from the device's factory calibration into ``rig.yaml``.
The emitter's pose and a reference image are not in the SDK: they come from ``monobino calibrate``
on walls seen by the device (``--calibration``). Without one, the frames are written with
``device.yaml`` (the cameras only) for use as calibration images.

pyrealsense2 is an optional extra (``pip install monobino[realsense]``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Protocol

import numpy as np
import yaml

from monobino.atomic import atomic_output_dir, atomic_write_text
from monobino.errors import MonobinoError
from monobino.io.images import read_image, write_image
from monobino.rig import PinholeCamera, load_rig, save_rig
from monobino.rig.rigfile import camera_to_dict


class FrameSource(Protocol):
    """What the capture needs of a device (:class:`RealSenseSource`, or recorded frames)."""

    def intrinsics(self) -> tuple[object, object, object]:
        """(RGB intrinsics, IR intrinsics, RGB → IR extrinsics), librealsense's structures: intrinsics
        with ``width height fx fy ppx ppy model coeffs``, extrinsics with ``rotation`` (9, column-major)
        and ``translation`` (3, metres)."""

    def grab(self, emitter: bool) -> tuple[np.ndarray, np.ndarray]:
        """One frame with the emitter on or off: (H, W, 3) uint8 RGB, (H, W) uint8 IR."""

    def close(self) -> None:
        ...


def camera_from_intrinsics(intr, name: str) -> PinholeCamera:
    """A :class:`PinholeCamera` from librealsense intrinsics (Brown-Conrady or no distortion)."""
    coeffs = [float(c) for c in intr.coeffs]
    model = str(getattr(intr, "model", "none")).lower()
    if any(c != 0 for c in coeffs) and "brown" in model and "inverse" not in model and "modified" not in model:
        dist = tuple(coeffs[:5])
    elif any(c != 0 for c in coeffs):
        raise MonobinoError(f"realsense: the {name} camera's distortion model ({intr.model}) is not OpenCV's; "
                            "calibrate the cameras with monobino calibrate")
    else:
        dist = (0.0,) * 5
    return PinholeCamera(int(intr.width), int(intr.height), float(intr.fx), float(intr.fy), float(intr.ppx),
                         float(intr.ppy), dist)


def device_cameras(source: FrameSource) -> tuple[PinholeCamera, PinholeCamera, np.ndarray]:
    """The RGB camera, the IR camera and (4, 4) ``T_ir_from_rgb`` of the device."""
    c, i, e = source.intrinsics()
    rgb, ir = camera_from_intrinsics(c, "RGB"), camera_from_intrinsics(i, "IR")
    T = np.eye(4)
    T[:3, :3] = np.asarray(e.rotation, float).reshape(3, 3).T  # librealsense: column-major
    T[:3, 3] = np.asarray(e.translation, float)
    return rgb, ir, T


def capture(source: FrameSource, out: Path, frames: int = 1, calibration: Path | None = None,
            settle_frames: int = 3) -> list[Path]:
    """Write ``frames`` capture folders OUT/frame_NNNN from ``source``.

    Args:
        source: the device.
        out: the folder of capture folders.
        frames: how many.
        calibration: a ``monobino calibrate`` output (rig.yaml, reference.png) of this device: its
            emitter pose and reference wall (and reference image) complete the device's rig.
        settle_frames: frames dropped after switching the emitter (its light needs a frame or two).

    Returns:
        The folders written.
    """
    rgb_cam, ir_cam, T = device_cameras(source)
    rig = None
    reference = None
    if calibration is not None:
        cal = load_rig(Path(calibration) / "rig.yaml")
        reference = read_image(Path(calibration) / "reference.png", grey=True)
        if cal.ir.size != ir_cam.size:
            raise MonobinoError(f"{Path(calibration) / 'rig.yaml'}: its IR camera is {cal.ir.width}x{cal.ir.height}, "
                                f"the IR stream {ir_cam.width}x{ir_cam.height} (the reference image is the IR's)")
        rig = replace(cal, rgb=rgb_cam, ir=ir_cam, T_ir_from_rgb=T)
    out = Path(out)
    written = []
    try:
        for k in range(frames):
            shots = {}
            for emitter in (True, False):
                for _ in range(settle_frames):
                    source.grab(emitter)
                shots[emitter] = source.grab(emitter)
            (rgb, ir_on), (_, ir_off) = shots[True], shots[False]
            for name, img, cam in (("rgb", rgb, rgb_cam), ("ir", ir_on, ir_cam), ("ir_off", ir_off, ir_cam)):
                if img.shape[:2] != (cam.height, cam.width):
                    raise MonobinoError(f"realsense: a {name} frame is {img.shape[1]}x{img.shape[0]}, the stream "
                                        f"is {cam.width}x{cam.height}")
            folder = out / f"frame_{k:04d}"
            with atomic_output_dir(folder, "capture") as stage:
                write_image(stage / "rgb.png", rgb.astype(np.float32) / 255)
                write_image(stage / "ir.png", ir_on.astype(np.float32) / 255)
                write_image(stage / "ir_off.png", ir_off.astype(np.float32) / 255)
                if rig is not None:
                    save_rig(rig, stage / "rig.yaml")
                    write_image(stage / "reference.png", reference)
                else:
                    cams = {"rgb": camera_to_dict(rgb_cam, with_size=True), "ir": camera_to_dict(ir_cam, with_size=True),
                            "T_ir_from_rgb": T.tolist()}
                    atomic_write_text(stage / "device.yaml", yaml.safe_dump(cams, sort_keys=False, default_flow_style=None))
            written.append(folder)
    finally:
        source.close()
    return written


class RealSenseSource:
    """A D4xx through pyrealsense2: the RGB stream and infrared stream ``ir_index``, each at its own size."""

    def __init__(self, width: int = 1920, height: int = 1080, fps: int = 30, ir_index: int = 2,
                 ir_width: int = 1280, ir_height: int = 720):
        try:
            import pyrealsense2 as rs
        except ImportError:
            raise MonobinoError("realsense: pyrealsense2 is not installed (pip install 'monobino[realsense]')") from None
        self.rs = rs
        if not rs.context().query_devices():
            raise MonobinoError("realsense: no RealSense device connected")
        self.pipe = rs.pipeline()
        cfg = rs.config()
        cfg.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
        cfg.enable_stream(rs.stream.infrared, ir_index, ir_width, ir_height, rs.format.y8, fps)
        try:
            self.profile = self.pipe.start(cfg)
        except RuntimeError as e:
            raise MonobinoError(f"realsense: the device cannot stream RGB at {width}x{height} and IR {ir_index} at "
                                f"{ir_width}x{ir_height}, {fps} fps ({e})") from None
        self.ir_index = ir_index
        self.sensor = self.profile.get_device().first_depth_sensor()
        self.emitter = None

    def intrinsics(self):
        rs = self.rs
        c = self.profile.get_stream(rs.stream.color).as_video_stream_profile()
        i = self.profile.get_stream(rs.stream.infrared, self.ir_index).as_video_stream_profile()
        return c.get_intrinsics(), i.get_intrinsics(), c.get_extrinsics_to(i)

    def grab(self, emitter: bool):
        rs = self.rs
        if emitter != self.emitter:
            self.sensor.set_option(rs.option.emitter_enabled, 1.0 if emitter else 0.0)
            self.emitter = emitter
        fs = self.pipe.wait_for_frames()
        rgb = np.asanyarray(fs.get_color_frame().get_data()).copy()
        ir = np.asanyarray(fs.get_infrared_frame(self.ir_index).get_data()).copy()
        return rgb, ir

    def close(self):
        self.pipe.stop()
