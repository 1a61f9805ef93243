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
- ``convergence``: the points at W = 3, 13 and 20 again at N = 96 (the error bar of ΔX*),
  ``checks_wall_s``;
- ``spectra``: the resolved shape eigenvalues at every point (``steady.shape_modes``),
  ``spectra_wall_s``;
- ``--rate-check`` (its own run, on an existing ``steady.json``, ~5 min; a full run of this
  benchmark drops it): every pair rate against the slope of held relaxations at ΔX* ± δ and
  ± δ/2 (BDF2, tol 1e-6) settled to 1 % of it (``_rate_check``), from the point's own shapes
  where a cold start cannot be placed or settles on another held state; ``rate_check``.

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
from pairflow.solver import fold_line as FL  # noqa: E402
from pairflow.solver import stationary as SD  # noqa: E402
from pairflow.solver import steady  # noqa: E402
from pairflow.solver.curve import Curve, fourier_resample  # noqa: E402

KIND, CA, N = "vesicle", 10.0, 64
WIDTHS = [2, 2.5, 3, 3.5, 4, 5, 6, 7, 8, 9, 10, 11, 11.5, 12, 12.5, 13, 13.5, 14, 15, 16, 17,
          18, 19, 20]
ENDS = {"low": dict(W=2.0, dx_min=3.5, dx_max=12.0, dx_start=6.0, directions=(+1.0,)),
        "high": dict(W=20.0, dx_min=2.4, dx_max=50.0, dx_start=10.0, directions=(-1.0,)),
        "mid-": dict(W=6.0, dx_min=3.0, dx_max=20.0, dx_start=8.0, directions=(-1.0,)),
        "mid+": dict(W=6.0, dx_min=3.0, dx_max=20.0, dx_start=8.0, directions=(+1.0,))}
"""Seed widths: the two ends, each followed inwards, and W = 6, followed both ways (the
stable branch seeded at W = 2 turns down to contact near W = 3.6, and the one through W = 6
reaches W = 2 separately: docs/steady.md, "The diagram"). W = 6 is two parts, one per
direction, as ``pairflow sweep --analysis newton`` makes them (``sweep.newton_specs``): each
scans its seeds again (~12 s), and the two processes share the work more evenly."""
SCHEDULE = ("low", "high", "mid-", "mid+")
"""The parts in the order the two processes take them (2026-12-25, with the secant predictor,
over four runs: "low" 86–100 s, "high" 69–80, "mid-" 54–72, "mid+" 45–53). The process that ran
"high" is free first and takes "mid-", the other "mid+" after "low": 142.7 and 141.8 s in
``steady.json``. With W = 6 as one part (both ways, 120 s) the other process ran "low" and
"high" one after the other, 169 s, the diagram's wall time; in the order ("low", "high", "mid+",
"mid-"), 143–165 s."""
CHECK_W = (3.0, 13.0, 20.0)


def _end(name: str) -> dict:
    """One seed width: its seeds, their branches, the points at ``WIDTHS`` with pair rates, and
    every fold refined (``stationary.seeded_branches``, run in its own process)."""
    spec = dict(ENDS[name])
    W = spec.pop("W")
    # the shape spectra are their own timed part here (``spectra_wall_s``), not the diagram's
    part = SD.seeded_branches(KIND, W, CA, N, WIDTHS, keep_states=True, label=name,
                              spectra=False, **spec)
    for b in part["branches"]:
        print(f"{b['id']}: {len(b['path'])} points, folds {b['folds']}, {b['stopped']}",
              flush=True)
    for note in part["notes"]:
        print("  " + note, flush=True)
    return part


def _held_problem(p: dict, n_nodes: int) -> steady.SteadyProblem:
    s = p["state"]
    curves = [Curve(fourier_resample(np.array(c), n_nodes, axis=0)) for c in s["curves"]]
    sig = [fourier_resample(np.array(x), n_nodes, axis=0) for x in s["sigmas"]]
    return steady.SteadyProblem(KIND, curves, p["W"], CA, held=True, sigmas=sig,
                                area=s["area"], perimeter=s["perimeter"])


def _convergence(p: dict) -> dict:
    """The point again at 1.5 N: ΔX* by the held secant from the resampled N = 64 state, its held
    solves and its ΔU criterion at ``steady.PAIR_TOL``, and its last sample (ΔX, ΔU) moved to
    ΔU = 0 along the N = 64 pair rate: ΔX − ΔU/rate. At ``RESIDUAL_TOL`` the first 1.5 N solve on
    the far branch (ΔU changes by ~3e-8 per R there) already met the secant's criterion, so it
    took no step and reported a difference of 0 to 1e-13; the criterion alone still leaves
    ~2e-3 R at W = 20, which the last step along the rate takes up."""
    t0 = time.perf_counter()
    st, _, samples = steady.stationary_point(_held_problem(p, 3 * N // 2), tol=steady.PAIR_TOL)
    x, u = samples[-1]
    n96 = x - u / p["pair_rate"]
    return {"W": p["W"], "N64": p["delta_x"], "N96": n96, "difference": n96 - p["delta_x"],
            "last_du": u, "secant_solves": len(samples), "converged": st.converged,
            "wall_s": time.perf_counter() - t0}


def _spectrum(p: dict) -> dict:
    t0 = time.perf_counter()
    pr = _held_problem(p, N)
    st = pr.solve()
    shapes, grid = steady.shape_modes(pr, st)
    return {"W": p["W"], "delta_x": p["delta_x"],
            "eigenvalues": [[float(z.real), float(z.imag)] for z in shapes],
            "unresolved": len(grid), "wall_s": time.perf_counter() - t0}


FOLD_LINES = {
    "vesicle": dict(Ca=CA, Ca_range=(0.1, 200.0), checks=(0.3, 2.0, 10.0, 100.0, 200.0)),
    "drop": dict(Ca=0.3, W=10.36, delta_x=3.83, Ca_range=(0.03, 3.0), checks=(0.03, 0.3, 0.65)),
}
"""The fold lines W_c(Ca) (``--fold-line``): each starts at a fold of its diagram (vesicles: this
benchmark's Ca = 10 fold, from ``steady.json``; drops: the held-relaxation Ca = 0.3 fold of
README's "Phase diagrams", W = 10.36, ΔX = 3.83) and is followed both ways in Ca over
``Ca_range``; at the Ca of ``checks`` (the nearest point of the line) the fold is solved again at
N = 96. Vesicles below the issue's Ca = 2, to where the line ends (near Ca = 0.107). Drops from
Ca = 0.03, where the line is flat (dW_c/d ln Ca = −0.001: its Ca → 0 limit; the fold's ΔU''
falls as ~Ca²) up: steady drop shapes stop converging near Ca = 0.65 (a single drop at W = 15:
between 0.65 and 0.66 at N = 64, 0.63 and 0.65 at N = 96), so 3 is never reached."""


def _fold_start(kind: str, spec: dict, fold: dict | None) -> FL.FoldLinePoint:
    """The fold the line starts from: a pair at the fold's (W, ΔX) (vesicles relaxed there for
    3 τc, drops from circles), held there and its fold solved (``fold_line.fold_at``)."""
    from pairflow.solver.scene import Scene
    from pairflow.solver.simulation import Simulation
    Ca = spec["Ca"]
    if kind == "vesicle":
        if fold is None:
            raise RuntimeError("steady.json has no Ca = 10 fold to start the vesicle line from")
        W, dx = fold["W"], fold["delta_x"]
        sim = Simulation(Scene(kind=kind, W=W, Ca=Ca, dx0=dx, N=N, scheme="bdf2", tol=1e-5,
                               dt_max=1.0))
        if not sim.advance(3.0):
            raise RuntimeError(f"the relaxation stopped: {sim.stopped}")
        pr = SD.held_problem(sim)
    else:
        W, dx = spec["W"], spec["delta_x"]
        pr = steady.SteadyProblem(kind, [Curve.circle(1.0, N, center=(x, 0.0))
                                         for x in (0.5 * dx, -0.5 * dx)], W, Ca, held=True)
    st = pr.solve(tol=FL.HELD_TOL)
    a = FL.held_at(FL.Anchor(pr, st), dx, W, Ca)
    return FL.fold_at(a, dx, W, max_step=0.3)


def _fold_record(p: FL.FoldLinePoint) -> dict:
    return {"Ca": p.Ca, "W": p.W, "delta_x": p.delta_x, "curvature": p.curvature,
            "dW_dlnCa": p.dW_dc, "G": [float(g) for g in p.G], "newton_steps": len(p.updates),
            "gap": C.contour_gap(p.anchor.state.curves)}


def _fold_line_part(task: tuple) -> dict:
    """One direction of one kind's fold line, and its N = 96 checks on that side."""
    kind, direction, fold = task
    spec = FOLD_LINES[kind]
    t0 = time.perf_counter()
    try:
        start = _fold_start(kind, spec, fold)
    except RuntimeError as e:
        return {"kind": kind, "direction": direction, "failed": str(e), "points": [],
                "checks": [], "wall_s": time.perf_counter() - t0}
    line = FL.follow_fold_line(start, direction, *spec["Ca_range"])
    checks = []
    side = [c for c in spec["checks"] if (c - spec["Ca"]) * direction > 0
            or (c == spec["Ca"] and direction > 0)]
    for c in side:
        p = min(line.points, key=lambda q: abs(math.log(q.Ca / c)))
        t1 = time.perf_counter()
        try:
            f = FL.fold_at(p.anchor.resampled(3 * N // 2), p.delta_x, p.W)
            checks.append({"Ca": p.Ca, "N64": [p.W, p.delta_x], "N96": [f.W, f.delta_x],
                           "W_difference": f.W - p.W, "wall_s": time.perf_counter() - t1})
        except RuntimeError as e:
            checks.append({"Ca": p.Ca, "N64": [p.W, p.delta_x], "failed": str(e)})
    return {"kind": kind, "direction": direction, "points": [_fold_record(q) for q in line.points],
            "turns": [line.points[i].Ca for i in line.turns], "stopped": line.stopped,
            "checks": checks, "wall_s": time.perf_counter() - t0,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def fold_lines(fold: dict | None, workers: int) -> dict:
    """Both kinds' fold lines, each direction in its own process; per kind the points in
    continuation order (the down side reversed, then the up side), the turns, why each side
    stopped and the N = 96 checks."""
    tasks = [(k, d, fold) for k in FOLD_LINES for d in (-1.0, 1.0)]
    with mp.get_context("fork").Pool(workers) as pool:
        parts = pool.map(_fold_line_part, tasks)
    out = {}
    for k in FOLD_LINES:
        down, up = (q for q in parts if q["kind"] == k)
        pts = down["points"][::-1] + up["points"][1:]  # continuation order, Ca rising at Ca0
        out[k] = {"points": pts, "turns": down.get("turns", []) + up.get("turns", []),
                  "stopped": {"down": down.get("stopped", down.get("failed")),
                              "up": up.get("stopped", up.get("failed"))},
                  "checks": down["checks"] + up["checks"],
                  "wall_s": down["wall_s"] + up["wall_s"],
                  "peak_rss_MB": max(q.get("peak_rss_MB", 0.0) for q in (down, up))}
    return out


FINE_LINE = dict(Ca_max=250.0, N=96, check_N=128, check_Ca=180.0)
"""``--fold-line-fine``: the vesicle line from the Ca = 10 fold upwards again at N = 96 (where
the N = 64 line drifts from its N = 96 checks: 0.15 at Ca = 94, 0.50 at 181), and that line
checked at N = 128 near ``check_Ca``."""


def fine_line(fold: dict | None) -> dict:
    t0 = time.perf_counter()
    spec = FOLD_LINES["vesicle"]
    start64 = _fold_start("vesicle", spec, fold)
    start = FL.fold_at(start64.anchor.resampled(FINE_LINE["N"]), start64.delta_x, start64.W)
    line = FL.follow_fold_line(start, 1.0, spec["Ca"], FINE_LINE["Ca_max"])
    p = min(line.points, key=lambda q: abs(math.log(q.Ca / FINE_LINE["check_Ca"])))
    t1 = time.perf_counter()
    try:
        f = FL.fold_at(p.anchor.resampled(FINE_LINE["check_N"]), p.delta_x, p.W)
        check = {"Ca": p.Ca, "N96": [p.W, p.delta_x], "N128": [f.W, f.delta_x],
                 "W_difference": f.W - p.W, "wall_s": time.perf_counter() - t1}
    except RuntimeError as e:
        check = {"Ca": p.Ca, "N96": [p.W, p.delta_x], "failed": str(e)}
    return {"N": FINE_LINE["N"], "points": [_fold_record(q) for q in line.points],
            "turns": [line.points[i].Ca for i in line.turns], "stopped": line.stopped,
            "check": check, "wall_s": time.perf_counter() - t0,
            "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def best_fold_lines(out: dict) -> dict:
    """Per kind the fold line to show: the N = 64 line, and for vesicles above Ca = 10 the
    N = 96 one where ``--fold-line-fine`` has run (N = 64 drifts there); each point with its N."""
    lines = {}
    for kind, line in out.get("fold_lines", {}).items():
        pts = [{"Ca": r["Ca"], "W": r["W"], "delta_x": r["delta_x"], "N": N}
               for r in line["points"]]
        fine = out.get("fold_line_fine")
        if kind == "vesicle" and fine:
            top = min(r["Ca"] for r in fine["points"])
            pts = [r for r in pts if r["Ca"] <= top] + [
                {"Ca": r["Ca"], "W": r["W"], "delta_x": r["delta_x"], "N": fine["N"]}
                for r in fine["points"] if r["Ca"] > top]
        lines[kind] = pts
    return lines


STATIC_PARTS = ("ca10", "drops", "ca100")
"""The precomputed diagrams of ``static/`` (``phase_diagram.PARTS``' kinds, Ca, widths and N)
that ``--static`` computes with ``pairflow sweep --analysis newton``: the exact stationary
points, their pair rates and shape spectra, branches and folds by continuation (6.0, 4.1 and
7.8 min on 2 cores)."""


def static_diagrams(parts, workers: int) -> dict:
    """``pairflow sweep --analysis newton`` for each of ``parts`` (``phase_diagram.PARTS``),
    each diagram copied to ``static/`` (the fold lines of ``--out`` attached after, by the
    caller): per part its wall time, points, folds and what failed."""
    import shutil

    import phase_diagram as PD

    from pairflow.app import sweep_cli
    from pairflow.app.cli import build_parser
    from pairflow.solver import diagram_states, sweep

    out = {}
    for name in parts:
        spec = PD.PARTS[name]
        work = ROOT / "runs" / "static_newton" / name
        shutil.rmtree(work, ignore_errors=True)  # a timing, and every task of this code
        argv = ["sweep", "--analysis", "newton", "--kind", spec["kind"], "--Ca", spec["Ca"],
                "--W", spec["W"], "--out", str(work), "--workers", str(workers)]
        if "N" in spec:
            argv += ["--N", str(spec["N"])]
        print("pairflow " + " ".join(argv), flush=True)
        ns = build_parser().parse_args(argv)
        t0 = time.perf_counter()
        summary = sweep_cli.run_sweep(sweep.specs_from_args(ns), ns.out, None, workers, True,
                                      True)
        wall = time.perf_counter() - t0
        sweep_cli.print_summary(summary)
        failures = [f"{s['task']} W={s['scene']['W']}: {e}" for s, e in summary["failures"]]
        row = {"wall_s": wall, "failures": failures, "diagrams": []}
        for path, d in zip(summary["diagrams"], summary["diagram_objects"], strict=True):
            row["diagrams"].append({"file": Path(path).name, "points": len(d.points()),
                                    "folds": [f.to_dict() for f in d.folds]})
            if not failures:
                shutil.copy(path, ROOT / "static" / Path(path).name)
                states = diagram_states.states_path(path)
                if states.exists():
                    shutil.copy(states, ROOT / "static" / states.name)
        out[name] = row
    return out


def attach_static(out: dict) -> list[str]:
    """Write each kind's fold line (``best_fold_lines``) into the precomputed diagrams of that
    kind in ``static/`` (their ``fold_line``, which the explorer draws); returns the files."""
    from pairflow.solver.phase_diagram import PhaseDiagram

    lines, done = best_fold_lines(out), []
    for path in sorted((ROOT / "static").glob("phase_diagram_*.json")):
        raw = json.loads(path.read_text())
        d = PhaseDiagram.from_dict(raw)
        if d.kind in lines:
            raw["fold_line"] = lines[d.kind]
            path.write_text(json.dumps(raw, allow_nan=False))
            done.append(path.name)
    return done


RELAXATION_FOLDS = {"vesicle": [(10.0, 12.082, 0.008, "held relaxation, N = 64"),
                                 (100.0, 11.36, 0.02, "held relaxation, N = 96")],
                    "drop": [(0.3, 10.36, 0.02, "held relaxation, N = 64")]}
"""The held-relaxation folds of phase_diagram.json (README, "Phase diagrams"), for the plot."""


def plot_fold_line(lines: dict, html: Path, png: Path, fine: dict | None = None) -> None:
    """W_c against Ca (log) per kind: the followed line, its N = 96 checks, the vesicles'
    N = 96 line above Ca = 10 (``fine``) and the held-relaxation folds."""
    from bokeh.layouts import row
    from bokeh.plotting import figure
    from work_precision import save_page

    figs = []
    for kind, line in lines.items():
        pts = line["points"]
        p = figure(title=f"{kind}s: the fold line W_c(Ca)", x_axis_type="log", width=520,
                   height=420, x_axis_label="Ca", y_axis_label="W_c (R)")
        p.line([r["Ca"] for r in pts], [r["W"] for r in pts], color="navy",
               legend_label="followed in Ca, N = 64")
        p.scatter([r["Ca"] for r in pts], [r["W"] for r in pts], color="navy", size=4)
        if kind == "vesicle" and fine is not None:
            fp = fine["points"]
            p.line([r["Ca"] for r in fp], [r["W"] for r in fp], color="darkorange",
                   line_dash="dashed", legend_label=f"followed at N = {fine['N']}")
        ok = [c for c in line["checks"] if "N96" in c]
        if ok:
            p.scatter([c["Ca"] for c in ok], [c["N96"][0] for c in ok], marker="triangle",
                      color="darkorange", size=10, legend_label="N = 96")
        rel = RELAXATION_FOLDS.get(kind, [])
        p.scatter([c for c, *_ in rel], [w for _, w, *_ in rel], marker="square",
                  color="firebrick", size=9, legend_label="held relaxation")
        p.segment([c for c, *_ in rel], [w - e for _, w, e, _ in rel], [c for c, *_ in rel],
                  [w + e for _, w, e, _ in rel], color="firebrick")
        p.legend.location = "bottom_right" if kind == "vesicle" else "top_left"
        figs.append(p)
    save_page(row(*figs), "pairflow fold lines", html, png, 1080, 460)


def _relaxation(workers: int) -> dict:
    import shutil

    import phase_diagram as PD
    work = ROOT / "runs" / "steady_relaxation"
    shutil.rmtree(work, ignore_errors=True)  # a resumed sweep reuses its tasks: not a timing
    r = PD.run_part("ca10", PD.PARTS["ca10"], work, workers)
    d = r["summary"]["diagram_objects"][0]
    zeros = [{"W": s.W, "delta_x": z.delta_x, "error": z.error, "stable": z.stable,
              "slope": z.slope, "slope_error": z.slope_error} for s in d.scans for z in s.zeros]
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
        slope_error = z.get("slope_error")
        # the pair rate against the scan's slope: within 5 %, or within what the settling of
        # the slope's two samples allows, when that is more
        rate_within = (rate_ratio is not None and (
            abs(rate_ratio - 1.0) <= 0.05
            or (slope_error is not None and math.isfinite(slope_error)
                and abs(p["pair_rate"] - z["slope"]) <= slope_error)))
        out.append({"W": z["W"], "stable": z["stable"], "relaxation": z["delta_x"],
                    "relaxation_error": z["error"], "newton": p["delta_x"],
                    "newton_resolution": p["resolution"], "newton_N96_error": p.get("error"),
                    "difference": diff,
                    "within": abs(diff) <= z["error"] + max(bar, p["resolution"] or math.inf),
                    "pair_rate": p["pair_rate"], "relaxation_slope": z["slope"],
                    "relaxation_slope_error": slope_error, "rate_ratio": rate_ratio,
                    "rate_within_5pct_or_bar": rate_within})
    return out


RATE_CHECK_DX = (0.05, 1.0)
"""Half-step δ (R) of the rate check's held samples: 0.05 where the pair rate is resolved
(|rate| ≥ ``RATE_CHECK_FAR``), 1 R on the far branch, where ΔU changes by only ~rate · 2δ
~ 6e-8 R/τc over ±1 R. A difference quotient over ±δ is biased by ~c δ² (ΔU(ΔX) bends): at
δ = 1 R the far branch's were 7–19 % off the rate (W = 12 to 20), at δ = 0.05 those at W = 2
1.4 %; where that is more than ``RATE_CHECK_BEND``, the check extrapolates the quotients over
±δ and ±δ/2 (Richardson), which leaves O(δ⁴): 0.01–0.2 % in the Newton solves' quotients."""
RATE_CHECK_FAR = 1e-5
"""|pair rate| (1/τc) below which a point is on the far branch (``RATE_CHECK_DX``)."""
RATE_CHECK_NOISE = 0.01
"""Settling error of each held relaxation of the check, relative to |rate|·δ/2: the central
quotient's bar is then ≤ 0.5 % of the rate, the extrapolated one's ≤ 1.5 %."""
RATE_CHECK_T_MAX = 1000.0
"""Longest held relaxation of a rate-check sample (τc). Samples on the far branch at W ≥ 18
had not settled to ~4e-10 R/τc in 600 τc (one at W = 18 had, in 230)."""


RATE_CHECK_SCHEME = {"scheme": "bdf2", "tol": 1e-6}
"""The time scheme of the rate check's held relaxations: BDF2 at a step tolerance of 1e-6, not
the scan's step doubling at 1e-4. At W = 3, ΔX* = 5.840 (2026-12-25) step doubling's samples
took 196 to 1000 τc to settle to 1 % of |rate|·δ/2 (one never did) and a slope of 0.938 of the
rate in 78 s, against 0.980 on the same day's first machine: the error of its adaptive steps
changes from sample to sample by more than the settling bar, so the quotient's bar was not its
error. BDF2 at 1e-6 settled in 10 to 23 τc and gave 1.005 in 10 s."""
RATE_CHECK_BEND = 0.01
"""Largest bias of the plain quotient over ±δ, relative to the rate, that the check takes it
with: beyond (the held Newton solves' plain quotient against the pair rate says), it takes the
extrapolated one, whose bar is 3× larger for the same settling errors."""
OTHER_STATE_DU = 0.5
"""|ΔU| of the check's held Newton solve at ΔX*, over |rate|·δ, beyond which its held states are
not the point's own: 0.95 to 7.3 on the second stable branch at W ≤ 3.5, where the relaxations
from a cold start settle elsewhere (such a check says nothing of the rate). On the point's own
branch it is ~0, or the point's own miss over δ: 0.044 at the far W = 20 estimate ΔX* = 45.298,
which is 0.045 R off the zero that the other estimate (45.343) and N = 96 find."""


def _quotients(samples) -> tuple[float, float]:
    """The difference quotients of ``(ΔX, ΔU)`` samples at ΔX* − δ, − δ/2, + δ/2, + δ: the one
    over ±δ and the Richardson extrapolation ``(4 q(δ/2) − q(δ))/3``."""
    (x0, u0), (x1, u1), (x2, u2), (x3, u3) = samples
    q_full = (u3 - u0) / (x3 - x0)
    return q_full, (4.0 * (u2 - u1) / (x2 - x1) - q_full) / 3.0


def rate_verdict(c: dict) -> dict:
    """The check's fields from its samples (``_rate_check``'s ``relaxation``: ΔX, ΔU, settling
    error, t, settled; ``newton``: ΔX, ΔU, the fifth at ΔX*): the plain quotient over ±δ where
    Newton's bends from the rate by ≤ ``RATE_CHECK_BEND``, else the extrapolated one, each with
    the bar its samples' settling errors give; relative to the rate, ``methods_difference``
    (relaxation against Newton, same estimator), ``bend`` (Newton's against the rate) and
    ``newton_dU`` (Newton's ΔU at ΔX* over |rate|·δ: ~0 if the held solves are on the point's
    own branch)."""
    rate, d = c["pair_rate"], c["dx"]
    rel, new = c["relaxation"], c["newton"]
    q_full, q_rich = _quotients([(r[0], r[1]) for r in rel])
    qn_full, qn_rich = _quotients([(r[0], r[1]) for r in new[:4]])
    e = [r[2] for r in rel]
    plain = abs(qn_full / rate - 1.0) <= RATE_CHECK_BEND
    q, qn = (q_full, qn_full) if plain else (q_rich, qn_rich)
    err = ((e[0] + e[3]) / (2.0 * d) if plain
           else (4.0 * (e[1] + e[2]) / d + (e[0] + e[3]) / (2.0 * d)) / 3.0)
    return {"estimator": "central" if plain else "richardson",
            "relaxation_quotient": q, "relaxation_quotient_error": err, "newton_quotient": qn,
            "rate_ratio": rate / q if q else None,
            "within_5pct": bool(q and abs(rate / q - 1.0) <= 0.05),
            "resolved": bool(q and err <= 0.05 * abs(q)),
            "settled": all(r[4] for r in rel),
            "methods_difference": (q - qn) / abs(rate), "bend": (qn - rate) / abs(rate),
            "newton_dU": new[4][1] / abs(rate * d)}


def _rate_check(p: dict, contours: list | None = None) -> dict:
    """The held-relaxation check of one point's pair rate: held relaxations of the scan's
    scene (``phase_diagram``'s ``ca10``) with BDF2 at tol 1e-6 (``RATE_CHECK_SCHEME``) at
    ΔX* − δ, − δ/2, + δ/2 and + δ (``RATE_CHECK_DX``; the first from a cold start, or from
    ``contours``, the point's own shapes in their frames, each next from the last), each
    settled to ``RATE_CHECK_NOISE``·|rate|·δ/2 with no relative tolerance (the scan's 1 % of ΔU
    is what left its slopes unresolved near a zero), and their extrapolated
    difference quotient (``_quotients``) against the pair rate. Beside it the held Newton solves
    at the same four ΔX, from the first relaxation's shapes; relative to the rate,
    ``methods_difference`` is the relaxation's quotient against Newton's, ``bend`` Newton's
    against the rate, and ``newton_dU`` Newton's ΔU at ΔX* (0 if the held solves are on the
    point's own branch). A close pair that a cold start cannot place (the scene's ellipses
    overlap below ΔX ≈ 3.75) is reported as failed (``rate_check`` then starts it warm)."""
    from pairflow.solver.analysis import hold_pair
    from pairflow.solver.scene import Scene
    t0 = time.perf_counter()
    rate, x = p["pair_rate"], p["delta_x"]
    d = RATE_CHECK_DX[0] if abs(rate) >= RATE_CHECK_FAR else RATE_CHECK_DX[1]
    tol = RATE_CHECK_NOISE * abs(rate) * 0.5 * d
    shapes = {} if contours is None else {"shape": "contour", "contours": contours}
    scene = Scene(kind=KIND, W=p["W"], Ca=CA, N=N, **RATE_CHECK_SCHEME, **shapes)
    out: dict = {"W": p["W"], "delta_x": x, "pair_rate": rate, "dx": d, "tol": tol,
                 **RATE_CHECK_SCHEME}
    offsets = (-d, -0.5 * d, 0.5 * d, d)
    try:
        runs: list = []
        for off in offsets:
            runs.append(hold_pair(scene, x + off, t_min=5.0, t_max=RATE_CHECK_T_MAX, tol=tol,
                                  rtol=0.0, start=runs[-1] if runs else None))
        held = SD.held_problem(runs[0].simulation)
        first = steady.held_solve(held)
        base = steady.problem_about(held, first, True)
        y = base.unknowns_at(first)
        newton = [steady.held_solve(*base.moved(-(x + off - first.delta_x), y))
                  for off in (*offsets, 0.0)]
    except (RuntimeError, ValueError) as e:  # a solver stop is a RuntimeError
        return {**out, "failed": str(e), "wall_s": time.perf_counter() - t0}
    out.update(relaxation=[[h.delta_x, h.delta_u, h.error, h.t, h.settled] for h in runs],
               newton=[[s.delta_x, s.delta_u] for s in newton])
    return {**out, **rate_verdict(out), "wall_s": time.perf_counter() - t0}


def rate_check(points: list[dict], workers: int, comparison: list[dict]) -> dict:
    """``_rate_check`` of every point, on ``workers`` processes (the far branch's first: its
    relaxations are the longest), with the counts (``_rate_counts``). Where the cold start's
    relaxations settle on another held state (``newton_dU`` beyond ``OTHER_STATE_DU``), or
    where it cannot be placed (a close pair's ellipses overlap), the check is run again from the
    point's own shapes (``_warm_checks``): ``start`` says which, and a warm check keeps the cold
    one's verdict under ``cold``."""
    order = sorted(points, key=lambda p: abs(p["pair_rate"]))
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(workers) as pool:
        checks = pool.map(_rate_check, order, chunksize=1)
    checks = [{**c, "start": "cold"} for c in checks]
    other = [i for i, c in enumerate(checks)
             if "failed" in c or abs(c["newton_dU"]) > OTHER_STATE_DU]
    if other:
        for i, c in zip(other, _warm_checks([order[i] for i in other], workers), strict=True):
            if c is not None:
                cold = checks[i]
                checks[i] = {**c, "start": "warm", "cold": {
                    k: cold[k] for k in ("rate_ratio", "newton_dU", "resolved", "settled",
                                         "failed") if k in cold}}
    return {"wall_s": time.perf_counter() - t0, "points": checks,
            **_rate_counts(checks, comparison)}


WARM_MATCH_DX = 1e-3
"""Largest ΔX* difference (R) between a ``steady.json`` point and the recomputed diagram's point
whose shapes its warm check starts from (the same code gives the same points on one machine;
on another they moved by up to 1e-3 R on the far branch, 2026-12-25)."""


def _warm_checks(points: list[dict], workers: int) -> list[dict | None]:
    """``_rate_check`` of ``points`` from their own shapes: the diagram's four parts are run
    again for their states (the ``steady.json`` points keep none), and each point's contours,
    in their own frames, start its held relaxations. None where no recomputed point is within
    ``WARM_MATCH_DX``."""
    with mp.get_context("fork").Pool(workers) as pool:
        ends = pool.map(_end, SCHEDULE)
    states = [q for e in ends for q in e["points"]]
    args = []
    for p in points:
        q = min((q for q in states if q["W"] == p["W"]),
                key=lambda q: abs(q["delta_x"] - p["delta_x"]), default=None)
        if q is None or abs(q["delta_x"] - p["delta_x"]) > WARM_MATCH_DX:
            args.append(None)
            continue
        curves = [np.asarray(c) for c in q["state"]["curves"]]
        args.append((p, [c - Curve(c).centroid for c in curves]))
    todo = [a for a in args if a is not None]
    with mp.get_context("fork").Pool(workers) as pool:
        done = iter(pool.starmap(_rate_check, todo, chunksize=1))
    return [None if a is None else next(done) for a in args]


def _rate_counts(checks: list[dict], comparison: list[dict]) -> dict:
    """The check's counts, and for the points matched to a held-scan zero (``comparison``) how
    many rates agree within 5 % with a held-relaxation slope resolved to 5 %: the scan's
    (``relaxation_slope_error`` ≤ 5 %) or the check's (``resolved``). Each comparison entry gets
    the check's ``check_ratio`` and ``check_resolved``."""
    done = [c for c in checks if "failed" not in c]
    agree = 0
    for x in comparison:
        if x["newton"] is None:
            continue
        c = next((c for c in done if c["W"] == x["W"] and abs(c["delta_x"] - x["newton"]) < 1e-9),
                 None)
        x["check_ratio"] = c["rate_ratio"] if c else None
        x["check_resolved"] = bool(c and c["resolved"] and abs(c["newton_dU"]) <= OTHER_STATE_DU)
        slope, err = x["relaxation_slope"], x.get("relaxation_slope_error")
        scan = bool(x["rate_ratio"] is not None and abs(x["rate_ratio"] - 1.0) <= 0.05
                    and err is not None and err <= 0.05 * abs(slope))
        agree += scan or (x["check_resolved"] and abs(c["rate_ratio"] - 1.0) <= 0.05)
    same = [c for c in done if abs(c["newton_dU"]) <= OTHER_STATE_DU]
    return {"matched_within_5pct_resolved": agree,
            "matched": sum(x["newton"] is not None for x in comparison),
            "checked": len(done), "failed": len(checks) - len(done),
            "warm": sum(c.get("start") == "warm" for c in done),
            "other_state": len(done) - len(same),
            "resolved": sum(c["resolved"] for c in same),
            "resolved_within_5pct": sum(c["resolved"] and c["within_5pct"] for c in same),
            "settled": sum(c["settled"] for c in done),
            "methods_difference_max_resolved": max(
                (abs(c["methods_difference"]) for c in same if c["resolved"]), default=None),
            "bend_max": max((abs(c["bend"]) for c in done), default=None)}


def _summarise(out: dict) -> None:
    """Counts of the comparison, and the pair-rate ratios, in the JSON."""
    c = out["comparison"]
    matched = [x for x in c if x["newton"] is not None]
    ratios = [x["rate_ratio"] for x in matched if x["rate_ratio"] is not None]
    out["comparison_summary"] = {
        "relaxation_zeros": len(c), "matched": len(matched),
        "within_error_bars": sum(bool(x["within"]) for x in matched),
        "rate_ratio_within_5pct": sum(abs(r - 1.0) <= 0.05 for r in ratios),
        "rate_within_5pct_or_slope_bar": sum(bool(x.get("rate_within_5pct_or_bar"))
                                            for x in matched),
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
    ap.add_argument("--fold-line-fine", action="store_true",
                    help="the vesicle fold line above Ca = 10 at N = 96, checked at N = 128, "
                         "into an existing --out (only that)")
    ap.add_argument("--attach-static", action="store_true",
                    help="write the fold lines of an existing --out into static/'s diagrams "
                         "and plot them again")
    ap.add_argument("--static", action="store_true",
                    help="compute static/'s diagrams by `pairflow sweep --analysis newton` "
                         "(STATIC_PARTS), copy them there and attach the fold lines of --out")
    ap.add_argument("--static-parts", default=",".join(STATIC_PARTS))
    ap.add_argument("--reprocess", action="store_true",
                    help="recompute the comparison, the fold choice and the rate check's "
                         "verdicts of an existing --out (no solves)")
    ap.add_argument("--rate-check", action="store_true",
                    help="check every pair rate of an existing --out against held "
                         "relaxations at ΔX* ± δ and ± δ/2 (only that)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "steady.json")
    args = ap.parse_args(argv)
    if args.fold_line:
        out = json.loads(args.out.read_text())
        t0 = time.perf_counter()
        lines = fold_lines(out.get("fold"), args.workers)
        out["fold_line"] = [{k: r[k] for k in ("Ca", "W", "delta_x")}
                            for r in lines["vesicle"]["points"]]
        out["fold_lines"] = lines
        out["fold_line_wall_s"] = time.perf_counter() - t0
        out["fold_line_N"] = N
        args.out.write_text(json.dumps(out, indent=1, default=float))
        plot_fold_line(lines, args.out.with_name("fold_line.html"),
                       args.out.with_name("fold_line.png"))
        print(json.dumps({k: {"stopped": v["stopped"], "turns": v["turns"], "checks": v["checks"],
                              "points": len(v["points"]), "wall_s": v["wall_s"]}
                          for k, v in lines.items()}, indent=1))
        return
    if args.fold_line_fine:
        out = json.loads(args.out.read_text())
        out["fold_line_fine"] = fine_line(out.get("fold"))
        args.out.write_text(json.dumps(out, indent=1, default=float))
        if "fold_lines" in out:
            plot_fold_line(out["fold_lines"], args.out.with_name("fold_line.html"),
                           args.out.with_name("fold_line.png"), out["fold_line_fine"])
        print(json.dumps({k: v for k, v in out["fold_line_fine"].items() if k != "points"},
                         indent=1))
        print("fold lines written into", attach_static(out))
        return
    if args.rate_check:
        out = json.loads(args.out.read_text())
        rated = [p for p in out["points"] if p.get("pair_rate") is not None
                 and math.isfinite(p["pair_rate"])]
        out["rate_check"] = rate_check(rated, args.workers, out.get("comparison", []))
        args.out.write_text(json.dumps(out, indent=1, default=float))
        print(json.dumps({k: v for k, v in out["rate_check"].items() if k != "points"},
                         indent=1))
        return
    if args.static:
        out = json.loads(args.out.read_text())
        parts = [p.strip() for p in args.static_parts.split(",") if p.strip()]
        out.setdefault("static", {}).update(static_diagrams(parts, args.workers))
        args.out.write_text(json.dumps(out, indent=1, default=float))
        print("fold lines written into", attach_static(out))
        print(json.dumps(out["static"], indent=1, default=float))
        return
    if args.attach_static:
        out = json.loads(args.out.read_text())
        print("fold lines written into", attach_static(out))
        plot_fold_line(out["fold_lines"], args.out.with_name("fold_line.html"),
                       args.out.with_name("fold_line.png"), out.get("fold_line_fine"))
        return
    if args.reprocess:
        out = json.loads(args.out.read_text())
        out["fold"] = main_fold(out["folds"])
        for p in out["points"]:
            p["stable"] = SD.stability(p["pair_rate"])
        zeros = [{"W": c["W"], "delta_x": c["relaxation"], "error": c["relaxation_error"],
                  "stable": c["stable"], "slope": c["relaxation_slope"],
                  "slope_error": c.get("relaxation_slope_error")}
                 for c in out["comparison"]]
        out["comparison"] = compare(out["points"], zeros)
        _summarise(out)
        if "rate_check" in out:
            rc = out["rate_check"]
            for c in rc["points"]:
                if "failed" not in c:
                    c.update(rate_verdict(c))
            out["rate_check"] = {"wall_s": rc["wall_s"], "points": rc["points"],
                                 **_rate_counts(rc["points"], out["comparison"])}
        args.out.write_text(json.dumps(out, indent=1, default=float))
        return
    t0 = time.perf_counter()
    with mp.get_context("fork").Pool(args.workers) as pool:
        ends = pool.map(_end, SCHEDULE)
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
        out["checks_wall_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        spectra = pool.map(_spectrum, points)
    out["convergence"] = conv
    out["spectra"] = spectra
    out["spectra_wall_s"] = time.perf_counter() - t1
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
    # the largest miss of a point's width that continuation.solve_at_width accepted
    out["W_offset_max"] = max((abs(p.get("W_offset", 0.0)) for p in out["points"]), default=0.0)
    if "comparison" in out:
        _summarise(out)
    if args.out.exists():  # the fold lines and static/'s diagrams are their own runs: kept
        old = json.loads(args.out.read_text())
        out.update({k: v for k, v in old.items() if k.startswith("fold_line") or k == "static"})
    args.out.write_text(json.dumps(out, indent=1, default=float))
    print(json.dumps({k: out.get(k) for k in ("wall_time_s", "relaxation_wall_time_s", "fold",
                                               "speedup_vs_relaxation")}, indent=1))


if __name__ == "__main__":
    main()
