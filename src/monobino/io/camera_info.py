"""The RGB camera's intrinsics as other tools read them: Open3D's ``PinholeCameraIntrinsic`` JSON and
ROS ``sensor_msgs/CameraInfo`` YAML (the ``camera_calibration_parsers`` layout)."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from monobino.atomic import atomic_write_text
from monobino.errors import MonobinoError
from monobino.rig.camera import PinholeCamera
from monobino.rig.rigfile import load_yaml


def open3d_intrinsics(camera: PinholeCamera) -> dict:
    """Open3D's ``PinholeCameraIntrinsic`` as JSON data (``o3d.io.read_pinhole_camera_intrinsic``).

    Convention: ``intrinsic_matrix`` is K in column-major order, ``[fx, 0, 0, 0, fy, 0, cx, cy, 1]``;
    pixel (0, 0) is the centre of the top-left pixel. Open3D's pinhole model has no distortion: the
    file back-projects a depth map exactly only when the map is on an undistorted grid
    (``run --undistort``).
    """
    return {"width": int(camera.width), "height": int(camera.height),
            "intrinsic_matrix": [float(camera.fx), 0.0, 0.0, 0.0, float(camera.fy), 0.0,
                                 float(camera.cx), float(camera.cy), 1.0]}


def ros_camera_info(camera: PinholeCamera, name: str = "rgb") -> dict:
    """ROS ``sensor_msgs/CameraInfo`` in the YAML layout of ``camera_calibration_parsers``.

    ``distortion_model`` is ``plumb_bob`` (k1 k2 p1 p2 k3) or ``rational_polynomial`` (8 coefficients);
    R is the identity (a single camera) and P is ``[K | 0]``.
    """
    K = camera.K
    D = [float(x) for x in camera.D.ravel()]
    model = "rational_polynomial" if len(D) == 8 else "plumb_bob"

    def matrix(rows: int, cols: int, data) -> dict:
        return {"rows": rows, "cols": cols, "data": [float(x) for x in data]}

    P = [K[0, 0], 0.0, K[0, 2], 0.0, 0.0, K[1, 1], K[1, 2], 0.0, 0.0, 0.0, 1.0, 0.0]
    return {"image_width": int(camera.width), "image_height": int(camera.height), "camera_name": name,
            "camera_matrix": matrix(3, 3, K.ravel()), "distortion_model": model,
            "distortion_coefficients": matrix(1, len(D), D),
            "rectification_matrix": matrix(3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1]), "projection_matrix": matrix(3, 4, P)}


def read_camera_info(path: Path) -> PinholeCamera:
    """The camera of a ``camera_info.yaml`` written by :func:`write_camera_files`.

    Raises:
        MonobinoError: the file is missing or not such a file.
    """
    d = load_yaml(path)
    try:
        K = [float(x) for x in d["camera_matrix"]["data"]]
        D = tuple(float(x) for x in d["distortion_coefficients"]["data"])
        camera = PinholeCamera(int(d["image_width"]), int(d["image_height"]), K[0], K[4], K[2], K[5], D)
    except (KeyError, TypeError, ValueError, IndexError):
        raise MonobinoError(f"{path}: not a camera_info.yaml (image_width, image_height, camera_matrix, "
                            "distortion_coefficients)") from None
    return camera


def write_camera_files(folder: Path, camera: PinholeCamera) -> None:
    """Write ``intrinsics.json`` (Open3D) and ``camera_info.yaml`` (ROS) for ``camera`` into ``folder``."""
    folder = Path(folder)
    atomic_write_text(folder / "intrinsics.json", json.dumps(open3d_intrinsics(camera), indent=1) + "\n")
    atomic_write_text(folder / "camera_info.yaml", yaml.safe_dump(ros_camera_info(camera), sort_keys=False,
                                                                 default_flow_style=None))
