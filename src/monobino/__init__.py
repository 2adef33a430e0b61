"""monobino: depth from an RGB camera, a filterless IR camera and an IR speckle projector.

The package follows the data flow of the device:

``rig`` (cameras, projector, rectification) → ``simulate`` (virtual captures) →
``structured_light`` (IR vs reference → IR-frame depth) → ``reproject`` (into the RGB camera,
hints) → ``stereo`` (passive and guided matchers) → ``evaluation`` (metrics, tables), with ``io``
for the capture format and outputs and ``pipeline`` tying the stages together.
"""

from monobino.errors import MonobinoError

__version__ = "0.1.0"
__all__ = ["MonobinoError", "__version__"]
