"""Pseudo-arclength continuation of stationary pairs through a fold (solver/continuation.py;
docs/steady.md, "Continuation")."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pairflow.solver import continuation as C
from pairflow.solver import fold_line as FL
from pairflow.solver import stationary as SD
from pairflow.solver import steady
from pairflow.solver.curve import Curve

N, W0, CA = 32, 11.0, 0.3


@pytest.fixture(scope="module")
def unstable_start():
    """The unstable stationary drop pair at W = 11, Ca = 0.3 (the held scan's 5.79 at N = 64),
    from circles at ΔX = 5.8."""
    circles = [Curve.circle(1.0, N, center=(x, 0.0)) for x in (2.9, -2.9)]
    st, free, _ = steady.stationary_point(steady.SteadyProblem("drop", circles, W0, CA,
                                                               held=True))
    assert st.converged
    return C.start_point(free, st)


def test_the_branch_passes_its_fold_and_returns_on_the_stable_branch(unstable_start):
    """Followed down in W, the unstable branch turns at a fold (W ≈ 10.36 at N = 64 in the
    held-relaxation diagram) and comes back up as the stable short branch: one sign change of
    dW/ds, the fold refined to |ΔW| ≤ 1e-4 and equal to 1e-4 to the double zero of the held
    pair's ΔU(ΔX), and at W = 11 both points, of opposite stability."""
    br = C.follow_branch(unstable_start, -1.0, 9.0, W0 + 0.2, widths=[W0])
    assert len(br.folds) == 1, br.stopped
    fold = C.refine_fold(br, br.folds[0])
    assert fold is not None
    print(f"fold W = {fold.W:.6f} ± {fold.W_error:.1e}, ΔX = {fold.delta_x:.4f}")
    assert 10.0 < fold.W < 10.7
    assert fold.W_error <= 1e-4
    # the same fold as a double zero of the held ΔU(ΔX) (fold_line.fold_at, Newton on
    # (ΔX, W) from the dense point nearest the turn): an independent construction
    near_turn = min(fold.points, key=lambda q: abs(q.W - fold.W) + abs(q.delta_x - fold.delta_x))
    pr, y = C.rebased(near_turn.problem, near_turn.state, held=True)
    held = pr.solve(y, tol=FL.HELD_TOL)
    double = FL.fold_at(FL.Anchor(pr, held), fold.delta_x, fold.W)
    print(f"double zero W = {double.W:.7f}, ΔX = {double.delta_x:.4f}")
    assert abs(double.W - fold.W) <= 1e-4
    assert abs(double.delta_x - fold.delta_x) <= 0.02
    xs = sorted(q.delta_x for q in br.at_widths[W0])
    assert len(xs) == 2
    near, far = (p for x in xs for p in br.at_widths[W0] if p.delta_x == x)
    assert near.delta_x < fold.delta_x < far.delta_x
    assert SD.pair_rate(near) < 0 < SD.pair_rate(far)  # stable close pair, unstable far one


def test_natural_continuation_stops_at_the_fold_must_fail_twin(unstable_start):
    """The same branch stepped in W alone (the arclength row replaced by W = W_pred) cannot turn:
    it stops before the fold's width and never reaches the stable branch."""
    p, q = unstable_start, None
    for _ in range(40):
        W = p.W - 0.1
        slope = 0.0 if q is None else (p.delta_x - q.delta_x) / (p.W - q.W)
        base, y = C._start_from(p, p.delta_x - 0.1 * slope, W)
        system = C.ArclengthSystem(base, (1.0, 0.0), (W, p.delta_x - 0.1 * slope))
        z, history, ok, _ = steady.newton(system, np.append(y, W), steady.RESIDUAL_TOL, 8)
        if not ok:
            break
        q, p = p, C._point(base.with_width(float(z[-1])), z[:-1], history)
    assert p.W > 10.0  # it stopped above the fold
    assert p.delta_x > 3.8 and math.isfinite(p.delta_x)  # still on the unstable branch


@pytest.fixture(scope="module")
def vesicle_start():
    """The unstable stationary vesicle pair at W = 6, Ca = 10 (ΔX* ≈ 8.6 at N = 64), N = 32, from
    a pair relaxed 3 τc into parachutes at ΔX = 8.6."""
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    sim = Simulation(Scene(kind="vesicle", W=6.0, Ca=10.0, N=32, dx0=8.6, scheme="bdf2",
                           tol=1e-5, dt_max=1.0))
    assert sim.advance(3.0)
    s = sim.state
    held = steady.SteadyProblem("vesicle", s.curves, 6.0, 10.0, held=True, sigmas=s.multipliers,
                                area=list(sim.area0), perimeter=list(sim.perimeter0))
    st, free, _ = steady.stationary_point(held)
    assert st.converged
    return C.start_point(free, st)


def test_the_secant_guess_starts_the_corrector_closer_than_the_rigid_move(vesicle_start):
    """Two branch points of the vesicle pair a step apart; the next predictor guessed on their
    secant (shapes, tensions, multipliers extrapolated: ``continuation._guess``) lies several
    times closer to the corrected point than the rigid guess (the last point's shapes and
    tensions, particle 1 moved), and its corrector converges in fewer Newton iterations to the
    same point. (Its residual is not smaller: here 6e-2 against 3e-2 in the 2-norm. The rigid
    guess's residual is small but sits in the inextensibility rows, where at N = 64 the damped
    Newton steps stalled for 2–5 iterations.) The twin is the rigid guess itself."""
    gW, gX = C.du_gradient(vesicle_start)
    n = math.hypot(gW, gX)
    t = (gX / n, -gW / n) if gX < 0 else (-gX / n, gW / n)  # W decreasing
    b, _ = C._correct(vesicle_start, t, 0.3)
    t = C._chord(vesicle_start, b)
    ds = 0.3
    Wp, Xp = b.W + ds * t[0], b.delta_x + ds * t[1]
    base, rigid = C._start_from(b, Xp, Wp)
    guess = C._guess(b, vesicle_start, ds, t, rigid)
    system = C.ArclengthSystem(base, t, (Wp, Xp))
    r_rigid = np.linalg.norm(system.residual(np.append(rigid, Wp)))
    r_guess = np.linalg.norm(system.residual(np.append(guess, Wp)))
    with_secant, its_secant = C._correct(b, t, ds, vesicle_start)
    with_rigid, its_rigid = C._correct(b, t, ds)
    e_rigid = np.abs(rigid - with_rigid.y).max()
    e_guess = np.abs(guess - with_rigid.y).max()
    print(f"initial residual {r_guess:.1e} (secant) against {r_rigid:.1e} (rigid), distance to "
          f"the solution {e_guess:.1e} against {e_rigid:.1e}; residual evaluations "
          f"{its_secant} against {its_rigid}")
    assert e_guess < 0.25 * e_rigid
    assert its_secant < its_rigid
    assert abs(with_secant.W - with_rigid.W) < 1e-7
    assert abs(with_secant.delta_x - with_rigid.delta_x) < 1e-6


def test_a_growing_antisymmetric_mode_grows_in_the_unconstrained_stepper():
    """At W = 3, Ca = 10 the mirror-symmetric stationary vesicle pair (ΔX* ≈ 5.84, where held
    relaxations, which enforce the symmetry, converge) has a resolved mirror-antisymmetric mode
    growing at ~+4.5/τc (``steady.shape_spectrum``; its symmetric modes decay). The stepper with
    the symmetry not enforced, started from the Newton state with the particles offset by
    ±1e-6 R across the channel, grows that asymmetry ~1000× in 2 τc (measured: 6e-7 → 9e-4 R),
    at a mean rate between 2 and 6 /τc: the eigenvalue's real part, within what the mode's
    oscillation (±1.8i) and its start from a lateral shift, not the eigenvector, allow."""
    from pairflow.solver import stepper
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    sim = Simulation(Scene(kind="vesicle", W=3.0, Ca=10.0, dx0=6.0, N=64, scheme="bdf2",
                           tol=1e-5, dt_max=1.0))
    assert sim.advance(10.0), sim.stopped
    st, free, _ = steady.stationary_point(SD.held_problem(sim))
    assert st.converged and 5.7 < st.delta_x < 6.0
    lam, weight = steady.shape_spectrum(free, st)
    resolved = lam[weight <= 0.5]
    assert resolved.real.max() > 3.0  # the growing pair, +4.5 ± 1.8i measured

    run = Simulation(Scene(kind="vesicle", W=3.0, Ca=10.0, dx0=6.0, N=64, scheme="bdf2",
                           tol=1e-6, dt_max=0.05, symmetric=False))
    c0, c1 = st.curves
    xm = 0.5 * (c0.centroid[0] + c1.centroid[0])
    run.state.curves = [c0.translated((-xm, 1e-6)), c1.translated((-xm, -1e-6))]
    run.state.multipliers = [s.copy() for s in st.sigmas]
    run.state.reference_speeds = [stepper.uniform_reference(c) for c in run.state.curves]
    run.area0 = np.array([c.area for c in run.state.curves])
    run.perimeter0 = np.array([c.perimeter for c in run.state.curves])
    assert run.advance(2.0), run.stopped
    grown = max(abs(c.centroid[1]) for c in run.state.curves)
    assert grown > 1e-4  # from 1e-6
    assert 2.0 < math.log(grown / 1e-6) / 2.0 < 6.0


def test_the_fold_passes_take_the_turn_they_are_asked_for_on_an_s_shaped_wiggle(monkeypatch):
    """Near W = 3.6 at Ca = 10 the followed branch wiggles: a maximum of W and a minimum just
    below it, a few coarse steps apart, each a fold of its own. Here the branch is
    W(ΔX) = x³/3 − x²/2 (a maximum at x = 0, W = 0; a minimum at x = 1, W = −1/6), its
    correctors stand-ins stepping x by 0.1 from x = −0.3. A pass asked for the minimum (the turn
    after a fall in W) runs past the maximum to 3 points beyond the minimum and fits it; the
    twin, asked for the maximum, stops 3 points after the maximum. (With the farthest
    |W − W_start| as the extreme, the rule before, a pass from there stopped after the maximum
    whichever turn it was for, and the diagram refined both folds of the wiggle to the
    maximum.)"""
    from types import SimpleNamespace

    def point(x):
        return SimpleNamespace(W=x**3 / 3 - x**2 / 2, delta_x=x)

    monkeypatch.setattr(C, "_correct",
                        lambda p, t, ds, other=None: (point(round(p.delta_x + 0.1, 10)), 2))
    start = point(-0.3)
    down, turned_down = C._pass(start, (0.0, 1.0), 0.1, 3, 40, -1.0)
    up, turned_up = C._pass(start, (0.0, 1.0), 0.1, 3, 40, +1.0)
    assert turned_down and turned_up
    assert down[-1].delta_x == pytest.approx(1.3) and up[-1].delta_x == pytest.approx(0.3)
    bottom, top = C._fit_turn(down, 3, -1.0), C._fit_turn(up, 3, +1.0)
    assert bottom is not None and top is not None
    print(f"minimum {bottom.W:.5f} at {bottom.delta_x:.3f} (± {bottom.W_error:.1e}); "
          f"maximum {top.W:.5f} at {top.delta_x:.3f} (± {top.W_error:.1e})")
    # a quadratic fitted to a cubic: within its own error estimate of the true turns
    assert abs(bottom.W + 1.0 / 6.0) <= 2 * bottom.W_error + 1e-9
    assert abs(bottom.delta_x - 1.0) < 0.05
    assert abs(top.W) <= 2 * top.W_error + 1e-9 and abs(top.delta_x) < 0.05


def test_the_second_turn_of_a_wiggle_is_refined_from_where_the_first_pass_ended(monkeypatch):
    """On the same wiggle, W(ΔX) = x³/3 − x²/2 followed by coarse points x = −0.8, −0.05, 0.7,
    1.45, 2.2 (a maximum near x = −0.05, a minimum near 0.7: adjacent folds), the minimum's
    pass continues from the end of the maximum's coarse pass (``after``) and finds the same
    minimum, to its error, for fewer correctors than the twin, whose pass starts at the
    coarse point before the maximum and crosses it again. Given a pass that already ended past
    the minimum (W rising at its end), the pass is made as without it."""
    from types import SimpleNamespace

    calls = []

    def point(x):
        return SimpleNamespace(W=x**3 / 3 - x**2 / 2, delta_x=x)

    def correct(p, t, ds, other=None):
        calls.append(ds)
        return point(p.delta_x + ds * t[1]), 2

    monkeypatch.setattr(C, "_correct", correct)
    br = C.FollowedBranch([point(x) for x in (-0.8, -0.05, 0.7, 1.45, 2.2)], folds=[1, 2])
    top = C.refine_fold(br, 1)
    assert top is not None and abs(top.delta_x) < 0.05 and top.coarse
    calls.clear()
    bottom = C.refine_fold(br, 2, after=top.coarse)
    continued = len(calls)
    calls.clear()
    twin = C.refine_fold(br, 2)
    fresh = len(calls)
    assert bottom is not None and twin is not None
    print(f"minimum {bottom.W:.6f} ± {bottom.W_error:.1e} in {continued} correctors; "
          f"twin {twin.W:.6f} ± {twin.W_error:.1e} in {fresh}")
    for f in (bottom, twin):
        assert abs(f.W + 1.0 / 6.0) <= 2 * f.W_error + 1e-9 and abs(f.delta_x - 1.0) < 0.05
    assert continued < fresh
    calls.clear()
    late = C.refine_fold(br, 2, after=[point(1.3), point(1.4)])  # past the minimum already
    assert late is not None and abs(late.W - twin.W) <= 1e-12 and len(calls) == fresh


def _stand_in_branch(monkeypatch, W_of_x, step=0.1):
    """``follow_branch`` on a branch W(ΔX) given by ``W_of_x``, its correctors stand-ins that
    step ΔX by ``step``."""
    from types import SimpleNamespace

    def point(x):
        return SimpleNamespace(W=W_of_x(x), delta_x=x, state=SimpleNamespace(curves=[]))

    monkeypatch.setattr(C, "du_gradient", lambda p: (0.0, 1.0))  # tangent along ΔX
    monkeypatch.setattr(C, "contour_gap", lambda curves: 1.0)  # never in contact
    monkeypatch.setattr(C, "_correct",
                        lambda p, t, ds, other=None: (point(round(p.delta_x + step, 10)), 2))
    return point


def test_a_width_the_correctors_cannot_resolve_is_taken_at_their_best_try(monkeypatch):
    """On the far branch a corrector's W carries noise of ~1e-7 to 1e-5 (ΔU there is at the
    residual's resolution), and tries aimed at W = 18 wandered about it instead of hitting it to
    1e-8. Here the stand-in correctors land on a straight branch with W noise of ±3e-7: the
    tries stop when they no longer close in, and the best is returned (3e-7 off, within
    ``WIDTH_ACCEPT``). The twin, asked for the old 1e-8 with no acceptance, gets None; without
    the noise the tries hit W to 1e-8. (``tol_dx = 0``: the ΔX that 3e-7 implies here, 8e-7,
    is within ``WIDTH_TOL_DX``, and the first try would be taken for that.)"""
    from types import SimpleNamespace

    noise = iter([3e-7, -3e-7, 3e-7, -3e-7, 3e-7, -3e-7] * 4)

    def correct(p, t, ds, other=None):
        W = p.W + ds * t[0]
        return SimpleNamespace(W=W + next(noise), delta_x=p.delta_x + ds * t[1]), 2

    monkeypatch.setattr(C, "_correct", correct)
    start = SimpleNamespace(W=17.5, delta_x=38.0)
    t = (0.343, 0.939)
    got = C.solve_at_width(start, t, 18.0, tol_dx=0.0)
    assert got is not None and abs(got.W - 18.0) == pytest.approx(3e-7)
    assert C.solve_at_width(start, t, 18.0, accept=0.0) is None
    noise = iter([0.0] * 10)
    exact = C.solve_at_width(start, t, 18.0, tol_dx=0.0)
    assert exact is not None and abs(exact.W - 18.0) <= 1e-8


@pytest.mark.parametrize("slope, tries", [(2.0, 2), (100.0, 3)])
def test_a_width_is_hit_to_the_error_of_delta_x_its_miss_implies(monkeypatch, slope, tries):
    """The tries aimed at a width close in quadratically (misses of ~1e-3, then 1e-5 to 1e-7,
    then 1e-9 R in the diagram), and the last ones moved a point along its own branch by less
    than any bar. Stand-in correctors on a straight branch ΔX = 2 (or 100) · W miss by 1e-3,
    2e-7 and 1e-9: at slope 2 the second try's ΔX is within ``WIDTH_TOL_DX`` (4e-7) and is
    taken; at slope 100 the same miss of W is 2e-5 in ΔX, and the third try is made. The twin,
    ``tol_dx = 0``, makes the third try at either slope (the width's 1e-8 alone)."""
    from types import SimpleNamespace

    def run(tol_dx):
        misses = iter([1e-3, -2e-7, 1e-9])
        calls = []

        def correct(p, t, ds, other=None):
            calls.append(ds)
            W = 18.0 + next(misses)
            return SimpleNamespace(W=W, delta_x=slope * W), 2

        monkeypatch.setattr(C, "_correct", correct)
        start = SimpleNamespace(W=17.5, delta_x=slope * 17.5)
        n = math.hypot(1.0, slope)
        got = C.solve_at_width(start, (1.0 / n, slope / n), 18.0, tol_dx=tol_dx)
        return got, len(calls)

    got, n = run(C.WIDTH_TOL_DX)
    assert n == tries and got is not None
    assert abs(got.W - 18.0) * slope <= C.WIDTH_TOL_DX
    got0, n0 = run(0.0)
    assert n0 == 3 and abs(got0.W - 18.0) <= 1e-8


def test_a_branch_that_wanders_in_w_below_its_resolution_has_no_fold(monkeypatch):
    """The far branch at W = 20 (ΔU below 1e-7 there) moved W by ~1e-8 from point to point, and
    the flips were taken for a fold at W = 19.99999999 and for crossings of W = 20: W wandering
    by 1e-8 has neither, while a
    true S-shaped wiggle (the twin, with the same wandering on top) has its two."""
    noise = lambda x: 1e-8 * (-1) ** round(10 * x)  # noqa: E731
    point = _stand_in_branch(monkeypatch, lambda x: 20.0 + noise(x))
    flat = C.follow_branch(point(0.0), +1.0, 19.0, 21.0, widths=[20.0], max_points=30)
    assert len(flat.points) == 30 and flat.folds == []
    assert flat.at_widths.get(20.0, []) == []  # nor does it cross W = 20 back and forth
    point = _stand_in_branch(monkeypatch, lambda x: 20.0 + x**3 / 3 - x**2 / 2 + noise(x))
    wiggle = C.follow_branch(point(-0.5), +1.0, 19.0, 21.0, max_points=30)
    assert [round(wiggle.points[k].delta_x, 6) for k in wiggle.folds] == [0.0, 1.0]


@pytest.mark.parametrize("guarded", [True, False])
def test_the_seed_scans_secant_stays_in_its_bracket(guarded, monkeypatch):
    """At W = 2, Ca = 10 the held scan brackets the stable pair 5.049 between ΔX = 4.9 and 5.4,
    but ΔU has a minimum near 5.38: the secant from 5.4 steps the wrong way. Kept inside the
    bracket it settles on 5.0494 (the diagram's point); the twin, unguarded as it was, leaves the
    bracket and the seed is lost (``pairflow sweep --analysis newton`` lost it so)."""
    if not guarded:
        unguarded = steady.stationary_point

        def without_bracket(problem, bracket=None, **kw):
            return unguarded(problem, **kw)

        monkeypatch.setattr(SD, "stationary_point", without_bracket)
    seeds, scan = SD.seed_width("vesicle", 2.0, 10.0, 64, 4.4, 5.9, dx_start=5.0)
    xs = [x for x, _ in scan]
    assert 4.9 in xs and 5.4 in xs
    found = [s.point.delta_x for s in seeds]
    if guarded:
        assert len(found) == 1 and found[0] == pytest.approx(5.0494, abs=1e-3)
    else:
        assert found == []


def test_a_branch_that_reaches_a_known_point_goes_on_in_its_segment():
    """``stationary.diagram``: the W = 6 seed's branch followed down (W = 6, 5) and the same
    branch followed up (from the seed's point at W = 6: a duplicate; then 7, 8) make one
    segment, not two with a gap between W = 6 and 7; a point of the other stability starts a
    segment of its own."""
    def pt(branch, order, W, x, stable):
        return {"branch": branch, "order": order, "W": W, "delta_x": x, "stable": stable,
                "resolution": 1e-6, "pair_rate": -0.1 if stable else 0.1}

    part = {"W": 6.0, "scan": [], "folds": [], "points": [
        pt("W6:0", 0, 6.0, 8.6, True), pt("W6:0", 1, 5.0, 7.3, True),
        pt("W6:1", 0, 6.0, 8.6, True), pt("W6:1", 1, 7.0, 10.0, True),
        pt("W6:1", 2, 8.0, 11.5, True), pt("W6:1", 3, 9.0, 13.0, False)]}
    d = SD.diagram([part], "vesicle", 10.0)
    stable = [b for b in d.branches if b.stable]
    assert len(stable) == 1
    assert [w for w, _, _ in stable[0].points] == [5.0, 6.0, 7.0, 8.0]
    assert [[w for w, _, _ in b.points] for b in d.branches if not b.stable] == [[9.0]]


@pytest.mark.parametrize("bar, branches", [(2.6, 1), (0.01, 2)],
                         ids=["within their bars", "must-fail twin: bars of 0.01"])
def test_two_seeds_points_within_their_bars_are_one_pair(bar, branches):
    """``stationary.diagram``: the W = 20 seed and the branch followed up from W = 6 reach the
    far stable pair at W = 20 as ΔX = 45.298 and 45.343, each with a resolution bar of ~2.6 R
    (the pair rate there is ~1e-7/τc: the static Ca = 10 diagram's numbers). Within the smaller
    bar they are one pair, and the branch goes on through it: one stable branch, not a
    one-point branch beside the long one. With bars of 0.01 R the two are kept apart."""
    def pt(branch, order, W, x):
        return {"branch": branch, "order": order, "W": W, "delta_x": x, "stable": True,
                "resolution": bar, "pair_rate": -1e-7}

    seed20 = {"W": 20.0, "scan": [], "folds": [], "points": [pt("W20:1", 0, 20.0, 45.2983)]}
    seed6 = {"W": 6.0, "scan": [], "folds": [], "points": [
        pt("W6:1", 0, 18.0, 40.0606), pt("W6:1", 1, 19.0, 42.7434),
        pt("W6:1", 2, 20.0, 45.3429)]}
    d = SD.diagram([seed20, seed6], "vesicle", 10.0)
    assert len(d.branches) == branches
    assert sum(len(b.points) for b in d.branches) == 2 + branches  # 3: the pair kept once
    assert sorted(b.id for b in d.branches) == list(range(branches))
    assert all(b.stable for b in d.branches)
    if branches == 1:
        assert [w for w, _, _ in d.branches[0].points] == [18.0, 19.0, 20.0]
        assert d.branches[0].points[-1][1] == 45.2983  # the point found first stays


@pytest.mark.parametrize("second_fold_W, folds", [(10.35502, 1), (10.358, 2)],
                         ids=["same fold", "must-fail twin: 3e-3 apart"])
def test_a_fold_reached_from_two_seeds_is_kept_once(second_fold_W, folds):
    """``stationary.diagram``: the seeds at W = 10.5 and 11 both follow the drops' branch
    through its fold (10.355 at N = 32, Ca = 0.3: the sweep test's numbers). The seed at 11
    meets the points of the seed at 10.5 again; its fold, within 1e-3 in W and between the same
    two segments, is the same fold and kept once. 3e-3 apart, the two are kept."""
    def pt(branch, order, W, x, stable):
        return {"branch": branch, "order": order, "W": W, "delta_x": x, "stable": stable,
                "resolution": 1e-6, "pair_rate": -0.1 if stable else 0.1}

    def fold(branch, after, W):
        return {"branch": branch, "after": after, "W": W, "W_error": 4e-5, "delta_x": 3.83,
                "delta_x_error": 1e-3, "maximum": False}

    a = {"W": 10.5, "scan": [], "points": [pt("a:0", 0, 10.5, 3.356, True),
                                           pt("a:0", 1, 10.5, 4.552, False)],
         "folds": [fold("a:0", 0, 10.35499)]}
    b = {"W": 11.0, "scan": [], "points": [pt("b:0", 0, 11.0, 3.048, True),
                                           pt("b:0", 1, 10.5, 3.356, True),
                                           pt("b:0", 2, 10.5, 4.552, False),
                                           pt("b:0", 3, 11.0, 5.793, False)],
         "folds": [fold("b:0", 1, second_fold_W)]}
    d = SD.diagram([a, b], "drop", 0.3)
    # one branch of each stability, each point once: the seed at 11's first point joins the
    # segment of the points it then meets (it stayed a branch apart before 2026-12-24)
    assert sorted((b.stable, [w for w, _, _ in b.points]) for b in d.branches) == [
        (False, [10.5, 11.0]), (True, [10.5, 11.0])]
    assert [b.id for b in d.branches] == [0, 1]
    assert sorted(e["branch"] for e in d.eigenvalues) == [0, 0, 1, 1]
    assert len(d.folds) == folds
    f = d.folds[0]
    assert f.W == 10.35499 and d.branches[f.stable_branch].stable and f.side == "above"
    assert not d.branches[f.unstable_branch].stable
