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


def _reference_sgm(left, right, nd, config):
    """Guided SGM's plain path in a few lines of numpy: the whole cost volume, 8 paths, the same
    integer costs, winner-take-all with uniqueness and the left-right check."""
    import cv2

    from monobino.stereo.sgm import COST_SCALE, _census

    h, w = left.shape
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    cl, cr = _census(left, r), _census(right, r)
    raw = np.full((h, w, nd), nbits // 2, np.float64)
    for d in range(nd):
        x = np.arange(d, w)
        raw[:, d:, d] = [[bin(int(a) ^ int(b)).count("1") for a, b in zip(cl[y, x], cr[y, x - d])] for y in range(h)]
    k = config.block
    block = np.stack([cv2.boxFilter(raw[..., d], -1, (k, k), normalize=False, borderType=cv2.BORDER_REPLICATE)
                      for d in range(nd)], -1)
    cost = np.floor(block * (COST_SCALE / (k * k * nbits)) + 0.5)
    p1, p2 = round(config.p1 * COST_SCALE), round(config.p2 * COST_SCALE)
    acc = np.zeros_like(cost)
    for dy, dx in ((0, 1), (0, -1), (1, -1), (1, 0), (1, 1), (-1, -1), (-1, 0), (-1, 1)):
        L = np.zeros_like(cost)
        ys = range(h) if dy >= 0 else range(h - 1, -1, -1)
        xs = list(range(w) if dx >= 0 else range(w - 1, -1, -1))
        for y in ys:
            for x in xs:
                py, px = y - dy, x - dx
                if not (0 <= py < h and 0 <= px < w) or (dy == 0 and px == x):
                    L[y, x] = cost[y, x]
                    continue
                prev = L[py, px]
                m = prev.min()
                big = max(p1 + 1, np.floor(np.float32(p2) / (1 + abs(left[y, x] - left[py, px]) / np.float32(config.edge_scale))))
                step = np.minimum(prev, np.minimum(np.r_[np.inf, prev[:-1]], np.r_[prev[1:], np.inf]) + p1)
                L[y, x] = cost[y, x] + np.minimum(step, m + big) - m
        acc += L
    out = np.full((h, w), np.nan)
    for y in range(h):
        best_r = [min(range(min(nd, w - q)), key=lambda d: (acc[y, q + d, d], d)) for q in range(w)]
        for x in range(w):
            a = acc[y, x]
            bd = int(np.argmin(a))
            second = min((a[d] for d in range(nd) if abs(d - bd) > 1), default=np.inf)
            if second - a[bd] < config.uniqueness * abs(second) or bd > x or abs(best_r[x - bd] - bd) > config.lr_max_diff:
                continue
            sub = float(bd)
            if 0 < bd < nd - 1 and a[bd - 1] - 2 * a[bd] + a[bd + 1] > 0:
                sub = bd + 0.5 * (a[bd - 1] - a[bd + 1]) / (a[bd - 1] - 2 * a[bd] + a[bd + 1])
            out[y, x] = sub
    return out


def test_guided_sgm_equals_a_numpy_reference_and_gsm_changes_only_what_hints_reach():
    from monobino.stereo import GuidedSGMConfig

    rng = np.random.default_rng(3)
    import cv2

    left = cv2.GaussianBlur(rng.random((18, 40)).astype(np.float32), (0, 0), 1.2)
    right = np.roll(left, -4, axis=1) + rng.normal(0, 0.01, left.shape).astype(np.float32)
    left[:, 20:] = cv2.GaussianBlur(left, (0, 0), 3.0)[:, 20:]  # a weaker texture on the right half
    cfg = GuidedSGMConfig()
    fast = guided_sgm_disparity(left, right, 12, None, cfg)
    want = _reference_sgm(left, right, 12, cfg)
    np.testing.assert_array_equal(np.isnan(fast), np.isnan(want))
    np.testing.assert_allclose(fast[np.isfinite(fast)], want[np.isfinite(want)], atol=1e-4)
    assert np.isfinite(fast).mean() > 0.5
    # A hint everywhere at a wrong disparity pulls the answer there: GSM reaches the volume.
    hints = np.full(left.shape, 8.0, np.float32)
    pulled = guided_sgm_disparity(left, right, 12, hints, cfg)
    assert np.nanmedian(np.abs(pulled[:, 12:] - 8)) < 0.5
    from dataclasses import replace

    from monobino.errors import MonobinoError

    with pytest.raises(MonobinoError, match="fit int16"):  # penalties whose 8-path sums would overflow
        guided_sgm_disparity(left, right, 12, None, replace(cfg, p2=20.0))
