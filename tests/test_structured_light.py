import cv2
import numpy as np
import pytest

from monobino.rig import preset
from monobino.simulate import SimConfig, plane_scene, simulate_capture
from monobino.simulate.render import render_reference
from monobino.structured_light import (MSLConfig, depth_to_msl_disparity, detect_dots, msl_depth,
                                      msl_disparity_to_depth)

from conftest import projector_right


def test_eq1_round_trip_and_sign():
    z = np.array([0.5, 0.8, 1.3, 3.0], np.float32)
    d = depth_to_msl_disparity(z, 0.063, 1066.7, 0.8)
    assert d[1] == pytest.approx(0, abs=1e-4)
    assert d[0] < 0 < d[2] < d[3]  # farther than the reference wall: positive
    np.testing.assert_allclose(msl_disparity_to_depth(d, 0.063, 1066.7, 0.8), z, rtol=1e-5)
    assert d[3] == pytest.approx(0.063 * 1066.7 * (1 / 0.8 - 1 / 3.0), rel=1e-5)


def test_dot_detection_ignores_gain_offset_and_albedo_edges():
    rng = np.random.default_rng(0)
    img = np.full((60, 80), 0.2, np.float32)
    img[:, 40:] = 0.6  # an albedo edge: not a dot
    ys, xs = rng.integers(3, 57, 40), rng.integers(3, 77, 40)
    yy, xx = np.mgrid[:60, :80]
    for y, x in zip(ys, xs):
        img += 0.15 * np.exp(-((yy - y) ** 2 + (xx - x) ** 2) / (2 * 0.7**2)).astype(np.float32)
    img += rng.normal(0, 0.01, img.shape).astype(np.float32)
    on = detect_dots(img)
    np.testing.assert_array_equal(on, detect_dots(img * 0.5 + 0.1))
    assert on[ys, xs].mean() > 0.9  # every dot centre is found
    dots = np.zeros_like(on, bool)
    dots[ys, xs] = True
    near_dot = cv2.dilate(dots.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert on[~near_dot].mean() < 0.01  # neither noise nor the edge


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


def _reference_block_match(live, ref, t_min, n_hyp, r, uniqueness, lr_tol):
    """The matcher in a few lines of numpy: every cost of every pixel, then the same rules."""
    H, W = live.shape
    side = 2 * r + 1
    cost = np.zeros((H, W, n_hyp), np.int64)
    for k in range(n_hyp):
        c = np.arange(W) + t_min + k
        ref_k = np.where((c >= 0) & (c < W), ref[:, np.clip(c, 0, W - 1)], 2)
        diff = (live != ref_k).astype(np.int64)
        cost[:, :, k] = cv2.boxFilter(diff.astype(np.float64), -1, (side, side), normalize=False,
                                      borderType=cv2.BORDER_CONSTANT).round().astype(np.int64)
    kb = cost.argmin(-1)
    c0 = cost.min(-1)
    out = np.full((H, W), np.nan)
    for y in range(H):
        for x in range(W):
            k = kb[y, x]
            if k == 0 or k == n_hyp - 1:
                continue
            others = np.delete(cost[y, x], [k - 1, k, k + 1])
            c2 = others.min()
            if c2 == 0 or (c2 - c0[y, x]) < uniqueness * c2:
                continue
            # Left-right: the best live pixel of the reference column x + k (ties: the leftmost).
            col = x + k
            xs = col - np.arange(n_hyp)
            ok = (xs >= 0) & (xs < W)
            rc = cost[y, xs[ok], np.arange(n_hyp)[ok]]
            best = rc.min()
            x_best = xs[ok][rc == best].min()
            if lr_tol >= 0 and abs(x_best - x) > lr_tol:
                continue
            cm, cp = cost[y, x, k - 1], cost[y, x, k + 1]
            den = max(cm, cp) - c0[y, x]
            out[y, x] = k + (0.0 if den <= 0 else 0.5 * (cm - cp) / den) + t_min
    return out


@pytest.mark.parametrize("wide_keys", [False, True])
def test_the_matcher_equals_a_numpy_reference_implementation(wide_keys):
    from monobino.structured_light.match import block_match, pad_reference

    rng = np.random.default_rng(0)
    ref = (rng.random((30, 70)) < 0.15).astype(np.uint8)
    live = np.roll(ref, -7, axis=1)  # t = u_ref - u_live = 7 everywhere
    live[:, 35:] = np.roll(ref, -3, axis=1)[:, 35:]  # and 3 on the right half: an edge
    live[rng.random(live.shape) < 0.04] ^= 1  # a little noise
    t_min, n_hyp, r = -2, 14, 3
    fast, conf = block_match(live, pad_reference(ref, t_min, n_hyp, r), t_min, n_hyp, r, 1.0, 0.1, 1,
                             wide_keys=wide_keys)
    want = _reference_block_match(live, ref, t_min, n_hyp, r, 0.1, 1)
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(want))
    np.testing.assert_allclose(fast[np.isfinite(fast)], want[np.isfinite(want)], atol=1e-5)
    assert np.isfinite(fast).mean() > 0.6
    assert ((conf > 0) & (conf <= 1)).sum() == np.isfinite(fast).sum()


def test_left_right_check_removes_planted_wrong_matches():
    from monobino.structured_light.match import block_match, pad_reference

    rng = np.random.default_rng(1)
    ref = (rng.random((60, 120)) < 0.15).astype(np.uint8)
    live = np.roll(ref, -7, axis=1)  # the truth: t = 7
    # A planted patch: live pixels that look, slightly worse, like reference columns 30 px away,
    # which the true live pixels (7 px away, outside the patch) match exactly.
    patch = ref[20:40, 50:70].copy()
    patch[rng.random(patch.shape) < 0.03] ^= 1
    live[20:40, 20:40] = patch
    args = (pad_reference(ref, 0, 40, 4), 0, 40, 4, 1.0, 0.05)
    with_lr, _ = block_match(live, *args, lr_tolerance=1)
    without, _ = block_match(live, *args, lr_tolerance=-1)
    core = (slice(25, 35), slice(25, 35))
    assert np.nanmedian(without[core]) == pytest.approx(30, abs=0.5)  # the plant fools the forward match
    assert np.isnan(with_lr[core]).mean() > 0.9  # the reverse check removes it
    good = with_lr[45:55, 50:80]
    assert np.isfinite(good).mean() > 0.9 and np.nanmax(np.abs(good - 7)) < 0.5  # and keeps the truth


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


def _density_and_wrong(rig, scene, reference, sim=SimConfig(), config=MSLConfig()):
    from monobino.simulate.speckles import msl_coverage

    cap = simulate_capture(rig, 1, sim, scene=scene, reference=reference)
    res = msl_depth(cap.ir, cap.reference, rig, config)
    cover = msl_coverage(scene, rig, cap.gt.depth_ir_m, margin_px=10 * rig.ir.width // 1280)
    gt = depth_to_msl_disparity(cap.gt.depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    v = res.valid
    wrong = float(np.mean(~(np.abs(res.disparity[v] - gt[v]) <= 1.0))) if v.any() else 0.0
    return (v & cover).sum() / cover.sum(), wrong


# (preset, scene, least density): the structured-light issue's targets at 1280×960, with margin;
# at 640×480 at least what the previous matcher reached.
_WALLS = [
    ("full", "plain 1 m", 0.93), ("full", "plain 3 m", 0.88), ("full", "photo 1.5 m", 0.85),
    ("half", "plain 1 m", 0.95), ("half", "plain 3 m", 0.75), ("half", "photo 1.5 m", 0.85),
    ("half", "slanted 1.2 m", 0.88),
]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["full", "half"])
def test_walls_dense_and_right_at_both_presets(name):
    from monobino.simulate.scene import plane_scene as plane

    rig = preset(name)
    reference = render_reference(rig)
    scenes = {"plain 1 m": plane(1.0), "plain 3 m": plane(3.0), "photo 1.5 m": plane(1.5, textured="photo"),
              "slanted 1.2 m": plane(1.2, (0.5, 0.2, -1.0))}
    for p, case, least in _WALLS:
        if p != name:
            continue
        density, wrong = _density_and_wrong(rig, scenes[case], reference)
        assert density >= least, f"{name} {case}: density {density:.3f} < {least}"
        assert wrong <= 0.005, f"{name} {case}: {100 * wrong:.2f}% of the reported pixels off by > 1 px"


def test_projector_off_the_x_axis_is_rectified():
    from monobino.rig import Rig

    base = preset("half")
    T = base.T_projector_from_ir.copy()
    T[:3, 3] = [0.063, 0.002, 0.0015]  # 2 mm in y, 1.5 mm in z: rows drift by ~1 px at 3 m unrectified
    T[:3, :3] = cv2.Rodrigues(np.array([0.3, 1.0, 0.2]) * np.deg2rad(1.0))[0]  # and a rotated projector
    odd = Rig(base.rgb, base.ir, base.T_ir_from_rgb, T, base.reference_distance_m, base.projector)
    T_x = T.copy()
    T_x[1:3, 3] = 0  # the same images, the offset ignored
    ignored = Rig(base.rgb, base.ir, base.T_ir_from_rgb, T_x, base.reference_distance_m, base.projector)
    reference = render_reference(odd)
    for z, least in ((1.0, 0.9), (3.0, 0.7)):
        cap = simulate_capture(odd, 1, scene=plane_scene(z, (0.1, 0.0, -1.0)), reference=reference)
        ok = msl_depth(cap.ir, reference, odd)
        rel = np.abs(ok.depth_m[ok.valid] / cap.gt.depth_ir_m[ok.valid] - 1)
        # The same accuracy as the ideal rig's (test_msl_recovers_walls_and_slanted_planes).
        assert ok.density > least and np.median(rel) < 0.01, f"{z} m: density {ok.density:.2f}, error {np.median(rel):.4f}"
        if z == 1.0:
            # The rectified grid holds the whole IR image: its corners are matched too (a grid of the
            # IR image's size cropped them: 0.94 of the wall).
            assert ok.density > 0.98
            for corner in (ok.valid[:40, :40], ok.valid[:40, -40:], ok.valid[-40:, :40], ok.valid[-40:, -40:]):
                assert corner.mean() > 0.8
    bad = msl_depth(cap.ir, reference, ignored)  # at 3 m the dots are a pixel off their rows
    assert bad.density < ok.density - 0.3


def test_projector_offset_mostly_along_y_is_refused():
    from monobino.errors import MonobinoError
    from monobino.rig import Rig

    base = preset("half")
    T = base.T_projector_from_ir.copy()
    T[:3, 3] = [0.01, 0.06, 0.0]
    rig = Rig(base.rgb, base.ir, base.T_ir_from_rgb, T, base.reference_distance_m, base.projector)
    img = np.zeros((base.ir.height, base.ir.width), np.float32)
    with pytest.raises(MonobinoError, match="mostly along y or z"):
        msl_depth(img, img, rig)


def test_sparse_dots_are_matched_at_a_coarse_level_also_for_odd_sizes():
    from dataclasses import replace

    from monobino.rig import Rig, rig_from_dict, rig_to_dict
    from monobino.structured_light import prepare_reference

    base = preset("half")
    # A quarter of the dots: 12 px apart at 640×480, as the paper's prototype at 1280×960.
    rig = Rig(base.rgb, base.ir, base.T_ir_from_rgb, base.T_projector_from_ir, base.reference_distance_m,
              replace(base.projector, n_dots=2750, dot_sigma_px=2.0))
    cap = simulate_capture(rig, 1, scene=plane_scene(1.5, (0.2, 0.0, -1.0)))
    prep = prepare_reference(cap.reference, rig)
    assert prep.level == 1 and 10 < prep.dot_spacing_px < 14
    even = msl_depth(cap.ir, cap.reference, rig)
    d = rig_to_dict(rig)
    for cam in ("rgb", "ir"):
        d[cam]["width"], d[cam]["height"] = 639, 479
    odd_rig = Rig(*(getattr(rig_from_dict(d), f) for f in ("rgb", "ir", "T_ir_from_rgb", "T_projector_from_ir",
                                                            "reference_distance_m")), rig.projector)
    odd = msl_depth(cap.ir[:479, :639].copy(), cap.reference[:479, :639].copy(), odd_rig)
    assert even.density > 0.85 and odd.depth_m.shape == (479, 639)
    both = even.valid[:479, :639] & odd.valid
    assert both.mean() > 0.8
    assert np.median(np.abs(odd.depth_m[both] / even.depth_m[:479, :639][both] - 1)) < 1e-3
    gt = cap.gt.depth_ir_m
    assert np.median(np.abs(even.depth_m[even.valid] / gt[even.valid] - 1)) < 0.005


def test_a_tilted_reference_wall_gives_the_same_depth_once_the_rig_knows_its_plane(tmp_path):
    from dataclasses import replace

    from monobino.rig import load_rig, save_rig

    base = preset("half")
    n = cv2.Rodrigues(np.deg2rad(np.array([4.0, -8.0, 0.0])))[0] @ np.array([0.0, 0.0, 1.0])
    tilted = replace(base, reference_normal=n, reference_distance_m=0.85)
    assert abs(tilted.reference_tilt_deg - 8.9) < 0.1
    reference = render_reference(tilted)
    ideal_reference = render_reference(base)
    np.testing.assert_array_equal(ideal_reference, render_reference(replace(base, reference_normal=np.array([0, 0, 1.0]))))
    for z in (1.0, 2.0):
        cap = simulate_capture(tilted, 1, scene=plane_scene(z, (0.1, 0.0, -1.0)), reference=reference)
        gt = cap.gt.depth_ir_m
        known = msl_depth(cap.ir, reference, tilted)
        ideal = msl_depth(cap.ir, ideal_reference, base)  # an ideal device on the same scene
        rel = np.median(np.abs(known.depth_m[known.valid] / gt[known.valid] - 1))
        rel_ideal = np.median(np.abs(ideal.depth_m[ideal.valid] / gt[ideal.valid] - 1))
        assert known.density > ideal.density - 0.05 and rel < max(1.5 * rel_ideal, 0.003), (z, known.density, rel, rel_ideal)
        ignored = msl_depth(cap.ir, reference, base)  # the tilt ignored: a wall at 0.80 m assumed
        bias = np.median(np.abs(ignored.depth_m[ignored.valid] / gt[ignored.valid] - 1))
        assert bias > 5 * rel + 0.02, (z, bias, rel)
    # The plane travels in the rig file.
    path = tmp_path / "rig.yaml"
    save_rig(tilted, path)
    again = load_rig(path)
    np.testing.assert_allclose(again.reference_normal, n / np.linalg.norm(n), atol=1e-12)
    assert again.reference_distance_m == 0.85


def test_weak_matches_guide_without_changing_the_reported_depth_and_none_without_the_projector():
    from monobino.structured_light import MSLConfig

    rig = preset("half")
    cap = simulate_capture(rig, 5)  # a simulated room, neither a training nor a test seed
    gt = depth_to_msl_disparity(cap.gt.depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    no_guide = MSLConfig(weak_uniqueness=MSLConfig().uniqueness)
    for ir, projector in ((cap.ir, True), (cap.ir_off, False)):
        strict = msl_depth(ir, cap.reference, rig, no_guide)
        res = msl_depth(ir, cap.reference, rig)
        assert strict.guide_depth_m is None
        np.testing.assert_array_equal(res.depth_m, strict.depth_m)  # the weak matches are not reported
        if projector:
            guide = np.isfinite(res.guide_depth_m)
            assert not (res.valid & ~guide).any()  # the guide holds every reported depth
            new = guide & ~res.valid
            assert new.mean() > 0.05
            d = depth_to_msl_disparity(res.guide_depth_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
            # Measured: 0.568 of the pixels reported, 0.656 in the guide; 87% of the added ones within a
            # pixel (wrong matches would lie anywhere in the range).
            assert np.mean(np.abs(d[new] - gt[new]) <= 1.0) > 0.6
        else:
            assert res.guide_depth_m is None  # no dots seen, no guide


def test_faint_dots_and_bright_room_light_are_matched_on_contrast_normalised_ir():
    # Dots ~2.4 noise sigmas above a wall at 3 m (640×480), and a photograph on a wall whose
    # room-light texture in the IR image is ~4× brighter than its dots: the binary dots lose many
    # pixels, the contrast-normalised matching keeps them, without wrong answers.
    from dataclasses import replace

    rig = preset("half")
    reference = render_reference(rig)
    binary = replace(MSLConfig(), lcn_window=0.0)
    for scene, sim, least in ((plane_scene(3.0), SimConfig(), 0.95),
                              (plane_scene(1.5, textured="photo"), SimConfig(ir_ambient=1.6), 0.6)):
        d_bin, _ = _density_and_wrong(rig, scene, reference, sim, binary)
        density, wrong = _density_and_wrong(rig, scene, reference, sim)
        assert density >= least and density > d_bin + 0.08 and wrong < 0.005, (density, d_bin, wrong)
    # A frame without dots gets nothing from it either (its texture is not the pattern).
    cap = simulate_capture(rig, 1, scene=plane_scene(1.5, textured="photo"), reference=reference)
    assert msl_depth(cap.ir_off, reference, rig).density == 0.0


def test_lcn_match_finds_a_planted_shift_at_low_snr():
    from monobino.structured_light.lcn import lcn_match, local_contrast, pad_reference_lcn

    rng = np.random.default_rng(0)
    ref = np.zeros((80, 160), np.float32)
    ref[rng.integers(0, 80, 500), rng.integers(0, 160, 500)] = 1.0
    ref = cv2.GaussianBlur(ref, (0, 0), 0.8)
    shift = 7  # live column x sees reference column x + 7
    live = np.zeros_like(ref)
    live[:, :-shift] = ref[:, shift:]
    live = 0.2 * live / live.max() + 0.3 + rng.normal(0, 0.02, live.shape).astype(np.float32)  # peaks ~2.5 sigma
    t_min, n_hyp, r = -4, 24, 8
    padded, inv = pad_reference_lcn(local_contrast(ref, 5, 1e-3), t_min, n_hyp, r)
    todo = np.zeros(live.shape, bool)
    todo[20:60, 30:120] = True
    got, margin = lcn_match(local_contrast(live, 5, 0.02), padded, inv, t_min, n_hyp, r, 0.3, 0.15, todo)
    assert np.isnan(got[~todo]).all()
    ok = np.isfinite(got)
    assert ok[todo].mean() > 0.9 and np.abs(got[ok] - shift).max() < 0.5 and (margin[ok] > 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [301, 302, 303])
def test_edge_check_drops_window_fattening_next_to_objects(seed):
    # Table tops crowded with objects (640×480): the edge check makes structured light's pixels near
    # the ground truth's depth edges far more often right, and with the contrast-normalised matching
    # it answers more than the binary matcher alone, not more often wrong. The edge settings were
    # chosen on seed 300 (near-edge errors 0.47×, all errors 0.29× the unchecked matcher's); these
    # bounds leave that margin and hold on the other table tops.
    from dataclasses import replace

    from monobino.simulate import SceneConfig, random_scene

    rig = preset("half")
    reference = render_reference(rig)
    cap = simulate_capture(rig, seed, scene=random_scene(seed, SceneConfig(layout="tabletop")), reference=reference)
    gt = depth_to_msl_disparity(cap.gt.depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
    f = np.nan_to_num(gt, nan=-1e4)
    edge = np.zeros(gt.shape, np.uint8)
    edge[:, 1:] |= np.abs(np.diff(f, axis=1)) > 1
    edge[1:] |= np.abs(np.diff(f, axis=0)) > 1
    near = cv2.dilate(edge, np.ones((11, 11), np.uint8)) > 0
    stats = []
    for cfg in (replace(MSLConfig(), edge_window=0.0, lcn_window=0.0), replace(MSLConfig(), edge_window=0.0),
                MSLConfig()):
        res = msl_depth(cap.ir, reference, rig, cfg)
        bad = ~(np.abs(res.disparity - gt) <= 1.0)
        stats.append((res.density, bad[res.valid & near].mean(), bad[res.valid].mean()))
    (d_bin, _, all_bin), (_, near_unchecked, all_unchecked), (d, near, all_) = stats
    assert near < 0.7 * near_unchecked and all_ < 0.55 * all_unchecked, stats
    assert d > d_bin + 0.03 and all_ < all_bin, stats


def test_bad_lcn_and_edge_settings_are_refused():
    from monobino.errors import MonobinoError

    rig = preset("half")
    img = np.zeros((rig.ir.height, rig.ir.width), np.float32)
    for bad in (MSLConfig(lcn_window=-1.0), MSLConfig(lcn_floor=0.0), MSLConfig(edge_hole_px=0),
                MSLConfig(edge_window=-0.5)):
        with pytest.raises(MonobinoError, match="msl\\."):
            msl_depth(img, img, rig, bad)
