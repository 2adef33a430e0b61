"""``monobino calibrate`` on calibration images rendered through a known rig."""

import shutil
from dataclasses import replace

import cv2
import numpy as np
import pytest

from monobino.atomic import MARKER
from monobino.cli import main
from monobino.io.images import read_image, write_image
from monobino.rig import load_rig, preset
from monobino.io.calibration import calibrate_folder
from monobino.rig.calibrate import BoardConfig
from monobino.simulate.calibration import render_calibration_set


@pytest.fixture(scope="module")
def true_rig():
    """The half preset with the IR camera slightly rotated and shifted, a larger IR focal length and
    a projector a little off the x axis: nothing a calibration could get right by assuming it."""
    base = preset("half")
    T = base.T_ir_from_rgb.copy()
    T[:3, :3] = cv2.Rodrigues(np.deg2rad(np.array([0.3, -0.5, 0.2])))[0]
    T[:3, 3] = [-0.0935, 0.0012, -0.0008]
    P = base.T_projector_from_ir.copy()
    P[:3, 3] = [0.061, 0.0015, 0.001]
    ir = replace(base.ir, fx=545.0, fy=545.0, cx=322.0, cy=236.5)
    return replace(base, ir=ir, T_ir_from_rgb=T, T_projector_from_ir=P)


@pytest.fixture(scope="module")
def calibration_dir(tmp_path_factory, true_rig):
    out = tmp_path_factory.mktemp("calib")
    render_calibration_set(true_rig, out, views=12, walls=(0.8, 1.3), wall_tilts_deg=((2.0, -3.0), (0.0, 1.0)), seed=2)
    return out


@pytest.mark.slow
def test_calibration_recovers_the_rendered_rig(calibration_dir, true_rig):
    rig, reference, report = calibrate_folder(calibration_dir, BoardConfig())
    for cal, true in ((rig.rgb, true_rig.rgb), (rig.ir, true_rig.ir)):
        assert abs(cal.fx / true.fx - 1) < 0.005 and abs(cal.fy / true.fy - 1) < 0.005
        assert abs(cal.cx - true.cx) < 2.0 and abs(cal.cy - true.cy) < 2.0
    t_cal, t_true = rig.T_ir_from_rgb[:3, 3], true_rig.T_ir_from_rgb[:3, 3]
    assert np.linalg.norm(t_cal - t_true) < 0.002  # metres
    assert abs(rig.stereo_baseline_m - true_rig.stereo_baseline_m) < 0.001
    dR = rig.T_ir_from_rgb[:3, :3] @ true_rig.T_ir_from_rgb[:3, :3].T
    assert np.degrees(np.linalg.norm(cv2.Rodrigues(dR)[0])) < 0.15
    # The reference wall: 0.80 m, tilted by 2 and -3 degrees about x and y.
    assert abs(rig.reference_distance_m - 0.80) < 0.005
    n_true = cv2.Rodrigues(np.deg2rad([2.0, -3.0, 0.0]))[0] @ [0, 0, 1.0]
    assert np.degrees(np.arccos(np.clip(rig.reference_normal @ n_true, -1, 1))) < 0.3
    # The projector: B_m to a millimetre, and its small y and z offsets.
    c_cal, c_true = rig.projector_centre_in_ir, true_rig.projector_centre_in_ir
    assert abs(rig.msl_baseline_m - true_rig.msl_baseline_m) < 0.001
    assert np.abs(c_cal - c_true).max() < 0.0015
    assert report.projector_fit_rms_px < 0.2 and len(report.views_used) == 12
    # The reference image is the speckle image of the wall the reference distance was measured on
    # (the first, at 0.80 m), not of the other wall.
    walls = [read_image(calibration_dir / "walls" / name / "speckle.png", grey=True) for name in ("wall_0", "wall_1")]
    assert report.walls["wall_0"]["distance_m"] == pytest.approx(rig.reference_distance_m, abs=0.01)
    assert report.walls["wall_1"]["distance_m"] == pytest.approx(1.30, abs=0.01)
    np.testing.assert_array_equal(reference, walls[0])
    assert np.abs(reference - walls[1]).mean() > 0.01


def test_several_speckle_images_of_a_wall_are_averaged(tmp_path, calibration_dir):
    folder = _copy(calibration_dir, tmp_path / "avg")
    wall = folder / "walls" / "wall_0"
    one = read_image(wall / "speckle.png", grey=True)
    (wall / "speckle.png").rename(wall / "speckle_00.png")
    write_image(wall / "speckle_01.png", np.clip(one + 2 / 255, 0, 1))
    _, reference, report = calibrate_folder(folder, BoardConfig())
    assert report.walls["wall_0"]["speckle_images"] == 2
    np.testing.assert_allclose(reference, np.clip(one + 1 / 255, 0, 1), atol=1.01 / 255)


def test_calibrate_command_writes_a_rig_that_measures_depth(tmp_path, calibration_dir, true_rig):
    from monobino.simulate import plane_scene, simulate_capture
    from monobino.structured_light import msl_depth

    out = tmp_path / "rig"
    assert main(["calibrate", str(calibration_dir), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "calibration.json", "reference.png", "rig.yaml"]
    rig, reference = load_rig(out / "rig.yaml"), read_image(out / "reference.png", grey=True)
    cap = simulate_capture(true_rig, 1, scene=plane_scene(1.6, (0.1, 0.0, -1.0)))
    res = msl_depth(cap.ir, reference, rig)
    rel = np.median(np.abs(res.depth_m[res.valid] / cap.gt.depth_ir_m[res.valid] - 1))
    assert res.density > 0.8 and rel < 0.01, (res.density, rel)


def _copy(src, dst, views=None):
    shutil.copytree(src, dst)
    if views is not None:
        for p in sorted((dst / "stereo").glob("*.png")):
            if int(p.stem.split("_")[1]) >= views:
                p.unlink()
    return dst


@pytest.mark.slow
def test_calibrate_failures_are_one_line_errors(tmp_path, calibration_dir, true_rig, capsys):
    def fails(folder, *extra):
        capsys.readouterr()
        assert main(["calibrate", str(folder), "--out", str(tmp_path / "out"), *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("monobino: error:") and "\n" not in err and "Traceback" not in err
        assert not (tmp_path / "out").exists()
        return err

    assert "at least 6 are needed" in fails(_copy(calibration_dir, tmp_path / "few", views=4))
    err = fails(calibration_dir, "--board.corners", "8", "5")  # the wrong board: found nowhere
    assert "found in both cameras in 0 views" in err and "00" in err
    no_walls = _copy(calibration_dir, tmp_path / "no_walls")
    shutil.rmtree(no_walls / "walls" / "wall_1")
    assert "at least two" in fails(no_walls)
    same = _copy(calibration_dir, tmp_path / "same")  # the second wall where the first is
    shutil.rmtree(same / "walls" / "wall_1")
    shutil.copytree(same / "walls" / "wall_0", same / "walls" / "wall_1")
    assert "too close" in fails(same)
    bent = _copy(calibration_dir, tmp_path / "bent")  # the second wall's right half 25 cm further away
    far = tmp_path / "far"
    render_calibration_set(true_rig, far, views=0, walls=(0.8, 1.55),
                           wall_tilts_deg=((2.0, -3.0), (0.0, 1.0)), seed=2)
    spliced = read_image(bent / "walls" / "wall_1" / "speckle.png", grey=True)
    spliced[:, 320:] = read_image(far / "walls" / "wall_1" / "speckle.png", grey=True)[:, 320:]
    write_image(bent / "walls" / "wall_1" / "speckle.png", spliced)
    assert "do not fit flat walls" in fails(bent)
    (tmp_path / "empty").mkdir()
    assert "stereo" in fails(tmp_path / "empty")


@pytest.mark.slow
def test_a_device_whose_cameras_have_their_own_sizes_calibrates(tmp_path):
    rig = preset("d415-quarter")  # RGB 480x270, IR 320x180, a rotated pair, the emitter 27 mm right
    render_calibration_set(rig, tmp_path / "calib", views=12, seed=3)
    got, reference, report = calibrate_folder(tmp_path / "calib", BoardConfig())
    assert got.rgb.size == (480, 270) and got.ir.size == (320, 180) and reference.shape == (180, 320)
    np.testing.assert_allclose([got.rgb.fx, got.ir.fx], [rig.rgb.fx, rig.ir.fx], rtol=0.01)
    np.testing.assert_allclose(got.T_rgb_from_ir[:3, 3], rig.T_rgb_from_ir[:3, 3], atol=0.001)
    assert got.msl_baseline_m == pytest.approx(rig.msl_baseline_m, rel=0.05)
    assert report.stereo_rms_px < 0.3
