"""Tests of solver.curve: spectral periodic tools and the geometry of closed curves.

Reference values come from closed forms (circle, ellipse via E(m), polar star) or from
independent brute-force computations (fine polygons, adaptive quadrature), never from the module.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.signal import resample as scipy_resample
from scipy.special import ellipe

from pairflow.solver.curve import (
    DENSE_DERIVATIVE_MAX,
    Curve,
    derivative_matrix,
    ellipse_axes_for_reduced_area,
    fourier_eval,
    fourier_resample,
    spectral_derivative,
    spectral_derivative_fft,
)

TWO_PI = 2.0 * np.pi


def grid(N):
    return TWO_PI * np.arange(N) / N


# --- analytic test shapes -------------------------------------------------------------------

STAR_AMP, STAR_M = 0.2, 5  # r(φ) = 1 + 0.2 cos 5φ


def star_r(p):
    """r(φ) and its first two φ-derivatives."""
    c, s = np.cos(STAR_M * p), np.sin(STAR_M * p)
    return 1.0 + STAR_AMP * c, -STAR_AMP * STAR_M * s, -STAR_AMP * STAR_M**2 * c


def star_phi(t, eps):
    """Polar angle φ(θ) = θ + eps sin θ: eps ≠ 0 makes the samples non-uniform along the curve."""
    return t + eps * np.sin(t)


def star_xy(t, eps=0.0):
    p = star_phi(t, eps)
    r = star_r(p)[0]
    return r * np.cos(p), r * np.sin(p)


def star(N, eps=0.0):
    return Curve.from_function(lambda t: star_xy(t, eps), N)


def star_curvature(p):
    r, r1, r2 = star_r(p)
    return (r * r + 2 * r1 * r1 - r * r2) / (r * r + r1 * r1) ** 1.5


STAR_AREA = np.pi * (1.0 + STAR_AMP**2 / 2.0)
# the speed dℓ/dφ has period 2π/5, so one period of adaptive quadrature, times 5
STAR_PERIMETER = STAR_M * quad(
    lambda p: np.hypot(star_r(p)[0], star_r(p)[1]), 0.0, TWO_PI / STAR_M, epsabs=1e-14, limit=200
)[0]


def egg_xy(t):
    """An egg, blunt end towards +x1: mirror symmetric about x2 = 0 only."""
    return 1.3 * np.cos(t), 0.8 * np.sin(t) * (1.0 + 0.3 * np.cos(t))


def polygon_centroids(x, y):
    """Brute force: area centroid of the polygon and length-weighted centroid of its edges."""
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    A = 0.5 * cross.sum()
    area_c = np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * A)
    seg = np.hypot(xn - x, yn - y)
    contour_c = np.array([((x + xn) * seg).sum(), ((y + yn) * seg).sum()]) / (2 * seg.sum())
    return area_c, contour_c


# --- spectral_derivative ----------------------------------------------------------------------


def random_trig_poly(rng, deg):
    a, b = rng.standard_normal(deg + 1), rng.standard_normal(deg + 1)
    k = np.arange(deg + 1)

    def f(t, order=0):
        kt = np.outer(t, k)
        # d^n/dt^n of cos(kt), sin(kt): a phase shift by nπ/2 and a factor k^n
        ph = order * np.pi / 2
        return (np.cos(kt + ph) @ (a * k**order)) + (np.sin(kt + ph) @ (b * k**order))

    return f


@pytest.mark.parametrize("N", [8, 9, 16, 17])
@pytest.mark.parametrize("order", [1, 2, 3])
def test_spectral_derivative_exact_on_trig_polynomials(N, order):
    rng = np.random.default_rng(N * 10 + order)
    deg = (N - 1) // 2  # the largest degree < N/2
    f = random_trig_poly(rng, deg)
    t = grid(N)
    d = spectral_derivative(f(t), order=order)
    exact = f(t, order)
    assert np.abs(d - exact).max() < 1e-12 * max(1.0, np.abs(exact).max())


@pytest.mark.parametrize("N", [16, 63, 64, 192])
@pytest.mark.parametrize("order", [1, 2])
def test_dense_derivative_path_equals_the_fft(N, order):
    """The matrix path (N ≤ DENSE_DERIVATIVE_MAX) against the FFT, on samples with a large mean
    (the offset's rounding) and a Nyquist mode; the twin that squares the first-derivative matrix
    for order 2 must lose the Nyquist mode and differ."""
    assert N <= DENSE_DERIVATIVE_MAX
    rng = np.random.default_rng(N + order)
    f = rng.standard_normal((N, 2)) + [50.0, -20.0]
    ref = spectral_derivative_fft(f, order)
    fast = spectral_derivative(f, order)
    assert np.abs(fast - ref).max() < 1e-12 * np.abs(ref).max()
    if order == 2 and N % 2 == 0:
        D = derivative_matrix(N, 1)
        assert np.abs(D @ (D @ f) - ref).max() > 1e-3 * np.abs(ref).max()


def test_spectral_derivative_along_axis_and_columns():
    t = grid(12)
    f = np.stack([np.sin(2 * t), np.cos(3 * t)])  # (2, N): derivative along axis 1
    d = spectral_derivative(f, axis=1)
    np.testing.assert_allclose(d, np.stack([2 * np.cos(2 * t), -3 * np.sin(3 * t)]), atol=1e-13)
    np.testing.assert_allclose(spectral_derivative(f.T, axis=0), d.T, atol=1e-13)


def test_spectral_derivative_nyquist_mode():
    N = 16
    t = grid(N)
    f = np.cos(N / 2 * t)  # (−1)^k on the grid
    # odd orders: the derivative of cos(Nθ/2) vanishes at every node; even orders are exact
    assert np.abs(spectral_derivative(f, 1)).max() < 1e-13
    assert np.abs(spectral_derivative(f, 3)).max() < 1e-10
    np.testing.assert_allclose(spectral_derivative(f, 2), -((N / 2) ** 2) * f, atol=1e-12)


# --- fourier_resample / fourier_eval ------------------------------------------------------------


@pytest.mark.parametrize("N, M", [(16, 40), (16, 17), (15, 32), (15, 16), (9, 64)])
def test_fourier_resample_round_trip_exact(N, M):
    rng = np.random.default_rng(N + M)
    f = rng.standard_normal((N, 3))
    up = fourier_resample(f, M)
    assert up.shape == (M, 3) and up.dtype == float
    np.testing.assert_allclose(up[0], f[0], atol=1e-13)  # same θ = 0 origin
    if M % N == 0:
        np.testing.assert_allclose(up[:: M // N], f, atol=1e-13)
    np.testing.assert_allclose(fourier_resample(up, N), f, atol=1e-13)


def test_fourier_resample_upsampling_is_interpolation():
    rng = np.random.default_rng(1)
    for N in (16, 17):
        f = random_trig_poly(rng, (N - 1) // 2)
        M = 3 * N + 1
        np.testing.assert_allclose(fourier_resample(f(grid(N)), M), f(grid(M)), atol=1e-12)


def test_fourier_resample_splits_nyquist_symmetrically():
    # the even-N Nyquist samples (−1)^k must interpolate as cos(Nθ/2), not as e^{iNθ/2}
    N, M = 8, 32
    up = fourier_resample(np.cos(N / 2 * grid(N)), M)
    np.testing.assert_allclose(up, np.cos(N / 2 * grid(M)), atol=1e-14)


def test_fourier_resample_downsampling_truncates_high_modes():
    # a mode beyond the coarse band is removed, not aliased (on 8 points cos 7θ looks like cos θ)
    t = grid(32)
    f = np.cos(2 * t) + 0.5 * np.sin(3 * t) + np.cos(7 * t)
    down = fourier_resample(f, 8)
    tc = grid(8)
    np.testing.assert_allclose(down, np.cos(2 * tc) + 0.5 * np.sin(3 * tc), atol=1e-14)
    # merging the ±M/2 pair: cos 4θ survives on 8 nodes, and real input gives real output
    down = fourier_resample(np.cos(4 * t), 8)
    np.testing.assert_allclose(down, np.cos(4 * tc), atol=1e-14)


@pytest.mark.parametrize("N, M", [(32, 12), (32, 13), (31, 12), (16, 48), (15, 40), (17, 16)])
def test_fourier_resample_matches_scipy_signal_resample(N, M):
    f = np.random.default_rng(N * M).standard_normal(N)
    np.testing.assert_allclose(fourier_resample(f, M), scipy_resample(f, M), atol=1e-13)


def test_fourier_eval_between_nodes_matches_analytic_curve():
    N = 64
    c = star(N, eps=0.3)
    t_mid = grid(N) + np.pi / N
    t_rand = np.random.default_rng(2).uniform(0, TWO_PI, 50)
    for t in (t_mid, t_rand):
        X = fourier_eval(c.nodes, t)
        assert X.shape == (t.size, 2)
        np.testing.assert_allclose(X, np.column_stack(star_xy(t, 0.3)), atol=1e-12)
    # scalar functions, and exact reproduction at the nodes
    np.testing.assert_allclose(fourier_eval(c.nodes[:, 0], grid(N)), c.nodes[:, 0], atol=1e-14)


def test_fourier_eval_even_nyquist_is_real_cosine():
    N = 10
    t = np.linspace(0, 1, 7)
    np.testing.assert_allclose(fourier_eval(np.cos(5 * grid(N)), t), np.cos(5 * t), atol=1e-14)


# --- circles: exact values ----------------------------------------------------------------------


def test_circle_exact_geometry():
    r, ctr, N = 1.7, np.array([0.3, -1.2]), 32
    c = Curve.circle(r, N, center=ctr)
    t = grid(N)
    radial = np.column_stack((np.cos(t), np.sin(t)))
    assert c.N == N and c.nodes.shape == (N, 2) and c.dtheta == pytest.approx(TWO_PI / N)
    assert c.perimeter == pytest.approx(TWO_PI * r, rel=1e-14)
    assert c.area == pytest.approx(np.pi * r**2, rel=1e-14)
    assert c.reduced_area == pytest.approx(1.0, abs=1e-13)
    np.testing.assert_allclose(c.curvature, 1.0 / r, rtol=1e-13)
    np.testing.assert_allclose(c.normal, radial, atol=1e-13)
    np.testing.assert_allclose(c.tangent, radial @ [[0, 1], [-1, 0]], atol=1e-13)
    np.testing.assert_allclose(c.speed, r, rtol=1e-13)
    np.testing.assert_allclose(c.ds, r * TWO_PI / N, rtol=1e-13)
    np.testing.assert_allclose(c.d1, r * radial @ [[0, 1], [-1, 0]], atol=1e-13)
    np.testing.assert_allclose(c.d2, -r * radial, atol=1e-13)
    np.testing.assert_allclose(c.centroid, ctr, atol=1e-13)
    np.testing.assert_allclose(c.contour_centroid, ctr, atol=1e-13)
    np.testing.assert_allclose(c.arclength, r * t, atol=1e-13)
    # Frenet with the stated signs: dX/ds = t, dt/ds = −c n
    np.testing.assert_allclose(c.d_ds(c.nodes), c.tangent, atol=1e-13)
    np.testing.assert_allclose(c.d_ds(c.tangent), -c.normal / r, atol=1e-12)


def test_curve_copies_its_nodes_and_caches_read_only():
    nodes = Curve.circle(1.0, 16).nodes.copy()
    c = Curve(nodes)
    nodes[:] = 0.0
    assert c.area == pytest.approx(np.pi)
    with pytest.raises(ValueError):
        c.nodes[0, 0] = 5.0
    assert c.normal is c.normal


# --- ellipses -------------------------------------------------------------------------------------


def test_ellipse_perimeter_converges_geometrically():
    a, b = 2.0, 0.7
    exact = 4 * a * ellipe(1 - b * b / (a * a))
    errs = [abs(Curve.ellipse(a, b, N).perimeter - exact) for N in (24, 48, 96)]
    assert errs[0] > 1e3 * errs[1] and errs[1] > 1e3 * errs[2]
    assert errs[2] < 1e-12
    # and the coarse error is real, so the test would see a non-spectral method
    assert errs[0] > 1e-7


def test_ellipse_curvature_and_area():
    a, b, N = 2.0, 0.7, 48
    c = Curve.ellipse(a, b, N)
    t = grid(N)
    kappa = a * b / (a * a * np.sin(t) ** 2 + b * b * np.cos(t) ** 2) ** 1.5
    np.testing.assert_allclose(c.curvature, kappa, rtol=1e-12)
    assert c.area == pytest.approx(np.pi * a * b, rel=1e-14)
    # semi-axis a along x1: extreme nodes
    assert c.nodes[0] == pytest.approx([a, 0.0]) and c.nodes[N // 4] == pytest.approx([0.0, b])


def test_ellipse_arclength_matches_quadrature():
    a, b, N = 2.0, 0.7, 128
    c = Curve.ellipse(a, b, N)
    t = grid(N)
    speed = lambda u: np.hypot(a * np.sin(u), b * np.cos(u))  # noqa: E731
    idx = np.r_[0:N:8, N - 1]
    exact = np.array([quad(speed, 0.0, t[k], epsabs=1e-14, limit=200)[0] for k in idx])
    assert c.arclength[0] == 0.0
    np.testing.assert_allclose(c.arclength[idx], exact, atol=1e-13)
    # spectral, not a cumulative trapezoid (which is only O(h²) accurate at interior nodes)
    trapz = np.concatenate(([0.0], np.cumsum(0.5 * (c.ds[1:] + c.ds[:-1]))))
    assert np.abs(trapz[idx] - exact).max() > 1e-6


def test_translated_rotated_ellipse_centroids():
    a, b, ctr, ang, N = 1.5, 0.4, np.array([2.5, -0.75]), 0.7, 128
    c = Curve.ellipse(a, b, N, center=ctr, angle=ang)
    np.testing.assert_allclose(c.centroid, ctr, atol=1e-13)
    np.testing.assert_allclose(c.contour_centroid, ctr, atol=1e-12)
    assert c.area == pytest.approx(np.pi * a * b, rel=1e-13)
    # major axis along (cos ang, sin ang)
    major = a * np.array([np.cos(ang), np.sin(ang)])
    np.testing.assert_allclose(c.nodes[0], ctr + major, atol=1e-14)
    shift = np.array([-1.0, 4.0])
    d = c.translated(shift)
    np.testing.assert_allclose(d.centroid, ctr + shift, atol=1e-13)
    np.testing.assert_allclose(d.nodes, c.nodes + shift, atol=0)
    assert d.perimeter == pytest.approx(c.perimeter, rel=1e-14)
    # the shifted nodes differ by rounding ~eps·|X|, which d² amplifies by up to (N/2)²
    np.testing.assert_allclose(d.curvature, c.curvature, rtol=1e-10)


def test_ellipse_with_reduced_area_reference_values():
    a, b = ellipse_axes_for_reduced_area(0.65)
    assert round(a, 5) == 1.75725 and round(b, 5) == 0.56907
    c = Curve.ellipse_with_reduced_area(0.65, 128, center=(1.0, 2.0))
    assert c.area == pytest.approx(np.pi, rel=1e-13)
    assert c.perimeter == pytest.approx(TWO_PI / np.sqrt(0.65), rel=1e-12)
    assert round(c.perimeter, 5) == 7.79333
    assert c.reduced_area == pytest.approx(0.65, rel=1e-12)
    np.testing.assert_allclose(c.centroid, [1.0, 2.0], atol=1e-13)
    assert np.ptp(c.nodes[:, 0]) > np.ptp(c.nodes[:, 1])  # major axis along x1
    a2, b2 = ellipse_axes_for_reduced_area(0.65, area=4.0)
    assert a2 * b2 * np.pi == pytest.approx(4.0) and a2 / b2 == pytest.approx(a / b)
    assert ellipse_axes_for_reduced_area(1.0) == pytest.approx((1.0, 1.0))


@settings(max_examples=20, deadline=None)
@given(
    a=st.floats(0.5, 2.0),
    b=st.floats(0.5, 2.0),
    angle=st.floats(0.0, np.pi),
    cx=st.floats(-3.0, 3.0),
    cy=st.floats(-3.0, 3.0),
    scale=st.floats(0.2, 5.0),
)
def test_random_ellipses_property(a, b, angle, cx, cy, scale):
    c = Curve.ellipse(a, b, 128, center=(cx, cy), angle=angle)
    assert c.area == pytest.approx(np.pi * a * b, rel=1e-12)
    np.testing.assert_allclose(c.centroid, [cx, cy], atol=1e-12)
    moved = c.translated((1.3, -0.4))
    scaled = Curve(scale * c.nodes)
    assert moved.reduced_area == pytest.approx(c.reduced_area, rel=1e-13)
    assert scaled.reduced_area == pytest.approx(c.reduced_area, rel=1e-13)
    assert scaled.area == pytest.approx(scale**2 * c.area, rel=1e-13)
    # the reduced area determines the aspect ratio back; near a circle 1 − ν ∝ (1 − b/a)², so
    # the inversion loses half the digits and rounding may even give ν > 1: stay away from it
    ratio = max(a, b) / min(a, b)
    if ratio > 1.1:
        A, B = ellipse_axes_for_reduced_area(c.reduced_area, area=c.area)
        assert A / B == pytest.approx(ratio, rel=1e-9)
        assert A * B == pytest.approx(a * b, rel=1e-12)


# --- the star r = 1 + 0.2 cos 5φ --------------------------------------------------------------


def test_star_uniform_parametrisation_exact_area_and_curvature():
    N = 64
    c = star(N)
    assert c.area == pytest.approx(STAR_AREA, rel=1e-14)
    np.testing.assert_allclose(c.curvature, star_curvature(grid(N)), atol=1e-11)
    assert c.curvature.min() < 0 < c.curvature.max()  # non-convex: both signs are exercised
    assert c.perimeter == pytest.approx(STAR_PERIMETER, rel=1e-13)


def test_star_non_uniform_parametrisation_converges_geometrically():
    eps = 0.3
    area_err, curv_err = [], []
    for N in (16, 24, 32, 48):
        c = star(N, eps)
        area_err.append(abs(c.area - STAR_AREA))
        curv_err.append(np.abs(c.curvature - star_curvature(star_phi(grid(N), eps))).max())
    assert curv_err[0] > 1.0 and curv_err[-1] < 1e-11
    assert all(e1 > 100 * e2 for e1, e2 in zip(curv_err[:-1], curv_err[1:], strict=True))
    assert area_err[0] > 1e-3 and area_err[2] < 1e-13 and area_err[3] < 1e-13
    assert area_err[0] > 1e3 * area_err[1]
    perim_err = [abs(star(N, eps).perimeter - STAR_PERIMETER) for N in (64, 128, 192, 256)]
    assert all(e1 > 1e3 * e2 for e1, e2 in zip(perim_err[:-2], perim_err[1:-1], strict=True))
    assert perim_err[-1] < 1e-12


def test_d_ds_frenet_on_star():
    # the unit tangent is not a trigonometric polynomial (|X'| has complex zeros near the real
    # axis), so differentiating it needs more nodes than the nodes themselves do
    c = star(512, 0.3)
    np.testing.assert_allclose(c.d_ds(c.nodes), c.tangent, atol=1e-12)
    np.testing.assert_allclose(c.d_ds(c.tangent), -c.curvature[:, None] * c.normal, atol=1e-9)
    # scalar input: d/ds of x1 is t_x
    np.testing.assert_allclose(c.d_ds(c.nodes[:, 0]), c.tangent[:, 0], atol=1e-12)
    with pytest.raises(ValueError):
        c.d_ds(np.zeros(95))


# --- centroids of an asymmetric shape -----------------------------------------------------------


def test_egg_area_and_contour_centroids_differ_and_match_brute_force():
    c = Curve.from_function(egg_xy, 128)
    x, y = egg_xy(grid(200_000))
    area_c, contour_c = polygon_centroids(x, y)
    np.testing.assert_allclose(c.centroid, area_c, atol=1e-8)
    np.testing.assert_allclose(c.contour_centroid, contour_c, atol=1e-8)
    assert abs(c.centroid[0] - c.contour_centroid[0]) > 1e-2
    assert abs(c.centroid[1]) < 1e-14  # mirror symmetry about x2 = 0
    assert c.area == pytest.approx(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y), rel=1e-9)


# --- resample / redistribute -----------------------------------------------------------------


def test_resample_keeps_shape():
    c = star(64, 0.3)
    up = c.resample(160)
    assert up.N == 160
    np.testing.assert_allclose(up.nodes, np.column_stack(star_xy(grid(160), 0.3)), atol=1e-12)
    back = up.resample(64)
    np.testing.assert_allclose(back.nodes, c.nodes, atol=1e-14)
    assert up.area == pytest.approx(c.area, rel=1e-13)


def test_redistribute_equal_arclength_on_original_curve():
    N, eps = 768, 0.3
    c = star(N, eps)
    gaps0 = np.diff(np.append(c.arclength, c.perimeter))
    assert np.ptp(gaps0) / gaps0.mean() > 0.3  # the input spacing is far from uniform
    r = c.redistribute()
    assert r.N == N
    gaps = np.diff(np.append(r.arclength, r.perimeter))
    np.testing.assert_allclose(gaps, r.perimeter / N, rtol=1e-10)
    np.testing.assert_array_equal(r.nodes[0], c.nodes[0])
    # on the analytic star: |X| = r(atan2(y, x))
    phi = np.arctan2(r.nodes[:, 1], r.nodes[:, 0])
    np.testing.assert_allclose(np.hypot(r.nodes[:, 0], r.nodes[:, 1]), star_r(phi)[0], atol=1e-13)
    assert np.all(np.diff(np.unwrap(phi)) > 0)  # order kept
    assert r.area == pytest.approx(c.area, rel=1e-12)
    assert r.perimeter == pytest.approx(c.perimeter, rel=1e-12)
    assert r.area == pytest.approx(STAR_AREA, rel=1e-12)


def test_redistribute_ellipse_matches_inverse_arclength():
    # equal arclength points of an ellipse found independently by quadrature + root finding
    a, b, N = 2.0, 0.7, 128
    c = Curve.ellipse(a, b, N)
    r = c.redistribute()
    speed = lambda u: np.hypot(a * np.sin(u), b * np.cos(u))  # noqa: E731
    L = 4 * a * ellipe(1 - b * b / (a * a))
    for j in (5, 17, 40):
        tj = brentq(lambda u, j=j: quad(speed, 0.0, u, epsabs=1e-14)[0] - j * L / N, 0.0, TWO_PI)
        np.testing.assert_allclose(r.nodes[j], [a * np.cos(tj), b * np.sin(tj)], atol=1e-12)


# --- bad input ---------------------------------------------------------------------------------


def test_too_few_nodes():
    with pytest.raises(ValueError, match=r"N=5\b"):
        Curve(Curve.circle(1.0, 8).nodes[:5])
    with pytest.raises(ValueError, match="8"):
        Curve.circle(1.0, 7)


def test_nan_node():
    nodes = Curve.circle(1.0, 16).nodes.copy()
    nodes[3, 1] = np.nan
    with pytest.raises(ValueError, match="nan") as info:
        Curve(nodes)
    assert "node 3" in str(info.value)
    nodes[3, 1] = np.inf
    with pytest.raises(ValueError, match="inf"):
        Curve(nodes)


def test_clockwise_curve():
    nodes = Curve.circle(1.0, 16).nodes[::-1]
    with pytest.raises(ValueError, match=r"-3\.14159"):
        Curve(nodes)


def test_bad_shape():
    with pytest.raises(ValueError, match=r"\(16, 3\)"):
        Curve(np.zeros((16, 3)))


@pytest.mark.parametrize("nu", [0.0, -0.2, 1.5, float("nan")])
def test_reduced_area_out_of_range(nu):
    with pytest.raises(ValueError, match=str(nu).replace(".", r"\.")):
        ellipse_axes_for_reduced_area(nu)
    with pytest.raises(ValueError, match=str(nu).replace(".", r"\.")):
        Curve.ellipse_with_reduced_area(nu, 64)


def test_without_nyquist_removes_only_the_zigzag_mode():
    c = Curve.ellipse(1.5, 0.7, 32)
    zig = c.nodes + 1e-3 * ((-1.0) ** np.arange(32))[:, None] * np.array([[1.0, -2.0]])
    cleaned = Curve(zig).without_nyquist()
    assert np.abs(cleaned.nodes - c.nodes).max() < 1e-14  # the ellipse has no Nyquist content
    odd = Curve.ellipse(1.5, 0.7, 33)
    assert odd.without_nyquist() is odd


@pytest.mark.parametrize("gap", [1e-7, -3e-5, 2e-2])
def test_with_area_hits_the_area_by_one_normal_shift(gap):
    c = Curve.ellipse(1.5, 0.7, 48, center=(0.3, 0.0))
    out = c.with_area(c.area * (1.0 + gap))
    assert abs(out.area / (c.area * (1.0 + gap)) - 1.0) < 1e-14
    shift = ((out.nodes - c.nodes) * c.normal).sum(axis=1)
    # one distance at every node (the smallest displacement that fixes the area), ≈ ΔA / P
    assert np.ptp(shift) < 1e-3 * abs(shift).max()
    assert shift.mean() == pytest.approx(gap * c.area / c.perimeter, rel=2e-2)
    # the mirror symmetry about x2 = 0 of the ellipse is kept
    mirrored = out.nodes[(-np.arange(48)) % 48] * [1.0, -1.0]
    assert np.abs(mirrored - out.nodes).max() < 1e-13


def test_with_area_of_the_own_area_is_the_curve():
    c = Curve.ellipse(1.5, 0.7, 32)
    assert np.array_equal(c.with_area(c.area).nodes, c.nodes)

