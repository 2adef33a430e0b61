"""The paper's Table 2 for every method over a folder of captures: projector on / off ×
EPE, Bad0.5, Bad1, Bad2 (plus density), on all ground-truth pixels and on pixels without a hint."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.errors import MonobinoError
from monobino.evaluation.metrics import MetricSums
from monobino.io.atomic import atomic_write_text
from monobino.io.capture import Capture, read_capture
from monobino.io.images import write_image
from monobino.io.preview import error_map
from monobino.pipeline import METHODS, PipelineConfig, run_pipeline

CONDITIONS = ("on", "off")
SUBSETS = ("all", "no_hint")


@dataclass(frozen=True)
class EvaluationConfig:
    """What ``monobino evaluate`` runs."""

    methods: tuple[str, ...] = ("sgbm", "msl", "guided-sgm")
    """Methods (rows of the table)."""
    pipeline: PipelineConfig = PipelineConfig()
    """Settings of the stages."""
    error_maps: bool = True
    """Write an error-map PNG per capture, method and projector state."""


def _missing_mode(method: str) -> str:
    # Structured light is a sparse sensor: judged on the pixels it reports, with its density.
    return "skip" if method == "msl" else "count"


def find_captures(root: Path) -> list[Path]:
    """Capture folders under ``root`` (``root`` itself if it is one), sorted."""
    root = Path(root)
    if not root.is_dir():
        raise MonobinoError(f"{root}: folder does not exist")
    if (root / "rig.yaml").exists():
        return [root]
    found = sorted(p.parent for p in root.glob("*/rig.yaml"))
    if not found:
        raise MonobinoError(f"{root}: no capture folders (folders with a rig.yaml) found")
    return found


def evaluate_capture(capture: Capture, config: EvaluationConfig, maps_dir: Path | None = None) -> dict:
    """Metric sums for one capture: ``{condition: {method: {subset: sums}}}`` as plain dicts."""
    if capture.gt is None:
        raise MonobinoError(f"{capture.name}: no ground truth (gt/disparity.pfm) to evaluate against")
    gt = capture.gt.disparity
    out: dict = {}
    for cond in CONDITIONS:
        if cond == "off" and capture.ir_off is None:
            continue
        out[cond] = {}
        msl = None
        for method in config.methods:
            res = run_pipeline(capture, method, config.pipeline, projector=cond, msl=msl)
            msl = res.msl
            no_hint = ~np.isfinite(res.rectification.to_original_rgb(res.hints))
            out[cond][method] = {}
            for subset, mask in (("all", None), ("no_hint", no_hint)):
                s = MetricSums()
                s.add(res.disparity, gt, mask, _missing_mode(method))
                out[cond][method][subset] = s.__dict__ | {"n_bad": list(s.n_bad)}
            if maps_dir is not None:
                write_image(maps_dir / f"{capture.name}_{method}_projector-{cond}.png", error_map(res.disparity, gt))
    return out


def _pool(per_capture: list[dict]) -> dict:
    table: dict = {}
    for rec in per_capture:
        for cond, methods in rec.items():
            for method, subsets in methods.items():
                for subset, d in subsets.items():
                    s = table.setdefault(subset, {}).setdefault(method, {}).setdefault(cond, MetricSums())
                    s.abs_err += d["abs_err"]
                    s.n_bad = tuple(a + b for a, b in zip(s.n_bad, d["n_bad"]))
                    s.n_scored += d["n_scored"]
                    s.n_gt += d["n_gt"]
                    s.n_pred += d["n_pred"]
    return {sub: {m: {c: s.result().as_dict() for c, s in conds.items()} for m, conds in ms.items()} for sub, ms in table.items()}


def _fmt(x: float, pct: bool = False) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.2f}" if pct else f"{x:.3f}"


def markdown_table(pooled: dict, subset: str, methods: tuple[str, ...]) -> str:
    """The Table-2 layout: rows are methods; projector on / off × EPE, Bad0.5, Bad1, Bad2, density."""
    head = "| method | EPE (on) | Bad0.5 % (on) | Bad1 % (on) | Bad2 % (on) | density % (on) | EPE (off) | Bad0.5 % (off) | Bad1 % (off) | Bad2 % (off) | density % (off) |"
    lines = [head, "|" + "---|" * 11]
    for m in methods:
        row = [m]
        for cond in CONDITIONS:
            r = pooled.get(subset, {}).get(m, {}).get(cond)
            if r is None:
                row += ["-"] * 5
            else:
                row += [_fmt(r["epe"]), _fmt(r["bad_0_5"], True), _fmt(r["bad_1"], True), _fmt(r["bad_2"], True), _fmt(r["density"], True)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def evaluate_folder(root: Path, out_dir: Path, config: EvaluationConfig = EvaluationConfig(),
                    progress: bool = True) -> tuple[dict, str]:
    """Evaluate every capture under ``root``; write ``results.json``, ``results.md`` and error maps to ``out_dir``.

    Resumable: each capture's sums are stored in ``out_dir/per_capture/NAME.json`` as soon as it is
    done, and a later run with the same methods reuses them.

    Returns:
        the pooled metrics and the markdown text.
    """
    for m in config.methods:
        if m not in METHODS:
            raise MonobinoError(f"--methods: unknown '{m}' (choose from {', '.join(METHODS)})")
    folders = find_captures(root)
    per_dir = Path(out_dir) / "per_capture"
    maps_dir = Path(out_dir) / "error_maps" if config.error_maps else None
    per_dir.mkdir(parents=True, exist_ok=True)
    key = {"methods": list(config.methods), "pipeline": repr(config.pipeline)}
    records = []
    for folder in tqdm(folders, desc="evaluate", unit="capture", disable=not progress):
        cache = per_dir / f"{folder.name}.json"
        if cache.exists():
            rec = json.loads(cache.read_text())
            if rec.get("key") == key:
                records.append(rec["sums"])
                continue
        sums = evaluate_capture(read_capture(folder), config, maps_dir)
        atomic_write_text(cache, json.dumps({"key": key, "sums": sums}))
        records.append(sums)
    pooled = _pool(records)
    md = (
        f"Evaluated {len(folders)} captures under {root}. Disparity metrics pooled over pixels; "
        "missing predictions of dense methods count as 0 px (bad at every threshold); msl is scored on the "
        "pixels it reports, with its density.\n\n"
        "All ground-truth pixels:\n\n" + markdown_table(pooled, "all", config.methods) + "\n\n"
        "Pixels without a hint:\n\n" + markdown_table(pooled, "no_hint", config.methods) + "\n"
    )
    atomic_write_text(Path(out_dir) / "results.json", json.dumps({"captures": [f.name for f in folders], "metrics": pooled}, indent=2))
    atomic_write_text(Path(out_dir) / "results.md", md)
    return pooled, md
