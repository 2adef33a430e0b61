"""Ray-cast indoor scenes through a rig into capture folders, with exact ground truth."""

from monobino.simulate.pattern import DotPattern, make_pattern
from monobino.simulate.config import SimConfig
from monobino.simulate.render import simulate_capture
from monobino.simulate.scene import Scene, SceneConfig, plane_scene, random_scene

__all__ = [
    "DotPattern", "make_pattern", "SimConfig", "simulate_capture", "Scene", "SceneConfig",
    "plane_scene", "random_scene",
]
