"""The mirror symmetry x2 → −x2 of a centred scene, used to halve a step's work.

docs/physics.md ("Symmetry worth using"; docs/stepper.md, "The mirror reduction"): particles centred
on ``x2 = 0`` with mirror-symmetric shapes stay so in exact arithmetic. With node 0 on the axis,
node ``k`` mirrors node ``N − k``: a symmetric position field has ``x1[N−k] = x1[k]``, ``x2[N−k] =
−x2[k]`` (so ``x2 = 0`` at nodes 0 and N/2) and a symmetric tension ``σ[N−k] = σ[k]``. The step's
linear operator commutes with the mirror, so its solution is symmetric and only the equations at
nodes ``0 … N/2`` are independent: the reduced system keeps those rows (``x1`` at nodes 0…N/2,
``x2`` at nodes 1…N/2−1, ``σ`` at nodes 0…N/2) and folds each mirrored column pair into one. That is
``N + N/2 + 1`` unknowns for ``3N``: an LU 8× cheaper, and the operators are needed on the first
``N/2 + 1`` nodes' rows only.

The steady solves (``solver.steady``, ``SteadyProblem(mirror=…)``) keep their full unknowns and
take from here the full single-layer matrix of a symmetric configuration built from those rows
(``single_layer_matrix``, ``expand_rows``); ``symmetric_part`` and ``asymmetry`` are the time
stepper's and the steady solves' projection and test.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from .curve import Curve
from .potentials import (
    NEAR_TOL,
    GreensFunction,
    interaction_matrix,
    reciprocal_matrix,
    self_matrix,
)


@dataclass(frozen=True)
class MirrorMap:
    """Index maps of one vector's reduction under the mirror: ``keep`` (full indices that stay,
    which are the reduced unknowns in order), and for the expansion
    ``full = Σ sign · reduced[col]`` the arrays ``col`` and ``sign`` over the full indices
    (``sign = 0`` where the full entry is 0)."""

    keep: np.ndarray
    col: np.ndarray
    sign: np.ndarray

    def expand(self, y: np.ndarray) -> np.ndarray:
        """The full symmetric vector of the reduced ``y``."""
        return self.sign * y[self.col]

    @property
    def _pairs(self):
        """For each reduced unknown r: the full indices ``a[r]``, ``b[r]`` that expand from it
        and their signs (``b = a`` with sign 0 where only one does): at most two each."""
        cache = self.__dict__.get("_pairs_cache")
        if cache is None:
            n = len(self.keep)
            a, b = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
            sa, sb = np.zeros(n), np.zeros(n)
            for f in np.flatnonzero(self.sign):
                r = self.col[f]
                if sa[r] == 0.0:
                    a[r], sa[r] = f, self.sign[f]
                else:
                    b[r], sb[r] = f, self.sign[f]
            b = np.where(sb == 0.0, a, b)
            cache = (a, b, sa, sb)
            object.__setattr__(self, "_pairs_cache", cache)
        return cache

    def fold_columns(self, M: np.ndarray) -> np.ndarray:
        """``M @ E`` for the expansion matrix ``E`` (full × reduced): two column gathers per
        row, compiled (a step folds six operators; NumPy's strided column gathers took 25 µs
        for a 128 × 128 one). The same arithmetic as :meth:`fold_columns_reference`."""
        M = np.asarray(M, dtype=float)
        if M.ndim != 2 or M.shape[1] != len(self.col):
            raise ValueError(f"fold_columns: need an (R, {len(self.col)}) matrix, got shape "
                             f"{M.shape}")
        if not (M.flags.writeable and M.flags.c_contiguous):
            # one compiled signature (a read-only array is a type of its own to Numba)
            M = np.array(M, order="C")
        a, b, sa, sb = self._pairs
        out = np.empty((M.shape[0], len(a)))
        _fold_columns(M, a, b, sa, sb, out)
        return out

    def fold_columns_reference(self, M: np.ndarray) -> np.ndarray:
        """NumPy twin of :meth:`fold_columns`, for the tests."""
        a, b, sa, sb = self._pairs
        return M[:, a] * sa + M[:, b] * sb


@njit(cache=True, nogil=True)
def _fold_columns(M, a, b, sa, sb, out):
    for i in range(M.shape[0]):
        for r in range(a.shape[0]):
            out[i, r] = M[i, a[r]] * sa[r] + M[i, b[r]] * sb[r]


@lru_cache(maxsize=32)
def position_map(N: int) -> MirrorMap:
    """The mirror map of an interleaved (2N,) position vector of a curve with ``N`` (even) nodes."""
    _check_even(N)
    h = N // 2
    keep = np.array(sorted([2 * k for k in range(h + 1)] + [2 * k + 1 for k in range(1, h)]))
    index = {f: r for r, f in enumerate(keep)}
    col = np.zeros(2 * N, dtype=np.int64)
    sign = np.zeros(2 * N)
    for k in range(N):
        m = min(k, N - k)
        col[2 * k], sign[2 * k] = index[2 * m], 1.0
        if m not in (0, h):
            col[2 * k + 1] = index[2 * m + 1]
            sign[2 * k + 1] = 1.0 if k == m else -1.0
    return MirrorMap(keep, col, sign)


@lru_cache(maxsize=32)
def scalar_map(N: int) -> MirrorMap:
    """The mirror map of a nodal (N,) scalar (the tension)."""
    _check_even(N)
    k = np.arange(N)
    return MirrorMap(np.arange(N // 2 + 1), np.minimum(k, N - k), np.ones(N))


def reciprocal_block(K: np.ndarray, N_target: int, N_source: int) -> np.ndarray:
    """The kernel block of curve B's rows 0 … N_B/2 against all of curve A's nodes, from ``K``,
    A's rows 0 … N_A/2 against all of B's (``(2 n_rows(N_A), 2 N_B)``, interleaved), for two
    mirror-symmetric curves: ``G(b, a) = G(a, b)ᵀ`` (reciprocity of the Stokes Green's function
    with no-slip walls) and ``G(Mx, y) = M G(x, My) M``, ``M = diag(1, −1)`` (the mirror), with
    ``a_{N−k} = M a_k``. ``N_target`` = N_B, ``N_source`` = N_A: the result is
    ``(2 n_rows(N_B), 2 N_A)``. The step's second coupling block costs no kernel evaluations.
    """
    _check_even(N_target)
    _check_even(N_source)
    na = n_rows(N_source)
    if K.shape != (2 * na, 2 * N_target):
        raise ValueError(f"K must be (2·{na}, 2·{N_target}) for curves of {N_source} and "
                         f"{N_target} nodes, got {K.shape}")
    index, sign = _reciprocal_gather(N_target, N_source)
    return K.ravel()[index] * sign


@lru_cache(maxsize=32)
def _reciprocal_gather(N_target: int, N_source: int) -> tuple[np.ndarray, np.ndarray]:
    """``reciprocal_block`` as one gather from ``K``: the flat index and the sign of each entry
    (its transposes and fancy-indexed copies took 0.08 ms a block)."""
    _check_even(N_target)
    _check_even(N_source)
    na, nb = n_rows(N_source), n_rows(N_target)
    i = np.arange(nb)  # B's kept rows
    j = np.arange(N_source)  # all of A's nodes
    flip = j >= na
    # entry (i, a, j, b) = G(b_i, a_j)_{ab} = K[(j, b), (i, a)] for j ≤ N_A/2, and
    # M G(b_{N_B−i}, a_{N_A−j}) M = sign · K[(N_A − j, b), (N_B − i mod N_B, a)] beyond
    ks = np.where(flip, N_source - j, j)  # K's row node
    kc = np.where(flip[None, :], ((N_target - i) % N_target)[:, None], i[:, None])  # (nb, NA)
    c = np.arange(2)
    index = ((ks[None, None, :, None] * 2 + c[None, None, None, :]) * (2 * N_target)
             + kc[:, None, :, None] * 2 + c[None, :, None, None])
    s = np.array([1.0, -1.0])
    sign = np.where(flip[None, None, :, None], s[None, :, None, None] * s[None, None, None, :],
                    1.0) * np.ones((nb, 1, 1, 1))
    return index.reshape(2 * nb, 2 * N_source), sign.reshape(2 * nb, 2 * N_source)


def expand_rows(H: np.ndarray, N_target: int, N_source: int) -> np.ndarray:
    """The full ``(2 N_target, 2 N_source)`` block of a velocity operator between two
    mirror-symmetric curves (free space, or between the walls) from ``H``, its rows of the target
    nodes 0 … N_target/2: with ``x_{N−k} = M x_k`` and ``G(Mx, My) = M G(x, y) M`` (``M =
    diag(1, −1)``; the quadrature weights, Kress's and the near correction's too, are as
    symmetric as the nodes), row node ``k > N/2`` is row node ``N − k`` with the sources mirrored
    (``j → N − j``) and both components' signs."""
    _check_even(N_target)
    _check_even(N_source)
    nt = n_rows(N_target)
    if H.shape != (2 * nt, 2 * N_source):
        raise ValueError(f"H must be (2·{nt}, 2·{N_source}), got {H.shape}")
    index, sign = _row_expansion(N_target, N_source)
    return H.ravel()[index] * sign


@lru_cache(maxsize=32)
def _row_expansion(N_target: int, N_source: int) -> tuple[np.ndarray, np.ndarray]:
    """``expand_rows`` as one gather: the flat index into ``H`` and the sign of every entry of
    the full block (a fancy-indexed copy per block took 0.13 ms, as long as a free-space block's
    kernel)."""
    _check_even(N_target)
    _check_even(N_source)
    k = np.arange(N_target)
    row = np.minimum(k, N_target - k)  # the kept node each row node comes from
    flip = k > N_target // 2
    j = np.arange(N_source)
    col = np.where(flip[:, None], (-j[None, :]) % N_source, j[None, :])  # (Nt, Ns)
    a = np.arange(2)
    # entry (k, a, j, b) of the full block is H[(row k, a), (col k j, b)]
    index = ((row[:, None, None, None] * 2 + a[None, :, None, None]) * (2 * N_source)
             + col[:, None, :, None] * 2 + a[None, None, None, :])
    s = np.array([1.0, -1.0])
    sign = np.where(flip[:, None, None, None], s[None, :, None, None] * s[None, None, None, :],
                    1.0) * np.ones((1, 1, N_source, 1))
    return index.reshape(2 * N_target, 2 * N_source), sign.reshape(2 * N_target, 2 * N_source)


def coupling_block(kernels: dict, i: int, j: int, ci: Curve, cj: Curve,
                   greens: GreensFunction, mirror: bool, tol: float = NEAR_TOL) -> np.ndarray:
    """The velocity block of particle ``i``'s rows (those of nodes 0 … N/2 with ``mirror``)
    from a density on particle ``j``. Its kernel is computed and kept in ``kernels`` unless its
    partner's ``(j, i)`` is there: then reciprocity (``reciprocal_matrix``, with the mirror
    ``reciprocal_block``) gives it for no kernel evaluations. The weights and the near
    correction are the block's own. The time step's ``freeze`` and ``single_layer_matrix``
    build their coupling blocks with it."""
    nt = n_rows(ci.N) if mirror else ci.N
    if (j, i) in kernels:
        K = (reciprocal_block(kernels[j, i], ci.N, cj.N) if mirror
             else reciprocal_matrix(kernels[j, i]))
    else:
        K = kernels[i, j] = greens.matrix(np.ascontiguousarray(ci.nodes[:nt]), cj.nodes)
    return interaction_matrix(ci.nodes[:nt], cj, greens, tol, kernel=K)


def single_layer_matrix(curves: list[Curve], greens: GreensFunction,
                        tol: float = NEAR_TOL) -> np.ndarray:
    """``potentials.single_layer_matrix`` of mirror-symmetric curves (``asymmetry`` 0, N even)
    for three eighths of a pair's kernel evaluations: each block's rows of nodes 0 … N/2
    (``expand_rows`` gives the rest), and of a pair's two coupling blocks only the first
    (``coupling_block``). The steady solves' residual is this matrix times the forces, twice
    per Krylov iteration (``solver.steady``)."""
    sizes = [2 * c.N for c in curves]
    off = np.concatenate([[0], np.cumsum(sizes)])
    A = np.zeros((off[-1], off[-1]))
    kernels: dict = {}
    for i, ci in enumerate(curves):
        for j, cj in enumerate(curves):
            if i == j:
                H = self_matrix(ci, greens, n_rows(ci.N))
            elif greens.separated(ci, cj):  # far blocks of a train stay zero
                continue
            else:
                H = coupling_block(kernels, i, j, ci, cj, greens, True, tol)
            A[off[i]:off[i + 1], off[j]:off[j + 1]] = expand_rows(H, ci.N, cj.N)
    return A


def mirror_image(x: np.ndarray) -> np.ndarray:
    """The (N, 2) node array ``x`` reflected about x2 = 0 and relabelled (node k ↔ N − k): for
    a symmetric curve, ``x`` itself."""
    return x[(-np.arange(len(x))) % len(x)] * [1.0, -1.0]


def symmetric_part(x: np.ndarray) -> np.ndarray:
    """The (N, 2) nodes ``x`` averaged with their mirror image about x2 = 0 (node k ↔ node
    N − k: node 0 sits on the axis, as the Scene's symmetric shapes start and redistribution
    keeps it)."""
    return 0.5 * (x + mirror_image(x))


def asymmetry(c: Curve) -> float:
    """Largest distance between a contour's node k and the mirror image of its node N − k."""
    return float(np.abs(c.nodes - mirror_image(c.nodes)).max())


def n_rows(N: int) -> int:
    """Nodes whose equations the reduced system keeps: ``0 … N/2``."""
    return N // 2 + 1


def _check_even(N: int) -> None:
    if N % 2:
        raise ValueError(f"the mirror reduction needs an even number of nodes, got N={N}")
