"""The HTML reports and the 3-D viewer, opened in headless Chromium (skipped where it is absent)."""

import json
import re
import shutil
import socket
import subprocess
import sys

import pytest

from monobino.atomic import MARKER
from monobino.cli import main
from monobino.evaluation.metrics import disparity_metrics
from monobino.io.images import read_pfm
from monobino.io.pointcloud import read_ply
from monobino.io.report import fmt

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")


def _open(url: str, screenshot=None, live: bool = False) -> tuple[str, str]:
    """The DOM after the page settled, and the browser's log; a screenshot too when asked.

    ``live``: the viewer, which draws with WebGL: it needs the GPU process (software rendering
    where there is no GPU) or its page never starts and never connects to the server."""
    common = [CHROMIUM, "--headless", "--no-sandbox", *([] if live else ["--disable-gpu"]), "--virtual-time-budget=8000",
              "--enable-logging=stderr", "--v=0", "--window-size=1400,1600"]
    dom = subprocess.run(common + ["--dump-dom", url], capture_output=True, text=True, timeout=120)
    if screenshot is not None:
        subprocess.run(common + [f"--screenshot={screenshot}", url], capture_output=True, timeout=120)
    return dom.stdout, dom.stderr


def _check_page(dom: str, log: str) -> None:
    # No script error and no resource that failed to load (the page counts both, see io.report).
    assert "data-page-errors" not in dom, re.search(r'data-page-errors="\d+"', dom).group(0)
    console = [line for line in log.splitlines() if "CONSOLE" in line]
    assert not [line for line in console if "Uncaught" in line or "Error" in line], log[-2000:]
    n = int(re.search(r'data-images="(\d+)"', dom).group(1))
    broken = int(re.search(r'data-images-broken="(\d+)"', dom).group(1))
    assert n > 0 and broken == 0, (n, broken)


@needs_chromium
def test_the_run_report_opens_with_every_image_and_the_metrics(tmp_path, tiny_capture_dir, tiny_capture):
    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "guided-sgm"]) == 0
    dom, log = _open((out / "report.html").as_uri(), tmp_path / "run_report.png")
    _check_page(dom, log)
    assert int(re.search(r'data-images="(\d+)"', dom).group(1)) >= 7  # 6 pictures + error map + colour bars
    m = disparity_metrics(read_pfm(out / "disparity.pfm"), tiny_capture.gt.disparity)
    table = dom[dom.index("class=\"metrics\""):]
    assert f">{fmt(m.bad_2, True)}<" in table and f">{fmt(m.epe)}<" in table
    assert (tmp_path / "run_report.png").stat().st_size > 10_000


@needs_chromium
def test_the_evaluation_report_holds_the_numbers_of_results_json(tmp_path, tiny_capture_dir):
    root = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, root / tiny_capture_dir.name)
    assert main(["evaluate", str(root), "--out", str(tmp_path / "ev"), "--methods", "sgbm", "msl", "guided-sgm"]) == 0
    pooled = json.loads((tmp_path / "ev" / "results.json").read_text())["metrics"]["all"]
    dom, log = _open((tmp_path / "ev" / "report.html").as_uri(), tmp_path / "evaluation_report.png")
    _check_page(dom, log)
    table = dom[dom.index('class="table2 all"'):dom.index('class="table2 no_hint"')]
    for method in ("sgbm", "guided-sgm"):
        row = table[table.index(f"<td>{method}</td>"):]
        row = row[:row.index("</tr>")]
        cells = re.findall(r"<td>([^<]*)</td>", row)[1:]
        r = pooled[method]
        assert cells[:5] == [fmt(r["on"]["epe"]), fmt(r["on"]["bad_0_5"], True), fmt(r["on"]["bad_1"], True),
                             fmt(r["on"]["bad_2"], True), fmt(r["on"]["density"], True)]
    # Per-sample rows link to error maps that exist.
    links = re.findall(r"href=\"(error_maps/[^\"]+)\"", dom)
    assert links and all((tmp_path / "ev" / link).exists() for link in links)


def test_run_over_a_folder_skips_a_bad_capture_and_writes_an_index(tmp_path, tiny_capture_dir, capsys):
    root = tmp_path / "caps"
    for name in ("a", "b", "c"):
        shutil.copytree(tiny_capture_dir, root / name)
    (root / "b" / "ir.png").write_bytes(b"broken")
    # A skipped capture makes the exit status non-zero, so that a script can tell.
    assert main(["run", str(root), "--out", str(tmp_path / "out"), "--method", "msl"]) == 1
    assert (tmp_path / "out" / "a" / "report.html").exists() and (tmp_path / "out" / "c" / "report.html").exists()
    assert not (tmp_path / "out" / "b").exists()
    index = (tmp_path / "out" / "index.html").read_text()
    assert "a/report.html" in index and "c/report.html" in index and "b/report.html" not in index
    assert "skipping" in capsys.readouterr().err
    # Only the measurements, the same as in the full folder.
    assert main(["run", str(root), "--out", str(tmp_path / "depth"), "--method", "msl", "--outputs", "depth"]) == 1
    assert sorted(p.name for p in (tmp_path / "depth" / "c").iterdir()) == [
        MARKER, "camera_info.yaml", "confidence.png", "depth.png", "depth_dense.png", "disparity.pfm", "intrinsics.json",
        "method.txt", "msl_confidence.png", "msl_depth.png", "rig.yaml"]
    for name in ("depth.png", "confidence.png", "depth_dense.png", "disparity.pfm"):
        assert (tmp_path / "depth" / "c" / name).read_bytes() == (tmp_path / "out" / "c" / name).read_bytes()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@needs_chromium
@pytest.mark.slow
def test_view_serves_a_page_the_browser_loads_then_stops(tmp_path, tiny_capture_dir):
    pytest.importorskip("viser")
    out = tmp_path / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl"]) == 0
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "monobino.cli", "view", str(out), "--port", str(port),
                             "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # The "viewing ..." line is printed once the server is listening: wait for it on the pipe.
        first = ""
        for line in iter(proc.stdout.readline, ""):  # viser's banner comes first; "" = the process ended
            first += line
            if line.startswith("viewing"):
                break
        assert "viewing" in first, (first, proc.stderr.read())
        dom, _ = _open(f"http://127.0.0.1:{port}/", live=True)
        assert "<div id=\"root\"" in dom or "viser" in dom.lower(), dom[:500]
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    # The page's own code ran and connected: the server sent it the cloud, every point of cloud.ply.
    n = len(read_ply(out / "cloud.ply")[0])
    printed = first + proc.stdout.read()
    assert n > 0 and f"viewing {out} ({n} points)" in printed, printed
    assert f"a browser connected: sent it {n} points" in printed, printed


def test_view_without_a_result_is_a_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "monobino.cli", "view", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 2 and "no cloud.ply" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
