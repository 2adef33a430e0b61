"""The tables of an evaluation: metric sums per method and condition, pooled over samples, and
their markdown layouts (the paper's Tables 1 and 2)."""

from __future__ import annotations

import json
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from monobino.atomic import atomic_write_text
from monobino.evaluation.metrics import MetricSums
from monobino.io.report import fmt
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


def cached_sums(path: Path, key: dict, compute: Callable[[], dict | None]) -> dict | None:
    """One sample's metric sums: read from ``path`` if it was stored with the same ``key``, else
    computed and stored there (atomically), so an interrupted evaluation resumes where it stopped.
    ``compute`` returns None for a sample it cannot score (nothing is stored, so a later run retries)."""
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
    """Row name: a checkpoint's file name without ``.pt``."""
    return Path(method).stem if method.endswith(".pt") else method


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
