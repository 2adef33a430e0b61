"""The rig: RGB camera (left, reference view), IR camera (right), speckle projector."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from monobino.rig.camera import PinholeCamera


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform: ``T_b_from_a`` → ``T_a_from_b``."""
    R, t = T[:3, :3], T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a (4, 4) rigid transform to (..., 3) points."""
    return points @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class Projector:
    """The DOE speckle projector's pattern, as the simulator renders it.

    A real device never needs these numbers: it only needs the reference image and the projector's
    pose (in :class:`Rig`). They describe the virtual projector of the simulator.
    """

    n_dots: int = 11000
    """Number of dots over the whole field (the paper's projector has about 11,000)."""
    tiles: tuple[int, int] = (3, 3)
    """DOE tiling (columns, rows): one random tile replicated."""
    centre_gain: float = 1.6
    """Brightness of the centre tile relative to the others (the zero-order tile is brighter)."""
    field_scale: float = 1.15
    """Projector field of view relative to the IR camera's (margin so the whole image is lit)."""
    dot_sigma_px: float = 1.0
    """Dot radius (Gaussian sigma) in IR pixels at 1280 px width; scales with resolution."""
    power: float = 1.0
    """Dot peak brightness on white paper at the reference distance, in [0, 1] image units."""


@dataclass(frozen=True, eq=False)
class Rig:
    """An RGB–IR–projector device.

    ``T_ir_from_rgb`` maps points from the RGB camera frame into the IR camera frame;
    ``T_projector_from_ir`` maps points from the IR frame into the projector frame. Metres.

    The reference image shows the pattern on a flat wall that crosses the IR camera's optical axis
    at ``reference_distance_m`` (``Z_ref``) with the unit normal ``reference_normal`` (IR frame,
    pointing away from the camera; (0, 0, 1): perpendicular to the axis, the paper's set-up): the
    plane ``n · X = n_z Z_ref``.
    """

    rgb: PinholeCamera
    ir: PinholeCamera
    T_ir_from_rgb: np.ndarray
    T_projector_from_ir: np.ndarray
    reference_distance_m: float
    projector: Projector = field(default_factory=Projector)
    reference_normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    @property
    def reference_tilt_deg(self) -> float:
        """Angle between the reference wall's normal and the IR camera's axis, degrees."""
        n = np.asarray(self.reference_normal, float)
        return float(np.degrees(np.arccos(np.clip(n[2] / np.linalg.norm(n), -1, 1))))

    def reference_inverse_depth(self, K: np.ndarray, R: np.ndarray | None = None) -> np.ndarray:
        """(3,) ``(a, b, c)``: the reference wall's inverse z-depth at pixel (u, v) of a camera at the
        IR camera's centre with intrinsics ``K``, rotated by ``R`` (IR → that camera; None = the IR
        camera itself) is ``a u + b v + c``, 1/m."""
        n = np.asarray(self.reference_normal, float)
        n = n / np.linalg.norm(n)
        distance = n[2] * self.reference_distance_m  # the plane n . X = distance, unchanged by a rotation
        return ((n if R is None else R @ n) @ np.linalg.inv(K)) / distance

    @property
    def T_rgb_from_ir(self) -> np.ndarray:
        return invert_transform(self.T_ir_from_rgb)

    @property
    def T_ir_from_projector(self) -> np.ndarray:
        return invert_transform(self.T_projector_from_ir)

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of the RGB camera: the grid of every output (the IR camera's is ``ir.size``)."""
        return self.rgb.size

    @property
    def stereo_baseline_m(self) -> float:
        """Distance between the RGB and IR optical centres, metres."""
        return float(np.linalg.norm(self.T_ir_from_rgb[:3, 3]))

    @property
    def projector_centre_in_ir(self) -> np.ndarray:
        """(3,) projector optical centre in the IR frame, metres."""
        return self.T_ir_from_projector[:3, 3].copy()

    @property
    def msl_baseline_m(self) -> float:
        """``B_m`` of eq. 1: the projector's offset along the IR camera's x axis, metres (> 0)."""
        return abs(float(self.projector_centre_in_ir[0]))

    @property
    def msl_shift_sign(self) -> int:
        """+1 if the projector is left of the IR camera (x < 0 in the IR frame), else -1.

        Convention: a dot seen at ``u_ref`` in the reference image appears at
        ``u = u_ref + msl_shift_sign * d_m`` in the live image, with ``d_m`` of eq. 1
        (``d_m > 0`` beyond ``Z_ref``).
        """
        return 1 if self.projector_centre_in_ir[0] < 0 else -1

    @property
    def is_rectified(self) -> bool:
        """True if the pair needs no resampling: same intrinsics, no distortion, a pure x offset (the
        IR camera on either side; see :class:`~monobino.rig.rectify.Rectification` for the left case)."""
        T = self.T_ir_from_rgb
        same_k = np.allclose(self.rgb.K, self.ir.K, atol=1e-6) and self.rgb.size == self.ir.size
        return bool(
            same_k
            and not self.rgb.has_distortion
            and not self.ir.has_distortion
            and np.allclose(T[:3, :3], np.eye(3), atol=1e-9)
            and abs(T[1, 3]) < 1e-9
            and abs(T[2, 3]) < 1e-9
        )

    def scaled(self, s: float) -> Rig:
        """The same device with both images resized by ``s``."""
        return Rig(
            rgb=self.rgb.scaled(s),
            ir=self.ir.scaled(s),
            T_ir_from_rgb=self.T_ir_from_rgb.copy(),
            T_projector_from_ir=self.T_projector_from_ir.copy(),
            reference_distance_m=self.reference_distance_m,
            projector=self.projector,
            reference_normal=np.array(self.reference_normal, float),
        )
