"""Training settings as dataclasses (no torch import, so the CLI can list them cheaply) and the
named presets of ``monobino train``."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from monobino.stereo.networks.config import PSMNET_PRESETS, RAFT_PRESETS, PSMNetConfig, RAFTStereoConfig


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation of one training pair."""

    crop: tuple[int, int] = (160, 288)
    """Crop (height, width), pixels; multiples of the network's divisor."""
    scale_range: tuple[float, float] = (0.8, 1.25)
    """Range of the random resize factor (disparity and hints scale with it)."""
    scale_probability: float = 0.5
    """Probability of resizing a pair at all."""
    vertical_jitter_px: float = 1.0
    """Largest vertical shift of the right image, pixels (imperfect rectification)."""
    gain_range: tuple[float, float] = (0.6, 1.4)
    """Per-view brightness gain, drawn independently for the two views."""
    gamma_range: tuple[float, float] = (0.75, 1.35)
    """Per-view gamma, drawn independently for the two views."""
    colour_jitter: float = 0.1
    """Largest relative change of one RGB channel's gain in the left view."""
    noise_max: float = 0.02
    """Largest standard deviation of added Gaussian noise per view, image units."""


@dataclass(frozen=True)
class HintConfig:
    """Hints during training (the paper's G)."""

    guided: bool = True
    """Train with hints (G); otherwise (``--hints.no-guided``) the network never sees one."""
    msl_fraction: float = 0.1
    """Share of the valid structured-light pixels kept as hints, as at inference."""
    gt_probability: float = 0.25
    """Probability that a pair's hints are sparse GT samples instead of structured light."""
    gt_fraction: float = 0.05
    """Share of the GT pixels sampled when the hints come from GT (the paper's SceneFlow setting: 5%)."""
    gt_noise_px: float = 0.25
    """Standard deviation of the noise added to GT hints, pixels."""
    drop_probability: float = 0.2
    """Probability that a pair has no hints at all, so the model stays a passive matcher too."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; the checkpoint stores it. The network itself is the
    ``network`` field of :class:`RAFTTrainConfig` / :class:`PSMNetTrainConfig`."""

    out: Path = Path("runs/raft-small")
    """Run folder: checkpoint.pt (resumed automatically), model.pt, log.csv, config.txt."""
    data: tuple[str, ...] = ("sim:half",)
    """Data sources, drawn from with equal probability (repeat one to weight it): ``procedural``
    (textured layers at slanted disparities, endless: teaches matching; ``procedural:D`` with
    disparities up to D px), ``sim:half`` / ``sim:full`` /
    ``sim:RIG.yaml`` (simulator on the fly, endless), a
    folder of capture folders with ground truth (``captures:PATH`` or ``PATH``), or a public dataset
    ``sceneflow:`` / ``irs:`` / ``middlebury2005:`` / ``middlebury2006:`` / ``middlebury2014:`` /
    ``kitti2012:`` / ``kitti2015:`` / ``eth3d:`` + PATH (right image as grey IR, speckles added by the
    paper's "modified" transform, hints from degraded GT)."""
    photos: Path | None = None
    """Folder of photographs that ``procedural`` layers are textured with (half of its textured
    layers; images only, ``make photos`` unpacks the ones scikit-image ships); default: the two
    sample photographs matplotlib ships."""
    mix: Literal["O", "M", "OM"] = "OM"
    """Right images: O passive (projector off), M with speckles, OM both at random."""
    hints: HintConfig = field(default_factory=HintConfig)
    """Guidance during training (G)."""
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    """Augmentation."""
    steps: int = 20000
    """Optimiser steps."""
    batch_size: int = 4
    """Pairs per step and process (DDP: each process takes this many)."""
    lr: float = 4e-4
    """Peak learning rate (one-cycle schedule, AdamW)."""
    weight_decay: float = 1e-5
    """AdamW weight decay."""
    gamma: float = 0.9
    """Sequence-loss decay."""
    clip: float = 1.0
    """Gradient-norm clip."""
    seed: int = 0
    """Seed of the data stream and of the initial weights."""
    workers: int = 0
    """DataLoader worker processes per training process (0: load in the training process)."""
    threads: int = 0
    """torch CPU threads per process (0: torch's default)."""
    device: str = "auto"
    """``auto`` (CUDA if available), ``cpu`` or ``cuda``."""
    log_every: int = 25
    """Steps between log rows."""
    checkpoint_every: int = 250
    """Steps between checkpoints."""
    cache_dir: Path | None = None
    """Where structured-light hints of capture folders are cached (default: OUT/cache)."""
    export_half: bool = True
    """Store model.pt's weights as float16 (half the size to ship)."""
    init_weights: Path | None = None
    """Start a new run from this model file's weights (same network config; e.g. a bundled model,
    to continue its training with a fresh optimiser)."""
    max_minutes: float = 0.0
    """Stop after this much training wall time in this process, minutes (checkpoint and model.pt are
    written; the same command resumes); 0: run all ``steps``. The learning-rate schedule still follows
    ``steps``: size them to the time (as ``scripts/train_gpu.sh`` does) and keep this as a guard."""


    def resume_key(self) -> str:
        """What a checkpoint must share with this config to be resumed by it: everything that
        changes the maths, not where the run lives, how long it runs, nor how it is computed
        (threads, workers, device, logging, export)."""
        d = dataclasses.asdict(self)
        for name in ("out", "steps", "workers", "threads", "device", "log_every", "checkpoint_every", "cache_dir",
                     "export_half", "init_weights", "max_minutes"):
            d.pop(name)
        return json.dumps(d, sort_keys=True, default=str)


@dataclass(frozen=True)
class RAFTTrainConfig(TrainConfig):
    """Training a RAFT-Stereo-like network."""

    network: RAFTStereoConfig = field(default_factory=RAFTStereoConfig)
    """The network (widths, levels, iterations, GSM); stored in the checkpoint."""


@dataclass(frozen=True)
class PSMNetTrainConfig(TrainConfig):
    """Training a PSMNet-like network."""

    network: PSMNetConfig = field(default_factory=PSMNetConfig)
    """The network (widths, hourglasses, disparity range, GSM); stored in the checkpoint."""


def _raft(size: str, **kw) -> RAFTTrainConfig:
    return RAFTTrainConfig(out=Path(f"runs/raft-{size}"), network=RAFT_PRESETS[size], **kw)


def _psmnet(size: str, **kw) -> PSMNetTrainConfig:
    return PSMNetTrainConfig(out=Path(f"runs/psmnet-{size}"), network=PSMNET_PRESETS[size], **kw)


TRAIN_PRESETS: dict[str, TrainConfig] = {
    "raft-tiny": _raft("tiny", steps=200, batch_size=2, lr=1e-3, augment=AugmentConfig(crop=(64, 96)), log_every=5,
                       checkpoint_every=50),
    "raft-small": _raft("small"),
    "raft-full": _raft("full", steps=200000, batch_size=8, lr=2e-4, augment=AugmentConfig(crop=(320, 720))),
    "psmnet-tiny": _psmnet("tiny", steps=200, batch_size=2, lr=1e-3, gamma=0.8, augment=AugmentConfig(crop=(64, 96)),
                           log_every=5, checkpoint_every=50),
    "psmnet-small": _psmnet("small", gamma=0.8),
    "psmnet-full": _psmnet("full", steps=100000, batch_size=8, lr=1e-3, gamma=0.8, augment=AugmentConfig(crop=(256, 512))),
}
"""Named starting points of ``monobino train PRESET``; every field, the network's included, can still be overridden."""
