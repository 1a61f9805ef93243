"""The Ca = 10 vesicle diagram computed directly (issue 14): held Newton scans at the end widths
seed every branch, pseudo-arclength continuation follows each across the 24 widths of
``phase_diagram.py`` and through its folds; side by side with the held-relaxation scan of the
same widths (``pairflow sweep``) in the same run.

    python benchmarks/steady.py [--skip-relaxation] [--workers 2]

Parts, all timed:
- ``diagram``: the two end widths in two processes (W = 2 seeds followed up in W, W = 20 seeds
  followed down), every point at the 24 widths with its pair rate dΔU/dΔX (held solves), the
  fold refined; ``wall_time_s`` is this part's wall time;
- ``relaxation``: the held-relaxation diagram of the same widths on the same 2 cores
  (``phase_diagram.run_part``), ``relaxation_wall_time_s``, and the two compared point by point;
- ``convergence``: the points at W = 3, 13 and 20 again at N = 96 (the error bar of ΔX*);
- ``spectra``: the resolved shape eigenvalues at those points.

Writes ``benchmarks/results/steady.json``.
"""
from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

from pairflow.solver import continuation as C  # noqa: E402
from pairflow.solver import stationary as SD  # noqa: E402
from pairflow.solver import steady  # noqa: E402
from pairflow.solver.curve import Curve, fourier_resample  # noqa: E402

KIND, CA, N = "vesicle", 10.0, 64
WIDTHS = [2, 2.5, 3, 3.5, 4, 5, 6, 7, 8, 9, 10, 11, 11.5, 12, 12.5, 13, 13.5, 14, 15, 16, 17,
          18, 19, 20]
ENDS = {"low": dict(W=2.0, dx_min=3.5, dx_max=12.0, dx_start=6.0, directions=(+1.0,)),
        "high": dict(W=20.0, dx_min=2.4, dx_max=50.0, dx_start=10.0, directions=(-1.0,)),
        "mid": dict(W=6.0, dx_min=3.0, dx_max=20.0, dx_start=8.0, directions=(-1.0, +1.0))}
"""Seed widths: the two ends, each followed inwards, and W = 6, followed both ways (the
stable branch seeded at W = 2 turns down to contact near W = 3.6, and the one through W = 6
reaches W = 2 separately: docs/steady.md, "The diagram")."""
CHECK_W = (3.0, 13.0, 20.0)


def _end(name: str) -> dict:
    """One end width: its seeds, their branches, the points at ``WIDTHS`` with pair rates, and
    every fold refined (run in its own process)."""
    spec = ENDS[name]
    t0 = time.perf_counter()
    seeds, scan = SD.seed_width(KIND, spec["W"], CA, N, spec["dx_min"], spec["dx_max"],
                                dx_start=spec["dx_start"])
    t_seed = time.perf_counter() - t0
    branches = []
    for d in spec["directions"]:
        found, _ = SD.follow_seeds(seeds, [d] * len(seeds), WIDTHS, min(WIDTHS), max(WIDTHS))
        branches += found
    points, folds = [], []
    for b, br in enumerate(branches):
        print(f"{name}{b}: {len(br.points)} points, W {br.points[0].W:.3f} → "
              f"{br.points[-1].W:.3f}, ΔX {br.points[0].delta_x:.3f} → "
              f"{br.points[-1].delta_x:.3f}, folds {br.folds}, {br.stopped}", flush=True)
        for w, qs in sorted(br.at_widths.items()):
            for q in qs:
                try:
                    rate = SD.pair_rate(q)
                except RuntimeError as e:  # recorded, not fatal: the point stays, unlabelled
                    print(f"  pair rate at W = {w:g}, ΔX = {q.delta_x:.4f}: {e}", flush=True)
                    rate = math.nan
                points.append({"W": float(w), "delta_x": q.delta_x, "pair_rate": rate,
                               "stable": stability(rate),
                               "residual": q.state.residual,
                               "resolution": (10 * steady.RESIDUAL_TOL * q.problem.V / abs(rate)
                                              if math.isfinite(rate) and rate != 0 else None),
                               "branch": f"{name}{b}", "state": _pack(q)})
        for k in br.folds:
            f = C.refine_fold(br, k)
            if f is None:
                print(f"  {name}{b}: the turn at W = {br.points[k].W:.4f} was a wiggle of the "
                      "coarse steps (no turning point in the fine pass)", flush=True)
                continue
            folds.append({"W": f.W, "W_error": f.W_error, "delta_x": f.delta_x,
                          "branch": f"{name}{b}", "points_fitted": len(f.points)})
    return {"name": name, "wall_s": time.perf_counter() - t0, "seed_s": t_seed,
            "scan": scan, "seeds": [s.point.delta_x for s in seeds],
            "branches": [{"id": f"{name}{b}", "path": [[p.W, p.delta_x] for p in br.points],
                          "folds": br.folds, "stopped": br.stopped}
                         for b, br in enumerate(branches)],
            "points": points, "folds": folds,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def stability(rate: float) -> bool | None:
    """Stable where dΔU/dΔX < 0; None where the rate is not resolved (not finite, or exactly 0:
    the held solve's ΔU at ΔX + h below the tolerance, as at W = 20, ΔX = 45.3)."""
    return bool(rate < 0) if math.isfinite(rate) and rate != 0.0 else None


def _pack(q: C.BranchPoint) -> dict:
    st = q.state
    return {"curves": [c.nodes.tolist() for c in st.curves],
            "sigmas": [s.tolist() for s in st.sigmas], "area": list(q.problem.area0),
            "perimeter": list(q.problem.perimeter0)}


def _held_problem(p: dict, n_nodes: int) -> steady.SteadyProblem:
    s = p["state"]
    curves = [Curve(fourier_resample(np.array(c), n_nodes, axis=0)) for c in s["curves"]]
    sig = [fourier_resample(np.array(x), n_nodes, axis=0) for x in s["sigmas"]]
    return steady.SteadyProblem(KIND, curves, p["W"], CA, held=True, sigmas=sig,
                                area=s["area"], perimeter=s["perimeter"])


def _convergence(p: dict) -> dict:
    """The point again at 1.5 N: ΔX* by the held secant from the resampled N = 64 state."""
    t0 = time.perf_counter()
    st, _, _ = steady.stationary_point(_held_problem(p, 3 * N // 2))
    return {"W": p["W"], "N64": p["delta_x"], "N96": st.delta_x,
            "difference": st.delta_x - p["delta_x"], "converged": st.converged,
            "wall_s": time.perf_counter() - t0}


def _spectrum(p: dict) -> dict:
    t0 = time.perf_counter()
    pr = _held_problem(p, N)
    st = pr.solve()
    lam, weight = steady.shape_spectrum(pr, st)
    resolved = lam[weight <= 0.5]
    return {"W": p["W"], "delta_x": p["delta_x"],
            "eigenvalues": [[float(z.real), float(z.imag)] for z in resolved[:6]],
            "unresolved": int((weight > 0.5).sum()), "wall_s": time.perf_counter() - t0}


FOLD_LINE_CA = (3.0, 5.0, 10.0, 20.0, 50.0, 100.0)
"""Capillary numbers of the fold line W_c(Ca) (``--fold-line``)."""


def _fold_at(Ca: float) -> dict:
    """The fold of capillary number ``Ca``: a pair relaxed for 15 τc at W = 15 (18 below
    Ca = 10, where the fold is wider) from ΔX = 4, the stationary pair its secant reaches, the
    branch through it followed down in W and its turning point refined (as at Ca = 10)."""
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation
    t0 = time.perf_counter()
    W = 15.0 if Ca >= 10 else 18.0
    try:
        sim = Simulation(Scene(kind=KIND, W=W, Ca=Ca, dx0=4.0, N=N, scheme="bdf2", tol=1e-5,
                               dt_max=1.0))
        if not sim.advance(15.0):
            raise RuntimeError(f"the relaxation stopped: {sim.stopped}")
        st, free, _ = steady.stationary_point(SD.held_problem(sim))
        br = C.follow_branch(C.start_point(free, st), -1.0, 2.0, W + 0.5, max_points=80)
        folds = [f for f in (C.refine_fold(br, k) for k in br.folds) if f is not None]
        if not folds:
            raise RuntimeError(f"no fold on the branch from W = {W:g}, ΔX = {st.delta_x:.3f} "
                               f"({br.stopped})")
        f = folds[0]
        return {"Ca": Ca, "W": f.W, "W_error": f.W_error, "delta_x": f.delta_x,
                "start": [W, st.delta_x], "wall_s": time.perf_counter() - t0}
    except RuntimeError as e:
        return {"Ca": Ca, "W": None, "failed": str(e), "wall_s": time.perf_counter() - t0}


RELAXATION_FOLDS = [(10.0, 12.082, 0.008, "held relaxation, N = 64"),
                    (100.0, 11.36, 0.02, "held relaxation, N = 96")]
"""The held-relaxation folds of phase_diagram.json (README, "Phase diagrams"), for the plot."""


def plot_fold_line(line: list[dict], html: Path, png: Path) -> None:
    """W_c against Ca (log), the held-relaxation folds beside it."""
    from bokeh.plotting import figure
    from work_precision import save_page

    ok = [r for r in line if r.get("W") is not None]
    p = figure(title="Vesicles (ν = 0.65): the fold line W_c(Ca), N = 64",
               x_axis_type="log", width=640, height=420, x_axis_label="Ca",
               y_axis_label="W_c (R)")
    p.line([r["Ca"] for r in ok], [r["W"] for r in ok], color="navy",
           legend_label="continuation (turning point)")
    p.scatter([r["Ca"] for r in ok], [r["W"] for r in ok], color="navy", size=8)
    p.scatter([c for c, *_ in RELAXATION_FOLDS], [w for _, w, *_ in RELAXATION_FOLDS],
              marker="square", color="firebrick", size=9, legend_label="held relaxation")
    p.segment([c for c, *_ in RELAXATION_FOLDS], [w - e for _, w, e, _ in RELAXATION_FOLDS],
              [c for c, *_ in RELAXATION_FOLDS], [w + e for _, w, e, _ in RELAXATION_FOLDS],
              color="firebrick")
    save_page(p, "pairflow fold line", html, png, 680, 460)


def _relaxation(workers: int) -> dict:
    import phase_diagram as PD
    r = PD.run_part("ca10", PD.PARTS["ca10"], ROOT / "runs" / "steady_relaxation", workers)
    d = r["summary"]["diagram_objects"][0]
    zeros = [{"W": s.W, "delta_x": z.delta_x, "error": z.error, "stable": z.stable,
              "slope": z.slope} for s in d.scans for z in s.zeros]
    return {"wall_s": r["wall_s"], "computed": r["computed"], "reused": r["reused"],
            "zeros": zeros, "folds": [f.to_dict() for f in d.folds]}


MATCH_DX = 1.0
"""A held-relaxation zero and a Newton point of the same width and stability are the same
stationary pair if they are within this (R); otherwise the zero has no Newton counterpart (the
far stable branch beyond W ≈ 13.5, where the pair rate falls below ~1e-6/τc and the exact-width
correctors did not converge, and the far unstable zeros at W ≤ 3.5, whose |ΔU| is at the
solver's resolution)."""


def compare(points: list[dict], zeros: list[dict]) -> list[dict]:
    """Each held-relaxation zero against the Newton point of the same width and stability
    nearest to it (within ``MATCH_DX``)."""
    out = []
    for z in zeros:
        cands = [p for p in points if p["W"] == z["W"] and p["stable"] == z["stable"]
                 and abs(p["delta_x"] - z["delta_x"]) <= MATCH_DX]
        if not cands:
            out.append({"W": z["W"], "stable": z["stable"], "relaxation": z["delta_x"],
                        "relaxation_error": z["error"], "relaxation_slope": z["slope"],
                        "newton": None})
            continue
        p = min(cands, key=lambda q: abs(q["delta_x"] - z["delta_x"]))
        diff = p["delta_x"] - z["delta_x"]
        bar = p["error"] if p.get("error") is not None else 0.0
        rate_ratio = (p["pair_rate"] / z["slope"] if z["slope"] and math.isfinite(z["slope"])
                      else None)
        out.append({"W": z["W"], "stable": z["stable"], "relaxation": z["delta_x"],
                    "relaxation_error": z["error"], "newton": p["delta_x"],
                    "newton_resolution": p["resolution"], "newton_N96_error": p.get("error"),
                    "difference": diff,
                    "within": abs(diff) <= z["error"] + max(bar, p["resolution"] or math.inf),
                    "pair_rate": p["pair_rate"], "relaxation_slope": z["slope"],
                    "rate_ratio": rate_ratio})
    return out


def _summarise(out: dict) -> None:
    """Counts of the comparison, and the pair-rate ratios, in the JSON."""
    c = out["comparison"]
    matched = [x for x in c if x["newton"] is not None]
    ratios = [x["rate_ratio"] for x in matched if x["rate_ratio"] is not None]
    out["comparison_summary"] = {
        "relaxation_zeros": len(c), "matched": len(matched),
        "within_error_bars": sum(bool(x["within"]) for x in matched),
        "rate_ratio_within_5pct": sum(abs(r - 1.0) <= 0.05 for r in ratios),
        "rate_ratios": len(ratios),
        # unmatched zeros with a Newton point of the other stability nearby: a disagreement
        "stability_disagrees": sum(
            1 for x in c if x["newton"] is None and any(
                p["W"] == x["W"] and p["stable"] is not None and p["stable"] != x["stable"]
                and abs(p["delta_x"] - x["relaxation"]) <= MATCH_DX for p in out["points"]))}


def main_fold(folds: list[dict]) -> dict | None:
    """The saddle-node fold of the diagram: the one where the short stable branch and the
    unstable one are born (on the branch seeded at W = 20). The others are listed in ``folds``
    with what they are (docs/steady.md, "The diagram")."""
    return next((f for f in folds if f["branch"].startswith("high")), None)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-relaxation", action="store_true")
    ap.add_argument("--fold-line", action="store_true",
                    help="compute the fold line W_c(Ca) into an existing --out (only that)")
    ap.add_argument("--reprocess", action="store_true",
                    help="recompute the comparison and the fold choice of an existing --out "
                         "(no solves)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "steady.json")
    args = ap.parse_args(argv)
    if args.fold_line:
        out = json.loads(args.out.read_text())
        t0 = time.perf_counter()
        with mp.get_context("fork").Pool(args.workers) as pool:
            line = pool.map(_fold_at, FOLD_LINE_CA)
        out["fold_line"] = line
        out["fold_line_wall_s"] = time.perf_counter() - t0
        out["fold_line_N"] = N
        args.out.write_text(json.dumps(out, indent=1, default=float))
        plot_fold_line(line, args.out.with_name("fold_line.html"),
                       args.out.with_name("fold_line.png"))
        print(json.dumps(line, indent=1))
        return
    if args.reprocess:
        out = json.loads(args.out.read_text())
        out["fold"] = main_fold(out["folds"])
        for p in out["points"]:
            p["stable"] = stability(p["pair_rate"])
        zeros = [{"W": c["W"], "delta_x": c["relaxation"], "error": c["relaxation_error"],
                  "stable": c["stable"], "slope": c["relaxation_slope"]}
                 for c in out["comparison"]]
        out["comparison"] = compare(out["points"], zeros)
        _summarise(out)
        args.out.write_text(json.dumps(out, indent=1, default=float))
        return
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(args.workers) as pool:
        ends = pool.map(_end, list(ENDS))
    wall = time.perf_counter() - t0
    points = [p for e in ends for p in e["points"]]
    folds = [f for e in ends for f in e["folds"]]
    out: dict = {
        "method": "held Newton scans at W = 2 and 20 seed the branches; pseudo-arclength "
                  "continuation in (W, ΔX) follows them (docs/steady.md)",
        "kind": KIND, "Ca": CA, "N": N, "widths": WIDTHS, "workers": args.workers,
        "wall_time_s": wall, "ends": [{k: v for k, v in e.items() if k != "points"}
                                      for e in ends],
        "fold": main_fold(folds),
        "folds": folds,
        "points": [{k: v for k, v in p.items() if k != "state"} for p in points],
        "residual_tol": steady.RESIDUAL_TOL,
    }
    checks = [p for p in points if p["W"] in CHECK_W]
    t1 = time.perf_counter()
    with mp.get_context("fork").Pool(args.workers) as pool:
        conv = pool.map(_convergence, checks)
        spectra = pool.map(_spectrum, checks)
    out["convergence"] = conv
    out["spectra"] = spectra
    out["checks_wall_s"] = time.perf_counter() - t1
    errs = {(c["W"], round(c["N64"], 6)): abs(c["difference"]) for c in conv}
    for p in out["points"]:
        p["error"] = errs.get((p["W"], round(p["delta_x"], 6)))
        p["eigenvalues"] = next((s["eigenvalues"] for s in spectra if s["W"] == p["W"]
                                 and abs(s["delta_x"] - p["delta_x"]) < 1e-9), None)
    if not args.skip_relaxation:
        rel = _relaxation(args.workers)
        out["relaxation_wall_time_s"] = rel["wall_s"]
        out["relaxation"] = {k: v for k, v in rel.items() if k != "zeros"}
        out["comparison"] = compare(out["points"], rel["zeros"])
        out["speedup_vs_relaxation"] = rel["wall_s"] / wall
    out["peak_rss_MB"] = max(e["peak_rss_MB"] for e in ends)
    if "comparison" in out:
        _summarise(out)
    args.out.write_text(json.dumps(out, indent=1, default=float))
    print(json.dumps({k: out.get(k) for k in ("wall_time_s", "relaxation_wall_time_s", "fold",
                                               "speedup_vs_relaxation")}, indent=1))


if __name__ == "__main__":
    main()
