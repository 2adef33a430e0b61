"""Fit the bundled confidence weights (``src/monobino/models/confidence.json``).

    monobino simulate --out runs/confidence-rooms --scenes 12 --seed 1000 --preset half
    python scripts/fit_confidence.py runs/confidence-rooms

Training rooms only (seeds from 1000): the test rooms (seeds 100…) and the real pairs stay unseen.
Point it at captures of your own device (with ``gt/disparity.pfm``) and ``--out`` to fit weights for it;
``monobino run --confidence-model FILE`` then uses them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from monobino.io.capture import find_captures, read_capture
from monobino.stereo.confidence import FAMILIES, MODEL_PATH
from monobino.training.confidence import fit_confidence


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("captures", type=Path, help="a folder of captures with ground truth")
    ap.add_argument("--out", type=Path, default=MODEL_PATH, help="the weights file to write")
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=FAMILIES)
    args = ap.parse_args()
    captures = (read_capture(f) for f in find_captures(args.captures))
    summary = fit_confidence(captures, args.out, families=tuple(args.families))
    for key, s in summary.items():
        print(f"{key:28s} {s['samples']:9d} samples, {100 * s['good']:5.1f}% within 2 px")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
