"""The device: cameras, projector, their poses, the rig file and RGB–IR rectification."""

from monobino.rig.camera import PinholeCamera
from monobino.rig.rig import Projector, Rig
from monobino.rig.rigfile import TEMPLATE, load_rig, rig_from_dict, rig_summary, rig_to_dict, save_rig
from monobino.rig.presets import PRESETS, preset
from monobino.rig.rectify import Rectification, rectification

__all__ = [
    "PinholeCamera", "Projector", "Rig", "TEMPLATE", "load_rig", "save_rig", "rig_from_dict",
    "rig_summary", "rig_to_dict", "PRESETS", "preset", "Rectification", "rectification",
]
