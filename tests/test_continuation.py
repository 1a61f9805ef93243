"""Pseudo-arclength continuation of stationary pairs through a fold (solver/continuation.py;
docs/steady.md, "Continuation")."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pairflow.solver import continuation as C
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
    dW/ds, the fold refined to |ΔW| ≤ 1e-4, and at W = 11 both points, of opposite stability."""
    br = C.follow_branch(unstable_start, -1.0, 9.0, W0 + 0.2, widths=[W0])
    assert len(br.folds) == 1, br.stopped
    fold = C.refine_fold(br, br.folds[0])
    assert fold is not None
    print(f"fold W = {fold.W:.6f} ± {fold.W_error:.1e}, ΔX = {fold.delta_x:.4f}")
    assert 10.0 < fold.W < 10.7
    assert fold.W_error <= 1e-4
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
