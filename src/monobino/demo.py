"""``monobino demo``: one simulated weak-texture room through every method, written and evaluated."""

from __future__ import annotations

import json
from pathlib import Path

from tqdm import tqdm

from monobino.atomic import output_folder
from monobino.evaluation.evaluate import EvaluationConfig, evaluate_folder
from monobino.evaluation.tables import method_label
from monobino.io.capture import read_capture, write_capture
from monobino.io.report import fmt, fmt_mm
from monobino.pipeline import DEFAULT_METHOD
from monobino.results import write_result
from monobino.rig import preset
from monobino.simulate import SceneConfig, SimConfig, simulate_capture


def run_demo(out: Path, rig_preset: str = "half", seed: int = 7) -> None:
    """``monobino demo``: a weak-texture room simulated into ``out/capture``, every method's result in
    ``out/METHOD/`` and their evaluation in ``out/evaluation/``; prints :func:`demo_summary`."""
    output_folder(out, "demo")
    output_folder(out / "evaluation", "evaluation", option="the demo's evaluation folder")
    rig = preset(rig_preset)
    cfg = SimConfig(scene=SceneConfig(textured_fraction=0.0))
    cap_dir = out / "capture"
    print(f"simulating a weak-texture room (seed {seed}, {rig.image_size[0]}x{rig.image_size[1]}) ...")
    write_capture(simulate_capture(rig, seed, cfg), cap_dir)
    capture = read_capture(cap_dir)
    config = EvaluationConfig()
    bar = tqdm(total=len(config.methods), desc="methods", unit="method")

    def write(res, projector: str) -> None:
        # Every method runs once: its projector-on result is written as ``run`` would, then scored.
        if projector == "on":
            write_result(out / res.method, capture, res, min_confidence=config.pipeline.min_confidence)
            bar.update(1)

    # A fresh simulation has new files: the cached sums are keyed by them, so every method runs (and writes) again.
    evaluate_folder(cap_dir, out / "evaluation", config, progress=False, on_result=write)
    bar.close()
    results = json.loads((out / "evaluation" / "results.json").read_text())
    print(demo_summary(results, tuple(config.methods)))
    print(f"outputs in {out}/<method>/ (depth.png, confidence.png, cloud.ply, report.html, ...); tables in "
          f"{out}/evaluation/results.md; open {out}/evaluation/report.html")


def demo_summary(results: dict, methods: tuple[str, ...]) -> str:
    """The demo's printout from an evaluation's ``results.json``: one compact table, three lines on the
    default and the best method, and a legend of the column names."""
    metrics, trust, t = results["metrics"]["all"], results.get("trust", {}), results.get("min_confidence", 0)
    labels = [method_label(m) for m in methods]
    width = max(len(m) for m in labels) + 10
    head = (f"{'method':{width}s} {'Bad2 on':>8s} {'Bad2 off':>8s} {'trusted on':>10s} {'its Bad2':>8s} "
            f"{'its MAE mm':>10s} {'trusted off':>11s} {'its Bad2':>8s} {'AUSE on':>7s}")
    lines = [head]
    for m in labels:
        on, off = metrics.get(m, {}).get("on", {}), metrics.get(m, {}).get("off", {})
        ton, toff = trust.get(m, {}).get("on", {}), trust.get(m, {}).get("off", {})
        name = f"{m} (default)" if m == DEFAULT_METHOD else m
        lines.append(f"{name:{width}s} {fmt(on.get('bad_2'), True):>8s} {fmt(off.get('bad_2'), True):>8s} "
                     f"{fmt(ton.get('trusted_density'), True):>10s} {fmt(ton.get('trusted_bad_2'), True):>8s} "
                     f"{fmt_mm(ton.get('depth', {}).get('mae_mm', float('nan'))):>10s} "
                     f"{fmt(toff.get('trusted_density'), True):>11s} {fmt(toff.get('trusted_bad_2'), True):>8s} "
                     f"{fmt(ton.get('ause'), True):>7s}")
    dense = [m for m in labels if m != "msl" and metrics.get(m, {}).get("on")]
    best = min(dense, key=lambda m: metrics[m]["on"]["bad_2"]) if dense else None
    d_on, d_t = metrics.get(DEFAULT_METHOD, {}).get("on", {}), trust.get(DEFAULT_METHOD, {}).get("on", {})
    lines += ["",
              f"default: {DEFAULT_METHOD}: with the projector on, trusted depth on {fmt(d_t.get('trusted_density'), True)}% "
              f"of the pixels, {fmt(d_t.get('trusted_bad_2'), True)}% of them off by > 2 px, mean error "
              f"{fmt_mm(d_t.get('depth', {}).get('mae_mm', float('nan')))} mm; every answer: Bad2 "
              f"{fmt(d_on.get('bad_2'), True)}%.",
              f"best on this scene (Bad2 of every answer, projector on): {best} "
              f"({fmt(metrics[best]['on']['bad_2'], True)}%)." if best else "best on this scene: none scored.",
              f"projector off (plain stereo): the default keeps {fmt(trust.get(DEFAULT_METHOD, {}).get('off', {}).get('trusted_density'), True)}% "
              f"of the pixels, Bad2 {fmt(trust.get(DEFAULT_METHOD, {}).get('off', {}).get('trusted_bad_2'), True)}% of them.",
              "",
              "legend: Bad2 = % of the ground-truth pixels off by more than 2 px of disparity, every answer scored "
              "(a missing one counts as bad); on / off = projector on / off; trusted = % of the pixels depth.png keeps "
              f"(confidence >= {t:g}), its Bad2 and its MAE (mean depth error, mm) are over those pixels; AUSE = how "
              "far the confidence's ranking of the pixels is from the ideal, percentage points (lower is better); "
              "msl = structured light alone, scored on the pixels it reports. The paper's full Table 2 (EPE, Bad0.5/1/2, "
              "pixels without a hint) and Table 1 are in results.md."]
    return "\n".join(lines)
