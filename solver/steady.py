"""Stationary particles solved directly: Newton–Krylov on the steady equations (docs/steady.md).

A configuration is stationary when every particle's shape is steady in a frame that moves along
the channel: the membrane velocity of paper Eq. (12), relative to the frame, is tangential
everywhere (material points tank-tread along a fixed contour). For a pair held at ΔX each
particle has its own frame velocity ``U_p`` and the pair's drift ``ΔU = U_0 − U_1`` (paper
Eq. (20)) is the output; left free, one ``U`` is shared and ΔX is where ``ΔU = 0``.

Unknowns, per particle p of N nodes (``Layout``):

- ``η_p`` (N): the nodes' normal displacement from a reference contour, ``X = X_ref + η n_ref``
  (only normal: the tangential positions of the nodes are a gauge, not a shape);
- ``σ_p`` (N, vesicles): the membrane tension;
- ``π_p``: a uniform normal velocity, the multiplier of the area constraint;
- ``μ_p`` (vesicles): a uniform surface divergence, the multiplier of the perimeter constraint;

and the frame velocities (one shared ``U``, or one ``U_p`` per particle when ΔX is held). Rows:

- normal (N): ``n·(u − U_p e1) + π_p = 0`` (the steady shape), scaled by a velocity ``V``;
- inextensibility (N, vesicles): ``X_s·∂s u + μ_p = 0``, scaled by ``V`` (paper Eq. (4)'s
  constraint on the membrane velocity);
- area and perimeter at their reference values (the dynamics conserves both, so the steady
  equations alone leave them free: the multipliers π, μ take the two rows' place in the count and
  come out at the quadrature's error, ~1e-10, which ``SteadyState`` reports);
- the frame: the area centroid of particle 0 (of every particle when ΔX is held) along x1 fixed.

The Nyquist (node-to-node) mode of η has no stiffness in the spectral operators (the stepper
removes it after every step, ``Curve.without_nyquist``): it is pinned to zero by its own row, in
place of the normal row's Nyquist part. The tension's Nyquist mode is not: it is what holds the
divergence's Nyquist part at zero (pinning it instead left a Nyquist stretching rate of 0.33 in
the W = 6 stationary pair and moved its linearised pair rate from −1.2e-4 to +0.014).

The Jacobian is applied by finite differences of the residual; GMRES on it is preconditioned by
the frozen linearisation that the semi-implicit step solves (``preconditioner``: the single-layer
blocks and the stiff force operators of ``solver.stepper.freeze``, the Picard iteration of a
semi-implicit step at Δt → ∞, as in Tuckerman's Stokes preconditioning). ``jacobian="dense"``
builds the full finite-difference Jacobian instead (small problems, the eigenvalues).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import scipy.linalg

from . import membrane, potentials
from .curve import Curve, fourier_eval
from .flow import poiseuille
from .particles import make_kind

RESIDUAL_TOL = 1e-9
"""Relative residual (every row scaled as in the module docstring, max norm) below which a state
is reported as stationary (issue 14)."""
MAX_NEWTON = 30
"""Newton iterations before a solve gives up and says so."""
FD_STEP = 1e-7
"""Finite-difference step of the Jacobian–vector products, in the scaled unknowns (the error of a
product is ~FD_STEP·|F''| + 1e-16/FD_STEP·|F|, both ~1e-8 of the residual's scale)."""
FD_STEP_SHAPE = 1e-5
"""Central-difference step of ``SteadyProblem.jacobian``'s Fourier columns (divided by 1 + k²)."""
RESOLVED_MODES = 1.0 / 3.0
"""``eigenvalues`` keeps the shape modes of wavenumber ≤ this fraction of N (the 2/3 rule): the
modes near N/2 are not resolved, and the steady discretisation gives one of them a spurious
growth (a k = 31 mode of the W = 6, Ca = 10 parachute at N = 64 grew at +0.68/τc in the
linearisation, while the time stepper started along it kept the shape)."""
REDISTRIBUTE_TOL = 1e-15
"""Arclength tolerance (× the perimeter) of each iterate's redistribution: at round-off, so that
the residual is a smooth function of η (at ``Curve.redistribute``'s default 1e-12 the Newton
iterations it stops after change with η, the finite-difference products carry ~1e-12/FD_STEP
of noise, and the held W = 6 solve stalled at a residual of 2e-5)."""
GMRES_RESTART = 60
"""Krylov vectors kept per GMRES cycle (the preconditioned system needs ~5–30)."""


@dataclass(frozen=True)
class Layout:
    """Where each particle's unknowns and rows sit in the flat vectors (the same offsets for
    both: the system is square, one row block per unknown block)."""

    N: tuple[int, ...]
    m: tuple[int, ...]
    """Tension unknowns per particle (N for vesicles, 0 for drops)."""
    held: bool

    @property
    def n(self) -> int:
        return len(self.N)

    def block(self, p: int) -> int:
        """Length of particle p's block: η, σ, π, (μ)."""
        return self.N[p] + self.m[p] + 1 + (1 if self.m[p] else 0)

    def start(self, p: int) -> int:
        return sum(self.block(q) for q in range(p))

    @property
    def n_frames(self) -> int:
        return self.n if self.held else 1

    @property
    def size(self) -> int:
        return self.start(self.n) + self.n_frames

    def eta(self, p: int) -> slice:
        s = self.start(p)
        return slice(s, s + self.N[p])

    def sigma(self, p: int) -> slice:
        s = self.start(p) + self.N[p]
        return slice(s, s + self.m[p])

    def pi(self, p: int) -> int:
        return self.start(p) + self.N[p] + self.m[p]

    def mu(self, p: int) -> int | None:
        return self.pi(p) + 1 if self.m[p] else None

    def frame(self, p: int) -> int:
        """Index of the frame velocity that particle p's rows use."""
        return self.start(self.n) + (p if self.held else 0)


def _nyquist(N: int) -> np.ndarray | None:
    """The unit Nyquist vector (−1)^k/√N of even N (None for odd N)."""
    if N % 2:
        return None
    return (-1.0) ** np.arange(N) / math.sqrt(N)


def _without_nyquist(v: np.ndarray) -> tuple[np.ndarray, float]:
    q = _nyquist(len(v))
    if q is None:
        return v, 0.0
    a = float(q @ v)
    return v - a * q, a


@dataclass
class SteadyState:
    """A solution (or the last iterate) of ``SteadyProblem.solve``: the contours, tensions and
    frame velocities, ΔX and ΔU (paper Eqs. (19), (20)), the area and perimeter multipliers
    (π, μ: ~0 at a true steady state), the residual history, and whether it converged."""

    curves: list[Curve]
    sigmas: list[np.ndarray]
    U: np.ndarray
    delta_x: float
    delta_u: float
    residual: float
    history: list[float]
    converged: bool
    pi: np.ndarray
    mu: np.ndarray
    gmres_iterations: list[int] = field(default_factory=list)
    residual_evaluations: int = 0


class SteadyProblem:
    """The steady equations of one configuration (module docstring).

    ``kind``: a particle kind or its name; ``references``: the contours the normal displacements
    are measured from (and whose area, perimeter and x1 centroids are held); ``sigmas``: the
    starting tensions (vesicles); ``held``: ΔX held at the references' (each particle's x1
    centroid fixed, one frame velocity each) instead of free with ΔU = 0 imposed.
    """

    def __init__(self, kind, references: list[Curve], W, Ca: float, *, held: bool = False,
                 sigmas: list[np.ndarray] | None = None, kernel_tol: float | None = None,
                 area: list[float] | None = None, perimeter: list[float] | None = None):
        self.kind = make_kind(kind)
        self.W = None if W is None or (isinstance(W, float) and math.isinf(W)) else float(W)
        self.Ca = float(Ca)
        if not references:
            raise ValueError("a steady problem needs at least one particle")
        self.greens = (potentials.GreensFunction(self.W) if kernel_tol is None
                       else potentials.GreensFunction(self.W, kernel_tol))
        # equal arclength, node 0 kept: the parametrisation every iterate is put back to
        # (``curves_of``), the tensions carried to the same material parameters
        thetas = [c.redistribution_parameters() for c in references]
        self.refs = [c.resampled_at(th) for c, th in zip(references, thetas, strict=True)]
        m = tuple(self.kind.multiplier_size(c.N) for c in self.refs)
        self.layout = Layout(tuple(c.N for c in self.refs), m, bool(held))
        self.area0 = np.array(area if area is not None else [c.area for c in self.refs])
        self.perimeter0 = np.array(perimeter if perimeter is not None
                                   else [c.perimeter for c in self.refs])
        self.x1_0 = np.array([c.centroid[0] for c in self.refs])
        self.sigma0 = ([fourier_eval(np.asarray(s, dtype=float), th) if len(s) else np.zeros(0)
                        for s, th in zip(sigmas, thetas, strict=True)] if sigmas is not None
                       else [np.zeros(k) for k in m])
        # scales: the velocity rows by the imposed flow's variation over the particles (a
        # symmetric parachute does not tank-tread: its membrane is at rest in its frame, so the
        # start's own relative speeds can be ~ΔU), at least the relaxation speed R/τc
        spread = [float(np.abs(poiseuille(c.nodes, self.W, self.Ca)[:, 0]
                               - poiseuille(c.centroid, self.W, self.Ca)[0]).max())
                  for c in self.refs]
        self.V = max(1.0, *spread)
        sig = max([float(np.abs(s).max()) for s in self.sigma0 if s.size] + [1.0])
        self.scale = np.ones(self.layout.size)
        L = self.layout
        for p in range(L.n):
            self.scale[L.sigma(p)] = sig
            self.scale[L.pi(p)] = self.V
            if L.mu(p) is not None:
                self.scale[L.mu(p)] = self.V
            self.scale[L.frame(p)] = self.V
        self.evaluations = 0

    # ---- the unknowns ------------------------------------------------------------------------
    def initial_guess(self) -> np.ndarray:
        """η = 0, the given tensions, π = μ = 0, and each frame velocity the x1 velocity of its
        particle's area centroid, ``(1/A)∮ x1 (u·n) ds`` (of particle 0 for a shared frame)."""
        L = self.layout
        y = np.zeros(L.size)
        u, _ = self._velocities(self.refs, self.sigma0)
        for p, c in enumerate(self.refs):
            y[L.sigma(p)] = self.sigma0[p]
            cx = c.centroid[0]
            vel = float(((c.nodes[:, 0] - cx) * (u[p] * c.normal).sum(1)) @ c.ds) / c.area
            if L.held or p == 0:
                y[L.frame(p)] = vel
        return y

    def curves_of(self, y: np.ndarray) -> list[Curve]:
        L = self.layout
        out = []
        for p, c in enumerate(self.refs):
            eta, _ = _without_nyquist(y[L.eta(p)])
            out.append(Curve(c.nodes + eta[:, None] * c.normal).redistribute(tol=REDISTRIBUTE_TOL))
        return out

    def sigmas_of(self, y: np.ndarray) -> list[np.ndarray]:
        L = self.layout
        return [y[L.sigma(p)].copy() for p in range(L.n)]

    # ---- the equations -----------------------------------------------------------------------
    def _velocities(self, curves: list[Curve], sigmas: list[np.ndarray]):
        """Membrane velocities (paper Eq. (12) with u∞ of Eq. (6)) at every node, and the
        single-layer matrix they came from."""
        S = potentials.single_layer_matrix(curves, self.greens)
        f = np.concatenate([(self.kind.force(c, s) if s.size else self.kind.force(c)).ravel()
                            for c, s in zip(curves, sigmas, strict=True)])
        u = S @ f
        out, k = [], 0
        for c in curves:
            out.append(u[k:k + 2 * c.N].reshape(-1, 2) + poiseuille(c.nodes, self.W, self.Ca))
            k += 2 * c.N
        return out, S

    def residual(self, y: np.ndarray, with_parts: bool = False):
        """The scaled residual ``F(y)`` (module docstring); with ``with_parts`` also the curves,
        tensions, velocities and single-layer matrix (for the preconditioner)."""
        self.evaluations += 1
        L = self.layout
        curves = self.curves_of(y)
        sigmas = self.sigmas_of(y)
        u, S = self._velocities(curves, sigmas)
        F = np.empty(L.size)
        for p, c in enumerate(curves):
            U = y[L.frame(p)]
            rel = u[p] - [U, 0.0]
            normal = (rel * c.normal).sum(1) + y[L.pi(p)]
            if L.m[p]:
                normal = normal + y[L.mu(p)] * c.curvature
            normal, _ = _without_nyquist(normal)
            F[L.eta(p)] = normal / self.V + _nyquist_part(y[L.eta(p)])
            if L.m[p]:
                div = membrane.surface_divergence_operator(c) @ u[p].ravel()
                F[L.sigma(p)] = div / self.V
                F[L.mu(p)] = (c.perimeter - self.perimeter0[p]) / self.perimeter0[p]
            F[L.pi(p)] = (c.area - self.area0[p]) / self.area0[p]
        for p in range(L.n_frames):
            F[L.start(L.n) + p] = curves[p].centroid[0] - self.x1_0[p]
        if with_parts:
            return F, (curves, sigmas, u, S)
        return F

    # ---- the linear algebra ------------------------------------------------------------------
    def preconditioner(self, y: np.ndarray, parts) -> np.ndarray:
        """The frozen Jacobian (in the unknowns y, unscaled): the single-layer blocks ``S_ij`` of
        the current state times the stiff force operators (``kind.stiff_operator``: bending, and
        the tension's pull at the current σ) and the tension operator, projected on the normals
        and on the surface divergence; the normal's rotation by ∂s η against the tangential
        velocity; the gradients of area, perimeter and centroid. What it leaves out (the shape
        dependence of S and of the operators themselves) GMRES supplies."""
        curves, sigmas, u, S = parts
        L = self.layout
        P = np.zeros((L.size, L.size))
        off = np.concatenate([[0], np.cumsum([2 * c.N for c in curves])])
        stiff, Cs = [], []
        for c, s in zip(curves, sigmas, strict=True):
            Lop, _ = self.kind.stiff_operator(c, s if s.size else None)
            stiff.append(Lop)
            Cs.append(membrane.tension_operator(c) if s.size else None)
        for i, ci in enumerate(curves):
            n_i = ci.normal
            Ni = _normal_rows(n_i)  # (N, 2N): picks n·
            Di = membrane.surface_divergence_operator(ci) if L.m[i] else None
            for j, cj in enumerate(curves):
                Sij = S[off[i]:off[i + 1], off[j]:off[j + 1]]
                # δX_j = n_ref δη_j  →  δf = (L ⊗ I) δX_j
                nj = self.refs[j].normal
                dX = np.zeros((2 * cj.N, cj.N))
                dX[0::2] = np.diag(nj[:, 0])
                dX[1::2] = np.diag(nj[:, 1])
                SdF = membrane.times_per_component(Sij, stiff[j]) @ dX
                P[L.eta(i), L.eta(j)] += Ni @ SdF / self.V
                if Di is not None:
                    P[L.sigma(i), L.eta(j)] += Di @ SdF / self.V
                if L.m[j]:
                    SC = Sij @ Cs[j]
                    P[L.eta(i), L.sigma(j)] += Ni @ SC / self.V
                    if Di is not None:
                        P[L.sigma(i), L.sigma(j)] += Di @ SC / self.V
            # the imposed flow's gradient and the normal's rotation, on the particle itself
            rel = u[i] - [y[L.frame(i)], 0.0]
            ni_ref = self.refs[i].normal
            grad = -2.0 * self.Ca * ci.nodes[:, 1] * n_i[:, 0] * ni_ref[:, 1]
            Ds = membrane.arclength_derivative_matrix(ci)
            P[L.eta(i), L.eta(i)] += (np.diag(grad) - (rel * ci.tangent).sum(1)[:, None] * Ds
                                      ) / self.V
            P[L.eta(i), L.pi(i)] = 1.0 / self.V
            P[L.eta(i), L.frame(i)] = -n_i[:, 0] / self.V
            if L.m[i]:
                P[L.eta(i), L.mu(i)] = ci.curvature / self.V
                P[L.mu(i), L.eta(i)] = ci.curvature * ci.ds / self.perimeter0[i]
            P[L.pi(i), L.eta(i)] = ci.ds / self.area0[i]
        for p in range(L.n_frames):
            c = curves[p]
            row = L.start(L.n) + p
            P[row, L.eta(p)] = (c.nodes[:, 0] - c.centroid[0]) * c.ds / c.area
        # the Nyquist part of η: the residual sees it only through its own rows
        for i, ci in enumerate(curves):
            q = _nyquist(ci.N)
            if q is None:
                continue
            Q = np.outer(q, q)
            sl = L.eta(i)
            P[sl] -= Q @ P[sl]
            P[:, sl] -= P[:, sl] @ Q
            P[sl, sl] += Q
        return P

    def _shape_columns(self) -> np.ndarray:
        """Indices of the η unknowns: the only ones the residual is nonlinear in (it is linear in
        σ, π, μ and U, whose columns ``preconditioner`` holds exactly)."""
        L = self.layout
        return np.concatenate([np.arange(L.eta(p).start, L.eta(p).stop) for p in range(L.n)])

    def jacobian(self, y: np.ndarray, F: np.ndarray | None = None, parts=None) -> np.ndarray:
        """The full Jacobian. The η columns by central differences along each particle's Fourier
        modes ``cos kθ``, ``sin kθ`` with steps ``FD_STEP_SHAPE/(1 + k²)`` (a mode's curvature
        grows as k², so its quadratic term stays ~(FD_STEP_SHAPE)² of its linear one), then
        mapped back to the nodes; the columns of the unknowns the residual is linear in (σ, π,
        μ, U) from ``preconditioner``, which has them exactly. Node by node, one-sided, a kink's
        curvature made the columns wrong by ~1e-4 of themselves, more than the pair mode's
        whole rate (~1e-5 of the matrix scale)."""
        if F is None or parts is None:
            F, parts = self.residual(y, with_parts=True)
        J = self.preconditioner(y, parts)
        L = self.layout
        for p in range(L.n):
            cols = np.arange(L.eta(p).start, L.eta(p).stop)
            T, k = _fourier_basis(L.N[p])
            JT = np.empty((len(F), L.N[p]))
            for m in range(L.N[p]):
                h = FD_STEP_SHAPE / (1.0 + k[m] ** 2)
                d = np.zeros_like(y)
                d[cols] = h * T[:, m]
                JT[:, m] = (self.residual(y + d) - self.residual(y - d)) / (2.0 * h)
            J[:, cols] = JT @ T.T  # T is orthogonal
        return J

    def solve(self, y0: np.ndarray | None = None, *, tol: float = RESIDUAL_TOL,
              max_iter: int = MAX_NEWTON, jacobian: str = "krylov") -> SteadyState:
        """Newton's method from ``y0`` (default ``initial_guess``) until the relative residual is
        ≤ ``tol``. ``jacobian``: ``"krylov"`` (GMRES on finite-difference products,
        preconditioned by ``preconditioner``) or ``"dense"`` (the full finite-difference
        Jacobian: quadratic convergence, for small problems). Each step is damped by
        backtracking until the residual falls."""
        if jacobian not in ("krylov", "dense"):
            raise ValueError(f"jacobian={jacobian!r}: expected 'krylov' or 'dense'")
        y = self.initial_guess() if y0 is None else np.array(y0, dtype=float)
        self.evaluations = 0
        F, parts = self.residual(y, with_parts=True)
        history = [float(np.abs(F).max())]
        its: list[int] = []
        converged = history[-1] <= tol
        for _ in range(max_iter):
            if converged:
                break
            if jacobian == "dense":
                dy = scipy.linalg.solve(self.jacobian(y, F, parts), -F)
            else:
                P = self.preconditioner(y, parts)
                lu = scipy.linalg.lu_factor(P)
                forcing = min(1e-2, max(history[-1], 1e-12) ** 0.5)
                dy, k = _gmres(partial(self._jv, y, F, P), -F,
                               partial(scipy.linalg.lu_solve, lu), forcing)
                its.append(k)
            step = 1.0
            for _ in range(12):
                y_new = y + step * dy
                try:
                    F_new, parts_new = self.residual(y_new, with_parts=True)
                except ValueError:  # a contour that is no longer a simple curve
                    step *= 0.5
                    continue
                # descent in the 2-norm, which the Newton direction guarantees (GMRES minimises
                # it); the max norm of one row block can rise while the rest falls
                if np.linalg.norm(F_new) < (1.0 - 1e-4 * step) * np.linalg.norm(F):
                    break
                step *= 0.5
            else:
                break
            y, F, parts = y_new, F_new, parts_new
            history.append(float(np.abs(F).max()))
            converged = history[-1] <= tol
        return self._state(y, history, converged, its)

    def _jv(self, y: np.ndarray, F: np.ndarray, P: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J v``: finite differences along v's η part, ``P`` (``preconditioner``, exact there)
        for the rest."""
        e = self._shape_columns()
        ve = np.zeros_like(v)
        ve[e] = v[e]
        out = P @ (v - ve)
        ne = float(np.abs(ve).max())
        if ne > 0.0:
            h = FD_STEP / ne
            out += (self.residual(y + h * ve) - F) / h
        return out

    def _state(self, y, history, converged, its) -> SteadyState:
        L = self.layout
        curves = self.curves_of(y)
        U = np.array([y[L.frame(p)] for p in range(L.n)])
        dx = float(curves[0].centroid[0] - curves[1].centroid[0]) if L.n > 1 else math.nan
        du = float(U[0] - U[1]) if L.n > 1 else math.nan
        return SteadyState(curves, self.sigmas_of(y), U, dx, du, history[-1], history, converged,
                           np.array([y[L.pi(p)] for p in range(L.n)]),
                           np.array([y[L.mu(p)] for p in range(L.n) if L.mu(p) is not None]),
                           its, self.evaluations)


def _nyquist_part(v: np.ndarray) -> np.ndarray:
    q = _nyquist(len(v))
    return np.zeros_like(v) if q is None else (q @ v) * q


def _fourier_basis(N: int) -> tuple[np.ndarray, np.ndarray]:
    """An orthonormal real Fourier basis of R^N (columns: 1, cos θ, sin θ, …, and the Nyquist
    mode for even N) and the wavenumber of each column."""
    th = 2.0 * np.pi * np.arange(N) / N
    cols, ks = [np.full(N, 1.0 / math.sqrt(N))], [0]
    for k in range(1, (N - 1) // 2 + 1):
        cols += [np.cos(k * th) * math.sqrt(2.0 / N), np.sin(k * th) * math.sqrt(2.0 / N)]
        ks += [k, k]
    if N % 2 == 0:
        cols.append((-1.0) ** np.arange(N) / math.sqrt(N))
        ks.append(N // 2)
    return np.column_stack(cols), np.array(ks, dtype=float)


def _normal_rows(n: np.ndarray) -> np.ndarray:
    """(N, 2N) matrix of ``u ↦ n·u`` at each node (interleaved columns)."""
    N = n.shape[0]
    M = np.zeros((N, 2 * N))
    M[np.arange(N), 2 * np.arange(N)] = n[:, 0]
    M[np.arange(N), 2 * np.arange(N) + 1] = n[:, 1]
    return M


def _gmres(apply, b: np.ndarray, precond, rtol: float, restart: int = GMRES_RESTART,
           max_cycles: int = 4) -> tuple[np.ndarray, int]:
    """Right-preconditioned restarted GMRES (modified Gram–Schmidt, Givens rotations) for
    ``A x = b`` with ``A = apply``, ``M⁻¹ = precond``: the x it returns and the Krylov vectors it
    used. Written out (rather than scipy's) for the right preconditioning and the count."""
    x = np.zeros_like(b)
    beta0 = float(np.linalg.norm(b))
    total = 0
    if beta0 == 0.0:
        return x, 0
    for _ in range(max_cycles):
        r = b - apply(x) if total else b.copy()
        beta = float(np.linalg.norm(r))
        if beta <= rtol * beta0:
            break
        V = np.zeros((restart + 1, len(b)))
        Z = np.zeros((restart, len(b)))
        H = np.zeros((restart + 1, restart))
        cs, sn = np.zeros(restart), np.zeros(restart)
        g = np.zeros(restart + 1)
        g[0] = beta
        V[0] = r / beta
        k = 0
        for k in range(restart):
            Z[k] = precond(V[k])
            w = apply(Z[k])
            total += 1
            for i in range(k + 1):
                H[i, k] = w @ V[i]
                w = w - H[i, k] * V[i]
            H[k + 1, k] = np.linalg.norm(w)
            if H[k + 1, k] > 0:
                V[k + 1] = w / H[k + 1, k]
            for i in range(k):
                a, c = H[i, k], H[i + 1, k]
                H[i, k], H[i + 1, k] = cs[i] * a + sn[i] * c, -sn[i] * a + cs[i] * c
            d = math.hypot(H[k, k], H[k + 1, k])
            cs[k], sn[k] = (1.0, 0.0) if d == 0 else (H[k, k] / d, H[k + 1, k] / d)
            H[k, k] = d
            H[k + 1, k] = 0.0
            g[k + 1] = -sn[k] * g[k]
            g[k] = cs[k] * g[k]
            if abs(g[k + 1]) <= rtol * beta0:
                break
        m = k + 1
        c = scipy.linalg.solve_triangular(H[:m, :m], g[:m])
        x = x + c @ Z[:m]
        if abs(g[m]) <= rtol * beta0:
            break
    return x, total


# ---- stationary points, and their stability ----------------------------------------------------

SECANT_DX = 0.05
"""First ΔX step (R) of the secant on held solves that brackets a stationary point."""
SECANT_MAX = 25
"""Held solves a stationary point may take before it gives up and says so."""
POLISH_DX = 0.05
"""The secant hands over to the free Newton solve (ΔX an unknown, ΔU = 0 imposed) once its step
is below this: inside the free solve's basin (measured at W = 6, Ca = 10: from 1.8 R away the
damped free solve crawled, from 0.05 R it converges in 2–3 steps)."""


def _rebased(problem: SteadyProblem, state: SteadyState, held: bool,
             shift: float = 0.0) -> SteadyProblem:
    """A problem about ``state``'s contours (particle 1 moved by ``shift`` along x1), with the
    areas and perimeters of ``problem``."""
    curves = list(state.curves)
    if shift:
        curves[1] = curves[1].translated((shift, 0.0))
    return SteadyProblem(problem.kind, curves, problem.W, problem.Ca, held=held,
                         sigmas=state.sigmas, kernel_tol=problem.greens.tol,
                         area=list(problem.area0), perimeter=list(problem.perimeter0))


def stationary_point(problem: SteadyProblem, *, tol: float = RESIDUAL_TOL,
                     dx_step: float = SECANT_DX) -> tuple[SteadyState, SteadyProblem, list]:
    """The stationary pair nearest (along the secant) to ``problem``'s held configuration: ΔU(ΔX)
    by held Newton solves, each warm-started from the last (shapes moved rigidly), a secant on
    it, then the free solve (ΔX an unknown, ΔU = 0) from the last held state. Returns the free
    state, the free problem about it (for ``eigenvalues``) and the held samples ``(ΔX, ΔU)``.

    Raises ``RuntimeError`` (saying where it stopped) when a held solve does not converge, the
    secant leaves the region it can trust, or the free solve does not converge."""
    if problem.layout.n != 2:
        raise ValueError(f"a stationary pair needs two particles, got {problem.layout.n}")
    held = problem if problem.layout.held else _rebased(problem, problem._state(
        problem.initial_guess(), [0.0], False, []), True)
    samples: list[tuple[float, float]] = []
    st = held.solve(tol=tol)
    if not st.converged:
        raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge (residual "
                           f"{st.residual:.2e})")
    samples.append((st.delta_x, st.delta_u))
    prob = held
    # ΔU > 0: the pair separates, so the zero is at larger ΔX if the point is stable there
    step = dx_step * (1.0 if st.delta_u > 0 else -1.0)
    for _ in range(SECANT_MAX):
        if len(samples) >= 2:
            (x0, u0), (x1, u1) = samples[-2], samples[-1]
            if u1 == u0:
                raise RuntimeError(f"ΔU is flat at ΔX = {x1:.4f}: no secant step")
            step = -u1 * (x1 - x0) / (u1 - u0)
            step = max(-1.0, min(1.0, step))  # ΔU(ΔX) bends; do not jump past a branch
        if abs(step) < POLISH_DX and len(samples) >= 2:
            break
        prob = _rebased(prob, st, True, shift=-step)  # ΔX = c0 − c1: moving particle 1 back
        st = prob.solve(tol=tol)
        if not st.converged:
            raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge "
                               f"(residual {st.residual:.2e})")
        samples.append((st.delta_x, st.delta_u))
    else:
        raise RuntimeError(f"no stationary point after {SECANT_MAX} held solves (last ΔX = "
                           f"{samples[-1][0]:.4f}, ΔU = {samples[-1][1]:.3e})")
    free = _rebased(prob, st, False, shift=-step)
    out = free.solve(tol=tol)
    if not out.converged:
        raise RuntimeError(f"free solve from ΔX = {st.delta_x - step:.4f} did not converge "
                           f"(residual {out.residual:.2e})")
    return out, free, samples


@dataclass
class Spectrum:
    """The stability of a stationary state (docs/steady.md, "Stability").

    ``eigenvalues``: the leading resolved eigenvalues (1/τc, largest real part first) of the
    shape dynamics at fixed ΔX; ``unresolved``: how many eigenvectors were left out as grid modes
    (most of their weight above ``RESOLVED_MODES``·N, with the largest real part among them);
    ``pair_rate``: the pair mode's rate dΔU/dΔX (1/τc) with the shapes slaved to ΔX (the held
    solves' slope, central differences over ±``PAIR_DX``), which the coupled pair eigenvalue
    tends to when the shape modes are much faster, as they are (−2.5/τc against ~1e-3 at W = 6,
    Ca = 10)."""

    eigenvalues: np.ndarray
    pair_rate: float
    unresolved: int
    unresolved_max_real: float

    @property
    def stable(self) -> bool:
        shapes = self.eigenvalues.real.max() if len(self.eigenvalues) else -math.inf
        return bool(self.pair_rate < 0.0 and shapes < 0.0)


PAIR_DX = 0.02
"""Half-width (R) of the central difference of ΔU(ΔX) that gives ``Spectrum.pair_rate``."""


def _grid_weight(v: np.ndarray, sizes) -> float:
    """Fraction of ``v``'s weight (per particle's Fourier modes) above ``RESOLVED_MODES``·N."""
    hi, k = 0.0, 0
    for n in sizes:
        T, ks = _fourier_basis(n)
        c = T.T @ v[k:k + n]
        hi += float(np.sum(np.abs(c[ks > RESOLVED_MODES * n]) ** 2))
        k += n
    return hi / max(float(np.sum(np.abs(v) ** 2)), 1e-300)


def shape_spectrum(problem: SteadyProblem, state: SteadyState) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (largest real part first) and the grid weight (``_grid_weight``) of each
    eigenvector of ``dη/dt = n·(u − U_p e1)`` linearised at ``state`` with every particle's
    centroid x1 held (for a pair: ΔX held): the Jacobian of the normal and inextensibility rows
    in (η, σ) about ``state``'s own contours, U, π, μ at their values, σ eliminated (Schur
    complement), restricted to the shapes of unchanged areas and perimeters (the dynamics
    conserves them: their gradients are left null vectors and the complement is invariant),
    without each particle's x1 translation (held) and the pinned Nyquist modes."""
    about = _rebased(problem, state, True)
    L = about.layout
    y = about.initial_guess()
    mus = iter(state.mu)
    for p in range(L.n):
        y[L.frame(p)] = state.U[p]
        y[L.sigma(p)] = state.sigmas[p]
        y[L.pi(p)] = state.pi[p]
        if L.mu(p) is not None:
            y[L.mu(p)] = next(mus)
    J = about.jacobian(y)
    e = about._shape_columns()
    s = np.concatenate([np.arange(L.sigma(p).start, L.sigma(p).stop) for p in range(L.n)])
    A = J[np.ix_(e, e)]
    if s.size:
        A = A - J[np.ix_(e, s)] @ np.linalg.solve(J[np.ix_(s, s)], J[np.ix_(s, e)])
    A *= about.V  # rows were scaled by 1/V: back to dη/dt
    out: list[np.ndarray] = []
    k = 0
    for p, c in enumerate(about.refs):
        n = c.N
        rows = [c.ds] + ([c.curvature * c.ds] if L.m[p] else []) + [c.normal[:, 0]]
        q = _nyquist(n)
        if q is not None:
            rows.append(q)
        for r in rows:
            v = np.zeros(len(e))
            v[k:k + n] = r
            out.append(v)
        k += n
    basis = scipy.linalg.null_space(np.array(out))
    lam, vec = np.linalg.eig(basis.T @ A @ basis)
    order = np.argsort(-lam.real)
    lam, vec = lam[order], basis @ vec[:, order]
    weight = np.array([_grid_weight(vec[:, i], L.N) for i in range(vec.shape[1])])
    return lam, weight


def eigenvalues(problem: SteadyProblem, state: SteadyState, count: int = 6) -> Spectrum:
    """The stability of the stationary ``state`` (``Spectrum``): the resolved shape modes of
    ``shape_spectrum`` and, for a pair, the pair mode's rate from two held solves at
    ΔX ± ``PAIR_DX``."""
    lam, weight = shape_spectrum(problem, state)
    grid = weight > 0.5
    rate = math.nan
    if problem.layout.n == 2:
        du = []
        for sgn in (1.0, -1.0):
            held = _rebased(problem, state, True, shift=-sgn * PAIR_DX)
            st = held.solve()
            if not st.converged:
                raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge "
                                   f"(residual {st.residual:.2e})")
            du.append(st.delta_u)
        rate = (du[0] - du[1]) / (2.0 * PAIR_DX)
    return Spectrum(lam[~grid][:count], rate, int(grid.sum()),
                    float(lam[grid].real.max()) if grid.any() else -math.inf)
