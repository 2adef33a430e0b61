"""Broken, hostile and faulty inputs: each is one line on stderr, a non-zero exit status, no traceback,
and an earlier result left byte for byte as it was (and nothing outside ``--out`` touched).

The table :data:`CASES` drives :func:`test_fault`: every case copies a good capture and an earlier
good result into its own folder, breaks one thing, runs the command and compares.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from monobino.atomic import MARKER, atomic_output_dir, output_kind
from monobino.cli import main
from monobino.errors import MonobinoError
from monobino.io.capture import find_captures, read_capture
from monobino.io.images import read_depth_png, read_pfm, read_stored, write_image, write_pfm
from monobino.rig import rig_from_dict
from monobino.stereo.networks import RAFT_PRESETS, build_model, save_model


def snapshot(root: Path) -> dict[str, str]:
    """Every file under ``root`` (hidden ones too) → its SHA-256; folders as entries of their own."""
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        out[rel] = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
    return out


def png_header(width: int, height: int) -> bytes:
    """A PNG that claims ``width`` x ``height`` RGB pixels and holds a few bytes of data."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b"")


# --- the mutations: each breaks one thing in a copied capture folder (cap) inside the case's folder (tmp)


def edit_rig(change: Callable[[dict], None]) -> Callable[[Path, Path], None]:
    def mutate(cap: Path, tmp: Path) -> None:
        d = yaml.safe_load((cap / "rig.yaml").read_text())
        change(d)
        (cap / "rig.yaml").write_text(yaml.safe_dump(d))
    return mutate


def set_in(*keys, value) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return change


def translation(t) -> Callable[[dict], None]:
    def change(d: dict) -> None:
        for i in range(3):
            d["T_ir_from_rgb"][i][3] = t[i]
    return change


def rotate_180_about_z(d: dict) -> None:
    T = np.array(d["T_ir_from_rgb"])
    T[:3, :3] = np.diag([-1.0, -1.0, 1.0]) @ T[:3, :3]
    d["T_ir_from_rgb"] = T.tolist()


def write_file(name: str, data: bytes) -> Callable[[Path, Path], None]:
    def mutate(cap: Path, tmp: Path) -> None:
        (cap / name).parent.mkdir(parents=True, exist_ok=True)
        (cap / name).write_bytes(data)
    return mutate


def truncate(name: str, keep: float) -> Callable[[Path, Path], None]:
    def mutate(cap: Path, tmp: Path) -> None:
        data = (cap / name).read_bytes()
        (cap / name).write_bytes(data[: int(len(data) * keep)])
    return mutate


def remove(name: str) -> Callable[[Path, Path], None]:
    return lambda cap, tmp: (cap / name).unlink()


def resize(name: str) -> Callable[[Path, Path], None]:
    return lambda cap, tmp: write_image(cap / name, np.zeros((100, 90), np.float32))


def reference_of(value: float) -> Callable[[Path, Path], None]:
    def mutate(cap: Path, tmp: Path) -> None:
        ref = read_stored(cap / "reference.png")
        write_image(cap / "reference.png", np.full(ref.shape[:2], value, np.float32))
    return mutate


ALIAS_BOMB = "\n".join(["a: &a [x, x, x, x, x, x, x, x, x, x]"]
                       + [f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 10) + "]"
                          for i in range(8)]) + "\n"
"""10^9 elements from a few hundred bytes."""


def model_file(change: Callable[[dict], None] | None = None, raw: bytes | None = None):
    """Put ``model.pt`` in the case's folder (a tiny network, then ``change`` applied to its
    dictionary, or ``raw`` bytes) and run with ``--method`` naming it."""
    def mutate(cap: Path, tmp: Path) -> None:
        path = tmp / "model.pt"
        if raw is not None:
            path.write_bytes(raw)
            return
        save_model(path, build_model(RAFT_PRESETS["tiny"]))
        ckpt = torch.load(path, weights_only=True)
        change(ckpt)
        torch.save(ckpt, path)
    return mutate


def config_field(name: str, value) -> Callable[[dict], None]:
    def change(ckpt: dict) -> None:
        cfg = json.loads(ckpt["config"])
        cfg["fields"][name] = value
        ckpt["config"] = json.dumps(cfg)
    return change


def first_weight(change: Callable[[dict, str], None]) -> Callable[[dict], None]:
    return lambda ckpt: change(ckpt["state_dict"], next(iter(ckpt["state_dict"])))


class Evil:
    """A pickle that would run a command (touch ``target``) if it were ever unpickled."""

    def __init__(self, target: Path):
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


def crafted_pickle(cap: Path, tmp: Path) -> None:
    torch.save({"format": "monobino-network-2", "config": "{}", "state_dict": {"w": Evil(tmp / "pwned")}},
               tmp / "model.pt")


@dataclass
class Case:
    name: str
    mutate: Callable[[Path, Path], None] | None
    message: str
    """A regular expression the one stderr line must match."""
    code: int = 2
    method: str = "sgbm"
    out: str = "out"
    """Where ``--out`` points, relative to the case's folder (``cap`` is the capture itself)."""
    extra: list[str] = field(default_factory=list)


RIG = "rig.yaml: field "
CASES = [
    # --out guards
    Case("out is the capture", None, r"--out .*cap: is the input", out="cap"),
    Case("out holds the capture", None, r"--out .*: holds the input", out="."),
    Case("out is a file", lambda cap, tmp: (tmp / "notes.txt").write_text("mine"), r"is an existing file", out="notes.txt"),
    Case("out holds the user's files", lambda cap, tmp: (tmp / "photos").mkdir() or (tmp / "photos" / "a.jpg").write_bytes(b"x"),
         r"not a monobino output \(no manifest\); nothing in it was touched", out="photos"),
    Case("out is another kind of output", lambda cap, tmp: shutil.copytree(cap, tmp / "other_capture"),
         r"holds a monobino capture output, not a run output", out="other_capture"),
    Case("out under a file", lambda cap, tmp: (tmp / "notes.txt").write_text("mine"), r"notes.txt.*(Not a directory|existing file)",
         out="notes.txt/result"),
    # references without dots: structured light off, stereo answers
    Case("reference all black", reference_of(0.0), r"warning: reference image: 0 projector dots", code=0,
         method="msl+guided-sgm+fill"),
    Case("reference all white", reference_of(1.0), r"warning: reference image: 0 projector dots", code=0,
         method="msl+guided-sgm+fill"),
    # rig.yaml
    Case("rig not UTF-8", write_file("rig.yaml", b"image_size: [320, 240]\nrgb: \xff\xfe\x00bad\n"), r"rig.yaml: not UTF-8"),
    Case("rig YAML tag", write_file("rig.yaml", b"image_size: !!python/object/apply:os.system ['true']\n"), r"malformed YAML"),
    Case("rig alias bomb", write_file("rig.yaml", ALIAS_BOMB.encode()), r"aliases are not allowed"),
    Case("rig missing field", edit_rig(lambda d: d.pop("ir")), RIG + r"'ir': missing"),
    Case("rig NaN", edit_rig(set_in("rgb", "cx", value=float("nan"))), RIG + r"'rgb.cx': is nan"),
    Case("rig baseline along y", edit_rig(translation([0, -0.09, 0])), RIG + r"'T_ir_from_rgb'.*x axis"),
    Case("rig baseline along z", edit_rig(translation([0, 0, 0.09])), RIG + r"'T_ir_from_rgb'.*x axis"),
    Case("rig 180 degrees about z", edit_rig(rotate_180_about_z), RIG + r"'T_ir_from_rgb': the cameras are turned 180"),
    Case("rig fx 1e-9", edit_rig(set_in("rgb", "fx", value=1e-9)), RIG + r"'rgb.fx'.*outside the physical range"),
    Case("rig fx 1e7", edit_rig(set_in("ir", "fx", value=1e7)), RIG + r"'ir.fx'.*outside the physical range"),
    Case("rig fx 1e300", edit_rig(set_in("rgb", "fx", value=1e300)), RIG + r"'rgb.fx'.*outside the physical range"),
    Case("rig baseline 1e6 m", edit_rig(translation([-1e6, 0, 0])), r"stereo baseline.*outside the physical range"),
    Case("rig baseline 0.2 mm", edit_rig(translation([-0.0002, 0, 0])), r"stereo baseline.*outside the physical range"),
    Case("rig wild distortion", edit_rig(set_in("rgb", "dist", value=[50, -200, 0.5, 0.5, 1000])), RIG + r"'rgb.dist'"),
    Case("rig folding distortion", edit_rig(set_in("ir", "dist", value=[-3.0, 0, 0, 0, 0])), RIG + r"'ir.dist'.*folds over"),
    Case("rig projector 1e6 m away", edit_rig(lambda d: d["T_projector_from_ir"][0].__setitem__(3, 1e6)),
         r"projector offset.*outside the physical range"),
    Case("rig image_size zero", edit_rig(set_in("image_size", value=[0, 240])), RIG + r"'image_size'"),
    # images
    Case("rgb missing", remove("rgb.png"), r"rgb.png: file not found"),
    Case("ir empty", write_file("ir.png", b""), r"ir.png: not an image file"),
    Case("ir is text", write_file("ir.png", b"not an image at all"), r"ir.png: not an image file"),
    Case("ir truncated", truncate("ir.png", 0.5), r"ir.png: truncated PNG"),
    Case("rgb a truncated JPEG", lambda cap, tmp: (cap / "rgb.png").write_bytes(
        cv2.imencode(".jpg", read_stored(cap / "rgb.png"))[1].tobytes()[:5000]), r"rgb.png: truncated JPEG"),
    Case("ir wrong size", resize("ir.png"), r"ir.png: size 90x100 differs from the IR camera.s image_size 320x240"),
    Case("reference claims 100000x100000", write_file("reference.png", png_header(100000, 100000)),
         r"reference.png: (the image claims|size 100000x100000 differs)"),
    Case("rgb claims 10000x10000", write_file("rgb.png", png_header(10000, 10000)),
         r"rgb.png: (the image claims|size 10000x10000 differs)"),
    # ground truth is optional to run: a bad one is one warning, and the result is written
    Case("gt PFM claims 100000x100000", write_file("gt/disparity.pfm", b"Pf\n100000 100000\n-1\n" + b"\0" * 64),
         r"warning: .*disparity.pfm: the PFM header claims 100000x100000.*ground truth ignored", code=0,
         method="msl+guided-sgm+fill"),
    Case("gt PFM negative width", write_file("gt/disparity.pfm", b"Pf\n-5 240\n-1\n" + b"\0" * 64),
         r"warning: .*disparity.pfm: the PFM header claims -5x240.*ground truth ignored", code=0,
         method="msl+guided-sgm+fill"),
    Case("gt PFM truncated", truncate("gt/disparity.pfm", 0.5), r"warning: .*disparity.pfm: truncated PFM data", code=0,
         method="msl+guided-sgm+fill"),
    Case("gt PFM not a PFM", write_file("gt/disparity.pfm", b"P6\n1 1\n255\n\0\0\0"),
         r"warning: .*disparity.pfm: not a PFM file", code=0,
         method="msl+guided-sgm+fill"),
    Case("gt depth truncated", truncate("gt/depth.png", 0.3), r"warning: .*depth.png: truncated PNG", code=0,
         method="msl+guided-sgm+fill"),
    Case("gt depth wrong size", resize("gt/depth.png"), r"warning: .*depth.png: size 90x100 differs", code=0,
         method="msl+guided-sgm+fill"),
    # model files
    Case("model crafted pickle", crafted_pickle, r"model.pt: refused: the file holds objects other than tensors",
         method="model.pt"),
    Case("model corrupt", model_file(raw=b"garbage" * 100), r"model.pt: not a readable checkpoint", method="model.pt"),
    Case("model wrong tensor shape", model_file(first_weight(lambda s, k: s.__setitem__(k, torch.zeros(3, 3)))),
         r"model.pt: weight .* has shape \(3, 3\)", method="model.pt"),
    Case("model missing key", model_file(first_weight(lambda s, k: s.pop(k))), r"model.pt: the weights do not fit.*missing",
         method="model.pt"),
    Case("model no state dict", model_file(lambda c: c.pop("state_dict")), r"model.pt: the checkpoint has no state_dict",
         method="model.pt"),
    Case("model non-tensor entry", model_file(first_weight(lambda s, k: s.__setitem__(k, [1, 2, 3]))),
         r"model.pt: state_dict entry .* is not a tensor", method="model.pt"),
    Case("model config field of the wrong type", model_file(config_field("hidden_dim", "wide")),
         r"model.pt: config field hidden_dim: expected a whole number", method="model.pt"),
    Case("model negative size", model_file(config_field("feature_dim", -16)), r"config field feature_dim: expected a whole",
         method="model.pt"),
    Case("model hidden size 1e6", model_file(config_field("hidden_dim", 1000000)), r"config field hidden_dim: expected a whole",
         method="model.pt"),
    Case("model not a monobino checkpoint", model_file(lambda c: c.__setitem__("format", "other")),
         r"not a monobino network checkpoint", method="model.pt"),
    # arguments
    Case("unknown method", None, r"--method: unknown 'nope'", method="nope"),
    Case("missing checkpoint", None, r"--method: checkpoint .*absent.pt does not exist", method="absent.pt"),
]


@pytest.fixture(scope="module")
def earlier_result(tmp_path_factory, tiny_capture_dir) -> Path:
    """A good ``run`` result, what every case's ``--out`` holds before the case runs."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "sgbm"]) == 0
    return out


def run_case(case: Case, tmp: Path, tiny_capture_dir: Path, earlier_result: Path, capfd) -> tuple[int, list[str]]:
    cap = tmp / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    shutil.copytree(earlier_result, tmp / "out")
    if case.mutate is not None:
        case.mutate(cap, tmp)
    capfd.readouterr()
    before = snapshot(tmp)
    method = str(tmp / case.method) if case.method.endswith(".pt") else case.method
    code = main(["run", str(cap), "--out", str(tmp / case.out), "--method", method, *case.extra])
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    if case.code != 0:
        # Nothing anywhere in the case's folder changed: not the capture, not the earlier result.
        assert snapshot(tmp) == before
    return code, err


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault(case, tmp_path, tiny_capture_dir, earlier_result, capfd):
    import re

    code, err = run_case(case, tmp_path, tiny_capture_dir, earlier_result, capfd)
    assert code == case.code, err
    assert len(err) == 1, err
    assert re.search(case.message, err[0]), err[0]
    assert "Traceback" not in err[0]
    if case.code == 0:
        # The dotless reference: stereo still answers over most of the image, and stands behind much of it.
        assert np.isfinite(read_depth_png(tmp_path / case.out / "depth_dense.png")).mean() > 0.9
        assert np.isfinite(read_depth_png(tmp_path / case.out / "depth.png")).mean() > 0.5
        assert not (tmp_path / "pwned").exists()
    assert not (tmp_path / "pwned").exists(), "a model file ran code"
    assert not [p for p in tmp_path.iterdir() if p.name.endswith((".partial", ".old"))]


def test_rerun_replaces_only_a_result_that_is_all_monobinos(tmp_path, tiny_capture_dir, earlier_result, capfd):
    out = tmp_path / "out"
    shutil.copytree(earlier_result, out)
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl"]) == 0
    assert (out / "method.txt").read_text() == "msl\n" and output_kind(out) == "run"
    # A file the user added, a result file the user edited, a folder without a manifest (an earlier
    # version's result): each is refused in one line naming it, and nothing changes.
    for change, says in [(lambda: (out / "notes.txt").write_text("mine"), r"holds notes.txt \(not written by monobino\)"),
                         (lambda: (out / "method.txt").write_text("edited"), r"method.txt \(changed since monobino wrote"),
                         (lambda: (out / MARKER).write_text('{"kind": "run"}'), r"not a monobino output \(an invalid")]:
        shutil.rmtree(out)
        shutil.copytree(earlier_result, out)
        change()
        before = snapshot(tmp_path)
        capfd.readouterr()
        assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "sgbm"]) == 2
        err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
        assert len(err) == 1 and re.search(says, err[0]), err
        assert snapshot(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_an_output_without_a_manifest_is_never_replaced(tmp_path, tiny_capture, tiny_capture_dir):
    from monobino.io.capture import write_capture

    old = tmp_path / "capture"
    shutil.copytree(tiny_capture_dir, old)
    (old / MARKER).unlink()  # as an earlier version wrote it, or copied by hand: nothing proves it monobino's
    assert output_kind(old) is None
    before = snapshot(tmp_path)
    with pytest.raises(MonobinoError, match="not a monobino output"):
        write_capture(tiny_capture, old)
    assert snapshot(tmp_path) == before


def test_out_is_the_current_folder(tmp_path, tiny_capture_dir, earlier_result, monkeypatch, capfd):
    shutil.copytree(earlier_result, tmp_path / "out")
    before = snapshot(tmp_path)
    monkeypatch.chdir(tmp_path / "out")
    capfd.readouterr()
    assert main(["run", str(tiny_capture_dir), "--out", ".", "--method", "sgbm"]) == 2
    assert "is the current folder" in capfd.readouterr().err
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command", [
    ["simulate", "--scenes", "1", "--out", "{file}"],
    ["calibrate", "{cap}", "--out", "{cap}"],
    ["evaluate", "{cap}", "--out", "{user}"],
    ["spacetime", "{cap}", "--out", "{user}"],
    ["demo", "--out", "{user}"],
    ["train", "raft-tiny", "--out", "{user}", "--steps", "1"],
    ["modify", "middlebury2014:{user}", "{user}/copy"],
])
def test_every_command_guards_its_output(command, tmp_path, tiny_capture_dir, capfd):
    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "user").mkdir()
    (tmp_path / "user" / "thesis.tex").write_text("mine")
    before = snapshot(tmp_path)
    argv = [a.format(file=tmp_path / "notes.txt", cap=cap, user=tmp_path / "user") for a in command]
    capfd.readouterr()
    assert main(argv) == 2
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("monobino: error:"), err
    assert snapshot(tmp_path) == before


def test_folder_run_skips_any_failing_capture_writes_the_index_and_exits_non_zero(tmp_path, tiny_capture_dir,
                                                                                  monkeypatch, capfd):
    import monobino.pipeline

    root = tmp_path / "caps"
    for name in ("a", "b", "c"):
        shutil.copytree(tiny_capture_dir, root / name)
    (root / "b" / "rig.yaml").write_bytes(b"\xff\xfe not utf-8")
    # A staging folder left by another tool is no capture.
    shutil.copytree(tiny_capture_dir, root / ".c.x1y2.partial")
    real = monobino.pipeline.run_pipeline

    def flaky(capture, *args, **kwargs):
        if capture.name == "c":
            raise RuntimeError("an internal fault")
        return real(capture, *args, **kwargs)

    monkeypatch.setattr(monobino.pipeline, "run_pipeline", flaky)
    capfd.readouterr()
    assert main(["run", str(root), "--out", str(tmp_path / "out"), "--method", "sgbm"]) == 1
    err = capfd.readouterr().err
    assert "skipping" in err and "b: rig file" not in err
    assert "rig.yaml: not UTF-8" in err and "internal error (RuntimeError: an internal fault)" in err
    assert "2 of 3 captures skipped: b, c" in err
    assert (tmp_path / "out" / "a" / "depth.png").is_file() and (tmp_path / "out" / "index.html").is_file()
    assert not (tmp_path / "out" / "b").exists() and not (tmp_path / "out" / "c").exists()
    assert "a/report.html" in (tmp_path / "out" / "index.html").read_text()
    assert [p.name for p in find_captures(root)] == ["a", "b", "c"]


def test_sigterm_while_writing_leaves_no_staging_folder_and_the_earlier_result(tmp_path, tiny_capture_dir,
                                                                              earlier_result):
    out = tmp_path / "out"
    shutil.copytree(earlier_result, out)
    before = snapshot(out)
    # SIGTERM arrives once the new result is staged, before the swap; the writer goes on only when
    # the handler has run (an event, not a race with a sleep).
    term_when_staged = ("import os, signal, sys\nfrom monobino import atomic\n"
                        "def at(step):\n    if step == 'staged':\n        os.kill(os.getpid(), signal.SIGTERM)\n"
                        "        assert atomic._CANCELLED.wait(60)\n"
                        "atomic._step = at\nfrom monobino.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    proc = subprocess.run([sys.executable, "-c", term_when_staged, "run", str(tiny_capture_dir), "--out", str(out),
                           "--method", "sgbm"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 143, proc.stderr
    assert proc.stderr.strip().splitlines() == ["monobino: terminated"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert snapshot(out) == before


def test_concurrent_replacements_of_one_folder_leave_one_whole_result(tmp_path):
    out = tmp_path / "out"
    errors = []

    def write(i: int) -> None:
        try:
            for _ in range(10):
                with atomic_output_dir(out, "run") as stage:
                    for k in range(5):
                        (stage / f"f{k}.txt").write_text(str(i))
        except Exception as e:  # noqa: BLE001 - any error fails the test below
            errors.append(e)

    threads = [threading.Thread(target=write, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert len({(out / f"f{k}.txt").read_text() for k in range(5)}) == 1


def _tmpfs(path: Path, size_kb: int) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    path.mkdir()
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size_kb}k", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


@pytest.mark.parametrize("fault", ["ENOSPC", "EROFS"])
def test_disk_full_and_read_only_leave_the_earlier_result(fault, tmp_path, tiny_capture_dir, earlier_result, capfd):
    disk = tmp_path / "disk"
    used_kb = sum(p.stat().st_size for p in earlier_result.rglob("*")) // 1024
    if not _tmpfs(disk, used_kb + 300):
        pytest.skip("needs root and tmpfs mounts (the CI machine has both)")
    try:
        out = disk / "out"
        shutil.copytree(earlier_result, out)
        if fault == "EROFS":
            subprocess.run(["mount", "-o", "remount,ro", str(disk)], check=True)
        before = snapshot(disk)
        capfd.readouterr()
        assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "sgbm"]) == 2
        err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
        expected = "No space left on device" if fault == "ENOSPC" else "Read-only file system"
        assert len(err) == 1 and expected in err[0] and str(disk) in err[0], err
        assert snapshot(disk) == before
    finally:
        subprocess.run(["umount", str(disk)], check=False)


def test_view_names_the_port_it_serves(tmp_path, earlier_result, capsys):
    pytest.importorskip("viser")
    from monobino.io.viewer import view_result

    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        view_result(earlier_result, "127.0.0.1", port, seconds=0.2)
    finally:
        taken.close()
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("viewing"))
    served = int(line.split("http://127.0.0.1:")[1].split()[0])
    assert served != port and f"port {port} was taken" in line


def test_readers_agree_on_byte_order_and_drop_impossible_ground_truth(tmp_path, tiny_capture_dir):
    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    gt = read_pfm(cap / "gt" / "disparity.pfm")
    big = b"Pf\n%d %d\n1.0\n" % (gt.shape[1], gt.shape[0]) + gt[::-1].astype(">f4").tobytes()
    (tmp_path / "big.pfm").write_bytes(big)
    np.testing.assert_array_equal(read_pfm(tmp_path / "big.pfm"), gt)
    gt[10, 10] = 3e38
    write_pfm(cap / "gt" / "disparity.pfm", gt)
    disp = read_capture(cap).gt.disparity
    assert np.isnan(disp[10, 10]) and np.isfinite(disp).sum() == np.isfinite(gt).sum() - 1


# --- fuzzing: whatever the bytes, a reader returns data or raises MonobinoError, and nothing else


FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), st.floats(allow_nan=True),
                 st.text(max_size=8), st.lists(st.floats(allow_nan=True), max_size=6))


@FUZZ
@given(data=st.data())
def test_fuzz_rig_fields(tiny_rig_file, data):
    d = yaml.safe_load(tiny_rig_file.read_text())
    for _ in range(data.draw(st.integers(1, 4))):
        key = data.draw(st.sampled_from(sorted(d)))
        if isinstance(d[key], dict) and data.draw(st.booleans()):
            d[key][data.draw(st.sampled_from(sorted(d[key])))] = data.draw(leaf)
        elif isinstance(d[key], list) and d[key] and isinstance(d[key][0], list) and data.draw(st.booleans()):
            d[key][data.draw(st.integers(0, len(d[key]) - 1))][data.draw(st.integers(0, 3))] = data.draw(leaf)
        else:
            d[key] = data.draw(leaf)
    try:
        rig = rig_from_dict(d, "fuzz")
    except MonobinoError:
        return
    assert 0.001 <= rig.stereo_baseline_m <= 2.0 and np.all(np.isfinite(rig.rgb.K))


@FUZZ
@given(text=st.binary(max_size=400))
def test_fuzz_rig_file_bytes(tmp_path, tiny_rig_file, text):
    from monobino.rig import load_rig

    path = tmp_path / "rig.yaml"
    path.write_bytes(tiny_rig_file.read_bytes()[: len(text) % 600] + text)
    try:
        load_rig(path)
    except MonobinoError:
        pass


@FUZZ
@given(width=st.integers(-2**31, 2**32 - 1), height=st.integers(-2**31, 2**32 - 1), cut=st.integers(0, 80))
def test_fuzz_png_headers(tmp_path, width, height, cut):
    path = tmp_path / "x.png"
    data = png_header(width % 2**32, height % 2**32)
    path.write_bytes(data[: len(data) - cut])
    try:
        img = read_stored(path)
    except MonobinoError:
        return
    assert img.shape[:2] == (height % 2**32, width % 2**32)


@FUZZ
@given(kind=st.sampled_from([b"Pf", b"PF", b"P6", b"Pf "]), width=st.integers(-10, 10**6), height=st.integers(-10, 10**6),
       scale=st.sampled_from([b"-1", b"1.0", b"0", b"nan", b"x"]), payload=st.integers(0, 4 * 64 * 64 * 3 + 8))
def test_fuzz_pfm_headers(tmp_path, kind, width, height, scale, payload):
    path = tmp_path / "x.pfm"
    path.write_bytes(kind + b"\n%d %d\n" % (width, height) + scale + b"\n" + b"\0" * payload)
    try:
        img = read_pfm(path)
    except MonobinoError:
        return
    assert img.shape == (height, width) and img.dtype == np.float32
