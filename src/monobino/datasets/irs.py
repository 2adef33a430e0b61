"""IRS (indoor robot stereo): ``<scene>/l_N.png``, ``r_N.png`` and the disparity ``d_N.exr``."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from monobino.datasets.base import SampleFiles, StereoDataset
from monobino.errors import MonobinoError

# OpenCV reads OpenEXR only when asked to, before its first EXR call.
os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
import cv2  # noqa: E402


def read_disparity_exr(path: Path) -> np.ndarray:
    """Disparity from an EXR (a grey ``Y`` channel, or the ``R`` channel of a colour one) → (H, W)
    float32, NaN = unknown (non-finite or non-positive)."""
    if not path.is_file():
        raise MonobinoError(f"{path}: file not found")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None or img.dtype.kind != "f":
        raise MonobinoError(f"{path}: unreadable OpenEXR file or not a float image")
    if img.ndim == 3:
        img = img[..., 2]  # OpenCV orders B, G, R: R is last
    d = img.astype(np.float32)
    return np.where(np.isfinite(d) & (d > 0), d, np.nan).astype(np.float32)


class IRSDataset(StereoDataset):
    """Every ``l_N.png`` under ``root`` with its ``r_N.png`` and ``d_N.exr``."""

    kind = "IRS"

    def _find(self, root: Path) -> list[SampleFiles]:
        out = []
        for left in root.rglob("l_*.png"):
            n = left.stem[2:]
            out.append(SampleFiles(left=left, right=left.with_name(f"r_{n}.png"),
                                   disparity=left.with_name(f"d_{n}.exr")))
        return out

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        return read_disparity_exr(f.disparity)
