"""The steady shape of a lone particle carried by the channel's Poiseuille flow: the paper's
"parachute" initial shape. The paper starts pairs from ellipses and from parachutes to show that
the pair's final state does not depend on the initial shape (Figs. 8 (b) at W = 3, 15 (b, d) at
W = 15.25 and 6).

:func:`lone_steady_shape` relaxes the ellipse of the scene's reduced area by time-stepping for
:data:`RELAX_TIME`, then solves the steady equations (:mod:`solver.steady`, Newton–Krylov) from
there to :data:`STEADY_TOL`. Newton from the ellipse itself does not converge (relative residual
1.3–1.5 after its iterations at W = 3, 6 and 15.25, Ca = 10): the ellipse is too far from the
parachute for its damped steps. From 5 τc of relaxation it converges in 0.03–0.4 s, and the
relaxed nodes move by at most 7e-4 R (W = 3) to 6e-6 R (W = 6) in the polish.
"""
from __future__ import annotations

import numpy as np

from .curve import Curve
from .scene import Scene
from .simulation import Simulation
from .steady import SteadyProblem

__all__ = ["RELAX_TIME", "STEADY_TOL", "lone_steady_shape", "steady_residual"]

RELAX_TIME = 5.0
"""τc of free relaxation before the Newton polish: a parachute forms in about 2 τc at Ca = 10
(the held scans' start, ``solver.stationary``); 5 τc puts Newton within its reach at W = 3-15.25."""
STEADY_TOL = 1e-8
"""Relative residual of the steady equations at which the shape is returned (the stationary
pairs' own tolerance is 1e-9; 1e-8 is below what an initial shape needs by far)."""


def lone_steady_shape(kind: str, W: float | None, Ca: float, nu: float, N: int) -> Curve:
    """The steady contour of one particle of ``kind`` (reduced area ``nu`` as an ellipse, area π,
    ``N`` nodes) on the centreline of a channel of width ``W`` (None: unbounded Poiseuille flow)
    at capillary number ``Ca``, with its area centroid at the origin. Raises ``RuntimeError``
    if Newton does not reach :data:`STEADY_TOL` (saying how far it got)."""
    scene = Scene(kind=kind, W=W, Ca=Ca, nu=nu, N=N, n_particles=1, tol=1e-3)
    sim = Simulation(scene)
    if not sim.advance(RELAX_TIME):
        raise RuntimeError(f"the lone {kind}'s relaxation stopped: {sim.stopped}")
    st = sim.state
    problem = SteadyProblem(kind, list(st.curves), W, Ca, sigmas=list(st.multipliers),
                            area=list(sim.area0), perimeter=list(sim.perimeter0))
    steady = problem.solve(tol=STEADY_TOL)
    if not steady.converged:
        raise RuntimeError(f"the lone {kind}'s steady shape at W = {W}, Ca = {Ca:g}: Newton "
                           f"stopped at residual {steady.residual:.2e} > {STEADY_TOL:g}; "
                           "relax longer (RELAX_TIME) or raise N")
    curve = steady.curves[0]
    return curve.translated(-curve.centroid)


def steady_residual(kind: str, curve: Curve, W: float | None, Ca: float) -> float:
    """The relative residual of the steady equations at ``curve`` (its tension solved for by
    least squares, its frame velocity that of its centroid): ~0 for a lone steady shape, O(1)
    for a shape that is still relaxing."""
    problem = SteadyProblem(kind, [curve], W, Ca, area=[curve.area],
                            perimeter=[curve.perimeter])
    y = problem.initial_guess()
    return float(np.abs(problem.residual(y)).max())
