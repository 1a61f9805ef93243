"""Time stepping of the membranes: the material nodes of paper Eq. (21), dX/dt = u(X), semi-implicit
(docs/physics.md "Velocity of every membrane point"; docs/stepper.md).

The semi-implicit step of docs/stepper.md: for each particle, with its geometry frozen at tⁿ
(the single-layer operator ``Sⁿ`` through the full channel kernel, walls included; the arclength
derivatives; the tangent), solve

    X^{n+1} − Δt Sⁿ [L X^{n+1} + C λ^{n+1}] = Xⁿ + Δt [u∞(Xⁿ) + u_othersⁿ],     D X^{n+1} = d,

for the new nodes and the multiplier (the vesicle's tension), so the stiffness of bending and
tension is implicit and Δt is set by accuracy. Up to ``IMPLICIT_COUPLING_MAX`` particles the
interactions between them are implicit as well (one system); larger trains take the other
particles' velocity explicitly, from their forces at tⁿ. ``adaptive_step`` makes it second order
and adaptive by step doubling: two half steps against one full step give the local error
estimate, and their Richardson combination the accepted (second-order) state. ``Multistep`` takes
the same step as a variable-step BDF2 instead: one operator build and one solve per step, its
error by Milne's device (``Scene(scheme="bdf2")``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from . import membrane, potentials
from .curve import Curve, nodes_resampled_at
from .flow import poiseuille
from .mirror import coupling_block, n_rows, position_map, scalar_map


@dataclass
class State:
    """Positions (frame moving along x1 by ``offset``), multipliers and reference stretches."""

    curves: list[Curve]
    multipliers: list[np.ndarray]
    reference_speeds: list[np.ndarray]
    t: float = 0.0
    offset: float = 0.0
    hold: bool = False
    """A pair held at its ΔX inside the step (``solve_step``; ``analysis.hold_pair``)."""
    drift: float = 0.0
    """With ``hold``: the relative velocity the hold removed over the step that made this state
    (R/τc; the held pair's ΔU), 0 otherwise."""

    def copy_with(self, curves, multipliers, t, drift: float = 0.0):
        return State(curves, multipliers, self.reference_speeds, t, self.offset, self.hold, drift)


def uniform_reference(curve: Curve) -> np.ndarray:
    """The reference stretch ``|X_θ|₀`` that local inextensibility conserves: uniform, the
    perimeter over 2π at every node (the continuous membrane's arclength parametrisation).

    Not the initial nodes' own stretch: redistributed to equal arclength, an ellipse's N-node
    interpolant still has a stretch that varies from node to node by aliasing (1.3 % at N = 64,
    ν = 0.65; 0.02 % at N = 128), and conserving that pattern pinned grid-scale wrinkles on the
    membrane for ever (its relaxed bending energy was 3e-2 of the energy gap off at N = 64). With a
    uniform reference the constraint's restoring term moves the nodes to equal arclength within
    the first steps, a tangential motion that does not change the shape."""
    return np.full(curve.N, curve.perimeter / (2.0 * np.pi))


@dataclass
class StepStats:
    """The step size tried and its error estimate (R)."""

    dt: float
    error: float


IMPLICIT_COUPLING_MAX = 4
"""Up to this many particles, the interactions between particles are implicit too (one frozen
linear system for all), so that close particles add no explicit stability limit. Larger trains
couple explicitly (the dense global system would grow as (3N·n)²); block-iterative coupling for
them is future work. (Measured: at W = 2, Ca = 10 the step size was the same either way — the
limit there is elsewhere, see the closing note of issue 3's first session.)"""


def explicit_velocities(state: State, kind, greens: potentials.GreensFunction, Ca: float, W,
                        implicit_coupling: bool):
    """``u∞`` (paper Eq. (6)) at every particle's nodes, plus the explicit part of Eq. (12): the
    other particles' velocity from their forces at the current state when the coupling is
    explicit.

    Part of the dimensionless boundary integral, paper Eq. (16).
    """
    out = [poiseuille(c.nodes, W, Ca) for c in state.curves]
    if implicit_coupling or len(state.curves) < 2:
        return out
    forces = [kind.force(c, lam) for c, lam in zip(state.curves, state.multipliers, strict=True)]
    curves = state.curves
    for i, c in enumerate(curves):
        # particles beyond the kernel's decay cut-off contribute exactly nothing: skipping them
        # makes a train's step linear in its length
        others = [j for j in range(len(curves)) if j != i and not greens.separated(c, curves[j])]
        if others:
            out[i] = out[i] + potentials.induced_velocity(
                c.nodes, [curves[j] for j in others], [forces[j] for j in others], greens)
    return out


@dataclass
class Frozen:
    """Everything of a step that depends on the state at tⁿ only (not on Δt): the explicit
    velocities and the blocks ``S_ij L_j``, ``S_ij C_j`` (velocity on particle i from particle
    j's stiff force and multipliers; only i = j when the coupling is explicit), ``D_i``, ``d_i``.
    A full and a half step from the same state share it. With ``mirror`` the blocks hold only the
    rows of nodes 0 … N/2 that the reduced system keeps, their columns folded (``solver.mirror``):
    ``L_j`` and ``C_j`` are folded once per particle before the products, instead of each
    product after (half the columns, one product per block)."""

    u_explicit: list[np.ndarray]
    blocks: dict
    """``(i, j) → [S_ij L_j | S_ij C_j]`` on the solved unknowns: the rows of particle i's kept
    positions, the columns of particle j's kept positions then multipliers (``folds``)."""
    D: list[np.ndarray]
    d: list[np.ndarray]
    mirror: bool = False
    folds: list = field(default_factory=list)
    """Per particle: its kept position rows, kept multiplier rows and mirror maps
    (``_mirror_maps``; all rows and no maps without ``mirror``)."""
    D_now: list[np.ndarray] = field(default_factory=list)
    """``D_i X_iⁿ``: where the constraint rows start from (``solve_step``, ``RESTORE_TIME``)."""
    systems: dict = field(default_factory=dict)
    """``solve_step``'s Δt-independent matrices, built on first use: the full and the half step
    of step doubling solve with the same ones (``_system``)."""


def freeze(state: State, kind, greens: potentials.GreensFunction, Ca: float, W,
           mirror: bool = False) -> Frozen:
    """The frozen operators of ``state`` (docs/stepper.md, "A first-order semi-implicit step");
    ``mirror=True`` for a mirror-symmetric state builds only the rows the reduced solve needs.

    The operators of the dimensionless boundary integral, paper Eq. (16), on the frozen geometry.
    """
    n = len(state.curves)
    coupled = 1 < n <= IMPLICIT_COUPLING_MAX
    fz = Frozen(explicit_velocities(state, kind, greens, Ca, W, coupled), {}, [], [], mirror)
    Ls, Cs, folded, f0s = [], [], [], []
    for c, ref, lam in zip(state.curves, state.reference_speeds, state.multipliers, strict=True):
        con = kind.constraint(c, ref)
        rows = n_rows(c.N) if mirror and con.m else con.m
        L, f0 = kind.stiff_operator(c, lam)
        fold = _mirror_maps(c, rows, mirror)
        fz.folds.append(fold)
        Ls.append(L)
        Cs.append(con.C)
        if mirror:
            # L ⊗ I₂ and C folded onto the reduced columns once per particle: one product per
            # block, none folded after it
            folded.append(np.hstack((_fold(membrane.per_component(L), fold[2]),
                                     _fold(con.C, fold[3]))))
        f0s.append(f0)
        fz.D.append(con.D[:rows])
        fz.d.append(con.d[:rows])
        fz.D_now.append(fz.D[-1] @ c.nodes.ravel())
    kernels: dict = {}
    for i, ci in enumerate(state.curves):
        nt = n_rows(ci.N) if mirror else ci.N
        for j, cj in enumerate(state.curves):
            if i == j:
                S = potentials.self_matrix(ci, greens, nt)
            elif coupled and not greens.separated(ci, cj):
                # reciprocity (and the mirror) give a pair's second block from the first's kernel
                S = coupling_block(kernels, i, j, ci, cj, greens, mirror)
            else:
                continue
            # without the mirror there is nothing to fold, and the dense L ⊗ I₂ is half zeros:
            # times_per_component skips them (N = 64: 124 against 135 µs per block)
            fz.blocks[i, j] = (S[fz.folds[i][0]] @ folded[j] if mirror else
                               np.hstack((membrane.times_per_component(S, Ls[j]), S @ Cs[j])))
            if np.any(f0s[j]):
                u = fz.u_explicit[i]
                u[:nt] += (S @ f0s[j]).reshape(-1, 2)
    return fz


RESTORE_TIME = 0.05
"""τc over which a constraint's departure from its reference is restored (``solve_step``): a step
of Δt restores the fraction min(1, Δt/RESTORE_TIME) of it (Baumgarte-style). Restoring it fully in
every step, however short, made the first steps from a coarse polygon jump: at N = 16 the
ellipse's node-to-node stretch is far from the uniform reference, the jump did not shrink with
Δt, and the step underflowed. With step doubling, steps of ≥ 0.05 τc (every cruise step) restore
fully, as before; the BDF2 scheme (``Multistep``) integrates the same relaxation at second order
and keeps the fraction 1/(1 + r), r = Δt/(a·RESTORE_TIME), of it (13 % at Δt = 0.5)."""


def _mirror_maps(c: Curve, m: int, mirror: bool):
    """Row selections and mirror maps (column folds) of one particle's block (identity without
    mirror)."""
    if not mirror:
        return np.arange(2 * c.N), np.arange(m), None, None
    px = position_map(c.N)
    ps = scalar_map(c.N) if m else None
    return px.keep, (ps.keep if ps is not None else np.arange(0)), px, ps


def _fold(M: np.ndarray, fold) -> np.ndarray:
    return M if fold is None else fold.fold_columns(M)


def _system(fz: Frozen, group: tuple):
    """The matrices ``A0``, ``B`` with ``A = A0 − Δt·B`` of one coupled group of particles (rows
    and columns ``[X_i, λ_i]`` per particle, mirror-folded with ``fz.mirror``), its block offsets,
    and each particle's row selections and mirror maps: everything of the solve that does not
    depend on Δt, built once per ``fz``."""
    cached = fz.systems.get(group)
    if cached is not None:
        return cached
    folds = {i: fz.folds[i] for i in group}
    sizes = [len(folds[i][0]) + len(folds[i][1]) for i in group]
    off = np.concatenate([[0], np.cumsum(sizes)])
    A0 = np.zeros((off[-1], off[-1]))
    B = np.zeros((off[-1], off[-1]))
    for a, i in enumerate(group):
        nx = len(folds[i][0])
        r0 = off[a]
        A0[r0:r0 + nx, r0:r0 + nx] = np.eye(nx)  # the folded identity keeps its rows
        A0[r0 + nx:off[a + 1], r0:r0 + nx] = _fold(fz.D[i], folds[i][2])
        for b, j in enumerate(group):
            if (i, j) in fz.blocks:
                B[r0:r0 + nx, off[b]:off[b + 1]] = fz.blocks[i, j]
    fz.systems[group] = (A0, B, off, folds)
    return fz.systems[group]


def solve_step(state: State, fz: Frozen, dt: float, base: list | None = None,
               restore: float | None = None) -> State:
    """The first-order semi-implicit step of paper Eq. (21) (docs/stepper.md, "A first-order
    semi-implicit step") over ``dt`` with the operators ``fz`` of ``state``
    (material nodes: no ``after_step`` correction, so that steps can be compared node by node).

    Unknowns ``[X_1, λ_1, X_2, λ_2, …]``; rows ``X_i − Δt Σ_j S_ij (L_j X_j + C_j λ_j) =
    X_iⁿ + Δt u_i^explicit`` and ``D_i X_i = d_i``. Without coupling blocks it splits into one
    small system per particle. With ``fz.mirror`` each block is the reduced one of
    ``solver.mirror`` (rows of nodes 0 … N/2, mirrored columns folded), and the solution is
    expanded back: exactly symmetric. The constraint rows aim at ``D_i X_iⁿ`` plus the fraction
    ``min(1, Δt/RESTORE_TIME)`` of ``d_i − D_i X_iⁿ``. ``base`` (one (N, 2) array per particle)
    replaces ``X_iⁿ`` on the right-hand side, and ``restore`` that fraction: the multistep
    scheme's combination of past states and its own discretisation of the restoring.
    With ``state.hold`` (a pair) the pair's ΔX is held inside the step (below), and the result's
    ``drift`` is the relative velocity the hold removed (``analysis.hold_pair``'s ΔU).

    It solves paper Eq. (16) for the velocities, with the forces of Eq. (17) taken implicitly.
    """
    n = len(state.curves)
    coupled = any(i != j for i, j in fz.blocks)
    groups = [tuple(range(n))] if coupled else [(i,) for i in range(n)]
    curves: list = [None] * n
    mults: list = [None] * n
    # the held pair: each particle's velocity shifted by ∓c/2 along x1, the relative velocity c
    # an unknown fixed by ΔX staying as it is, to first order in the step's normal displacement
    # (``Curve.centroid_x1_gradient``; a bordered system, solved as two right-hand sides): the
    # step then follows the held dynamics itself, with no splitting error between a free step
    # and a shift back. Not the nodes' mean: it moves with their tangential motion, which the
    # step's error control leaves free, and c would carry it
    hold = state.hold and n == 2
    shifted: list = [None] * n
    frac = min(1.0, dt / RESTORE_TIME) if restore is None else restore
    for group in groups:
        A0, B, off, folds = _system(fz, group)
        A = A0 - dt * B
        rhs = np.empty(off[-1])
        for a, i in enumerate(group):
            c = state.curves[i]
            rx = folds[i][0]
            nx = len(rx)
            r0 = off[a]
            start = c.nodes if base is None else base[i]
            rhs[r0:r0 + nx] = (start.ravel() + dt * fz.u_explicit[i].ravel())[rx]
            now = fz.D_now[i]
            rhs[r0 + nx:off[a + 1]] = now + frac * (fz.d[i] - now)
        if hold:
            v = np.zeros(off[-1])
            for a, i in enumerate(group):
                rx = folds[i][0]
                v[off[a]:off[a] + len(rx)] = (0.5 * dt if i == 0 else -0.5 * dt) * (rx % 2 == 0)
            rhs = np.column_stack([rhs, v])
        # assume_a: SciPy ≥ 1.15 otherwise inspects the matrix for structure first (symmetric,
        # triangular, banded), 466 against 312 µs for this 194 × 194 system; it has none
        sol = scipy.linalg.solve(A, rhs, check_finite=False, overwrite_a=True, assume_a="gen")
        for a, i in enumerate(group):
            rx, _, px, ps = folds[i]
            nx = len(rx)
            for col in range(2 if hold else 1):
                part = sol[:, col] if hold else sol
                x, lam = part[off[a]:off[a] + nx], part[off[a] + nx:off[a + 1]]
                if fz.mirror:
                    x = px.expand(x)
                    lam = ps.expand(lam) if ps is not None else lam
                if col:
                    shifted[i] = (x.reshape(-1, 2), lam)
                else:
                    curves[i], mults[i] = x.reshape(-1, 2), lam
    du = 0.0
    if hold:
        rows = [cv.centroid_x1_gradient() for cv in state.curves]

        def gap(pts):  # the change of ΔX is linear in it: c solves one scalar equation
            return float(rows[0] @ pts[0].ravel() - rows[1] @ pts[1].ravel())
        du = (gap(curves) - gap([cv.nodes for cv in state.curves])) / gap([z for z, _ in shifted])
        for i in range(n):
            curves[i] = curves[i] - du * shifted[i][0]
            mults[i] = mults[i] - du * shifted[i][1]
    return state.copy_with([Curve(x) for x in curves], mults, state.t + dt, du)


def euler_step(state: State, kind, greens: potentials.GreensFunction, Ca: float, W, dt: float,
               mirror: bool = False) -> State:
    """The first-order semi-implicit step from ``state`` over ``dt``, then ``kind.after_step``."""
    new = solve_step(state, freeze(state, kind, greens, Ca, W, mirror), dt)
    new.curves = [kind.after_step(c, c0) for c, c0 in zip(new.curves, state.curves, strict=True)]
    return new


ERROR_SCALE_MAX = 1.0
"""The largest velocity scale (R/τc) of :func:`step_error`: the error of a particle that moves at
least this fast relative to its fluid, or changes its shape this fast, is measured in R."""
ERROR_SCALE_MIN = 1e-4
"""The smallest velocity scale (R/τc) of :func:`step_error`. A particle at rest (Ca → 0, a relaxed
shape) moves at round-off speeds, and an error relative to them would be round-off over round-off:
below this scale the error is absolute again, in units of 1e-4 R (far above the solve's round-off,
~1e-11 R, and far below any shape change a plot or ΔX resolves)."""


def step_error(start: State, full: State, half: State, W, Ca: float) -> float:
    """The local error estimate of a step from ``start``: for each particle, the largest normal
    component of the node differences between ``full`` and ``half`` (the shape's error; see below
    for why not the tangential part), divided by the particle's velocity scale ``V`` times one τc,
    with ``V`` kept within [``ERROR_SCALE_MIN``, ``ERROR_SCALE_MAX``]; the largest over the
    particles.

    ``V`` is the larger of the particle's slip (its centroid's velocity over the step minus the
    imposed flow ``u∞`` at the centroid: how fast it moves through its fluid, what drives its
    disturbance flow and its interactions) and the speed of its shape change (the largest normal
    displacement of the nodes relative to the centroid's, over Δt). Relative, so that ``tol``
    means the same at Ca = 1e-3 as at Ca = 100: at small Ca every velocity, deformation and error
    scales with Ca, and an absolute error of order Ca·Δt² never limited the step (a drop at
    Ca = 1e-3 moved at 1.3e-3 relative error at W = 3 with tol = 1e-4). The cap keeps fast
    particles on the absolute error in R, as before: vesicles at Ca = 10 (slip 6.8 R/τc at W = 6)
    and every transient; at Ca = 3 (slip 0.7) the estimate is 1.4× stricter than before.

    Normal components only: tangential differences move material points along the membrane (a
    tank-treading vesicle at Ca = 10 moves them at ~10 R/τc even when its shape is steady) and
    would hold Δt down to where the tangential error is small, which no measured quantity needs.
    """
    return relative_error(start, half, [f.nodes - h.nodes for f, h in
                                        zip(full.curves, half.curves, strict=True)], W, Ca)


def relative_error(start: State, new: State, differences, W, Ca: float) -> float:
    """The largest over the particles of the normal component of ``differences`` (one (N, 2)
    array of node differences per particle, an error estimate in R) at ``new``'s nodes, divided by
    the particle's velocity scale over the step from ``start`` to ``new``, as :func:`step_error`
    explains."""
    worst = 0.0
    dt = new.t - start.t
    for c0, cn, diff in zip(start.curves, new.curves, differences, strict=True):
        n = cn.normal
        err = float(np.abs((diff * n).sum(axis=1)).max())
        moved = cn.centroid - c0.centroid
        slip = float(np.hypot(*(moved / dt - poiseuille(c0.centroid, W, Ca))))
        reshaped = float(np.abs(((cn.nodes - c0.nodes - moved) * n).sum(axis=1)).max()) / dt
        worst = max(worst, err / min(ERROR_SCALE_MAX, max(slip, reshaped, ERROR_SCALE_MIN)))
    return worst


def adaptive_step(state: State, kind, greens, Ca, W, dt: float, tol: float,
                  mirror: bool = False):
    """One full and two half steps (docs/stepper.md, adaptivity by step doubling and Richardson
    extrapolation). Returns ``(new_state or None, StepStats, dt_next)``.

    The error estimate (:func:`step_error`) is the largest normal component of the node
    differences between the two results (≈ the local shape error of the full Euler step),
    relative to how fast the particle moves through its fluid or changes shape (per τc, in R for
    fast particles); the step is
    accepted if it is ≤ ``tol`` and the returned state is the Richardson combination
    ``2·half − full`` (second order), then ``kind.after_step`` (drops: equal arclength).

    Advances the material nodes of paper Eq. (21).
    """
    new, stats, dt_next = doubled_step(state, kind, greens, Ca, W, dt, tol, mirror)
    if new is not None:
        new.curves = [kind.after_step(c, c0)
                      for c, c0 in zip(new.curves, state.curves, strict=True)]
    return new, stats, dt_next


def doubled_step(state: State, kind, greens, Ca, W, dt: float, tol: float,
                 mirror: bool = False):
    """``adaptive_step`` without its final ``kind.after_step``: the material nodes of the
    Richardson combination (the BDF2 memory relabels itself by what ``after_step`` does next)."""
    fz = freeze(state, kind, greens, Ca, W, mirror)
    full = solve_step(state, fz, dt)
    first = solve_step(state, fz, 0.5 * dt)
    half = solve_step(first, freeze(first, kind, greens, Ca, W, mirror), 0.5 * dt)
    err = step_error(state, full, half, W, Ca)
    factor = 0.9 * math.sqrt(tol / err) if err > 0 else 2.0
    dt_next = dt * min(2.0, max(0.2, factor))
    if not math.isfinite(err) or err > tol:
        return None, StepStats(dt, err), dt_next
    curves = [Curve(2.0 * h.nodes - f.nodes)
              for h, f in zip(half.curves, full.curves, strict=True)]
    mults = [2.0 * mh - mf for mh, mf in zip(half.multipliers, full.multipliers, strict=True)]
    # the held drift over the step, Richardson-combined like the nodes: ΔU·Δt = 2·(half-step
    # shifts) − (full-step shift)
    drift = first.drift + half.drift - full.drift
    return state.copy_with(curves, mults, state.t + dt, drift), StepStats(dt, err), dt_next


# ---- one operator build per step: the semi-implicit BDF2 (SBDF2) -----------------------------

OMEGA_MAX = 2.0
"""Largest ratio Δtₙ/Δtₙ₋₁ a BDF2 step takes (variable-step BDF2 is zero-stable below 1 + √2);
after a shorter step (one shortened to land on an output time) the next step is a step-doubling
one instead, which needs no history."""


BDF2_GROWTH = 1.25
"""Largest factor by which an accepted BDF2 step lets the next one grow: ω stays far from the
zero-stability limit 1 + √2, where past errors are least amplified. Measured on the W = 6 pair
from t = 0 to 25 τc: 1.25 and 2 take the same steps (395 and 393 at tol 1e-5, 836 and 837 at
1e-6), and 2 rejects twice as many attempts at 1e-6 (21 against 10)."""


def bdf2_coefficients(dt: float, dt_prev: float) -> tuple[float, float, float]:
    """``(a, b1, b2)`` of the variable-step BDF2 step written as
    ``X^{n+1} − (Δt/a)·f(X^{n+1}) = b1·Xⁿ + b2·X^{n−1}``, exact for quadratics in t (ω = Δt/Δtₙ₋₁;
    ω = 1: a = 3/2, b1 = 4/3, b2 = −1/3)."""
    w = dt / dt_prev
    a = (1.0 + 2.0 * w) / (1.0 + w)
    return a, (1.0 + w) / a, -(w * w / (1.0 + w)) / a


def _extrapolation_weights(times: np.ndarray, t: float) -> np.ndarray:
    """Lagrange weights of the polynomial through ``times`` evaluated at ``t``."""
    w = np.ones(len(times))
    for k in range(len(times)):
        for m in range(len(times)):
            if m != k:
                w[k] *= (t - times[m]) / (times[k] - times[m])
    return w


def milne_factor(dt: float, h1: float, h2: float) -> float:
    """``C`` in ``error(BDF2) ≈ C·(X_BDF2 − X_pred)``, ``X_pred`` the quadratic extrapolation of
    the last three states (steps ``h2``, ``h1``, then ``dt``): the ratio of the two formulas'
    leading errors, both ∝ X‴, evaluated on X = t³/6 (2/11 for equal steps; Milne's device)."""
    t = np.array([-dt, -dt - h1, -dt - h1 - h2])
    x = t**3 / 6.0
    a, b1, b2 = bdf2_coefficients(dt, h1)
    e_bdf = b1 * x[0] + b2 * x[1]  # X'(0) = 0 and X(0) = 0: the step's whole result is its error
    e_pred = float(_extrapolation_weights(t, 0.0) @ x)
    return e_bdf / (e_bdf - e_pred)


@dataclass(frozen=True)
class Remembered:
    """One past state of the BDF2 memory: its time, node arrays and multipliers."""

    t: float
    nodes: list
    multipliers: list


@dataclass
class Multistep:
    """The semi-implicit BDF2 scheme (``Scene(scheme="bdf2")``; docs/stepper.md, "One operator
    build per step"): one frozen operator set and one solve per step, against step doubling's
    two and three.

    With ``ω = Δt/Δtₙ₋₁`` and the geometry frozen at the extrapolation
    ``X* = (1 + ω)Xⁿ − ωX^{n−1}`` (second order, like the state it stands for), the step solves
    the same linear system as ``solve_step`` with Δt/a for Δt and ``b1·Xⁿ + b2·X^{n−1}`` for
    ``Xⁿ`` (``bdf2_coefficients``). Its error estimate is Milne's device against the quadratic
    extrapolation of the last three states (``milne_factor``), relative as in ``step_error``;
    Δt follows ``tol`` as ``(tol/err)^{1/3}``: a second-order estimate of the accepted state,
    where step doubling's is the first-order step's.

    It remembers the two accepted states before the current one. When the current state is not
    the one it produced last (a held pair's translation, a re-centred frame: rigid shifts of a
    particle are followed; anything else, such as a restored checkpoint, is not), or after a
    much shorter step (``OMEGA_MAX``), it takes a step-doubling step (``doubled_step``): two such
    steps start every run and rebuild a forgotten memory, one follows a much shorter step.
    """

    past: list = field(default_factory=list)
    """``[X^{n−1}, X^{n−2}]`` as ``Remembered`` (node arrays, not Curves: the memory is shifted
    and relabelled every step, and needs no geometry), newest first."""
    last: State | None = None
    """The state this scheme returned last, to recognise what was done to it since."""

    def _follow(self, state: State) -> bool:
        """Carry the memory over rigid shifts of each particle since ``last``; False (and the
        memory forgotten) if ``state`` is not such a shift of it."""
        last = self.last
        ok = (last is not None and abs(last.t - state.t) <= 1e-12 * max(1.0, abs(state.t))
              and len(last.curves) == len(state.curves)
              and all(a.N == b.N for a, b in zip(last.curves, state.curves, strict=True)))
        shifts = []
        if ok:
            assert last is not None
            for a, b in zip(last.curves, state.curves, strict=True):
                d = b.nodes - a.nodes
                s = d.mean(axis=0)
                scale = 1.0 + float(np.abs(a.nodes).max())
                if float(np.abs(d - s).max()) > 1e-12 * scale:
                    ok = False
                    break
                shifts.append(s)
        if not ok:
            self.past = []
            self.last = None
            return False
        if any(np.any(s != 0.0) for s in shifts):
            self.past = [Remembered(p.t, [x + s for x, s in zip(p.nodes, shifts, strict=True)],
                                    p.multipliers) for p in self.past]
            self.last = State(list(state.curves), list(state.multipliers),
                              state.reference_speeds, state.t, state.offset)
        return True

    def _remember(self, state: State, new: State, thetas=None) -> None:
        """Shift the memory by one step; ``thetas`` (per particle, None for none) relabel it as
        ``kind.after_step`` relabelled ``new``'s nodes, so that node k stays one material point
        of every remembered state."""
        past = [Remembered(state.t, [c.nodes for c in state.curves], list(state.multipliers))]
        past += self.past[:1]
        if thetas is not None and any(th is not None for th in thetas):
            past = [Remembered(p.t, [x if th is None else nodes_resampled_at(x, th)
                                     for x, th in zip(p.nodes, thetas, strict=True)],
                               p.multipliers) for p in past]
        self.past = past
        # a copy of the lists: the caller re-centres and symmetrises ``new`` in place
        self.last = State(list(new.curves), list(new.multipliers), new.reference_speeds, new.t,
                          new.offset)

    def step(self, state: State, kind, greens, Ca, W, dt: float, tol: float,
             mirror: bool = False):
        """One step from ``state``: ``(new_state or None, StepStats, dt_next)`` as
        ``adaptive_step`` returns them."""
        follows = self._follow(state)
        if not follows or len(self.past) < 2 or dt > OMEGA_MAX * (state.t - self.past[0].t):
            new, stats, dt_next = doubled_step(state, kind, greens, Ca, W, dt, tol, mirror)
            if new is not None:
                self._finish(state, new, kind)
            return new, stats, dt_next
        p1, p2 = self.past
        h1, h2 = state.t - p1.t, p1.t - p2.t
        w = dt / h1
        star = State([Curve((1.0 + w) * c.nodes - w * x1)
                      for c, x1 in zip(state.curves, p1.nodes, strict=True)],
                     [(1.0 + w) * m - w * m1
                      for m, m1 in zip(state.multipliers, p1.multipliers, strict=True)],
                     state.reference_speeds, state.t + dt, state.offset)
        a, b1, b2 = bdf2_coefficients(dt, h1)
        base = [b1 * c.nodes + b2 * x1 for c, x1 in zip(state.curves, p1.nodes, strict=True)]
        fz = freeze(star, kind, greens, Ca, W, mirror)
        # the constraint's departure decays as dS/dt = −(S − S_ref)/RESTORE_TIME, discretised by
        # the same BDF2: S^{n+1} = (b1·Sⁿ + b2·S^{n−1} + r·S_ref)/(1 + r), r = Δt/(a·RESTORE_TIME),
        # with S of the past states through the frozen D (from X*'s own stretch instead, the
        # drift would be extrapolated along with it, step after step; with solve_step's
        # min(1, Δt/RESTORE_TIME) the scheme was first order while the restoring acts)
        fz.D_now = [D @ b.ravel() for D, b in zip(fz.D, base, strict=True)]
        r = dt / (a * RESTORE_TIME)
        new = solve_step(state, fz, dt / a, base, restore=r / (1.0 + r))
        new.t = state.t + dt
        weights = _extrapolation_weights(np.array([state.t, p1.t, p2.t]), new.t)
        C = milne_factor(dt, h1, h2)
        diffs = [C * (cn.nodes - (weights[0] * c.nodes + weights[1] * x1 + weights[2] * x2))
                 for cn, c, x1, x2 in zip(new.curves, state.curves, p1.nodes, p2.nodes,
                                          strict=True)]
        err = relative_error(state, new, diffs, W, Ca)
        factor = 0.9 * (tol / err) ** (1.0 / 3.0) if err > 0 else BDF2_GROWTH
        dt_next = dt * min(BDF2_GROWTH, max(0.2, factor))
        if not math.isfinite(err) or err > tol:
            return None, StepStats(dt, err), dt_next
        self._finish(state, new, kind)
        return new, StepStats(dt, err), dt_next

    def _finish(self, state: State, new: State, kind) -> None:
        """``kind.after_step`` on the material nodes of ``new``, and the memory shifted by one
        step and relabelled as the nodes were."""
        thetas = [kind.relabelling(c) for c in new.curves]
        new.curves = [kind.after_step(c, c0, th)
                      for c, c0, th in zip(new.curves, state.curves, thetas, strict=True)]
        self._remember(state, new, thetas)
