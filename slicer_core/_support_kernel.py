"""Chord-check kernels in numba: the samples of a segment with data near, nearest points."""

from __future__ import annotations

import math

import numpy as np

from slicer_core._jit import njit


@njit(cache=True, nogil=True)
def unsupported_stretches(support, starts, ends, widths):  # type: ignore[no-untyped-def]
    """Longest stretch of each segment along which no support point lies within its width.

    What ``sections._unsupported`` says of one segment, bit for bit, for each of ``k``:
    the segment sampled at ``np.linspace(0, 1, steps)`` (``steps`` one more than twice
    its length over its width, at least 2), the stretch measured between the samples
    that have a support point of the segment's box (widened by the width) within the
    width (``_held``).

    Parameters
    ----------
    support : (m, 2) float64
    starts, ends : (k, 2) float64
    widths : (k,) float64, > 0

    Returns
    -------
    (k,) float64
    """
    out = np.empty(starts.shape[0], dtype=np.float64)
    for e in range(starts.shape[0]):
        sx, sy, ex, ey, width = starts[e, 0], starts[e, 1], ends[e, 0], ends[e, 1], widths[e]
        dx, dy = ex - sx, ey - sy
        length = np.hypot(dx, dy)
        steps = max(2, int(np.ceil(2.0 * length / width)) + 1)
        step = 1.0 / (steps - 1)
        samples = np.empty((steps, 2), dtype=np.float64)
        for i in range(steps):
            t = 1.0 if i == steps - 1 else i * step  # (np.linspace's values)
            samples[i, 0] = sx + t * dx
            samples[i, 1] = sy + t * dy
        low_x, low_y = min(sx, ex) - width, min(sy, ey) - width
        high_x, high_y = max(sx, ex) + width, max(sy, ey) + width
        held = _held(support, low_x, low_y, high_x, high_y, samples, width)
        longest = 0
        run = 0
        found = False
        for i in range(steps):
            if held[i]:
                found = True
                longest = max(longest, run)
                run = 0
            else:
                run += 1
        longest = max(longest, run)
        if not found:
            out[e] = length
        elif longest > 0:
            out[e] = float(longest + 1) * length / (steps - 1)
        else:
            out[e] = 0.0
    return out


@njit(cache=True, nogil=True)
def _held(support, low_x, low_y, high_x, high_y, samples, width):  # type: ignore[no-untyped-def]
    """True where a sample of a segment has a support point within ``width``.

    Only the support points inside the box ``low .. high`` (both ends included) are
    looked at; a sample is held when ``(sx - px)**2 + (sy - py)**2 <= width**2`` for
    one of them (numpy's sum of the two squares: the same bits). Each point tests only
    the samples its projection on the segment can reach, with a margin of samples.

    Parameters
    ----------
    support : (m, 2) float64
    low_x, low_y, high_x, high_y : float, the box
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
        if px < low_x or py < low_y or px > high_x or py > high_y:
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
