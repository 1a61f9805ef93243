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
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .potentials import reciprocal_matrix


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
        """``M @ E`` for the expansion matrix ``E`` (full × reduced): two column gathers."""
        a, b, sa, sb = self._pairs
        return M[:, a] * sa + M[:, b] * sb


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
    nb = n_rows(N_target)
    # T[i, a, j, b] = G(b_i, a_j)_{ab}, for j ≤ N_A/2: reciprocity alone
    T = reciprocal_matrix(K).reshape(N_target, 2, na, 2)
    out = np.empty((nb, 2, N_source, 2))
    out[:, :, :na, :] = T[:nb]
    # j > N_A/2: a_j = M a_{N_A−j}, so G(b_i, a_j) = M G(M b_i, a_{N_A−j}) M
    i_mirror = (N_target - np.arange(nb)) % N_target
    j_mirror = N_source - np.arange(na, N_source)
    sign = np.array([1.0, -1.0])
    out[:, :, na:, :] = (T[i_mirror][:, :, j_mirror, :] * sign[None, :, None, None]
                         * sign[None, None, None, :])
    return out.reshape(2 * nb, 2 * N_source)


def n_rows(N: int) -> int:
    """Nodes whose equations the reduced system keeps: ``0 … N/2``."""
    return N // 2 + 1


def _check_even(N: int) -> None:
    if N % 2:
        raise ValueError(f"the mirror reduction needs an even number of nodes, got N={N}")
