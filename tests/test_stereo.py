import numpy as np
import pytest

from monobino.evaluation import disparity_metrics
from monobino.io.images import rgb_to_grey
from monobino.reproject import depth_to_disparity, ir_depth_to_rgb, sample_hints
from monobino.stereo import GuidedSGMConfig, gsm_modulate, guided_sgm_disparity, sgbm_disparity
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
    for d in (sgbm_disparity(left, right), guided_sgm_disparity(left, right, config=GuidedSGMConfig(num_disparities=32))):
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
    assert np.all(np.sign(out) == np.sign(scores))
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
    cfg = GuidedSGMConfig(num_disparities=64)
    guided = disparity_metrics(guided_sgm_disparity(left, right, hints, cfg), cap.gt.disparity)
    plain = disparity_metrics(guided_sgm_disparity(left, right, None, cfg), cap.gt.disparity)
    passive = disparity_metrics(sgbm_disparity(left, right), cap.gt.disparity)
    assert guided.bad_2 < 0.7 * min(plain.bad_2, passive.bad_2)
