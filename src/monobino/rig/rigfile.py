"""The rig file (YAML, metres): load with validation, save, and a commented template."""

from __future__ import annotations

import math
import re
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from monobino.atomic import atomic_write_text
from monobino.errors import MonobinoError
from monobino.rig.camera import PinholeCamera
from monobino.rig.rig import Projector, Rig

TEMPLATE = """\
# monobino rig file. Lengths in metres, pixels for intrinsics.
# Left = RGB = reference view; the IR camera (no IR filter) is the right view.
image_size: [1280, 960]            # width, height of both cameras (or an image_size in each camera below)
# Intrinsics: focal lengths and principal point in pixels; dist = OpenCV k1 k2 p1 p2 k3. A camera
# streaming at its own size says so: rgb: {image_size: [1920, 1080], fx: ..., ...}.
rgb: {fx: 1066.7, fy: 1066.7, cx: 639.5, cy: 479.5, dist: [0, 0, 0, 0, 0]}
ir:  {fx: 1066.7, fy: 1066.7, cx: 639.5, cy: 479.5, dist: [0, 0, 0, 0, 0]}
# Maps RGB-frame points into the IR frame: here the IR camera sits 94.14 mm right of the RGB camera.
T_ir_from_rgb: [[1,0,0,-0.09414],[0,1,0,0],[0,0,1,0],[0,0,0,1]]
# Maps IR-frame points into the projector frame: here the projector sits 63 mm left of the IR
# camera (between the two cameras). The sign of the structured-light disparity follows from it.
T_projector_from_ir: [[1,0,0,0.063],[0,1,0,0],[0,0,1,0],[0,0,0,1]]
# Distance of the flat wall on which reference.png was captured, along the IR camera's axis (the
# paper: 0.80 m), and optionally the wall's unit normal in the IR frame when it was not perpendicular
# to that axis (monobino calibrate measures both).
reference_distance_m: 0.80
# reference_normal: [0, 0, 1]
# Optional: the virtual projector the simulator renders (a real device needs none of this).
# projector: {n_dots: 11000, tiles: [3, 3], centre_gain: 1.6, field_scale: 1.15, dot_sigma_px: 1.0, power: 1.0}
"""


MAX_RIG_BYTES = 1 << 20
"""Largest rig file read (a real one is under 2 KB)."""
MAX_IMAGE_SIDE = 16384
"""Largest image width or height a rig may declare, pixels."""
FOCAL_RANGE = (0.1, 50.0)
"""Focal length as a multiple of the image side (fx of the width, fy of the height): 157 to 1.1
degrees of field of view."""
BASELINE_RANGE_M = (0.001, 2.0)
"""Stereo and structured-light baselines, metres."""
REFERENCE_RANGE_M = (0.1, 20.0)
"""Distance of the reference wall, metres."""
MAX_ROTATION_DEG = 30.0
"""Largest rotation between the RGB and IR cameras, and largest angle of the stereo baseline to the
RGB camera's x axis: a rig beyond either is not a left–right stereo pair."""
MAX_PROJECTOR_OFF_AXIS = 0.15
"""Largest hypot(y, z) / |x| of the projector's offset from the IR camera (8.5 degrees)."""
MAX_TANGENTIAL = 0.1
"""Largest |p1|, |p2| of a lens (real lenses: below 0.01)."""


class _RigLoader(yaml.SafeLoader):
    """YAML's safe loader without aliases: a rig (or camera) file never needs one, and a few bytes of nested
    aliases can expand to billions of nodes. Floats as YAML 1.2 writes them, too: PyYAML's YAML 1.1 reads
    ``1e-3``, ``1E5`` and ``6.02E23`` as strings (a float needs a dot and a signed exponent there)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise yaml.composer.ComposerError(None, None, "aliases are not allowed in a rig file", mark)
        return super().compose_node(parent, index)


# YAML 1.2's float without a dot, or with a dot and an unsigned exponent: 1e-3, 1E5, 1.0e12, -.5e3, 2.e1.
# Integers do not match it (no dot, no exponent) and stay integers; .nan and .inf stay YAML 1.1's, which
# the safe constructor turns into floats for _number to refuse.
_RigLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _in_range(value: float, lo: float, hi: float, where: str, unit: str = "") -> float:
    if not lo <= value <= hi:
        raise MonobinoError(f"{where}: {value:g}{unit} is outside the physical range [{lo:g}, {hi:g}]{unit}")
    return value


def _check_lens(cam: PinholeCamera, where: str) -> None:
    """Refuse a distortion model that folds over inside the image (no real lens does): the radial
    mapping r -> r_d must rise until it reaches the image's corners."""
    k = list(cam.dist) + [0.0] * (8 - len(cam.dist))
    k1, k2, p1, p2, k3, k4, k5, k6 = k[:8]
    if max(abs(p1), abs(p2)) > MAX_TANGENTIAL:
        raise MonobinoError(f"{where}: tangential distortion p1, p2 = {p1:g}, {p2:g} (|p| <= {MAX_TANGENTIAL})")
    corners = np.array([[0, 0], [cam.width, 0], [0, cam.height], [cam.width, cam.height]], float)
    r_corner = float(np.max(np.hypot((corners[:, 0] - cam.cx) / cam.fx, (corners[:, 1] - cam.cy) / cam.fy)))
    r = np.linspace(0.0, 4.0 * r_corner, 4001)
    r2 = r * r
    num = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    den = 1 + k4 * r2 + k5 * r2**2 + k6 * r2**3
    rd = r * num / np.where(den > 0, den, np.nan)
    rising = np.isfinite(rd) & (np.diff(rd, prepend=-1.0) > 0)
    first_fold = int(np.argmin(rising)) if not rising.all() else len(r)
    if not np.any(rd[:first_fold] >= r_corner):
        raise MonobinoError(f"{where}: the distortion {[round(x, 6) for x in cam.dist]} folds over before the "
                            "image's corners (not a real lens)")


def _where(source: str, field_name: str) -> str:
    return f"{source}: field '{field_name}'"


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MonobinoError(f"{where}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise MonobinoError(f"{where}: is {v} (must be finite)")
    if positive and v <= 0:
        raise MonobinoError(f"{where}: must be positive, got {v}")
    return v


def _size(value: Any, where: str) -> tuple[int, int]:
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(s, int) and not isinstance(s, bool) and 16 <= s <= MAX_IMAGE_SIDE for s in value)
    ):
        raise MonobinoError(f"{where}: expected [width, height], integers from 16 to {MAX_IMAGE_SIDE}, got {value!r}")
    return int(value[0]), int(value[1])


def _camera(d: Any, size: tuple[int, int] | None, source: str, name: str) -> PinholeCamera:
    if not isinstance(d, dict):
        raise MonobinoError(f"{_where(source, name)}: expected a mapping with fx, fy, cx, cy, dist")
    if "image_size" in d:
        size = _size(d["image_size"], _where(source, name + ".image_size"))
    if size is None:
        raise MonobinoError(f"{_where(source, 'image_size')}: missing (for both cameras, or in {name})")
    vals = {}
    for key in ("fx", "fy", "cx", "cy"):
        if key not in d:
            raise MonobinoError(f"{_where(source, name + '.' + key)}: missing")
        vals[key] = _number(d[key], _where(source, name + "." + key), positive=key in ("fx", "fy"))
    dist = d.get("dist", [0, 0, 0, 0, 0])
    if not isinstance(dist, (list, tuple)) or len(dist) not in (4, 5, 8):
        raise MonobinoError(f"{_where(source, name + '.dist')}: expected 4, 5 or 8 numbers, got {dist!r}")
    dist = [_number(x, _where(source, f"{name}.dist[{i}]")) for i, x in enumerate(dist)]
    dist = (dist + [0.0] * 5)[: max(5, len(dist))]
    w, h = size
    lo, hi = FOCAL_RANGE
    _in_range(vals["fx"], lo * w, hi * w, _where(source, name + ".fx"), " px")
    _in_range(vals["fy"], lo * h, hi * h, _where(source, name + ".fy"), " px")
    if not 0.5 <= vals["fx"] / vals["fy"] <= 2.0:
        raise MonobinoError(f"{_where(source, name + '.fy')}: fx / fy = {vals['fx'] / vals['fy']:.3g} (pixels are "
                            "never that far from square; expected 0.5 to 2)")
    _in_range(vals["cx"], -0.25 * w, 1.25 * w, _where(source, name + ".cx"), " px")
    _in_range(vals["cy"], -0.25 * h, 1.25 * h, _where(source, name + ".cy"), " px")
    cam = PinholeCamera(w, h, vals["fx"], vals["fy"], vals["cx"], vals["cy"], tuple(dist))
    _check_lens(cam, _where(source, name + ".dist"))
    return cam


def _transform(value: Any, where: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MonobinoError(f"{where}: expected a 4x4 matrix of numbers") from None
    if T.shape == (3, 4):
        T = np.vstack([T, [0, 0, 0, 1]])
    if T.shape != (4, 4):
        raise MonobinoError(f"{where}: expected a 4x4 matrix, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise MonobinoError(f"{where}: contains NaN or inf")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise MonobinoError(f"{where}: last row must be [0, 0, 0, 1]")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or np.linalg.det(R) < 0:
        raise MonobinoError(f"{where}: the 3x3 block is not a rotation")
    return T


def rig_from_dict(d: Any, source: str = "rig") -> Rig:
    """Build and validate a :class:`Rig` from the parsed rig file.

    Raises:
        MonobinoError: naming ``source`` and the missing or invalid field.
    """
    if not isinstance(d, dict):
        raise MonobinoError(f"{source}: expected a YAML mapping at the top level")
    for key in ("rgb", "ir", "T_ir_from_rgb", "T_projector_from_ir", "reference_distance_m"):
        if key not in d:
            raise MonobinoError(f"{_where(source, key)}: missing")
    size = _size(d["image_size"], _where(source, "image_size")) if "image_size" in d else None
    rgb = _camera(d["rgb"], size, source, "rgb")
    ir = _camera(d["ir"], size, source, "ir")
    T_ir_from_rgb = _transform(d["T_ir_from_rgb"], _where(source, "T_ir_from_rgb"))
    T_projector_from_ir = _transform(d["T_projector_from_ir"], _where(source, "T_projector_from_ir"))
    z_ref = _number(d["reference_distance_m"], _where(source, "reference_distance_m"), positive=True)
    _in_range(z_ref, *REFERENCE_RANGE_M, _where(source, "reference_distance_m"), " m")
    where = _where(source, "T_ir_from_rgb")
    R = T_ir_from_rgb[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))
    if angle > MAX_ROTATION_DEG:
        raise MonobinoError(f"{where}: the cameras are turned {angle:.1f} degrees to each other (at most "
                            f"{MAX_ROTATION_DEG:g} for a stereo pair)")
    centre = -R.T @ T_ir_from_rgb[:3, 3]  # the IR camera's centre in the RGB frame
    baseline = float(np.linalg.norm(centre))
    _in_range(baseline, *BASELINE_RANGE_M, where + " (stereo baseline)", " m")
    off_axis = np.degrees(np.arccos(min(1.0, abs(centre[0]) / baseline)))
    if off_axis > MAX_ROTATION_DEG:
        raise MonobinoError(f"{where}: the IR camera is offset {np.round(centre, 4).tolist()} m, {off_axis:.1f} "
                            f"degrees from the RGB camera's x axis (at most {MAX_ROTATION_DEG:g}: a left-right pair)")
    projector = Projector()
    if "projector" in d and d["projector"] is not None:
        p = d["projector"]
        if not isinstance(p, dict):
            raise MonobinoError(f"{_where(source, 'projector')}: expected a mapping")
        known = {f.name for f in fields(Projector)}
        kwargs = {}
        for key, value in p.items():
            if key not in known:
                raise MonobinoError(f"{_where(source, 'projector.' + str(key))}: unknown (known: {sorted(known)})")
            if key == "tiles":
                if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(isinstance(v, int) and v > 0 for v in value)):
                    raise MonobinoError(f"{_where(source, 'projector.tiles')}: expected [columns, rows]")
                kwargs[key] = (int(value[0]), int(value[1]))
            elif key == "n_dots":
                kwargs[key] = int(_number(value, _where(source, "projector.n_dots"), positive=True))
            else:
                kwargs[key] = _number(value, _where(source, "projector." + key), positive=True)
        projector = Projector(**kwargs)
    normal = np.array([0.0, 0.0, 1.0])
    if d.get("reference_normal") is not None:
        where = _where(source, "reference_normal")
        n = d["reference_normal"]
        if not isinstance(n, (list, tuple)) or len(n) != 3:
            raise MonobinoError(f"{where}: expected [nx, ny, nz], got {n!r}")
        normal = np.array([_number(v, where) for v in n])
        if np.linalg.norm(normal) < 1e-9:
            raise MonobinoError(f"{where}: the normal is zero")
        normal = normal / np.linalg.norm(normal)
        if normal[2] < 0.5:
            raise MonobinoError(f"{where}: the wall must face the IR camera within 60 degrees (n_z > 0.5), got "
                                f"{normal.round(4).tolist()}")
    rig = Rig(rgb, ir, T_ir_from_rgb, T_projector_from_ir, z_ref, projector, normal)
    c = rig.projector_centre_in_ir
    _in_range(float(np.linalg.norm(c)), *BASELINE_RANGE_M, _where(source, "T_projector_from_ir") +
              " (projector offset)", " m")
    # Off the x axis by up to MAX_PROJECTOR_TILT the IR–projector pair is rectified; a calibrated
    # device's y and z offsets are a millimetre or two (8% of a D415's 27 mm).
    if abs(c[0]) < 1e-4 or np.hypot(c[1], c[2]) > MAX_PROJECTOR_OFF_AXIS * abs(c[0]):
        raise MonobinoError(
            f"{_where(source, 'T_projector_from_ir')}: the projector must be offset along the IR camera's x axis "
            f"(offset {c.round(4).tolist()} m; y and z at most {MAX_PROJECTOR_OFF_AXIS:g} of x)"
        )
    return rig


def camera_to_dict(c: PinholeCamera, with_size: bool = False) -> dict:
    """A camera's entry of the rig file (``with_size``: with its own ``image_size``)."""
    size = {"image_size": [c.width, c.height]} if with_size else {}
    return {**size, "fx": float(c.fx), "fy": float(c.fy), "cx": float(c.cx), "cy": float(c.cy),
            "dist": [float(x) for x in c.dist]}


def rig_to_dict(rig: Rig) -> dict:
    """The rig file's mapping for ``rig`` (inverse of :func:`rig_from_dict`)."""
    cam = camera_to_dict
    proj = asdict(rig.projector)
    proj["tiles"] = list(proj["tiles"])
    one_size = rig.rgb.size == rig.ir.size
    return {
        **({"image_size": [rig.rgb.width, rig.rgb.height]} if one_size else {}),
        "rgb": cam(rig.rgb, with_size=not one_size),
        "ir": cam(rig.ir, with_size=not one_size),
        "T_ir_from_rgb": rig.T_ir_from_rgb.tolist(),
        "T_projector_from_ir": rig.T_projector_from_ir.tolist(),
        "reference_distance_m": float(rig.reference_distance_m),
        **({"reference_normal": [float(v) for v in rig.reference_normal]} if rig.reference_tilt_deg > 0 else {}),
        "projector": proj,
    }


def rig_summary(rig: Rig) -> str:
    """One line about a rig: image sizes, baselines, Z_ref."""
    (w, h), (wi, hi) = rig.rgb.size, rig.ir.size
    sizes = f"{w}x{h}" if (w, h) == (wi, hi) else f"RGB {w}x{h}, IR {wi}x{hi}"
    side = "left" if rig.msl_shift_sign > 0 else "right"
    return (f"{sizes}, stereo baseline {1000 * rig.stereo_baseline_m:.2f} mm, projector baseline "
            f"{1000 * rig.msl_baseline_m:.2f} mm ({side} of the IR camera), Z_ref {rig.reference_distance_m} m, "
            f"{'rectified' if rig.is_rectified else 'needs rectification'}")


def load_rig(path: str | Path) -> Rig:
    """Read and validate a rig file.

    Raises:
        MonobinoError: the file is missing, not YAML, or a field is missing or invalid.
    """
    return rig_from_dict(load_yaml(path, "rig file"), source=str(path))


def load_yaml(path: str | Path, what: str = "YAML file"):
    """A small YAML file a user hands us, parsed safely: UTF-8, at most :data:`MAX_RIG_BYTES`, no
    tags beyond YAML's own and no aliases; ``1e-3`` is a float (YAML 1.2), ``12`` an integer.

    Raises:
        MonobinoError: the file is missing, too large, not UTF-8 or not such YAML.
    """
    path = Path(path)
    try:
        if path.stat().st_size > MAX_RIG_BYTES:
            raise MonobinoError(f"{path}: {path.stat().st_size} bytes, not a {what} (at most {MAX_RIG_BYTES})")
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise MonobinoError(f"{path}: {what} not found") from None
    except UnicodeDecodeError as e:
        raise MonobinoError(f"{path}: not UTF-8 text (byte {e.start}); a {what} is YAML text") from None
    except OSError as e:
        raise MonobinoError(f"{path}: cannot read {what} ({e.strerror})") from None
    try:
        data = yaml.load(text, Loader=_RigLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None)
        raise MonobinoError(f"{path}: malformed YAML{at}" + (f" ({problem})" if problem else "")) from None
    return data


def save_rig(rig: Rig, path: str | Path) -> None:
    """Write ``rig`` as a rig file (atomically)."""
    atomic_write_text(Path(path), yaml.safe_dump(rig_to_dict(rig), sort_keys=False, default_flow_style=None))
