"""Matching on local-contrast-normalised IR (LCN), for dots too faint to binarise.

Where a dot peaks only ~2.5 noise sigmas above its surface (a far wall, a dark albedo, a weak
projector), or where the room light's texture in the filterless IR image is several times brighter
than the dots, binarising the dots loses most of them. Here both images' dot top-hats are normalised by
their local contrast (:func:`local_contrast`, as HyperDepth and connecting_the_dots do) and matched by the
correlation of the normalised images over the matching window (:func:`lcn_match`), which adds up the
evidence of every pixel instead of thresholding each. The structured light uses it where the binary
matcher gave no answer.
"""

from __future__ import annotations

import cv2
import numba as nb
import numpy as np

from monobino.structured_light.match import lay_out_reference


def local_contrast(img: np.ndarray, side: int, floor: float) -> np.ndarray:
    """``(img - local mean) / max(local std, floor)`` over a ``side`` × ``side`` box.

    Args:
        img: (H, W) float32.
        side: odd box side, pixels (about a dot spacing: the room light's shading and texture
            coarser than that goes, the dots stay).
        floor: smallest standard deviation divided by (the camera noise: a flat dark patch stays
            near 0 instead of becoming unit-variance noise), image units.

    Returns:
        (H, W) float32.
    """
    f = np.ascontiguousarray(img, dtype=np.float32)
    mean = cv2.boxFilter(f, cv2.CV_32F, (side, side), borderType=cv2.BORDER_REFLECT)
    sq = cv2.boxFilter(f * f, cv2.CV_32F, (side, side), borderType=cv2.BORDER_REFLECT)
    std = np.sqrt(np.maximum(sq - mean * mean, 0.0))
    return ((f - mean) / np.maximum(std, np.float32(floor))).astype(np.float32)


def pad_reference_lcn(ref: np.ndarray, t_min: int, n_hyp: int, radius: int) -> tuple[np.ndarray, np.ndarray]:
    """The normalised reference laid out for :func:`lcn_match` (a device constant), and the
    reciprocal of its windows' norms.

    Returns:
        padded: (H + 2 radius, W + 2 radius + n_hyp - 1) float32, element ``[yy, xp + k]`` is
        reference column ``xp - radius + t_min + k`` of row ``yy - radius``, 0 outside;
        inv_norm: (H, W + n_hyp - 1) float32, 1 / sqrt(sum of squares) of the window centred
        there (0 where it is empty).
    """
    H, W = ref.shape
    r = radius
    b = lay_out_reference(ref.astype(np.float32, copy=False), t_min, n_hyp, r, 0.0)
    k = 2 * r + 1
    energy = cv2.boxFilter(b * b, cv2.CV_32F, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)
    energy = energy[r:r + H, r:r + W + n_hyp - 1]
    inv = np.where(energy > 1e-6, 1.0 / np.sqrt(np.maximum(energy, 1e-12)), 0.0).astype(np.float32)
    return b, inv


def lcn_match(live: np.ndarray, ref_padded: np.ndarray, ref_inv_norm: np.ndarray, t_min: int, n_hyp: int,
              radius: int, min_score: float, min_margin: float, todo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Match each pixel of ``todo`` by the normalised correlation of its window with reference
    windows shifted along the row.

    Args:
        live: (H, W) float32, the live image at the matching level normalised as the reference
            was (:func:`local_contrast` of its dots' top-hat).
        ref_padded, ref_inv_norm: :func:`pad_reference_lcn` of the reference with the same
            ``t_min``, ``n_hyp`` and ``radius``.
        t_min, n_hyp, radius: as :func:`monobino.structured_light.match.block_match`.
        min_score: the best correlation is at least this.
        min_margin: ... and exceeds the best away from its neighbours by at least this.
        todo: (H, W) bool, the pixels to answer (the others are NaN in the result).

    Returns:
        shift: (H, W) float32 subpixel shift ``t``, NaN = none; margin: (H, W) float32 in [0, 1],
        ``(c0 - c2) / c0`` of the best correlation ``c0`` and the best ``c2`` away from its
        neighbours, as the binary matcher's uniqueness margin (0 where there is no answer).
    """
    H, W = live.shape
    r = radius
    a = np.zeros((H + 2 * r, W + 2 * r), np.float32)
    a[r:r + H, r:r + W] = live
    disp = np.full((H, W), np.nan, np.float32)
    score = np.zeros((H, W), np.float32)
    rows = np.flatnonzero(todo.any(axis=1)).astype(np.int64)
    if len(rows):
        _lcn_rows(a, ref_padded, ref_inv_norm, r, n_hyp, rows, todo, float(min_score), float(min_margin),
                  max(1, min(len(rows), 2 * nb.get_num_threads())), disp, score)
    disp += np.float32(t_min)
    return disp, score


@nb.njit(parallel=True, cache=True, fastmath=True, boundscheck=False)
def _lcn_rows(a, b, inv_b, r, ndisp, rows, todo, min_score, min_margin, nstrips, disp, score):
    """Rows in strips of consecutive ``rows``: column sums of products, one row in and one out,
    window sums along the row, as the binary matcher."""
    H, W = disp.shape
    Wp = W + 2 * r
    n = len(rows)
    per = (n + nstrips - 1) // nstrips
    for s in nb.prange(nstrips):
        i0 = s * per
        i1 = min(n, i0 + per)
        if i0 >= i1:
            continue
        cs = np.zeros((Wp, ndisp), np.float32)
        en = np.zeros(Wp, np.float32)  # live squares per column
        acc = np.empty(ndisp, np.float32)
        prev = -10
        for i in range(i0, i1):
            y = rows[i]
            if y != prev + 1:
                cs[:] = 0
                en[:] = 0
                for yy in range(y, y + 2 * r + 1):
                    for xp in range(Wp):
                        av = a[yy, xp]
                        en[xp] += av * av
                        for k in range(ndisp):
                            cs[xp, k] += av * b[yy, xp + k]
            else:
                yn = y + 2 * r
                yo = y - 1
                for xp in range(Wp):
                    an = a[yn, xp]
                    ao = a[yo, xp]
                    en[xp] += an * an - ao * ao
                    for k in range(ndisp):
                        cs[xp, k] += an * b[yn, xp + k] - ao * b[yo, xp + k]
            prev = y
            for k in range(ndisp):
                acc[k] = 0.0
            e = 0.0
            for xp in range(2 * r + 1):
                e += en[xp]
                for k in range(ndisp):
                    acc[k] += cs[xp, k]
            for x in range(W):
                if x > 0:
                    xn = x + 2 * r
                    xo = x - 1
                    e += en[xn] - en[xo]
                    for k in range(ndisp):
                        acc[k] += cs[xn, k] - cs[xo, k]
                if not todo[y, x] or e <= 1e-6:
                    continue
                inv_a = 1.0 / np.sqrt(e)
                # The best shift by the raw sums (the normalised reference has about the same energy
                # in every window): a max reduction, then its index.
                m = acc[0]
                for k in range(1, ndisp):
                    m = max(m, acc[k])
                kb = 0
                for k in range(ndisp):
                    if acc[k] == m:
                        kb = k
                        break
                if kb == 0 or kb == ndisp - 1:
                    continue
                c0 = m * inv_b[y, x + kb] * inv_a
                if c0 < min_score:
                    continue
                second = -1e30
                for k in range(kb - 1):
                    second = max(second, acc[k])
                for k in range(kb + 2, ndisp):
                    second = max(second, acc[k])
                c2 = second * inv_b[y, x + kb] * inv_a
                if c0 - c2 < min_margin:
                    continue
                cm = acc[kb - 1]
                cp = acc[kb + 1]
                den = 2.0 * m - cm - cp
                delta = 0.0 if den <= 0 else 0.5 * (cp - cm) / den
                disp[y, x] = kb + min(0.5, max(-0.5, delta))
                score[y, x] = min(1.0, (c0 - max(c2, 0.0)) / c0)
