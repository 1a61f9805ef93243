"""Do polygons cross? The checks a run makes after every step (``Simulation._check``): a contour
that crosses itself, two contours that cross each other.

The node polygons are tested segment against segment for proper crossings (the two end points of
each segment strictly on opposite sides of the other's line); touching or collinear segments do
not count. Numba kernels with an early exit, for the per-step checks (a NumPy all-pairs version
cost 0.19 ms per contour at N = 64, a third of a step's checks), and their NumPy twins
(``*_reference``), which the tests compare them with.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .curve import Curve

__all__ = ["self_intersects", "curves_cross", "self_intersects_reference",
           "curves_cross_reference"]


@njit(inline="always", cache=True, nogil=True)
def _side(ux, uy, vx, vy, wx, wy):
    """Sign of the turn u → v → w (−1, 0, 1)."""
    d = (vx - ux) * (wy - uy) - (vy - uy) * (wx - ux)
    return (d > 0.0) - (d < 0.0)


@njit(inline="always", cache=True, nogil=True)
def _cross(a, i, b, j):
    """Whether segment i of polygon a (nodes i, i+1) properly crosses segment j of b."""
    na, nb = a.shape[0], b.shape[0]
    i1, j1 = (i + 1) % na, (j + 1) % nb
    ax, ay, bx, by = a[i, 0], a[i, 1], a[i1, 0], a[i1, 1]
    cx, cy, dx, dy = b[j, 0], b[j, 1], b[j1, 0], b[j1, 1]
    return (_side(ax, ay, bx, by, cx, cy) * _side(ax, ay, bx, by, dx, dy) < 0
            and _side(cx, cy, dx, dy, ax, ay) * _side(cx, cy, dx, dy, bx, by) < 0)


@njit(cache=True, nogil=True)
def _self_intersects(x):
    N = x.shape[0]
    for i in range(N):
        for j in range(i + 2, N):
            if i == 0 and j == N - 1:
                continue  # neighbours through the closing segment
            if _cross(x, i, x, j):
                return True
    return False


@njit(cache=True, nogil=True)
def _polygons_cross(a, b):
    for i in range(a.shape[0]):
        for j in range(b.shape[0]):
            if _cross(a, i, b, j):
                return True
    return False


def self_intersects(c: Curve) -> bool:
    """True if the node polygon of ``c`` crosses itself (non-adjacent segments)."""
    return bool(_self_intersects(c.nodes))


def _boxes_apart(a: Curve, b: Curve) -> bool:
    lo = np.maximum(a.nodes.min(0), b.nodes.min(0))
    hi = np.minimum(a.nodes.max(0), b.nodes.max(0))
    return bool(np.any(lo > hi))


def curves_cross(a: Curve, b: Curve) -> bool:
    """True if the node polygons of ``a`` and ``b`` cross (overlapping particles)."""
    return not _boxes_apart(a, b) and bool(_polygons_cross(a.nodes, b.nodes))


# ---- NumPy twins ---------------------------------------------------------------------------

def _segments_cross(p, q):
    """Pairwise proper crossings between segment sets p (n, 2, 2) and q (m, 2, 2)."""
    a, b = p[:, None, 0], p[:, None, 1]
    c, d = q[None, :, 0], q[None, :, 1]

    def orient(u, v, w):
        return np.sign((v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1])
                       - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0]))
    return (orient(a, b, c) * orient(a, b, d) < 0) & (orient(c, d, a) * orient(c, d, b) < 0)


def _polygon_segments(c: Curve):
    x = c.nodes
    return np.stack([x, np.roll(x, -1, axis=0)], axis=1)


def self_intersects_reference(c: Curve) -> bool:
    """NumPy twin of :func:`self_intersects` (all segment pairs at once)."""
    seg = _polygon_segments(c)
    cross = _segments_cross(seg, seg)
    N = c.N
    idx = np.arange(N)
    gap = np.abs(idx[:, None] - idx[None, :])
    near = (gap <= 1) | (gap == N - 1)
    return bool(np.any(cross & ~near))


def curves_cross_reference(a: Curve, b: Curve) -> bool:
    """NumPy twin of :func:`curves_cross`."""
    if _boxes_apart(a, b):
        return False
    return bool(np.any(_segments_cross(_polygon_segments(a), _polygon_segments(b))))
