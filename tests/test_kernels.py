import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest
from numba.core.caching import FunctionCache

from monobino.kernels import HOT_KERNELS, hot_kernels, is_cached

KERNEL = """
import numba


@numba.njit(cache=True)
def add_one(x):
    return x + {step}


@numba.njit
def uncached(x):
    return x + 1
"""


def _module(path, step: int = 1):
    path.write_text(KERNEL.format(step=step))
    spec = importlib.util.spec_from_file_location(f"kern_{step}_{path.stat().st_mtime_ns}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_kernel_is_cached_once_compiled_and_no_longer_once_its_source_changes(tmp_path):
    path = tmp_path / "kern.py"
    m = _module(path)
    assert not is_cached(m.add_one)
    assert m.add_one(1) == 2
    assert is_cached(m.add_one)
    assert is_cached(_module(path).add_one)  # the same source, imported again: numba would load it
    assert not is_cached(_module(path, step=2).add_one)  # an edited source: numba would compile again
    assert not is_cached(m.uncached) and m.uncached(1) == 2 and not is_cached(m.uncached)
    again = _module(path)
    assert again.add_one(1) == 2 and is_cached(again.add_one)
    for data in Path(again.add_one._cache.cache_path).glob("kern.add_one-*.nbc"):
        data.unlink()
    assert not is_cached(again.add_one)  # an index whose data file is gone


def test_the_hot_kernels_are_caching_numba_kernels():
    kernels = hot_kernels()
    assert len(kernels) == sum(len(names) for names in HOT_KERNELS.values()) > 10
    for k in kernels:
        assert isinstance(k, numba.core.registry.CPUDispatcher) and isinstance(k._cache, FunctionCache), k


def _cached_in(cache_dir) -> bool:
    code = "from monobino.kernels import kernels_cached; print(kernels_cached())"
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return {"True\n": True, "False\n": False}[out.stdout]


def test_an_empty_cache_holds_no_kernels(tmp_path):
    assert _cached_in(tmp_path / "numba") is False


@pytest.mark.slow
def test_warming_fills_the_cache():
    # The cache `make install` fills: seconds when it is there, about a minute when a kernel's source
    # changed since (it is compiled again).
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    out = subprocess.run([sys.executable, "-m", "monobino.kernels"], env=env, capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout in ("monobino: kernels already compiled\n",
                                                  "monobino: compiling kernels once (about a minute) ... done\n"), out
    code = "from monobino.kernels import kernels_cached; print(kernels_cached())"
    assert subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True).stdout == "True\n"
