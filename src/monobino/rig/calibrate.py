"""Calibration of a device from images: the two cameras, the reference wall and the projector.

- **Cameras** (OpenCV): checkerboard views seen by both cameras (projector off) give each camera's
  intrinsics and distortion (``calibrateCamera``) and ``T_ir_from_rgb`` (``stereoCalibrate`` with the
  intrinsics fixed). Views whose reprojection error stands out are named and dropped.
- **Reference wall**: a checkerboard flat on the wall, seen by the IR camera, gives the wall's
  plane (``solvePnP``): ``Z_ref`` where it crosses the IR axis, and its normal (tilt).
- **Projector**: the speckles on two or more walls at different distances. A dot seen at pixel p
  on wall A lies on a projector ray; on wall B the same ray is seen elsewhere, and how far depends
  on the projector's centre ``c`` (IR frame): the shift field between the walls' speckle images
  (phase correlation of patches) is fitted by ``c`` (least squares, exact ray geometry), which gives
  ``T_projector_from_ir`` (B_m = |c_x|, and its y, z components).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from monobino.errors import MonobinoError
from monobino.rig.camera import PinholeCamera

MIN_VIEWS = 6
"""Fewest checkerboard views seen by both cameras that calibrate a pair."""


@dataclass(frozen=True)
class BoardConfig:
    """The printed checkerboard."""

    corners: tuple[int, int] = (9, 6)
    """Inner corners (columns, rows)."""
    square_mm: float = 40.0
    """Side of a square, millimetres."""

    def object_points(self) -> np.ndarray:
        c, r = self.corners
        g = np.mgrid[0:c, 0:r].T.reshape(-1, 2) * (self.square_mm / 1000.0)
        return np.column_stack([g, np.zeros(len(g))]).astype(np.float32)


@dataclass
class CalibrationReport:
    """What the calibration measured, for the user to judge it."""

    views_used: list[str] = field(default_factory=list)
    views_without_board: list[str] = field(default_factory=list)
    views_dropped: list[str] = field(default_factory=list)
    rms_px: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per view: RMS reprojection error of the RGB and IR corners, pixels."""
    stereo_rms_px: float = float("nan")
    walls: dict[str, dict[str, float]] = field(default_factory=dict)
    """Per wall: distance along the IR axis (m), tilt (degrees), PnP RMS (px)."""
    projector_fit_rms_px: float = float("nan")
    projector_patches: int = 0


def find_corners(grey: np.ndarray, board: BoardConfig) -> np.ndarray | None:
    """(N, 2) float32 subpixel inner corners of ``board`` in an 8-bit grey image, or None."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    ok, corners = cv2.findChessboardCorners(grey, board.corners, flags=flags)
    if not ok:
        return None
    corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3))
    return corners.reshape(-1, 2)


def _camera(K: np.ndarray, D: np.ndarray, size: tuple[int, int]) -> PinholeCamera:
    d = np.zeros(5)
    d[: min(5, D.size)] = D.ravel()[:5]
    return PinholeCamera(size[0], size[1], float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]),
                         tuple(float(x) for x in d))


def _view_rms(obj, img, rvec, tvec, K, D) -> float:
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, D)
    return float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, -1))))


def calibrate_cameras(views: list[tuple[str, np.ndarray, np.ndarray]], board: BoardConfig,
                      report: CalibrationReport) -> tuple[PinholeCamera, PinholeCamera, np.ndarray]:
    """Both cameras' intrinsics and distortion and ``T_ir_from_rgb`` from checkerboard views.

    Args:
        views: (name, RGB grey uint8, IR grey uint8), the same board pose in both images (each camera
            at its own size).
        board: the board.
        report: filled with the per-view errors and the views found, dropped or without the board.

    Returns:
        The RGB camera, the IR camera, (4, 4) ``T_ir_from_rgb`` (metres).
    """
    sizes = {1: (views[0][1].shape[1], views[0][1].shape[0]), 2: (views[0][2].shape[1], views[0][2].shape[0])}
    obj = board.object_points()
    found = []
    for name, rgb, ir in views:
        a, b = find_corners(rgb, board), find_corners(ir, board)
        if a is None or b is None:
            report.views_without_board.append(name)
        else:
            found.append((name, a, b))
    if len(found) < MIN_VIEWS:
        missing = ", ".join(report.views_without_board[:6]) or "none"
        raise MonobinoError(f"calibrate: the {board.corners[0]}x{board.corners[1]} board is found in both cameras in "
                            f"{len(found)} views, at least {MIN_VIEWS} are needed (not found in: {missing})")
    flags = cv2.CALIB_FIX_K3
    for attempt in range(2):
        objs = [obj] * len(found)
        cams, errs = [], {}
        for side in (1, 2):
            pts = [f[side] for f in found]
            rms, K, D, rvecs, tvecs = cv2.calibrateCamera(objs, pts, sizes[side], None, None, flags=flags)
            cams.append((K, D))
            for (name, *_), p, rv, tv in zip(found, pts, rvecs, tvecs):
                errs.setdefault(name, {})["rgb" if side == 1 else "ir"] = _view_rms(obj, p, rv, tv, K, D)
        worst = {n: max(e.values()) for n, e in errs.items()}
        limit = max(3.0 * float(np.median(list(worst.values()))), 1.0)
        bad = [n for n, e in worst.items() if e > limit]
        if attempt == 0 and bad and len(found) - len(bad) >= MIN_VIEWS:
            report.views_dropped += bad
            found = [f for f in found if f[0] not in bad]
            continue
        break
    report.views_used = [f[0] for f in found]
    report.rms_px = {n: {k: round(v, 4) for k, v in e.items()} for n, e in errs.items()}
    (K1, D1), (K2, D2) = cams
    # With the intrinsics fixed, the image size only seeds OpenCV's solver: each camera keeps its own.
    rms, *_, R, T, _, _ = cv2.stereoCalibrate([obj] * len(found), [f[1] for f in found], [f[2] for f in found],
                                              K1, D1, K2, D2, sizes[1], flags=cv2.CALIB_FIX_INTRINSIC)
    report.stereo_rms_px = float(rms)
    T_ir_from_rgb = np.eye(4)
    T_ir_from_rgb[:3, :3], T_ir_from_rgb[:3, 3] = R, T.ravel()
    return _camera(K1, D1, sizes[1]), _camera(K2, D2, sizes[2]), T_ir_from_rgb


def wall_plane(board_ir: np.ndarray, ir: PinholeCamera, board: BoardConfig, name: str = "wall") -> tuple[np.ndarray, float, float]:
    """The plane of a wall from a checkerboard flat on it, seen by the IR camera (projector off).

    Returns:
        (3,) unit normal (IR frame, pointing away from the camera), the distance where the plane
        crosses the IR axis (metres), the PnP RMS reprojection error (pixels).
    """
    pts = find_corners(board_ir, board)
    if pts is None:
        raise MonobinoError(f"{name}: the {board.corners[0]}x{board.corners[1]} board is not found in board.png")
    obj = board.object_points()
    ok, rvec, tvec = cv2.solvePnP(obj, pts, ir.K, ir.D, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise MonobinoError(f"{name}: the board's pose could not be solved")
    R = cv2.Rodrigues(rvec)[0]
    n = R[:, 2] * (1.0 if R[2, 2] > 0 else -1.0)
    dist = float(n @ tvec.ravel())
    if n[2] < 0.5 or dist <= 0:
        raise MonobinoError(f"{name}: the wall is seen at more than 60 degrees or behind the camera")
    return n, dist / n[2], _view_rms(obj, pts, rvec, tvec, ir.K, ir.D)


def _patch_shifts(a: np.ndarray, b: np.ndarray, patch: int) -> tuple[np.ndarray, np.ndarray]:
    """Shift of image b against image a at patch centres (phase correlation, then ECC): centres
    (N, 2) and shifts (N, 2), pixels; patches where the correlation is weak are left out."""
    h, w = a.shape
    win = cv2.createHanningWindow((patch, patch), cv2.CV_64F)
    centres, shifts = [], []
    step = patch // 2
    b_f32 = b.astype(np.float32)
    for y0 in range(0, h - patch + 1, step):
        for x0 in range(0, w - patch + 1, step):
            pa = a[y0:y0 + patch, x0:x0 + patch].astype(np.float64)
            pb = b[y0:y0 + patch, x0:x0 + patch].astype(np.float64)
            if pa.std() < 1e-3 or pb.std() < 1e-3:
                continue
            (dx, dy), resp = cv2.phaseCorrelate(pa, pb, win)
            if resp <= 0.08:
                continue
            # Phase correlation's subpixel peak leans towards whole pixels (~0.05 px here): refined by
            # ECC alignment (iterative, gradient-based) of the patch of a within b.
            warp = np.float32([[1, 0, x0 + dx], [0, 1, y0 + dy]])
            try:
                _, warp = cv2.findTransformECC(pa.astype(np.float32), b_f32, warp,
                                               cv2.MOTION_TRANSLATION,
                                               (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4), None, 3)
            except cv2.error:
                continue
            centres.append((x0 + (patch - 1) / 2, y0 + (patch - 1) / 2))
            shifts.append((float(warp[0, 2]) - x0, float(warp[1, 2]) - y0))
    return np.array(centres, float).reshape(-1, 2), np.array(shifts, float).reshape(-1, 2)


def _predicted(c: np.ndarray, K: np.ndarray, p: np.ndarray, plane_a, plane_b) -> np.ndarray:
    """Where the projector ray through the point of wall A seen at pixels p meets wall B, in pixels."""
    Kinv = np.linalg.inv(K)
    rays = np.column_stack([p, np.ones(len(p))]) @ Kinv.T
    (na, da), (nb, db) = plane_a, plane_b
    X = rays * (da / (rays @ na))[:, None]
    d = X - c
    s = (db - c @ nb) / (d @ nb)
    Y = c + s[:, None] * d
    q = Y @ K.T
    return q[:, :2] / q[:, 2:3]


def projector_centre(speckles: list[np.ndarray], planes: list[tuple[np.ndarray, float]], ir: PinholeCamera,
                     names: list[str], report: CalibrationReport) -> np.ndarray:
    """The projector's optical centre in the IR frame from speckle images of two or more walls.

    Args:
        speckles: (H, W) float32 IR images of the bare walls, projector on.
        planes: each wall's (unit normal, distance along its normal) = ``n · X = d``, IR frame.
        ir: the IR camera.
        names: the walls' names, for errors.
        report: filled with the fit's RMS and the patches used.
    """
    if len(speckles) < 2:
        raise MonobinoError("calibrate: the projector needs speckle images of at least two walls at different distances")
    und = [cv2.undistort(s.astype(np.float32), ir.K, ir.D) if ir.has_distortion else s.astype(np.float32) for s in speckles]
    patch = 1 << int(np.round(np.log2(max(ir.width, ir.height) / 5)))
    K = ir.K
    data = []
    for k in range(1, len(und)):
        z_a, z_b = planes[0][1] / planes[0][0][2], planes[k][1] / planes[k][0][2]
        if abs(1 / z_a - 1 / z_b) < 0.15:
            raise MonobinoError(f"calibrate: {names[0]} and {names[k]} are too close in distance ({z_a:.2f} and "
                                f"{z_b:.2f} m); place the walls at least ~0.4 m apart")
        p, s = _patch_shifts(und[0], und[k], patch)
        if len(p) < 6:
            raise MonobinoError(f"calibrate: {names[k]}: the speckles could not be matched against {names[0]} "
                                f"({len(p)} patches); is the projector on in speckle.png?")
        data.append((k, p, s))

    from scipy.optimize import least_squares

    def residual(c):
        return np.concatenate([(_predicted(c, K, p, planes[0], planes[k]) - p - s).ravel() for k, p, s in data])

    best = None
    for x0 in (-0.05, 0.05):  # the projector left or right of the IR camera
        fit = least_squares(residual, np.array([x0, 0.0, 0.0]), loss="soft_l1", f_scale=0.5)
        if best is None or fit.cost < best.cost:
            best = fit
    r = residual(best.x).reshape(-1, 2)
    rms = float(np.sqrt(np.median(np.sum(r**2, -1))))
    report.projector_fit_rms_px = rms
    report.projector_patches = int(sum(len(p) for _, p, _ in data))
    if rms > 0.75:
        raise MonobinoError(f"calibrate: the speckle shifts between {', '.join(names)} do not fit flat walls and a "
                            f"fixed projector (median residual {rms:.2f} px): a wall is not flat, or the device moved")
    return best.x
