"""The ``monobino`` command line: demo, run, simulate, evaluate, train, modify, spacetime, calibrate, capture,
rig, view."""

from __future__ import annotations

import json
import os
import re
import signal
import sys
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, Union

import tyro
import yaml

from monobino.errors import MonobinoError, one_line
from monobino.evaluation.evaluate import EvaluationConfig
from monobino.pipeline import DEFAULT_METHOD, NETWORK_METHODS, PipelineConfig
from monobino.rig.calibrate import BoardConfig
from monobino.simulate.modified_right import ModifyConfig
from monobino.simulate.config import SimConfig
from monobino.spacetime.stereo import SpacetimeConfig
from monobino.training.config import TRAIN_PRESETS

Preset = Literal["half", "full", "d415", "d415-quarter"]


@dataclass(frozen=True)
class RunArgs:
    """Depth for one capture folder, aligned with its RGB image."""

    capture: tyro.conf.Positional[Path]
    """Capture folder (rgb.png, ir.png, reference.png, rig.yaml), or a folder of capture folders
    (each gets OUT/NAME/ and OUT/index.html links their reports; a bad capture is reported and skipped)."""
    out: Path
    """Output folder (replaced in one atomic exchange: a failed or killed run leaves the earlier result
    whole; only a folder whose every file monobino wrote is replaced); it holds report.html, the page
    to look at first."""
    method: str = DEFAULT_METHOD
    """The method: the default is the one that measures best on real photographs (docs/benchmarks.md).
    Classical: msl+guided-sgm (structured light where it answers, guided SGM elsewhere), guided-sgm
    (SGM guided by a 10% sample of the structured light), sgbm (OpenCV, passive), each with +fill (holes
    filled along the row), and msl (structured light alone). Networks: {NETWORKS}. Or a network checkpoint
    (.pt) from monobino train. The hint settings (--pipeline.hint-*) matter only to guided-sgm and the
    guided networks; the SGM settings only to the SGM methods and the networks that start from them."""
    projector: Literal["on", "off"] = "on"
    """Use ir.png (on) or ir_off.png (off)."""
    outputs: Literal["all", "depth"] = "all"
    """``all``: the measurements, pictures, point cloud and report.html; ``depth``: only the
    measurements (depth.png, confidence.png, depth_dense.png, disparity.pfm, msl_depth.png, msl_confidence.png,
    rig.yaml), for many frames."""
    undistort: bool = False
    """Write depth, disparity, the RGB image and the cloud on the RGB camera's undistorted pinhole
    grid (same K, no distortion), so that K alone (intrinsics.json, camera_info.yaml) back-projects
    depth.png exactly; default: the original, distorted RGB pixels."""
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)
    """Stage settings."""


@dataclass(frozen=True)
class SimulateArgs:
    """Render random indoor scenes into capture folders (resumable: finished scenes are kept)."""

    out: Path
    """Folder that receives one capture folder per scene."""
    scenes: int = 20
    """Number of scenes."""
    seed: int = 0
    """Seed of the first scene; scene i uses seed + i."""
    preset: Preset = "half"
    """Rig preset: half (640×480), full (the paper's 1280×960 prototype), d415 (a RealSense D415 as
    this device: RGB 1920×1080, IR 1280×720, a rotated pair) or d415-quarter (the same at a quarter size)."""
    rig: Path | None = None
    """A rig file to simulate instead of a preset."""
    sim: Annotated[SimConfig, tyro.conf.arg(name="")] = field(default_factory=SimConfig)
    """Scenes, photometry and noise (``--scene.textured-fraction 0`` for white walls only)."""
    sequence_frames: int = 0
    """Sequence mode: also render this many frames of each scene under a moving pattern, seen by both
    cameras, into CAPTURE/sequence/ (input of ``monobino spacetime``)."""
    realism: Literal["ideal", "typical", "poor"] = "ideal"
    """ideal: the device is exactly its rig file; typical / poor: it renders with calibration errors,
    lens distortion, a misplaced and tilted reference wall and defocused dots, and the capture's
    rig.yaml is what calibration would give (values and the true rig in CAPTURE/realism.yaml)."""
    calibrated: Path | None = None
    """A ``monobino calibrate`` output folder (rig.yaml, reference.png) for the same simulated device
    (same --realism, --preset or --rig): the captures carry that rig and reference image."""
    calibration_views: int = 0
    """Calibration mode: instead of scenes, write OUT as a calibration folder for ``monobino
    calibrate``: this many checkerboard views seen by both cameras and two walls (0.8 and 1.3 m)."""


@dataclass(frozen=True)
class EvaluateArgs:
    """The paper's Tables 1 and 2 for every method on captures with ground truth, or on a public dataset."""

    captures: tyro.conf.Positional[str]
    """A capture folder or a folder of capture folders (also as captures:PATH), or a dataset as
    KIND:PATH (sceneflow, irs, middlebury2005/2006/2014, kitti2012/2015, eth3d): passive pairs and
    speckle-modified pairs with hints from degraded GT."""
    out: Path | None = None
    """Where results.json, results.md and error maps go (default CAPTURES/evaluation)."""
    evaluation: Annotated[EvaluationConfig, tyro.conf.arg(name="")] = field(default_factory=EvaluationConfig)
    """Methods (rows of the tables: names, see ``run --method``, or network checkpoints .pt) and settings."""


@dataclass(frozen=True)
class DemoArgs:
    """Simulate one weak-texture scene, run every method, write all outputs and print the table."""

    out: Path = Path("demo_output")
    """Output folder."""
    preset: Preset = "half"
    """Rig preset."""
    seed: int = 7
    """Scene seed."""


@dataclass(frozen=True)
class TrainArgs:
    """Train a guided stereo network (resumes from OUT/checkpoint.pt; ``torchrun`` for several GPUs)."""

    config: Annotated[tyro.extras.subcommand_type_from_defaults(TRAIN_PRESETS), tyro.conf.arg(name="")]  # type: ignore[valid-type]
    """A preset, then any field to override."""


@dataclass(frozen=True)
class ModifyArgs:
    """The paper's "modified" dataset: speckles added to every right image (resumable)."""

    src: tyro.conf.Positional[str]
    """Source dataset as KIND:PATH (sceneflow, irs, middlebury2005/2006/2014, kitti2012/2015, eth3d)."""
    dst: tyro.conf.Positional[Path]
    """Destination folder: the same layout, right images replaced, everything else copied."""
    seed: int = 0
    """Seed of the dots (sample i uses seed + i)."""
    modify: ModifyConfig = field(default_factory=ModifyConfig)
    """Dot density, size and brightness."""


@dataclass(frozen=True)
class SpacetimeArgs:
    """Space-time stereo GT from a capture's sequence/ frames (moving speckles, static scene)."""

    capture: tyro.conf.Positional[Path]
    """Capture folder with sequence/left_NNNN.png and right_NNNN.png."""
    out: Path | None = None
    """Where disparity.pfm, depth.png, previews and metrics.json go (default CAPTURE/spacetime)."""
    frames: int | None = None
    """Use the first N frames (default all)."""
    spacetime: SpacetimeConfig = field(default_factory=SpacetimeConfig)
    """Matching settings."""
    write_gt: bool = False
    """Also store the result as the capture's gt/disparity.pfm and gt/depth.png (a real test set)."""


@dataclass(frozen=True)
class CalibrateArgs:
    """A rig file and the reference image from calibration images: checkerboard views seen by both
    cameras (stereo/rgb_NN.png, stereo/ir_NN.png) and two or more walls (walls/NAME/board.png: IR,
    projector off, a checkerboard flat on the wall; walls/NAME/speckle.png: IR, projector on, the bare
    wall; the first wall in name order is the reference)."""

    folder: tyro.conf.Positional[Path]
    """The calibration folder."""
    out: Path
    """Output folder (replaced atomically): rig.yaml, reference.png, calibration.json."""
    board: BoardConfig = field(default_factory=BoardConfig)
    """The printed checkerboard."""


@dataclass(frozen=True)
class CaptureArgs:
    """Capture folders from a device: an Intel RealSense D4xx (its RGB camera, one IR camera, its
    emitter on and off; needs the [realsense] extra)."""

    device: tyro.conf.Positional[Literal["realsense"]]
    """The device kind."""
    out: Path
    """Folder that receives OUT/frame_NNNN capture folders."""
    frames: int = 1
    """How many frames."""
    calibration: Path | None = None
    """A ``monobino calibrate`` output for this device (rig.yaml, reference.png): the emitter's pose
    and the reference image. Without it the frames get device.yaml (the cameras only), for calibration."""
    width: int = 1920
    """Width of the RGB stream, pixels (the default is a D415's native colour size)."""
    height: int = 1080
    """Height of the RGB stream, pixels."""
    ir_width: int = 1280
    """Width of the IR stream, pixels (the default is a D4xx's native IR size)."""
    ir_height: int = 720
    """Height of the IR stream, pixels."""
    fps: int = 30
    """Frame rate of both streams."""
    ir_index: int = 2
    """Which IR camera: 2 (on a D4xx the right one, right of the RGB camera) or 1."""


@dataclass(frozen=True)
class RigArgs:
    """Rig files: print a commented template, a preset, or check a file."""

    template: bool = False
    """Print a commented example rig.yaml."""
    preset: Preset | None = None
    """Print this preset as a rig file."""
    check: Path | None = None
    """Validate this rig file and summarise it."""


@dataclass(frozen=True)
class ViewArgs:
    """The coloured point cloud of a result and the camera frusta in the browser (needs the [view] extra)."""

    result: tyro.conf.Positional[Path]
    """A folder written by ``monobino run`` (cloud.ply, rig.yaml)."""
    host: str = "127.0.0.1"
    """Address to serve on (0.0.0.0 to reach it from another machine)."""
    port: int = 8080
    """Port to serve on."""
    seconds: float | None = None
    """Stop after this many seconds (default: until Ctrl-C)."""


def cmd_view(args: ViewArgs) -> None:
    from monobino.io.viewer import view_result

    view_result(args.result, args.host, args.port, args.seconds)


def cmd_run(args: RunArgs) -> int:
    from monobino.runs import run_captures

    return run_captures(args.capture, args.out, args.method, args.pipeline, args.projector, args.outputs,
                        args.undistort)


def cmd_simulate(args: SimulateArgs) -> None:
    from monobino.rig import load_rig, preset
    from monobino.simulate.folder import simulate_folder

    rig = load_rig(args.rig) if args.rig else preset(args.preset)
    inputs = tuple(p for p in (args.rig, args.calibrated) if p is not None)
    print(simulate_folder(args.out, rig, args.scenes, args.seed, args.sim, args.realism, args.calibrated,
                          args.sequence_frames, args.calibration_views, inputs))


def cmd_evaluate(args: EvaluateArgs) -> int:
    from monobino.atomic import output_folder
    from monobino.datasets import is_dataset_spec, open_dataset
    from monobino.evaluation.evaluate import evaluate_folder
    from monobino.io.capture import find_captures

    config = args.evaluation
    if is_dataset_spec(args.captures):
        from monobino.evaluation.stereo_pairs import evaluate_dataset

        dataset = open_dataset(args.captures)
        out = args.out or (dataset.root / "evaluation")
        output_folder(out, "evaluation", (dataset.root,))
        _, md = evaluate_dataset(dataset, out, config)
    else:
        root = Path(args.captures.removeprefix("captures:"))
        find_captures(root)  # the folder and its captures exist before anything is written
        out = args.out or (root / "evaluation")
        output_folder(out, "evaluation", (root,))
        _, md = evaluate_folder(root, out, config)
    print(md)
    print(f"wrote {out / 'results.json'} and {out / 'results.md'}; open {out / 'report.html'}")
    failed = json.loads((out / "results.json").read_text()).get("failed", [])
    return 1 if failed else 0  # as a folder run: the failures were named above, one line each


def cmd_demo(args: DemoArgs) -> None:
    from monobino.demo import run_demo

    run_demo(args.out, args.preset, args.seed)


def cmd_train(args: TrainArgs) -> None:
    from monobino.atomic import output_folder
    from monobino.training.trainer import train

    if int(os.environ.get("RANK", "0")) == 0:
        output_folder(Path(args.config.out), "training",
                      tuple(Path(d) for d in getattr(args.config, "data", ()) if Path(d).exists()))
    print(f"wrote {train(args.config)}")


def cmd_modify(args: ModifyArgs) -> None:
    from monobino.atomic import output_folder
    from monobino.datasets import open_dataset
    from monobino.datasets.modified_copy import modify_dataset

    dataset = open_dataset(args.src)
    output_folder(args.dst, "modified-dataset", (dataset.root,), option="DST")
    n, skipped = modify_dataset(dataset, args.dst, args.seed, args.modify)
    print(f"{n} samples modified into {args.dst}" + (f", {skipped} skipped (see above)" if skipped else ""))


def cmd_spacetime(args: SpacetimeArgs) -> None:
    from monobino.atomic import check_output
    from monobino.spacetime.run import run_spacetime

    out = args.out or args.capture / "spacetime"
    check_output(out, "spacetime", (args.capture,))
    print(run_spacetime(args.capture, out, args.frames, args.spacetime, args.write_gt))


def cmd_calibrate(args: CalibrateArgs) -> None:
    from monobino.io.calibration import write_calibration

    print(write_calibration(args.folder, args.out, args.board))


def cmd_capture(args: CaptureArgs) -> None:
    from monobino.io.realsense import RealSenseSource, capture

    if args.frames < 1:
        raise MonobinoError(f"--frames: must be >= 1, got {args.frames}")
    if args.ir_index not in (1, 2):
        raise MonobinoError(f"--ir-index: 1 or 2, got {args.ir_index}")
    from monobino.atomic import output_folder

    inputs = (args.calibration,) if args.calibration is not None else ()
    output_folder(args.out, "captures", inputs)
    source = RealSenseSource(args.width, args.height, args.fps, args.ir_index, args.ir_width, args.ir_height)
    written = capture(source, args.out, args.frames, args.calibration)
    kind = "capture folders" if args.calibration else "frames for calibration (device.yaml: the cameras)"
    print(f"{len(written)} {kind} in {args.out}")


def cmd_rig(args: RigArgs) -> None:
    from monobino.rig import TEMPLATE, load_rig, preset, rig_summary, rig_to_dict

    if [args.template, args.preset is not None, args.check is not None].count(True) != 1:
        raise MonobinoError("rig: give one of --template, --preset or --check")
    if args.check is not None:
        print(f"{args.check}: ok: {rig_summary(load_rig(args.check))}")
    elif args.preset is not None:
        print(yaml.safe_dump(rig_to_dict(preset(args.preset)), sort_keys=False, default_flow_style=None), end="")
    else:
        print(TEMPLATE, end="")


COMMANDS = {
    "demo": (DemoArgs, cmd_demo),
    "run": (RunArgs, cmd_run),
    "simulate": (SimulateArgs, cmd_simulate),
    "evaluate": (EvaluateArgs, cmd_evaluate),
    "train": (TrainArgs, cmd_train),
    "modify": (ModifyArgs, cmd_modify),
    "spacetime": (SpacetimeArgs, cmd_spacetime),
    "calibrate": (CalibrateArgs, cmd_calibrate),
    "capture": (CaptureArgs, cmd_capture),
    "rig": (RigArgs, cmd_rig),
    "view": (ViewArgs, cmd_view),
}


_ROLE = re.compile(r":(?:func|attr|mod|class|data|meth):`~?([^`]*)`")


def help_text(doc: str | None) -> str | None:
    """A field's docstring as ``--help`` shows it: prose without reST markup (``x`` → x; a
    :func:`a.b.c` reference → c) and without the source's line breaks (blank lines stay)."""
    if doc is None:
        return None
    doc = _ROLE.sub(lambda m: m.group(1).rsplit(".", 1)[-1], doc).replace("``", "")
    doc = doc.replace("{NETWORKS}", ", ".join(NETWORK_METHODS) or "none bundled")
    return "\n\n".join(" ".join(line.strip() for line in para.splitlines()) for para in doc.split("\n\n")).strip()


def _install_help_text() -> None:
    # tyro reads each field's docstring through this function: the help gets prose, not markup.
    from tyro import _docstrings

    if getattr(_docstrings.get_field_docstring, "monobino", False):
        return
    original = _docstrings.get_field_docstring

    def field_docstring(*args):
        return help_text(original(*args))

    field_docstring.monobino = True
    _docstrings.get_field_docstring = field_docstring


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``monobino`` console script; returns the exit status."""
    argv = sys.argv[1:] if argv is None else argv
    _install_help_text()
    types = tuple(Annotated[cls, tyro.conf.subcommand(name)] for name, (cls, _) in COMMANDS.items())
    args = tyro.cli(Union[types], args=argv, prog="monobino", config=(tyro.conf.OmitSubcommandPrefixes,),  # type: ignore[valid-type]
                    description="Depth from RGB + filterless IR + speckle projector (structured light fused into stereo).")
    args = _expand_user(args)
    for cls, fn in COMMANDS.values():
        if isinstance(args, cls):
            previous = _install_handlers()
            try:
                from monobino.threads import configure_threads

                configure_threads()
                return int(fn(args) or 0)
            except (MonobinoError, OSError, MemoryError) as e:
                print(f"monobino: error: {one_line(e)}", file=sys.stderr)
                return 2
            except Terminated:
                print("monobino: terminated", file=sys.stderr)
                return 143
            except KeyboardInterrupt:
                print("monobino: interrupted", file=sys.stderr)
                return 130
            finally:
                from monobino.atomic import release_claims

                release_claims()
                _restore_handlers(previous)
    return 1


def _expand_user(value):
    """``value`` with every path in it (a ``Path``, a string that starts with ``~`` or a dataset
    spec ``KIND:~/...``) expanded as a shell would: a quoted ``~`` means the same folder everywhere."""
    import dataclasses

    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changes = {f.name: _expand_user(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
        return dataclasses.replace(value, **{k: v for k, v in changes.items() if v is not getattr(value, k)})
    if isinstance(value, Path):
        return value.expanduser() if str(value).startswith("~") else value
    if isinstance(value, str):
        spec = re.match(r"^([A-Za-z0-9_]+:)(~.*)$", value)
        if spec:
            return spec[1] + os.path.expanduser(spec[2])
        return os.path.expanduser(value) if value.startswith("~") else value
    if isinstance(value, tuple):
        items = tuple(_expand_user(v) for v in value)
        return items if any(a is not b for a, b in zip(items, value)) else value
    return value


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every staging folder and temporary file is cleaned up."""


def _on_signal(signum, frame) -> None:
    from monobino.atomic import cancel_writes

    cancel_writes()  # a result being written in another thread is dropped, not swapped in
    raise Terminated if signum == signal.SIGTERM else KeyboardInterrupt


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"monobino: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _install_handlers():
    """SIGTERM handled as SIGINT (outputs being written are dropped whole); warnings printed as one line each."""
    from monobino.atomic import cancel_writes

    cancel_writes(False)
    previous = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), warnings.showwarning)
    if _on_main_thread():
        signal.signal(signal.SIGINT, _on_signal)
        signal.signal(signal.SIGTERM, _on_signal)
    warnings.showwarning = _one_line_warning
    return previous


def _restore_handlers(previous) -> None:
    if _on_main_thread():
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGTERM, previous[1])
    warnings.showwarning = previous[2]


def _on_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


if __name__ == "__main__":
    sys.exit(main())
