"""A single vesicle relaxing in (almost) no flow reaches the minimum of the bending energy at its
area and perimeter, whatever N and wherever its node 0 starts (issue 12).

The reference is independent of the solver (``tests/minimal_bending.py``: a constrained
minimisation over the Fourier modes of the tangent angle in arclength).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from minimal_bending import minimal_bending_energy

from pairflow.solver import stepper
from pairflow.solver.curve import Curve, ellipse_axes_for_reduced_area
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation

NU = 0.65
T_RELAX = 2.0
"""τc: the energy is flat to 1e-8 after ~2 τc (measured: E(2) − E(5) < 2e-8 at N = 64)."""


def relaxed(N: int, **scene) -> Curve:
    # Ca = 1e-6: "no flow" within the Scene's Ca > 0 (u∞ ≤ 1e-6 R/τc over the vesicle)
    sim = Simulation(Scene(kind="vesicle", n_particles=1, W=None, Ca=1e-6, N=N, nu=NU, **scene))
    assert sim.advance(T_RELAX), sim.stopped
    return sim.state.curves[0]


def energy_gap_to_minimum(c: Curve) -> float:
    """Bending energy above the minimum at the curve's own area and reduced area (2D bending
    energy scales as 1/length)."""
    floor = minimal_bending_energy(c.reduced_area) * math.sqrt(math.pi / c.area)
    return 0.5 * float(np.sum(c.curvature**2 * c.ds)) - floor


@pytest.fixture(scope="module")
def relaxed_by_N() -> dict[int, Curve]:
    return {N: relaxed(N) for N in (48, 64, 96)}


def test_the_relaxed_vesicle_is_the_minimum_of_the_bending_energy(relaxed_by_N):
    # energy is quadratic in the shape's distance from the minimiser: a 1e-7 gap is a shape
    # within ~3e-4 R of it (measured: 6.9e-9 at every N after 2 τc, 1e-13 after 4 τc); the pinned
    # grid-scale wrinkles of issue 12 left a gap of ~3e-2
    for N, c in relaxed_by_N.items():
        assert abs(energy_gap_to_minimum(c)) < 1e-7, N


def test_the_relaxed_energy_converges_in_N(relaxed_by_N):
    E = {N: 0.5 * float(np.sum(c.curvature**2 * c.ds)) for N, c in relaxed_by_N.items()}
    e48, e64 = abs(E[48] - E[96]), abs(E[64] - E[96])
    # measured 1.2e-6, 2.6e-7: the shape's discretisation error is below the gap test's 1e-7 from
    # N = 48 on, and what is left of the N-dependence is the step's area loss over the
    # relaxation (−2.05e-6, −1.90e-6, −1.86e-6 at N = 48, 64, 96, tol 1e-4)
    assert e64 < 1e-5
    assert e48 > e64
    # against the independent minimum at the scene's exact ν = 0.65 and area π: what is left is
    # that area loss, not the discretisation
    assert abs(E[96] - minimal_bending_energy(NU)) < 2e-5


def test_must_fail_twin_the_initial_polygons_stretch_pins_wrinkles(monkeypatch):
    # the defect of issue 12: conserving the redistributed ellipse's own node-to-node stretch
    monkeypatch.setattr(stepper, "uniform_reference", lambda c: c.speed.copy())
    assert energy_gap_to_minimum(relaxed(64)) > 1e-3


def _ellipse_from(t0: float, N: int) -> np.ndarray:
    a, b = ellipse_axes_for_reduced_area(NU)
    t = t0 + 2.0 * np.pi * np.arange(N) / N
    return np.column_stack([a * np.cos(t), b * np.sin(t)])


def _principal_moments(c: Curve) -> np.ndarray:
    """Eigenvalues of the area's second-moment tensor about its centroid: the shape up to a
    rotation (in no flow the relaxation may turn the vesicle a little: rotation costs nothing)."""
    x = c.resample(8 * c.N).nodes - c.centroid
    xp = np.roll(x, -1, axis=0)
    cross = x[:, 0] * xp[:, 1] - xp[:, 0] * x[:, 1]
    j11 = np.sum(cross * (x[:, 1] ** 2 + x[:, 1] * xp[:, 1] + xp[:, 1] ** 2)) / 12
    j22 = np.sum(cross * (x[:, 0] ** 2 + x[:, 0] * xp[:, 0] + xp[:, 0] ** 2)) / 12
    j12 = np.sum(cross * (x[:, 0] * xp[:, 1] + 2 * x[:, 0] * x[:, 1] + 2 * xp[:, 0] * xp[:, 1]
                          + xp[:, 0] * x[:, 1])) / 24
    return np.linalg.eigvalsh([[j11, j12], [j12, j22]])


def test_the_relaxed_shape_does_not_depend_on_where_node_0_starts():
    N = 64
    shapes = [relaxed(N, shape="contour", contours=[_ellipse_from(t0, N)], symmetric=False)
              for t0 in (0.0, 0.3 * 2.0 * np.pi / N + 0.7)]
    # measured: gaps equal to 5e-14 (with the initial stretch pinned: 0.029 and 0.027)
    gaps = [energy_gap_to_minimum(c) for c in shapes]
    assert abs(gaps[0] - gaps[1]) < 1e-10
    np.testing.assert_allclose(_principal_moments(shapes[0]), _principal_moments(shapes[1]),
                               rtol=1e-6)
