"""Chord-check kernels in numba: the samples of a segment with data near, nearest points."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._jit import njit


@njit(cache=True, nogil=True)
def held_samples(support, low, high, samples, width):  # type: ignore[no-untyped-def]
    """True where a sample of a segment has a support point within ``width``.

    Only the support points inside the box ``low .. high`` (both ends included) are
    looked at; a sample is held when ``(sx - px)**2 + (sy - py)**2 <= width**2`` for
    one of them (numpy's sum of the two squares: the same bits). Each point tests only
    the samples its projection on the segment can reach, with a margin of samples.

    Parameters
    ----------
    support : (m, 2) float64
    low, high : (2,) float64, the box
    samples : (s, 2) float64, s >= 2, evenly spaced along the segment, first to last
    width : float

    Returns
    -------
    (s,) bool
    """
    steps = samples.shape[0]
    held = np.zeros(steps, dtype=np.bool_)
    w2 = width * width
    x0, y0 = samples[0, 0], samples[0, 1]
    dx, dy = samples[steps - 1, 0] - x0, samples[steps - 1, 1] - y0
    l2 = dx * dx + dy * dy
    # index units per unit of length along the segment, and the reach of a point
    per = (steps - 1) / math.sqrt(l2) if l2 > 0.0 else 0.0
    half = width * per
    left = steps
    for p in range(support.shape[0]):
        px, py = support[p, 0], support[p, 1]
        if px < low[0] or py < low[1] or px > high[0] or py > high[1]:
            continue
        first, last = 0, steps - 1
        if l2 > 0.0:
            ux, uy = px - x0, py - y0
            cross = ux * dy - uy * dx
            if cross * cross > 4.0 * w2 * l2:  # more than 2 widths off the line
                continue
            at = (ux * dx + uy * dy) / l2 * (steps - 1)
            first = max(first, int(at - half) - 3)  # (truncated: one more of margin)
            last = min(last, int(at + half) + 3)
        for i in range(first, last + 1):
            if held[i]:
                continue
            ex = samples[i, 0] - px
            ey = samples[i, 1] - py
            if ex * ex + ey * ey <= w2:
                held[i] = True
                left -= 1
        if left == 0:
            break
    return held


@njit(cache=True, nogil=True)
def nearest_index(where, points):  # type: ignore[no-untyped-def]
    """Index of the nearest of ``points (m, 2)``, m >= 1, to each of ``where (q, 2)``:
    ``argmin`` of the squared distances (the first of equal ones)."""
    result = np.zeros(where.shape[0], dtype=np.int64)
    for q in range(where.shape[0]):
        wx, wy = where[q, 0], where[q, 1]
        best = np.inf
        for j in range(points.shape[0]):
            ex = wx - points[j, 0]
            ey = wy - points[j, 1]
            d = ex * ex + ey * ey
            if d < best:
                best = d
                result[q] = j
    return result
