"""The networks' configs and named presets (no torch import, so that the training config and the
CLI can list every field cheaply). A checkpoint stores its config, so it rebuilds its model alone."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from monobino.stereo.gsm import GSMConfig


@dataclass(frozen=True)
class RAFTStereoConfig:
    """Size and behaviour of :class:`RAFTStereo`."""

    encoder_channels: tuple[int, int, int] = (24, 40, 64)
    """Widths of the three encoder stages."""
    encoder_blocks: tuple[int, int, int] = (1, 2, 2)
    """Residual blocks per encoder stage."""
    shared_backbone: bool = True
    """One encoder trunk for both images and the context (RAFT-Stereo's fast variant); False: separate
    feature and context encoders as in the published model."""
    feature_dim: int = 64
    """Channels of the matching features."""
    hidden_dim: int = 48
    """Hidden width of each GRU level (the context features have the same width)."""
    gru_levels: int = 1
    """GRU resolutions: 1 (1/4), 2 (1/4, 1/8) or 3 (1/4, 1/8, 1/16)."""
    corr_levels: int = 4
    """Correlation pyramid levels."""
    corr_radius: int = 3
    """Lookup radius per level, pixels of that level."""
    n_downsample: int = 3
    """Features at 1/2**n of the image (the disparity is upsampled convexly by 2**n); the CPU-sized
    presets work at 1/8 (RAFT-Stereo's real-time setting), the published size at 1/4."""
    train_iters: int = 6
    """GRU iterations in training."""
    test_iters: int = 8
    """GRU iterations at inference."""
    start: Literal["zero", "classical"] = "zero"
    """Where the updates start: ``zero`` (the paper's networks: the whole search is learned) or
    ``classical`` (:func:`monobino.stereo.start.classical_start`: structured light where it
    answers, ``start_matcher`` elsewhere, holes filled), so the network learns corrections and filling: the
    output is the full-resolution start plus the upsampled correction."""
    start_matcher: Literal["sgbm", "guided-sgm"] = "sgbm"
    """``classical`` start: what answers where the structured light does not (projector off: the
    whole start): OpenCV ``sgbm``, or the project's ``guided-sgm`` with the hints."""
    start_gate: bool = False
    """``classical`` start: the correction is weighed per full-resolution pixel by a learned gate in
    [0, 1], one for measured and one for filled start pixels, so a correct start keeps its detail
    where the coarse correction belongs to another surface."""
    gsm: GSMConfig = field(default_factory=GSMConfig)
    """Guidance in the cost volume (σ in pixels of the feature grid)."""

    @property
    def divisor(self) -> int:
        """Image sizes must be multiples of this (pad otherwise)."""
        return 2 ** (self.n_downsample + self.gru_levels - 1)

    @property
    def max_disparity_px(self) -> float | None:
        """Largest disparity the network can output (None: unbounded, it regresses updates)."""
        return None


RAFT_PRESETS: dict[str, RAFTStereoConfig] = {
    "tiny": RAFTStereoConfig(encoder_channels=(8, 12, 16), feature_dim=16, hidden_dim=16, corr_levels=2,
                             corr_radius=2, n_downsample=2, train_iters=3, test_iters=3),
    "small": RAFTStereoConfig(),
    "full": RAFTStereoConfig(encoder_channels=(64, 96, 128), encoder_blocks=(2, 2, 2), shared_backbone=False,
                             feature_dim=256, hidden_dim=128, gru_levels=3, n_downsample=2, corr_radius=4, train_iters=22,
                             test_iters=32),
}
"""``tiny`` for tests, ``small`` trains on a CPU, ``full`` is the published RAFT-Stereo size."""


@dataclass(frozen=True)
class PSMNetConfig:
    """Size and behaviour of :class:`PSMNet`."""

    encoder_channels: tuple[int, int, int] = (16, 24, 32)
    """Widths of the 2-D feature encoder's stages."""
    feature_dim: int = 16
    """Channels per view in the concatenation volume."""
    volume_channels: int = 16
    """Channels of the 3-D convolutions."""
    hourglasses: int = 1
    """Stacked 3-D hourglasses (the published model: 3), each with its own output."""
    max_disparity: int = 128
    """Disparities searched, ``0 .. max_disparity - 1`` pixels (a multiple of 4)."""
    gsm: GSMConfig = field(default_factory=GSMConfig)
    """Guidance in the cost volume (σ in pixels of the 1/4 volume)."""

    @property
    def divisor(self) -> int:
        """Image sizes must be multiples of this (pad otherwise)."""
        return 16

    @property
    def start(self) -> Literal["zero"]:
        """Where the network starts (as :attr:`RAFTStereoConfig.start`): always from nothing."""
        return "zero"

    @property
    def max_disparity_px(self) -> float | None:
        """Largest disparity the soft-argmin can output, pixels."""
        return float(self.max_disparity - 1)


PSMNET_PRESETS: dict[str, PSMNetConfig] = {
    "tiny": PSMNetConfig(encoder_channels=(8, 8, 16), feature_dim=8, volume_channels=8, max_disparity=32),
    "small": PSMNetConfig(),
    "full": PSMNetConfig(encoder_channels=(32, 64, 128), feature_dim=32, volume_channels=32, hourglasses=3,
                         max_disparity=192),
}
"""``tiny`` for tests, ``small`` for a CPU, ``full`` at the published PSMNet size."""
