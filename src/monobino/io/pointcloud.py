"""Coloured point clouds as binary PLY (readable by Open3D, MeshLab, CloudCompare)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monobino.atomic import atomic_write_bytes
from monobino.errors import MonobinoError
from monobino.rig.camera import PinholeCamera


def depth_to_points(depth_m: np.ndarray, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a z-depth map aligned with ``camera``'s (distorted) image into its frame.

    Args:
        depth_m: (H, W) float, metres, z-depth on the camera's own pixel grid; NaN or <= 0 = none.
        camera: the camera the map is aligned with; its lens distortion is undone per pixel.

    Returns:
        points: (N, 3) float32 metres in the camera frame; valid: (H, W) bool, the pixels they come from
        (row-major order, so ``image[valid]`` gives their colours).
    """
    h, w = depth_m.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    if camera.has_distortion:
        pts = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
        xy = cv2.undistortPoints(pts, camera.K, camera.D).reshape(h, w, 2)
        x, y = xy[..., 0], xy[..., 1]
    else:
        x, y = (u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy
    valid = np.isfinite(depth_m) & (depth_m > 0)
    z = depth_m[valid]
    return np.stack([x[valid] * z, y[valid] * z, z], -1).astype(np.float32), valid


def write_ply(path: str | Path, points: np.ndarray, colors: np.ndarray | None = None) -> None:
    """Write (N, 3) float points (metres) and optional (N, 3) colours in [0, 1] as binary PLY, atomically."""
    n = len(points)
    props = "property float x\nproperty float y\nproperty float z\n"
    dtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        dtype += [("r", "u1"), ("g", "u1"), ("b", "u1")]
    rec = np.empty(n, dtype=dtype)
    rec["x"], rec["y"], rec["z"] = points[:, 0], points[:, 1], points[:, 2]
    if colors is not None:
        c = np.clip(np.rint(colors * 255), 0, 255).astype(np.uint8)
        rec["r"], rec["g"], rec["b"] = c[:, 0], c[:, 1], c[:, 2]
    header = f"ply\nformat binary_little_endian 1.0\nelement vertex {n}\n{props}end_header\n".encode()
    atomic_write_bytes(Path(path), header + rec.tobytes())


def read_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a PLY written by :func:`write_ply` → points (N, 3) float32, colours (N, 3) uint8 or None.

    Raises:
        MonobinoError: the file is missing or not such a PLY.
    """
    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    raw = path.read_bytes()
    try:
        end = raw.index(b"end_header\n") + len(b"end_header\n")
        header = raw[:end].decode()
        n = int(header.split("element vertex ")[1].split()[0])
    except (ValueError, IndexError, UnicodeDecodeError):
        raise MonobinoError(f"{path}: not a binary PLY point cloud") from None
    has_color = "red" in header
    dtype = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")] + ([("r", "u1"), ("g", "u1"), ("b", "u1")] if has_color else [])
    if len(raw) - end < n * np.dtype(dtype).itemsize:
        raise MonobinoError(f"{path}: truncated PLY")
    rec = np.frombuffer(raw[end:], dtype=dtype, count=n)
    pts = np.stack([rec["x"], rec["y"], rec["z"]], axis=-1)
    cols = np.stack([rec["r"], rec["g"], rec["b"]], axis=-1) if has_color else None
    return pts, cols
