"""Reading and writing images: 8/16-bit PNG, PFM, depth PNG in millimetres."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from monobino.errors import MonobinoError
from monobino.atomic import atomic_write_bytes

# A truncated file is reported once, by us, as a one-line error: keep OpenCV's decoder messages quiet.
if hasattr(cv2, "setLogLevel"):
    cv2.setLogLevel(1)  # 1 = fatal only


def read_stored(path: str | Path) -> np.ndarray:
    """Decode an image file as stored: (H, W) or (H, W, C) uint8 / uint16 (colour in OpenCV's BGR order).

    Raises:
        MonobinoError: the file is missing, unreadable or truncated.
    """
    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    data = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise MonobinoError(f"{path}: unreadable or truncated image")
    return img


def read_image(path: str | Path, grey: bool = False) -> np.ndarray:
    """Read an 8- or 16-bit image as float32 in [0, 1].

    Args:
        path: the file.
        grey: convert colour to grey (OpenCV's BT.601 weights).

    Returns:
        (H, W) float32 if ``grey`` or the file is grey, else (H, W, 3) float32 RGB.

    Raises:
        MonobinoError: the file is missing, unreadable or truncated.
    """
    img = read_stored(path)
    if img.dtype == np.uint8:
        out = img.astype(np.float32) / 255.0
    elif img.dtype == np.uint16:
        out = img.astype(np.float32) / 65535.0
    else:
        raise MonobinoError(f"{path}: unsupported pixel type {img.dtype} (expected 8- or 16-bit)")
    if out.ndim == 3:
        out = out[..., :3][..., ::-1]
        if grey:
            out = rgb_to_grey(out)
        else:
            out = np.ascontiguousarray(out)
    return out


BT601_WEIGHTS = np.array([0.299, 0.587, 0.114])
"""Luma weights of R, G, B (ITU-R BT.601, as OpenCV's ``COLOR_RGB2GRAY``)."""


def rgb_to_grey(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB → (H, W) grey, same dtype and range (BT.601); an (H, W) image is returned as is."""
    if rgb.ndim == 2:
        return rgb
    return (rgb @ BT601_WEIGHTS.astype(rgb.dtype)).astype(rgb.dtype)


PNG_COMPRESSION = [cv2.IMWRITE_PNG_COMPRESSION, 1]
"""Fast zlib level: a third of the default's encoding time for files about 10% larger."""


def _encode_png(img: np.ndarray, path: Path) -> bytes:
    ok, buf = cv2.imencode(".png", img, PNG_COMPRESSION)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    return buf.tobytes()


def write_image(path: str | Path, img: np.ndarray, bits: int = 8) -> None:
    """Write a float image in [0, 1] ((H, W) or (H, W, 3) RGB) as an 8- or 16-bit PNG, atomically."""
    path = Path(path)
    scale, dtype = (255.0, np.uint8) if bits == 8 else (65535.0, np.uint16)
    # NaN → 0 and ±inf → 0 / full scale through the clip (cv2-free, and faster than nan_to_num).
    q = np.clip(np.rint(np.where(np.isnan(img), 0, img) * scale), 0, scale).astype(dtype)
    if q.ndim == 3:
        q = q[..., ::-1]
    atomic_write_bytes(path, _encode_png(q, path))


def write_depth_png(path: str | Path, depth_m: np.ndarray) -> None:
    """Write depth as uint16 millimetres, 0 = no depth (RealSense / Kinect / Open3D convention).

    Args:
        depth_m: (H, W) float, metres; NaN, inf or <= 0 = no depth. Depths beyond 65.535 m become 0.
    """
    path = Path(path)
    mm = np.where(np.isfinite(depth_m) & (depth_m > 0), np.rint(depth_m * 1000.0), 0.0)
    mm[mm > 65535] = 0
    atomic_write_bytes(path, _encode_png(mm.astype(np.uint16), path))


def read_depth_png(path: str | Path) -> np.ndarray:
    """Read a uint16-millimetre depth PNG → (H, W) float32 metres, NaN where 0."""
    img = read_stored(path)
    if img.dtype != np.uint16 or img.ndim != 2:
        raise MonobinoError(f"{path}: a depth PNG must be single-channel 16-bit (got {img.dtype}, {img.shape})")
    d = img.astype(np.float32) / 1000.0
    d[img == 0] = np.nan
    return d


def write_pfm(path: str | Path, data: np.ndarray) -> None:
    """Write a (H, W) float map as little-endian PFM (OpenCV's encoder), atomically."""
    path = Path(path)
    a = np.ascontiguousarray(data, dtype=np.float32)
    if a.ndim != 2:
        raise ValueError(f"{path}: write_pfm takes (H, W), got {a.shape}")
    ok, buf = cv2.imencode(".pfm", a)
    if not ok:
        raise OSError(f"{path}: PFM encoding failed")
    atomic_write_bytes(path, buf.tobytes())


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM file ('Pf' grey or 'PF' colour, the file's first channel kept) → (H, W) float32,
    top row first (OpenCV's decoder: either byte order).

    Raises:
        MonobinoError: missing file, not a PFM file, or truncated data.
    """
    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    raw = np.fromfile(path, dtype=np.uint8)
    img = cv2.imdecode(raw, cv2.IMREAD_UNCHANGED) if raw[:2].tobytes() in (b"Pf", b"PF") else None
    if img is None or img.dtype != np.float32:
        raise MonobinoError(f"{path}: not a PFM file, or truncated")
    # OpenCV returns colour as B, G, R: the file's first channel (R) is the last.
    return np.ascontiguousarray(img[..., -1] if img.ndim == 3 else img)
