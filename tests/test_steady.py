"""Steady states by Newton (solver/steady.py; docs/steady.md)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from pairflow.solver import steady
from pairflow.solver.curve import Curve
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation
from pairflow.solver.steady import SteadyProblem


def _drop_problem(N=32, W=6.0, Ca=0.3, **kw):
    return SteadyProblem("drop", [Curve.circle(1.0, N)], W, Ca, **kw)


def _quadratic_ratios(history):
    """r_{k+1}/r_k² over the steps whose predicted r_k² is above the residual's round-off
    floor (~1e-10 here: the finite-difference Jacobian)."""
    return [b / a**2 for a, b in zip(history, history[1:], strict=False) if a * a > 1e-10]


def test_newton_converges_quadratically_with_the_dense_jacobian():
    st = _drop_problem(N=64).solve(jacobian="dense")
    print("residual history (dense Newton):", [f"{r:.1e}" for r in st.history])
    assert st.converged and st.residual <= steady.RESIDUAL_TOL
    ratios = _quadratic_ratios(st.history)
    assert len(ratios) >= 3
    # quadratic: the error squares from step to step, r_{k+1} ≤ C r_k² with C = O(1)
    assert max(ratios[1:]) < 10.0


def test_picard_iteration_is_only_linear_must_fail_twin():
    """The frozen preconditioner alone (the semi-implicit step at Δt → ∞) converges, but linearly:
    the quadratic criterion above fails for it."""
    pr = _drop_problem(N=64)
    y = pr.initial_guess()
    history = []
    for _ in range(8):
        F, parts = pr.residual(y, with_parts=True)
        history.append(float(np.abs(F).max()))
        y = y - scipy.linalg.solve(pr.preconditioner(y, parts), F)
    print("residual history (Picard):", [f"{r:.1e}" for r in history])
    assert history[-1] < history[0]  # it does converge
    assert max(_quadratic_ratios(history)[1:]) > 10.0  # but not quadratically


def test_krylov_and_dense_newton_agree():
    a = _drop_problem(N=64).solve(jacobian="dense")
    b = _drop_problem(N=64).solve(jacobian="krylov")
    assert a.converged and b.converged
    assert b.U[0] == pytest.approx(a.U[0], rel=1e-9)
    assert np.abs(a.curves[0].nodes - b.curves[0].nodes).max() < 1e-8
    # the multiplier of the area constraint is the quadrature's error, not a force (6.9e-10
    # measured at N = 64; 3e-5 at N = 32, where the drop is under-resolved)
    assert abs(b.pi[0]) < 1e-8


def _shape_change(a: Curve, b: Curve) -> float:
    """Largest distance from b's nodes to a's contour (a polygon through 4096 points of a's
    interpolant: its chords are within ~1e-7 of the curve), both centred on their area
    centroids."""
    dense = a.resample(4096).nodes - a.centroid
    seg = np.roll(dense, -1, axis=0) - dense
    pts = b.nodes - b.centroid
    rel = pts[:, None, :] - dense[None, :, :]
    t = np.clip((rel * seg).sum(-1) / (seg * seg).sum(-1), 0.0, 1.0)
    d = rel - t[..., None] * seg
    return float(np.sqrt((d * d).sum(-1)).min(1).max())


@pytest.mark.parametrize("start", ["steady", "circle"])
def test_the_steady_drop_stays_put_under_the_time_stepper(start):
    """A drop started from the Newton solution keeps its shape over 2 τc and moves at its U; the
    twin started from the circle (the solve's initial guess) changes shape by far more. At N = 64
    (at N = 32 the stepper's first redistribution to equal arclength alone moves the contour by
    4e-4: aliasing of the 32-node interpolant, measured)."""
    st = _drop_problem(N=64).solve()
    curve = st.curves[0] if start == "steady" else Curve.circle(1.0, 64)
    sim = Simulation(Scene(kind="drop", W=6.0, Ca=0.3, n_particles=1, N=64, tol=1e-6))
    sim.state.curves = [curve.translated((-curve.centroid[0], 0.0))]
    x0 = sim.state.curves[0].centroid[0]
    assert sim.advance(2.0), sim.stopped
    moved = _shape_change(curve, sim.state.curves[0])
    if start == "steady":
        assert moved < 1e-5
        speed = (sim.state.curves[0].centroid[0] + sim.state.offset - x0) / 2.0
        assert speed == pytest.approx(st.U[0], rel=1e-5)
    else:
        assert moved > 1e-2


@pytest.mark.parametrize("start", ["newton", "scene"])
def test_held_pair_newton_du_is_the_time_steppers_drift(start):
    """At a held ΔX (drops at W = 6, Ca = 0.3, ΔX = 4.5) the pair started from the Newton shapes
    drifts at the Newton ΔU from the first step on (over 0.5 τc: 0.0021189 against 0.0021217,
    measured; the pair is not held here and N = 32 redistributes with aliasing); started from the
    scene's ellipses (must-fail twin) its mean drift over the same time is far off, because the
    shapes are still relaxing. (The Newton ΔU lies within the bar of a 15 τc held relaxation,
    0.00212 against 0.0021 ± 0.0014, measured; that relaxation takes 50 s.)"""
    scene = Scene(kind="drop", W=6.0, Ca=0.3, dx0=4.5, N=64, tol=1e-6)
    sim = Simulation(scene)
    # Newton's start, and the twin's: circles at ΔX = 4.5 (the steady drops differ from them by
    # ~0.1 R; from the scene's elongated ellipses the damped iteration crawls)
    circles = [Curve.circle(1.0, 64, center=(x, 0.0)) for x in (2.25, -2.25)]
    sim.state.curves = circles
    pr = SteadyProblem("drop", circles, 6.0, 0.3, held=True)
    st = pr.solve()
    assert st.converged
    assert st.delta_x == pytest.approx(4.5, abs=1e-9)
    if start == "newton":
        x1 = 0.5 * (st.curves[0].centroid[0] + st.curves[1].centroid[0])
        sim.state.curves = [c.translated((-x1, 0.0)) for c in st.curves]
    dx0 = sim.delta_x()
    assert sim.advance(0.5), sim.stopped
    drift = (sim.delta_x() - dx0) / 0.5
    if start == "newton":
        assert drift == pytest.approx(st.delta_u, abs=1e-5)
    else:
        assert abs(drift - st.delta_u) > 1e-4


def test_circular_drop_relaxation_rates_are_the_analytic_ones():
    """A circular drop (equal viscosities, unbounded, Ca → 0): the shape mode cos nθ relaxes at
    −n/4 γ/(μR) (Stokes flow inside and outside a circle, streamfunction solution: the normal
    velocity of the normal force (n² − 1) cos nθ is n/(4(n² − 1)) of it; tests/data/README.md).
    Each n ≥ 2 is a double eigenvalue (cos and sin)."""
    pr = SteadyProblem("drop", [Curve.circle(1.0, 32)], None, 1e-8)
    st = pr.solve()
    assert st.converged
    lam = steady.eigenvalues(pr, st, count=16).eigenvalues
    for n in range(2, 6):
        assert np.sum(np.abs(lam - (-n / 4.0)) < 1e-6) >= 2, (n, lam)
    # nothing grows (the lateral translation of unbounded flow is neutral, ~0)
    assert lam.real.max() < 1e-4


def test_the_drop_rates_twin_a_wrong_rate_is_absent():
    """Must-fail twin of the rates above: the −(n² − 1)/(4n) of a wrong derivation (which drops
    the n/(n² − 1) single-layer factor's numerator) is not in the spectrum for n = 2."""
    pr = SteadyProblem("drop", [Curve.circle(1.0, 32)], None, 1e-8)
    lam = steady.eigenvalues(pr, pr.solve(), count=16).eigenvalues
    assert not np.any(np.abs(lam - (-3.0 / 8.0)) < 1e-3)


def test_bad_requests_say_what_is_wrong():
    pr = _drop_problem()
    with pytest.raises(ValueError, match="jacobian='exact'"):
        pr.solve(jacobian="exact")
    with pytest.raises(ValueError, match="two particles"):
        steady.stationary_point(pr)
    with pytest.raises(ValueError, match="at least one particle"):
        SteadyProblem("drop", [], 6.0, 0.3)


def test_a_vesicle_in_weak_flow_relaxes_and_its_rates_converge_in_N():
    """A vesicle of ν = 0.9 in a weak channel flow (W = 6, Ca = 0.05; at rest in unbounded
    fluid its lateral position and orientation would be neutral and the steady problem
    singular): Newton finds its steady shape from the ellipse, no resolved mode grows faster
    than 1e-4/τc (a slow oscillation of rate ±0.0139i is within 5e-5 of neutral, measured) and
    the decaying rates agree at N = 32 and 48 to 1e-4 (measured: −2.81623 and −3.05407 at
    both)."""
    rates = []
    for N in (32, 48):
        pr = SteadyProblem("vesicle", [Curve.ellipse_with_reduced_area(0.9, N)], 6.0, 0.05)
        st = pr.solve()
        assert st.converged
        assert st.curves[0].reduced_area == pytest.approx(0.9, abs=1e-6)
        lam = steady.eigenvalues(pr, st, count=8).eigenvalues
        assert lam.real.max() < 1e-4
        decaying = np.sort(lam.real[lam.real < -1e-3])[::-1]
        rates.append(decaying[:2])
    assert np.allclose(rates[0], rates[1], atol=1e-4)
    assert rates[0][0] < -1.0  # it does relax, on ~τc


class _Linear:
    """A linear system for ``steady.newton`` that records the BLAS threads each residual sees."""

    def __init__(self):
        self.A = np.diag([2.0, 3.0, 4.0]) + 0.1
        self.b = np.ones(3)
        self.threads: list[set[int]] = []

    def residual(self, y, with_parts=False):
        from pairflow.solver import blas

        self.threads.append({c.get_num_threads() for c in blas.blas_controller().lib_controllers
                             if c.user_api == "blas"})
        F = self.A @ y - self.b
        return (F, None) if with_parts else F

    def jacobian(self, y, F, parts):
        return self.A


def test_newton_solves_on_one_blas_thread():
    """As the time step does (solver/blas.py): a diagram's two solver processes on 2 cores, with
    two OpenBLAS threads each, made every held solve's LU ~30× slower. Every residual of a
    Newton solve sees one BLAS thread, with two set outside it; the twin, the same residual
    called outside the solve, sees the two."""
    from pairflow.solver import blas

    system = _Linear()
    blas._release_blas_control()
    limiter = blas.blas_controller().limit(limits=2, user_api="blas")
    try:
        y, history, converged, _ = steady.newton(system, np.zeros(3), 1e-12, 5, "dense")
        system.residual(y)
    finally:
        blas._release_blas_control()
        limiter.restore_original_limits()
    assert converged and np.allclose(system.A @ y, system.b)
    inside, outside = system.threads[:-1], system.threads[-1]
    assert inside and all(t == {1} for t in inside)
    assert outside == {2}


def _held_pair(W=6.0, **kw):
    """A vesicle pair relaxed for 3 τc into parachutes (mirror-symmetric, as the stepper keeps
    it), held."""
    sim = Simulation(Scene(kind="vesicle", W=W, Ca=10.0, N=32, dx0=6.0, scheme="bdf2", tol=1e-5,
                           dt_max=1.0))
    assert sim.advance(3.0)
    st = sim.state
    return SteadyProblem("vesicle", st.curves, W, 10.0, held=True, sigmas=st.multipliers,
                         area=list(sim.area0), perimeter=list(sim.perimeter0), **kw)


def test_the_mirror_subspace_solve_is_the_full_solve():
    """A symmetric pair in a channel solves in the mirror-symmetric subspace by default; its
    state is the full solve's, and the full equations' residual at it is within tolerance."""
    sym, full = _held_pair(), _held_pair(mirror=False)
    assert sym.mirror and not full.mirror
    a, b = sym.solve(), full.solve()
    assert a.converged and b.converged
    assert a.delta_u == pytest.approx(b.delta_u, abs=1e-9)  # 7e-11 apart, measured
    for ca, cb in zip(a.curves, b.curves, strict=True):
        assert np.abs(ca.nodes - cb.nodes).max() < 1e-7
    about_full, about_sym = (steady.problem_about(p, a, True) for p in (full, sym))
    assert about_sym.mirror and not about_full.mirror
    y = about_full.unknowns_at(a)
    F = about_full.residual(y)
    assert np.abs(F).max() <= steady.RESIDUAL_TOL
    # the same residual at a symmetric point, for fewer kernel evaluations, to the kernel's
    # accuracy: the low-rank blocks of half the rows interpolate over a smaller box (6.5e-10
    # apart, measured; the mirror solve's own residual there is 1e-13)
    assert np.abs(about_sym.residual(y) - F).max() < 1e-9


def test_the_mirror_is_refused_for_asymmetric_contours_and_off_by_default_there():
    pr = _held_pair()
    curves = [pr.refs[0], pr.refs[1].translated((0.0, 0.3))]
    assert not SteadyProblem("vesicle", curves, 6.0, 10.0, held=True).mirror
    with pytest.raises(ValueError, match=r"asymmetry of \d\.\d\de-01 \(at most 1e-10\)"):
        SteadyProblem("vesicle", curves, 6.0, 10.0, held=True, mirror=True)
    # free space: the blocks are cheap, the default keeps the full matrix
    assert not SteadyProblem("vesicle", list(pr.refs), None, 10.0, held=True).mirror


def _mirror_problems():
    """A held vesicle pair (the scene's ellipses) and a drop, both mirror-symmetric, N = 16:
    the identities hold at any N and any symmetric point, and the differences cost ~N³."""
    curves = Scene(kind="vesicle", W=6.0, Ca=10.0, N=16, dx0=6.0).initial_curves()
    pair = SteadyProblem("vesicle", curves, 6.0, 10.0, held=True)
    return {"vesicle pair": pair, "drop": _drop_problem(N=16)}


def _plain_reversal(pr: SteadyProblem, F: np.ndarray) -> np.ndarray:
    """Node k's rows to node N − k's, every sign kept: what ``mirror_rows`` would be without
    the Nyquist pins and the origin row."""
    L, out = pr.layout, F.copy()
    for p in range(L.n):
        rows = [L.normal_rows(p), L.spacing_rows(p)] + ([L.sigma(p)] if L.m[p] else [])
        for r in rows:
            out[r] = steady._reversed_nodes(F[r])
    return out


@pytest.mark.parametrize("flips", [True, False], ids=["mirror_rows", "plain reversal twin"])
def test_the_residual_of_a_mirror_image_is_the_mirror_image_of_the_residual(flips):
    """``mirror_rows`` (F(M y) = M_F F(y), for any y, not only symmetric ones) is what the
    Jacobian's halved differences rest on. The twin: the node reversal alone, without the sign
    of the Nyquist pins and of the origin row, misses by far more than round-off."""
    rng = np.random.default_rng(1)
    for name, pr in _mirror_problems().items():
        full = pr._full()
        y = full.initial_guess()
        z = y + 1e-3 * rng.standard_normal(y.size) * full.scale
        F, G = full.residual(z), full.residual(full.mirror_unknowns(z))
        image = full.mirror_rows(F) if flips else _plain_reversal(full, F)
        miss = float(np.abs(G - image).max())
        print(f"{name}: |F(My) − image| = {miss:.1e} of {np.abs(F).max():.1e}")
        if flips:
            assert miss < 1e-12 * (1.0 + np.abs(F).max()), name
        else:
            assert miss > 1e-6, name


def test_the_mirror_halved_jacobian_is_the_reference_one(monkeypatch):
    """At a symmetric point the Jacobian built with the mirror (symmetric directions by the
    mirror's residual, antisymmetric ones by one evaluation and its image) is the one that
    differences every direction twice in the full equations, to the differences' own
    round-off; the full equations were evaluated a quarter as often (an antisymmetric
    direction once, a symmetric one twice by the mirror's cheaper residual)."""
    calls = {True: 0, False: 0}
    residual = SteadyProblem.residual

    def counted(self, y, with_parts=False):
        calls[self.mirror] += 1
        return residual(self, y, with_parts)
    for name, pr in _mirror_problems().items():
        assert pr.mirror, name
        y = pr.initial_guess()
        monkeypatch.setattr(SteadyProblem, "residual", counted)
        ref = pr.jacobian(y, use_mirror=False)
        n_ref, calls[False], calls[True] = calls[False], 0, 0
        fast = pr.jacobian(y)
        monkeypatch.setattr(SteadyProblem, "residual", residual)
        print(f"{name}: |J − J_ref| = {np.abs(fast - ref).max():.1e} of {np.abs(ref).max():.1e}; "
              f"full evaluations {n_ref} → {calls[False]} (+ {calls[True]} mirrored)")
        assert np.abs(fast - ref).max() <= 1e-7 * np.abs(ref).max(), name
        assert calls[False] <= 0.55 * n_ref and calls[True] > 0, name
        calls[False], calls[True] = 0, 0


def test_the_pair_rate_of_a_far_pair_comes_from_its_held_solves_not_their_start():
    """On the far branch at W = 16, Ca = 10 (ΔX* ≈ 34.2, N = 64) the pair rate is ~7e-8/τc, and
    ΔU changes by ~3e-9 over ±``PAIR_DX``: a pair held that far from the stationary state it
    starts from meets ``RESIDUAL_TOL`` before any Newton step. Solved to ``PAIR_TOL``, the rate
    does not depend on the step (``PAIR_DX`` and 5× it agree to 1 %); the must-fail twin, held
    solves to ``RESIDUAL_TOL``, takes no step at ``PAIR_DX`` and is 4× off (measured −3.2e-7
    against −7.5e-8)."""
    from pairflow.solver import stationary as SD

    seeds, _ = SD.seed_width("vesicle", 16.0, 10.0, 64, 32.0, 36.5, dx_start=34.0)
    assert len(seeds) == 1
    p = seeds[0].point
    wide = steady.pair_rate(p.problem, p.state, h=5 * steady.PAIR_DX)
    rate = steady.pair_rate(p.problem, p.state)
    twin = steady.pair_rate(p.problem, p.state, tol=steady.RESIDUAL_TOL)
    print(f"ΔX* = {p.delta_x:.3f}: rate {rate:.3e} (h = {steady.PAIR_DX}), {wide:.3e} (5 h), "
          f"{twin:.3e} (h, held solves to RESIDUAL_TOL)")
    assert -1e-6 < wide < 0.0
    assert rate == pytest.approx(wide, rel=0.01)
    assert abs(twin / wide - 1.0) > 0.5
