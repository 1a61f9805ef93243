"""Numba kernels of the Green's functions: point pairs in, 2×2 tensors out, nothing of particles.

Conventions (channel_green.md): ``G0_ij = −δ_ij ln r + r_i r_j / r²``, ``r = x − y``; the channel
function ``G = G0 + R`` vanishes on the walls ``x2 = ±W/2`` and decays along the channel. In the unit
channel ``R = I_top + I_bot + Rrem``: the two single-wall image systems in closed form (the same
formulas as ``fourier.top_image``) and the smooth remainder interpolated from a table. Components
are returned in the order (11, 12, 21, 22).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# error_model="numpy": IEEE inf/nan instead of a Python ZeroDivisionError check in every loop
_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(inline="always", **_JIT)
def stokeslet(rx, ry):
    """Free-space Stokeslet ``(G0_11, G0_12, G0_22)`` for ``r = (rx, ry) ≠ 0``."""
    r2 = rx * rx + ry * ry
    lg = -0.5 * math.log(r2)
    inv = 1.0 / r2
    return lg + rx * rx * inv, rx * ry * inv, lg + ry * ry * inv


@njit(inline="always", **_JIT)
def _top_image(X, x2, s):
    a = 0.5 - s
    D = 1.0 - s - x2
    ell = x2 - 0.5
    d = x2 - s
    rho2 = D * D + X * X
    inv = 1.0 / rho2
    q1 = D * inv
    q2 = (D * D - X * X) * inv * inv
    p1 = X * inv
    p2 = 2.0 * D * X * inv * inv
    lg = 0.5 * math.log(rho2)
    t = 2.0 * a * ell
    return (-(d - 2.0 * a) * q1 + t * q2 + lg, -d * p1 - t * p2, -d * p1 + t * p2,
            (ell - a) * q1 + t * q2 + lg)


@njit(inline="always", **_JIT)
def _lagrange(t, p, w):
    """Weights of the degree p−1 Lagrange interpolant on nodes 0..p−1 at local coordinate t
    (barycentric form: one division per node instead of p)."""
    prod = 1.0
    hit = -1
    for l in range(p):
        d = t - l
        if d == 0.0:
            hit = l
        else:
            prod *= d
    if hit >= 0:
        for m in range(p):
            w[m] = 0.0
        w[hit] = 1.0
        return
    # c_m = 1/Π_{l≠m}(m − l) = (−1)^{p−1−m} / (m! (p−1−m)!)
    fact = 1.0
    for l in range(1, p):
        fact *= l
    c = ((-1.0) ** (p - 1)) / fact  # m = 0
    for m in range(p):
        w[m] = prod * c / (t - m)
        # c_{m+1} / c_m = −(p−1−m)/(m+1)
        c *= -(p - 1 - m) / (m + 1.0)


@njit(inline="always", **_JIT)
def _stencil(u, h, n, p):
    """First index and local coordinate of a p-point stencil around ``u`` on ``u_j = j h``."""
    q = u / h
    i0 = int(math.floor(q)) - p // 2 + 1
    if i0 < 0:
        i0 = 0
    elif i0 > n - p:
        i0 = n - p
    return i0, q - i0


@njit(**_JIT)
def regular_unit(X, x2, s, values, x0, y0, hx, hy, p, wbuf):
    """``R = G − G0`` in the unit channel (walls at ±1/2): images plus the tabulated remainder.

    ``wbuf`` is a scratch array of length ≥ 3p (kept by the caller so loops allocate nothing).
    """
    t11, t12, t21, t22 = _top_image(X, x2, s)
    b11, b12, b21, b22 = _top_image(X, -x2, -s)
    nx, ny = values.shape[0], values.shape[1]
    # the table holds X ≥ 0 (plus a few ghost columns): R11, R22 are even in X, R12, R21 odd
    sg = 1.0
    if X < 0.0:
        sg = -1.0
    ix, tx = _stencil(sg * X - x0, hx, nx, p)
    ia, ta = _stencil(x2 - y0, hy, ny, p)
    ib, tb = _stencil(s - y0, hy, ny, p)
    wx = wbuf[0:p]
    wa = wbuf[p:2 * p]
    wb = wbuf[2 * p:3 * p]
    _lagrange(tx, p, wx)
    _lagrange(ta, p, wa)
    _lagrange(tb, p, wb)
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    r3 = 0.0
    for i in range(p):
        for j in range(p):
            # contract the contiguous (s, component) run first, then weight it once
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for k in range(p):
                w = wb[k]
                a0 += w * values[ix + i, ia + j, ib + k, 0]
                a1 += w * values[ix + i, ia + j, ib + k, 1]
                a2 += w * values[ix + i, ia + j, ib + k, 2]
                a3 += w * values[ix + i, ia + j, ib + k, 3]
            wij = wx[i] * wa[j]
            r0 += wij * a0
            r1 += wij * a1
            r2 += wij * a2
            r3 += wij * a3
    return t11 + b11 + r0, t12 - b12 + sg * r1, t21 - b21 + sg * r2, t22 + b22 + r3


@njit(**_JIT)
def free_pairs(x, y, out):
    """``out[m] = G0(x[m] − y[m])`` for point arrays (M, 2); out (M, 2, 2)."""
    for m in range(x.shape[0]):
        g11, g12, g22 = stokeslet(x[m, 0] - y[m, 0], x[m, 1] - y[m, 1])
        out[m, 0, 0] = g11
        out[m, 0, 1] = g12
        out[m, 1, 0] = g12
        out[m, 1, 1] = g22


@njit(**_JIT)
def channel_pairs(x, y, W, xcut, values, x0, y0, hx, hy, p, regular_only, out):
    """``out[m] = G(x[m], y[m])`` in the channel of width W (``R = G − G0`` if ``regular_only``);
    pairs with |X|/W > xcut give 0."""
    wbuf = np.empty(3 * p)
    inv = 1.0 / W
    for m in range(x.shape[0]):
        X = (x[m, 0] - y[m, 0]) * inv
        if abs(X) > xcut:
            out[m, 0, 0] = 0.0
            out[m, 0, 1] = 0.0
            out[m, 1, 0] = 0.0
            out[m, 1, 1] = 0.0
            continue
        x2 = x[m, 1] * inv
        s = y[m, 1] * inv
        r11, r12, r21, r22 = regular_unit(X, x2, s, values, x0, y0, hx, hy, p, wbuf)
        if regular_only:
            # R_W = R_1(x/W, y/W) + ln W·I (channel_green.md §6)
            g11 = g22 = math.log(W)
            g12 = 0.0
        else:
            g11, g12, g22 = stokeslet(X, x2 - s)
        out[m, 0, 0] = g11 + r11
        out[m, 0, 1] = g12 + r12
        out[m, 1, 0] = g12 + r21
        out[m, 1, 1] = g22 + r22


# ---- sums and matrices over target/source sets (the building blocks of potentials) ----------
# ``w`` holds the weighted densities f_j·ds_j (N, 2); matrices are (2M, 2N) with rows/columns
# interleaved (2i + a, 2j + b). Coincident points (r = 0) contribute nothing: the self-quadrature
# that needs them lives in ``potentials``.


@njit(**_JIT)
def free_sum(tx, sx, w, out):
    """``out[i] += Σ_j G0(tx_i − sx_j)·w_j``."""
    for i in range(tx.shape[0]):
        u0 = 0.0
        u1 = 0.0
        for j in range(sx.shape[0]):
            rx = tx[i, 0] - sx[j, 0]
            ry = tx[i, 1] - sx[j, 1]
            if rx == 0.0 and ry == 0.0:
                continue
            g11, g12, g22 = stokeslet(rx, ry)
            u0 += g11 * w[j, 0] + g12 * w[j, 1]
            u1 += g12 * w[j, 0] + g22 * w[j, 1]
        out[i, 0] += u0
        out[i, 1] += u1


@njit(**_JIT)
def channel_sum(tx, sx, w, W, xcut, values, x0, y0, hx, hy, p, regular_only, out):
    """``out[i] += Σ_j G(tx_i, sx_j)·w_j`` (``R = G − G0`` only if ``regular_only``).

    Sources must be sorted by x1: each target visits only the window ``|x1 − y1| ≤ xcut·W``, so a
    long train costs time linear in its length.
    """
    wbuf = np.empty(3 * p)
    inv = 1.0 / W
    lnW = math.log(W)  # R_W = R_1(x/W, y/W) + ln W·I; G0 in unit coordinates carries it already
    reach = xcut * W
    for i in range(tx.shape[0]):
        u0 = 0.0
        u1 = 0.0
        x2 = tx[i, 1] * inv
        j0 = np.searchsorted(sx[:, 0], tx[i, 0] - reach)
        j1 = np.searchsorted(sx[:, 0], tx[i, 0] + reach, side="right")
        for j in range(j0, j1):
            X = (tx[i, 0] - sx[j, 0]) * inv
            s = sx[j, 1] * inv
            r11, r12, r21, r22 = regular_unit(X, x2, s, values, x0, y0, hx, hy, p, wbuf)
            if regular_only:
                r11 += lnW
                r22 += lnW
            elif X != 0.0 or x2 != s:
                g11, g12, g22 = stokeslet(X, x2 - s)
                r11 += g11
                r12 += g12
                r21 += g12
                r22 += g22
            u0 += r11 * w[j, 0] + r12 * w[j, 1]
            u1 += r21 * w[j, 0] + r22 * w[j, 1]
        out[i, 0] += u0
        out[i, 1] += u1


@njit(**_JIT)
def free_matrix(tx, sx, out):
    """``out[2i+a, 2j+b] = G0_ab(tx_i − sx_j)`` (0 where the points coincide)."""
    for i in range(tx.shape[0]):
        for j in range(sx.shape[0]):
            rx = tx[i, 0] - sx[j, 0]
            ry = tx[i, 1] - sx[j, 1]
            if rx == 0.0 and ry == 0.0:
                g11 = g12 = g22 = 0.0
            else:
                g11, g12, g22 = stokeslet(rx, ry)
            out[2 * i, 2 * j] = g11
            out[2 * i, 2 * j + 1] = g12
            out[2 * i + 1, 2 * j] = g12
            out[2 * i + 1, 2 * j + 1] = g22


@njit(**_JIT)
def channel_matrix(tx, sx, W, xcut, values, x0, y0, hx, hy, p, regular_only, out):
    """``out[2i+a, 2j+b] = G_ab(tx_i, sx_j)`` (or ``R_ab`` if ``regular_only``)."""
    wbuf = np.empty(3 * p)
    inv = 1.0 / W
    lnW = math.log(W)
    for i in range(tx.shape[0]):
        x2 = tx[i, 1] * inv
        for j in range(sx.shape[0]):
            X = (tx[i, 0] - sx[j, 0]) * inv
            r11 = r12 = r21 = r22 = 0.0
            if abs(X) <= xcut:
                s = sx[j, 1] * inv
                r11, r12, r21, r22 = regular_unit(X, x2, s, values, x0, y0, hx, hy, p, wbuf)
                if regular_only:
                    r11 += lnW
                    r22 += lnW
                elif X != 0.0 or x2 != s:
                    g11, g12, g22 = stokeslet(X, x2 - s)
                    r11 += g11
                    r12 += g12
                    r21 += g12
                    r22 += g22
            out[2 * i, 2 * j] = r11
            out[2 * i, 2 * j + 1] = r12
            out[2 * i + 1, 2 * j] = r21
            out[2 * i + 1, 2 * j + 1] = r22


@njit(**_JIT)
def min_distance(tx, sx, out):
    """``out[i] = min_j |tx_i − sx_j|``."""
    for i in range(tx.shape[0]):
        best = np.inf
        for j in range(sx.shape[0]):
            dx = tx[i, 0] - sx[j, 0]
            dy = tx[i, 1] - sx[j, 1]
            d = dx * dx + dy * dy
            if d < best:
                best = d
        out[i] = math.sqrt(best)
