"""Space-time stereo against the simulator's exact GT, the sequence format and the command."""

import json
import subprocess
import sys

import numpy as np
import pytest

from monobino.errors import MonobinoError
from monobino.io.images import read_image, read_pfm
from monobino.rig import preset
from monobino.simulate.sequence import read_sequence, simulate_sequence, write_sequence
from monobino.spacetime import SpacetimeConfig, spacetime_disparity


@pytest.fixture(scope="module")
def sequence():
    return simulate_sequence(preset("half"), 101, 16)


def _score(disp, gt):
    ok = np.isfinite(disp) & np.isfinite(gt)
    err = np.abs(disp - gt)[ok]
    return ok.sum() / np.isfinite(gt).sum(), (err > 0.5).mean(), (err > 2).mean()


@pytest.mark.slow
def test_more_frames_give_denser_and_more_accurate_ground_truth(sequence):
    gt = sequence.capture.gt.disparity
    cfg = SpacetimeConfig(num_disparities=128)
    dens3, bad05_3, _ = _score(spacetime_disparity(sequence.left[:3], sequence.right[:3], cfg).disparity, gt)
    dens16, bad05_16, bad2_16 = _score(spacetime_disparity(sequence.left, sequence.right, cfg).disparity, gt)
    assert dens16 > dens3 + 0.03 and dens16 > 0.25
    assert bad05_16 < 0.7 * bad05_3 and bad05_16 < 0.01 and bad2_16 < 0.005, (dens16, bad05_16, bad2_16)


def test_shifted_random_texture_is_recovered_to_subpixel():
    rng = np.random.default_rng(0)
    n, h, w, d = 6, 40, 90, 7.3
    base = rng.random((n, h, w + 20)).astype(np.float32)
    xs = np.arange(w + 20, dtype=np.float32)
    left = base[:, :, 10:10 + w]
    right = np.stack([np.stack([np.interp(xs[10:10 + w] + d, xs, row) for row in frame]) for frame in base])
    res = spacetime_disparity(left, right.astype(np.float32), SpacetimeConfig(num_disparities=16))
    valid = np.isfinite(res.disparity)
    assert valid[:, 20:].mean() > 0.95
    assert np.abs(np.median(res.disparity[valid]) - d) < 0.1


def test_sequence_round_trip_and_errors(tmp_path, sequence):
    write_sequence(sequence, tmp_path / "cap")
    back = read_sequence(tmp_path / "cap", 5)
    assert back.left.shape == (5, *sequence.left.shape[1:])
    np.testing.assert_allclose(back.right, sequence.right[:5], atol=1 / 255)
    np.testing.assert_array_equal(back.capture.gt.disparity, sequence.capture.gt.disparity)
    with pytest.raises(MonobinoError, match="--frames: 99 asked"):
        read_sequence(tmp_path / "cap", 99)
    (tmp_path / "cap" / "sequence" / "right_0003.png").unlink()
    with pytest.raises(MonobinoError, match="right_0003.png: file not found"):
        read_sequence(tmp_path / "cap")
    with pytest.raises(MonobinoError, match="must both be"):
        spacetime_disparity(sequence.left, sequence.right[:, :10])


@pytest.mark.slow
def test_simulate_sequence_then_spacetime_command(tmp_path, tiny_rig_file, tiny_capture_dir):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "monobino.cli", *args], capture_output=True, text=True)

    r = cli("simulate", "--out", str(tmp_path / "sim"), "--scenes", "1", "--seed", "11", "--rig", str(tiny_rig_file),
            "--sequence-frames", "12")
    assert r.returncode == 0, r.stderr
    cap = tmp_path / "sim" / "scene_00011"
    assert len(list((cap / "sequence").glob("left_*.png"))) == 12
    r = cli("spacetime", str(cap), "--out", str(tmp_path / "st"), "--write-gt")
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "st" / "metrics.json").read_text())
    assert m["frames"] == 12 and 0.1 < m["density"] < 1 and m["bad_0_5"] < 30
    assert (tmp_path / "st" / "disparity_preview.png").exists() and (cap / "gt" / "depth.png").exists()
    # The match score: high where space-time stereo kept an answer, lower where it did not.
    score = read_image(tmp_path / "st" / "score.png", grey=True)
    kept = np.isfinite(read_pfm(tmp_path / "st" / "disparity.pfm"))
    assert score.shape == kept.shape and score[kept].mean() > 0.7 and score[kept].mean() > score[~kept].mean() + 0.05, (score[kept].mean(), score[~kept].mean())
    r = cli("spacetime", str(tiny_capture_dir), "--out", str(tmp_path / "none"))
    assert r.returncode == 2 and "no frames" in r.stderr.strip().splitlines()[-1]
