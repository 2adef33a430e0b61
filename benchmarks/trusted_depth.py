"""What ``run`` writes, checked on a folder of captures with ground truth (by default the 20 simulated
test rooms): every depth output stays inside the search range, ``cloud.ply`` holds exactly the pixels of
``depth.png``, and how many pixels each depth file holds beyond a far limit (the rooms end before 4 m).

For each method and projector state: the share of the ground-truth pixels ``depth.png`` keeps, the share
of those off by more than 2 px, the pixels beyond ``--far-m`` in ``depth.png`` and in ``depth_dense.png``
(the worst capture), and the largest depth in any output.

    .venv/bin/monobino simulate --out sim_test --scenes 20 --seed 100 --preset half
    .venv/bin/python benchmarks/trusted_depth.py sim_test [--methods msl+guided-sgm+fill sgbm+fill]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.io.capture import find_captures, read_capture
from monobino.io.images import read_depth_png
from monobino.io.pointcloud import read_ply
from monobino.results import write_result
from monobino.pipeline import DEFAULT_METHOD, DepthStream, PipelineConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("captures", type=Path)
    parser.add_argument("--methods", nargs="+", default=[DEFAULT_METHOD])
    parser.add_argument("--far-m", type=float, default=5.0)
    args = parser.parse_args()
    t = PipelineConfig().min_confidence
    folders = find_captures(args.captures)
    print(f"{len(folders)} captures; depth.png keeps confidence >= {t:g}")
    print("| method | projector | trusted % | trusted Bad2 % | max px > far, depth.png | max px > far, depth_dense.png "
          "| largest depth in any output, m | search range, m |")
    print("|---|---|---|---|---|---|---|---|")
    failures = 0
    for method in args.methods:
        for projector in ("on", "off"):
            kept = good = n_gt = 0
            far_trusted = far_dense = 0
            largest, span = 0.0, None
            for folder in tqdm(folders, desc=f"{method} {projector}", leave=False):
                cap = read_capture(folder)
                stream = DepthStream(cap.rig, cap.reference, method)
                res = stream.process(cap.rgb, cap.ir if projector == "on" else cap.ir_off)
                lo, hi = stream.depth_range_m
                span = (lo, hi)
                with tempfile.TemporaryDirectory() as tmp:
                    out = Path(tmp) / "r"
                    write_result(out, cap, res, projector, t, outputs="all")
                    depth, dense = read_depth_png(out / "depth.png"), read_depth_png(out / "depth_dense.png")
                    pts, _ = read_ply(out / "cloud.ply")
                for z in (depth[np.isfinite(depth)], dense[np.isfinite(dense)], pts[:, 2]):
                    if z.size:
                        largest = max(largest, float(z.max()))
                        if z.min() < lo - 5e-4 or z.max() > hi + 5e-4:
                            failures += 1
                if len(pts) != np.isfinite(depth).sum():
                    failures += 1
                far_trusted = max(far_trusted, int((depth > args.far_m).sum()))
                far_dense = max(far_dense, int((dense > args.far_m).sum()))
                gt = cap.gt.disparity
                g = np.isfinite(gt)
                k = g & np.isfinite(depth)
                n_gt += int(g.sum())
                kept += int(k.sum())
                good += int((np.abs(res.disparity[k] - gt[k]) <= 2).sum())
            print(f"| {method} | {projector} | {100 * kept / n_gt:.1f} | {100 * (kept - good) / max(kept, 1):.2f} | "
                  f"{far_trusted} | {far_dense} | {largest:.2f} | {span[0]:.2f}–{span[1]:.1f} |")
    print(f"range_failures={failures}")


if __name__ == "__main__":
    main()
