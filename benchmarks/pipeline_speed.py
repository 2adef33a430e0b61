"""Frame rate and peak memory of the whole pipeline, per stage, at 640×480 and 1280×960, per method.

A simulated room (seed 7) is written once per preset as a capture folder. Each (preset, method)
then runs in a fresh process, as ``monobino run`` over a folder of captures would: the capture is
read from disk, a :class:`~monobino.pipeline.DepthStream` processes it, and the result folder is
written, frame after frame; the first frame (compilation, caches, model load) is left out of the
means. Peak memory is the process's maximum resident set. It prints the CPU model and, per preset,
the default's processing time as a multiple of ``sgbm+fill``'s in the same run (absolute times differ
up to 2× between machines of one kind; ``--rounds N`` runs every method N times, interleaved, each
round in a rotated order, and reports medians, so that the ratio compares runs made side by side).
Last line: ``default_fps_full=<x> default_fps_half=<y> with_files_fps_full=… with_files_fps_half=…
default_vs_sgbm_full=<r> default_vs_sgbm_half=<r>``.

    .venv/bin/python benchmarks/pipeline_speed.py [--frames 4] [--rounds 1] [--methods ...]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STAGES = ("load", "structured light", "reprojection and hints", "rectify", "matcher", "back to the RGB image", "confidence",
          "write")


def child(capture_dir: str, method: str, frames: int) -> None:
    import numba

    from monobino.io.capture import read_capture
    from monobino.results import write_result
    from monobino.pipeline import DepthStream
    from monobino.threads import configure_threads

    configure_threads()  # as `monobino run` does (MONOBINO_THREADS or the CPUs this process may use)
    cap = read_capture(capture_dir)
    stream = DepthStream(cap.rig, cap.reference, method)
    rows = []
    with tempfile.TemporaryDirectory() as out:
        for _ in range(frames):
            t0 = time.perf_counter()
            cap = read_capture(capture_dir)
            t1 = time.perf_counter()
            res = stream.process(cap.rgb, cap.ir)
            t2 = time.perf_counter()
            write_result(Path(out) / "result", cap, res)
            t3 = time.perf_counter()
            rows.append({"load": t1 - t0, **stream.timings, "write": t3 - t2, "frame": t3 - t0, "process": t2 - t1})
    steady = rows[1:] or rows
    mean = {k: sum(r.get(k, 0.0) for r in steady) / len(steady) for k in rows[0]}
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"mean": mean, "peak_mb": peak_mb, "threads": numba.get_num_threads()}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=4, help="frames per (preset, method); the first is left out")
    ap.add_argument("--methods", nargs="+", default=None, help="default: every classical method and the default network")
    ap.add_argument("--presets", nargs="+", default=["half", "full"])
    ap.add_argument("--rounds", type=int, default=1,
                    help="run every method this many times, interleaved, and report each stage's median over the "
                         "rounds (the ratios then compare runs made side by side, not minutes apart)")
    ap.add_argument("--child", nargs=3, metavar=("CAPTURE", "METHOD", "FRAMES"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(args.child[0], args.child[1], int(args.child[2]))
        return

    from monobino.io.capture import write_capture
    from monobino.pipeline import DEFAULT_METHOD, NETWORK_METHODS
    from monobino.rig import preset
    from monobino.simulate import SceneConfig, SimConfig, simulate_capture
    from monobino.threads import available_cpus, cpu_model

    methods = args.methods or [DEFAULT_METHOD, "guided-sgm", "sgbm+fill", "msl"] + list(NETWORK_METHODS[:1])
    fps = {}
    per_frame: dict[tuple[str, str], float] = {}
    print(f"CPU: {cpu_model()}, {available_cpus()} CPUs for this process")
    with tempfile.TemporaryDirectory() as tmp:
        print("| preset | method | " + " | ".join(STAGES) + " | processing s / frame | fps | with files s / frame | fps "
              "| peak GB |")
        print("|---|---|" + "---|" * (len(STAGES) + 5))
        for name in args.presets:
            rig = preset(name)
            folder = Path(tmp) / name
            write_capture(simulate_capture(rig, 7, SimConfig(scene=SceneConfig(textured_fraction=0.0))), folder)
            runs: dict[str, list[dict]] = {method: [] for method in methods}
            for r in range(max(1, args.rounds)):
                # Each round starts one method further on, so that no method always follows the
                # network (whose bf16 layers leave the CPU slower for a while) or the capture's writing.
                for method in methods[r % len(methods):] + methods[:r % len(methods)]:
                    if runs[method] and "failed" in runs[method][0]:
                        continue  # failed once: not run again
                    out = subprocess.run([sys.executable, __file__, "--child", str(folder), method, str(args.frames)],
                                         capture_output=True, text=True)
                    if out.returncode != 0:
                        runs[method] = [{"failed": out.stderr.strip().splitlines()[-1]}]
                    else:
                        runs[method].append(json.loads(out.stdout.strip().splitlines()[-1]))
            for method in methods:
                if "failed" in runs[method][0]:
                    print(f"| {name} | {method} | failed: {runs[method][0]['failed']} |")
                    continue
                rec = runs[method][0]
                m = {k: statistics.median(r["mean"][k] for r in runs[method]) for k in rec["mean"]}
                rec = {**rec, "peak_mb": max(r["peak_mb"] for r in runs[method])}
                w, h = rig.image_size
                stages = " | ".join(f"{m.get(s, 0.0):.3f}" for s in STAGES)
                print(f"| {w}x{h} | {method} | {stages} | {m['process']:.3f} | {1 / m['process']:.2f} | "
                      f"{m['frame']:.3f} | {1 / m['frame']:.2f} | {rec['peak_mb'] / 1024:.2f} |", flush=True)
                per_frame[name, method] = m["process"]
                if method == DEFAULT_METHOD:
                    fps[name] = (1 / m["process"], 1 / m["frame"])
    rounds = f", medians over {args.rounds} interleaved rounds" if args.rounds > 1 else ""
    print(f"default method: {DEFAULT_METHOD}; stage times in seconds, means over frames 2..{args.frames}{rounds}; "
          f"{rec['threads']} threads")
    print("processing: DepthStream.process, a camera loop's frame (images in memory, depth out); with files: "
          "the capture read from disk and the whole result folder written, as `monobino run DIR` does")
    nan = (float("nan"), float("nan"))
    ratio = {}
    for name in args.presets:
        if (name, DEFAULT_METHOD) in per_frame and (name, "sgbm+fill") in per_frame:
            ratio[name] = per_frame[name, DEFAULT_METHOD] / per_frame[name, "sgbm+fill"]
            print(f"{name}: the default's processing time is {ratio[name]:.2f}x sgbm+fill's in this run")
    print(f"default_fps_full={fps.get('full', nan)[0]:.2f} default_fps_half={fps.get('half', nan)[0]:.2f} "
          f"with_files_fps_full={fps.get('full', nan)[1]:.2f} with_files_fps_half={fps.get('half', nan)[1]:.2f} "
          f"default_vs_sgbm_full={ratio.get('full', nan[0]):.2f} default_vs_sgbm_half={ratio.get('half', nan[0]):.2f}")


if __name__ == "__main__":
    main()
