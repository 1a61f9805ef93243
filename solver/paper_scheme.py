"""The paper's explicit scheme (Aouane et al. 2017, "Numerical method for the vesicle dynamics"):
the baseline every benchmark compares against; paper Eqs. (3), (12), (21) and (22).

Faithful to the paper as restated in docs/stepper.md ("The paper's scheme, precisely enough to
reimplement as the baseline") and docs/physics.md ("The paper's scheme", "Membrane forces"):

- ``N`` equispaced Lagrangian nodes per particle (:data:`PAPER_N` = 120);
- centred finite differences for every derivative (tangent, normal, curvature, ``c_ss``, ``ζ_s``),
  on the local chord lengths ``l_{i+1/2} = |X_{i+1} − X_i|`` (three-point formulas, second order
  for smoothly spaced nodes, exact for the curvature of an equispaced circle);
- the trapezoid rule for the boundary integral ``u = u∞ + (1/4π) Σ ∮ G·f ds`` with the channel
  Green's function, node weights ``ds_i = (l_{i−1/2} + l_{i+1/2})/2``;
- explicit Euler ``X(t+Δt) = X(t) + Δt u(X(t))`` with Δt = :data:`PAPER_DT`;
- vesicles: local inextensibility by stiff springs between neighbours instead of the Lagrange
  multiplier (:data:`PAPER_T_TENS`), force ``(c_ss + c³/2) n + ∂s(ζ t)``; drops: ``f = −c n`` and
  an equal-arclength redistribution of the nodes along the same shape after every step.

The log singularity (the ``j = i`` node)
----------------------------------------
``self_term="skip"`` is the plain trapezoid rule that ``GreensFunction.sum`` gives: the singular
node ``j = i`` is left out (in a channel the sum still holds that node's smooth wall part, minus
``ln W``: see ``greens.kernels._closed_unit``). It is **not usable**: the missing cell is an
``O(ds ln N)`` error in the self mobility, and it makes the discrete single-layer operator
indefinite (on a unit circle its symmetric part has eigenvalues down to ``−ds ln N/4π``, −0.020 at
N = 120), so the zigzag modes, pushed by the stiffest forces, grow at any Δt (a ν = 0.65 vesicle
at N = 64 folds after 30 steps at Δt = 1e-5 and after 280 at Δt = 1e-6); a drop circle, whose
exact flow is zero, inflates at ``ds ln N/4π`` R/τc (its area grows 12 % in 2 τc at N = 64).

``self_term="local"`` (the default) is the same trapezoid rule plus the diagonal term of the
singularity-corrected trapezoid rule for a log kernel on equispaced nodes (Sidi & Israeli 1988:
``∫ −ln r φ ds ≈ Σ_{j≠i} −ln r_ij φ_j ds + ds ln(2π/ds) φ_i`` with r in units of R), with the
``r r/r²`` part's diagonal limit ``t t`` and, in a channel, the ``ln W`` the kernel leaves out:

    u_i += (ds_i / 4π) [(ln(2π/ds_i) + ln W) I + t_i t_i] · f_i        (no ln W when unbounded).

It is a trapezoid rule still (one weight changed on the diagonal), keeps the operator positive
semi-definite and costs nothing; against the spectral ``potentials.single_layer_apply`` its
error is O(ds³) with exact arclength weights and O(ds²) with the chord weights used here
(measured: 3e-4, 8e-5, 2e-5 at N = 64, 128, 256 on an ellipse, against 4e-2, 2.4e-2, 1.4e-2 for
"skip"). The paper says only "the trapezoid rule"; this is the reading under which its
scheme runs at all.

Stability (:func:`stable_dt`): explicit Euler is bounded by the stiffest mode, the node-to-node
zigzag. Measured from the eigenvalues of the linearised step (ν = 0.65 ellipse, unit circle,
N = 32–120, free space and W = 2 alike):

    bending  Δt < 1.13 ds³,        springs  Δt < 4.53 ds / T_tens,        drops  Δt < 4.53 ds.

With the paper's T_tens = 1e4 the SPRINGS bind for every N below ~400, not bending: at N = 120
(ds = 0.065 on a ν = 0.65 vesicle) the bound is 2.9e-5 τc, so the paper's Δt = 1e-4 with
T_tens = 1e4 blows up within ~10 steps; Δt = 1e-4 is stable for T_tens ≲ 3e3 (τ_tens ≳ 3e-4 τc,
inside the paper's 1e-4–1e-3 range) where the bending bound 3.1e-4 is next.

Plain NumPy (``np.roll``) plus the Numba kernels of ``GreensFunction`` (its sum, or its dense
matrix times the weights: :data:`METHODS`), on the mirror half's rows when the scene is
symmetric; no linear solve.
"""
from __future__ import annotations

import math

import numpy as np

from .curve import Curve
from .flow import poiseuille
from .greens import is_unbounded
from .mirror import n_rows, position_map
from .particles import ParticleKind, make_kind
from .potentials import GreensFunction
from .stepper import State

__all__ = ["PAPER_N", "PAPER_DT", "PAPER_T_TENS", "SELF_TERMS", "METHODS", "fd_geometry",
           "fd_curvature", "fd_tension", "fd_force", "paper_velocities", "paper_step",
           "initial_ds0", "stable_dt"]

PAPER_N = 120
"""Nodes per membrane. The paper: "Each membrane is described by N_mem = 120 nodes" (Table I also
reports N_mem = 180 and 240 with the same ΔX_f = 5.83)."""

PAPER_DT = 1e-4
"""Time step in τc. The paper: "whose positions are updated each Δt = 10⁻⁴ τc (i.e. this
corresponds to the time step)"; "We obtained almost the same results for Δt = 5·10⁻⁵ τc"."""

PAPER_T_TENS = 1e4
"""Spring stiffness in κ/R² (vesicles). The paper: "each material point is linked to each of its
two neighbors via a very stiff 'spring' ... If the spring stiffness is denoted as T_tens, we can
define a time scale τ_tens = μ/(T_tens R_v) ... For most practical purposes τ_tens = 10⁻⁴–10⁻³ τc
has proven to be largely sufficient". In our units τ_tens = 1/T_tens τc, so 1e4 is
τ_tens = 1e-4 τc, the stiff end of that range. Beware: with PAPER_DT at PAPER_N it is 3.4× above
the explicit stability bound of the springs (:func:`stable_dt`: 2.9e-5 τc); T_tens ≲ 3e3 is
stable at Δt = 1e-4."""

SELF_TERMS = ("local", "skip")
"""How :func:`paper_velocities` treats the singular node j = i (module docstring)."""

BENDING_BOUND = 1.13
"""Explicit stability of the bending force: Δt < BENDING_BOUND·ds³ (measured, see module doc)."""
TENSION_BOUND = 4.53
"""Explicit stability of a tension T (springs, drops' line tension): Δt < TENSION_BOUND·ds/T."""



# ---- finite-difference geometry --------------------------------------------------------------

def _nodes(nodes) -> np.ndarray:
    if isinstance(nodes, Curve):
        nodes = nodes.nodes
    X = np.asarray(nodes, dtype=float)
    if X.ndim != 2 or X.shape[1] != 2 or X.shape[0] < 3:
        raise ValueError(f"nodes must have shape (N, 2) with N >= 3, got {X.shape}")
    return X


def fd_geometry(nodes) -> dict[str, np.ndarray]:
    """Centred finite-difference geometry of the closed polygon ``nodes`` (N, 2), counter-clockwise.

    Returns a dict of arrays:

    - ``seg`` (N, 2): ``X_{i+1} − X_i``; ``l`` (N,): its length ``l_{i+1/2}``; ``seg_t`` (N, 2):
      its unit vector (the tangent at the segment's midpoint);
    - ``ds`` (N,): node weights ``(l_{i−1/2} + l_{i+1/2})/2`` (the trapezoid rule's);
    - ``t``, ``n`` (N, 2): unit tangent from the centred difference ``X_{i+1} − X_{i−1}``, outward
      normal ``(t_y, −t_x)``;
    - ``c`` (N,): curvature ``c = −n·X_ss`` (``c > 0`` convex, ``1/r`` on a circle) with the
      three-point second difference on the chord lengths
      ``X_ss,i = 2 (seg_t_{i+1/2} − seg_t_{i−1/2}) / (l_{i−1/2} + l_{i+1/2})``.
    """
    X = _nodes(nodes)
    seg = np.roll(X, -1, axis=0) - X
    chord = np.hypot(seg[:, 0], seg[:, 1])  # l_{i+1/2}
    seg_t = seg / chord[:, None]
    ds = 0.5 * (chord + np.roll(chord, 1))
    d1 = np.roll(X, -1, axis=0) - np.roll(X, 1, axis=0)
    t = d1 / np.hypot(d1[:, 0], d1[:, 1])[:, None]
    n = np.column_stack((t[:, 1], -t[:, 0]))
    xss = (seg_t - np.roll(seg_t, 1, axis=0)) / ds[:, None]
    c = -(n * xss).sum(axis=1)
    return {"seg": seg, "l": chord, "seg_t": seg_t, "ds": ds, "t": t, "n": n, "c": c}


def fd_curvature(nodes) -> np.ndarray:
    """Signed curvature (N,) of the closed polygon ``nodes`` by centred finite differences
    (``fd_geometry``): second order in 1/N for smooth, smoothly spaced nodes, ``1/r`` to rounding on
    an equispaced circle of radius r."""
    return fd_geometry(nodes)["c"]


def _second_difference(f: np.ndarray, g: dict) -> np.ndarray:
    """``f_ss`` at the nodes: ``[(f_{i+1}−f_i)/l_{i+1/2} − (f_i−f_{i−1})/l_{i−1/2}] / ds_i``."""
    df = (np.roll(f, -1) - f) / g["l"]
    return (df - np.roll(df, 1)) / g["ds"]


def _rest_length(ds0, N: int) -> float | np.ndarray:
    """A scalar rest length, or one per segment ((N,) array); positive and finite."""
    v = np.asarray(ds0, dtype=float)
    if v.ndim != 0 and v.shape != (N,):
        raise ValueError(f"ds0 must be a scalar or have shape ({N},), got shape {v.shape}")
    if not (np.all(np.isfinite(v)) and np.all(v > 0.0)):
        raise ValueError(f"ds0={ds0!r} must be positive and finite")
    return float(v) if v.ndim == 0 else v


def fd_tension(nodes, T_tens: float = PAPER_T_TENS, ds0=None) -> np.ndarray:
    """The paper's springs in place of its multiplier ζ (§II.C.2): penalty tension
    ``ζ_{i+1/2} = T_tens (l_{i+1/2}/ds0 − 1)`` on each segment (N,): segment
    ``i`` joins nodes ``i`` and ``i+1``. ``ds0`` defaults to the polygon's mean chord."""
    g = fd_geometry(nodes)
    ds0 = float(g["l"].mean()) if ds0 is None else _rest_length(ds0, len(g["l"]))
    return float(T_tens) * (g["l"] / ds0 - 1.0)


def _force(X: np.ndarray, kind: ParticleKind, T_tens: float, ds0):
    """(force (N, 2), segment penalty tension ζ (N,) or None, geometry)."""
    g = fd_geometry(X)
    c, n = g["c"], g["n"]
    if not kind.inextensible:  # a drop: line tension 1
        return -c[:, None] * n, None, g
    T = float(T_tens)
    if not (math.isfinite(T) and T > 0.0):
        raise ValueError(f"T_tens={T_tens!r} must be positive and finite")
    ds0 = float(g["l"].mean()) if ds0 is None else _rest_length(ds0, len(g["l"]))
    zeta = T * (g["l"] / ds0 - 1.0)                 # on segments i+1/2
    css = _second_difference(c, g)
    bending = (css + 0.5 * c**3)[:, None] * n
    # ∂s(ζ t) at node i from the segment values: (ζ t)_{i+1/2} − (ζ t)_{i−1/2} over ds_i. This is
    # ζ_s t − c ζ n of the paper's force, and exactly the spring force −∂E/∂X_i / ds_i of
    # E = Σ (T/2) ds0 (l/ds0 − 1)²
    zt = zeta[:, None] * g["seg_t"]
    tension = (zt - np.roll(zt, 1, axis=0)) / g["ds"][:, None]
    return bending + tension, zeta, g


def fd_force(nodes, kind: str | ParticleKind, T_tens: float = PAPER_T_TENS, ds0=None):
    """Membrane force density (N, 2) of paper Eq. (3) by finite differences (docs/physics.md,
    "Membrane forces", κ = 1 or line tension 1):

    - ``"vesicle"``: ``(c_ss + c³/2) n + ∂s(ζ t)`` = ``(c_ss + c³/2) n − c ζ n + ζ_s t`` with the
      spring tension ``ζ_{i+1/2} = T_tens (l_{i+1/2}/ds0 − 1)`` on the segments (``ds0`` a scalar
      or one rest length per segment; it defaults to the mean chord, i.e. the polygon's present
      perimeter / N);
    - ``"drop"``: ``−c n`` (``T_tens``, ``ds0`` unused).
    """
    return _force(_nodes(nodes), make_kind(kind), T_tens, ds0)[0]


def initial_ds0(curves) -> list[float]:
    """Rest lengths for :func:`paper_step`: each curve's mean chord (polygon perimeter / N).

    Taking the chord rather than the arclength per node (``perimeter / N``, the default from
    ``State.reference_speeds``) makes the initial polygon a rest state of the springs on average;
    the arclength choice pre-stretches every spring by ``≈ c² ds²/24`` (the chord's sag).
    """
    out = []
    for c in curves:
        X = _nodes(c)
        seg = np.roll(X, -1, axis=0) - X
        out.append(float(np.hypot(seg[:, 0], seg[:, 1]).mean()))
    return out


def stable_dt(curves, kind: str | ParticleKind, T_tens: float = PAPER_T_TENS) -> float:
    """Largest stable explicit Euler step (τc) for these particles:
    ``min(1.13 ds³, 4.53 ds/T_tens)`` for vesicles, ``4.53 ds`` for drops, with ``ds`` the mean
    chord (module docstring). Linear stability: a step at this bound neither grows nor decays the
    zigzag mode; take a margin."""
    ds = min(float(fd_geometry(c)["l"].mean()) for c in curves)
    if not make_kind(kind).inextensible:
        return TENSION_BOUND * ds
    return min(BENDING_BOUND * ds**3, TENSION_BOUND * ds / float(T_tens))


# ---- velocity --------------------------------------------------------------------------------

METHODS = ("sum", "matrix")
"""How :func:`paper_velocities` evaluates the kernel sum: ``"sum"`` (the default,
``GreensFunction.sum``: the closed-form images pair by pair and the tabulated smooth part through
a grid when that is cheaper) or ``"matrix"`` (the dense kernel matrix of
``GreensFunction.matrix``, the one the implicit schemes build, times the weights). Both give the
same numbers to rounding (tests/test_paper_scheme.py). Measured side by side, with the mirror
half, per explicit step of the W = 6 vesicle pair: 1.38 / 1.65 / 2.06 / 2.49 ms at
N = 40 / 64 / 96 / 120 for ``"sum"`` against 1.38 / 2.38 / 4.25 / 6.12 for ``"matrix"``: an
explicit step needs one product, and the grid makes its smooth part O(N)."""


def _mirror_rows(sizes) -> np.ndarray:
    """Indices, in the stacked node list, of nodes ``0 … N/2`` of each particle (the rows the
    mirror reduction keeps, ``mirror.n_rows``)."""
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return np.concatenate([s + np.arange(n_rows(n))
                           for s, n in zip(starts, sizes, strict=True)])


def _matrix_velocities(greens: GreensFunction, T, X, w, sizes, mirror: bool) -> np.ndarray:
    """``K(T, X) @ w`` by dense blocks: one block for all particles, or one per pair of particles
    where some pair between different particles takes the mode series (particles apart along a
    channel, ``GreensFunction.matrix``). One block is cheaper otherwise (W = 6, ΔX = 4: 3.6 ms
    against 5.7 for four; at W = 2, ΔX = 5, 15.7 against 8.7 with the modes), and the scheme gets
    the cheaper of the two."""
    starts = np.concatenate([[0], np.cumsum(sizes)])
    row_starts = np.concatenate([[0], np.cumsum([n_rows(n) if mirror else n for n in sizes])])
    parts = [(np.ascontiguousarray(T[row_starts[a]:row_starts[a + 1]]),
              X[starts[a]:starts[a + 1]]) for a in range(len(sizes))]
    if not any(greens.modes_for(Ta, Xb) for a, (Ta, _) in enumerate(parts)
               for b, (_, Xb) in enumerate(parts) if a != b):
        return (greens.matrix(T, X) @ w.ravel()).reshape(-1, 2)
    u = np.zeros_like(T)
    for a, (Ta, _) in enumerate(parts):
        for b, (_, Xb) in enumerate(parts):
            wb = w[starts[b]:starts[b + 1]]
            u[row_starts[a]:row_starts[a + 1]] += (greens.matrix(Ta, Xb)
                                                   @ wb.ravel()).reshape(-1, 2)
    return u


def _mirror_expand(u_half: np.ndarray, sizes) -> list[np.ndarray]:
    """Each particle's (N, 2) velocities from those at its nodes ``0 … N/2``, by the position
    map of the mirror reduction (``mirror.position_map``): node ``N − k`` moves as node ``k``
    mirrored, and the nodes on the axis have no x2 velocity."""
    out, at = [], 0
    for n in sizes:
        h = n_rows(n)
        pm = position_map(n)
        out.append(pm.expand(u_half[at:at + h].ravel()[pm.keep]).reshape(n, 2))
        at += h
    return out


def paper_velocities(node_sets, forces, geometries, greens: GreensFunction, Ca: float, W,
                     self_term: str = "local", mirror: bool = False,
                     method: str = "sum") -> list[np.ndarray]:
    """Paper Eq. (16) by the trapezoid rule:
    ``u∞ + (1/4π) Σ_particles Σ_j G(X_i, Y_j)·f_j ds_j`` at every node: the trapezoid rule over
    all particles' nodes at once, with the singular node handled as ``self_term`` says (module
    docstring).

    ``mirror``: the particles are centred on ``x2 = 0`` and mirror-symmetric, node ``k`` mirroring
    node ``N − k`` (``solver.mirror``); the velocity is then evaluated at nodes ``0 … N/2`` only
    and mirrored, half the kernel work, as the implicit schemes' folded system does. ``method``:
    :data:`METHODS`. The scheme is the paper's either way; these are the same engineering our
    schemes get (issue 13)."""
    if self_term not in SELF_TERMS:
        raise ValueError(f"self_term={self_term!r}: expected one of {SELF_TERMS}")
    if method not in METHODS:
        raise ValueError(f"method={method!r}: expected one of {METHODS}")
    sizes = [len(x) for x in node_sets]
    if mirror and any(n % 2 for n in sizes):
        raise ValueError(f"mirror=True needs an even number of nodes per particle, got {sizes}")
    X = np.ascontiguousarray(np.concatenate(node_sets))
    w = np.ascontiguousarray(np.concatenate([f * g["ds"][:, None]
                                             for f, g in zip(forces, geometries, strict=True)]))
    if not np.all(np.isfinite(w)):
        raise ValueError("paper_step: a force density is not finite (the explicit step is "
                         "unstable: dt above the bound of stable_dt?)")
    rows = _mirror_rows(sizes) if mirror else slice(None)
    T = np.ascontiguousarray(X[rows])
    if method == "matrix":
        u = _matrix_velocities(greens, T, X, w, sizes, mirror)
    else:
        u = np.zeros_like(T)
        greens.sum(T, X, w, u)
    if self_term == "local":
        lnW = 0.0 if greens.W is None else math.log(greens.W)
        ds = np.concatenate([g["ds"] for g in geometries])[rows]
        t = np.concatenate([g["t"] for g in geometries])[rows]
        wr = w[rows]
        u += (np.log(2.0 * np.pi / ds) + lnW)[:, None] * wr + t * (t * wr).sum(axis=1)[:, None]
    u /= 4.0 * np.pi
    u += poiseuille(T, W, Ca)
    if mirror:
        return _mirror_expand(u, sizes)
    return np.split(u, np.cumsum(sizes)[:-1])


# ---- the step --------------------------------------------------------------------------------

def _default_ds0(state: State) -> list[float]:
    out = []
    for c, ref in zip(state.curves, state.reference_speeds, strict=True):
        ref = np.asarray(ref, dtype=float)
        if ref.size:
            out.append(float(ref.mean()) * 2.0 * np.pi / ref.size)   # initial perimeter / N
        else:
            out.append(c.perimeter / c.N)
    return out


def paper_step(state: State, kind: str | ParticleKind, greens: GreensFunction, Ca: float, W,
               dt: float, T_tens: float = PAPER_T_TENS, ds0: list[float] | None = None,
               self_term: str = "local", mirror: bool = False, method: str = "sum",
               n_steps: int = 1) -> State:
    """``n_steps`` explicit Euler steps of the paper's scheme, paper Eq. (22): ``X ← X + dt u(X)``
    for every node.

    ``kind`` (a kind of ``solver.particles`` or its name): an inextensible one (vesicles: bending +
    springs of stiffness ``T_tens`` and rest length ``ds0[k]`` for particle k, a scalar or an (N,)
    array of per-segment rest lengths) or not (drops: line tension; the new nodes are then moved
    to equal arclength along the new shape, ``Curve.redistribute``). ``ds0`` defaults to each
    particle's initial perimeter / N from ``state.reference_speeds`` (``mean(ref)·2π/N``; see
    :func:`initial_ds0` for the chord alternative). ``greens`` must be ``GreensFunction(W)``.

    Returns a new ``State`` (``t + n_steps·dt``, same offset and reference speeds) whose
    multipliers are the membrane tension ``σ = ζ − (3/2) c²`` at each node (ζ the mean of its two
    segments' penalty tensions; of the last step's start), the same quantity as the implicit
    scheme's multiplier, for vesicles; empty arrays for drops. Raises ``ValueError`` when the step
    produces a non-finite or clockwise contour (the explicit instability: see :func:`stable_dt`).
    ``self_term``: the singular node's treatment, ``"local"`` (default) or ``"skip"`` (unstable;
    module docstring). ``mirror`` and ``method``: as :func:`paper_velocities`. The step depends
    on the positions only: the incoming multipliers are not used. ``n_steps`` > 1 runs the steps
    on bare node arrays and builds the contours (and so checks them) after the last one only:
    the same steps, without a ``Curve`` and a ``State`` per step (the drops' redistribution
    needs its ``Curve`` every step).

    It advances the material nodes of paper Eq. (21).
    """
    kind = make_kind(kind)
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt={dt!r} must be positive and finite")
    if (greens.W is None) != is_unbounded(W) or (greens.W is not None and greens.W != float(W)):
        raise ValueError(f"greens.W={greens.W!r} does not match W={W!r}")
    if ds0 is None:
        ds0 = _default_ds0(state)
    if len(ds0) != len(state.curves):
        raise ValueError(f"ds0 has {len(ds0)} entries for {len(state.curves)} particles")
    nodes = [c.nodes for c in state.curves]
    n_steps = int(n_steps)
    if n_steps < 1:
        raise ValueError(f"n_steps={n_steps!r} must be at least 1")
    for step in range(n_steps):
        t_new = state.t + (step + 1) * dt
        forces, zetas, geoms = [], [], []
        for X, d0 in zip(nodes, ds0, strict=True):
            f, zeta, g = _force(X, kind, T_tens, d0)
            forces.append(f)
            zetas.append(zeta)
            geoms.append(g)
        us = paper_velocities(nodes, forces, geoms, greens, Ca, W, self_term, mirror, method)
        new_nodes = [X + dt * u for X, u in zip(nodes, us, strict=True)]
        if kind.inextensible and step < n_steps - 1:
            # the contour is checked (Curve) once, at the end of the substeps: a blow-up is
            # caught there, or earlier as a non-finite force
            nodes = new_nodes
            continue
        curves = []
        for k, new in enumerate(new_nodes):
            try:
                curve = Curve(new)
            except ValueError as exc:
                raise ValueError(f"paper_step: particle {k} at t = {t_new:.6g}: {exc} (the "
                                 f"explicit step is unstable for dt = {dt:g}: see stable_dt, "
                                 "1.13 ds³ and 4.53 ds/T_tens for vesicles, 4.53 ds for drops)"
                                 ) from None
            # a drop: equal arclength along the new shape after every step
            curves.append(curve if kind.inextensible else curve.redistribute())
        nodes = [c.nodes for c in curves]
    mults = []
    for zeta, g in zip(zetas, geoms, strict=True):
        if zeta is None:  # a drop: no multiplier
            mults.append(np.zeros(0))
        else:
            # the state's multiplier is the tension σ under both schemes: the paper's force
            # (c_ss + c³/2) n − cζ n + ζ_s t is −X_ssss + ∂s(σ X_s) with σ = ζ − (3/2) c²
            zeta_node = 0.5 * (zeta + np.roll(zeta, 1))
            mults.append(zeta_node - 1.5 * g["c"] ** 2)
    return State(curves, mults, state.reference_speeds, state.t + n_steps * dt,
                 state.offset)
