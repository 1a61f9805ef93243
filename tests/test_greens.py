"""The channel Green's function: reference values, walls, symmetry, incompressibility, limits and
decay."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import interleaved

from pairflow.solver.greens import (
    DEFAULT_TOL,
    channel_green,
    channel_green_reference,
    channel_kernel,
    channel_regular,
    decay_cutoff,
    fourier,
    free_space_green,
    kernels,
)
from pairflow.solver.greens.table import DECAY_AMPLITUDE, DECAY_RATE

DATA = Path(__file__).resolve().parent / "data"
RECORDS = json.loads((DATA / "channel_green_values.json").read_text())  # provenance: data/README.md
# the large-W limit of the regular part at the centre line (docs/channel_green.md, "Limits")
C_LIMIT = np.diag([-2.10883645377207, -1.81339711129020])


def rel_err(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.abs(a - b).max(axis=(-2, -1)) / np.maximum(1.0, np.abs(b).max(axis=(-2, -1)))


def _points(rng, W, M, margin=1e-3):
    """Random pairs in the channel, at least margin·W from the walls: bulk, close, near a wall,
    across the channel, and far apart along it."""
    lo, hi = -W / 2 + margin * W, W / 2 - margin * W
    x = np.c_[rng.uniform(-4 * W, 4 * W, M), rng.uniform(lo, hi, M)]
    y = np.c_[rng.uniform(-W, W, M), rng.uniform(lo, hi, M)]
    q = M // 5
    y[:q] = x[:q] + rng.normal(0, 0.02 * W, (q, 2))
    y[:q, 1] = np.clip(y[:q, 1], lo, hi)
    def near(n):
        return margin * W * rng.uniform(1, 5, n)
    x[q:2 * q, 1], y[q:2 * q, 1] = hi - near(q) + margin * W, hi - near(q) + margin * W
    x[2 * q:3 * q, 1], y[2 * q:3 * q, 1] = lo + near(q) - margin * W, hi - near(q) + margin * W
    x[2 * q:3 * q, 0] = y[2 * q:3 * q, 0] + rng.normal(0, 0.05 * W, q)
    return x, y


@pytest.mark.parametrize("rec", RECORDS, ids=[f"{r['category']}-W{r['W']:g}" for r in RECORDS])
def test_reference_values(rec):
    x = np.array([rec["x1"], rec["x2"]])
    y = np.array([rec["y1"], rec["y2"]])
    G = np.array(rec["G"])
    assert rel_err(channel_green(x, y, rec["W"]), G) <= 1e-8
    assert rel_err(channel_green_reference(x, y, rec["W"]), G) <= 1e-12


@pytest.mark.parametrize("W", [1.5, 3.7, 20.0, 200.0])
def test_fast_path_matches_reference_on_fresh_points(W):
    rng = np.random.default_rng(int(W * 10))
    x, y = _points(rng, W, 250)
    err = rel_err(channel_green(x, y, W), channel_green_reference(x, y, W))
    assert err.max() <= 1e-8, f"worst pair {x[err.argmax()]}, {y[err.argmax()]}: {err.max():.2e}"


def test_reference_agrees_with_direct_fourier_integral():
    """Images + remainder against the plain §4 integral of R̂ (no images), away from the walls."""
    rng = np.random.default_rng(7)
    for _ in range(6):
        X, x2, s = rng.uniform(-1.5, 1.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        D = 1.0 - abs(x2 + s)  # distance to the nearest image: the integrand decays like e^{−κD}
        k, w = fourier.gauss_panels(45.0 / D, 0.25, 16)
        r11, a12, a21, r22 = fourier.regular_part_hat(k, x2, s)
        reg = np.pi * np.exp(-k) / k
        direct = np.array([
            [-1.0 + np.sum(w * (r11 * np.cos(k * X) + reg)) / np.pi,
             -np.sum(w * a12 * np.sin(k * X)) / np.pi],
            [-np.sum(w * a21 * np.sin(k * X)) / np.pi,
             np.sum(w * (r22 * np.cos(k * X) + reg)) / np.pi]])
        G = channel_green_reference(np.array([X, x2]), np.array([0.0, s]), 1.0)
        G0 = free_space_green(np.array([X, x2]), np.array([0.0, s]))
        assert np.abs(G - G0 - direct).max() < 1e-12


@pytest.mark.parametrize("W", [1.5, 6.0, 50.0])
def test_zero_velocity_on_both_walls(W):
    rng = np.random.default_rng(3)
    y = np.c_[rng.uniform(-W, W, 40), rng.uniform(-0.499 * W, 0.499 * W, 40)]
    for wall in (-0.5 * W, 0.5 * W):
        x = np.c_[rng.uniform(-2 * W, 2 * W, 40), np.full(40, wall)]
        assert np.abs(channel_green(x, y, W)).max() < 1e-9
        assert np.abs(channel_green_reference(x, y, W)).max() < 1e-12


def test_symmetry_Gij_xy_equals_Gji_yx():
    rng = np.random.default_rng(4)
    W = 4.0
    x, y = _points(rng, W, 200)
    a = channel_green(x, y, W)
    b = channel_green(y, x, W)
    assert np.abs(a - np.swapaxes(b, -1, -2)).max() < 1e-9


@pytest.mark.parametrize("W", [2.0, 10.0])
def test_divergence_free(W):
    """∂_i G_ij = 0 in the target point, by central differences of the fast path."""
    rng = np.random.default_rng(5)
    x, y = _points(rng, W, 60, margin=0.05)
    keep = np.linalg.norm(x - y, axis=1) > 0.05 * W
    x, y = x[keep], y[keep]
    h = 1e-3 * W
    e1, e2 = np.array([h, 0.0]), np.array([0.0, h])
    d1 = (channel_green(x + e1, y, W) - channel_green(x - e1, y, W)) / (2 * h)
    d2 = (channel_green(x + e2, y, W) - channel_green(x - e2, y, W)) / (2 * h)
    div = d1[:, 0, :] + d2[:, 1, :]
    scale = np.abs(d1).max(axis=(1, 2)) + np.abs(d2).max(axis=(1, 2))
    assert (np.abs(div).max(axis=1) / np.maximum(scale, 1.0 / W)).max() < 1e-4
    # and a wrong sign somewhere would not be divergence-free
    bad = d1[:, 0, :] - d2[:, 1, :]
    assert (np.abs(bad).max(axis=1) / np.maximum(scale, 1.0 / W)).max() > 1e-2


def test_free_space_limit_large_W():
    """R − (ln W) I → C like ρ²/W² (docs/channel_green.md §7); at the centre R_1(0, 0) = C
    exactly."""
    for W in (2.0, 37.0):
        R0 = channel_regular(np.zeros(2), np.zeros(2), W)
        assert np.abs(R0 - math.log(W) * np.eye(2) - C_LIMIT).max() < 1e-9
    x, y = np.array([0.4, 0.3]), np.array([-0.5, -0.2])
    errs = []
    for W in (10.0, 100.0, 1000.0):
        R = channel_green_reference(x, y, W) - free_space_green(x, y)
        errs.append(np.abs(R - math.log(W) * np.eye(2) - C_LIMIT).max())
    assert errs[0] > errs[1] > errs[2]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(70 < r < 140 for r in ratios), ratios  # ∝ W^-2


def _mode_fit(X, g, k):
    """Relative residual of g(X) ≈ Re(A e^{ikX}) (A complex), with the trial decay divided out so
    that every X counts equally."""
    basis = np.c_[np.real(np.exp(1j * k * X)), -np.imag(np.exp(1j * k * X))]
    wt = np.exp(np.imag(k) * X)
    coef, *_ = np.linalg.lstsq(basis * wt[:, None], g * wt, rcond=None)
    return np.linalg.norm((basis @ coef - g) * wt) / np.linalg.norm(g * wt)


def test_decay_along_the_channel_is_the_slowest_papkovich_fadle_mode():
    """docs/channel_green.md §5: G ~ e^{−4.21239|X|/W} cos(2.25073|X|/W + φ); a centred source's
    x1-force column has only the odd modes, e^{−7.4977|X|/W}."""
    W = 3.0
    z_even = 2.2507286116 + 4.2123922305j
    z_odd = 2.7686782830 + 7.4976762778j
    X = np.linspace(2.0, 3.5, 60) * W
    x = np.c_[X, np.full_like(X, -0.21 * W)]
    y = np.tile([0.0, 0.17 * W], (len(X), 1))  # off-centre source: all modes, the slowest wins
    g = channel_green_reference(x, y, W)[:, 1, 1]
    assert _mode_fit(X, g, z_even / W) < 2e-3
    assert _mode_fit(X, g, 1.02 * z_even / W) > 1e-2  # a 2 % wrong rate does not fit
    xo = np.c_[X, np.full_like(X, 0.23 * W)]
    go = channel_green_reference(xo, np.zeros_like(xo), W)[:, 0, 0]
    assert _mode_fit(X, go, z_odd / W) < 2e-3
    assert _mode_fit(X, go, 1.02 * z_odd / W) > 1e-2
    assert _mode_fit(X, go, z_even / W) > 0.5


def test_cutoff_bound_and_skip():
    W = 5.0
    rng = np.random.default_rng(6)
    X = rng.uniform(1.0, 5.0, 200)
    x2, s = rng.uniform(-0.5, 0.5, 200), rng.uniform(-0.5, 0.5, 200)
    g = channel_green_reference(np.c_[X * W, x2 * W], np.c_[np.zeros(200), s * W], W)
    bound = DECAY_AMPLITUDE * np.exp(-DECAY_RATE * X)
    assert np.all(np.abs(g).max(axis=(1, 2)) < bound)
    # the fast path blends its closed-form part into the table over [xa, xb], exactly (to the
    # table's accuracy), and skips pairs past xb = decay_cutoff(tol), where |G| < tol
    ck = channel_kernel(W)
    assert ck.xb == pytest.approx(decay_cutoff(DEFAULT_TOL)) and ck.xa < ck.xb
    Xs = np.r_[np.linspace(ck.xa - 0.2, ck.xb - 1e-6, 25), ck.xb + 1e-6]
    x = np.c_[Xs * W, np.full(len(Xs), 0.1)]
    y = np.zeros((len(Xs), 2))
    fast = channel_green(x, y, W)
    ref = channel_green_reference(x, y, W)
    assert np.all(fast[-1] == 0.0) and np.abs(ref[-1]).max() < DEFAULT_TOL
    assert np.abs(fast - ref).max() < 1e-9


def test_unbounded_and_shapes():
    x = np.random.default_rng(8).normal(size=(3, 4, 2))
    y = np.zeros(2)
    g = channel_green(x, y, None)
    assert g.shape == (3, 4, 2, 2)
    assert np.array_equal(g, channel_green(x, y, math.inf))
    r = x
    rn = np.linalg.norm(r, axis=-1)
    rr = r[..., :, None] * r[..., None, :] / rn[..., None, None] ** 2
    expect = -np.log(rn)[..., None, None] * np.eye(2) + rr
    assert np.abs(g - expect).max() < 1e-13
    assert channel_green(np.zeros((5, 2)), np.array([[1.0, 0.1]]), 3.0).shape == (5, 2, 2)


@pytest.mark.parametrize("W", [0.0, -2.0, float("nan")])
def test_bad_width_is_refused(W):
    with pytest.raises(ValueError, match="W="):
        channel_green(np.zeros(2), np.array([1.0, 0.0]), W)


def test_points_outside_the_channel_are_refused():
    with pytest.raises(ValueError, match="outside the channel"):
        channel_green(np.array([0.0, 1.2]), np.zeros(2), 2.0)
    with pytest.raises(ValueError, match="last axis"):
        channel_green(np.zeros(3), np.zeros(3), 2.0)
    with pytest.raises(ValueError, match="tol="):
        channel_green(np.zeros(2), np.array([1.0, 0.0]), 2.0, tol=1e-30)
    with pytest.raises(ValueError, match="tol="):
        channel_green(np.zeros(2), np.array([1.0, 0.0]), 2.0, tol=float("nan"))


def test_numba_sums_match_numpy_reference():
    """Each compiled kernel against a pure-NumPy evaluation of the same sum or matrix."""
    rng = np.random.default_rng(9)
    W = 3.0
    t = np.c_[rng.uniform(-3, 3, 30), rng.uniform(-1.4, 1.4, 30)]
    s = np.c_[rng.uniform(-3, 3, 20), rng.uniform(-1.4, 1.4, 20)]
    w = rng.normal(size=(20, 2))
    G = channel_green_reference(t[:, None, :], s[None, :, :], W)
    G0 = free_space_green(t[:, None, :], s[None, :, :])
    ref = np.einsum("ijab,jb->ia", G, w)
    ref0 = np.einsum("ijab,jb->ia", G0, w)
    ck = channel_kernel(W)
    out = np.zeros((30, 2))
    o = np.argsort(s[:, 0])
    s, w = s[o], w[o]
    G, G0 = G[:, o], G0[:, o]
    ref = np.einsum("ijab,jb->ia", G, w)
    ref0 = np.einsum("ijab,jb->ia", G0, w)
    kernels.channel_sum(t, s, w, W, *ck.args, False, out)
    assert np.abs(out - ref).max() < 1e-8 * np.abs(ref).max()
    out = np.zeros((30, 2))
    kernels.channel_sum(t, s, w, W, *ck.args, True, out)
    assert np.abs(out - (ref - ref0)).max() < 1e-8 * np.abs(ref).max()
    out = np.zeros((30, 2))
    kernels.free_sum(t, s, w, out)
    assert np.abs(out - ref0).max() < 1e-12 * np.abs(ref0).max()
    M = np.zeros((60, 40))
    kernels.channel_matrix(t, s, W, *ck.args, False, M)
    assert np.abs(M.reshape(30, 2, 20, 2).transpose(0, 2, 1, 3) - G).max() < 1e-8
    for regular in (False, True):  # the per-target precontracted builder: the same numbers
        Mf = np.zeros((60, 40))
        kernels.channel_matrix_fast(t, s, W, *ck.args, regular, Mf)
        Mp = np.zeros((60, 40))
        kernels.channel_matrix(t, s, W, *ck.args, regular, Mp)
        assert np.abs(Mf - Mp).max() < 1e-13
    M0 = np.zeros((60, 40))
    kernels.free_matrix(t, s, M0)
    assert np.abs(M0.reshape(30, 2, 20, 2).transpose(0, 2, 1, 3) - G0).max() < 1e-12
    d = np.empty(30)
    kernels.min_distance(t, s, d)
    assert np.allclose(d, np.linalg.norm(t[:, None] - s[None], axis=-1).min(1))


def _particle_blocks(W):
    """A vesicle's 128 nodes (reduced area 0.65, R = 1) against a neighbour's and its own, at the
    centre line, near a wall and across the channel: the blocks an implicit step builds."""
    from pairflow.solver.curve import Curve

    a = Curve.ellipse_with_reduced_area(0.65, 128)
    lift = 0.5 * W - 1.0  # the nearest a wall a particle of half-height ~0.6 gets here
    yield a.nodes, a.translated((3.5, 0.1)).nodes, False
    yield a.nodes, a.nodes, True
    near = a.translated((0.0, lift)).nodes
    yield near, a.translated((3.0, -lift)).nodes, False
    yield near, near, True


@pytest.mark.parametrize("W", [6.0, 20.0, 100.0])
def test_low_rank_blocks_match_the_pairwise_path(W):
    """Blocks of particles small against W take the low-rank path (``lowrank_plan``), and agree
    with the pairwise table path to 3e-9 (``LOWRANK_TOL`` = 1e-9, measured ≤ 1.2e-9; the fast
    path is held to 1e-8 against the reference), and with the Fourier reference on a sample of
    entries to 1e-8."""
    ck = channel_kernel(W)
    rng = np.random.default_rng(5)
    for tx, sx, regular in _particle_blocks(W):
        plan = kernels.lowrank_plan(tx, sx, W, ck.xb, ck.table.hx, ck.table.hy, ck.table.order,
                                    kernels.LOWRANK_TOL)
        assert plan[0] > 0 and plan[4] < plan[5], plan  # the low-rank path is the one taken
        fast = np.zeros((2 * len(tx), 2 * len(sx)))
        kernels.channel_matrix_fast(tx, sx, W, *ck.args, regular, fast)
        pairs = np.zeros_like(fast)
        kernels.channel_matrix(tx, sx, W, *ck.args, regular, pairs)
        assert np.abs(fast - pairs).max() < 3e-9 * max(1.0, np.abs(pairs).max())
        if not regular:
            i = rng.integers(0, len(tx), 40)
            j = rng.integers(0, len(sx), 40)
            ref = channel_green_reference(tx[i], sx[j], W)
            got = fast.reshape(len(tx), 2, len(sx), 2)[i, :, j, :]
            assert np.abs(got - ref).max() < 1e-8 * max(1.0, np.abs(ref).max())


def test_low_rank_too_few_nodes_is_caught():
    """Must-fail twin of the test above: the same comparison, with fewer Chebyshev nodes than
    ``lowrank_plan`` asks for, is 1e4 times off."""
    W = 6.0
    ck = channel_kernel(W)
    tx, sx, regular = next(_particle_blocks(W))
    # writable copies of the curves' read-only nodes: the jitted kernel is called directly, and
    # read-only arrays would be a signature of its own (14-24 s of compile in this test)
    tx, sx = np.array(tx), np.array(sx)
    pairs = np.zeros((2 * len(tx), 2 * len(sx)))
    kernels.channel_matrix(tx, sx, W, *ck.args, regular, pairs)
    coarse = np.zeros_like(pairs)
    kernels._matrix_lowrank(tx, sx, W, *ck.args, regular, coarse, 4, 3, 4, 3)
    assert np.abs(coarse - pairs).max() > 2e-5


def test_blocks_that_fill_the_channel_and_the_switch_off():
    """At W = 2 a vesicle spans most of the channel and the rule asks for 20 × 11 nodes per side:
    whichever path the cost estimate picks, the block agrees with the pairwise one. With
    ``lowrank_tol=0`` the precontracted path runs everywhere, exactly."""
    for W, tol, bound in ((2.0, kernels.LOWRANK_TOL, 3e-9), (20.0, 0.0, 1e-13)):
        ck = channel_kernel(W)
        for tx, sx, regular in _particle_blocks(max(W, 2.5)):
            plan = kernels.lowrank_plan(tx, sx, W, ck.xb, ck.table.hx, ck.table.hy,
                                        ck.table.order, tol)
            assert (plan[0] == 0) == (tol == 0.0), plan
            fast = np.zeros((2 * len(tx), 2 * len(sx)))
            kernels.channel_matrix_fast(tx, sx, W, *ck.args, regular, fast, tol)
            pairs = np.zeros_like(fast)
            kernels.channel_matrix(tx, sx, W, *ck.args, regular, pairs)
            assert np.abs(fast - pairs).max() < bound * max(1.0, np.abs(pairs).max())


def test_each_kernel_compiles_one_signature_whatever_the_arrays_it_is_given():
    """Python calls of the kernels pass writable C-contiguous arrays and every default
    (``kernels._one_signature``): a step of a pair between walls (read-only Curve nodes, scratch
    arrays, omitted defaults) and calls with read-only and strided points compile one signature
    per kernel. The twin: the jitted original given a read-only array compiles a second."""
    from pairflow.solver.greens import kernels
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    sim = Simulation(Scene(W=6.0, N=32, dx0=5.0, tol=1e-3))
    assert sim.step()
    pts = np.random.default_rng(3).uniform(-1.0, 1.0, (20, 2))
    frozen = pts.copy()
    frozen.flags.writeable = False
    strided = np.repeat(pts, 2, axis=0)[::2]
    for t, s in [(pts, pts), (frozen, frozen), (strided, frozen), (pts, strided)]:
        out = np.empty(len(t))
        kernels.min_distance(t, s, out)
    for name in kernels._PUBLIC:
        assert len(getattr(kernels, name)._jit.signatures) <= 1, name
    assert len(kernels.min_distance._jit.signatures) == 1
    # the output is written in place: a strided or read-only one is refused, not copied away
    for out in (np.empty(2 * len(pts))[::2], frozen[:, 0].copy()):
        if out.flags.c_contiguous:
            out.flags.writeable = False
        with pytest.raises(ValueError, match="out must be a writable C-contiguous array"):
            kernels.min_distance(pts, pts, out)
    with pytest.raises(TypeError, match="unexpected keyword"):
        kernels.min_distance(pts, pts, np.empty(len(pts)), bogus=1)
    with pytest.raises(TypeError, match="multiple values"):
        kernels.min_distance(pts, pts, np.empty(len(pts)), out=np.empty(len(pts)))
    kernels.min_distance._jit(frozen, frozen, np.empty(len(frozen)))
    assert len(kernels.min_distance._jit.signatures) == 2


@pytest.mark.parametrize("transposed", [False, True], ids=["scatter", "transposed twin"])
def test_a_block_is_scattered_where_numpy_fancy_indexing_puts_it(transposed):
    """``scatter_block`` against its NumPy reference ``out[np.ix_(rows, cols)] = sub`` with
    interleaved rows; the twin swaps the two components of each source, which must show."""
    rng = np.random.default_rng(3)
    ti, si = np.array([4, 0, 2]), np.array([1, 5, 3, 0])
    sub = rng.standard_normal((2 * len(ti), 2 * len(si)))
    out = np.zeros((12, 12))
    kernels.scatter_block(sub, ti, si, out)
    cols = interleaved(si)
    if transposed:
        cols = cols.reshape(-1, 2)[:, ::-1].ravel()
    ref = np.zeros_like(out)
    ref[np.ix_(interleaved(ti), cols)] = sub
    assert np.array_equal(out, ref) != transposed


def test_scatter_block_refuses_indices_outside_the_matrix_and_a_wrong_block():
    """Numba checks no bounds: an index past ``out`` (or negative) would write outside it, so
    the kernel refuses it, and a block of another shape, by name; the in-range call beside
    them succeeds."""
    sub, out = np.ones((4, 4)), np.zeros((8, 8))
    kernels.scatter_block(sub, np.array([0, 3]), np.array([1, 2]), out)
    assert out.sum() == 16.0
    for ti, si in (([0, 4], [1, 2]), ([0, 1], [1, -1])):
        with pytest.raises(IndexError, match="outside out"):
            kernels.scatter_block(sub, np.array(ti), np.array(si), out)
    with pytest.raises(ValueError, match="sub must be"):
        kernels.scatter_block(np.ones((4, 6)), np.array([0, 1]), np.array([1, 2]), out)

