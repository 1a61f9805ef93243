"""Green's functions of 2D Stokes flow: free space and between two no-slip walls.

This is the kernel ``G^{2W}`` of paper Eqs. (12) and (16): it satisfies the no-slip condition
on the walls (paper Eq. (9)) and decays along the channel (Eq. (10)) by construction.

Normalisation (docs/physics.md, docs/channel_green.md §0): the velocity of a point force ``F`` at
``y`` is ``u_i(x) = G_ij(x, y) F_j / (4πμ)`` with, near the source,
``G_ij ≈ −δ_ij ln r + r_i r_j / r²``.

- Channel (walls at ``x2 = ±W/2``): ``G`` vanishes on both walls and decays to 0 along the channel,
  which fixes the additive constant.
- Unbounded (``W=None`` or ``inf``): the free-space Stokeslet ``G0 = −I ln r + r r / r²`` with no
  added constant (``r`` in units of R, so the log vanishes at ``r = R``). A constant changes
  nothing for force densities of zero total force, as every free particle's membrane force is
  (docs/channel_green.md §7).

``channel_green`` is the fast path (Numba: images in closed form + a tabulated smooth remainder);
``channel_green_reference`` the slow one (the remainder by quadrature of its Fourier integral).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import fourier, kernels
from .table import DEFAULT_TOL, RemainderTable, decay_cutoff, remainder_table

__all__ = ["channel_green", "channel_regular", "channel_green_reference", "free_space_green",
           "ChannelKernel", "channel_kernel", "decay_cutoff", "is_unbounded", "DEFAULT_TOL"]


def is_unbounded(W) -> bool:
    """True for the unbounded flow (``W`` is None or infinite)."""
    return W is None or (isinstance(W, (int, float)) and math.isinf(W))


def _check_width(W) -> float:
    W = float(W)
    if not (W > 0.0) or math.isnan(W):
        raise ValueError(f"channel width W={W!r} must be a positive number (or None/inf for "
                         "unbounded flow)")
    return W


@dataclass(frozen=True)
class ChannelKernel:
    """What the Numba channel kernels need: the width and the table of the smooth part.

    Pairs with ``|x1 − y1| ≥ xb·W`` are skipped: there ``|G| < tol``; over ``[xa, xb]`` the
    closed-form part is blended smoothly into the tabulated one (see ``kernels``;
    docs/channel_green.md §6).
    """

    W: float
    tol: float
    table: RemainderTable

    @property
    def xa(self) -> float:
        return self.table.xa

    @property
    def xb(self) -> float:
        return self.table.xb

    @property
    def args(self):
        """Positional arguments after ``W`` of the kernels in ``kernels`` (xa, xb, table...)."""
        t = self.table
        return (t.xa, t.xb, t.values, t.x0, t.y0, t.hx, t.hy, t.order)


def channel_kernel(W: float, tol: float = DEFAULT_TOL) -> ChannelKernel:
    """The fast channel kernel for width ``W`` and cut-off tolerance ``tol`` (its own table)."""
    W = _check_width(W)
    decay_cutoff(tol)  # validates tol
    return ChannelKernel(W, tol, remainder_table(float(tol)))


def _pairs(x, y):
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape[-1:] != (2,) or y.shape[-1:] != (2,):
        raise ValueError(f"points must have a last axis of length 2, got shapes {x.shape} and "
                         f"{y.shape}")
    x, y = np.broadcast_arrays(x, y)
    shape = x.shape[:-1]
    return np.ascontiguousarray(x.reshape(-1, 2)), np.ascontiguousarray(y.reshape(-1, 2)), shape


def free_space_green(x, y) -> np.ndarray:
    """Free-space Stokeslet ``G0(x − y)``, shape ``(..., 2, 2)`` (infinite at ``x = y``)."""
    xs, ys, shape = _pairs(x, y)
    out = np.empty((xs.shape[0], 2, 2))
    with np.errstate(divide="ignore", invalid="ignore"):
        kernels.free_pairs(xs, ys, out)
    return out.reshape(shape + (2, 2))


def _channel_eval(x, y, W, tol, regular_only):
    k = channel_kernel(W, tol)
    xs, ys, shape = _pairs(x, y)
    h = 0.5 * k.W
    for name, pts in (("x", xs), ("y", ys)):
        if pts.size and np.abs(pts[:, 1]).max() > h * (1 + 1e-12):
            raise ValueError(f"a point {name} has |x2| = {np.abs(pts[:, 1]).max():g} outside the "
                             f"channel |x2| ≤ W/2 = {h:g}")
    out = np.empty((xs.shape[0], 2, 2))
    kernels.channel_pairs(xs, ys, k.W, *k.args, regular_only, out)
    return out.reshape(shape + (2, 2))


def channel_regular(x, y, W, tol: float = DEFAULT_TOL) -> np.ndarray:
    """``R = G − G0``, the smooth wall correction (finite at ``x = y``), shape ``(..., 2, 2)``
    (docs/channel_green.md §0)."""
    return _channel_eval(x, y, _check_width(W), tol, True)


def channel_green(x, y, W, tol: float = DEFAULT_TOL) -> np.ndarray:
    """``G_ij(x, y)`` between walls at ``x2 = ±W/2`` (fast path), shape ``(..., 2, 2)``: the
    ``G^{2W}`` of paper Eq. (12) (docs/channel_green.md §6).

    ``x`` (targets) and ``y`` (sources) broadcast as ``(..., 2)`` arrays; ``W=None`` or ``inf``
    gives the free-space Stokeslet. Beyond the distance along the channel where the slowest decay
    mode falls below ``tol`` (``decay_cutoff(tol)·W``) the value is exactly 0. Accuracy:
    ≤ 1e-8·max(1, |G|) for points inside the channel (measured ≤ ~1e-10, see
    ``benchmarks/kernels.py``). Points must lie in the closed channel ``|x2|, |y2| ≤ W/2``.

    It vanishes on both walls (no slip, paper Eq. (9)) and decays along the channel, so the flow
    tends to u∞ far away (paper Eq. (10)).
    """
    if is_unbounded(W):
        return free_space_green(x, y)
    return _channel_eval(x, y, W, tol, False)


def channel_green_reference(x, y, W, panel: float = 0.5, order: int = 16) -> np.ndarray:
    """Slow reference for ``channel_green``: the images in closed form plus the remainder by
    Fourier quadrature (docs/channel_green.md §2-§4), no table, no cut-off. Agrees with the
    reference values of ``tests/data/channel_green_values.json`` to ~1e-14."""
    if is_unbounded(W):
        return free_space_green(x, y)
    W = _check_width(W)
    xs, ys, shape = _pairs(x, y)
    X = (xs[:, 0] - ys[:, 0]) / W
    x2, s = xs[:, 1] / W, ys[:, 1] / W
    g0 = free_space_green(np.stack([X, x2], -1), np.stack([np.zeros_like(s), s], -1))
    im = fourier.images(X, x2, s)
    out = np.empty((xs.shape[0], 2, 2))
    # the remainder's quadrature panel must resolve cos κX: batch pairs by |X|
    for lo in np.unique(np.floor(np.abs(X) / 8.0)):
        sel = np.floor(np.abs(X) / 8.0) == lo
        rem = fourier.remainder(X[sel], x2[sel], s[sel], panel=panel / (1.0 + lo), order=order)
        for c, (i, j) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
            out[sel, i, j] = g0[sel, i, j] + im[c][sel] + rem[c]
    return out.reshape(shape + (2, 2))
