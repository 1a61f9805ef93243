""""Recompute this W" by continuation from a Newton diagram's stored states
(solver/diagram_states.py, ``stationary.continued_width``; docs/steady.md, "Recompute this W").

The shipped Ca = 10 vesicle diagram (static/) has, around W = 12, three branches: the long
stable one (ΔX ≈ 12 there) at every width, and a short stable and an unstable one that meet
at the fold W_c = 12.0797 and exist only above it (points from W = 12.5 up).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pairflow.solver import continuation as C
from pairflow.solver import diagram_states as DS
from pairflow.solver import stationary as SD
from pairflow.solver.phase_diagram import PhaseDiagram
from pairflow.solver.scene import Scene

STATIC = Path(__file__).resolve().parent.parent / "static"
CA10 = STATIC / "phase_diagram_vesicle_Ca10.json"


@pytest.fixture(scope="module")
def ca10():
    return PhaseDiagram.from_json(CA10.read_text()), DS.load(DS.states_path(CA10))


def _scene(W: float, **kw) -> Scene:
    return Scene(**{"kind": "vesicle", "Ca": 10.0, "W": W, "N": 64, "nu": 0.65, "dx0": 4.0,
                    **kw})


def test_the_shipped_states_are_the_diagrams_points(ca10):
    """Every point of the diagram has its state, under its own branch, and each state is a
    stationary pair at its (W, ΔX): its contours' centroids are ΔX apart and its reference
    area and perimeter give the diagram's reduced area."""
    d, st = ca10
    pts = {(p["W"], p["delta_x"], p["branch"]) for p in d.points()}
    assert {(float(w), float(x), int(b)) for w, x, b in zip(st.W, st.delta_x, st.branch,
                                                             strict=True)} == pts
    for i in range(len(st)):
        c0, c1 = st.contours(i)
        assert c0.centroid[0] - c1.centroid[0] == pytest.approx(st.delta_x[i], abs=1e-9)
        nu = 4 * math.pi * st.area[i] / st.perimeter[i] ** 2
        assert np.allclose(nu, d.scene["nu"], atol=1e-12)


def test_states_of_another_scene_are_refused_with_the_reason(ca10):
    _, st = ca10
    assert st.mismatch(_scene(12.25)) is None
    assert "outside the states' widths" in st.mismatch(_scene(21.0))
    assert "N = 64" in st.mismatch(_scene(12.25, N=96))
    assert "Ca = 10" in st.mismatch(_scene(12.25, Ca=20.0))
    assert "ν = 0.65" in st.mismatch(_scene(12.25, nu=0.7))
    with pytest.raises(ValueError, match="outside the states' widths 2 … 20"):
        SD.continued_width(_scene(21.0), st)
    with pytest.raises(ValueError, match="the scene has Ca = 20"):
        SD.continued_width(_scene(12.25, Ca=20.0), st)


def test_the_start_is_the_nearest_point_and_a_branch_ends_at_its_fold():
    ws, grid = np.array([12.5, 13.0, 13.5]), np.array([12.0, 12.5, 13.0, 13.5, 14.0])
    fold = (12.08, 4.45)
    assert SD._continuation_start(ws, 12.9, grid, []) == (1, 0, None)
    assert SD._continuation_start(ws, 12.6, grid, []) == (0, 1, None)
    assert SD._continuation_start(ws, 13.0, grid, []) == (1, 0, None)
    # beyond the branch's first width: only up to the fold that ends it there
    assert SD._continuation_start(ws, 12.2, grid, [fold]) == (0, 1, fold)
    assert SD._continuation_start(ws, 12.05, grid, [fold]) is None
    assert SD._continuation_start(ws, 12.2, grid, []) is None  # it stopped otherwise
    assert SD._continuation_start(ws, 14.0, grid, [fold]) is None  # a point there if any


def test_continuation_finds_the_pairs_the_width_scan_finds(ca10):
    """At W = 12.25, between the fold and the first width with the fold's two branches, the
    continuation from the stored states and the held Newton scan of the width (which knows
    nothing of the diagram) find the same three stationary pairs, of the same stability,
    within their resolution bars (10·tol·V/|rate|: 3e-6 and 1e-5 R for the fold's two, 4e-2 R
    for the far one, whose rate is 4e-6/τc), with pair rates within 2 %."""
    d, st = ca10
    scene = _scene(12.25)
    cont = SD.continued_width(scene, st, d)
    scan = SD.width_scan(scene)
    print(f"continuation {cont.wall_s:.1f} s: "
          + ", ".join(f"{z.delta_x:.6f} ± {z.error:.1e} ({z.slope:+.2e})" for z in cont.zeros))
    print(f"width scan {scan.wall_s:.1f} s: "
          + ", ".join(f"{z.delta_x:.6f} ± {z.error:.1e} ({z.slope:+.2e})" for z in scan.zeros))
    assert cont.stopped is None
    assert [z.stable for z in cont.zeros] == [True, False, True]
    assert [z.stable for z in scan.zeros] == [z.stable for z in cont.zeros]
    for a, b in zip(cont.zeros, scan.zeros, strict=True):
        assert abs(a.delta_x - b.delta_x) <= a.error + b.error
        assert a.slope == pytest.approx(b.slope, rel=0.02)


def test_below_the_fold_the_fold_branches_are_not_there_must_fail_twin(ca10):
    """At W = 12.05, below W_c = 12.0797, only the long branch has a pair; the corrector from
    the short branch's W = 12.5 point, asked for W = 12.05 all the same, finds none: the
    branch turns before it."""
    d, st = ca10
    cont = SD.continued_width(_scene(12.05), st, d)
    assert [z.stable for z in cont.zeros] == [True]
    assert cont.zeros[0].delta_x > 10.0
    i = int(np.flatnonzero((st.branch == 1) & (st.W == 12.5))[0])
    j = int(np.flatnonzero((st.branch == 1) & (st.W == 13.0))[0])
    point = SD._point_from_held(SD._stored_problem(st, i, True))
    assert point is not None and point.W == 12.5
    t = np.array([st.W[i] - st.W[j], st.delta_x[i] - st.delta_x[j]])
    t /= np.linalg.norm(t)
    q = C.solve_at_width(point, (float(t[0]), float(t[1])), 12.05)
    assert q is None


def test_at_a_width_of_the_diagram_its_own_points_come_back(ca10):
    """At W = 3.5, one of the diagram's widths, the continuation returns the diagram's two
    stable pairs and their pair rates. (A free Newton solve from the stored contours alone
    stalled there at a residual of 2.2e-8; the held secant from them converges.)"""
    d, st = ca10
    cont = SD.continued_width(_scene(3.5), st, d)
    here = sorted((e["delta_x"], e["pair_rate"]) for e in d.eigenvalues if e["W"] == 3.5)
    assert cont.stopped is None and len(cont.zeros) == len(here) == 2
    for z, (x, rate) in zip(cont.zeros, here, strict=True):
        assert z.stable and z.delta_x == pytest.approx(x, abs=1e-6)
        assert z.slope == pytest.approx(rate, rel=1e-3)
