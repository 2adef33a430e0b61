"""monobino: depth from an RGB camera, a filterless IR camera and an IR speckle projector.

The package follows the data flow of the device, each part importing only from those before it
(``errors``, ``threads`` and ``atomic`` are shared by all; ``tests/test_architecture.py`` checks it):

``rig`` (cameras, projector, rectification, rig files) → ``io`` (the capture format, images, point
clouds, camera files, HTML reports, a RealSense source) → ``reproject`` (depth ↔ disparity, IR frame →
RGB camera, hints) → ``structured_light`` (IR vs reference → IR-frame depth) → ``simulate`` (virtual
captures and sequences, the paper's "modified" pair) → ``stereo`` (passive and guided matchers, the
networks, the confidence) → ``datasets`` (public stereo data) → ``pipeline`` (one frame through the
stages) → ``kernels`` (its numba kernels compiled ahead of a first run) → ``evaluation`` (metrics, tables) → ``training`` (the networks' trainer) and ``spacetime``
(ground truth from moving speckles) → ``results`` (what ``run`` writes), ``runs`` (a run over a folder of captures) and ``demo`` → ``cli``
(argument schemas and dispatch).
"""

import os
import sys

# numpy's OpenBLAS pool spins for about 0.1 s after every matrix product, even a (N, 3) × (3, 3) one,
# and slows the numba kernels that follow by half on a 2-core machine; monobino has no large numpy
# products, so it runs them on one thread (unless set already; see monobino.threads).
if "OPENBLAS_NUM_THREADS" not in os.environ:
    if "numpy" in sys.modules:
        from monobino.threads import limit_blas_threads

        limit_blas_threads(1)
    else:
        os.environ["OPENBLAS_NUM_THREADS"] = "1"

from monobino.errors import MonobinoError  # noqa: E402

__version__ = "0.1.0"
__all__ = ["MonobinoError", "__version__"]
