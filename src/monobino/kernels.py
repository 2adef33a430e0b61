"""Numba's compiled kernels: whether its on-disk cache holds those of a ``run``, and compiling them ahead of one.

The stages' numba kernels are compiled on their first call (``cache=True``): the first ``run`` on a
machine spends most of a minute compiling, every later one loads them from numba's cache. Numba keeps
that cache in a ``__pycache__`` folder beside each module's source (an editable install: under
``src/monobino``), in ``NUMBA_CACHE_DIR`` when that is set, or in the user's cache folder
(``~/.cache/numba``) where the package's own folder is read-only. A kernel is cached for one source
file, one CPU and the argument types it was called with (not their sizes).

``python -m monobino.kernels`` compiles them (:func:`warm_kernels`).
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from numba.core.dispatcher import Dispatcher

HOT_KERNELS = {
    "monobino.reproject.warp": ("_fill_cracks", "_fill_runs", "_splat_rays", "_look_up"),
    "monobino.structured_light.lcn": ("_lcn_rows",),
    "monobino.structured_light.edges": ("_products", "_combine"),
    "monobino.structured_light.match": ("_match16_6",),
    "monobino.structured_light.msl": ("_quantise", "_full_shift", "_eq1"),
    "monobino.stereo.sgm.costs": ("_census_padded", "_band_costs", "_full_costs"),
    "monobino.stereo.sgm.paths": ("_p2_maps", "_band_paths", "_full_paths"),
    "monobino.stereo.sgm.selection": ("_select",),
    "monobino.stereo.sgm.match": ("_pool_blocks",),
    "monobino.stereo.fill": ("_fill_rows",),
    "monobino.stereo.confidence": ("_agreement", "_gaps", "_logistic"),
}
"""``{module: kernel names}``: the ``cache=True`` kernels a ``run`` of the default method
(``msl+guided-sgm+fill``) compiles at 640x480 and 1280x960, which :func:`warm_kernels` compiles and
:func:`kernels_cached` looks for."""


def hot_kernels() -> list[Dispatcher]:
    """The numba dispatchers named by :data:`HOT_KERNELS` (importing their modules)."""
    return [getattr(importlib.import_module(module), name) for module, names in HOT_KERNELS.items() for name in names]


def is_cached(kernel: Dispatcher) -> bool:
    """Whether numba's on-disk cache holds a compiled ``kernel`` (a ``cache=True`` dispatcher) that it
    would load: one compiled from this very source and bytecode, for this CPU, whose data file is there.

    Reads only the kernel's small index file (``NAME-LINE.pyXY.nbi``) through numba's own (private)
    cache objects; compiles nothing. False for a dispatcher without a cache, and under a numba whose
    cache objects are not those of the 0.68 this was written against.
    """
    cache = getattr(kernel, "_cache", None)
    try:
        codegen = kernel.targetctx.codegen()
        index = cache._cache_file._load_index()
        return any(cache._index_key(key[0], codegen) == key and os.path.isfile(os.path.join(cache.cache_path, name))
                   for key, name in index.items())
    except (AttributeError, TypeError, IndexError, OSError):
        return False


def kernels_cached() -> bool:
    """Whether every kernel of :data:`HOT_KERNELS` is in numba's on-disk cache (:func:`is_cached`): False
    means that the next ``run`` compiles (about a minute, once)."""
    return all(is_cached(k) for k in hot_kernels())


def warm_kernels() -> None:
    """Compile the kernels of a ``run`` into numba's on-disk cache: the default method, projector on,
    on a simulated 640x480 capture (the ``half`` preset), and structured light on a 1280x960 one
    (``full``). A kernel is compiled for its argument types, not their sizes, but some code paths
    depend on the size: guided SGM's banded one, structured light's matching at a coarser level."""
    from monobino.pipeline import DEFAULT_METHOD, run_pipeline
    from monobino.rig import preset
    from monobino.simulate import simulate_capture
    from monobino.structured_light import msl_depth

    run_pipeline(simulate_capture(preset("half"), 0), DEFAULT_METHOD)
    full = simulate_capture(preset("full"), 0)
    msl_depth(full.ir, full.reference, full.rig)


def main() -> int:
    """``python -m monobino.kernels``: compile the kernels unless they are cached, with one line of progress."""
    from monobino.threads import configure_threads

    if kernels_cached():
        print("monobino: kernels already compiled")
        return 0
    print("monobino: compiling kernels once (about a minute) ...", end="", flush=True)
    configure_threads()
    warm_kernels()
    print(" done" if kernels_cached() else " done, but some are not in numba's cache (is it writable?)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
