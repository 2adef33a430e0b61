import numpy as np
import pytest

from monobino.evaluation import disparity_metrics
from monobino.io.images import rgb_to_grey
from monobino.reproject import depth_to_disparity, ir_depth_to_rgb, sample_hints
from monobino.stereo import gsm_modulate, guided_sgm_disparity, sgbm_disparity
from monobino.stereo.sgbm import sgbm_fixed_to_disparity


def test_sgbm_fixed_point_conversion():
    raw = np.array([[0, 16, 23, -16, -1]], np.int16)
    np.testing.assert_allclose(sgbm_fixed_to_disparity(raw), [[0, 1, 23 / 16, np.nan, np.nan]])


def _textured_pair(shift: int):
    rng = np.random.default_rng(0)
    import cv2

    left = cv2.GaussianBlur(rng.random((80, 320)).astype(np.float32), (0, 0), 1.0)
    right = np.roll(left, -shift, axis=1)
    return left, right


def test_sgbm_and_sgm_find_a_known_shift():
    left, right = _textured_pair(9)
    for d in (sgbm_disparity(left, right, 128), guided_sgm_disparity(left, right, 32)):
        core = d[10:-10, 140:-20]  # SGBM leaves its first num_disparities columns empty
        assert np.mean(np.isfinite(core)) > 0.9
        assert np.nanmedian(np.abs(core - 9)) < 0.2


def test_gsm_peaks_the_hint_and_leaves_the_rest():
    rng = np.random.default_rng(0)
    scores = rng.uniform(0.2, 0.9, (3, 4, 16)).astype(np.float32)
    hints = np.full((3, 4), np.nan, np.float32)
    hints[1, 2] = 11.3
    out = gsm_modulate(scores, hints, lam=10.0, sigma=1.0)
    assert int(np.argmax(out[1, 2])) == 11
    mask = np.ones((3, 4), bool)
    mask[1, 2] = False
    np.testing.assert_array_equal(out[mask], scores[mask])
    gain = out[1, 2] / scores[1, 2]  # the Gaussian gain of eq. GSM, peaking at g = 11.3
    np.testing.assert_allclose(gain, 10.0 * np.exp(-((np.arange(16) - 11.3) ** 2) / 2), rtol=1e-5)
    only = gsm_modulate(scores[1:2, 2:3].reshape(1, 16), hints[1:2, 2:3].reshape(1), lam=10.0, sigma=1.0)
    np.testing.assert_array_equal(only[0], out[1, 2])  # hinted pixels alone give the same scores
    with pytest.raises(ValueError):
        gsm_modulate(scores, hints, lam=0.5)


def test_guided_sgm_beats_passive_on_white_walls():
    from monobino.rig import preset
    from monobino.simulate import SceneConfig, SimConfig, simulate_capture
    from monobino.structured_light import msl_depth

    rig = preset("half").scaled(0.5)
    cap = simulate_capture(rig, 7, SimConfig(scene=SceneConfig(textured_fraction=0.0)))
    left, right = rgb_to_grey(cap.rgb), cap.ir
    msl = msl_depth(right, cap.reference, rig)
    hints = sample_hints(depth_to_disparity(ir_depth_to_rgb(msl.depth_m, rig), rig.stereo_baseline_m, rig.rgb.fx), 0.1)
    nd = 64  # the GT peaks near 33 px at this size; SGBM leaves its first nd columns empty
    guided = disparity_metrics(guided_sgm_disparity(left, right, nd, hints), cap.gt.disparity)
    plain = disparity_metrics(guided_sgm_disparity(left, right, nd, None), cap.gt.disparity)
    passive = disparity_metrics(sgbm_disparity(left, right, nd), cap.gt.disparity)
    assert guided.bad_2 < 0.7 * min(plain.bad_2, passive.bad_2)
