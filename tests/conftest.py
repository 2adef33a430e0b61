import pytest

from monobino.rig import Rig, preset, save_rig
from monobino.simulate import SceneConfig, SimConfig, simulate_capture


def projector_right(rig: Rig) -> Rig:
    """The same rig with the projector 63 mm to the right of the IR camera (far side from the RGB camera)."""
    T = rig.T_projector_from_ir.copy()
    T[0, 3] = -abs(T[0, 3])
    return Rig(rig.rgb, rig.ir, rig.T_ir_from_rgb, T, rig.reference_distance_m, rig.projector)


@pytest.fixture(scope="session")
def tiny_rig() -> Rig:
    return preset("half").scaled(0.5)


@pytest.fixture(scope="session")
def tiny_capture(tiny_rig):
    return simulate_capture(tiny_rig, 3, SimConfig(scene=SceneConfig(textured_fraction=0.5)))


@pytest.fixture(scope="session")
def tiny_capture_dir(tmp_path_factory, tiny_capture):
    from monobino.io.capture import write_capture

    d = tmp_path_factory.mktemp("captures") / "scene_00003"
    write_capture(tiny_capture, d)
    return d


@pytest.fixture(scope="session")
def tiny_rig_file(tmp_path_factory, tiny_rig):
    p = tmp_path_factory.mktemp("rig") / "rig.yaml"
    save_rig(tiny_rig, p)
    return p
