"""Time stepping of the membranes (physics.md "Velocity of every membrane point": dX/dt = u(X)).

The semi-implicit step of stepper-notes.md: for each particle, with its geometry frozen at tⁿ
(the single-layer operator ``Sⁿ`` through the full channel kernel, walls included; the arclength
derivatives; the tangent), solve

    X^{n+1} − Δt Sⁿ [L X^{n+1} + C λ^{n+1}] = Xⁿ + Δt [u∞(Xⁿ) + u_othersⁿ],     D X^{n+1} = d,

for the new nodes and the multiplier (the vesicle's tension), so the stiffness of bending and
tension is implicit and Δt is set by accuracy. The other particles' velocity is explicit, from
their forces at tⁿ. ``adaptive_step`` makes it second order and adaptive by step doubling:
two half steps against one full step give the local error estimate, and their Richardson
combination the accepted (second-order) state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from . import potentials
from .curve import Curve
from .flow import poiseuille


@dataclass
class State:
    """Positions (frame moving along x1 by ``offset``), multipliers and reference stretches."""

    curves: list[Curve]
    multipliers: list[np.ndarray]
    reference_speeds: list[np.ndarray]
    t: float = 0.0
    offset: float = 0.0

    def copy_with(self, curves, multipliers, t):
        return State(curves, multipliers, self.reference_speeds, t, self.offset)


@dataclass
class StepStats:
    dt: float
    error: float
    accepted: bool
    solves: int = field(default=0)


def explicit_velocities(state: State, kind, kernel: potentials.Kernel, Ca: float, W):
    """``u∞ + u_others`` at every particle's nodes, from the forces at the current state."""
    forces = [kind.force(c, lam) for c, lam in zip(state.curves, state.multipliers)]
    out = []
    for i, c in enumerate(state.curves):
        u = poiseuille(c.nodes, W, Ca)
        others = [j for j in range(len(state.curves)) if j != i]
        if others:
            u = u + potentials.induced_velocity(
                c.nodes, [state.curves[j] for j in others], [forces[j] for j in others], kernel)
        out.append(u)
    return out


@dataclass
class Frozen:
    """Everything of a step that depends on the state at tⁿ only (not on Δt): the explicit
    velocities and, per particle, ``S L``, ``S C``, ``D``, ``d``. A full and a half step from the
    same state share it."""

    u_explicit: list[np.ndarray]
    SL: list[np.ndarray]
    SC: list[np.ndarray]
    D: list[np.ndarray]
    d: list[np.ndarray]


def freeze(state: State, kind, kernel: potentials.Kernel, Ca: float, W) -> Frozen:
    """The frozen operators of ``state`` (stepper-notes.md, "A first-order semi-implicit step")."""
    fz = Frozen(explicit_velocities(state, kind, kernel, Ca, W), [], [], [], [])
    for c, ref in zip(state.curves, state.reference_speeds):
        S = potentials.self_matrix(c, kernel)
        con = kind.constraint(c, ref)
        fz.SL.append(S @ kind.stiff_operator(c))
        fz.SC.append(S @ con.C)
        fz.D.append(con.D)
        fz.d.append(con.d)
    return fz


def implicit_solve(curve: Curve, SL, SC, D, d, dt: float, u_explicit: np.ndarray):
    """One particle's linear system on the frozen geometry of ``curve``; returns the new curve
    (before ``kind.after_step``) and the multipliers."""
    N = curve.N
    n2 = 2 * N
    m = d.shape[0]
    A = np.empty((n2 + m, n2 + m))
    A[:n2, :n2] = np.eye(n2) - dt * SL
    A[:n2, n2:] = -dt * SC
    A[n2:, :n2] = D
    A[n2:, n2:] = 0.0
    rhs = np.concatenate([curve.nodes.ravel() + dt * u_explicit.ravel(), d])
    sol = scipy.linalg.solve(A, rhs, check_finite=False)
    return Curve(sol[:n2].reshape(N, 2)), sol[n2:]


def solve_step(state: State, fz: Frozen, dt: float) -> State:
    """The first-order semi-implicit step over ``dt`` with the operators ``fz`` of ``state``
    (material nodes: no ``after_step`` correction, so that steps can be compared node by node)."""
    curves, mults = [], []
    for i, c in enumerate(state.curves):
        new, lam = implicit_solve(c, fz.SL[i], fz.SC[i], fz.D[i], fz.d[i], dt, fz.u_explicit[i])
        curves.append(new)
        mults.append(lam)
    return state.copy_with(curves, mults, state.t + dt)


def euler_step(state: State, kind, kernel: potentials.Kernel, Ca: float, W, dt: float) -> State:
    """The first-order semi-implicit step from ``state`` over ``dt``, then ``kind.after_step``."""
    new = solve_step(state, freeze(state, kind, kernel, Ca, W), dt)
    new.curves = [kind.after_step(c) for c in new.curves]
    return new


def _distance(a: State, b: State) -> float:
    return max(float(np.abs(ca.nodes - cb.nodes).max()) for ca, cb in zip(a.curves, b.curves))


def adaptive_step(state: State, kind, kernel, Ca, W, dt: float, tol: float):
    """One full and two half steps. Returns ``(new_state or None, StepStats, dt_next)``.

    The error estimate is the max node distance between the two results (≈ the local error of
    the full Euler step, in units of R; the nodes are material within the step); the step is
    accepted if it is ≤ ``tol`` and the returned state is the Richardson combination
    ``2·half − full`` (second order), then ``kind.after_step`` (drops: equal arclength).
    """
    fz = freeze(state, kind, kernel, Ca, W)
    full = solve_step(state, fz, dt)
    half = solve_step(state, fz, 0.5 * dt)
    half = solve_step(half, freeze(half, kind, kernel, Ca, W), 0.5 * dt)
    err = _distance(full, half)
    factor = 0.9 * math.sqrt(tol / err) if err > 0 else 2.0
    dt_next = dt * min(2.0, max(0.2, factor))
    if not math.isfinite(err) or err > tol:
        return None, StepStats(dt, err, False, 3), dt_next
    curves = [kind.after_step(Curve(2.0 * h.nodes - f.nodes))
              for h, f in zip(half.curves, full.curves)]
    mults = [2.0 * mh - mf for mh, mf in zip(half.multipliers, full.multipliers)]
    return state.copy_with(curves, mults, state.t + dt), StepStats(dt, err, True, 3), dt_next
