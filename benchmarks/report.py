"""The README's results table, made from one commit in one run: accuracy on the simulated test rooms
(projector on and off, every answer and the trusted depth), on the real photographs, and the time per
frame, with the scene counts, what the scenes are and the machine.

    .venv/bin/python benchmarks/report.py --readme README.md      # rewrites the table between its markers

Test rooms: ``monobino simulate --scenes 20 --seed 100 --preset half`` (640×480; nothing is trained or
tuned on them), evaluated as ``monobino evaluate`` does. Real photographs: each dataset of
``../shared/realdata`` (passive pairs; skipped when absent). Times: ``benchmarks/pipeline_speed.py``
(medians of interleaved rounds, fresh processes). Work files (captures, evaluation caches) go to
``--work``; a rerun reuses what is still valid there.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REALDATA = ("middlebury2006", "eth3d", "kitti2012", "kitti2015")
BEGIN, END = "<!-- benchmarks/report.py: begin -->", "<!-- benchmarks/report.py: end -->"


def _commit() -> str:
    def git(*a):
        return subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    return head + (" with uncommitted changes" if git("status", "--porcelain", "--untracked-files=no") else "")


def _pct(x) -> str:
    return "-" if x is None else f"{x:.1f}%"


def _speed(methods: list[str], frames: int, rounds: int) -> dict[tuple[str, str], float]:
    """{(size, method): processing seconds per frame} from pipeline_speed.py's table."""
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "pipeline_speed.py"), "--frames", str(frames),
                          "--rounds", str(rounds), "--methods", *methods], capture_output=True, text=True, check=True)
    rows = [r.split("|")[1:-1] for r in out.stdout.splitlines() if r.startswith("| ") and "---" not in r]
    head = [c.strip() for c in rows[0]]
    col = head.index("processing s / frame")
    return {(r[0].strip(), r[1].strip()): float(r[col]) for r in rows[1:] if len(r) > col}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "report", help="captures and evaluation caches")
    ap.add_argument("--scenes", type=int, default=20, help="test rooms (seeds 100, 101, ...)")
    ap.add_argument("--methods", nargs="+", default=None, help="default: the default, sgbm+fill, the best network")
    ap.add_argument("--realdata", type=Path, default=ROOT.parent / "shared" / "realdata")
    ap.add_argument("--frames", type=int, default=6, help="frames per timing run (the first is left out)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (medians); 0: no timing")
    ap.add_argument("--readme", type=Path, default=None, help="rewrite the table between the markers in this file")
    args = ap.parse_args()

    from monobino.atomic import atomic_write_text
    from monobino.datasets import open_dataset
    from monobino.evaluation.evaluate import EvaluationConfig, evaluate_folder
    from monobino.evaluation.stereo_pairs import evaluate_dataset
    from monobino.pipeline import DEFAULT_METHOD
    from monobino.rig import preset
    from monobino.simulate import SceneConfig
    from monobino.simulate.folder import simulate_folder
    from monobino.threads import available_cpus, cpu_model

    methods = args.methods or [DEFAULT_METHOD, "sgbm+fill", "raft-om-g-cs"]
    config = EvaluationConfig(methods=tuple(methods), error_maps=False)
    rooms = args.work / "rooms"
    simulate_folder(rooms, preset("half"), args.scenes, seed=100)
    pooled, _ = evaluate_folder(rooms, args.work / "rooms-evaluation", config)
    results = json.loads((args.work / "rooms-evaluation" / "results.json").read_text())
    trust = results["trust"]
    real = {}
    for kind in REALDATA:
        if (args.realdata / kind).is_dir():
            dataset = open_dataset(f"{kind}:{args.realdata / kind}")
            real[kind] = (len(dataset), evaluate_dataset(dataset, args.work / f"{kind}-evaluation", config)[0])
    speed = _speed(methods, args.frames, args.rounds) if args.rounds > 0 else {}

    def bad2(metrics, m, cond):
        return metrics["all"].get(m, {}).get(cond, {}).get("bad_2")

    lines = [f"| | {' | '.join(f'`{m}`' + (' (default)' if m == DEFAULT_METHOD else '') for m in methods)} |",
             "|---|" + "---|" * len(methods)]
    n = len(results["captures"])
    for cond in ("on", "off"):
        lines.append(f"| {n} simulated rooms, projector {cond}: Bad2 of every answer | "
                     + " | ".join(_pct(bad2(pooled, m, cond)) for m in methods) + " |")
    for cond in ("on", "off"):
        lines.append(f"| the same, projector {cond}: pixels `depth.png` keeps, and the share of them off by > 2 px | "
                     + " | ".join(f"{_pct(trust.get(m, {}).get(cond, {}).get('trusted_density'))}, "
                                  f"{_pct(trust.get(m, {}).get(cond, {}).get('trusted_bad_2'))} off" for m in methods)
                     + " |")
    for kind, (count, metrics) in real.items():
        lines.append(f"| {kind} ({count} real pair{'s' if count > 1 else ''}, passive): Bad2 | "
                     + " | ".join(_pct(bad2(metrics, m, "off")) for m in methods) + " |")
    for size in ("640x480", "1280x960"):
        if any(k[0] == size for k in speed):
            lines.append(f"| time per {size} frame (processing, medians of {args.rounds} rounds) | "
                         + " | ".join(f"{speed[(size, m)]:.2f} s" if (size, m) in speed else "-" for m in methods) + " |")
    text = "\n".join([
        f"Made by `python benchmarks/report.py` at commit {_commit()} on {cpu_model()} ({available_cpus()} cores).",
        f"Simulated rooms: `monobino simulate --scenes {args.scenes} --seed 100 --preset half` (640×480 indoor rooms, "
        f"each surface textured with a {100 * SceneConfig().textured_fraction:.0f}% chance, the rest plain; nothing is "
        "trained or tuned on them). Real photographs: "
        "passive pairs with ground truth (Middlebury 2006, ETH3D, KITTI 2012 / 2015), one or two per dataset, so "
        "those rows are a check, not a benchmark. Bad2 = % of the ground-truth pixels off by more than 2 px of "
        "disparity, every answer scored (a missing one counts as bad).",
        "", *lines])
    print(text)
    if args.readme is not None:
        page = args.readme.read_text()
        if BEGIN not in page or END not in page:
            sys.exit(f"{args.readme}: no {BEGIN} ... {END} markers to write between")
        head, rest = page.split(BEGIN, 1)
        atomic_write_text(args.readme, head + BEGIN + "\n" + text + "\n" + END + rest.split(END, 1)[1])
        print(f"wrote the table into {args.readme}")
    print(f"report_rows={len(lines) - 2}")


if __name__ == "__main__":
    main()
