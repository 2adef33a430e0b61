"""Every benchmark runs, on a tiny input, to its last line with a number where a figure belongs (the
figures themselves are not checked: timings depend on the machine, and the suite must not)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
SMOKE = {
    "msl_speed.py": (["--repeats", "1"], r"msl_fps=[\d.]+ stereobm_fps=[\d.]+"),
    "msl_density.py": (["--presets", "half", "--cases", "wall 1 m"], r"\| wall 1 m \|"),
    "device_layouts.py": (["--layouts", "half"], r"\| half preset \(rectified\) .*\| off \|"),
    "network_speed.py": (["--repeats", "1", "--threads", "1"], r"network_s=[\d.]+ pipeline_s=[\d.]+ guided_sgm_s=[\d.]+"),
    "network_iterations.py": (["--iters", "2", "--procedural", "1", "--rooms", "1"], r"best_iters=2"),
    "pipeline_speed.py": (["--frames", "2", "--presets", "half", "--methods", "msl+guided-sgm+fill", "sgbm+fill"],
                          r"CPU: .+\n(.|\n)*default_fps_full=nan default_fps_half=\d[\d.]* with_files_fps_full=nan "
                          r"with_files_fps_half=\d[\d.]* default_vs_sgbm_full=nan default_vs_sgbm_half=\d[\d.]*"),
    "report.py": (["--work", "{tmp}/work", "--scenes", "1", "--methods", "sgbm+fill", "--rounds", "0", "--realdata",
                   "{tmp}/none"], r"\| 1 simulated rooms, projector on: Bad2 of every answer \| \d[\d.]*% \|(.|\n)*report_rows=4"),
    "table1.py": (["--methods", "raft-om-g-cs", "--pairs", "1"], r"raft-om-g-cs +EPE x[\d.]+"),
    "trusted_depth.py": (["{captures}", "--methods", "sgbm+fill"], r"range_failures=0"),
}
"""Per benchmark: tiny arguments, and what its output must hold."""


def test_every_benchmark_has_a_smoke_test():
    assert sorted(p.name for p in BENCHMARKS.glob("*.py")) == sorted(SMOKE)


@pytest.mark.slow
@pytest.mark.parametrize("script", sorted(SMOKE))
def test_a_benchmark_runs_to_its_last_line(script, tiny_capture_dir, tmp_path):
    args, expected = SMOKE[script]
    args = [a.replace("{captures}", str(tiny_capture_dir.parent)).replace("{tmp}", str(tmp_path)) for a in args]
    proc = subprocess.run([sys.executable, str(BENCHMARKS / script), *args], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert re.search(expected, proc.stdout), proc.stdout[-2000:]
