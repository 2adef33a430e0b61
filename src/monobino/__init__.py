"""monobino: depth from an RGB camera, a filterless IR camera and an IR speckle projector.

The package follows the data flow of the device:

``rig`` (cameras, projector, rectification) → ``simulate`` (virtual captures, sequences, the
"modified" transform) → ``structured_light`` (IR vs reference → IR-frame depth) → ``reproject``
(into the RGB camera, hints) → ``stereo`` (passive and guided matchers, ``stereo.networks``) →
``evaluation`` (metrics, tables); ``datasets`` (public stereo data) and ``training`` feed the
networks, ``spacetime`` builds ground truth from moving speckles, ``io`` reads and writes the
capture format and outputs, and ``pipeline`` ties the stages together.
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
