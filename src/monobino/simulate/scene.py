"""Indoor scenes: planar pieces (walls, boxes, panels), spheres and cylinders with procedural materials.

Everything is expressed in the RGB camera frame (x right, y down, z forward, metres).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal
from functools import lru_cache

import cv2
import numpy as np

from monobino.io.images import BT601_WEIGHTS

_NO_HIT = np.inf


@dataclass(eq=False)
class Material:
    """A procedural albedo: ``kind`` picks the texture; colours in [0, 1]."""

    kind: str
    base_rgb: np.ndarray
    ir_base: float
    freqs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    phases: np.ndarray = field(default_factory=lambda: np.zeros(0))
    blobs: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    texture_m: float = 1.0
    """``photo``: side of one tile of the photograph on the surface, metres."""

    def albedo(self, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Albedo at surface coordinates ``uv`` ((N, 2) metres) → rgb (N, 3), ir (N,)."""
        a, b = uv[:, 0], uv[:, 1]
        if self.kind == "plain":
            # Weak texture: a barely visible, very low-frequency shading variation.
            mod = 1.0 + 0.015 * np.sin(2 * np.pi * 0.7 * a + self.phases[0]) * np.cos(2 * np.pi * 0.5 * b)
            rgb = self.base_rgb[None, :] * mod[:, None]
        elif self.kind == "photo":
            rgb = _sample_photo(a / self.texture_m + self.phases[0], b / self.texture_m) * self.base_rgb[None, :]
        elif self.kind == "poster":
            rgb = np.repeat(self.base_rgb[None, :], len(a), axis=0)
            for ca, cb, r, cr, cg, cbl in self.blobs:
                inside = (a - ca) ** 2 + (b - cb) ** 2 < r * r
                rgb[inside] = (cr, cg, cbl)
        else:
            s = np.zeros_like(a)
            for (fa, fb), ph in zip(self.freqs, self.phases):
                if self.kind == "wood":
                    s += np.sin(2 * np.pi * (fa * a + 0.15 * np.sin(2 * np.pi * fb * b)) + ph)
                elif self.kind == "fabric":
                    s += np.sign(np.sin(2 * np.pi * fa * a + ph)) * np.sign(np.sin(2 * np.pi * fb * b + ph))
                else:
                    s += np.sin(2 * np.pi * (fa * a + fb * b) + ph)
            s /= max(1, len(self.phases))
            mod = 0.65 + 0.35 * np.tanh(2.0 * s)
            rgb = self.base_rgb[None, :] * mod[:, None]
        lum = rgb @ BT601_WEIGHTS
        base_lum = float(self.base_rgb @ BT601_WEIGHTS) + 1e-6
        # NIR reflectance follows the texture but with its own level (photometric asymmetry).
        ir = np.clip(self.ir_base * (0.4 + 0.6 * lum / base_lum), 0, 1)
        return np.clip(rgb, 0, 1), ir


@lru_cache(maxsize=1)
def photograph() -> np.ndarray:
    """A real photograph as an albedo, (H, W, 3) float32 in [0, 1], linear: the portrait that
    matplotlib ships as sample data (a dependency), else fractal noise where it is absent."""
    try:
        from matplotlib import cbook

        img = cv2.imread(str(cbook.get_sample_data("grace_hopper.jpg", asfileobj=False)), cv2.IMREAD_COLOR)
    except (ImportError, OSError, ValueError):
        img = None
    if img is None:
        rng = np.random.default_rng(0)
        img = sum(cv2.resize(rng.random((s, s, 3)).astype(np.float32), (512, 512)) / (i + 1)
                  for i, s in enumerate((8, 32, 128, 512)))
        img = np.clip(img / img.max() * 255, 0, 255).astype(np.uint8)
    return ((img[..., ::-1].astype(np.float32) / 255.0) ** 2.2).astype(np.float32)


def _sample_photo(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The photograph tiled over the plane, bilinear, at tile coordinates (a, b) → (N, 3)."""
    img = photograph()
    h, w = img.shape[:2]
    x = np.mod(a, 1.0) * w
    y = np.mod(b, 1.0) * h
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    x0, y0 = x0 % w, y0 % h
    return ((img[y0, x0] * (1 - fx) + img[y0, x1] * fx) * (1 - fy) + (img[y1, x0] * (1 - fx) + img[y1, x1] * fx) * fy)


@dataclass(eq=False)
class Rect:
    """A planar rectangle (``disc=False``) or disc centred at ``centre`` spanned by unit axes e1, e2."""

    centre: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    h1: float
    h2: float
    material: Material
    disc: bool = False

    def intersect(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = np.cross(self.e1, self.e2)
        denom = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the plane: no hit
            t = ((self.centre - o) @ n) / denom
            p = o + t[:, None] * d
            rel = p - self.centre
            a, b = rel @ self.e1, rel @ self.e2
        if self.disc:
            inside = a * a + b * b <= self.h1 * self.h1
        else:
            inside = (np.abs(a) <= self.h1) & (np.abs(b) <= self.h2)
        t = np.where(inside & (t > 1e-6) & np.isfinite(t), t, _NO_HIT)
        normal = np.broadcast_to(n, p.shape)
        return t, normal, np.stack([a, b], -1)


@dataclass(eq=False)
class Sphere:
    centre: np.ndarray
    radius: float
    material: Material

    def intersect(self, o, d):
        oc = o - self.centre
        bq = np.einsum("ij,ij->i", oc, d)
        c = np.einsum("ij,ij->i", oc, oc) - self.radius**2
        aq = np.einsum("ij,ij->i", d, d)
        disc = bq * bq - aq * c
        sq = np.sqrt(np.maximum(disc, 0))
        t0 = (-bq - sq) / aq
        t1 = (-bq + sq) / aq
        t = np.where(t0 > 1e-6, t0, t1)
        t = np.where((disc >= 0) & (t > 1e-6), t, _NO_HIT)
        p = o + np.where(np.isfinite(t), t, 0)[:, None] * d
        normal = (p - self.centre) / self.radius
        uv = np.stack([self.radius * np.arctan2(normal[:, 0], -normal[:, 2]), self.radius * np.arcsin(np.clip(normal[:, 1], -1, 1))], -1)
        return t, normal, uv


@dataclass(eq=False)
class Cylinder:
    """Vertical (axis along y) cylinder side between y_top < y_bottom (y points down)."""

    x: float
    z: float
    radius: float
    y_top: float
    y_bottom: float
    material: Material

    def intersect(self, o, d):
        ox, oz = o[:, 0] - self.x, o[:, 2] - self.z
        aq = d[:, 0] ** 2 + d[:, 2] ** 2
        bq = ox * d[:, 0] + oz * d[:, 2]
        c = ox * ox + oz * oz - self.radius**2
        disc = bq * bq - aq * c
        sq = np.sqrt(np.maximum(disc, 0))
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (-bq - sq) / aq
            t1 = (-bq + sq) / aq
        best = np.full(len(o), _NO_HIT)
        for t in (t1, t0):
            y = o[:, 1] + t * d[:, 1]
            ok = (disc >= 0) & (t > 1e-6) & (y >= self.y_top) & (y <= self.y_bottom) & np.isfinite(t)
            best = np.where(ok & (t < best), t, best)
        p = o + np.where(np.isfinite(best), best, 0)[:, None] * d
        normal = np.stack([(p[:, 0] - self.x) / self.radius, np.zeros(len(o)), (p[:, 2] - self.z) / self.radius], -1)
        uv = np.stack([self.radius * np.arctan2(normal[:, 0], -normal[:, 2]), p[:, 1]], -1)
        return best, normal, uv


@dataclass(eq=False)
class Scene:
    """A list of surfaces and a room light (RGB frame)."""

    surfaces: list
    light_position: np.ndarray = field(default_factory=lambda: np.array([0.3, -1.0, 0.5]))
    ambient: float = 0.35

    def intersect(self, o: np.ndarray, d: np.ndarray, chunk: int = 1 << 18):
        """First hit of rays ``o + t d``.

        Args:
            o: (N, 3) or (3,) origins; d: (N, 3) directions (any length), RGB frame.

        Returns:
            t: (N,) ray parameter, inf = no hit; normal: (N, 3) unit, facing the ray;
            rgb albedo (N, 3); ir albedo (N,).
        """
        d = np.asarray(d, np.float64)
        o = np.broadcast_to(np.asarray(o, np.float64), d.shape)
        n = len(d)
        t_all = np.full(n, _NO_HIT)
        normal_all = np.zeros((n, 3))
        rgb_all = np.zeros((n, 3))
        ir_all = np.zeros(n)
        for s in range(0, n, chunk):
            sl = slice(s, s + chunk)
            oo, dd = o[sl], d[sl]
            best = np.full(len(dd), _NO_HIT)
            who = np.full(len(dd), -1)
            hits = []
            for i, surf in enumerate(self.surfaces):
                t, nrm, uv = surf.intersect(oo, dd)
                closer = t < best
                best = np.where(closer, t, best)
                who = np.where(closer, i, who)
                hits.append((nrm, uv))
            t_all[sl] = best
            for i, surf in enumerate(self.surfaces):
                m = who == i
                if not m.any():
                    continue
                nrm, uv = hits[i]
                nrm = np.asarray(nrm)[m]
                nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
                flip = np.einsum("ij,ij->i", nrm, dd[m]) > 0
                nrm[flip] *= -1
                idx = np.flatnonzero(m) + s
                normal_all[idx] = nrm
                rgb, ir = surf.material.albedo(uv[m])
                rgb_all[idx] = rgb
                ir_all[idx] = ir
        return t_all, normal_all, rgb_all, ir_all


@dataclass(frozen=True)
class SceneConfig:
    """How random indoor scenes are drawn."""

    textured_fraction: float = 0.4
    """Probability that a surface gets a textured material (poster, wood, fabric, noise) rather than a plain one."""
    n_objects: tuple[int, int] = (3, 7)
    """Range (inclusive) of the number of objects in the room."""
    room_depth_m: tuple[float, float] = (2.0, 3.6)
    """Range of the distance of the back wall."""
    room_half_width_m: tuple[float, float] = (1.2, 2.2)
    """Range of the distance of the side walls from the camera axis."""
    camera_height_m: tuple[float, float] = (0.9, 1.4)
    """Range of the camera's height above the floor."""
    ceiling_above_m: tuple[float, float] = (1.0, 1.5)
    """Range of the ceiling's height above the camera."""
    object_depth_m: tuple[float, float] = (0.6, 2.2)
    """Range of object distances."""
    layout: Literal["room", "tabletop"] = "room"
    """room: a room with a few large objects; tabletop: a table 0.5–1.5 m away crowded with small
    objects (cups, bottles, boxes, balls), plants (thin stems and leaves) and a chair's legs and
    slats in front of a wall: many depth edges at short range (:func:`tabletop_scene`)."""


_PLAIN_COLOURS = np.array([[0.92, 0.92, 0.9], [0.85, 0.83, 0.78], [0.75, 0.78, 0.8], [0.6, 0.55, 0.5], [0.88, 0.86, 0.8]])


def _material(rng: np.random.Generator, textured: bool) -> Material:
    if not textured:
        base = _PLAIN_COLOURS[rng.integers(len(_PLAIN_COLOURS))] * rng.uniform(0.9, 1.05)
        return Material("plain", np.clip(base, 0, 1), float(rng.uniform(0.6, 0.95)), phases=rng.uniform(0, 6.28, 1))
    kind = rng.choice(["poster", "wood", "fabric", "noise"])
    base = rng.uniform(0.25, 0.9, 3)
    if kind == "wood":
        base = np.array([0.6, 0.42, 0.25]) * rng.uniform(0.8, 1.2)
    k = 6
    freqs = rng.uniform(4, 40, (k, 2)) * rng.choice([-1, 1], (k, 2))
    if kind == "fabric":
        freqs = np.abs(freqs) + 20
    blobs = np.zeros((0, 6))
    if kind == "poster":
        m = 40
        blobs = np.column_stack([rng.uniform(-1, 1, m), rng.uniform(-1, 1, m), rng.uniform(0.02, 0.15, m), rng.uniform(0.05, 0.95, (m, 3))])
    return Material(str(kind), np.clip(base, 0, 1), float(rng.uniform(0.4, 0.9)), freqs, rng.uniform(0, 6.28, k), blobs)


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _box(centre, half, yaw, mat) -> list[Rect]:
    R = _rot_y(yaw)
    ex, ey, ez = R[:, 0], R[:, 1], R[:, 2]
    hx, hy, hz = half
    c = np.asarray(centre, float)
    return [
        Rect(c + ez * hz, ex, ey, hx, hy, mat), Rect(c - ez * hz, ex, ey, hx, hy, mat),
        Rect(c + ex * hx, ez, ey, hz, hy, mat), Rect(c - ex * hx, ez, ey, hz, hy, mat),
        Rect(c + ey * hy, ex, ez, hx, hz, mat), Rect(c - ey * hy, ex, ez, hx, hz, mat),
    ]


def random_scene(seed: int, config: SceneConfig = SceneConfig()) -> Scene:
    """A random room with boxes, spheres, cylinders and slanted panels, reproducible from ``seed``
    (or a table top, :attr:`SceneConfig.layout`)."""
    if config.layout == "tabletop":
        return tabletop_scene(seed, config)
    rng = np.random.default_rng(seed)

    def mat():
        return _material(rng, rng.random() < config.textured_fraction)

    depth = rng.uniform(*config.room_depth_m)
    hw = rng.uniform(*config.room_half_width_m)
    floor = rng.uniform(*config.camera_height_m)
    ceil = -rng.uniform(*config.ceiling_above_m)
    cz = depth / 2 - 0.25
    hz = depth / 2 + 0.25
    X, Y, Z = np.eye(3)
    surfaces: list = [
        Rect(np.array([0, (floor + ceil) / 2, depth]), X, Y, hw, (floor - ceil) / 2, mat()),  # back wall
        Rect(np.array([-hw, (floor + ceil) / 2, cz]), Z, Y, hz, (floor - ceil) / 2, mat()),  # left wall
        Rect(np.array([hw, (floor + ceil) / 2, cz]), Z, Y, hz, (floor - ceil) / 2, mat()),  # right wall
        Rect(np.array([0, floor, cz]), X, Z, hw, hz, mat()),  # floor
        Rect(np.array([0, ceil, cz]), X, Z, hw, hz, mat()),  # ceiling
    ]
    zmax = min(config.object_depth_m[1], depth - 0.3)
    for _ in range(rng.integers(config.n_objects[0], config.n_objects[1] + 1)):
        z = rng.uniform(config.object_depth_m[0], zmax)
        x = rng.uniform(-0.55, 0.55) * z
        kind = rng.choice(["box", "box", "sphere", "cylinder", "panel"])
        if kind == "box":
            half = rng.uniform([0.1, 0.1, 0.1], [0.4, 0.5, 0.35])
            surfaces += _box([x, floor - half[1], z], half, rng.uniform(-0.8, 0.8), mat())
        elif kind == "sphere":
            r = rng.uniform(0.08, 0.3)
            surfaces.append(Sphere(np.array([x, rng.uniform(ceil + 0.6, floor - r), z]), r, mat()))
        elif kind == "cylinder":
            r = rng.uniform(0.06, 0.25)
            top = floor - rng.uniform(0.3, 1.2)
            m = mat()
            surfaces.append(Cylinder(x, z, r, top, floor, m))
            surfaces.append(Rect(np.array([x, top, z]), X, Z, r, r, m, disc=True))
        else:
            n = np.array([rng.uniform(-0.7, 0.7), rng.uniform(-0.4, 0.4), -1.0])
            n /= np.linalg.norm(n)
            e1 = np.cross(Y, n)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(n, e1)
            centre = np.array([x, rng.uniform(ceil + 0.5, floor - 0.4), z])
            surfaces.append(Rect(centre, e1, e2, rng.uniform(0.15, 0.5), rng.uniform(0.15, 0.4), mat()))
    light = np.array([rng.uniform(-0.5, 0.5), ceil + 0.05, rng.uniform(0.3, depth / 2)])
    return Scene(surfaces, light, ambient=float(rng.uniform(0.3, 0.45)))


def tabletop_scene(seed: int, config: SceneConfig = SceneConfig()) -> Scene:
    """A table 0.5–1.5 m in front of the camera, crowded with small objects, a plant and a chair,
    before a wall, reproducible from ``seed``: depth edges everywhere at short range.

    Only ``textured_fraction`` of ``config`` is used."""
    rng = np.random.default_rng(seed)

    def mat():
        return _material(rng, rng.random() < config.textured_fraction)

    X, Y, Z = np.eye(3)
    wall_z = rng.uniform(1.8, 3.0)
    floor = rng.uniform(0.9, 1.2)  # below the camera
    table_top = rng.uniform(0.12, 0.25)  # the camera looks over the table
    near, far = rng.uniform(0.6, 0.7), rng.uniform(1.3, 1.6)  # structured light reaches 0.5 m
    surfaces: list = [
        Rect(np.array([0, 0, wall_z]), X, Y, 4.0, 3.0, mat()),  # wall
        Rect(np.array([0, floor, wall_z / 2]), X, Z, 4.0, wall_z / 2 + 0.5, mat()),  # floor
    ]
    # The table: a top slab and four legs.
    half_w = rng.uniform(0.5, 0.8)
    surfaces += _box([0, table_top + 0.02, (near + far) / 2], [half_w, 0.02, (far - near) / 2], 0.0, mat())
    leg = mat()
    for lx in (-half_w + 0.04, half_w - 0.04):
        for lz in (near + 0.04, far - 0.04):
            surfaces.append(Cylinder(lx, lz, 0.025, table_top + 0.04, floor, leg))
    for _ in range(rng.integers(10, 19)):
        z = rng.uniform(near + 0.05, far - 0.05)
        x = rng.uniform(-half_w + 0.08, half_w - 0.08)
        kind = rng.choice(["cup", "bottle", "box", "ball"])
        m = mat()
        if kind in ("cup", "bottle"):
            r = rng.uniform(0.03, 0.05) if kind == "cup" else rng.uniform(0.02, 0.04)
            top = table_top - (rng.uniform(0.07, 0.12) if kind == "cup" else rng.uniform(0.18, 0.3))
            surfaces.append(Cylinder(x, z, r, top, table_top, m))
            surfaces.append(Rect(np.array([x, top, z]), X, Z, r, r, m, disc=True))
        elif kind == "box":
            half = rng.uniform([0.03, 0.03, 0.03], [0.12, 0.12, 0.1])
            surfaces += _box([x, table_top - half[1], z], half, rng.uniform(-0.8, 0.8), m)
        else:
            r = rng.uniform(0.03, 0.08)
            surfaces.append(Sphere(np.array([x, table_top - r, z]), r, m))
    # A plant: a pot, thin stems and leaves (small slanted panels).
    px, pz = rng.uniform(-half_w + 0.1, half_w - 0.1), rng.uniform(near + 0.1, far - 0.1)
    pot = mat()
    surfaces.append(Cylinder(px, pz, 0.06, table_top - 0.12, table_top, pot))
    leaf = _material(rng, False)
    for _ in range(rng.integers(5, 9)):
        sx, sz = px + rng.uniform(-0.04, 0.04), pz + rng.uniform(-0.04, 0.04)
        height = rng.uniform(0.15, 0.4)
        surfaces.append(Cylinder(sx, sz, rng.uniform(0.003, 0.006), table_top - 0.12 - height, table_top - 0.12, leaf))
        n = np.array([rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), -1.0])
        n /= np.linalg.norm(n)
        e1 = np.cross(Y, n)
        e1 /= np.linalg.norm(e1)
        surfaces.append(Rect(np.array([sx, table_top - 0.12 - height, sz]), e1, np.cross(n, e1),
                             rng.uniform(0.02, 0.05), rng.uniform(0.01, 0.025), leaf))
    # A chair beside the table: legs, a seat and a back of slats.
    cx = rng.choice([-1.0, 1.0]) * (half_w + rng.uniform(0.25, 0.45))
    cz = rng.uniform(near + 0.2, far)
    seat_y = table_top + 0.25
    chair = mat()
    for lx in (cx - 0.2, cx + 0.2):
        for lz in (cz - 0.2, cz + 0.2):
            surfaces.append(Cylinder(lx, lz, 0.015, seat_y, floor, chair))
    surfaces += _box([cx, seat_y - 0.015, cz], [0.22, 0.015, 0.22], 0.0, chair)
    for sx in np.linspace(cx - 0.18, cx + 0.18, 5):
        surfaces.append(Cylinder(float(sx), cz + 0.2, 0.012, seat_y - 0.45, seat_y, chair))
    light = np.array([rng.uniform(-0.5, 0.5), table_top - 1.5, rng.uniform(0.3, 1.0)])
    return Scene(surfaces, light, ambient=float(rng.uniform(0.3, 0.45)))


def plane_scene(depth_m: float, normal: tuple[float, float, float] = (0.0, 0.0, -1.0),
                textured: bool | str = False, seed: int = 0) -> Scene:
    """One large plane through ``(0, 0, depth_m)`` with the given normal (RGB frame); for tests.

    ``textured``: False (plain paint), True (a random procedural texture) or ``"photo"`` (a real
    photograph, 1 m per tile, as a poster or a print on the wall)."""
    rng = np.random.default_rng(seed)
    n = np.asarray(normal, float)
    n /= np.linalg.norm(n)
    e1 = np.cross([0.0, 1.0, 0.0], n)
    if np.linalg.norm(e1) < 1e-6:
        e1 = np.array([1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    if textured == "photo":
        mat = Material("photo", np.ones(3), float(rng.uniform(0.7, 0.9)), phases=rng.uniform(0, 1, 1))
    else:
        mat = _material(rng, bool(textured))
    plane = Rect(np.array([0, 0, depth_m]), e1, e2, 50.0, 50.0, mat)
    return Scene([plane], np.array([0.0, -0.5, 0.0]), ambient=0.4)
