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
from .cancel import Cancelled, check
from .intersections import curves_cross
from .scene import Scene
from .simulation import Simulation
from .steady import (
    RESIDUAL_TOL,
    SteadyProblem,
    SteadyState,
    problem_about,
    shape_modes,
    stationary_point,
)
from .steady import pair_rate as steady_pair_rate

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
               step: float = SEED_STEP, dx_start: float | None = None,
               scene: dict | None = None, should_stop=None, on_sample=None
               ) -> tuple[list, list]:
    """The stationary pairs at width ``W`` between ``dx_min`` and ``dx_max``: a pair relaxed
    for ``SEED_RELAX`` from ``dx_start``, then held Newton solves on a ΔX grid of ``step``
    marching out from there (each from the last), and a secant (``steady.stationary_point``)
    in every bracket where ΔU changes sign. Returns the seeds and the scan ``(ΔX, ΔU)``;
    samples whose contours cross are left out. ``scene``: further ``Scene`` parameters of the
    seed run (e.g. ``nu``); ``should_stop()`` is asked in every step of the seed run and every
    Newton iteration of the solves (True ends the scan there, with the seeds found so far:
    none during the seed run) and ``on_sample(n)`` told after each held solve."""
    x0 = float(dx_start if dx_start is not None else 0.5 * (dx_min + dx_max))
    sim = Simulation(Scene(**{**(scene or {}), "kind": kind, "W": W, "Ca": Ca, "N": N,
                              "dx0": x0, "scheme": "bdf2", "tol": 1e-5, "dt_max": 1.0}))
    try:
        if not sim.advance(SEED_RELAX, should_stop):
            raise RuntimeError(f"the seed run at W = {W:g} stopped: {sim.stopped}")
        problem = held_problem(sim)
        first = problem.solve(should_stop=should_stop)
    except Cancelled:
        return [], []
    if not first.converged:
        raise RuntimeError(f"the held solve at W = {W:g}, ΔX = {first.delta_x:.3f} did not "
                           "converge")
    nodes = [dx_min]
    while nodes[-1] < dx_max:
        nodes.append(nodes[-1] + max(step, 0.05 * nodes[-1] if nodes[-1] > 10.0 else step))
    grid = np.array(nodes)
    samples: dict[float, tuple[float, SteadyState, SteadyProblem]] = {}
    start = first.delta_x
    try:
        for side in (grid[grid >= start], grid[grid < start][::-1]):
            pr, st = problem, first
            for x in side:
                base = problem_about(pr, st, True)
                moved, y = base.moved(-(x - st.delta_x), base.unknowns_at(st))
                nxt = moved.solve(y, should_stop=should_stop)
                if not nxt.converged or curves_cross(*nxt.curves):
                    break
                pr, st = moved, nxt
                samples[float(x)] = (st.delta_u, st, pr)
                if on_sample is not None:
                    on_sample(len(samples))
    except Cancelled:
        return [], [(x, samples[x][0]) for x in sorted(samples)]
    xs = sorted(samples)
    seeds = []
    for a, b in zip(xs, xs[1:], strict=False):
        ua, ub = samples[a][0], samples[b][0]
        if ua * ub > 0 or min(abs(ua), abs(ub)) < DU_RESOLVED:
            continue
        _, st, pr = samples[a] if abs(ua) < abs(ub) else samples[b]
        try:
            stat, free, secant = stationary_point(problem_about(pr, st, True),
                                                  should_stop=should_stop,
                                                  bracket=((a, ua), (b, ub)))
        except Cancelled:
            break  # the seeds found so far
        if not stat.converged or not (a - 1e-6 <= stat.delta_x <= b + 1e-6):
            continue
        seeds.append(Seed(C.start_point(free, stat), secant))
    return seeds, [(x, samples[x][0]) for x in xs]


def resolution(problem: SteadyProblem, rate: float) -> float | None:
    """The ΔX bar a converged solve leaves a stationary pair with: the ΔU the residual
    tolerance leaves (10·tol·V) over the pair rate; None where the rate is not resolved."""
    if not math.isfinite(rate) or rate == 0.0:
        return None
    return 10 * RESIDUAL_TOL * problem.V / abs(rate)


def pair_rate(point: C.BranchPoint, should_stop=None) -> float:
    """dΔU/dΔX at a branch point (``steady.pair_rate``: central, ±``steady.PAIR_DX``)."""
    return steady_pair_rate(point.problem, point.state, should_stop=should_stop)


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


# ---- one width, as the explorer's "Recompute this W" shows it -----------------------------

def width_scan(scene, dx_min: float | None = None, dx_max: float | None = None,
               should_stop=None, on_sample=None):
    """The stationary pairs of ``scene`` at its W by held Newton solves (``seed_width`` from
    ``dx_min``, default ``branches.SCAN_DX_MIN``, to ``dx_max``, default max(10, 2.4 W)), as a
    ``branches.WidthScan``: the held scan's ΔU(ΔX) as samples (exact to the solver's tolerance:
    no settling error) and every stationary pair as a zero with its pair rate and stability
    (``pair_rate``) and its resolution bar 10·tol·V/|rate|."""
    import time

    from .branches import SCAN_DX_MIN, Sample, WidthScan, Zero

    t0 = time.perf_counter()
    lo = SCAN_DX_MIN if dx_min is None else float(dx_min)
    hi = max(10.0, 2.4 * float(scene.W)) if dx_max is None else float(dx_max)
    extra = {k: v for k, v in scene.to_dict().items() if k in ("nu", "shape")}
    seeds, scan = seed_width(scene.kind, float(scene.W), float(scene.Ca), int(scene.N), lo, hi,
                             dx_start=min(hi, max(lo, float(scene.dx0))), scene=extra,
                             should_stop=should_stop, on_sample=on_sample)
    zeros = []
    for sd in seeds:
        q = sd.point
        try:
            rate = pair_rate(q, should_stop)
        except Cancelled:
            break  # the zeros whose stability is known
        except RuntimeError:
            rate = math.nan
        stable = stability(rate)
        if stable is None:
            continue  # not resolved: no stability to show
        zeros.append(Zero(q.delta_x, resolution(q.problem, rate) or math.inf, stable, rate))
    stopped = "cancelled" if should_stop is not None and should_stop() else None
    return WidthScan(scene.kind, float(scene.Ca), float(scene.W),
                     [Sample(x, u, 0.0, 0.0, True) for x, u in scan], zeros,
                     time.perf_counter() - t0, stopped, scene.to_dict())


def _branch_ends(diagram, branch: int) -> list[tuple[float, float]]:
    """(W, ΔX) of the folds that end diagram branch ``branch``."""
    if diagram is None:
        return []
    return [(f.W, f.delta_x) for f in diagram.folds
            if branch in (f.stable_branch, f.unstable_branch)]


def _continuation_start(ws: np.ndarray, W: float, grid: np.ndarray, folds: list):
    """Which stored point of a branch (widths ``ws``, ascending) a continuation to ``W`` starts
    from, which gives its secant, and the fold it lies before: ``(start, other, fold)``,
    indices into ``ws`` (``other`` None: a one-point branch) and a fold's (W, ΔX) or None; or
    None if the branch has no point at ``W``. Inside its width range the nearer of the two
    bracketing points starts. Beyond an end, where the diagram's next width (``grid``) has no
    point of it, it exists only up to a fold that ends it there (``folds``, (W, ΔX) each): a
    branch that stopped otherwise (contact, range) is not guessed at."""
    if ws[0] <= W <= ws[-1]:
        hi = int(np.searchsorted(ws, W))
        lo = max(hi - 1, 0)
        if ws[hi] == W:
            return hi, None if len(ws) == 1 else (hi - 1 if hi > 0 else hi + 1), None
        near, far = (lo, hi) if W - ws[lo] <= ws[hi] - W else (hi, lo)
        return near, far, None
    end = 0 if W < ws[0] else len(ws) - 1
    step = -1 if end == 0 else 1
    beyond = grid[grid < ws[0]] if end == 0 else grid[grid > ws[-1]]
    nxt = (beyond.max() if end == 0 else beyond.min()) if beyond.size else math.inf * step
    if not min(ws[end], nxt) < W < max(ws[end], nxt):
        return None
    fold = next((f for f in folds if min(ws[end], f[0]) < W <= max(ws[end], f[0])), None)
    if fold is None:
        return None
    return end, (end - step if len(ws) > 1 else None), fold


def _stored_problem(states, i: int, held: bool = False, W: float | None = None,
                    delta_x: float | None = None) -> SteadyProblem:
    """The steady problem about stored point ``i``'s contours and tensions (its reference areas
    and perimeters), at width ``W`` (default its own), particle 1 moved rigidly to ``delta_x``
    (ΔX = c0 − c1; default its own)."""
    curves = states.contours(i)
    if delta_x is not None:
        curves[1] = curves[1].translated((-(float(delta_x) - float(states.delta_x[i])), 0.0))
    return SteadyProblem(states.kind, curves, float(states.W[i]) if W is None else float(W),
                         states.Ca, held=held, sigmas=list(states.sigmas[i]),
                         area=list(states.area[i]), perimeter=list(states.perimeter[i]))


def _point_from_held(held: SteadyProblem, should_stop=None) -> C.BranchPoint | None:
    """The free stationary pair the held secant from ``held`` reaches
    (``steady.stationary_point``), as a branch point; None if it does not converge. A free
    Newton solve from stored contours alone (the frame velocity estimated, the multipliers
    zero) stalled at a residual of 2.2e-8 at the stored W = 3.5, Ca = 10 point; the held
    problem is regular there."""
    stat, free, _ = stationary_point(held, should_stop=should_stop)
    return C.start_point(free, stat) if stat.converged else None


def _branch_point_at(states, i: int, j: int | None, W: float, stable: bool | None,
                     fold: tuple[float, float] | None = None,
                     should_stop=None) -> tuple[C.BranchPoint, float] | None:
    """A branch's stationary pair at width ``W`` and its pair rate, from its stored points
    ``i`` (the nearer) and ``j`` (the other, or None): the held secant at ``W``
    (``_point_from_held``) from ``i``'s shapes moved to the ΔX the two points' line predicts
    at ``W`` (between ``i`` and the ``fold`` that ends the branch, the fold's square-root shape
    ΔX − ΔX_c ∝ √(W − W_c) through both; at ``i``'s own width, its own ΔX); where that fails or
    lands on a pair of the other stability (near a fold, where the fixed-W problem turns
    singular and the two branches close in), the pseudo-arclength corrector from the stored
    points (``continuation.at_width_between``)."""
    Wi, Xi = float(states.W[i]), float(states.delta_x[i])
    if Wi == W:
        predicted = Xi
    elif fold is not None:
        Wc, Xc = fold
        predicted = Xc + (Xi - Xc) * math.sqrt((W - Wc) / (Wi - Wc))
    elif j is not None:
        Wj, Xj = float(states.W[j]), float(states.delta_x[j])
        predicted = Xi + (Xj - Xi) * (W - Wi) / (Wj - Wi)
    else:
        predicted = math.nan  # a one-point branch away from its width: the corrector only
    if math.isfinite(predicted):
        try:
            q = _point_from_held(_stored_problem(states, i, True, W, predicted), should_stop)
            if q is not None:
                rate = pair_rate(q, should_stop)
                if stable is None or stability(rate) == stable:
                    return q, rate
        except RuntimeError:
            pass
    if Wi == W:
        return None
    near = _point_from_held(_stored_problem(states, i, True), should_stop)
    far = (_point_from_held(_stored_problem(states, j, True), should_stop)
           if j is not None else None)
    if near is None or (j is not None and far is None):
        return None
    if far is None:
        gW, gX = C.du_gradient(near)
        t = (gX, -gW)
    else:
        t = (far.W - near.W, far.delta_x - near.delta_x)
    n = math.hypot(*t)
    sign = 1.0 if t[0] * (W - near.W) > 0 else -1.0
    t = (sign * t[0] / n, sign * t[1] / n)
    if far is not None and min(near.W, far.W) < W < max(near.W, far.W):
        found = C.at_width_between(near, far, t, W)
    else:
        found = C.solve_at_width(near, t, W)
    return None if found is None else (found, pair_rate(found, should_stop))


def continued_width(scene, states, diagram=None, should_stop=None, on_sample=None):
    """The stationary pairs of ``scene`` at its W continued from a diagram's stored states
    (``solver.diagram_states``; ``diagram``, the diagram itself, for its folds and branch
    stabilities): for each branch with a pair at W (``_continuation_start``), the pair from its
    nearest stored points (``_branch_point_at``: a held secant at W from the predicted ΔX, else
    the arclength corrector) and its pair rate. A ``branches.WidthScan`` with no samples;
    ``stopped`` names the branches not brought to W. ``ValueError`` with the reason if the
    states do not fit the scene (``DiagramStates.mismatch``: another kind, Ca, N or ν, or W
    outside their widths): only ``width_scan`` can compute that width. ``should_stop()`` is
    asked between branches and in every Newton iteration of the held solves; ``on_sample(n)``
    is told after each pair."""
    import time

    from .branches import WidthScan, Zero

    t0 = time.perf_counter()
    why = states.mismatch(scene)
    if why is not None:
        raise ValueError(f"no continuation from the diagram's states: {why}")
    W = float(scene.W)
    grid = np.unique(states.W)
    stable_of = {b.id: b.stable for b in diagram.branches} if diagram is not None else {}
    zeros, missed = [], []
    cancelled = False
    for b in np.unique(states.branch):
        idx = np.flatnonzero(states.branch == b)
        idx = idx[np.argsort(states.W[idx], kind="stable")]
        pick = _continuation_start(states.W[idx], W, grid, _branch_ends(diagram, int(b)))
        if pick is None:
            continue
        i, j = int(idx[pick[0]]), (int(idx[pick[1]]) if pick[1] is not None else None)
        try:
            check(should_stop, "the continuation")
            got = _branch_point_at(states, i, j, W, stable_of.get(int(b)), pick[2],
                                   should_stop)
            if got is None:
                missed.append(f"branch {int(b)} from W = {states.W[i]:g}, "
                              f"ΔX = {states.delta_x[i]:.4f}")
                continue
            q, rate = got
        except Cancelled:
            cancelled = True
            break
        except RuntimeError as e:
            missed.append(f"branch {int(b)}: {e}")
            continue
        stable = stability(rate)
        if stable is None:
            missed.append(f"branch {int(b)}: the pair rate at ΔX = {q.delta_x:.4f} is not "
                          "resolved")
            continue
        zeros.append(Zero(q.delta_x, resolution(q.problem, rate) or math.inf, stable, rate))
        if on_sample is not None:
            on_sample(len(zeros))
    stopped = ("cancelled" if cancelled else
               ("not reached: " + "; ".join(missed)) if missed else None)
    return WidthScan(scene.kind, float(scene.Ca), W, [], sorted(zeros, key=lambda z: z.delta_x),
                     time.perf_counter() - t0, stopped, scene.to_dict())


MARCH_STEP = 0.25
"""First ΔX step (R) of ``_march``; each next one 1.5× longer, at most ``MARCH_MAX_STEP``."""
MARCH_MAX_STEP = 2.0
MARCH_MAX = 40
"""Held solves ``_march`` may take before it says no stationary pair lies ahead."""


def _march(held: SteadyProblem, should_stop=None) -> tuple[SteadyProblem, list]:
    """Held solves from ``held``'s configuration in the direction the pair moves (dΔX/dt = ΔU)
    until ΔU changes sign: the held problem at the bracket's end nearer the zero (so that the
    secant finds the stationary pair the run is heading for, not the nearest by ΔX: between a
    stable and an unstable pair the secant may jump either way) and the samples."""
    st = held.solve(tol=0.5 * RESIDUAL_TOL, should_stop=should_stop)
    if not st.converged:
        raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge "
                           f"(residual {st.residual:.2e})")
    samples = [(st.delta_x, st.delta_u)]
    pr, step = held, MARCH_STEP
    sign = 1.0 if st.delta_u > 0 else -1.0
    for _ in range(MARCH_MAX):
        if abs(st.delta_u) <= 0.5 * RESIDUAL_TOL * pr.V:
            return pr, samples
        nxt_pr = problem_about(pr, st, True, shift=-sign * step)  # ΔX = c0 − c1
        nxt = nxt_pr.solve(nxt_pr.unknowns_at(st), tol=0.5 * RESIDUAL_TOL,
                           should_stop=should_stop)
        if not nxt.converged or curves_cross(*nxt.curves):
            raise RuntimeError(f"the pair touches, moving from ΔX = {st.delta_x:.4f} towards "
                               f"{st.delta_x + sign * step:.4f}, before it reaches a stationary "
                               "state")
        samples.append((nxt.delta_x, nxt.delta_u))
        if nxt.delta_u * st.delta_u <= 0:
            return (nxt_pr if abs(nxt.delta_u) < abs(st.delta_u) else pr), samples
        pr, st, step = nxt_pr, nxt, min(MARCH_MAX_STEP, 1.5 * step)
    raise RuntimeError(f"no stationary pair ahead: ΔU keeps its sign from ΔX = "
                       f"{samples[0][0]:.4f} to {samples[-1][0]:.4f}")


def stationary_from(scene, curves, sigmas, area, perimeter, should_stop=None, on_sample=None):
    """The stationary pair a running pair is heading for, from its shapes (``curves``, tensions
    ``sigmas``, the run's starting ``area`` and ``perimeter``) at ``scene``'s W and Ca: held
    solves marching the way ΔX moves until ΔU changes sign (``_march``), then the held-pair
    secant (``steady.stationary_point``), as a ``branches.WidthScan`` with that one zero (its
    pair rate, stability and resolution bar) and the held solves as samples.
    ``should_stop()`` is asked in every Newton iteration (True: the scan ends with no zero,
    ``stopped`` "cancelled"); ``on_sample`` is accepted for ``ScanJob``. Raises
    ``RuntimeError`` (saying where) if the secant fails."""
    import time

    from .branches import Sample, WidthScan, Zero
    from .curve import Curve

    t0 = time.perf_counter()
    if len(curves) != 2:
        raise ValueError(f"a stationary pair needs two particles, got {len(curves)}")
    pr = SteadyProblem(scene.kind, [c if isinstance(c, Curve) else Curve(np.asarray(c))
                                    for c in curves], scene.W, scene.Ca, held=True,
                       sigmas=[np.asarray(s, dtype=float) for s in sigmas],
                       area=list(area), perimeter=list(perimeter))
    hint = "run the scene longer (its shapes relax in a few τc) and try again"
    try:
        start, marched = _march(pr, should_stop)
        st, free, samples = stationary_point(start, should_stop=should_stop)
    except RuntimeError as e:
        raise RuntimeError(f"{e}: {hint}") from None
    except Cancelled:
        return WidthScan(scene.kind, float(scene.Ca), float(scene.W), [], [],
                         time.perf_counter() - t0, "cancelled", scene.to_dict())
    samples = marched + samples
    if not st.converged:
        raise RuntimeError(f"the stationary pair near ΔX = {st.delta_x:.4f} did not converge "
                           f"(residual {st.residual:.2e}): {hint}")
    point = C.BranchPoint(float(scene.W), st.delta_x, st, free, free.unknowns_at(st))
    try:
        rate = pair_rate(point, should_stop)
    except Cancelled:
        return WidthScan(scene.kind, float(scene.Ca), float(scene.W),
                         [Sample(x, u, 0.0, 0.0, True) for x, u in sorted(samples)], [],
                         time.perf_counter() - t0, "cancelled", scene.to_dict())
    stable = stability(rate)
    zeros = [] if stable is None else [Zero(st.delta_x, resolution(free, rate) or math.inf, stable,
                                            rate)]
    return WidthScan(scene.kind, float(scene.Ca), float(scene.W),
                     [Sample(x, u, 0.0, 0.0, True) for x, u in sorted(samples)], zeros,
                     time.perf_counter() - t0, None if zeros else "the pair rate is not resolved",
                     scene.to_dict())


# ---- a whole diagram: seeded branches, and their PhaseDiagram ------------------------------

def stability(rate: float) -> bool | None:
    """Stable where dΔU/dΔX < 0; None where the rate is not resolved (not finite, or exactly
    0: the held solve's ΔU at ΔX + h below the tolerance, as at W = 20, ΔX = 45.3, Ca = 10)."""
    return bool(rate < 0) if math.isfinite(rate) and rate != 0.0 else None


def _pack(q: C.BranchPoint) -> dict:
    st = q.state
    return {"curves": [c.nodes.tolist() for c in st.curves],
            "sigmas": [s.tolist() for s in st.sigmas], "area": list(q.problem.area0),
            "perimeter": list(q.problem.perimeter0)}


DOUBLE_ZERO_STEP = 0.3
"""Largest Newton step (R) of the double-zero fallback for a fold ``refine_fold`` missed."""


def _double_zero(point: C.BranchPoint) -> C.FoldPoint | None:
    """The fold nearest a branch point by ``fold_line.fold_at`` (Newton on ΔU = ∂ΔU/∂ΔX = 0 in
    (ΔX, W) from the point's shapes held there), as a ``FoldPoint`` whose errors are
    Newton's last update; None if it does not converge or lands farther than 1 R away."""
    from . import fold_line as FL

    try:
        pr, y = C.rebased(point.problem, point.state, held=True)
        st = pr.solve(y, tol=FL.HELD_TOL)
        if not st.converged:
            return None
        f = FL.fold_at(FL.Anchor(pr, st), point.delta_x, point.W, max_step=DOUBLE_ZERO_STEP)
    except (RuntimeError, ValueError):
        return None
    if math.hypot(f.W - point.W, f.delta_x - point.delta_x) > 1.0:
        return None
    return C.FoldPoint(f.W, f.delta_x, f.updates[-1], [point], f.updates[-1])


def seeded_branches(kind: str, W: float, Ca: float, N: int, widths, *, dx_min: float,
                    dx_max: float, dx_start: float | None = None, directions=(-1.0, 1.0),
                    scene: dict | None = None, keep_states: bool = False,
                    label: str | None = None, spectra: bool = True,
                    should_stop=None) -> dict:
    """The stationary pairs at width ``W`` (``seed_width``), each branch through them followed
    in every direction of ``directions`` across [min(widths), max(widths)] (``follow_seeds``),
    its exact point at each of ``widths`` with the pair rate dΔU/dΔX (``pair_rate``) and every
    fold refined (``continuation.refine_fold``). JSON-ready: ``points`` (in continuation order
    per branch, each with ``order``, its index along the branch), ``folds`` (with ``after``,
    the order of the last point before the turn), ``branches`` (paths and why each stopped),
    the seed scan and the wall time; ``keep_states`` keeps each point's contours and tensions
    (``state``); ``spectra``: each point also gets its leading resolved shape eigenvalues
    (``shape``: ``[re, im]`` pairs, ``steady.shape_modes``) and how many grid modes were left
    out. A pair rate that fails is recorded as NaN (the point stays, unlabelled).
    ``should_stop()`` reaches the seed scan (``seed_width``); True raises
    ``solver.cancel.Cancelled`` after it (the continuation is not interrupted)."""
    import resource
    import time

    name = label or f"W{W:g}"
    t0 = time.perf_counter()
    seeds, scan = seed_width(kind, W, Ca, N, dx_min, dx_max, dx_start=dx_start, scene=scene,
                             should_stop=should_stop)
    # the seed scan ends early on a stop; the continuation after it is not to run on its seeds
    check(should_stop, "the seed scan")
    t_seed = time.perf_counter() - t0
    widths = sorted(float(w) for w in widths)
    branches = []
    for d in directions:
        found, _ = follow_seeds(seeds, [d] * len(seeds), widths, widths[0], widths[-1])
        branches += found
    points: list[dict] = []
    folds: list[dict] = []
    notes: list[str] = []
    for b, br in enumerate(branches):
        for k, (_, w, q) in enumerate(br.crossings):
            try:
                rate = pair_rate(q)
            except RuntimeError as e:
                notes.append(f"pair rate at W = {w:g}, ΔX = {q.delta_x:.4f}: {e}")
                rate = math.nan
            p = {"W": float(w), "delta_x": q.delta_x, "pair_rate": rate,
                 "stable": stability(rate), "residual": q.state.residual,
                 "resolution": resolution(q.problem, rate),
                 "branch": f"{name}:{b}", "order": k, "W_offset": q.W - float(w)}
            if spectra:
                try:
                    shapes, grid = shape_modes(q.problem, q.state)
                    p["shape"] = [[float(z.real), float(z.imag)] for z in shapes]
                    p["shape_unresolved"] = len(grid)
                except (RuntimeError, ValueError, np.linalg.LinAlgError) as e:
                    notes.append(f"shape modes at W = {w:g}, ΔX = {q.delta_x:.4f}: {e}")
            if keep_states:
                p["state"] = _pack(q)
            points.append(p)
        last: tuple[int, list] = (-2, [])  # the fold refined before, and its coarse pass
        for k in br.folds:
            f = C.refine_fold(br, k, after=last[1] if last[0] == k - 1 else None)
            last = (k, f.coarse if f is not None else [])
            if f is None:
                f = _double_zero(br.points[k])
                if f is None:
                    notes.append(f"{name}:{b}: the turn at W = {br.points[k].W:.4f} was a "
                                 "wiggle of the coarse steps (no turning point in the fine "
                                 "pass, no double zero of ΔU near it)")
                    continue
                notes.append(f"{name}:{b}: the turn at W = {br.points[k].W:.4f} was not "
                             "bracketed by refine_fold's passes; solved as a double zero of ΔU")
            after = max((j for j, (i, _, _) in enumerate(br.crossings) if i < k), default=-1)
            folds.append({"W": f.W, "W_error": f.W_error, "delta_x": f.delta_x,
                          "delta_x_error": f.delta_x_error, "branch": f"{name}:{b}",
                          "after": after, "points_fitted": len(f.points),
                          "maximum": bool(f.W >= br.points[k].W)})
    return {"name": name, "W": W, "wall_s": time.perf_counter() - t0, "seed_s": t_seed,
            "scan": scan, "seeds": [s.point.delta_x for s in seeds],
            "branches": [{"id": f"{name}:{b}", "path": [[p.W, p.delta_x] for p in br.points],
                          "folds": br.folds, "stopped": br.stopped}
                         for b, br in enumerate(branches)],
            "points": points, "folds": folds, "notes": notes,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


DUPLICATE_DX = 1e-3
"""ΔX (R) within which two parts' points at the same width are the same stationary pair (a
branch reached from two seeds). Two points of the same stability are also the same pair when
they lie within the smaller of their resolution bars: on the far branch, where the pair rate is
~1e-7/τc, the W = 20 seed and the branch followed up from W = 6 found ΔX = 45.298 ± 2.7 and
45.343 ± 2.6, and the diagram drew a one-point branch beside the long one."""


def _same_pair(p: dict, w: float, x: float, stable: bool, err: float) -> bool:
    """``diagram``'s test: is point ``p`` the known point at W ``w``, ΔX ``x`` (``stable``,
    resolution bar ``err``)? The same width, and ΔX within ``DUPLICATE_DX``, or one stability
    and ΔX within the smaller of the two bars."""
    if w != p["W"]:
        return False
    dx = abs(x - p["delta_x"])
    bar = min(err, p["resolution"] if p["resolution"] is not None else math.inf)
    return dx < DUPLICATE_DX or (stable == p["stable"] and math.isfinite(bar) and dx < bar)


def _join(keep, gone, seen: list, segment_of: dict, rates: list) -> None:
    """``diagram``'s segments ``keep`` and ``gone`` are one: a branch passed from one to the other
    with no change of stability. ``gone``'s points go to ``keep`` (``gone`` is left empty), and
    what pointed at ``gone`` points at ``keep``."""
    keep.points.extend(gone.points)
    gone.points = []
    seen[:] = [(w, x, keep.id if k == gone.id else k, st, e) for w, x, k, st, e in seen]
    for key, k in segment_of.items():
        if k == gone.id:
            segment_of[key] = keep.id
    for r in rates:
        if r["branch"] == gone.id:
            r["branch"] = keep.id


def diagram(parts: list[dict], kind: str, Ca: float, wall_time_s: float = 0.0,
            scene: dict | None = None):
    """The ``PhaseDiagram`` of ``seeded_branches`` parts of one (kind, Ca): per width a
    ``WidthScan`` of its stationary pairs (the seed widths with their held Newton scans as
    samples), branches of one stability each (the followed branches cut where the pair rate
    changes sign: at their folds), the folds, and every point's pair rate in ``eigenvalues``.
    A point another part (or branch) found already (same width, ΔX within ``DUPLICATE_DX``, or
    of the same stability within the smaller of the two resolution bars) is left out, and the
    branch goes on in the segment that holds it."""
    from .branches import Branch, Sample, WidthScan, Zero, width_order
    from .folds import Fold
    from .phase_diagram import PhaseDiagram

    seen: list[tuple[float, float, int, bool, float]] = []  # W, ΔX, its segment, stable, bar
    branches: list[Branch] = []
    segment_of: dict[tuple[str, int], int] = {}
    zeros: dict[float, list] = {}
    rates = []
    for part in parts:
        by_branch: dict[str, list[dict]] = {}
        for p in part["points"]:
            by_branch.setdefault(p["branch"], []).append(p)
        for bid, pts in by_branch.items():
            current = None
            for p in sorted(pts, key=lambda r: r["order"]):
                if p["stable"] is None:
                    continue
                known = next((k for w, x, k, st, e in seen if _same_pair(p, w, x, st, e)), None)
                if known is not None:  # its fold may still be this part's to refine
                    segment_of[(bid, p["order"])] = known
                    # the branch goes on in that segment: from the W = 6 seed, the branch
                    # followed up in W started a segment of its own after the seed's point, and
                    # the diagram's longest branch had a gap between W = 6 and 7
                    on = branches[known] if branches[known].stable == p["stable"] else None
                    if on is not None and current is not None and current is not on \
                            and current.stable == on.stable:
                        # and the segment it has come along is that one too: from the W = 11
                        # seed, the drops' stable branch reached the W = 10.5 seed's points
                        # after one point of its own, which stayed a branch apart
                        _join(on, current, seen, segment_of, rates)
                    current = on
                    continue
                err = p["resolution"] if p["resolution"] is not None else math.inf
                if current is None or current.stable != p["stable"]:
                    current = Branch(len(branches), p["stable"], [])
                    branches.append(current)
                current.points.append((p["W"], p["delta_x"], err))
                seen.append((p["W"], p["delta_x"], current.id, p["stable"], err))
                segment_of[(bid, p["order"])] = current.id
                zeros.setdefault(p["W"], []).append(
                    Zero(p["delta_x"], err, p["stable"], p["pair_rate"]))
                rates.append({"W": p["W"], "delta_x": p["delta_x"], "pair_rate": p["pair_rate"],
                              "branch": current.id,
                              **({"shape": p["shape"]} if "shape" in p else {})})
    renumber: dict[int, int] = {}
    for b in [b for b in branches if b.points]:  # the segments joined into others are empty
        renumber[b.id] = b.id = len(renumber)
        b.points.sort()
    branches = [b for b in branches if b.points]
    segment_of = {key: renumber[k] for key, k in segment_of.items()}
    for r in rates:
        r["branch"] = renumber[r["branch"]]
    folds: list[Fold] = []
    for part in parts:
        for f in part["folds"]:
            a = segment_of.get((f["branch"], f["after"]))
            c = segment_of.get((f["branch"], f["after"] + 1))
            if a is None or c is None or branches[a].stable == branches[c].stable:
                continue
            st, un = (a, c) if branches[a].stable else (c, a)
            if any(abs(g.W - f["W"]) < 1e-3 and {g.stable_branch, g.unstable_branch} == {st, un}
                   for g in folds):
                continue  # the same fold reached from two seeds
            folds.append(Fold(f["W"], f["W_error"], f["delta_x"], f["delta_x_error"], st, un,
                              "below" if f["maximum"] else "above"))
    seed_scans = {float(part["W"]): part["scan"] for part in parts}
    scans = [WidthScan(kind, Ca, W, [Sample(x, u, 0.0, 0.0, True)
                                     for x, u in seed_scans.get(W, [])],
                       sorted(zs, key=lambda z: z.delta_x), 0.0)
             for W, zs in sorted(zeros.items())]
    for W, scan in seed_scans.items():
        if W not in zeros:
            scans.append(WidthScan(kind, Ca, W, [Sample(x, u, 0.0, 0.0, True) for x, u in scan],
                                   [], 0.0))
    return PhaseDiagram(kind, Ca, sorted(scans, key=width_order), branches, folds,
                        wall_time_s, scene or {}, eigenvalues=rates)
