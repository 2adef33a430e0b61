"""The Table-2 layout on any stereo dataset: the passive pair as it is, and the paper's "modified"
pair (speckles on the right image) with hints from the GT degraded like structured-light output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.atomic import atomic_write_text
from monobino.datasets.base import StereoDataset, StereoSample
from monobino.evaluation.evaluate import EvaluationConfig, missing_mode
from monobino.evaluation.tables import (CONDITIONS, cached_sums, markdown_table, method_label, pool_sums, pool_trust,
                                        subset_sums, trust_sections, trust_sums)
from monobino.io.images import rgb_to_grey, write_image
from monobino.io.preview import error_map
from monobino.io.report import link_if_exists, write_evaluation_report
from monobino.pipeline import DEFAULT_METHOD, check_method, match_measured, rectified_confidence
from monobino.reproject import disparity_range, sample_hints
from monobino.simulate.modified_right import ModifyConfig, modified_pair

CONDITION_NAMES = {"on": "modified", "off": "passive"}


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
                write_image(maps_dir / f"{sample.name}_{method_label(method)}_{CONDITION_NAMES[cond]}.png",
                            error_map(disp, gt))
    return out


def evaluate_dataset(dataset: StereoDataset, out_dir: Path, config: EvaluationConfig = EvaluationConfig(),
                     seed: int = 0, progress: bool = True) -> tuple[dict, str]:
    """Evaluate every sample of ``dataset``; resumable like :func:`evaluate_folder`, each sample's sums
    stored under its path relative to the dataset root. A broken sample is reported by path on
    stderr and skipped."""
    for m in config.methods:
        check_method(m, "--methods")
    out_dir = Path(out_dir)
    per_dir = out_dir / "per_sample"
    maps_dir = out_dir / "error_maps" if config.error_maps else None
    key = {**config.cache_key(), "seed": seed}
    records, names = [], []
    for i, f in enumerate(tqdm(dataset.files, desc="evaluate", unit="pair", disable=not progress)):
        def compute(i: int = i) -> dict | None:
            sample = next(dataset.samples_at([i]), None)
            if sample is None or sample.disparity is None:
                return None
            return evaluate_sample(sample, config, seed + i, maps_dir=maps_dir)

        sums = cached_sums(per_dir / f"{f.name}.json", key, compute)
        if sums is not None:
            records.append(sums)
            names.append(f.name)
    pooled = pool_sums(records)
    labels = tuple(method_label(m) for m in config.methods)
    trust = pool_trust(records, config.pipeline.min_confidence)
    md = (f"Evaluated {len(names)} pairs of {dataset.kind} under {dataset.root}. Columns 'on' = modified (speckles "
          f"added to the right image; hints: {100 * config.pipeline.hint_fraction:g}% of the GT degraded like "
          "structured light, whose dense version is the 'msl' row), 'off' = the passive pair as it is. Pooled over "
          "pixels; missing predictions count as 0 px.\n\n"
          + markdown_table(pooled, "all", labels) + "\n\nPixels without a hint:\n\n"
          + markdown_table(pooled, "no_hint", labels) + "\n"
          + trust_sections(trust, labels, config.pipeline.min_confidence))
    atomic_write_text(out_dir / "results.json", json.dumps({"samples": names, "metrics": pooled,
                                                            "min_confidence": config.pipeline.min_confidence,
                                                            "trust": trust}, indent=2))
    atomic_write_text(out_dir / "results.md", md)
    write_evaluation_report(
        out_dir / "report.html", f"monobino evaluation: {dataset.kind} under {dataset.root}",
        f"{len(names)} pairs; 'on' = speckle-modified right image with hints from degraded GT, 'off' = the passive "
        "pair; pooled over pixels, missing predictions count as 0 px.",
        pooled, labels, CONDITIONS, [(n, pool_sums([r])) for n, r in zip(names, records)],
        lambda n, m, c: link_if_exists(out_dir, f"error_maps/{n}_{m}_{CONDITION_NAMES[c]}.png"),
        trust=trust, min_confidence=config.pipeline.min_confidence, default=DEFAULT_METHOD)
    return pooled, md
