"""Folds as double zeros of ΔU(ΔX) and the fold line followed in Ca (solver/fold_line.py;
docs/steady.md, "The fold line"). Drop pairs at N = 32, W ≈ 10.4, Ca = 0.3 (the drop
diagram's fold), where a held solve takes ~0.05 s."""
from __future__ import annotations

import math

import pytest

from pairflow.solver import fold_line as FL
from pairflow.solver import steady
from pairflow.solver.curve import Curve

N, CA, W_START, DX_START = 32, 0.3, 10.4, 3.83


@pytest.fixture(scope="module")
def anchor():
    circles = [Curve.circle(1.0, N, center=(x, 0.0)) for x in (0.5 * DX_START, -0.5 * DX_START)]
    pr = steady.SteadyProblem("drop", circles, W_START, CA, held=True)
    st = pr.solve(tol=FL.HELD_TOL)
    assert st.converged
    return FL.Anchor(pr, st)


@pytest.fixture(scope="module")
def fold(anchor):
    return FL.fold_at(anchor, DX_START, W_START, max_step=0.3)


def test_fold_newton_converges_quadratically_to_a_double_zero(fold):
    """Newton on (ΔX, W) with G = (ΔU, ∂ΔU/∂ΔX): each update at most ~the square of the last
    (times a constant ~1/R), ending below NEWTON_TOL, with both conditions ~0 there and a
    curvature ΔU'' that is not (a regular fold, not a cusp)."""
    u = fold.updates
    print("Newton updates:", ", ".join(f"{x:.2e}" for x in u))
    assert u[-1] <= FL.NEWTON_TOL and len(u) <= 6
    for a, b in zip(u[:-1], u[1:], strict=False):
        if 1e-6 < a < 1e-2:  # between the start and the noise floor of the held solves
            assert b <= 10.0 * a * a, (a, b)
    assert abs(fold.G[0]) < 1e-9 and abs(fold.G[1]) < 1e-7
    assert abs(fold.curvature) > 1e-5
    assert 10.0 < fold.W < 10.7


def test_a_point_that_is_not_a_fold_fails_the_conditions_must_fail_twin(fold):
    """Held 0.3 R off the fold at the fold's width, ΔU and ∂ΔU/∂ΔX are not both zero: the
    conditions discriminate (|ΔU| ≈ ΔU''·0.3²/2)."""
    c = FL.conditions(fold.anchor, fold.delta_x + 0.3, fold.W, fold.Ca)
    assert abs(c.G[0]) > 0.2 * abs(fold.curvature) * 0.09
    assert abs(c.G[1]) > 0.2 * abs(fold.curvature) * 0.3


def test_the_line_followed_in_ca_meets_the_fold_solved_at_that_ca(fold):
    """Two continuation steps up in Ca from the Ca = 0.3 fold; at the last point's Ca, the fold
    solved afresh at fixed Ca (``fold_at`` from the start's shapes) is the same point."""
    line = FL.follow_fold_line(fold, +1.0, 0.1, 1.0, ds=0.05, max_points=3)
    assert len(line.points) == 3, line.stopped
    last = line.points[-1]
    assert last.Ca > fold.Ca
    direct = FL.fold_at(fold.anchor, fold.delta_x, fold.W, Ca=last.Ca)
    print(f"Ca = {last.Ca:.4f}: followed W = {last.W:.7f}, direct W = {direct.W:.7f}")
    assert abs(direct.W - last.W) <= 1e-6
    assert abs(direct.delta_x - last.delta_x) <= 1e-4


def test_bad_input_names_the_value(anchor):
    """Overlapping contours, a channel narrower than the shapes, no channel at all, and a Ca
    that is not positive each get a message naming the value."""
    x, W = anchor.delta_x, anchor.W
    with pytest.raises(ValueError, match=r"overlap when held at ΔX = 0\.5000"):
        FL.held_at(anchor, 0.5, W, CA)
    with pytest.raises(ValueError, match=r"W = 1\.5 is too narrow"):
        FL.held_at(anchor, x, 1.5, CA)
    with pytest.raises(ValueError, match=r"W = inf must be a finite channel width"):
        FL.held_at(anchor, x, math.inf, CA)
    with pytest.raises(ValueError, match=r"Ca = -1"):
        FL.held_at(anchor, x, W, -1.0)
