"""The paper's Table 1 protocol on generated data: networks on original and "modified" pairs.

The paper measures its O / M / OM / OM-G networks on the SceneFlow test set twice: as it is, and with
its right images speckle-modified. Here the textured set is held-out procedural pairs (seeds from
950000, never used for training or to choose anything; :func:`monobino.training.procedural.procedural_pair`),
the modified right image is the pair's ``"speckled"`` view (:func:`monobino.simulate.modified_right.modify_right`),
and guided networks get 5% of the GT pixels as hints in both (the paper: 5%). A network with a
classical start starts from guided SGM with those hints (and the pipeline's dot repair).
``monobino evaluate`` gives the same table on simulated rooms (projector off / on) and on real pairs.

    .venv/bin/python benchmarks/table1.py [--pairs 24] [--methods raft-o raft-m ...]

Prints the table (EPE px and Bad2 %, pooled over pixels, every GT pixel counted) and the ratio
speckled / passive of each network's EPE and Bad2. The paper's EPE ratios: RAFT-O 1.94, RAFT-M 1.02,
RAFT-OM-G 1.03; PSMNet-O 4.38, PSMNet-M 0.79, PSMNet-OM-G 1.03.
"""

from __future__ import annotations

import argparse

import torch
from tqdm import tqdm

from monobino.evaluation.metrics import MetricSums
from monobino.evaluation.tables import markdown_table1
from monobino.io.images import rgb_to_grey
from monobino.pipeline import MODELS_DIR, NETWORK_METHODS, PipelineConfig
from monobino.reproject import sample_hints
from monobino.stereo.networks import network_disparity
from monobino.stereo.networks.checkpoint import model_from_checkpoint, read_checkpoint
from monobino.stereo.start import network_start
from monobino.training.procedural import ProceduralConfig, procedural_pair

FIRST_SEED = 950_000
RIGHTS = ("passive", "speckled")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=list(NETWORK_METHODS),
                    help="bundled network names or .pt checkpoints")
    ap.add_argument("--pairs", type=int, default=24, help="held-out procedural pairs (seeds from 950000)")
    ap.add_argument("--gt-fraction", type=float, default=0.05, help="share of the GT pixels given to guided networks")
    ap.add_argument("--photo-probability", type=float, default=0.0,
                    help="share of the layers textured with matplotlib's sample photographs (never trained on)")
    args = ap.parse_args()
    cfg = PipelineConfig()
    models = {}
    for m in args.methods:
        ckpt = read_checkpoint(MODELS_DIR / f"{m}.pt" if m in NETWORK_METHODS else m)
        models[m] = (model_from_checkpoint(ckpt), bool(ckpt.get("guided", True)))
    sums = {m: {r: MetricSums() for r in RIGHTS} for m in models}
    with torch.no_grad():
        for i in tqdm(range(args.pairs), desc="table1", unit="pair"):
            p = procedural_pair(FIRST_SEED + i, ProceduralConfig(photo_probability=args.photo_probability))
            gt_hints = sample_hints(p.disparity, args.gt_fraction, i)
            grey = rgb_to_grey(p.left)
            for m, (model, guided) in models.items():
                hints = gt_hints if guided else None
                for r in RIGHTS:
                    right = p.rights[r]
                    start, valid = network_start(model.config, grey, right, 128, hints, hints, cfg.sgm,
                                                 None, cfg.dot_repair_px)
                    sums[m][r].add(network_disparity(model, p.left, right, hints, "cpu", start, valid), p.disparity)
    table = {m: {r: s.result().__dict__ for r, s in rights.items()} for m, rights in sums.items()}
    print(f"Table 1 on {args.pairs} held-out procedural pairs (seeds {FIRST_SEED}-{FIRST_SEED + args.pairs - 1}); "
          f"guided networks get {100 * args.gt_fraction:g}% of the GT pixels as hints:\n")
    print(markdown_table1(table))
    print("\nspeckled / passive:")
    for m, t in table.items():
        print(f"  {m:24s} EPE x{t['speckled']['epe'] / t['passive']['epe']:.3f}   "
              f"Bad2 x{t['speckled']['bad_2'] / t['passive']['bad_2']:.3f}")


if __name__ == "__main__":
    main()
