"""The mirror symmetry's maps: the reduced system's row and column maps, and the coupling block
that reciprocity and the mirror give for free."""
from __future__ import annotations

import numpy as np
import pytest

from pairflow.solver import mirror
from pairflow.solver.curve import Curve
from pairflow.solver.mirror import n_rows, position_map, reciprocal_block
from pairflow.solver.potentials import GreensFunction, single_layer_matrix


def pair(NA, NB):
    a = Curve.ellipse_with_reduced_area(0.65, NA).translated((-2.1, 0.0))
    b = Curve.ellipse(1.3, 0.7, NB).translated((2.0, 0.0))
    return a, b


@pytest.mark.parametrize("W", [None, 6.0, 3.0])
@pytest.mark.parametrize("NA,NB", [(32, 32), (32, 48)])
def test_reciprocal_block_equals_the_computed_one(W, NA, NB):
    """B's rows against A from A's rows against B: equal to the directly evaluated block to the
    round-off with the precontracted table path (the table is reciprocal to ~1e-14, measured),
    and to the kernel's accuracy with the default low-rank blocks (they interpolate over the
    half's box one way and the whole curve's the other); the twin without the mirror's signs
    differs."""
    a, b = pair(NA, NB)
    for greens, bound in ((GreensFunction(W, lowrank_tol=0.0), 1e-12), (GreensFunction(W), 3e-9)):
        K_ab = greens.matrix(np.ascontiguousarray(a.nodes[:n_rows(NA)]), b.nodes)
        direct = greens.matrix(np.ascontiguousarray(b.nodes[:n_rows(NB)]), a.nodes)
        derived = reciprocal_block(K_ab, NB, NA)
        assert derived.shape == direct.shape
        scale = np.abs(direct).max()
        assert np.abs(derived - direct).max() < bound * max(1.0, scale)
    # the twin: reciprocity alone, lower-half columns taken as if they were upper-half ones
    T = K_ab.reshape(n_rows(NA), 2, NB, 2).transpose(2, 3, 0, 1)[:n_rows(NB)]
    unsigned = np.concatenate([T, T[:, :, NA // 2 - 1:0:-1, :]], axis=2).reshape(direct.shape)
    assert np.abs(unsigned - direct).max() > 1e-3 * scale


def test_reciprocal_block_refuses_a_wrong_shape():
    K = np.zeros((2 * n_rows(32), 2 * 40))
    with pytest.raises(ValueError, match="must be"):
        reciprocal_block(K, 48, 32)
    with pytest.raises(ValueError, match="even"):
        reciprocal_block(K, 33, 32)


def test_position_map_folds_and_expands_a_symmetric_vector():
    """A mirror-symmetric position vector survives reduce-then-expand (to the round-off of its
    own symmetry); an off-centre one does not."""
    c = Curve.ellipse(1.4, 0.6, 16)
    pm = position_map(16)
    x = c.nodes.ravel()
    assert np.abs(pm.expand(x[pm.keep]) - x).max() < 1e-14
    y = c.translated((0.0, 0.1)).nodes.ravel()
    assert np.abs(pm.expand(y[pm.keep]) - y).max() > 0.1


@pytest.mark.parametrize("W", [None, 6.0])
def test_reciprocal_matrix_of_an_asymmetric_pair(W):
    """Without the mirror: B's nodes against A's from A's against B's by reciprocity alone, for
    an off-centre pair; in a channel the twin without the 2×2 transposes differs."""
    from pairflow.solver.potentials import reciprocal_matrix

    greens = GreensFunction(W)
    a = Curve.ellipse(1.2, 0.6, 24, center=(-2.0, 0.4), angle=0.3)
    b = Curve.ellipse(1.0, 0.8, 20, center=(1.8, -0.5))
    K_ab = greens.matrix(a.nodes, b.nodes)
    direct = greens.matrix(b.nodes, a.nodes)
    derived = reciprocal_matrix(K_ab)
    scale = np.abs(direct).max()
    assert np.abs(derived - direct).max() < 1e-12 * max(1.0, scale)
    plain = K_ab.reshape(24, 2, 20, 2).transpose(2, 1, 0, 3).reshape(direct.shape)
    if W is None:  # the Stokeslet's tensor is symmetric: the 2×2 transposes change nothing
        assert np.abs(plain - direct).max() < 1e-13 * scale
    else:  # between walls G12(x, y) ≠ G21(x, y): they matter
        assert np.abs(plain - direct).max() > 1e-3 * scale


@pytest.mark.parametrize("W", [None, 6.0, 2.0])
def test_the_mirror_single_layer_matrix_is_the_full_one(W):
    """Half the rows and one coupling block, expanded by the mirror: the full operator of a
    symmetric pair, to the kernel's accuracy (the low-rank blocks interpolate over the half's
    box); a curve moved off the axis makes them differ by far more (the twin: the expansion
    holds only for symmetric curves)."""
    a, b = pair(64, 48)
    if W == 2.0:  # the pair must fit the channel
        a = Curve.ellipse(0.8, 0.5, 64).translated((-1.0, 0.0))
        b = Curve.circle(0.6, 48).translated((1.0, 0.0))
    greens = GreensFunction(W)
    full = single_layer_matrix([a, b], greens)
    derived = mirror.single_layer_matrix([a, b], greens)
    assert derived.shape == full.shape
    assert np.abs(derived - full).max() < 1e-9 * np.abs(full).max()
    off = b.translated((0.0, 0.2))
    assert mirror.asymmetry(off) > 0.3
    wrong = mirror.single_layer_matrix([a, off], greens)
    assert np.abs(wrong - single_layer_matrix([a, off], greens)).max() > 1e-3 * np.abs(full).max()


def test_expand_rows_is_the_mirror_of_the_kept_rows():
    rng = np.random.default_rng(3)
    H = rng.standard_normal((2 * n_rows(8), 2 * 6))
    full = mirror.expand_rows(H, 8, 6).reshape(8, 2, 6, 2)
    assert np.array_equal(full[:5].reshape(10, 12), H)
    # row node 6 = mirror of row node 2: sources j -> 6 - j, both components' signs
    for j in range(6):
        for a in range(2):
            for b in range(2):
                sign = (1, -1)[a] * (1, -1)[b]
                assert full[6, a, j, b] == sign * H.reshape(5, 2, 6, 2)[2, a, (-j) % 6, b]
    with pytest.raises(ValueError, match="even"):
        mirror.expand_rows(H, 9, 6)
    with pytest.raises(ValueError, match="must be"):
        mirror.expand_rows(H, 10, 6)


@pytest.mark.parametrize("N", [16, 64])
def test_fold_columns_is_the_product_with_the_expansion_and_its_numpy_twin(N):
    """The compiled column fold is ``M @ E`` (E the expansion matrix: column r is the full
    symmetric vector of the r-th reduced unit vector), bit for bit its NumPy twin's arithmetic;
    the must-fail twin: the compiled fold given signs that add each mirrored column where the
    position map subtracts it (the x2 components) misses ``M @ E``."""
    for fold in (position_map(N), mirror.scalar_map(N)):
        n = len(fold.keep)
        E = np.column_stack([fold.expand(np.eye(n)[r]) for r in range(n)])
        M = np.random.default_rng(N).standard_normal((2 * N + 3, len(fold.col)))
        got = fold.fold_columns(M)
        assert np.array_equal(got, fold.fold_columns_reference(M))
        assert np.abs(got - M @ E).max() < 1e-12
    pm = position_map(N)
    E = np.column_stack([pm.expand(np.eye(N)[r]) for r in range(N)])
    M = np.random.default_rng(N).standard_normal((7, 2 * N))
    a, b, sa, sb = pm._pairs
    unsigned = np.empty((M.shape[0], len(a)))
    mirror._fold_columns(M, a, b, np.abs(sa), np.abs(sb), unsigned)  # the compiled loop itself
    assert np.abs(unsigned - M @ E).max() > 0.1


def test_fold_columns_takes_any_layout_with_one_compiled_signature_and_refuses_a_wrong_shape():
    """A read-only or strided matrix folds as a fresh one does, through the one signature the
    kernel has (Numba compiles one per layout and write flag otherwise); a matrix whose columns
    are not the map's full vector is refused by name, not read out of bounds."""
    pm = position_map(16)
    M = np.random.default_rng(3).standard_normal((9, 64))
    want = pm.fold_columns_reference(M[:, ::2])
    ro = np.array(M[:, ::2])
    ro.flags.writeable = False
    for variant in (M[:, ::2], ro):
        assert np.array_equal(pm.fold_columns(variant), want)
    assert len(mirror._fold_columns.signatures) == 1
    with pytest.raises(ValueError, match=r"\(R, 32\) matrix, got shape \(3, 10\)"):
        pm.fold_columns(np.ones((3, 10)))
