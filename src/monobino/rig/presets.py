"""Named rigs: the paper's prototype, a half-resolution version of it, and a RealSense D415 used as
this design's device (RGB and IR at their own sizes, a rotated and offset pair, a distorted colour lens)."""

from __future__ import annotations

import numpy as np

from monobino.errors import MonobinoError
from monobino.rig.camera import PinholeCamera
from monobino.rig.rig import Rig

# 4.0 mm lens over 3.75 um pixels.
_F_FULL = 4.0e-3 / 3.75e-6


def _prototype() -> Rig:
    cam = PinholeCamera(1280, 960, _F_FULL, _F_FULL, 639.5, 479.5)
    T_ir_from_rgb = np.eye(4)
    T_ir_from_rgb[0, 3] = -0.09414
    T_projector_from_ir = np.eye(4)
    T_projector_from_ir[0, 3] = 0.063
    return Rig(cam, cam, T_ir_from_rgb, T_projector_from_ir, 0.80)


def _d415() -> Rig:
    """An Intel RealSense D415 used as this design's device: its colour camera as the RGB camera and
    its left IR camera (no IR-cut filter, sees the emitter's dots) as the IR camera, each at its own
    native size; factory-like intrinsics, a 17.4 mm baseline with a vertical and a forward part and a
    0.6 degree rotation, the emitter about 27 mm to the IR camera's right, mild colour-lens distortion."""
    rgb = PinholeCamera(1920, 1080, 1387.5, 1386.2, 982.6, 565.3, (-0.05, 0.03, 0.0, 0.0, 0.0))
    ir = PinholeCamera(1280, 720, 896.0, 896.0, 634.6, 361.0)
    T_ir_from_rgb = np.eye(4)
    rvec = np.radians([0.3, 0.4, 0.3])  # 0.58 degrees in all
    T_ir_from_rgb[:3, :3] = _rotation(rvec)
    T_ir_from_rgb[:3, 3] = -(T_ir_from_rgb[:3, :3] @ np.array([0.01739, 0.00222, -0.00064]))
    T_projector_from_ir = np.eye(4)
    T_projector_from_ir[0, 3] = -0.027
    return Rig(rgb, ir, T_ir_from_rgb, T_projector_from_ir, 0.80)


def _rotation(rvec: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation by |rvec| radians about rvec."""
    theta = float(np.linalg.norm(rvec))
    k = rvec / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


PRESETS = {
    "full": _prototype,
    "half": lambda: _prototype().scaled(0.5),
    "d415": _d415,
    "d415-quarter": lambda: _d415().scaled(0.25),
}


def preset(name: str) -> Rig:
    """The rig called ``name``: ``full`` (the paper's prototype, 1280×960), ``half`` (640×480), ``d415``
    (RGB 1920×1080, IR 1280×720) or ``d415-quarter`` (the same at a quarter of the size: 480×270, 320×180)."""
    if name not in PRESETS:
        raise MonobinoError(f"preset: unknown '{name}' (choose from {', '.join(PRESETS)})")
    return PRESETS[name]()
