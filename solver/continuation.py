"""Branches of stationary pairs followed in the channel width W by pseudo-arclength continuation
(docs/steady.md, "Continuation"), through their folds without bisection.

A branch is a curve in the (W, ΔX) plane. From two points, the secant gives the tangent
``t = (t_W, t_X)``; the predictor is a step ``ds`` along it, and the corrector solves the free
steady equations (``steady.SteadyProblem``, ΔU = 0) together with

    t_W (W − W_pred) + t_X (ΔX − ΔX_pred) = 0

for the unknowns and W (``ArclengthSystem``). At a fold (a turning point in W) the branch is
locally vertical, ΔX parametrises it, and this system stays regular where the free problem at
fixed W is singular. A fold is where dW/ds changes sign; ``refine_fold`` fits the branch's
W(ΔX) near it and returns the turning point.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import steady
from .greens import kernels
from .steady import SteadyProblem, SteadyState

STEP_START = 0.25
"""First arclength step (R, in the (W, ΔX) plane)."""
STEP_MAX = 1.0
"""Largest arclength step (R): the predictor is linear, and a branch bends over ~1 R."""
STEP_MIN = 1e-3
"""Smallest arclength step before the continuation stops and says why."""
FOLD_DW_MIN = 1e-6
"""Smallest change of W (R) between two branch points that says which way W moves: a fold is
a turn against the last such change. On a branch left unresolved (the W = 20 far branch near
ΔX = 45, where ΔU stays below 1e-7 over several R) W wanders by ~1e-8 from point to point, and
those flips were taken for a fold at W = 19.99999999; the closest real turns of the Ca = 10
diagram (the S-shaped wiggle near W = 3.6) move W by ≥ 1e-4 a step. Such steps do not cross a
width either: the far branch, wandering about W = 20, gave the same point at W = 20 twice."""
CORRECTOR_ITERATIONS = 8
"""Newton iterations a corrector may take before the step is halved."""
CONTACT_GAP = 0.2
"""Smallest gap (R) between the two contours a branch is followed to: the held-relaxation
scans stop where the pairs touch too, and closer the near-singular quadrature between the
particles needs more nodes than N = 64 gives (two node spacings of ~0.1 R)."""
FOLD_STEP = 0.02
"""Arclength step (R) of the dense pass through a fold that ``refine_fold`` fits."""


@dataclass
class BranchPoint:
    """A converged stationary pair on a branch: width, ΔX, the state, the problem and its
    unknowns there."""

    W: float
    delta_x: float
    state: SteadyState
    problem: SteadyProblem
    y: np.ndarray


@dataclass
class FollowedBranch:
    """``points`` in continuation order, the exact ``at_widths`` points (W → point), the same
    in continuation order (``crossings``: ``(i, W, point)``, i the index of the point before
    it), the folds passed (indices i with the turning point between points i − 1, i, i + 1)
    and why it stopped."""

    points: list[BranchPoint]
    at_widths: dict = field(default_factory=dict)
    crossings: list = field(default_factory=list)
    folds: list[int] = field(default_factory=list)
    stopped: str = ""


def rebased(problem: SteadyProblem, state: SteadyState, held: bool = False,
            shift: float = 0.0, W: float | None = None) -> tuple[SteadyProblem, np.ndarray]:
    """A problem about ``state``'s contours (particle 1 moved by ``shift`` along x1, at width
    ``W`` if given) and its unknowns there."""
    pr = steady.problem_about(problem, state, held, shift)
    if W is not None:
        pr = pr.with_width(W)
    return pr, pr.unknowns_at(state)


def contour_gap(curves) -> float:
    """The smallest distance between the nodes of the two contours (R)."""
    out = np.empty(curves[0].N)
    kernels.min_distance(np.ascontiguousarray(curves[0].nodes),
                         np.ascontiguousarray(curves[1].nodes), out)
    return float(out.min())


def _delta_x(curves) -> float:
    return float(curves[0].centroid[0] - curves[1].centroid[0])


class ArclengthSystem:
    """The corrector's system in ``z = (y, W)``: the free steady equations of ``base`` at width
    W, and the arclength row (module docstring), for ``steady.newton``."""

    def __init__(self, base: SteadyProblem, tangent: tuple[float, float],
                 predicted: tuple[float, float]):
        if base.layout.held:
            raise ValueError("continuation follows free stationary pairs (held=False)")
        self.base = base
        self.tW, self.tX = tangent
        self.Wp, self.Xp = predicted
        self._cache: dict = {}

    def _problem(self, W: float) -> SteadyProblem:
        pr = self._cache.get(W)
        if pr is None:
            self._cache = {W: self.base.with_width(W)}  # one width at a time is enough
            pr = self._cache[W]
        return pr

    def residual(self, z: np.ndarray, with_parts: bool = False):
        y, W = z[:-1], float(z[-1])
        pr = self._problem(W)
        F, parts = pr.residual(y, with_parts=True)
        a = self.tW * (W - self.Wp) + self.tX * (_delta_x(parts[0]) - self.Xp)
        G = np.append(F, a)
        return (G, (F, parts)) if with_parts else G

    def preconditioner(self, z: np.ndarray, parts) -> np.ndarray:
        y, W = z[:-1], float(z[-1])
        F, inner = parts
        pr = self._problem(W)
        P = pr.preconditioner(y, inner)
        h = 1e-6 * max(1.0, W)
        F_W = (self.base.with_width(W + h).residual(y) - F) / h
        L = pr.layout
        grad = np.zeros(len(y))
        for p, sign in ((0, 1.0), (1, -1.0)):
            grad[L.x(p)] = sign * inner[0][p].centroid_x1_gradient()
        n = len(y)
        B = np.zeros((n + 1, n + 1))
        B[:n, :n] = P
        B[:n, n] = F_W
        B[n, :n] = self.tX * grad
        B[n, n] = self.tW
        return B

    def _jv(self, z: np.ndarray, G: np.ndarray, P: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Central differences along v's W part and ``SteadyProblem.nonlinear_part`` of the
        rest (``steady.directional``, as ``SteadyProblem._jv``), ``P`` for the rest."""
        nl = np.zeros_like(v)
        nl[:-1] = self.base.nonlinear_part(v[:-1])
        nl[-1] = v[-1]
        out = P @ (v - nl)
        return out + steady.directional(self.residual, z, nl) if nl.any() else out

    def jacobian(self, z, F, parts):  # pragma: no cover - the corrector is Krylov only
        raise NotImplementedError("the arclength corrector uses the Krylov solver")


def _start_from(point: BranchPoint, delta_x: float, W: float):
    """The problem and unknowns to start a solve at ``(W, delta_x)`` from ``point``: its own,
    with particle 1 moved rigidly to ``delta_x`` (ΔX = c0 − c1)."""
    pr, y = point.problem.moved(-(delta_x - point.delta_x), point.y)
    # the frames follow the centre-line speed of the new width, Ca·W²/4 (paper Eq. (18))
    L = pr.layout
    frames = slice(L.start(L.n), L.size)
    y[frames] += 0.25 * pr.Ca * (W * W - float(pr.W) ** 2)
    return pr.with_width(W), y


def _point(pr: SteadyProblem, y: np.ndarray, history) -> BranchPoint:
    st = pr._state(y, history, True, [])
    return BranchPoint(float(pr.W or math.inf), st.delta_x, st, pr, y)


def _guess(point: BranchPoint, other: BranchPoint | None, ds: float, tangent, y: np.ndarray):
    """The predictor's unknowns a step ``ds`` along ``tangent`` from ``point``: on the secant
    through ``point`` and ``other`` (shapes, tensions, multipliers and frame speed all
    extrapolated, or interpolated when ``other`` lies ahead), else ``y`` (``point``'s own with
    particle 1 moved rigidly). From the rigid guess, whose tensions and shapes are those of the
    last point, the Ca = 10 correctors spent 2–5 damped Newton steps before converging
    quadratically (profiled: the inextensibility rows held the residual's maximum)."""
    if other is None or other.y.shape != point.y.shape:
        return y
    d = (other.W - point.W, other.delta_x - point.delta_x)
    n = math.hypot(*d)
    if n == 0.0:
        return y
    s = math.copysign(ds / n, d[0] * tangent[0] + d[1] * tangent[1])
    return point.y + s * (other.y - point.y)


def _correct(point: BranchPoint, tangent, ds: float, other: BranchPoint | None = None):
    """One predictor–corrector step from ``point``: the new point (or None) and the corrector's
    iterations. ``other``: the point whose secant with ``point`` is ``tangent`` (``_guess``)."""
    Wp = point.W + ds * tangent[0]
    Xp = point.delta_x + ds * tangent[1]
    base, y = _start_from(point, Xp, Wp)
    y = _guess(point, other, ds, tangent, y)
    system = ArclengthSystem(base, tangent, (Wp, Xp))
    z, history, ok, _ = steady.newton(system, np.append(y, Wp), steady.RESIDUAL_TOL,
                                      CORRECTOR_ITERATIONS)
    if not ok:
        return None, len(history)
    return _point(base.with_width(float(z[-1])), z[:-1], history), len(history)


WIDTH_ACCEPT = 1e-5
"""Largest miss of W (R) ``solve_at_width`` accepts from tries that no longer close in. A
corrector's residual of 1e-9 leaves W at ~1e-8 where the pair mode is resolved and at 1e-7 to
1e-5 on the far branch (pair rates ~1e-7/τc); there the secant tries wandered about W instead of
hitting 1e-8, and the diagram lost points (W = 13.5 and 18 at Ca = 10). On those branches
|dΔX/dW| ≤ 4, so such a point's ΔX is off by ≤ 4e-5 R, below the bars of its branch (≥ 0.2 R);
the diagram's points carry their offset (``W_offset``)."""


WIDTH_TOL = 1e-8
"""Miss of W (R) at which ``solve_at_width`` stops trying, whatever the branch's slope."""
WIDTH_TOL_DX = 1e-6
"""Error of ΔX (R) that a miss of W implies, ``|miss · dΔX/dW|`` along the last chord, at which
``solve_at_width`` stops trying: 10× below the smallest N-convergence bar of the Ca = 10
diagram (1.1e-5 R, W = 3). The tries close in quadratically (misses of ~1e-3, 1e-5, 1e-8 R, then
the correctors' noise), and those below ~1e-5 only moved the point along its own branch, by less
than this."""


def solve_at_width(point: BranchPoint, tangent, W: float, tol: float = WIDTH_TOL,
                   max_tries: int = 6, other: BranchPoint | None = None,
                   accept: float = WIDTH_ACCEPT,
                   tol_dx: float = WIDTH_TOL_DX) -> BranchPoint | None:
    """The branch's point at width ``W``: a corrector from ``point`` along ``tangent`` with the
    step that reaches ``W`` on the tangent, then, until the corrected width is ``W`` to ``tol``
    or the ΔX the miss implies along the last chord is below ``tol_dx`` (``WIDTH_TOL_DX``),
    correctors from the last try along the secant through the last two, each guessed on that
    secant (``_guess``; the first on the secant to ``other`` if given). The first misses ``W``
    by the branch's bend over the step; each next one starts that much closer, along a direction
    closer to the local tangent. When a try misses by no less than the best so far, W is at the
    correctors' noise: the best try is returned if it misses by ≤ ``accept``
    (``WIDTH_ACCEPT``), else None. (Tries all from ``point``, with the step found by the secant
    method, each took a whole corrector; the secant from ``point`` to the last try, 5.4
    correctors a width in the W = 6 seed's part, converged only linearly. A corrector on the
    hyperplane W = const, ΔX free, crawled: the pair mode is soft, the system near-singular,
    and GMRES took hundreds of iterations: docs/steady.md, "Continuation".)"""
    base, t, best = point, tangent, None
    for _ in range(max_tries):
        if abs(t[0]) < 1e-12:
            break
        new, _ = _correct(base, t, (W - base.W) / t[0], other)
        if new is None:
            break
        miss = abs(new.W - W)
        if miss <= tol:
            return new
        # two tries closer than 1e-7: their secant is round-off; keep the last direction
        moved = math.hypot(new.W - base.W, new.delta_x - base.delta_x) > 1e-7
        chord = _chord(base, new) if moved else t
        if miss <= accept and miss * abs(chord[1]) <= tol_dx * abs(chord[0]):
            return new
        if best is not None and miss >= abs(best.W - W):
            break
        best = new
        if moved:
            t, other = chord, base
        base = new
    return best if best is not None and abs(best.W - W) <= accept else None


def _chord(a: BranchPoint, b: BranchPoint) -> tuple[float, float]:
    d = (b.W - a.W, b.delta_x - a.delta_x)
    n = math.hypot(*d)
    return (d[0] / n, d[1] / n)


def at_width_between(b: BranchPoint, new: BranchPoint, tangent, W: float, depth: int = 3):
    """``solve_at_width`` for a width between two consecutive branch points: from ``b`` along
    their chord, guessed between them, else from ``new`` looking back with ``new``'s own shapes,
    else from a point corrected halfway (``depth`` times). ``tangent``: the branch's direction
    at ``b``, for the halfway point."""
    p = solve_at_width(b, _chord(b, new), W, other=new)
    if p is not None:
        return p
    p = solve_at_width(new, _chord(new, b), W)
    if p is not None or depth == 0:
        return p
    mid, _ = _correct(b, tangent, 0.5 * math.hypot(new.W - b.W, new.delta_x - b.delta_x))
    if mid is None:
        return None
    t = _chord(b, mid)
    if min(b.W, mid.W) < W <= max(b.W, mid.W):
        return at_width_between(b, mid, t, W, depth - 1)
    return at_width_between(mid, new, t, W, depth - 1)


GRADIENT_STEP = 0.01
"""Step (R) of the held solves whose ΔU gives ``du_gradient``."""


def held_du(point: BranchPoint, W: float, delta_x: float) -> float:
    """ΔU of the pair held at ``delta_x`` in a channel of width ``W``, from ``point``'s shapes."""
    pr, y = rebased(point.problem, point.state, held=True,
                    shift=-(delta_x - point.delta_x), W=W)
    st = pr.solve(y)
    if not st.converged:
        raise RuntimeError(f"held solve at W = {W:g}, ΔX = {delta_x:.4f} did not converge "
                           f"(residual {st.residual:.2e})")
    return st.delta_u


def du_gradient(point: BranchPoint, h: float = GRADIENT_STEP) -> tuple[float, float]:
    """(∂ΔU/∂W, ∂ΔU/∂ΔX) at a stationary point (ΔU = 0 there), by held solves at W + h and at
    ΔX + h: the branch's tangent is normal to it, and ∂ΔU/∂ΔX is the pair mode's rate."""
    return (held_du(point, point.W + h, point.delta_x) / h,
            held_du(point, point.W, point.delta_x + h) / h)


def start_point(problem: SteadyProblem, state: SteadyState) -> BranchPoint:
    """A branch's first point: ``state`` (a converged free stationary pair of ``problem``),
    re-based on its own contours and converged again there."""
    pr, y = rebased(problem, state)
    y, history, ok, _ = steady.newton(pr, y, steady.RESIDUAL_TOL, steady.MAX_NEWTON)
    if not ok:
        raise RuntimeError(f"the stationary pair at W = {problem.W:g} did not converge again "
                           f"about its own contours (residual {history[-1]:.2e})")
    return _point(pr, y, history)


def follow_branch(start: BranchPoint, direction: float, W_min: float, W_max: float, *,
                  widths=(), ds: float = STEP_START, ds_max: float = STEP_MAX,
                  max_points: int = 400) -> FollowedBranch:
    """Follow the branch through ``start`` with W first moving in ``direction`` (±1) until W
    leaves [W_min, W_max], the step falls below ``STEP_MIN`` or ``max_points``; at each width
    of ``widths`` the branch crosses, the exact point there (``solve_at_width``)."""
    out = FollowedBranch([start])
    gW, gX = du_gradient(start)
    norm = math.hypot(gW, gX)
    tangent = (gX / norm, -gW / norm)
    if tangent[0] * direction < 0:
        tangent = (-tangent[0], -tangent[1])
    first, _ = _correct(start, tangent, 0.2 * ds)
    if first is None:
        out.stopped = f"no first step from W = {start.W:g}"
        return out
    out.points.append(first)
    targets = sorted(float(w) for w in widths)
    heading = math.copysign(1.0, first.W - start.W) if abs(first.W - start.W) > FOLD_DW_MIN \
        else 0.0  # which way W last moved by more than FOLD_DW_MIN (0: not yet)
    while len(out.points) < max_points:
        a, b = out.points[-2], out.points[-1]
        tangent = _chord(a, b)
        new, iterations = _correct(b, tangent, ds, a)
        if new is None:
            ds *= 0.5
            if ds < STEP_MIN:
                out.stopped = (f"the corrector failed at W = {b.W:.4f}, ΔX = {b.delta_x:.4f} "
                               f"with steps down to {STEP_MIN:g}")
                break
            continue
        moved = abs(new.W - b.W) > FOLD_DW_MIN  # else the step says nothing about W
        if moved:
            if heading and (new.W - b.W) * heading < 0:
                out.folds.append(len(out.points) - 1)
            heading = math.copysign(1.0, new.W - b.W)
        for w in targets:
            if moved and min(b.W, new.W) < w <= max(b.W, new.W):
                p = at_width_between(b, new, tangent, w)
                if p is not None:
                    out.at_widths.setdefault(w, []).append(p)
                    out.crossings.append((len(out.points) - 1, w, p))
                else:
                    out.at_widths.setdefault(w, [])
        if start.W in targets and len(out.points) == 2:
            out.at_widths.setdefault(start.W, []).append(start)
            out.crossings.insert(0, (0, start.W, start))
        out.points.append(new)
        if not (W_min <= new.W <= W_max):
            out.stopped = f"left [{W_min:g}, {W_max:g}] at W = {new.W:.4f}"
            break
        gap = contour_gap(new.state.curves)
        if gap < CONTACT_GAP:
            out.stopped = (f"the particles are {gap:.3f} R apart at W = {new.W:.4f}, "
                           f"ΔX = {new.delta_x:.4f} (below {CONTACT_GAP:g} R the quadrature "
                           "between them is not resolved at this N)")
            break
        if iterations <= 5:  # the initial residual and up to four steps
            ds = min(ds_max, 1.5 * ds)
    else:
        out.stopped = f"{max_points} points"
    return out


@dataclass
class FoldPoint:
    """The turning point of a branch in W: ``W``, ``delta_x``, ``W_error`` and
    ``delta_x_error`` (the changes between a quadratic and a cubic fit of the dense points
    around it)."""

    W: float
    delta_x: float
    W_error: float
    points: list[BranchPoint]
    delta_x_error: float = math.nan
    coarse: list[BranchPoint] = field(default_factory=list)
    """The coarse pass that bracketed the turn (``refine_fold``'s ``after`` for the next one)."""


def _pass(start: BranchPoint, tangent, step: float, past: int, max_steps: int, sign: float):
    """Correctors from ``start`` with arclength steps ``step`` until ``past`` points beyond the
    extreme of ``sign``·W (or ``max_steps``): the points, and whether W turned. The sign names
    the turn sought: in an S-shaped wiggle a maximum and a minimum of W lie a few steps apart,
    and the farthest |W − W_start| of a pass can be either; a pass that first goes over the
    other turn goes on to this one."""
    pts, p, prev = [start], start, None
    for _ in range(max_steps):
        new, _ = _correct(p, tangent, step, prev)
        if new is None:
            break
        tangent = _chord(p, new)
        pts.append(new)
        p, prev = new, p
        far = sign * (np.array([q.W for q in pts]) - pts[0].W)
        k = int(np.argmax(far))
        if k > 0 and len(pts) - 1 - k >= past:  # k = 0: W went the other way first
            return pts, True
    return pts, False


COARSE_FOLD_ERROR = 1e-5
"""``refine_fold`` keeps the fit of its coarse pass, without the dense one, when the quadratic's
and the cubic's turning points there agree to this in W (ten times below issue 14's |ΔW| ≤ 1e-4);
near contact a corrector costs ~1 s, and the dense passes took 97 s of the W = 2 seed's part of
the Ca = 10 diagram (profiled)."""


def _fit_turn(pts: list[BranchPoint], half: int, sign: float) -> FoldPoint | None:
    """W(ΔX) fitted by least squares on the ≤ 2·``half`` + 1 points of ``pts`` around its
    extreme of ``sign``·W: the quadratic's vertex, with the change to the cubic's turning point
    as the error; None with fewer than 5 points there or the extreme within 2 of the start."""
    Ws = np.array([q.W for q in pts])
    Xs = np.array([q.delta_x for q in pts])
    k = int(np.argmax(sign * (Ws - Ws[0])))
    sel = slice(max(0, k - half), k + half + 1)
    if k < 2 or len(Ws[sel]) < 5:
        return None
    x0 = Xs[k]
    c2 = np.polyfit(Xs[sel] - x0, Ws[sel], 2)
    c3 = np.polyfit(Xs[sel] - x0, Ws[sel], 3)
    xv = -c2[1] / (2.0 * c2[0])
    Wv = float(np.polyval(c2, xv))
    # the cubic's turning point nearest the quadratic's
    roots = np.roots(np.polyder(c3))
    roots = roots[np.isreal(roots)].real
    x3 = float(roots[np.argmin(np.abs(roots - xv))]) if len(roots) else xv
    W3 = float(np.polyval(c3, x3))
    return FoldPoint(Wv, float(x0 + xv), abs(W3 - Wv), pts, abs(x3 - xv))


def refine_fold(branch: FollowedBranch, fold: int, step: float = FOLD_STEP,
                after: list[BranchPoint] | None = None) -> FoldPoint | None:
    """The turning point of ``branch`` near its point ``fold`` (an index of ``branch.folds``):
    a pass with an eighth of the coarse step brackets the extreme of W; unless its points fit
    to ``COARSE_FOLD_ERROR`` (``_fit_turn``), a second one through it with arclength steps of
    ``step``, and the fit on the 13 points around the extreme. None if W does not turn (a wiggle
    of the coarse steps, not a fold).

    ``after``: the coarse pass of the turn just before this one on the branch (``coarse`` of its
    ``FoldPoint``), which ends a few points past that turn. The pass then goes on from its last
    point instead of from the coarse point before this turn, which lies before the other turn
    too: in the S-shaped wiggle of the Ca = 10 diagram near W = 3.6 the second pass went over
    the first turn again, 5 of its 12 correctors (400 of the W = 2 part's 8470 residuals). If
    ``after``'s points no longer move towards this turn at their end (it lay within them), the
    pass is made as without."""
    a, b = branch.points[fold - 1], branch.points[fold]
    dW, dX = b.W - a.W, b.delta_x - a.delta_x
    norm = math.hypot(dW, dX)
    sign = 1.0 if dW > 0 else -1.0  # the turn after a rise in W is a maximum
    turned = False
    if after is not None and len(after) >= 2 and sign * (after[-1].W - after[-2].W) > 0:
        coarse, turned = _pass(after[-1], _chord(after[-2], after[-1]), norm / 8.0, 3, 24,
                               sign)
    if not turned:
        coarse, turned = _pass(a, (dW / norm, dX / norm), norm / 8.0, 3, 24, sign)
    if not turned:
        return None
    fit = _fit_turn(coarse, 3, sign)
    if fit is None or fit.W_error > COARSE_FOLD_ERROR:
        k = int(np.argmax(sign * (np.array([q.W for q in coarse]) - coarse[0].W)))
        s0, s1 = coarse[max(0, k - 2)], coarse[max(0, k - 2) + 1]
        pts, turned = _pass(s0, _chord(s0, s1), step, 6, 200, sign)
        fit = _fit_turn(pts, 6, sign) if turned else None
    if fit is not None:
        fit.coarse = coarse
    return fit
