"""ETH3D two-view: ``<scene>/im0.png``, ``im1.png``, ``calib.txt`` and the training GT
``disp0GT.pfm`` (inf = unknown) with ``mask0nocc.png`` (255 = visible in both views)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.datasets.base import (SampleFiles, StereoCalibration, StereoDataset, read_disparity_pfm,
                                    read_middlebury_calib)
from monobino.io.images import read_image


class ETH3DDataset(StereoDataset):
    """Scenes with ``im0.png``; the GT may sit in the same folder or in ``gt_root/<scene>/``.

    Args:
        root: the images' folder (e.g. ``two_view_training``).
        gt_root: the GT folder (e.g. ``two_view_training_gt``); default ``root``.
        non_occluded: keep only pixels that ``mask0nocc.png`` marks as seen by both views.
    """

    kind = "ETH3D"
    num_disparities = 64
    """ETH3D's low-resolution two-view pairs have small disparities; its ``calib.txt`` declares none."""

    def __init__(self, root: str | Path, gt_root: str | Path | None = None, non_occluded: bool = False):
        self.gt_root = Path(gt_root) if gt_root is not None else None
        self.non_occluded = non_occluded
        super().__init__(root)

    def _find(self, root: Path) -> list[SampleFiles]:
        out = []
        for im0 in root.rglob("im0.png"):
            gt_dir = (self.gt_root or root) / im0.parent.relative_to(root)
            disp = gt_dir / "disp0GT.pfm"
            out.append(SampleFiles(left=im0, right=im0.with_name("im1.png"),
                                   disparity=disp if disp.exists() else None,
                                   extra=(im0.with_name("calib.txt"), gt_dir / "mask0nocc.png")))
        return out

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        d = read_disparity_pfm(f.disparity)
        if self.non_occluded and f.extra[1].exists():
            d[read_image(f.extra[1]) < 0.5] = np.nan
        return d

    def _calibration(self, f: SampleFiles) -> StereoCalibration | None:
        return read_middlebury_calib(f.extra[0]) if f.extra[0].is_file() else None
