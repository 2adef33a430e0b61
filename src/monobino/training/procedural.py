"""Procedural stereo pairs that teach matching: textured layers at their own slanted disparities.

A background plane and 5–15 shapes (polygons and ellipses), each a plane in disparity
``d(x, y) = a + b x + c y`` with its own texture (fractal noise, stripes, checks, blobs, or nearly
plain). Layers are painted far to near in both views, so occlusions agree in the two images and the
ground truth (the disparity of the nearest layer in the left view) is exact. The left view is the
RGB camera; the right view is a filterless IR camera: it sees the same albedo through another
spectral response (a random channel mix and its own gain, gamma, blur and noise), and for M pairs
the projector's speckles as well (:func:`monobino.simulate.modified_right.modify_right`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from monobino.errors import MonobinoError
from monobino.simulate.modified_right import modified_pair
from monobino.training.pair import TrainingPair


@dataclass(frozen=True)
class ProceduralConfig:
    """How procedural pairs are drawn."""

    size: tuple[int, int] = (224, 352)
    """(height, width) of a pair, pixels (at least the training crop)."""
    layers: tuple[int, int] = (5, 15)
    """Range of the number of shapes in front of the background."""
    max_disparity: tuple[float, ...] = (32.0, 64.0, 96.0, 128.0)
    """A pair's largest disparity is drawn from these, pixels (large ones are what real pairs lack
    most in a CPU-sized training set)."""
    max_slant: float = 0.15
    """Largest disparity gradient of a layer, pixels per pixel."""
    plain_probability: float = 0.15
    """Probability that a layer is nearly plain (weak texture, as white walls)."""
    thin_probability: float = 0.15
    """Probability that a shape is a thin bar (poles, table legs, cables)."""
    photo_probability: float = 0.5
    """Probability that a textured layer shows a photograph (:func:`load_photos`) rather than a
    synthetic pattern: natural image statistics, as the real pairs have."""
    photos: str | None = None
    """Folder of photographs for those layers (PNG / JPEG / BMP / TIFF, read as images only);
    None: the sample photographs matplotlib ships (two)."""


PHOTO_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
MIN_PHOTO_SIDE = 64
"""Smaller images (icons, test patterns) are not used as textures, pixels."""


@lru_cache(maxsize=4)
def load_photos(folder: str | None = None) -> tuple[np.ndarray, ...]:
    """The photographs procedural layers are textured with, (H, W, 3) uint8 BGR each.

    Args:
        folder: a folder of images (its files ending in :data:`PHOTO_SUFFIXES`, at least
            :data:`MIN_PHOTO_SIDE` a side; grey ones are kept as grey); None: matplotlib's sample photographs.

    Raises:
        MonobinoError: the folder is missing or holds no readable image of that size.
    """
    if folder is None:
        from matplotlib import cbook

        paths = [Path(cbook.get_sample_data(n, asfileobj=False)) for n in ("grace_hopper.jpg", "Minduka_Present_Blue_Pack.png")]
    else:
        if not Path(folder).is_dir():
            raise MonobinoError(f"--photos: {folder} is not a folder")
        paths = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in PHOTO_SUFFIXES)
    photos = []
    for path in paths:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is not None and min(img.shape[:2]) >= MIN_PHOTO_SIDE:
            photos.append(img)
    if not photos:
        raise MonobinoError(f"--photos: {folder} holds no readable image of at least {MIN_PHOTO_SIDE} px a side")
    return tuple(photos)


def _photo_texture(rng: np.random.Generator, h: int, w: int, photos: tuple[np.ndarray, ...]) -> np.ndarray:
    """(h, w, 3) float32 albedo in [0, 1]: a photograph near its own scale, rotated and shifted at
    random (mirrored beyond its border), its colours remixed, its contrast changed."""
    img = photos[int(rng.integers(len(photos)))]
    ph, pw = img.shape[:2]
    scale = float(np.exp(rng.uniform(np.log(0.3), np.log(1.5))))  # image pixels per photo pixel: its own detail
    rot = cv2.getRotationMatrix2D((pw / 2, ph / 2), rng.uniform(-30, 30), scale)
    rot[:, 2] += (w / 2 - pw / 2, h / 2 - ph / 2) + rng.uniform(-0.5, 0.5, 2) * (pw * scale, ph * scale)
    if rng.random() < 0.5:
        rot[0] = -rot[0]
        rot[0, 2] += w
    t = cv2.warpAffine(img, rot, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT_101)
    t = t.astype(np.float32) / 255.0
    mix = rng.dirichlet(np.ones(3), 3).astype(np.float32) if rng.random() < 0.5 else np.eye(3, dtype=np.float32)[rng.permutation(3)]
    t = t @ mix.T
    mean = t.mean((0, 1), keepdims=True)
    return np.clip(mean + rng.uniform(0.5, 1.5) * (t - mean) + rng.uniform(-0.15, 0.15), 0, 1).astype(np.float32)


def _fractal(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    out = np.zeros((h, w), np.float32)
    # A shallow fall-off keeps fine detail, as photographs have; the coarsest scale varies.
    amp, total, falloff = 1.0, 0.0, rng.uniform(0.6, 0.95)
    cell = max(h, w) / rng.uniform(2, 12)
    while cell >= 1.0:
        gh, gw = max(2, int(h / cell) + 2), max(2, int(w / cell) + 2)
        out += amp * cv2.resize(rng.standard_normal((gh, gw)).astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= falloff
        cell /= 2
    return out / total


def _texture(rng: np.random.Generator, h: int, w: int, plain: bool, config: ProceduralConfig) -> np.ndarray:
    """(h, w, 3) float32 albedo in [0, 1]."""
    base = rng.uniform(0.1, 0.9, 3).astype(np.float32)
    if plain:
        return np.clip(base + 0.01 * _fractal(rng, h, w)[..., None], 0, 1)
    if config.photo_probability > 0 and rng.random() < config.photo_probability:
        return _photo_texture(rng, h, w, load_photos(config.photos))
    kind = rng.integers(4)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    if kind == 0:
        t = _fractal(rng, h, w)
    elif kind == 1:  # stripes with a wobble
        f, a = rng.uniform(0.03, 0.4), rng.uniform(0, np.pi)
        t = np.sin(f * (np.cos(a) * xx + np.sin(a) * yy) + 2 * _fractal(rng, h, w))
    elif kind == 2:  # checks
        s = rng.uniform(3, 24)
        t = np.sign(np.sin(np.pi * xx / s) * np.sin(np.pi * yy / s)) + 0.3 * _fractal(rng, h, w)
    else:  # blobs
        t = np.tanh(4 * _fractal(rng, h, w))
    t = (t - t.min()) / max(float(t.max() - t.min()), 1e-6)
    other = rng.uniform(0.0, 1.0, 3).astype(np.float32)
    contrast = rng.uniform(0.2, 1.0)
    return np.clip(base + contrast * (t[..., None] - 0.5) * (other - base + 0.5), 0, 1).astype(np.float32)


def _mask(rng: np.random.Generator, h: int, w: int, thin: bool, x_max: float) -> np.ndarray:
    m = np.zeros((h, w), np.uint8)
    cx, cy = rng.uniform(0, x_max), rng.uniform(0, h)
    r = rng.uniform(0.05, 0.35) * min(h, w)
    if thin:
        a = rng.uniform(0, np.pi)
        length, width = rng.uniform(0.3, 1.0) * max(h, w), rng.uniform(1.5, 6)
        box = cv2.boxPoints(((cx, cy), (length, width), np.rad2deg(a)))
        cv2.fillPoly(m, [np.round(box).astype(np.int32)], 1)
    elif rng.random() < 0.5:
        cv2.ellipse(m, (int(cx), int(cy)), (int(r), int(r * rng.uniform(0.3, 1))), rng.uniform(0, 180), 0, 360, 1, -1)
    else:
        n = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = r * rng.uniform(0.4, 1.0, n)
        pts = np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], -1)
        cv2.fillPoly(m, [np.round(pts).astype(np.int32)], 1)
    return m.astype(np.float32)


def render_layers(rng: np.random.Generator, config: ProceduralConfig = ProceduralConfig()
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The geometry of a procedural pair: the same albedo seen by both views.

    Returns:
        left, right: (H, W, 3) float32 albedo in [0, 1]; disparity: (H, W) float32 GT of the left
        view, pixels, > 0 everywhere.
    """
    h, w = config.size
    d_max = float(rng.choice(config.max_disparity)) * rng.uniform(0.5, 1.0)
    n = int(rng.integers(config.layers[0], config.layers[1] + 1))
    # Far to near: each layer's disparity level is drawn, then the layers are painted in that order.
    levels = np.sort(rng.uniform(0.02, 1.0, n + 1) * d_max)
    levels[0] = rng.uniform(0.0, 0.3) * d_max
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    # Textures live on the left grid, wider by a margin: the right view samples them at x + d.
    margin = int(np.ceil(d_max + config.max_slant * (w + h))) + 8
    left = np.zeros((h, w, 3), np.float32)
    right = np.zeros((h, w, 3), np.float32)
    gt = np.zeros((h, w), np.float32)
    for i, level in enumerate(levels):
        sx, sy = rng.uniform(-config.max_slant, config.max_slant, 2) * (0.3 if i == 0 else 1.0)
        level = max(float(level), abs(sx) * w / 2 + abs(sy) * h / 2 + 0.5)  # d > 0 over the whole image
        tex = _texture(rng, h, w + margin, rng.random() < config.plain_probability, config)
        if i == 0:
            mask = np.ones((h, w + margin), np.float32)
        else:
            mask = _mask(rng, h, w + margin, rng.random() < config.thin_probability, w + level)
        # d(x, y) = level + sx (x - w/2) + sy (y - h/2) on the left grid. The right pixel x_r sees the
        # left point x_l with x_l - d(x_l) = x_r, up to d_max columns right of the left image.
        d_left = level + sx * (xx - w / 2) + sy * (yy - h / 2)
        x_l = (xx + level - sx * w / 2 + sy * (yy - h / 2)) / (1 - sx)
        for view, mx, disp in ((left, xx, d_left), (right, x_l.astype(np.float32), None)):
            on = cv2.remap(mask, mx, yy, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0) > 0.5
            t = cv2.remap(tex, mx, yy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
            view[on] = t[on]
            if disp is not None:
                gt[on] = disp[on]
    return left, right, gt


def procedural_pair(seed: int, config: ProceduralConfig = ProceduralConfig()) -> TrainingPair:
    """One procedural training pair, deterministic per seed.

    ``rights`` holds ``"passive"`` and ``"speckled"`` (H, W) IR images; ``msl_hints["speckled"]`` is
    the GT degraded like structured-light output, ``msl_hints["passive"]`` is empty.
    """
    rng = np.random.default_rng(seed)
    left, right, gt = render_layers(rng, config)
    h, w = gt.shape
    # The left view: an RGB camera. The right view: the same albedo through an IR response.
    mix = rng.dirichlet(np.ones(3)).astype(np.float32)
    ir_albedo = np.clip(right @ mix * rng.uniform(0.6, 1.3) + rng.uniform(-0.1, 0.1), 0, 1)
    passive = (ir_albedo ** rng.uniform(0.7, 1.4)).astype(np.float32)
    blur = rng.uniform(0.0, 1.0)
    if blur > 0.3:
        passive = cv2.GaussianBlur(passive, (0, 0), blur)
        left = cv2.GaussianBlur(left, (0, 0), rng.uniform(0.3, 1.0))
    dots_seed = int(rng.integers(1 << 31))
    speckled, hints = modified_pair(passive, gt, dots_seed, hint_seed=int(rng.integers(1 << 31)))
    none = np.full((h, w), np.nan, np.float32)
    return TrainingPair(left.astype(np.float32), {"passive": passive, "speckled": speckled}, gt,
                        {"passive": none, "speckled": hints})


class ProceduralSource:
    """An endless, seeded stream of procedural pairs (``--data procedural``)."""

    def __init__(self, seed: int, config: ProceduralConfig = ProceduralConfig()):
        self.seed, self.config = seed, config

    def sample(self, rng: np.random.Generator) -> TrainingPair:
        return procedural_pair(self.seed + int(rng.integers(1 << 30)), self.config)
