"""Tests of solver.membrane: membrane forces, their frozen-geometry operators and energies.

References are independent of the module where possible: finite differences of the discrete
energies (f = −δE/δX), closed forms on circles and ellipses, explicit index loops for the matrix
layout, and higher resolutions for convergence.  Every check is paired with a variant that must
fail (flipped sign, wrong coefficient, non-rigid motion ...), so the tolerances discriminate.
"""
import numpy as np
import pytest
from scipy.integrate import quad

from pairflow.solver.curve import Curve, ellipse_axes_for_reduced_area, spectral_derivative
from pairflow.solver.membrane import (
    arclength_derivative_matrix,
    bending_energy,
    bending_operator,
    bending_scalar_operator,
    differentiation_matrix,
    drop_force,
    drop_operator,
    line_energy,
    per_component,
    sigma_from_zeta,
    surface_divergence_operator,
    tension_energy,
    tension_operator,
    times_per_component,
    vesicle_force,
    vesicle_force_from_zeta,
    zeta_from_sigma,
)

TWO_PI = 2.0 * np.pi
NU = 0.65  # the paper's reduced area


def grid(N):
    return TWO_PI * np.arange(N) / N


def ellipse(N):
    return Curve.ellipse_with_reduced_area(NU, N)


def star(N, amp=0.1, lobes=3, warp=0.25):
    """r(φ) = 1 + amp·cos(lobes·φ) sampled at φ = θ + warp·sin θ: a NON-uniform parametrisation
    (|X′| varies by ±25 % on top of the shape's own variation)."""
    th = grid(N)
    ph = th + warp * np.sin(th)
    r = 1.0 + amp * np.cos(lobes * ph)
    return Curve(np.column_stack((r * np.cos(ph), r * np.sin(ph))))


CURVES = {"ellipse64": lambda: ellipse(64), "ellipse128": lambda: ellipse(128),
          "star64": lambda: star(64)}


def smooth_field(N, seed, K=4):
    """A smooth random scalar nodal field (Fourier modes ≤ K, decaying), O(1), positive mean."""
    rng = np.random.default_rng(seed)
    th = grid(N)
    a, b = rng.standard_normal((2, K + 1)) / (1.0 + np.arange(K + 1)) ** 2
    return 1.0 + sum(a[k] * np.cos(k * th) + b[k] * np.sin(k * th) for k in range(K + 1)) * 0.3


def smooth_perturbation(N, seed, K=5, amp=0.1):
    """Smooth random δX (N, 2): Fourier modes ≤ K with decaying random coefficients."""
    rng = np.random.default_rng(1000 + seed)
    th = grid(N)
    dX = np.zeros((N, 2))
    for k in range(K + 1):
        c = rng.standard_normal((2, 2)) / (1.0 + k) ** 2
        dX += np.outer(np.cos(k * th), c[0]) + np.outer(np.sin(k * th), c[1])
    return amp * dX / np.abs(dX).max()


def d_ds_chain(curve, f, times):
    out = np.asarray(f, dtype=float)
    for _ in range(times):
        out = curve.d_ds(out)
    return out


def bending_roundoff(curve):
    """Round-off scale of an explicit −∂s⁴ on ``curve``: ε·(N/2 / min|X′|)⁴·max|X|."""
    return 2e-15 * (curve.N / 2 / curve.speed.min()) ** 4 * max(1.0, np.abs(curve.nodes).max())


# --- finite-difference variational checks ---------------------------------------------------

FD_EPS = 1e-4  # with |δX| ≤ 0.1: truncation ~1e-11, rounding ~1e-12 (relative)


def fd_mismatch(curve, energy, force, dX, eps=FD_EPS):
    """Relative mismatch between the central difference of ``energy`` along δX and
    −Σ f·δX ds (the ds of the unperturbed curve)."""
    fd = (energy(Curve(curve.nodes + eps * dX)) - energy(Curve(curve.nodes - eps * dX))) / (2 * eps)
    predicted = -np.sum(force * dX * curve.ds[:, None])
    return abs(fd - predicted) / abs(predicted)


def energy_and_force(kind, curve):
    """(E as a function of a curve, f on ``curve``) for one of the three energies."""
    if kind == "bending":  # E = ½∮c² ds, f = vesicle force with ζ = 0
        return bending_energy, vesicle_force(curve, -1.5 * curve.curvature**2)
    if kind == "tension":  # E = ∮ζ ds, ζ a fixed nodal field, f = ∂s(ζ X_s)
        zeta = smooth_field(curve.N, seed=7)
        return (lambda c: tension_energy(c, zeta),
                vesicle_force(curve, zeta) - vesicle_force(curve, 0.0))
    if kind == "line":  # E = perimeter, f = −c n
        return line_energy, drop_force(curve)
    raise ValueError(kind)


@pytest.mark.parametrize("curve_name, kind", [
    ("ellipse64", "tension"), ("ellipse64", "line"), ("ellipse128", "bending"),
    ("star64", "bending"), ("star64", "tension"), ("star64", "line"),
])
def test_force_is_minus_energy_gradient(curve_name, kind):
    curve = CURVES[curve_name]()
    energy, f = energy_and_force(kind, curve)
    for seed in range(3):
        dX = smooth_perturbation(curve.N, seed)
        assert fd_mismatch(curve, energy, f, dX) < 1e-7, (curve_name, kind, seed)
        # the check discriminates: the opposite sign is off by 2 (relative)
        assert fd_mismatch(curve, energy, -f, dX) > 1.0


def test_tension_part_of_vesicle_force_is_d_ds_of_zeta_tangent():
    # the "tension" case above obtains ∂s(ζX_s) as a difference of vesicle forces; pin it down
    curve = star(64)
    zeta = smooth_field(64, seed=7)
    direct = curve.d_ds(zeta[:, None] * curve.tangent)
    got = vesicle_force(curve, zeta) - vesicle_force(curve, 0.0)
    assert np.allclose(got, direct, rtol=0, atol=1e-12 * np.abs(direct).max())


def test_bending_gradient_check_discriminates_the_coefficient():
    # a plausible slip, σ = −½c² instead of −(3/2)c², must fail the same check
    curve = ellipse(128)
    wrong = vesicle_force(curve, -0.5 * curve.curvature**2)
    for seed in range(3):
        assert fd_mismatch(curve, bending_energy, wrong, smooth_perturbation(128, seed)) > 1e-3


def test_bending_gradient_mismatch_is_discretisation_only():
    # on the ν = 0.65 ellipse N = 64 under-resolves c (mismatch ~1e-6); it vanishes with N
    dX64 = smooth_perturbation(64, 0)
    coarse = ellipse(64)
    fine = ellipse(128)
    dX128 = smooth_perturbation(128, 0)
    m64 = fd_mismatch(coarse, bending_energy, vesicle_force(coarse, -1.5 * coarse.curvature**2),
                      dX64)
    m128 = fd_mismatch(fine, bending_energy, vesicle_force(fine, -1.5 * fine.curvature**2), dX128)
    assert m128 < 1e-8
    assert m128 < 1e-2 * m64


# --- circles --------------------------------------------------------------------------------

def test_unit_circle_with_zeta_half_has_zero_vesicle_force():
    # few nodes: a circle is exact at any N, while the round-off of −∂s⁴ grows like (N/2)⁴
    c = Curve.circle(1.0, 16)
    assert np.abs(vesicle_force_from_zeta(c, 0.5)).max() < 1e-12
    assert np.abs(vesicle_force(c, sigma_from_zeta(c, 0.5))).max() < 1e-12  # σ = −1
    assert np.abs(vesicle_force(c, -1.0)).max() < 1e-12
    # and not for another tension: f = (½ − ζ) n
    assert np.allclose(vesicle_force_from_zeta(c, 0.0), 0.5 * c.normal, atol=1e-12)


@pytest.mark.parametrize("r, zeta", [(0.5, 0.0), (2.0, 0.0), (0.7, 1.3), (3.0, -0.4)])
def test_circle_vesicle_force_is_c3_over_2_minus_c_zeta_normal(r, zeta):
    circ = Curve.circle(r, 16, center=(0.3, -1.1))
    expected = (0.5 / r**3 - zeta / r) * circ.normal
    tol = 1e-12 * max(1.0, r**-4)
    assert np.allclose(vesicle_force(circ, sigma_from_zeta(circ, zeta)), expected, rtol=0, atol=tol)
    assert np.allclose(vesicle_force_from_zeta(circ, zeta), expected, rtol=0, atol=tol)
    # at N = 64 only the round-off floor of −∂s⁴ changes
    big = Curve.circle(r, 64, center=(0.3, -1.1))
    assert np.allclose(vesicle_force(big, sigma_from_zeta(big, zeta)),
                       (0.5 / r**3 - zeta / r) * big.normal, rtol=0, atol=bending_roundoff(big))
    assert bending_energy(circ) == pytest.approx(np.pi / r, rel=1e-13)
    assert tension_energy(circ, zeta) == pytest.approx(TWO_PI * r * zeta, rel=1e-13, abs=1e-13)


@pytest.mark.parametrize("r, gamma", [(1.0, 1.0), (0.4, 1.0), (2.5, 0.3)])
def test_drop_circle_force_is_uniform_inward_pressure(r, gamma):
    circ = Curve.circle(r, 40, center=(1.0, 0.5))
    assert np.allclose(drop_force(circ, gamma), -gamma / r * circ.normal, rtol=0, atol=1e-12)
    assert np.allclose(drop_operator(circ, gamma) @ circ.nodes.ravel(),
                       (-gamma / r * circ.normal).ravel(), rtol=0, atol=1e-11)
    assert line_energy(circ, gamma) == pytest.approx(gamma * TWO_PI * r, rel=1e-13)
    if r == 1.0 and gamma == 1.0:
        assert np.allclose(drop_force(circ), -circ.normal, rtol=0, atol=1e-12)


def test_bending_energy_of_ellipse_matches_quadrature():
    a, b = ellipse_axes_for_reduced_area(NU)
    exact, _ = quad(lambda t: 0.5 * a * a * b * b / (a * a * np.sin(t) ** 2
                                                      + b * b * np.cos(t) ** 2) ** 2.5,
                    0.0, TWO_PI, epsabs=1e-13, epsrel=1e-13, limit=200)
    assert bending_energy(ellipse(192)) == pytest.approx(exact, rel=1e-11)
    assert line_energy(ellipse(64)) == pytest.approx(ellipse(64).perimeter, rel=1e-15)


# --- the two forms of the vesicle force -----------------------------------------------------

@pytest.mark.parametrize("make, N, tol", [(ellipse, 192, 1e-9), (star, 128, 1e-8)])
def test_zeta_form_equals_sigma_form(make, N, tol):
    curve = make(N)
    zeta = smooth_field(N, seed=3)
    f_zeta = vesicle_force_from_zeta(curve, zeta)
    f_sigma = vesicle_force(curve, sigma_from_zeta(curve, zeta))
    scale = np.abs(f_sigma).max()
    assert np.abs(f_zeta - f_sigma).max() < tol * scale
    # with the wrong σ (forgetting −(3/2)c²) they differ at O(1)
    assert np.abs(f_zeta - vesicle_force(curve, zeta)).max() > 1e-2 * scale
    # and the agreement is spectral: much worse at a quarter of the nodes
    coarse = make(N // 4)
    zc = smooth_field(N // 4, seed=3)
    err_coarse = np.abs(vesicle_force_from_zeta(coarse, zc)
                        - vesicle_force(coarse, sigma_from_zeta(coarse, zc))).max()
    assert err_coarse > 1e3 * np.abs(f_zeta - f_sigma).max()


def test_sigma_zeta_conversions():
    curve = star(64)
    zeta = smooth_field(64, seed=5)
    sigma = sigma_from_zeta(curve, zeta)
    assert np.allclose(sigma, zeta - 1.5 * curve.curvature**2, rtol=0, atol=1e-14)
    assert np.allclose(zeta_from_sigma(curve, sigma), zeta, rtol=0, atol=1e-13)
    assert np.allclose(sigma_from_zeta(curve, 0.25), 0.25 - 1.5 * curve.curvature**2, atol=0)


def test_scalar_tension_is_broadcast():
    curve = star(64)
    assert np.array_equal(vesicle_force(curve, 0.3), vesicle_force(curve, np.full(64, 0.3)))
    assert np.array_equal(vesicle_force_from_zeta(curve, 0.3),
                          vesicle_force_from_zeta(curve, np.full(64, 0.3)))


# --- differentiation matrices ---------------------------------------------------------------

@pytest.mark.parametrize("N", [8, 9, 16, 31, 64])
def test_differentiation_matrix(N):
    D = differentiation_matrix(N)
    assert D.shape == (N, N)
    assert np.array_equal(D.T, -D)
    assert np.all(np.diag(D) == 0.0)
    th = grid(N)
    for k in range(0, (N + 1) // 2):  # every degree < N/2 exactly
        assert np.allclose(D @ np.cos(k * th), -k * np.sin(k * th), rtol=0, atol=1e-13 * N)
        assert np.allclose(D @ np.sin(k * th), k * np.cos(k * th), rtol=0, atol=1e-13 * N)
    f = np.random.default_rng(N).standard_normal(N)
    assert np.allclose(D @ f, spectral_derivative(f), rtol=0, atol=1e-13 * N)
    if N % 2 == 0:  # the Nyquist convention of spectral_derivative: d/dθ cos(Nθ/2) -> 0
        assert np.abs(D @ np.cos(N // 2 * th)).max() < 1e-12 * N


def test_differentiation_matrix_rejects_bad_size():
    for bad in (1, 0, 2.5):
        with pytest.raises(ValueError):
            differentiation_matrix(bad)


def test_arclength_derivative_matrix():
    curve = star(64)
    Ds = arclength_derivative_matrix(curve)
    assert np.allclose(Ds @ curve.nodes, curve.tangent, rtol=0, atol=1e-12)
    f = smooth_field(64, seed=2)
    assert np.allclose(Ds @ f, curve.d_ds(f), rtol=0, atol=1e-12)
    assert np.allclose(Ds, differentiation_matrix(64) / curve.speed[:, None], rtol=0, atol=0)


# --- frozen-geometry operators --------------------------------------------------------------

@pytest.mark.parametrize("make", [ellipse, star])
def test_operators_equal_direct_forms(make):
    curve = make(64)
    N = curve.N
    X = curve.nodes
    sigma = sigma_from_zeta(curve, smooth_field(N, seed=4))
    B = bending_operator(curve)
    T = tension_operator(curve)
    assert B.shape == (2 * N, 2 * N) and T.shape == (2 * N, N)
    tol = bending_roundoff(curve)
    assert np.allclose(B @ X.ravel(), -d_ds_chain(curve, X, 4).ravel(), rtol=0, atol=tol)
    tension_direct = curve.d_ds(sigma[:, None] * curve.tangent)
    assert np.allclose(T @ sigma, tension_direct.ravel(), rtol=0, atol=1e-11)
    assert np.allclose(B @ X.ravel() + T @ sigma, vesicle_force(curve, sigma).ravel(),
                       rtol=0, atol=tol)
    Dd = drop_operator(curve)
    assert Dd.shape == (2 * N, 2 * N)
    assert np.allclose(Dd @ X.ravel(), drop_force(curve).ravel(), rtol=0, atol=1e-10)
    assert np.allclose(drop_operator(curve, 0.3) @ X.ravel(), drop_force(curve, 0.3).ravel(),
                       rtol=0, atol=1e-10)


@pytest.mark.parametrize("make, N", [(ellipse, 256), (star, 128)])
def test_drop_force_is_minus_c_n_to_spectral_accuracy(make, N):
    # γ∂s(X_s) (the chain of first derivatives) against −c n (Curve's curvature from X′, X″)
    curve = make(N)
    assert np.allclose(drop_force(curve), -curve.curvature[:, None] * curve.normal,
                       rtol=0, atol=1e-11)
    assert np.allclose(drop_force(curve, 2.5), -2.5 * curve.curvature[:, None] * curve.normal,
                       rtol=0, atol=3e-11)
    coarse = make(N // 4)
    err = np.abs(drop_force(coarse) + coarse.curvature[:, None] * coarse.normal).max()
    assert 1e-8 < err < 1e-2  # spectral, not exact: the two forms are different discretisations


def test_operators_act_linearly_on_any_field_with_frozen_geometry():
    # applied to a velocity-like field V (not the positions), per component, interleaved
    curve = star(64)
    V = smooth_perturbation(64, seed=9) + np.array([0.4, -0.2])
    assert np.allclose(bending_operator(curve) @ V.ravel(), -d_ds_chain(curve, V, 4).ravel(),
                       rtol=0, atol=bending_roundoff(curve))
    assert np.allclose(drop_operator(curve, 2.0) @ V.ravel(), 2.0 * d_ds_chain(curve, V, 2).ravel(),
                       rtol=0, atol=1e-10)
    div = curve.d_ds(V)
    assert np.allclose(surface_divergence_operator(curve) @ V.ravel(),
                       np.sum(curve.tangent * div, axis=1), rtol=0, atol=1e-11)


def test_operator_layout_matches_explicit_index_loops():
    curve = star(16)
    N = curve.N
    Ds = arclength_derivative_matrix(curve)
    t = curve.tangent
    T_ref = np.zeros((2 * N, N))
    Div_ref = np.zeros((N, 2 * N))
    B_ref = np.zeros((2 * N, 2 * N))
    Ds4 = np.linalg.matrix_power(Ds, 4)
    for k in range(N):
        for j in range(N):
            for c in range(2):
                T_ref[2 * k + c, j] = Ds[k, j] * t[j, c]
                Div_ref[k, 2 * j + c] = t[k, c] * Ds[k, j]
                B_ref[2 * k + c, 2 * j + c] = -Ds4[k, j]
    assert np.allclose(tension_operator(curve), T_ref, rtol=1e-13, atol=0)
    assert np.allclose(surface_divergence_operator(curve), Div_ref, rtol=1e-13, atol=0)
    assert np.allclose(bending_operator(curve), B_ref, rtol=1e-12, atol=1e-12 * np.abs(Ds4).max())


@pytest.mark.parametrize("make, N", [(ellipse, 64), (star, 64), (star, 33)])
def test_divergence_and_tension_are_minus_adjoint(make, N):
    curve = make(N)
    Div = surface_divergence_operator(curve)
    T = tension_operator(curve)
    assert Div.shape == (N, 2 * N)
    rng = np.random.default_rng(N)
    ds = curve.ds
    for _ in range(3):
        sigma = rng.standard_normal(N)
        u = rng.standard_normal((N, 2))
        lhs = np.sum(sigma * (Div @ u.ravel()) * ds)
        rhs = -np.sum((T @ sigma).reshape(N, 2) * u * ds[:, None])
        scale = np.sum(np.abs(sigma * (Div @ u.ravel()) * ds))
        assert abs(lhs - rhs) < 1e-13 * scale
        assert abs(lhs + rhs) > 1e-3 * scale  # the minus sign matters


@pytest.mark.parametrize("curve_factory", [lambda: Curve.circle(1.3, 32, center=(0.5, 2.0)),
                                           lambda: ellipse(64), lambda: star(64)])
def test_surface_divergence_of_rigid_motions_and_dilation(curve_factory):
    curve = curve_factory()
    N = curve.N
    Div = surface_divergence_operator(curve)
    X = curve.nodes
    translation = np.tile([0.7, -1.9], (N, 1))
    rotation = np.column_stack((-X[:, 1], X[:, 0]))
    assert np.abs(Div @ translation.ravel()).max() < 1e-12
    assert np.abs(Div @ rotation.ravel()).max() < 1e-11
    # dilation about any point: t·∂sX = |t|² = 1 on every curve
    assert np.allclose(Div @ (X - [0.2, 0.1]).ravel(), 1.0, rtol=0, atol=1e-11)
    # a non-rigid motion (stretch along x) is not divergence free: t_x²
    stretch = np.column_stack((X[:, 0], np.zeros(N)))
    assert np.allclose(Div @ stretch.ravel(), curve.tangent[:, 0] ** 2, rtol=0, atol=1e-11)
    assert np.abs(Div @ stretch.ravel()).max() > 0.5


# --- convergence ----------------------------------------------------------------------------

def test_vesicle_force_converges_spectrally_on_the_ellipse():
    M = 256

    def force(N):
        c = ellipse(N)
        th = grid(N)
        zeta = 0.7 + 0.3 * np.cos(th) + 0.2 * np.sin(2 * th)
        return vesicle_force(c, sigma_from_zeta(c, zeta))

    ref = force(M)
    scale = np.abs(ref).max()
    err = {N: np.abs(force(N) - ref[:: M // N]).max() / scale for N in (32, 64, 128)}
    r1, r2 = err[64] / err[32], err[128] / err[64]
    assert err[128] < 1e-5
    assert r1 < 0.1
    # geometric decay ρ^N: the ratio over a doubling squares (an algebraic N^-p keeps it fixed)
    assert r2 < 10 * r1**2


# --- validation -----------------------------------------------------------------------------

def test_input_validation():
    curve = star(32)
    with pytest.raises(ValueError):
        vesicle_force(curve, np.zeros(31))
    with pytest.raises(ValueError):
        vesicle_force_from_zeta(curve, np.zeros((32, 2)))
    with pytest.raises(ValueError):
        vesicle_force(curve, np.full(32, np.nan))
    for bad in (0.0, -1.0, np.inf):
        with pytest.raises(ValueError):
            drop_force(curve, bad)
        with pytest.raises(ValueError):
            drop_operator(curve, bad)
        with pytest.raises(ValueError):
            line_energy(curve, bad)
    with pytest.raises(TypeError):
        bending_operator(curve.nodes)


def test_per_component_product_equals_the_dense_one():
    """``times_per_component(S, A)`` is ``S @ per_component(A)`` (the blocks ``S_ij L_j``) for a
    non-square S; the twin with the components' order swapped must differ."""
    rng = np.random.default_rng(4)
    N, R = 12, 14
    S, A = rng.normal(size=(R, 2 * N)), rng.normal(size=(N, N))
    dense = S @ per_component(A)
    assert np.abs(times_per_component(S, A) - dense).max() < 1e-13 * np.abs(dense).max()
    swapped = S.reshape(R, N, 2)[:, :, ::-1].reshape(R, 2 * N)
    assert np.abs(times_per_component(swapped, A) - dense).max() > 1e-2
    curve = Curve.ellipse(1.2, 0.7, 16)
    assert np.allclose(per_component(bending_scalar_operator(curve)), bending_operator(curve),
                       rtol=0, atol=0)
