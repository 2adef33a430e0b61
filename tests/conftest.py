import os

import pytest

REQUIRED = {w.strip() for w in os.environ.get("MONOBINO_REQUIRE", "").split(",") if w.strip()}
"""What this run must not skip (``MONOBINO_REQUIRE=chromium,realdata,root``, as ``.ci/run`` sets it for
what its machine has): a test skipped for a reason that names one of them fails instead."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.skipped and REQUIRED:
        reason = str(report.longrepr[-1] if isinstance(report.longrepr, tuple) else report.longrepr)
        hit = next((w for w in sorted(REQUIRED) if w in reason), None)
        if hit is not None:
            report.outcome = "failed"
            report.longrepr = f"skipped, but MONOBINO_REQUIRE names {hit!r}: {reason}"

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


@pytest.fixture(scope="session")
def tiny_middlebury2014(tmp_path_factory, tiny_capture):
    """The tiny capture as a Middlebury 2014 dataset (passive right image), twice: ``trainingQ/Art``
    and ``trainingH/Art`` (the same scene name in two sub-folders, as the real dataset has)."""
    from monobino.io.images import write_image, write_pfm

    root = tmp_path_factory.mktemp("mb2014")
    for sub in ("trainingQ", "trainingH"):
        scene = root / sub / "Art"
        write_image(scene / "im0.png", tiny_capture.rgb)
        write_image(scene / "im1.png", tiny_capture.ir_off)
        write_pfm(scene / "disp0.pfm", tiny_capture.gt.disparity)
        (scene / "calib.txt").write_text("cam0=[266.7 0 160; 0 266.7 120; 0 0 1]\ndoffs=0\nbaseline=94.14\nndisp=48\n")
    return root
