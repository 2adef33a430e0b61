"""Real-device layouts on the simulator: how much of the RGB image the IR camera sees gets depth, and
its error in depth units, for the D415-like rig (RGB and IR at their own sizes, a rotated and offset
pair, a distorted colour lens), the other layouts of ``tests/test_device.py`` and the rectified
``half`` preset, on one room, projector on and off.

"Seen" = RGB pixels whose true surface point lands inside the IR image; AbsRel = mean |Z - Z_gt| / Z_gt
over the seen pixels with depth; Bad2 in pixels of each rig's own rectified pair (missing pixels count).

    .venv/bin/python benchmarks/device_layouts.py [--seed 101] [--full]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_device import _layout, _seen_by_ir  # noqa: E402  (the layouts the tests check)

from monobino.evaluation.metrics import disparity_metrics  # noqa: E402
from monobino.pipeline import DEFAULT_METHOD, run_pipeline  # noqa: E402
from monobino.rig import preset  # noqa: E402
from monobino.simulate import SimConfig, simulate_capture  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=101)
    parser.add_argument("--full", action="store_true", help="also the D415 at its full size (1920x1080 / 1280x720)")
    parser.add_argument("--layouts", nargs="+", default=None, help="only these layouts (by their first word)")
    args = parser.parse_args()
    rigs = ([("D415 full size", preset("d415"))] if args.full else []) + [
        ("D415 half size", _layout("d415")), ("IR left of RGB", _layout("ir-left")),
        ("6 mm vertical offset", _layout("vertical-offset")), ("RGB a quarter of IR", _layout("rgb-quarter-of-ir")),
        ("half preset (rectified)", preset("half"))]
    if args.layouts:
        rigs = [(name, rig) for name, rig in rigs if name.split()[0] in args.layouts]
    print(f"method {DEFAULT_METHOD}, seed {args.seed}")
    print("| layout (RGB / IR) | projector | seen pixels with depth | AbsRel | Bad2 % | s |")
    print("|---|---|---|---|---|---|")
    for name, rig in rigs:
        cap = simulate_capture(rig, args.seed, SimConfig())
        seen = _seen_by_ir(cap) & np.isfinite(cap.gt.disparity)
        for projector in ("on", "off"):
            t1 = time.perf_counter()
            res = run_pipeline(cap, projector=projector)
            answered = np.isfinite(res.depth_m)
            ok, gt = answered & seen, cap.gt.depth_m
            absrel = float(np.mean(np.abs(res.depth_m[ok] - gt[ok]) / gt[ok]))
            bad2 = disparity_metrics(res.disparity, cap.gt.disparity).bad_2
            sizes = f"{rig.rgb.width}x{rig.rgb.height} / {rig.ir.width}x{rig.ir.height}"
            print(f"| {name} ({sizes}) | {projector} | {100 * answered[seen].mean():.2f}% | {absrel:.3f} | {bad2:.2f} | "
                  f"{time.perf_counter() - t1:.1f} |", flush=True)


if __name__ == "__main__":
    main()
