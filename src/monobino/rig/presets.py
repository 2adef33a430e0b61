"""Named rigs: the paper's prototype and a half-resolution version of it."""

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


PRESETS = {
    "full": _prototype,
    "half": lambda: _prototype().scaled(0.5),
}


def preset(name: str) -> Rig:
    """The rig called ``name``: ``full`` (the paper's prototype, 1280×960) or ``half`` (640×480)."""
    if name not in PRESETS:
        raise MonobinoError(f"preset: unknown '{name}' (choose from {', '.join(PRESETS)})")
    return PRESETS[name]()
