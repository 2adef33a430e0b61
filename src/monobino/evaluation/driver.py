"""One evaluation driver for capture folders and public datasets: per-sample sums cached as they are
computed (resumable, keyed by the settings and the sample's input files), pooled, written as
``results.json``, ``results.md`` and ``report.html``; a sample that cannot be computed is reported and
skipped."""

from __future__ import annotations

import json
import sys
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from monobino.atomic import atomic_write_text
from monobino.errors import MonobinoError, one_line
from monobino.evaluation.tables import (CONDITIONS, DEPTH_EDGES, cached_sums, markdown_table, markdown_table1,
                                        method_key, method_label, pool_by_depth, pool_sums, pool_table1, pool_trust,
                                        trust_sections)
from monobino.io.report import link_if_exists, write_evaluation_report
from monobino.pipeline import DEFAULT_METHOD, NETWORK_METHODS, PipelineConfig, check_method
from monobino.stereo.confidence import MODEL_PATH as CONFIDENCE_MODEL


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
        """What every sample's cached sums depend on (not where networks run): the settings, each
        method with its network file's checksum and the confidence model's (the sample's own files
        are added per sample, :attr:`EvaluationSamples.key`)."""
        return {"methods": [method_key(m) for m in self.methods], "pipeline": repr(replace(self.pipeline, device="cpu")),
                "table1_gt_fraction": self.table1_gt_fraction, "num_disparities": self.num_disparities,
                "confidence": f"{zlib.crc32(CONFIDENCE_MODEL.read_bytes()):08x}"}


def missing_mode(method: str) -> str:
    # Structured light is a sparse sensor: judged on the pixels it reports, with its density.
    return "skip" if method == "msl" else "count"


@dataclass(frozen=True)
class EvaluationSamples:
    """What an evaluation runs over, for :func:`evaluate_samples`."""

    names: list[str]
    """One per sample: the name of its cached sums and of its rows."""
    compute: Callable[[int], dict | None]
    """The metric sums of sample ``i`` (:func:`monobino.evaluation.evaluate.evaluate_capture`,
    :func:`monobino.evaluation.stereo_pairs.evaluate_sample`); None: it cannot be scored (skipped,
    not a failure). A ``ValueError`` or ``OSError`` (a ``MonobinoError`` among them) fails the sample."""
    key: Callable[[int], dict]
    """What sample ``i``'s sums depend on beyond the settings: the fingerprint of every file its
    computation reads (:func:`~monobino.evaluation.tables.input_fingerprint`) and anything else of
    its own (a seed)."""
    kind: str
    """``captures`` or ``samples``: the cache folder (``per_capture`` / ``per_sample``) and the list's
    key in ``results.json``."""
    intro: Callable[[int], str]
    """The first paragraph of ``results.md`` for the number of samples scored: what was evaluated
    and how it is scored."""
    title: str
    """The report's heading."""
    summary: Callable[[int], str]
    """The report's sentence on what was evaluated, for the number of samples scored."""
    map_name: Callable[[str, str, str], str]
    """The error map's file name under ``error_maps/`` of (sample, method label, condition)."""


def evaluate_samples(samples: EvaluationSamples, out_dir: Path, config: EvaluationConfig, key: dict,
                     progress: bool = True) -> tuple[dict, str]:
    """Score every sample (reusing the sums cached under ``out_dir`` with the same ``key`` and the
    sample's own :attr:`EvaluationSamples.key`), pool them and write ``results.json``, ``results.md``
    and ``report.html`` to ``out_dir``.

    A sample whose computation raises a ``ValueError`` or ``OSError`` (an unreadable or inconsistent
    input) is reported in one line on stderr (``monobino: skipping NAME: reason``), listed under
    ``"failed"`` in ``results.json`` (``[{"name", "error"}]``) and left out of the tables; nothing is
    cached for it, so a later run computes it again.

    Returns:
        the pooled metrics and the markdown text.

    Raises:
        MonobinoError: every sample failed (after the outputs, with the failures, are written).
    """
    for m in config.methods:
        check_method(m, "--methods")
    out_dir = Path(out_dir)
    per_dir = out_dir / ("per_capture" if samples.kind == "captures" else "per_sample")
    records, names, failed = [], [], []
    for i, name in enumerate(tqdm(samples.names, desc="evaluate", unit=samples.kind[:-1], disable=not progress)):
        try:
            sums = cached_sums(per_dir / f"{name}.json", {**key, **samples.key(i)}, lambda i=i: samples.compute(i))
        except (ValueError, OSError) as e:
            failed.append({"name": name, "error": one_line(e)})
            tqdm.write(f"monobino: skipping {name}: {failed[-1]['error']}", file=sys.stderr)
            continue
        if sums is not None:
            records.append(sums)
            names.append(name)
    pooled = pool_sums(records)
    labels = tuple(method_label(m) for m in config.methods)
    table1 = pool_table1(records)
    trust = pool_trust(records, config.pipeline.min_confidence)
    failures = ""
    if failed:
        failures = (f" {len(failed)} of {len(samples.names)} {samples.kind} failed and are left out (listed under "
                    f"\"failed\" in results.json): {', '.join(f['name'] for f in failed)}.")
    md = (samples.intro(len(names)) + failures + "\n\nTable 2, all ground-truth pixels:\n\n" + markdown_table(pooled, "all", labels)
          + "\n\nPixels without a hint:\n\n" + markdown_table(pooled, "no_hint", labels) + "\n"
          + trust_sections(trust, labels, config.pipeline.min_confidence))
    if table1:
        md += ("\nTable 1, networks with the passive (ir_off) or speckled (ir) right image; guided networks get "
               f"{100 * config.table1_gt_fraction:g}% of the GT pixels as hints:\n\n" + markdown_table1(table1) + "\n")
    atomic_write_text(out_dir / "results.json", json.dumps(
        {samples.kind: names, "metrics": pooled, "table1": table1, "min_confidence": config.pipeline.min_confidence,
         "trust": trust, "failed": failed}, indent=2))
    atomic_write_text(out_dir / "results.md", md)
    write_evaluation_report(
        out_dir / "report.html", samples.title, samples.summary(len(names)) + failures, pooled, labels, CONDITIONS,
        [(n, pool_sums([r])) for n, r in zip(names, records)],
        lambda n, m, c: link_if_exists(out_dir, f"error_maps/{samples.map_name(n, m, c)}"), table1,
        pool_by_depth(records), DEPTH_EDGES, trust, config.pipeline.min_confidence, DEFAULT_METHOD)
    if failed and not names:
        raise MonobinoError(f"{out_dir / 'results.json'}: no {samples.kind[:-1]} could be evaluated ({len(failed)} "
                            f"failed; the first, {failed[0]['name']}: {failed[0]['error']})")
    return pooled, md
