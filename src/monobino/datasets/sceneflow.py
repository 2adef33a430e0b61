"""SceneFlow (FlyingThings3D, Driving, Monkaa): ``frames_<pass>/…/left/NNNN.png`` with
``disparity/…/left/NNNN.pfm`` (PFM rows stored bottom-to-top; disparity positive, left view)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.datasets.base import SampleFiles, StereoDataset, read_disparity_pfm


class SceneFlowDataset(StereoDataset):
    """Every ``left/*.png`` under ``ROOT/frames_cleanpass`` (or ``frames_finalpass``), any sub-layout.

    Args:
        root: the folder holding ``frames_cleanpass/`` and ``disparity/``.
        image_pass: ``"cleanpass"`` or ``"finalpass"``.
        split: ``"TRAIN"``, ``"TEST"`` or ``""`` for everything (FlyingThings3D has the split folders).
    """

    kind = "SceneFlow"

    def __init__(self, root: str | Path, image_pass: str = "cleanpass", split: str = ""):
        self.image_pass, self.split = image_pass, split
        super().__init__(root)

    def _find(self, root: Path) -> list[SampleFiles]:
        frames = root / f"frames_{self.image_pass}"
        base = frames / self.split if self.split else frames
        out = []
        for left in base.rglob("left/*.png"):
            rel = left.relative_to(frames)
            out.append(SampleFiles(left=left,
                                   right=left.parent.parent / "right" / left.name,
                                   disparity=(root / "disparity" / rel).with_suffix(".pfm")))
        return out

    def _disparity(self, f: SampleFiles) -> np.ndarray:
        return read_disparity_pfm(f.disparity)
