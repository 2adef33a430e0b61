"""Training data: rectified pairs with GT disparity from capture folders or from the simulator
on the fly, mixed as the paper's O / M / OM, with structured-light or GT hints for G training."""

from __future__ import annotations

import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from monobino.errors import MonobinoError
from monobino.io.capture import Capture, find_captures, read_capture
from monobino.io.images import rgb_to_grey
from monobino.pipeline import PipelineConfig, msl_hints
from monobino.reproject import sample_hints
from monobino.rig import rectification
from monobino.rig.presets import PRESETS, preset
from monobino.rig.rigfile import load_rig
from monobino.simulate.modified_right import ModifyConfig, modified_pair
from monobino.simulate.config import SimConfig
from monobino.simulate.render import render_reference, simulate_capture
from monobino.stereo.start import classical_start
from monobino.structured_light import MSLConfig
from monobino.training.augment import augment_pair
from monobino.training.config import AugmentConfig, HintConfig
from monobino.training.pair import TrainingPair
from monobino.training.procedural import ProceduralConfig, ProceduralSource, load_photos

MIXES = {"O": ("passive",), "M": ("speckled",), "OM": ("passive", "speckled")}
"""The paper's data mixes: which right image a training pair uses (O: projector off, M: speckles)."""


def pair_from_capture(capture: Capture, msl: MSLConfig = MSLConfig(), cache: Path | None = None) -> TrainingPair:
    """Rectify a capture into a training pair; structured-light hints are cached in ``cache`` (a
    folder) because they cost more than reading the images."""
    if capture.gt is None:
        raise MonobinoError(f"{capture.name}: no ground truth (gt/disparity.pfm) to train on")
    rect = rectification(capture.rig)
    rights, hints = {}, {}
    for key, ir in (("speckled", capture.ir), ("passive", capture.ir_off)):
        if ir is None:
            continue
        rights[key] = rect.rectify_ir(ir)
        path = None
        if cache is not None:
            digest = zlib.crc32(np.ascontiguousarray(ir).tobytes()) ^ zlib.crc32(repr(msl).encode())
            path = cache / f"{capture.name}_{key}_{digest:08x}.npy"
        if path is not None and path.exists():
            hints[key] = np.load(path)
        else:
            hints[key] = msl_hints(ir, capture, rect, msl)[1]
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_suffix(f".{np.random.randint(1 << 30)}.tmp.npy")
                np.save(tmp, hints[key])
                tmp.replace(path)
    return TrainingPair(rect.rectify_rgb(capture.rgb), rights, rect.rectify_rgb_map(capture.gt.disparity), hints)


class CaptureSource:
    """Capture folders with ground truth (e.g. written by ``monobino simulate``)."""

    def __init__(self, root: str | Path, msl: MSLConfig = MSLConfig(), cache: Path | None = None):
        self.folders = find_captures(Path(root))
        self.msl, self.cache = msl, cache

    def sample(self, rng: np.random.Generator) -> TrainingPair:
        folder = self.folders[int(rng.integers(len(self.folders)))]
        return pair_from_capture(read_capture(folder, gt="required"), self.msl, self.cache)


class SimulatorSource:
    """The simulator on the fly: an endless, seeded stream of new random rooms."""

    def __init__(self, rig_name: str, seed: int, msl: MSLConfig = MSLConfig(), sim: SimConfig = SimConfig()):
        self.rig = preset(rig_name) if rig_name in PRESETS else load_rig(rig_name)
        self.seed, self.msl, self.sim = seed, msl, sim
        self.reference = render_reference(self.rig, sim)

    def sample(self, rng: np.random.Generator) -> TrainingPair:
        seed = self.seed + int(rng.integers(1 << 30))
        return pair_from_capture(simulate_capture(self.rig, seed, self.sim, reference=self.reference), self.msl)


class DatasetSource:
    """A public stereo dataset (:mod:`monobino.datasets`): the right image as grey IR, its speckled
    version from the paper's "modified" transform, and hints from the GT degraded like
    structured-light output (there is no MSL sensor in such data). Broken samples are skipped
    with a one-line report."""

    def __init__(self, dataset, modify: ModifyConfig = ModifyConfig()):
        self.dataset, self.modify = dataset, modify

    def sample(self, rng: np.random.Generator) -> TrainingPair:
        for _ in range(100):
            s = next(self.dataset.samples_at([int(rng.integers(len(self.dataset)))]), None)
            if s is None or s.disparity is None:
                continue
            passive = rgb_to_grey(s.right)
            speckled, hints = modified_pair(passive, s.disparity, int(rng.integers(1 << 31)), self.modify)
            none = np.full(s.disparity.shape, np.nan, np.float32)
            return TrainingPair(s.left, {"passive": passive, "speckled": speckled}, s.disparity,
                                {"passive": none, "speckled": hints})
        raise MonobinoError(f"{self.dataset.root}: no readable sample with GT disparity found")


def open_source(spec: str, seed: int = 0, cache: Path | None = None, msl: MSLConfig = MSLConfig(),
                photos: Path | None = None):
    """``procedural`` or ``procedural:D`` (:mod:`monobino.training.procedural`; D: the largest
    disparity; ``photos``: its folder of photographs, None: matplotlib's), ``sim:half`` / ``sim:full`` /
    ``sim:RIG.yaml`` (simulator on the fly), a dataset as ``KIND:PATH``
    (:data:`monobino.datasets.READERS`: ``sceneflow:``, ``irs:``, ``kitti2015:``, …; ``captures:PATH``
    or just ``PATH`` is a folder of capture folders, with structured light run on them)."""
    from monobino.datasets import is_dataset_spec, open_dataset

    kind, _, rest = spec.partition(":")
    if kind == "procedural":
        config = ProceduralConfig(photos=None if photos is None else str(photos))
        if rest:
            try:
                config = replace(config, max_disparity=(float(rest),))
            except ValueError:
                raise MonobinoError(f"--data: {spec!r}: procedural:D takes the largest disparity D in pixels") from None
        load_photos(config.photos)  # a bad folder fails here, not in a data worker
        return ProceduralSource(seed, config)
    if kind == "sim":
        return SimulatorSource(rest or "half", seed, msl)
    if is_dataset_spec(spec):
        return DatasetSource(open_dataset(spec))
    path = rest if kind == "captures" else spec
    if not Path(path).is_dir():
        raise MonobinoError(f"--data: {spec!r} is neither sim:PRESET, KIND:PATH nor an existing folder of captures")
    return CaptureSource(path, msl, cache)


def _hints_for(pair: TrainingPair, key: str, cfg: HintConfig, rng: np.random.Generator) -> np.ndarray:
    gt = pair.disparity
    none = np.full(gt.shape, np.nan, np.float32)
    if not cfg.guided or rng.random() < cfg.drop_probability:
        return none
    if rng.random() < cfg.gt_probability:
        h = sample_hints(gt, cfg.gt_fraction, int(rng.integers(1 << 31)))
        return (h + rng.normal(0, cfg.gt_noise_px, size=h.shape)).astype(np.float32)
    return sample_hints(pair.msl_hints[key], cfg.msl_fraction, int(rng.integers(1 << 31)))


START_NUM_DISPARITIES = 128
"""The matcher's search range when a classical start is computed for a training crop (never from the GT)."""


class StereoTrainingSet(IterableDataset):
    """Endless stream of augmented crops as tensors: ``left`` (3, h, w), ``right`` (3, h, w) in [0, 1],
    ``disparity`` (1, h, w) pixels (0 where unknown), ``valid`` (1, h, w) bool, ``hints`` (1, h, w)
    pixels, NaN = none, and with ``start`` also ``start`` (1, h, w) and ``start_valid`` (1, h, w) bool:
    the classical estimate a classical-start network refines (:func:`monobino.stereo.start.classical_start`).

    Args:
        sources: objects with ``sample(rng) -> TrainingPair`` (:func:`open_source`).
        mix: ``"O"``, ``"M"`` or ``"OM"``.
        hints: G settings.
        augment: augmentation.
        seed: stream seed; each DataLoader worker and DDP rank must pass a different one.
        start: also compute the classical start of each crop with this matcher
            (:data:`monobino.stereo.start.START_MATCHERS`); None: no start.
        dot_repair_px: the start's dot repair, as the pipeline's
            (:attr:`monobino.pipeline.PipelineConfig.dot_repair_px`). The start has no weak-match
            guide: training pairs carry no structured-light result.
    """

    def __init__(self, sources: list, mix: str, hints: HintConfig, augment: AugmentConfig, seed: int,
                 start: str | None = None, dot_repair_px: int = PipelineConfig.dot_repair_px):
        if mix not in MIXES:
            raise MonobinoError(f"--mix: unknown '{mix}' (choose from {', '.join(MIXES)})")
        self.sources, self.mix, self.hints, self.augment, self.seed = sources, mix, hints, augment, seed
        self.start, self.dot_repair_px = start, dot_repair_px

    def item(self, rng: np.random.Generator) -> dict[str, torch.Tensor]:
        """One training crop drawn with ``rng``."""
        pair = self.sources[int(rng.integers(len(self.sources)))].sample(rng)
        keys = [k for k in MIXES[self.mix] if k in pair.rights]
        if not keys:
            raise MonobinoError(f"--mix {self.mix}: a training pair has no {' or '.join(MIXES[self.mix])} right image")
        key = keys[int(rng.integers(len(keys)))]
        # The dense structured light is cropped and scaled with the images; hints are sampled after.
        left, right, disp, dense = augment_pair(pair.left, pair.rights[key], pair.disparity, pair.msl_hints[key],
                                                self.augment, rng)
        hints = _hints_for(TrainingPair(left, {key: right}, disp, {key: dense}), key, self.hints, rng)
        valid = np.isfinite(disp) & (disp > 0)
        out = {
            "left": torch.from_numpy(left).permute(2, 0, 1).contiguous(),
            "right": torch.from_numpy(right)[None].expand(3, -1, -1).contiguous(),
            "disparity": torch.from_numpy(np.where(valid, disp, 0).astype(np.float32))[None],
            "valid": torch.from_numpy(valid)[None],
            "hints": torch.from_numpy(hints)[None],
        }
        if self.start is not None:
            start, start_valid = classical_start(rgb_to_grey(left), right, START_NUM_DISPARITIES,
                                                 dense if key == "speckled" else None, hints, self.start,
                                                 dot_repair_px=self.dot_repair_px)
            out["start"] = torch.from_numpy(start)[None]
            out["start_valid"] = torch.from_numpy(start_valid)[None]
        return out

    def __iter__(self):
        info = get_worker_info()
        rng = np.random.default_rng([self.seed, info.id if info else 0])
        while True:
            yield self.item(rng)
