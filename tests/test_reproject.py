import numpy as np
import pytest

from monobino.reproject import depth_to_disparity, disparity_to_depth, forward_warp_depth, ir_depth_to_rgb, sample_hints
from monobino.rig.camera import PinholeCamera


def test_eq2_round_trip():
    z = np.array([0.4, 1.0, 5.0, np.nan], np.float32)
    d = depth_to_disparity(z, 0.09414, 533.33)
    assert d[1] == pytest.approx(0.09414 * 533.33, rel=1e-6)
    np.testing.assert_allclose(disparity_to_depth(d, 0.09414, 533.33), z, rtol=1e-6)


def test_zbuffer_keeps_the_nearer_surface():
    cam = PinholeCamera(8, 6, 10.0, 10.0, 3.3, 2.2)
    # Two points on the same ray (same pixel), the far one written last.
    ray = np.array([0.1, -0.05, 1.0])
    pts = np.stack([ray * 1.0, ray * 3.0])
    depth = forward_warp_depth(pts, cam, fill_cracks=False)
    u, v = 4, 2  # (4.3, 1.7) rounds to the nearest pixel
    assert depth[v, u] == pytest.approx(1.0)
    assert np.isnan(depth).sum() == depth.size - 1
    depth = forward_warp_depth(pts[::-1], cam, fill_cracks=False)
    assert depth[v, u] == pytest.approx(1.0)


def test_holes_stay_holes_and_cracks_close():
    cam = PinholeCamera(20, 10, 10.0, 10.0, 9.5, 4.5)
    u, v = np.meshgrid(np.arange(20.0), np.arange(10.0))
    keep = ~((u == 7) & (v == 4))  # a one-pixel crack
    keep &= ~((u >= 12) & (u <= 16))  # a 5-pixel-wide hole
    z = 2.0
    pts = np.stack([(u[keep] - 9.5) / 10 * z, (v[keep] - 4.5) / 10 * z, np.full(keep.sum(), z)], -1)
    d = forward_warp_depth(pts, cam)
    assert d[4, 7] == pytest.approx(2.0)
    assert np.isnan(d[:, 13:16]).all()


def test_reprojection_matches_simulated_rgb_ground_truth(tiny_capture):
    cap = tiny_capture
    z = ir_depth_to_rgb(cap.gt.depth_ir_m, cap.rig)
    gt = cap.gt.depth_m
    visible = ~cap.gt.occluded
    both = np.isfinite(z) & visible
    assert both.sum() > 0.97 * visible.sum()
    rel = np.abs(z[both] / gt[both] - 1)
    assert np.median(rel) < 1e-3 and np.mean(rel > 0.01) < 0.01
    # Occluded RGB pixels (seen by the RGB camera only) are not filled from the background.
    occ = cap.gt.occluded
    assert np.mean(np.isfinite(z[occ]) & (np.abs(z[occ] / gt[occ] - 1) > 0.05)) < 0.05


def test_hint_sampling_fraction_and_values():
    d = np.full((100, 100), np.nan, np.float32)
    d[:, :60] = 30.0
    h = sample_hints(d, 0.1, seed=1)
    assert np.isfinite(h).sum() == 600
    assert np.all(h[np.isfinite(h)] == 30.0) and np.isnan(h[:, 60:]).all()
    assert np.array_equal(np.isfinite(h), np.isfinite(sample_hints(d, 0.1, seed=1)))


def test_a_surface_missing_from_the_ir_map_does_not_let_the_background_through():
    # A 1 m object before a 3 m wall, its right half missing from the IR depth (as a structured
    # light that left an edge out): in the RGB view the wall must not show where the RGB camera
    # sees the object, whichever way the baseline runs.
    from monobino.rig import preset

    rig = preset("half")
    h, w = rig.ir.height, rig.ir.width
    full = np.full((h, w), 3.0, np.float32)
    full[200:280, 250:330] = 1.0
    holey = full.copy()
    holey[200:280, 290:330] = np.nan
    truth = ir_depth_to_rgb(full, rig, hole_len_px=0)
    for hole_len, leaks in ((0, True), (None, False)):
        got = ir_depth_to_rgb(holey, rig, hole_len_px=hole_len)
        leak = (truth < 1.5) & (got > 2.0)
        assert leak.any() == leaks, (hole_len, leak.sum())
    # Where nothing is missing the occluders change nothing.
    np.testing.assert_array_equal(ir_depth_to_rgb(full, rig), truth)


def test_reprojection_into_a_distorted_rgb_camera_and_back():
    """A rotated rig with two image sizes and RGB lens distortion (d415-quarter): the IR ground truth
    moved into the distorted RGB image matches the RGB ground truth, and looking the IR map up again
    at those RGB pixels gives back the IR depth of the same points."""
    from monobino.reproject import sample_ir_at_rgb
    from monobino.rig import preset
    from monobino.simulate import SceneConfig, SimConfig, simulate_capture

    rig = preset("d415-quarter")
    assert rig.rgb.has_distortion and rig.rgb.size != rig.ir.size
    cap = simulate_capture(rig, 4, SimConfig(scene=SceneConfig(textured_fraction=0.0)))
    z = ir_depth_to_rgb(cap.gt.depth_ir_m, rig)
    gt = cap.gt.depth_m
    visible = ~cap.gt.occluded & np.isfinite(gt)
    both = np.isfinite(z) & visible
    assert both.sum() > 0.8 * visible.sum()  # the IR camera sees less of the room than the RGB one
    rel = np.abs(z[both] / gt[both] - 1)
    assert np.median(rel) < 1e-3 and np.mean(rel > 0.01) < 0.01
    back = sample_ir_at_rgb(cap.gt.depth_ir_m, gt, rig)  # IR z of the IR pixel each RGB point lands on
    pts = np.isfinite(back) & visible
    assert pts.mean() > 0.5 * visible.mean()
    # The same surface seen from the IR camera: its IR z differs from the RGB z by the rig's offset only.
    assert np.median(np.abs(back[pts] - gt[pts])) < 0.05
