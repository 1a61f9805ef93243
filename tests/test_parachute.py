"""The lone vesicle's steady shape (solver/parachute.py) and the initial-shape comparison that
starts from it."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pairflow.app.explorer.diagrams import STATIC_DIR
from pairflow.solver.curve import Curve
from pairflow.solver.parachute import lone_steady_shape, steady_residual

W, CA, NU, N = 15.25, 10.0, 0.65, 64


@pytest.fixture(scope="module")
def parachute() -> Curve:
    return lone_steady_shape("vesicle", W, CA, NU, N)


def test_the_lone_vesicle_settles_to_a_steady_mirror_symmetric_parachute(parachute):
    """Steady (residual at the Newton tolerance, where the ellipse it starts from is O(1) away),
    symmetric about the centreline, concave at the rear (negative curvature: a parachute, not an
    ellipse), with the ellipse's area and, inextensible, its perimeter."""
    ellipse = Curve.ellipse_with_reduced_area(NU, N, area=math.pi)
    assert steady_residual("vesicle", parachute, W, CA) < 1e-8
    assert steady_residual("vesicle", ellipse, W, CA) > 0.5  # the twin: not steady
    y = np.sort(parachute.nodes[:, 1])
    assert np.abs(y + y[::-1]).max() < 1e-9
    assert parachute.curvature.min() < -0.5 and ellipse.curvature.min() > 0
    assert parachute.area == pytest.approx(math.pi, rel=1e-10)
    assert parachute.perimeter == pytest.approx(ellipse.perimeter, rel=1e-10)
    assert np.hypot(*parachute.centroid) < 1e-12


def test_the_shipped_parachutes_are_what_the_solver_computes(parachute):
    """``static/parachutes.json`` (``benchmarks/parachutes.py``) holds the shapes the solver
    gives today: the W = 15.25 one recomputed agrees node for node, and every shipped shape is
    steady where it was computed."""
    shapes = {s["W"]: s for s in json.loads((STATIC_DIR / "parachutes.json").read_text())[
        "shapes"]}
    assert set(shapes) == {3.0, 6.0, 15.25}
    assert np.abs(np.array(shapes[W]["contour"]) - parachute.nodes).max() < 1e-7
    for width, s in shapes.items():
        assert (s["kind"], s["Ca"], s["nu"], s["N"]) == ("vesicle", CA, NU, N)
        assert steady_residual("vesicle", Curve(np.array(s["contour"])), width, CA) < 2e-8


def test_ellipses_and_parachutes_end_at_the_same_distance():
    """The paper's Fig. 15 (b) as the explorer's comparison runs it: at W = 15.25 from
    ΔX_init = 10 the two starts are 0.3 apart at t = 20 τc and within 0.03 at 120 τc (measured
    9.876 / 9.559, then 2.770 / 2.749)."""
    from pairflow.app.explorer.compare import preset_scenes
    from pairflow.solver.simulation import Simulation

    (ellipses, e_label), (parachutes, p_label) = preset_scenes(
        "W = 15.25 from ellipses and from parachutes")
    assert (e_label, p_label, ellipses.shape, parachutes.shape) == (
        "ellipses", "parachutes", "ellipse", "contour")
    dx = []
    for scene in (ellipses, parachutes):
        sim = Simulation(scene)
        out = []
        for T in (20.0, 120.0):
            assert sim.advance(T)
            out.append(sim.history.column("delta_x")[-1])
        dx.append(out)
    assert abs(dx[0][0] - dx[1][0]) > 0.2
    assert abs(dx[0][1] - dx[1][1]) < 0.03 and dx[0][1] < 3.0
