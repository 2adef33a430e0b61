"""Structured-light density and accuracy on the simulator: walls at several distances, dim dots,
bright room light, a photograph on a wall, rooms and table tops crowded with depth edges, at both presets.

Density counts the pixels that the IR camera, the projector and the reference image all cover (a lit
surface whose dot falls inside the reference image, a window's half-size away from the borders).
Wrong = reported pixels whose ``d_m`` is off by more than 1 px (at that preset's resolution); "near
edges" = the same among the reported pixels within 5 px of a depth edge of the ground truth (a step
of more than 1 px of ``d_m`` between neighbours). Each case states its contrast: the median dot peak
over the camera noise sigma, and the room light's texture in the IR image (standard deviation of its
high-pass) over the dots' own.

    .venv/bin/python benchmarks/msl_density.py [--presets full half] [--cases ...] [--binary-only]

``--binary-only`` runs the structured light as it was before contrast-normalised matching and the
edge check (both off).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import cv2
import numpy as np

from monobino.rig import preset
from monobino.simulate import SceneConfig, SimConfig, plane_scene, random_scene, simulate_capture
from monobino.simulate.pattern import make_pattern
from monobino.simulate.render import render_reference, scene_views
from monobino.simulate.speckles import msl_coverage, render_dots
from monobino.structured_light import MSLConfig, depth_to_msl_disparity, msl_depth

DIM = {"dot_gain": 0.4}
BRIGHT = {"ir_ambient": 1.6}
TABLE = SceneConfig(layout="tabletop")
CASES = {
    "wall 0.8 m": (lambda: plane_scene(0.8), {}),
    "wall 1 m": (lambda: plane_scene(1.0), {}),
    "wall 2 m": (lambda: plane_scene(2.0), {}),
    "wall 3 m": (lambda: plane_scene(3.0), {}),
    "wall 3.5 m": (lambda: plane_scene(3.5), {}),
    "wall 4 m": (lambda: plane_scene(4.0), {}),
    "wall 2 m, dim dots": (lambda: plane_scene(2.0), DIM),
    "slanted wall 1.5 m": (lambda: plane_scene(1.5, (0.5, 0.2, -1.0)), {}),
    "photo wall 1.5 m": (lambda: plane_scene(1.5, textured="photo"), {}),
    "photo wall 2.5 m": (lambda: plane_scene(2.5, textured="photo"), {}),
    "photo wall 1.5 m, bright room": (lambda: plane_scene(1.5, textured="photo"), BRIGHT),
    "textured wall 2 m": (lambda: plane_scene(2.0, textured=True, seed=3), {}),
    "textured wall 2 m, bright room": (lambda: plane_scene(2.0, textured=True, seed=3), BRIGHT),
    "demo room (seed 7)": (lambda: random_scene(7, SceneConfig(textured_fraction=0.0)), {}),
    "textured room (seed 100)": (lambda: random_scene(100, SceneConfig()), {}),
    "table top (seed 300)": (lambda: random_scene(300, TABLE), {}),
    "table top (seed 301)": (lambda: random_scene(301, TABLE), {}),
    "table top (seed 302), dim dots": (lambda: random_scene(302, TABLE), DIM),
}


def contrast(scene, rig, cfg: SimConfig) -> tuple[float, float]:
    """(median dot peak ÷ noise sigma, texture ÷ dots high-pass standard deviation) of the IR image
    of ``scene``, noise-free renderings."""
    v = scene_views(scene, rig, cfg)
    dots = cfg.dot_gain * render_dots(scene, rig, make_pattern(rig, cfg.pattern_seed), np.nan_to_num(v.depth_ir, nan=np.inf))
    s = cfg.blur_sigma_px * rig.ir.width / 1280
    on = np.clip(v.ambient_ir + cv2.GaussianBlur(dots, (0, 0), s), 0, None) ** cfg.ir_gamma
    off = np.clip(v.ambient_ir, 0, None) ** cfg.ir_gamma
    sig = (on - off).astype(np.float32)
    peaks = sig[(sig == cv2.dilate(sig, np.ones((3, 3), np.uint8))) & (sig > 1e-4)]
    noise = np.sqrt(cfg.shot_noise * off.mean() + cfg.read_noise**2 + (1 / 255) ** 2 / 12)

    def highpass(img):
        img = np.nan_to_num(img.astype(np.float32))
        return float(np.std(img - cv2.GaussianBlur(img, (0, 0), 3)))

    return float(np.median(peaks) / noise) if len(peaks) else 0.0, highpass(off) / max(highpass(sig), 1e-9)


def near_edges(d: np.ndarray, radius: int = 5) -> np.ndarray:
    """Pixels within ``radius`` of a step of more than 1 px between neighbours of ``d`` (NaN = far)."""
    f = np.nan_to_num(d, nan=-1e4)
    e = np.zeros(d.shape, bool)
    dx = np.abs(np.diff(f, axis=1)) > 1
    dy = np.abs(np.diff(f, axis=0)) > 1
    e[:, 1:] |= dx
    e[:, :-1] |= dx
    e[1:] |= dy
    e[:-1] |= dy
    return cv2.dilate(e.view(np.uint8), np.ones((2 * radius + 1,) * 2, np.uint8)) > 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", nargs="+", default=["full", "half"])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), metavar="CASE")
    ap.add_argument("--binary-only", action="store_true", help="no contrast-normalised matching, no edge check")
    args = ap.parse_args()
    msl_cfg = MSLConfig(lcn_window=0.0, edge_window=0.0) if args.binary_only else MSLConfig()
    print("| case | preset | dot peak ÷ noise σ | texture ÷ dots | density % | wrong > 1 px % | wrong near edges % "
          "| MSL time s |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.presets:
        rig = preset(name)
        reference = render_reference(rig, SimConfig())
        msl_depth(reference, reference, rig, msl_cfg)  # compile and prepare the reference outside the timing
        for case in args.cases:
            make, sim = CASES[case]
            cfg = replace(SimConfig(), **sim)
            scene = make()
            cap = simulate_capture(rig, 1, cfg, scene=scene, reference=reference)
            t0 = time.perf_counter()
            res = msl_depth(cap.ir, cap.reference, rig, msl_cfg)
            dt = time.perf_counter() - t0
            cov = msl_coverage(scene, rig, cap.gt.depth_ir_m, margin_px=10 * rig.ir.width // 1280)
            gt = depth_to_msl_disparity(cap.gt.depth_ir_m, rig.msl_baseline_m, rig.ir.fx, rig.reference_distance_m)
            v = res.valid
            density = (v & cov).sum() / max(1, cov.sum())
            bad = ~(np.abs(res.disparity - gt) <= 1.0)
            wrong = float(np.mean(bad[v])) if v.any() else 0.0
            edge = v & near_edges(gt)
            near = f"{100 * np.mean(bad[edge]):.2f}" if edge.sum() >= 100 else "–"
            snr, tex = contrast(scene, rig, cfg)
            print(f"| {case} | {name} | {snr:.1f} | {tex:.1f} | {100 * density:.1f} | {100 * wrong:.2f} | {near} | {dt:.3f} |",
                  flush=True)


if __name__ == "__main__":
    main()
