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
def test_the_bundled_network_beats_sgbm_on_a_real_pair():
    sample = next(open_dataset(f"eth3d:{REALDATA / 'eth3d'}").samples())
    config = EvaluationConfig(methods=("sgbm", "raft-om-g-cs"), pipeline=PipelineConfig(device="cpu"))
    m = pool_sums([evaluate_sample(sample, config, seed=0)])["all"]
    net, sgbm = m["raft-om-g-cs"], m["sgbm"]
    # Speckled right image with hints from degraded GT: far ahead of SGBM; passive: ahead too.
    assert net["on"]["bad_2"] < 0.6 * sgbm["on"]["bad_2"], m
    assert net["off"]["bad_2"] < sgbm["off"]["bad_2"], m
    assert net["on"]["density"] == net["off"]["density"] == 100.0
