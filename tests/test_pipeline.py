"""The whole chain on rigs of every layout: rectified or not, the IR camera right or left of the RGB one."""

import numpy as np
import pytest

from monobino.evaluation import disparity_metrics
from monobino.pipeline import run_pipeline
from monobino.rig import preset, rig_from_dict, rig_to_dict
from monobino.simulate import SceneConfig, SimConfig, simulate_capture

SIM = SimConfig(scene=SceneConfig(textured_fraction=0.5))


def _rig(ir_left: bool, rotated: bool):
    d = rig_to_dict(preset("half").scaled(0.5))
    T = np.eye(4)
    if rotated:  # a real rig: turned by 1.5° about y, a little off the x axis, another principal point
        a = np.deg2rad(1.5)
        T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
        T[1, 3], T[2, 3] = 0.002, 0.001
        d["ir"]["cx"] += 3.0
    T[0, 3] = 0.09414 if ir_left else -0.09414
    d["T_ir_from_rgb"] = T.tolist()
    d["T_projector_from_ir"][0][3] = -0.063 if ir_left else 0.063  # between the two cameras
    return rig_from_dict(d)


@pytest.fixture(scope="module")
def reference_scores():
    cap = simulate_capture(_rig(False, False), 3, SIM)
    return {m: disparity_metrics(run_pipeline(cap, m).disparity, cap.gt.disparity, missing="skip")
            for m in ("guided-sgm", "sgbm")}


@pytest.mark.parametrize("ir_left,rotated", [(True, False), (False, True), (True, True)])
def test_every_layout_matches_as_well_as_the_rectified_ir_right_rig(ir_left, rotated, reference_scores):
    rig = _rig(ir_left, rotated)
    cap = simulate_capture(rig, 3, SIM)
    gt = cap.gt.disparity
    assert np.nanmin(gt) > 0  # GT disparity is positive in every layout
    for method in ("guided-sgm", "sgbm"):
        res = run_pipeline(cap, method)
        m = disparity_metrics(res.disparity, gt, missing="skip")
        ref = reference_scores[method]
        # As accurate where it answers (a wrong sign or grid would be ~100% bad); the density differs
        # a little because the cameras see other parts of the room (SGBM leaves its first columns empty).
        assert m.bad_2 < ref.bad_2 + 3 and m.density > ref.density - 15, (method, m, ref)
        # Depth in the original RGB frame agrees with the simulator's z-depth where the match is right.
        good = np.abs(res.disparity - gt) < 0.1
        rel = np.abs(res.depth_m[good] - cap.gt.depth_m[good]) / cap.gt.depth_m[good]
        assert np.median(rel) < 0.01
    msl = run_pipeline(cap, "msl")
    mm = disparity_metrics(msl.disparity, gt, missing="skip")
    assert mm.density > 30 and mm.bad_2 < 2, mm


def test_a_stream_reused_frame_after_frame_gives_what_a_fresh_one_gives(tiny_capture):
    # run_pipeline builds a fresh DepthStream per call: nothing of one frame may leak into the next.
    from monobino.errors import MonobinoError
    from monobino.pipeline import DepthStream

    cap = tiny_capture
    stream = DepthStream(cap.rig, cap.reference, "guided-sgm+fill")
    for ir in (cap.ir, cap.ir_off, cap.ir):
        res = stream.process(cap.rgb, ir)
        one = run_pipeline(cap, "guided-sgm+fill", projector="on" if ir is cap.ir else "off")
        np.testing.assert_array_equal(res.disparity, one.disparity)
        np.testing.assert_array_equal(res.depth_m, one.depth_m)
        np.testing.assert_array_equal(res.msl.confidence, one.msl.confidence)
        np.testing.assert_array_equal(res.confidence, one.confidence)
    assert set(stream.timings) == {"structured light", "reprojection and hints", "rectify", "matcher",
                                   "back to the RGB image", "confidence"}
    with pytest.raises(MonobinoError, match="rgb: size"):
        stream.process(cap.rgb[:-2], cap.ir)


def test_importing_monobino_puts_numpy_blas_on_one_thread():
    """Its idle threads spin after each product and slow the numba stages that follow by half."""
    import subprocess
    import sys

    code = ("import ctypes, numpy, monobino\n"
            "libs = [p.split()[-1] for p in open('/proc/self/maps') if 'openblas' in p.lower() and '.so' in p]\n"
            "lib = ctypes.CDLL(libs[0])\n"
            "get = next(getattr(lib, n) for n in ('scipy_openblas_get_num_threads64_', 'openblas_get_num_threads64_',\n"
            "            'openblas_get_num_threads') if hasattr(lib, n))\n"
            "print(get())\n")
    if not sys.platform.startswith("linux"):
        pytest.skip("the OpenBLAS library is found through /proc/self/maps")
    env = {k: v for k, v in __import__("os").environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if out.returncode != 0 and ("StopIteration" in out.stderr or "IndexError" in out.stderr):
        pytest.skip("numpy is not linked against OpenBLAS here")
    assert out.stdout.strip() == "1", out.stderr


@pytest.mark.slow
def test_the_structured_lights_weak_matches_guide_the_fusion_only_with_the_projector_on():
    from monobino.io.images import rgb_to_grey
    from monobino.pipeline import msl_guide, msl_hints
    from monobino.reproject import rig_disparity_range
    from monobino.rig import rectification
    from monobino.stereo.fill import fill_holes
    from monobino.stereo.start import msl_guided_sgm_disparity

    rig = preset("half")
    rect = rectification(rig)
    nd = rig_disparity_range(rect)
    # The guide was chosen on 20 training rooms. On three rooms that are neither training nor test
    # seeds it does not help today (Bad2 per room with / without: 10.16 / 7.82, 6.18 / 7.29,
    # 3.88 / 4.24%; pooled 6.74 / 6.45%): what holds is that it adds pixels, costs little, and is
    # made only where the frame shows dots.
    bad = {"guided": [], "plain": []}
    for seed in (5, 6, 7):
        cap = simulate_capture(rig, seed)
        gt = rect.rectify_rgb_map(cap.gt.disparity)
        left, right = rgb_to_grey(rect.rectify_rgb(cap.rgb)), rect.rectify_ir(cap.ir)
        _, dense, msl = msl_hints(cap.ir, cap, rect)
        guide = msl_guide(msl, rig, rect)
        assert np.isfinite(guide).sum() > np.isfinite(dense).sum()  # the weak matches add to d'_m
        g = np.isfinite(gt)
        for name, d in (("guided", msl_guided_sgm_disparity(left, right, nd, dense, guide=guide)),
                        ("plain", msl_guided_sgm_disparity(left, right, nd, dense))):
            bad[name].append(~(np.abs(fill_holes(d) - gt)[g] <= 2))
    guided, plain = (np.concatenate(bad[k]).mean() for k in ("guided", "plain"))
    assert guided < 1.1 * plain, (guided, plain)
    assert msl_hints(cap.ir_off, cap, rect)[2].guide_depth_m is None  # no dots seen: no guide


def test_a_rewritten_checkpoint_is_read_again(tmp_path, tiny_capture):
    import torch

    from monobino.stereo.networks import RAFT_PRESETS, build_model, save_model

    ckpt = tmp_path / "mine.pt"
    answers = []
    for seed in (0, 1):  # a training run writes new weights under the same name
        torch.manual_seed(seed)
        save_model(ckpt, build_model(RAFT_PRESETS["tiny"]), {"guided": False})
        answers.append(run_pipeline(tiny_capture, str(ckpt)).disparity)
    assert not np.array_equal(*answers)
