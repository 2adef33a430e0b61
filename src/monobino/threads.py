"""One thread policy for numba, OpenCV and torch: on a small machine their pools must not fight.

Each library keeps its own pool. Every pool gets the same size (the CPUs this process may use, or
``MONOBINO_THREADS``), and OpenMP threads (torch's) sleep instead of spinning once a parallel region
ends (``OMP_WAIT_POLICY=PASSIVE``, unless set already), so that a stage of one library does not run
beside another's idling threads that still burn the cores.
"""

from __future__ import annotations

import os
import sys

from monobino.errors import MonobinoError


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def configure_threads(n: int | None = None) -> int:
    """Size every pool to ``n`` threads (default: ``MONOBINO_THREADS`` or :func:`available_cpus`).

    Call it before torch is imported for the OpenMP setting to take effect (the command line does).

    Returns:
        The number of threads set.
    """
    if n is None:
        env = os.environ.get("MONOBINO_THREADS", "")
        if env and not (env.isdigit() and int(env) > 0):
            raise MonobinoError(f"MONOBINO_THREADS: a positive integer, got {env!r}")
        n = int(env) if env else available_cpus()
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import cv2
    import numba

    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
    cv2.setNumThreads(n)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    return n
