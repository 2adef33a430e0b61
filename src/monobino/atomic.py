"""Atomic writes and output guards: a reader never sees a half-written file or a half-replaced output
folder, and nothing but an earlier output of the same kind is ever replaced.

A leaf module (standard library and :mod:`monobino.errors` only), so that every layer can write its
files through it. The temporary files and folders are created private (``mkstemp``: 0600,
``mkdtemp``: 0700); the result gets the permissions a plain ``open(path, "w")`` or ``mkdir`` would
give it (the umask's), so another user, a web server or a container can read what was written.

Every output folder carries a small marker file, :data:`MARKER` (JSON: the kind of output and the
version that wrote it). An existing folder is replaced, or written into, only when it is empty or
carries a marker of the same kind: a folder of the user's own files is never touched.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from monobino.errors import MonobinoError

MARKER = ".monobino-output.json"
"""The file that marks a folder as monobino's output: ``{"kind": ..., "version": ..., "written": ...}``."""

LEGACY_SIGNATURES: dict[str, tuple[str, ...]] = {
    "run": ("method.txt", "disparity.pfm"),
    "capture": ("rig.yaml", "rgb.png", "ir.png", "reference.png"),
    "evaluation": ("results.json",),
    "training": ("checkpoint.pt",),
    "demo": ("capture/rig.yaml",),
    "spacetime": ("metrics.json", "disparity.pfm"),
    "calibration": ("calibration.json", "rig.yaml"),
}
"""Files by which an output of an earlier version (written before the marker existed) is recognised."""


_CANCELLED = threading.Event()


def cancel_writes(cancel: bool = True) -> None:
    """After a signal: every :func:`atomic_output_dir` still writing (in any thread) removes its
    staging folder instead of replacing its output. ``cancel=False`` clears the request."""
    if cancel:
        _CANCELLED.set()
    else:
        _CANCELLED.clear()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class _DeferredSignals:
    """Hold SIGINT and SIGTERM for the few instructions that must not be cut (a swap, a clean-up);
    a signal that arrives meanwhile is raised when the block ends. Off the main thread Python
    delivers no signal, so there is nothing to hold."""

    def __enter__(self):
        self.pending: list[int] = []
        self.saved = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self.saved[sig] = signal.signal(sig, lambda s, _f: self.pending.append(s))
        return self

    def __exit__(self, *exc):
        for sig, handler in self.saved.items():
            signal.signal(sig, handler)
        if self.pending and exc[0] is None:
            handler = self.saved[self.pending[0]]
            if callable(handler):
                handler(self.pending[0], None)
            else:
                raise KeyboardInterrupt
        return False


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as e:
        with _DeferredSignals(), contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None
    except BaseException:
        with _DeferredSignals(), contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def output_kind(folder: Path) -> str | None:
    """The kind of monobino output ``folder`` holds (its marker, or an earlier version's files), or None."""
    folder = Path(folder)
    try:
        data = json.loads((folder / MARKER).read_text())
        if isinstance(data, dict) and isinstance(data.get("kind"), str):
            return data["kind"]
    except (OSError, ValueError):
        pass
    for kind, names in LEGACY_SIGNATURES.items():
        if all((folder / n).is_file() for n in names):
            return kind
    return None


def _resolved(path: Path) -> Path:
    return Path(os.path.realpath(Path(path).expanduser()))


def check_output(path: Path, kind: str, inputs: Iterable[Path] = (), replace: bool = True,
                 option: str = "--out", adopt: Callable[[Path], bool] | None = None) -> None:
    """Refuse an output folder whose writing could destroy data, with a one-line error.

    Args:
        path: the output folder.
        kind: what will be written there (``"run"``, ``"capture"``, ...).
        inputs: the command's input files and folders; the output may not be one of them nor hold one.
        replace: the folder will be replaced whole (else written into, e.g. a resumable job's folder).
        option: the argument's name in the message.
        adopt: for a folder without a marker, whether it is nonetheless an earlier output of ``kind``.

    Raises:
        MonobinoError: ``path`` is an existing file, is or holds an input, is or holds the current
            folder (``replace`` only), or is a non-empty folder that is not an output of ``kind``.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise MonobinoError(f"{option} {path}: is an existing file, not a folder; nothing was written")
    target = _resolved(path)
    above = next((a for a in target.parents if a.exists() and not a.is_dir()), None)
    if above is not None:
        raise MonobinoError(f"{option} {path}: {above} is an existing file, not a folder; nothing was written")
    for inp in inputs:
        src = _resolved(inp)
        if src == target or target in src.parents:
            what = "is" if src == target else "holds"
            raise MonobinoError(f"{option} {path}: {what} the input {inp}; name a folder outside it")
    if replace:
        cwd = _resolved(Path.cwd())
        if cwd == target or target in cwd.parents:
            raise MonobinoError(f"{option} {path}: is the current folder or holds it; name a new folder")
    if target.parent == target:
        raise MonobinoError(f"{option} {path}: is the file system's root")
    if path.is_dir():
        try:
            empty = not any(os.scandir(path))
        except OSError as e:
            raise MonobinoError(f"{option} {path}: cannot be read ({e.strerror})") from None
        if not empty:
            found = output_kind(path)
            if found is None and adopt is not None and adopt(path):
                found = kind
            if found is None:
                raise MonobinoError(f"{option} {path}: exists and holds files that are not a monobino output; "
                                    "nothing in it was touched (name a new or empty folder)")
            if found != kind:
                raise MonobinoError(f"{option} {path}: holds a monobino {found} output, not a {kind} output; "
                                    "nothing in it was touched (name another folder)")


def _marker_text(kind: str) -> str:
    from monobino import __version__

    return json.dumps({"kind": kind, "version": __version__,
                       "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n"


def output_folder(path: Path, kind: str, inputs: Iterable[Path] = (), option: str = "--out",
                  adopt: Callable[[Path], bool] | None = None) -> Path:
    """Claim ``path`` as a folder that a (resumable) command writes into, after :func:`check_output`:
    create it if needed and mark it. Returns ``path``."""
    check_output(path, kind, inputs, replace=False, option=option, adopt=adopt)
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    if not (path / MARKER).is_file():
        atomic_write_text(path / MARKER, _marker_text(kind))
    return path


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``folder`` itself (no lock file is created): one swap at a time in
    it, across threads and processes."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_output_dir(path: Path, kind: str, inputs: Iterable[Path] = (), option: str = "--out") -> Iterator[Path]:
    """Yield a staging folder; on success it replaces ``path`` whole, on any failure or signal it is removed.

    ``path`` is checked first (:func:`check_output`: never a file, an input, the current folder or a
    folder of other files) and again just before the swap. Whatever was in ``path`` stays
    untouched until the new result is complete; concurrent writers of one folder take turns at the
    swap, and the last one wins.

    Raises:
        MonobinoError: ``path`` may not be replaced (see :func:`check_output`).
    """
    inputs = tuple(inputs)
    if not _resolved(path).parent.is_dir():
        check_output(path, kind, inputs, option=option)  # before creating any folder
    path = _resolved(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _locked(path.parent):  # not in the midst of another writer's swap
        check_output(path, kind, inputs, option=option)
    stage = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent))
    old = None
    try:
        try:
            (stage / MARKER).write_text(_marker_text(kind))
            yield stage
        except OSError as e:
            # Name the output folder (the staging folder's name means nothing to the user).
            raise OSError(e.errno, e.strerror or str(e), str(path)) from None
        os.chmod(stage, 0o777 & ~_umask())
        with _DeferredSignals(), _locked(path.parent):
            if _CANCELLED.is_set():
                raise KeyboardInterrupt("cancelled before the output was replaced")
            check_output(path, kind, inputs, option=option)
            if path.exists():
                old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
                os.rmdir(old)
                os.replace(path, old)
            try:
                os.replace(stage, path)
            except OSError:
                if old is not None:
                    os.replace(old, path)
                    old = None
                raise
    finally:
        with _DeferredSignals():
            for leftover in (stage, old):
                if leftover is not None and os.path.lexists(leftover):
                    shutil.rmtree(leftover, ignore_errors=True)


def os_error_line(e: OSError) -> str:
    """One line for an OS error, naming the path: ``PATH: No space left on device``."""
    where = e.filename if e.filename is not None else ""
    what = e.strerror or errno.errorcode.get(e.errno or 0, "") or str(e)
    return f"{where}: {what}" if where else what
