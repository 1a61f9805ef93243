"""Stationary points, branches and folds (solver.branches): on a synthetic ΔU(ΔX; W) whose zeros
and fold are known in closed form, and once on the real solver (the W = 13 bistable pair)."""
from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import scipy.optimize

from pairflow.solver import branches, folds
from pairflow.solver.branches import WidthScan, Zero
from pairflow.solver.phase_diagram import PhaseDiagram
from pairflow.solver.scene import Scene

# ΔU = e^{−ΔX/4} (p(ΔX) + k(W)) / 40 with the cubic p = −(x − 3)(x − 8)(x − 20): zeros near 3
# (stable), 8 (unstable), 20 (stable). k lifts p's local minimum between 3 and 8 through zero as
# W falls below W_FOLD, where that pair annihilates; the far zero only moves a little.
W_FOLD = 12.3


def p(x):
    return -(x - 3.0) * (x - 8.0) * (x - 20.0)


_r = scipy.optimize.minimize_scalar(p, bounds=(3.0, 8.0), method="bounded",
                                    options={"xatol": 1e-12})
X_FOLD, K_FOLD = _r.x, -_r.fun


def k(W):
    return K_FOLD * (1.0 + 0.1 * (W_FOLD - W))


def delta_u(x, W):
    return math.exp(-x / 4.0) * (p(x) + k(W)) / 40.0


def synthetic():
    """An evaluator factory for scan_width: the synthetic ΔU, its calls counted."""
    calls = []

    class Curve:
        def __init__(self, scene, atol, t_max):
            self.W, self.runs = scene.W, {}

        def __call__(self, x, atol=None):
            x = float(x)
            if x not in self.runs:
                calls.append((self.W, x))
                du = delta_u(x, self.W)
                self.runs[x] = SimpleNamespace(delta_x=x, delta_u=du, error=0.0, t=0.0,
                                               settled=True)
            return self.runs[x].delta_u

    return Curve, calls


SCENE = Scene(kind="vesicle", W=13.0, Ca=10.0, dx0=10.0)


def scan(W, **kw):
    ev, _ = synthetic()
    return branches.scan_width(SCENE, W, evaluator=ev, xs=np.geomspace(2.4, 30.0, 25), **kw)


def test_scan_finds_and_classifies_every_zero():
    progress = []
    s = scan(13.0, on_sample=progress.append)
    assert progress == list(range(1, len(s.samples) + 1))  # one report per new held run
    expect = [scipy.optimize.brentq(lambda x: delta_u(x, 13.0), a, b)
              for a, b in ((2.5, X_FOLD), (X_FOLD, 12.0), (12.0, 29.0))]
    assert [z.stable for z in s.zeros] == [True, False, True]
    for z, x in zip(s.zeros, expect, strict=True):
        assert abs(z.delta_x - x) <= z.error + 1e-12
        dudx = (delta_u(x + 1e-6, 13.0) - delta_u(x - 1e-6, 13.0)) / 2e-6
        assert z.slope == pytest.approx(dudx, rel=0.05) and (z.slope < 0) == z.stable
        assert z.error <= max(branches.ZERO_XTOL, branches.ZERO_XTOL_REL * x) * 1.01
    assert s.stopped is None


def test_below_the_fold_only_the_far_branch_is_left():
    s = scan(11.0)
    assert [z.stable for z in s.zeros] == [True]
    assert s.zeros[0].delta_x > 12


def test_branches_continue_in_W_and_the_fold_is_located():
    widths = [10.0, 11.0, 12.0, 13.0, 14.0]
    scans = [scan(W) for W in widths]
    links = branches.link_branches(scans)
    by_len = sorted(links, key=lambda b: -len(b.points))
    far = by_len[0]
    assert far.stable and [p[0] for p in far.points] == widths  # continuous through the fold
    short = [b for b in links if b is not far]
    assert sorted(b.stable for b in short) == [False, True]
    assert all([p[0] for p in b.points] == [13.0, 14.0] for b in short)
    (br,) = folds.fold_brackets(scans, links)
    assert (br.W_pair, br.W_none) == (13.0, 12.0)
    ev, calls = synthetic()
    fold = folds.locate_fold(SCENE, br, levels=4, evaluator=ev)
    assert abs(fold.W - W_FOLD) <= fold.W_error
    assert fold.W_error < 0.05
    assert abs(fold.delta_x - X_FOLD) <= fold.delta_x_error
    assert fold.side == "above"
    assert {fold.stable_branch, fold.unstable_branch} == {b.id for b in short}


def test_a_branch_leaving_the_scanned_range_is_not_a_fold():
    # the far zero (≈ 20) is outside the second scan's range: its branch ends, but alone
    ev13, _ = synthetic()
    s13 = branches.scan_width(SCENE, 13.0, evaluator=ev13, xs=np.geomspace(2.4, 30, 25))
    s14 = branches.scan_width(SCENE, 14.0, evaluator=ev13, xs=np.geomspace(2.4, 18, 20))
    links = branches.link_branches([s13, s14])
    assert folds.fold_brackets([s13, s14], links) == []


def test_alignment_prefers_the_nearest_zero_of_the_same_stability():
    a = [Zero(3.0, 0.01, True), Zero(8.0, 0.01, False), Zero(20.0, 0.01, True)]
    b = [Zero(21.0, 0.01, True)]
    assert branches._align(a, b) == [(2, 0)]
    assert branches._align(b, a) == [(0, 2)]
    assert branches._align(a, [Zero(3.1, 0.01, False)]) == []  # stability must agree


def test_phase_diagram_round_trips_through_json():
    scans = [scan(W) for W in (12.0, 13.0, 14.0)]
    fold = folds.Fold(12.5, 0.5, 4.7, 1.0, 1, 2, "above")
    dg = PhaseDiagram.from_scans(scans, [fold], wall_time_s=3.0)
    back = PhaseDiagram.from_json(dg.to_json())
    assert back.to_dict() == dg.to_dict()
    pts = back.points()
    assert len(pts) == sum(len(s.zeros) for s in scans)
    assert {p["kind"] for p in pts} == {"vesicle"} and all(p["Ca"] == 10.0 for p in pts)
    assert WidthScan.from_dict(scans[0].to_dict()).zeros == scans[0].zeros


def test_points_write_an_unestimated_error_as_none():
    """A zero whose error could not be bounded (inf) is None in ``points()``, as in the JSON file:
    the phase-diagram benchmark's ``json.dumps(..., allow_nan=False)`` failed on it (Ca = 100)."""
    scans = [scan(W) for W in (12.0, 13.0, 14.0)]
    scans[1].zeros[0].error = math.inf
    pts = PhaseDiagram.from_scans(scans).points()
    assert sum(p["error"] is None for p in pts) == 1
    json.dumps(pts, allow_nan=False)


def test_scan_grid_spacing():
    xs = branches.scan_grid(13.0)
    assert xs[0] == branches.SCAN_DX_MIN and xs[-1] == pytest.approx(2.4 * 13)
    steps = np.diff(xs)
    assert np.all(steps <= 13.0 / 3 + 1e-12)
    assert np.all(xs[1:] <= xs[:-1] * branches.SCAN_RATIO + 1e-12)
    with pytest.raises(ValueError, match="dx_min"):
        branches.scan_grid(13.0, dx_min=5.0, dx_max=4.0)


def test_real_scan_finds_the_bistable_pair_at_W13():
    """Held pairs of the solver itself (N = 48, three samples then refinement): the short stable
    branch near 3.19 and the unstable zero near 8.0 (N = 64: 3.194 and 8.026), ΔU going
    + → − → + as ΔX grows."""
    s = branches.scan_width(Scene(kind="vesicle", W=13.0, Ca=10.0, N=48, dx0=10.0),
                            xs=[2.8, 3.6, 10.0])
    assert s.stopped is None, s.stopped
    assert [z.stable for z in s.zeros] == [True, False]
    assert abs(s.zeros[0].delta_x - 3.19) < 0.03
    assert abs(s.zeros[1].delta_x - 8.0) < 0.1
    du = {round(x.delta_x, 6): x.delta_u for x in s.samples}
    assert du[2.8] > 0 > du[3.6] and du[10.0] > 0
    assert all(x.settled for x in s.samples)


# The held samples about the unstable zero at ΔX ≈ 10.03 of the Ca = 100, W = 13 scan in the
# held-relaxation static/phase_diagram_vesicle_Ca100.json (git 8d1eb71; static/ ships the Newton
# diagram since) (ΔX, ΔU, settling error): unsettled, and the two
# nearest the zero lie on its low side, 0.009 R apart, their ΔU closer than their errors.
CA100_W13 = [(9.939, -8.740e-03, 8.1e-03), (10.017, -3.158e-04, 7.6e-04),
             (10.026, -1.229e-03, 7.3e-04), (10.038, 1.258e-03, 7.0e-04),
             (10.072, 3.038e-03, 7.0e-04)]


def _zero_of(samples, x0):
    from types import SimpleNamespace

    from pairflow.solver.analysis import StationaryPoint
    held = SimpleNamespace(runs={x: SimpleNamespace(delta_x=x, delta_u=u, error=e)
                                 for x, u, e in samples})
    a, b = 10.026, 10.038
    slope = (1.258e-03 + 1.229e-03) / (b - a)
    return branches._zero_with_settling(StationaryPoint(x0, 1e-4, False, []), held, slope)


def test_a_zeros_slope_comes_from_the_samples_that_bracket_it():
    z = _zero_of(CA100_W13, 10.02645)  # the zero the scan found
    assert not z.stable and z.slope > 0  # unstable: ΔU grows through the zero
    assert z.slope == pytest.approx((1.258e-03 + 1.229e-03) / (10.038 - 10.026))
    assert z.error == pytest.approx(7.3e-04 / z.slope)
    # the quotient's bar: the two samples' settling errors over their distance, 60 % of it
    # here (unsettled samples 0.012 R apart)
    assert z.slope_error == pytest.approx((7.3e-04 + 7.0e-04) / (10.038 - 10.026))
    assert 0.5 < z.slope_error / z.slope < 0.7
    again = branches.Zero.from_dict(z.to_dict())
    assert again == z


def test_settled_samples_give_a_slope_bar_far_below_the_slope():
    """The twin of the bar above: settled samples (errors 1e-9) 0.01 R apart give a bar of
    2e-7 against a slope of 0.2."""
    samples = [(x, 0.2 * (x - 10.03), 1e-9) for x in (10.0, 10.026, 10.036, 10.07)]
    z = _zero_of(samples, 10.03)
    assert z.slope == pytest.approx(0.2)
    assert z.slope_error == pytest.approx(2e-9 / 0.01) and z.slope_error < 1e-5 * z.slope


def test_must_fail_twin_without_a_sample_above_the_two_nearest_give_the_wrong_sign():
    """The same samples but the ones above the zero: nothing brackets it, the two nearest are
    used, and their slope contradicts the stability, as every slope did before the mend."""
    z = _zero_of([s for s in CA100_W13 if s[0] < 10.02645], 10.02645)
    assert not z.stable and z.slope < 0


def test_settled_samples_on_one_side_keep_the_nearer_pair():
    # ΔU = 0.2 d + 5 d², d = ΔX − 10.03, settled: the two nearest (both below) give 0.185, the
    # wider bracketing pair 0.345 against the true 0.2: the nearer pair is kept
    samples = [(x, 0.2 * (x - 10.03) + 5.0 * (x - 10.03) ** 2, 1e-9)
               for x in (9.9, 10.028, 10.029, 10.06)]
    z = _zero_of(samples, 10.03)
    assert z.slope == pytest.approx(0.185)
