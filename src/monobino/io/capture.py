"""The capture folder: what ``run`` reads and the simulator writes (the README's "capture" layout)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monobino.errors import MonobinoError, MonobinoWarning
from monobino.atomic import atomic_output_dir
from monobino.io.images import (image_size, read_depth_png, read_image, read_pfm, write_depth_png, write_image,
                                write_pfm)
from monobino.rig import Rig, load_rig, save_rig


@dataclass(eq=False)
class GroundTruth:
    """Ground truth of a capture. Disparities in pixels (rectified pair), depths in metres; NaN = unknown."""

    disparity: np.ndarray
    """(H, W) float32, RGB view."""
    depth_m: np.ndarray
    """(H, W) float32, RGB camera frame."""
    disparity_ir: np.ndarray | None = None
    """(H, W) float32, IR view (same sign: d = x_rgb - x_ir)."""
    depth_ir_m: np.ndarray | None = None
    """(H, W) float32, IR camera frame."""
    occluded: np.ndarray | None = None
    """(H, W) bool, RGB pixels whose surface point the IR camera does not see."""
    occluded_ir: np.ndarray | None = None
    """(H, W) bool, IR pixels whose surface point the RGB camera does not see."""


@dataclass(eq=False)
class Capture:
    """One frame of the device.

    Images are float32 in [0, 1]: ``rgb`` (H, W, 3) at the RGB camera's size; ``ir``, ``ir_off`` and
    ``reference`` (H_ir, W_ir) at the IR camera's size (the two may differ).
    """

    rgb: np.ndarray
    ir: np.ndarray
    reference: np.ndarray
    rig: Rig
    ir_off: np.ndarray | None = None
    gt: GroundTruth | None = None
    name: str = ""


def _mask(path: Path, size: tuple[int, int], size_of: str) -> np.ndarray:
    return read_image(path, size=size, size_of=size_of) > 0.5


def find_captures(root: Path) -> list[Path]:
    """Capture folders under ``root`` (``root`` itself if it is one), sorted."""
    root = Path(root)
    if not root.is_dir():
        raise MonobinoError(f"{root}: folder does not exist")
    if (root / "rig.yaml").exists():
        return [root]
    # Hidden folders are never captures (a staging .NAME.XXXX.partial, an editor's or a tool's own).
    found = sorted(p.parent for p in root.glob("*/rig.yaml") if not p.parent.name.startswith("."))
    if not found:
        raise MonobinoError(f"{root}: no capture folders (folders with a rig.yaml) found")
    return found


def _plausible_disparity(disp: np.ndarray, width: int) -> np.ndarray:
    """GT disparity with every value that no pixel of the image can have (not finite, <= 0, or at
    least the image's width) as NaN = unknown."""
    return np.where(np.isfinite(disp) & (disp > 0) & (disp < width), disp, np.nan).astype(np.float32)


GT_MODES = ("optional", "required")
"""What :func:`read_capture` asks of a capture's ground truth (``gt/``): ``"optional"`` (``run``, which
needs none): a ground-truth file that cannot be read is a warning and left out, as if absent;
``"required"`` (evaluation, training): ``gt/disparity.pfm`` must be there and every ``gt/`` file
readable, or the capture is refused."""


IMAGES = {"rgb.png": False, "ir.png": True, "reference.png": True, "ir_off.png": True}
"""The images of a capture folder, each with whether it is read as grey (``ir_off.png`` optional)."""


def capture_files(folder: str | Path) -> list[Path]:
    """Every file :func:`read_capture` may read in ``folder`` (some perhaps absent): ``rig.yaml``, the
    :data:`IMAGES` and each file in ``gt/``; what a result computed from the capture depends on."""
    folder = Path(folder)
    gt = folder / "gt"
    return ([folder / "rig.yaml"] + [folder / n for n in IMAGES]
            + (sorted(p for p in gt.iterdir() if p.is_file()) if gt.is_dir() else []))


def read_capture(folder: str | Path, gt: str = "optional") -> Capture:
    """Read a capture folder.

    Args:
        folder: the capture folder (README's "capture" layout).
        gt: one of :data:`GT_MODES`. Under ``"optional"`` each unreadable or wrongly sized ``gt/``
            file is reported as one :class:`~monobino.errors.MonobinoWarning` naming it (``CAPTURE/gt/depth.png:
            truncated PNG (no end marker); ground truth ignored``) and the capture is read without it
            (``gt`` is None when neither ``disparity.pfm`` nor ``depth.png`` is left).

    Raises:
        MonobinoError: the folder or a required file (``rig.yaml``, ``rgb.png``, ``ir.png``,
            ``reference.png``) is missing, an image is unreadable, or the images do not all have the
            rig's size; under ``gt="required"`` also a missing ``gt/disparity.pfm`` or any unreadable
            ground-truth file.
    """
    if gt not in GT_MODES:
        raise MonobinoError(f"gt: one of {', '.join(GT_MODES)}, got {gt!r}")
    folder = Path(folder)
    if not folder.is_dir():
        raise MonobinoError(f"{folder}: capture folder does not exist")
    rig = load_rig(folder / "rig.yaml")
    # Every image's size is read from its header and checked before any is decoded: rgb.png against
    # the RGB camera, the IR images against the IR camera (each may have its own size).
    present = {name: folder / name for name in IMAGES if name != "ir_off.png" or (folder / name).exists()}
    for name, path in present.items():
        got, want = image_size(path), (rig.rgb.size if name == "rgb.png" else rig.ir.size)
        if got != want:
            camera = "RGB" if name == "rgb.png" else "IR"
            raise MonobinoError(f"{path}: size {got[0]}x{got[1]} differs from the {camera} camera's image_size "
                                f"{want[0]}x{want[1]} in rig.yaml")
    images = {name: read_image(path, grey=IMAGES[name]) for name, path in present.items()}
    rgb = images["rgb.png"]
    if rgb.ndim == 2:
        rgb = np.repeat(rgb[..., None], 3, axis=2)
    ir, reference, ir_off = images["ir.png"], images["reference.png"], images.get("ir_off.png")
    return Capture(rgb, ir, reference, rig, ir_off, _read_ground_truth(folder / "gt", rig, gt), name=folder.name)


def _read_ground_truth(gt_dir: Path, rig: Rig, gt: str) -> GroundTruth | None:
    """The ground truth in ``gt_dir`` (None: no ``disparity.pfm`` nor ``depth.png``), read as ``gt``
    (:data:`GT_MODES`) asks."""
    if gt == "required" and not (gt_dir / "disparity.pfm").is_file():
        raise MonobinoError(f"{gt_dir / 'disparity.pfm'}: file not found (this needs the capture's ground truth)")

    def part(name: str, reader, size: tuple[int, int], camera: str):
        path = gt_dir / name
        if not path.exists():
            return None
        try:
            return reader(path, size, f"the {camera} camera's image_size")
        except (MonobinoError, OSError) as e:
            if gt == "required":
                raise
            what = str(e) if isinstance(e, MonobinoError) else f"{path}: cannot read ({e.strerror or e})"
            warnings.warn(MonobinoWarning(f"{what}; ground truth ignored"), stacklevel=4)
            return None

    w = rig.rgb.width
    disp = part("disparity.pfm", read_pfm, rig.rgb.size, "RGB")
    depth = part("depth.png", read_depth_png, rig.rgb.size, "RGB")
    if disp is None and depth is None:
        return None
    missing = np.full(rig.rgb.size[::-1], np.nan, np.float32)
    disp = _plausible_disparity(disp, w) if disp is not None else missing
    depth = depth if depth is not None else missing.copy()
    disp_ir = part("disparity_ir.pfm", read_pfm, rig.ir.size, "IR")
    if disp_ir is not None:
        disp_ir = _plausible_disparity(disp_ir, w)
    depth_ir = part("depth_ir.png", read_depth_png, rig.ir.size, "IR")
    occluded = part("occlusion.png", _mask, rig.rgb.size, "RGB")
    occluded_ir = part("occlusion_ir.png", _mask, rig.ir.size, "IR")
    return GroundTruth(disp, depth, disp_ir, depth_ir, occluded, occluded_ir)


def write_capture(capture: Capture, folder: str | Path, extra_text: dict[str, str] | None = None) -> None:
    """Write ``capture`` as a capture folder (8-bit images, PFM and mm-PNG ground truth), atomically;
    ``extra_text``: more text files by name (e.g. the simulator's ``realism.yaml``), in the same swap."""
    with atomic_output_dir(Path(folder), "capture") as stage:
        for name, text in (extra_text or {}).items():
            (stage / name).write_text(text)
        write_image(stage / "rgb.png", capture.rgb)
        write_image(stage / "ir.png", capture.ir)
        write_image(stage / "reference.png", capture.reference)
        if capture.ir_off is not None:
            write_image(stage / "ir_off.png", capture.ir_off)
        save_rig(capture.rig, stage / "rig.yaml")
        gt = capture.gt
        if gt is not None:
            (stage / "gt").mkdir()
            write_pfm(stage / "gt" / "disparity.pfm", np.where(np.isfinite(gt.disparity), gt.disparity, np.inf))
            write_depth_png(stage / "gt" / "depth.png", gt.depth_m)
            if gt.disparity_ir is not None:
                write_pfm(stage / "gt" / "disparity_ir.pfm", np.where(np.isfinite(gt.disparity_ir), gt.disparity_ir, np.inf))
            if gt.depth_ir_m is not None:
                write_depth_png(stage / "gt" / "depth_ir.png", gt.depth_ir_m)
            if gt.occluded is not None:
                write_image(stage / "gt" / "occlusion.png", gt.occluded.astype(np.float32))
            if gt.occluded_ir is not None:
                write_image(stage / "gt" / "occlusion_ir.png", gt.occluded_ir.astype(np.float32))
