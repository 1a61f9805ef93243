"""The flow field of a scene on a grid (solver.flowfield): the fast path against a plain NumPy
Stokeslet sum, the modes (induced, total, co-moving), the stream function, the flux and the
grid."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver import flowfield
from pairflow.solver.curve import Curve
from pairflow.solver.flow import poiseuille, poiseuille_stream
from pairflow.solver.scene import Scene


def _pair(W=6.0, kind="vesicle"):
    """Two particles after a few steps (the initial ellipse's tips carry a bending force so
    concentrated that no grid resolves the flow next to them; it relaxes within a few steps)."""
    from pairflow.solver.simulation import Simulation
    sim = Simulation(Scene(W=W, N=48, dx0=4.5, kind=kind, Ca=10.0 if kind == "vesicle" else 0.3))
    for _ in range(20):
        sim.step()
    st = sim.state
    forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers, strict=True)]
    return st.curves, forces, sim.greens


def _stokeslet_sum(targets, curves, forces):
    """(1/4π) Σ_j G0(x, y_j)·f_j ds_j, G0 = −I ln r + r r/r², by the trapezoid rule in plain
    NumPy: the single-layer potential at targets far from every curve."""
    y = np.concatenate([c.nodes for c in curves])
    w = np.concatenate([f * c.ds[:, None] for c, f in zip(curves, forces, strict=True)])
    r = targets[:, None, :] - y[None, :, :]
    r2 = np.sum(r * r, axis=-1)
    u = -0.5 * np.log(r2)[..., None] * w[None] + r * (np.sum(r * w[None], -1) / r2)[..., None]
    return u.sum(axis=1) / (4.0 * np.pi)


def test_flow_field_matches_a_plain_numpy_stokeslet_sum_away_from_the_particles():
    # unbounded flow: away from the membranes the fast path (Numba sums, grid assembly, row
    # order) must give the trapezoid rule of the free-space Stokeslet, term by term
    curves, forces, greens = _pair(W=None)
    f = flowfield.flow_field(curves, forces, greens, 10.0, "induced", (-8.0, 8.0), (33, 17))
    X1, X2 = np.meshgrid(f.x1, f.x2)
    pts = np.column_stack((X1.ravel(), X2.ravel()))
    nodes = np.concatenate([c.nodes for c in curves])
    gap = np.min(np.linalg.norm(pts[:, None] - nodes[None], axis=-1), axis=1)
    far = gap > 1.5  # several node spacings: beyond the near correction's reach
    assert far.sum() > 100
    want = _stokeslet_sum(pts[far], curves, forces)
    got = f.u.reshape(-1, 2)[far]
    assert np.max(np.abs(got - want)) < 1e-10 * np.max(np.abs(want))
    assert np.allclose(f.speed.ravel()[far], np.hypot(want[:, 0], want[:, 1]))


def test_total_and_co_moving_fields_add_the_imposed_flow_and_the_frame_speed():
    curves, forces, greens = _pair(W=6.0)
    args = (curves, forces, greens, 10.0)
    window, shape, U = (-6.0, 6.0), (25, 21), 0.7
    induced, total, moving = (flowfield.flow_field(*args, mode, window, shape, U_pair=U)
                              for mode in ("induced", "total", "co-moving"))
    grid = np.stack(np.meshgrid(induced.x1, induced.x2), axis=-1)
    assert np.allclose(total.u - induced.u, poiseuille(grid, 6.0, 10.0))
    assert np.allclose(total.psi - induced.psi, poiseuille_stream(grid, 6.0, 10.0))
    assert np.allclose(moving.u[..., 0], total.u[..., 0] - U)
    assert np.allclose(moving.psi, total.psi - U * grid[..., 1])
    assert np.all(induced.u[[0, -1]] == 0.0)  # no slip on both walls
    with pytest.raises(ValueError, match="expected one of"):
        flowfield.flow_field(*args, "lab", window, shape)


@pytest.mark.parametrize("W", [6.0, None])
def test_psi_is_a_stream_function_of_the_velocity(W):
    # u2 = −∂ψ/∂x1 is not used to build ψ between walls: checking it tests the whole construction
    curves, forces, greens = _pair(W=W)
    f = flowfield.flow_field(curves, forces, greens, 10.0, "induced", (-8.0, 8.0), (321, 161))
    j = np.argmin(np.abs(f.x2 - 1.6))  # a row above the particles
    dpsi = np.gradient(f.psi[j], f.x1)
    from pairflow.solver.potentials import induced_velocity
    u = induced_velocity(np.column_stack((f.x1, np.full_like(f.x1, f.x2[j]))), curves, forces,
                         greens)
    err = np.max(np.abs(dpsi + u[:, 1])[5:-5]) / np.max(np.abs(u[:, 1]))
    assert err < 2e-2


@pytest.mark.parametrize("kind", ["vesicle", "drop"])
def test_induced_flow_of_force_free_particles_carries_no_net_flux(kind):
    curves, forces, greens = _pair(kind=kind)
    f = flowfield.flow_field(curves, forces, greens, 10.0, "induced", (-9.0, 9.0),
                             (240, 101))  # the explorer's fine grid (streamlines.FINE)
    assert f.wall_flux < 1e-2


def test_drop_field_recirculates_inside():
    # a drop in Poiseuille flow: ψ inside the (co-moving) drop has interior extrema = closed loops
    sc = Scene(kind="drop", W=6.0, Ca=0.3, N=48, n_particles=1, nu=0.9)
    from pairflow.solver.simulation import Simulation
    sim = Simulation(sc)
    for _ in range(5):
        sim.step()
    st = sim.state
    forces = [sim.kind.force(c, lam) for c, lam in zip(st.curves, st.multipliers, strict=True)]
    U = flowfield.pair_velocity(sim.history)
    f = flowfield.flow_field(st.curves, forces, sim.greens, 0.3, "co-moving", (-4.0, 4.0),
                             (161, 101), U_pair=U)
    row = f.psi[np.argmin(np.abs(f.x2 - 0.0))]
    inside = np.abs(f.x1) < 0.6
    # on the axis ψ of a centred drop is flat; off it, the two vortices give opposite signs
    up, down = (f.psi[np.argmin(np.abs(f.x2 - y))] for y in (0.4, -0.4))
    assert np.sign(np.mean(up[inside] - row[inside])) == -np.sign(
        np.mean(down[inside] - row[inside]))
    assert abs(U) > 0


def test_cross_channel_grid_refines_the_particles():
    c = Curve.ellipse_with_reduced_area(0.65, 64)
    x2 = flowfield.cross_channel_grid(c.nodes, -3.0, 3.0, 81)
    assert x2[0] == -3.0 and x2[-1] == 3.0 and np.all(np.diff(x2) > 0)
    band = np.abs(x2[:-1]) <= np.abs(c.nodes[:, 1]).max()
    assert np.diff(x2)[band].max() < 0.5 * np.diff(x2).max()
