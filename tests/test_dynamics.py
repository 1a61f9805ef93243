"""The semi-implicit stepper: relaxation in quiescent fluid, conservation, energy decay, motion in
Poiseuille flow, translation invariance, convergence in Δt."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver.curve import Curve, fourier_eval
from pairflow.solver.particles import make_kind
from pairflow.solver.potentials import GreensFunction
from pairflow.solver.stepper import State, adaptive_step, euler_step


def state_of(curves, kind):
    m = curves[0].N if kind.name == "vesicle" else 0
    return State(curves, [np.zeros(m) for _ in curves], [c.speed.copy() for c in curves])


def run(state, kind, W, Ca, t_end, tol=1e-4, dt=1e-3, max_steps=2000, energies=None):
    kern = GreensFunction(W)
    n = 0
    while state.t < t_end and n < max_steps:
        dt = min(dt, t_end - state.t)
        new, stats, dt_next = adaptive_step(state, kind, kern, Ca, W, dt, tol)
        if new is not None:
            state = new
            n += 1
            if energies is not None:
                energies.append(kind.energy(state.curves[0]))
        dt = dt_next
    assert state.t >= t_end - 1e-12, f"only reached t = {state.t} in {n} steps"
    return state


def test_drop_relaxes_to_a_circle_keeping_its_area():
    kind = make_kind("drop")
    c = Curve.ellipse(1.6, 0.625, 48).redistribute()
    energies = []
    st = run(state_of([c], kind), kind, None, 0.0, 12.0, energies=energies)
    d = st.curves[0]
    assert d.reduced_area > 1 - 1e-5
    assert abs(d.area - c.area) / c.area < 1e-4
    assert np.all(np.diff(energies) < 1e-12)  # the perimeter (its energy) only decreases
    # and the nodes stayed equally spaced (the tangential correction)
    gaps = np.linalg.norm(np.diff(np.r_[d.nodes, d.nodes[:1]], axis=0), axis=1)
    assert gaps.max() / gaps.min() < 1.001


@pytest.mark.parametrize("W", [None, 3.0])
def test_vesicle_relaxes_conserving_area_and_perimeter(W):
    kind = make_kind("vesicle")
    # N = 48: the relaxation's area loss (1.9e-6) and energy drop (to 0.72 E0) are those of
    # N = 64 at a third of the cost
    c = Curve.ellipse_with_reduced_area(0.65, 48).redistribute()
    energies = []
    st = run(state_of([c], kind), kind, W, 0.0, 2.0, energies=energies)
    v = st.curves[0]
    assert abs(v.area - c.area) / c.area < 1e-4
    assert abs(v.perimeter - c.perimeter) / c.perimeter < 1e-6
    # dissipated step by step, to the step's local error (tol 1e-4 R): at equilibrium the last
    # steps see round-off-sized changes of either sign, up to ~1e-8 E0
    assert np.all(np.diff(energies) <= 1e-7 * energies[0])
    assert energies[-1] < 0.8 * energies[0]  # it did relax (bending energy of the ellipse drops)
    assert abs(v.reduced_area - 0.65) < 1e-4


def test_centred_particle_in_poiseuille_flow_moves_slower_than_umax_and_stays_centred():
    W, Ca = 4.0, 2.0
    kind = make_kind("vesicle")
    c = Curve.ellipse_with_reduced_area(0.65, 64).redistribute()
    st = run(state_of([c], kind), kind, W, Ca, 0.5)
    v = st.curves[0]
    speed = (v.centroid[0] - c.centroid[0]) / st.t
    umax = Ca * W * W / 4
    assert 0.3 * umax < speed < umax
    assert abs(v.centroid[1]) < 1e-8
    # mirror symmetry about x2 = 0 kept to round-off level
    mirrored = v.nodes * [1, -1]
    d = np.min(np.linalg.norm(mirrored[:, None] - v.nodes[None], axis=-1), axis=1)
    assert d.max() < 1e-8


def test_translation_invariance_along_the_channel():
    W, Ca = 3.0, 1.0
    kind = make_kind("vesicle")
    a = Curve.ellipse_with_reduced_area(0.65, 48, center=(0.0, 0.1)).redistribute()
    b = Curve.ellipse_with_reduced_area(0.65, 48, center=(-4.0, -0.05)).redistribute()
    shift = 123.456
    s0 = run(state_of([a, b], kind), kind, W, Ca, 0.1, dt=0.01, tol=np.inf)
    s1 = run(state_of([a.translated((shift, 0)), b.translated((shift, 0))], kind), kind, W, Ca,
             0.1, dt=0.01, tol=np.inf)
    for c0, c1 in zip(s0.curves, s1.curves, strict=True):
        assert np.abs(c1.nodes - c0.nodes - [shift, 0]).max() < 1e-9


def _shape_distance(c: Curve, ref: Curve) -> float:
    """Largest distance from c's nodes to the curve ref (its trigonometric interpolant): a measure
    of shape that ignores where along the contour the nodes sit (drops redistribute them).

    The nearest vertex of ref's 64× upsampled polygon, then the nearest of 64 interpolant points
    on either side of it: the distance to a polygon's vertices alone has a floor of ~ half its
    spacing (3e-4 R for nodes that fall between them, as at N = 96 against N = 128)."""
    M = 64 * ref.N
    fine = ref.resample(M).nodes
    k = np.sqrt(((c.nodes[:, None] - fine[None]) ** 2).sum(-1)).argmin(1)
    h = 2.0 * np.pi / M
    theta = h * (k[:, None] + np.linspace(-1.0, 1.0, 129)[None, :])
    local = fourier_eval(ref.nodes, theta)
    return float(np.sqrt(((local - c.nodes[:, None]) ** 2).sum(-1)).min(1).max())


def test_first_order_step_and_its_richardson_combination_converge_in_dt():
    """Euler steps converge at order 1 and the accepted (extrapolated) steps at order 2."""
    kind = make_kind("drop")
    kern = GreensFunction(4.0)
    # N = 64: at N = 32 the per-step redistribution's resolution error (~1e-6 per step, independent
    # of dt) already caps the extrapolated order near 1.3
    c = Curve.ellipse(1.4, 1 / 1.4, 64).redistribute()
    T = 0.4

    def euler(n):
        st = state_of([c], kind)
        for _ in range(n):
            st = euler_step(st, kind, kern, 1.0, 4.0, T / n)
        return st.curves[0]

    def extrapolated(n):
        st = state_of([c], kind)
        for _ in range(n):
            st, _, _ = adaptive_step(st, kind, kern, 1.0, 4.0, T / n, np.inf)
        return st.curves[0]

    ref = extrapolated(64)
    e1 = [_shape_distance(euler(n), ref) for n in (4, 8, 16)]
    e2 = [_shape_distance(extrapolated(n), ref) for n in (4, 8, 16)]
    o1 = np.log2(e1[1] / e1[2])
    o2 = np.log2(e2[1] / e2[2])
    assert 0.8 < o1 < 1.3, e1
    assert o2 > 1.7, e2


def test_implicit_and_explicit_coupling_agree_as_dt_shrinks(monkeypatch):
    """Two close vesicles: the coupled implicit system and the explicit coupling are the same
    first-order scheme up to O(Δt²) per step."""
    import pairflow.solver.stepper as st_mod
    kind = make_kind("vesicle")
    a = Curve.ellipse_with_reduced_area(0.65, 32, center=(2.1, 0.05)).redistribute()
    b = Curve.ellipse_with_reduced_area(0.65, 32, center=(-2.1, -0.05)).redistribute()
    kern = GreensFunction(3.0)
    # the explicit coupling needs the tensions at tⁿ: take them from one coupled step
    st0 = euler_step(state_of([a, b], kind), kind, kern, 1.0, 3.0, 1e-3)
    diffs = []
    for dt in (4e-3, 1e-3):
        st = st0
        coupled = euler_step(st, kind, kern, 1.0, 3.0, dt)
        monkeypatch.setattr(st_mod, "IMPLICIT_COUPLING_MAX", 1)
        explicit = euler_step(st, kind, kern, 1.0, 3.0, dt)
        monkeypatch.setattr(st_mod, "IMPLICIT_COUPLING_MAX", 4)
        diffs.append(max(np.abs(c.nodes - e.nodes).max()
                         for c, e in zip(coupled.curves, explicit.curves, strict=True)))
    assert diffs[1] < diffs[0] / 8  # ∝ Δt²
    assert diffs[0] > 0  # the two paths really differ


def test_a_short_run_converges_spectrally_in_N():
    """One vesicle in W = 3 Poiseuille flow for 0.3 τc at a fixed dt: the contour's distance to
    the N = 128 run falls geometrically in N (spectral): every 16 more nodes divide it by more than
    3 (measured 14, 14: 1.3e-4, 9.5e-6, 6.9e-7 at N = 32, 48, 64), so its apparent algebraic
    order grows with N (measured 6.5 → 9.1), which no fixed-order discretisation does."""
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    def contour(N):
        sim = Simulation(Scene(n_particles=1, W=3.0, Ca=5.0, N=N, dt=0.01, t_end=0.3))
        assert sim.advance(0.3)
        return Curve(sim.state_lab()[0])

    ref = contour(128)
    errors = [_shape_distance(contour(N), ref) for N in (32, 48, 64)]
    assert errors[0] / errors[1] > 3 and errors[1] / errors[2] > 3, errors
    orders = [np.log(errors[0] / errors[1]) / np.log(48 / 32),
              np.log(errors[1] / errors[2]) / np.log(64 / 48)]
    assert orders[1] > orders[0] > 3, orders


def test_a_long_train_skips_far_particles_without_changing_the_velocities(monkeypatch):
    """Six drops 4 R apart at W = 2.5: the explicit coupling skips the pairs beyond the kernel's
    decay cut-off (7.05 W = 17.6 R, so each drop sees 4 neighbours or fewer, not 5), and the
    velocities equal those summed over every particle to 1e-10 (the cut-off's own tolerance)."""
    from pairflow.solver.stepper import explicit_velocities

    kind = make_kind("drop")
    kern = GreensFunction(2.5)
    curves = [Curve.circle(0.9, 32).translated((4.0 * k, 0.0)) for k in range(6)]
    st = state_of(curves, kind)
    calls = []
    real = GreensFunction.separated

    def counting(self, a, b):
        out = real(self, a, b)
        calls.append(out)
        return out

    monkeypatch.setattr(GreensFunction, "separated", counting)
    skipped = explicit_velocities(st, kind, kern, 1.0, 2.5, implicit_coupling=False)
    assert sum(calls) > 0  # some pairs really are beyond the cut-off
    monkeypatch.setattr(GreensFunction, "separated", lambda self, a, b: False)
    full = explicit_velocities(st, kind, kern, 1.0, 2.5, implicit_coupling=False)
    for a, b in zip(skipped, full, strict=True):
        assert np.abs(a - b).max() < 1e-10


def _settled_pair(N=48):
    """A W = 6, Ca = 10 pair relaxed adaptively for 10 τc (with the tension coupling)."""
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    sim = Simulation(Scene(kind="vesicle", W=6.0, Ca=10.0, dx0=4.5, N=N))
    assert sim.advance(10.0)
    return sim


def _fixed_steps(sim, dt, steps):
    """``steps`` steps of ``dt`` from ``sim``'s state: the first and the last step-doubling error
    estimates (R)."""
    st = sim.state
    errors = []
    for _ in range(steps):
        try:
            new, stats, _ = adaptive_step(st, sim.kind, sim.greens, 10.0, 6.0, dt, np.inf,
                                          mirror=True)
        except ValueError:  # a contour the step turned inside out
            return errors[0], np.inf
        errors.append(stats.error)
        st = new
    return errors[0], errors[-1]


def test_tension_coupling_makes_large_steps_stable(monkeypatch):
    """Under the tension of Ca = 10 flow (σ ~ 40 κ/R²), the step with the tension's pull on the
    shape frozen diverged above Δt ≈ 0.06 τc whatever the tolerance; linearised implicitly
    (``Vesicle.stiff_operator``) 40 steps of Δt = 0.25 τc keep an error estimate of ~4e-5 R.
    Both variants step from the same settled state."""
    sim = _settled_pair()
    first, last = _fixed_steps(sim, 0.25, 40)
    assert last < 1e-4 and last <= first

    from pairflow.solver import particles

    monkeypatch.setattr(particles, "TENSION_COUPLING", False)
    first, last = _fixed_steps(sim, 0.25, 40)
    assert last > 100 * first  # growing without bound


def test_tol_controls_a_slow_drops_velocity_error():
    """At Ca = 1e-3 the step's error estimate is relative (stepper.step_error): the steady
    velocity's error is ≤ 1e-5 at the default tol and falls in proportion to tol (Δt ∝ √tol, the
    Richardson step's error ∝ Δt²). Measured at W = 3: −4.0e-6, −2.0e-6, −9.8e-7 for tol = 1e-4,
    5e-5, 2.5e-5; with the absolute estimate every step was dt_max and the error 1.3e-3."""
    import copy

    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    base = dict(kind="drop", shape="circle", n_particles=1, W=3.0, Ca=1e-3, N=32)
    settle = Simulation(Scene(**base, dt=0.1))
    assert settle.advance(20.0)

    def velocity(**kw) -> float:
        sim = Simulation(Scene(**base, **kw))
        sim.state = copy.deepcopy(settle.state)
        sim.state.t = 0.0
        x0 = sim.state.offset + sim.state.curves[0].centroid[0]
        assert sim.advance(5.0)
        return (sim.state.offset + sim.state.curves[0].centroid[0] - x0) / 5.0

    u02, u01 = velocity(dt=0.02), velocity(dt=0.01)
    exact = (4.0 * u01 - u02) / 3.0  # fixed steps, second order: Richardson in Δt
    err = {tol: abs(velocity(tol=tol) / exact - 1.0) for tol in (1e-4, 2.5e-5)}
    assert err[1e-4] <= 1e-5
    assert 2.5 < err[1e-4] / err[2.5e-5] < 6.0


@pytest.mark.parametrize("projection", [True, False], ids=["projected", "must-fail twin: off"])
def test_a_drop_pair_keeps_its_area(monkeypatch, projection):
    """particles.DROP_AREA_PROJECTION: the paper's drop pair (W = 6, Ca = 0.3) keeps each drop's
    area to round-off; without the projection the step's drift (quadrature and O(Δt²)) shows:
    6.5e-5 over the first 0.5 τc at N = 48, while the initial ellipses relax (measured)."""
    from pairflow.solver import particles
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    monkeypatch.setattr(particles, "DROP_AREA_PROJECTION", projection)
    sim = Simulation(Scene(kind="drop", W=6.0, Ca=0.3, dx0=4.0, N=48))
    a0 = [c.area for c in sim.state.curves]
    assert sim.advance(0.5)
    drift = max(abs(c.area / a - 1.0) for c, a in zip(sim.state.curves, a0, strict=True))
    if projection:
        assert drift < 1e-13
    else:
        assert drift > 1e-6


@pytest.mark.parametrize("mirror", [False, True])
def test_solves_sharing_one_freeze_equal_fresh_ones(mirror):
    """``solve_step`` keeps its Δt-independent matrices on the Frozen (``Frozen.systems``): a
    second solve at another Δt from the cached system equals one from a fresh freeze, bit for
    bit; a system cached from another state must not be taken for it (the twin differs)."""
    from pairflow.solver.stepper import freeze, solve_step

    kind = make_kind("vesicle")
    greens = GreensFunction(6.0)
    a = Curve.ellipse_with_reduced_area(0.65, 32).translated((-2.0, 0.0))
    b = Curve.ellipse_with_reduced_area(0.65, 32).translated((2.0, 0.0))
    st = state_of([a, b], kind)
    fz = freeze(st, kind, greens, 10.0, 6.0, mirror)
    solve_step(st, fz, 0.1)
    assert fz.systems  # the first solve filled the cache
    cached = solve_step(st, fz, 0.03)
    fresh = solve_step(st, freeze(st, kind, greens, 10.0, 6.0, mirror), 0.03)
    for c1, c2 in zip(cached.curves, fresh.curves, strict=True):
        assert np.array_equal(c1.nodes, c2.nodes)
    other = state_of([a.translated((-0.5, 0.0)), b], kind)
    stale = freeze(other, kind, greens, 10.0, 6.0, mirror)
    stale.systems = fz.systems  # the twin: another state's operators
    wrong = solve_step(other, stale, 0.03)
    right = solve_step(other, freeze(other, kind, greens, 10.0, 6.0, mirror), 0.03)
    assert max(np.abs(w.nodes - r.nodes).max()
               for w, r in zip(wrong.curves, right.curves, strict=True)) > 1e-6
