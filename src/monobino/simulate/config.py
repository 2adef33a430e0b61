"""The virtual cameras' photometry and noise (:class:`SimConfig`), shared by the renderer and the sensor model."""

from __future__ import annotations

from dataclasses import dataclass, field

from monobino.simulate.scene import SceneConfig


@dataclass(frozen=True)
class SimConfig:
    """Photometry and noise of the virtual cameras. Image values are in [0, 1] before 8-bit quantisation."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    """How random rooms are drawn."""
    ir_ambient: float = 0.35
    """Ambient (room light) level seen by the filterless IR camera, relative to the RGB camera
    (1.0: a bright room whose texture in the IR image outshines the dots several times)."""
    dot_gain: float = 1.0
    """Brightness of the dots in the captures relative to the rig's projector, the reference image
    untouched (0.5: a weaker projector unit or a dark, IR-absorbing scene: dim dots)."""
    ir_gamma: float = 0.9
    """Response curve of the IR camera (the RGB camera is linear): photometric asymmetry."""
    reference_ambient: float = 0.03
    """Ambient level when the reference wall was captured (a dark room)."""
    blur_sigma_px: float = 0.5
    """Optical blur (Gaussian sigma) at 1280 px width; scales with resolution."""
    shot_noise: float = 0.0008
    """Shot-noise variance per unit signal."""
    read_noise: float = 0.004
    """Read-noise standard deviation."""
    pattern_seed: int = 1234
    """Seed of the projector's dot pattern (a device constant, the same for every scene)."""
    focus_distance_m: float = 0.0
    """The IR lens's focus distance; 0 = every depth in focus."""
    defocus_px_m: float = 0.0
    """Dot blur (Gaussian sigma, pixels at 1280 px width) per dioptre of defocus: a dot at z gets
    ``defocus_px_m · |1/z - 1/focus_distance_m|`` on top of its own size."""
    dot_slant: bool = False
    """Draw each dot as the ellipse its footprint on the surface makes (foreshortened by the slant)
    instead of a round spot of one size."""
