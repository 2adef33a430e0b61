"""Rendered calibration data: checkerboard views seen by both cameras, and reference walls.

What ``monobino calibrate`` reads (:mod:`monobino.rig.calibrate`), rendered through a rig whose every
parameter is known, so that calibration itself can be measured: ``stereo/rgb_NN.png`` and
``stereo/ir_NN.png`` (a checkerboard held in front of the device, projector off), and per wall
``walls/NAME/board.png`` (IR, projector off, a checkerboard flat on the wall) and
``walls/NAME/speckle.png`` (IR, projector on, the bare wall). The first wall is the reference.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from monobino.io.images import write_image
from monobino.rig import PinholeCamera, Rig
from monobino.rig.calibrate import BoardConfig
from monobino.rig.rig import transform_points
from monobino.simulate.config import SimConfig
from monobino.simulate.render import render_reference
from monobino.simulate.sensor import camera_noise


def render_board(cam: PinholeCamera, T_cam_from_board: np.ndarray, board: BoardConfig, white: float, black: float,
                 background: float, supersample: int = 3) -> np.ndarray:
    """The board as ``cam`` sees it (no noise): (H, W) float32; a white margin of one square
    around the squares, ``background`` beyond."""
    rays = cam.lens_rays(supersample).reshape(-1, 3)
    R, t = T_cam_from_board[:3, :3], T_cam_from_board[:3, 3]
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (t @ n) / (rays @ n)
    p = rays * depth[:, None] - t
    a, b = p @ R[:, 0], p @ R[:, 1]
    sq = board.square_mm / 1000.0
    i, j = np.floor(a / sq), np.floor(b / sq)
    c, r = board.corners
    on_squares = (i >= -1) & (i < c) & (j >= -1) & (j < r)
    on_board = (a >= -2 * sq) & (a < (c + 1) * sq) & (b >= -2 * sq) & (b < (r + 1) * sq) & (depth > 0)
    val = np.where(on_squares, np.where((i + j) % 2 == 0, black, white), white)
    val = np.where(on_board, val, background)
    s = supersample
    return val.reshape(cam.height, s, cam.width, s).mean(axis=(1, 3)).astype(np.float32)


def _pose(rng: np.random.Generator, board: BoardConfig, distance: tuple[float, float]) -> np.ndarray:
    """A random board pose in the RGB frame, facing the cameras, centred near the optical axis."""
    c, r = board.corners
    centre_b = np.array([(c - 1) / 2, (r - 1) / 2, 0]) * (board.square_mm / 1000.0)
    angles = np.deg2rad([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-15, 15)])
    R = cv2.Rodrigues(angles)[0]
    z = rng.uniform(*distance)
    centre = np.array([rng.uniform(-0.15, 0.15) * z, rng.uniform(-0.1, 0.1) * z, z])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre - R @ centre_b
    return T


def _all_corners_inside(cam: PinholeCamera, T: np.ndarray, board: BoardConfig, margin: float) -> bool:
    pts = transform_points(T, board.object_points().astype(np.float64))
    if np.any(pts[:, 2] <= 0.05):
        return False
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.D)
    uv = uv.reshape(-1, 2)
    return bool(np.all((uv >= margin) & (uv < np.array(cam.size) - margin)))


def render_calibration_set(rig: Rig, out: str | Path, views: int = 12, walls: tuple[float, ...] = (0.8, 1.3),
                           wall_tilts_deg: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.0, 0.0)),
                           board: BoardConfig = BoardConfig(), seed: int = 0, cfg: SimConfig = SimConfig()) -> None:
    """Write a calibration folder for ``rig`` (layout in the module docstring).

    Args:
        rig: the true device.
        out: the folder.
        views: checkerboard poses seen by both cameras.
        walls: distances of the walls along the IR axis, metres; the first is the reference wall.
        wall_tilts_deg: per wall, rotations about the IR camera's x and y axes, degrees (walls beyond
            the list: none).
        board: the printed board.
        seed: poses and noise.
        cfg: sensor noise and blur.
    """
    out = Path(out)
    (out / "stereo").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    margin = 0.03 * rig.rgb.width
    T_ir_from_rgb = rig.T_ir_from_rgb
    k = 0
    while k < views:
        T = _pose(rng, board, (0.45, 1.0))
        T_ir = T_ir_from_rgb @ T
        if not (_all_corners_inside(rig.rgb, T, board, margin) and _all_corners_inside(rig.ir, T_ir, board, margin)):
            continue
        rgb = render_board(rig.rgb, T, board, 0.85, 0.08, 0.45)
        ir = render_board(rig.ir, T_ir, board, 0.6, 0.12, 0.3)  # no IR filter: the print seen in near IR
        rgb = camera_noise(rgb, cfg, rng)
        ir = camera_noise(ir, cfg, rng)
        write_image(out / "stereo" / f"rgb_{k:02d}.png", np.repeat(rgb[..., None], 3, -1))
        write_image(out / "stereo" / f"ir_{k:02d}.png", ir)
        k += 1
    tilts = list(wall_tilts_deg) + [(0.0, 0.0)] * max(0, len(walls) - len(wall_tilts_deg))  # untilted by default
    for w, (z, tilt) in enumerate(zip(walls, tilts)):
        n = cv2.Rodrigues(np.deg2rad([tilt[0], tilt[1], 0.0]))[0] @ np.array([0.0, 0.0, 1.0])
        wall_rig = replace(rig, reference_distance_m=float(z), reference_normal=n)
        # The board flat on the wall, its centre on the IR axis.
        a1 = np.cross([0.0, 1.0, 0.0], n)
        a1 /= np.linalg.norm(a1)
        a2 = np.cross(n, a1)
        c, r = board.corners
        T = np.eye(4)
        T[:3, :3] = np.column_stack([a1, a2, n])
        T[:3, 3] = np.array([0, 0, z]) - T[:3, :3] @ (np.array([(c - 1) / 2, (r - 1) / 2, 0]) * (board.square_mm / 1000.0))
        folder = out / "walls" / f"wall_{w}"
        folder.mkdir(parents=True, exist_ok=True)
        write_image(folder / "board.png", camera_noise(render_board(rig.ir, T, board, 0.6, 0.12, 0.55), cfg, rng))
        write_image(folder / "speckle.png", render_reference(wall_rig, cfg))
