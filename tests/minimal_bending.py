"""Independent reference: the minimal bending energy of a 2D inextensible vesicle.

Problem
-------
Among closed planar curves of perimeter ``L`` enclosing the area ``A = pi`` (length unit ``R``,
the radius of the circle of the same area), find the one that minimises the bending energy
``E = 1/2 * closed_integral(c**2 ds)`` (bending modulus 1).  The reduced area
``nu = 4 pi A / L**2`` fixes ``L = 2 pi / sqrt(nu)``.  For ``nu = 1`` the only admissible curve is
the circle (isoperimetric inequality) and ``E = pi``.

Method
------
The curve is written in its exact arclength parametrisation through the tangent angle.  With
``t = 2 pi s / L`` in ``[0, 2 pi)``::

    theta(t) = t + sum_k a_k sin(2 k t),            k = 1 .. modes

Oddness in ``t`` is the mirror symmetry about the line through the point ``t = 0`` (the waist),
and ``theta(t + pi) = theta(t) + pi`` is the point symmetry; together they give both mirror
symmetries of the relaxed shape, and they make the curve close by themselves
(``exp(i theta(t + pi)) = -exp(i theta(t))``, so ``closed_integral(exp(i theta) dt) = 0``).
:func:`general_ansatz_energy` drops both symmetries (all sine and cosine harmonics, closure imposed
as two extra constraints) to check that nothing lower hides outside this ansatz.

* The energy is a quadratic form in the coefficients, exact from Parseval:
  ``c = theta'(s) = (2 pi / L) (1 + sum_k 2 k a_k cos(2 k t))`` gives
  ``E = (2 pi / L) (pi + pi/2 sum_k (2 k)**2 a_k**2)``.
* The position is ``z = x + i y = (L / 2 pi) integral(exp(i theta) dt)``.  ``exp(i theta)`` is
  sampled on ``points`` equispaced nodes, its Fourier coefficients ``w_n`` come from an FFT and
  are integrated exactly (``w_n / (i n)``), and the area follows from Parseval,
  ``A = pi (L / 2 pi)**2 sum_{n != 0} |w_n|**2 / n``.  ``exp(i theta)`` is entire in ``t``, so
  the only error is aliasing, which falls off faster than exponentially in ``points``.
* Stationarity of ``E`` at fixed area is solved by Newton's method on the Lagrange (KKT) system
  with the exact gradient and Hessian of the area, starting from the one-mode shape of the right
  reduced area; it converges quadratically to round-off in a handful of steps.  ``nu`` enters
  only through the target area, since the problem is scale invariant: it is solved at ``L = 2 pi``
  and rescaled (``E`` by ``sqrt(nu)``, lengths by ``1 / sqrt(nu)``).

Why this is independent of the solver
-------------------------------------
The solver relaxes a vesicle in time: a boundary integral (Stokes) evolution of marker points with
a tension that enforces local inextensibility, whose end state is read off after the dynamics has
died out.  Here no flow, no time and no marker points enter: the curve is represented by Fourier
coefficients of its tangent angle, inextensibility is exact by construction (arclength
parametrisation of fixed ``L``), and the minimum is found by constrained optimisation.  The two
share nothing but the definition of the energy; the module imports only numpy and scipy.

Convergence
-----------
For ``nu = 0.65``, ``E`` converges spectrally in ``modes`` (4: 5.49921877208, 8: agreement with 24
to about 1e-13, 12 and beyond: round-off) and is insensitive to ``points`` from 64 upward.

Limits
------
Below ``nu`` of about 0.271 the waist of the symmetric stationary shape closes and the curve would
pass through itself; the true minimiser then has self-contact, which this representation cannot
describe, so such ``nu`` are refused.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize

__all__ = ["general_ansatz_energy", "minimal_bending_energy", "minimal_bending_shape"]


def _check_nu(nu: float) -> float:
    nu = float(nu)
    if not 0.0 < nu <= 1.0:
        raise ValueError(f"reduced area nu must lie in (0, 1], got {nu!r}")
    return nu


def _nodes(points: int, top_frequency: int) -> np.ndarray:
    # The nodes must at least resolve the top harmonic of theta (Nyquist).
    if points < 2 * top_frequency:
        raise ValueError(f"points must be at least {2 * top_frequency}, got {points!r}")
    return 2.0 * np.pi * np.arange(points) / points


def _wavenumbers(points: int) -> np.ndarray:
    n = np.fft.fftfreq(points, 1.0 / points)
    # The mean mode has no antiderivative; it is zero by closure and is dropped from the sums.
    n[0] = np.inf
    return n


def _area(
    c: np.ndarray, basis: np.ndarray, t: np.ndarray, hessian: bool = False
) -> tuple[float, np.ndarray, np.ndarray | None]:
    """Area enclosed at ``L = 2 pi`` by ``theta = t + c @ basis``, its gradient in ``c`` and,
    if asked for, its Hessian."""
    points = t.size
    e = np.exp(1j * (t + c @ basis))
    w = np.fft.fft(e) / points
    n = _wavenumbers(points)
    u = w / n
    area = np.pi * np.real(np.vdot(u, w))
    # Discrete Parseval turns the gradient's sum over modes into a sum over nodes, so the
    # gradient costs one FFT instead of one per coefficient.
    big_u = np.fft.ifft(u) * points
    weight = np.conj(big_u) * e
    grad = 2.0 * np.pi / points * (basis @ np.real(1j * weight))
    if not hessian:
        return area, grad, None
    dw = np.fft.fft(1j * basis * e, axis=1) / points
    hess = 2.0 * np.pi * np.real(np.conj(dw / n) @ dw.T)
    hess -= 2.0 * np.pi / points * ((basis * np.real(weight)) @ basis.T)
    return area, grad, hess


def _symmetric_basis(modes: int, points: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if modes < 1:
        raise ValueError(f"modes must be at least 1, got {modes!r}")
    t = _nodes(points, 2 * modes)
    freq = 2.0 * np.arange(1, modes + 1)
    return t, freq, np.sin(np.outer(freq, t))


def _solve_symmetric(nu: float, modes: int, points: int) -> np.ndarray:
    """Coefficients ``a_k`` of the symmetric stationary shape at ``L = 2 pi``, area ``nu pi``."""
    t, freq, basis = _symmetric_basis(modes, points)
    a = np.zeros(modes)
    if nu == 1.0:
        return a
    target = nu * np.pi

    # One-mode start: its reduced area falls monotonically from 1 (a_1 = 0) to 0 (a_1 = -pi/2).
    # The negative sign puts the flat side at t = 0, so the long axis is the one through t = pi/2.
    def one_mode_residual(a1: float) -> float:
        return _area(np.r_[a1, np.zeros(modes - 1)], basis, t)[0] - target

    a[0] = brentq(one_mode_residual, -np.pi / 2, 0.0, xtol=1e-14)
    grad_e = np.pi * freq**2 * a
    grad_a = _area(a, basis, t)[1]
    lam = grad_e @ grad_a / (grad_a @ grad_a)
    hess_e = np.diag(np.pi * freq**2)
    for _ in range(30):
        area, grad_a, hess_a = _area(a, basis, t, hessian=True)
        residual = np.r_[np.pi * freq**2 * a - lam * grad_a, area - target]
        jac = np.block(
            [[hess_e - lam * hess_a, -grad_a[:, None]], [grad_a[None, :], np.zeros((1, 1))]]
        )
        step = np.linalg.solve(jac, -residual)
        a += step[:-1]
        lam += step[-1]
        if np.max(np.abs(step)) < 1e-14:
            break
    area, grad_a, _ = _area(a, basis, t)
    residual = np.r_[np.pi * freq**2 * a - lam * grad_a, area - target]
    if not np.max(np.abs(residual)) < 1e-11:
        raise RuntimeError(f"Newton iteration did not converge for nu={nu} (residual {residual})")
    # The waist (t = 0) lies on the mirror line below the centre; if it has crossed the centre the
    # curve passes through itself.
    w = np.fft.fft(np.exp(1j * (t + a @ basis))) / points
    waist = np.sum(w / _wavenumbers(points) / 1j).imag
    if waist >= 0.0:
        raise ValueError(
            f"for nu={nu} the symmetric minimiser would intersect itself (self-contact sets in"
            " near nu = 0.271); this reference only covers embedded shapes"
        )
    return a


def minimal_bending_energy(nu: float, modes: int = 16, points: int = 512) -> float:
    """Minimal ``E = 1/2 closed_integral(c**2 ds)`` over curves of area ``pi`` and reduced area
    ``nu``, with ``modes`` symmetric tangent-angle harmonics and ``points`` quadrature nodes."""
    nu = _check_nu(nu)
    a = _solve_symmetric(nu, modes, points)
    freq = 2.0 * np.arange(1, modes + 1)
    return float(np.sqrt(nu) * (np.pi + 0.5 * np.pi * np.sum(freq**2 * a**2)))


def minimal_bending_shape(nu: float, modes: int = 16, points: int = 512) -> np.ndarray:
    """The minimising curve as ``(points, 2)`` nodes equispaced in arclength, counter-clockwise,
    area ``pi``, area centroid at the origin, major axis along x1, first node at the tip on the
    positive x1 axis."""
    nu = _check_nu(nu)
    a = _solve_symmetric(nu, modes, points)
    t, freq, basis = _symmetric_basis(modes, points)
    scale = 1.0 / np.sqrt(nu)
    w = np.fft.fft(np.exp(1j * (t + a @ basis))) / points
    # Phase-shifting the series by pi/2 starts the nodes at the tip rather than at the waist.
    shift = np.exp(0.5j * np.pi * np.fft.fftfreq(points, 1.0 / points))
    z = scale * np.fft.ifft(w / _wavenumbers(points) / 1j * shift) * points
    t_tip = t + 0.5 * np.pi
    dz = scale * np.exp(1j * (t_tip + a @ np.sin(np.outer(freq, t_tip))))
    # Spectrally accurate (trapezoidal) boundary integrals give the area moments; symmetry makes
    # the centroid and the tilt vanish already, so these only guard the stated convention.
    h = 2.0 * np.pi / points
    x, y, dx, dy = z.real, z.imag, dz.real, dz.imag
    area = 0.5 * h * np.sum(x * dy - y * dx)
    z = z - complex(h * np.sum(0.5 * x**2 * dy), -h * np.sum(0.5 * y**2 * dx)) / area
    x, y = z.real, z.imag
    ixx = h * np.sum(x**3 * dy) / 3.0
    iyy = -h * np.sum(y**3 * dx) / 3.0
    ixy = 0.5 * h * np.sum(x**2 * y * dy)
    z = z * np.exp(-0.5j * np.arctan2(2.0 * ixy, ixx - iyy))
    if z[0].real < 0.0:
        z = -z
    return np.column_stack([z.real, z.imag])


def general_ansatz_energy(
    nu: float, harmonics: int = 16, points: int = 128, starts: int = 4, seed: int = 0
) -> float:
    """Lowest energy found with no symmetry imposed: ``theta = t + sum_{k=1..harmonics}
    (a_k sin k t + b_k cos k t)``, closure and area as constraints, SLSQP from ``starts``
    random starting shapes (half near the symmetric minimiser, half generic).

    The constant mode is left out because it is a rigid rotation.  The space contains the
    symmetric ansatz with ``harmonics // 2`` modes, so a lower minimum here would show that the
    symmetric shape is not the minimiser."""
    nu = _check_nu(nu)
    t = _nodes(points, harmonics)
    k = np.arange(1, harmonics + 1)
    basis = np.vstack([np.sin(np.outer(k, t)), np.cos(np.outer(k, t))])
    freq = np.r_[k, k].astype(float)
    target = nu * np.pi
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def constraint_parts(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = c.tobytes()
        if key not in cache:
            area, grad, _ = _area(c, basis, t)
            # Closure: the mean of exp(i theta) over the nodes must vanish.
            cos, sin = np.cos(t + c @ basis), np.sin(t + c @ basis)
            cache.clear()
            cache[key] = (
                np.array([area - target, cos.mean(), sin.mean()]),
                np.vstack([grad, -(basis @ sin) / points, (basis @ cos) / points]),
            )
        return cache[key]

    def energy(c: np.ndarray) -> float:
        return np.pi + 0.5 * np.pi * np.sum(freq**2 * c**2)

    def energy_grad(c: np.ndarray) -> np.ndarray:
        return np.pi * freq**2 * c

    symmetric = np.zeros(2 * harmonics)
    # sin(2 j t) is row 2 j - 1 of the sine block.
    symmetric[1:harmonics:2] = _solve_symmetric(nu, harmonics // 2, points)
    rng = np.random.default_rng(seed)
    best = np.inf
    for i in range(starts):
        noise = rng.standard_normal(2 * harmonics) / freq**2
        c0 = symmetric + 0.05 * noise if i % 2 == 0 else 0.5 * noise
        result = minimize(
            energy,
            c0,
            jac=energy_grad,
            method="SLSQP",
            constraints=[
                {
                    "type": "eq",
                    "fun": lambda c: constraint_parts(c)[0],
                    "jac": lambda c: constraint_parts(c)[1],
                }
            ],
            options={"ftol": 1e-15, "maxiter": 500},
        )
        if np.max(np.abs(constraint_parts(result.x)[0])) < 1e-10:
            best = min(best, energy(result.x))
    if not np.isfinite(best):
        raise RuntimeError(f"no start of the general ansatz reached a feasible shape for nu={nu}")
    return float(np.sqrt(nu) * best)
