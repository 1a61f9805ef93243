"""The paper's explicit baseline (solver/paper_scheme.py): finite-difference geometry and forces,
the trapezoid rule and its singular node, relaxation and conservation, agreement with the
semi-implicit spectral scheme, and the explicit instability that makes it need 1e4 steps per τc."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from pairflow.solver.curve import Curve
from pairflow.solver.membrane import vesicle_force_from_zeta, zeta_from_sigma
from pairflow.solver.paper_scheme import (
    PAPER_DT,
    PAPER_N,
    PAPER_T_TENS,
    fd_curvature,
    fd_force,
    fd_geometry,
    initial_ds0,
    paper_step,
    paper_velocities,
    stable_dt,
)
from pairflow.solver.particles import make_kind
from pairflow.solver.potentials import GreensFunction, single_layer_apply
from pairflow.solver.stepper import State, euler_step


@pytest.fixture(autouse=True)
def one_blas_thread():
    with threadpool_limits(1, user_api="blas"):
        yield


def state_of(curves, kind_name):
    kind = make_kind(kind_name)
    return State(list(curves), [np.zeros(kind.multiplier_size(c.N)) for c in curves],
                 [c.speed.copy() for c in curves])


def run(state, kind_name, W, Ca, dt, steps, **kw):
    kern = GreensFunction(W)
    for _ in range(steps):
        state = paper_step(state, kind_name, kern, Ca, W, dt, **kw)
    return state


def polygon_perimeter(X):
    return float(np.hypot(*(np.roll(X, -1, axis=0) - X).T).sum())


def test_constants_are_the_papers():
    assert (PAPER_N, PAPER_DT, PAPER_T_TENS) == (120, 1e-4, 1e4)


# ---- finite-difference geometry and forces ---------------------------------------------------

@pytest.mark.parametrize("r, centre", [(1.0, (0.0, 0.0)), (0.37, (5.0, -2.0)), (3.0, (0.1, 0.2))])
def test_fd_curvature_of_a_circle_is_one_over_r(r, centre):
    c = fd_curvature(Curve.circle(r, 40, center=centre).nodes)
    np.testing.assert_allclose(c, 1.0 / r, rtol=1e-11)
    # clockwise traversal flips the sign
    np.testing.assert_allclose(fd_curvature(Curve.circle(r, 40).nodes[::-1]), -1.0 / r, rtol=1e-11)


def test_fd_curvature_is_second_order_on_an_ellipse():
    a, b = 1.5, 0.8
    errs = []
    for N in (64, 128, 256):
        th = 2 * np.pi * np.arange(N) / N
        X = np.column_stack((a * np.cos(th), b * np.sin(th)))   # equispaced parameter, not s
        exact = a * b / (a**2 * np.sin(th) ** 2 + b**2 * np.cos(th) ** 2) ** 1.5
        errs.append(np.abs(fd_curvature(X) - exact).max())
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 3.6) & (ratios < 4.4)), (errs, ratios)
    assert errs[0] < 3e-2


def test_fd_geometry_tangent_normal_and_weights():
    N = 50
    g = fd_geometry(Curve.circle(2.0, N).nodes)
    th = 2 * np.pi * np.arange(N) / N
    radial = np.column_stack((np.cos(th), np.sin(th)))
    np.testing.assert_allclose(g["n"], radial, atol=1e-13)          # outward
    np.testing.assert_allclose(g["t"], radial @ [[0, 1], [-1, 0]], atol=1e-13)  # counter-clockwise
    np.testing.assert_allclose(g["ds"].sum(), 2 * N * 2.0 * np.sin(np.pi / N), rtol=1e-13)


def test_vesicle_force_vanishes_on_a_circle_at_tension_one_half():
    """(c_ss + c³/2) n − cζ n + ζ_s t = 0 for c = 1, ζ = 1/2 (docs/stepper.md's sign check)."""
    N, T = 48, 1e4
    X = Curve.circle(1.0, N).nodes
    chord = 2.0 * np.sin(np.pi / N)
    f = fd_force(X, "vesicle", T, ds0=chord / (1.0 + 0.5 / T))     # ζ = T(l/ds0 − 1) = 1/2
    assert np.abs(f).max() < 1e-8
    # at ζ = 0 it is the bending force c³/2 n = n/2, outward
    f0 = fd_force(X, "vesicle", T, ds0=chord)
    np.testing.assert_allclose(f0, 0.5 * fd_geometry(X)["n"], atol=1e-8)


def test_drop_force_is_minus_c_n_and_fd_force_converges_to_the_spectral_one():
    X = Curve.circle(1.3, 40).nodes
    np.testing.assert_allclose(fd_force(X, "drop"), -fd_geometry(X)["n"] / 1.3, atol=1e-12)
    # vesicle force against the spectral one on an ellipse with a smooth tension: second order
    errs = []
    for N in (64, 128):
        c = Curve.ellipse(1.4, 0.8, N).redistribute()
        X = c.nodes
        g = fd_geometry(X)
        # choose per-segment rest lengths that give ζ = 2 + cos θ on the segments
        th_mid = 2 * np.pi * (np.arange(N) + 0.5) / N
        zeta_seg = 2.0 + np.cos(th_mid)
        f = fd_force(X, "vesicle", 1e4, ds0=g["l"] / (1.0 + zeta_seg / 1e4))
        th = 2 * np.pi * np.arange(N) / N
        ref = vesicle_force_from_zeta(c, 2.0 + np.cos(th))
        errs.append(np.abs(f - ref).max() / np.abs(ref).max())
    # second order, with a large constant: c_ss is a second difference of an O(ds²) curvature
    # (measured 10 %, 2.9 %)
    assert errs[1] < 0.3 * errs[0] and errs[1] < 0.05, errs


# ---- the trapezoid rule and its singular node ------------------------------------------------

def test_drop_circle_drives_no_flow_only_with_the_corrected_singular_node():
    N = 64
    c = Curve.circle(1.0, N)
    g = fd_geometry(c.nodes)
    f = fd_force(c.nodes, "drop")
    for W in (None, 4.0):
        u = paper_velocities([c.nodes], [f], [g], GreensFunction(W), 0.0, W, "local")[0]
        assert np.abs(u).max() < 1e-5                # 5e-6: chord weights in ln(2π/ds)
        skip = paper_velocities([c.nodes], [f], [g], GreensFunction(W), 0.0, W, "skip")[0]
        un = (skip * g["n"]).sum(axis=1)
        if W is None:  # the missing cell: the circle inflates at ds ln N / 4π
            np.testing.assert_allclose(un, 2 * np.pi / N * np.log(N) / (4 * np.pi), rtol=1e-3)
        else:
            assert un.min() > 0.02


def test_trapezoid_rule_converges_to_the_spectral_single_layer():
    errs = []
    for N in (64, 128):
        c = Curve.ellipse(1.4, 0.7, N).redistribute()
        th = 2 * np.pi * np.arange(N) / N
        f = np.column_stack((np.cos(th) + 0.3 * np.sin(2 * th), np.sin(3 * th)))
        g = fd_geometry(c.nodes)
        u = paper_velocities([c.nodes], [f], [g], GreensFunction(4.0), 0.0, 4.0)[0]
        errs.append(np.abs(u - single_layer_apply([c], [f], 4.0)[0]).max())
    assert errs[1] < 0.3 * errs[0] and errs[1] < 1e-4, errs


# ---- dynamics --------------------------------------------------------------------------------

def test_drop_relaxes_to_a_circle_keeping_its_area():
    c = Curve.ellipse(1.3, 1 / 1.3, 64).redistribute()
    nus = [c.reduced_area]
    st = state_of([c], "drop")
    dt = 3e-3
    assert dt < 0.1 * stable_dt([c], "drop")
    for _ in range(4):
        st = run(st, "drop", None, 0.0, dt, 500)
        nus.append(st.curves[0].reduced_area)
    d = st.curves[0]
    assert np.all(np.diff(nus) > 0) and nus[-1] > 0.999, nus
    assert abs(d.area - c.area) / c.area < 1e-3
    assert np.abs(d.centroid).max() < 1e-6
    gaps = np.hypot(*(np.roll(d.nodes, -1, axis=0) - d.nodes).T)
    assert gaps.max() / gaps.min() < 1.01               # redistributed every step
    assert st.multipliers == [pytest.approx(np.zeros(0))] and st.t == pytest.approx(6.0)


def test_vesicle_keeps_perimeter_to_the_spring_compliance_and_area():
    c = Curve.ellipse_with_reduced_area(0.65, 64).redistribute()
    P0, Pp0 = c.perimeter, polygon_perimeter(c.nodes)
    errs = {}
    for T in (1e4, 1e3):
        dt = 0.5 * stable_dt([c], "vesicle", T)
        st = run(state_of([c], "vesicle"), "vesicle", None, 0.0, dt, int(0.02 / dt),
                 T_tens=T, ds0=initial_ds0([c]))
        v = st.curves[0]
        assert abs(v.area - c.area) / c.area < 1e-4      # (1.4e-5)
        sigma = st.multipliers[0]
        assert sigma.shape == (64,) and np.all(np.isfinite(sigma))
        # the state holds the tension σ = ζ − (3/2) c², as the implicit scheme's does
        zeta = sigma + 1.5 * fd_geometry(v.nodes)["c"] ** 2
        errs[T] = abs(polygon_perimeter(v.nodes) - Pp0) / Pp0
        # the springs' stretch is ζ/T: the polygon's perimeter is off by mean(ζ)/T
        assert errs[T] == pytest.approx(abs(zeta.mean()) / T, rel=0.05)
        if T == 1e4:
            # the smooth curve's perimeter: compliance plus the chords' sag changing with shape
            assert abs(v.perimeter - P0) / P0 < 1e-3      # (4e-4)
            assert abs(v.reduced_area - c.reduced_area) < 1e-3
    assert errs[1e4] < 5.0 / 1e4                          # (2e-4 with ζ ≈ −2)
    assert 5.0 < errs[1e3] / errs[1e4] < 20.0, errs      # ∝ 1/T_tens


def test_agreement_with_the_semi_implicit_scheme_drop():
    W, Ca = 4.0, 1.0                                     # to t = 0.02
    c = Curve.ellipse(1.3, 1 / 1.3, 64).redistribute().translated((0.0, 0.3))
    paper = run(state_of([c], "drop"), "drop", W, Ca, 1e-3, 20)
    kind, kern, st = make_kind("drop"), GreensFunction(W), state_of([c], "drop")
    for _ in range(20):
        st = euler_step(st, kind, kern, Ca, W, 1e-3)
    moved = np.abs(st.curves[0].nodes - c.nodes).max()
    assert moved > 0.05                                  # it did move: 0.08 R
    assert np.abs(paper.curves[0].nodes - st.curves[0].nodes).max() < 1e-4


def test_agreement_with_the_semi_implicit_scheme_vesicle():
    """The reference is the semi-implicit spectral scheme at 2N (its ν = 0.65 tips are
    under-resolved at N = 64: its tension there is off by ~2); its even nodes are the same
    material points as the baseline's (equal arclength from node 0)."""
    W, Ca, t_end, N = 4.0, 1.0, 0.02, 64
    c = Curve.ellipse_with_reduced_area(0.65, N).redistribute().translated((0.0, 0.3))
    c2 = Curve.ellipse_with_reduced_area(0.65, 2 * N).redistribute().translated((0.0, 0.3))
    assert np.abs(c2.nodes[::2] - c.nodes).max() < 1e-7
    dt = 2e-5
    assert dt < 0.5 * stable_dt([c], "vesicle")
    paper = run(state_of([c], "vesicle"), "vesicle", W, Ca, dt, int(round(t_end / dt)),
                ds0=initial_ds0([c]))
    kind, kern, st = make_kind("vesicle"), GreensFunction(W), state_of([c2], "vesicle")
    for _ in range(20):
        st = euler_step(st, kind, kern, Ca, W, 1e-3)
    a, b = paper.curves[0], st.curves[0]
    assert np.abs(b.nodes[::2] - c.nodes).max() > 0.05   # it did move and deform
    assert np.abs(a.nodes - b.nodes[::2]).max() < 4e-3   # N = 64 finite differences (2.5e-3)
    fine = b.resample(256 * N).nodes                     # spacing 5e-4 R
    assert cKDTree(fine).query(a.nodes)[0].max() < 2e-3  # the shapes (1.3e-3)
    assert np.abs(a.centroid - b.centroid).max() < 5e-4  # (2.3e-4)
    # the spring tension is the physical ζ (the implicit scheme's σ + 3c²/2): 0.1 of 5.2
    zeta_imp = zeta_from_sigma(b, st.multipliers[0])[::2]
    zeta_paper = paper.multipliers[0] + 1.5 * fd_geometry(a.nodes)["c"] ** 2  # its own c
    assert np.abs(zeta_paper - zeta_imp).max() < 0.05 * np.abs(zeta_imp).max()
    # and both states hold the tension σ itself (so a history column means one quantity under
    # both schemes): 0.33 of 21 at the tips, where the finite-difference curvature differs
    sigma_imp = st.multipliers[0][::2]
    assert np.abs(paper.multipliers[0] - sigma_imp).max() < 0.05 * np.abs(sigma_imp).max()


# ---- the explicit instability ----------------------------------------------------------------

def _blows_up(c, dt, steps, T):
    st = state_of([c], "vesicle")
    kern = GreensFunction(None)
    try:
        for _ in range(steps):
            st = paper_step(st, "vesicle", kern, 0.0, None, dt, T_tens=T, ds0=initial_ds0([c]))
    except ValueError:
        return True
    v = st.curves[0]
    return bool(not np.all(np.isfinite(v.nodes)) or abs(v.area / c.area - 1) > 0.1
                or np.abs(v.nodes).max() > 10.0)


@pytest.mark.parametrize("T", [1e4, 10.0])  # spring-limited (ds/T), bending-limited (ds³)
def test_explicit_step_blows_up_above_its_stability_bound(T):
    c = Curve.ellipse_with_reduced_area(0.65, 32).redistribute()
    bound = stable_dt([c], "vesicle", T)
    ds = c.perimeter / 32
    if T == 10.0:
        assert bound == pytest.approx(1.13 * ds**3, rel=0.05)
    assert not _blows_up(c, 0.7 * bound, 200, T)
    assert _blows_up(c, 4.0 * bound, 200, T)


def test_the_papers_dt_is_above_the_spring_bound_at_the_papers_N():
    c = Curve.ellipse_with_reduced_area(0.65, PAPER_N).redistribute()
    assert stable_dt([c], "vesicle", PAPER_T_TENS) < 0.5 * PAPER_DT
    assert stable_dt([c], "vesicle", 1e3) > PAPER_DT


def test_skipping_the_singular_node_is_unstable_at_any_dt():
    c = Curve.ellipse_with_reduced_area(0.65, 64).redistribute()
    dt = 1e-5                                     # 5× below the stable bound of "local"
    assert dt < 0.25 * stable_dt([c], "vesicle")
    with pytest.raises(ValueError, match="unstable"):
        run(state_of([c], "vesicle"), "vesicle", None, 0.0, dt, 200, self_term="skip")


def test_bad_arguments():
    c = Curve.circle(1.0, 16)
    st = state_of([c], "vesicle")
    with pytest.raises(ValueError, match="kind"):
        paper_step(st, "capsule", GreensFunction(None), 0.0, None, 1e-4)
    with pytest.raises(ValueError, match="greens.W"):
        paper_step(st, "vesicle", GreensFunction(4.0), 0.0, None, 1e-4)
    with pytest.raises(ValueError, match="ds0"):
        paper_step(st, "vesicle", GreensFunction(None), 0.0, None, 1e-4, ds0=[1.0, 2.0])
    with pytest.raises(ValueError, match="self_term"):
        paper_step(st, "vesicle", GreensFunction(None), 0.0, None, 1e-4, self_term="kress")
    with pytest.raises(ValueError, match="dt"):
        paper_step(st, "vesicle", GreensFunction(None), 0.0, None, -1.0)
    with pytest.raises(ValueError, match="method='direct'"):
        paper_step(st, "vesicle", GreensFunction(None), 0.0, None, 1e-4, method="direct")
    with pytest.raises(ValueError, match="n_steps=0"):
        paper_step(st, "vesicle", GreensFunction(None), 0.0, None, 1e-4, n_steps=0)
    odd = state_of([Curve.circle(1.0, 17)], "vesicle")
    with pytest.raises(ValueError, match="even number of nodes"):
        paper_step(odd, "vesicle", GreensFunction(None), 0.0, None, 1e-4, mirror=True)


# ---- the fast paths the baseline gets (issue 13): same numbers as the reference path ---------

def _centred_pair(N, W, kind_name="vesicle"):
    """Two mirror-symmetric ν = 0.65 ellipses on the axis, node 0 on x2 = 0, 3.2 R apart."""
    c = Curve.ellipse_with_reduced_area(0.65, N).redistribute()
    return state_of([c.translated((1.6, 0.0)), c.translated((-1.6, 0.0))], kind_name)


@pytest.mark.parametrize("W", [None, 3.0])
def test_matrix_and_mirror_paths_give_the_reference_sums_velocities(W):
    st = _centred_pair(32, W)
    nodes = [c.nodes for c in st.curves]
    geoms = [fd_geometry(X) for X in nodes]
    forces = [fd_force(X, "vesicle", 1e3) for X in nodes]
    # the reciprocal table path: the low-rank blocks' ~1e-10 is not the mirror algebra's error
    kern = GreensFunction(W, lowrank_tol=0.0)
    ref = paper_velocities(nodes, forces, geoms, kern, 10.0, W, method="sum")
    for method, mirror in (("matrix", False), ("sum", True), ("matrix", True)):
        u = paper_velocities(nodes, forces, geoms, kern, 10.0, W, mirror=mirror, method=method)
        scale = max(np.abs(r).max() for r in ref)
        assert max(np.abs(a - b).max() for a, b in zip(u, ref, strict=True)) < 1e-12 * scale
    # must-fail twin: the mirror path on a pair that is not symmetric is wrong, not silently
    # right (it assumes what the caller promised)
    shifted = [X + [0.0, 0.05] for X in nodes]
    geoms = [fd_geometry(X) for X in shifted]
    ref = paper_velocities(shifted, forces, geoms, GreensFunction(W), 10.0, W, method="sum")
    u = paper_velocities(shifted, forces, geoms, GreensFunction(W), 10.0, W, mirror=True)
    assert max(np.abs(a - b).max() for a, b in zip(u, ref, strict=True)) > 1e-3


@pytest.mark.parametrize("kind_name", ["vesicle", "drop"])
def test_substeps_are_the_single_steps(kind_name):
    W = 4.0
    st = _centred_pair(32, W, kind_name)
    kern = GreensFunction(W)
    one = st
    for _ in range(5):
        one = paper_step(one, kind_name, kern, 10.0, W, 2e-5, T_tens=1e3, mirror=True)
    five = paper_step(st, kind_name, kern, 10.0, W, 2e-5, T_tens=1e3, mirror=True, n_steps=5)
    assert five.t == pytest.approx(one.t, abs=1e-15)
    for a, b in zip(one.curves, five.curves, strict=True):
        assert np.abs(a.nodes - b.nodes).max() < 1e-14
    assert np.abs(one.curves[0].nodes - st.curves[0].nodes).max() > 1e-6  # it moved
