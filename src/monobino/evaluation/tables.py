"""The tables of an evaluation: metric sums per method and condition, pooled over samples, and
their markdown layouts (the paper's Tables 1 and 2)."""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from monobino.atomic import atomic_write_text
from monobino.evaluation.metrics import (DepthSums, MetricSums, confidence_histogram, sparsification,
                                         trusted_scores)
from monobino.io.report import fmt, fmt_mm
from monobino.pipeline import MODELS_DIR, NETWORK_METHODS

CONDITIONS = ("on", "off")
"""Projector on / off (on a dataset: the speckle-modified and the passive pair)."""
DEPTH_EDGES = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0]
"""Depth bins of the plots against depth, metres."""


def depth_binned_sums(disparity: np.ndarray, gt: np.ndarray, depth_m: np.ndarray, missing: str) -> list[dict]:
    """Metric sums of one prediction in each :data:`DEPTH_EDGES` bin of the GT depth (metres)."""
    out = []
    for lo, hi in zip(DEPTH_EDGES[:-1], DEPTH_EDGES[1:]):
        s = MetricSums()
        s.add(disparity, gt, (depth_m >= lo) & (depth_m < hi), missing)
        out.append(s.to_dict())
    return out


def pool_by_depth(per_sample: list[dict]) -> dict:
    """Pool the ``"by_depth"`` entries of per-sample sums: ``{method: [bin sums]}``."""
    table: dict = {}
    for rec in per_sample:
        for method, bins in rec.get("by_depth", {}).items():
            acc = table.setdefault(method, [MetricSums() for _ in bins])
            for a, b in zip(acc, bins):
                a.merge(b)
    return {m: [b.to_dict() for b in bins] for m, bins in table.items()}


def subset_sums(disparity: np.ndarray, gt: np.ndarray, no_hint: np.ndarray, missing: str) -> dict:
    """``{"all": sums, "no_hint": sums}`` of one prediction (see :class:`MetricSums`, ``missing``)."""
    out = {}
    for subset, mask in (("all", None), ("no_hint", no_hint)):
        s = MetricSums()
        s.add(disparity, gt, mask, missing)
        out[subset] = s.to_dict()
    return out


def input_fingerprint(root: Path, paths: Iterable[Path]) -> list[list]:
    """What identifies the files one sample's sums are computed from, for its cache key:
    ``[path relative to root, size in bytes, mtime in ns]`` per file, ``[path, None, None]`` for
    one that is absent (so that one appearing later is a change too).

    Convention: size and modification time, not a hash of the content, so that checking a cached
    evaluation reads no image. A file rewritten with the same size and its old mtime (restored, or
    within the file system's timestamp resolution) is not seen as changed.

    Raises:
        OSError: a file that exists cannot be examined.
    """
    out = []
    for p in paths:
        name = Path(p).relative_to(root).as_posix()
        try:
            st = os.stat(p)
        except FileNotFoundError:
            out.append([name, None, None])
        else:
            out.append([name, st.st_size, st.st_mtime_ns])
    return out


def cached_sums(path: Path, key: dict, compute: Callable[[], dict | None]) -> dict | None:
    """One sample's metric sums: read from ``path`` if it was stored with the same ``key``, else
    computed and stored there (atomically), so an interrupted evaluation resumes where it stopped.
    ``compute`` returns None for a sample it cannot score, or raises (nothing is stored either way,
    so a later run retries)."""
    if path.exists():
        try:
            rec = json.loads(path.read_text())
        except (OSError, ValueError):
            rec = {}
        if rec.get("key") == key:
            return rec["sums"]
    sums = compute()
    if sums is not None:
        atomic_write_text(path, json.dumps({"key": key, "sums": sums}))
    return sums


def method_label(method: str) -> str:
    """Row name: a method's name, a checkpoint's path as given (``runs/a/sgbm.pt`` is never ``sgbm``)."""
    return method


def file_label(label: str) -> str:
    """``label`` (:func:`method_label`) as part of a file name: a checkpoint path's separators as ``_``."""
    return label.replace("/", "_").replace("\\", "_")


def method_key(method: str) -> str:
    """What identifies a method's results in a cache: its name, and for a network its file's checksum."""
    # A retrained checkpoint must not reuse cached sums of the old one.
    if method.endswith(".pt"):
        return f"{method}@{zlib.crc32(Path(method).read_bytes()):08x}"
    if method in NETWORK_METHODS:
        return f"{method}@{zlib.crc32((MODELS_DIR / f'{method}.pt').read_bytes()):08x}"
    return method


def pool_sums(per_capture: list[dict]) -> dict:
    """Pool per-sample sums ``{condition: {method: {subset: sums}}}`` into
    ``{subset: {method: {condition: metrics}}}`` (metrics pooled over all pixels)."""
    table: dict = {}
    for rec in per_capture:
        rec = {k: v for k, v in rec.items() if k in CONDITIONS}
        for cond, methods in rec.items():
            for method, subsets in methods.items():
                for subset, d in subsets.items():
                    table.setdefault(subset, {}).setdefault(method, {}).setdefault(cond, MetricSums()).merge(d)
    return {sub: {m: {c: s.result().as_dict() for c, s in conds.items()} for m, conds in ms.items()} for sub, ms in table.items()}


def pool_table1(per_capture: list[dict]) -> dict:
    """Pool the ``"table1"`` entries of per-sample sums into ``{network: {right image: metrics}}``."""
    table: dict = {}
    for rec in per_capture:
        for method, rights in rec.get("table1", {}).items():
            for right, d in rights.items():
                table.setdefault(method, {}).setdefault(right, MetricSums()).merge(d)
    return {m: {r: s.result().as_dict() for r, s in rights.items()} for m, rights in table.items()}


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
                row += [fmt(r["epe"]), fmt(r["bad_0_5"], True), fmt(r["bad_1"], True), fmt(r["bad_2"], True), fmt(r["density"], True)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown_table1(table1: dict) -> str:
    """The Table-1 layout: rows are networks; EPE and Bad2 with the passive and the speckled right image."""
    lines = ["| network | EPE (passive) | EPE (speckled) | Bad2 % (passive) | Bad2 % (speckled) |", "|---|---|---|---|---|"]
    for m, rights in table1.items():
        p, s = rights.get("passive", {}), rights.get("speckled", {})
        lines.append(f"| {m} | {fmt(p.get('epe'))} | {fmt(s.get('epe'))} | {fmt(p.get('bad_2'), True)} | {fmt(s.get('bad_2'), True)} |")
    return "\n".join(lines)


def _sparse_hist(hist: np.ndarray) -> list[list[int]]:
    return [[int(i), int(g), int(b)] for i, (g, b) in enumerate(hist) if g or b]


def _dense_hist(rows: list[list[int]]) -> np.ndarray:
    hist = np.zeros((256, 2), np.int64)
    for i, g, b in rows:
        hist[i] += (g, b)
    return hist


def trust_sums(disparity: np.ndarray, measured: np.ndarray, confidence: np.ndarray, gt: np.ndarray,
               min_confidence: float, depth_m: np.ndarray | None = None, gt_depth_m: np.ndarray | None = None) -> dict:
    """What the confidence and the trusted depth are scored on, for one prediction.

    Args:
        disparity: (H, W) the dense answer, pixels, NaN = none.
        measured: (H, W) bool, where the method answered before filling.
        confidence: (H, W) float in [0, 1].
        gt: (H, W) GT disparity, pixels, NaN = unknown.
        min_confidence: what ``depth.png`` keeps.
        depth_m, gt_depth_m: (H, W) the answer's and the true depth, metres (None: no depth metrics).

    Returns:
        ``hist`` (:func:`~monobino.evaluation.metrics.confidence_histogram`, sparse rows
        ``[level, good, bad]``), ``baseline`` (the same for a confidence of 1 where measured, 0 where
        filled), and with depths ``depth`` / ``depth_dense``: :class:`DepthSums` of the trusted and of
        every answer, plus ``depth_by_range``: the trusted ones' in each :data:`DEPTH_EDGES` bin.
    """
    out = {"hist": _sparse_hist(confidence_histogram(disparity, gt, confidence)),
           "baseline": _sparse_hist(confidence_histogram(disparity, gt, measured.astype(np.float32)))}
    if depth_m is not None and gt_depth_m is not None:
        trusted = np.where(confidence >= min_confidence, depth_m, np.nan)
        for key, z in (("depth", trusted), ("depth_dense", depth_m)):
            d = DepthSums()
            d.add(z, gt_depth_m)
            out[key] = d.to_dict()
        bins = []
        for lo, hi in zip(DEPTH_EDGES[:-1], DEPTH_EDGES[1:]):
            d = DepthSums()
            d.add(trusted, gt_depth_m, (gt_depth_m >= lo) & (gt_depth_m < hi))
            bins.append(d.to_dict())
        out["depth_by_range"] = bins
    return out


def pool_trust(per_sample: list[dict], min_confidence: float) -> dict:
    """Pool the ``"trust"`` entries of per-sample sums: ``{method: {condition: scores}}`` with
    ``trusted_density`` and ``trusted_bad_2`` (%, of the pixels ``depth.png`` keeps), ``ause`` and
    ``ause_baseline`` (percentage points, the confidence's and "measured = 1, filled = 0"'s),
    ``curve`` and ``baseline_curve`` (:class:`~monobino.evaluation.metrics.Sparsification` as dicts),
    and where depths were scored ``depth`` / ``depth_dense`` (:class:`~monobino.evaluation.metrics.DepthMetrics`
    as dicts) and ``depth_by_range`` (one per :data:`DEPTH_EDGES` bin)."""
    acc: dict = {}
    for rec in per_sample:
        for cond, methods in rec.get("trust", {}).items():
            for method, t in methods.items():
                a = acc.setdefault(method, {}).setdefault(cond, {"hist": 0, "baseline": 0})
                a["hist"] = a["hist"] + _dense_hist(t["hist"])
                a["baseline"] = a["baseline"] + _dense_hist(t["baseline"])
                for key in ("depth", "depth_dense"):
                    if key in t:
                        a.setdefault(key, DepthSums()).merge(t[key])
                if "depth_by_range" in t:
                    bins = a.setdefault("depth_by_range", [DepthSums() for _ in t["depth_by_range"]])
                    for b, d in zip(bins, t["depth_by_range"]):
                        b.merge(d)
    out: dict = {}
    for method, conds in acc.items():
        for cond, a in conds.items():
            curve, base = sparsification(a["hist"]), sparsification(a["baseline"])
            density, bad = trusted_scores(a["hist"], min_confidence)
            r = {"trusted_density": density, "trusted_bad_2": bad, "ause": curve.ause, "ause_baseline": base.ause,
                 "curve": curve.as_dict(), "baseline_curve": base.as_dict()}
            for key in ("depth", "depth_dense"):
                if key in a:
                    r[key] = a[key].result().as_dict()
            if "depth_by_range" in a:
                r["depth_by_range"] = [b.result().as_dict() for b in a["depth_by_range"]]
            out.setdefault(method, {})[cond] = r
    return out


def markdown_trust_table(trust: dict, methods: tuple[str, ...], min_confidence: float,
                         conditions: tuple[str, ...] = CONDITIONS) -> str:
    """Trusted depth and confidence per method: the share of the GT pixels ``depth.png`` keeps, the
    share of those off by > 2 px, and AUSE of the confidence and of "measured = 1, filled = 0"."""
    head = "| method | " + " | ".join(f"trusted % ({c}) | trusted Bad2 % ({c}) | AUSE ({c}) | AUSE measured/filled ({c})"
                                     for c in conditions) + " |"
    lines = [head, "|" + "---|" * (1 + 4 * len(conditions))]
    for m in methods:
        row = [m]
        for c in conditions:
            r = trust.get(m, {}).get(c)
            row += ["-"] * 4 if r is None else [fmt(r["trusted_density"], True), fmt(r["trusted_bad_2"], True),
                                                 fmt(r["ause"], True), fmt(r["ause_baseline"], True)]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def markdown_depth_table(trust: dict, methods: tuple[str, ...], key: str = "depth",
                         conditions: tuple[str, ...] = CONDITIONS) -> str:
    """Depth-unit metrics per method and condition (``key``: ``depth`` = the trusted pixels,
    ``depth_dense`` = every answer); empty when no depth was scored."""
    lines = ["| method | projector | AbsRel | MAE mm | RMSE mm | δ<1.25 % | off >2% % | off >5% % | off >10% % | density % |",
             "|" + "---|" * 10]
    for m in methods:
        for c in conditions:
            d = trust.get(m, {}).get(c, {}).get(key)
            if d is None:
                continue
            lines.append(f"| {m} | {c} | {fmt(d['abs_rel'])} | {fmt_mm(d['mae_mm'])} | {fmt_mm(d['rmse_mm'])} | "
                         f"{fmt(d['delta_1_25'], True)} | {fmt(d['off_2pct'], True)} | {fmt(d['off_5pct'], True)} | "
                         f"{fmt(d['off_10pct'], True)} | {fmt(d['density'], True)} |")
    return "\n".join(lines) if len(lines) > 2 else ""


def trust_sections(trust: dict, methods: tuple[str, ...], min_confidence: float) -> str:
    """The markdown an evaluation adds for the trusted depth: the trust table and the depth-unit tables."""
    md = (f"\nTrusted depth (what depth.png keeps: confidence >= {min_confidence:g}), its Bad2, and the confidence's "
          "AUSE (area between its sparsification curve of Bad2 and the oracle's, percentage points, lower is better) "
          "against a confidence of 1 where the method measured and 0 where it filled:\n\n"
          + markdown_trust_table(trust, methods, min_confidence) + "\n")
    for key, what in (("depth", "the trusted pixels (depth.png)"), ("depth_dense", "every answer (depth_dense.png)")):
        table = markdown_depth_table(trust, methods, key)
        if table:
            md += f"\nIn depth units, {what}, against the true depth:\n\n{table}\n"
    return md
