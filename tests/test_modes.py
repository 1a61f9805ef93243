"""The channel Green's function as a Papkovich–Fadle mode series (solver/greens/modes.py): its
poles, its agreement with the Fourier-quadrature reference, the Numba block kernel against the
NumPy series and the table path, the truncation bound, and the solver's choice of path."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import interleaved

from pairflow.solver.curve import Curve
from pairflow.solver.greens import channel_green_reference, channel_kernel, kernels, modes, table
from pairflow.solver.potentials import GreensFunction
from pairflow.solver.scene import Scene
from pairflow.solver.simulation import Simulation


def test_poles_are_the_zeros_of_the_wall_determinants_in_decay_order():
    m = modes.mode_table()
    z = m.k
    residual = np.abs(np.sinh(z) + m.parity * z) / np.abs(np.cosh(z))
    assert residual.max() < 1e-13
    assert np.all(np.diff(z.imag) > 0) and np.all(z.real > 0)
    # the slowest mode is the decay rate the cut-off uses (docs/channel_green.md §5), even
    assert z[0].imag == pytest.approx(table.DECAY_RATE, abs=1e-9) and m.parity[0] == 1
    assert z[1] == pytest.approx(2.7686782830 + 7.4976762778j, abs=1e-9) and m.parity[1] == -1
    # consecutive modes of one parity are ≈ 2π apart: none is missing
    for p in (1, -1):
        gaps = np.diff(z[m.parity == p].imag)
        assert np.all(np.abs(gaps - 2 * np.pi) < 0.7)


def _random_points(rng, n, xlo, xhi):
    return rng.uniform(xlo, xhi, n), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)


@pytest.mark.parametrize("gap", [0.2, 0.6])
def test_the_mode_series_is_the_channel_function_and_its_bound_holds(gap):
    rng = np.random.default_rng(3)
    X, x2, s = _random_points(rng, 200, gap, gap + 1.5)
    ref = channel_green_reference(np.c_[X, x2], np.c_[np.zeros_like(s), s], 1.0)
    tol = 1e-9
    n = modes.mode_count(gap, tol)
    assert 0 < n < modes.MODES_MAX
    assert np.abs(modes.series(X, x2, s, n) - ref).max() <= tol
    # must-fail twin: half the modes the bound asks for miss by far more than tol
    assert np.abs(modes.series(X, x2, s, n // 2) - ref).max() > 100 * tol


def test_mode_count_refuses_what_the_series_cannot_do():
    assert modes.mode_count(0.0, 1e-9) == 0       # overlapping x1 ranges
    assert modes.mode_count(0.01, 1e-9) == 0      # too close: more than MODES_MAX modes
    assert modes.mode_count(0.5, 0.0) == 0
    with pytest.raises(ValueError, match="X > 0"):
        modes.series(np.array([0.0]), np.array([0.0]), np.array([0.1]), 4)


@pytest.mark.parametrize("W", [2.0, 6.0])
@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("regular_only", [False, True])
@pytest.mark.parametrize("origin", [0.0, 1e4])
def test_the_block_kernel_is_the_table_path_on_either_side(W, side, regular_only, origin):
    """``origin``: the pair far down the channel, where phases taken from x1 = 0 would overflow."""
    a = Curve.ellipse_with_reduced_area(0.65, 48).translated((origin, 0.0))
    b = a.translated((side * 0.75 * W + side * 3.6, 0.15))
    tx, sx = np.ascontiguousarray(a.nodes), np.ascontiguousarray(b.nodes)
    ck = channel_kernel(W)
    ref = np.zeros((2 * len(tx), 2 * len(sx)))
    kernels.channel_matrix(tx, sx, W, *ck.args, regular_only, ref)
    gap = abs(modes.separation(tx, sx)) / W
    n = modes.mode_count(gap, 1e-10)
    out = np.zeros_like(ref)
    modes.modes_matrix(tx, sx, W, n, *modes.mode_table().args, regular_only, out)
    assert np.abs(out - ref).max() < 1e-9
    # and the NumPy series at the same pairs (the kernel's reference), unit coordinates
    sg = -side  # the sign of X = x1 − y1: the sources sit on the targets' ``side``
    X = sg * (tx[:, None, 0] - sx[None, :, 0]) / W
    G = modes.series(X.ravel(), np.repeat(tx[:, 1] / W, len(sx)), np.tile(sx[:, 1] / W, len(tx)),
                     n).reshape(len(tx), len(sx), 2, 2)
    G[..., 0, 1] *= sg
    G[..., 1, 0] *= sg
    full = np.zeros_like(ref)
    modes.modes_matrix(tx, sx, W, n, *modes.mode_table().args, False, full)
    assert np.abs(full - G.transpose(0, 2, 1, 3).reshape(full.shape)).max() < 1e-12


def test_the_solver_takes_the_modes_only_for_blocks_apart_along_the_channel():
    g = GreensFunction(2.0)
    a = Curve.ellipse_with_reduced_area(0.65, 64)
    near, apart = a.translated((3.5, 0.1)), a.translated((5.0, 0.1))
    assert g.modes_for(a.nodes, near.nodes) == 0          # x1 ranges overlap
    assert g.modes_for(a.nodes, apart.nodes) > 0
    assert GreensFunction(2.0, use_modes=False).modes_for(a.nodes, apart.nodes) == 0
    assert GreensFunction(2.0, lowrank_tol=0.0).modes_for(a.nodes, apart.nodes) == 0
    table_only = GreensFunction(2.0, use_modes=False).matrix(a.nodes, apart.nodes)
    assert np.abs(g.matrix(a.nodes, apart.nodes) - table_only).max() < 2e-9


def test_a_w2_pair_moves_the_same_with_and_without_the_modes():
    runs = []
    for use in (True, False):
        sim = Simulation(Scene(W=2.0, N=64, dx0=5.0, Ca=10.0, tol=1e-3))
        sim.greens = dataclasses.replace(sim.greens, use_modes=use)
        assert (sim.greens.modes_for(sim.state.curves[0].nodes, sim.state.curves[1].nodes)
                > 0) == use
        for _ in range(3):
            sim.step()
        runs.append(np.concatenate([c.nodes.ravel() for c in sim.state.curves]))
    assert np.abs(runs[0] - runs[1]).max() < 1e-9


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("regular_only", [False, True])
def test_nearly_touching_particles_split_into_mode_blocks_and_a_table_block(side, regular_only):
    """Tips 0.1 R apart, x1 ranges overlapping by 0.01 R: no series for the whole block, but most
    of its targets are well short of every source."""
    g = GreensFunction(2.0)
    ck = g.channel
    a = Curve.ellipse_with_reduced_area(0.65, 128)
    b = a.translated((side * 3.5, 0.1))
    assert modes.separation(a.nodes, b.nodes) == 0.0
    split = g._split(a.nodes, b.nodes, ck)
    assert split is not None
    blocks = split.blocks
    assert [n > 0 for _, _, n in blocks] == [True, True, False]
    # the blocks cover every pair once
    cover = np.zeros((len(a.nodes), len(b.nodes)), int)
    for ti, si, _ in blocks:
        cover[np.ix_(ti, si)] += 1
    assert np.all(cover == 1)
    ref = np.zeros((2 * len(a.nodes), 2 * len(b.nodes)))
    kernels.channel_matrix(a.nodes, b.nodes, 2.0, *ck.args, regular_only, ref)
    assert np.abs(g.matrix(a.nodes, b.nodes, regular_only) - ref).max() < 1e-9
    # the two mode blocks with the second block's own phase origin and sources (what a target
    # reaching far onto the sources' side gets) are the same
    # and without the second mode block (n2 = 0: its pairs stay as they are)
    for growth_max, n2 in ((modes.GROWTH_MAX, split.n2), (0.0, split.n2), (modes.GROWTH_MAX, 0)):
        out = ref.copy()
        for ti, si, _ in blocks[:2] if n2 else blocks[:1]:
            out[np.ix_(interleaved(ti), interleaved(si))] = 0.0
        modes.split_modes_matrix(a.nodes, b.nodes, split.t_far, split.s_far, 2.0, split.n1,
                                 n2, *modes.mode_table().args, regular_only, out, growth_max)
        assert np.abs(out - ref).max() < 1e-9
    # no split for a self block, nor without the modes
    assert g._split(a.nodes, a.nodes, ck) is None
    assert GreensFunction(2.0, use_modes=False)._split(a.nodes, b.nodes, ck) is None



def test_the_vectorisable_sincos_and_exp_are_the_c_librarys_to_an_ulp():
    """``elementary.sincos`` and ``exp`` (the mode factors' functions) against NumPy's over the
    factors' range of arguments and beyond, and ``exp``'s ends. The twin is the same
    ``sincos`` compiled without the tail of π/2 (one double for it): off by ~1e-12 at
    |x| = 1e4, it must miss the bound."""
    import types

    import numba

    from pairflow.solver.greens import elementary

    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-h, h, 20000) for h in (1.0, 10.0, 300.0, 1e4)]
                       + [np.arange(-64, 65) * np.pi / 4])
    s, c = np.empty_like(x), np.empty_like(x)
    elementary.sincos_array(x, s, c)
    assert np.abs(s - np.sin(x)).max() <= 4.5e-16
    assert np.abs(c - np.cos(x)).max() <= 4.5e-16
    g = dict(elementary.__dict__, PIO2_TAIL=0.0)
    g["sincos"] = numba.njit(inline="always")(
        types.FunctionType(elementary.sincos.py_func.__code__, g))
    twin = numba.njit(types.FunctionType(elementary.sincos_array.py_func.__code__, g))
    twin(x, s, c)
    assert np.abs(s - np.sin(x)).max() > 1e-13
    y = np.concatenate([rng.uniform(-h, h, 20000) for h in (1.0, 50.0, 700.0)])
    e = np.empty_like(y)
    elementary.exp_array(y, e)
    assert np.abs(e / np.exp(y) - 1.0).max() <= 4.5e-16
    ends = np.array([-1e3, elementary.EXP_LO - 1e-9, elementary.EXP_HI + 1e-9, 1e3, np.nan])
    out = np.empty_like(ends)
    elementary.exp_array(ends, out)
    assert out[0] == out[1] == 0.0 and out[2] == out[3] == np.inf and np.isnan(out[4])
