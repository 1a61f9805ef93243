"""Numba kernels of the Green's functions: point pairs in, 2×2 tensors out, nothing of particles.

Conventions (docs/channel_green.md §0): ``G0_ij = −δ_ij ln r + r_i r_j / r²``, ``r = x − y``; the
channel function ``G = G0 + R`` (the ``G^{2W}`` of paper Eq. (12)) vanishes on the walls
``x2 = ±W/2`` and decays along the channel. In the unit channel (walls at ±1/2,
``X = (x1 − y1)/W``; the fast-evaluation structure of docs/channel_green.md §6)

    G = χ(X)·(G0 + I_top + I_bot) + F,      F = Rrem + (1 − χ)(G0 + I_top + I_bot),

with the single-wall image systems ``I`` in closed form (the formulas of ``fourier.top_image``), the
smooth remainder ``Rrem = R − I``, and a smooth step ``χ`` that is 1 for ``|X| ≤ xa`` and 0 for
``|X| ≥ xb`` (``xb`` the distance where ``|G| < tol``, ``xa = xb − 4``). ``F`` is smooth everywhere
(χ only acts away from the singularity) and equals ``G``, hence is below ``tol``, beyond ``xb``: it
is tabulated, and both parts are dropped beyond ``xb``, which lets pairs and grid blocks be
skipped exactly and consistently. Components are returned in the order (11, 12, 21, 22).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

# error_model="numpy": IEEE inf/nan instead of a Python ZeroDivisionError check in every loop.
# nogil: the explorer steps in worker threads and the server's event loop must keep running
# (docs/explorer.md). Typed Any so that mypy matches the ``**_JIT`` keywords to njit's overloads.
_JIT: dict[str, Any] = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(inline="always", **_JIT)
def stokeslet(rx, ry):
    """Free-space Stokeslet ``(G0_11, G0_12, G0_22)`` for ``r = (rx, ry) ≠ 0``."""
    r2 = rx * rx + ry * ry
    lg = -0.5 * math.log(r2)
    inv = 1.0 / r2
    return lg + rx * rx * inv, rx * ry * inv, lg + ry * ry * inv


@njit(inline="always", **_JIT)
def _top_image(X, x2, s):
    """The top wall's image system at unit coordinates without its ``½ ln ρ²`` (on the 11 and 22
    components), and ``ρ²``: the caller takes one log for both walls and the Stokeslet."""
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
    t = 2.0 * a * ell
    return (-(d - 2.0 * a) * q1 + t * q2, -d * p1 - t * p2, -d * p1 + t * p2,
            (ell - a) * q1 + t * q2, rho2)


@njit(inline="always", **_JIT)
def blend(aX, xa, xb):
    """χ(|X|): 1 for |X| ≤ xa, 0 for |X| ≥ xb, ½ erfc((|X| − mid)/σ) between, σ = (xb − xa)/10
    (the ends jump by 8e-13, below tol·|G0 + I|); NumPy twin ``table.blend``."""
    if aX <= xa:
        return 1.0
    if aX >= xb:
        return 0.0
    return 0.5 * math.erfc(10.0 * (aX - 0.5 * (xa + xb)) / (xb - xa))


@njit(**_JIT)
def lagrange_coefficients(p):
    """``c_m = 1/Π_{l≠m}(m − l) = (−1)^{p−1−m} / (m! (p−1−m)!)``, m = 0..p−1: the constants of
    ``_lagrange``, computed once per kernel call."""
    c = np.empty(p)
    fact = 1.0
    for node in range(1, p):
        fact *= node
    cm = (1.0 if (p - 1) % 2 == 0 else -1.0) / fact  # m = 0
    for m in range(p):
        c[m] = cm
        cm *= -(p - 1 - m) / (m + 1.0)  # c_{m+1} / c_m
    return c


@njit(inline="always", **_JIT)
def _lagrange(t, p, c, w):
    """Weights ``w_m = c_m Π_{l≠m}(t − l)`` of the degree p−1 Lagrange interpolant on nodes
    0..p−1 at local coordinate t, by prefix and suffix products (``c`` from
    ``lagrange_coefficients``): no division, and no special case at the nodes, where the weights
    are exactly 0 and 1 (the barycentric form it replaces divided once per node and branched)."""
    left = 1.0
    for m in range(p):
        w[m] = left * c[m]
        left *= t - m
    right = 1.0
    for m in range(p - 1, -1, -1):
        w[m] *= right
        right *= t - m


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
def smooth_part(X, x2, s, values, x0, y0, hx, hy, p, c, wbuf):
    """The tabulated smooth part ``F`` in the unit channel, by p-point Lagrange interpolation in
    each variable (``c``: ``lagrange_coefficients(p)``). ``wbuf`` is scratch of length ≥ 3p (the
    caller's, so loops allocate nothing).
    """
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
    _lagrange(tx, p, c, wx)
    _lagrange(ta, p, c, wa)
    _lagrange(tb, p, c, wb)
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
    return r0, sg * r1, sg * r2, r3


@njit(inline="always", **_JIT)
def _closed_unit(X, x2, s, lnW, regular_only, xa, xb):
    """``χ·(G0 + I)`` at unit coordinates, or for ``regular_only`` its share of ``R = G − G0``:
    ``χ·I − (1 − χ)·G0 + ln W·I`` (``R_W = R_1 + ln W·I``, docs/channel_green.md §6; G0 in unit
    coordinates already carries the ln W). Coincident points (χ = 1) give the images alone:
    their G0 is the self-quadrature's. The logs of both images and of G0 are taken as one,
    ``½ ln(ρ_top² ρ_bot² / r²)`` (a third of the closed form's cost went to three logs)."""
    c = blend(abs(X), xa, xb)
    t11, t12, t21, t22, rt = _top_image(X, x2, s)
    b11, b12, b21, b22, rb = _top_image(X, -x2, -s)
    i11 = t11 + b11
    i12 = t12 - b12
    i21 = t21 - b21
    i22 = t22 + b22
    d = x2 - s
    r2 = X * X + d * d
    if regular_only:
        lg = 0.5 * math.log(rt * rb)
        r11 = c * (i11 + lg) + lnW
        r12 = c * i12
        r21 = c * i21
        r22 = c * (i22 + lg) + lnW
        if c < 1.0:
            g11, g12, g22 = stokeslet(X, d)
            r11 -= (1.0 - c) * g11
            r12 -= (1.0 - c) * g12
            r21 -= (1.0 - c) * g12
            r22 -= (1.0 - c) * g22
        return r11, r12, r21, r22
    if X == 0.0 and d == 0.0:
        lg = 0.5 * math.log(rt * rb)
        return c * (i11 + lg), c * i12, c * i21, c * (i22 + lg)
    inv = 1.0 / r2
    lg = 0.5 * math.log(rt * rb / r2)
    g12 = X * d * inv
    return (c * (i11 + lg + X * X * inv), c * (i12 + g12), c * (i21 + g12),
            c * (i22 + lg + d * d * inv))


@njit(inline="always", **_JIT)
def _green_unit(X, x2, s, lnW, regular_only, xa, xb, values, x0, y0, hx, hy, p, c, wbuf):
    """G (or R if ``regular_only``) of the channel of width W at unit coordinates |X| < xb."""
    r11, r12, r21, r22 = _closed_unit(X, x2, s, lnW, regular_only, xa, xb)
    f11, f12, f21, f22 = smooth_part(X, x2, s, values, x0, y0, hx, hy, p, c, wbuf)
    return r11 + f11, r12 + f12, r21 + f21, r22 + f22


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
def channel_pairs(x, y, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out):
    """``out[m] = G(x[m], y[m])`` in the channel of width W (``R = G − G0`` if ``regular_only``);
    pairs with |X|/W ≥ xb give 0."""
    wbuf = np.empty(3 * p)
    c = lagrange_coefficients(p)
    inv = 1.0 / W
    lnW = math.log(W)
    for m in range(x.shape[0]):
        X = (x[m, 0] - y[m, 0]) * inv
        if abs(X) >= xb:
            out[m, 0, 0] = 0.0
            out[m, 0, 1] = 0.0
            out[m, 1, 0] = 0.0
            out[m, 1, 1] = 0.0
            continue
        r11, r12, r21, r22 = _green_unit(X, x[m, 1] * inv, y[m, 1] * inv, lnW, regular_only,
                                         xa, xb, values, x0, y0, hx, hy, p, c, wbuf)
        if not regular_only and X == 0.0 and x[m, 1] == y[m, 1]:
            r11 = r12 = r21 = r22 = np.nan  # G is singular at x = y, as free_pairs says too
        out[m, 0, 0] = r11
        out[m, 0, 1] = r12
        out[m, 1, 0] = r21
        out[m, 1, 1] = r22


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
def channel_sum(tx, sx, w, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out,
                with_table=True):
    """``out[i] += Σ_j G(tx_i, sx_j)·w_j`` (``R = G − G0`` only if ``regular_only``); with
    ``with_table=False`` only the closed-form part (``_closed_unit``), for the grid path, which
    adds the tabulated part itself (``smooth_sum_grid``).

    Sources must be sorted by x1: each target visits only the window ``|x1 − y1| < xb·W``, so a
    long train costs time linear in its length.
    """
    wbuf = np.empty(3 * p)
    c = lagrange_coefficients(p)
    inv = 1.0 / W
    lnW = math.log(W)
    reach = xb * W
    for i in range(tx.shape[0]):
        u0 = 0.0
        u1 = 0.0
        x2 = tx[i, 1] * inv
        j0 = np.searchsorted(sx[:, 0], tx[i, 0] - reach)
        j1 = np.searchsorted(sx[:, 0], tx[i, 0] + reach, side="right")
        for j in range(j0, j1):
            X = (tx[i, 0] - sx[j, 0]) * inv
            if abs(X) >= xb:
                continue
            if with_table:
                r11, r12, r21, r22 = _green_unit(X, x2, sx[j, 1] * inv, lnW, regular_only, xa,
                                                 xb, values, x0, y0, hx, hy, p, c, wbuf)
            else:
                r11, r12, r21, r22 = _closed_unit(X, x2, sx[j, 1] * inv, lnW, regular_only, xa,
                                                  xb)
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
def scatter_block(sub, ti, si, out):
    """``out[2ti_k + a, 2si_l + b] = sub[2k + a, 2l + b]``: a block of points ``ti`` against
    points ``si`` into the matrix of all points (rows and columns interleaved). NumPy's
    ``out[np.ix_(rows, cols)] = sub`` took 0.29 ms of a 1.9 ms split W = 2 block here, this
    0.03 ms. Indices outside ``out`` raise IndexError (Numba checks no bounds: it would write
    past the matrix), a ``sub`` of another shape ValueError."""
    if sub.shape[0] != 2 * ti.shape[0] or sub.shape[1] != 2 * si.shape[0]:
        raise ValueError("scatter_block: sub must be (2 len(ti), 2 len(si))")
    for k in range(ti.shape[0]):
        if ti[k] < 0 or 2 * ti[k] + 1 >= out.shape[0]:
            raise IndexError("scatter_block: a target index lies outside out's rows")
    for m in range(si.shape[0]):
        if si[m] < 0 or 2 * si[m] + 1 >= out.shape[1]:
            raise IndexError("scatter_block: a source index lies outside out's columns")
    for k in range(ti.shape[0]):
        r = 2 * ti[k]
        for c in range(2):
            row = out[r + c]
            src = sub[2 * k + c]
            for m in range(si.shape[0]):
                q = 2 * si[m]
                row[q] = src[2 * m]
                row[q + 1] = src[2 * m + 1]


@njit(inline="always", **_JIT)
def _store(out, i, j, r11, r12, r21, r22):
    """The 2×2 tensor of pair (i, j) into a matrix with interleaved rows and columns."""
    out[2 * i, 2 * j] = r11
    out[2 * i, 2 * j + 1] = r12
    out[2 * i + 1, 2 * j] = r21
    out[2 * i + 1, 2 * j + 1] = r22


@njit(**_JIT)
def channel_matrix(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out):
    """``out[2i+a, 2j+b] = G_ab(tx_i, sx_j)`` (or ``R_ab`` if ``regular_only``)."""
    wbuf = np.empty(3 * p)
    c = lagrange_coefficients(p)
    inv = 1.0 / W
    lnW = math.log(W)
    for i in range(tx.shape[0]):
        x2 = tx[i, 1] * inv
        for j in range(sx.shape[0]):
            X = (tx[i, 0] - sx[j, 0]) * inv
            r11 = r12 = r21 = r22 = 0.0
            if abs(X) < xb:
                r11, r12, r21, r22 = _green_unit(X, x2, sx[j, 1] * inv, lnW, regular_only, xa,
                                                 xb, values, x0, y0, hx, hy, p, c, wbuf)
            _store(out, i, j, r11, r12, r21, r22)


@njit(**_JIT)
def free_self_matrix(x, speed, tangent, kress, four_sin2, M, out):
    """The free-space self block of a closed curve's single layer, Kress-weighted, times 4π
    (``potentials.self_matrix``; docs/quadrature.md, "Self"): for target rows ``i < M``,

        out[2i+a, 2j+b] = |X′_j| [(−½ kress[(i−j) mod N] − ½ h ln(r²/4sin²)) δ_ab + h r_a r_b/r²],

    ``h = 2π/N``, ``r = x_i − x_j``, ``4sin²`` of half the parameter gap (``four_sin2[(i−j) mod
    N]``), with the diagonal limits ``ln(r²/4sin²) → 2 ln|X′_i|`` and ``r r/r² → t t``. NumPy twin:
    ``potentials.free_self_matrix_reference``."""
    N = x.shape[0]
    h = 2.0 * math.pi / N
    for i in range(M):
        for j in range(N):
            k = (i - j) % N
            if k == 0:
                lg = 2.0 * math.log(speed[i])
                r11 = tangent[i, 0] * tangent[i, 0]
                r12 = tangent[i, 0] * tangent[i, 1]
                r22 = tangent[i, 1] * tangent[i, 1]
            else:
                rx = x[i, 0] - x[j, 0]
                ry = x[i, 1] - x[j, 1]
                r2 = rx * rx + ry * ry
                lg = math.log(r2 / four_sin2[k])
                inv = 1.0 / r2
                r11 = rx * rx * inv
                r12 = rx * ry * inv
                r22 = ry * ry * inv
            w = speed[j]
            sc = -0.5 * kress[k] - 0.5 * h * lg
            out[2 * i, 2 * j] = w * (sc + h * r11)
            out[2 * i, 2 * j + 1] = w * h * r12
            out[2 * i + 1, 2 * j] = w * h * r12
            out[2 * i + 1, 2 * j + 1] = w * (sc + h * r22)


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


# ---- the smooth part through a grid: O(M + N) sums -------------------------------------------
# F(x1 − y1, x2, s) is analytic with radius ~W, so a sum over sources can go through a grid:
# spread each source's weight onto the p×p grid nodes around (y1, s) with Lagrange weights,
# convolve grid to grid with the tabulated values (grid-aligned: no interpolation, x1 nodes at
# multiples of the table's hx), and interpolate the result at the targets. The cost is
# (M + N)·p² plus (target nodes)·(source nodes), instead of M·N·p³; the images and G0 stay
# pairwise (closed forms, ~3 Stokeslets per pair).


@njit(inline="always", **_JIT)
def _x1_stencil(u, h, p):
    q = u / h
    i0 = int(math.floor(q)) - p // 2 + 1
    return i0, q - i0


@njit(**_JIT)
def _grid_weights(pts_x1, pts_x2, hx, y0, hy, ny, p, k0, a0, wk, wa):
    """Stencil starts (x1 index on the global grid, x2 index in the table) and weights."""
    c = lagrange_coefficients(p)
    for i in range(pts_x1.shape[0]):
        k, t = _x1_stencil(pts_x1[i], hx, p)
        k0[i] = k
        _lagrange(t, p, c, wk[i])
        a, ta = _stencil(pts_x2[i] - y0, hy, ny, p)
        a0[i] = a
        _lagrange(ta, p, c, wa[i])


@njit(**_JIT)
def smooth_sum_grid(tx, sx, w, W, xa, xb, values, x0, y0, hx, hy, p, out):
    """``out[i] += Σ_j F(tx_i, sx_j)·w_j`` (the tabulated smooth part only) through a grid."""
    inv = 1.0 / W
    M, N = tx.shape[0], sx.shape[0]
    ny = values.shape[1]
    ghost = int(round(-x0 / hx))
    nxt = values.shape[0] - ghost  # table rows available for X ≥ 0
    # stencils of sources and targets, in unit coordinates
    ks = np.empty(N, np.int64)
    bs = np.empty(N, np.int64)
    wks = np.empty((N, p))
    wbs = np.empty((N, p))
    _grid_weights(sx[:, 0] * inv, sx[:, 1] * inv, hx, y0, hy, ny, p, ks, bs, wks, wbs)
    kt = np.empty(M, np.int64)
    at = np.empty(M, np.int64)
    wkt = np.empty((M, p))
    wat = np.empty((M, p))
    _grid_weights(tx[:, 0] * inv, tx[:, 1] * inv, hx, y0, hy, ny, p, kt, at, wkt, wat)
    # spread the sources
    l_lo, l_hi = ks.min(), ks.max() + p
    b_lo, b_hi = bs.min(), bs.max() + p
    q = np.zeros((l_hi - l_lo, b_hi - b_lo, 2))
    for j in range(N):
        for i in range(p):
            for k in range(p):
                wt = wks[j, i] * wbs[j, k]
                q[ks[j] - l_lo + i, bs[j] - b_lo + k, 0] += wt * w[j, 0]
                q[ks[j] - l_lo + i, bs[j] - b_lo + k, 1] += wt * w[j, 1]
    # grid to grid on the target nodes
    k_lo, k_hi = kt.min(), kt.max() + p
    a_lo, a_hi = at.min(), at.max() + p
    v = np.zeros((k_hi - k_lo, a_hi - a_lo, 2))
    dmax = int(math.floor(xb / hx)) + p  # F = G < tol beyond xb: node pairs farther are skipped
    for kk in range(k_hi - k_lo):
        for ll in range(l_hi - l_lo):
            d = (kk + k_lo) - (ll + l_lo)
            sg = 1.0
            if d < 0:
                d = -d
                sg = -1.0
            if d > dmax or d + ghost >= nxt + ghost:
                continue
            row = d + ghost
            for aa in range(a_hi - a_lo):
                a = aa + a_lo
                u0 = 0.0
                u1 = 0.0
                for bb in range(b_hi - b_lo):
                    b = bb + b_lo
                    q0 = q[ll, bb, 0]
                    q1 = q[ll, bb, 1]
                    u0 += values[row, a, b, 0] * q0 + sg * values[row, a, b, 1] * q1
                    u1 += sg * values[row, a, b, 2] * q0 + values[row, a, b, 3] * q1
                v[kk, aa, 0] += u0
                v[kk, aa, 1] += u1
    # interpolate at the targets
    for i in range(M):
        u0 = 0.0
        u1 = 0.0
        for m in range(p):
            for n in range(p):
                wt = wkt[i, m] * wat[i, n]
                u0 += wt * v[kt[i] - k_lo + m, at[i] - a_lo + n, 0]
                u1 += wt * v[kt[i] - k_lo + m, at[i] - a_lo + n, 1]
        out[i, 0] += u0
        out[i, 1] += u1



@njit(inline="always", **_JIT)
def _matrix_fast(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out):
    """``channel_matrix_fast`` for a table order ``p`` that the caller passes as a constant."""
    inv = 1.0 / W
    lnW = math.log(W)
    M, N = tx.shape[0], sx.shape[0]
    nx, ny = values.shape[0], values.shape[1]
    c = lagrange_coefficients(p)
    # sources: s stencils, shared by every target
    bs = np.empty(N, np.int64)
    wbs = np.empty((N, p))
    for j in range(N):
        b, tb = _stencil(sx[j, 1] * inv - y0, hy, ny, p)
        bs[j] = b
        _lagrange(tb, p, c, wbs[j])
    b_lo = bs.min()
    nb = bs.max() + p - b_lo
    ne = 4 * nb  # a row of T: (s, component) flattened
    e0 = 4 * b_lo
    T = np.empty((nx, ne))
    flat = values.reshape(nx, ny, 4 * ny)
    wa = np.empty(p)
    wx = np.empty(p)
    acc = np.empty(4 * p)
    for i in range(M):
        x2 = tx[i, 1] * inv
        a0, ta = _stencil(x2 - y0, hy, ny, p)
        _lagrange(ta, p, c, wa)
        # rows this target needs
        amin = np.inf
        amax = 0.0
        for j in range(N):
            aX = abs((tx[i, 0] - sx[j, 0]) * inv)
            if aX < xb:
                amin = min(amin, aX)
                amax = max(amax, aX)
        if amin == np.inf:
            for j in range(N):
                out[2 * i, 2 * j] = 0.0
                out[2 * i, 2 * j + 1] = 0.0
                out[2 * i + 1, 2 * j] = 0.0
                out[2 * i + 1, 2 * j + 1] = 0.0
            continue
        k_lo, _ = _stencil(amin - x0, hx, nx, p)
        k_hi, _ = _stencil(amax - x0, hx, nx, p)
        k_hi += p
        for k in range(k_lo, k_hi):
            # through row views: indexed as flat[k, a0 + a, e0 + e], the loops did not
            # vectorise (10.3 against 3.8 us per target of a W = 2 near-contact block; 128 x 128
            # blocks at W = 2-20 2.0-3.4x faster, medians 2.3-2.6)
            Tk = T[k]
            for e in range(ne):
                Tk[e] = 0.0
            for a in range(p):
                w = wa[a]
                row = flat[k, a0 + a, e0:e0 + ne]
                for e in range(ne):
                    Tk[e] += w * row[e]
        for j in range(N):
            X = (tx[i, 0] - sx[j, 0]) * inv
            r11 = r12 = r21 = r22 = 0.0
            if abs(X) < xb:
                s = sx[j, 1] * inv
                r11, r12, r21, r22 = _closed_unit(X, x2, s, lnW, regular_only, xa, xb)
                sg = 1.0
                if X < 0.0:
                    sg = -1.0
                k0, tk = _stencil(sg * X - x0, hx, nx, p)
                _lagrange(tk, p, c, wx)
                base = 4 * (bs[j] - b_lo)
                for e in range(4 * p):
                    acc[e] = 0.0
                for m in range(p):
                    wm = wx[m]
                    row = T[k0 + m, base:base + 4 * p]
                    for e in range(4 * p):
                        acc[e] += wm * row[e]
                f0 = 0.0
                f1 = 0.0
                f2 = 0.0
                f3 = 0.0
                for n in range(p):
                    w = wbs[j, n]
                    f0 += w * acc[4 * n]
                    f1 += w * acc[4 * n + 1]
                    f2 += w * acc[4 * n + 2]
                    f3 += w * acc[4 * n + 3]
                r11 += f0
                r12 += sg * f1
                r21 += sg * f2
                r22 += f3
            _store(out, i, j, r11, r12, r21, r22)


# ---- the smooth part of a dense block in low rank ----------------------------------------------
# F(x1 − y1, x2, s) is analytic in each variable; its nearest singularities (docs/channel_green.md
# §6) are the second images, at x2 − s = ±2 and, for fixed x2 and s, at X = ±i(2 − |x2 − s|) in
# unit coordinates. Over a target box (x1, x2) and a source box (y1, s) that are small against that
# distance, a tensor Chebyshev interpolant in each of the four variables separates it:
#     F(x_i, y_j) ≈ Σ_{p,q} U_ip K_pq V_jq,   K_pq = F at node pairs (from the table),
# so a block costs two matrix products of rank r = n1·n2 per side (BLAS) instead of p²-point table
# sums per pair: worth it when r is well below the block's sizes (W ≳ 6 at 128 nodes; not at W = 2,
# where a particle fills the channel and r > 200).

LOWRANK_TOL = 1e-9
"""Target error of the low-rank smooth part of dense blocks (``channel_matrix_fast``), absolute in
the units of G: below the 1e-8 the fast path is held to against the reference, and near the
table's own 4e-10. 0 disables the low-rank path."""
LOWRANK_CONSTANT = 50.0
"""Error ≈ C·ρ^(−n) per variable (ρ of the Bernstein ellipse to the nearest singularity, n nodes):
fits of the measured block errors gave C ≈ 20–35 at W = 6 and ≈ 50 at W = 20; the larger is used.
With it the block errors are ≤ 1.2e-9 against the pairwise path from W = 2 to 20 (scratch runs;
``benchmarks/kernels.py``'s ``block_throughput`` reports them), against the 1e-8 the fast path is
held to; C = 200 gave ≤ 4e-10 and blocks 20–30 % dearer at W = 6."""
# The planner's time models of the two table paths (ns; one thread), linear in the counts of
# ``plan_counts``, fitted by benchmarks/cost_models.py to the times of the 120 blocks a step
# builds (vesicles of 32-128 nodes, W = 2-20; results/cost_models.json: the fit, its errors, and
# how much slower than the fastest the picked path is). Only their ratios to each other and to
# ``greens.modes.cost_ns`` choose a path. Fits on 2026-12-25 (the fastest of 9 rounds per
# block) gave 119-131, 0.10-0.15, 14-17, 0.23-0.32 and 0.054-0.080 (the host's speed moves
# them together); the values below, set from an earlier fit, picked a path more than 10 %
# slower than the fastest in 1-2 of the 120 blocks in four runs (31-56 % at worst: small
# W = 12 blocks where the low-rank and mode paths are within 1.3x), against 0-3 for each run's
# own fit (a least-squares fit of times is not a fit of the choices) and 13-17 (2.1-2.3x at
# worst) for the models these replace.
PRE_PAIR_NS = 110.0
"""Precontracted path, per pair: the closed form, the X stencil and the ``p × 4p`` sum."""
PRE_ROW_NS = 0.10
"""Precontracted path, per multiply-add of its per-target contraction (rows × (s, component)
run × p)."""
LOWRANK_PAIR_NS = 13.0
"""Low-rank path, per pair: the closed form and the copy of the smooth part."""
LOWRANK_LOOP_NS = 0.20
"""Low-rank path, per multiply-add of the loops that build the node-pair kernel and the two
interpolation matrices."""
LOWRANK_BLAS_NS = 0.06
"""Low-rank path, per multiply-add of its two BLAS products."""
_LOWRANK_MAX = 24  # nodes per variable; beyond it the block is not low rank at any useful size


@njit(**_JIT)
def chebyshev_count(half, dist, tol):
    """Chebyshev nodes for an interval of half-length ``half`` whose function is analytic to a
    distance ``dist`` from it (the worst case, off its middle): ρ = b + √(1 + b²), b = dist/half,
    n = log(C/tol)/log ρ. One node for a point-like box."""
    if half <= 1e-14:
        return 1
    b = dist / half
    rho = b + math.sqrt(1.0 + b * b)
    n = int(math.ceil(math.log(LOWRANK_CONSTANT / tol) / math.log(rho)))
    if n < 2:
        n = 2
    return n


@njit(**_JIT)
def _box(pts, inv):
    lo1 = hi1 = pts[0, 0] * inv
    lo2 = hi2 = pts[0, 1] * inv
    for i in range(1, pts.shape[0]):
        lo1 = min(lo1, pts[i, 0] * inv)
        hi1 = max(hi1, pts[i, 0] * inv)
        lo2 = min(lo2, pts[i, 1] * inv)
        hi2 = max(hi2, pts[i, 1] * inv)
    return lo1, hi1, lo2, hi2


@njit(**_JIT)
def chebyshev_nodes(lo, hi, n, out):
    """First-kind Chebyshev points of ``[lo, hi]`` (the midpoint for ``n = 1``)."""
    for k in range(n):
        out[k] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * math.cos((2 * k + 1) * math.pi / (2 * n))


@njit(**_JIT)
def chebyshev_basis(x, nodes, n, out):
    """Lagrange basis on ``nodes`` at ``x``, ``out[a] = Π_{l≠a}(x − x_l)/(x_a − x_l)`` (product
    form: exact at the nodes, no special case)."""
    for a in range(n):
        v = 1.0
        for m in range(n):
            if m != a:
                v *= (x - nodes[m]) / (nodes[a] - nodes[m])
        out[a] = v


@njit(**_JIT)
def _interpolation_matrix(pts, inv, nodes1, nodes2, out):
    """``out[i, a·n2 + b] = L_a(x1_i) L_b(x2_i)`` (unit coordinates)."""
    n1, n2 = nodes1.shape[0], nodes2.shape[0]
    l1 = np.empty(n1)
    l2 = np.empty(n2)
    for i in range(pts.shape[0]):
        chebyshev_basis(pts[i, 0] * inv, nodes1, n1, l1)
        chebyshev_basis(pts[i, 1] * inv, nodes2, n2, l2)
        for a in range(n1):
            for b in range(n2):
                out[i, a * n2 + b] = l1[a] * l2[b]


@njit(**_JIT)
def plan_counts(tx, sx, W, xb, hx, hy, p, tol):
    """What the two table paths of a block cost, counted: ``(n1t, n2t, n1s, n2s)``, the
    low-rank path's Chebyshev nodes (``n1t = 0`` if the block is not low rank at ``tol``), then
    the precontracted path's multiply-adds of its per-target contraction, and the low-rank
    path's multiply-adds in loops and in BLAS (inf if not low rank). Both paths also cost per
    pair (``M·N``)."""
    inv = 1.0 / W
    M, N = tx.shape[0], sx.shape[0]
    t1lo, t1hi, t2lo, t2hi = _box(tx, inv)
    s1lo, s1hi, s2lo, s2hi = _box(sx, inv)
    # nearest singularity of F: the second images, at |x2 − s| = 2 (and X = ±i(2 − |x2 − s|))
    gap = max(t2hi - s2lo, s2hi - t2lo)
    dist = 2.0 - gap
    Xlo = t1lo - s1hi
    Xhi = t1hi - s1lo
    rows = (Xhi - Xlo) / hx + p
    ne = 4.0 * ((s2hi - s2lo) / hy + p)
    pre_rows = M * min(rows, xb / hx + p) * ne * p
    if dist <= 0.0 or tol <= 0.0:
        return 0, 0, 0, 0, pre_rows, np.inf, np.inf
    n1t = chebyshev_count(0.5 * (t1hi - t1lo), dist, tol)
    n2t = chebyshev_count(0.5 * (t2hi - t2lo), dist, tol)
    n1s = chebyshev_count(0.5 * (s1hi - s1lo), dist, tol)
    n2s = chebyshev_count(0.5 * (s2hi - s2lo), dist, tol)
    if max(max(n1t, n2t), max(n1s, n2s)) > _LOWRANK_MAX:
        return 0, 0, 0, 0, pre_rows, np.inf, np.inf
    rt, rs = n1t * n2t, n1s * n2s
    na = (t2hi - t2lo) / hy + p
    build = (rows * na * n2s * 4.0 * p + rows * n2t * n2s * 4.0 * p
             + n1t * n1s * n2t * n2s * 4.0 * p)
    return (n1t, n2t, n1s, n2s, pre_rows, build + 4.0 * (M * rt + N * rs),
            4.0 * min(rt * N * (M + rs), M * rs * (rt + N)))


@njit(**_JIT)
def lowrank_plan(tx, sx, W, xb, hx, hy, p, tol):
    """Node counts ``(n1t, n2t, n1s, n2s)`` of the low-rank smooth part of a block, and the
    estimated times (ns, the models above over ``plan_counts``) of the low-rank and the
    precontracted paths. ``n1t = 0`` (and an infinite low-rank time) if the block is not low
    rank at ``tol``."""
    n1t, n2t, n1s, n2s, pre_rows, lr_loops, lr_blas = plan_counts(tx, sx, W, xb, hx, hy, p, tol)
    pairs = float(tx.shape[0]) * sx.shape[0]
    fast = PRE_PAIR_NS * pairs + PRE_ROW_NS * pre_rows
    if n1t == 0:
        return 0, 0, 0, 0, np.inf, fast
    lowrank = LOWRANK_PAIR_NS * pairs + LOWRANK_LOOP_NS * lr_loops + LOWRANK_BLAS_NS * lr_blas
    return n1t, n2t, n1s, n2s, lowrank, fast


@njit(**_JIT)
def smooth_lowrank(tx, sx, W, xb, values, x0, y0, hx, hy, p, n1t, n2t, n1s, n2s):
    """The tabulated smooth part ``F`` of the block, ``C[c, i, j]`` for components c = (11, 12,
    21, 22), by Chebyshev interpolation on the boxes of ``tx`` and ``sx`` (``n1·n2`` nodes per
    side, see ``lowrank_plan``): the kernel matrix K at the node pairs from the table, then
    ``U K Vᵀ`` by two BLAS products. Entries with ``|X| ≥ xb`` are left to the caller (F = G
    < tol there; K is 0 at such node pairs)."""
    inv = 1.0 / W
    M, N = tx.shape[0], sx.shape[0]
    nx, ny = values.shape[0], values.shape[1]
    c = lagrange_coefficients(p)
    t1lo, t1hi, t2lo, t2hi = _box(tx, inv)
    s1lo, s1hi, s2lo, s2hi = _box(sx, inv)
    a1 = np.empty(n1t)
    a2 = np.empty(n2t)
    b1 = np.empty(n1s)
    b2 = np.empty(n2s)
    chebyshev_nodes(t1lo, t1hi, n1t, a1)
    chebyshev_nodes(t2lo, t2hi, n2t, a2)
    chebyshev_nodes(s1lo, s1hi, n1s, b1)
    chebyshev_nodes(s2lo, s2hi, n2s, b2)
    # table stencils of the x2 and s nodes
    ia = np.empty(n2t, np.int64)
    wa = np.empty((n2t, p))
    for b in range(n2t):
        i0, t = _stencil(a2[b] - y0, hy, ny, p)
        ia[b] = i0
        _lagrange(t, p, c, wa[b])
    ib = np.empty(n2s, np.int64)
    wb = np.empty((n2s, p))
    for d in range(n2s):
        i0, t = _stencil(b2[d] - y0, hy, ny, p)
        ib[d] = i0
        _lagrange(t, p, c, wb[d])
    # X stencils of the node pairs (|X|, with the parity sign of the 12, 21 components)
    kx = np.empty((n1t, n1s), np.int64)
    wx = np.empty((n1t, n1s, p))
    sgn = np.empty((n1t, n1s))
    klo = nx
    khi = 0
    for a in range(n1t):
        for e in range(n1s):
            X = a1[a] - b1[e]
            sg = -1.0 if X < 0.0 else 1.0
            k0, t = _stencil(sg * X - x0, hx, nx, p)
            kx[a, e] = k0
            _lagrange(t, p, c, wx[a, e])
            sgn[a, e] = 0.0 if abs(X) >= xb else sg
            klo = min(klo, k0)
            khi = max(khi, k0 + p)
    nr = khi - klo
    amin = ia.min()
    na = ia.max() + p - amin
    # contract s, then x2, on the X rows the node pairs need: Q[k, b, d, c]
    P = np.empty((nr, na, n2s, 4))
    for k in range(nr):
        for r in range(na):
            for d in range(n2s):
                q0 = q1 = q2 = q3 = 0.0
                for m in range(p):
                    w = wb[d, m]
                    q0 += w * values[klo + k, amin + r, ib[d] + m, 0]
                    q1 += w * values[klo + k, amin + r, ib[d] + m, 1]
                    q2 += w * values[klo + k, amin + r, ib[d] + m, 2]
                    q3 += w * values[klo + k, amin + r, ib[d] + m, 3]
                P[k, r, d, 0] = q0
                P[k, r, d, 1] = q1
                P[k, r, d, 2] = q2
                P[k, r, d, 3] = q3
    nq = n2s * 4
    Q = np.zeros((nr, n2t, nq))
    Pf = P.reshape(nr, na, nq)
    for k in range(nr):
        for b in range(n2t):
            Qkb = Q[k, b]  # row views vectorise (``_matrix_fast``)
            for r in range(p):
                w = wa[b, r]
                row = Pf[k, ia[b] - amin + r]
                for e in range(nq):
                    Qkb[e] += w * row[e]
    # K at the node pairs, in the layout of the products: K[c, a·n2t + b, e·n2s + d]
    rt = n1t * n2t
    rs = n1s * n2s
    K = np.zeros((4, rt, rs))
    acc = np.empty((n2t, nq))
    for a in range(n1t):
        for e in range(n1s):
            sg = sgn[a, e]
            if sg == 0.0:
                continue
            k0 = kx[a, e] - klo
            acc[:, :] = 0.0
            for m in range(p):
                w = wx[a, e, m]
                for b in range(n2t):
                    accb = acc[b]
                    row = Q[k0 + m, b]
                    for f in range(nq):
                        accb[f] += w * row[f]
            for b in range(n2t):
                for d in range(n2s):
                    K[0, a * n2t + b, e * n2s + d] = acc[b, 4 * d]
                    K[1, a * n2t + b, e * n2s + d] = sg * acc[b, 4 * d + 1]
                    K[2, a * n2t + b, e * n2s + d] = sg * acc[b, 4 * d + 2]
                    K[3, a * n2t + b, e * n2s + d] = acc[b, 4 * d + 3]
    U = np.empty((M, rt))
    _interpolation_matrix(tx, inv, a1, a2, U)
    V = np.empty((N, rs))
    _interpolation_matrix(sx, inv, b1, b2, V)
    Vt = np.ascontiguousarray(V.T)
    C = np.empty((4, M, N))
    # into C[m] in place: ``C[m] = np.dot(…)`` made Numba compile the error message of a slice
    # assignment (its string formatting), 7.5 of this kernel's 21.7 s of compile
    if M * rs * (rt + N) < rt * N * (rs + M):
        # (U K) Vᵀ, the cheaper order when the targets are fewer than the rank: a mirror half's
        # 33 rows against 72 nodes, 1.6e6 multiply-adds against 2.3e6 (these products
        # 1.17-1.34x faster, side by side)
        UK = np.empty((M, rs))
        for m in range(4):
            np.dot(U, K[m], UK)
            np.dot(UK, Vt, C[m])
        return C
    KV = np.dot(K.reshape(4 * rt, rs), Vt)  # (4 rt, N)
    for m in range(4):
        np.dot(U, KV[m * rt:(m + 1) * rt], C[m])
    return C


@njit(**_JIT)
def _matrix_lowrank(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out, n1t, n2t,
                    n1s, n2s):
    """``channel_matrix_fast`` with the smooth part from ``smooth_lowrank``; the closed-form part
    stays pair by pair."""
    C = smooth_lowrank(tx, sx, W, xb, values, x0, y0, hx, hy, p, n1t, n2t, n1s, n2s)
    inv = 1.0 / W
    lnW = math.log(W)
    for i in range(tx.shape[0]):
        x2 = tx[i, 1] * inv
        for j in range(sx.shape[0]):
            X = (tx[i, 0] - sx[j, 0]) * inv
            r11 = r12 = r21 = r22 = 0.0
            if abs(X) < xb:
                r11, r12, r21, r22 = _closed_unit(X, x2, sx[j, 1] * inv, lnW, regular_only, xa,
                                                  xb)
                r11 += C[0, i, j]
                r12 += C[1, i, j]
                r21 += C[2, i, j]
                r22 += C[3, i, j]
            _store(out, i, j, r11, r12, r21, r22)


@njit(**_JIT)
def channel_matrix_fast(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out,
                        lowrank_tol=LOWRANK_TOL):
    """The same matrix as ``channel_matrix``, by the cheaper of two paths (``lowrank_plan``'s
    estimate):

    - low rank (``smooth_lowrank``): the smooth part by Chebyshev interpolation over the two
      point sets' boxes, to ``lowrank_tol`` (0: never), for blocks that are large against the
      rank the boxes need;
    - precontracted (``_matrix_fast``): the table's x2 interpolation done once per target (over
      the rows and s-columns its sources need) instead of once per pair, p² instead of p³ table
      reads per pair. The per-pair sum runs over the contiguous (s, component) run of each X row,
      so that it vectorises (measured: 162 → 127 ns per pair at W = 20). The default order 8 is
      compiled with it as a constant: with a run-time order (any other table) the same loops took
      twice as long (256 ns)."""
    n1t, n2t, n1s, n2s, cost_lowrank, cost_fast = lowrank_plan(tx, sx, W, xb, hx, hy, p,
                                                               lowrank_tol)
    if n1t > 0 and cost_lowrank < cost_fast:
        _matrix_lowrank(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out, n1t, n2t,
                        n1s, n2s)
    elif p == 8:
        _matrix_fast(tx, sx, W, xa, xb, values, x0, y0, hx, hy, 8, regular_only, out)
    else:
        _matrix_fast(tx, sx, W, xa, xb, values, x0, y0, hx, hy, p, regular_only, out)


# ---- one compiled signature per kernel -----------------------------------------------------------
# Numba compiles a kernel once per argument signature, and an array's write flag is part of it:
# a Curve's nodes are read-only, a scratch array is not, and an omitted default is a type of its
# own. Called with every mix, the kernels compiled 50 signatures in the test suite where 23 do,
# each of the large ones seconds of compile time on first use (in the explorer too). Python calls
# therefore go through ``_one_signature``; jitted code calls the private ``_jit`` originals.

_PUBLIC = ("free_pairs", "channel_pairs", "free_sum", "channel_sum", "free_matrix",
           "channel_matrix", "channel_matrix_fast", "free_self_matrix", "min_distance",
           "smooth_sum_grid", "scatter_block")


def _one_signature(kernel):
    """``kernel`` called with every input array C-contiguous and writable (a read-only or
    strided one is copied: O(N) against the kernel's O(MN) work) and every default passed, so
    that each call has the same Numba signature. The output ``out`` is written in place, so it
    must already be so: anything else is refused rather than copied (the copy would take the
    results away). The jitted original stays as ``_jit``."""
    import functools
    import inspect

    sig = inspect.signature(kernel.py_func)
    names = list(sig.parameters)
    defaults = tuple(p.default for p in sig.parameters.values())
    out_at = names.index("out")

    def canonical(a):
        if type(a) is np.ndarray and not (a.flags.writeable and a.flags.c_contiguous):
            return np.array(a, order="C")
        return a

    @functools.wraps(kernel.py_func)
    def call(*args, **kwargs):
        if kwargs:
            bound = sig.bind(*args, **kwargs)  # a TypeError names a bad or repeated keyword
            bound.apply_defaults()
            full = list(bound.args)
        else:
            full = list(args) + list(defaults[len(args):])
            if len(full) > len(names) or any(a is inspect.Parameter.empty for a in full):
                sig.bind(*args)  # raises the TypeError
        out = full[out_at]
        if not (type(out) is np.ndarray and out.flags.writeable and out.flags.c_contiguous):
            raise ValueError(f"{kernel.__name__}: out must be a writable C-contiguous array "
                             "(its results are written in place), got "
                             f"{type(out).__name__}" + (
                                 f" with flags writeable={out.flags.writeable}, "
                                 f"c_contiguous={out.flags.c_contiguous}"
                                 if isinstance(out, np.ndarray) else ""))
        return kernel(*[a if i == out_at else canonical(a) for i, a in enumerate(full)])

    call._jit = kernel  # type: ignore[attr-defined]
    return call


for _name in _PUBLIC:
    globals()[_name] = _one_signature(globals()[_name])
