"""Reading and writing images: 8/16-bit PNG, PFM, depth PNG in millimetres."""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np

from monobino.errors import MonobinoError
from monobino.atomic import atomic_write_bytes

# A truncated file is reported once, by us, as a one-line error: keep OpenCV's decoder messages quiet.
if hasattr(cv2, "setLogLevel"):
    cv2.setLogLevel(1)  # 1 = fatal only


MAX_PIXELS = 2**26
"""Largest image read, pixels (8192 x 8192): a header that claims more is refused before decoding."""
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def image_size(path: str | Path) -> tuple[int, int]:
    """(width, height) of an image file from its header alone, without decoding it.

    Raises:
        MonobinoError: the file is missing, not an image, or claims more than :data:`MAX_PIXELS`.
    """
    from PIL import Image

    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                w, h = im.size
    except Image.DecompressionBombError:
        raise MonobinoError(f"{path}: the image claims more than {MAX_PIXELS} pixels; refused") from None
    except Exception:  # a hostile header can make a decoder raise anything: it is not an image
        raise MonobinoError(f"{path}: not an image file, or unreadable") from None
    if w <= 0 or h <= 0 or w * h > MAX_PIXELS:
        raise MonobinoError(f"{path}: the image claims {w}x{h} pixels (at most {MAX_PIXELS} are read); refused")
    return w, h


def read_stored(path: str | Path, size: tuple[int, int] | None = None, size_of: str = "") -> np.ndarray:
    """Decode an image file as stored: (H, W) or (H, W, C) uint8 / uint16 (colour in OpenCV's BGR order).

    The header is read first (:func:`image_size`): an image larger than :data:`MAX_PIXELS`, or
    not of ``size`` when one is given, is refused before it is decoded.

    Args:
        path: the file.
        size: the (width, height) it must have, or None.
        size_of: what ``size`` is, for the message (e.g. ``"rig.yaml image_size"``).

    Raises:
        MonobinoError: the file is missing, unreadable, truncated, too large or not of ``size``.
    """
    path = Path(path)
    w, h = image_size(path)
    if size is not None and (w, h) != tuple(size):
        raise MonobinoError(f"{path}: size {w}x{h} differs from {size_of or 'the expected size'} {size[0]}x{size[1]}")
    data = np.fromfile(path, dtype=np.uint8)
    # A truncated PNG or JPEG is refused here, before libpng / libjpeg print their own complaint
    # (and libjpeg returns half an image).
    if data[:8].tobytes() == b"\x89PNG\r\n\x1a\n" and data[-12:].tobytes() != _PNG_END:
        raise MonobinoError(f"{path}: truncated PNG (no end marker)")
    if data[:2].tobytes() == b"\xff\xd8" and b"\xff\xd9" not in data[-64:].tobytes():
        raise MonobinoError(f"{path}: truncated JPEG (no end marker)")
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        raise MonobinoError(f"{path}: unreadable or truncated image")
    return img


def read_image(path: str | Path, grey: bool = False, size: tuple[int, int] | None = None,
               size_of: str = "") -> np.ndarray:
    """Read an 8- or 16-bit image as float32 in [0, 1].

    Args:
        path: the file.
        grey: convert colour to grey (OpenCV's BT.601 weights).
        size: the (width, height) it must have (checked from the header, before decoding), or None.
        size_of: what ``size`` is, for the message.

    Returns:
        (H, W) float32 if ``grey`` or the file is grey, else (H, W, 3) float32 RGB.

    Raises:
        MonobinoError: the file is missing, unreadable or truncated.
    """
    img = read_stored(path, size, size_of)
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


def read_depth_png(path: str | Path, size: tuple[int, int] | None = None, size_of: str = "") -> np.ndarray:
    """Read a uint16-millimetre depth PNG → (H, W) float32 metres, NaN where 0 (``size``: as :func:`read_stored`)."""
    img = read_stored(path, size, size_of)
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


def _header_tokens(head: bytes, n: int) -> tuple[list[bytes], int]:
    """The first ``n`` whitespace-separated tokens of a header and the offset just past the single
    whitespace byte that ends the last one (where a PFM's data starts)."""
    tokens, i = [], 0
    while len(tokens) < n and i < len(head):
        while i < len(head) and head[i : i + 1].isspace():
            i += 1
        j = i
        while j < len(head) and not head[j : j + 1].isspace():
            j += 1
        if j > i:
            tokens.append(head[i:j])
        i = j
    return tokens, i + 1


def read_pfm(path: str | Path, size: tuple[int, int] | None = None, size_of: str = "") -> np.ndarray:
    """Read a PFM file ('Pf' grey or 'PF' colour, the file's first channel kept) → (H, W) float32,
    top row first, either byte order (a negative scale is little-endian).

    The header is checked against the file's length (and ``size``, when given) before anything
    is allocated.

    Raises:
        MonobinoError: missing file, not a PFM file, a header claiming an impossible or too large
            size, truncated data, or not of ``size``.
    """
    path = Path(path)
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    with open(path, "rb") as f:
        head = f.read(256)
        fields, offset = _header_tokens(head, 4)
        try:
            kind, w, h, scale = fields[0], int(fields[1]), int(fields[2]), float(fields[3])
        except (IndexError, ValueError):
            raise MonobinoError(f"{path}: not a PFM file (header 'Pf W H SCALE')") from None
        if kind not in (b"Pf", b"PF") or not np.isfinite(scale) or scale == 0:
            raise MonobinoError(f"{path}: not a PFM file (header 'Pf W H SCALE')")
        if w <= 0 or h <= 0 or w * h > MAX_PIXELS:
            raise MonobinoError(f"{path}: the PFM header claims {w}x{h} pixels; refused")
        if size is not None and (w, h) != tuple(size):
            raise MonobinoError(f"{path}: size {w}x{h} differs from {size_of or 'the expected size'} "
                                f"{size[0]}x{size[1]}")
        channels = 3 if kind == b"PF" else 1
        n = w * h * channels
        f.seek(offset)
        raw = f.read(4 * n + 1)
    if len(raw) < 4 * n:
        raise MonobinoError(f"{path}: truncated PFM data ({len(raw)} of {4 * n} bytes)")
    data = np.frombuffer(raw[: 4 * n], dtype="<f4" if scale < 0 else ">f4").reshape(h, w, channels)
    # PFM stores the bottom row first.
    return np.ascontiguousarray(data[::-1, :, 0], dtype=np.float32)
