"""Stationary particles solved directly: Newton–Krylov on the steady equations (docs/steady.md).

A configuration is stationary when every particle's shape is steady in a frame that moves along
the channel: the membrane velocity of paper Eq. (12), relative to the frame, is tangential
everywhere (material points tank-tread along a fixed contour). For a pair held at ΔX each
particle has its own frame velocity ``U_p`` and the pair's drift ``ΔU = U_0 − U_1`` (paper
Eq. (20)) is the output; left free, one ``U`` is shared and ΔX is where ``ΔU = 0``.

The discrete equations are the fixed point of the time stepper's own discretisation, so that
nothing depends on a reference contour or on a redistribution (an earlier version moved a
reference along its normals and put the nodes back to equal arclength: that map is not
idempotent at N = 64, its aliasing jitter of ~6e-6 R moved ΔU by ~1e-5 and, through the pair
mode's slope of ~1e-3/τc, the stationary ΔX by ~0.006). Unknowns, per particle p of N nodes
(``Layout``):

- ``X_p`` (2N): the node positions;
- ``σ_p`` (N, vesicles): the membrane tension;
- ``π_p``: a uniform normal velocity, the multiplier of the area constraint;
- ``μ_p`` (vesicles): a normal velocity ∝ curvature, the multiplier of the perimeter;

and the frame velocities (one shared ``U``, or one ``U_p`` per particle when ΔX is held). Rows:

- normal (N): ``n·(u − U_p e1) + π_p + μ_p c = 0``: the shape is steady;
- the nodes' spacing (N): vesicles ``|X_θ|_k = L₀/2π`` at every node, the stretch the stepper's
  inextensibility holds (``stepper.uniform_reference``; it fixes the perimeter too); drops
  ``|X_θ|_k`` equal to its mean for k ≥ 1 (the stepper's redistribution), and node 0's
  tangential position;
- inextensibility (N, vesicles): ``X_s·∂s u = 0`` (paper Eq. (4)'s constraint);
- the area at its reference (the dynamics conserves it and the steady equations alone leave it
  free: π takes the row's place in the count and comes out at the quadrature's error);
- vesicles: node 0's tangential position (the labels' rotation), in μ's row;
- the frame: the x1 area centroid of particle 0 (of every particle when ΔX is held).

The zigzag (Nyquist) mode of the positions has no stiffness and the stepper removes it after
every step (``Curve.without_nyquist``): its two components are pinned by the Nyquist parts of
the normal and spacing rows, which they replace.

The Jacobian is applied by finite differences along the positions (the residual is linear in
σ, π, μ and U, whose columns the preconditioner holds exactly); GMRES on it is preconditioned
by the frozen linearisation that the semi-implicit step solves (``preconditioner``: the
single-layer blocks and the stiff force operators of ``solver.stepper.freeze``, the Picard
iteration of a semi-implicit step at Δt → ∞, as in Tuckerman's Stokes preconditioning).
``jacobian="dense"`` builds the full Jacobian instead (small problems).
"""
from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np
import scipy.linalg

from . import membrane, mirror, potentials
from .blas import one_blas_thread
from .cancel import ShouldStop, check
from .curve import Curve, differentiation_matrix
from .flow import poiseuille
from .particles import make_kind

RESIDUAL_TOL = 1e-9
"""Relative residual (every row scaled as in the module docstring, max norm) below which a state
is reported as stationary (issue 14)."""
MAX_NEWTON = 30
"""Newton iterations before a solve gives up and says so."""
FD_STEP = 1e-5
"""Central-difference step (R) of the Jacobian–vector products along the positions, divided by
the largest displacement of the direction: its quadratic error ~(FD_STEP·k²)² stays below 1e-8
of the product for the resolved modes, and round-off (~1e-13/FD_STEP) too."""
FD_STEP_SHAPE = 1e-5
"""Central-difference step of ``SteadyProblem.jacobian``'s Fourier columns (divided by 1 + k²)."""
RESOLVED_MODES = 1.0 / 3.0
"""``eigenvalues`` keeps the shape modes of wavenumber ≤ this fraction of N (the 2/3 rule): the
modes near N/2 are not resolved."""
SPACING_START = 1e-6
"""Relative spread of a starting contour's node spacing above which ``SteadyProblem`` first
redistributes it to equal arclength."""
GMRES_RESTART = 60
"""Krylov vectors kept per GMRES cycle (the preconditioned system needs ~5–30)."""
MIRROR_TOL = 1e-10
"""Largest ``mirror.asymmetry`` of a starting contour (relative to its extent) for which a
channel problem solves in the mirror-symmetric subspace by default (``SteadyProblem``'s
``mirror``): contours that a symmetric run or solve produced are symmetric to round-off."""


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
        """Length of particle p's block: X, σ, π, (μ)."""
        return 2 * self.N[p] + self.m[p] + 1 + (1 if self.m[p] else 0)

    def start(self, p: int) -> int:
        return sum(self.block(q) for q in range(p))

    @property
    def n_frames(self) -> int:
        return self.n if self.held else 1

    @property
    def size(self) -> int:
        return self.start(self.n) + self.n_frames

    def x(self, p: int) -> slice:
        """The positions (interleaved x1, x2) and, as rows, the normal then the spacing rows."""
        s = self.start(p)
        return slice(s, s + 2 * self.N[p])

    def normal_rows(self, p: int) -> slice:
        s = self.start(p)
        return slice(s, s + self.N[p])

    def spacing_rows(self, p: int) -> slice:
        s = self.start(p) + self.N[p]
        return slice(s, s + self.N[p])

    def sigma(self, p: int) -> slice:
        s = self.start(p) + 2 * self.N[p]
        return slice(s, s + self.m[p])

    def pi(self, p: int) -> int:
        return self.start(p) + 2 * self.N[p] + self.m[p]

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


def _parity(image: np.ndarray, d: np.ndarray) -> float:
    """+1 if ``d``'s mirror ``image`` is d, −1 if it is −d (to round-off: the Fourier modes'
    cosines at nodes k and N − k differ in the last bits), 0 otherwise."""
    tol = 1e-12 * float(np.abs(d).max())
    if float(np.abs(image - d).max()) <= tol:
        return 1.0
    if float(np.abs(image + d).max()) <= tol:
        return -1.0
    return 0.0


def _reversed_nodes(v: np.ndarray) -> np.ndarray:
    """Node k's value to node N − k (node 0 stays): the mirror's relabelling."""
    return v[(-np.arange(len(v))) % len(v)]


def _pinned(rows: np.ndarray, pin: np.ndarray) -> np.ndarray:
    """``rows`` with their Nyquist part replaced by that of ``pin`` (even N)."""
    q = _nyquist(len(rows))
    if q is None:
        return rows
    return rows - (q @ rows) * q + (q @ pin) * q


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

    ``kind``: a particle kind or its name; ``curves``: the starting contours (their x1 centroids
    are held; their areas and perimeters unless ``area``/``perimeter`` are given); ``sigmas``:
    the starting tensions (vesicles); ``held``: ΔX held (each particle's x1 centroid fixed, one
    frame velocity each) instead of free with ΔU = 0 imposed.

    ``mirror``: solve for a state symmetric about the channel's centre line (x2 → −x2, node k ↔
    node N − k, ``solver.mirror``). The residual is then that of the unknowns' symmetric part,
    and its single-layer matrix is built from the rows of nodes 0 … N/2 and one coupling block
    (``mirror.single_layer_matrix``: 1.6× faster at W = 6, 2.6× at W = 2, N = 64). The
    default (None) takes it in a channel when every starting contour is symmetric
    (``MIRROR_TOL``) with N even; in free space the blocks are cheap and it gains nothing.
    ``True`` with asymmetric contours raises ``ValueError``. ``jacobian`` (and so the shape
    spectra, whose modes need not be symmetric) is always of the full equations, the mirror
    halving the work of its differences.
    """

    def __init__(self, kind, curves: list[Curve], W, Ca: float, *, held: bool = False,
                 sigmas: list[np.ndarray] | None = None, kernel_tol: float | None = None,
                 area: list[float] | None = None, perimeter: list[float] | None = None,
                 mirror: bool | None = None):
        self.kind = make_kind(kind)
        self.W = None if W is None or (isinstance(W, float) and math.isinf(W)) else float(W)
        self.Ca = float(Ca)
        if not curves:
            raise ValueError("a steady problem needs at least one particle")
        self.greens = (potentials.GreensFunction(self.W) if kernel_tol is None
                       else potentials.GreensFunction(self.W, kernel_tol))
        # a start far from equal arclength (an ellipse sampled in angle) is put there first: the
        # spacing rows would otherwise spend the first Newton steps sliding nodes; a start that
        # is there already (a stepper's or a solve's state) is left alone, node for node
        self.refs = [c if float(np.abs(self._spacing(c, c.perimeter, 0.0)).max()) <= SPACING_START
                     else c.redistribute() for c in curves]
        m = tuple(self.kind.multiplier_size(c.N) for c in self.refs)
        self.layout = Layout(tuple(c.N for c in self.refs), m, bool(held))
        self.mirror = self._mirror_choice(mirror)
        self.area0 = np.array(area if area is not None else [c.area for c in self.refs])
        self.perimeter0 = np.array(perimeter if perimeter is not None
                                   else [c.perimeter for c in self.refs])
        self.x1_0 = np.array([c.centroid[0] for c in self.refs])
        self.sigma0 = ([np.asarray(s, dtype=float).copy() for s in sigmas] if sigmas is not None
                       else self._tension_for(self.refs))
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

    def _mirror_choice(self, wanted: bool | None) -> bool:
        worst = max(mirror.asymmetry(c) / (1.0 + float(np.abs(c.nodes).max()))
                    for c in self.refs)
        even = all(c.N % 2 == 0 for c in self.refs)
        if wanted is None:
            return self.W is not None and even and worst <= MIRROR_TOL
        if wanted and not (even and worst <= MIRROR_TOL):
            raise ValueError(
                f"mirror=True needs contours symmetric about x2 = 0 with node k mirroring node "
                f"N − k and N even; these have N = {[c.N for c in self.refs]} and an asymmetry "
                f"of {worst:.2e} (at most {MIRROR_TOL:g}): pass mirror=False or None")
        return bool(wanted)

    def _symmetric(self, y: np.ndarray) -> np.ndarray:
        """The part of ``y`` symmetric under the mirror (positions and tensions averaged with
        their mirror images; the scalars are symmetric already)."""
        L = self.layout
        y = y.copy()
        for p in range(L.n):
            X = y[L.x(p)].reshape(-1, 2)
            y[L.x(p)] = mirror.symmetric_part(X).ravel()
            if L.m[p]:
                sig = y[L.sigma(p)]
                y[L.sigma(p)] = 0.5 * (sig + _reversed_nodes(sig))
        return y

    def mirror_unknowns(self, y: np.ndarray) -> np.ndarray:
        """The mirror image of the unknowns ``y``: node k's position to node N − k's with x2
        negated, the tensions likewise (unsigned); π, μ and the frame velocities unchanged."""
        L = self.layout
        out = y.copy()
        for p in range(L.n):
            X = y[L.x(p)].reshape(-1, 2)
            out[L.x(p)] = mirror.mirror_image(X).ravel()
            if L.m[p]:
                out[L.sigma(p)] = _reversed_nodes(y[L.sigma(p)])
        return out

    def mirror_rows(self, F: np.ndarray) -> np.ndarray:
        """The residual's rows of the mirror image: ``F(mirror_unknowns(y)) =
        mirror_rows(F(y))`` (checked to round-off in the tests). Node k's normal, spacing and
        inextensibility rows go to node N − k, except that the normal rows' Nyquist part, pinned
        to x2's (``_pinned``), changes sign, and so does the origin row (node 0's tangential
        displacement: μ's row for vesicles, spacing row 0 for drops); area and centroid rows
        are unchanged."""
        L = self.layout
        out = F.copy()
        for p in range(L.n):
            normal = _reversed_nodes(F[L.normal_rows(p)])
            q = _nyquist(L.N[p])
            if q is not None:
                normal = normal - 2.0 * (q @ normal) * q
            out[L.normal_rows(p)] = normal
            out[L.spacing_rows(p)] = _reversed_nodes(F[L.spacing_rows(p)])
            if L.m[p]:
                out[L.sigma(p)] = _reversed_nodes(F[L.sigma(p)])
                out[L.mu(p)] = -F[L.mu(p)]
            else:
                out[L.spacing_rows(p).start] = -F[L.spacing_rows(p).start]
        return out

    def _full(self) -> SteadyProblem:
        """This problem without the mirror: the full equations."""
        if not self.mirror:
            return self
        out = copy.copy(self)
        out.mirror = False
        return out

    def _tension_for(self, curves: list[Curve]) -> list[np.ndarray]:
        """The tensions that make the starting contours' velocity inextensible (the residual is
        linear in σ: one least-squares solve of its inextensibility rows, the tension's
        grid-scale modes, which barely act, cut off at 1e-8 of the largest singular value).
        A Newton solve from σ = 0 instead spent a dozen damped steps on them (ν = 0.9 at rest)."""
        zeros = [np.zeros(self.kind.multiplier_size(c.N)) for c in curves]
        if not self.kind.inextensible:
            return zeros
        u0, S = self._velocities(curves, zeros)
        off = np.concatenate([[0], np.cumsum([2 * c.N for c in curves])])
        blocks_D = [membrane.surface_divergence_operator(c) for c in curves]
        rows = np.concatenate([D @ u.ravel() for D, u in zip(blocks_D, u0, strict=True)])
        M = np.zeros((len(rows), len(rows)))
        r = np.concatenate([[0], np.cumsum([c.N for c in curves])])
        for i in range(len(curves)):
            for j, cj in enumerate(curves):
                M[r[i]:r[i + 1], r[j]:r[j + 1]] = blocks_D[i] @ (
                    S[off[i]:off[i + 1], off[j]:off[j + 1]] @ membrane.tension_operator(cj))
        sigma = np.linalg.lstsq(M, -rows, rcond=1e-8)[0]
        return [sigma[r[i]:r[i + 1]] for i in range(len(curves))]

    # ---- the unknowns ------------------------------------------------------------------------
    def _start(self) -> np.ndarray:
        """The starting contours and tensions; everything else zero."""
        L = self.layout
        y = np.zeros(L.size)
        for p, c in enumerate(self.refs):
            y[L.x(p)] = c.nodes.ravel()
            y[L.sigma(p)] = self.sigma0[p]
        return y

    def initial_guess(self) -> np.ndarray:
        """The starting contours and tensions, π = μ = 0, and each frame velocity the x1
        velocity of its particle's area centroid, ``(1/A)∮ x1 (u·n) ds`` (of particle 0 for a
        shared frame): one velocity evaluation."""
        L = self.layout
        y = self._start()
        u, _ = self._velocities(self.refs, self.sigma0)
        for p, c in enumerate(self.refs):
            if L.held or p == 0:
                cx = c.centroid[0]
                y[L.frame(p)] = float(((c.nodes[:, 0] - cx) * (u[p] * c.normal).sum(1))
                                      @ c.ds) / c.area
        return y

    def unknowns_at(self, state: SteadyState) -> np.ndarray:
        """The unknowns at ``state``, for a problem built about its contours and tensions: its
        starting positions and tensions, and ``state``'s multipliers and frame velocities (no
        velocity evaluation: every held step of a scan or secant builds one of these)."""
        L = self.layout
        y = self._start()
        mus = iter(state.mu)
        for p in range(L.n):
            y[L.pi(p)] = state.pi[p]
            if L.mu(p) is not None:
                y[L.mu(p)] = next(mus)
            if L.held or p == 0:
                y[L.frame(p)] = state.U[p]
        return y

    def curves_of(self, y: np.ndarray) -> list[Curve]:
        L = self.layout
        return [Curve(y[L.x(p)].reshape(-1, 2)) for p in range(L.n)]

    def sigmas_of(self, y: np.ndarray) -> list[np.ndarray]:
        L = self.layout
        return [y[L.sigma(p)].copy() for p in range(L.n)]

    # ---- the equations -----------------------------------------------------------------------
    def _velocities(self, curves: list[Curve], sigmas: list[np.ndarray]):
        """Membrane velocities (paper Eq. (12) with u∞ of Eq. (6)) at every node, and the
        single-layer matrix they came from."""
        S = (mirror.single_layer_matrix(curves, self.greens) if self.mirror
             else potentials.single_layer_matrix(curves, self.greens))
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
        tensions, velocities and single-layer matrix (for the preconditioner); with
        ``mirror``, of ``y``'s symmetric part."""
        self.evaluations += 1
        L = self.layout
        if self.mirror:
            y = self._symmetric(y)
        curves = self.curves_of(y)
        sigmas = self.sigmas_of(y)
        u, S = self._velocities(curves, sigmas)
        F = np.empty(L.size)
        for p, c in enumerate(curves):
            X = y[L.x(p)].reshape(-1, 2)
            rel = u[p] - [y[L.frame(p)], 0.0]
            normal = (rel * c.normal).sum(1) + y[L.pi(p)]
            if L.m[p]:
                normal = normal + y[L.mu(p)] * c.curvature
            F[L.normal_rows(p)] = _pinned(normal / self.V, X[:, 1])
            F[L.spacing_rows(p)] = self._spacing(c, self.perimeter0[p], self._origin(p, X))
            if L.m[p]:
                F[L.sigma(p)] = membrane.surface_divergence_operator(c) @ u[p].ravel() / self.V
                F[L.mu(p)] = self._origin(p, X)
            F[L.pi(p)] = (c.area - self.area0[p]) / self.area0[p]
        for p in range(L.n_frames):
            F[L.start(L.n) + p] = curves[p].centroid[0] - self.x1_0[p]
        if with_parts:
            return F, (curves, sigmas, u, S)
        return F

    def _spacing(self, c: Curve, perimeter: float, origin: float) -> np.ndarray:
        """The spacing rows of contour ``c`` (module docstring), relative to the mean spacing
        ``perimeter``/2π; for drops, row 0 is node 0's tangential displacement ``origin``."""
        ref = perimeter / (2.0 * math.pi)
        if self.kind.inextensible:
            return _pinned((c.speed - ref) / ref, c.nodes[:, 0])
        # the deviations have zero mean, so rows 1 … N−1 of the pinned vector hold all it says
        # (its Nyquist-free part and the pin); row 0 is free for the origin. Pinning after the
        # origin was in row 0 mixed it in, and the solutions slid node 0 by 0.03 R
        spacing = _pinned((c.speed - c.speed.mean()) / ref, c.nodes[:, 0])
        spacing[0] = origin
        return spacing

    def _origin(self, p: int, X: np.ndarray) -> float:
        """Node 0's tangential displacement from the start (the labels' rotation)."""
        c = self.refs[p]
        return float(c.tangent[0] @ (X[0] - c.nodes[0]))

    # ---- the linear algebra ------------------------------------------------------------------
    def preconditioner(self, y: np.ndarray, parts) -> np.ndarray:
        """The frozen Jacobian (in the unknowns y): the single-layer blocks ``S_ij`` of the
        current state times the stiff force operators (``kind.stiff_operator``: bending, and the
        tension's pull at the current σ) and the tension operator, projected on the normals and
        on the surface divergence; the normal's rotation against the tangential velocity and the
        imposed flow's gradient; the spacing rows, and the gradients of area and centroid, all
        exact. What it leaves out (the shape dependence of S and of the operators themselves)
        GMRES supplies."""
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
            N = ci.N
            Ni = _dot_rows(ci.normal)  # (N, 2N): picks n·
            Di = membrane.surface_divergence_operator(ci) if L.m[i] else None
            for j in range(len(curves)):
                Sij = S[off[i]:off[i + 1], off[j]:off[j + 1]]
                SL = membrane.times_per_component(Sij, stiff[j])
                P[L.normal_rows(i), L.x(j)] += Ni @ SL / self.V
                if Di is not None:
                    P[L.sigma(i), L.x(j)] += Di @ SL / self.V
                if L.m[j]:
                    SC = Sij @ Cs[j]
                    P[L.normal_rows(i), L.sigma(j)] += Ni @ SC / self.V
                    if Di is not None:
                        P[L.sigma(i), L.sigma(j)] += Di @ SC / self.V
            rel = u[i] - [y[L.frame(i)], 0.0]
            Ds = membrane.arclength_derivative_matrix(ci)
            # δn = −t (n·∂s δX): the normal's rotation against the tangential velocity
            rot = -(rel * ci.tangent).sum(1)[:, None] * (Ni @ membrane.per_component(Ds))
            grad = np.zeros((N, 2 * N))
            grad[np.arange(N), 2 * np.arange(N) + 1] = (-2.0 * self.Ca * ci.nodes[:, 1]
                                                        * ci.normal[:, 0])
            P[L.normal_rows(i), L.x(i)] += (rot + grad) / self.V
            P[L.normal_rows(i), L.pi(i)] = 1.0 / self.V
            P[L.normal_rows(i), L.frame(i)] = -ci.normal[:, 0] / self.V
            ref = self.perimeter0[i] / (2.0 * math.pi)
            # δ|X_θ|_k = t_k·(D_θ δX)_k
            dspeed = _dot_rows(ci.tangent) @ membrane.per_component(differentiation_matrix(N))
            origin = np.zeros(2 * N)
            origin[0:2] = self.refs[i].tangent[0]
            if L.m[i]:
                P[L.normal_rows(i), L.mu(i)] = ci.curvature / self.V
                P[L.spacing_rows(i), L.x(i)] = dspeed / ref
                P[L.mu(i), L.x(i)] = origin
            else:
                P[L.spacing_rows(i), L.x(i)] = (dspeed - dspeed.mean(axis=0)) / ref
            P[L.pi(i), L.x(i)] = (ci.normal * ci.ds[:, None]).ravel() / self.area0[i]
            # the Nyquist pins (``_pinned``) of the normal and spacing rows
            q = _nyquist(N)
            if q is not None:
                Q = np.outer(q, q)
                for rows, comp in ((L.normal_rows(i), 1), (L.spacing_rows(i), 0)):
                    P[rows] -= Q @ P[rows]
                    cols = np.arange(L.x(i).start + comp, L.x(i).stop, 2)
                    P[np.ix_(np.arange(rows.start, rows.stop), cols)] += Q
            if not L.m[i]:  # a drop's origin row, after the pin (``_spacing``)
                row = L.spacing_rows(i).start
                P[row] = 0.0
                P[row, L.x(i)] = origin
        for p in range(L.n_frames):
            c = curves[p]
            row = L.start(L.n) + p
            P[row, L.x(p)] = ((c.nodes[:, 0] - c.centroid[0]) * c.ds / c.area)[:, None].repeat(
                2, 1).ravel() * c.normal.ravel()
        return P

    def _shape_columns(self) -> np.ndarray:
        """Indices of the positions: the only unknowns the residual is nonlinear in (it is
        linear in σ, π, μ and U, whose columns ``preconditioner`` holds exactly)."""
        L = self.layout
        return np.concatenate([np.arange(L.x(p).start, L.x(p).stop) for p in range(L.n)])

    def jacobian(self, y: np.ndarray, F: np.ndarray | None = None, parts=None, *,
                 use_mirror: bool = True) -> np.ndarray:
        """The full Jacobian. The position columns by central differences along each
        particle's Fourier modes ``cos kθ``, ``sin kθ`` of each component, with steps
        ``FD_STEP_SHAPE/(1 + k²)`` (a mode's curvature grows as k², so its quadratic term stays
        ~FD_STEP_SHAPE² of its linear one), mapped back to the nodes; the columns of the
        unknowns the residual is linear in (σ, π, μ, U) from ``preconditioner``, which has
        them exactly. Always of the full equations (``mirror`` or not).

        With ``mirror`` (``y`` is symmetrised first) the symmetry halves the work, to the same
        differences: each Fourier direction d is symmetric or antisymmetric. A symmetric one's
        two states y ± d are symmetric, and the mirror's cheaper residual evaluates them; an
        antisymmetric one's second state is the mirror image of its first, so
        F(y − d) = ``mirror_rows``(F(y + d)) and one full evaluation does. ``use_mirror=False``
        differences every direction twice in the full equations: the reference path."""
        if self.mirror:
            return self._full()._differenced(self._symmetric(y), None, None,
                                             self if use_mirror else None)
        return self._differenced(y, F, parts, None)

    def _differenced(self, y: np.ndarray, F, parts, mirrored: SteadyProblem | None):
        """``jacobian`` of the full equations (``mirrored``: this problem's mirror-symmetric
        twin, with ``y`` symmetric)."""
        if F is None or parts is None:
            F, parts = self.residual(y, with_parts=True)
        J = self.preconditioner(y, parts)
        L = self.layout
        for p in range(L.n):
            T, k = _fourier_basis(L.N[p])
            for comp in (0, 1):
                cols = np.arange(L.x(p).start + comp, L.x(p).stop, 2)
                JT = np.empty((len(F), L.N[p]))
                for m in range(L.N[p]):
                    h = FD_STEP_SHAPE / (1.0 + k[m] ** 2)
                    d = np.zeros_like(y)
                    d[cols] = h * T[:, m]
                    parity = 0.0 if mirrored is None else _parity(self.mirror_unknowns(d), d)
                    if mirrored is not None and parity > 0.0:
                        JT[:, m] = (mirrored.residual(y + d)
                                    - mirrored.residual(y - d)) / (2.0 * h)
                    elif parity < 0.0:  # y − d is the mirror image of y + d
                        Fp = self.residual(y + d)
                        JT[:, m] = (Fp - self.mirror_rows(Fp)) / (2.0 * h)
                    else:
                        JT[:, m] = (self.residual(y + d) - self.residual(y - d)) / (2.0 * h)
                J[:, cols] = JT @ T.T  # T is orthogonal
        return J

    def solve(self, y0: np.ndarray | None = None, *, tol: float = RESIDUAL_TOL,
              max_iter: int = MAX_NEWTON, jacobian: str = "krylov",
              should_stop: ShouldStop = None) -> SteadyState:
        """Newton's method (``newton``) from ``y0`` (default ``initial_guess``) until the
        relative residual is ≤ ``tol``; ``should_stop()`` asked before every iteration (True
        raises ``solver.cancel.Cancelled``)."""
        y = self.initial_guess() if y0 is None else np.array(y0, dtype=float)
        self.evaluations = 0
        y, history, converged, its = newton(self, y, tol, max_iter, jacobian, should_stop)
        return self._state(y, history, converged, its)

    def moved(self, shift: float, y: np.ndarray | None = None):
        """The same problem with particle 1's held x1 centroid (and its starting contour) moved
        by ``shift``; with ``y``, also those unknowns with particle 1 moved rigidly."""
        out = copy.copy(self)
        out.refs = list(self.refs)
        out.refs[1] = self.refs[1].translated((shift, 0.0))
        out.x1_0 = self.x1_0.copy()
        out.x1_0[1] += shift
        if y is None:
            return out
        y = y.copy()
        y[self.layout.x(1).start:self.layout.x(1).stop:2] += shift
        return out, y

    def with_width(self, W: float) -> SteadyProblem:
        """The same problem (references, measures, scales) in a channel of width ``W``."""
        out = copy.copy(self)
        out.W = float(W)
        out.greens = dataclasses.replace(self.greens, W=out.W)
        return out

    def nonlinear_part(self, v: np.ndarray) -> np.ndarray:
        """The part of a direction ``v`` that ``_jv`` takes by finite differences: its positions,
        the only unknowns the residual is nonlinear in; with ``mirror`` their symmetric part
        only. The rest goes through the preconditioner, exact for σ, π, μ and U. (The
        asymmetric positions, which the mirror's residual does not see, went by differences
        too at first: they came out as zero, the preconditioned operator had a null space, and
        GMRES took 4.7× as many iterations.)"""
        ve = np.zeros_like(v)
        e = self._shape_columns()
        ve[e] = v[e]
        if self.mirror:
            ve = self._symmetric(ve)
            ve[np.setdiff1d(np.arange(len(v)), e)] = 0.0
        return ve

    def _jv(self, y: np.ndarray, F: np.ndarray, P: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``J v``: central differences along ``nonlinear_part(v)`` (``directional``), ``P``
        for the rest."""
        ve = self.nonlinear_part(v)
        out = P @ (v - ve)
        return out + directional(self.residual, y, ve) if ve.any() else out

    def _state(self, y, history, converged, its) -> SteadyState:
        L = self.layout
        if self.mirror:
            y = self._symmetric(y)
        curves = self.curves_of(y)
        U = np.array([y[L.frame(p)] for p in range(L.n)])
        dx = float(curves[0].centroid[0] - curves[1].centroid[0]) if L.n > 1 else math.nan
        du = float(U[0] - U[1]) if L.n > 1 else math.nan
        return SteadyState(curves, self.sigmas_of(y), U, dx, du, history[-1], history, converged,
                           np.array([y[L.pi(p)] for p in range(L.n)]),
                           np.array([y[L.mu(p)] for p in range(L.n) if L.mu(p) is not None]),
                           its, self.evaluations)


def directional(residual, y: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The derivative of ``residual`` at ``y`` along ``d`` (≠ 0) by central differences, the
    step ``FD_STEP`` over ``d``'s largest component. (One-sided differences, one residual
    instead of two, made the continuation's correctors fail: docs/steady.md, "Newton–Krylov".)"""
    h = FD_STEP / float(np.abs(d).max())
    return (residual(y + h * d) - residual(y - h * d)) / (2.0 * h)


def newton(system, y: np.ndarray, tol: float, max_iter: int, jacobian: str = "krylov",
           should_stop: ShouldStop = None):
    """Damped Newton on ``system`` (``residual(y, with_parts)``, ``preconditioner(y, parts)``,
    ``_jv(y, F, P, v)``, ``jacobian(y, F, parts)``) from ``y``: ``(y, residual history,
    converged, GMRES iterations per step)``. ``jacobian``: ``"krylov"`` (GMRES on
    ``_jv``, right-preconditioned by the LU of ``preconditioner``, forcing term
    min(1e-2, √‖F‖)) or ``"dense"``. Each step is halved until the 2-norm of the residual falls
    (the Newton direction is a descent direction for it; a row block's max can still rise).
    ``should_stop()`` is asked before every iteration (True raises
    ``solver.cancel.Cancelled``): a solve takes seconds, an iteration a fraction of one."""
    if jacobian not in ("krylov", "dense"):
        raise ValueError(f"jacobian={jacobian!r}: expected 'krylov' or 'dense'")
    # one BLAS thread, as the time step has (solver/blas.py): a diagram's two solver processes
    # on 2 cores with two OpenBLAS threads each made a held solve's LU of 390 unknowns 30×
    # slower (60 ms against 2 ms) and the whole solve 4.6× slower
    with one_blas_thread():
        return _newton(system, y, tol, max_iter, jacobian, should_stop)


def _newton(system, y, tol, max_iter, jacobian, should_stop):
    F, parts = system.residual(y, with_parts=True)
    history = [float(np.abs(F).max())]
    its: list[int] = []
    converged = history[-1] <= tol
    for _ in range(max_iter):
        if converged:
            break
        check(should_stop, "the Newton solve")
        if jacobian == "dense":
            dy = scipy.linalg.solve(system.jacobian(y, F, parts), -F, assume_a="gen")
        else:
            P = system.preconditioner(y, parts)
            lu = scipy.linalg.lu_factor(P)
            forcing = min(1e-2, max(history[-1], 1e-12) ** 0.5)
            dy, k = _gmres(partial(system._jv, y, F, P), -F, partial(scipy.linalg.lu_solve, lu),
                           forcing)
            its.append(k)
        step = 1.0
        for _ in range(12):
            y_new = y + step * dy
            # a wild step (GMRES on a near-singular system) can overflow: its residual is not
            # finite, so not smaller, and the step is halved like any other that fails
            with np.errstate(over="ignore", invalid="ignore"):
                try:
                    F_new, parts_new = system.residual(y_new, with_parts=True)
                except (ValueError, RuntimeError):  # no longer a simple curve, or not
                    step *= 0.5                     # redistributable
                    continue
                better = np.linalg.norm(F_new) < (1.0 - 1e-4 * step) * np.linalg.norm(F)
            if better:
                break
            step *= 0.5
        else:
            break
        y, F, parts = y_new, F_new, parts_new
        history.append(float(np.abs(F).max()))
        converged = history[-1] <= tol
    return y, history, converged, its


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


def _dot_rows(n: np.ndarray) -> np.ndarray:
    """(N, 2N) matrix of ``u ↦ n·u`` at each node (interleaved columns): the normal rows with
    the normals, the speed's derivative with the tangents."""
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


def problem_about(problem: SteadyProblem, state: SteadyState, held: bool,
                  shift: float = 0.0, W=..., Ca: float | None = None) -> SteadyProblem:
    """A problem about ``state``'s contours (particle 1 moved by ``shift`` along x1), with the
    areas and perimeters of ``problem``, at its width and Ca unless ``W`` / ``Ca`` are given;
    in the mirror-symmetric subspace if ``problem`` is, never if ``problem`` is not."""
    curves = list(state.curves)
    if shift:
        curves[1] = curves[1].translated((shift, 0.0))
    return SteadyProblem(problem.kind, curves, problem.W if W is ... else W,
                         problem.Ca if Ca is None else Ca, held=held,
                         sigmas=state.sigmas, kernel_tol=problem.greens.tol,
                         area=list(problem.area0), perimeter=list(problem.perimeter0),
                         mirror=None if problem.mirror else False)


def stationary_point(problem: SteadyProblem, *, tol: float = RESIDUAL_TOL,
                     dx_step: float = SECANT_DX, should_stop: ShouldStop = None,
                     bracket: tuple[tuple[float, float], tuple[float, float]] | None = None
                     ) -> tuple[SteadyState, SteadyProblem, list]:
    """The stationary pair nearest (along the secant) to ``problem``'s configuration: ΔU(ΔX) by
    held Newton solves (to ``tol``/2), each warm-started from the last with particle 1 moved
    rigidly, and a secant on it until |ΔU| ≤ ``tol``·V/2. That held state solves the free
    equations (ΔU = 0 imposed, one frame) to ``tol``: the free residual is the held one plus
    ΔU·n1/V on particle 1's normal rows, and it is evaluated to say so. Returns the free state,
    the free problem about it (for ``eigenvalues`` and continuation) and the held samples
    ``(ΔX, ΔU)``. (A free Newton solve from the secant's neighbourhood instead crawled: the pair
    mode is soft, ~1e-3/τc, and the damped steps along it were short.)

    ``bracket``: two samples ``(ΔX, ΔU)`` of opposite sign around the point (a scan's). The
    secant then stays inside it: a step that would leave it goes to the bracket's regula falsi
    point instead, and each new sample narrows it. Unguarded, a secant from W = 2's bracket
    [4.9, 5.4] met ΔU's minimum near 5.38, stepped out and settled on the far zero at 7.33, and
    the W = 2 seed of ``pairflow sweep --analysis newton`` lost the stable point 5.049.

    Raises ``RuntimeError`` (saying where it stopped) when a held solve does not converge or the
    secant does not settle in ``SECANT_MAX`` solves; ``Cancelled`` once ``should_stop()`` is
    True (asked in every Newton iteration of the held solves)."""
    if problem.layout.n != 2:
        raise ValueError(f"a stationary pair needs two particles, got {problem.layout.n}")
    held = problem if problem.layout.held else problem_about(problem, problem._state(
        problem.initial_guess(), [0.0], False, []), True)
    samples: list[tuple[float, float]] = []
    prob = held

    def solve_held(pr: SteadyProblem) -> SteadyState:
        st = pr.solve(tol=0.5 * tol, should_stop=should_stop)
        if not st.converged:
            raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge "
                               f"(residual {st.residual:.2e})")
        samples.append((st.delta_x, st.delta_u))
        return st

    st = solve_held(prob)
    # ΔU > 0: the pair separates, so the zero is at larger ΔX if the point is stable there
    step = dx_step * (1.0 if st.delta_u > 0 else -1.0)
    ends = sorted(bracket) if bracket is not None else None
    for _ in range(SECANT_MAX):
        if abs(st.delta_u) <= 0.5 * tol * prob.V:
            break
        if ends is not None:
            _narrow(ends, st.delta_x, st.delta_u)
        if len(samples) >= 2:
            (x0, u0), (x1, u1) = samples[-2], samples[-1]
            if u1 == u0:
                raise RuntimeError(f"ΔU is flat at ΔX = {x1:.4f}: no secant step")
            step = -u1 * (x1 - x0) / (u1 - u0)
            step = max(-1.0, min(1.0, step))  # ΔU(ΔX) bends; do not jump past a branch
        if ends is not None and not ends[0][0] < st.delta_x + step < ends[1][0]:
            (xa, ua), (xb, ub) = ends
            step = xa - ua * (xb - xa) / (ub - ua) - st.delta_x
        prob = problem_about(prob, st, True, shift=-step)  # ΔX = c0 − c1: moving particle 1 back
        st = solve_held(prob)
    else:
        raise RuntimeError(f"no stationary point after {SECANT_MAX} held solves (last ΔX = "
                           f"{samples[-1][0]:.4f}, ΔU = {samples[-1][1]:.3e})")
    free = problem_about(prob, st, False)
    y = free.unknowns_at(st)
    F = free.residual(y)
    res = float(np.abs(F).max())
    history = st.history + [res]
    return free._state(y, history, res <= tol, st.gmres_iterations), free, samples


def _narrow(ends: list, x: float, u: float) -> None:
    """Replace the end of the bracket ``ends`` (``[(ΔX, ΔU), (ΔX, ΔU)]``, opposite signs) whose
    ΔU has the sign of ``u`` by ``(x, u)``, if ``x`` lies inside."""
    (xa, ua), (xb, ub) = ends
    if xa < x < xb:
        ends[0 if (u > 0) == (ua > 0) else 1] = (x, u)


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


def shape_spectrum(problem: SteadyProblem, state: SteadyState, *,
                   use_mirror: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (largest real part first) and the grid weight (``_grid_weight``) of each
    eigenvector of the dynamics linearised at ``state`` with every particle's x1 centroid held
    (for a pair: ΔX held): ``J v = λ B v`` with ``J`` the Jacobian of the held steady equations
    and ``B`` the normal displacement ``n·δX`` on the normal rows (whose rate they give, over V)
    and zero on every algebraic row (spacing, inextensibility, area, the labels' origin, the
    frames, the Nyquist pins): the finite eigenvalues of the pencil (QZ). ``use_mirror``: as
    ``SteadyProblem.jacobian``'s (False: the reference differences)."""
    about = problem_about(problem, state, True)
    L = about.layout
    J = about.jacobian(about.unknowns_at(state), use_mirror=use_mirror)
    B = np.zeros_like(J)
    for p, c in enumerate(about.refs):
        rows = L.normal_rows(p)
        Bp = _dot_rows(c.normal) / about.V
        q = _nyquist(c.N)
        if q is not None:
            Bp = Bp - np.outer(q, q @ Bp)
        B[rows, L.x(p)] = Bp
    with one_blas_thread():  # as ``newton``: a diagram's solver processes share 2 cores
        lam, vec = scipy.linalg.eig(J, B)
    finite = np.isfinite(lam) & (np.abs(lam) < 1e8)
    lam, vec = lam[finite], vec[:, finite]
    order = np.argsort(-lam.real)
    lam, vec = lam[order], vec[:, order]
    etas = np.vstack([_dot_rows(c.normal) @ vec[L.x(p)] for p, c in enumerate(about.refs)])
    weight = np.array([_grid_weight(etas[:, i], L.N) for i in range(etas.shape[1])])
    return lam, weight


PAIR_TOL = 1e-10
"""Residual of the held solves behind ``pair_rate``, ten times below ``RESIDUAL_TOL``. A pair
held ``PAIR_DX`` away from the stationary state it starts from can meet ``RESIDUAL_TOL`` before
any Newton step; its ΔU is then the start's, not the held pair's. On the far branches, where
the ΔU difference 2·PAIR_DX·|rate| is ~4e-9, that was the rate: at W = 16, Ca = 10
(ΔX* = 34.18, N = 64) both held solves started at 9.6e-10 and the rate came out −3.4e-7/τc; at
1e-10 one Newton step lands at 4e-12 and h = 0.02, 0.05, 0.1 and 0.2 give −7.82e-8 to
−7.86e-8 (at W = 19: −9.2e-8 against −3.79e-8). Below 1e-10 nothing changes (1e-11 gives the
same digits, 1e-12 takes up to 12 steps at the floor of ~4e-12)."""


def pair_rate(problem: SteadyProblem, state: SteadyState, h: float = PAIR_DX,
              should_stop: ShouldStop = None, tol: float = PAIR_TOL) -> float:
    """The pair mode's rate dΔU/dΔX (1/τc) at the stationary pair ``state``: held solves at
    ΔX ± ``h`` from its shapes to residual ``tol`` (``PAIR_TOL``; where the solve stalls above it,
    at least one Newton step and ``RESIDUAL_TOL``), central difference (negative: stable, a
    larger ΔX closes up again). Raises ``RuntimeError`` if a held solve does not
    converge (``Cancelled`` if ``should_stop()`` says so, as ``SteadyProblem.solve``)."""
    du = [held_solve(problem_about(problem, state, True, shift=-sgn * h),  # ΔX = c0 − c1
                     None, tol, should_stop).delta_u for sgn in (1.0, -1.0)]
    return (du[0] - du[1]) / (2.0 * h)


def held_solve(held: SteadyProblem, y: np.ndarray | None = None, tol: float = PAIR_TOL,
               should_stop: ShouldStop = None) -> SteadyState:
    """``held.solve(y)`` to residual ``tol`` (``PAIR_TOL``) for a ΔU to difference; where the
    solve stalls above it, one that took at least one Newton step and met ``RESIDUAL_TOL``
    (the solves' floor was 2.7e-10 at W = 7, ΔX = 10.04, Ca = 10). Raises ``RuntimeError``
    otherwise."""
    st = held.solve(y, tol=tol, should_stop=should_stop)
    if not (st.converged or (len(st.history) > 1 and st.residual <= RESIDUAL_TOL)):
        raise RuntimeError(f"held solve at ΔX = {st.delta_x:.4f} did not converge "
                           f"(residual {st.residual:.2e})")
    return st


GRID_WEIGHT = 0.5
"""An eigenvector with more than this fraction of its weight above ``RESOLVED_MODES``·N is a
grid mode of the discretisation, not a shape mode (``_grid_weight``)."""


def shape_modes(problem: SteadyProblem, state: SteadyState,
                count: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """The ``count`` leading resolved shape eigenvalues of ``shape_spectrum`` and those of the
    grid modes left out (both largest real part first)."""
    lam, weight = shape_spectrum(problem, state)
    grid = weight > GRID_WEIGHT
    return lam[~grid][:count], lam[grid]


def eigenvalues(problem: SteadyProblem, state: SteadyState, count: int = 6) -> Spectrum:
    """The stability of the stationary ``state`` (``Spectrum``): the resolved shape modes of
    ``shape_modes`` and, for a pair, the pair mode's rate from two held solves at
    ΔX ± ``PAIR_DX``."""
    shapes, grid = shape_modes(problem, state, count)
    rate = pair_rate(problem, state) if problem.layout.n == 2 else math.nan
    return Spectrum(shapes, rate, len(grid), float(grid.real.max()) if len(grid) else -math.inf)
