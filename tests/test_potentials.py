"""Single-layer quadratures: exact solutions, spectral convergence, near-singular accuracy,
dense operators against matrix-free products."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver import potentials as P
from pairflow.solver.curve import Curve, fourier_eval, fourier_resample
from pairflow.solver.greens import channel_green_reference, free_space_green, kernels


def star(N, center=(0.0, 0.0)):
    def r(t):
        return 1.0 + 0.2 * np.cos(5 * t)
    return Curve.from_function(
        lambda t: (center[0] + r(t) * np.cos(t), center[1] + r(t) * np.sin(t)), N)


def density(curve):
    """A smooth density with non-zero total force (so additive constants in G matter)."""
    th = 2 * np.pi * np.arange(curve.N) / curve.N
    return np.c_[np.cos(th) + 0.3 * np.sin(2 * th) + 0.4, np.sin(3 * th) - 0.2]


def test_kress_weights_integrate_the_log_kernel_exactly():
    N = 32
    R = P.kress_log_weights(N)
    th = 2 * np.pi * np.arange(N) / N
    for m in range(1, N // 2):
        phi = np.cos(m * th + 0.3)
        q = P._circulant(R) @ phi
        assert np.abs(q - (-2 * np.pi / m) * phi).max() < 1e-12
    assert abs(R.sum()) < 1e-12  # ∫ ln 4sin²(t/2) dt = 0


@pytest.mark.parametrize("W", [None, 3.0])
@pytest.mark.parametrize("shape", ["ellipse", "star"])
def test_uniform_pressure_drives_no_flow(W, shape):
    """f = n (a uniform pressure jump) gives u ≡ 0 for any closed curve, on it and off it;
    the error falls spectrally with N."""
    errs = []
    for N in (32, 64, 128):
        c = star(N) if shape == "star" else Curve.ellipse(1.6, 0.6, N)
        u = P.single_layer_apply([c], [c.normal], W)[0]
        errs.append(np.abs(u).max())
    assert errs[0] > 30 * errs[1] and (errs[2] < 1e-11 or errs[1] > 30 * errs[2]), errs
    assert errs[2] < 1e-10
    tg = np.array([[0.0, 0.0], [0.3, 0.9], [2.5, 0.4], [1.0, -1.2]])
    assert np.abs(P.induced_velocity(tg, [c], [c.normal], W)).max() < 1e-10


def test_uniform_tangential_force_rotates_a_circle_rigidly():
    """f = f0 t on a circle of radius a: rigid rotation inside with Ω = f0/2 (μ = 1), rotlet
    outside; checks the 1/4π normalisation and the sign convention of G0."""
    a, f0 = 1.3, 0.7
    c = Curve.circle(a, 64)
    u = P.single_layer_apply([c], [f0 * c.tangent], None)[0]
    assert np.abs(u - 0.5 * f0 * a * c.tangent).max() < 1e-13
    x = np.array([[0.4, -0.2], [2.0, 1.0]])
    v = P.induced_velocity(x, [c], [f0 * c.tangent], None)
    r = np.linalg.norm(x, axis=1)
    eth = np.c_[-x[:, 1], x[:, 0]] / r[:, None]
    expect = np.where(r[:, None] < a, 0.5 * f0 * r[:, None], 0.5 * f0 * a * a / r[:, None]) * eth
    assert np.abs(v - expect).max() < 1e-12


@pytest.mark.parametrize("W", [None, 3.0])
def test_self_quadrature_converges_spectrally(W):
    ref_c = star(512)
    ref = P.single_layer_apply([ref_c], [density(ref_c)], W)[0]
    errs = []
    for N in (32, 64, 128, 256):
        c = star(N)
        u = P.single_layer_apply([c], [density(c)], W)[0]
        errs.append(np.abs(u - ref[:: 512 // N]).max() / np.abs(ref).max())
    # geometric decay: each doubling gains more than the previous power law would
    assert errs[0] / errs[1] > 30 and errs[1] / errs[2] > 300 and errs[2] / errs[3] > 1e4, errs
    assert errs[3] < 1e-11


def test_self_quadrature_beats_the_trapezoid_rule_without_the_singular_node():
    """The baseline the paper's scheme uses (drop the j = i term) is only first order."""
    def trapezoid(c, f):
        u = np.zeros((c.N, 2))
        kernels.free_sum(c.nodes, c.nodes, f * c.ds[:, None], u)
        return u / (4 * np.pi)
    ref_c = Curve.ellipse(1.6, 0.6, 512)
    ref = P.single_layer_apply([ref_c], [density(ref_c)])[0]
    e_kress, e_trap = [], []
    for N in (32, 64, 128):
        c = Curve.ellipse(1.6, 0.6, N)
        e_kress.append(np.abs(P.single_layer_apply([c], [density(c)])[0] - ref[:: 512 // N]).max())
        e_trap.append(np.abs(trapezoid(c, density(c)) - ref[:: 512 // N]).max())
    assert e_trap[0] / e_trap[2] < 8  # at best O(h log h)
    assert e_kress[2] < 1e-6 * e_trap[2]


@pytest.mark.parametrize("N,M", [(48, None), (64, 33), (17, 9)])
def test_numba_self_block_equals_its_numpy_twin(N, M):
    """``kernels.free_self_matrix`` (the fast path of ``self_matrix``) against
    ``free_self_matrix_reference``, whole and on the mirror half's rows; the twin of a wrong
    kernel (the Kress weights shifted by one node) must differ."""
    c = star(N, center=(0.2, -0.1))
    ref = P.free_self_matrix_reference(c, M)
    fast = P.self_matrix(c, None, M) * 4 * np.pi
    assert fast.shape == ref.shape
    assert np.abs(fast - ref).max() < 1e-13 * np.abs(ref).max()
    wrong = np.empty_like(ref)
    rows = ref.shape[0] // 2
    kernels.free_self_matrix(c.nodes, c.speed, c.tangent, np.roll(P.kress_log_weights(N), 1),
                             P._four_sin2(N), rows, wrong)
    assert np.abs(wrong - ref).max() > 1e-3 * np.abs(ref).max()


@pytest.mark.parametrize("W", [None, 4.0])
def test_channel_part_of_the_self_operator_against_the_reference_kernel(W):
    """The tabulated wall correction on the curve's own nodes (net force ≠ 0) against the
    Fourier reference of R."""
    c = Curve.ellipse(1.2, 0.5, 48, center=(0.3, 0.4))
    f = density(c)
    u = P.single_layer_apply([c], [f], W)[0]
    G0 = free_space_green(c.nodes[:, None], c.nodes[None])
    if W is None:
        Rr = np.zeros_like(G0)
    else:
        Rr = channel_green_reference(c.nodes[:, None], c.nodes[None], W) - np.where(
            np.isfinite(G0), G0, 0.0)
        # at coincident points the reference's G0 is infinite: R alone from a tiny offset
        d = channel_green_reference(c.nodes, c.nodes + [1e-7, 0.0], W) - free_space_green(
            c.nodes, c.nodes + [1e-7, 0.0])
        Rr[np.arange(c.N), np.arange(c.N)] = d
    free = P.single_layer_apply([c], [f], None)[0]
    uR = np.einsum("ijab,jb->ia", Rr, f * c.ds[:, None]) / (4 * np.pi)
    assert np.abs(u - free - uR).max() < 1e-8 * max(1.0, np.abs(u).max())


def _offsets(curve, frac):
    """Points at ``frac·ds`` from the curve along its normal, halfway between nodes, both sides."""
    th = 2 * np.pi * (np.arange(curve.N) + 0.5) / curve.N
    p = fourier_eval(curve.nodes, th)
    d1 = fourier_eval(curve.d1, th)
    n = np.c_[d1[:, 1], -d1[:, 0]] / np.linalg.norm(d1, axis=1)[:, None]
    h = curve.ds.max()
    return np.r_[p + frac * h * n, p - frac * h * n]


def _brute_force(targets, curve, f, W, m=1024):
    fine = curve.resample(m * curve.N)
    ff = fourier_resample(f, fine.N)
    u = np.zeros_like(targets)
    kernels.free_sum(targets, fine.nodes, ff * fine.ds[:, None], u)
    if W is not None:  # R is smooth: a 4× finer rule is already converged
        mid = curve.resample(4 * curve.N)
        v = np.zeros_like(targets)
        P.GreensFunction(W).sum(targets, mid.nodes, fourier_resample(f, mid.N) * mid.ds[:, None], v,
                        regular_only=True)
        u += v
    return u / (4 * np.pi)


@pytest.mark.parametrize("W", [None, 4.0])
@pytest.mark.parametrize("frac", [0.05, 0.2, 1.0, 3.0])
@pytest.mark.parametrize("shape", ["ellipse", "star"])
def test_near_singular_targets_inside_and_outside(W, frac, shape):
    # N resolves each shape's smooth integrals to < 1e-7 (the star's speed has modes 5, 10, ...)
    for N in ((48, 96) if shape == "ellipse" else (80, 160)):
        c = Curve.ellipse(1.5, 0.7, N) if shape == "ellipse" else star(N)
        f = density(c)
        tg = _offsets(c, frac)
        u = P.induced_velocity(tg, [c], [f], W)
        ref = _brute_force(tg, c, f, W)
        assert np.abs(u - ref).max() <= 1e-6 * np.abs(ref).max()
        # and without the correction the close targets would be far off
        if frac <= 0.2:
            plain = np.zeros_like(tg)
            P.GreensFunction(W).sum(tg, c.nodes, f * c.ds[:, None], plain)
            assert np.abs(plain / (4 * np.pi) - ref).max() > 1e-3 * np.abs(ref).max()


@pytest.mark.parametrize("W", [None, 5.0])
def test_dense_operator_equals_matrix_free_product(W):
    a = Curve.ellipse(1.5, 0.6, 40, center=(-1.6, 0.2))
    b = star(48, center=(1.7, -0.3))  # 0.2 apart at the closest: the near correction is active
    fa, fb = density(a), density(b)
    A = P.single_layer_matrix([a, b], W)
    dense = A @ np.r_[fa.ravel(), fb.ravel()]
    free = P.single_layer_apply([a, b], [fa, fb], W)
    # the products may take the grid path for the smooth part: equal to the table's accuracy
    matfree = np.r_[free[0].ravel(), free[1].ravel()]
    assert np.abs(dense - matfree).max() < 1e-9 * np.abs(dense).max()
    tg = np.array([[0.0, 0.0], [0.05, 0.1], [-1.6, 0.2]])
    M = P.interaction_matrix(tg, b, W)
    assert np.abs(M @ fb.ravel() - P.induced_velocity(tg, [b], [fb], W).ravel()).max() < 1e-9


def test_induced_velocity_vanishes_on_the_walls():
    W = 3.0
    c = Curve.ellipse(1.2, 0.6, 64, center=(0.2, 0.3))
    f = density(c)
    wall = np.c_[np.linspace(-6, 6, 25), np.full(25, W / 2)]
    wall = np.r_[wall, wall * [1, -1]]
    inside = np.array([[0.2, 0.3]])
    u = P.induced_velocity(np.r_[wall, inside], [c], [f], W)
    assert np.abs(u[:-1]).max() < 1e-9 * np.abs(u[-1]).max() + 1e-10
    assert np.abs(u[-1]).max() > 1e-3


def test_bad_densities_are_refused():
    c = Curve.circle(1.0, 16)
    with pytest.raises(ValueError, match=r"\(16, 2\)"):
        P.induced_velocity(np.zeros((1, 2)), [c], [np.zeros((15, 2))])
    with pytest.raises(ValueError, match="NaN"):
        P.induced_velocity(np.zeros((1, 2)), [c], [np.full((16, 2), np.nan)])
    with pytest.raises(ValueError, match="2 densities for 1 curves"):
        P.single_layer_apply([c], [c.normal, c.normal])


@pytest.mark.parametrize("W", [2.0, 6.0, 20.0])
def test_grid_sum_equals_pairwise_sum(W):
    """The O(M + N) grid path for the smooth part against the pairwise one, on a train long enough
    that pairs fall before, inside and beyond the cut-off's blend zone, with targets everywhere
    in the channel (walls included); for G and for R = G − G0."""
    rng = np.random.default_rng(11)
    curves = [Curve.ellipse_with_reduced_area(0.65, 32).translated((9.0 * i * W / 6, 0.1 * i))
              for i in range(6)]
    sources = np.concatenate([c.nodes for c in curves])
    w = rng.normal(size=sources.shape)
    span = sources[:, 0].max() + 2 * W
    targets = np.c_[rng.uniform(-2 * W, span, 600), rng.uniform(-W / 2, W / 2, 600)]
    targets[:50, 1] = W / 2
    kern = P.GreensFunction(W)
    for regular in (False, True):
        a = kern.sum(targets, sources, w, np.zeros_like(targets), regular, method="pairs")
        b = kern.sum(targets, sources, w, np.zeros_like(targets), regular, method="grid")
        assert np.abs(a - b).max() < 1e-8 * max(1.0, np.abs(a).max())
    with pytest.raises(ValueError, match="method="):
        kern.sum(targets, sources, w, np.zeros_like(targets), method="fft")


@pytest.mark.parametrize("W", [None, 3.0])
def test_near_singular_evaluation_converges_spectrally_in_N(W):
    """Targets at fixed points 0.02 R from an ellipse (inside and outside; 0.05–0.3 ds over the N
    range): the corrected evaluation converges geometrically to a brute-force evaluation on the
    analytic curve with 8192 nodes."""
    a, b = 1.5, 0.7
    th = np.array([0.3, 1.1, 2.0, 3.5, 5.0])
    p = np.c_[a * np.cos(th), b * np.sin(th)]
    n = np.c_[b * np.cos(th), a * np.sin(th)]
    n /= np.linalg.norm(n, axis=1)[:, None]
    tg = np.r_[p + 0.02 * n, p - 0.02 * n]

    def dens(N):  # not band-limited: Fourier coefficients fall like 0.54^k
        t = 2 * np.pi * np.arange(N) / N
        g = 1.0 / (1.2 - np.cos(t))
        return np.c_[g, g * np.sin(t)]
    fine = Curve.ellipse(a, b, 8192)
    ref = np.zeros_like(tg)
    P.GreensFunction(W).sum(tg, fine.nodes, dens(8192) * fine.ds[:, None], ref)
    ref /= 4 * np.pi
    errs = [np.abs(P.induced_velocity(tg, [Curve.ellipse(a, b, N)], [dens(N)], W) - ref).max()
            for N in (16, 32, 64)]
    assert errs[0] / errs[1] > 100 and errs[1] / errs[2] > 1000, errs
    assert errs[2] < 1e-9 * np.abs(ref).max()  # the floor is NEAR_TOL = 1e-8 (with its margin)
