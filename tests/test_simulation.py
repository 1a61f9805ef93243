"""Simulation: the moving frame, the history, health stops that keep the last good state,
mirror symmetry."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pairflow.solver import blas
from pairflow.solver import simulation as S
from pairflow.solver.curve import Curve
from pairflow.solver.mirror import asymmetry
from pairflow.solver.scene import Scene


def small_scene(**kw):
    base = dict(kind="drop", W=4.0, Ca=1.0, N=32, dx0=4.5, t_end=0.2, output_dt=0.1)
    base.update(kw)
    return Scene(**base)


def test_moving_frame_keeps_every_digit_far_down_the_channel():
    """10⁴ τc at W = 20, Ca = 10 carries a pair 10⁷ R downstream: in the moving frame the
    dynamics is the same bit for bit, and the lab positions carry the offset."""
    a = S.Simulation(small_scene())
    b = S.Simulation(small_scene())
    b.state.offset += 1.0e7
    for _ in range(5):
        a.step()
        b.step()
    for ca, cb in zip(a.state.curves, b.state.curves, strict=True):
        assert np.array_equal(ca.nodes, cb.nodes)
    assert a.delta_x() == b.delta_x()
    lab_a, lab_b = a.state_lab(), b.state_lab()
    assert np.allclose(lab_b[0] - lab_a[0], [1.0e7, 0.0], rtol=0, atol=1e-6)
    # the frame follows the particles: internal coordinates stay O(1)
    assert max(abs(c.centroid[0]) for c in b.state.curves) < 10.0


def test_history_and_snapshots():
    sim = S.Simulation(small_scene())
    snaps = list(sim.snapshots(0.1, 0.2))
    assert [round(s.t, 12) for s in snaps] == [0.0, 0.1, 0.2]
    h = sim.history.as_arrays()
    assert np.all(np.diff(h["t"]) > 0) and h["t"][-1] == pytest.approx(0.2)
    assert h["centroids"].shape == (len(h["t"]), 2, 2)
    assert np.all(h["area_err"] < 1e-3)
    # ΔX is the leading particle's x1 minus the follower's
    assert h["delta_x"][0] == pytest.approx(4.5, abs=1e-9)
    # ΔU is the rate of change of ΔX
    du = np.diff(h["delta_x"]) / np.diff(h["t"])
    assert np.allclose(du, h["delta_u"][1:], rtol=1e-9, atol=1e-12)


def test_history_is_bounded():
    hist = S.History(cap=100)
    for i in range(1000):
        hist.append((float(i),) + (0.0,) * 8, np.zeros((1, 2)))
    assert len(hist) <= 100
    t = hist.column("t")
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)


def _poisoned(transform):
    """An adaptive_step that returns a state altered by ``transform`` (curves → curves)."""
    real = S.stepper.adaptive_step

    def fake(state, *args, **kwargs):
        new, stats, dt_next = real(state, *args, **kwargs)
        if new is not None:
            new.curves = transform(new.curves)
        return new, stats, dt_next
    return fake


def _nan_node(cs):
    """A contour with one NaN node (built without Curve's own check, as a failed solve would)."""
    x = cs[0].nodes.copy()
    x[3] = np.nan
    bad = Curve.__new__(Curve)
    bad.__dict__.update(nodes=x, N=len(x))
    return [bad] + cs[1:]


@pytest.mark.parametrize("transform, reason", [
    (_nan_node, "non-finite positions"),
    (lambda cs: [cs[0].translated((0.0, 2.0 - cs[0].nodes[:, 1].max() - 1e-3))] + cs[1:],
     "particle touching a wall"),
    (lambda cs: [cs[0], cs[0].translated((0.05, 0.0))], "particles overlapping"),
    (lambda cs: [Curve(cs[0].nodes * 1.1)] + cs[1:], "area error"),
], ids=["nan", "wall", "overlap", "area"])
def test_a_bad_step_stops_with_a_reason_and_keeps_the_last_good_state(monkeypatch, transform,
                                                                      reason):
    sim = S.Simulation(small_scene())
    sim.step()
    good = [c.nodes.copy() for c in sim.state.curves]
    n = len(sim.history)
    monkeypatch.setattr(S.stepper, "adaptive_step", _poisoned(transform))
    assert sim.step() is False
    assert sim.stopped is not None and sim.stopped.reason == reason
    assert "Recover" in str(sim.stopped)
    assert all(np.array_equal(g, c.nodes) for g, c in zip(good, sim.state.curves, strict=True))
    assert len(sim.history) == n
    assert sim.step() is False  # stays stopped


@pytest.mark.parametrize("kind", ["vesicle", "drop"])
def test_the_mirror_reduced_step_equals_the_full_step(kind):
    """On a mirror-symmetric pair the half-size system of solver.mirror gives the full system's
    positions and tensions to round-off, with the kernel's reciprocal table path (the low-rank
    blocks interpolate over the half's box in one and the whole curve's in the other: ~1e-12
    apart, test_mirror.py)."""
    sim = S.Simulation(small_scene(kind=kind, N=32, symmetric=True, Ca=5.0))
    sim.greens = dataclasses.replace(sim.greens, lowrank_tol=0.0)
    assert sim.step() and sim.step()
    st, sc = sim.state, sim.scene
    full = S.stepper.solve_step(st, S.stepper.freeze(st, sim.kind, sim.greens, sc.Ca, sc.W), 0.02)
    fz = S.stepper.freeze(st, sim.kind, sim.greens, sc.Ca, sc.W, mirror=True)
    # only the rows the reduced system keeps are built: nodes 0 … N/2, less two y rows on the axis
    assert fz.blocks[0, 0].shape[0] == 2 * (32 // 2 + 1) - 2
    half = S.stepper.solve_step(st, fz, 0.02)
    for a, b in zip(full.curves, half.curves, strict=True):
        assert np.abs(a.nodes - b.nodes).max() < 1e-12
        assert asymmetry(b) == 0.0
    for a, b in zip(full.multipliers, half.multipliers, strict=True):
        assert a.shape == b.shape
        assert np.abs(a - b).max(initial=0.0) <= 1e-9 * max(1.0, np.abs(a).max(initial=0.0))


def test_a_symmetric_scene_whose_nodes_do_not_pair_is_refused_or_runs_free_under_auto():
    shifted = Curve.ellipse(1.3, 0.77, 32)
    shifted = Curve(shifted.resample(64).nodes[1::2])  # half a node off the axis
    contour = [shifted.nodes * math.sqrt(math.pi / shifted.area)]
    with pytest.raises(S.SceneError, match="k ↔ N − k"):
        S.Simulation(small_scene(N=32, symmetric=True, shape="contour", contours=contour))
    sim = S.Simulation(small_scene(N=32, symmetric="auto", shape="contour", contours=contour))
    assert sim.scene.mirror_symmetric() and not sim.symmetric
    assert sim.step()


@pytest.mark.parametrize("symmetric", [False, True])
def test_centred_mirror_symmetric_scene_stays_symmetric(symmetric):
    sim = S.Simulation(small_scene(kind="vesicle", N=32, symmetric=symmetric, Ca=2.0))
    for _ in range(6):
        assert sim.step()
    drift = max(asymmetry(c) for c in sim.state.curves)
    if symmetric:
        assert drift < 1e-15
    else:
        assert drift < 1e-9  # kept by the scheme itself, to round-off


def test_paper_scheme_runs_through_simulation_and_agrees_with_ours():
    """scheme='paper' (explicit Euler, finite differences, trapezoid rule) against the default
    semi-implicit scheme on a short drop run: centroids agree to the baseline's accuracy."""
    ours = S.Simulation(small_scene(t_end=0.05))
    paper = S.Simulation(small_scene(t_end=0.05, scheme="paper"))
    assert paper.dt <= 1e-4
    assert ours.advance(0.05) and paper.advance(0.05)
    assert paper.state.t == pytest.approx(0.05)
    explicit_steps = round(paper.state.t / paper.dt)
    assert explicit_steps > 10 * len(ours.history)  # the explicit scheme's many small steps
    # recorded PAPER_SUBSTEPS at a time (plus the initial row and the landing step)
    assert len(paper.history) <= explicit_steps // S.PAPER_SUBSTEPS + 3
    assert abs(ours.delta_x() - paper.delta_x()) < 1e-3
    for a, b in zip(ours.state_lab(), paper.state_lab(), strict=True):
        ca, cb = Curve(a).centroid, Curve(b).centroid
        assert np.abs(ca - cb).max() < 2e-3


def test_a_step_shortened_to_land_on_a_time_keeps_the_step_size():
    sim = S.Simulation(small_scene())
    for _ in range(3):
        sim.step()
    dt = sim.dt
    t0 = sim.state.t
    assert sim.step(max_dt=0.1 * dt)
    assert sim.state.t == pytest.approx(t0 + 0.1 * dt)
    assert sim.dt >= dt  # the next step is not stuck at the landing step's size
    assert sim.advance(t0 + 0.5)
    assert sim.state.t == pytest.approx(t0 + 0.5, abs=1e-12)


def test_steps_in_any_thread_run_on_one_blas_thread():
    """The per-step BLAS limit must hold in a worker thread after the main thread has stepped
    (threadpoolctl ≥ 3.6 hands OpenBLAS limits to the first thread that set one; the explorer's
    workers silently ran with every BLAS thread, ~30× slower on 2 shared cores)."""
    import threading

    from pairflow.solver import simulation as S

    def threads_inside():
        with blas.one_blas_thread():
            return [c.get_num_threads() for c in blas.blas_controller().lib_controllers
                    if c.user_api == "blas"]

    sim = S.Simulation(Scene(kind="vesicle", W=6.0, Ca=10.0, N=32, dx0=5.0))
    assert sim.step()
    assert set(threads_inside()) <= {1}
    seen = []
    t = threading.Thread(target=lambda: seen.append(threads_inside()))
    t.start()
    t.join()
    assert seen and set(seen[0]) <= {1}
