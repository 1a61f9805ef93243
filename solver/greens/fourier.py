"""The channel Green's function in Fourier space (docs/channel_green.md §2-§4), pure NumPy.

The paper uses this kernel (its ``G^{2W}``, Eq. (12)) without giving it; it is derived in
docs/channel_green.md.  Everything here is in the unit channel (walls at ``x2 = ±h``, ``h = 1/2``,
i.e. ``W = 1``); the scaling ``R_W(x, y) = R_1(x/W, y/W) + ln W · I`` (docs/channel_green.md §6)
serves every other width.

Notation of docs/channel_green.md: ``X = x1 − y1``, ``s = y2``, ``a = h − s``, ``b = h + s``,
``κ = |k|``.
The regular part ``R = G − G0`` has, for ``k > 0``,

    R̂_11 = ψ⁽¹⁾′(x2),  R̂_21 = −iκ ψ⁽¹⁾(x2),  R̂_12 = i φ⁽²⁾′(x2),  R̂_22 = κ φ⁽²⁾(x2),

where ψ⁽¹⁾, φ⁽²⁾ solve ``(∂² − κ²)² ψ = 0`` with wall data ``ψ(±h) = P±``, ``ψ′(±h) = Q±``.

Why not the closed forms of §2 verbatim (§3): they cancel like κ⁻⁴ as κ → 0. Here each parity is
solved as a 2×2 system in a basis that stays linearly independent as κ → 0,

    even: cosh κx,  x sinh(κx)/κ                       (→ 1, x²)
    odd:  sinh(κx)/κ,  (x cosh κx − sinh(κx)/κ)/κ²     (→ x, x³/3)

all divided by ``cosh κh`` so that nothing overflows at large κ. What is left is the benign ``1/κ``
of the logarithm, which the regularisation of §4 removes (a loss of ``log10(1/κ)`` digits at the
smallest quadrature node, ~3 digits here).

The single-wall images (``ImageSystem``) are the parts of ``R̂`` that decay like ``e^{−κ D}`` with
``D`` the distance to the nearest mirror image of the source; subtracting them leaves a remainder
whose transform decays like ``e^{−κ W}`` whatever the points' distances to the walls.
"""
from __future__ import annotations

import numpy as np

H = 0.5  # half-width of the unit channel

_G_SERIES = np.array([2.0 * n / np.prod(np.arange(1.0, 2 * n + 2)) for n in range(1, 12)])


def _g_odd(z):
    """``(z cosh z − sinh z) / z³`` without cancellation (→ 1/3 as z → 0); valid for |z| ≤ 1."""
    z2 = z * z
    out = np.zeros_like(z)
    for c in _G_SERIES[::-1]:
        out = out * z2 + c
    return out


def _scaled_cosh_sinh(k, x, h):
    """``cosh(kx)/cosh(kh)`` and ``sinh(kx)/cosh(kh)`` for |x| ≤ h, without overflow."""
    ax = np.abs(x)
    den = 1.0 + np.exp(-2.0 * k * h)
    ep = np.exp(k * (ax - h))
    em = np.exp(-k * (ax + h))
    return (ep + em) / den, np.sign(x) * (ep - em) / den


def _parity_solve(k, x2, Pp, Pm, Qp, Qm, h):
    """Value and x2-derivative at ``x2`` of the biharmonic ψ with ψ(±h) = P±, ψ′(±h) = Q±."""
    Pe, Po = 0.5 * (Pp + Pm), 0.5 * (Pp - Pm)
    Qe, Qo = 0.5 * (Qp - Qm), 0.5 * (Qp + Qm)
    T = np.tanh(k * h)
    Tk = T / k
    sech2 = 1.0 - T * T
    # even part: ψe = A·cosh(κx)/C + B·x sinh(κx)/(κC), C = cosh κh
    det_e = Tk + h * sech2
    A = (Pe * (Tk + h) - Qe * h * Tk) / det_e
    B = (Qe - k * T * Pe) / det_e
    ch, sh = _scaled_cosh_sinh(k, x2, h)
    psi_e = A * ch + B * x2 * sh / k
    dpsi_e = A * k * sh + B * (sh / k + x2 * ch)
    # odd part: ψo = C1·sinh(κx)/(κC) + D1·(x cosh κx − sinh(κx)/κ)/(κ² C)
    kh = k * h
    sech = 2.0 * np.exp(-kh) / (1.0 + np.exp(-2.0 * kh))
    small_h = kh <= 1.0
    O2h = np.where(small_h, h**3 * _g_odd(np.where(small_h, kh, 0.0)) * sech, (h - Tk) / (k * k))
    det_o = h * Tk * Tk - O2h
    C1 = (Po * h * Tk - Qo * O2h) / det_o
    D1 = (Qo * Tk - Po) / det_o
    kx = k * x2
    small_x = np.abs(kx) <= 1.0
    O2 = np.where(small_x, x2**3 * _g_odd(np.where(small_x, kx, 0.0)) * sech,
                  (x2 * ch - sh / k) / (k * k))
    psi_o = C1 * sh / k + D1 * O2
    dpsi_o = C1 * ch + D1 * x2 * sh / k
    return psi_e + psi_o, dpsi_e + dpsi_o


def regular_part_hat(k, x2, s, h=H):
    """``(R̂_11, A_12, A_21, R̂_22)`` at ``κ = k > 0`` with ``R̂_12 = i A_12``, ``R̂_21 = i A_21``
    (docs/channel_green.md §2, with the wall data listed there)."""
    k, x2, s = np.broadcast_arrays(np.asarray(k, float), np.asarray(x2, float),
                                   np.asarray(s, float))
    a, b = h - s, h + s
    ea, eb = np.exp(-k * a), np.exp(-k * b)
    pi = np.pi
    # force along x1 (ψ⁽¹⁾)
    psi1, dpsi1 = _parity_solve(k, x2, -pi * a * ea / k, pi * b * eb / k,
                                -pi * ea * (1.0 / k - a), -pi * eb * (1.0 / k - b), h)
    # force along x2 (φ⁽²⁾)
    phi2, dphi2 = _parity_solve(k, x2, -pi * ea * (1.0 / k + a) / k, -pi * eb * (1.0 / k + b) / k,
                                pi * a * ea, -pi * b * eb, h)
    return dpsi1, dphi2, -k * psi1, k * phi2


def top_image_hat(k, x2, s, h=H):
    """Transform of the top wall's single-wall image system, same layout as ``regular_part_hat``."""
    a = h - s
    D = 2.0 * h - s - x2
    ell = x2 - h
    d = x2 - s
    e = np.pi * np.exp(-k * D)
    r11 = -e * (d - 2.0 * a + 1.0 / k - 2.0 * a * k * ell)
    a21 = e * (d - 2.0 * a * k * ell)
    a12 = e * (d + 2.0 * a * k * ell)
    r22 = e * (-1.0 / k - a + ell + 2.0 * a * k * ell)
    return r11, a12, a21, r22


def images_hat(k, x2, s, h=H):
    """Both walls' image systems; the bottom one is the top one reflected (x2, s) → (−x2, −s)."""
    t11, t12, t21, t22 = top_image_hat(k, x2, s, h)
    b11, b12, b21, b22 = top_image_hat(k, -np.asarray(x2), -np.asarray(s), h)
    return t11 + b11, t12 - b12, t21 - b21, t22 + b22


def remainder_hat(k, x2, s, h=H):
    """``R̂ − images``: decays like ``e^{−κ W}`` for every x2, s in the channel."""
    r = regular_part_hat(k, x2, s, h)
    im = images_hat(k, x2, s, h)
    return tuple(ri - ii for ri, ii in zip(r, im, strict=True))


def top_image(X, x2, s, h=H):
    """Real-space top-wall image system (the inverse transform of ``top_image_hat``).

    Returns ``(I11, I12, I21, I22)``; the logarithms use the length unit as the constant of §4
    (``c = 1``), the same constant ``remainder`` subtracts, so images + remainder = R exactly.
    """
    a = h - s
    D = 2.0 * h - s - x2
    ell = x2 - h
    d = x2 - s
    rho2 = D * D + X * X
    q1 = D / rho2
    q2 = (D * D - X * X) / (rho2 * rho2)
    p1 = X / rho2
    p2 = 2.0 * D * X / (rho2 * rho2)
    lg = 0.5 * np.log(rho2)
    i11 = -(d - 2.0 * a) * q1 + 2.0 * a * ell * q2 + lg
    i21 = -d * p1 + 2.0 * a * ell * p2
    i12 = -d * p1 - 2.0 * a * ell * p2
    i22 = (ell - a) * q1 + 2.0 * a * ell * q2 + lg
    return i11, i12, i21, i22


def images(X, x2, s, h=H):
    """Both walls' image systems in real space, ``(I11, I12, I21, I22)``."""
    t11, t12, t21, t22 = top_image(X, x2, s, h)
    b11, b12, b21, b22 = top_image(X, -np.asarray(x2), -np.asarray(s), h)
    return t11 + b11, t12 - b12, t21 - b21, t22 + b22


def gauss_panels(kmax: float, panel: float, order: int):
    """Composite Gauss–Legendre nodes and weights on ``[0, kmax]``."""
    n = int(np.ceil(kmax / panel))
    t, w = np.polynomial.legendre.leggauss(order)
    edges = np.linspace(0.0, kmax, n + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * (edges[1:] - edges[:-1])
    return (mid[:, None] + half[:, None] * t).ravel(), (half[:, None] * w).ravel()


# The remainder's transform decays like e^{−κ} (W = 1) times a polynomial: 50 leaves < 1e-17.
REMAINDER_KMAX = 50.0


def remainder(X, x2, s, kmax=REMAINDER_KMAX, panel=0.5, order=16, h=H):
    """``R − images`` in real space, by Gauss–Legendre quadrature of its Fourier integral
    (docs/channel_green.md §4, with the ``−1`` of ``R_11`` and the regularising ``π e^{−κ}/κ``).

    ``X``, ``x2``, ``s`` broadcast; returns ``(R11, R12, R21, R22)`` of that shape. The panel width
    must resolve ``cos κX``: ``panel · |X|`` of a few radians at most (the default suits |X| ≤ 8).
    """
    X, x2, s = np.broadcast_arrays(np.asarray(X, float), np.asarray(x2, float),
                                   np.asarray(s, float))
    k, w = gauss_panels(kmax, panel, order)
    kk = k.reshape((-1,) + (1,) * X.ndim)
    r11, a12, a21, r22 = remainder_hat(kk, x2[None], s[None], h)
    reg = np.pi * np.exp(-kk) / kk
    c, sn = np.cos(kk * X[None]), np.sin(kk * X[None])
    wk = w.reshape(kk.shape) / np.pi
    R11 = -1.0 + np.sum(wk * (r11 * c - reg), axis=0)
    R22 = np.sum(wk * (r22 * c - reg), axis=0)
    R12 = -np.sum(wk * a12 * sn, axis=0)
    R21 = -np.sum(wk * a21 * sn, axis=0)
    return R11, R12, R21, R22
