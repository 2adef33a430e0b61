"""Middlebury 2005 / 2006 (``view1.png``, ``view5.png``, 8-bit ``disp1.png`` scaled by the image
size) and Middlebury 2014 (``im0.png``, ``im1.png``, ``disp0.pfm``, ``calib.txt``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.datasets.base import (SampleFiles, StereoCalibration, StereoDataset, read_disparity_pfm,
                                    read_disparity_png, read_middlebury_calib)
from monobino.errors import MonobinoError
from monobino.io.images import read_image

SIZE_SCALE = {"full": 1.0, "half": 2.0, "third": 3.0}
"""2005 / 2006: ``disp1.png`` holds ``disparity × factor`` of the image size it comes with."""


def _size_of(path: Path) -> str:
    for part in reversed(path.parts):
        low = part.lower()
        for size in ("third", "half", "full"):
            if low.startswith(size):
                return size
    # Full-size 2005/2006 images are 1240–1396 px wide, half 620–698, third 413–465.
    width = read_image(path).shape[1]
    return "full" if width > 1000 else "half" if width > 550 else "third"


class Middlebury2006Dataset(StereoDataset):
    """Scenes with ``view1.png``, ``view5.png`` and ``disp1.png`` (2005 and 2006 share the layout).

    Args:
        root: a folder of scene folders (e.g. ``ThirdSize/``) or one scene.
        size: ``"full"``, ``"half"``, ``"third"``, or None to infer from the folder names or image width.
    """

    kind = "Middlebury 2005/2006"

    def __init__(self, root: str | Path, size: str | None = None):
        if size is not None and size not in SIZE_SCALE:
            raise MonobinoError(f"size: 'full', 'half' or 'third', got {size!r}")
        self.size = size
        super().__init__(root)

    def _find(self, root: Path) -> list[SampleFiles]:
        return [SampleFiles(left=v, right=v.with_name("view5.png"), disparity=v.with_name("disp1.png"))
                for v in root.rglob("view1.png")]

    def _size(self, f: SampleFiles) -> str:
        return self.size or _size_of(f.left)

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        return read_disparity_png(f.disparity, SIZE_SCALE[self._size(f)])

    def _search_range(self, f: SampleFiles, calibration: StereoCalibration | None) -> int:
        # 8-bit disp1.png bounds the disparities of full-size images to 255 px: 256 / scale.
        return int(np.ceil(256 / SIZE_SCALE[self._size(f)] / 16) * 16)


class Middlebury2014Dataset(StereoDataset):
    """Scenes with ``im0.png``, ``im1.png``, ``disp0.pfm`` (inf = unknown) and ``calib.txt``."""

    kind = "Middlebury 2014"

    def _find(self, root: Path) -> list[SampleFiles]:
        return [SampleFiles(left=p, right=p.with_name("im1.png"), disparity=p.with_name("disp0.pfm"),
                            extra=(p.with_name("calib.txt"),)) for p in root.rglob("im0.png")]

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        return read_disparity_pfm(f.disparity)

    def _calibration(self, f: SampleFiles) -> StereoCalibration | None:
        return read_middlebury_calib(f.extra[0])
