"""Single-layer velocity of force densities on closed curves: paper Eqs. (12) and (16)
(docs/physics.md, "Velocity of every membrane point"; the quadratures: docs/quadrature.md):

    u(x) = (1/4π) Σ_curves ∮ G(x, y)·f(y) ds(y),       G = G0 + R  (channel)  or  G0 (unbounded).

Three quadratures, each spectrally accurate for smooth curves and densities:

- **self** (targets = the curve's own nodes): the ``−ln r`` part of ``G0`` by Kress's product
  quadrature (Kress, *Linear Integral Equations*, §12.3): ``ln(4 sin²((t−τ)/2))`` integrated
  exactly against the density's trigonometric interpolant, the rest (``−½ ln(r²/4sin²)``,
  ``r r/r²``, the channel's ``R``) smooth and summed by the trapezoid rule with their diagonal
  limits (``−ln|X′|``, ``t t``, ``R(x, x)``);
- **far** (other curves' nodes, grid points): the trapezoid rule on the N nodes;
- **near** (targets closer than ``β·ds`` to a curve, inside or outside, with ``β = ln(1/tol)/2π``):
  the free-space part is recomputed on the curve and density Fourier-upsampled by a power of two
  ``m ≥ 2β·ds/d`` (``d`` the target's distance to the curve), so the trapezoid error
  ``~ e^{−2π d m/ds}`` stays below ``tol`` (the factor 2 is ``NEAR_SAFETY``). ``R`` is smooth away
  from the walls and keeps the N-node rule (a curve within ~ds of a wall would need the same for
  the images: not done).

Operators come as dense matrices (for implicit solves; rows and columns interleaved, index
``2k + component``) and as matrix-free products; ``tests/test_potentials.py`` checks that they
agree and that both converge spectrally.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .curve import Curve, fourier_resample
from .greens import DEFAULT_TOL, channel_kernel, is_unbounded, kernels, modes

__all__ = ["GreensFunction", "kress_log_weights", "self_matrix", "interaction_matrix",
           "reciprocal_matrix",
           "single_layer_matrix", "single_layer_apply", "induced_velocity", "NEAR_TOL",
           "NEAR_SAFETY", "MAX_UPSAMPLE"]

NEAR_TOL = 1e-8
"""Target accuracy of the near-singular correction (sets β and hence which targets are near)."""
NEAR_SAFETY = 2.0
"""Factor on the upsampling estimate ``β·ds/d``: that estimate takes the parameter-space distance
of the kernel's singularity as ``d/|X′|``, which curves with strong high modes (a five-lobed star)
violate by a factor up to ~2 (measured: 3e-5 instead of 1e-8 without it)."""
MAX_UPSAMPLE = 256
"""Largest upsampling factor: accuracy holds down to ``d ≈ 2β·ds/MAX_UPSAMPLE`` (~0.02 ds)."""
SPLIT_GAPS = np.array([0.1, 0.2, 0.3, 0.5])
"""Gaps along the channel (in W) at which ``GreensFunction.matrix`` tries to split a block of
nearly touching particles into mode blocks and a table block (``_split``): from 0.1 W (~75
modes) to 0.5 W (~15); the cheapest by the cost estimates is taken if it beats one block by
``SPLIT_MARGIN``."""
SPLIT_MARGIN = 0.7
"""A split must be estimated this much cheaper than one block: three blocks, their copies and
the scatter cost more than the estimates count, and the estimates err by up to 35 %
(``greens.modes.cost_ns``). At 0.7 no split was slower than one block in the scratch runs of
W = 2, 3, 6 and 20 (a W = 6 split estimated just below one block ran 1.4× slower)."""
_DISTANCE_REFINE = 16  # distances to a curve are measured on its 16× upsampled nodes


@dataclass(frozen=True)
class GreensFunction:
    """The Green's function of one scene: unbounded (``W=None``) or a channel of width ``W`` (the
    G^{2W} of paper Eq. (12); docs/channel_green.md)."""

    W: float | None = None
    tol: float = DEFAULT_TOL
    lowrank_tol: float = kernels.LOWRANK_TOL
    """Error target of the separable paths of dense blocks: the low-rank smooth part
    (``kernels.channel_matrix_fast``) and, for point sets apart along the channel, the
    Papkovich–Fadle modes (``greens.modes``). 0 keeps the precontracted table path, which is
    reciprocal to round-off (the separable ones to ~1e-9: a block and the reciprocal of its
    transpose are truncated differently)."""
    use_modes: bool = True
    """Whether dense blocks between point sets apart along the channel may use the mode series
    (``greens.modes``) where it is cheaper; False keeps the table paths, to compare the two."""

    def __post_init__(self):
        if is_unbounded(self.W):
            object.__setattr__(self, "W", None)

    @property
    def channel(self):
        return None if self.W is None else channel_kernel(self.W, self.tol)

    def sum(self, targets, sources, weights, out, regular_only=False, method="auto"):
        """``out += Σ_j K(x_i, y_j) w_j`` with K = G (or R = G − G0 if ``regular_only``).

        ``method``: ``"pairs"`` interpolates the tabulated smooth part pair by pair (p³ per pair);
        ``"grid"`` spreads it through a grid (``kernels.smooth_sum_grid``, O(M + N) plus grid to
        grid); ``"auto"`` picks the cheaper from the points' extents. Both give the same numbers
        to the table's accuracy (tests/test_potentials.py).
        """
        ck = self.channel
        if ck is None:
            if not regular_only:
                kernels.free_sum(targets, sources, weights, out)
            return out
        order = np.argsort(sources[:, 0], kind="stable")
        sx = np.ascontiguousarray(sources[order])
        w = np.ascontiguousarray(weights[order])
        if method == "auto":
            cheaper = _grid_cost(targets, sx, ck) < _pairs_cost(targets, sx, ck)
            method = "grid" if cheaper else "pairs"
        if method == "pairs":
            kernels.channel_sum(targets, sx, w, ck.W, *ck.args, regular_only, out)
        elif method == "grid":
            kernels.channel_sum(targets, sx, w, ck.W, *ck.args, regular_only, out, False)
            kernels.smooth_sum_grid(targets, sx, w, ck.W, *ck.args, out)
        else:
            raise ValueError(f"method={method!r}: expected 'auto', 'pairs' or 'grid'")
        return out

    def separated(self, a: Curve, b: Curve) -> bool:
        """True if every pair between the two curves lies beyond the decay cut-off (G = 0)."""
        ck = self.channel
        if ck is None:
            return False
        reach = ck.xb * ck.W
        return bool(a.nodes[:, 0].min() - b.nodes[:, 0].max() > reach
                    or b.nodes[:, 0].min() - a.nodes[:, 0].max() > reach)

    def matrix(self, targets, sources, regular_only=False):
        """``(2M, 2N)`` matrix of K(x_i, y_j) (0 on coincident points)."""
        out = np.zeros((2 * len(targets), 2 * len(sources)))
        ck = self.channel
        if ck is None:
            if not regular_only:
                kernels.free_matrix(targets, sources, out)
            return out
        split = self._split(targets, sources, ck)
        if split is None:
            self._block(targets, sources, self.modes_for(targets, sources), regular_only, out)
            return out
        # the mode blocks in one kernel (they share the sources' factors), then the table block
        modes.split_modes_matrix(targets, sources, split.t_far, split.s_far, ck.W, split.n1,
                                 split.n2, *modes.mode_table().args, regular_only, out)
        near, rest = np.nonzero(~split.t_far)[0], np.nonzero(~split.s_far)[0]
        sub = np.empty((2 * len(near), 2 * len(rest)))
        self._block(targets[near], sources[rest], 0, regular_only, sub)
        kernels.scatter_block(sub, near, rest, out)
        return out

    def modes_for(self, targets, sources) -> int:
        """Modes for the block by ``greens.modes`` if the two point sets are apart along the
        channel and that is cheaper than the table paths (``kernels.lowrank_plan``'s estimate),
        else 0 (also in unbounded flow). ``lowrank_tol`` is the truncation target (0: never)."""
        ck = self.channel
        if (ck is None or not self.use_modes or self.lowrank_tol <= 0.0 or len(targets) == 0
                or len(sources) == 0):
            return 0
        n = modes.mode_count(abs(modes.separation(targets, sources)) / ck.W, self.lowrank_tol)
        if n == 0:
            return 0
        cheaper = modes.cost_ns(len(targets), len(sources), n) < self._table_ns(targets,
                                                                               sources, ck)
        return n if cheaper else 0

    def _block(self, targets, sources, n, regular_only, out):
        """One dense block into ``out``: by ``n`` modes, or by the table paths if ``n = 0``."""
        ck = self.channel
        if n:
            modes.modes_matrix(targets, sources, ck.W, n, *modes.mode_table().args,
                               regular_only, out)
        else:
            kernels.channel_matrix_fast(targets, sources, ck.W, *ck.args, regular_only, out,
                                        self.lowrank_tol)

    def _table_ns(self, targets, sources, ck) -> float:
        t = ck.table
        plan = kernels.lowrank_plan(targets, sources, ck.W, ck.xb, t.hx, t.hy, t.order,
                                    self.lowrank_tol)
        return min(plan[4], plan[5])

    def _split(self, targets, sources, ck) -> Split | None:
        """For point sets whose ranges along the channel overlap a little (two particles nearly
        touching tip to tip), the :class:`Split` that ``greens.modes.split_plan`` finds cheaper
        than one block, else None. A self block never splits (no target is short of every
        source)."""
        if (not self.use_modes or self.lowrank_tol <= 0.0 or len(targets) < 2
                or len(sources) < 2 or modes.separation(targets, sources) != 0.0):
            return None
        m, t = modes.mode_table(), ck.table
        t_far = np.zeros(len(targets), bool)
        s_far = np.zeros(len(sources), bool)
        gi, n1, n2 = modes.split_plan(targets, sources, ck.W, ck.xb, t.hx, t.hy, t.order,
                                      self.lowrank_tol, m.amplitude, m.rate, SPLIT_GAPS,
                                      SPLIT_MARGIN, t_far, s_far)
        return None if gi < 0 else Split(t_far, s_far, int(n1), int(n2))


class Split(NamedTuple):
    """A dense block split by ``greens.modes.split_plan``: the targets at least ``g`` (one of
    ``SPLIT_GAPS``, in W) short of every source (``t_far``) against all sources by ``n1`` modes;
    the other targets against the sources at least ``g`` beyond them (``s_far``) by ``n2``
    (0: there are none); the rest by the table paths."""

    t_far: np.ndarray
    s_far: np.ndarray
    n1: int
    n2: int

    @property
    def blocks(self) -> list[tuple[np.ndarray, np.ndarray, int]]:
        """``(target indices, source indices, modes)`` of each block, the table's last (0)."""
        far, near = np.nonzero(self.t_far)[0], np.nonzero(~self.t_far)[0]
        out = [(far, np.arange(len(self.s_far)), self.n1)]
        if self.n2:
            out.append((near, np.nonzero(self.s_far)[0], self.n2))
        return out + [(near, np.nonzero(~self.s_far)[0], 0)]


def _grid_nodes(pts, ck) -> float:
    t = ck.table
    ext = np.ptp(pts, axis=0) / ck.W if len(pts) else np.zeros(2)
    return (ext[0] / t.hx + t.order) * min(ext[1] / t.hy + t.order, t.values.shape[1])


def _grid_cost(targets, sources, ck) -> float:
    """Rough flop count of ``smooth_sum_grid``: grid to grid plus spreading and interpolation."""
    p2 = ck.table.order ** 2
    return 8.0 * _grid_nodes(targets, ck) * _grid_nodes(sources, ck) + 8.0 * p2 * (
        len(targets) + len(sources))


def _pairs_cost(targets, sources, ck) -> float:
    """Rough flop count of the pairwise table interpolation (p³ nodes, 4 components)."""
    return 4.0 * ck.table.order ** 3 * len(targets) * len(sources)


def _as_greens(W) -> GreensFunction:
    return W if isinstance(W, GreensFunction) else GreensFunction(W)


@lru_cache(maxsize=64)
def kress_log_weights(N: int) -> np.ndarray:
    """``R[k]``: ``∫₀^{2π} ln(4 sin²((θ_i − τ)/2)) φ(τ) dτ ≈ Σ_j R[(i − j) mod N] φ(θ_j)`` (Kress
    weights; docs/quadrature.md, "Self").

    Exact for trigonometric polynomials of degree < N/2, using ``ln 4sin²(t/2) = −2 Σ cos(mt)/m``;
    for even N the Nyquist mode enters with half weight, as in the interpolant.
    """
    t = 2.0 * np.pi * np.arange(N) / N
    m = np.arange(1, (N - 1) // 2 + 1)
    R = -(4.0 * np.pi / N) * (np.cos(np.outer(t, m)) / m).sum(axis=1)
    if N % 2 == 0:
        R -= (4.0 * np.pi / N**2) * np.cos(0.5 * N * t)
    return R


def _circulant(c: np.ndarray) -> np.ndarray:
    N = len(c)
    idx = (np.arange(N)[:, None] - np.arange(N)[None, :]) % N
    return c[idx]


@lru_cache(maxsize=64)
def _four_sin2(N: int) -> np.ndarray:
    """``4 sin²(π k/N)``, k = 0..N−1 (1 at k = 0, where the diagonal limit replaces it)."""
    s = 4.0 * np.sin(np.pi * np.arange(N) / N) ** 2
    s[0] = 1.0
    s.flags.writeable = False  # cached: shared by every caller
    return s


def self_matrix(curve: Curve, W=None, n_targets: int | None = None) -> np.ndarray:
    """``(2N, 2N)`` matrix ``S`` with ``u = S f`` the curve's own velocity at its nodes (paper
    Eq. (12), a curve on itself; docs/quadrature.md, "Self").

    With ``n_targets`` only the rows of the first ``n_targets`` nodes (``(2 n_targets, 2N)``):
    a mirror-symmetric step needs nothing else (``solver.mirror``). The free-space part is
    ``kernels.free_self_matrix`` (its NumPy twin: ``free_self_matrix_reference``)."""
    kern = _as_greens(W)
    N = curve.N
    M = N if n_targets is None else int(n_targets)
    S = np.empty((2 * M, 2 * N))
    kernels.free_self_matrix(curve.nodes, curve.speed, curve.tangent, kress_log_weights(N),
                             _four_sin2(N), M, S)
    if kern.W is not None:
        Rm = kern.matrix(np.ascontiguousarray(curve.nodes[:M]), curve.nodes, regular_only=True)
        S += Rm * np.repeat(curve.ds, 2)[None, :]
    return S / (4.0 * np.pi)


def free_self_matrix_reference(curve: Curve, n_targets: int | None = None) -> np.ndarray:
    """NumPy twin of ``kernels.free_self_matrix`` (the same block, times 4π), for the tests."""
    N = curve.N
    M = N if n_targets is None else int(n_targets)
    x = curve.nodes
    r = x[:M, None, :] - x[None, :, :]
    r2 = (r**2).sum(-1)
    dth = 2.0 * np.pi * (np.arange(M)[:, None] - np.arange(N)[None, :]) / N
    four_sin2 = 4.0 * np.sin(0.5 * dth) ** 2
    diag = (np.arange(M), np.arange(M))
    r2[diag] = 1.0
    four_sin2[diag] = 1.0
    L = np.log(r2 / four_sin2)
    L[diag] = 2.0 * np.log(curve.speed[:M])
    rr = r[..., :, None] * r[..., None, :] / r2[..., None, None]
    t = curve.tangent[:M]
    rr[diag] = t[:, :, None] * t[:, None, :]
    h = 2.0 * np.pi / N
    scalar = -0.5 * _circulant(kress_log_weights(N))[:M] - 0.5 * h * L
    blocks = scalar[..., None, None] * np.eye(2) + h * rr          # (M, N, 2, 2)
    blocks *= curve.speed[None, :, None, None]
    return blocks.transpose(0, 2, 1, 3).reshape(2 * M, 2 * N)


# ---- near-singular correction ----------------------------------------------------------------

def _beta(tol: float) -> float:
    return math.log(1.0 / tol) / (2.0 * math.pi)


def _near_levels(targets: np.ndarray, curve: Curve, tol: float) -> np.ndarray:
    """Upsampling factor (1 = none) for each target, from its distance to ``curve``."""
    M = len(targets)
    levels = np.ones(M, dtype=np.int64)
    if M == 0:
        return levels
    h = float(curve.ds.max())
    reach = NEAR_SAFETY * _beta(tol) * h
    lo, hi = curve.nodes.min(0) - reach, curve.nodes.max(0) + reach
    box = np.all((targets >= lo) & (targets <= hi), axis=1)
    cand = np.flatnonzero(box)
    if cand.size == 0:
        return levels
    d = np.empty(cand.size)
    fine = _upsampled(curve, _DISTANCE_REFINE).nodes
    kernels.min_distance(np.ascontiguousarray(targets[cand]), fine, d)
    m = reach / np.maximum(d, 1e-300)
    near = m > 1.0
    m = np.minimum(2.0 ** np.ceil(np.log2(np.maximum(m, 1.0))), MAX_UPSAMPLE)
    levels[cand[near]] = m[near].astype(np.int64)
    return levels


def _upsampled(curve: Curve, m: int) -> Curve:
    cache = curve.__dict__.setdefault("_pairflow_upsampled", {})
    if m not in cache:
        cache[m] = curve.resample(m * curve.N)
    return cache[m]


def _near_correction_apply(targets, curve, f, tol, out):
    """Add ``(1/4π)[Σ_fine − Σ_coarse] G0 f ds`` for the targets that need it."""
    levels = _near_levels(targets, curve, tol)
    coarse_w = f * curve.ds[:, None]
    for m in np.unique(levels[levels > 1]):
        sel = np.flatnonzero(levels == m)
        fine = _upsampled(curve, int(m))
        wf = fourier_resample(f, fine.N) * fine.ds[:, None]
        corr = np.zeros((sel.size, 2))
        t = np.ascontiguousarray(targets[sel])
        kernels.free_sum(t, fine.nodes, wf, corr)
        corr_c = np.zeros((sel.size, 2))
        kernels.free_sum(t, curve.nodes, coarse_w, corr_c)
        out[sel] += (corr - corr_c) / (4.0 * np.pi)


@lru_cache(maxsize=64)
def _resample_matrix(N: int, M: int) -> np.ndarray:
    """``(M, N)`` matrix of Fourier interpolation from N to M equispaced samples."""
    return fourier_resample(np.eye(N), M, axis=0)


def _near_correction_matrix(targets, curve, tol, A):
    """Add the near correction's rows to the ``(2M, 2N)`` interaction matrix ``A``."""
    levels = _near_levels(targets, curve, tol)
    N = curve.N
    for m in np.unique(levels[levels > 1]):
        sel = np.flatnonzero(levels == m)
        fine = _upsampled(curve, int(m))
        t = np.ascontiguousarray(targets[sel])
        Gf = np.zeros((2 * sel.size, 2 * fine.N))
        kernels.free_matrix(t, fine.nodes, Gf)
        Gf *= np.repeat(fine.ds, 2)[None, :]
        P = _resample_matrix(N, fine.N)
        corr = (Gf.reshape(2 * sel.size, fine.N, 2) .transpose(0, 2, 1) @ P).transpose(0, 2, 1)
        corr = corr.reshape(2 * sel.size, 2 * N)
        Gc = np.zeros((2 * sel.size, 2 * N))
        kernels.free_matrix(t, curve.nodes, Gc)
        corr -= Gc * np.repeat(curve.ds, 2)[None, :]
        rows = (2 * sel[:, None] + np.arange(2)).ravel()
        A[rows] += corr / (4.0 * np.pi)


# ---- public operators ------------------------------------------------------------------------

def reciprocal_matrix(K: np.ndarray) -> np.ndarray:
    """The kernel block with targets and sources exchanged, ``(2N, 2M)`` from ``(2M, 2N)``:
    ``G(y, x) = G(x, y)ᵀ``, the reciprocity of the Stokes Green's function (free space and between
    no-slip walls), so the second coupling block of a pair costs no kernel evaluations (for a
    mirror-symmetric pair's reduced rows: ``mirror.reciprocal_block``)."""
    M, N = K.shape[0] // 2, K.shape[1] // 2
    return K.reshape(M, 2, N, 2).transpose(2, 3, 0, 1).reshape(2 * N, 2 * M)


def interaction_matrix(targets: np.ndarray, curve: Curve, W=None, tol: float = NEAR_TOL,
                       kernel: np.ndarray | None = None):
    """``(2M, 2N)`` matrix of the velocity at ``targets`` due to a density on ``curve`` (paper
    Eq. (12); docs/quadrature.md, "Near-singular").

    Targets must not be the curve's own nodes (use ``self_matrix``). ``kernel``: the block
    ``K(x_i, y_j)`` if the caller has it already (``reciprocal_matrix``); the trapezoid
    weights and the near correction are added to it as to the computed one."""
    kern = _as_greens(W)
    targets = np.ascontiguousarray(targets, dtype=float)
    K = kern.matrix(targets, curve.nodes) if kernel is None else kernel
    A = K * np.repeat(curve.ds, 2)[None, :] / (4.0 * np.pi)
    _near_correction_matrix(targets, curve, tol, A)
    return A


def single_layer_matrix(curves: list[Curve], W=None, tol: float = NEAR_TOL) -> np.ndarray:
    """The full ``(2ΣN, 2ΣN)`` operator of paper Eq. (12) at the nodes (Eq. (16) in our units):
    self blocks on the diagonal, interactions elsewhere."""
    kern = _as_greens(W)
    sizes = [2 * c.N for c in curves]
    off = np.concatenate([[0], np.cumsum(sizes)])
    A = np.zeros((off[-1], off[-1]))
    for i, ci in enumerate(curves):
        for j, cj in enumerate(curves):
            if i == j:
                A[off[i]:off[i + 1], off[j]:off[j + 1]] = self_matrix(ci, kern)
            elif not kern.separated(ci, cj):  # far blocks of a train stay zero
                A[off[i]:off[i + 1], off[j]:off[j + 1]] = interaction_matrix(ci.nodes, cj, kern,
                                                                             tol)
    return A


def _check_densities(curves, densities):
    if len(curves) != len(densities):
        raise ValueError(f"got {len(densities)} densities for {len(curves)} curves")
    out = []
    for c, f in zip(curves, densities, strict=True):
        f = np.ascontiguousarray(f, dtype=float)
        if f.shape != (c.N, 2):
            raise ValueError(f"a density has shape {f.shape}, its curve needs ({c.N}, 2)")
        if not np.all(np.isfinite(f)):
            raise ValueError("a force density holds NaN or inf values")
        out.append(f)
    return out


def induced_velocity(targets, curves: list[Curve], densities, W=None,
                     tol: float = NEAR_TOL) -> np.ndarray:
    """``(1/4π) Σ ∮ G(x, y)·f(y) ds(y)`` at arbitrary ``targets`` (M, 2), matrix-free: the
    integral of paper Eq. (12) at any points.

    Targets may be anywhere in the channel, inside particles or close to membranes (near
    correction); for the curves' own nodes use ``single_layer_apply``.

    With viscosity ratio 1 the single layer is continuous across the membranes (paper Eq. (11)): one
    formula holds inside and outside.
    """
    kern = _as_greens(W)
    targets = np.ascontiguousarray(np.asarray(targets, dtype=float).reshape(-1, 2))
    densities = _check_densities(curves, densities)
    u = np.zeros_like(targets)
    if curves:
        # one sum over every source at once: the grid path then costs O(M + N), not O(M·N)
        kern.sum(targets, *_stacked(curves, densities), u)
    u /= 4.0 * np.pi
    for c, f in zip(curves, densities, strict=True):
        _near_correction_apply(targets, c, f, tol, u)
    return u


def _stacked(curves, densities) -> tuple[np.ndarray, np.ndarray]:
    """All nodes and weighted densities ``f·ds`` of ``curves``, stacked."""
    return (np.ascontiguousarray(np.concatenate([c.nodes for c in curves])),
            np.ascontiguousarray(np.concatenate(
                [f * c.ds[:, None] for c, f in zip(curves, densities, strict=True)])))


def single_layer_apply(curves: list[Curve], densities, W=None, tol: float = NEAR_TOL):
    """Velocity at every curve's nodes, matrix-free (list of (N_i, 2) arrays): paper Eq. (12) at
    the nodes (Eq. (16) in our units).

    The same numbers as ``single_layer_matrix(curves, W) @ concat(f)`` without forming it: the self
    part is the Kress rule applied directly, the rest kernel sums plus near corrections.
    """
    kern = _as_greens(W)
    densities = _check_densities(curves, densities)
    out = []
    for i, (ci, fi) in enumerate(zip(curves, densities, strict=True)):
        u = _self_apply(ci, fi, kern)
        others = [j for j in range(len(curves)) if j != i and not kern.separated(ci, curves[j])]
        if others:
            v = np.zeros((ci.N, 2))
            kern.sum(ci.nodes, *_stacked([curves[j] for j in others],
                                         [densities[j] for j in others]), v)
            u += v / (4.0 * np.pi)
            for j in others:
                _near_correction_apply(ci.nodes, curves[j], densities[j], tol, u)
        out.append(u)
    return out


def _self_apply(curve: Curve, f: np.ndarray, kern: GreensFunction) -> np.ndarray:
    """Self velocity at the nodes: the Kress log part by FFT, the smooth parts by kernel sums."""
    N = curve.N
    phi = f * curve.speed[:, None]
    # −½ Σ_j R[i−j] φ_j is a circular convolution
    Rh = np.fft.rfft(kress_log_weights(N))
    u = -0.5 * np.fft.irfft(Rh[:, None] * np.fft.rfft(phi, axis=0), n=N, axis=0)
    # G0 on the nodes without the diagonal, then remove its ln r and put back the smooth
    # −½ ln(r²/4sin²) with the diagonal limits (the same terms as self_matrix)
    h = 2.0 * np.pi / N
    v = np.zeros((N, 2))
    kernels.free_sum(curve.nodes, curve.nodes, phi * h, v)
    dth = 2.0 * np.pi * np.arange(N) / N
    log_sin = np.log(np.where(np.arange(N) == 0, 1.0, 4.0 * np.sin(0.5 * dth) ** 2))
    # −ln r = −½ln(r²/4sin²) − ½ln 4sin²: free_sum already has −ln r = −½ ln r², so add back
    # +½ ln 4sin² (convolution, 0 on the diagonal) and the diagonal terms
    u += v + 0.5 * h * np.fft.irfft(np.fft.rfft(log_sin)[:, None] * np.fft.rfft(phi, axis=0), n=N,
                                    axis=0)
    t = curve.tangent
    u += h * (-np.log(curve.speed)[:, None] * phi + t * (t * phi).sum(1, keepdims=True))
    u /= 4.0 * np.pi
    if kern.W is not None:
        r = np.zeros((N, 2))
        kern.sum(curve.nodes, curve.nodes, f * curve.ds[:, None], r, regular_only=True)
        u += r / (4.0 * np.pi)
    return u
