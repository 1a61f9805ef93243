"""Folds as double zeros of ΔU(ΔX) and the fold line followed in Ca (solver/fold_line.py;
docs/steady.md, "The fold line"). Drop pairs at N = 32, W ≈ 10.4, Ca = 0.3 (the drop
diagram's fold), where a held solve takes ~0.05 s."""
from __future__ import annotations

import math

import numpy as np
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


def test_the_fold_line_passes_a_turn_in_ca_on_a_synthetic_cusp(monkeypatch):
    """ΔU = u³ − c·u + (W − 10), u = ΔX − 5, c = ln Ca, has two folds for c > 0,
    u = ±√(c/3) at W = 10 + 2u³, which meet at a cusp at c = 0: along the fold line
    c = 3u² turns. Followed from the fold at c = 0.3 towards smaller Ca, the line passes the
    turn (reported once, where u changes sign), comes back up in Ca on the other fold, and every
    point is on the exact line. The twin: a fold solve at fixed c = −0.1, the natural
    continuation in Ca past the cusp, finds none."""
    from types import SimpleNamespace

    far = [Curve.circle(1.0, 16, center=(x, 0.0)) for x in (10.0, -10.0)]
    anchor = SimpleNamespace(problem=SimpleNamespace(V=1.0), state=SimpleNamespace(curves=far),
                             delta_x=5.0, W=10.0, Ca=1.0)

    def cusp(a, delta_x, W, Ca, h=steady.PAIR_DX):
        u, c = delta_x - 5.0, math.log(Ca)
        G = [u ** 3 - c * u + (W - 10.0), 3.0 * u * u - c]
        return FL.Conditions(np.array(G), 6.0 * u, a)

    monkeypatch.setattr(FL, "conditions", cusp)
    u0 = math.sqrt(0.1)
    start = FL.FoldLinePoint(math.exp(0.3), 10.0 + 2 * u0 ** 3, 5.0 + u0, 6.0 * u0,
                             np.zeros(2), [], anchor)
    line = FL.follow_fold_line(start, -1.0, math.exp(-1.0), math.exp(0.45), W_min=5.0,
                               W_max=15.0)
    u = np.array([p.delta_x - 5.0 for p in line.points])
    c = np.array([math.log(p.Ca) for p in line.points])
    W = np.array([p.W for p in line.points])
    assert len(line.turns) == 1 and "left Ca" in line.stopped
    k = line.turns[0]
    assert u[k - 1] * u[k + 1] < 0 or abs(u[k]) < 0.05  # the turn where the folds meet
    assert u[0] > 0 and u[-1] < 0 and c[-1] > 0.4 and c.min() < 0.05  # measured 0.0102
    assert np.abs(c - 3 * u ** 2).max() < 1e-6 and np.abs(W - 10.0 - 2 * u ** 3).max() < 1e-6
    with pytest.raises(RuntimeError, match="no fold near"):  # from u = 0 J is singular
        FL.fold_at(anchor, 5.3, 10.0, math.exp(-0.1))
