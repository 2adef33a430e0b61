"""Structured-light density and accuracy on the simulator: walls at several distances, a photograph on
a wall, and rooms, at both presets.

Density counts the pixels that the IR camera, the projector and the reference image all cover (a lit
surface whose dot falls inside the reference image, a window's half-size away from the borders).
Wrong = reported pixels whose ``d_m`` is off by more than 1 px (at that preset's resolution).

    .venv/bin/python benchmarks/msl_density.py [--presets full half] [--cases ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from monobino.rig import preset
from monobino.simulate import SceneConfig, SimConfig, plane_scene, random_scene, simulate_capture
from monobino.simulate.render import render_reference
from monobino.simulate.speckles import msl_coverage
from monobino.structured_light import MSLConfig, depth_to_msl_disparity, msl_depth

CASES = {
    "wall 0.8 m": lambda: plane_scene(0.8),
    "wall 1 m": lambda: plane_scene(1.0),
    "wall 2 m": lambda: plane_scene(2.0),
    "wall 3 m": lambda: plane_scene(3.0),
    "wall 3.5 m": lambda: plane_scene(3.5),
    "wall 4 m": lambda: plane_scene(4.0),
    "slanted wall 1.5 m": lambda: plane_scene(1.5, (0.5, 0.2, -1.0)),
    "photo wall 1.5 m": lambda: plane_scene(1.5, textured="photo"),
    "photo wall 2.5 m": lambda: plane_scene(2.5, textured="photo"),
    "textured wall 2 m": lambda: plane_scene(2.0, textured=True, seed=3),
    "demo room (seed 7)": lambda: random_scene(7, SceneConfig(textured_fraction=0.0)),
    "textured room (seed 100)": lambda: random_scene(100, SceneConfig()),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["full", "half"])
    ap.add_argument("--cases", nargs="+", default=list(CASES))
    args = ap.parse_args()
    cfg = SimConfig()
    print("| case | preset | density % | wrong > 1 px % | MSL time s |")
    print("|---|---|---|---|---|")
    for name in args.presets:
        rig = preset(name)
        reference = render_reference(rig, cfg)
        msl_depth(reference, reference, rig)  # compile and prepare the reference outside the timing
        for case in args.cases:
            scene = CASES[case]()
            cap = simulate_capture(rig, 1, cfg, scene=scene, reference=reference)
            t0 = time.perf_counter()
            res = msl_depth(cap.ir, cap.reference, rig, MSLConfig())
            dt = time.perf_counter() - t0
            cov = msl_coverage(scene, rig, cap.gt.depth_ir_m, margin_px=10 * rig.ir.width // 1280)
            gt = depth_to_msl_disparity(cap.gt.depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
            v = res.valid
            density = (v & cov).sum() / max(1, cov.sum())
            err = np.abs(res.disparity[v] - gt[v])
            wrong = float(np.mean(~(err <= 1.0))) if v.any() else 0.0
            print(f"| {case} | {name} | {100 * density:.1f} | {100 * wrong:.2f} | {dt:.3f} |", flush=True)


if __name__ == "__main__":
    main()
