"""Calibration of the block planner's cost models against the kernels' measured times.

    python benchmarks/cost_models.py [--quick] [--out benchmarks/results/cost_models.json]

``GreensFunction.matrix`` chooses, for each dense block of the channel kernel, between the
table's precontracted path, its low-rank path (``kernels.lowrank_plan``) and the
Papkovich–Fadle modes (``greens.modes.cost_ns``), and splits blocks of nearly touching particles
(``modes.split_plan``), all by estimated times in ns. This times the three paths side by side, in
turn, on the blocks a step builds (vesicles of N = 32, 64, 128 nodes, whole or the mirror's upper
half, against themselves and a neighbour 3.5, 5 and 8 R away, at W = 2, 3, 6, 12, 20), fits
each model's constants (least squares in relative error, non-negative), and reports how much
slower the path each set of constants picks is than the fastest measured, for the constants in
the code and for the fitted ones. BLAS on one thread, as in a worker.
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
from kernels import alternated  # benchmarks/kernels.py
from scipy.optimize import nnls

from pairflow.solver.blas import one_blas_thread
from pairflow.solver.curve import Curve
from pairflow.solver.greens import channel_kernel, kernels, modes

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "precontracted": ("PRE_PAIR_NS", "PRE_ROW_NS"),
    "lowrank": ("LOWRANK_PAIR_NS", "LOWRANK_LOOP_NS", "LOWRANK_BLAS_NS"),
    "modes": ("PAIR_NS", "PAIR_MODE_NS", "POINT_MODE_NS"),
}


def current_constants() -> dict:
    out = {}
    for path, names in MODELS.items():
        src = modes if path == "modes" else kernels
        out[path] = {n: float(getattr(src, n)) for n in names}
    return out


def blocks(quick: bool):
    Ns = (32, 64) if quick else (32, 64, 128)
    Ws = (2.0, 6.0, 20.0) if quick else (2.0, 3.0, 6.0, 12.0, 20.0)
    for N in Ns:
        a = Curve.ellipse_with_reduced_area(0.65, N)
        for half in (False, True):
            tx = np.ascontiguousarray(a.nodes[a.nodes[:, 1] >= 0]) if half else a.nodes
            for dx in (0.0, 3.5, 5.0, 8.0):
                sx = a.nodes if dx == 0.0 else a.translated((dx, 0.1)).nodes
                for W in Ws:
                    yield dict(N=N, half=half, dx=dx, W=W), np.array(tx), np.array(sx)


def time_paths(tx, sx, W, rounds, self_block):
    """Times (s) of each path available for the block, timed in turn per round (the fastest of
    the rounds: the host's load only ever adds to a time), and the features each model is
    linear in. A self block is timed for its regular part, as the solver builds it."""
    ck = channel_kernel(W)
    t = ck.table
    args = ck.args
    M, N = len(tx), len(sx)
    out = np.empty((2 * M, 2 * N))
    counts = kernels.plan_counts(tx, sx, W, ck.xb, t.hx, t.hy, t.order, kernels.LOWRANK_TOL)
    n1t, n2t, n1s, n2s, pre_rows, lr_loops, lr_blas = counts
    fns = {"precontracted": lambda: kernels.channel_matrix_fast(tx, sx, W, *args, self_block, out,
                                                                0.0)}
    feats = {"precontracted": [M * N, pre_rows]}
    if n1t > 0:
        lr = kernels._matrix_lowrank
        fns["lowrank"] = lambda: lr(tx, sx, W, *args, self_block, out, int(n1t), int(n2t),
                                    int(n1s), int(n2s))
        feats["lowrank"] = [M * N, lr_loops, lr_blas]
    sep = abs(modes.separation(tx, sx)) / W
    n = modes.mode_count(sep, kernels.LOWRANK_TOL) if sep > 0 and not self_block else 0
    if n:
        m = modes.mode_table()
        fns["modes"] = lambda: modes.modes_matrix(tx, sx, W, n, *m.args, self_block, out)
        feats["modes"] = [M * N, M * N * n, (M + N) * n]
    times, _ = alternated(fns, "precontracted", rounds, stat=np.min)
    return times, feats, int(n)


def fit(rows, path):
    A = np.array([r["features"][path] for r in rows if path in r["times"]], float)
    y = np.array([r["times"][path] for r in rows if path in r["times"]]) * 1e9
    coef, _ = nnls(A / y[:, None], np.ones(len(y)))
    rel = A @ coef / y - 1.0
    return dict(zip(MODELS[path], map(float, coef), strict=True)), float(np.abs(rel).max()), float(
        np.sqrt(np.mean(rel ** 2)))


def picks(rows, consts):
    """Per block: the measured time of the path the constants pick over the fastest's."""
    out = []
    for r in rows:
        est = {p: float(np.dot(r["features"][p], list(consts[p].values()))) for p in r["times"]}
        choice = min(est, key=est.get)
        out.append(r["times"][choice] / min(r["times"].values()))
    return np.array(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "cost_models.json"))
    args = ap.parse_args(argv)
    t_start = time.perf_counter()
    rounds = 3 if args.quick else 9
    rows = []
    with one_blas_thread():
        for spec, tx, sx in blocks(args.quick):
            times, feats, n = time_paths(tx, sx, spec["W"], rounds, spec["dx"] == 0.0)
            rows.append(dict(spec, targets=len(tx), sources=len(sx), modes=n, times=times,
                             features=feats))
            print(f"  {len(tx):3d} x {len(sx):3d}, W = {spec['W']:4.0f}, dx = {spec['dx']}: "
                  + ", ".join(f"{k} {1e6 * v:.0f} us" for k, v in times.items()))
    now = current_constants()
    fitted, quality = {}, {}
    for path in MODELS:
        c, worst, rms = fit(rows, path)
        fitted[path] = c
        quality[path] = {"max_rel_error": worst, "rms_rel_error": rms}
    slow_now, slow_fit = picks(rows, now), picks(rows, fitted)
    print("\nconstants (ns)   in the code -> fitted (max / rms relative error of the fit)")
    for path in MODELS:
        for name in MODELS[path]:
            print(f"  {name:16s} {now[path][name]:9.4g} -> {fitted[path][name]:9.4g}")
        q = quality[path]
        print(f"  {path}: fit within {q['max_rel_error']:.0%} (rms {q['rms_rel_error']:.0%})")
    for label, s in (("in the code", slow_now), ("fitted", slow_fit)):
        print(f"path picked by the constants {label}: slower than the fastest by "
              f"{np.median(s) - 1:.1%} (median), {s.max() - 1:.1%} (worst), "
              f">10 % in {(s > 1.1).sum()} of {len(s)} blocks")
    result = {
        "blocks": rows, "constants_in_code": now, "fitted": fitted, "fit_quality": quality,
        "pick_slowdown_in_code": {"median": float(np.median(slow_now)),
                                  "worst": float(slow_now.max()),
                                  "over_10pct": int((slow_now > 1.1).sum())},
        "pick_slowdown_fitted": {"median": float(np.median(slow_fit)),
                                 "worst": float(slow_fit.max()),
                                 "over_10pct": int((slow_fit > 1.1).sum())},
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                    "blas_threads": 1},
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "wall_time_s": time.perf_counter() - t_start, "quick": args.quick}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(f"wrote {args.out} ({result['wall_time_s']:.0f} s)")


if __name__ == "__main__":
    main()
