"""Membrane mechanics on a closed curve: forces, their linearised operators, energies (pure NumPy).

Units of docs/physics.md: bending rigidity ``κ = 1`` for vesicles, line tension ``γ = 1`` for
drops unless given (the paper's ``ζ0``).  Names as in docs/equations.md, "Names": ``σ`` is the
membrane tension of our scheme, ``ζ`` the paper's Lagrange multiplier, ``σ = ζ − (3/2) c²``.

Geometry conventions are those of :mod:`solver.curve`: counter-clockwise nodes, tangent
``t = X_s``, OUTWARD normal ``n``, curvature ``c > 0`` on a convex curve with ``t_s = −c n``
(so ``X_ss = −c n``).

Every arclength derivative is ``∂s = (1/|X′|) ∂θ`` with the spectral ``∂θ`` on the curve's own
equispaced parametrisation (which need not be arclength), applied REPEATEDLY: ``∂s⁴ X`` means
``∂s(∂s(∂s(∂s X)))``.  The direct forms below and the matrices agree to round-off because both
are this same chain; the paper's closed forms (``c_ss``, ``c³`` ...) agree with them to spectral
accuracy.

Forces (paper Eq. (3), dimensionless Eq. (17); docs/stepper.md, "The forces in the form an
implicit scheme needs"; docs/physics.md, "Membrane forces"):

- vesicle: ``f = (c_ss + c³/2) n − c ζ n + ζ_s t = −X_ssss + ∂s(σ X_s)``, ``σ = ζ − (3/2) c²``;
- drop: ``f = γ X_ss = −γ c n``.

Both are ``f = −δE/δX`` for ``E = ½∮c² ds + ∮ζ ds`` (paper Eq. (1)) and ``E = γ·perimeter``
(paper Eq. (2)), checked by finite differences of the discrete energies in
``tests/test_membrane.py``.

Matrices use the interleaved layout of :mod:`solver.potentials`: a position, velocity or force
(N, 2) is flattened row-major (index ``2k + component``); a scalar field (tension) is (N,).  The
operators are built on the FROZEN geometry of the curve (``1/|X′|`` and ``X_s`` fixed), which is
what a semi-implicit step needs:

- ``bending_operator``        (2N×2N)  X ↦ −∂s⁴ X  per component;
- ``tension_operator``        (2N×N)   σ ↦ ∂s(σ X_s);
- ``surface_divergence_operator`` (N×2N) u ↦ X_s·∂s u;
- ``drop_operator``           (2N×2N)  X ↦ γ ∂s² X.

The per-component operators also come as (N×N) ``*_scalar_operator`` matrices, ``A`` with
``per_component(A) = A ⊗ I₂`` the interleaved form; ``times_per_component(S, A)`` multiplies by
it without forming it (the steady solver's preconditioner, and the time step's blocks without
the mirror; with it, the step folds ``A ⊗ I₂`` first, ``solver.stepper.freeze``).

``surface_divergence_operator`` and ``−tension_operator`` are adjoint in the arclength inner
product ``⟨a, b⟩ = Σ a·b ds`` exactly (to round-off), since ``diag(ds)·∂s = Δθ·D`` and the
spectral ``D`` is skew-symmetric.

Discrete exactness: ``tension_operator``/``drop_force`` are EXACTLY (to round-off) minus the
gradients of the discrete ``Σζ ds`` and ``Σ ds`` (``D`` skew); the bending force is the gradient of
``½Σc² ds`` only to spectral accuracy (the ν = 0.65 ellipse needs N ≳ 96 for 1e-9; at N = 64 the
mismatch is ~1e-6 because its curvature is under-resolved there).

Conditioning: ``‖∂s⁴‖ ≈ (N/2 / min|X′|)⁴`` (measured ‖·‖₂ on the ν = 0.65 ellipse: 2.9e6, 7.1e7,
1.5e9 at N = 64, 128, 256), so an explicitly evaluated bending force carries a round-off floor of
about ``1e-16·‖X‖·(N/2/min|X′|)⁴`` (4e-11 on the unit circle at N = 64) and explicit time steps
are limited to ``Δt ~ ds⁴``; treat ``bending_operator`` implicitly (cond(I − 1e-3·B) is 3e3, 7e4,
1.6e6 at those N).
"""
from __future__ import annotations

import numpy as np

from .curve import Curve, differentiation_matrix

__all__ = [
    "differentiation_matrix",
    "arclength_derivative_matrix",
    "vesicle_force",
    "vesicle_force_from_zeta",
    "sigma_from_zeta",
    "zeta_from_sigma",
    "drop_force",
    "bending_operator",
    "tension_operator",
    "surface_divergence_operator",
    "drop_operator",
    "per_component",
    "times_per_component",
    "bending_scalar_operator",
    "tension_stiffness_scalar_operator",
    "drop_scalar_operator",
    "bending_energy",
    "tension_energy",
    "line_energy",
]


# --- helpers ----------------------------------------------------------------------------------

def _check_curve(curve) -> Curve:
    if not isinstance(curve, Curve):
        raise TypeError(f"expected a solver.curve.Curve, got {type(curve).__name__}")
    return curve


def _nodal(curve: Curve, field, name: str) -> np.ndarray:
    """``field`` as an (N,) float array: a scalar is broadcast, anything else must be (N,)."""
    a = np.asarray(field, dtype=float)
    if a.ndim == 0:
        a = np.full(curve.N, float(a))
    if a.shape != (curve.N,):
        raise ValueError(f"{name} must be a scalar or have shape ({curve.N},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _positive(value, name: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0.0):
        raise ValueError(f"{name}={value} must be positive and finite")
    return v


def _interleave_vector_rows(blocks: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(M_x, M_y), each (N, K) giving the x and y rows -> (2N, K) with row ``2k + c``."""
    N, K = blocks[0].shape
    return np.stack(blocks, axis=1).reshape(2 * N, K)


def _interleave_vector_cols(blocks: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """(M_x, M_y), each (K, N) acting on the x and y components -> (K, 2N), column ``2j + c``."""
    K, N = blocks[0].shape
    return np.stack(blocks, axis=2).reshape(K, 2 * N)


# --- differentiation --------------------------------------------------------------------------

def arclength_derivative_matrix(curve: Curve) -> np.ndarray:
    """``∂s = diag(1/|X′|)·D_θ`` (N, N) on the frozen parametrisation of ``curve``."""
    return _check_curve(curve).arclength_derivative


# --- tension variables ------------------------------------------------------------------------

def sigma_from_zeta(curve: Curve, zeta) -> np.ndarray:
    """``σ = ζ − (3/2) c²`` (docs/stepper.md, vesicle force; docs/equations.md, "Names"): the
    tension of the ``∂s(σX_s)`` form from the paper's ``ζ`` (the Lagrange multiplier of
    ``∮ζ ds`` in paper Eq. (1)).  The paper's scheme converts its ζ with this at its boundary."""
    curve = _check_curve(curve)
    return _nodal(curve, zeta, "zeta") - 1.5 * curve.curvature**2


def zeta_from_sigma(curve: Curve, sigma) -> np.ndarray:
    """``ζ = σ + (3/2) c²``, the inverse of :func:`sigma_from_zeta`."""
    curve = _check_curve(curve)
    return _nodal(curve, sigma, "sigma") + 1.5 * curve.curvature**2


# --- forces -----------------------------------------------------------------------------------

def vesicle_force(curve: Curve, sigma) -> np.ndarray:
    """Vesicle membrane force ``f = −X_ssss + ∂s(σ X_s)`` (N, 2): paper Eq. (3) (vesicles) in
    the tension form of docs/stepper.md, "The forces in the form an implicit scheme needs", κ = 1.

    ``sigma`` (the tension σ) is (N,) or a scalar.  With ``σ = ζ − (3/2)c²`` this is the paper's
    ``(c_ss + c³/2) n − cζ n + ζ_s t``; with ``σ = −(3/2)c²`` (ζ = 0) it is the pure bending force
    ``−δ(½∮c² ds)/δX``.  Equals ``bending_operator(curve) @ X.ravel() + tension_operator(curve) @
    σ`` to round-off.

    Dimensionless (κ = 1): paper Eq. (17).
    """
    curve = _check_curve(curve)
    sigma = _nodal(curve, sigma, "sigma")
    t = np.asarray(curve.tangent)
    x4 = curve.d_ds(curve.d_ds(curve.d_ds(t)))
    return -x4 + curve.d_ds(sigma[:, None] * t)


def vesicle_force_from_zeta(curve: Curve, zeta) -> np.ndarray:
    """The paper's vesicle force ``f = (c_ss + c³/2) n − c ζ n + ζ_s t`` (N, 2): paper Eq. (3)
    (dimensionless: Eq. (17); docs/physics.md, "Membrane forces"), κ = 1, evaluated from the
    curvature directly, with the paper's multiplier ζ (not the tension σ).

    Mathematically identical to ``vesicle_force(curve, sigma_from_zeta(curve, zeta))``;
    numerically the two agree to spectral accuracy (not round-off: different derivative chains).
    """
    curve = _check_curve(curve)
    zeta = _nodal(curve, zeta, "zeta")
    c = np.asarray(curve.curvature)
    css = curve.d_ds(curve.d_ds(c))
    normal_part = css + 0.5 * c**3 - c * zeta
    return normal_part[:, None] * curve.normal + curve.d_ds(zeta)[:, None] * curve.tangent


def drop_force(curve: Curve, gamma: float = 1.0) -> np.ndarray:
    """Drop interface force ``f = γ X_ss = −γ c n`` (N, 2): paper Eq. (3) (drops, ``γ = ζ0``;
    docs/physics.md, "Membrane forces"; docs/stepper.md), evaluated as ``γ ∂s(X_s)`` so that it
    equals ``drop_operator(curve, γ) @ X.ravel()`` to round-off (and ``−γ c n`` to spectral
    accuracy).

    Dimensionless (γ = 1): paper Eq. (17).
    """
    curve = _check_curve(curve)
    gamma = _positive(gamma, "gamma")
    return gamma * curve.d_ds(np.asarray(curve.tangent))


# --- linear operators on the frozen geometry --------------------------------------------------

def per_component(A: np.ndarray) -> np.ndarray:
    """The interleaved (2N, 2N) form ``A ⊗ I₂`` of an (N, N) operator that acts on each
    component of a position alike (the ``*_scalar_operator`` functions)."""
    N = A.shape[0]
    out = np.zeros((2 * N, 2 * A.shape[1]))
    out[0::2, 0::2] = A  # the same entries as np.kron(A, np.eye(2)), in a tenth of its time
    out[1::2, 1::2] = A
    return out


def times_per_component(S: np.ndarray, A: np.ndarray) -> np.ndarray:
    """``S @ per_component(A)`` for an (R, 2N) ``S``, without forming the (2N, 2N) matrix: half
    the flops of the dense product, none of the Kronecker product's (``S_ij L_j`` in
    ``solver.steady``'s preconditioner and in the time step without the mirror)."""
    R, N = S.shape[0], A.shape[0]
    left = S.reshape(R, N, 2).transpose(0, 2, 1).reshape(2 * R, N)
    return (left @ A).reshape(R, 2, N).transpose(0, 2, 1).reshape(R, 2 * N)


def bending_scalar_operator(curve: Curve) -> np.ndarray:
    """(N, N) matrix of ``x ↦ −∂s⁴ x`` for one component (``bending_operator`` per component)."""
    Ds = arclength_derivative_matrix(curve)
    Ds2 = Ds @ Ds
    return -(Ds2 @ Ds2)


def bending_operator(curve: Curve) -> np.ndarray:
    """(2N, 2N) matrix of ``X ↦ −∂s⁴ X`` per component, interleaved (docs/stepper.md, the
    ``−∂s⁴ Xⁿ⁺¹`` term of the semi-implicit step; the bending part of paper Eq. (3)), κ = 1.
    ``‖·‖ ≈ (N/2 / min|X′|)⁴``."""
    return per_component(bending_scalar_operator(curve))


def tension_operator(curve: Curve) -> np.ndarray:
    """(2N, N) matrix of ``σ ↦ ∂s(σ X_s)`` with the frozen tangent ``X_s`` (docs/stepper.md,
    the ``∂s(σⁿ⁺¹ Xsⁿ)`` term; the tension part of paper Eq. (3) in σ form): row ``2k + c`` is
    ``(∂s diag(t_c))[k]``."""
    Ds = arclength_derivative_matrix(curve)
    t = curve.tangent
    return _interleave_vector_rows((Ds * t[None, :, 0], Ds * t[None, :, 1]))


def tension_stiffness_scalar_operator(curve: Curve, sigma) -> np.ndarray:
    """(N, N) matrix of ``x ↦ ∂s(σ ∂s x)`` for one component (``tension_stiffness_operator``
    per component)."""
    Ds = arclength_derivative_matrix(curve)
    sigma = _nodal(curve, sigma, "sigma")
    return Ds @ (sigma[:, None] * Ds)


def tension_stiffness_operator(curve: Curve, sigma) -> np.ndarray:
    """(2N, 2N) matrix of ``X ↦ ∂s(σ ∂s X)`` per component for a given tension ``σ``: the
    derivative of the tension force ``∂s(σ X_s)`` with respect to the positions, i.e. the
    implicit tension coupling ``∂s(σⁿ ∂s(X^{n+1} − Xⁿ))`` of docs/stepper.md, "A first-order
    semi-implicit step"."""
    return per_component(tension_stiffness_scalar_operator(curve, sigma))


def surface_divergence_operator(curve: Curve) -> np.ndarray:
    """(N, 2N) matrix of ``u ↦ X_s·∂s u`` (docs/stepper.md, local inextensibility
    ``X_s·∂s u = 0``, the constraint whose multiplier is σ) with the frozen tangent; column
    ``2j + c``.  Its adjoint in ``Σ · ds`` is ``−tension_operator``."""
    Ds = arclength_derivative_matrix(curve)
    t = curve.tangent
    return _interleave_vector_cols((t[:, 0, None] * Ds, t[:, 1, None] * Ds))


def drop_scalar_operator(curve: Curve, gamma: float = 1.0) -> np.ndarray:
    """(N, N) matrix of ``x ↦ γ ∂s² x`` for one component (``drop_operator`` per component)."""
    gamma = _positive(gamma, "gamma")
    Ds = arclength_derivative_matrix(curve)
    return gamma * (Ds @ Ds)


def drop_operator(curve: Curve, gamma: float = 1.0) -> np.ndarray:
    """(2N, 2N) matrix of ``X ↦ γ ∂s² X`` per component, interleaved: paper Eq. (3) for drops as
    a linear operator (docs/stepper.md, "The forces in the form an implicit scheme needs")."""
    return per_component(drop_scalar_operator(curve, gamma))


# --- energies ---------------------------------------------------------------------------------

def bending_energy(curve: Curve) -> float:
    """Helfrich bending energy ``½∮c² ds``, the first term of paper Eq. (1) (docs/physics.md,
    "Membrane forces"), trapezoid rule, κ = 1."""
    curve = _check_curve(curve)
    return float(0.5 * np.sum(curve.curvature**2 * curve.ds))


def tension_energy(curve: Curve, zeta) -> float:
    """``∮ζ ds``, the multiplier term of paper Eq. (1), with the paper's ζ attached to the
    nodes (docs/physics.md, "Membrane forces"); its ``−δ/δX`` at fixed nodal ζ is
    ``∂s(ζ X_s)``."""
    curve = _check_curve(curve)
    return float(np.sum(_nodal(curve, zeta, "zeta") * curve.ds))


def line_energy(curve: Curve, gamma: float = 1.0) -> float:
    """Drop interface energy ``γ·perimeter``: paper Eq. (2) with ``ζ0 = γ``; ``−δ/δX`` is
    ``drop_force`` (docs/physics.md, "Membrane forces")."""
    curve = _check_curve(curve)
    return _positive(gamma, "gamma") * curve.perimeter
