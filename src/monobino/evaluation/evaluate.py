"""The paper's tables over a folder of captures.

Table 2, every method: projector on / off × EPE, Bad0.5, Bad1, Bad2 (plus density), on all
ground-truth pixels and on pixels without a hint. Table 1, the networks: EPE with the passive
(``ir_off``) and the speckled (``ir``) right image, guided ones with sparse GT samples as hints."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from monobino.errors import MonobinoError
from monobino.evaluation.driver import EvaluationConfig, EvaluationSamples, evaluate_samples, missing_mode
from monobino.evaluation.metrics import MetricSums
from monobino.evaluation.tables import (CONDITIONS, depth_binned_sums, file_label, input_fingerprint, method_label,
                                        subset_sums, trust_sums)
from monobino.io.capture import Capture, capture_files, find_captures, read_capture
from monobino.io.images import write_image
from monobino.io.preview import error_map
from monobino.pipeline import DepthResult, is_network, run_pipeline
from monobino.reproject import sample_hints
from monobino.rig import rectification
from monobino.structured_light import msl_depth

__all__ = ["EvaluationConfig", "evaluate_capture", "evaluate_folder"]

TABLE1_RIGHTS = (("passive", "off"), ("speckled", "on"))


def _map_name(capture: str, method: str, condition: str) -> str:
    return f"{capture}_{file_label(method)}_projector-{condition}.png"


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
        # Structured light once per projector state, with the fusion's weak-match guide (a method
        # that does not use it ignores it).
        msl = msls[cond] = msl_depth(capture.ir if cond == "on" else capture.ir_off, capture.reference, capture.rig,
                                     config.pipeline.msl, config.pipeline.min_depth_m)
        for method in config.methods:
            res = run_pipeline(capture, method, config.pipeline, projector=cond, msl=msl)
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
                write_image(maps_dir / _map_name(capture.name, method_label(method), cond), error_map(res.disparity, gt))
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
    """Evaluate every capture under ``root``; write ``results.json``, ``results.md``, ``report.html``
    and error maps to ``out_dir`` (:func:`~monobino.evaluation.driver.evaluate_samples`).

    Resumable: each capture's sums are stored in ``out_dir/per_capture/NAME.json`` as soon as it is
    done, and a later run reuses them while the settings, the methods (and their model files) and
    the capture's files (:func:`~monobino.io.capture.capture_files`, by size and mtime) are
    the same. A capture that cannot be read or scored is reported on stderr, listed under
    ``"failed"`` in ``results.json`` and skipped.

    ``on_result`` is passed to :func:`evaluate_capture` (called only for captures not in the cache).

    Returns:
        the pooled metrics and the markdown text.

    Raises:
        MonobinoError: no capture under ``root``, or every one failed (after the outputs are written).
    """
    folders = find_captures(root)
    maps_dir = Path(out_dir) / "error_maps" if config.error_maps else None
    samples = EvaluationSamples(
        names=[f.name for f in folders],
        compute=lambda i: evaluate_capture(read_capture(folders[i], gt="required"), config, maps_dir, on_result),
        key=lambda i: {"inputs": input_fingerprint(folders[i], capture_files(folders[i]))},
        kind="captures",
        intro=lambda n: (f"Evaluated {n} captures under {root}. Disparity metrics pooled over pixels; "
               "missing predictions of dense methods count as 0 px (bad at every threshold); msl is scored on the "
               "pixels it reports, with its density."),
        title=f"monobino evaluation: {root}",
        summary=lambda n: (f"{n} captures; disparity metrics pooled over pixels; missing predictions of dense "
                 "methods count as 0 px, structured light (msl) is scored on the pixels it reports."),
        map_name=_map_name)
    return evaluate_samples(samples, out_dir, config, config.cache_key(), progress)
