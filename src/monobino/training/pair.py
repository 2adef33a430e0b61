"""One training pair (:class:`TrainingPair`) and what yields them (:class:`PairSource`): captures,
the simulator, datasets and the procedural generator all deliver this."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(eq=False)
class TrainingPair:
    """One rectified pair. ``left`` (H, W, 3); ``rights`` maps ``"passive"`` / ``"speckled"`` to (H, W)
    images; ``disparity`` (H, W) GT pixels, NaN = unknown; ``msl_hints`` maps the same keys to the
    dense structured-light hint disparity (NaN = none) computed from that right image."""

    left: np.ndarray
    rights: dict[str, np.ndarray]
    disparity: np.ndarray
    msl_hints: dict[str, np.ndarray]


class PairSource(Protocol):
    """Anything that draws training pairs: ``sample(rng)`` returns one, deterministic given ``rng``."""

    def sample(self, rng: np.random.Generator) -> TrainingPair:
        ...
