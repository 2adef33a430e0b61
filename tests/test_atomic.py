"""Ownership of outputs (monobino.atomic): only what a manifest proves monobino wrote is ever replaced
or removed, a kill at any file-system step leaves the earlier or the new result whole, and the next
run clears what a dead one left."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from monobino import atomic
from monobino.atomic import (MARKER, atomic_output_dir, atomic_write_bytes, foreign_entries, output_folder,
                             output_kind, read_manifest, release_claims, remove_output)
from monobino.cli import main
from monobino.errors import MonobinoError


def tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` (links not followed): file contents by hash, link targets, folders."""
    out = {}
    for top, dirs, files in os.walk(root):
        for name in dirs + files:
            p = Path(top) / name
            rel = p.relative_to(root).as_posix()
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def provably_monobinos(root: Path) -> set[str]:
    """Paths under ``root`` that some valid manifest above them lists with their present content."""
    owned = set()
    for top, _, files in os.walk(root):
        m = read_manifest(Path(top))
        if m is None or m.staging_for is not None:
            continue
        owned |= {Path(top).relative_to(root).as_posix(), (Path(top) / MARKER).relative_to(root).as_posix()}
        for rel in m.files:
            p = Path(top) / rel
            if p.is_file() and not p.is_symlink() and (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest()) in m.files[rel]:
                owned.add(p.relative_to(root).as_posix())
        owned |= {(Path(top) / d).relative_to(root).as_posix() for d in m.dirs}
    return owned


def write_result(out: Path, content: bytes) -> None:
    with atomic_output_dir(out, "run") as stage:
        (stage / "depth.png").write_bytes(content)
        (stage / "sub").mkdir()
        (stage / "sub" / "cloud.ply").write_bytes(content[::-1])


@pytest.fixture(scope="module")
def earlier_result(tmp_path_factory, tiny_capture_dir) -> Path:
    """A good ``run`` result (sgbm)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    assert main(["run", str(tiny_capture_dir), "--out", str(out), "--method", "sgbm"]) == 0
    return out


# --- the cases of the issue, each one line ----------------------------------------------------------

def _refused(argv: list[str], tmp_path: Path, capfd, says: str) -> None:
    before = tree(tmp_path)
    capfd.readouterr()
    assert main(argv) == 2
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("monobino: error:") and re.search(says, err[0]), err
    assert tree(tmp_path) == before


def test_a_copied_marker_proves_nothing(tmp_path, tiny_capture_dir, capfd):
    photos = tmp_path / "photos"
    (photos / "2025").mkdir(parents=True)
    (photos / "2025" / "a.jpg").write_bytes(b"jpeg")
    (photos / "b.jpg").write_bytes(b"jpeg")
    # An earlier version's marker, then a real result's manifest copied in: neither lists the photos.
    (photos / MARKER).write_text(json.dumps({"kind": "run", "version": "0.1.0"}))
    _refused(["run", str(tiny_capture_dir), "--out", str(photos), "--method", "msl"], tmp_path, capfd,
             r"not a monobino output \(an invalid or earlier version's manifest\)")
    write_result(tmp_path / "res", b"x" * 100)
    shutil.copy(tmp_path / "res" / MARKER, photos / MARKER)
    _refused(["run", str(tiny_capture_dir), "--out", str(photos), "--method", "msl"], tmp_path, capfd,
             r"holds 2025/ \(a folder monobino did not make\), b.jpg \(not written by monobino\)")


def test_result_file_names_prove_nothing(tmp_path, tiny_capture_dir, capfd):
    out = tmp_path / "out"
    out.mkdir()
    for name in ("method.txt", "disparity.pfm", "important.docx"):
        (out / name).write_text("mine")
    _refused(["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl"], tmp_path, capfd,
             r"not a monobino output \(no manifest\)")


def test_a_folder_run_never_adopts_a_users_page(tmp_path, tiny_capture_dir, capfd):
    caps = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, caps / "a")
    site = tmp_path / "site"
    (site / ".git").mkdir(parents=True)
    (site / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (site / "index.html").write_text("<h1>my page</h1>")
    _refused(["run", str(caps), "--out", str(site), "--method", "msl"], tmp_path, capfd, r"no manifest")


def test_an_input_linked_from_inside_out_is_refused_by_name(tmp_path, tiny_capture_dir, earlier_result, capfd):
    res = tmp_path / "res"
    shutil.copytree(earlier_result, res)
    cap = tmp_path / "cap"
    shutil.copytree(tiny_capture_dir, cap)
    shutil.move(cap / "rgb.png", res / "my_rgb.png")
    (cap / "rgb.png").symlink_to(res / "my_rgb.png")
    _refused(["run", str(cap), "--out", str(res), "--method", "msl"], tmp_path, capfd,
             r"the input .*cap/rgb.png is a link to .*res/my_rgb.png, inside it")


def test_a_quoted_tilde_means_home_everywhere(tmp_path, tiny_capture_dir, monkeypatch):
    caps = tmp_path / "caps"
    shutil.copytree(tiny_capture_dir, caps / "a")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(caps), "--out", "~/z", "--method", "msl"]) == 0
    z = tmp_path / "home" / "z"
    assert (z / "index.html").is_file() and output_kind(z) == "run-folder" and output_kind(z / "a") == "run"
    assert "a/report.html" in (z / "index.html").read_text()
    assert not (tmp_path / "~").exists()


def test_a_folder_run_drops_the_stale_result_of_a_capture_that_now_fails(tmp_path, tiny_capture_dir, capfd):
    caps, out = tmp_path / "caps", tmp_path / "out"
    for name in ("a", "b"):
        shutil.copytree(tiny_capture_dir, caps / name)
    assert main(["run", str(caps), "--out", str(out), "--method", "msl"]) == 0
    (out / "a" / "notes.txt").write_text("mine")  # a's result now holds a user's file: it is kept whole
    (caps / "a" / "ir.png").write_bytes(b"broken")
    (caps / "b" / "ir.png").write_bytes(b"broken")
    capfd.readouterr()
    assert main(["run", str(caps), "--out", str(out), "--method", "msl"]) == 1
    assert not (out / "b").exists()
    assert (out / "a" / "notes.txt").read_text() == "mine" and (out / "a" / "depth.png").is_file()
    page = (out / "index.html").read_text()
    assert "failed: " in page and "ir.png: not an image file" in page and "b/report.html" not in page


def test_a_read_only_place_is_named_as_the_user_typed_it(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / ".out.abc123.partial"))

    monkeypatch.setattr(atomic.tempfile, "mkdtemp", refuse)
    with pytest.raises(OSError) as e:
        with atomic_output_dir(tmp_path / "out", "run"):
            pass
    assert e.value.filename == str(tmp_path / "out") and e.value.strerror == "Permission denied"


def test_a_claimed_folder_replaces_only_its_own_files(tmp_path):
    ev = tmp_path / "ev"
    ev.mkdir()
    (ev / "thesis.tex").write_text("mine")
    with pytest.raises(MonobinoError, match="no manifest"):
        output_folder(ev, "evaluation")
    (ev / "thesis.tex").unlink()
    try:
        output_folder(ev, "evaluation")
        atomic_write_bytes(ev / "results.json", b"1")
        atomic_write_bytes(ev / "results.json", b"2")  # its own file: replaced
        atomic_write_bytes(ev / "maps" / "a.png", b"png")
        (ev / "notes.txt").write_text("mine")  # beside the results: kept, never replaced
        with pytest.raises(MonobinoError, match="notes.txt: exists and monobino did not write it"):
            atomic_write_bytes(ev / "notes.txt", b"3")
        (ev / "results.json").write_text("9")  # edited by the user: the size monobino wrote, other bytes
        with pytest.raises(MonobinoError, match="results.json: exists and monobino did not write it"):
            atomic_write_bytes(ev / "results.json", b"4")
    finally:
        release_claims()
    assert (ev / "notes.txt").read_text() == "mine" and (ev / "results.json").read_text() == "9"
    assert remove_output(ev) == ["notes.txt (not written by monobino)", "results.json (changed since monobino wrote it)"]
    assert sorted(tree(ev)) == [MARKER, "notes.txt", "results.json"]


# --- kills at every step ----------------------------------------------------------------------------

KILLER = """
import os, signal, sys
from monobino import atomic
step, nth, exchange = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1"
seen = [0]
def kill_at(name):
    if name == step:
        seen[0] += 1
        if seen[0] == nth:
            os.kill(os.getpid(), signal.SIGKILL)
atomic._step = kill_at
if not exchange:
    atomic._exchange = lambda a, b: False
from monobino.cli import main
sys.exit(main(sys.argv[4:]))
"""
STEPS = [("staging", 1), ("staged", 1), ("complete", 1), ("aside", 1), ("swapped", 1), ("remove", 1), ("remove", 5)]


def _complete(out: Path, method: str) -> bool:
    m = read_manifest(out)
    return (m is not None and m.kind == "run" and not foreign_entries(out, m)
            and (out / "method.txt").read_text() == method + "\n" and {"depth.png", "report.html"} <= set(m.files))


@pytest.mark.slow
@pytest.mark.parametrize("exchange", [True, False], ids=["exchange", "two renames"])
def test_a_kill_at_any_step_leaves_a_whole_result_and_the_next_run_clears_up(exchange, tmp_path, tiny_capture_dir,
                                                                              earlier_result):
    steps = [s for s in STEPS if exchange is False or s[0] != "aside"]
    for step, nth in steps:
        case = tmp_path / f"{step}{nth}"
        out = case / "out"
        shutil.copytree(earlier_result, out)  # an sgbm result
        before = tree(out)
        argv = ["run", str(tiny_capture_dir), "--out", str(out), "--method", "msl"]
        proc = subprocess.run([sys.executable, "-c", KILLER, step, str(nth), "1" if exchange else "0", *argv],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == -signal.SIGKILL, (step, nth, proc.stderr[-1000:])
        # The earlier result, byte for byte, or the complete new one; between two renames, the earlier
        # result whole beside it, which the next run puts back before it goes on.
        if step == "aside":
            aside = [p for p in case.iterdir() if p.name.endswith(".old")]
            assert not out.exists() and len(aside) == 1 and tree(aside[0]) == before
            atomic._recover(out, "run")
            assert tree(out) == before and sorted(p.name for p in case.iterdir()) == ["out"]
        elif out.exists() and tree(out) == before:
            assert step not in ("swapped", "remove"), "the kill came after the swap"
        else:
            assert _complete(out, "msl"), (step, nth, sorted(p.name for p in case.iterdir()))
        assert main(argv[:-1] + ["sgbm"]) == 0
        assert _complete(out, "sgbm")
        assert sorted(p.name for p in case.iterdir()) == ["out"], (step, nth)


@pytest.mark.slow
def test_a_kill_between_recording_and_writing_a_claimed_file(tmp_path, tiny_capture_dir):
    caps, out = tmp_path / "caps", tmp_path / "out"
    shutil.copytree(tiny_capture_dir, caps / "a")
    argv = ["run", str(caps), "--out", str(out), "--method", "msl"]
    assert main(argv) == 0
    page = (out / "index.html").read_bytes()
    proc = subprocess.run([sys.executable, "-c", KILLER, "recorded", "1", "1", *argv], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-1000:]
    assert (out / "index.html").read_bytes() == page  # recorded, never written: the old page is still provable
    assert main(argv) == 0
    assert not [p for p in out.iterdir() if p.name.endswith((".partial", ".old"))]


# --- no byte outside what monobino wrote ever changes -----------------------------------------------

ENTRY = st.sampled_from(["user file", "user folder", "link out", "link in", "result", "result + user file",
                         "edited result", "copied manifest", "old marker", "fake staging"])


def _lay(root: Path, what: str, name: str, rng_bytes: bytes) -> None:
    p = root / name
    if what == "user file":
        p.write_bytes(rng_bytes)
    elif what == "user folder":
        (p / "deep").mkdir(parents=True)
        (p / "deep" / "x.bin").write_bytes(rng_bytes)
    elif what == "link out":
        (root.parent / "elsewhere.txt").write_bytes(rng_bytes)
        p.symlink_to(root.parent / "elsewhere.txt")
    elif what == "link in":
        p.symlink_to(root)
    elif what.startswith(("result", "edited")):
        write_result(p, rng_bytes)
        if what == "result + user file":
            (p / "notes.txt").write_bytes(b"mine")
        if what == "edited result":
            (p / "depth.png").write_bytes(bytes(b ^ 0xFF for b in rng_bytes))  # same size, other bytes
    elif what == "copied manifest":
        write_result(root.parent / "donor", rng_bytes)
        p.mkdir()
        shutil.copy(root.parent / "donor" / MARKER, p / MARKER)
        (p / "depth.png").write_bytes(bytes(b ^ 0xFF for b in rng_bytes))  # the user's, of the listed size
        shutil.rmtree(root.parent / "donor")
    elif what == "old marker":
        p.mkdir()
        (p / MARKER).write_text('{"kind": "run"}')
        (p / "photo.jpg").write_bytes(rng_bytes)
    elif what == "fake staging":  # a user's folder that merely looks like a staging folder by name
        p = root / f".out.{name}.partial"
        p.mkdir()
        (p / "keep.txt").write_bytes(rng_bytes)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(out_is=ENTRY, beside=st.lists(ENTRY, max_size=3), inside=st.lists(ENTRY, max_size=3),
       content=st.binary(min_size=1, max_size=64), claimed=st.booleans())
def test_no_byte_outside_what_monobino_wrote_ever_changes(tmp_path_factory, out_is, beside, inside, content, claimed):
    root = tmp_path_factory.mktemp("tree") / "work"
    root.mkdir()
    _lay(root, out_is, "out", content)
    out = root / "out"
    if out.is_dir() and not out.is_symlink():
        for i, what in enumerate(inside):
            if what not in ("link in", "fake staging"):
                _lay(out, what, f"in{i}", content)
    for i, what in enumerate(beside):
        _lay(root, what, f"b{i}", content)
    before, owned = tree(root.parent), {"work/" + p for p in provably_monobinos(root)}
    try:
        if claimed:
            output_folder(out, "run-folder")
            atomic_write_bytes(out / "index.html", b"new page")
            atomic_write_bytes(out / "in0" / "depth.png", b"new")
        else:
            write_result(out, b"new content")
    except (MonobinoError, OSError):
        pass
    finally:
        release_claims()
    after = tree(root.parent)
    for rel, value in before.items():
        if rel not in owned:
            assert after.get(rel) == value, (rel, out_is, inside, beside)
    assert not [p for p in after if p.endswith((".partial", ".old")) and p not in before]
