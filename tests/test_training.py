"""Training: augmentation, the O / M / OM / G data, a seconds-long run per preset, resume, DDP."""

import csv
import dataclasses
import itertools
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from monobino.errors import MonobinoError
from monobino.io.capture import read_capture
from monobino.stereo.networks import ARCHITECTURES, load_model
from monobino.stereo.networks.checkpoint import read_checkpoint
from monobino.training.augment import augment_pair
from monobino.training.config import TRAIN_PRESETS, AugmentConfig, HintConfig
from monobino.training.data import StereoTrainingSet, open_source, pair_from_capture
from monobino.training.loss import sequence_loss
from monobino.training.trainer import _build, _resume, train

torch.set_num_threads(1)
STILL = AugmentConfig(crop=(64, 96), scale_probability=0.0, vertical_jitter_px=0.0, gain_range=(1, 1),
                      gamma_range=(1, 1), colour_jitter=0.0, noise_max=0.0)


def _log(path: Path) -> list[dict]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_scale_augmentation_scales_disparity_and_hints():
    rng = np.random.default_rng(0)
    h, w = 60, 80
    left = rng.random((h, w, 3), dtype=np.float32)
    right = rng.random((h, w), dtype=np.float32)
    disp = np.full((h, w), 10.0, np.float32)
    hints = np.full((h, w), np.nan, np.float32)
    hints[::10, ::10] = 10.0
    cfg = dataclasses.replace(STILL, crop=(100, 140), scale_probability=1.0, scale_range=(2.0, 2.0))
    l2, r2, d2, h2 = augment_pair(left, right, disp, hints, cfg, rng)
    assert l2.shape == (100, 140, 3) and r2.shape == (100, 140)
    np.testing.assert_allclose(d2, 20.0)
    assert np.isfinite(h2).any()
    np.testing.assert_allclose(h2[np.isfinite(h2)], 20.0)


def test_vertical_jitter_shifts_only_the_right_image():
    rng = np.random.default_rng(1)
    img = np.tile(np.linspace(0, 1, 40, dtype=np.float32)[:, None], (1, 50))
    cfg = dataclasses.replace(STILL, crop=(40, 50), vertical_jitter_px=1.0)
    left, right, _, _ = augment_pair(np.repeat(img[..., None], 3, 2), img, np.ones_like(img), np.full_like(img, np.nan), cfg, rng)
    np.testing.assert_allclose(left[..., 0], img, atol=1e-6)
    shift = float(np.median((right - img)[5:-5] / (1 / 39)))
    assert 0.05 < abs(shift) <= 1.0


def test_mixes_pick_their_right_image_and_hints_follow_g(tiny_capture_dir, tmp_path):
    pair = pair_from_capture(read_capture(tiny_capture_dir), cache=tmp_path)
    source = open_source(str(tiny_capture_dir.parent), cache=tmp_path)
    rng = np.random.default_rng(0)
    passive = StereoTrainingSet([source], "O", HintConfig(guided=False), dataclasses.replace(STILL, crop=(240, 320)), 0)
    item = passive.item(rng)
    np.testing.assert_allclose(item["right"][0].numpy(), pair.rights["passive"], atol=1e-6)
    assert torch.isnan(item["hints"]).all()
    speckled = StereoTrainingSet([source], "M", HintConfig(guided=True, drop_probability=0.0, gt_probability=1.0,
                                                           gt_noise_px=0.0), dataclasses.replace(STILL, crop=(240, 320)), 0)
    item = speckled.item(rng)
    np.testing.assert_allclose(item["right"][0].numpy(), pair.rights["speckled"], atol=1e-6)
    h = item["hints"][0].numpy()
    gt = pair.disparity
    assert 0.03 < np.isfinite(h).mean() < 0.07  # 5% of the GT pixels
    np.testing.assert_allclose(h[np.isfinite(h)], gt[np.isfinite(h)], atol=1e-5)
    msl = StereoTrainingSet([source], "M", HintConfig(guided=True, drop_probability=0.0, gt_probability=0.0),
                            dataclasses.replace(STILL, crop=(240, 320)), 0).item(rng)["hints"][0].numpy()
    dense = pair.msl_hints["speckled"]
    assert np.isfinite(msl).sum() == pytest.approx(0.1 * np.isfinite(dense).sum(), rel=0.05)
    np.testing.assert_allclose(msl[np.isfinite(msl)], dense[np.isfinite(msl)])
    with pytest.raises(MonobinoError, match="--mix"):
        StereoTrainingSet([source], "X", HintConfig(), STILL, 0)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["raft-tiny", "psmnet-tiny", "raft-small", "psmnet-small"])
def test_a_short_training_run_lowers_the_loss(preset, tiny_capture_dir, tmp_path):
    cfg = dataclasses.replace(TRAIN_PRESETS[preset], out=tmp_path / "run", data=(str(tiny_capture_dir.parent),),
                              steps=40, log_every=5, augment=STILL, lr=2e-3, threads=1, device="cpu")
    model_path = train(cfg, progress=False)
    rows = _log(tmp_path / "run" / "log.csv")
    losses = [float(r["loss"]) for r in rows]
    assert len(rows) == 8 and rows[-1]["step"] == "40"
    assert np.mean(losses[-2:]) < 0.8 * np.mean(losses[:2]), losses
    assert isinstance(load_model(model_path), ARCHITECTURES[preset.split("-")[0]][0])
    assert read_checkpoint(model_path)["guided"] is True


def test_training_on_a_public_dataset_with_modified_pairs_and_degraded_gt_hints(tiny_middlebury2014, tmp_path):
    source = open_source(f"middlebury2014:{tiny_middlebury2014}")
    pair = source.sample(np.random.default_rng(0))
    assert set(pair.rights) == {"passive", "speckled"}
    assert (pair.rights["speckled"] >= pair.rights["passive"] - 1e-6).all()
    assert (pair.rights["speckled"] - pair.rights["passive"]).max() > 0.2  # speckles were added
    hinted = np.isfinite(pair.msl_hints["speckled"])
    assert 0.2 < hinted.mean() < 0.8 and not np.isfinite(pair.msl_hints["passive"]).any()
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=(f"middlebury2014:{tiny_middlebury2014}",),
                              steps=3, log_every=1, augment=STILL, threads=1, device="cpu")
    train(cfg, progress=False)
    assert len(_log(tmp_path / "run" / "log.csv")) == 3


def test_training_and_evaluation_build_the_same_modified_pair(tiny_middlebury2014):
    # One protocol (simulate.modified_right.modified_pair): a dataset pair drawn for training with a
    # seed is the pair evaluation scores for that seed, speckles and hints alike.
    from monobino.datasets import open_dataset
    from monobino.evaluation.evaluate import EvaluationConfig
    from monobino.evaluation.stereo_pairs import sample_conditions

    spec = f"middlebury2014:{tiny_middlebury2014}"
    pair = open_source(spec).sample(np.random.default_rng(3))
    rng = np.random.default_rng(3)
    dataset = open_dataset(spec)
    index = int(rng.integers(len(dataset)))  # what DatasetSource draws: the sample, then the seed
    seed = int(rng.integers(1 << 31))
    sample = next(dataset.samples_at([index]))
    (cond, speckled, dense, hints), (off, passive, *_) = sample_conditions(sample, EvaluationConfig(), seed)
    assert (cond, off) == ("on", "off")
    np.testing.assert_array_equal(pair.rights["speckled"], speckled)
    np.testing.assert_array_equal(pair.rights["passive"], passive)
    np.testing.assert_array_equal(pair.msl_hints["speckled"], dense)
    assert np.isfinite(hints).sum() < np.isfinite(dense).sum()  # evaluation samples its hints from them
    other = sample_conditions(sample, EvaluationConfig(), seed + 1)[0][1]
    assert np.abs(other - speckled).max() > 0.2  # another seed, other dots


@pytest.mark.slow
def test_training_resumes_from_its_checkpoint(tiny_capture_dir, tmp_path):
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=(str(tiny_capture_dir.parent),),
                              steps=4, log_every=2, checkpoint_every=2, augment=STILL, threads=1, device="cpu")
    train(cfg, progress=False)
    # Resuming restores the weights, the optimiser's moments and the schedule exactly.
    ckpt = read_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert (ckpt["guided"], ckpt["mix"]) == (cfg.hints.guided, cfg.mix)  # read as model.pt's when run
    state = _build(cfg, torch.device("cpu"))
    _resume(state, cfg, tmp_path / "run" / "checkpoint.pt")
    assert state.step == 4
    for k, v in state.model.state_dict().items():
        assert torch.equal(v, ckpt["state_dict"][k]), k
    moments = [s["exp_avg"] for s in state.optimizer.state_dict()["state"].values()]
    assert len(moments) == len(ckpt["optimizer"]["state"]) and any(float(m.abs().sum()) > 0 for m in moments)
    for a, b in zip(moments, (s["exp_avg"] for s in ckpt["optimizer"]["state"].values())):
        assert torch.equal(a, b)
    assert state.scheduler.get_last_lr() == [ckpt["scheduler"]["_last_lr"][0]]
    # Moving the run folder or changing how it runs (threads, logging) does not stop it resuming.
    (tmp_path / "run").rename(tmp_path / "moved")
    cfg = dataclasses.replace(cfg, out=tmp_path / "moved", threads=2, log_every=1)
    train(dataclasses.replace(cfg, steps=8, log_every=2), progress=False)
    assert read_checkpoint(tmp_path / "moved" / "checkpoint.pt")["step"] == 8
    train(dataclasses.replace(cfg, steps=120, log_every=2), progress=False)  # past the first schedule's end (104)
    assert read_checkpoint(tmp_path / "moved" / "checkpoint.pt")["step"] == 120
    assert [r["step"] for r in _log(tmp_path / "moved" / "log.csv")][:4] == ["2", "4", "6", "8"]
    with pytest.raises(MonobinoError, match="other settings"):
        train(dataclasses.replace(cfg, lr=1.0), progress=False)


def test_a_time_limit_stops_a_run_that_resumes_later(tiny_capture_dir, tmp_path):
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=(str(tiny_capture_dir.parent),),
                              steps=5, log_every=1, augment=STILL, threads=1, device="cpu", max_minutes=1e-6)
    model = train(cfg, progress=False)
    assert read_checkpoint(tmp_path / "run" / "checkpoint.pt")["step"] == 1 and read_checkpoint(model)["steps"] == 1
    train(dataclasses.replace(cfg, max_minutes=0.0), progress=False)  # the limit is not part of the run's identity
    assert read_checkpoint(tmp_path / "run" / "checkpoint.pt")["step"] == 5
    assert [r["step"] for r in _log(tmp_path / "run" / "log.csv")] == ["1", "2", "3", "4", "5"]


@pytest.mark.slow
def test_ddp_with_two_cpu_processes(tiny_capture_dir, tmp_path):
    torchrun = Path(sys.executable).with_name("torchrun")
    cmd = [str(torchrun), "--standalone", "--nproc_per_node", "2", "-m", "monobino.cli", "train", "raft-tiny",
           "--out", str(tmp_path / "ddp"), "--data", str(tiny_capture_dir.parent), "--steps", "6",
           "--log-every", "3", "--checkpoint-every", "3", "--threads", "1", "--device", "cpu",
           "--augment.crop", "64", "96"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert read_checkpoint(tmp_path / "ddp" / "checkpoint.pt")["step"] == 6
    assert [r["step"] for r in _log(tmp_path / "ddp" / "log.csv")] == ["3", "6"]
    # Extended with --steps, both ranks resume from the checkpoint.
    cmd[cmd.index("--steps") + 1] = "9"
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert read_checkpoint(tmp_path / "ddp" / "checkpoint.pt")["step"] == 9
    assert [r["step"] for r in _log(tmp_path / "ddp" / "log.csv")] == ["3", "6", "9"]
    # The exported model is the checkpoint's network at that step, weight for weight.
    exported, ckpt = read_checkpoint(tmp_path / "ddp" / "model.pt"), read_checkpoint(tmp_path / "ddp" / "checkpoint.pt")
    assert exported["steps"] == 9 and exported["state_dict"].keys() == ckpt["state_dict"].keys()
    got = exported["state_dict"]  # stored as float16 (export_half): the checkpoint's weights rounded alike
    assert all(torch.equal(got[k], v.to(got[k].dtype)) for k, v in ckpt["state_dict"].items())
    assert load_model(tmp_path / "ddp" / "model.pt").config == ckpt["config"]


def _ddp_time_limit(rank: int, world: int, store: str, data: str, out: str) -> None:
    import datetime

    import torch.distributed as dist

    from monobino.training import trainer

    # Rank 0's clock runs 10 s a reading (past the one-minute limit at its third step), rank 1's stands
    # still: rank 1 must stop with rank 0 all the same, or its next step would wait for rank 0 forever.
    readings = itertools.count(0, 10 if rank == 0 else 0)
    trainer._clock = lambda: float(next(readings))
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world))
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=world,
                            timeout=datetime.timedelta(seconds=60))
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=Path(out), data=(data,), steps=12, log_every=1,
                              augment=STILL, threads=1, device="cpu", max_minutes=1.0)
    train(cfg, progress=False)
    assert not dist.is_initialized()  # train released the process group it was handed


@pytest.mark.slow
def test_a_time_limit_stops_every_ddp_rank_at_the_same_step(tiny_capture_dir, tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_ddp_time_limit, args=(2, str(tmp_path / "store"), str(tiny_capture_dir.parent), str(tmp_path / "run")),
             nprocs=2, join=True)
    assert read_checkpoint(tmp_path / "run" / "checkpoint.pt")["step"] == 3
    assert read_checkpoint(tmp_path / "run" / "model.pt")["steps"] == 3
    assert [r["step"] for r in _log(tmp_path / "run" / "log.csv")] == ["1", "2", "3"]


def _ddp_gradients(rank: int, world: int, store: str, out: str) -> None:
    import torch.distributed as dist
    from torch.nn.parallel import DistributedDataParallel

    from monobino.stereo.networks import RAFT_PRESETS, build_model

    torch.set_num_threads(1)
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=world)
    torch.manual_seed(0)
    model = build_model(RAFT_PRESETS["tiny"])
    ddp = DistributedDataParallel(model)
    g = torch.Generator().manual_seed(100 + rank)  # each rank its own data
    left, right = torch.rand(1, 3, 32, 64, generator=g), torch.rand(1, 3, 32, 64, generator=g)
    gt = torch.rand(1, 1, 32, 64, generator=g) * 8
    loss, _ = sequence_loss(ddp(left, right), gt, torch.ones_like(gt, dtype=torch.bool))
    loss.backward()
    torch.save(torch.cat([p.grad.flatten() for p in model.parameters()]), f"{out}_{rank}.pt")
    dist.destroy_process_group()


@pytest.mark.slow
def test_ddp_averages_gradients_so_every_rank_steps_alike(tmp_path):
    import torch.multiprocessing as mp

    mp.spawn(_ddp_gradients, args=(2, str(tmp_path / "store"), str(tmp_path / "grad")), nprocs=2, join=True)
    g0, g1 = (torch.load(tmp_path / f"grad_{r}.pt") for r in (0, 1))
    assert float(g0.abs().sum()) > 0
    torch.testing.assert_close(g0, g1)  # averaged across ranks, though each saw other data


def test_sequence_loss_ignores_gt_beyond_the_networks_range():
    gt = torch.tensor([[[[10.0, 200.0]]]])
    pred = torch.tensor([[[[11.0, 127.0]]]])
    valid = torch.ones_like(gt, dtype=torch.bool)
    assert float(sequence_loss([pred], gt, valid)[0]) == pytest.approx((1 + 73) / 2)
    assert float(sequence_loss([pred], gt, valid, max_disparity=127.0)[0]) == pytest.approx(1.0)


@pytest.mark.parametrize("photo_probability", [0.0, 1.0])
def test_procedural_pairs_have_exact_gt_and_are_deterministic(photo_probability):
    import cv2

    from monobino.training.procedural import ProceduralConfig, procedural_pair, render_layers

    cfg = ProceduralConfig(size=(96, 160), photo_probability=photo_probability)
    left, right, gt = render_layers(np.random.default_rng(5), cfg)
    h, w = gt.shape
    xx, yy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))

    def warp_error(d):  # the right view sampled at x - d, against the left view
        back = cv2.remap(right, xx - d, yy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=-1)
        seen = (back >= 0).all(-1)
        return float(np.median(np.abs(back - left).max(-1)[seen]))

    assert np.isfinite(gt).all() and gt.min() > 0
    assert warp_error(gt) < 0.01  # the same albedo where the GT says (occlusions are a minority)
    assert warp_error(gt + 1.5) > 5 * warp_error(gt)  # the check can tell a wrong disparity
    a, b, c = procedural_pair(7, cfg), procedural_pair(7, cfg), procedural_pair(8, cfg)
    np.testing.assert_array_equal(a.rights["speckled"], b.rights["speckled"])
    np.testing.assert_array_equal(a.disparity, b.disparity)
    assert not np.array_equal(a.left, c.left)
    assert (a.rights["speckled"] >= a.rights["passive"] - 1e-6).all() and np.isfinite(a.msl_hints["speckled"]).any()


def test_photo_textures_come_from_a_folder_of_images_only(tmp_path):
    import cv2

    from monobino.errors import MonobinoError
    from monobino.training.procedural import ProceduralConfig, load_photos, render_layers

    photo = (np.random.default_rng(0).random((80, 120, 3)) * 255).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), photo)
    cv2.imwrite(str(tmp_path / "icon.png"), photo[:20, :20])  # too small to be a texture
    (tmp_path / "b.jpg").write_bytes(b"not an image")  # unreadable: skipped
    (tmp_path / "c.pkl").write_bytes(b"\x80\x04K\x01.")  # not an image suffix: never opened
    (only,) = load_photos(str(tmp_path))
    np.testing.assert_array_equal(only, photo)
    # With photo_probability 1 every textured layer shows a photograph: from a folder holding one flat
    # grey image, each layer is then flat (no gradient off its edges); synthetic patterns are not.
    flat = tmp_path / "flat"
    flat.mkdir()
    cv2.imwrite(str(flat / "grey.png"), np.full((80, 120, 3), 128, np.uint8))

    def median_gradient(photo_probability):
        cfg = ProceduralConfig(size=(64, 96), photos=str(flat), photo_probability=photo_probability,
                               plain_probability=0.0)
        left = render_layers(np.random.default_rng(3), cfg)[0]
        return float(np.median(np.abs(np.diff(left, axis=1))))

    assert median_gradient(1.0) < 1e-6 < 1e-3 < median_gradient(0.0)
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(MonobinoError, match="no readable image"):
        load_photos(str(empty))
    with pytest.raises(MonobinoError, match="not a folder"):
        load_photos(str(tmp_path / "missing"))


@pytest.mark.slow
def test_a_short_run_on_procedural_pairs_learns_to_match(tmp_path, tiny_capture_dir):
    from monobino.stereo.networks import network_disparity
    from monobino.training.procedural import ProceduralConfig, procedural_pair

    held_out = [procedural_pair(10_000 + i, ProceduralConfig(max_disparity=(16.0,), photo_probability=0.0))
                for i in range(3)]

    def epe(model):
        return np.mean([np.nanmean(np.abs(network_disparity(model, p.left, p.rights["passive"]) - p.disparity))
                        for p in held_out])

    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=("procedural:16",), mix="O",
                              steps=150, log_every=50, checkpoint_every=150, lr=2e-3, threads=1, device="cpu",
                              augment=dataclasses.replace(STILL, crop=(64, 96)))
    torch.manual_seed(cfg.seed)
    from monobino.stereo.networks import build_model

    before = epe(build_model(cfg.network).eval())
    model_path = train(cfg, progress=False)
    after = epe(load_model(model_path))
    # after / before: 0.44-0.63 over seeds 0-3 (float rounding differs between vector units, and 150
    # steps at this rate amplify it); an untrained or broken trainer stays near 1.
    assert after < 0.8 * before, (before, after)
    # The checkpoint trained here runs through ``monobino run``, dense and finite.
    from monobino.cli import main
    from monobino.io.images import read_pfm

    assert main(["run", str(tiny_capture_dir), "--out", str(tmp_path / "out"), "--method", str(model_path)]) == 0
    assert np.isfinite(read_pfm(tmp_path / "out" / "disparity.pfm")).mean() > 0.99


def test_init_weights_start_a_run_from_a_model_file(tmp_path, tiny_capture_dir):
    from monobino.stereo.networks import PSMNET_PRESETS, RAFT_PRESETS, build_model, save_model

    torch.manual_seed(3)
    source = build_model(RAFT_PRESETS["tiny"])
    save_model(tmp_path / "zero_start.pt", source)
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=(str(tiny_capture_dir.parent),),
                              steps=1, augment=STILL, threads=1, device="cpu", lr=1e-9,
                              network=dataclasses.replace(RAFT_PRESETS["tiny"], start="classical",
                                                          start_matcher="guided-sgm", start_gate=True),
                              init_weights=tmp_path / "zero_start.pt", export_half=False)
    classical = train(cfg, progress=False)
    trained = load_model(classical).state_dict()
    # The file's layers are taken (a 1e-9 learning rate barely moves them); the new start gates begin at zero.
    for k, v in source.state_dict().items():
        torch.testing.assert_close(trained[k], v, atol=1e-6, rtol=0)
    assert float(trained["start_gates.weight"].abs().max()) < 1e-6
    from monobino.stereo.networks.raft import GATE_SCALE, GATE_START_LOGIT

    torch.testing.assert_close(trained["start_gate_head.bias"], torch.full((2,), GATE_START_LOGIT / GATE_SCALE),
                               atol=1e-6, rtol=0)  # the gate starts mostly open
    # The other way: a zero-start network from the classical-start file takes all but its start layers.
    back = load_model(train(dataclasses.replace(cfg, out=tmp_path / "run3", network=RAFT_PRESETS["tiny"],
                                                init_weights=classical), progress=False)).state_dict()
    assert not any(k.startswith("start_") for k in back)
    for k, v in back.items():
        torch.testing.assert_close(v, trained[k], atol=1e-6, rtol=0)
    save_model(tmp_path / "psmnet.pt", build_model(PSMNET_PRESETS["tiny"]))
    with pytest.raises(MonobinoError, match="holds another network"):
        train(dataclasses.replace(cfg, out=tmp_path / "run2", init_weights=tmp_path / "psmnet.pt"), progress=False)


def test_data_workers_start_cleanly_after_the_trainer_used_openmp(tiny_capture_dir, tmp_path):
    """A worker forked from a process that already ran OpenMP threads is killed by libgomp when it
    runs its own (structured light, SGBM in the worker): workers start from a fork server."""
    from monobino.stereo import guided_sgm_disparity

    rng = np.random.default_rng(0)
    guided_sgm_disparity(rng.random((20, 40)).astype(np.float32), rng.random((20, 40)).astype(np.float32), 8)
    cfg = dataclasses.replace(TRAIN_PRESETS["raft-tiny"], out=tmp_path / "run", data=(str(tiny_capture_dir.parent),),
                              steps=2, log_every=1, augment=STILL, threads=2, device="cpu", workers=1)
    train(cfg, progress=False)
    assert len(_log(tmp_path / "run" / "log.csv")) == 2
