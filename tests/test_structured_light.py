import numpy as np
import pytest

from monobino.rig import preset
from monobino.simulate import plane_scene, simulate_capture
from monobino.simulate.render import render_reference
from monobino.structured_light import binarize, depth_to_msl_disparity, msl_depth, msl_disparity_to_depth

from conftest import projector_right


def test_eq1_round_trip_and_sign():
    z = np.array([0.5, 0.8, 1.3, 3.0], np.float32)
    d = depth_to_msl_disparity(z, 0.063, 1066.7, 0.8)
    assert d[1] == pytest.approx(0, abs=1e-4)
    assert d[0] < 0 < d[2] < d[3]  # farther than the reference wall: positive
    np.testing.assert_allclose(msl_disparity_to_depth(d, 0.063, 1066.7, 0.8), z, rtol=1e-5)
    assert d[3] == pytest.approx(0.063 * 1066.7 * (1 / 0.8 - 1 / 3.0), rel=1e-5)


def test_binarize_is_brightness_invariant():
    rng = np.random.default_rng(0)
    img = rng.random((40, 50)).astype(np.float32) * 0.5
    np.testing.assert_array_equal(binarize(img, 9), binarize(img * 0.5 + 0.2, 9))


def _check_plane(rig, depth, normal, reference):
    cap = simulate_capture(rig, 1, scene=plane_scene(depth, normal), reference=reference)
    res = msl_depth(cap.ir, cap.reference, rig)
    gt_z = cap.gt.depth_ir_m
    gt_d = depth_to_msl_disparity(gt_z, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    v = res.valid
    assert v.mean() > 0.5, f"density {v.mean():.2f} at {depth} m"
    rms = np.sqrt(np.mean((res.disparity[v] - gt_d[v]) ** 2))
    rel = np.mean(np.abs(res.depth_m[v] / gt_z[v] - 1))
    assert rms < 0.2, f"disparity RMS {rms:.3f} px at {depth} m, normal {normal}"
    assert rel < 0.01, f"mean relative depth error {rel:.4f} at {depth} m"


@pytest.mark.parametrize("side", ["left", "right"])
def test_msl_recovers_walls_and_slanted_planes(side):
    rig = preset("half")
    if side == "right":
        rig = projector_right(rig)
    assert rig.msl_shift_sign == (1 if side == "left" else -1)
    reference = render_reference(rig)
    for depth in (0.6, 0.9, 1.4):
        _check_plane(rig, depth, (0.0, 0.0, -1.0), reference)
    for normal in ((0.35, 0.0, -1.0), (-0.2, 0.3, -1.0)):
        _check_plane(rig, 1.0, normal, reference)


def test_msl_sign_comes_from_the_rig():
    rig = preset("half")
    cap = simulate_capture(rig, 1, scene=plane_scene(1.2))
    wrong = projector_right(rig)  # the same images, told the projector is on the other side
    ok = msl_depth(cap.ir, cap.reference, rig)
    bad = msl_depth(cap.ir, cap.reference, wrong)
    assert ok.density > 0.5
    assert np.nanmedian(ok.depth_m) == pytest.approx(1.2, rel=0.01)
    assert not (bad.density > 0.5 and abs(np.nanmedian(bad.depth_m) - 1.2) < 0.05)


def test_no_speckles_no_depth():
    rig = preset("half")
    cap = simulate_capture(rig, 2, scene=plane_scene(1.0))
    assert msl_depth(cap.ir_off, cap.reference, rig).density < 0.02
