"""The edge check: near a depth edge or a hole, a pixel keeps the shift of its own surface or none.

The block matcher's window (about 20 dots: 27 px at the matching level) straddles a depth edge for
pixels up to half a window away from it, and there the surface with more dots in the window wins:
pixels next to an object get the object's shift (window fattening), most often where the other side
has no answer of its own (a projector shadow, a surface too dim or too slanted). This stage warps the
reference image by the shift map and compares it with the live image in a small window (about 1.5
dot spacings) by zero-mean normalised cross-correlation (ZNCC, over the window's pixels that have a
shift): a shift that belongs to another surface, or a pixel without dots, does not reproduce the live
image there. It looks only where the shifts within one matching window differ or a hole is within it,
so that a flat wall with faint dots keeps its density. It runs on the matching level's grid (the
image itself when dots are at most ``max_dot_spacing_px`` apart, as at 640×480).

Its thresholds and what they cost: docs/decisions.md.
"""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np


def edge_check(shift: np.ndarray, live: np.ndarray, ref: np.ndarray, side: int, reach: int, band_px: float,
               min_score: float, hole_px: int = 7, relative: float = 0.5,
               inside: np.ndarray | None = None, strict: np.ndarray | None = None,
               strict_px: int = 4) -> np.ndarray:
    """Drop the shifts that a small window does not confirm near depth edges and holes.

    Args:
        shift: (H, W) float32 shift ``t = u_ref - u_live``, rectified pixels, NaN = none.
        live: (H, W) float32 live IR image on the same grid.
        ref: (H, W) float32 reference image on the same grid.
        side: odd side of the small window, pixels.
        reach: a pixel is checked when, within this many pixels (the block matcher's window
            half-size), the shifts differ by more than ``band_px`` or a hole at least ``hole_px``
            wide is there (narrower holes are a surface's faint dots, not another surface).
        band_px, hole_px: see ``reach``, pixels.
        min_score: a checked pixel keeps its shift when the ZNCC of the live image and the
            reference warped by the shifts is at least this in its small window, or at least
            ``relative`` of the mean ZNCC of all the pixels with a shift within ``2 reach`` (0 = no
            such test), when that is lower (faint dots: the right surface scores low as well; the
            wrong pixels along an edge are a minority there).
        inside: (H, W) bool, the pixels the image covers (a rectified grid is larger than the
            image; what lies outside is not a hole); None = all.
        strict: (H, W) bool, pixels held to more (the answers of a matcher without a left–right
            check): checked wherever they are, and dropped within ``strict_px`` of a step of more
            than ``band_px`` or of a hole; None = none.

    Returns:
        (H, W) float32, ``shift`` with the dropped pixels NaN.
    """
    h, w = shift.shape
    ok = np.isfinite(shift)
    k = np.ones((2 * reach + 1, 2 * reach + 1), np.uint8)
    lo = cv2.erode(np.where(ok, shift, np.float32(np.inf)).astype(np.float32), k, borderType=cv2.BORDER_REPLICATE)
    hi = cv2.dilate(np.where(ok, shift, np.float32(-np.inf)).astype(np.float32), k, borderType=cv2.BORDER_REPLICATE)
    holes = (~ok if inside is None else ~ok & inside).view(np.uint8)
    if hole_px > 1:
        holes = cv2.morphologyEx(holes, cv2.MORPH_OPEN, np.ones((hole_px, hole_px), np.uint8))
    whole = cv2.dilate(holes, k, borderType=cv2.BORDER_REPLICATE) == 0
    with np.errstate(invalid="ignore"):
        checked = ok & ~(whole & (hi - lo <= band_px))
    if strict is not None:
        checked |= strict & ok
    score = np.empty((h, w), np.float32)
    _warped_zncc(live, ref, shift, side // 2, score)
    thr = np.float32(min_score)
    if relative > 0:
        # Faint dots score low on the right surface too: the threshold is at most ``relative`` of
        # the mean score around.
        interior = (ok & np.isfinite(score)).astype(np.float32)
        kk = (4 * reach + 1, 4 * reach + 1)
        num = cv2.boxFilter(np.where(interior > 0, score, 0).astype(np.float32), cv2.CV_32F, kk, normalize=False)
        den = cv2.boxFilter(interior, cv2.CV_32F, kk, normalize=False)
        with np.errstate(invalid="ignore", divide="ignore"):
            thr = np.minimum(thr, relative * np.where(den >= 20, num / den, np.inf))
    out = shift.copy()
    out[checked & (score < thr)] = np.nan
    if strict is not None and strict_px > 0:
        # Answers of a matcher without a left–right check: none next to a depth step or a hole.
        ks = np.ones((2 * strict_px + 1, 2 * strict_px + 1), np.uint8)
        lo_s = cv2.erode(np.where(ok, shift, np.float32(np.inf)).astype(np.float32), ks, borderType=cv2.BORDER_REPLICATE)
        hi_s = cv2.dilate(np.where(ok, shift, np.float32(-np.inf)).astype(np.float32), ks, borderType=cv2.BORDER_REPLICATE)
        with np.errstate(invalid="ignore"):
            out[strict & ok & ((hi_s - lo_s > band_px) | (cv2.dilate(holes, ks) > 0))] = np.nan
    return out


def _warped_zncc(live: np.ndarray, ref: np.ndarray, shift: np.ndarray, r: int, out: np.ndarray) -> None:
    """ZNCC of ``live`` and ``ref`` warped along the rows by ``shift`` (linear interpolation), over
    the (2r+1)² window's pixels that have a shift, into ``out``; NaN where the pixel has none or its
    window holds fewer than 3 or is flat."""
    h, w = live.shape
    planes = np.empty((6, h, w), np.float32)  # n, a, b, aa, bb, ab per pixel
    _products(live, ref, shift, planes)
    k = 2 * r + 1
    for c in range(6):
        cv2.boxFilter(planes[c], cv2.CV_32F, (k, k), dst=planes[c], normalize=False, borderType=cv2.BORDER_CONSTANT)
    _combine(planes, shift, out)


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _products(live, ref, shift, planes):
    H, W = live.shape
    Wr = ref.shape[1]
    for y in nb.prange(H):
        for x in range(W):
            t = shift[y, x]
            u = x + t
            if np.isfinite(t) and u >= 0 and u < Wr - 1:
                i = int(u)
                f = u - i
                b = ref[y, i] * (1 - f) + ref[y, i + 1] * f
                a = live[y, x]
                planes[0, y, x] = 1.0
                planes[1, y, x] = a
                planes[2, y, x] = b
                planes[3, y, x] = a * a
                planes[4, y, x] = b * b
                planes[5, y, x] = a * b
            else:
                for c in range(6):
                    planes[c, y, x] = 0.0


@nb.njit(parallel=True, cache=True, boundscheck=False)
def _combine(planes, shift, out):
    H, W = shift.shape
    for y in nb.prange(H):
        for x in range(W):
            n = planes[0, y, x]
            if not np.isfinite(shift[y, x]) or n < 3:
                out[y, x] = np.nan
                continue
            inv = 1.0 / n
            va = planes[3, y, x] - planes[1, y, x] * planes[1, y, x] * inv
            vb = planes[4, y, x] - planes[2, y, x] * planes[2, y, x] * inv
            cov = planes[5, y, x] - planes[1, y, x] * planes[2, y, x] * inv
            out[y, x] = cov / np.sqrt(va * vb) if va > 1e-12 and vb > 1e-12 else np.nan
