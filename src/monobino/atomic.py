"""Atomic writes and output guards: a reader never sees a half-written file or a half-replaced output
folder, and nothing monobino cannot prove it wrote is ever replaced or removed.

A leaf module (standard library and :mod:`monobino.errors` only), so that every layer can write its
files through it. The temporary files and folders are created private (``mkstemp``: 0600,
``mkdtemp``: 0700); the result gets the permissions a plain ``open(path, "w")`` or ``mkdir`` would
give it (the umask's), so another user, a web server or a container can read what was written.

Ownership. Every output folder carries a manifest, :data:`MARKER`: JSON lines, a header
``{"format": "monobino-manifest/1", "kind": ..., "version": ..., "written": ...}`` and one line per
file written (``{"path": "depth.png", "size": 123, "sha256": "..."}``) or folder made
(``{"dir": "gt"}``). A file is monobino's only while its size and content hash are one the manifest
lists for its path; nothing else stands for ownership (no file name, no marker without the list).

- A folder that is *replaced whole* (a run's result, a capture: :func:`atomic_output_dir`) may be
  replaced only when every entry in it is monobino's; a user's file, a changed file, a link or a
  folder without a valid manifest gets a one-line refusal and nothing is touched.
- A folder that is *written into* (an evaluation, a training run, a folder of results:
  :func:`output_folder`) is claimed once; from then on this process's atomic writes into it check
  that the file they replace is monobino's and record the new content before the rename, so a kill
  at any instant leaves every file provably owned or untouched. The user's own files beside them
  are never touched.

Crash consistency. A replacement is staged in a private sibling folder whose manifest names the
output it is for and the process writing it (which holds an ``flock`` on it while it lives), then
exchanged with the output in one ``renameat2(RENAME_EXCHANGE)``: after a kill at any instant the
output is the complete earlier result or the complete new one. The next writer of that output
removes what a dead one left: a staging folder (by its manifest), or the earlier result it swapped
out (only the files its manifest proves). Where the file system cannot exchange, two renames are
used and the next writer puts back an earlier result a kill left aside.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import shutil
import signal
import stat
import tempfile
import threading
import time
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from monobino.errors import MonobinoError, MonobinoWarning

MARKER = ".monobino-output.json"
"""The manifest of an output folder (JSON lines: a header, then the files and folders written)."""

FORMAT = "monobino-manifest/1"
STAGE_SUFFIX = ".partial"
ASIDE_SUFFIX = ".old"
_MAX_MANIFEST_BYTES = 32 << 20
"""A larger manifest is refused unread (a folder of results lists a few thousand files at most)."""

_CANCELLED = threading.Event()


def cancel_writes(cancel: bool = True) -> None:
    """After a signal: every :func:`atomic_output_dir` still writing (in any thread) removes its
    staging folder instead of replacing its output. ``cancel=False`` clears the request."""
    if cancel:
        _CANCELLED.set()
    else:
        _CANCELLED.clear()


def _step(name: str) -> None:
    """A point between two file-system steps of a write or a swap: fault-injection tests replace
    this function to kill the process there."""


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _named(e: OSError, shown: Path | str) -> OSError:
    """``e`` naming ``shown`` (the path the user gave), not a temporary path of ours."""
    return OSError(e.errno, e.strerror or str(e), str(shown))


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


# --- the manifest -----------------------------------------------------------------------------------

@dataclass
class Manifest:
    """A parsed :data:`MARKER`: the kind of output and, by relative path, every (size, sha256) of
    content monobino wrote there (a file rewritten in place has several)."""

    kind: str
    files: dict[str, set[tuple[int, str]]] = field(default_factory=dict)
    dirs: set[str] = field(default_factory=set)
    staging_for: str | None = None
    """Set in a staging folder's manifest until it is complete: the output's name."""


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _safe_rel(rel: object) -> bool:
    return (isinstance(rel, str) and rel != "" and not rel.startswith("/") and "\0" not in rel
            and all(part not in ("", ".", "..") for part in rel.split("/")))


def read_manifest(folder: Path) -> Manifest | None:
    """The manifest of ``folder``, or None where it has none or it is not a valid one (an earlier
    version's marker, a hand-made or damaged file: then nothing in the folder is provably monobino's)."""
    path = Path(folder) / MARKER
    try:
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode) or st.st_size > _MAX_MANIFEST_BYTES:
            return None
        lines = path.read_bytes().decode().split("\n")
    except (OSError, UnicodeDecodeError):
        return None
    if lines[-1] != "":
        lines = lines[:-1]  # a line cut by a kill mid-append
    try:
        header = json.loads(lines[0])
        if not (isinstance(header, dict) and header.get("format") == FORMAT and isinstance(header.get("kind"), str)):
            return None
        m = Manifest(header["kind"], staging_for=header.get("staging_for"))
        for line in lines[1:]:
            if not line:
                continue
            e = json.loads(line)
            if isinstance(e, dict) and _safe_rel(e.get("dir")) and len(e) == 1:
                m.dirs.add(e["dir"])
            elif (isinstance(e, dict) and _safe_rel(e.get("path")) and isinstance(e.get("size"), int)
                  and isinstance(e.get("sha256"), str) and len(e["sha256"]) == 64):
                m.files.setdefault(e["path"], set()).add((e["size"], e["sha256"]))
            else:
                return None
    except (ValueError, IndexError):
        return None
    return m


def _header(kind: str, staging_for: str | None = None) -> str:
    from monobino import __version__

    head = {"format": FORMAT, "kind": kind, "version": __version__, "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if staging_for is not None:
        head.update(staging_for=staging_for, pid=os.getpid(), host=os.uname().nodename)
    return json.dumps(head) + "\n"


def _line(entry: dict) -> str:
    return json.dumps(entry, separators=(",", ":")) + "\n"


def output_kind(folder: Path) -> str | None:
    """The kind of monobino output ``folder`` holds (from a valid manifest), or None."""
    m = read_manifest(folder)
    return None if m is None or m.staging_for is not None else m.kind


def _is_owned(folder: Path, rel: str, m: Manifest) -> bool:
    """Whether ``folder/rel`` is a regular file whose content ``m`` lists for ``rel``."""
    try:
        st = os.lstat(Path(folder) / rel)
    except OSError:
        return False
    known = m.files.get(rel, set())
    if not stat.S_ISREG(st.st_mode) or st.st_size not in {size for size, _ in known}:
        return False
    return (st.st_size, _sha256_file(Path(folder) / rel)) in known


def foreign_entries(folder: Path, m: Manifest, limit: int = 3) -> list[str]:
    """Up to ``limit`` entries of ``folder`` that ``m`` does not prove monobino's, each as
    ``"name (why)"``: a file it did not write or that changed since, a link, an unlisted folder."""
    found: list[str] = []
    folder = Path(folder)
    for top, dirs, files in os.walk(folder):
        nested = set()
        for name in sorted(dirs + files):
            p = Path(top) / name
            rel = p.relative_to(folder).as_posix()
            if rel == MARKER:
                continue
            try:
                st = os.lstat(p)
            except FileNotFoundError:  # removed meanwhile (a concurrent clean-up)
                continue
            if stat.S_ISLNK(st.st_mode):
                found.append(f"{rel} (a link monobino did not make)")
            elif stat.S_ISDIR(st.st_mode):
                if rel not in m.dirs:
                    if _nested_output(p):
                        nested.add(name)
                    else:
                        found.append(f"{rel}/ (a folder monobino did not make)")
            elif rel not in m.files:
                found.append(f"{rel} (not written by monobino)")
            elif not _is_owned(folder, rel, m):
                found.append(f"{rel} (changed since monobino wrote it)")
            if len(found) >= limit:
                return found
        dirs[:] = [d for d in dirs if d not in nested and not os.path.islink(os.path.join(top, d))]
    return found


def _nested_output(folder: Path) -> bool:
    """Whether ``folder`` is a complete output of its own (e.g. a capture's ``sequence/``), all of it monobino's."""
    m = read_manifest(folder)
    return m is not None and m.staging_for is None and not foreign_entries(folder, m, limit=1)


def _write_manifest(folder: Path, kind: str) -> None:
    """The complete manifest of a staging folder: every file in it hashed, every folder listed."""
    lines = [_header(kind)]
    for top, dirs, files in os.walk(folder):
        dirs.sort()
        for d in dirs:
            lines.append(_line({"dir": (Path(top) / d).relative_to(folder).as_posix()}))
        for name in sorted(files):
            p = Path(top) / name
            rel = p.relative_to(folder).as_posix()
            if rel != MARKER and not p.is_symlink():
                lines.append(_line({"path": rel, "size": p.stat().st_size, "sha256": _sha256_file(p)}))
    tmp = folder / f"{MARKER}.tmp"
    tmp.write_text("".join(lines))
    os.replace(tmp, folder / MARKER)


def remove_output(folder: Path) -> list[str]:
    """Remove what ``folder``'s manifest proves monobino's: its listed files whose content still
    matches, then the folders that this leaves empty, the manifest last. Everything else is kept.

    Returns:
        the entries kept, each as ``"name (why)"`` (empty when the folder is gone); one entry naming
        :data:`MARKER` where the folder has no valid manifest (nothing in it is provably monobino's).
    """
    folder = Path(folder)
    m = read_manifest(folder)
    if m is None:
        return [f"{MARKER} (no valid manifest)"] if os.path.lexists(folder) else []
    kept = foreign_entries(folder, m, limit=10**9)
    for top, dirs, _ in os.walk(folder):
        for d in list(dirs):
            p = Path(top) / d
            if p.relative_to(folder).as_posix() not in m.dirs and not p.is_symlink() and read_manifest(p) is not None:
                remove_output(p)  # a nested output removes what its own manifest proves
                dirs.remove(d)
    for rel in sorted(m.files, reverse=True):
        if _is_owned(folder, rel, m):
            _step("remove")
            with contextlib.suppress(FileNotFoundError):
                os.unlink(folder / rel)
    for top, dirs, _ in sorted(os.walk(folder, topdown=False), key=lambda t: -len(t[0])):
        if top != str(folder) and Path(top).relative_to(folder).as_posix() in m.dirs:
            with contextlib.suppress(OSError):
                os.rmdir(top)
    if not kept:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(folder / MARKER)
        with contextlib.suppress(OSError):
            os.rmdir(folder)
    return kept


# --- checks -----------------------------------------------------------------------------------------

def _resolved(path: Path) -> Path:
    return Path(os.path.realpath(Path(path).expanduser()))


def _links_into(root: Path, target: Path, depth: int = 2) -> Iterator[tuple[Path, Path]]:
    """(link, where it resolves) for each symbolic link under ``root`` (to ``depth`` levels) that
    resolves to ``target`` or into it: an input that is really a file of the output."""
    try:
        entries = list(os.scandir(root))
    except OSError:
        return
    for e in entries:
        if e.is_symlink():
            dest = _resolved(Path(e.path))
            if dest == target or target in dest.parents:
                yield Path(e.path), dest
        elif depth > 1 and e.is_dir(follow_symlinks=False):
            yield from _links_into(Path(e.path), target, depth - 1)


def check_output(path: Path, kind: str, inputs: Iterable[Path] = (), replace: bool = True,
                 option: str = "--out") -> None:
    """Refuse an output folder whose writing could destroy data, with a one-line error.

    Args:
        path: the output folder.
        kind: what will be written there (``"run"``, ``"capture"``, ...).
        inputs: the command's input files and folders; the output may not be one of them, hold one,
            or be where one of them (or a link inside an input folder) resolves to.
        replace: the folder will be replaced whole (every entry in it must be monobino's), else
            written into (a resumable job's folder: only its manifest and kind are checked).
        option: the argument's name in the message.

    Raises:
        MonobinoError: ``path`` is an existing file, is or holds an input, is or holds the current
            folder (``replace`` only), is a non-empty folder without a valid manifest or of another
            kind, or (``replace``) holds an entry monobino cannot prove it wrote.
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
        if src.is_dir():
            for link, dest in _links_into(src, target):
                raise MonobinoError(f"{option} {path}: the input {link} is a link to {dest}, inside it; "
                                    "name a folder outside it")
    if replace:
        cwd = _resolved(Path.cwd())
        if cwd == target or target in cwd.parents:
            raise MonobinoError(f"{option} {path}: is the current folder or holds it; name a new folder")
    if target.parent == target:
        raise MonobinoError(f"{option} {path}: is the file system's root")
    if not path.is_dir():
        return
    try:
        empty = not any(os.scandir(path))
    except OSError as e:
        raise MonobinoError(f"{option} {path}: cannot be read ({e.strerror})") from None
    if empty:
        return
    m = read_manifest(path)
    if m is None or m.staging_for is not None:
        why = "an invalid or earlier version's manifest" if os.path.lexists(path / MARKER) else "no manifest"
        raise MonobinoError(f"{option} {path}: exists and holds files that are not a monobino output ({why}); "
                            "nothing in it was touched (name a new or empty folder)")
    if m.kind != kind:
        raise MonobinoError(f"{option} {path}: holds a monobino {m.kind} output, not a {kind} output; "
                            "nothing in it was touched (name another folder)")
    if replace:
        foreign = foreign_entries(path, m)
        if foreign:
            raise MonobinoError(f"{option} {path}: holds {', '.join(foreign)}; monobino replaces only what it "
                                "wrote, so nothing was touched (move it out or name another folder)")


# --- folders written into ---------------------------------------------------------------------------

@dataclass
class _Claim:
    kind: str
    manifest: Manifest
    lock: threading.Lock = field(default_factory=threading.Lock)


_CLAIMS: dict[Path, _Claim] = {}
"""Folders this process writes into (:func:`output_folder`), by resolved path."""
_STAGES: set[Path] = set()
"""Staging folders of this process (:func:`atomic_output_dir`): private, their manifest made at the end."""


def output_folder(path: Path, kind: str, inputs: Iterable[Path] = (), option: str = "--out") -> Path:
    """Claim ``path`` as a folder that a (resumable) command writes into, after :func:`check_output`:
    create it if needed, give it a manifest, and from now on check and record every
    :func:`atomic_write_bytes` into it. Returns ``path``."""
    check_output(path, kind, inputs, replace=False, option=option)
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        if read_manifest(path) is None:
            atomic_write_bytes(path / MARKER, _header(kind).encode())
    except OSError as e:
        raise _named(e, path) from None
    _CLAIMS[_resolved(path)] = _Claim(kind, read_manifest(path))
    return path


def release_claims() -> None:
    """Forget every claim of :func:`output_folder` (the end of a command)."""
    _CLAIMS.clear()


def _claim_of(path: Path) -> tuple[Path, _Claim] | None:
    """The claimed folder ``path`` lies in (the nearest), unless a staging folder is nearer."""
    for parent in _resolved(path.parent), *_resolved(path.parent).parents:
        if parent in _STAGES:
            return None
        if parent in _CLAIMS:
            return parent, _CLAIMS[parent]
    return None


def _record(root: Path, claim: _Claim, path: Path, size: int, sha: str) -> None:
    """Check that the file ``path`` replaces is monobino's, and append the new content (and any
    folder about to be made) to ``root``'s manifest: before the rename, so a kill after it leaves
    a file the manifest already proves."""
    rel = _resolved(path.parent).relative_to(root).joinpath(path.name).as_posix()
    if os.path.lexists(path) and not _is_owned(root, rel, claim.manifest):
        claim.manifest = read_manifest(root) or claim.manifest  # another process may have written it
    if os.path.lexists(path) and not _is_owned(root, rel, claim.manifest):
        raise MonobinoError(f"{path}: exists and monobino did not write it (or it changed since); it was "
                            "left as it is")
    lines = []
    for parent in reversed(Path(rel).parents[:-1]):
        if parent.as_posix() not in claim.manifest.dirs:
            lines.append(_line({"dir": parent.as_posix()}))
            claim.manifest.dirs.add(parent.as_posix())
    lines.append(_line({"path": rel, "size": size, "sha256": sha}))
    claim.manifest.files.setdefault(rel, set()).add((size, sha))
    fd = os.open(root / MARKER, os.O_WRONLY | os.O_APPEND)
    try:
        os.write(fd, "".join(lines).encode())
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    Inside a folder claimed by :func:`output_folder`, the file it replaces must be monobino's
    (else :class:`MonobinoError`, and nothing is written) and the new content is recorded first.
    """
    path = Path(path)
    claimed = _claim_of(path) if _CLAIMS and path.name != MARKER else None
    if claimed is not None:
        root, claim = claimed
        with claim.lock:
            _record(root, claim, path, len(data), hashlib.sha256(data).hexdigest())
        _step("recorded")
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
        raise _named(e, path) from None
    except BaseException:
        with _DeferredSignals(), contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


# --- folders replaced whole -------------------------------------------------------------------------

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


def _abandoned(folder: Path) -> bool:
    """Whether no live process holds ``folder``'s lock (its writer died, or finished)."""
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


_RENAME_EXCHANGE = 2
_renameat2 = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` in one step; False where the system or file system cannot."""
    if _renameat2 is None:
        return False
    if _renameat2(-100, os.fsencode(a), -100, os.fsencode(b), _RENAME_EXCHANGE) == 0:  # -100: AT_FDCWD
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _siblings(path: Path) -> list[Path]:
    """Hidden folders beside ``path`` that our staging and set-aside names would give."""
    return [path.parent / n for n in os.listdir(path.parent) if n.startswith(f".{path.name}.")
            and n.endswith((STAGE_SUFFIX, ASIDE_SUFFIX)) and (path.parent / n).is_dir() and not (path.parent / n).is_symlink()]


def _recover(path: Path, kind: str) -> None:
    """Finish what a dead writer of ``path`` left (called with the parent's lock held): put back an
    earlier result a kill left aside between two renames, remove abandoned staging folders (their
    manifest names ``path``) and earlier results swapped out (only their provable files)."""
    for p in _siblings(path):
        if not _abandoned(p):
            continue
        m = read_manifest(p)
        if m is None or m.kind != kind:
            continue
        if m.staging_for == path.name:
            shutil.rmtree(p, ignore_errors=True)
        elif m.staging_for is None:
            if p.name.endswith(ASIDE_SUFFIX) and not os.path.lexists(path):
                os.rename(p, path)
            else:
                remove_output(p)


@contextlib.contextmanager
def atomic_output_dir(path: Path, kind: str, inputs: Iterable[Path] = (), option: str = "--out") -> Iterator[Path]:
    """Yield a staging folder; on success it replaces ``path`` whole, on any failure or signal it is removed.

    ``path`` is checked first (:func:`check_output`: never a file, an input, the current folder, a
    folder of other files, or one holding anything monobino did not write) and again just before the
    swap. What a dead writer of ``path`` left is cleaned up first. Whatever was in ``path`` stays
    untouched until the new result is complete; concurrent writers of one folder take turns at the
    swap, and the last one wins.

    Raises:
        MonobinoError: ``path`` may not be replaced (see :func:`check_output`).
    """
    inputs, shown = tuple(inputs), Path(path)
    if not _resolved(path).parent.is_dir():
        check_output(path, kind, inputs, option=option)  # before creating any folder
    path = _resolved(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with _locked(path.parent):  # not in the midst of another writer's swap
            _recover(path, kind)
            check_output(path, kind, inputs, option=option)
        stage = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=STAGE_SUFFIX, dir=path.parent))
    except OSError as e:
        raise _named(e, shown) from None
    lock = os.open(stage, os.O_RDONLY)
    fcntl.flock(lock, fcntl.LOCK_EX)  # held while this process lives: the folder is not abandoned
    _STAGES.add(stage)
    swapped, swapped_out = False, None
    try:
        try:
            (stage / MARKER).write_text(_header(kind, staging_for=path.name))
            _step("staging")
            yield stage
            _step("staged")
            _write_manifest(stage, kind)
            _step("complete")
        except OSError as e:
            raise _named(e, path) from None
        os.chmod(stage, 0o777 & ~_umask())
        with _DeferredSignals(), _locked(path.parent):
            if _CANCELLED.is_set():
                raise KeyboardInterrupt("cancelled before the output was replaced")
            check_output(path, kind, inputs, option=option)
            if not os.path.lexists(path):
                os.rename(stage, path)
            elif _exchange(stage, path):
                swapped_out = stage
            else:
                aside = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=ASIDE_SUFFIX, dir=path.parent))
                os.rmdir(aside)
                os.rename(path, aside)
                _step("aside")
                try:
                    os.rename(stage, path)
                except OSError:
                    os.rename(aside, path)
                    raise
                swapped_out = aside
            swapped = True
            _step("swapped")
            _remove_swapped_out(swapped_out)  # under the lock: no other writer's _recover works on it
            swapped_out = None
    finally:
        with _DeferredSignals():
            _STAGES.discard(stage)
            if not swapped:
                shutil.rmtree(stage, ignore_errors=True)  # this process's staging folder, never the output
            elif swapped_out is not None:
                with _locked(path.parent):
                    _remove_swapped_out(swapped_out)
            os.close(lock)


def _remove_swapped_out(folder: Path | None) -> None:
    if folder is None:
        return
    kept = remove_output(folder)
    if kept:
        warnings.warn(f"{folder}: the earlier result's folder was kept: it holds {', '.join(kept[:3])}",
                      MonobinoWarning, stacklevel=4)
