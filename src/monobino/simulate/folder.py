"""``monobino simulate``: a folder of simulated captures (or a calibration folder) through one rig."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import yaml
from tqdm import tqdm

from monobino.atomic import output_folder
from monobino.errors import MonobinoError
from monobino.io.capture import write_capture
from monobino.io.images import read_image
from monobino.rig import Rig, load_rig
from monobino.simulate.calibration import render_calibration_set
from monobino.simulate.config import SimConfig
from monobino.simulate.realism import REALISM, device_rigs, realism_record
from monobino.simulate.render import render_reference, simulate_capture
from monobino.simulate.sequence import SEQUENCE_DIR, simulate_sequence, write_sequence


def simulate_folder(out: Path, rig: Rig, scenes: int = 20, seed: int = 0, cfg: SimConfig = SimConfig(),
                    realism: str = "ideal", calibrated: Path | None = None, sequence_frames: int = 0,
                    calibration_views: int = 0, inputs: tuple[Path, ...] = ()) -> str:
    """``monobino simulate``: ``scenes`` rooms (seeds ``seed``, ``seed + 1``, ...) rendered through
    ``rig`` into ``out/scene_SEED/`` capture folders (resumable: finished scenes are kept), or with
    ``calibration_views`` a calibration folder. ``realism``: how far the device is from its rig file
    (:data:`monobino.simulate.realism.REALISM`); ``calibrated``: a ``monobino calibrate`` folder whose rig
    and reference the captures carry; ``sequence_frames``: also that many frames under a moving
    pattern (``CAPTURE/sequence/``). ``inputs``: the files the command read (never overwritten).

    Returns:
        the line that says what was written.
    """
    if scenes < 1:
        raise MonobinoError(f"--scenes: must be >= 1, got {scenes}")
    if not 0 <= cfg.scene.textured_fraction <= 1:
        raise MonobinoError(f"--scene.textured-fraction: must be in [0, 1], got {cfg.scene.textured_fraction}")
    if sequence_frames < 0:
        raise MonobinoError(f"--sequence-frames: must be >= 0, got {sequence_frames}")
    level = REALISM[realism]
    true_rig, told = device_rigs(rig, level, cfg.pattern_seed)  # one device: its errors do not change per scene
    cfg = replace(cfg, focus_distance_m=level.focus_distance_m, defocus_px_m=level.defocus_px_m,
                  dot_slant=level.dot_slant)
    if calibration_views:
        output_folder(out, "calibration-images", inputs)
        render_calibration_set(true_rig, out, calibration_views, seed=seed, cfg=cfg)
        return (f"calibration folder {out}: {calibration_views} checkerboard views, 2 walls "
                f"(monobino calibrate {out} --out RIG_DIR)")
    reference = render_reference(true_rig, cfg)
    if calibrated is not None:
        told = load_rig(calibrated / "rig.yaml")
        reference = read_image(calibrated / "reference.png", grey=True)
        if (told.rgb.size, told.ir.size) != (rig.rgb.size, rig.ir.size):
            raise MonobinoError(f"{calibrated / 'rig.yaml'}: cameras of {told.rgb.size} and {told.ir.size}, the "
                                f"simulated device's are {rig.rgb.size} and {rig.ir.size}")
    output_folder(out, "captures", inputs)
    record = yaml.safe_dump(realism_record(realism, level, true_rig), sort_keys=False, default_flow_style=None)
    for i in tqdm(range(scenes), desc="simulate", unit="scene"):
        folder = out / f"scene_{seed + i:05d}"
        if sequence_frames:
            if realism != "ideal":
                raise MonobinoError("--realism: sequences are rendered ideal only")
            if len(list((folder / SEQUENCE_DIR).glob("right_*.png"))) != sequence_frames:
                write_sequence(simulate_sequence(rig, seed + i, sequence_frames, cfg, progress=True), folder)
        elif not (folder / "rig.yaml").exists():
            write_capture(simulate_capture(true_rig, seed + i, cfg, reference=reference, described_as=told), folder,
                          {"realism.yaml": record} if realism != "ideal" else None)
    return f"{scenes} captures in {out}"
