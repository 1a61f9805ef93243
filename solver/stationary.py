"""The diagram of stationary pairs computed directly (docs/steady.md, "The diagram"): held Newton
scans of ΔU(ΔX) at the two end widths find every stationary pair there, and each is followed
across the widths by pseudo-arclength continuation (``solver.continuation``), through its folds.

Branches that exist only strictly between the end widths (isolas) are not found this way: a
held scan at an inner width would find them, and ``seed_width`` does that for any width.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import continuation as C
from .intersections import curves_cross
from .scene import Scene
from .simulation import Simulation
from .steady import SteadyProblem, SteadyState, problem_about, stationary_point

SEED_RELAX = 5.0
"""τc of free relaxation that gives a held scan its first shapes (parachutes form in ~2 τc at
Ca = 10)."""
SEED_STEP = 0.5
"""ΔX spacing (R) of the held scan that brackets the stationary pairs of a width, up to ΔX = 10;
beyond, 5 % of ΔX (the interactions decay there on a scale of ~W/4)."""
DU_RESOLVED = 2e-9
"""|ΔU| (R/τc) both ends of a bracket must exceed for its sign change to count: beyond a few W
the interaction falls below what the solves resolve (at W = 2, |ΔU| ≤ 2e-10 from ΔX = 8 on,
with sign changes of noise at 9.5, 10.5 and 11.5; the held-relaxation scan's "stable point" at
9.49 ± 0.85 was one of them), while the W = 2 unstable point near 7.3 is bracketed by
−8e-8 and +8e-9."""


@dataclass
class Seed:
    """A stationary pair found by a held scan, as a branch's first point."""

    point: C.BranchPoint
    samples: list


def held_problem(sim: Simulation) -> SteadyProblem:
    """The held steady problem of a run's current pair, with the run's starting areas and
    perimeters."""
    st, sc = sim.state, sim.scene
    return SteadyProblem(sc.kind, st.curves, sc.W, sc.Ca, held=True, sigmas=st.multipliers,
                         area=list(sim.area0), perimeter=list(sim.perimeter0))


def seed_width(kind: str, W: float, Ca: float, N: int, dx_min: float, dx_max: float,
               step: float = SEED_STEP, dx_start: float | None = None) -> tuple[list, list]:
    """The stationary pairs at width ``W`` between ``dx_min`` and ``dx_max``: a pair relaxed
    for ``SEED_RELAX`` from ``dx_start``, then held Newton solves on a ΔX grid of ``step``
    marching out from there (each from the last), and a secant (``steady.stationary_point``)
    in every bracket where ΔU changes sign. Returns the seeds and the scan ``(ΔX, ΔU)``;
    samples whose contours cross are left out."""
    x0 = float(dx_start if dx_start is not None else 0.5 * (dx_min + dx_max))
    sim = Simulation(Scene(kind=kind, W=W, Ca=Ca, N=N, dx0=x0, scheme="bdf2", tol=1e-5,
                           dt_max=1.0))
    if not sim.advance(SEED_RELAX):
        raise RuntimeError(f"the seed run at W = {W:g} stopped: {sim.stopped}")
    problem = held_problem(sim)
    first = problem.solve()
    if not first.converged:
        raise RuntimeError(f"the held solve at W = {W:g}, ΔX = {first.delta_x:.3f} did not "
                           "converge")
    nodes = [dx_min]
    while nodes[-1] < dx_max:
        nodes.append(nodes[-1] + max(step, 0.05 * nodes[-1] if nodes[-1] > 10.0 else step))
    grid = np.array(nodes)
    samples: dict[float, tuple[float, SteadyState, SteadyProblem]] = {}
    start = first.delta_x
    for side in (grid[grid >= start], grid[grid < start][::-1]):
        pr, st = problem, first
        for x in side:
            base = problem_about(pr, st, True)
            moved, y = base.moved(-(x - st.delta_x), base.unknowns_at(st))
            nxt = moved.solve(y)
            if not nxt.converged or curves_cross(*nxt.curves):
                break
            pr, st = moved, nxt
            samples[float(x)] = (st.delta_u, st, pr)
    xs = sorted(samples)
    seeds = []
    for a, b in zip(xs, xs[1:], strict=False):
        ua, ub = samples[a][0], samples[b][0]
        if ua * ub > 0 or min(abs(ua), abs(ub)) < DU_RESOLVED:
            continue
        _, st, pr = samples[a] if abs(ua) < abs(ub) else samples[b]
        stat, free, secant = stationary_point(problem_about(pr, st, True))
        if not stat.converged or not (a - 1e-6 <= stat.delta_x <= b + 1e-6):
            continue
        seeds.append(Seed(C.start_point(free, stat), secant))
    return seeds, [(x, samples[x][0]) for x in xs]


def pair_rate(point: C.BranchPoint, h: float = C.GRADIENT_STEP) -> float:
    """dΔU/dΔX at a stationary point (ΔU = 0 there) from one held solve at ΔX + h: negative is
    stable (a larger ΔX makes the pair close up again)."""
    return C.held_du(point, point.W, point.delta_x + h) / h


def follow_seeds(seeds: list[Seed], directions: list[float], widths, W_min: float,
                 W_max: float, known: list | None = None) -> tuple[list, list]:
    """Follow each seed's branch (``directions``: the first W direction of each) unless an
    earlier branch already passed through it; the branches and their exact points at
    ``widths``."""
    branches: list = []
    covered = list(known or [])
    for seed, d in zip(seeds, directions, strict=True):
        p = seed.point
        if any(_on_path(path, p.W, p.delta_x) for path in covered):
            continue
        br = C.follow_branch(p, d, W_min, W_max, widths=widths)
        branches.append(br)
        covered.append([(q.W, q.delta_x) for q in br.points])
    return branches, covered


def _on_path(path, W: float, delta_x: float, tol: float = 0.02) -> bool:
    """True if (W, ΔX) lies within ``tol``·(1 + ΔX) of the polyline ``path``."""
    P = np.asarray(path, dtype=float)
    if len(P) < 2:
        return bool(len(P)) and math.hypot(P[0, 0] - W, P[0, 1] - delta_x) < tol * (1 + delta_x)
    a, b = P[:-1], P[1:]
    d = b - a
    t = np.clip(((W - a[:, 0]) * d[:, 0] + (delta_x - a[:, 1]) * d[:, 1])
                / np.maximum((d * d).sum(1), 1e-300), 0.0, 1.0)
    dist = np.hypot(a[:, 0] + t * d[:, 0] - W, a[:, 1] + t * d[:, 1] - delta_x)
    return bool(dist.min() < tol * (1 + delta_x))
