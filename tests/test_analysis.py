"""solver.analysis: ΔU at a held ΔX against a free transient, and the zero refiner."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pairflow.solver.analysis import hold_pair, refine_zero, stationary_points
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation


@pytest.mark.parametrize("W, dx0, tol, rel", [(2.0, 4.6, 3e-5, 0.05), (13.0, 10.0, 1e-4, 0.01)],
                         ids=["strong confinement W=2", "weak confinement W=13"])
def test_held_pair_drift_matches_the_free_transient(W, dx0, tol, rel):
    """Ca = 10 vesicles (N = 48). W = 2: the free pair repels at ΔU ~ 5e-4 R/τc near ΔX = 4.7;
    W = 13: at ~5e-3 R/τc near ΔX = 10.2 (between the unstable zero at 8 and the long branch at
    23). Holding ΔX where the free run is at t = 14 gives the free run's ΔU there within 5 % and
    1 % (measured: 0.1 % at W = 13; the free ΔU is the slope of a quadratic fit over the last
    4 τc; held and free differ only by the shapes' lag behind the drift). W = 2 at tol 3e-5:
    −1.5 % (−0.8 % at tol 1e-5, at 1.5× the cost)."""
    scene = Scene(kind="vesicle", W=W, Ca=10.0, N=48, dx0=dx0, tol=tol)
    sim = Simulation(scene)
    ts, xs = [], []
    for t in np.arange(10.0, 14.01, 0.5):
        assert sim.advance(t)
        ts.append(t)
        xs.append(sim.delta_x())
    p = np.polyfit(ts, xs, 2)
    x_free, u_free = np.polyval(p, 14.0), np.polyval(np.polyder(p), 14.0)
    assert u_free > 1e-4  # a measurable drift, not noise
    held = hold_pair(scene, x_free, t_min=6.0, t_max=40.0)
    assert held.settled
    assert held.delta_u == pytest.approx(u_free, rel=rel)
    assert abs(held.simulation.delta_x() - x_free) < 1e-12  # ΔX really held


def test_held_pair_needs_two_particles():
    with pytest.raises(ValueError, match="n_particles=3"):
        hold_pair(Scene(n_particles=3, dx0=4.0), 4.0)


@pytest.mark.parametrize("sign, stable", [(1.0, True), (-1.0, False)])
def test_refine_zero_finds_and_classifies_a_known_root(sign, stable):
    """A synthetic ΔU with its zero at 5.07 and the W = 2 curve's asymmetry (steep below, flat
    above): located to the tolerance, with an error bar that holds it, in few evaluations."""
    calls = []

    def du(x):
        calls.append(x)
        return sign * (math.exp(-8.0 * (x - 5.07)) - 1.0) * 1e-4 if x < 5.07 else \
            sign * -4e-5 * math.tanh(3.0 * (x - 5.07))

    p = refine_zero(du, 4.5, 6.5, xtol=1e-3)
    assert abs(p.delta_x - 5.07) <= max(p.error, 1e-9) and p.error <= 1e-3
    assert p.stable is stable
    assert len(calls) <= 14


def test_refine_zero_refuses_a_non_bracket():
    with pytest.raises(ValueError, match="do not bracket"):
        refine_zero(lambda x: 1.0 + x * x, 0.0, 1.0)


def test_stationary_points_finds_every_bracketed_zero_alternately_stable():
    """A synthetic ΔU with zeros at 3.4 (stable), 8.0 (unstable) and 23.0 (stable), like the
    paper's W = 13 pair: all three found, ordered, classified, within the tolerance."""
    def du(x):
        return -(x - 3.4) * (x - 8.0) * (x - 23.0) * 1e-5

    points, samples = stationary_points(du, np.arange(2.0, 30.0, 1.5), xtol=1e-3)
    assert [round(p.delta_x, 2) for p in points] == [3.4, 8.0, 23.0]
    assert [p.stable for p in points] == [True, False, True]
    assert all(abs(p.delta_x - z) <= max(p.error, 1e-9)
               for p, z in zip(points, (3.4, 8.0, 23.0), strict=True))
    assert samples == sorted(samples) and len(samples) > 19


def test_stationary_points_misses_what_its_samples_do_not_bracket():
    points, _ = stationary_points(lambda x: (x - 5.0) * (x - 5.2), [4.0, 6.0])
    assert points == []


def _relaxing_drift(seed: int, tau: float, amplitude: float, noise: float, T: float = 20.0):
    """Per-step drifts of a held pair relaxing as ΔU∞ + A e^{−t/τ} (ΔU∞ = −1e-6), with step
    noise."""
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.3, 0.45, size=int(T / 0.3)))
    t = t[t <= T]
    return t, -1e-6 + amplitude * np.exp(-t / tau) + noise * rng.standard_normal(t.size), t[-1]


@pytest.mark.parametrize("tau, amplitude, noise",
                         [(10.0, 2e-5, 0.0), (10.0, 2e-5, 5e-7), (2.0, 2e-5, 2e-6),
                          (1.0, 0.0, 4e-6)],
                         ids=["slow", "slow+noise", "fast+noise", "noise alone"])
def test_settling_error_bounds_what_is_still_to_come(tau, amplitude, noise):
    """The settling error brackets the fully relaxed drift for a relaxation on τ = t/2 and for
    noisy ones (issue 12: |m3 − m2| alone was a lower bound: its twin below)."""
    from pairflow.solver.analysis import _settling

    for seed in range(20):
        t, drift, now = _relaxing_drift(seed, tau, amplitude, noise)
        value, error = _settling(t, drift, now)
        assert abs(value - (-1e-6)) <= error, (seed, value, error)


def test_must_fail_twin_the_last_two_quarters_alone_understate_a_slow_relaxation():
    from pairflow.solver.analysis import _windowed_mean

    t, drift, now = _relaxing_drift(0, 10.0, 2e-5, 0.0)
    m3 = _windowed_mean(t, drift, 0.75 * now, now)
    old_error = abs(m3 - _windowed_mean(t, drift, 0.5 * now, 0.75 * now))
    assert abs(m3 - (-1e-6)) > 1.5 * old_error


def test_the_distance_to_a_stable_zero_is_read_off_an_exponential_approach():
    """ΔX = 5 + 2 e^(−0.01 t): at t = 300 the pair is 2 e^(−3) = 0.0996 from 5, approaching at
    rate −0.01/τc; the estimate gives both (to 1e-3 relative: the fit is exact on this line).
    The twins: a constant drift (no zero near) is never settled, an unstable zero (e^(+0.01 t),
    moving away) is found but not stable, and a noisy ΔU still reads the distance to 1 %."""
    from pairflow.solver.analysis import distance_to_stationary

    t = np.linspace(0.0, 300.0, 3001)
    x = 5.0 + 2.0 * np.exp(-0.01 * t)
    u = -0.02 * np.exp(-0.01 * t)
    a = distance_to_stationary(t, x, u, t_from=5.0)
    assert a.remaining == pytest.approx(-2.0 * math.exp(-3.0), rel=1e-3)
    assert a.rate == pytest.approx(-0.01, rel=1e-3) and a.span >= 10.0
    assert a.settled(0.1) and not a.settled(0.05)
    drift = distance_to_stationary(t, 5.0 + 1e-3 * t, np.full_like(t, 1e-3), t_from=5.0)
    assert not drift.settled(1.0)
    away = distance_to_stationary(t, 5.0 + 1e-3 * np.exp(0.01 * t),
                                  1e-5 * np.exp(0.01 * t), t_from=5.0)
    assert away.rate > 0 and not away.settled(10.0)
    rng = np.random.default_rng(1)
    noisy = distance_to_stationary(t, x, u * (1 + 0.05 * rng.standard_normal(len(t))), 5.0)
    assert noisy.remaining == pytest.approx(-2.0 * math.exp(-3.0), rel=1e-2)
    assert distance_to_stationary(t[:5], x[:5], u[:5], 0.0).span == 0.0  # too short: unknown


def test_a_far_zero_of_the_fitted_line_is_not_credible():
    """The line's zero is trusted only within the ΔX its fitted stretch covered: an approach to
    ΔX* = 20 at rate 1/1000 τc, seen over t ≤ 300 (the last 74 τc cover 0.57 R), puts the zero
    7.4 R away: right here, but an extrapolation that a bending ΔU(ΔX) would make wrong (the
    W = 13 pair from 10 gave 15.8 at t = 100 for a zero at 23.2). At rate 1/100, 0.1 R away,
    it is credible."""
    from pairflow.solver.analysis import distance_to_stationary

    t = np.linspace(0.0, 300.0, 3001)
    x = 10.0 + 10.0 * (1.0 - np.exp(-t / 1000.0))
    far = distance_to_stationary(t, x, 0.01 * np.exp(-t / 1000.0), t_from=5.0)
    assert far.rate < 0 and far.remaining == pytest.approx(20.0 - x[-1], rel=1e-3)
    assert far.travel == pytest.approx(0.567, abs=0.005) and not far.credible
    close = distance_to_stationary(t, 5.0 + 2.0 * np.exp(-0.01 * t),
                                   -0.02 * np.exp(-0.01 * t), t_from=5.0)
    assert close.credible


def _held_state(W=6.0, dx0=4.5, N=32):
    sim = Simulation(Scene(kind="vesicle", W=W, Ca=10.0, N=N, dx0=dx0))
    assert sim.advance(1.0)
    return sim


@pytest.mark.parametrize("hold", [True, False], ids=["held", "must-fail twin: free"])
def test_the_held_step_keeps_the_distance_and_removes_the_free_relative_velocity(hold):
    """``State.hold`` (``stepper.solve_step``): ΔX (of the area centroids, paper Eq. (19)) is
    kept to first order in the step, and the relative velocity the hold removed is that of the
    free step from the same state (to O(Δt)). The twin, the same step unheld, moves the pair by
    that velocity."""
    from pairflow.solver import stepper

    sim = _held_state()
    st = sim.state

    def gap(s):
        return float(s.curves[0].centroid[0] - s.curves[1].centroid[0])

    dt = 1e-3
    fz = stepper.freeze(st, sim.kind, sim.greens, 10.0, 6.0, sim.symmetric)
    free = stepper.solve_step(st, fz, dt)
    u_free = (gap(free) - gap(st)) / dt
    assert abs(u_free) > 1e-2  # the pair at ΔX = 4.5 separates: a drift to remove
    st.hold = hold
    new = stepper.solve_step(st, stepper.freeze(st, sim.kind, sim.greens, 10.0, 6.0,
                                                sim.symmetric), dt)
    moved = gap(new) - gap(st)
    if hold:
        assert abs(moved) < 1e-3 * abs(u_free) * dt  # what is left is second order
        assert new.drift == pytest.approx(u_free, rel=1e-2)
        assert new.hold
    else:
        assert moved == pytest.approx(u_free * dt, rel=1e-12)
        assert new.drift == 0.0


def test_a_held_close_pair_takes_steps_its_free_motion_would_not_allow():
    """The held pair's step follows the held dynamics, not a free step and a shift back: at a
    settled close pair (W = 6, ΔX = 3.6) the step-doubling error of Δt = 0.05 is the shapes'
    (steady, so small), while the free step's carries the shape change of the gap closing at
    ΔU·Δt (measured: 3.3e-4 against tol 1e-4 at N = 64; the scan's close samples took 150–377
    steps of ~0.007 τc, now 29–86). Must-fail twin: the same step unheld."""
    from pairflow.solver import stepper

    scene = Scene(kind="vesicle", W=6.0, Ca=10.0, N=32, dx0=4.5)
    h = hold_pair(scene, 4.5, t_min=5.0, t_max=40.0, tol=1e-8)
    h = hold_pair(scene, 3.6, start=h, t_min=5.0, t_max=40.0, tol=1e-8)
    assert h.settled
    sim = h.simulation
    errs = {}
    for hold in (True, False):
        sim.state.hold = hold
        _, stats, _ = stepper.adaptive_step(sim.state, sim.kind, sim.greens, 10.0, 6.0, 0.05,
                                            math.inf, sim.symmetric)
        errs[hold] = stats.error
    assert errs[True] < 0.2 * errs[False], errs
