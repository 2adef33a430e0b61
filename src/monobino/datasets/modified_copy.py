"""``monobino modify``: a dataset's copy whose right images carry speckles (resumable, atomic)."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from tqdm import tqdm

from monobino.datasets.base import StereoDataset
from monobino.errors import MonobinoError
from monobino.io.images import write_image
from monobino.simulate.modified_right import ModifyConfig, modify_right


def _copy(src: Path, dst: Path) -> None:
    if dst.exists() or not src.exists():
        return
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    shutil.copy2(src, tmp)
    tmp.replace(dst)


def modify_dataset(dataset: StereoDataset, dst: str | Path, seed: int = 0,
                   config: ModifyConfig = ModifyConfig()) -> tuple[int, int]:
    """Write ``dataset`` to ``dst`` in its own layout with every right image modified.

    Samples already done (their right image exists in ``dst``) are kept; a broken sample is
    reported on stderr and skipped. Returns (samples written or kept, samples skipped).
    """
    dst = Path(dst)
    if dst.resolve() == dataset.root.resolve():
        raise MonobinoError(f"{dst}: the destination must differ from the source dataset")
    done = skipped = 0
    for i, f in enumerate(tqdm(dataset.files, desc="modify", unit="pair")):
        target = dst / f.right.relative_to(dataset.root)
        if not target.exists():
            try:
                sample = dataset.load(i)
                if sample.disparity is None:
                    raise MonobinoError(f"{f.left}: no GT disparity to place the speckles")
            except MonobinoError as e:
                print(f"monobino: skipping {f.name}: {e}", file=sys.stderr)
                skipped += 1
                continue
            write_image(target, modify_right(sample.right, sample.disparity, seed + i, config))
        for src in (f.left, f.disparity, *f.extra):
            if src is not None:
                _copy(src, dst / src.relative_to(dataset.root))
        done += 1
    return done, skipped
