"""The paper's tables over a folder of captures.

Table 2, every method: projector on / off × EPE, Bad0.5, Bad1, Bad2 (plus density), on all
ground-truth pixels and on pixels without a hint. Table 1, the networks: EPE with the passive
(``ir_off``) and the speckled (``ir``) right image, guided ones with sparse GT samples as hints."""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.atomic import atomic_write_text
from monobino.errors import MonobinoError
from monobino.evaluation.metrics import MetricSums
from monobino.evaluation.tables import (CONDITIONS, DEPTH_EDGES, cached_sums, depth_binned_sums, markdown_table,
                                        markdown_table1, method_key, method_label, pool_by_depth, pool_sums,
                                        pool_table1, pool_trust, subset_sums, trust_sections, trust_sums)
from monobino.io.capture import Capture, find_captures, read_capture
from monobino.io.images import write_image
from monobino.io.preview import error_map
from monobino.io.report import link_if_exists, write_evaluation_report
from monobino.pipeline import DEFAULT_METHOD, NETWORK_METHODS, DepthResult, PipelineConfig, check_method, is_network, run_pipeline
from monobino.reproject import sample_hints
from monobino.stereo.confidence import MODEL_PATH as CONFIDENCE_MODEL
from monobino.rig import rectification

TABLE1_RIGHTS = (("passive", "off"), ("speckled", "on"))


@dataclass(frozen=True)
class EvaluationConfig:
    """What ``monobino evaluate`` runs."""

    methods: tuple[str, ...] = ("sgbm", "sgbm+fill", "msl", "guided-sgm", "guided-sgm+fill",
                                "msl+guided-sgm+fill") + NETWORK_METHODS[::-1]
    """Methods (rows of the tables): names (``+fill``: a classical matcher with its holes filled
    along the row, the dense peer of the networks) or network checkpoints (``*.pt``)."""
    table1_gt_fraction: float = 0.05
    """Table 1: share of the GT pixels given to guided networks as hints (the paper: 5%)."""
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    """Settings of the stages."""
    error_maps: bool = True
    """Write an error-map PNG per sample, method and projector state."""
    num_disparities: int = 0
    """Search range of the classical matchers on a public dataset, pixels (0: the dataset's own,
    from its calibration file where it declares one, else the reader's default). Capture folders
    take it from the rig and ``pipeline.min_depth_m``."""

    def cache_key(self) -> dict:
        """What the cached per-sample sums depend on (not where networks run)."""
        return {"methods": [method_key(m) for m in self.methods], "pipeline": repr(replace(self.pipeline, device="cpu")),
                "table1_gt_fraction": self.table1_gt_fraction, "num_disparities": self.num_disparities,
                "confidence": f"{zlib.crc32(CONFIDENCE_MODEL.read_bytes()):08x}"}


def missing_mode(method: str) -> str:
    # Structured light is a sparse sensor: judged on the pixels it reports, with its density.
    return "skip" if method == "msl" else "count"


def evaluate_capture(capture: Capture, config: EvaluationConfig, maps_dir: Path | None = None,
                     on_result: Callable[[DepthResult, str], None] | None = None) -> dict:
    """Metric sums for one capture: ``{condition: {method: {subset: sums}}, "table1": ...}`` as plain dicts.

    Args:
        capture: a capture with ground truth.
        config: what to run.
        maps_dir: where error maps go (None: none written).
        on_result: called with each Table-2 result and its projector state (``"on"`` / ``"off"``),
            e.g. to write the outputs of ``run`` without running the methods again.
    """
    if capture.gt is None:
        raise MonobinoError(f"{capture.name}: no ground truth (gt/disparity.pfm) to evaluate against")
    gt = capture.gt.disparity
    out: dict = {}
    msls = {}
    for cond in CONDITIONS:
        if cond == "off" and capture.ir_off is None:
            continue
        out[cond] = {}
        msl = None
        for method in config.methods:
            res = run_pipeline(capture, method, config.pipeline, projector=cond, msl=msl)
            msl = msls[cond] = res.msl
            if on_result is not None:
                on_result(res, cond)
            if cond == "on":
                out.setdefault("by_depth", {})[method_label(method)] = depth_binned_sums(
                    res.disparity, gt, capture.gt.depth_m, missing_mode(method))
            no_hint = ~np.isfinite(res.rectification.to_original_rgb(res.hints))
            out[cond][method_label(method)] = subset_sums(res.disparity, gt, no_hint, missing_mode(method))
            out.setdefault("trust", {}).setdefault(cond, {})[method_label(method)] = trust_sums(
                res.disparity, res.measured, res.confidence, gt, config.pipeline.min_confidence, res.depth_m,
                capture.gt.depth_m)
            if maps_dir is not None:
                write_image(maps_dir / f"{capture.name}_{method_label(method)}_projector-{cond}.png",
                            error_map(res.disparity, gt))
    if capture.ir_off is not None:
        gt_hints = sample_hints(rectification(capture.rig).rectify_rgb_map(gt), config.table1_gt_fraction,
                                config.pipeline.hint_seed)
        for method in filter(is_network, config.methods):
            for right, cond in TABLE1_RIGHTS:
                res = run_pipeline(capture, method, config.pipeline, projector=cond, msl=msls.get(cond), hints=gt_hints)
                s = MetricSums()
                s.add(res.disparity, gt, None, "count")
                out.setdefault("table1", {}).setdefault(method_label(method), {})[right] = s.to_dict()
    return out


def evaluate_folder(root: Path, out_dir: Path, config: EvaluationConfig = EvaluationConfig(),
                    progress: bool = True, on_result: Callable[[DepthResult, str], None] | None = None) -> tuple[dict, str]:
    """Evaluate every capture under ``root``; write ``results.json``, ``results.md`` and error maps to ``out_dir``.

    Resumable: each capture's sums are stored in ``out_dir/per_capture/NAME.json`` as soon as it is
    done, and a later run with the same settings and methods reuses them.

    ``on_result`` is passed to :func:`evaluate_capture` (called only for captures not in the cache).

    Returns:
        the pooled metrics and the markdown text.
    """
    for m in config.methods:
        check_method(m, "--methods")
    folders = find_captures(root)
    per_dir = Path(out_dir) / "per_capture"
    maps_dir = Path(out_dir) / "error_maps" if config.error_maps else None
    key = config.cache_key()
    records = [cached_sums(per_dir / f"{folder.name}.json", key,
                           lambda: evaluate_capture(read_capture(folder), config, maps_dir, on_result))
               for folder in tqdm(folders, desc="evaluate", unit="capture", disable=not progress)]
    pooled = pool_sums(records)
    labels = tuple(method_label(m) for m in config.methods)
    table1 = pool_table1(records)
    trust = pool_trust(records, config.pipeline.min_confidence)
    md = (
        f"Evaluated {len(folders)} captures under {root}. Disparity metrics pooled over pixels; "
        "missing predictions of dense methods count as 0 px (bad at every threshold); msl is scored on the "
        "pixels it reports, with its density.\n\n"
        "Table 2, all ground-truth pixels:\n\n" + markdown_table(pooled, "all", labels) + "\n\n"
        "Pixels without a hint:\n\n" + markdown_table(pooled, "no_hint", labels) + "\n"
        + trust_sections(trust, labels, config.pipeline.min_confidence)
    )
    if table1:
        md += ("\nTable 1, networks with the passive (ir_off) or speckled (ir) right image; guided networks get "
               f"{100 * config.table1_gt_fraction:g}% of the GT pixels as hints:\n\n" + markdown_table1(table1) + "\n")
    atomic_write_text(Path(out_dir) / "results.json", json.dumps(
        {"captures": [f.name for f in folders], "metrics": pooled, "table1": table1,
         "min_confidence": config.pipeline.min_confidence, "trust": trust}, indent=2))
    atomic_write_text(Path(out_dir) / "results.md", md)
    names = [f.name for f in folders]
    write_evaluation_report(
        Path(out_dir) / "report.html", f"monobino evaluation: {root}",
        f"{len(folders)} captures; disparity metrics pooled over pixels; missing predictions of dense methods "
        "count as 0 px, structured light (msl) is scored on the pixels it reports.",
        pooled, labels, CONDITIONS, [(n, pool_sums([r])) for n, r in zip(names, records)],
        lambda n, m, c: link_if_exists(out_dir, f"error_maps/{n}_{m}_projector-{c}.png"), table1,
        pool_by_depth(records), DEPTH_EDGES, trust, config.pipeline.min_confidence, DEFAULT_METHOD)
    return pooled, md
