"""The channel Green's function as a sum of Papkovich–Fadle modes, for blocks of separated points.

For ``X = x1 − y1 > 0`` in the unit channel (walls at ``x2 = ±1/2``), closing the Fourier
integral of docs/channel_green.md §4 in ``Im k > 0`` gives (§5)

    G_ij(X, x2, s) = i Σ_n Res_n[R̂_ij] e^{i k_n X}
                   = Σ_n 2 Re[ i a_{n,i}(x2) b_{n,j}(s) e^{i k_n X} ],

the second sum over the poles with ``Re k_n > 0`` (those at ``−k̄_n`` give the complex
conjugates). The poles are the zeros of ``Δ_e = ½(sinh k + k)`` (ψ even in x2) and
``Δ_o = ½(sinh k − k)`` (odd). At a pole the 2×2 wall problem of §2 is singular, so its
residue has rank one: a mode shape of the target's height times a coefficient of the source's,

    a_{n,1} = Φ_n′(x2),  a_{n,2} = −i k_n Φ_n(x2),  Φ_n = v0 cosh(k x2) + v1 x2 sinh(k x2) (even),
                                                 Φ_n = v0 sinh(k x2) + v1 x2 cosh(k x2) (odd),
    b_{n,j}(s) = (D_{j,0}(s) + t D_{j,1}(s)) / Δ′(k_n)   (times i for the x2-force, ψ = iφ),

with ``(v0, v1)`` the first column of the adjugate of the wall matrix and ``t`` the ratio of its
second column to its first, and ``D_j`` the wall data of §2 (the ``(P, Q)`` of the pole's parity).
This is the full ``G`` (images and Stokeslet included): the series converges like
``e^{−Im k_n X}``, ``Im k_n ≈ 2πn ∓ π/2``, fast when the points are apart along the channel and not
at all at ``X = 0``. In width ``W`` the full ``G`` is scale-free, ``G_W(x, y) = G_1(x/W, y/W)``
(the ``ln W`` of ``R_W`` cancels that of ``G0``).

A dense block between two point sets whose x1 ranges do not overlap is then a sum of rank-one
terms, separable in target and source: one matrix product of rank ``2n`` (``modes_matrix``)
instead of a table interpolation per pair. ``series`` is the pure-NumPy reference; both are
checked against ``channel_green_reference`` in tests/test_modes.py.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from .elementary import exp, sincos
from .fourier import H
from .kernels import _JIT, _one_signature, lowrank_plan, scatter_block, stokeslet

_scatter = scatter_block._jit  # the jitted kernel: called from jitted code

MODES_MAX = 128
"""Most modes (both parities) a block may use: ``Im k`` up to ~400, enough for 1e-9 at a gap of
~0.1 W along the channel; past ~60 modes the table paths are cheaper anyway (``cost_ns``)."""
POINT_MODE_NS = 16.0
PAIR_NS = 1.9
PAIR_MODE_NS = 0.11
"""``cost_ns``'s model of ``modes_matrix`` (ns, one thread): the factors per point and mode, the
output's writes per pair, and the product's multiply-adds per pair and mode. Fitted by
benchmarks/cost_models.py (results/cost_models.json) with the table paths' models
(``kernels.PRE_PAIR_NS`` …), to which only their ratio matters: within 62–75 % (rms 17–24 %)
over the blocks a step builds, in four runs on 2026-12-25."""
GROWTH_MAX = 300.0
"""Largest ``Im k · x1`` (``e^{300}``, far below double's ``e^{709}``) that ``split_modes_matrix``
lets a target factor grow to on the sources' side of its phase origin."""
_AMPLITUDE_GRID = 41  # heights per side on which each mode's amplitude is bounded


def _pole(m: int, parity: int) -> complex:
    """The m-th zero (m ≥ 1) in the first quadrant of ``sinh z + z`` (parity +1) or
    ``sinh z − z`` (−1), by Newton from the asymptote ``z ≈ ln(2 Im z) + i(2πm ∓ π/2)``."""
    im = 2.0 * math.pi * m - parity * 0.5 * math.pi
    z = complex(math.log(2.0 * im), im)
    for _ in range(60):
        dz = (cmath.sinh(z) + parity * z) / (cmath.cosh(z) + parity)
        z -= dz
        if abs(dz) <= 1e-15 * abs(z):
            return z
    raise RuntimeError(f"Newton did not converge on pole {m} of parity {parity}")  # not seen


@dataclass(frozen=True)
class ModeTable:
    """The first ``MODES_MAX`` modes, ordered by decay rate ``Im k`` (parities interleaved)."""

    k: np.ndarray          # complex poles
    parity: np.ndarray     # +1 even, −1 odd (float, for Numba)
    v0: np.ndarray         # mode shape coefficients (complex)
    v1: np.ndarray
    t: np.ndarray          # adjugate's column ratio (complex)
    dD: np.ndarray         # Δ′(k_n) (complex)
    amplitude: np.ndarray  # max over heights and components of |2 a_{n,i} b_{n,j}|
    rate: np.ndarray       # Im k_n: each mode's decay rate along the unit channel

    @property
    def args(self):
        return self.k, self.parity, self.v0, self.v1, self.t, self.dD


def _mode_constants(k: complex, parity: int):
    ch, sh = cmath.cosh(k * H), cmath.sinh(k * H)
    if parity > 0:  # ψ = A cosh kx + B x sinh kx: rows ψ(h), ψ'(h)
        m12, m21, m22 = H * sh, k * sh, sh + k * H * ch
        dD = H * cmath.cosh(2 * k * H) + H
    else:           # ψ = C sinh kx + D x cosh kx
        m12, m21, m22 = H * ch, k * ch, ch + k * H * sh
        dD = H * cmath.cosh(2 * k * H) - H
    # the adjugate [[m22, −m12], [−m21, m11]] is v wᵀ at the pole: v its first column, w = (1, t)
    return m22, -m21, -m12 / m22, dD


def _shapes(k, parity, v0, v1, x2):
    """``(a_1, a_2)`` of one mode at heights ``x2`` (NumPy)."""
    kx = k * x2
    c, s = np.cosh(kx), np.sinh(kx)
    if parity > 0:
        phi, dphi = v0 * c + v1 * x2 * s, v0 * k * s + v1 * (s + kx * c)
    else:
        phi, dphi = v0 * s + v1 * x2 * c, v0 * k * c + v1 * (c + kx * s)
    return dphi, -1j * k * phi


def _coefficients(k, parity, t, dD, s):
    """``(b_1, b_2)`` of one mode at source heights ``s`` (NumPy): the wall data of
    docs/channel_green.md §2 with κ → k, split by parity, through the adjugate's row."""
    a, b = H - s, H + s
    ea, eb = np.exp(-k * a), np.exp(-k * b)
    pi = math.pi
    out = []
    for Pp, Pm, Qp, Qm in ((-pi * a * ea / k, pi * b * eb / k, -pi * ea * (1 / k - a),
                            -pi * eb * (1 / k - b)),
                           (-pi * ea * (1 / k + a) / k, -pi * eb * (1 / k + b) / k, pi * a * ea,
                            -pi * b * eb)):
        if parity > 0:
            d0, d1 = 0.5 * (Pp + Pm), 0.5 * (Qp - Qm)
        else:
            d0, d1 = 0.5 * (Pp - Pm), 0.5 * (Qp + Qm)
        out.append((d0 + t * d1) / dD)
    return out[0], 1j * out[1]


@lru_cache(maxsize=1)
def mode_table() -> ModeTable:
    """The modes of the unit channel (computed once: a few ms)."""
    half = MODES_MAX // 2 + 1
    poles = sorted([(_pole(m, p), p) for m in range(1, half + 1) for p in (1, -1)],
                   key=lambda zp: zp[0].imag)[:MODES_MAX]
    h = np.linspace(-H, H, _AMPLITUDE_GRID)
    names = ("k", "parity", "v0", "v1", "t", "dD", "amplitude")
    cols: dict[str, list] = {name: [] for name in names}
    for k, p in poles:
        v0, v1, t, dD = _mode_constants(k, p)
        a = _shapes(k, p, v0, v1, h)
        b = _coefficients(k, p, t, dD, h)
        amp = max(float(np.abs(np.outer(ai, bj)).max()) for ai in a for bj in b)
        for name, v in zip(cols, (k, float(p), v0, v1, t, dD, 2.0 * amp), strict=True):
            cols[name].append(v)
    arrays = [np.array(cols[n], dtype=complex if n in ("k", "v0", "v1", "t", "dD") else float)
              for n in names]
    ks, par, v0s, v1s, ts, dDs, amps = arrays
    return ModeTable(k=ks, parity=par, v0=v0s, v1=v1s, t=ts, dD=dDs, amplitude=amps,
                     rate=np.ascontiguousarray(ks.imag))


def mode_count(gap: float, tol: float) -> int:
    """Modes needed for ``|error| ≤ tol`` (in the units of G) when every pair is at least ``gap``
    apart along the unit channel: the smallest n whose tail, bounded mode by mode by the
    amplitudes and ``e^{−Im k·gap}`` (and past the table by a geometric series with the
    asymptotic spacing π, doubled: the amplitudes grow slowly with n), is below ``tol``. 0 if
    ``MODES_MAX`` modes do not reach it, and 0 if none is needed (``|G| < tol`` everywhere: the
    table paths drop such pairs at no cost)."""
    if not (gap > 0.0) or not (tol > 0.0):
        return 0
    m = mode_table()
    return int(_count(m.amplitude, m.rate, gap, tol))


@njit(**_JIT)
def _count(amplitude, rate, gap, tol):
    K = amplitude.shape[0]
    r = math.exp(-math.pi * gap)
    tail = 2.0 * amplitude[K - 1] * math.exp(-rate[K - 1] * gap) * r / (1.0 - r)
    if tail > tol:
        return 0
    for n in range(K - 1, -1, -1):
        grown = tail + amplitude[n] * math.exp(-rate[n] * gap)
        if grown > tol:
            return n + 1
        tail = grown
    return 0


@njit(**_JIT)
def cost_ns(M, N, n):
    """Estimated time of ``modes_matrix`` for an ``M × N`` block with ``n`` modes."""
    return M * N * (PAIR_NS + PAIR_MODE_NS * n) + POINT_MODE_NS * (M + N) * n


@njit(**_JIT)
def split_plan(tx, sx, W, xb, hx, hy, p, tol, amplitude, rate, gaps, margin, t_far, s_far):
    """For point sets whose ranges along the channel overlap a little (two particles nearly
    touching tip to tip), the cheapest split into the targets at least ``g`` short of every
    source (against all sources, by ``n1`` modes), the other targets against the sources at least
    ``g`` beyond them (``n2`` modes; 0 if there are none) and the rest (the table paths), over the
    gaps ``g`` (in W) of ``gaps``: ``(index of g, n1, n2)``, with the chosen split's far targets
    and far sources marked True in ``t_far`` and ``s_far``; or ``(-1, 0, 0)`` if no split is
    estimated ``margin`` times cheaper than one block by the table paths
    (``kernels.lowrank_plan``'s estimate). Targets "short of" the
    sources means on the side away from them: the sets are oriented by their means."""
    M, N = tx.shape[0], sx.shape[0]
    side = 1.0
    if tx[:, 0].mean() > sx[:, 0].mean():
        side = -1.0
    plan = lowrank_plan(tx, sx, W, xb, hx, hy, p, tol)
    best = min(plan[4], plan[5])
    bmin = np.inf
    for j in range(N):
        bmin = min(bmin, side * sx[j, 0])
    tf = np.empty(M, np.bool_)
    sf = np.empty(N, np.bool_)
    choice, c1, c2 = -1, 0, 0
    for gi in range(gaps.shape[0]):
        g = gaps[gi] * W
        n_far = 0
        far_max = -np.inf
        near_max = -np.inf
        for i in range(M):
            a = side * tx[i, 0]
            tf[i] = a <= bmin - g
            if tf[i]:
                n_far += 1
                far_max = max(far_max, a)
            else:
                near_max = max(near_max, a)
        if n_far == 0 or n_far == M:
            continue
        n1 = _count(amplitude, rate, (bmin - far_max) / W, tol)
        cost = cost_ns(n_far, N, n1)
        if n1 == 0 or cost >= margin * best:
            continue
        ns_far = 0
        sfar_min = np.inf
        for j in range(N):
            b = side * sx[j, 0]
            sf[j] = b >= near_max + g
            if sf[j]:
                ns_far += 1
                sfar_min = min(sfar_min, b)
        n2 = 0
        if ns_far > 0:
            n2 = _count(amplitude, rate, (sfar_min - near_max) / W, tol)
            if n2 == 0:
                continue
            cost += cost_ns(M - n_far, ns_far, n2)
        if cost >= margin * best or ns_far == N:
            continue
        plan = lowrank_plan(tx[~tf], sx[~sf], W, xb, hx, hy, p, tol)
        cost += min(plan[4], plan[5])
        if cost < margin * best:
            best = cost / margin
            choice, c1, c2 = gi, n1, n2
            t_far[:] = tf
            s_far[:] = sf
    return choice, c1, c2


def series(X, x2, s, n: int) -> np.ndarray:
    """Reference: ``G`` of the unit channel at ``X > 0`` from its first ``n`` modes, summed mode by
    mode in NumPy, shape ``(len(X), 2, 2)``."""
    X, x2, s = (np.asarray(v, dtype=float) for v in (X, x2, s))
    if np.any(X <= 0):
        raise ValueError(f"the mode series holds for X > 0 only; got min X = {X.min():g}")
    m = mode_table()
    if not 0 <= n <= len(m.k):
        raise ValueError(f"n = {n} modes: expected 0..{len(m.k)}")
    G = np.zeros(X.shape + (2, 2))
    for k, p, v0, v1, t, dD in zip(*(a[:n] for a in m.args), strict=True):
        a = _shapes(k, p, v0, v1, x2)
        b = _coefficients(k, p, t, dD, s)
        e = 2j * np.exp(1j * k * X)
        for i in range(2):
            for j in range(2):
                G[..., i, j] += np.real(a[i] * b[j] * e)
    return G


@njit(**_JIT)
def separation(tx, sx):
    """The gap along the channel between two point sets (positive: targets to the right, negative:
    to the left), or 0 if their x1 ranges overlap."""
    tlo = thi = tx[0, 0]
    for i in range(1, tx.shape[0]):
        tlo = min(tlo, tx[i, 0])
        thi = max(thi, tx[i, 0])
    slo = shi = sx[0, 0]
    for j in range(1, sx.shape[0]):
        slo = min(slo, sx[j, 0])
        shi = max(shi, sx[j, 0])
    if tlo > shi:
        return tlo - shi
    if slo > thi:
        return thi - slo
    return 0.0


@njit(**_JIT)
def _target_factors(tx, W, n, sg, mid, k, parity, v0, v1, U):
    """The targets' real rank-one factors of the first ``n`` modes into ``U`` (``2M × 2n``):
    mode m's ``a_{m,i}`` of target p in columns ``2m`` (real part) and ``2m + 1`` (minus the
    imaginary part), rows ``2p + i``; ``x1`` measured by ``sg`` from ``mid``.

    Written for the vectoriser: mode by mode, the inner loop runs over the targets in real
    arithmetic, with ``elementary.exp`` and ``sincos`` and the parity as a blend, into
    contiguous rows that are then copied into ``U``. Point by point, with the modes inner (22 at
    W = 2: too short a loop to vectorise), complex numbers and the C library's functions, the 93
    far targets of a W = 2 near-contact block took 95 us; this takes 26 (same digits to 3e-16)."""
    inv = 1.0 / W
    M = tx.shape[0]
    x1 = np.empty(M)
    x2 = np.empty(M)
    for i in range(M):
        x1[i] = sg * (tx[i, 0] - mid) * inv
        x2[i] = tx[i, 1] * inv
    buf = np.empty((4, M))
    f0, f1, f2, f3 = buf[0], buf[1], buf[2], buf[3]
    for m in range(n):
        kr, km = k[m].real, k[m].imag
        v0r, v0i, v1r, v1i = v0[m].real, v0[m].imag, v1[m].real, v1[m].imag
        ev = 1.0 if parity[m] > 0 else 0.0
        od = 1.0 - ev
        for i in range(M):
            y1 = x1[i]
            y2 = x2[i]
            ex = exp(-km * y1)
            s1, c1 = sincos(kr * y1)
            e1r, e1i = -ex * s1, ex * c1  # i e^{ik x1}
            ep = exp(kr * y2)
            em = 1.0 / ep
            s2, c2 = sincos(km * y2)
            chr_, chi = (ep + em) * c2, (ep - em) * s2  # 2 cosh(k x2)
            shr, shi = (ep - em) * c2, (ep + em) * s2  # 2 sinh(k x2)
            fcr, fci = e1r * chr_ - e1i * chi, e1r * chi + e1i * chr_  # 2i e^{ik x1} cosh
            fsr, fsi = e1r * shr - e1i * shi, e1r * shi + e1i * shr  # 2i e^{ik x1} sinh
            # even: Φ = v0 fc + v1 x2 fs, odd: Φ = v0 fs + v1 x2 fc (A, B below)
            ar, ai = ev * fcr + od * fsr, ev * fci + od * fsi
            br, bi = ev * fsr + od * fcr, ev * fsi + od * fci
            wr, wi = v1r * br - v1i * bi, v1r * bi + v1i * br
            phr = v0r * ar - v0i * ai + y2 * wr
            phi = v0r * ai + v0i * ar + y2 * wi
            # Φ′ = v0 k B + v1 (B + k x2 A)
            kbr, kbi = kr * br - km * bi, kr * bi + km * br
            tr = br + y2 * (kr * ar - km * ai)
            ti = bi + y2 * (kr * ai + km * ar)
            dr = v0r * kbr - v0i * kbi + v1r * tr - v1i * ti
            di = v0r * kbi + v0i * kbr + v1r * ti + v1i * tr
            f0[i] = sg * dr  # a1 = sg Φ′
            f1[i] = -sg * di
            f2[i] = kr * phi + km * phr  # a2 = −i k Φ
            f3[i] = kr * phr - km * phi
        for i in range(M):
            U[2 * i, 2 * m] = f0[i]
            U[2 * i, 2 * m + 1] = f1[i]
            U[2 * i + 1, 2 * m] = f2[i]
            U[2 * i + 1, 2 * m + 1] = f3[i]


@njit(**_JIT)
def _source_factors(sx, W, n, sg, mid, k, parity, t, dD, V):
    """The sources' factors ``b_{m,j}`` into ``V`` (``2n × 2N``): mode m's real part in row
    ``2m``, its imaginary part in row ``2m + 1``, columns ``2q + j`` for source q (so that the
    first ``n' ≤ n`` modes are the first ``2n'`` rows). Vectorised as ``_target_factors`` is
    (the parity as a sign): 147 → 36 us for the 128 sources of a W = 2 near-contact block."""
    inv = 1.0 / W
    N = sx.shape[0]
    y1s = np.empty(N)
    aa = np.empty(N)
    bb = np.empty(N)
    for j in range(N):
        y1s[j] = sg * (sx[j, 0] - mid) * inv
        aa[j] = H - sx[j, 1] * inv
        bb[j] = H + sx[j, 1] * inv
    buf = np.empty((4, N))
    g0, g1, g2, g3 = buf[0], buf[1], buf[2], buf[3]
    for m in range(n):
        kr, km = k[m].real, k[m].imag
        sm = 1.0 if parity[m] > 0 else -1.0
        kinv = 1.0 / k[m]
        kir, kii = kinv.real, kinv.imag
        q = math.pi / dD[m]
        qr, qi = q.real, q.imag
        tr, ti = t[m].real, t[m].imag
        for j in range(N):
            y1 = y1s[j]
            a = aa[j]
            b = bb[j]
            # ea, eb = π e^{−k a − i k y1}/Δ′ and the same at b
            Ea = exp(km * y1 - kr * a)
            sa, ca = sincos(-(km * a + kr * y1))
            Eb = exp(km * y1 - kr * b)
            sb, cb = sincos(-(km * b + kr * y1))
            ear, eai = Ea * (qr * ca - qi * sa), Ea * (qr * sa + qi * ca)
            ebr, ebi = Eb * (qr * cb - qi * sb), Eb * (qr * sb + qi * cb)
            eakr, eaki = ear * kir - eai * kii, ear * kii + eai * kir  # ea / k
            ebkr, ebki = ebr * kir - ebi * kii, ebr * kii + ebi * kir
            # wall data P+, P−, Q+, Q− (over π) of the x1-force, then of the x2-force (φ)
            p1r, p1i = -a * eakr, -a * eaki
            p2r, p2i = b * ebkr, b * ebki
            q1r, q1i = a * ear - eakr, a * eai - eaki  # −ea (1/k − a)
            q2r, q2i = b * ebr - ebkr, b * ebi - ebki
            h1r, h1i = eakr + a * ear, eaki + a * eai  # ea (1/k + a)
            h2r, h2i = ebkr + b * ebr, ebki + b * ebi
            r1r, r1i = -(h1r * kir - h1i * kii), -(h1r * kii + h1i * kir)
            r2r, r2i = -(h2r * kir - h2i * kii), -(h2r * kii + h2i * kir)
            # even: halves of P+ + P−, Q+ − Q−; odd: P+ − P−, Q+ + Q− (sm = ±1, exact)
            d10r, d10i = 0.5 * (p1r + sm * p2r), 0.5 * (p1i + sm * p2i)
            d11r, d11i = 0.5 * (q1r - sm * q2r), 0.5 * (q1i - sm * q2i)
            d20r, d20i = 0.5 * (r1r + sm * r2r), 0.5 * (r1i + sm * r2i)
            d21r, d21i = 0.5 * (a * ear + sm * b * ebr), 0.5 * (a * eai + sm * b * ebi)
            g0[j] = sg * (d10r + tr * d11r - ti * d11i)  # b1 = sg (D0 + t D1)
            g1[j] = sg * (d10i + tr * d11i + ti * d11r)
            g2[j] = -(d20i + tr * d21i + ti * d21r)  # b2 = i (D0 + t D1)
            g3[j] = d20r + tr * d21r - ti * d21i
        for j in range(N):
            V[2 * m, 2 * j] = g0[j]
            V[2 * m + 1, 2 * j] = g1[j]
            V[2 * m, 2 * j + 1] = g2[j]
            V[2 * m + 1, 2 * j + 1] = g3[j]


@njit(**_JIT)
def _minus_stokeslet(tx, sx, out):
    """``out −= G0`` pair by pair: the regular part ``R`` from the full ``G``."""
    for i in range(tx.shape[0]):
        for j in range(sx.shape[0]):
            g11, g12, g22 = stokeslet(tx[i, 0] - sx[j, 0], tx[i, 1] - sx[j, 1])
            out[2 * i, 2 * j] -= g11
            out[2 * i, 2 * j + 1] -= g12
            out[2 * i + 1, 2 * j] -= g12
            out[2 * i + 1, 2 * j + 1] -= g22


@njit(**_JIT)
def modes_matrix(tx, sx, W, n, k, parity, v0, v1, t, dD, regular_only, out):
    """``out[2i+a, 2j+b] = G_ab(tx_i, sx_j)`` (``R_ab`` if ``regular_only``) from the first ``n``
    modes, for targets all on one side of the sources along the channel (the caller checks; the
    side is read from the first pair). Targets and sources each get their ``2n`` real rank-one
    factors, then one matrix product of rank ``2n``; for X < 0 the mirror ``x1 → −x1`` flips the
    12 and 21 components. The phases are taken from the middle of the gap, so that both
    ``e^{ik x1}`` and ``e^{−ik y1}`` decay (from an origin far away one would overflow)."""
    sg = 1.0 if tx[0, 0] > sx[0, 0] else -1.0
    # the middle of the gap between the sets along the channel
    if sg > 0:
        mid = 0.5 * (tx[:, 0].min() + sx[:, 0].max())
    else:
        mid = 0.5 * (tx[:, 0].max() + sx[:, 0].min())
    U = np.empty((2 * tx.shape[0], 2 * n))
    V = np.empty((2 * n, 2 * sx.shape[0]))
    _target_factors(tx, W, n, sg, mid, k, parity, v0, v1, U)
    _source_factors(sx, W, n, sg, mid, k, parity, t, dD, V)
    np.dot(U, V, out)
    if regular_only:
        _minus_stokeslet(tx, sx, out)


@njit(**_JIT)
def split_modes_matrix(tx, sx, t_far, s_far, W, n1, n2, k, parity, v0, v1, t, dD,
                       regular_only, out, growth_max=GROWTH_MAX):
    """The mode blocks of a split block (``split_plan``'s ``t_far``, ``s_far``, ``n1``,
    ``n2``) into ``out``, the whole ``2M × 2N`` matrix: the far targets against every source by
    ``n1`` modes, the other targets against the far sources by ``n2`` (none if ``n2 = 0``). The
    other entries of ``out`` (the table block's) are left as they are.

    The sources' factors serve both blocks, from one phase origin, the middle of the first
    block's gap: the second block's targets lie on the sources' side of it, by half that gap
    plus as far as they overlap the sources, where ``e^{ik x1}`` grows by ``e^{Im k_n · d/W}``
    over that distance ``d`` (``e^{11}`` for the 22 modes of W = 2 vesicles whose centres are
    3.5 R apart, ``e^{18}`` at 3.3 R), against sources that decay by more. Where that
    exponent passes :data:`GROWTH_MAX` (double precision overflows at ``e^{709}``: ``Im k``
    reaches 404 at 128 modes) the second block takes its own origin and sources
    (``growth_max`` 0: always).
    Computing the factors once spared the 93 far sources of a W = 2 near-contact block a
    second evaluation."""
    M, N = tx.shape[0], sx.shape[0]
    sg = 1.0 if tx[:, 0].mean() > sx[:, 0].mean() else -1.0
    lo = np.inf
    hi = -np.inf
    for i in range(M):
        if t_far[i]:
            lo = min(lo, sg * tx[i, 0])
    for j in range(N):
        hi = max(hi, sg * sx[j, 0])
    mid = sg * 0.5 * (lo + hi)
    far = np.nonzero(t_far)[0]
    near = np.nonzero(~t_far)[0]
    sfar = np.nonzero(s_far)[0]
    tf = np.ascontiguousarray(tx[far])
    tn = np.ascontiguousarray(tx[near])
    n = max(n1, n2)
    V = np.empty((2 * n, 2 * N))
    _source_factors(sx, W, n, sg, mid, k, parity, t, dD, V)
    U = np.empty((2 * far.shape[0], 2 * n1))
    _target_factors(tf, W, n1, sg, mid, k, parity, v0, v1, U)
    sub = np.dot(U, V[:2 * n1])
    if regular_only:
        _minus_stokeslet(tf, sx, sub)
    _scatter(sub, far, np.arange(N), out)
    if n2 == 0:
        return
    V2 = np.empty((2 * n2, 2 * sfar.shape[0]))
    low = np.inf
    for i in range(near.shape[0]):
        low = min(low, sg * tn[i, 0])
    sf = np.ascontiguousarray(sx[sfar])
    if k[n2 - 1].imag * (sg * mid - low) / W > growth_max:
        # targets far on the sources' side of the origin: the second block's own origin
        hi2 = -np.inf
        for q in range(sfar.shape[0]):
            hi2 = max(hi2, sg * sf[q, 0])
        mid = sg * 0.5 * (low + hi2)
        _source_factors(sf, W, n2, sg, mid, k, parity, t, dD, V2)
    else:
        for r in range(2 * n2):
            for q in range(sfar.shape[0]):
                V2[r, 2 * q] = V[r, 2 * sfar[q]]
                V2[r, 2 * q + 1] = V[r, 2 * sfar[q] + 1]
    U2 = np.empty((2 * near.shape[0], 2 * n2))
    _target_factors(tn, W, n2, sg, mid, k, parity, v0, v1, U2)
    sub2 = np.dot(U2, V2)
    if regular_only:
        _minus_stokeslet(tn, sf, sub2)
    _scatter(sub2, near, sfar, out)


modes_matrix = _one_signature(modes_matrix)
split_modes_matrix = _one_signature(split_modes_matrix)
