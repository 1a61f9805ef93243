"""Geometry of a closed curve sampled at equispaced parameters, to spectral accuracy (NumPy FFT).

A curve is ``N`` samples ``X_k = X(θ_k)``, ``θ_k = 2πk/N``, of a smooth 2π-periodic
parametrisation.  Every quantity is computed from the trigonometric interpolant of the samples, so
it converges geometrically in ``N`` for analytic curves.

Contents
--------
- :func:`spectral_derivative`, :func:`fourier_resample`, :func:`fourier_eval`: periodic
  (trigonometric) differentiation, resampling and evaluation of sampled data;
- :class:`Curve`: a closed curve and its cached geometry (tangent, normal, curvature, arclength,
  perimeter, area, centroids), the curves derived from it (resampled, redistributed to equal
  arclength, translated) and constructors for circles, ellipses and parametric curves;
- :func:`ellipse_axes_for_reduced_area`: semi-axes of the ellipse of given area and reduced area.

Sign conventions are those of the paper's Eq. (3) (outward normal, ``c > 0`` on a convex curve);
docs/physics.md, "Membrane forces", and docs/equations.md say which function implements what.

Conventions
-----------
- Curves are counter-clockwise (positive signed area); :class:`Curve` refuses clockwise ones.
- ``tangent`` is ``dX/ds``; ``normal`` is the OUTWARD unit normal ``n = (t_y, −t_x)``.
- ``curvature`` ``c`` is signed so that ``dt/ds = −c n``: positive on a convex curve, ``1/r`` on a
  circle of radius ``r``.
- ``centroid`` is the centre of mass of the enclosed region (area-weighted);
  ``contour_centroid`` is the arclength-weighted mean of the boundary.  They coincide for shapes
  with a rotational symmetry (circle, ellipse, star) but not in general (an egg).
- For even ``N`` the Nyquist mode ``cos(Nθ/2)`` is kept as the symmetric combination of the
  ``±N/2`` exponentials, so the interpolant of real data is real; odd derivatives drop it (its
  derivative vanishes at every node).
"""
from __future__ import annotations

import math
from collections.abc import Callable
from functools import cached_property, lru_cache

import numpy as np
from scipy.special import ellipe

__all__ = [
    "spectral_derivative",
    "spectral_derivative_fft",
    "differentiation_matrix",
    "derivative_matrix",
    "fourier_resample",
    "fourier_eval",
    "ellipse_axes_for_reduced_area",
    "Curve",
]

# fourier_eval builds len(theta) × modes exponentials; blocks of this many keep the memory flat
_EVAL_BLOCK = 1 << 20


def _grid(N: int) -> np.ndarray:
    return 2.0 * np.pi * np.arange(N) / N


def _along(v: np.ndarray, axis: int, ndim: int) -> np.ndarray:
    """Reshape the 1-D ``v`` so that it broadcasts along ``axis`` of an ``ndim`` array."""
    shape = [1] * ndim
    shape[axis] = v.size
    return v.reshape(shape)


DENSE_DERIVATIVE_MAX = 192
"""Largest N at which ``spectral_derivative`` multiplies by the cached (N, N) matrix instead of
an FFT pair: measured for (N, 2) samples, 11 against 44 µs at N = 64, 36 against 51 at 192, 61
against 54 at 256 (NumPy's per-call overhead dominates the FFT at these sizes)."""


def spectral_derivative(f: np.ndarray, order: int = 1, axis: int = 0) -> np.ndarray:
    """``order``-th derivative in θ of real periodic samples ``f`` taken at ``θ_k = 2πk/N``.

    Exact (to rounding) for trigonometric polynomials of degree < N/2.  For even ``N`` the Nyquist
    mode is zeroed for odd orders, since the derivative of ``cos(Nθ/2)`` vanishes at every node
    and its ``sin`` partner cannot be represented; even orders keep it, which is exact.

    Orders 1 and 2 along the first axis of N ≤ ``DENSE_DERIVATIVE_MAX`` samples go through the
    cached matrix (:func:`derivative_matrix`); everything else, and the reference the tests
    compare it with, through the FFT (:func:`spectral_derivative_fft`).
    """
    f = np.asarray(f, dtype=float)
    if (order in (1, 2) and f.ndim in (1, 2) and axis in (0, -f.ndim)
            and 2 <= f.shape[0] <= DENSE_DERIVATIVE_MAX):
        N = f.shape[0]
        # the mean does not affect any derivative, but its rounding would (spectral_derivative_fft)
        return derivative_matrix(N, int(order)) @ (f - f.sum(axis=0) / N)
    return spectral_derivative_fft(f, order, axis)


def spectral_derivative_fft(f: np.ndarray, order: int = 1, axis: int = 0) -> np.ndarray:
    """``spectral_derivative`` by an FFT pair, for any order, axis and N."""
    f = np.asarray(f, dtype=float)
    if int(order) != order or order < 0:
        raise ValueError(f"order must be a non-negative integer, got order={order!r}")
    order = int(order)
    axis = axis % f.ndim
    N = f.shape[axis]
    if order == 0:
        return f.copy()
    k = np.arange(N // 2 + 1, dtype=float)
    mult = (1j * k) ** order
    if N % 2 == 0 and order % 2 == 1:
        mult[-1] = 0.0
    # the mean does not affect any derivative, but its FFT rounding would (an offset curve would
    # have derivatives less accurate than the same curve at the origin)
    F = np.fft.rfft(f - f.mean(axis=axis, keepdims=True), axis=axis)
    return np.fft.irfft(F * _along(mult, axis, f.ndim), n=N, axis=axis)


@lru_cache(maxsize=32)
def differentiation_matrix(N: int) -> np.ndarray:
    """Spectral ``d/dθ`` on ``θ_k = 2πk/N`` as an (N, N) matrix (Trefethen, *Spectral Methods in
    MATLAB*, ch. 3), the matrix of :func:`spectral_derivative` with ``order=1``.

    ``D[j, k] = ½ (−1)^{j−k} cot((j−k)π/N)`` for even N (the Nyquist mode's derivative is taken as
    0, the convention of ``spectral_derivative``), ``½ (−1)^{j−k} csc((j−k)π/N)`` for odd N, zero
    diagonal.  Exact for trigonometric polynomials of degree < N/2; exactly skew-symmetric
    (``D.T == −D`` bit for bit).  Used by the ``∂sⁿ`` operators of docs/stepper.md.
    """
    if int(N) != N or N < 2:
        raise ValueError(f"N must be an integer >= 2, got N={N!r}")
    N = int(N)
    m = np.arange(1, N // 2 + 1)  # half the circulant; the other half by skew symmetry
    x = m * np.pi / N
    sign = np.where(m % 2 == 0, 1.0, -1.0)
    half = 0.5 * sign * (np.cos(x) / np.sin(x) if N % 2 == 0 else 1.0 / np.sin(x))
    col = np.zeros(N)
    col[m] = half
    if N % 2 == 0:
        col[N // 2] = 0.0  # cot(π/2) = 0 exactly, not 6e-17
        col[N - m[:-1]] = -half[:-1]
    else:
        col[N - m] = -half
    idx = (np.arange(N)[:, None] - np.arange(N)[None, :]) % N
    D = col[idx]
    D.flags.writeable = False  # cached: shared by every caller
    return D


@lru_cache(maxsize=32)
def derivative_matrix(N: int, order: int) -> np.ndarray:
    """The (N, N) matrix of ``spectral_derivative`` of ``order`` 1 (:func:`differentiation_matrix`)
    or 2 (the FFT's columns: its Nyquist mode is kept, so it is not the square of the first)."""
    if order == 1:
        return differentiation_matrix(N)
    if order != 2:
        raise ValueError(f"derivative_matrix has orders 1 and 2, got order={order!r}")
    D2 = spectral_derivative_fft(np.eye(N), 2, axis=0)
    D2.flags.writeable = False
    return D2


def fourier_resample(f: np.ndarray, M: int, axis: int = 0) -> np.ndarray:
    """Band-limited resampling of real periodic samples ``f`` (N along ``axis``) to ``M`` samples.

    The output samples sit at ``θ_j = 2πj/M`` (the same origin θ = 0 as the input).  Up-sampling
    (M > N) evaluates the trigonometric interpolant there; down-sampling (M < N) is the Fourier
    truncation to the modes the M-grid can carry (a low-pass filter, not point sampling, so
    high modes are removed rather than aliased).  A real even-N Nyquist mode is split evenly
    between ``±N/2`` when up-sampling and the ``±M/2`` pair is merged when down-sampling to even
    M, so up-then-down is an exact round trip and real input stays real.
    """
    f = np.asarray(f, dtype=float)
    if int(M) != M or M < 1:
        raise ValueError(f"M must be a positive integer, got M={M!r}")
    M = int(M)
    axis = axis % f.ndim
    N = f.shape[axis]
    if M == N:
        return f.copy()
    F = np.moveaxis(np.fft.rfft(f, axis=axis), axis, 0)
    G = np.zeros((M // 2 + 1,) + F.shape[1:], dtype=complex)
    K = min(N // 2, M // 2) + 1
    G[:K] = F[:K]
    if M > N and N % 2 == 0:
        # The source's cos(Nθ/2) is a single bin; on the finer grid it is two exponentials ±N/2.
        G[N // 2] *= 0.5
    elif M < N and M % 2 == 0:
        # Truncation keeps both ±M/2 modes; on the M-grid they alias onto the one Nyquist bin
        # (their sin part vanishes at the nodes).
        G[M // 2] = 2.0 * G[M // 2].real
    G *= M / N
    return np.fft.irfft(np.moveaxis(G, 0, axis), n=M, axis=axis)


def _weighted_coefficients(f: np.ndarray) -> np.ndarray:
    """Complex ``C_k`` (k = 0..N//2, along axis 0) with ``interpolant(θ) = Re Σ C_k e^{ikθ}``."""
    N = f.shape[0]
    C = np.fft.rfft(f, axis=0) / N
    w = np.full(N // 2 + 1, 2.0)
    w[0] = 1.0
    if N % 2 == 0:
        w[-1] = 1.0  # the symmetric split of the Nyquist pair: c cos(Nθ/2), not 2c
    return C * _along(w, 0, f.ndim)


def _eval_series(C: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """``Re Σ_k C_k e^{ikθ}`` for flat ``theta`` (M,) and ``C`` (K, ...) -> (M, ...)."""
    K = C.shape[0]
    k = np.arange(K, dtype=float)
    Cf = C.reshape(K, -1)
    out = np.empty((theta.size, Cf.shape[1]))
    step = max(1, _EVAL_BLOCK // K)
    for start in range(0, theta.size, step):
        th = theta[start : start + step]
        E = np.exp(1j * np.outer(th, k))
        out[start : start + step] = (E @ Cf).real
    return out.reshape((theta.size,) + C.shape[1:])


def fourier_eval(f: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Evaluate the trigonometric interpolant of periodic samples ``f`` at arbitrary ``theta``.

    ``f`` is (N,) or (N, d), sampled at ``θ_k = 2πk/N``; ``theta`` any array of parameters.
    Returns shape ``theta.shape + f.shape[1:]``.  At ``theta = θ_k`` it reproduces ``f`` exactly
    (to rounding).  Cost O(len(theta)·N).
    """
    f = np.asarray(f, dtype=float)
    theta = np.asarray(theta, dtype=float)
    if f.ndim not in (1, 2):
        raise ValueError(f"f must have shape (N,) or (N, d), got shape {f.shape}")
    vals = _eval_series(_weighted_coefficients(f), theta.ravel())
    return vals.reshape(theta.shape + f.shape[1:])


def _reduced_area_of_ellipse(q: float) -> float:
    """Reduced area 4πA/P² of an ellipse of axis ratio q = b/a ∈ (0, 1] (scale free)."""
    # A = π a² q, P = 4 a E(m) with parameter m = 1 − q²  =>  ν = π² q / (4 E²)
    return np.pi**2 * q / (4.0 * ellipe(1.0 - q * q) ** 2)


def ellipse_axes_for_reduced_area(nu: float, area: float = np.pi) -> tuple[float, float]:
    """Semi-axes ``(a, b)``, ``a ≥ b``, of the ellipse of enclosed ``area`` and reduced area ``nu``.

    Reduced area ν = 4π·area/perimeter² ∈ (0, 1] (paper Eq. (5)); the perimeter is
    ``4a·ellipe(1 − b²/a²)``.  The default ``area = π`` is paper Eq. (4) in units of R: for
    ν = 0.65, ``(a, b) = (1.75725, 0.56907)`` (docs/physics.md, "Numbers from the paper").
    """
    nu_f = float(nu)
    if not (np.isfinite(nu_f) and 0.0 < nu_f <= 1.0):
        raise ValueError(f"reduced area nu={nu} must lie in (0, 1]")
    area_f = float(area)
    if not (np.isfinite(area_f) and area_f > 0.0):
        raise ValueError(f"area={area} must be positive and finite")
    if nu_f == 1.0:
        q = 1.0
    else:
        # E ∈ [1, π/2] gives q ≤ ν(q) ≤ π²q/4, hence the root q lies in [4ν/π², ν]; the upper end
        # is widened to 1 because for ν within rounding of 1 the bracket [.., ν] can miss the root
        lo, hi = 4.0 * nu_f / np.pi**2, 1.0
        # imported here: scipy.optimize takes ~1 s to import, which every `pairflow` command
        # (and --help) would pay through the list of particle kinds
        from scipy.optimize import brentq

        q = brentq(lambda x: _reduced_area_of_ellipse(x) - nu_f, lo, hi, xtol=1e-300, rtol=1e-15)
    a = np.sqrt(area_f / (np.pi * q))
    return float(a), float(q * a)


def nodes_resampled_at(nodes: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """The trigonometric interpolant of ``nodes`` (N, 2) at the parameters ``theta``; θ_0 = 0
    keeps node 0 exactly, without the interpolant's rounding."""
    out = fourier_eval(nodes, theta)
    if theta[0] == 0.0:
        out[0] = nodes[0]
    return out


def _frozen(a: np.ndarray) -> np.ndarray:
    # cached geometry must not be edited in place, or it would silently disagree with the nodes
    a.flags.writeable = False
    return a


class Curve:
    """A closed counter-clockwise curve given by ``N`` equispaced samples of its parametrisation.

    ``Curve(nodes)`` copies ``nodes`` (N, 2).  All geometric quantities are cached read-only
    arrays computed spectrally from the trigonometric interpolant of the nodes; see the module
    docstring for the sign conventions.
    """

    def __init__(self, nodes: np.ndarray) -> None:
        nodes = np.array(nodes, dtype=float, copy=True)
        if nodes.ndim != 2 or nodes.shape[1] != 2:
            raise ValueError(f"nodes must have shape (N, 2), got shape {nodes.shape}")
        N = nodes.shape[0]
        if N < 8:
            raise ValueError(f"a Curve needs at least 8 nodes, got N={N}")
        if not np.isfinite(nodes).all():
            bad = np.flatnonzero(~np.isfinite(nodes).all(axis=1))
            i = int(bad[0])
            raise ValueError(
                f"node {i} is not finite: {nodes[i].tolist()} ({bad.size} non-finite node(s))"
            )
        self.nodes: np.ndarray = _frozen(nodes)
        if not self.area > 0.0:
            raise ValueError(
                f"curve must be counter-clockwise with positive area, got signed area "
                f"{self.area:.6g} <= 0"
            )

    def __repr__(self) -> str:
        return f"Curve(N={self.N}, area={self.area:.6g}, perimeter={self.perimeter:.6g})"

    # --- sampling -----------------------------------------------------------------------------

    @cached_property
    def N(self) -> int:
        return int(self.nodes.shape[0])

    @cached_property
    def dtheta(self) -> float:
        return 2.0 * np.pi / self.N

    @cached_property
    def d1(self) -> np.ndarray:
        """dX/dθ (N, 2)."""
        return _frozen(spectral_derivative(self.nodes, 1))

    @cached_property
    def d2(self) -> np.ndarray:
        """d²X/dθ² (N, 2)."""
        return _frozen(spectral_derivative(self.nodes, 2))

    # --- local geometry -----------------------------------------------------------------------

    @cached_property
    def speed(self) -> np.ndarray:
        """|dX/dθ| (N,)."""
        return _frozen(np.hypot(self.d1[:, 0], self.d1[:, 1]))

    @cached_property
    def ds(self) -> np.ndarray:
        """Trapezoid arclength weights: ``Σ g·ds`` is ∮ g ds to spectral accuracy."""
        return _frozen(self.speed * self.dtheta)

    @cached_property
    def tangent(self) -> np.ndarray:
        """Unit tangent dX/ds (N, 2), counter-clockwise."""
        return _frozen(self.d1 / self.speed[:, None])

    @cached_property
    def normal(self) -> np.ndarray:
        """Outward unit normal ``(t_y, −t_x)`` (N, 2)."""
        t = self.tangent
        return _frozen(np.column_stack((t[:, 1], -t[:, 0])))

    @cached_property
    def curvature(self) -> np.ndarray:
        """Signed curvature (N,): ``dt/ds = −c n``, ``1/r`` on a circle of radius r (the ``c`` of
        paper Eq. (3), with its outward normal)."""
        x1, y1 = self.d1[:, 0], self.d1[:, 1]
        x2, y2 = self.d2[:, 0], self.d2[:, 1]
        return _frozen((x1 * y2 - y1 * x2) / self.speed**3)

    @cached_property
    def arclength_derivative(self) -> np.ndarray:
        """``∂s = diag(1/|X′|)·D_θ`` (N, N) on this parametrisation: the matrix the membrane
        operators of a frozen step all start from (four of them per particle and step)."""
        return _frozen(differentiation_matrix(self.N) / self.speed[:, None])

    def d_ds(self, f: np.ndarray) -> np.ndarray:
        """Derivative along arclength of nodal values ``f`` (N,) or (N, d)."""
        f = np.asarray(f, dtype=float)
        if f.shape[:1] != (self.N,) or f.ndim > 2:
            raise ValueError(f"f must have shape (N,) or (N, d) with N={self.N}, got {f.shape}")
        df = spectral_derivative(f, 1, axis=0)
        return df / (self.speed if f.ndim == 1 else self.speed[:, None])

    # --- global geometry ----------------------------------------------------------------------

    @cached_property
    def perimeter(self) -> float:
        return float(self.ds.sum())

    @cached_property
    def area(self) -> float:
        """Signed enclosed area ½∮(x dy − y dx) (positive for counter-clockwise curves)."""
        x, y = self.nodes[:, 0], self.nodes[:, 1]
        return float(0.5 * np.sum(x * self.d1[:, 1] - y * self.d1[:, 0]) * self.dtheta)

    @cached_property
    def reduced_area(self) -> float:
        """Reduced area ``ν = 4π·area/perimeter²`` (paper Eq. (5)): 1 for a circle, less for any
        other shape."""
        return 4.0 * np.pi * self.area / self.perimeter**2

    @cached_property
    def centroid(self) -> np.ndarray:
        """Centre of mass of the enclosed region: (∮ x²/2 dy, −∮ y²/2 dx) / area.

        The particle position ``X^(i)`` of paper Eq. (19) in our choice (docs/physics.md, "What
        is measured"); the paper's wording, "of the contour", is :attr:`contour_centroid`."""
        x, y = self.nodes[:, 0], self.nodes[:, 1]
        mx = 0.5 * np.sum(x * x * self.d1[:, 1]) * self.dtheta
        my = -0.5 * np.sum(y * y * self.d1[:, 0]) * self.dtheta
        return _frozen(np.array([mx, my]) / self.area)

    def centroid_x1_gradient(self) -> np.ndarray:
        """The first variation of the centroid's x1 as a row over the interleaved (2N,) nodes:
        ``δC₁ = (1/A) ∮ (x1 − C₁) (δX·n) ds`` (moving the boundary normally by δX·n adds or
        removes area at x1; tangential moves change nothing). What a held pair's step keeps
        fixed (``stepper.solve_step``)."""
        g = (self.nodes[:, 0] - self.centroid[0]) * self.ds / self.area
        return (g[:, None] * self.normal).ravel()

    @cached_property
    def contour_centroid(self) -> np.ndarray:
        """Arclength-weighted mean of the boundary, ∮ X ds / perimeter."""
        return _frozen(self.ds @ self.nodes / self.perimeter)

    @cached_property
    def _arclength_coefficients(self) -> np.ndarray:
        """Series of (speed, s − mean·θ) as ``Re Σ C_k e^{ikθ}``, columns 0 and 1 (K, 2)."""
        C = _weighted_coefficients(self.speed)
        k = np.arange(C.size, dtype=float)
        S = np.zeros_like(C)
        S[1:] = C[1:] / (1j * k[1:])
        # constant so that s(0) = 0; the mean speed (k = 0 term of column 0) is handled separately
        S[0] = -np.sum(S[1:]).real
        return np.column_stack((C, S))

    def _arclength_at(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Spectral arclength s(θ) and its derivative (the interpolated speed) at ``theta``."""
        C = self._arclength_coefficients
        vals = _eval_series(C, theta)
        mean = C[0, 0].real
        return mean * theta + vals[:, 1], vals[:, 0]

    @cached_property
    def arclength(self) -> np.ndarray:
        """s(θ_k) from node 0 (s[0] = 0), integrating the Fourier series of the speed exactly."""
        N = self.N
        F = np.fft.rfft(self.speed)
        k = np.arange(F.size, dtype=float)
        G = np.zeros_like(F)
        G[1:] = F[1:] / (1j * k[1:])
        if N % 2 == 0:
            G[-1] = 0.0  # ∫cos(Nθ/2) = (2/N) sin(Nθ/2) vanishes at every node
        periodic = np.fft.irfft(G, n=N)
        s = F[0].real / N * _grid(N) + periodic - periodic[0]
        s[0] = 0.0
        return _frozen(s)

    # --- derived curves -----------------------------------------------------------------------

    def resample(self, M: int) -> Curve:
        """The same curve with ``M`` nodes by Fourier up/down-sampling (see fourier_resample)."""
        return Curve(fourier_resample(self.nodes, M, axis=0))

    def redistribute(self, tol: float = 1e-12, max_iter: int = 50) -> Curve:
        """The same shape with its ``N`` nodes moved along it to equal arclength spacing: the
        trigonometric interpolant of the nodes at :meth:`redistribution_parameters`.

        Node 0 stays fixed. The result is exact only to the resolution of the input's Fourier
        interpolant: an under-resolved input gives nodes on its interpolant, not on the
        underlying smooth curve, and spacing that is equal only to that accuracy.
        """
        return self.resampled_at(self.redistribution_parameters(tol, max_iter))

    def redistribution_parameters(self, tol: float = 1e-12, max_iter: int = 50) -> np.ndarray:
        """The parameters θ_j (θ_0 = 0) with ``s(θ_j) = j·L/N``, found by Newton's method on the
        spectral arclength function (stopping when every residual is below ``tol·L``).

        Raises RuntimeError if Newton does not converge in ``max_iter`` iterations, or if the
        interpolated speed is not positive (the input is too poorly resolved to redistribute).
        """
        N, L = self.N, self.perimeter
        target = L * np.arange(N) / N
        # piecewise-linear inversion of the nodal arclength is a starting point well inside
        # Newton's basin, because s is smooth and strictly increasing
        s_ext = np.append(self.arclength, L)
        th_ext = np.append(_grid(N), 2.0 * np.pi)
        theta = np.interp(target, s_ext, th_ext)
        for _ in range(max_iter + 1):
            s, sp = self._arclength_at(theta)
            resid = s - target
            resid[0] = 0.0
            if np.max(np.abs(resid)) <= tol * L:
                break
            if np.any(sp <= 0.0):
                raise RuntimeError(
                    "redistribute: interpolated speed is not positive; the curve is under-resolved"
                )
            theta = theta - resid / sp
            theta[0] = 0.0
        else:
            raise RuntimeError(
                f"redistribute: Newton did not reach tol={tol} in max_iter={max_iter} "
                f"iterations (max residual {np.max(np.abs(resid)) / L:.3g}·L)"
            )
        return theta

    def resampled_at(self, theta: np.ndarray) -> Curve:
        """The curve's trigonometric interpolant at the parameters ``theta``
        (:func:`nodes_resampled_at`)."""
        return Curve(nodes_resampled_at(self.nodes, theta))

    def redistribute_keeping_measures(self) -> Curve:
        """:meth:`redistribute`, then the enclosed area and the reduced area restored exactly: an
        area-preserving stretch ``(x1, x2) → (x1 (1+ε), x2 / (1+ε))`` about the area centroid (ε
        found by the secant method; it keeps a mirror symmetry about a line x2 = const), then a
        dilation.

        Why: equal arclength at N nodes is not exactly representable (the N-node interpolant of
        the redistributed nodes is not the input's), so a plain redistribution changes the
        measures by aliasing: an ellipse of ν = 0.65 at N = 64 gains 2.4e-6 in reduced area and
        1.6e-7 in area, and a vesicle, which conserves both, then relaxes to the shape of another
        ν (its bending energy 1e-5 off). A near-circle (no stretch changes its ν to first
        order) gets the dilation only.
        """
        out = self.redistribute()
        nu, area = self.reduced_area, self.area
        c = out.centroid

        def stretched(eps: float) -> Curve:
            return Curve(c + (out.nodes - c) * [1.0 + eps, 1.0 / (1.0 + eps)])

        e0, e1 = 0.0, 1e-4
        r0, r1 = out.reduced_area - nu, stretched(e1).reduced_area - nu
        for _ in range(8):
            if r1 == r0 or abs(r1) <= 1e-15:
                break
            e0, e1, r0 = e1, e1 - r1 * (e1 - e0) / (r1 - r0), r1
            r1 = stretched(e1).reduced_area - nu
        if abs(r1) < abs(out.reduced_area - nu):
            out = stretched(e1)
        return Curve(c + (out.nodes - c) * math.sqrt(area / out.area))

    def with_area(self, area: float) -> Curve:
        """The curve moved by one distance ``δ`` along its normal at every node so that it
        encloses ``area``: the smallest displacement that does (the area's gradient is the
        normal), and one that keeps any mirror symmetry. ``δ`` solves the parallel-curve law
        ``A(δ) = A + P δ + π δ²`` and is then corrected by Newton steps on the discrete area.

        For a target within ~1e-6 of the curve's own area (a step's drift) ``δ`` is ~1e-6 R, far
        below any step's local error.
        """
        P, out = self.perimeter, self
        for _ in range(3):
            gap = area - out.area
            if abs(gap) <= 1e-15 * abs(area):
                break
            delta = 2.0 * gap / (P + math.sqrt(max(P * P + 4.0 * math.pi * gap, 0.0)))
            out = Curve(out.nodes + delta * out.normal)
        return out

    def without_nyquist(self) -> Curve:
        """The curve with the Nyquist (node-to-node zigzag) mode of even N removed.

        Odd derivatives drop that mode, so the membrane operators built from them (−∂s⁴ among
        them) give it no stiffness: left alone, aliasing feeds it and it grows (measured: a
        vesicle at W = 2, Ca = 10, N = 64 grew a 5e-3 R zigzag in 9 τc and its adaptive step
        collapsed 50-fold). Odd N has no such mode and is returned unchanged.
        """
        if self.N % 2:
            return self
        alt = (-1.0) ** np.arange(self.N)
        amp = alt @ self.nodes / self.N
        return Curve(self.nodes - alt[:, None] * amp[None, :])

    def translated(self, shift) -> Curve:
        """The curve moved by ``shift`` (2,). Its geometry is computed again from the moved nodes,
        not carried over: a run restored from a checkpoint (nodes only) then repeats an
        uninterrupted one bit for bit (carrying it over differed by round-off, 2e-12 after a few
        steps, in ``tests/test_run_cli.py``'s resume tests)."""
        return Curve(self.nodes + np.asarray(shift, dtype=float).reshape(1, 2))

    # --- constructors -------------------------------------------------------------------------

    @classmethod
    def from_function(cls, fun: Callable[[np.ndarray], tuple], N: int) -> Curve:
        """Sample ``fun(theta) -> (x, y)`` at ``θ_k = 2πk/N``."""
        theta = _grid(int(N))
        x, y = fun(theta)
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return cls(np.column_stack((x, y)))

    @classmethod
    def circle(cls, radius: float, N: int, center=(0.0, 0.0)) -> Curve:
        if not (np.isfinite(radius) and radius > 0):
            raise ValueError(f"radius={radius} must be positive and finite")
        return cls.ellipse(radius, radius, N, center=center)

    @classmethod
    def ellipse(cls, a: float, b: float, N: int, center=(0.0, 0.0), angle: float = 0.0) -> Curve:
        """Ellipse of semi-axes ``a`` (along x1 when ``angle = 0``) and ``b``, turned by ``angle``.

        Node 0 is the end of the ``a`` axis; ``θ`` is the usual ``(a cos θ, b sin θ)`` parameter.
        """
        for name, v in (("a", a), ("b", b)):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"semi-axis {name}={v} must be positive and finite")
        theta = _grid(int(N))
        ca, sa = np.cos(angle), np.sin(angle)
        u, v = a * np.cos(theta), b * np.sin(theta)
        cx, cy = np.asarray(center, dtype=float)
        return cls(np.column_stack((cx + ca * u - sa * v, cy + sa * u + ca * v)))

    @classmethod
    def ellipse_with_reduced_area(
        cls, nu: float, N: int, area: float = np.pi, center=(0.0, 0.0)
    ) -> Curve:
        """Ellipse, major axis along x1, of enclosed ``area`` and reduced area ``nu`` ∈ (0, 1]."""
        a, b = ellipse_axes_for_reduced_area(nu, area)
        return cls.ellipse(a, b, N, center=center)
