"""Structured-light speed at 1280×960 against OpenCV StereoBM (blockSize 21, same size and range).

Both match the same simulated IR image against the same reference image with the same number of
disparity hypotheses (>= 128). The MSL time is the whole of ``msl_depth``: binarisation, block
matching, subpixel, validity checks and eq. 1. Last line: ``msl_fps=<x> stereobm_fps=<y>``.

    .venv/bin/python benchmarks/msl_speed.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import cv2
import numpy as np

from monobino.rig import preset
from monobino.simulate import simulate_capture
from monobino.structured_light import MSLConfig, msl_depth
from monobino.structured_light.msl import shift_range


def _fps(fn, repeats: int) -> float:
    fn()
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        fn()
    return repeats / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--hypotheses", type=int, default=128, help="disparity hypotheses (>= 128)")
    ap.add_argument("--speckle-size", type=int, default=MSLConfig().speckle_size, help="speckle filter blob size (0 = off)")
    args = ap.parse_args()
    rig = preset("full")
    cap = simulate_capture(rig, seed=3)
    # Pick the near limit that gives exactly the requested number of hypotheses.
    cfg = replace(MSLConfig(), speckle_size=args.speckle_size)
    for z in np.linspace(0.8, 0.3, 2001):
        if shift_range(rig, cfg, float(z))[1] >= args.hypotheses:
            break
    n_hyp = shift_range(rig, cfg, float(z))[1]
    res = msl_depth(cap.ir, cap.reference, rig, cfg, float(z))
    msl_fps = _fps(lambda: msl_depth(cap.ir, cap.reference, rig, cfg, float(z)), args.repeats)

    ir8 = np.rint(cap.ir * 255).astype(np.uint8)
    ref8 = np.rint(cap.reference * 255).astype(np.uint8)
    nd = int(np.ceil(n_hyp / 16) * 16)
    bm = cv2.StereoBM_create(numDisparities=nd, blockSize=21)
    # StereoBM searches x_left - d in the right image: give it the pair in the order whose shift is positive.
    pair = (ir8, ref8) if rig.msl_shift_sign > 0 else (ref8, ir8)
    bm_fps = _fps(lambda: bm.compute(*pair), args.repeats)
    print(f"1280x960, {n_hyp} MSL hypotheses (depth {z:.3f}-{cfg.max_depth_m} m), "
          f"StereoBM {nd} disparities, {cv2.getNumThreads()} OpenCV threads; MSL density {100 * res.density:.1f}%")
    print(f"ratio msl/stereobm = {msl_fps / bm_fps:.2f}")
    print(f"msl_fps={msl_fps:.1f} stereobm_fps={bm_fps:.1f}")


if __name__ == "__main__":
    main()
