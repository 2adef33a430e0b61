"""The simulator's realism levels: calibration errors, lens distortion, defocus."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
import yaml

from monobino.cli import main
from monobino.io.capture import read_capture
from monobino.rig import load_rig, preset
from monobino.simulate import plane_scene, simulate_capture
from monobino.simulate.realism import REALISM, device_rigs
from monobino.simulate.speckles import render_dots
from monobino.simulate.pattern import make_pattern
from monobino.structured_light import msl_depth


def test_ideal_is_the_rig_file_and_writes_no_record(tmp_path):
    nominal = preset("half")
    true, told = device_rigs(nominal, REALISM["ideal"], 1234)
    assert true is nominal and told is nominal
    assert main(["simulate", "--out", str(tmp_path / "s"), "--scenes", "1", "--seed", "5"]) == 0
    folder = tmp_path / "s" / "scene_00005"
    assert not (folder / "realism.yaml").exists()
    ref = simulate_capture(nominal, 5)
    np.testing.assert_array_equal(read_capture(folder).ir, ref.ir)


@pytest.mark.slow
def test_typical_and_poor_render_a_device_that_differs_from_its_rig_file_by_the_stated_errors(tmp_path):
    nominal = preset("half")
    for name in ("typical", "poor"):
        lv = REALISM[name]
        assert main(["simulate", "--out", str(tmp_path / name), "--scenes", "1", "--seed", "3", "--realism", name]) == 0
        folder = tmp_path / name / "scene_00003"
        told = load_rig(folder / "rig.yaml")
        record = yaml.safe_load((folder / "realism.yaml").read_text())
        assert record["level"] == name and record["k1"] == lv.k1
        from monobino.rig import rig_from_dict

        true = rig_from_dict(record["true_rig"])
        assert abs(abs(true.rgb.fx / told.rgb.fx - 1) - lv.focal_rel) < 1e-9
        assert abs(abs(true.ir.cy - told.ir.cy) - lv.principal_px * 0.5) < 1e-9  # 640 px: half the 1280 px size
        assert abs(abs(true.reference_distance_m - told.reference_distance_m) - lv.z_ref_mm / 1000) < 1e-9
        assert abs(true.reference_tilt_deg - lv.tilt_deg) < 1e-6 and told.reference_tilt_deg == 0
        assert abs(abs(true.msl_baseline_m - told.msl_baseline_m) - lv.projector_mm / 1000) < 1e-9
        dR = true.T_ir_from_rgb[:3, :3] @ told.T_ir_from_rgb[:3, :3].T
        assert abs(np.degrees(np.linalg.norm(cv2.Rodrigues(dR)[0])) - lv.rotation_deg) < 1e-6
        assert true.rgb.dist[0] == lv.k1 and abs(told.rgb.dist[0] / lv.k1 - 1) <= lv.k1_error_rel + 1e-12
        assert nominal.rgb.fx == told.rgb.fx  # the rig file is the design, its lenses as calibrated


def test_rendered_lens_distortion_agrees_with_the_pipelines_undistortion():
    base = preset("half")
    rig = replace(base, rgb=replace(base.rgb, dist=(-0.1, 0.0, 0.0, 0.0, 0.0)),
                  ir=replace(base.ir, dist=(-0.1, 0.0, 0.0, 0.0, 0.0)))
    cap = simulate_capture(rig, 1, scene=plane_scene(1.5))
    # The ground truth of a distorted pixel is where its undistorted ray meets the wall z = 1.5.
    z = cap.gt.depth_m
    assert np.nanmax(np.abs(z - 1.5)) < 1e-6
    # Structured light undistorts the IR image and the reference: the wall comes back flat and dense.
    res = msl_depth(cap.ir, cap.reference, rig)
    ideal = msl_depth(*(lambda c: (c.ir, c.reference))(simulate_capture(base, 1, scene=plane_scene(1.5))), base)
    assert res.density > ideal.density - 0.05
    assert np.median(np.abs(res.depth_m[res.valid] - 1.5)) < 0.005
    # The distortion is really rendered: the same wall without it differs.
    assert np.mean(np.abs(cap.ir - simulate_capture(base, 1, scene=plane_scene(1.5)).ir)) > 0.005


def test_defocus_spreads_a_dot_without_adding_light():
    rig = preset("half")
    pattern = make_pattern(rig, 1234)
    wall = plane_scene(3.0)
    depth = np.full((rig.ir.height, rig.ir.width), 3.0)
    sharp = render_dots(wall, rig, pattern, depth)
    blurred = render_dots(wall, rig, pattern, depth, defocus=(0.8, 3.0))
    in_focus = render_dots(wall, rig, pattern, depth, defocus=(3.0, 3.0))
    np.testing.assert_allclose(in_focus, sharp)
    assert abs(blurred.sum() / sharp.sum() - 1) < 0.02
    assert blurred.max() < 0.6 * sharp.max()


def test_dots_follow_the_surface_they_land_on():
    """A DOE dot is a cone of fixed angle: round near the image centre on a wall facing the device,
    stretched where the surface slants (the projector and the camera see it from 63 mm apart) and,
    as any fixed-angle spot, radially towards the image borders."""
    from monobino.simulate.speckles import _footprints, dot_hits, splat_dots

    rig = preset("half")
    pattern = make_pattern(rig, 1234)
    sigma = rig.projector.dot_sigma_px * rig.ir.width / 1280
    slanted = (np.sin(np.radians(65)), 0.0, -np.cos(np.radians(65)))
    for normal in ((0.0, 0.0, -1.0), slanted):
        hits = dot_hits(plane_scene(1.2, normal), rig, pattern)
        u, v, _ = rig.ir.project_lens(hits[0] @ rig.T_ir_from_rgb[:3, :3].T + rig.T_ir_from_rgb[:3, 3])
        centre = hits[2] & (np.abs(u - rig.ir.cx) < 40) & (np.abs(v - rig.ir.cy) < 40)
        edge = hits[2] & (np.abs(u - rig.ir.cx) > 250) & (np.abs(v - rig.ir.cy) < 40)
        c_centre = _footprints(rig, hits, centre, rig.ir, rig.T_ir_from_rgb, sigma)
        ratio = np.median(c_centre[:, 0] / c_centre[:, 2])  # along x (the slant's direction) over along y
        if normal == slanted:
            assert abs(ratio - 1) > 0.05, ratio
        else:
            assert abs(ratio - 1) < 0.01 and abs(np.median(c_centre[:, 2]) / sigma**2 - 1) < 0.02, ratio
            c_edge = _footprints(rig, hits, edge, rig.ir, rig.T_ir_from_rgb, sigma)
            assert np.median(c_edge[:, 0] / c_edge[:, 2]) > 1.1  # radially stretched at the border
        depth = np.full((rig.ir.height, rig.ir.width), np.inf)
        img_round, img_slant = splat_dots(rig, hits, depth), splat_dots(rig, hits, depth, slant=True)
        assert abs(img_slant.sum() / img_round.sum() - 1) < 0.1


def test_dim_dots_and_crowded_table_tops():
    from monobino.simulate import SceneConfig, SimConfig, random_scene
    from monobino.simulate.render import render_reference

    rig = preset("half")
    reference = render_reference(rig)
    # --dot-gain scales the dots' light in the captures (not in the reference, the device's constant).
    scene = plane_scene(1.0)
    lit = [simulate_capture(rig, 1, SimConfig(dot_gain=g), scene=scene, reference=reference) for g in (1.0, 0.5)]
    gain = [float(np.mean(c.ir) - np.mean(c.ir_off)) for c in lit]
    assert 0.45 < gain[1] / gain[0] < 0.6, gain
    np.testing.assert_array_equal(lit[0].reference, lit[1].reference)
    # A table top: much of the view within 1.5 m and far more depth edges than a room.

    rays = rig.rgb.lens_rays()[::2, ::2]

    def edges_and_near(cfg):
        t = random_scene(300, cfg).intersect(np.zeros(3), rays.reshape(-1, 3))[0]
        d = np.where(np.isfinite(t), t * rays[..., 2].ravel(), np.nan).reshape(rays.shape[:2])
        f = np.nan_to_num(d, nan=0.0)
        step = (np.abs(np.diff(f, axis=1)) > 0.05 * f[:, 1:]).mean()
        return step, float(np.nanmean(d < 1.5))
    (room_edges, _), (table_edges, table_near) = edges_and_near(SceneConfig()), edges_and_near(SceneConfig(layout="tabletop"))
    assert table_edges > 2 * room_edges and table_near > 0.3, (room_edges, table_edges, table_near)
