"""Pinhole camera with OpenCV distortion."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera, OpenCV conventions.

    Convention: pixel ``(u, v) = (column, row)``, ``(0, 0)`` is the centre of the top-left pixel;
    camera frame x right, y down, z forward, metres.
    """

    width: int
    """Image width in pixels."""
    height: int
    """Image height in pixels."""
    fx: float
    """Focal length along u, pixels."""
    fy: float
    """Focal length along v, pixels."""
    cx: float
    """Principal point u, pixels."""
    cy: float
    """Principal point v, pixels."""
    dist: tuple[float, ...] = field(default=(0.0, 0.0, 0.0, 0.0, 0.0))
    """OpenCV distortion coefficients k1 k2 p1 p2 k3."""

    @property
    def K(self) -> np.ndarray:
        """(3, 3) float64 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        """(5,) float64 distortion coefficients."""
        return np.asarray(self.dist, dtype=np.float64)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.D != 0.0))

    @property
    def size(self) -> tuple[int, int]:
        """(width, height), as OpenCV wants it."""
        return (self.width, self.height)

    def scaled(self, s: float) -> PinholeCamera:
        """The same camera with its image resized by ``s`` (pixel centres kept consistent)."""
        return replace(
            self,
            width=int(round(self.width * s)),
            height=int(round(self.height * s)),
            fx=self.fx * s,
            fy=self.fy * s,
            cx=(self.cx + 0.5) * s - 0.5,
            cy=(self.cy + 0.5) * s - 0.5,
        )

    def undistorted(self) -> tuple[PinholeCamera, tuple[np.ndarray, np.ndarray] | None]:
        """The same camera without distortion (same K and size) and the maps that resample this
        camera's image onto its grid (``cv2.remap(img, *maps, ...)``; None when there is no distortion).

        Returns:
            the pinhole camera, and (H, W) float32 x and y maps: for each undistorted pixel, where it
            lies in this camera's (distorted) image.
        """
        pinhole = replace(self, dist=(0.0, 0.0, 0.0, 0.0, 0.0))
        if not self.has_distortion:
            return pinhole, None
        maps = cv2.initUndistortRectifyMap(self.K, self.D, None, self.K, self.size, cv2.CV_32FC1)
        return pinhole, maps

    def border_pixels(self) -> np.ndarray:
        """(2 (W + H), 2) float64 (u, v) of every pixel on the image's border: where a grid that must
        hold the whole image, turned or undistorted, finds its bounding box."""
        w, h = self.size
        return np.concatenate([np.stack([np.arange(w), np.zeros(w)], -1), np.stack([np.arange(w), np.full(w, h - 1)], -1),
                               np.stack([np.zeros(h), np.arange(h)], -1),
                               np.stack([np.full(h, w - 1), np.arange(h)], -1)]).astype(np.float64)

    def pixel_rays(self) -> np.ndarray:
        """Rays through every pixel centre, ignoring distortion.

        Returns:
            (H, W, 3) float64 directions with z = 1, camera frame.
        """
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        return np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones_like(u)], axis=-1)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project camera-frame points, ignoring distortion.

        Args:
            points: (..., 3) metres, this camera's frame.

        Returns:
            u, v: (...) pixels; z: (...) metres (z-depth).
        """
        z = points[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fx * points[..., 0] / z + self.cx
            v = self.fy * points[..., 1] / z + self.cy
        return u, v, z

    def lens_rays(self, supersample: int = 1) -> np.ndarray:
        """Rays through the real, distorted image: through every pixel centre, or through
        ``supersample``² points spread evenly over each pixel (:meth:`pixel_rays` when the camera has
        no distortion and ``supersample`` is 1).

        Returns:
            (H·s, W·s, 3) float64 directions with z = 1, camera frame; row y·s + j, column x·s + i is
            sub-point (i, j) of pixel (x, y).
        """
        if not self.has_distortion and supersample == 1:
            return self.pixel_rays()
        off = (np.arange(supersample) + 0.5) / supersample - 0.5
        u = (np.arange(self.width)[:, None] + off[None, :]).reshape(-1)
        v = (np.arange(self.height)[:, None] + off[None, :]).reshape(-1)
        uu, vv = np.meshgrid(u, v)
        if self.has_distortion:
            pts = np.stack([uu.ravel(), vv.ravel()], -1)[:, None]
            xy = cv2.undistortPointsIter(pts, self.K, self.D, None, None,
                                         (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)).reshape(-1, 2)
        else:
            xy = np.column_stack([(uu.ravel() - self.cx) / self.fx, (vv.ravel() - self.cy) / self.fy])
        return np.column_stack([xy, np.ones(len(xy))]).reshape(len(v), len(u), 3)

    def project_lens(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`project` through the lens: pixel positions in the real, distorted image."""
        if not self.has_distortion:
            return self.project(points)
        shape = points.shape[:-1]
        pts = points.reshape(-1, 3).astype(np.float64)
        z = pts[:, 2]
        uv = np.full((len(pts), 2), np.nan)
        front = z > 1e-9
        if front.any():
            uv[front] = cv2.projectPoints(pts[front], np.zeros(3), np.zeros(3), self.K, self.D)[0].reshape(-1, 2)
        return uv[:, 0].reshape(shape), uv[:, 1].reshape(shape), z.reshape(shape)
