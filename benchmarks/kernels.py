"""Green's function kernels benchmark: channel vs free-space Stokeslet throughput, and error against
cost for each quadrature (self, near-singular, the remainder table).

    python benchmarks/kernels.py [--quick] [--out benchmarks/results/kernels.json]

Every figure is measured in this run, side by side (medians of repeats), and written to the JSON
file with the machine's thread settings. Numba kernels are single-threaded.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

from pairflow.solver import potentials as P
from pairflow.solver.blas import one_blas_thread
from pairflow.solver.curve import Curve, fourier_eval, fourier_resample
from pairflow.solver.greens import channel_green_reference, channel_kernel, kernels
from pairflow.solver.greens.table import compute_table

ROOT = Path(__file__).resolve().parents[1]


def median_time(fn, repeats=5):
    fn()  # compile / warm caches
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def alternated(fns, base, rounds, stat=np.median):
    """Each function timed once per round, in turn, each right after an untimed call of its own
    (so each is timed with warm caches, as ``median_time`` times it): ``stat`` (the median) of
    each one's times, and the median over rounds of its time over ``base``'s in the same
    round."""
    ts = {k: [] for k in fns}
    for _ in range(rounds):
        for k, fn in fns.items():
            fn()
            t0 = time.perf_counter()
            fn()
            ts[k].append(time.perf_counter() - t0)
    b = np.array(ts[base])
    return ({k: float(stat(v)) for k, v in ts.items()},
            {k: float(np.median(np.array(v) / b)) for k, v in ts.items()})


def random_pairs(rng, W, M, margin=1e-3):
    lo, hi = -W / 2 + margin * W, W / 2 - margin * W
    x = np.c_[rng.uniform(-2 * W, 2 * W, M), rng.uniform(lo, hi, M)]
    y = np.c_[rng.uniform(-W / 2, W / 2, M), rng.uniform(lo, hi, M)]
    return x, y


def throughput(M, repeats):
    """Pairs per second of G0 and of the channel G on the same pairs (all within the cut-off)."""
    rng = np.random.default_rng(0)
    W = 6.0
    x, y = random_pairs(rng, W, M)
    out = np.empty((M, 2, 2))
    ck = channel_kernel(W)
    t_free = median_time(lambda: kernels.free_pairs(x, y, out), repeats)
    t_chan = median_time(lambda: kernels.channel_pairs(x, y, W, *ck.args, False, out), repeats)
    t_reg = median_time(lambda: kernels.channel_pairs(x, y, W, *ck.args, True, out), repeats)
    return {
        "pairs": M,
        "free_space_per_s": M / t_free,
        "channel_per_s": M / t_chan,
        "free_space_ns_per_pair": 1e9 * t_free / M,
        "channel_ns_per_pair": 1e9 * t_chan / M,
        "wall_correction_ns_per_pair": 1e9 * t_reg / M,
        "ratio_channel_over_free": t_chan / t_free,
        "ratio_wall_correction_over_free": t_reg / t_free,
    }


def sum_throughput(quick):
    """Velocity sums Σ_j G(x_i, y_j) w_j (the operation every evaluation does), per pair, for the
    free-space Stokeslet, the channel kernel pair by pair, and the channel kernel with its smooth
    part through the grid; targets on a streamline grid, sources on two vesicles (N = 64)."""
    rows = []
    rng = np.random.default_rng(3)
    for W in (2.0, 6.0, 20.0):
        curves = [vesicle(64).translated((4.0 * i, 0.0)) for i in range(2)]
        src = np.concatenate([c.nodes for c in curves])
        w = rng.normal(size=src.shape)
        n1, n2 = (80, 30) if quick else (160, 60)
        g1, g2 = np.meshgrid(np.linspace(-1.5 * W, 4 + 1.5 * W, n1), np.linspace(-W / 2, W / 2, n2))
        tg = np.ascontiguousarray(np.c_[g1.ravel(), g2.ravel()])
        kern = P.GreensFunction(W)
        times = {}
        for name, fn in (
            ("free_space", lambda: kernels.free_sum(tg, src, w, np.zeros_like(tg))),
            ("channel_pairs", lambda: kern.sum(tg, src, w, np.zeros_like(tg), method="pairs")),
            ("channel_grid", lambda: kern.sum(tg, src, w, np.zeros_like(tg), method="grid")),
        ):
            times[name] = median_time(fn, 3)
        pairs = len(tg) * len(src)
        row = {"W": W, "targets": len(tg), "sources": len(src),
               **{f"{k}_ns_per_pair": 1e9 * v / pairs for k, v in times.items()},
               "ratio_pairs_over_free": times["channel_pairs"] / times["free_space"],
               "ratio_grid_over_free": times["channel_grid"] / times["free_space"]}
        rows.append(row)
        print(f"  W = {W:4.0f}: free {row['free_space_ns_per_pair']:.1f} ns/pair; channel pairwise "
              f"{row['channel_pairs_ns_per_pair']:.0f} ({row['ratio_pairs_over_free']:.0f}x), "
              f"grid {row['channel_grid_ns_per_pair']:.1f} ({row['ratio_grid_over_free']:.1f}x)")
    return rows


def block_throughput(quick):
    """Dense blocks K(x_i, y_j) (what implicit solves need), per pair: free space vs the channel
    pair by pair vs the precontracted table path (``lowrank_tol=0``) vs the table paths' default
    (``channel_matrix_fast``: the low-rank path where ``lowrank_plan`` finds it cheaper) vs the
    solver's default (``GreensFunction.matrix``: the Papkovich–Fadle modes where the two sets are
    apart along the channel and that is cheaper, else the table paths). Two block shapes: a
    vesicle's 128 nodes against a neighbour's 128 (issue 13's measure), and the 33 × 64 blocks of
    a mirror-reduced N = 64 step (the upper half's targets against a whole neighbour). Two
    distances: centres 3.5 R apart (the tips 0.1 R apart across the channel, their x1 ranges
    overlapping by 0.01 R: near contact, no mode series) and 5 R apart (1.5 R between the tips,
    near the W = 2 pair's stationary distance). Errors are against the pairwise path, max over the
    block. BLAS on one thread: the products would otherwise use both cores."""
    rows = []
    with one_blas_thread():
        for dx in (3.5, 5.0):
            for N, half in ((128, False), (64, True)):
                for W in (2.0, 6.0, 20.0):
                    rows.append(_block_row(W, N, half, dx))
    return rows


def _block_row(W, N, half, dx):
    a = vesicle(N)
    b = a.translated((dx, 0.1))
    tx = np.ascontiguousarray(a.nodes[a.nodes[:, 1] >= 0]) if half else a.nodes
    sx = b.nodes
    ck = channel_kernel(W)
    t = ck.table
    plan = kernels.lowrank_plan(tx, sx, W, ck.xb, t.hx, t.hy, t.order, kernels.LOWRANK_TOL)
    green = P.GreensFunction(W)
    n_modes = green.modes_for(tx, sx)
    plan_split = green._split(tx, sx, ck)
    split = plan_split.blocks if plan_split is not None else None
    out = np.zeros((2 * len(tx), 2 * len(sx)))
    pairs = np.zeros_like(out)
    kernels.channel_matrix(tx, sx, W, *ck.args, False, pairs)
    t_pair = median_time(lambda: kernels.channel_matrix(tx, sx, W, *ck.args, False, out), 3)
    kernels.channel_matrix_fast(tx, sx, W, *ck.args, False, out, 0.0)
    err_pre = float(np.abs(out - pairs).max())
    kernels.channel_matrix_fast(tx, sx, W, *ck.args, False, out)
    err_table = float(np.abs(out - pairs).max())
    err_fast = float(np.abs(green.matrix(tx, sx) - pairs).max())
    # the other paths timed in turn with the free-space block, round by round: the ratios are
    # medians of each round's ratio, which the load of a shared host moves far less than it
    # moves the absolute times (the free-space block ran at 16-50 ns per pair in one run)
    times, ratios = alternated({
        "free": lambda: kernels.free_matrix(tx, sx, out),
        "pre": lambda: kernels.channel_matrix_fast(tx, sx, W, *ck.args, False, out, 0.0),
        "table": lambda: kernels.channel_matrix_fast(tx, sx, W, *ck.args, False, out),
        "fast": lambda: green.matrix(tx, sx)}, "free", 9)
    t_free, t_pre, t_table, t_fast = (times[k] for k in ("free", "pre", "table", "fast"))
    n = len(tx) * len(sx)
    lowrank = bool(plan[0] > 0 and plan[4] < plan[5])
    table_path = "low rank" if lowrank else "precontracted"
    row = {"W": W, "centre_distance": dx, "targets": len(tx), "sources": len(sx),
           "free_ns_per_pair": 1e9 * t_free / n,
           "channel_pairs_ns_per_pair": 1e9 * t_pair / n,
           "precontracted_ns_per_pair": 1e9 * t_pre / n,
           "table_default_ns_per_pair": 1e9 * t_table / n,
           "channel_fast_ns_per_pair": 1e9 * t_fast / n,
           "path": ("modes" if n_modes else
                    "split: modes, modes, table" if split else table_path),
           "modes": n_modes or ([n for _, _, n in split] if split else 0),
           "split_blocks": [[len(t), len(s), n] for t, s, n in split] if split else None,
           "table_path": table_path,
           "chebyshev_nodes": [int(v) for v in plan[:4]],
           "ratio_fast_over_free": ratios["fast"],
           "ratio_table_default_over_free": ratios["table"],
           "ratio_precontracted_over_free": ratios["pre"],
           "speedup_fast_over_table_default": ratios["table"] / ratios["fast"],
           "max_error_fast_vs_pairs": err_fast,
           "max_error_table_default_vs_pairs": err_table,
           "max_error_precontracted_vs_pairs": err_pre}
    used = f" {row['modes']}" if row["modes"] else ""
    print(f"  {len(tx):3d} x {len(sx):3d}, W = {W:4.0f}, centres {dx} apart: free "
          f"{1e9 * t_free / n:.1f} ns/pair; pairwise {1e9 * t_pair / n:.0f}, precontracted "
          f"{1e9 * t_pre / n:.0f}, table default {1e9 * t_table / n:.0f} "
          f"({ratios['table']:.1f}x free, {table_path}), default {1e9 * t_fast / n:.0f} "
          f"({ratios['fast']:.1f}x free, {row['path']}"
          f"{used}, error {err_fast:.1e})")
    return row


def steps_with_modes(quick):
    """What the mode blocks give a step: a vesicle pair (N = 64, Ca = 10, the Scene's defaults)
    at W = 2, 6 and 20 from ΔX = 4 and 5, stepped with and without them (``use_modes``), the two
    runs alternating step by step from the same state; and how far apart the two runs' ΔX end
    (the blocks differ by ≤ 1e-9)."""
    import dataclasses

    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation

    rows = []
    steps = 4 if quick else 12
    with one_blas_thread():
        for W in (2.0, 6.0, 20.0):
            for dx in (4.0, 5.0):
                sims = {}
                for use in (True, False):
                    sim = Simulation(Scene(W=W, N=64, dx0=dx, Ca=10.0))
                    sim.greens = dataclasses.replace(sim.greens, use_modes=use)
                    sim.step()  # compile, warm
                    sims[use] = sim
                ts = {True: [], False: []}
                for _ in range(steps):
                    for use, sim in sims.items():
                        t0 = time.perf_counter()
                        sim.step()
                        ts[use].append(time.perf_counter() - t0)
                st = {use: sim.state for use, sim in sims.items()}
                gaps = [s.curves[1].centroid[0] - s.curves[0].centroid[0] for s in st.values()]
                ddx = abs(float(gaps[0] - gaps[1]))
                on, off = (float(np.median(ts[u])) for u in (True, False))
                ratio = float(np.median(np.array(ts[False]) / np.array(ts[True])))
                rows.append({"W": W, "dx0": dx, "steps": steps, "step_ms_modes": 1e3 * on,
                             "step_ms_table_only": 1e3 * off, "speedup": ratio,
                             "delta_x_difference": ddx, "t": float(st[True].t)})
                print(f"  W = {W:4.0f}, ΔX0 = {dx}: a step {1e3 * off:.1f} ms -> "
                      f"{1e3 * on:.1f} ms with the mode blocks ({ratio:.2f}x); the runs' ΔX "
                      f"differ by {ddx:.1e} after {steps + 1} steps")
    return rows


def table_tradeoff(quick):
    """Error of the fast path against the reference, and its cost, for table spacings/orders."""
    rng = np.random.default_rng(1)
    cases = []
    sets = []
    for W in (1.5, 6.0, 200.0):
        x, y = random_pairs(rng, W, 150 if quick else 400)
        q = len(x) // 4  # a quarter of the pairs near the same wall, a quarter close together
        x[:q, 1] = W / 2 - 1e-3 * W * rng.uniform(1, 5, q)
        y[:q, 1] = W / 2 - 1e-3 * W * rng.uniform(1, 5, q)
        y[q:2 * q] = x[q:2 * q] + rng.normal(0, 0.02 * W, (q, 2))
        y[q:2 * q, 1] = np.clip(y[q:2 * q, 1], -0.499 * W, 0.499 * W)
        sets.append((W, x, y, channel_green_reference(x, y, W)))
    variants = [(1 / 32, 8), (1 / 48, 6)] if quick else [(1 / 32, 8), (1 / 32, 6), (1 / 48, 6),
                                                          (1 / 24, 8), (1 / 64, 4)]
    xb, yb = random_pairs(np.random.default_rng(2), 6.0, 100_000)
    ob = np.empty((len(xb), 2, 2))
    for h, p in variants:
        t0 = time.perf_counter()
        tab = compute_table(hx=h, hy=h, order=p)
        build = time.perf_counter() - t0
        args = (tab.xa, tab.xb, tab.values, tab.x0, tab.y0, tab.hx, tab.hy, tab.order)
        worst = 0.0
        for W, x, y, ref in sets:
            out = np.empty_like(ref)
            kernels.channel_pairs(x, y, W, *args, False, out)
            err = np.abs(out - ref).max(axis=(1, 2)) / np.maximum(1, np.abs(ref).max(axis=(1, 2)))
            worst = max(worst, float(err.max()))
        t = median_time(lambda: kernels.channel_pairs(xb, yb, 6.0, *args, False, ob), 3)
        cases.append({"spacing": f"1/{round(1 / h)}", "order": p, "max_rel_error": worst,
                      "ns_per_pair": 1e9 * t / len(xb), "table_MB": tab.values.nbytes / 1e6,
                      "build_s": build})
        print(f"  table h=1/{round(1 / h):<3d} order {p}: max error {worst:.2e}, "
              f"{1e9 * t / len(xb):6.0f} ns/pair, {tab.values.nbytes / 1e6:5.1f} MB, "
              f"built in {build:.1f} s")
    return cases


def density(c):
    th = 2 * np.pi * np.arange(c.N) / c.N
    return np.c_[np.cos(th) + 0.3 * np.sin(2 * th) + 0.4, np.sin(3 * th) - 0.2]


def vesicle(N):
    return Curve.ellipse_with_reduced_area(0.65, N)


def self_quadrature(quick, W=6.0):
    """Kress product rule against the trapezoid rule without the singular node (the paper's
    baseline), on the paper's vesicle ellipse: error at the nodes vs N, and time per apply."""
    Nref = 512
    cref = vesicle(Nref)
    uref = P.single_layer_apply([cref], [density(cref)], W)[0]
    rows = []
    for N in (16, 32, 64, 128) if quick else (16, 32, 64, 96, 128, 192, 256):
        c = vesicle(N)
        f = density(c)
        # the reference's interpolant at this N's nodes (not fourier_resample, which would
        # truncate modes instead of evaluating)
        cmp_ref = fourier_eval(uref, 2 * np.pi * np.arange(N) / N)
        scale = np.abs(uref).max()
        u = P.single_layer_apply([c], [f], W)[0]
        t_kress = median_time(lambda: P.single_layer_apply([c], [f], W), 3)
        t_matrix = median_time(lambda: P.self_matrix(c, W), 3)

        def trap():
            v = np.zeros((N, 2))
            P.GreensFunction(W).sum(c.nodes, c.nodes, f * c.ds[:, None], v)
            return v / (4 * np.pi)
        e_trap = float(np.abs(trap() - cmp_ref).max() / scale)
        t_trap = median_time(trap, 3)
        rows.append({"N": N, "kress_rel_error": float(np.abs(u - cmp_ref).max() / scale),
                     "kress_apply_s": t_kress, "kress_matrix_s": t_matrix,
                     "trapezoid_rel_error": e_trap, "trapezoid_apply_s": t_trap})
        print(f"  N={N:4d}: Kress error {rows[-1]['kress_rel_error']:.1e} "
              f"({1e3 * t_kress:.2f} ms apply, {1e3 * t_matrix:.2f} ms matrix); "
              f"trapezoid error {e_trap:.1e} ({1e3 * t_trap:.2f} ms)")
    return rows


def near_singular(quick, W=6.0):
    """Error and cost at targets a fraction of ds from the membrane, with and without the
    near correction, against a 1024× upsampled evaluation."""
    N = 64
    c = vesicle(N)
    f = density(c)
    th = 2 * np.pi * (np.arange(N) + 0.5) / N
    p = fourier_eval(c.nodes, th)
    d1 = fourier_eval(c.d1, th)
    n = np.c_[d1[:, 1], -d1[:, 0]] / np.linalg.norm(d1, axis=1)[:, None]
    h = c.ds.max()
    fine = c.resample(1024 * N)
    ff = fourier_resample(f, fine.N)
    mid = c.resample(4 * N)  # the wall correction is smooth: 4× is converged
    mid_w = fourier_resample(f, mid.N) * mid.ds[:, None]
    rows = []
    for frac in (0.05, 0.1, 0.3, 1.0, 3.0):
        tg = np.ascontiguousarray(np.r_[p + frac * h * n, p - frac * h * n])
        ref = np.zeros_like(tg)
        kernels.free_sum(tg, fine.nodes, ff * fine.ds[:, None], ref)
        P.GreensFunction(W).sum(tg, mid.nodes, mid_w, ref, regular_only=True)
        ref /= 4 * np.pi
        u = P.induced_velocity(tg, [c], [f], W)
        t_near = median_time(lambda: P.induced_velocity(tg, [c], [f], W), 3)
        plain = np.zeros_like(tg)
        P.GreensFunction(W).sum(tg, c.nodes, f * c.ds[:, None], plain)
        plain /= 4 * np.pi
        t_plain = median_time(lambda: P.GreensFunction(W).sum(tg, c.nodes, f * c.ds[:, None],
                                                      np.zeros_like(tg)), 3)
        scale = np.abs(ref).max()
        rows.append({"distance_over_ds": frac, "targets": len(tg),
                     "corrected_rel_error": float(np.abs(u - ref).max() / scale),
                     "uncorrected_rel_error": float(np.abs(plain - ref).max() / scale),
                     "corrected_s": t_near, "uncorrected_s": t_plain})
        print(f"  d = {frac:4.2f} ds: corrected {rows[-1]['corrected_rel_error']:.1e} "
              f"({1e3 * t_near:.1f} ms), trapezoid only {rows[-1]['uncorrected_rel_error']:.1e} "
              f"({1e3 * t_plain:.1f} ms), {len(tg)} targets")
    return rows


def train_scaling(quick, W=2.5, N=64):
    """Velocity on every node of a train of n vesicles (spacing 4 R): with the channel kernel's
    decay cut-off (~11 W here, so ~7 neighbours a side) the cost becomes linear in n; free space
    (no cut-off possible) is quadratic."""
    rows = []
    for n in (2, 4, 8, 16, 32) if quick else (2, 4, 8, 16, 32, 64):
        curves = [vesicle(N).translated((4.0 * i, 0.0)) for i in range(n)]
        dens = [density(c) for c in curves]
        t_ch = median_time(lambda: P.single_layer_apply(curves, dens, W), 1 if quick else 3)
        t_fr = median_time(lambda: P.single_layer_apply(curves, dens, None), 1 if quick else 3)
        rows.append({"particles": n, "channel_s": t_ch, "free_space_s": t_fr})
        print(f"  n = {n:2d}: channel {t_ch:.3f} s, free space {t_fr:.3f} s")
    n = np.log([r["particles"] for r in rows])
    def fit(key):
        return float(np.polyfit(n, np.log([r[key] for r in rows]), 1)[0])
    tail = rows[len(rows) // 2:]
    nt = np.log([r["particles"] for r in tail])
    slope_tail = float(np.polyfit(nt, np.log([r["channel_s"] for r in tail]), 1)[0])
    print(f"  exponent: channel {fit('channel_s'):.2f} (large n: {slope_tail:.2f}), "
          f"free space {fit('free_space_s'):.2f}")
    return {"rows": rows, "exponent_channel": fit("channel_s"),
            "exponent_channel_large_n": slope_tail, "exponent_free_space": fit("free_space_s")}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes and variants (~1 min)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "kernels.json"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    print("throughput (W = 6, pairs within the cut-off):")
    tp = throughput(200_000 if args.quick else 1_000_000, 3 if args.quick else 7)
    print(f"  free-space Stokeslet {tp['free_space_ns_per_pair']:.1f} ns/pair, channel "
          f"{tp['channel_ns_per_pair']:.1f} ns/pair -> ratio {tp['ratio_channel_over_free']:.1f}; "
          f"wall correction alone {tp['ratio_wall_correction_over_free']:.1f}x a Stokeslet")
    print("velocity sums on a streamline grid (two vesicles, N = 64):")
    ss = sum_throughput(args.quick)
    print("dense blocks (targets x sources):")
    bt = block_throughput(args.quick)
    print("steps of a pair with and without the mode blocks:")
    sm = steps_with_modes(args.quick)
    print("remainder table: error against the Fourier reference vs cost:")
    tt = table_tradeoff(args.quick)
    print("self quadrature (vesicle ellipse, W = 6, smooth density):")
    sq = self_quadrature(args.quick)
    print("near-singular targets (N = 64):")
    ns = near_singular(args.quick)
    print("trains of vesicles (N = 64 each, W = 2.5, spacing 4):")
    tr = train_scaling(args.quick)
    result = {
        "throughput": tp,
        "sum_throughput": ss,
        "block_throughput": bt,
        # issue 13's measure: channel dense block (the solver's default path) over free space,
        # per pair, 128 x 128 at near contact (centres 3.5 apart); the same for the 33 x 64
        # blocks of a mirror-reduced N = 64 step; and both with the centres 5 apart
        "dense_block_ratio_vs_free": {f"{r['W']:g}": r["ratio_fast_over_free"] for r in bt
                                      if r["targets"] == 128 and r["centre_distance"] == 3.5},
        "dense_block_ratio_vs_free_step_blocks": {
            f"{r['W']:g}": r["ratio_fast_over_free"] for r in bt
            if r["targets"] != 128 and r["centre_distance"] == 3.5},
        "dense_block_ratio_vs_free_apart": {
            f"{r['W']:g}": r["ratio_fast_over_free"] for r in bt
            if r["targets"] == 128 and r["centre_distance"] == 5.0},
        "dense_block_ratio_vs_free_step_blocks_apart": {
            f"{r['W']:g}": r["ratio_fast_over_free"] for r in bt
            if r["targets"] != 128 and r["centre_distance"] == 5.0},
        "steps_with_modes": sm,
        "train_scaling": tr,
        "table_tradeoff": tt,
        "self_quadrature": sq,
        "near_singular": ns,
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
                    "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE"),
                    "numba_threads": "kernels are serial"},
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "wall_time_s": time.perf_counter() - t0,
        "quick": args.quick,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"peak memory {result['peak_rss_MB']:.0f} MB; wrote {out}")


if __name__ == "__main__":
    main()
