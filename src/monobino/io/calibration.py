"""A calibration folder (the layout :mod:`monobino.simulate.calibration` writes and ``monobino
calibrate`` reads) → a rig and its reference image, with :mod:`monobino.rig.calibrate` doing the math."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

from monobino.atomic import atomic_output_dir, check_output
from monobino.errors import MonobinoError
from monobino.io.images import read_image, write_image
from monobino.rig import Rig, save_rig
from monobino.rig.calibrate import BoardConfig, CalibrationReport, calibrate_cameras, projector_centre, wall_plane


def calibrate_folder(folder: Path, board: BoardConfig) -> tuple[Rig, np.ndarray, CalibrationReport]:
    """A rig and its reference image from a calibration folder (layout: :mod:`monobino.simulate.calibration`).

    Returns:
        The rig, the reference image ((H, W) float32, the first wall's speckle image, or the mean of
        its several: a reference averaged over frames has less noise) and the report.
    """
    folder = Path(folder)
    report = CalibrationReport()
    stereo, walls = folder / "stereo", folder / "walls"
    if not stereo.is_dir():
        raise MonobinoError(f"{stereo}: missing (checkerboard views: stereo/rgb_NN.png and stereo/ir_NN.png)")
    views = []
    for rgb_path in sorted(stereo.glob("rgb_*.png")):
        ir_path = stereo / rgb_path.name.replace("rgb_", "ir_", 1)
        if not ir_path.exists():
            raise MonobinoError(f"{ir_path}: missing (the IR image of {rgb_path.name})")
        u8 = [np.rint(255 * read_image(p, grey=True)).astype(np.uint8) for p in (rgb_path, ir_path)]
        # Each camera keeps one size over all its views (the RGB and IR cameras may differ).
        for img, path, first in zip(u8, (rgb_path, ir_path), views[0][1:] if views else u8):
            if img.shape != first.shape:
                raise MonobinoError(f"{path}: {img.shape[1]}x{img.shape[0]}, the camera's other views are "
                                    f"{first.shape[1]}x{first.shape[0]}")
        views.append((rgb_path.stem.removeprefix("rgb_"), *u8))
    if not views:
        raise MonobinoError(f"{stereo}: no rgb_NN.png images")
    rgb, ir, T_ir_from_rgb = calibrate_cameras(views, board, report)
    wall_dirs = sorted(p for p in walls.iterdir() if p.is_dir()) if walls.is_dir() else []
    if len(wall_dirs) < 2:
        raise MonobinoError(f"{walls}: {len(wall_dirs)} walls; at least two (NAME/board.png and NAME/speckle.png each) "
                            "at different distances are needed, the first being the reference wall")
    planes, speckles = [], []
    for d in wall_dirs:
        shots = sorted(d.glob("speckle*.png"))  # speckle.png, or several (speckle_00.png, ...): averaged
        if not (d / "board.png").exists() or not shots:
            raise MonobinoError(f"{d / ('board.png' if shots else 'speckle.png')}: missing")
        n, z, rms = wall_plane(np.rint(255 * read_image(d / "board.png", grey=True)).astype(np.uint8), ir, board, str(d))
        report.walls[d.name] = {"distance_m": round(z, 5), "tilt_deg": round(float(np.degrees(np.arccos(n[2]))), 3),
                                "pnp_rms_px": round(rms, 4), "speckle_images": len(shots)}
        planes.append((n, n[2] * z))
        images = [read_image(p, grey=True) for p in shots]
        for p, img in zip(shots, images):
            if img.shape != (ir.height, ir.width):
                raise MonobinoError(f"{p}: {img.shape[1]}x{img.shape[0]}, the IR camera's views are {ir.width}x{ir.height}")
        speckles.append(np.mean(images, axis=0).astype(np.float32))
    c = projector_centre(speckles, planes, ir, [d.name for d in wall_dirs], report)
    T_projector_from_ir = np.eye(4)
    T_projector_from_ir[:3, 3] = -c  # the projector's axes taken parallel to the IR camera's
    n0, d0 = planes[0]
    rig = Rig(rgb, ir, T_ir_from_rgb, T_projector_from_ir, float(d0 / n0[2]), reference_normal=n0)
    return rig, speckles[0], report


def write_calibration(folder: Path, out: Path, board: BoardConfig) -> str:
    """``monobino calibrate``: :func:`calibrate_folder` of ``folder`` written to ``out`` (``rig.yaml``,
    ``reference.png``, ``calibration.json``) in one atomic replacement; each view left out is one line
    on stderr. Returns the summary line (RMS, focal lengths, baselines, the reference wall)."""
    folder, out = Path(folder), Path(out)
    if not folder.is_dir():
        raise MonobinoError(f"{folder}: not a folder")
    check_output(out, "calibration", (folder,))
    if min(board.corners) < 2 or board.square_mm <= 0:
        raise MonobinoError(f"--board: corners must be >= 2 and square-mm > 0, got {board.corners}, {board.square_mm}")
    rig, reference, report = calibrate_folder(folder, board)
    for name in report.views_without_board:
        print(f"monobino: {name}: the board is not found in both images; view left out", file=sys.stderr)
    for name in report.views_dropped:
        print(f"monobino: {name}: reprojection error {max(report.rms_px[name].values()):.2f} px stands out; view "
              "left out", file=sys.stderr)
    with atomic_output_dir(out, "calibration", (folder,)) as stage:
        save_rig(rig, stage / "rig.yaml")
        write_image(stage / "reference.png", reference)
        (stage / "calibration.json").write_text(json.dumps(asdict(report), indent=1, default=float))
    worst = max(report.rms_px.items(), key=lambda kv: max(kv[1].values()))
    return (f"{len(report.views_used)} views: stereo RMS {report.stereo_rms_px:.3f} px (worst view {worst[0]}: "
            f"{max(worst[1].values()):.3f} px); fx {rig.rgb.fx:.2f} / {rig.ir.fx:.2f} px, stereo baseline "
            f"{1000 * rig.stereo_baseline_m:.2f} mm, projector {1000 * rig.msl_baseline_m:.2f} mm "
            f"(y {1000 * rig.projector_centre_in_ir[1]:.2f}, z {1000 * rig.projector_centre_in_ir[2]:.2f} mm, fit "
            f"{report.projector_fit_rms_px:.2f} px), Z_ref {rig.reference_distance_m:.4f} m tilted "
            f"{rig.reference_tilt_deg:.2f} deg; wrote {out}")
