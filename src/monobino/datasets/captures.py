"""The project's own capture folders as a stereo dataset (rectified RGB left, IR right)."""

from __future__ import annotations

from pathlib import Path

from monobino.datasets.base import SampleFiles, StereoCalibration, StereoDataset, StereoSample
from monobino.errors import MonobinoError
from monobino.io.capture import capture_files, find_captures, read_capture
from monobino.rig import rectification


class CaptureDataset(StereoDataset):
    """Capture folders under ``root``; ``projector`` picks ``ir.png`` (on) or ``ir_off.png`` (off)."""

    kind = "capture"

    def __init__(self, root: str | Path, projector: str = "on"):
        if projector not in ("on", "off"):
            raise MonobinoError(f"projector: 'on' or 'off', got {projector!r}")
        self.projector = projector
        super().__init__(root)

    def _find(self, root: Path) -> list[SampleFiles]:
        return [SampleFiles(left=f / "rgb.png", right=f / "ir.png", disparity=f / "gt" / "disparity.pfm")
                for f in find_captures(root)]

    def inputs(self, i: int) -> list[Path]:
        return capture_files(self.files[i].left.parent)

    def load(self, i: int) -> StereoSample:
        cap = read_capture(self.files[i].left.parent)
        rect = rectification(cap.rig)
        ir = cap.ir if self.projector == "on" else cap.ir_off
        if ir is None:
            raise MonobinoError(f"{self.files[i].left.parent}: no ir_off.png (projector off)")
        disp = rect.rectify_rgb_map(cap.gt.disparity) if cap.gt is not None else None
        return StereoSample(rect.rectify_rgb(cap.rgb), rect.rectify_ir(ir), disp,
                            StereoCalibration(rect.focal_px, rect.baseline_m), cap.name)
