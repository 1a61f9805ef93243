"""The fold line W_c(Ca): the saddle-node folds of the stationary-pair branches followed in a
second parameter, the capillary number (docs/steady.md, "The fold line").

At fixed Ca a fold is a double zero of the held pair's relative velocity ΔU(ΔX; W, Ca): the two
conditions

    G1 = ΔU(ΔX, W, Ca) = 0,    G2 = ∂ΔU/∂ΔX (ΔX, W, Ca) = 0

in the unknowns (ΔX, W), solved by Newton (``fold_at``). With Ca free they define a curve in
(ΔX, W, c = ln Ca), followed by pseudo-arclength continuation (``follow_fold_line``): where two
folds meet and annihilate (a cusp of the (Ca, W) diagram) the curve turns in c, dc/ds changes
sign, and the continuation passes through and reports it. Every value of ΔU is a held Newton
solve of ``steady.SteadyProblem`` (residual ≤ ``HELD_TOL``); ∂ΔU/∂ΔX and ∂²ΔU/∂ΔX² come from
central differences over ±``steady.PAIR_DX`` (three solves), the W and c columns of the
Jacobian from one-sided differences (three solves each).

A point's W is second-order insensitive to the O(h²) error of G2 (the branch is flat in W
there), so W_c is accurate to O(h⁴) in the difference step while ΔX_c is to O(h²).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import steady
from .continuation import CONTACT_GAP, contour_gap
from .curve import Curve, fourier_resample
from .intersections import curves_cross
from .steady import SteadyProblem, SteadyState

HELD_TOL = 1e-10
"""Residual of the held solves behind G: their ΔU noise (~HELD_TOL·V) over the difference
step enters G2 and the curvature ΔU''. Measured at the Ca = 10 fold from a pair held 0.3 R and
0.2 R away: G and ΔU'' identical to all digits at 1e-11, 1e-10 and 1e-9 (Newton lands far below
the tolerance); at 1e-8 ΔU'' moved by 7e-4 relative and G2 by 2.8e-7. 1e-10 keeps a margin."""
PARAM_STEP = 0.01
"""Forward-difference step of the W (R) and ln Ca columns of the Jacobian."""
NEWTON_TOL = 1e-7
"""Newton update (in ΔX and W, R; and in ln Ca) below which a fold point has converged."""
NEWTON_MAX = 8
"""Newton iterations a fold point may take."""
NOISE_FLOOR = 10.0
"""|ΔU| (in HELD_TOL·V) at or below which a corrector has converged even if its update has
not reached NEWTON_TOL: near a turn in Ca the fold line's Jacobian has a small singular value
(1e-3 against 0.6 for drops at Ca = 0.65) and amplifies the solves' noise into updates of
~1e-7 that never contract."""
STEP_START = 0.1
"""First arclength step along the fold line (in (ΔX, W, ln Ca), R and 1)."""
STEP_MAX = 0.4
"""Largest arclength step: Ca changes by at most e^0.4 = 1.5× per point."""
STEP_MIN = 0.005
"""Smallest arclength step before the continuation stops and says why."""
CHORD_MAX = 10
"""Chord iterations a corrector may take before the step is halved."""
GROW_ITERATIONS = 6
"""Chord iterations to NEWTON_TOL at or below which the next step is 1.5× longer (the chord
iteration contracts by ~10× per iteration: 5-6 iterations measured from steps of 0.1)."""


@dataclass
class Anchor:
    """A held solve to start the next ones from: its problem and state, at (ΔX, W, Ca)."""

    problem: SteadyProblem
    state: SteadyState

    @property
    def delta_x(self) -> float:
        return self.state.delta_x

    @property
    def W(self) -> float:
        return float(self.problem.W or math.inf)

    @property
    def Ca(self) -> float:
        return self.problem.Ca

    def resampled(self, N: int) -> Anchor:
        """The same pair on ``N`` nodes per contour (Fourier interpolation of the contours and
        tensions), solved again there: the N-convergence check of a fold."""
        st, pr = self.state, self.problem
        curves = [Curve(fourier_resample(c.nodes, N, axis=0)) for c in st.curves]
        sigmas = [fourier_resample(s, N, axis=0) if s.size else s for s in st.sigmas]
        out = SteadyProblem(pr.kind, curves, pr.W, pr.Ca, held=True, sigmas=sigmas,
                            kernel_tol=pr.greens.tol, area=list(pr.area0),
                            perimeter=list(pr.perimeter0))
        y = out.unknowns_at(st)
        new = out.solve(y, tol=HELD_TOL)
        if not new.converged:
            raise RuntimeError(f"the pair at ΔX = {st.delta_x:.4f} did not converge on N = {N} "
                               f"nodes (residual {new.residual:.2e})")
        return Anchor(out, new)


def held_at(anchor: Anchor, delta_x: float, W: float, Ca: float,
            tol: float = HELD_TOL) -> Anchor:
    """The pair held at ``delta_x`` in a channel of width ``W`` at capillary number ``Ca``,
    Newton from ``anchor``'s shapes and tensions with particle 1 moved rigidly, and its frame
    velocities scaled to the new flow (the imposed flow is ∝ Ca, its centre-line speed
    Ca·W²/4, paper Eq. (18)). Raises ``ValueError`` (naming the value) for a width or Ca that
    is not positive and finite, shapes that do not fit between the walls or contours that
    overlap, and ``RuntimeError`` if the solve does not converge."""
    if not (math.isfinite(W) and W > 0.0):
        raise ValueError(f"W = {W} must be a finite channel width (R): a fold is a turning "
                         "point in W")
    if not (math.isfinite(Ca) and Ca > 0.0):
        raise ValueError(f"Ca = {Ca} must be positive and finite")
    a = anchor
    pr = steady.problem_about(a.problem, a.state, True, shift=-(delta_x - a.delta_x), W=W,
                              Ca=Ca)
    curves = pr.refs
    reach = max(float(np.abs(c.nodes[:, 1]).max()) for c in curves)
    if reach >= 0.5 * W:
        raise ValueError(f"W = {W:.4g} is too narrow for these shapes: they reach |y| = "
                         f"{reach:.4g}, the walls are at ±{0.5 * W:.4g}")
    if curves_cross(curves[0], curves[1]):
        raise ValueError(f"the contours overlap when held at ΔX = {delta_x:.4f}: hold them "
                         "farther apart")
    y = pr.unknowns_at(a.state)
    L = pr.layout
    for p in range(L.n):
        y[L.frame(p)] = a.state.U[p] * Ca / a.Ca + 0.25 * Ca * (W * W - a.W * a.W)
    st = pr.solve(y, tol=tol)
    if not st.converged:
        raise RuntimeError(f"held solve at ΔX = {delta_x:.4f}, W = {W:.4f}, Ca = {Ca:.4g} did "
                           f"not converge (residual {st.residual:.2e})")
    return Anchor(pr, st)


@dataclass
class Conditions:
    """G = (ΔU, ∂ΔU/∂ΔX) at one (ΔX, W, Ca), the curvature ∂²ΔU/∂ΔX², and the central solve."""

    G: np.ndarray
    curvature: float
    centre: Anchor


def conditions(anchor: Anchor, delta_x: float, W: float, Ca: float,
               h: float = steady.PAIR_DX) -> Conditions:
    """The fold conditions at (``delta_x``, ``W``, ``Ca``) from three held solves at ΔX and
    ΔX ± ``h``."""
    c = held_at(anchor, delta_x, W, Ca)
    up = held_at(c, delta_x + h, W, Ca).state.delta_u
    down = held_at(c, delta_x - h, W, Ca).state.delta_u
    u0 = c.state.delta_u
    return Conditions(np.array([u0, (up - down) / (2.0 * h)]), (up - 2.0 * u0 + down) / (h * h),
                      c)


@dataclass
class FoldLinePoint:
    """A fold: ``Ca``, ``W``, ``delta_x``, the curvature ΔU'' there (its sign says which side
    the two branches are on), |G| at the last iterate, Newton's update history, and the central
    held solve (the anchor of the next point)."""

    Ca: float
    W: float
    delta_x: float
    curvature: float
    G: np.ndarray
    updates: list[float]
    anchor: Anchor
    dW_dc: float = math.nan  # dW/d ln Ca along the line

    @property
    def q(self) -> np.ndarray:
        return np.array([self.delta_x, self.W, math.log(self.Ca)])


def _columns(anchor: Anchor, q: np.ndarray, cond: Conditions) -> np.ndarray:
    """The 2×3 Jacobian of G in (ΔX, W, ln Ca) at ``q``: the ΔX column from ``cond``'s
    curvature, the others by forward differences of ``PARAM_STEP``."""
    x, W, c = (float(v) for v in q)
    J = np.empty((2, 3))
    J[:, 0] = (cond.G[1], cond.curvature)
    for j in (1, 2):
        for h in (PARAM_STEP, -PARAM_STEP):  # backwards where the forward point has no solve
            e = np.zeros(3)
            e[j] = h
            try:
                G = conditions(cond.centre, x + e[0], W + e[1], math.exp(c + e[2])).G
            except (RuntimeError, ValueError):
                if h < 0:
                    raise
                continue
            J[:, j] = (G - cond.G) / h
            break
    return J


def _settled(cond: Conditions, h: float = steady.PAIR_DX) -> bool:
    """|G| at the held solves' noise floor (``NOISE_FLOOR``·HELD_TOL·V on ΔU, over h on its
    slope): further updates are noise amplified by the fold's small singular value."""
    v = NOISE_FLOOR * HELD_TOL * cond.centre.problem.V
    return bool(abs(cond.G[0]) <= v and abs(cond.G[1]) <= v / h)


def fold_at(anchor: Anchor, delta_x: float, W: float, Ca: float | None = None,
            max_step: float = 1.0) -> FoldLinePoint:
    """The fold nearest (``delta_x``, ``W``) at the capillary number ``Ca`` (default the
    anchor's): Newton on (ΔX, W) with the Jacobian recomputed each iteration, steps capped at
    ``max_step`` (R). Raises ``RuntimeError`` if it does not converge in ``NEWTON_MAX``."""
    Ca = anchor.Ca if Ca is None else float(Ca)
    q = np.array([delta_x, W, math.log(Ca)])
    updates: list[float] = []
    a = anchor
    for _ in range(NEWTON_MAX):
        cond = conditions(a, q[0], q[1], Ca)
        a = cond.centre
        J = _columns(a, q, cond)[:, :2]
        dq = -np.linalg.solve(J, cond.G)
        n = float(np.abs(dq).max())
        if n > max_step:
            dq *= max_step / n
        q[:2] += dq
        updates.append(n)
        if n <= NEWTON_TOL:
            break
    else:
        raise RuntimeError(f"no fold near ΔX = {delta_x:.4f}, W = {W:.4f} at Ca = {Ca:.4g} "
                           f"after {NEWTON_MAX} Newton steps (last update {updates[-1]:.2e})")
    # the conditions of the last iterate (NEWTON_TOL from q): G and the curvature reported
    return FoldLinePoint(Ca, float(q[1]), float(q[0]), cond.curvature, cond.G, updates, a)


def _tangent(J: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """The unit null vector of the 2×3 Jacobian, oriented along ``previous``."""
    t = np.linalg.svd(J)[2][-1]
    if previous is not None and t @ previous < 0:
        t = -t
    return t


def _correct(point: FoldLinePoint, J0: np.ndarray, tangent: np.ndarray, ds: float):
    """One predictor–corrector step: quasi-Newton on G = 0 and t·(q − q_pred) = 0 from the
    Jacobian ``J0`` of ``point`` (its ΔX column from each iterate's curvature, the others
    updated by Broyden's rule).
    Returns the new point (or None) and its Jacobian."""
    qp = point.q + ds * tangent
    q = qp.copy()
    a = point.anchor
    updates: list[float] = []
    J = J0.copy()
    last = None
    try:
        for _ in range(CHORD_MAX):
            cond = conditions(a, q[0], q[1], math.exp(q[2]))
            a = cond.centre
            if updates and abs(tangent @ (q - qp)) <= NEWTON_TOL and _settled(cond):
                break
            if len(updates) > 2 and updates[-1] > 0.5 * updates[-2]:
                return None, None  # the iteration is not contracting: a shorter step
            Jx = np.array([cond.G[1], cond.curvature])
            if last is not None:
                # Broyden's update of the W and ln Ca columns from the change of G over the
                # last step (the ΔX column is exact at both ends): without it the chord
                # iteration took 9-10 iterations per drop step
                G0, Jx0, d = last
                r = cond.G - G0 - 0.5 * (Jx + Jx0) * d[0] - J[:, 1:] @ d[1:]
                J[:, 1:] += np.outer(r, d[1:]) / float(d[1:] @ d[1:])
            J[:, 0] = Jx
            A = np.vstack([J, tangent])
            dq = -np.linalg.solve(A, np.append(cond.G, tangent @ (q - qp)))
            last = (cond.G, Jx, dq)
            q += dq
            updates.append(float(np.abs(dq).max()))
            if updates[-1] <= NEWTON_TOL:
                break
        else:
            return None, None
        new = FoldLinePoint(math.exp(q[2]), float(q[1]), float(q[0]), cond.curvature,
                            cond.G, updates, a)
        return new, _columns(a, new.q, cond)
    except (RuntimeError, ValueError):  # no convergence, or a predictor past contact: shorter
        return None, None


@dataclass
class FoldLine:
    """``points`` in continuation order, the indices where ln Ca turned (a cusp: two folds
    meet), and why it stopped."""

    points: list[FoldLinePoint]
    turns: list[int] = field(default_factory=list)
    stopped: str = ""


def follow_fold_line(start: FoldLinePoint, direction: float, Ca_min: float, Ca_max: float, *,
                     ds: float = STEP_START, ds_max: float = STEP_MAX, W_min: float = 2.0,
                     W_max: float = 30.0, max_points: int = 80) -> FoldLine:
    """Follow the fold line through ``start`` with Ca first moving in ``direction`` (±1) until
    Ca leaves [``Ca_min``, ``Ca_max``], W leaves [``W_min``, ``W_max``], the particles touch,
    the step falls below ``STEP_MIN`` or ``max_points``."""
    out = FoldLine([start])
    J = _columns(start.anchor, start.q, conditions(start.anchor, start.delta_x, start.W,
                                                     start.Ca))
    t = _tangent(J, np.array([0.0, 0.0, direction]))
    start.dW_dc = float(t[1] / t[2]) if t[2] else math.inf
    while len(out.points) < max_points:
        p = out.points[-1]
        new, J_new = _correct(p, J, t, ds)
        if new is None:
            ds *= 0.5
            if ds < STEP_MIN:
                out.stopped = (f"the corrector failed at Ca = {p.Ca:.4g}, W = {p.W:.4f}, "
                               f"ΔX = {p.delta_x:.4f} with steps down to {STEP_MIN:g}")
                break
            continue
        t_new = _tangent(J_new, new.q - p.q)
        new.dW_dc = float(t_new[1] / t_new[2]) if t_new[2] else math.inf
        if t_new[2] * t[2] < 0:
            out.turns.append(len(out.points))
        out.points.append(new)
        J, t = J_new, t_new
        if not (Ca_min <= new.Ca <= Ca_max):
            out.stopped = f"left Ca in [{Ca_min:g}, {Ca_max:g}] at Ca = {new.Ca:.4g}"
            break
        if not (W_min <= new.W <= W_max):
            out.stopped = f"W left [{W_min:g}, {W_max:g}] at Ca = {new.Ca:.4g}, W = {new.W:.4f}"
            break
        gap = contour_gap(new.anchor.state.curves)
        if gap < CONTACT_GAP:
            out.stopped = (f"the particles are {gap:.3f} R apart at Ca = {new.Ca:.4g}, "
                           f"W = {new.W:.4f} (below {CONTACT_GAP:g} R the quadrature between "
                           "them is not resolved at this N)")
            break
        if len(new.updates) <= GROW_ITERATIONS:
            ds = min(ds_max, 1.5 * ds)
    else:
        out.stopped = f"{max_points} points"
    return out
