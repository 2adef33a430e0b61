"""Choose a network's GRU iterations at inference on held-out generated data (never on real pairs).

Validation data: procedural pairs (seeds from 900000, passive and speckled right images, hints from
degraded GT; ``--photo-probability`` textures that share of their layers with held-out photographs)
and simulated rooms (seeds 2000-2009, `half` preset, projector on and off), none of them seen in
training. Prints Bad2 (%, pooled over pixels) per iteration count; last line
``best_iters=<n>``. Used to set ``test_iters`` of a bundled model (see its model card), and to
choose between runs: a passive network (mix O, no hints) on the procedural half only (``--rooms 0``),
since with the projector off the rooms are plain walls where no passive matcher matches.

    .venv/bin/python benchmarks/network_iterations.py --method raft-om-g-cs [--iters 2 4 6 8 12]
"""

from __future__ import annotations

import argparse
import dataclasses

import torch

from monobino.evaluation.metrics import MetricSums
from monobino.io.images import rgb_to_grey
from monobino.pipeline import MODELS_DIR, NETWORK_METHODS, PipelineConfig, msl_guide, msl_hints
from monobino.reproject import rig_disparity_range
from monobino.reproject import sample_hints
from monobino.rig import preset, rectification
from monobino.simulate import simulate_capture
from monobino.stereo.networks import network_disparity
from monobino.stereo.networks.checkpoint import model_from_checkpoint, read_checkpoint
from monobino.stereo.start import network_start
from monobino.training.procedural import ProceduralConfig, procedural_pair


def _pairs(n_procedural: int, n_rooms: int, photo_probability: float):
    """(left, right, gt, dense hints or None, weak-match guide or None, search range) of the validation set."""
    for i in range(n_procedural):
        p = procedural_pair(900_000 + i, ProceduralConfig(photo_probability=photo_probability))
        yield p.left, p.rights["passive"], p.disparity, None, None, 128
        yield p.left, p.rights["speckled"], p.disparity, p.msl_hints["speckled"], None, 128
    rig = preset("half")
    rect = rectification(rig)
    for seed in range(2000, 2000 + n_rooms):
        cap = simulate_capture(rig, seed)
        gt = rect.rectify_rgb_map(cap.gt.disparity)
        for ir in (cap.ir, cap.ir_off):
            _, dense, msl = msl_hints(ir, cap, rect)
            yield (rect.rectify_rgb(cap.rgb), rect.rectify_ir(ir), gt, dense, msl_guide(msl, rig, rect),
                   rig_disparity_range(rect))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default=NETWORK_METHODS[0], help="bundled network name or a .pt checkpoint")
    ap.add_argument("--iters", type=int, nargs="+", default=[2, 4, 6, 8, 12])
    ap.add_argument("--procedural", type=int, default=12, help="procedural validation pairs")
    ap.add_argument("--rooms", type=int, default=6, help="simulated validation rooms")
    ap.add_argument("--photo-probability", type=float, default=0.0,
                    help="share of the procedural layers textured with matplotlib's two sample photographs "
                         "(never in a --photos training folder); 0: synthetic textures only, the set the "
                         "model card's older rows were measured on")
    ap.add_argument("--dot-repair-px", type=int, default=PipelineConfig().dot_repair_px,
                    help="the classical start's dot repair (PipelineConfig.dot_repair_px); 0: off")
    args = ap.parse_args()
    path = MODELS_DIR / f"{args.method}.pt" if args.method in NETWORK_METHODS else args.method
    ckpt = read_checkpoint(path)
    guided = bool(ckpt.get("guided", True))
    model = model_from_checkpoint(ckpt)
    # A network without GRU iterations (PSMNet) is measured once, under the first count.
    has_iters = hasattr(model.config, "test_iters")
    iters = args.iters if has_iters else args.iters[:1]
    sums = {n: MetricSums() for n in iters}
    cfg = PipelineConfig()
    with torch.no_grad():
        for k, (left, right, gt, dense, guide, nd) in enumerate(_pairs(args.procedural, args.rooms,
                                                                       args.photo_probability)):
            hints = sample_hints(dense, cfg.hint_fraction, k) if dense is not None and guided else None
            start, start_valid = network_start(model.config, rgb_to_grey(left), right, nd, dense, hints, cfg.sgm,
                                               guide, args.dot_repair_px)
            for n in iters:
                if has_iters:
                    model.config = dataclasses.replace(model.config, test_iters=n)
                sums[n].add(network_disparity(model, left, right, hints, "cpu", start, start_valid), gt)
    for n in iters:
        r = sums[n].result()
        print(f"iters={n:3d}  Bad2 {r.bad_2:6.2f} %  EPE {r.epe:6.3f} px")
    best = min(iters, key=lambda n: sums[n].result().bad_2)
    print(f"best_iters={best}")


if __name__ == "__main__":
    main()
