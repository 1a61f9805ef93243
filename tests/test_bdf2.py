"""The semi-implicit BDF2 scheme (``Scene(scheme="bdf2")``, ``solver.stepper.Multistep``): its
coefficients, its order, and its memory of past states (rigid shifts followed, anything else a
restart, a drop's relabelled nodes relabelled in the memory too)."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver import stepper
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation


@pytest.mark.parametrize("omega", [0.3, 1.0, 1.7, 2.0])
def test_the_variable_step_coefficients_are_exact_for_quadratics_and_not_cubics(omega):
    h1 = 0.37
    dt = omega * h1
    a, b1, b2 = stepper.bdf2_coefficients(dt, h1)
    t_new, t_now, t_prev = 1.0, 1.0 - dt, 1.0 - dt - h1
    for x, dx in ((lambda t: 1.0 + 0 * t, lambda t: 0 * t), (lambda t: t, lambda t: 1.0 + 0 * t),
                  (lambda t: t * t, lambda t: 2 * t)):
        got = b1 * x(t_now) + b2 * x(t_prev) + dt / a * dx(t_new)
        assert got == pytest.approx(x(t_new), abs=1e-13)
    # the must-fail twin: a cubic is not reproduced, and the miss is the error Milne's device uses
    miss = b1 * t_now**3 + b2 * t_prev**3 + dt / a * 3 * t_new**2 - t_new**3
    assert abs(miss) > 1e-3 * dt**3


def test_milne_factor_is_two_elevenths_for_equal_steps():
    assert stepper.milne_factor(0.1, 0.1, 0.1) == pytest.approx(2.0 / 11.0, rel=1e-12)
    assert stepper.bdf2_coefficients(0.1, 0.1) == pytest.approx((1.5, 4.0 / 3.0, -1.0 / 3.0))


PAIR = dict(kind="vesicle", W=6.0, Ca=10.0, dx0=4.5, N=32)


def _nodes_after(T, dt, **scene):
    sim = Simulation(Scene(**{**PAIR, **scene}, dt=dt))
    assert sim.advance(T), sim.stopped
    return np.concatenate([c.nodes for c in sim.state.curves])


def _orders(**scene):
    T = 0.12
    ref = _nodes_after(T, 0.00125, **scene)
    errs = [float(np.abs(_nodes_after(T, dt, **scene) - ref).max()) for dt in (0.02, 0.01, 0.005)]
    return [np.log2(errs[k] / errs[k + 1]) for k in range(2)], errs


def test_bdf2_converges_at_second_order_in_dt():
    orders, errs = _orders(scheme="bdf2")
    assert all(1.7 < p < 2.6 for p in orders), (orders, errs)


def test_a_first_order_variant_is_caught(monkeypatch):
    """Must-fail twin of the order test: backward Euler's coefficients give order one."""
    monkeypatch.setattr(stepper, "bdf2_coefficients", lambda dt, h: (1.0, 1.0, 0.0))
    orders, errs = _orders(scheme="bdf2")
    assert all(p < 1.4 for p in orders), (orders, errs)


def _run_shifted(steps, shift, follow=True, monkeypatch=None):
    """The W = 6 pair, translated along the channel by ``shift`` after every step (what a held
    pair's correction does, here the same for both particles: the physics cannot see it)."""
    if not follow:
        # forget the shifts but keep the memory: the history no longer matches the state
        def blind(self, state):
            self.last = state
            return len(self.past) > 0
        monkeypatch.setattr(stepper.Multistep, "_follow", blind)
    sim = Simulation(Scene(**PAIR, scheme="bdf2", tol=1e-5))
    for _ in range(steps):
        if not sim.step():
            assert not follow, sim.stopped
            break
        sim.state.curves = [c.translated((shift, 0.0)) for c in sim.state.curves]
    return sim


def test_the_memory_follows_a_rigid_shift_of_the_state(monkeypatch):
    a = _run_shifted(12, 0.0)
    b = _run_shifted(12, 0.37)
    assert a.state.t == pytest.approx(b.state.t, rel=1e-9)
    assert b.delta_x() == pytest.approx(a.delta_x(), abs=1e-10)
    for ca, cb in zip(a.state.curves, b.state.curves, strict=True):
        assert np.abs((ca.nodes - ca.centroid) - (cb.nodes - cb.centroid)).max() < 1e-10
    # must-fail twin: a memory that does not follow the shift steps wrongly, or stops
    c = _run_shifted(12, 0.37, follow=False, monkeypatch=monkeypatch)
    assert (c.stopped is not None or abs(c.delta_x() - a.delta_x()) > 1e-6
            or abs(c.state.t - a.state.t) > 1e-6)


def test_a_state_changed_otherwise_restarts_the_memory(monkeypatch):
    sim = Simulation(Scene(**PAIR, scheme="bdf2", tol=1e-5))
    for _ in range(4):
        assert sim.step()
    assert len(sim.multistep.past) == 2
    calls = []
    real = stepper.doubled_step

    def spy(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(stepper, "doubled_step", spy)
    assert sim.step()
    assert calls == []  # a BDF2 step
    # a non-rigid change (a restored checkpoint, a warm start): the memory no longer applies
    sim.state.curves = [c.translated((0.01 * k, 0.0)) for k, c in enumerate(sim.state.curves)]
    sim.state.curves[0] = type(sim.state.curves[0])(sim.state.curves[0].nodes * [1.0, 1.001])
    assert sim.step()
    assert calls  # a step-doubling step (and any rejected attempts)
    assert len(sim.multistep.past) == 1


def _drop_dx(tol, scheme="bdf2", T=1.5):
    sim = Simulation(Scene(kind="drop", W=6.0, Ca=0.3, dx0=4.0, N=48, scheme=scheme, tol=tol))
    assert sim.advance(T), sim.stopped
    return sim.delta_x()


def test_a_drop_pairs_memory_is_relabelled_with_its_nodes(monkeypatch):
    """Drops redistribute their nodes after every step; the memory is resampled at the same
    parameters, so that BDF2 sees material points. Reference: step doubling at tol 1e-5 (its
    own error ~2e-6 here against tol 1e-6 runs of both schemes). Measured: 2.1e-5 at tol 1e-4,
    2.7e-4 without the relabelling."""
    ref = _drop_dx(1e-5, scheme="implicit")
    err = abs(_drop_dx(1e-4) - ref)
    real = stepper.Multistep._remember
    monkeypatch.setattr(stepper.Multistep, "_remember",
                        lambda self, state, new, thetas=None: real(self, state, new))
    blind = abs(_drop_dx(1e-4) - ref)
    assert err < 5e-5
    assert blind > 5 * err  # the must-fail twin
