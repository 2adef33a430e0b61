"""Sequence mode: N frames of one static scene under a moving speckle pattern, seen by both
cameras, for space-time stereo ground truth (the paper's way to build a real test set)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from monobino.errors import MonobinoError
from monobino.atomic import atomic_output_dir
from monobino.io.capture import Capture, read_capture, write_capture
from monobino.io.images import read_image, rgb_to_grey, write_image
from monobino.simulate.pattern import DotPattern, make_pattern
from monobino.simulate.config import SimConfig
from monobino.simulate.render import scene_views, simulate_capture
from monobino.simulate.sensor import camera_noise
from monobino.simulate.speckles import dot_hits, splat_dots
from monobino.simulate.scene import random_scene

SEQUENCE_DIR = "sequence"
"""Sub-folder of a capture with the frames ``left_NNNN.png`` (RGB camera, grey) and ``right_NNNN.png`` (IR)."""


@dataclass(eq=False)
class Sequence:
    """``left`` and ``right``: (N, H, W) float32 in [0, 1], the RGB (grey) and IR views of a static
    scene, each frame under a differently placed pattern; ``capture``: the ordinary capture of the
    scene (with its exact GT when simulated)."""

    left: np.ndarray
    right: np.ndarray
    capture: Capture


def moved_pattern(pattern: DotPattern, rng: np.random.Generator, max_shift: float, max_angle_rad: float) -> DotPattern:
    """The pattern turned about the projector axis and shifted (normalised coordinates): a moved DOE."""
    a = rng.uniform(-max_angle_rad, max_angle_rad)
    c, s = np.cos(a), np.sin(a)
    xy = pattern.xy @ np.array([[c, s], [-s, c]]) + rng.uniform(-max_shift, max_shift, size=2)
    return DotPattern(xy, pattern.gain)


def simulate_sequence(rig, seed: int, n_frames: int, cfg: SimConfig = SimConfig(), progress: bool = False) -> Sequence:
    """Render ``n_frames`` of the random room ``seed`` with the pattern moved between frames.

    Both cameras see the speckles (as a space-time rig with IR-sensitive cameras does); the
    scene, the cameras and the exposure stay fixed.
    """
    if n_frames < 1:
        raise MonobinoError(f"--sequence-frames: must be >= 1, got {n_frames}")
    scene = random_scene(seed, cfg.scene)
    v = scene_views(scene, rig, cfg)
    capture = simulate_capture(rig, seed, cfg, scene=scene, views=v)
    base = make_pattern(rig, cfg.pattern_seed)
    rng = np.random.default_rng(seed + 7_000_001)
    grey = rgb_to_grey(v.rgb_linear)
    depth_rgb = np.nan_to_num(v.depth_rgb, nan=np.inf)
    depth_ir = np.nan_to_num(v.depth_ir, nan=np.inf)
    shift = 2 * rig.projector.field_scale * rig.ir.width / 2 / rig.ir.fx / rig.projector.tiles[0] / 2
    left, right = [], []
    for _ in tqdm(range(n_frames), desc="frames", unit="frame", disable=not progress):
        hits = dot_hits(scene, rig, moved_pattern(base, rng, shift, np.deg2rad(2.0)))
        left.append(camera_noise(grey * cfg.ir_ambient + cfg.dot_gain * splat_dots(rig, hits, depth_rgb, "rgb"), cfg, rng))
        dots = splat_dots(rig, hits, depth_ir, "ir")
        right.append(camera_noise(np.clip(v.ambient_ir + cfg.dot_gain * dots, 0, None) ** cfg.ir_gamma, cfg, rng))
    return Sequence(np.stack(left), np.stack(right), capture)


def write_sequence(seq: Sequence, folder: str | Path) -> None:
    """The capture folder plus ``sequence/left_NNNN.png`` and ``right_NNNN.png``, written atomically."""
    folder = Path(folder)
    write_capture(seq.capture, folder)
    with atomic_output_dir(folder / SEQUENCE_DIR, "sequence") as tmp:
        for i, (l, r) in enumerate(zip(seq.left, seq.right)):
            write_image(tmp / f"left_{i:04d}.png", l)
            write_image(tmp / f"right_{i:04d}.png", r)


def read_sequence(folder: str | Path, n_frames: int | None = None) -> Sequence:
    """Read a capture folder with a ``sequence/`` sub-folder (the first ``n_frames`` frames, default all).

    Raises:
        MonobinoError: no sequence, fewer frames than asked, a left frame without its right one, or
            frames of another size than the rig's.
    """
    folder = Path(folder)
    capture = read_capture(folder)
    lefts = sorted((folder / SEQUENCE_DIR).glob("left_*.png"))
    if not lefts:
        raise MonobinoError(f"{folder / SEQUENCE_DIR}: no frames (left_NNNN.png, right_NNNN.png)")
    if n_frames is not None:
        if n_frames > len(lefts):
            raise MonobinoError(f"--frames: {n_frames} asked, {folder / SEQUENCE_DIR} has {len(lefts)}")
        lefts = lefts[:n_frames]
    left, right = [], []
    for lp in lefts:
        rp = lp.with_name("right_" + lp.name[5:])
        for p, out, cam in ((lp, left, "RGB"), (rp, right, "IR")):
            size = capture.rig.rgb.size if cam == "RGB" else capture.rig.ir.size
            out.append(read_image(p, grey=True, size=size, size_of=f"the {cam} camera's image_size in rig.yaml"))
    return Sequence(np.stack(left), np.stack(right), capture)
