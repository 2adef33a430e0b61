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


def _reference_census(img: np.ndarray, r: int) -> np.ndarray:
    """Census codes pixel by pixel, from the definition: over the (2r+1)² window with replicated
    borders, neighbours in row-major order (the first in the highest bit), a bit set where the
    neighbour is darker than the centre."""
    h, w = img.shape
    pad = np.pad(img.astype(np.float32), r, mode="edge")
    out = np.zeros((h, w), np.uint64)
    for y in range(h):
        for x in range(w):
            code = 0
            for dy in range(-r, r + 1):
                for dx in range(-r, r + 1):
                    if dy or dx:
                        code = (code << 1) | int(pad[y + r + dy, x + r + dx] < pad[y + r, x + r])
            out[y, x] = code
    return out


def test_census_codes_follow_their_definition():
    from monobino.stereo.sgm.costs import _census

    rng = np.random.default_rng(3)
    img = rng.integers(0, 4, (9, 13)).astype(np.float32) / 3  # many ties: "darker" is strict
    for r in (1, 2, 3):
        np.testing.assert_array_equal(_census(img, r), _reference_census(img, r))


def _reference_sgm(left, right, nd, config):
    """Guided SGM's plain path in a few lines of numpy: the whole cost volume, 8 paths, the same
    integer costs, winner-take-all with uniqueness and the left-right check."""
    import cv2

    from monobino.stereo.sgm.costs import COST_SCALE

    h, w = left.shape
    r = config.census_radius
    nbits = (2 * r + 1) ** 2 - 1
    cl, cr = _reference_census(left, r), _reference_census(right, r)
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
    border = r + k // 2 if config.drop_border else 0  # the cost window must fit inside the right image
    for y in range(h):
        best_r = [min(range(min(nd, w - q)), key=lambda d: (acc[y, q + d, d], d)) for q in range(w)]
        for x in range(w):
            a = acc[y, x]
            bd = int(np.argmin(a))
            second = min((a[d] for d in range(nd) if abs(d - bd) > 1), default=np.inf)
            if second - a[bd] < config.uniqueness * abs(second) or bd > x - border or abs(best_r[x - bd] - bd) > config.lr_max_diff:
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
    from dataclasses import replace

    cfg = GuidedSGMConfig()
    fast = {}
    for drop, nd in ((True, 12), (False, 12), (True, 23)):  # 23: a range of more than one vector, padded to 32
        c = replace(cfg, drop_border=drop)
        got = guided_sgm_disparity(left, right, nd, None, c)
        want = _reference_sgm(left, right, nd, c)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(got[np.isfinite(got)], want[np.isfinite(want)], atol=1e-4)
        assert np.isfinite(got).mean() > 0.5
        if nd == 12:
            fast[drop] = got
    # A match whose cost window (census radius 3 + block half-size 2) reaches past the right image's
    # left edge is dropped: at the true 4 px, columns 0..8; without the check, columns from 4 answer.
    assert np.isnan(fast[True][:, :9]).all()
    assert np.isfinite(fast[False][:, 4:9]).mean() > 0.5
    # A hint everywhere at a wrong disparity pulls the answer there: GSM reaches the volume.
    hints = np.full(left.shape, 8.0, np.float32)
    pulled = guided_sgm_disparity(left, right, 12, hints, cfg)
    assert np.nanmedian(np.abs(pulled[:, 12:] - 8)) < 0.5

    from monobino.errors import MonobinoError

    with pytest.raises(MonobinoError, match="fit int16"):  # penalties whose 8-path sums would overflow
        guided_sgm_disparity(left, right, 12, None, replace(cfg, p2=20.0))


def test_a_hint_beyond_the_search_range_leaves_the_costs_flat():
    """GSM beyond 7 sigma leaves a cost at S, so a hint far past the range (a near surface, a training
    crop scaled up) must act as one just past it; it once wrote past the pixel's cost row (a heap
    corruption that killed a training run's data worker)."""
    import cv2

    from monobino.stereo.sgm import GuidedSGMConfig
    from monobino.stereo.sgm.match import _match

    rng = np.random.default_rng(4)
    left = cv2.GaussianBlur(rng.random((24, 48)).astype(np.float32), (0, 0), 1.2)
    right = np.roll(left, -3, axis=1) + rng.normal(0, 0.01, left.shape).astype(np.float32)
    cfg = GuidedSGMConfig()
    nd = 8
    just_past, far_past = (np.full(left.shape, np.nan, np.float32) for _ in range(2))
    just_past[:, 20:] = nd + 6.9  # ceil(g - 7 sigma) = nd: every cost of these pixels is S
    far_past[:, 20:] = nd + 5000.0
    want, want_margin = _match(left, right, nd, just_past, cfg, None)
    got, got_margin = _match(left, right, nd, far_past, cfg, None)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got_margin, want_margin)
    assert np.isfinite(want[:, :20]).mean() > 0.5


def test_band_matcher_with_the_whole_range_as_band_is_the_full_matcher():
    import cv2

    from monobino.stereo.sgm import BAND, GuidedSGMConfig
    from monobino.stereo.sgm.match import _match

    rng = np.random.default_rng(5)
    left = cv2.GaussianBlur(rng.random((30, 60)).astype(np.float32), (0, 0), 1.2)
    right = np.roll(left, -5, axis=1) + rng.normal(0, 0.01, left.shape).astype(np.float32)
    hints = np.full(left.shape, np.nan, np.float32)
    hints[::3, ::4] = 5.3
    cfg = GuidedSGMConfig()
    full, full_margin = _match(left, right, BAND, hints, cfg, None)
    band, band_margin = _match(left, right, BAND, hints, cfg, np.zeros(left.shape, np.int32))
    np.testing.assert_array_equal(full, band)  # NaNs in the same places, the same values elsewhere
    np.testing.assert_array_equal(full_margin, band_margin)
    assert np.isfinite(full).mean() > 0.8


def _slanted_pair(h=120, w=240, seed=2):
    """A textured plane whose disparity runs from 20 to 44 px across the image, rendered exactly
    (the right view samples the left texture at x - d), and its GT."""
    import cv2

    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.random((h, 2 * w)).astype(np.float32), (0, 0), 1.0)
    xs = np.arange(w, dtype=np.float32)
    gt = np.broadcast_to(20 + 24 * xs / w + 4 * np.arange(h, dtype=np.float32)[:, None] / h, (h, w)).astype(np.float32)
    mx = np.broadcast_to(xs + 100, (h, w)).astype(np.float32)
    my = np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w)).astype(np.float32)
    left = cv2.remap(tex, mx, my, cv2.INTER_LINEAR)
    # the right pixel x_r sees the surface point of left pixel x_r + d: solve x_r = x - d(x) by a few iterations
    xr = xs[None, :].repeat(h, 0)
    xl = xr + gt
    for _ in range(5):
        xl = xr + (20 + 24 * xl / w + 4 * my / h)
    right = cv2.remap(tex, (xl + 100).astype(np.float32), my, cv2.INTER_LINEAR)
    return left, right, gt


def test_coarse_to_fine_matches_like_the_full_matcher():
    from dataclasses import replace

    from monobino.stereo.sgm import GuidedSGMConfig

    left, right, gt = _slanted_pair()
    cfg = GuidedSGMConfig()
    full = guided_sgm_disparity(left, right, 64, None, replace(cfg, coarse_above_px=-1))
    c2f = guided_sgm_disparity(left, right, 64, None, replace(cfg, coarse_above_px=0))
    core = (slice(5, -5), slice(70, -5))  # the first ~45 columns have no match in the right view
    for d in (full, c2f):
        err = np.abs(d - gt)[core]
        assert np.mean(np.isfinite(err)) > 0.9
        assert np.nanmedian(err) < 0.25
        assert np.mean(err > 1) < 0.03  # NaN > 1 is False: wrong answers only
    # Guided: a wrong hint everywhere steers the coarse level, the bands and the fine level alike.
    hints = np.full(left.shape, 30.0, np.float32)
    pulled = guided_sgm_disparity(left, right, 64, hints, replace(cfg, coarse_above_px=0))
    assert np.nanmedian(np.abs(pulled[core] - 30)) < 0.5


def test_coarse_hints_keep_the_nearest_surface_and_drop_mixed_blocks():
    from monobino.stereo.sgm.match import _pool_hints

    hints = np.full((4, 4), np.nan, np.float32)
    hints[0, 0], hints[1, 1] = 10.0, 11.0  # one surface: the nearer (larger) hint, halved
    hints[0, 2], hints[1, 3] = 10.0, 30.0  # two surfaces 20 px apart: no hint
    hints[2, 0] = 7.0
    np.testing.assert_array_equal(_pool_hints(hints), np.array([[5.5, np.nan], [3.5, np.nan]], np.float32))


def test_band_paths_equal_a_numpy_reference_with_bands_that_move():
    """Each pixel's band starts at its own disparity: a path step compares the disparities two
    neighbours' bands share, and reaches one outside the previous band only by the large step."""
    from monobino.stereo.sgm import BAND
    from monobino.stereo.sgm.paths import _DIRECTIONS, _band_sweeps, _p2_maps

    rng = np.random.default_rng(1)
    h, w = 9, 14
    cost = rng.integers(0, 300, (h, w, BAND)).astype(np.int16)
    lo = rng.integers(0, 40, (h, w)).astype(np.int32)
    lo[3:6] = rng.integers(10, 13, (3, w))  # small shifts as well as shifts beyond the band
    grey = rng.random((h, w)).astype(np.float32)
    p1, p2, edge = np.int16(60), np.int16(500), np.float32(0.08)
    got = _band_sweeps(cost, lo, grey, p1, p2, edge)
    p2maps = _p2_maps(grey, p1, p2, edge)
    want = np.zeros((h, w, BAND), np.int64)
    for i, (dy, dx) in enumerate(_DIRECTIONS):
        L = {}
        ys = range(h) if dy >= 0 else range(h - 1, -1, -1)
        xs = list(range(w) if dx >= 0 else range(w - 1, -1, -1))
        for y in ys:
            for x in xs:
                py, px = y - dy, x - dx
                c = cost[y, x].astype(np.int64)
                if not (0 <= py < h and 0 <= px < w):
                    L[y, x] = c
                else:
                    prev = {int(lo[py, px]) + k: int(v) for k, v in enumerate(L[py, px])}
                    m, big, q1 = min(prev.values()), 10**9, int(p1)
                    L[y, x] = np.array([c[k] + min(prev.get(d, big), prev.get(d - 1, big) + q1, prev.get(d + 1, big) + q1,
                                                   m + int(p2maps[i, y, x])) - m
                                        for k, d in enumerate(range(int(lo[y, x]), int(lo[y, x]) + BAND))])
                want[y, x] += L[y, x]
    np.testing.assert_array_equal(got, want)


def test_whole_range_sweeps_one_after_the_other_equal_the_two_threads(monkeypatch):
    """A volume too large for two path volumes gets its two sweeps one after the other into one."""
    from monobino.stereo.sgm import paths

    rng = np.random.default_rng(6)
    cost = rng.integers(0, 300, (12, 20, 32)).astype(np.int16)
    cost[..., 23:] = paths._OUT_OF_BAND  # a range of 23 padded to two vectors
    grey = rng.random((12, 20)).astype(np.float32)
    args = (cost, grey, np.int16(120), np.int16(900), np.float32(0.08))
    parallel = paths._full_sweeps(*args)
    monkeypatch.setattr(paths, "_SWEEPS_IN_PARALLEL_BYTES", 0)
    np.testing.assert_array_equal(paths._full_sweeps(*args)[..., :23], parallel[..., :23])


def test_band_costs_are_the_full_cost_volume_at_each_pixels_band():
    import cv2

    from monobino.stereo.sgm.costs import BAND, COST_SCALE, _band_costs

    rng = np.random.default_rng(4)
    h, w, nd = 10, 50, 40
    left = cv2.GaussianBlur(rng.random((h, w)).astype(np.float32), (0, 0), 1.0)
    right = np.roll(left, -3, axis=1)
    cl, cr = _reference_census(left, 3), _reference_census(right, 3)
    raw = np.full((h, w, nd), 24.0)
    for d in range(nd):
        for y in range(h):
            for x in range(d, w):
                raw[y, x, d] = bin(int(cl[y, x]) ^ int(cr[y, x - d])).count("1")
    block = np.stack([cv2.boxFilter(raw[..., d], -1, (5, 5), normalize=False, borderType=cv2.BORDER_REPLICATE)
                      for d in range(nd)], -1)
    want_volume = np.floor(block * (COST_SCALE / (25 * 48)) + 0.5)
    lo = np.repeat(rng.integers(0, nd - BAND, (h, w // 5)), 5, axis=1).astype(np.int32)  # runs of equal bands
    lo[:, 7] += 1
    lo[4:8] = lo[3]  # bands that stay down the rows: a column's block sum slides down from the row above
    lo[6, 20:30] += 2
    want = np.take_along_axis(want_volume, lo[..., None] + np.arange(BAND), axis=-1)
    for chunks in (1, 3):  # bands of rows matched apart, each starting afresh
        got = np.empty((h, w, BAND), np.int16)
        _band_costs(cl, cr, np.full((h, w), np.nan, np.float32), lo, nd, np.int16(24), 2,
                    np.int32(round(COST_SCALE / (25 * 48) * 65536)), np.float32(5), np.float32(1), got, chunks)
        np.testing.assert_array_equal(got, want)


def test_the_classical_fusion_guides_sgm_by_all_of_the_structured_light():
    """msl+guided-sgm guides SGM by the whole d'_m, not the 10% sample: better where d'_m is absent."""
    from monobino.stereo.fill import fill_holes
    from monobino.stereo.start import msl_guided_sgm_disparity
    from monobino.training.procedural import ProceduralConfig, procedural_pair

    bad = {"all": [], "sample": []}
    for seed in range(3):
        p = procedural_pair(seed, ProceduralConfig())
        dense = p.msl_hints["speckled"]
        hints = sample_hints(dense, 0.1, 0)
        left, right = rgb_to_grey(p.left), p.rights["speckled"]
        fused = msl_guided_sgm_disparity(left, right, 128, dense, hints)
        sample_only = np.where(np.isfinite(dense), dense, guided_sgm_disparity(left, right, 128, hints))
        np.testing.assert_array_equal(fused[np.isfinite(dense)], dense[np.isfinite(dense)])
        for key, d in (("all", fused), ("sample", sample_only)):
            bad[key].append(disparity_metrics(fill_holes(d), p.disparity).bad_2)
    assert np.mean(bad["all"]) < 0.85 * np.mean(bad["sample"]), bad  # measured 9.3 vs 12.3


def test_repairing_the_dots_helps_the_fusion_where_hints_are_sparse_and_leaves_passive_pairs_alone():
    from monobino.io.images import rgb_to_grey
    from monobino.simulate.modified_right import modify_right
    from monobino.stereo.fill import fill_holes
    from monobino.stereo.start import MIN_DOTS_SHARE, msl_guided_sgm_disparity
    from monobino.structured_light.detect import repair_dots
    from monobino.training.procedural import ProceduralConfig, procedural_pair

    bad = {0: [], 5: []}
    for seed in (900100, 900101, 900102):  # held-out procedural pairs
        p = procedural_pair(seed, ProceduralConfig())
        grey, passive = rgb_to_grey(p.left), p.rights["passive"]
        # LiDAR-like GT on the lower part (the KITTI case): the dots land only where it is.
        rng = np.random.default_rng(seed)
        h, w = p.disparity.shape
        gt = np.where((rng.random((h, w)) < 0.3) & (np.arange(h)[:, None] > 0.35 * h), p.disparity, np.nan)
        gt = gt.astype(np.float32)
        dotted = modify_right(passive, gt, seed)
        # The repair takes most of the dots away and barely touches an image without them.
        added = np.abs(dotted - passive).mean()
        assert np.abs(repair_dots(dotted) - passive).mean() < 0.4 * added  # measured 0.17-0.39x
        assert np.abs(repair_dots(passive) - passive).mean() < 0.1 * added  # measured 0.04-0.08x
        # Structured light on 3% of the GT, 0.6% of the pixels: SGM is almost unguided, the dots are noise to it.
        dense = np.where(rng.random((h, w)) < 0.03, gt, np.nan).astype(np.float32)
        assert np.isfinite(dense).mean() >= MIN_DOTS_SHARE
        g = np.isfinite(gt)
        for px in bad:
            d = msl_guided_sgm_disparity(grey, dotted, 128, dense, dot_repair_px=px)
            bad[px].append(np.mean(~(np.abs(fill_holes(d) - gt)[g] <= 2)))
    assert np.mean(bad[5]) < 0.8 * np.mean(bad[0]), bad  # measured 11.12 -> 7.46% Bad2
    # Without structured light (projector off) the right image is matched as it is.
    off = [msl_guided_sgm_disparity(grey, passive, 128, None, dot_repair_px=px) for px in (0, 5)]
    np.testing.assert_array_equal(off[0], off[1])
    none = np.full_like(dense, np.nan)
    off = [msl_guided_sgm_disparity(grey, passive, 128, none, dot_repair_px=px) for px in (0, 5)]
    np.testing.assert_array_equal(off[0], off[1])


def test_an_even_or_empty_sgm_block_is_refused_not_rounded():
    from monobino.errors import MonobinoError
    from monobino.stereo.sgm import GuidedSGMConfig

    img = np.random.default_rng(0).random((16, 32)).astype(np.float32)
    for block in (0, 4):
        with pytest.raises(MonobinoError, match=f"sgm.block: .* got {block}"):
            guided_sgm_disparity(img, img, 8, None, GuidedSGMConfig(block=block))
    assert np.isfinite(guided_sgm_disparity(img, np.roll(img, -2, 1), 8, None, GuidedSGMConfig(block=3))).any()


def test_gsm_by_vectors_rounds_every_cost_as_the_exact_formula():
    """GSM's float32 exponential (eight lanes at once) must give the float64 formula's rounded costs:
    a lane it is unsure of is left to the exact formula, and those are few."""
    import numba as nb

    from monobino.stereo.sgm.simd import LANES, gsm_lanes

    @nb.njit
    def both(costs, d0s, gs, lam, sigma, fast, exact, unsure):
        for i in range(costs.shape[0]):
            v = costs[i].copy()
            unsure[i] = gsm_lanes(v, 0, d0s[i], gs[i], lam, sigma, LANES - i % 3, 300)
            fast[i] = v
            for k in range(LANES):
                d = d0s[i] + k
                f = np.float32(lam * np.exp(-((d - gs[i]) ** 2) / (2 * sigma * sigma)))
                exact[i, k] = np.int16(np.floor(np.float32(300) - f * np.float32(300 - costs[i, k]) + np.float32(0.5)))

    rng = np.random.default_rng(7)
    n = 60_000
    costs = rng.integers(0, 301, (n, LANES)).astype(np.int16)
    d0s = rng.integers(0, 200, n).astype(np.int64)
    gs = (d0s + rng.uniform(-2, 10, n)).astype(np.float32)
    counts = LANES - np.arange(n) % 3
    for lam, sigma in ((10.0, 1.0), (14.5, 0.6), (2.0, 3.0)):
        fast, exact, unsure = np.empty_like(costs), np.empty_like(costs), np.empty(n, np.int64)
        both(costs, d0s, gs, np.float32(lam), np.float32(sigma), fast, exact, unsure)
        bits = np.unpackbits(unsure.astype(np.uint8)[:, None], axis=1, bitorder="little").astype(bool)
        inside = np.arange(LANES)[None, :] < counts[:, None]
        sure = inside & ~bits
        np.testing.assert_array_equal(fast[sure], exact[sure])
        np.testing.assert_array_equal(fast[~sure], costs[~sure])  # unsure and uncounted lanes untouched
        assert not (bits & ~inside).any() and 0 < bits.mean() < 0.03
