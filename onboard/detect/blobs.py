"""Stages 3 and 4 of the pad detector: the signal image and its blobs.

3. Signal image in a search window: ``s = +-(frame - local background)`` (the sign from the pad's
   polarity). Over a large window the background is a tile mean filtered by a 5 x 5 tile median,
   with tiles about twice the plate's expected size (8-32 px), so the plate does not lift its own
   background close up and ground texture is followed far away; over a small window it is the
   window's median. The noise sigma is a MAD estimate (of the window, or of the whole frame from a
   sparse grid of neighbour differences when several small windows are searched).
4. Blobs: ``s > thr``, outer contours (a plate's inner cells are not candidates of their own), a
   size gate (``max_edge_px``, from the height prior), and an intensity-weighted sub-pixel
   centroid (pixels above ``wthr``) over each component's box. A component cut by the window edge
   is reported with ``clipped=True`` and only its box centre: it never contributes a point (its
   centroid would be biased), but a clipped plate may still hold a whole ArUco marker.
   The native kernel (onboard/detect/_native/blobs.c) and :func:`components_py` give the same blobs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

try:  # the native stage 4 (onboard/detect/_native/blobs.c); the Python path below gives the same blobs
    from onboard.detect import _blobs as _native_blobs
except ImportError:  # pragma: no cover - a machine without a C compiler at install time
    _native_blobs = None


@dataclass
class Blob:
    """One candidate in frame pixels: sub-pixel centre, box, box edge and signal mass; ``clipped``:
    cut by the window edge (box centre and box area only; never a point, only an ArUco crop)."""

    u: float
    v: float
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive)
    edge_px: int
    mass: float
    clipped: bool = False


def median(a: np.ndarray) -> float:
    """Median of a 1-D array (the upper one of the two middle values for an even count): a
    partial sort, far cheaper than np.median on the few hundred pixels the detector samples."""
    k = len(a) // 2
    return float(np.partition(a, k)[k])


# ---- 3. background and noise ---------------------------------------------------------------
def noise_sigma(img: np.ndarray) -> float:
    """Temporal + fixed-pattern noise sigma of the frame from a sparse grid (MAD of neighbour differences)."""
    g = img[3::12, 5::12].astype(np.float32)
    d = (g[:, 1:] - g[:, :-1]).ravel()
    mad = median(np.abs(d - median(d)))
    return max(1.4826 * mad / math.sqrt(2.0), 0.3)


def signal_image(sub: np.ndarray, *, sign: float, local: bool, tile_px: int,
                 sigma: float | None = None) -> tuple[np.ndarray, float]:
    """``(s, sigma)`` of a float32 window: ``sign`` +1 for hot markers, -1 for cold; ``local``: a
    tiled background (else the window's median); ``sigma`` given: used as is, else estimated."""
    hh, ww = sub.shape
    t = tile_px
    if local and hh >= 2 * t and ww >= 2 * t:
        small = cv2.resize(sub, (max(1, ww // t), max(1, hh // t)), interpolation=cv2.INTER_AREA)
        if min(small.shape) >= 3:
            small = cv2.medianBlur(small, 5 if min(small.shape) >= 5 else 3)
        bg = cv2.resize(small, (ww, hh), interpolation=cv2.INTER_LINEAR)
        diff = cv2.subtract(sub, bg) if sign > 0 else cv2.subtract(bg, sub)
    else:
        step = max(1, int(math.sqrt(hh * ww / 1000)))
        med = median(sub[::step, ::step].ravel())
        diff = cv2.subtract(sub, (med, 0.0, 0.0, 0.0)) if sign > 0 else cv2.subtract((med, 0.0, 0.0, 0.0), sub)
    if sigma is not None:
        return diff, sigma
    # noise: MAD of about 1500 pixels (hot markers are a small share of them)
    step = max(1, int(math.sqrt(hh * ww / 1500)))
    s = diff[1::step, 1::step].ravel()
    med = median(s)
    sigma = 1.4826 * median(np.abs(s - med))
    return diff, max(sigma, 0.3)


# ---- 4. components -------------------------------------------------------------------------
def components(sig: np.ndarray, thr: float, wthr: float, x0: int, y0: int, max_edge_px: float | None,
               centroids: bool = True, *, max_components: int = 64, native: bool = True) -> list[Blob]:
    """The blobs of the signal window ``sig`` whose top-left pixel is ``(x0, y0)`` in the frame,
    largest first, at most ``max_components``; ``native=False`` forces the Python path."""
    if native and _native_blobs is not None:
        found = _native_blobs.components(sig, float(thr), float(wthr), float(max_edge_px or 0.0), centroids,
                                         max_components)
        return [Blob(u + x0, v + y0, (bx0 + x0, by0 + y0, bx1 + x0, by1 + y0), e, m, cl)
                for u, v, bx0, by0, bx1, by1, e, m, cl in found]
    return components_py(sig, thr, wthr, x0, y0, max_edge_px, centroids, max_components=max_components)


def components_py(sig: np.ndarray, thr: float, wthr: float, x0: int, y0: int, max_edge_px: float | None,
                  centroids: bool = True, *, max_components: int = 64) -> list[Blob]:
    """The reference (and fallback) for the native kernel: OpenCV's outer contours."""
    binary = cv2.compare(sig, (float(thr), 0.0, 0.0, 0.0), cv2.CMP_GT)
    # outer contours only: a connected blob's box, and the plate's inner cells (inside its heated
    # margin ring) are not separate candidates; much cheaper than a full labelling
    contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    st = np.array([cv2.boundingRect(cn) for cn in contours], dtype=np.int64).reshape(-1, 4)
    hh, ww = sig.shape
    bx, by, bw, bh = st[:, 0], st[:, 1], st[:, 2], st[:, 3]
    edge = np.maximum(bw, bh)
    # cut by the frame or window edge: the centroid would be biased, so only the box is reported
    clipped = ~((bx > 0) & (by > 0) & (bx + bw < ww) & (by + bh < hh))
    keep = np.ones(len(st), bool)
    if max_edge_px is not None:
        keep &= edge <= max_edge_px
    idx = np.flatnonzero(keep)
    if len(idx) == 0:
        return []
    idx = idx[np.argsort(-edge[idx], kind="stable")][: max_components]
    out: list[Blob] = []
    boxes: list[tuple[int, int, int, int, int]] = []
    for k in idx:
        x, y, w, h = int(bx[k]), int(by[k]), int(bw[k]), int(bh[k])
        e = max(w, h)
        cx, cy = x + 0.5 * w, y + 0.5 * h
        # components inside a larger one's box, or small ones with their centre in a much larger
        # one's box, are the plate's inner cells
        if any((be > e and bx0 <= x and x + w <= bx1 and by0 <= y and y + h <= by1)
               or (be > 2 * e and bx0 <= cx <= bx1 and by0 <= cy <= by1) for bx0, by0, bx1, by1, be in boxes):
            continue
        boxes.append((x, y, x + w, y + h, e))
        if not centroids or clipped[k]:
            out.append(Blob(cx + x0 - 0.5, cy + y0 - 0.5, (x + x0, y + y0, x + w + x0, y + h + y0), e, float(w * h),
                            bool(clipped[k])))
            continue
        ex0, ey0 = max(0, x - 2), max(0, y - 2)
        ex1, ey1 = min(ww, x + w + 2), min(hh, y + h + 2)
        patch = sig[ey0:ey1, ex0:ex1]
        wgt = np.where(patch > wthr, patch, np.float32(0.0))
        sx = wgt.sum(axis=0)
        m = float(sx.sum())
        if m <= 0:
            continue
        u = float(sx @ np.arange(ex0, ex1, dtype=np.float32)) / m
        v = float(wgt.sum(axis=1) @ np.arange(ey0, ey1, dtype=np.float32)) / m
        out.append(Blob(u + x0, v + y0, (x + x0, y + y0, x + w + x0, y + h + y0), e, m))
    return out
