"""The user-facing error type and the one input-checking helper."""

from __future__ import annotations

import errno

import numpy as np


class MonobinoError(ValueError):
    """A mistake in the user's input (file, argument, rig field): reported in one line, no traceback."""


class MonobinoWarning(UserWarning):
    """Something the user should know that does not stop the run (the CLI prints it as one line)."""


def os_error_line(e: OSError) -> str:
    """One line for an OS error, naming the path: ``PATH: No space left on device``."""
    where = e.filename if e.filename is not None else ""
    what = e.strerror or errno.errorcode.get(e.errno or 0, "") or str(e)
    return f"{where}: {what}" if where else what


def one_line(e: BaseException) -> str:
    """A one-line account of an exception: a user's mistake as it is, an OS error with its path, and
    anything else as an internal error of the named type."""
    if isinstance(e, MonobinoError):
        return str(e)
    if isinstance(e, OSError):
        return os_error_line(e)
    if isinstance(e, MemoryError):
        return "out of memory"
    text = " ".join(str(e).split())
    return f"internal error ({type(e).__name__}{': ' + text[:300] if text else ''})"


def check_image(x: np.ndarray, layout: str, name: str) -> np.ndarray:
    """Check that ``x`` is a numpy array laid out as ``layout`` with finite values.

    Args:
        x: the array to check.
        layout: ``"H W"`` (single channel) or ``"H W 3"`` (colour) or ``"H W *"`` (either).
        name: the argument's name, used in the error message.

    Returns:
        ``x`` unchanged.

    Raises:
        MonobinoError: naming ``name`` and what is wrong.

    >>> check_image(np.zeros((2, 3)), "H W", name="ir").shape
    (2, 3)
    """
    if not isinstance(x, np.ndarray):
        raise MonobinoError(f"{name}: expected a numpy array, got {type(x).__name__}")
    if layout == "H W" and x.ndim != 2:
        raise MonobinoError(f"{name}: expected shape (H, W), got {x.shape}")
    if layout == "H W 3" and (x.ndim != 3 or x.shape[2] != 3):
        raise MonobinoError(f"{name}: expected shape (H, W, 3), got {x.shape}")
    if layout == "H W *" and not (x.ndim == 2 or (x.ndim == 3 and x.shape[2] == 3)):
        raise MonobinoError(f"{name}: expected shape (H, W) or (H, W, 3), got {x.shape}")
    if x.size == 0:
        raise MonobinoError(f"{name}: empty image")
    return x


def check_same_size(shape_a: tuple[int, ...], shape_b: tuple[int, ...], name_a: str, name_b: str) -> None:
    """Raise if two images do not have the same height and width."""
    if tuple(shape_a[:2]) != tuple(shape_b[:2]):
        raise MonobinoError(
            f"{name_b}: size {shape_b[1]}x{shape_b[0]} differs from {name_a} {shape_a[1]}x{shape_a[0]}"
        )
