"""Structured-light speed at 1280×960 against OpenCV StereoBM (blockSize 21, same size and range).

Both match the same simulated IR image against the same reference image with the same number of
disparity hypotheses (>= 128). The MSL time is the whole of ``msl_depth``: binarisation, block
matching, subpixel, left-right and validity checks, speckle filter, upsampling and eq. 1, with the
reference prepared once (a device constant, as a stream holds it). Last line: ``msl_fps=<x> stereobm_fps=<y>``.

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
from monobino.structured_light import MSLConfig, msl_depth, prepare_reference
from monobino.structured_light.geometry import shift_range
from monobino.threads import cpu_model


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
    prep = prepare_reference(cap.reference, rig, cfg, float(z))
    res = msl_depth(cap.ir, cap.reference, rig, cfg, float(z), prep)
    msl_fps = _fps(lambda: msl_depth(cap.ir, cap.reference, rig, cfg, float(z), prep), args.repeats)

    ir8 = np.rint(cap.ir * 255).astype(np.uint8)
    ref8 = np.rint(cap.reference * 255).astype(np.uint8)
    nd = int(np.ceil(n_hyp / 16) * 16)
    bm = cv2.StereoBM_create(numDisparities=nd, blockSize=21)
    # StereoBM searches x_left - d in the right image: give it the pair in the order whose shift is positive.
    pair = (ir8, ref8) if rig.msl_shift_sign > 0 else (ref8, ir8)
    bm_fps = _fps(lambda: bm.compute(*pair), args.repeats)
    print(f"1280x960, {n_hyp} MSL hypotheses at full size (depth {z:.3f}-{cfg.max_depth_m} m), matched at "
          f"1/{2 ** prep.level} size with {prep.n_hyp} hypotheses and a {2 * prep.radius + 1}x{2 * prep.radius + 1} window "
          f"(dot spacing {prep.dot_spacing_px:.1f} px); StereoBM {nd} disparities, blockSize 21, "
          f"{cv2.getNumThreads()} OpenCV threads; MSL density {100 * res.density:.1f}%")
    print(f"CPU: {cpu_model()}; ratio msl/stereobm = {msl_fps / bm_fps:.2f}")
    print(f"msl_fps={msl_fps:.1f} stereobm_fps={bm_fps:.1f}")


if __name__ == "__main__":
    main()
