"""The DOE-like pseudo-random dot pattern of the speckle projector."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from monobino.rig.rig import Rig


@dataclass(frozen=True, eq=False)
class DotPattern:
    """Dots as directions in the projector frame.

    ``xy``: (N, 2) float64 normalised image coordinates (x/z, y/z) in the projector frame;
    ``gain``: (N,) float64 relative brightness (the centre tile is brighter).
    """

    xy: np.ndarray
    gain: np.ndarray


def make_pattern(rig: Rig, seed: int = 1234) -> DotPattern:
    """The projector's pattern: one jittered pseudo-random tile replicated ``tiles`` times.

    The field covers the IR camera's field of view times ``projector.field_scale``. The pattern is a
    device constant, so it takes its own seed, not the scene's.
    """
    p = rig.projector
    rng = np.random.default_rng(seed)
    ir = rig.ir
    half_x = p.field_scale * (ir.width / 2) / ir.fx
    half_y = p.field_scale * (ir.height / 2) / ir.fy
    nx_t, ny_t = p.tiles
    tile_w, tile_h = 2 * half_x / nx_t, 2 * half_y / ny_t
    per_tile = max(1, p.n_dots // (nx_t * ny_t))
    # Jittered grid: one dot per cell keeps a minimum spacing, as DOE designs do.
    aspect = tile_w / tile_h
    gy = max(1, int(round(np.sqrt(per_tile / aspect))))
    gx = max(1, int(round(per_tile / gy)))
    cx, cy = np.meshgrid(np.arange(gx), np.arange(gy))
    jitter = rng.uniform(0.1, 0.9, size=(gy, gx, 2))
    tile = np.stack([(cx + jitter[..., 0]) / gx * tile_w, (cy + jitter[..., 1]) / gy * tile_h], -1).reshape(-1, 2)
    tile_gain = rng.uniform(0.7, 1.3, size=len(tile))
    xy, gain = [], []
    for j in range(ny_t):
        for i in range(nx_t):
            xy.append(tile + [-half_x + i * tile_w, -half_y + j * tile_h])
            centre = i == nx_t // 2 and j == ny_t // 2
            gain.append(tile_gain * (p.centre_gain if centre else 1.0))
    return DotPattern(np.concatenate(xy), np.concatenate(gain))
