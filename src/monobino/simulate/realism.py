"""A simulator that is not optimistic: the device renders as it really is, the pipeline is told the
rig its calibration measured.

``ideal`` is the simulator as it always was (the rendering rig is the rig file). ``typical`` and
``poor`` render through a rig that differs from the rig file by calibration errors of the sizes
below (each error drawn with a random sign from the device seed, the same for every scene of a
dataset, as one device's calibration is), with lens distortion rendered (and in the rig file, to
the calibration's accuracy), the reference wall off its nominal distance and tilted, and the dots
blurred by defocus away from the IR lens's focus distance and drawn as their footprints on slanted
surfaces. A capture records its level and the true
rig in ``realism.yaml``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import cv2
import numpy as np

from monobino.rig import Rig


@dataclass(frozen=True)
class Realism:
    """Calibration errors and optics of a simulated device. Pixel sizes are at 1280 px width."""

    focal_rel: float = 0.0
    """Focal length error, relative (each camera its own sign)."""
    principal_px: float = 0.0
    """Principal point error, pixels (each axis, each camera)."""
    baseline_mm: float = 0.0
    """Stereo baseline error along x, millimetres."""
    rotation_deg: float = 0.0
    """RGB–IR rotation error, degrees (about a random axis)."""
    projector_mm: float = 0.0
    """Projector offset error along x (B_m), millimetres."""
    z_ref_mm: float = 0.0
    """Reference wall distance error, millimetres."""
    tilt_deg: float = 0.0
    """Reference wall tilt that the rig file does not know, degrees."""
    k1: float = 0.0
    """Radial lens distortion of both cameras (OpenCV k1), rendered."""
    k1_error_rel: float = 0.0
    """Relative error of the k1 that the rig file gives."""
    focus_distance_m: float = 0.0
    """IR lens focus distance (0 = all in focus)."""
    defocus_px_m: float = 0.0
    """Dot blur per dioptre of defocus, pixels (sigma)."""
    dot_slant: bool = False
    """Dots drawn as their footprints on slanted surfaces (ellipses)."""


REALISM = {
    "ideal": Realism(),
    "typical": Realism(focal_rel=0.002, principal_px=1.0, baseline_mm=0.2, rotation_deg=0.03, projector_mm=0.2,
                       z_ref_mm=2.0, tilt_deg=0.5, k1=-0.05, k1_error_rel=0.02, focus_distance_m=1.0,
                       defocus_px_m=1.0, dot_slant=True),
    "poor": Realism(focal_rel=0.01, principal_px=4.0, baseline_mm=1.0, rotation_deg=0.15, projector_mm=1.0,
                    z_ref_mm=10.0, tilt_deg=2.0, k1=-0.15, k1_error_rel=0.1, focus_distance_m=0.8,
                    defocus_px_m=3.0, dot_slant=True),
}
"""The levels of ``monobino simulate --realism``."""


def device_rigs(nominal: Rig, level: Realism, seed: int) -> tuple[Rig, Rig]:
    """(the rig the device really is, the rig its calibration gives) for a nominal design.

    The rig file is ``nominal`` with the lens distortion as calibrated; the true device has the
    errors of ``level`` on top (the RGB camera stays the frame of reference).
    """
    if level == Realism():
        return nominal, nominal
    rng = np.random.default_rng(seed)
    sign = lambda: float(rng.choice([-1.0, 1.0]))  # noqa: E731
    s = nominal.rgb.width / 1280.0

    def lens(cam, k1):
        return replace(cam, dist=(k1, 0.0, 0.0, 0.0, 0.0))

    told = replace(nominal, rgb=lens(nominal.rgb, level.k1 * (1 + level.k1_error_rel * sign())),
                   ir=lens(nominal.ir, level.k1 * (1 + level.k1_error_rel * sign())))

    def true_cam(cam):
        f = 1 + level.focal_rel * sign()
        return replace(cam, fx=cam.fx * f, fy=cam.fy * f, cx=cam.cx + level.principal_px * s * sign(),
                       cy=cam.cy + level.principal_px * s * sign(), dist=(level.k1, 0.0, 0.0, 0.0, 0.0))

    T = nominal.T_ir_from_rgb.copy()
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    T[:3, :3] = cv2.Rodrigues(axis * np.deg2rad(level.rotation_deg))[0] @ T[:3, :3]
    T[0, 3] += level.baseline_mm / 1000 * sign()
    P = nominal.T_projector_from_ir.copy()
    P[0, 3] += level.projector_mm / 1000 * sign()
    phi = rng.uniform(0, 2 * np.pi)
    normal = cv2.Rodrigues(np.deg2rad(level.tilt_deg) * np.array([np.cos(phi), np.sin(phi), 0.0]))[0] @ [0, 0, 1.0]
    true = replace(nominal, rgb=true_cam(nominal.rgb), ir=true_cam(nominal.ir), T_ir_from_rgb=T, T_projector_from_ir=P,
                   reference_distance_m=nominal.reference_distance_m + level.z_ref_mm / 1000 * sign(),
                   reference_normal=normal)
    return true, told


def realism_record(name: str, level: Realism, true: Rig) -> dict:
    """What ``realism.yaml`` holds: the level, its values and the true rig."""
    from monobino.rig import rig_to_dict

    return {"level": name, **asdict(level), "true_rig": rig_to_dict(true)}
