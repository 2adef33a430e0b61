"""Guided stereo networks: GSM in torch, hint downsampling, every preset forward/backward, checkpoints."""

import math

import numpy as np
import pytest
import torch

from monobino.errors import MonobinoError
from monobino.stereo.gsm import gsm_modulate
from monobino.stereo.networks import (PSMNET_PRESETS, RAFT_PRESETS, build_model, load_model, network_disparity,
                                      save_model)
from monobino.stereo.networks.infer import image_tensor, pad_to
from monobino.stereo.networks.guidance import downsample_hints, gsm_allpairs, gsm_factor, normalised_correlation

torch.set_num_threads(1)
NAN = float("nan")
PRESETS = {"raft": RAFT_PRESETS, "psmnet": PSMNET_PRESETS}


@pytest.fixture(autouse=True)
def _seeded():
    torch.manual_seed(0)


def test_gsm_factor_peaks_at_hint_and_leaves_unhinted_pixels_alone():
    scores = torch.rand(1, 16, 2, 3) * 0.1 + 0.45  # (B, D, H, W), positive, within ±10% of each other
    hints = torch.full((1, 1, 2, 3), NAN)
    hints[0, 0, 1, 2] = 11.0
    out = scores * gsm_factor(hints, torch.arange(16.0), lam=10.0, sigma=1.0)
    assert int(out[0, :, 1, 2].argmax()) == 11  # the peak moves to the hint
    mask = torch.ones(2, 3, dtype=torch.bool)
    mask[1, 2] = False
    assert torch.equal(out[0][:, mask], scores[0][:, mask])  # nothing changes without a hint
    # At the hint the gain is λ, one step away λ·exp(-1/2): a gain, never a sign flip.
    gains = (out[0, :, 1, 2] / scores[0, :, 1, 2]).tolist()
    assert gains[11] == pytest.approx(10.0) and gains[12] == pytest.approx(10.0 * math.exp(-0.5), rel=1e-5)


def test_gsm_factor_matches_the_numpy_reference():
    rng = np.random.default_rng(0)
    scores = rng.uniform(0, 1, (4, 5, 12)).astype(np.float32)
    hints = np.where(rng.random((4, 5)) < 0.5, rng.uniform(0, 11, (4, 5)), np.nan).astype(np.float32)
    ref = gsm_modulate(scores, hints, lam=5.0, sigma=1.5)
    t = torch.from_numpy(scores).permute(2, 0, 1)[None]
    got = t * gsm_factor(torch.from_numpy(hints)[None, None], torch.arange(12.0), 5.0, 1.5)
    np.testing.assert_allclose(got[0].permute(1, 2, 0).numpy(), ref, rtol=1e-5, atol=1e-6)


def test_gsm_allpairs_uses_x_minus_xprime_as_disparity():
    corr = torch.full((1, 1, 8, 8), 0.5)
    hints = torch.full((1, 1, 1, 8), NAN)
    hints[0, 0, 0, 6] = 4.0
    out = gsm_allpairs(corr, hints, lam=10.0, sigma=0.5)
    assert int(out[0, 0, 6].argmax()) == 2  # x' = x - d
    assert torch.equal(out[0, 0, :6], corr[0, 0, :6])


def test_gsm_rejects_lambda_below_one():
    with pytest.raises(ValueError, match="lambda"):
        gsm_factor(torch.zeros(1, 1, 1, 1), torch.arange(3.0), 0.5, 1.0)


def test_downsample_hints_keeps_the_nearest_surface_and_drops_mixed_blocks():
    h = torch.full((1, 1, 8, 8), NAN)
    h[0, 0, 0, 0], h[0, 0, 3, 3] = 40.0, 42.0  # one surface, a little slanted
    h[0, 0, 6, 5] = 20.0  # a single hint
    h[0, 0, 1, 5], h[0, 0, 2, 6] = 20.0, 60.0  # a depth edge inside the block: no hint there
    out = downsample_hints(h, 4)
    assert out.shape == (1, 1, 2, 2)
    assert out[0, 0, 0, 0].item() == pytest.approx(10.5)  # the nearer value, 42 px / 4 (a mean would say 10.25)
    assert out[0, 0, 1, 1].item() == pytest.approx(5.0)
    assert math.isnan(out[0, 0, 0, 1].item())  # 20 and 60 px lie on two surfaces: neither is hinted
    assert math.isnan(out[0, 0, 1, 0].item())  # holes stay holes
    # An edge between 40 px and 44 px (one coarse pixel apart) still counts as one surface.
    h2 = torch.full((1, 1, 4, 4), NAN)
    h2[0, 0, 0, 0], h2[0, 0, 3, 3] = 40.0, 44.0
    assert downsample_hints(h2, 4).item() == pytest.approx(11.0)


def test_normalised_correlation_is_in_unit_range_and_one_for_equal_features():
    torch.manual_seed(0)
    f = torch.randn(2, 8, 3, 5) + 0.5 * torch.sign(torch.randn(2, 1, 3, 5))  # norms well above ε
    c = normalised_correlation(f, -f * 2)
    assert c.shape == (2, 3, 5, 5)
    assert float(c.min()) >= 0.0 and float(c.max()) <= 1.0
    same = normalised_correlation(f, f)
    # ε = 1e-3 in the denominator keeps the extremes just inside (0, 1).
    np.testing.assert_allclose(torch.diagonal(same, dim1=2, dim2=3).numpy(), 1.0, atol=2e-3)
    np.testing.assert_allclose(torch.diagonal(c, dim1=2, dim2=3).numpy(), 0.0, atol=2e-3)


@pytest.mark.parametrize("architecture,preset", [(a, p) for a in PRESETS for p in PRESETS[a]])
def test_every_preset_runs_forward_and_backward(architecture, preset):
    model = build_model(PRESETS[architecture][preset]).train()
    div = model.config.divisor
    h, w = 2 * div if div > 16 else 32, 4 * div if div > 16 else 64
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    hints = torch.full((1, 1, h, w), NAN)
    hints[..., ::5, ::5] = 3.0
    preds = model(left, right, hints)
    assert preds and all(p.shape == (1, 1, h, w) for p in preds)
    sum(p.abs().mean() for p in preds).backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    model.eval()
    with torch.no_grad():
        assert len(model(left, right)) == 1  # inference returns only the final estimate


@pytest.mark.parametrize("architecture", list(PRESETS))
def test_hints_change_the_guided_output_only_through_the_volume(architecture, monkeypatch):
    from monobino.stereo.networks import guidance, psmnet

    torch.manual_seed(0)
    model = build_model(PRESETS[architecture]["tiny"]).eval()
    left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
    none = torch.full((1, 1, 32, 64), NAN)
    hints = none.clone()
    hints[..., ::3, ::3] = 12.0
    with torch.no_grad():
        passive = model(left, right)[-1]
        assert torch.allclose(model(left, right, none)[-1], passive)  # all-NaN hints = no hints
        guided = model(left, right, hints)[-1]
        assert (guided - passive).abs().max() > 1e-3
        # With GSM's gain on the cost volume made 1 everywhere, the hints have no way left to act.
        gain = guidance.gsm_factor
        for module in (guidance, psmnet):
            monkeypatch.setattr(module, "gsm_factor", lambda h, d, lam, sigma: torch.ones_like(gain(h, d, lam, sigma)))
        assert torch.equal(model(left, right, hints)[-1], passive)


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(1)
    model = build_model(PRESETS["raft"]["tiny"]).eval()
    left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
    with torch.no_grad():
        ref = model(left, right)[-1]
    save_model(tmp_path / "m.pt", model, {"guided": True})
    again = load_model(tmp_path / "m.pt")
    assert again.config == model.config
    with torch.no_grad():
        assert torch.equal(again(left, right)[-1], ref)
    save_model(tmp_path / "h.pt", model, half=True)
    assert (tmp_path / "h.pt").stat().st_size < 0.6 * (tmp_path / "m.pt").stat().st_size
    with torch.no_grad():
        assert float((load_model(tmp_path / "h.pt")(left, right)[-1] - ref).abs().max()) < 0.05


def test_a_checkpoint_whose_pickle_runs_code_is_refused(tmp_path):
    marker = tmp_path / "pwned"

    class Exploit:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    torch.save({"format": "monobino-network-2", "config": Exploit(), "state_dict": {}}, tmp_path / "evil.pt")
    with pytest.raises(MonobinoError, match="refused"):
        load_model(tmp_path / "evil.pt")
    assert not marker.exists()  # nothing ran


def test_bad_checkpoints_are_one_line_errors(tmp_path):
    with pytest.raises(MonobinoError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(MonobinoError, match="not a readable checkpoint"):
        load_model(tmp_path / "junk.pt")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(MonobinoError, match="not a monobino network"):
        load_model(tmp_path / "other.pt")


def test_network_disparity_pads_and_crops_odd_sizes():
    model = build_model(PRESETS["raft"]["tiny"]).eval()
    rng = np.random.default_rng(0)
    left, right = rng.random((37, 70, 3), dtype=np.float32), rng.random((37, 70), dtype=np.float32)
    hints = np.full((37, 70), np.nan, np.float32)
    hints[::4, ::4] = 5.0
    d = network_disparity(model, left, right, hints)
    assert d.shape == (37, 70) and d.dtype == np.float32 and np.isfinite(d).all()
    # The same as running the model on the padded tensors by hand and cropping.
    with torch.no_grad():
        div = model.config.divisor
        ht = pad_to(torch.from_numpy(hints)[None, None], div, NAN)
        ref = model(pad_to(image_tensor(left), div), pad_to(image_tensor(right), div), ht)[-1][0, 0, :37, :70]
    np.testing.assert_allclose(d, ref.clamp_min(0).numpy(), atol=1e-5)


def test_bfloat16_inference_agrees_with_float32(tiny_capture):
    from monobino.io.images import rgb_to_grey
    from monobino.pipeline import MODELS_DIR
    from monobino.stereo.start import classical_start

    model = load_model(MODELS_DIR / "raft-om-g-cs.pt").eval()
    cap = tiny_capture
    start, valid = classical_start(rgb_to_grey(cap.rgb), cap.ir, 48, None)
    full = network_disparity(model, cap.rgb, cap.ir, None, "cpu", start, valid)
    half = network_disparity(model, cap.rgb, cap.ir, None, "cpu", start, valid, bf16=True)
    assert half.dtype == np.float32
    diff = np.abs(half - full)
    assert np.median(diff) < 0.1 and np.mean(diff > 1) < 0.01  # bfloat16 keeps ~3 digits


def test_a_classical_start_is_where_the_updates_begin():
    import dataclasses

    model = build_model(dataclasses.replace(PRESETS["raft"]["tiny"], start="classical")).eval()
    with torch.no_grad():
        model.update.disp_head[-1].weight.zero_()  # no update at all: the output is the start
        model.update.disp_head[-1].bias.zero_()
        left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
        start = torch.rand(1, 1, 32, 64) * 20
        out = model(left, right, start=start)[-1]
        torch.testing.assert_close(out, start)  # full-resolution detail of the start kept exactly
        assert torch.allclose(model(left, right)[-1], torch.zeros_like(out))  # no start: zero


def test_the_start_gate_weighs_the_correction_per_measured_and_filled_pixel():
    import dataclasses

    from monobino.stereo.networks.raft import GATE_SCALE

    model = build_model(dataclasses.replace(PRESETS["raft"]["tiny"], start="classical", start_gate=True)).eval()
    torch.manual_seed(0)
    left, right = torch.rand(1, 3, 32, 64), torch.rand(1, 3, 32, 64)
    start = torch.rand(1, 1, 32, 64) * 20
    valid = torch.zeros(1, 1, 32, 64)
    valid[..., :, :37] = 1  # measured on the left, filled on the right (not on the coarse grid's lines)
    with torch.no_grad():
        ungated = dataclasses.replace(model.config, start_gate=False)
        reference = build_model(ungated).eval()
        reference.load_state_dict({k: v for k, v in model.state_dict().items() if not k.startswith("start_gate_")})
        plain = reference(left, right, start=start, start_valid=valid)[-1]
        assert (plain - start).abs().max() > 1e-3  # an untrained network does correct its start
        head = model.start_gate_head
        head.weight.zero_()
        head.bias.copy_(torch.tensor([-30.0, 30.0]) / GATE_SCALE)  # measured: closed; filled: open
        out = model(left, right, start=start, start_valid=valid)[-1]
        m = valid.bool()
        torch.testing.assert_close(out[m], start[m], atol=1e-5, rtol=0)  # a closed gate keeps the start
        torch.testing.assert_close(out[~m], plain[~m], atol=1e-4, rtol=0)  # an open one passes the correction
        head.bias.copy_(torch.tensor([0.0, 0.0]))  # half open: half the correction
        half = model(left, right, start=start, start_valid=valid)[-1]
        torch.testing.assert_close(half, start + 0.5 * (plain - start), atol=1e-4, rtol=0)


def test_a_guided_sgm_start_fills_the_structured_lights_holes_with_sgm():
    import cv2

    from monobino.stereo.sgm import guided_sgm_disparity
    from monobino.stereo.start import classical_start

    rng = np.random.default_rng(1)
    left = cv2.GaussianBlur(rng.random((48, 160)).astype(np.float32), (0, 0), 1.0)
    right = np.roll(left, -6, axis=1)
    dense = np.full(left.shape, np.nan, np.float32)
    dense[:, 60:100] = 6.25  # structured light answers on a band only (a quarter of the pixels)
    start, valid = classical_start(left, right, 32, dense, matcher="guided-sgm")
    sgm = guided_sgm_disparity(left, right, 32, dense)
    np.testing.assert_array_equal(start[:, 60:100], dense[:, 60:100])  # d'_m wherever it answers
    outside = np.isfinite(sgm) & ~np.isfinite(dense)
    np.testing.assert_array_equal(start[outside], sgm[outside])  # SGM guided by all of d'_m elsewhere
    np.testing.assert_array_equal(valid, np.isfinite(dense) | np.isfinite(sgm))
    assert np.isfinite(start).all() and np.median(np.abs(start[:, 40:] - 6)) < 0.3
    # The classical method msl+guided-sgm+fill is that start, from the pipeline's matcher entry.
    from monobino.io.images import rgb_to_grey
    from monobino.pipeline import match_rectified

    rgb = np.repeat(left[..., None], 3, -1)
    none = np.full(left.shape, np.nan, np.float32)
    fused = match_rectified("msl+guided-sgm+fill", rgb, right, none, 32, dense_hints=dense)
    np.testing.assert_array_equal(fused, classical_start(rgb_to_grey(rgb), right, 32, dense, none, "guided-sgm")[0])
    passive = match_rectified("msl+guided-sgm+fill", rgb, right, none, 32)  # projector off: guided SGM, filled
    np.testing.assert_array_equal(passive, match_rectified("guided-sgm+fill", rgb, right, none, 32))
    with pytest.raises(ValueError, match="start matcher"):
        classical_start(left, right, 32, matcher="bm")


def test_the_classical_start_uses_structured_light_where_it_answers():
    from monobino.stereo.start import classical_start

    rng = np.random.default_rng(0)
    import cv2

    left = cv2.GaussianBlur(rng.random((48, 160)).astype(np.float32), (0, 0), 1.0)
    right = np.roll(left, -6, axis=1)
    sgbm_start, sgbm_valid = classical_start(left, right, 32)
    assert np.isfinite(sgbm_start).all() and np.median(np.abs(sgbm_start[:, 40:] - 6)) < 0.3
    assert not sgbm_valid[:, :32].any() and sgbm_valid[:, 40:].mean() > 0.9  # SGBM's empty first columns
    dense = np.full(left.shape, np.nan, np.float32)
    dense[:, ::2] = 11.0  # half the pixels answered by structured light: it wins, its holes filled
    start, valid = classical_start(left, right, 32, dense)
    np.testing.assert_array_equal(start, np.full(left.shape, 11.0, np.float32))
    np.testing.assert_array_equal(valid, np.isfinite(dense))
    dense[:, 2:] = np.nan  # too few structured-light pixels: SGBM gives the start
    np.testing.assert_array_equal(classical_start(left, right, 32, dense)[0], sgbm_start)


def test_the_bundled_psmnet_follows_sparse_hints_on_a_held_out_procedural_pair():
    from monobino.evaluation.metrics import disparity_metrics
    from monobino.pipeline import MODELS_DIR
    from monobino.reproject import sample_hints
    from monobino.training.procedural import ProceduralConfig, procedural_pair

    model = load_model(MODELS_DIR / "psmnet-om-g.pt").eval()
    pair = procedural_pair(900_000, ProceduralConfig())  # a validation seed, never trained on
    hints = sample_hints(pair.disparity, 0.05, 0)
    with torch.no_grad():
        guided = disparity_metrics(network_disparity(model, pair.left, pair.rights["speckled"], hints, "cpu"),
                                   pair.disparity)
        blind = disparity_metrics(network_disparity(model, pair.left, pair.rights["speckled"], None, "cpu"),
                                  pair.disparity)
    # 5% of the GT as hints (Table 1's protocol): measured 4.2% Bad2, 0.58 px; without them it has not
    # learned to match yet (80%).
    assert guided.bad_2 < 10 and guided.epe < 1.2 and guided.bad_2 < 0.2 * blind.bad_2, (guided, blind)
