"""Work against precision: our semi-implicit scheme against the paper's explicit one (issue 5).

    python benchmarks/work_precision.py [--quick] [--no-relaxed | --relaxed-only]
                                        [--out benchmarks/results/work_precision.json]

Two scenes: the paper's accuracy scene (two vesicles, ν = 0.65, W = 2, Ca = 10, ΔX_init = 4) and
a drop pair (Ca = 0.3, W = 6, ΔX_init = 4). Each run goes from the initial ellipses to ``T`` τc;
measured are ΔX(T) and the relative area and perimeter errors at T. ``T`` is 0.25 τc, during the
shapes' relaxation, not after it: the paper's scheme is limited by its penalty spring to
Δt = 0.7 × 2.9e-5 at N = 120 (5e4 explicit steps, ~25–50 wall minutes, per τc here), so a
horizon past the relaxation is out of reach for its full sweep. A second horizon, ``RELAXED_T``
= 2 τc, is run for the W = 2 vesicles only (entry ``"vesicles W=2 Ca=10 T=2"``, speed-ups under
``speedup_vs_paper_relaxed``): by then the fast relaxation is over (a particle's bending energy
falls from 7.9 to 6.3 by t = 0.5 and rises to 8.2 by t = 1.5; from t = 2 to 8 it changes by
2 % and its height by 0.4 %), though ΔX itself keeps drifting for hundreds of τc. There the
paper's scheme runs at its cheapest N = 48 only, at the same Δt as in the sweep (~4e4 explicit
steps, ~10 wall minutes); ours over the same N and tol; the reference is built the same way at
that T. ``--no-relaxed`` skips it; ``--relaxed-only`` runs it alone, keeping the
primary horizon from the existing ``--out`` file. The reference is our scheme at the finest N
and tolerance; its uncertainty is the largest change of ΔX(T) when either is coarsened one
notch, and errors below it are not claimed. Our scheme is swept over N and the adaptive
tolerance, the paper's over N and Δt (its explicit stability bound excludes larger steps: such
runs stop, and are listed).

Every point goes into ``benchmarks/results/work_precision.json`` with the speed-ups of ours over
the paper's at matched relative ΔX error (``speedup_vs_paper``: for each target error, the paper's
cheapest run that reaches it against ours; where the paper's scheme never reaches a target, the
target is replaced by the best error the paper's scheme reached, and the key says so). The plot,
error against wall time (log–log), is written as HTML and, through Debian's chromium, as PNG.
Wall times are measured here, one run at a time, BLAS on one thread. Both schemes run the scene
as the Scene defines it (``symmetric='auto'``: the mirror symmetry is enforced); ours exploits it
by solving the half-size folded system, which is part of its speed-up, while the paper's explicit
step has no system to halve and is only symmetrised after each step.
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import time
from pathlib import Path

from pairflow.solver.scene import Scene  # noqa: E402
from pairflow.solver.simulation import T_EPS, Simulation  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

SCENES = {
    "vesicles W=2 Ca=10": dict(kind="vesicle", W=2.0, Ca=10.0, dx0=4.0),
    "drops W=6 Ca=0.3": dict(kind="drop", W=6.0, Ca=0.3, dx0=4.0),
}
TARGETS = (1e-3, 1e-5)
RELAXED_T = 2.0
"""The W = 2 vesicle scene's second horizon, past the fast initial relaxation."""


def advance_counting(sim: Simulation, t_end: float) -> tuple[bool, int]:
    """``sim.advance(t_end)`` counting the accepted steps (the History is thinned past
    ``HISTORY_CAP`` rows, so its length undercounts a long explicit run)."""
    steps = 0
    while sim.state.t < t_end - T_EPS:
        if not sim.step(max_dt=t_end - sim.state.t):
            return False, steps
        steps += 1
    return True, steps


def run(opts: dict, T: float, **numerics) -> dict:
    """One run to ``T``; its ΔX, errors, wall time, steps (or why it stopped)."""
    sim = Simulation(Scene(**opts, **numerics, t_end=T))
    t0 = time.perf_counter()
    ok, steps = advance_counting(sim, T)
    wall = time.perf_counter() - t0
    h = sim.history
    return {**numerics, "dt_used": sim.dt, "ok": ok,
            "stopped": None if ok else str(sim.stopped),
            "delta_x": sim.delta_x(), "t": sim.state.t, "wall_s": wall, "steps": steps,
            "area_err": float(h.column("area_err")[-1]),
            "perimeter_err": float(h.column("perimeter_err")[-1])}


def sweep(opts, T, plan):
    rows = []
    for numerics in plan:
        r = run(opts, T, **numerics)
        rows.append(r)
        print(f"  {numerics}: ΔX = {r['delta_x']:.9f}, {r['wall_s']:.2f} s, {r['steps']} steps"
              + ("" if r["ok"] else f"  [stopped: {r['stopped']}]"), flush=True)
    return rows


def speedups(ours, paper, floor):
    """For each target: the paper's cheapest run at or below it against ours at or below it."""
    out, detail = {}, {}
    good_paper = [p for p in paper if p["ok"]]
    good_ours = [p for p in ours if p["ok"]]
    if not good_paper or not good_ours:
        return out, detail
    best_paper = min(p["rel_err"] for p in good_paper)
    for target in TARGETS:
        key = f"{target:.0e}".replace("e-0", "e-")
        goal = target
        if best_paper > target:
            if any(k.endswith("(paper's best)") for k in out):
                continue  # a looser target already compared at the paper's best error
            goal = best_paper
            key = f"{key} (paper's best)"
        if goal < floor:
            detail[key] = f"below the reference's uncertainty {floor:.1e}"
            continue
        p = min((r for r in good_paper if r["rel_err"] <= goal), key=lambda r: r["wall_s"])
        cands = [r for r in good_ours if r["rel_err"] <= goal]
        if not cands:
            detail[key] = "our sweep does not reach it"
            continue
        o = min(cands, key=lambda r: r["wall_s"])
        out[key] = p["wall_s"] / o["wall_s"]
        detail[key] = {"paper": {k: p[k] for k in ("N", "dt", "dt_used", "wall_s", "rel_err")},
                       "ours": {k: o[k] for k in ("N", "tol", "wall_s", "rel_err")}}
    return out, detail


def compare(opts: dict, title: str, T: float, ref_N: int, ref_tol: float, ours_plan,
            paper_plan) -> dict:
    """One scene to ``T``: the reference and its uncertainty, our sweep, the paper's, the
    speed-ups at matched ΔX error."""
    print(title, flush=True)
    ref = run(opts, T, N=ref_N, tol=ref_tol)
    coarser = [run(opts, T, N=ref_N * 3 // 4, tol=ref_tol), run(opts, T, N=ref_N,
                                                                tol=ref_tol * 10)]
    unc = max(abs(c["delta_x"] - ref["delta_x"]) for c in coarser)
    ref["uncertainty"] = unc
    ref["uncertainty_rel"] = unc / abs(ref["delta_x"])
    ref["coarser"] = coarser
    print(f"  reference N={ref_N} tol={ref_tol:g}: ΔX = {ref['delta_x']:.10f} ± {unc:.1e}"
          f" ({ref['wall_s']:.1f} s)", flush=True)
    ours = sweep(opts, T, [dict(p, scheme="implicit") for p in ours_plan])
    paper = sweep(opts, T, [dict(p, scheme="paper") for p in paper_plan])
    for r in ours + paper:
        r["rel_err"] = abs(r["delta_x"] - ref["delta_x"]) / abs(ref["delta_x"])
    s, detail = speedups(ours, paper, ref["uncertainty_rel"])
    for k, v in s.items():
        print(f"  speed-up at relative ΔX error {k}: {v:.0f}×", flush=True)
    return {"T": T, "options": opts, "reference": ref, "ours": ours, "paper": paper,
            "speedup_vs_paper": s, "speedup_detail": detail}


def plot(results, html: Path, png: Path) -> None:
    from bokeh.io import output_file, save
    from bokeh.layouts import row
    from bokeh.plotting import figure

    figs = []
    for name, res in results.items():
        p = figure(title=name, x_axis_type="log", y_axis_type="log", width=520, height=420,
                   x_axis_label="wall time (s)", y_axis_label="relative ΔX(T) error")
        for key, colour, label in (("ours", "#1f77b4", "ours (N, tol)"),
                                   ("paper", "#d62728", "paper's scheme (N, Δt)")):
            pts = [r for r in res[key] if r["ok"] and r["rel_err"] > 0]
            if pts:
                p.scatter([r["wall_s"] for r in pts], [r["rel_err"] for r in pts], size=8,
                          color=colour, legend_label=label)
        p.line([1e-2, 1e4], [res["reference"]["uncertainty_rel"]] * 2, color="grey",
               line_dash="dashed", legend_label="reference uncertainty")
        p.legend.location = "bottom_left"
        figs.append(p)
    output_file(html, title="pairflow work-precision")
    save(row(*figs), filename=html, resources="inline")
    try:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as pw:
            b = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                   args=["--headless", "--no-sandbox", "--disable-gpu"])
            page = b.new_page(viewport={"width": 540 * len(figs) + 40, "height": 480})
            page.goto(html.resolve().as_uri())
            page.wait_for_timeout(1500)
            page.screenshot(path=str(png))
            b.close()
    except Exception as e:  # the HTML is the result; the PNG is a convenience
        print(f"PNG not written ({type(e).__name__}: {e})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="T = 0.05 τc and fewer points (about a minute)")
    ap.add_argument("--no-relaxed", action="store_true",
                    help=f"skip the W = 2 scene's second horizon T = {RELAXED_T:g} τc (~15 min)")
    ap.add_argument("--relaxed-only", action="store_true",
                    help="run only the second horizon; keep the primary one's results from the "
                         "existing --out file")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "work_precision.json"))
    args = ap.parse_args(argv)
    T = 0.05 if args.quick else 0.25
    ref_N, ref_tol = (64, 1e-6) if args.quick else (96, 1e-7)
    ours_Ns = (48, 64) if args.quick else (48, 64, 96)
    ours_tols = (1e-3, 1e-5) if args.quick else (1e-3, 1e-4, 1e-5, 1e-6)
    ours_plan = [dict(N=N, tol=tol) for N in ours_Ns for tol in ours_tols]
    # the vesicles' explicit Δt is the scheme's own (0.7 × its spring's stability bound); the
    # drops' bound is far above the paper's 1e-4, so Δt is swept
    paper_plans = {
        "vesicles W=2 Ca=10": [dict(N=N, dt=None) for N in ((48,) if args.quick else (48, 60, 90))],
        "drops W=6 Ca=0.3": [dict(N=N, dt=dt) for N, dt in
                             (((48, 1e-3),) if args.quick else
                              ((48, 1e-3), (64, 1e-3), (64, 1e-4), (96, 1e-4), (120, 1e-4)))],
    }
    out = Path(args.out)
    results = {}
    if args.relaxed_only:
        old = json.loads(out.read_text())["scenes"]
        results = {name: old[name] for name in SCENES}
    else:
        for name, opts in SCENES.items():
            results[name] = compare(opts, f"{name}, T = {T} τc", T, ref_N, ref_tol, ours_plan,
                                    paper_plans[name])
    main_scene = next(iter(SCENES))
    relaxed = None
    if not args.quick and not args.no_relaxed:
        # past the relaxation: the paper's scheme at its cheapest N only (8× the primary
        # horizon's explicit steps), ours over the same N and tol, the same reference at T
        relaxed = f"{main_scene} T={RELAXED_T:g}"
        results[relaxed] = compare(SCENES[main_scene], f"{relaxed}, T = {RELAXED_T} τc",
                                   RELAXED_T, ref_N, ref_tol, ours_plan,
                                   paper_plans[main_scene][:1])
    out.parent.mkdir(parents=True, exist_ok=True)
    extra = {} if relaxed is None else {
        "speedup_vs_paper_relaxed": results[relaxed]["speedup_vs_paper"],
        "speedup_scene_relaxed": relaxed}
    out.write_text(json.dumps({
        "scenes": results,
        "speedup_vs_paper": results[main_scene]["speedup_vs_paper"],
        "speedup_scene": main_scene, **extra,
        "machine_note": "2 cores, shared with other computations during the run: wall times are "
                        "upper bounds; each scene's runs are measured one after another in one "
                        "run",
        "peak_rss_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }, indent=1, default=lambda v: None if isinstance(v, float) and math.isnan(v) else v))
    plot(results, out.with_suffix(".html"), out.with_suffix(".png"))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
