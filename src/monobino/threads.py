"""One thread policy for numba, OpenCV and torch: on a small machine their pools must not fight.

Each library keeps its own pool. Every pool gets the same size (the CPUs this process may use, or
``MONOBINO_THREADS``), and OpenMP threads (torch's) sleep instead of spinning once a parallel region
ends (``OMP_WAIT_POLICY=PASSIVE``, unless set already), so that a stage of one library does not run
beside another's idling threads that still burn the cores. numpy's OpenBLAS pool is set to one
thread when ``monobino`` is imported (``OPENBLAS_NUM_THREADS`` if numpy is not loaded yet, else
through OpenBLAS's own setter): its threads spin after each product, even a small one, and slow the
numba kernels that follow (docs/decisions.md).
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


def cpu_model() -> str:
    """The processor's name (``model name`` of /proc/cpuinfo on Linux, else what the platform says),
    for benchmark output: absolute times differ between machines of one kind."""
    import platform

    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


_BLAS_SETTERS = ("scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_", "openblas_set_num_threads")


def limit_blas_threads(n: int = 1) -> bool:
    """Set the thread count of the OpenBLAS that numpy has loaded (Linux; the library is found in the
    process's memory map). Returns whether one was found and set."""
    if "numpy" not in sys.modules:
        return False
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if len(line.split()) >= 6}
        libs = {p for p in paths if "openblas" in os.path.basename(p).lower() and ".so" in p}
    except OSError:
        return False
    import ctypes

    done = False
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _BLAS_SETTERS:
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(ctypes.c_int(n))
                done = True
                break
    return done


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
    limit_blas_threads(1)
    import cv2
    import numba

    numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
    cv2.setNumThreads(n)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(n)
    return n
