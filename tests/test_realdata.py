"""A bundled network on a real photograph pair (``../shared/realdata``; skipped where it is absent).

Measurement only: nothing is trained or tuned on these scenes."""

from pathlib import Path

import pytest

from monobino.datasets import open_dataset
from monobino.evaluation.evaluate import EvaluationConfig
from monobino.evaluation.stereo_pairs import evaluate_sample
from monobino.evaluation.tables import pool_sums
from monobino.pipeline import PipelineConfig

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"


@pytest.mark.skipif(not (REALDATA / "eth3d").is_dir(), reason="../shared/realdata is not here")
def test_the_fused_network_beats_sgbm_on_a_real_pair():
    sample = next(open_dataset(f"eth3d:{REALDATA / 'eth3d'}").samples())
    config = EvaluationConfig(methods=("sgbm", "raft-om-g"), pipeline=PipelineConfig(device="cpu"))
    m = pool_sums([evaluate_sample(sample, config, seed=0)])["all"]
    # Speckled right image with hints from degraded GT: the guided network far ahead of SGBM.
    assert m["raft-om-g"]["on"]["bad_2"] < 0.6 * m["sgbm"]["on"]["bad_2"], m
    assert m["raft-om-g"]["on"]["density"] == 100.0
