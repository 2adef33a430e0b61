"""KITTI 2012 (``colored_0``, ``colored_1``, ``disp_occ``) and 2015 (``image_2``, ``image_3``,
``disp_occ_0``): 16-bit PNG disparity / 256, 0 = unknown; calibration from the projection matrices."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.datasets.base import (SampleFiles, StereoCalibration, StereoDataset, read_calibration_fields,
                                    read_disparity_png)
from monobino.errors import MonobinoError

LAYOUTS = {
    "2012": ("colored_0", "colored_1", "disp_occ", "calib", ("P2", "P3")),
    "2015": ("image_2", "image_3", "disp_occ_0", "calib_cam_to_cam", ("P_rect_02", "P_rect_03")),
}


def read_kitti_calib(path: Path, keys: tuple[str, str]) -> StereoCalibration:
    """Focal length and baseline from the left / right 3×4 projection matrices of a KITTI calibration file."""
    fields = read_calibration_fields(path, ":", keys)
    if any(len(fields[k]) != 12 for k in keys):
        raise MonobinoError(f"{path}: malformed projection matrix")
    p_left, p_right = (np.array(fields[k]).reshape(3, 4) for k in keys)
    f = p_left[0, 0]
    return StereoCalibration(focal_px=float(f), baseline_m=float((p_left[0, 3] - p_right[0, 3]) / f))


class KITTIDataset(StereoDataset):
    """The frames ``*_10.png`` (those with GT) of ``root`` (the ``training/`` folder or its parent).

    Args:
        root: dataset folder.
        year: ``"2012"`` or ``"2015"``.
    """

    def __init__(self, root: str | Path, year: str = "2015"):
        if year not in LAYOUTS:
            raise MonobinoError(f"KITTI year: '2012' or '2015', got {year!r}")
        self.year, self.kind = year, f"KITTI {year}"
        root = Path(root)
        super().__init__(root / "training" if (root / "training").is_dir() else root)

    def _find(self, root: Path) -> list[SampleFiles]:
        left_dir, right_dir, disp_dir, calib_dir, _ = LAYOUTS[self.year]
        out = []
        for left in (root / left_dir).glob("*_10.png"):
            calib = root / calib_dir / f"{left.stem[:-3]}.txt"
            out.append(SampleFiles(left=left, right=root / right_dir / left.name,
                                   disparity=root / disp_dir / left.name, extra=(calib,)))
        return out

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        return read_disparity_png(f.disparity, 256.0)

    def _calibration(self, f: SampleFiles) -> StereoCalibration | None:
        return read_kitti_calib(f.extra[0], LAYOUTS[self.year][4]) if f.extra[0].is_file() else None
