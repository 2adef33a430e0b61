"""``monobino run`` over a capture or a folder of captures: read ahead, one frame through the pipeline
at a time, results written behind, an index, and a failing capture reported and skipped."""

from __future__ import annotations

import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.atomic import check_output, output_folder, remove_output
from monobino.errors import MonobinoError, one_line
from monobino.io.capture import find_captures, read_capture
from monobino.io.report import write_index
from monobino.kernels import kernels_cached
from monobino.pipeline import DEFAULT_METHOD, PipelineConfig
from monobino.reproject import rig_disparity_range
from monobino.results import write_result


def run_captures(capture: Path, out: Path, method: str = DEFAULT_METHOD, config: PipelineConfig = PipelineConfig(),
                 projector: str = "on", outputs: str = "all", undistort: bool = False) -> int:
    """``monobino run``: the depth of one capture folder written to ``out``, or of every capture of a
    folder of captures to ``out/NAME/`` with ``out/index.html`` (see :func:`monobino.results.write_result`).

    Over a folder, the next capture is read and the previous result written while a frame is
    processed; a capture that fails for any reason is reported in one line on stderr and skipped, its
    earlier result removed (where all of it is monobino's) and its failure listed in the index.

    Returns:
        the exit status: 0, or 1 when a capture of a folder was skipped.

    Raises:
        MonobinoError: a bad argument, output folder or (one capture) input.
    """
    from monobino.pipeline import check_method, run_pipeline

    check_method(method)
    if sys.stderr.isatty() and not kernels_cached():  # a person waiting (a script's stderr has one line per fault)
        print("monobino: compiling kernels once (about a minute)", file=sys.stderr)
    inputs = (capture,) + ((Path(method),) if method.endswith(".pt") else ())
    folders = find_captures(capture) if capture.is_dir() else [capture]
    single = len(folders) == 1 and folders[0] == capture
    if single:
        check_output(out, "run", inputs)
    else:
        # A folder of results: index.html beside one result folder per capture.
        output_folder(out, "run-folder", inputs)
    done, finished, skipped = [], [], {}
    seen_share: dict[int, float] = {}  # per rectification (a device constant): the share the IR camera sees

    def skip(folder: Path, e: BaseException) -> None:
        skipped[folder.name] = one_line(e)
        print(f"monobino: skipping {folder}: {skipped[folder.name]}", file=sys.stderr)
        _drop_stale_result(out / folder.name)
    # Over a folder, the next capture is read and the previous result written while a frame is
    # processed (one of each in flight).
    with ThreadPoolExecutor(1) as reader, ThreadPoolExecutor(1) as writer:
        next_read = reader.submit(read_capture, folders[0])
        writing = None
        for i, folder in enumerate(tqdm(folders, desc="run", unit="capture", disable=single)):
            reading = next_read
            if i + 1 < len(folders):
                next_read = reader.submit(read_capture, folders[i + 1])
            try:
                frame = reading.result()
                t0 = time.perf_counter()
                res = run_pipeline(frame, method, config, projector=projector)
                seconds = time.perf_counter() - t0
                rect = res.rectification
                if id(rect) not in seen_share:
                    seen_share[id(rect)] = 100 * rect.ir_coverage(rig_disparity_range(rect, config.min_depth_m)).mean()
                seen = seen_share[id(rect)]
            except Exception as e:  # one bad capture of many is reported and skipped, whatever it raised
                if single:
                    raise
                skip(folder, e)
                continue
            dst = out if single else out / folder.name
            if writing is not None:
                _finish_write(writing, single, skip)
            writing = writer.submit(
                lambda dst=dst, frame=frame, res=res, seconds=seconds, seen=seen: write_result(
                    dst, frame, res, projector, config.min_confidence,
                    {"pipeline (rectify, structured light, hints, matching)": seconds}, outputs, inputs, undistort,
                    [("RGB pixels the IR camera can see", f"{seen:.1f}%")]))
            writing.folder = folder
            page = "report.html" if outputs == "all" else "depth.png"
            trusted = 100 * np.isfinite(res.trusted_depth_m(config.min_confidence)).mean()
            done.append((folder.name, f"{folder.name}/{page}", f"{trusted:.1f}%"))
            finished.append(time.perf_counter())
            print(f"{folder.name}: {method}: trusted depth on {trusted:.1f}% of the pixels "
                  f"({100 * np.isfinite(res.depth_m).mean():.1f}% with any answer; the IR camera sees {seen:.1f}% of "
                  f"the RGB image), structured light {100 * res.msl.density:.1f}%, {seconds:.2f} s; "
                  f"writing {dst / page}")
        if writing is not None:
            _finish_write(writing, single, skip)
    if single:
        return 0
    done = [row for row in done if row[0] not in skipped]
    write_index(out / "index.html", f"monobino run: {capture}", done, list(skipped.items()))
    # The first frame compiles and fills the caches: the rate is that of the frames after it.
    rate = (f"; {(len(finished) - 1) / (finished[-1] - finished[0]):.2f} frames/s after the first"
            if len(finished) > 1 else "")
    print(f"{len(done)} of {len(folders)} captures{rate}; index in {out / 'index.html'}")
    if skipped:
        print(f"monobino: {len(skipped)} of {len(folders)} captures skipped: {', '.join(skipped)}", file=sys.stderr)
        return 1
    return 0


def _drop_stale_result(folder: Path) -> None:
    """Remove an earlier run's result of a capture that now fails, where every file in it is
    provably monobino's (a folder holding anything else is left as it is)."""
    if not folder.is_dir():
        return
    try:
        check_output(folder, "run")
    except MonobinoError:
        return
    remove_output(folder)


def _finish_write(job, single: bool, skip) -> None:
    """Wait for a result's write; over a folder, a failed write skips that capture."""
    try:
        job.result()
    except Exception as e:
        if single:
            raise
        skip(job.folder, e)
