"""CPU inference time of the bundled guided network at 640×480, beside guided SGM on the same frame.

Times the network on the rectified pair with hints (``match_rectified``: with its classical start,
for a network that has one) and the whole
``run_pipeline`` for the network (structured light, reprojection, hints, network, depth) and for
guided-sgm, each the median of ``--repeats`` runs after one warm-up. Target: network ≤ 1.5 s per
frame on the 2-core CPU. Last line: ``network_s=<x> pipeline_s=<y> guided_sgm_s=<z>``.

    .venv/bin/python benchmarks/network_speed.py [--method raft-om-g] [--repeats 5] [--threads 0]
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from monobino.pipeline import METHODS, NETWORK_METHODS, PipelineConfig, _network, match_rectified, msl_hints, run_pipeline
from monobino.reproject import rig_disparity_range, sample_hints
from monobino.rig import preset, rectification
from monobino.simulate import simulate_capture


def _median_s(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default=NETWORK_METHODS[0] if NETWORK_METHODS else None,
                    help="bundled network name or a .pt checkpoint")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = ap.parse_args()
    if args.method is None:
        raise SystemExit(f"no bundled network found (methods: {', '.join(METHODS)}); pass --method PATH.pt")
    if args.threads:
        torch.set_num_threads(args.threads)
    rig = preset("half")
    cap = simulate_capture(rig, seed=3)
    rect = rectification(rig)
    cfg = PipelineConfig(device="cpu")
    dense = msl_hints(cap.ir, cap, rect)[1]
    hints = sample_hints(dense, cfg.hint_fraction, cfg.hint_seed)
    model, _, _ = _network(args.method, "cpu")
    nd = rig_disparity_range(rect)
    # The network on the rectified pair, its classical start (if it has one) included.
    net_s = _median_s(lambda: match_rectified(args.method, cap.rgb, cap.ir, hints, nd, cfg, dense), args.repeats)
    pipe_s = _median_s(lambda: run_pipeline(cap, args.method, cfg), args.repeats)
    sgm_s = _median_s(lambda: run_pipeline(cap, "guided-sgm", cfg), args.repeats)
    n_params = sum(p.numel() for p in model.parameters())
    print(f"{rig.image_size[0]}x{rig.image_size[1]}, {args.method} ({n_params / 1e6:.2f} M parameters), "
          f"{torch.get_num_threads()} torch threads; target network <= 1.5 s")
    print(f"ratio network/guided-sgm = {net_s / sgm_s:.2f}")
    print(f"network_s={net_s:.3f} pipeline_s={pipe_s:.3f} guided_sgm_s={sgm_s:.3f}")


if __name__ == "__main__":
    main()
