"""``monobino train``: presets, the loop, resumable checkpoints, CSV logs, DDP through ``torchrun``."""

from __future__ import annotations

import csv
import gc
import io
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader
from tqdm import tqdm

from monobino.errors import MonobinoError
from monobino.atomic import atomic_write_text
from monobino.stereo.networks.checkpoint import build_model, read_checkpoint, save_model
from monobino.training.config import TrainConfig
from monobino.training.data import StereoTrainingSet, open_source
from monobino.training.loss import sequence_loss

LOG_FIELDS = ("step", "loss", "epe", "bad_2", "lr", "seconds")
"""Columns of log.csv: means over the rows' steps (bad_2 in %), the learning rate, training seconds so far."""


def _distributed() -> tuple[int, int, int]:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return int(os.environ.get("RANK", "0")), int(os.environ.get("LOCAL_RANK", "0")), world


def _device(name: str, local_rank: int) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise MonobinoError("--device cuda: no CUDA device is available")
        return torch.device("cuda", local_rank)
    if name != "cpu":
        raise MonobinoError(f"--device: 'auto', 'cpu' or 'cuda', got {name!r}")
    return torch.device("cpu")


def _read_log(path: Path, upto: int) -> list[dict]:
    if not path.exists():
        return []
    with path.open() as f:
        return [r for r in csv.DictReader(f) if int(r["step"]) <= upto]


def _write_log(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, LOG_FIELDS)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


@dataclass(eq=False)
class TrainState:
    """What a run carries from step to step: the model (and its DDP wrapper), optimiser, schedule,
    the step reached and the training seconds spent before this process started."""

    model: torch.nn.Module
    ddp: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LRScheduler
    step: int = 0
    seconds_before: float = 0.0


def _setup(cfg: TrainConfig) -> tuple[int, int, torch.device]:
    rank, local_rank, world = _distributed()
    device = _device(cfg.device, local_rank)
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    if device.type == "cuda":
        torch.cuda.set_device(device)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    return rank, world, device


def _build(cfg: TrainConfig, device: torch.device) -> TrainState:
    torch.manual_seed(cfg.seed)
    model = build_model(cfg.network).to(device)
    div = cfg.network.divisor
    if cfg.augment.crop[0] % div or cfg.augment.crop[1] % div:
        raise MonobinoError(f"--augment.crop: {cfg.augment.crop} must be multiples of {div} for this model")
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, eps=1e-8)
    scheduler = torch.optim.lr_scheduler.OneCycleLR(optimizer, cfg.lr, total_steps=cfg.steps + 100, pct_start=0.01,
                                                    cycle_momentum=False, anneal_strategy="linear")
    return TrainState(model, model, optimizer, scheduler)


def _resume(state: TrainState, cfg: TrainConfig, ckpt_path: Path) -> None:
    """Load a checkpoint of the same run (same :meth:`TrainConfig.resume_key`) into ``state``."""
    ckpt = read_checkpoint(ckpt_path)
    if ckpt.get("resume_key") != cfg.resume_key():
        raise MonobinoError(f"{ckpt_path}: belongs to a run with other settings (use another --out)")
    state.model.load_state_dict(ckpt["state_dict"])
    state.optimizer.load_state_dict(ckpt["optimizer"])
    if state.scheduler.state_dict()["total_steps"] == ckpt["scheduler"]["total_steps"]:
        state.scheduler.load_state_dict(ckpt["scheduler"])
    else:
        # A run extended with --steps: follow the new schedule from the step reached.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for _ in range(min(int(ckpt["step"]), cfg.steps)):
                state.scheduler.step()
    state.step, state.seconds_before = int(ckpt["step"]), float(ckpt.get("seconds", 0.0))


def _init_from(state: TrainState, cfg: TrainConfig) -> None:
    # Settings that do not change the layers (iterations) may differ. Only a classical start's own
    # layers may be on one side alone: the model lacks them (a zero-start network from a classical-start
    # file: dropped) or the file does (they keep their initialisation; gates at zero start the model as
    # the one it comes from).
    ckpt = read_checkpoint(cfg.init_weights)
    try:
        missing, unexpected = state.model.load_state_dict(
            {k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}, strict=False)
    except RuntimeError:
        missing, unexpected = [], ["(a layer of another shape)"]
    if any(not k.startswith("start_") for k in [*missing, *unexpected]):
        raise MonobinoError(f"--init-weights: {cfg.init_weights} holds another network ({ckpt['config']}); "
                            "pass its --network settings")


def _data(cfg: TrainConfig, rank: int, step: int):
    cache = cfg.cache_dir or Path(cfg.out) / "cache"
    # A resumed run continues with fresh data rather than replaying the pairs it has seen.
    stream_seed = cfg.seed * 1_000_003 + rank * 7919 + step
    sources = [open_source(s, stream_seed, cache, photos=cfg.photos) for s in cfg.data]
    dataset = StereoTrainingSet(sources, cfg.mix, cfg.hints, cfg.augment, stream_seed,
                                start=cfg.network.start_matcher if cfg.network.start == "classical"
                                else None)
    # Workers start from a fresh server process, not by fork: a process that already ran OpenMP
    # (torch's and numba's threads) cannot fork safely, and libgomp kills such a child.
    return iter(DataLoader(dataset, batch_size=cfg.batch_size, num_workers=cfg.workers,
                           persistent_workers=cfg.workers > 0,
                           multiprocessing_context="forkserver" if cfg.workers > 0 else None))


def _save_checkpoint(state: TrainState, cfg: TrainConfig, path: Path, seconds: float) -> None:
    # "guided" as in model.pt: a checkpoint passed as --method gets hints only if it was trained with them.
    save_model(path, state.model, {"optimizer": state.optimizer.state_dict(), "scheduler": state.scheduler.state_dict(),
                                   "step": state.step, "seconds": seconds, "resume_key": cfg.resume_key(),
                                   "guided": cfg.hints.guided, "mix": cfg.mix})


def _export(state: TrainState, cfg: TrainConfig, path: Path) -> None:
    save_model(path, state.model, {"guided": cfg.hints.guided, "mix": cfg.mix, "steps": state.step,
                                   "train_config": repr(cfg)}, half=cfg.export_half)


def train_step(state: TrainState, cfg: TrainConfig, batch: dict[str, torch.Tensor]) -> dict[str, float]:
    """One optimiser step on ``batch`` (tensors on the model's device); returns loss, EPE and Bad2."""
    hints = batch["hints"] if cfg.hints.guided else None
    extra = {k: batch[k] for k in ("start", "start_valid") if k in batch}
    preds = state.ddp(batch["left"], batch["right"], hints, **extra)
    loss, metrics = sequence_loss(preds, batch["disparity"], batch["valid"], cfg.gamma, cfg.network.max_disparity_px)
    if not torch.isfinite(loss):
        raise MonobinoError(f"training diverged at step {state.step} (loss {float(loss)}); lower --lr")
    state.optimizer.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(state.model.parameters(), cfg.clip)
    state.optimizer.step()
    state.scheduler.step()
    state.step += 1
    return {"loss": float(loss.detach()), **metrics}


def _clock() -> float:
    """Seconds of a monotonic clock: the time limit's (a test gives each rank its own)."""
    return time.monotonic()


def _shutdown(state: TrainState | None, loader, world: int, clean: bool) -> None:
    """Release what a run holds, in the order that lets every rank end alike: the data workers, the
    DDP wrapper (its reducer uses the process group), the guided-SGM threads; then, after a barrier
    on a clean end, the process group. On a failure there is no barrier: the other ranks may never
    reach it (they stop at their next collective, which fails once this process group is gone)."""
    # A multi-process loader's iterator joins its workers now, not in a finaliser at interpreter exit.
    shutdown = getattr(loader, "_shutdown_workers", None)
    if shutdown is not None:
        shutdown()
    if state is not None:
        state.ddp = state.model
    gc.collect()  # the DDP wrapper is freed here, while its process group still exists
    from monobino.stereo.sgm.paths import stop_path_threads

    stop_path_threads()
    if world > 1 and dist.is_initialized():
        if clean:
            dist.barrier()
        dist.destroy_process_group()


def train(cfg: TrainConfig, progress: bool = True) -> Path:
    """Train (or resume) a network as ``cfg`` says; returns the exported ``model.pt``.

    Launch under ``torchrun --nproc_per_node N`` for data-parallel training: each process takes
    ``batch_size`` pairs per step from its own seeded stream, gradients are averaged (NCCL on GPUs,
    gloo on CPUs) and rank 0 writes the checkpoint and logs. Every rank releases its data workers,
    its DDP wrapper and its process group before it returns or raises (:func:`_shutdown`).
    """
    rank, world, device = _setup(cfg)
    out = Path(cfg.out)
    ckpt_path, log_path = out / "checkpoint.pt", out / "log.csv"
    state = loader = bar = None
    clean = False
    try:
        if rank == 0:
            out.mkdir(parents=True, exist_ok=True)
            atomic_write_text(out / "config.txt", repr(cfg) + "\n")
        state = _build(cfg, device)
        if ckpt_path.exists():
            _resume(state, cfg, ckpt_path)
        elif cfg.init_weights is not None:
            _init_from(state, cfg)
        if world > 1:
            state.ddp = DistributedDataParallel(state.model)
        loader = _data(cfg, rank, state.step)

        rows = _read_log(log_path, state.step) if rank == 0 else []
        bar = tqdm(total=cfg.steps, initial=state.step, desc="train", unit="step", disable=not progress or rank != 0)
        acc: dict[str, list[float]] = {"loss": [], "epe": [], "bad_2": []}
        t0 = _clock()
        state.model.train()
        while state.step < cfg.steps:
            batch = {k: v.to(device, non_blocking=True) for k, v in next(loader).items()}
            for k, v in train_step(state, cfg, batch).items():
                acc[k].append(v)
            bar.update(1)
            seconds = state.seconds_before + _clock() - t0
            out_of_time = cfg.max_minutes > 0 and _clock() - t0 >= 60 * cfg.max_minutes
            if cfg.max_minutes > 0 and world > 1:  # every process stops at the same step
                flag = torch.tensor([float(out_of_time)], device=device)
                dist.all_reduce(flag, op=dist.ReduceOp.MAX)
                out_of_time = bool(flag.item())
            last = state.step == cfg.steps or out_of_time
            if rank == 0 and (state.step % cfg.log_every == 0 or last):
                row = {"step": state.step, **{k: f"{np.nanmean(v):.4f}" for k, v in acc.items()},
                       "lr": f"{state.scheduler.get_last_lr()[0]:.3e}", "seconds": f"{seconds:.1f}"}
                rows.append(row)
                _write_log(log_path, rows)
                bar.set_postfix(loss=row["loss"], epe=row["epe"])
                acc = {k: [] for k in acc}
            if rank == 0 and (state.step % cfg.checkpoint_every == 0 or last):
                _save_checkpoint(state, cfg, ckpt_path, seconds)
            if out_of_time:
                break
        final = out / "model.pt"
        if rank == 0:
            _export(state, cfg, final)
        clean = True
        return final
    finally:
        if bar is not None:
            bar.close()
        _shutdown(state, loader, world, clean)
