"""The Table-2 layout on any stereo dataset: the passive pair as it is, and the paper's "modified"
pair (speckles on the right image) with hints from the GT degraded like structured-light output."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from monobino.datasets.base import StereoDataset, StereoSample
from monobino.evaluation.driver import EvaluationConfig, EvaluationSamples, evaluate_samples, missing_mode
from monobino.evaluation.tables import file_label, input_fingerprint, method_label, subset_sums, trust_sums
from monobino.io.images import rgb_to_grey, write_image
from monobino.io.preview import error_map
from monobino.pipeline import match_measured, rectified_confidence
from monobino.reproject import disparity_range, sample_hints
from monobino.simulate.modified_right import ModifyConfig, modified_pair

CONDITION_NAMES = {"on": "modified", "off": "passive"}


def _map_name(sample: str, method: str, condition: str) -> str:
    return f"{sample}_{file_label(method)}_{CONDITION_NAMES[condition]}.png"


def _depths(disparity: np.ndarray, gt: np.ndarray, calibration) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The answer's and the true depth, metres, where the dataset gives its geometry (else None, None)."""
    if calibration is None:
        return None, None
    with np.errstate(divide="ignore", invalid="ignore"):
        return tuple(np.where(d + calibration.doffs_px > 0,
                              calibration.baseline_m * calibration.focal_px / (d + calibration.doffs_px), np.nan)
                     for d in (disparity, gt))


def sample_conditions(sample: StereoSample, config: EvaluationConfig, seed: int,
                      modify: ModifyConfig = ModifyConfig()) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray]]:
    """The two pairs a sample is scored on, as ``(condition, right, dense hints, hints)``: ``"on"``, the
    paper's modified pair (:func:`~monobino.simulate.modified_right.modified_pair`, as training builds it)
    with ``config.pipeline.hint_fraction`` of its hints; ``"off"``, the passive pair without hints.
    Images (H, W) float32 in [0, 1]; hints (H, W) float32 pixels, NaN = none."""
    gt = sample.disparity
    passive = rgb_to_grey(sample.right)
    speckled, dense = modified_pair(passive, gt, seed, modify)
    hints = sample_hints(dense, config.pipeline.hint_fraction, seed, config.pipeline.hint_grid)
    none = np.full_like(gt, np.nan)
    return [("on", speckled, dense, hints), ("off", passive, none, none)]


def evaluate_sample(sample: StereoSample, config: EvaluationConfig, seed: int, modify: ModifyConfig = ModifyConfig(),
                    maps_dir: Path | None = None) -> dict:
    """Metric sums of one sample: ``{"on" (modified) / "off" (passive): {method: {subset: sums}}}``.

    The classical matchers search ``config.num_disparities`` or, when it is 0, the sample's own
    range (:attr:`StereoSample.num_disparities`): never a range read off the ground truth.
    """
    gt = sample.disparity
    nd = disparity_range(config.num_disparities or sample.num_disparities)
    out: dict = {}
    for cond, right, cond_dense, cond_hints in sample_conditions(sample, config, seed, modify):
        out[cond] = {}
        no_hint = ~np.isfinite(cond_hints)
        for method in config.methods:
            dense_in = cond_dense if cond == "on" else None
            disp, measured, margin = match_measured(method, sample.left, right, cond_hints, nd, config.pipeline,
                                                    dense_in)
            # A depth output holds disparities from 1 px to the largest searched (DepthStream.depth_range_m).
            in_range = (disp >= 1) & (disp <= nd)
            confidence = rectified_confidence(method, disp, measured, sample.left, dense_in, cost_margin=margin)
            confidence[~in_range] = 0.0
            missing = missing_mode(method)
            label = method_label(method)
            out[cond][label] = subset_sums(disp, gt, no_hint, missing)
            out.setdefault("trust", {}).setdefault(cond, {})[label] = trust_sums(
                disp, measured, confidence, gt, config.pipeline.min_confidence,
                *_depths(np.where(in_range, disp, np.nan), gt, sample.calibration))
            if maps_dir is not None:
                write_image(maps_dir / _map_name(sample.name, label, cond), error_map(disp, gt))
    return out


def evaluate_dataset(dataset: StereoDataset, out_dir: Path, config: EvaluationConfig = EvaluationConfig(),
                     seed: int = 0, progress: bool = True) -> tuple[dict, str]:
    """Evaluate every sample of ``dataset``; resumable like :func:`~monobino.evaluation.evaluate.evaluate_folder`,
    each sample's sums stored under its path relative to the dataset root and keyed by its files
    (:meth:`~monobino.datasets.base.StereoDataset.inputs`, by size and mtime) and its seed
    (``seed`` + its index). A broken sample is reported on stderr, listed under ``"failed"`` in
    ``results.json`` and skipped; one without GT is skipped.

    Raises:
        MonobinoError: every sample failed (after the outputs are written).
    """
    out_dir = Path(out_dir)
    maps_dir = out_dir / "error_maps" if config.error_maps else None

    def compute(i: int) -> dict | None:
        sample = dataset.load(i)
        if sample.disparity is None:
            return None
        return evaluate_sample(sample, config, seed + i, maps_dir=maps_dir)

    samples = EvaluationSamples(
        names=[f.name for f in dataset.files], compute=compute, kind="samples",
        key=lambda i: {"inputs": input_fingerprint(dataset.root, dataset.inputs(i)), "seed": seed + i},
        intro=lambda n: (f"Evaluated {n} pairs of {dataset.kind} under {dataset.root}. Columns 'on' = modified (speckles "
               f"added to the right image; hints: {100 * config.pipeline.hint_fraction:g}% of the GT degraded like "
               "structured light, whose dense version is the 'msl' row), 'off' = the passive pair as it is. Pooled "
               "over pixels; missing predictions count as 0 px."),
        title=f"monobino evaluation: {dataset.kind} under {dataset.root}",
        summary=lambda n: (f"{n} pairs; 'on' = speckle-modified right image with hints from degraded GT, 'off' = the "
                           "passive pair; pooled over pixels, missing predictions count as 0 px."),
        map_name=_map_name)
    return evaluate_samples(samples, out_dir, config, config.cache_key(), progress)
