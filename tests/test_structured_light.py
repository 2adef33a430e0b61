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


def test_the_16_and_32_bit_matchers_agree_exactly():
    from monobino.structured_light.match import block_match, pad_reference

    rng = np.random.default_rng(0)
    ref = (rng.random((40, 90)) < 0.3).astype(np.uint8)
    live = np.roll(ref, -7, axis=1)  # t = u_ref - u_live = 7 everywhere
    live[rng.random(live.shape) < 0.05] ^= 1  # a little noise
    b = pad_reference(ref, 0, 20, 4)
    fast = block_match(live, b, 0, 20, 4, 0.4, 0.1)
    wide = block_match(live, b, 0, 20, 4, 0.4, 0.1, wide_keys=True)
    np.testing.assert_array_equal(fast, wide)
    core = fast[6:-6, 6:-30]
    assert np.isfinite(core).mean() > 0.9 and np.nanmax(np.abs(core - 7)) < 0.5


def test_speckle_filter_takes_shift_ranges_beyond_int16_times_16():
    from monobino.structured_light.msl import remove_speckles

    shift = np.full((30, 30), 2500.0, np.float32)  # ×16 would overflow int16
    shift[10:12, 10:12] = 2900.0  # a 4-pixel blob 400 px off its surroundings
    shift[0, 0] = np.nan
    drop = remove_speckles(shift, t_min=2000, n_hyp=3000, max_size=10, max_step_px=1.0)
    assert drop[10:12, 10:12].all() and drop.sum() == 4
    assert not remove_speckles(shift, 2000, 3000, 3, 1.0).any()  # blob larger than max_size: kept


def test_lens_distortion_of_the_ir_camera_is_undone():
    import cv2

    from monobino.rig import rig_from_dict, rig_to_dict

    rig = preset("half")
    cap = simulate_capture(rig, 1, scene=plane_scene(1.1, (0.2, 0.0, -1.0)))
    d = rig_to_dict(rig)
    d["ir"]["dist"] = [-0.12, 0.03, 0.0, 0.0, 0.0]
    distorted = rig_from_dict(d)
    K, D = distorted.ir.K, distorted.ir.D
    h, w = cap.ir.shape
    # A distorted image: each distorted pixel shows what the ideal camera saw at its undistorted position.
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    und = cv2.undistortPoints(np.stack([u.ravel(), v.ravel()], -1)[:, None], K, D, P=K).reshape(h, w, 2)
    maps = und[..., 0].astype(np.float32), und[..., 1].astype(np.float32)
    warp = lambda img: cv2.remap(img, *maps, cv2.INTER_LINEAR)  # noqa: E731
    ideal = msl_depth(cap.ir, cap.reference, rig)
    undone = msl_depth(warp(cap.ir), warp(cap.reference), distorted)
    ignored = msl_depth(warp(cap.ir), warp(cap.reference), rig)  # the same images, distortion not modelled

    def error(res):  # median relative depth difference to the ideal camera's result, pixel for pixel
        both = ideal.valid & res.valid
        return np.median(np.abs(res.depth_m[both] / ideal.depth_m[both] - 1))

    # The result lies on the undistorted grid, so it matches the ideal camera's pixel for pixel.
    assert undone.density > ideal.density - 0.03 and error(undone) < 0.004
    assert error(ignored) > 3 * error(undone)  # the test can tell: not modelling the lens is worse
