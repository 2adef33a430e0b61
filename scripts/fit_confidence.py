"""Fit the bundled confidence weights (``src/monobino/models/confidence.json``).

    monobino simulate --out runs/confidence-rooms --scenes 12 --seed 1000 --preset half
    python scripts/fit_confidence.py runs/confidence-rooms --out runs/confidence.json
    python scripts/fit_confidence.py runs/confidence-rooms --replace-bundled   # the package's own weights

Training rooms only (seeds from 1000): the test rooms (seeds 100…) and the real pairs stay unseen.
Point it at captures of your own device (with ``gt/disparity.pfm``, e.g. from ``monobino spacetime
--write-gt``) and ``--out`` to fit weights for it, ``--methods runs/mine/model.pt`` for a network of
yours; ``DepthStream(..., confidence_model=load_confidence_model(FILE))`` then uses them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from monobino.io.capture import find_captures, read_capture
from monobino.pipeline import NETWORK_METHODS
from monobino.stereo.confidence import MODEL_PATH
from monobino.training.confidence import CLASSICAL_FITS, fit_confidence


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("captures", type=Path, help="a folder of captures with ground truth")
    where = ap.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", type=Path, help="the weights file to write")
    where.add_argument("--replace-bundled", action="store_true", help=f"overwrite the packaged weights ({MODEL_PATH})")
    ap.add_argument("--methods", nargs="+", default=list(CLASSICAL_FITS + NETWORK_METHODS),
                    help="methods to fit weights for (default: the classical families and every bundled network)")
    args = ap.parse_args()
    args.out = MODEL_PATH if args.replace_bundled else args.out
    captures = (read_capture(f) for f in find_captures(args.captures))
    summary = fit_confidence(captures, args.out, methods=tuple(args.methods))
    for key, s in summary.items():
        print(f"{key:28s} {s['samples']:9d} samples, {100 * s['good']:5.1f}% within 2 px")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
